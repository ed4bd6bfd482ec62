"""Datasets as dicts: the same npz content as the CLI's files, validation at the door."""
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

import motionspace as ms
from conftest import CLI, run_cli


def assert_same_npz(a, b):
    fa, fb = np.load(a), np.load(b)
    assert sorted(fa.files) == sorted(fb.files)
    for key in fa.files:
        assert fa[key].dtype == fb[key].dtype, key
        np.testing.assert_array_equal(fa[key], fb[key], err_msg=key)


def test_load_then_save_gives_the_cli_file_back(tmp_path, anchored_path):
    raw_path = anchored_path.parent / "raw.npz"
    for path in (raw_path, anchored_path):
        data = ms.load_dataset(str(path))
        assert data["format"] in ("motionspace.raw.v1", "motionspace.anchored.v1")
        ms.save_dataset(str(tmp_path / path.name), data)
        assert_same_npz(path, tmp_path / path.name)
    anchored = ms.load_dataset(anchored_path)
    assert anchored["theta"].shape == (48, 20, 24, 6) and anchored["tau"].shape == (48, 20)
    assert isinstance(anchored["labels"], list) and len(anchored["labels"]) == 48


def test_synthesis_and_anchoring_match_the_cli(tmp_path):
    run_cli("synth", "--count", 4, "--seed", 9, "--out", tmp_path / "cli_raw.npz",
            "--anchored-out", tmp_path / "cli_anchored.npz", "--anchors", 30)
    raw = ms.synthesize_locomotion(count=4, seed=9)
    ms.save_dataset(tmp_path / "py_raw.npz", raw)
    assert_same_npz(tmp_path / "cli_raw.npz", tmp_path / "py_raw.npz")
    ms.save_dataset(tmp_path / "py_anchored.npz", ms.anchor_dataset(raw, anchors=30))
    assert_same_npz(tmp_path / "cli_anchored.npz", tmp_path / "py_anchored.npz")


def test_cycles_of_a_synthetic_walk():
    raw = ms.synthesize_locomotion(count=2, seed=1, cycles=3)
    cycles = ms.extract_cycles(raw, anchors=50)
    assert cycles["theta"].shape[1:] == (50, 24, 6)
    assert 3 <= cycles["theta"].shape[0] <= 6
    assert "attr_heading_change_deg" in cycles and "tattr_file_label" in cycles


def test_bad_datasets_are_rejected_with_the_key(tmp_path, anchored_path):
    data = ms.load_dataset(anchored_path)
    data["gamma"] = data["gamma"].clone()
    data["gamma"][0, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="gamma"):
        ms.save_dataset(tmp_path / "bad.npz", data)
    assert not (tmp_path / "bad.npz").exists()
    data = ms.load_dataset(anchored_path)
    data["tau"] = data["tau"][:, :10]
    with pytest.raises(ValueError, match="tau"):
        ms.save_dataset(tmp_path / "bad.npz", data)
    with pytest.raises(ValueError, match="format"):
        ms.save_dataset(tmp_path / "bad.npz", {"theta": torch.zeros(1)})
    with pytest.raises(OSError):
        ms.load_dataset(tmp_path / "missing.npz")


def test_errors_carry_the_cli_message(tmp_path, anchored_path):
    """The same bad input gives the CLI's one-line message, without its 'motionspace: error: ' prefix."""
    bad = tmp_path / "bad.npz"
    data = ms.load_dataset(anchored_path)
    data["betas"] = data["betas"][:3]
    np.savez(bad, **{k: (np.array(v) if isinstance(v, (list, str)) else v.numpy()) for k, v in data.items()})
    for path, error in ((tmp_path / "missing.npz", OSError), (bad, ValueError)):
        cli = subprocess.run([CLI, "dataset", "info", str(path)], capture_output=True, text=True)
        assert cli.returncode != 0
        message = cli.stderr.strip().removeprefix("motionspace: error: ")
        with pytest.raises(error) as raised:
            ms.load_dataset(path)
        assert str(raised.value) == message


def shared_data(name):
    """../shared/data/NAME beside the checkout (or $MOTIONSPACE_SHARED_DATA/NAME), else None."""
    roots = [os.environ["MOTIONSPACE_SHARED_DATA"]] if "MOTIONSPACE_SHARED_DATA" in os.environ else []
    roots += [str(p.parent / "shared" / "data") for p in Path(__file__).resolve().parents]
    for root in roots:
        if (Path(root) / name).is_dir():
            return Path(root) / name
    return None


def test_import_amass_matches_the_cli(tmp_path, run_dir):
    """An AMASS-style npz (as `sample` writes them) imported by the CLI and by Python: the same file."""
    run_cli("sample", "--model", run_dir, "--count", 1, "--seed", 2, "--out", tmp_path / "s", "--no-glb")
    amass = tmp_path / "s" / "sample_000.npz"
    run_cli("import", "amass", amass, "--out", tmp_path / "cli.npz")
    raw = ms.import_amass(str(amass))
    assert raw["poses"].shape[1:] == (24, 3)
    ms.save_dataset(tmp_path / "py.npz", raw)
    assert_same_npz(tmp_path / "cli.npz", tmp_path / "py.npz")


def test_import_bvh_matches_the_cli(tmp_path):
    folder = shared_data("bandai-locomotion")
    if folder is None:
        pytest.skip("../shared/data/bandai-locomotion not found (set MOTIONSPACE_SHARED_DATA): skipping")
    bvh = sorted(folder.glob("*walk*.bvh"))[0]
    run_cli("import", "bvh", bvh, "--out", tmp_path / "cli.npz", "--iterations", 30, "--fps", 15)
    raw = ms.import_bvh(str(bvh), iterations=30, fps=15)
    assert raw["labels"][0].startswith("walk")
    ms.save_dataset(tmp_path / "py.npz", raw)
    cli, py = np.load(tmp_path / "cli.npz"), np.load(tmp_path / "py.npz")
    assert sorted(cli.files) == sorted(py.files)
    for key in cli.files:
        if cli[key].dtype.kind == "f":
            np.testing.assert_allclose(cli[key], py[key], atol=1e-4, err_msg=key)
        else:
            np.testing.assert_array_equal(cli[key], py[key], err_msg=key)
