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

``data`` and ``train`` are dataset dicts (as ``load_dataset`` gives) or paths (raw files are
anchored); ``train`` defaults to the data the run was trained on (its record), split as the run
split it. ``split="validation"`` keeps only the sources the run held out of ``data``.
See docs/analysis.md.
"""
from typing import Any, Dict, Optional

from . import _motionspace


def reconstruction(space: "_motionspace.MotionSpace", data: Any, train: Optional[Any] = None, split: str = "all") -> Dict[str, Any]:
    """Section 4.2's held-out protocol (``eval recon``): per-vertex error of PCA, the linear start,
    phase 1 and ours on the same motions; ``models.<key>.{mean_mm, median_mm, box_mm, per_motion_mm,
    per_frame_mm, per_joint_mm, squared_m2}``."""
    return _motionspace.analysis_reconstruction(space, data, train, split)


def structure(space: "_motionspace.MotionSpace", data: Any, train: Optional[Any] = None, split: str = "all",
              neighbours: int = 5, folds: int = 5, seed: int = 0) -> Dict[str, Any]:
    """Section 4.3's structure (``eval structure``): silhouette and k-NN accuracy of every labelling
    in μ, μ/σ̄, PCA and raw χ, cross-validated by source and, for held-out motions, against the
    training split with its confusion in μ; ``labellings.<name>.<space>.{silhouette, knn5_accuracy,
    knn5_heldout_accuracy}``."""
    return _motionspace.analysis_structure(space, data, train, split, neighbours, folds, seed)
