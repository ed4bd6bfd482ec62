"""motionspace: a structured latent space of 4D human body motion (Marsot et al., 3DV 2022).

Tensors are torch tensors (float32, metres, Y up), shared with the C++ library without copies::

    import motionspace as ms
    space = ms.MotionSpace.load("runs/demo")
    motion = space.sample(4)                      # theta [4,N,24,6], gamma [4,N,3], tau [4,N], betas, z
    vertices = space.meshes(motion)               # [4,N,V,3]
    body = ms.BodyModel.load("procedural")
    v, j = body.forward(betas, poses, trans)      # poses [B,72] axis-angle, differentiable

See docs/api.md.
"""
import torch  # noqa: F401  (loads LibTorch and its Python bindings before the extension)

from ._motionspace import (  # noqa: F401
    BodyModel,
    MotionSpace,
    __version__,
    anchor_dataset,
    extract_cycles,
    generation_score,
    import_amass,
    import_bvh,
    load_dataset,
    options,
    save_dataset,
    synthesize_locomotion,
    train,
    write_motions,
)
from . import analysis  # noqa: E402,F401  (motionspace.analysis.reconstruction, .structure)

__all__ = [
    "BodyModel",
    "analysis",
    "MotionSpace",
    "anchor_dataset",
    "extract_cycles",
    "import_amass",
    "import_bvh",
    "load_dataset",
    "save_dataset",
    "synthesize_locomotion",
    "train",
    "write_motions",
]
