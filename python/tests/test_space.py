"""MotionSpace from Python: the trained run's encode/decode/sample/interpolate/complete, the CLI's
output reproduced, training with a callback, Ctrl-C that stops cleanly."""
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch

import motionspace as ms
from conftest import TINY_CONFIG, run_cli
from test_data import assert_same_npz


def test_run_folder_and_summary(run_dir):
    for name in ("config.json", "split.json", "log.jsonl", "last.pt", "best.pt", "data.json", "prior.npz"):
        assert (run_dir / name).exists(), name
    space = ms.MotionSpace.load(str(run_dir))
    assert space.latent_dim == 8 and space.num_anchors == 20
    assert space.config["epochs_phase1"] == 2


def test_encode_decode_shapes_and_reconstruction(run_dir, anchored_path):
    space = ms.MotionSpace.load(str(run_dir))
    data = ms.load_dataset(anchored_path)
    mu, sigma = space.encode(data)
    assert mu.shape == (48, 8) and sigma.shape == (48, 8) and bool((sigma > 0).all())
    mu2, _ = space.encode(data["theta"], data["gamma"], data["tau"])
    assert torch.allclose(mu, mu2, atol=1e-5)
    with torch.no_grad():
        motion = space.decode(mu, data["betas"])
    assert motion["theta"].shape == (48, 20, 24, 6) and motion["tau"].shape == (48, 20)
    assert bool((motion["tau"][:, 1:] > motion["tau"][:, :-1]).all())
    with torch.no_grad():
        recon = space.meshes(motion, data["betas"])
        truth = space.meshes({k: data[k] for k in ("theta", "gamma", "tau")}, data["betas"])
        mean_motion = space.meshes(space.decode(torch.zeros_like(mu), data["betas"]), data["betas"])
    error_mm = 1000 * (recon - truth).norm(dim=-1).mean().item()
    mean_error_mm = 1000 * (mean_motion - truth).norm(dim=-1).mean().item()
    assert recon.shape == (48, 20, 6140, 3)
    # Three epochs of a tiny model: far from good, but the codes carry the motions.
    assert error_mm < 0.6 * mean_error_mm, (error_mm, mean_error_mm)


def test_decode_is_differentiable(run_dir):
    space = ms.MotionSpace.load(str(run_dir))
    z = torch.zeros(2, space.latent_dim, requires_grad=True)
    space.decode(z)["gamma"].pow(2).sum().backward()
    assert z.grad is not None and z.grad.abs().sum().item() > 0


def test_sample_written_as_the_cli_writes_it(tmp_path, run_dir):
    run_cli("sample", "--model", run_dir, "--count", 2, "--seed", 5, "--out", tmp_path / "cli")
    space = ms.MotionSpace.load(str(run_dir))
    motion = space.sample(2, seed=5)
    assert motion["z"].shape == (2, 8)
    written = space.write(str(tmp_path / "py"), motion, prefix="sample")
    assert any(p.endswith(".glb") for p in written)
    on_request = space.sample(2, seed=5, out=str(tmp_path / "asked"))
    assert sorted(os.path.basename(p) for p in on_request["files"]) == sorted(os.listdir(tmp_path / "cli"))
    for name in ("sample_000.npz", "sample_001.npz"):
        assert_same_npz(tmp_path / "cli" / name, tmp_path / "py" / name)
        assert_same_npz(tmp_path / "cli" / name, tmp_path / "asked" / name)


