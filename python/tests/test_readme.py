"""The README's Python quick start runs as written: its code block, unchanged, in the folder that
`motionspace demo` leaves (the demo's own command, with its counts and epochs cut down so that it
takes seconds instead of minutes). `scripts/demo.sh` builds the module the block imports."""
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import motionspace as ms
from conftest import run_cli

ROOT = Path(__file__).resolve().parents[2]


def readme_code(heading, language):
    """The first ```language block after `heading` in README.md."""
    text = (ROOT / "README.md").read_text()
    section = text[text.index(heading):]
    return re.search(rf"```{language}\n(.*?)```", section, re.S).group(1)


@pytest.fixture(scope="module")
def demo_parent(tmp_path_factory):
    """A folder holding `motionspace-demo/` as the main job writes it (the demo's own command, small)."""
    parent = tmp_path_factory.mktemp("readme")
    demo = parent / "motionspace-demo"
    run_cli("demo", "--count", 48, "--test-count", 12, "--epochs1", 1, "--epochs2", 1, "--out", demo)
    metrics = json.loads((demo / "metrics.json").read_text())
    for key in ("recon_mm", "generation", "plausibility", "training", "walk_to_run_durations_s"):
        assert key in metrics, key
    assert (demo / "run" / "best.pt").is_file() and (demo / "synthetic_test_anchored.npz").is_file()
    return parent


def run_python_block(code, cwd):
    # As the quick start's first line says: PYTHONPATH names the folder that holds the package.
    env = {**os.environ, "PYTHONPATH": str(Path(ms.__file__).resolve().parents[1])}
    done = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 0, done.stderr[-3000:]


def test_python_quick_start_runs_as_written(demo_parent):
    run_python_block(readme_code("## Python: `import motionspace`", "python"), demo_parent)
    assert (demo_parent / "samples" / "motion_003.glb").is_file()


def test_data_files_block_reads_the_demos_files(demo_parent):
    run_python_block(readme_code("## Data files", "python") + "\nassert poses.ndim == 3 and poses.shape[1:] == (24, 3)\n", demo_parent)


def test_the_long_motion_command_runs_as_written(demo_parent):
    # "From the demo's run, one command gives a 10-second motion": the README's line, its words as they are.
    line = re.search(r"`build/release/motionspace (generate [^`]*)`", (ROOT / "README.md").read_text()).group(1)
    run_cli(*line.split(), cwd=demo_parent)
    assert (demo_parent / "long-motion" / "motion.glb").is_file() and (demo_parent / "long-motion" / "root_path.png").is_file()
    if (ROOT / "web" / "node_modules" / "three").is_dir():  # the viewer's three.js, installed by scripts/install-deps.sh
        assert (demo_parent / "long-motion" / "viewer" / "index.html").is_file()


def test_demo_script_builds_what_the_quick_start_imports():
    # The block says "After ./scripts/demo.sh": that script must build the Python module too.
    assert "After `./scripts/demo.sh`" in (ROOT / "README.md").read_text()
    build_line = next(line for line in (ROOT / "scripts" / "demo.sh").read_text().splitlines() if "scripts/build.sh" in line)
    assert "motionspace_python" in build_line.split()


def readme_command_rows():
    """(subcommand words, flags) of every row of the README's command table."""
    rows = []
    for line in (ROOT / "README.md").read_text().splitlines():
        match = re.match(r"\| `motionspace ([^`]*)` \|", line)
        if not match:
            continue
        usage = match.group(1).replace("\\|", "|")
        words = []
        for token in usage.split():
            if not re.fullmatch(r"[a-z][a-z0-9-]*", token):
                break
            words.append(token)
        rows.append((words, sorted(set(re.findall(r"--[a-z][a-z0-9-]*", usage)))))
    return rows


def test_readme_command_table_names_real_commands_and_flags():
    # Every command of the table exists and takes every flag its row names (the docs do not drift
    # from the CLI); the paragraph under it names sample's output flags.
    rows = readme_command_rows()
    assert len(rows) >= 30, rows
    helps = {}
    for words, flags in rows + [(["sample"], ["--bvh", "--bvh-unit", "--meshes", "--device", "--threads"])]:
        key = " ".join(words)
        if key not in helps:
            helps[key] = run_cli(*words, "--help")
        missing = [flag for flag in flags if not re.search(rf"{re.escape(flag)}(?![a-z0-9-])", helps[key])]
        assert not missing, f"README: `motionspace {key}` names {missing}, which its --help does not list"
