"""Shared fixtures: the CLI next to the module, and one small trained run for the whole session."""
import os
import subprocess
from pathlib import Path

import pytest

import motionspace as ms

CLI = str(os.environ.get("MOTIONSPACE_CLI", Path(__file__).resolve().parents[2] / "build/release/motionspace"))
if os.sep in CLI:  # a path, not a name on PATH: absolute, so that run_cli(cwd=…) still finds it
    CLI = str(Path(CLI).resolve())


def run_cli(*args, cwd=None):
    """Runs the motionspace CLI (in `cwd`); returns its stdout, fails the test with its stderr."""
    done = subprocess.run([CLI, *map(str, args)], capture_output=True, text=True, cwd=cwd)
    assert done.returncode == 0, f"motionspace {' '.join(map(str, args))}: {done.stderr}"
    return done.stdout


# A configuration small enough for seconds of training, the trainer's real code path.
TINY_CONFIG = {
    "model": {"latent_dim": 8, "hidden": 64},
    "epochs_phase1": 2,
    "epochs_phase2": 1,
    "batch_size": 16,
    "spatial_vertices": 256,
    "init_components": 8,
    "seed": 3,
}


@pytest.fixture(scope="session")
def anchored_path(tmp_path_factory):
    """48 synthetic motions, raw and anchored, written by the CLI."""
    folder = tmp_path_factory.mktemp("data")
    run_cli("synth", "--count", 48, "--seed", 5, "--out", folder / "raw.npz",
            "--anchored-out", folder / "anchored.npz", "--anchors", 20)
    return folder / "anchored.npz"


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory, anchored_path):
    """A run trained through the Python API (with a callback)."""
    out = tmp_path_factory.mktemp("run") / "run"
    reports = []
    summary = ms.train(TINY_CONFIG, str(anchored_path), str(out), callback=reports.append)
    assert not summary["interrupted"]
    assert any(r["end_of_epoch"] for r in reports)
    return out
