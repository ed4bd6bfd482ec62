"""The analyses of ``motionspace eval`` on a trained space, as functions.

Each returns what the command writes to ``metrics.json`` (the same library function and the same
JSON: numbers, lists and dicts), without the command's bookkeeping (``command``, ``model``,
``data``, ``figures``, ``seconds``), plus ``report``, the text the command prints::

    import motionspace as ms
    space = ms.MotionSpace.load("runs/bandai")
    r = ms.analysis.reconstruction(space, "bandai-cycles.npz", split="validation")
    r["models"]["ours"]["mean_mm"], r["models"]["pca"]["mean_mm"]
    s = ms.analysis.structure(space, "bandai-cycles.npz", split="validation")
    s["labellings"]["label"]["latent"]["knn5_heldout_accuracy"]
    g = ms.analysis.generation(space, "bandai-cycles.npz", split="validation")
    g["generation"]["fid_ratio"], g["rows"]["pca"]["precision"]
    p = ms.analysis.plausibility(space, "bandai-cycles.npz", split="validation")
    p["plausibility"]["samples"]["skating_ratio"]

``data`` and ``train`` are dataset dicts (as ``load_dataset`` gives) or paths (raw files are
anchored); ``train`` defaults to the data the run was trained on (its record), split as the run
split it. ``split="validation"`` keeps only the sources the run held out of ``data``.
The keyword-only parameters are the fields of the analysis' option table
(``motionspace.options("structure" | "generation" | "morphology")``, the flags of ``eval``), with
its defaults; the library checks them. See docs/analysis.md and docs/plausibility.md.
"""
from typing import Any, Dict, Optional, Sequence

from . import _motionspace


def reconstruction(space: "_motionspace.MotionSpace", data: Any, train: Optional[Any] = None, split: str = "all") -> Dict[str, Any]:
    """Section 4.2's held-out protocol (``eval recon``): per-vertex error of PCA, the linear start,
    phase 1 and ours on the same motions; ``models.<key>.{mean_mm, median_mm, box_mm, per_motion_mm,
    per_frame_mm, per_joint_mm, squared_m2}``."""
    return _motionspace.analysis_reconstruction(space, data, train, split)


def structure(space: "_motionspace.MotionSpace", data: Any, train: Optional[Any] = None, split: str = "all", *,
              neighbours: int = 5, folds: int = 5, seed: int = 0) -> Dict[str, Any]:
    """Section 4.3's structure (``eval structure``): silhouette and k-NN accuracy of every labelling
    in μ, μ/σ̄, PCA and raw χ, cross-validated by source and, for held-out motions, against the
    training split with its confusion in μ; ``labellings.<name>.<space>.{silhouette, knn5_accuracy,
    knn5_heldout_accuracy}``."""
    return _motionspace.analysis_structure(space, data, train, split, neighbours=neighbours, folds=folds, seed=seed)


def generation(space: "_motionspace.MotionSpace", data: Any, train: Optional[Any] = None, split: str = "all", *,
               samples: int = 0, seed: int = 0, interpolation_pairs: int = 64, scoring_feature_dims: int = 32,
               scoring_neighbours: int = 3) -> Dict[str, Any]:
    """``eval generation``: samples of ours (the run's prior and N(0, I)) and of the PCA baseline
    scored against ``data``: ``generation.{fid, fid_ratio, precision, recall, diversity, …}`` and
    ``rows.{ours, ours_standard_normal, pca}`` (and ``ours_mixture`` when the run samples its aggregate
    posterior), with ``nearest_train`` / ``nearest_train_ratio`` (novelty). ``samples=0``: max(200, the data's count)."""
    return _motionspace.analysis_generation(space, "generation", data, train, split, samples=samples, seed=seed,
                                            interpolation_pairs=interpolation_pairs, scoring_feature_dims=scoring_feature_dims,
                                            scoring_neighbours=scoring_neighbours)


def plausibility(space: "_motionspace.MotionSpace", data: Any, train: Optional[Any] = None, split: str = "all", *,
                 samples: int = 0, seed: int = 0, interpolation_pairs: int = 64, scoring_feature_dims: int = 32,
                 scoring_neighbours: int = 3) -> Dict[str, Any]:
    """``eval plausibility``: foot plausibility of the ground truth, reconstructions, samples, PCA
    samples, interpolation midpoints and planted variants on the data's floor:
    ``plausibility.<row>.{skating_ratio, foot_skate_cm_per_frame, penetration_freq, penetration_mm,
    float_mm, jerk, slip_cm_s, contact_fraction, anchors, motions}``, ``floor_y``."""
    return _motionspace.analysis_generation(space, "plausibility", data, train, split, samples=samples, seed=seed,
                                            interpolation_pairs=interpolation_pairs, scoring_feature_dims=scoring_feature_dims,
                                            scoring_neighbours=scoring_neighbours)


def interpolation(space: "_motionspace.MotionSpace", data: Any, train: Optional[Any] = None, split: str = "all",
                  source: str = "", target: str = "", steps: int = 11) -> Dict[str, Any]:
    """Section 4.3's interpolation (``eval interpolate``): ours, the PCA baseline and per-frame
    SLERP between pairs of the data's motions (``source``/``target`` selectors as ``--from``/``--to``:
    an index, a label, "label:style"; neither: every standard pair the data has), measured over
    ``steps`` values of k: ``pairs[].methods.<ours|pca|slerp>.{duration_s, skating_cm_s,
    penetration_mm, jerk_m_s3, …, interior_mean}``, ``steps``, ``pca_components``."""
    return _motionspace.analysis_interpolation(space, data, train, split, source, target, steps)


def morphology(space: "_motionspace.MotionSpace", data: Any, split: str = "all", components: Sequence[int] = (1, 2), *,
               motion: str = "", sigmas: float = 3.0, beta_scale: str = "data") -> Dict[str, Any]:
    """Section 4.4's morphology and motion (``eval morphology``): for z* = μ of one motion (``motion``
    as ``--motion``; default a run, else the first), the gradient of the decoded motion along the
    1-based shape ``components`` and the motions at β̄ ± ``sigmas``·σ against the body swap:
    ``components[].{gradient_by_part_mm, gradient_by_joint_mm, minus, plus, …}``, ``motion``, ``beta_mean``."""
    return _motionspace.analysis_morphology(space, data, split, list(components), motion=motion, sigmas=sigmas, beta_scale=beta_scale)