def test_samples_come_from_the_fitted_prior_and_are_scored(run_dir, anchored_path):
    space = ms.MotionSpace.load(str(run_dir))
    assert space.prior.startswith("aggregate posterior"), space.prior
    fitted = space.sample(64, seed=1)
    mixture = space.sample(64, seed=1, prior="mixture")
    standard = space.sample(64, seed=1, prior="standard")
    # N(0, I) draws what torch.randn draws with the same seed; the fitted prior lies where the data's codes are.
    assert torch.equal(standard["z"], torch.randn(64, 8, generator=torch.Generator().manual_seed(1)))
    data = ms.load_dataset(anchored_path)
    mu, _ = space.encode(data)
    to_data = lambda z: torch.cdist(z, mu).min(dim=1).values.mean().item()  # noqa: E731
    assert to_data(fitted["z"]) < to_data(mixture["z"]) < to_data(standard["z"]), [to_data(m["z"]) for m in (fitted, mixture, standard)]
    with pytest.raises(ValueError, match="expected fitted, posterior, mixture or standard"):
        space.sample(2, prior="uniform")
    real = {k: data[k] for k in ("theta", "gamma", "tau")}
    score = ms.generation_score(real, real, fitted, feature_dims=8)
    assert score["reference_fid"] < 1e-6 and 0.0 <= score["precision"] <= 1.0 and score["fid"] > 0.0
    assert len(score["samples"]["duration_s"]) == 3
    quality = space.plausibility(real, data["betas"])
    assert set(quality) == {"playback", "anchors", "floor_y"}
    assert quality["playback"]["skating_ratio"].shape == (48,)
    assert bool((quality["anchors"]["penetration_freq"] >= 0).all())
    # Planting keeps the timestamps and all but the legs' rotations, moves gamma, and does not make feet slide more.
    planted = space.sample(64, seed=1, plant_feet=True)
    legs = [1, 2, 4, 5, 7, 8]
    others = [j for j in range(planted["theta"].shape[2]) if j not in legs]
    assert torch.equal(planted["theta"][:, :, others], fitted["theta"][:, :, others]) and torch.equal(planted["tau"], fitted["tau"])
    assert not torch.equal(planted["gamma"], fitted["gamma"]) and not torch.equal(planted["theta"], fitted["theta"])
    slip = lambda m: space.plausibility(m)["playback"]["slip_cm_s"].mean().item()  # noqa: E731
    assert slip(planted) < slip(fitted), (slip(planted), slip(fitted))
    with pytest.raises(ValueError, match="missing key 'gamma'"):
        space.plant_feet({"theta": fitted["theta"]})


def test_interpolation_endpoints_decode_the_endpoints(run_dir, anchored_path):
    space = ms.MotionSpace.load(str(run_dir))
    data = ms.load_dataset(anchored_path)
    steps = space.interpolate(data, 0, 5, steps=5)
    assert steps["theta"].shape[0] == 5 and steps["k"].tolist() == [0.0, 0.25, 0.5, 0.75, 1.0]
    mu, _ = space.encode(data)
    with torch.no_grad():
        ends = space.decode(mu[[0, 5]], data["betas"][[0, 5]])
    assert torch.allclose(steps["theta"][[0, -1]], ends["theta"], atol=1e-5)
    by_label = space.interpolate(data, data["labels"][0], data["labels"][5], steps=3)  # selectors, as --from/--to
    assert by_label["theta"].shape[0] == 3
    with pytest.raises(ValueError, match="no motion matches"):
        space.interpolate(data, "no-such-label", 0)


