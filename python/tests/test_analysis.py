"""motionspace.analysis: the analyses of `motionspace eval` from Python, equal to the command's metrics."""
import json

import pytest

import motionspace as ms
from conftest import run_cli

# What the command adds to the analysis' own results in metrics.json.
BOOKKEEPING = {"command", "model", "data", "training_data", "anchors", "figures", "seconds", "figure_k", "figure_layout", "note", "viewer_note",
               "colour_scale"}


def same_values(a, b, where=""):
    """Equal structure, strings and integers; floats within 1e-6 relative: the command and the module
    may sum float32 tensors with other thread counts, which changes the last bits of a mean."""
    if isinstance(a, dict):
        assert set(a) == set(b), where
        for key in a:
            same_values(a[key], b[key], f"{where}/{key}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            same_values(x, y, f"{where}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-6, abs=1e-9), where
    else:
        assert a == b, where


def same_as_the_command(result, metrics):
    """The analysis' keys carry the values the command wrote."""
    keys = set(result) - {"report"}
    assert keys == set(metrics) - BOOKKEEPING
    for pair in metrics.get("pairs", []):  # the command's figure and viewer files of each pair
        pair.pop("figure", None)
        pair.pop("viewer", None)
    same_values({k: result[k] for k in keys}, {k: metrics[k] for k in keys})


@pytest.mark.parametrize("name,split,extra", [
    ("reconstruction", "validation", {}),
    ("structure", "validation", {}),
    ("generation", "all", {"samples": 20, "seed": 4}),
    ("plausibility", "all", {"samples": 20, "seed": 4}),
    ("interpolation", "all", {"steps": 5}),
    ("morphology", "all", {"sigmas": 2.0}),
])
def test_analysis_equals_the_eval_command(tmp_path, run_dir, anchored_path, name, split, extra):
    space = ms.MotionSpace.load(str(run_dir))
    result = getattr(ms.analysis, name)(space, str(anchored_path), split=split, **extra)
    flags = [x for key, value in extra.items() for x in (f"--{key}", value)]
    command = {"reconstruction": "recon", "interpolation": "interpolate"}.get(name, name)
    run_cli("eval", command, "--model", run_dir, "--data", anchored_path, "--split", split, *flags, "--out", tmp_path / "out")
    same_as_the_command(result, json.loads((tmp_path / "out" / "metrics.json").read_text()))
    assert result["report"]


def test_analysis_results_measure_the_space(run_dir, anchored_path):
    space = ms.MotionSpace.load(str(run_dir))
    data = ms.load_dataset(anchored_path)
    recon = ms.analysis.reconstruction(space, data, split="validation")
    models = recon["models"]
    assert {"pca", "ours", "ours_phase1"} <= set(models)
    for row in models.values():
        assert row["mean_mm"] > 0 and len(row["per_motion_mm"]) == recon["motions"]
    structure = ms.analysis.structure(space, data, neighbours=3)
    label = structure["labellings"]["label"]
    assert set(label) >= {"latent", "latent_scaled", "pca", "raw_chi", "classes"}
    assert 0.0 <= label["latent"]["knn3_accuracy"] <= 1.0
    assert sum(label["classes"].values()) == structure["motions"]
    # Per-class accuracies (the discriminant figure's caption) average, weighted by class size, to the overall one.
    by_class = label["latent"]["knn3_accuracy_by_class"]
    assert set(by_class) == set(label["classes"]) and label["lda_fitted_on"] == "these motions"
    weighted = sum(by_class[c] * n for c, n in label["classes"].items()) / structure["motions"]
    assert abs(weighted - label["latent"]["knn3_accuracy"]) < 1e-9, (weighted, label["latent"]["knn3_accuracy"])
    plausibility = ms.analysis.plausibility(space, data, samples=16)
    rows = plausibility["plausibility"]
    assert set(rows) >= {"ground_truth", "reconstruction", "samples", "pca_samples", "interp_ours", "interp_slerp"}
    assert rows["samples"]["motions"] == 16 and 0.0 <= rows["ground_truth"]["skating_ratio"] <= 1.0
    generation = ms.analysis.generation(space, data, samples=16)
    assert generation["generation"]["sample_count"] == 16 and generation["generation"]["fid"] > 0
    with pytest.raises(ValueError, match="split"):
        ms.analysis.structure(space, data, split="training")
    # The keywords are checked by the analyses' option tables, as the flags of `eval` are.
    with pytest.raises(ValueError, match=r"structure: folds: expected an integer in \[2, "):
        ms.analysis.structure(space, data, folds=1)
    with pytest.raises(ValueError, match="morphology: beta_scale: expected data \\| unit"):
        ms.analysis.morphology(space, data, beta_scale="smpl")