def test_complete_from_sparse_scans(tmp_path, run_dir, anchored_path):
    """Scans of a training motion's anchor meshes at 5 frames: the completion lands near the truth."""
    space = ms.MotionSpace.load(str(run_dir))
    data = ms.load_dataset(anchored_path)
    motion = {k: data[k][:1] for k in ("theta", "gamma", "tau")}
    with torch.no_grad():
        truth = space.meshes(motion, data["betas"][:1])[0]
    frames = [0, 5, 10, 15, 19]
    generator = torch.Generator().manual_seed(0)
    scans = [truth[f][torch.randperm(truth.shape[1], generator=generator)[:300]] for f in frames]
    reports = []
    result = space.complete(scans=scans, frames=frames, iterations=40, callback=reports.append)
    assert result["vertices"].shape == (20, 6140, 3)
    assert len(reports) >= 1 and reports[-1]["best_loss"] == pytest.approx(result["loss"])
    error_mm = 1000 * (result["vertices"] - truth).norm(dim=-1).mean().item()
    assert error_mm < 100, error_mm
    assert np.nanmean(result["residual_mm"]) < 60
    # The same scans as files (the CLI's --scans formats), written with the 9 digits that round-trip
    # a float32: the same completion (40 optimiser steps amplify even micrometre rounding).
    paths = []
    for f, scan in zip(frames, scans):
        paths.append(tmp_path / f"scan_{f:03d}.xyz")
        np.savetxt(paths[-1], scan.numpy(), fmt="%.9g")
    from_files = space.complete(scans=[str(p) for p in paths], frames=frames, iterations=40)
    files_error_mm = 1000 * (from_files["vertices"] - truth).norm(dim=-1).mean().item()
    assert abs(files_error_mm - error_mm) < 0.5, (files_error_mm, error_mm)
    with pytest.raises(ValueError, match="prior_z: expected a number in \\[0, 1000\\]"):
        space.complete(scans=scans, frames=frames, iterations=1, prior_z=-1.0)


def test_errors_arrive_as_python_exceptions(tmp_path, run_dir):
    with pytest.raises(OSError, match="checkpoint not found"):
        ms.MotionSpace.load(str(tmp_path / "no-run"))
    space = ms.MotionSpace.load(str(run_dir))
    with pytest.raises(ValueError, match=r"z: expected \[S,8\]"):
        space.decode(torch.zeros(1, 7))
    with pytest.raises(ValueError, match="unknown key"):
        ms.train({"epochs_phase3": 1}, "x.npz", str(tmp_path / "r"))
    with pytest.raises(ValueError, match="nothing to complete"):
        space.complete()


def stub_keywords(function_name, class_name=None, module="__init__.pyi"):
    """The keyword-only parameters of a function in the stub (or in a module of the package), with their defaults."""
    import ast
    import pathlib

    stub = pathlib.Path(__file__).resolve().parents[1] / "motionspace" / module
    scope = ast.parse(stub.read_text())
    if class_name:
        scope = next(n for n in scope.body if isinstance(n, ast.ClassDef) and n.name == class_name)
    function = next(n for n in scope.body if isinstance(n, ast.FunctionDef) and n.name == function_name)
    # `out` (where to write) is keyword-only too, and in no option table.
    return {a.arg: ast.literal_eval(d) for a, d in zip(function.args.kwonlyargs, function.args.kw_defaults) if a.arg != "out"}


@pytest.mark.parametrize("table, function_name, class_name, module", [
    ("completion", "complete", "MotionSpace", "__init__.pyi"),
    ("sequence_completion", "complete_sequence", "MotionSpace", "__init__.pyi"),
    ("train", "train", None, "__init__.pyi"),
    ("sequence_encoding", "encode_sequence", "MotionSpace", "__init__.pyi"),
    ("sequence_decoding", "decode_sequence", "MotionSpace", "__init__.pyi"),
    (("sequence_generation", "sequence_decoding"), "generate", "MotionSpace", "__init__.pyi"),
    ("structure", "structure", None, "analysis.py"),
    ("generation", "generation", None, "analysis.py"),
    ("generation", "plausibility", None, "analysis.py"),
    ("morphology", "morphology", None, "analysis.py"),
])
def test_stub_keywords_are_the_option_table(table, function_name, class_name, module):
    """Each option table's keywords reach the stub's (or motionspace.analysis') keyword-only
    parameters with the same defaults (a signature that falls behind names the line to paste:
    option_stub(table))."""
    tables = (table,) if isinstance(table, str) else table
    fields = [f for t in tables for f in ms.options(t)]
    assert fields, table
    assert stub_keywords(function_name, class_name, module) == {f["keyword"]: f["default"] for f in fields}, [ms.option_stub(t) for t in tables]


def test_completion_keywords_are_the_option_table(run_dir):
    """space.complete's and complete_sequence's keywords, defaults and checks come from their
    option tables, and train()'s from the training configuration's."""
    fields = ms.options("completion")
    assert [f["keyword"] for f in fields][:3] == ["optimizer", "iterations", "lr"]
    space = ms.MotionSpace.load(str(run_dir))
    with pytest.raises(TypeError, match="unexpected keyword argument 'iteration'"):
        space.complete(scans=[torch.zeros(10, 3)], frames=[0], iteration=5)
    with pytest.raises(ValueError, match=r"complete: optimizer: expected adam \| lbfgs"):
        space.complete(scans=[torch.zeros(10, 3)], frames=[0], optimizer="sgd")
    with pytest.raises(TypeError, match="unexpected keyword argument 'optimizer'"):
        space.complete_sequence(markers=torch.zeros(30, 4, 3), marker_vertices=torch.arange(4), times=[i / 30 for i in range(30)],
                                optimizer="lbfgs")
    with pytest.raises(ValueError, match="complete_sequence: blend: expected"):
        space.complete_sequence(markers=torch.zeros(30, 4, 3), marker_vertices=torch.arange(4), times=[i / 30 for i in range(30)], blend=-1.0)
    assert {f["name"]: f["default"] for f in ms.options("train")}["kl_weight"] == 0.01
    assert {f["keyword"] for f in ms.options("train")} >= {"model_latent_dim", "gradnorm_alpha", "epochs_phase1"}


def test_train_keywords_go_over_the_config(tmp_path, anchored_path):
    """train()'s keywords are TrainConfig's fields, read over `config` and checked by its table."""
    with pytest.raises(ValueError, match="train: batch_size: expected an integer"):
        ms.train(TINY_CONFIG, str(anchored_path), str(tmp_path / "bad"), batch_size=0)
    with pytest.raises(TypeError, match="unexpected keyword argument 'epochs'"):
        ms.train(TINY_CONFIG, str(anchored_path), str(tmp_path / "bad"), epochs=1)
    summary = ms.train(TINY_CONFIG, str(anchored_path), str(tmp_path / "run"), epochs_phase1=1, epochs_phase2=0)
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["epochs_phase1"] == 1 and config["epochs_phase2"] == 0
    assert "phase 1: 1 epochs" in summary["report"] and "phase 2: 0 epochs" in summary["report"]


def test_callback_stops_and_resume_continues(tmp_path, anchored_path):
    out = tmp_path / "stopped"
    reports = []

    def stop_after_four(report):
        reports.append(report)
        return len(reports) < 4

    summary = ms.train(TINY_CONFIG, str(anchored_path), str(out), callback=stop_after_four)
    assert summary["interrupted"] and len(reports) == 4 and (out / "last.pt").exists()
    summary = ms.train(TINY_CONFIG, str(anchored_path), str(out), resume=True)
    assert not summary["interrupted"] and (out / "best.pt").exists()


def test_ctrl_c_saves_and_raises_keyboard_interrupt(tmp_path, anchored_path):
    script = textwrap.dedent(f"""
        import os, signal
        import motionspace as ms
        steps = []
        def on_step(report):
            steps.append(report)
            if len(steps) == 3:
                os.kill(os.getpid(), signal.SIGINT)
        try:
            ms.train({TINY_CONFIG!r}, {str(anchored_path)!r}, {str(tmp_path / 'run')!r}, callback=on_step)
        except KeyboardInterrupt as e:
            print("interrupted:", e)
            raise SystemExit(3)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=os.environ)
    assert done.returncode == 3, done.stderr
    assert "last.pt saved" in done.stdout
    assert (tmp_path / "run" / "last.pt").exists()
    summary = ms.train(TINY_CONFIG, str(anchored_path), str(tmp_path / "run"), resume=True)
    assert not summary["interrupted"]
