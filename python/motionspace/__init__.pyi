"""Type stubs of motionspace (shapes: B batch, S motions, N anchors, J joints, V vertices, NB betas, Z latent)."""
from os import PathLike
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import torch

from . import analysis as analysis

__version__: str

Device = Union[str, torch.device]
Dataset = Dict[str, Any]
"""A dataset dict: the npz entries of motion_dataset.h (tensors, lists of str, 'format')."""
Motion = Dict[str, torch.Tensor]
"""theta [S,N,J,6], gamma [S,N,3], tau [S,N], betas [S,NB] (and z [S,Z] where sampled)."""
PathOrDataset = Union[str, PathLike, Dataset]

class BodyModel:
    """A parametric body (SMPL-family or procedural), evaluated by linear blend skinning."""
    @staticmethod
    def load(spec: str, device: Device = "cpu") -> "BodyModel":
        """'procedural' or 'smpl:PATH.npz'. OSError for a missing file, ValueError for a malformed one."""
    def forward(self, betas: torch.Tensor, poses: torch.Tensor, trans: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """betas [B,k<=NB], poses [B,3J] axis-angle (SMPL order; [B,72] for larger models), trans [B,3] → (vertices [B,V,3], joints [B,J,3]). Differentiable."""
    def __call__(self, betas: torch.Tensor, poses: torch.Tensor, trans: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]: ...
    def to(self, device: Optional[Device] = None, dtype: Optional[torch.dtype] = None) -> "BodyModel":
        """In place; floating buffers take `dtype`, faces stay int64."""
    @property
    def faces(self) -> torch.Tensor:
        """[F,3] int64"""
    @property
    def num_vertices(self) -> int: ...
    @property
    def num_joints(self) -> int: ...
    @property
    def num_betas(self) -> int: ...
    @property
    def parents(self) -> List[int]:
        """[J], -1 for the root"""
    @property
    def joint_names(self) -> List[str]: ...
    @property
    def kind(self) -> str: ...
    @property
    def device(self) -> torch.device: ...

class MotionSpace:
    """A trained run with its body."""
    @staticmethod
    def load(run: str, which: str = "best", device: Device = "cpu") -> "MotionSpace": ...
    @property
    def latent_dim(self) -> int: ...
    @property
    def num_anchors(self) -> int: ...
    @property
    def body(self) -> BodyModel: ...
    @property
    def config(self) -> Dict[str, Any]: ...
    def encode(self, data: Union[PathOrDataset, torch.Tensor], gamma: Optional[torch.Tensor] = None,
               tau: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, torch.Tensor]:
        """(mu [S,Z], sigma [S,Z]) of a dataset, or of theta [S,N,J,6], gamma [S,N,3], tau [S,N]."""
    def decode(self, z: torch.Tensor, betas: Optional[torch.Tensor] = None, out: Optional[str] = None) -> Motion:
        """z [S,Z], betas None | [NB] | [S,k] → motion dict. Differentiable."""
    def sample(self, count: int = 8, betas: Optional[torch.Tensor] = None, seed: int = 0, out: Optional[str] = None,
               prior: str = "fitted", plant_feet: bool = False) -> Motion:
        """z from the run's fitted prior ("fitted": new runs sample their aggregate posterior), one training motion's posterior with its body ("posterior"), the Gaussian mixture over the training mu ("mixture") or N(0, I) ("standard"); with `out`, also written (npz + glb per motion; paths in "files")."""
    def plant_feet(self, motion: Motion, floor_y: Optional[float] = None) -> Motion:
        """The motion with its root (gamma) and legs' rotations re-fitted so stance feet neither slide nor float (docs/plausibility.md)."""
    def interpolate(self, data: PathOrDataset, source: Union[int, str], target: Union[int, str], steps: int = 7,
                    out: Optional[str] = None) -> Motion:
        """Motion dict of `steps` motions and k [steps]."""
    def meshes(self, motion: Motion, betas: Optional[torch.Tensor] = None) -> torch.Tensor:
        """[S,N,V,3]"""
    def plausibility(self, motion: Motion, betas: Optional[torch.Tensor] = None, floor_y: Optional[float] = None,
                     fps: float = 30.0) -> Dict[str, Any]:
        """{"playback": {measure: [S]}, "anchors": {measure: [S]}, "floor_y": float} (docs/plausibility.md)."""
    def encode_sequence(self, recording: Union[PathOrDataset, Dict[str, Any]], motion: int = 0, threshold: float = 0.8,
                        partial_iterations: int = 150, cut: str = "best", space_templates: int = 12) -> Dict[str, Any]:
        """A whole recording as consecutive latent cycles: the SEQ dict z [C,Z], betas, boundaries [C+1], offsets [C,3], kind [C], labels, fps (docs/long-motions.md)."""
    def decode_sequence(self, sequence: Union[str, Dict[str, Any]], blend: float = 0.3, plant_feet: bool = False,
                        out: Optional[str] = None, plant_boundaries: bool = True) -> Dict[str, Any]:
        """One continuous motion of a SEQ dict or path: poses [T,24,3], trans [T,3], betas, fps (plant_feet: as --plant-feet; plant_boundaries=False: as --no-plant-boundaries)."""
    def generate(self, plan: str, data: Optional[PathOrDataset] = None, transition_cycles: int = 1, fps: float = 30.0, seed: int = 0,
                 betas: Optional[torch.Tensor] = None, blend: float = 0.3, plant_feet: bool = False,
                 out: Optional[str] = None, plant_boundaries: bool = True) -> Dict[str, Any]:
        """{"sequence": SEQ dict, "motion": poses/trans/betas/fps} of a plan "walk:3,walk-turn-left:1,run:4"."""
    def complete_sequence(self, scans: Optional[Union[str, PathLike, Sequence[Union[torch.Tensor, str, PathLike]]]] = None,
                          markers: Optional[Union[torch.Tensor, str, PathLike]] = None,
                          marker_vertices: Optional[torch.Tensor] = None,
                          times: Optional[Union[Sequence[float], str, PathLike]] = None, train_data: Optional[PathOrDataset] = None,
                          candidates: int = 32, iterations: int = 500, continuity_weight: float = 0.001, blend: float = 0.3,
                          out: Optional[str] = None) -> Dict[str, Any]:
        """A recording of many cycles (markers and/or scans at evenly spaced times) completed as one latent sequence:
        {"sequence", "motion", "frame_fit", "residual_mm", "data_loss", "continuity", "seconds", "report"} (docs/long-motions.md)."""
    def sequence_continuity(self, motion: Dict[str, Any], boundaries: torch.Tensor, window: float = 0.3,
                            unblended: Optional[Dict[str, Any]] = None) -> Dict[str, float]:
        """Boundary against within-cycle jumps of joint velocity, acceleration and root velocity; skating around boundaries (and the cycles' own there, given the decode with blend=0.0, plant_feet=False, plant_boundaries=False)."""
    def sequence_error(self, recording: Union[PathOrDataset, Dict[str, Any]], sequence: Union[str, Dict[str, Any]],
                       decoded: Dict[str, Any], motion: int = 0) -> Dict[str, float]:
        """{"whole_mm", "per_cycle_mm", "ratio", "frames"}: a decoded sequence against its recording."""
    @property
    def prior(self) -> str:
        """What sample() draws z from."""
    def write(self, out: str, motion: Motion, betas: Optional[torch.Tensor] = None, prefix: str = "motion",
              glb: bool = True, meshes: str = "", fps: float = 30.0, bvh: bool = False, bvh_unit: str = "m") -> List[str]: ...
    def complete(self, scans: Optional[Union[str, PathLike, Sequence[Union[torch.Tensor, str, PathLike]]]] = None,
                 markers: Optional[Union[torch.Tensor, str, PathLike]] = None,
                 marker_vertices: Optional[torch.Tensor] = None, frames: Optional[Sequence[int]] = None,
                 times: Optional[Union[Sequence[float], str, PathLike]] = None, train_data: Optional[PathOrDataset] = None,
                 candidates: int = 32,
                 callback: Optional[Callable[[Dict[str, Any]], Optional[bool]]] = None,
                 out: Optional[str] = None, *,
                 # The fields of CompletionOptions (options("completion"); generated by option_stub("completion")):
                 optimizer: str = "lbfgs", iterations: int = 400, lr: float = 0.1, lr_final: float = 1.0,
                 restarts: int = 0, restart_std: float = 0.7, rigid: bool = True, fit_betas: bool = True,
                 adaptive_weights: bool = True, prior_z: float = 0.0001, prior_beta: float = 0.0001, seed: int = 0,
                 observed_start: bool = False, observed_start_iterations: int = 50, observed_start_points: int = 500,
                 coverage_weighted: bool = True, coarse_points: int = 1000, coarse_frames: int = 20,
                 coarse_fraction: float = 0.8, tolerance: float = 0.0,
                 ) -> Dict[str, Any]:
        """The CLI's `complete` options. scans: [P_f,3] per frame or files; markers [F,K,3] or a file; times [F] s or a file. Returns a motion dict with z, vertices [N,V,3], residual_mm, loss, seconds, report."""

def generation_score(train: Motion, real: Motion, samples: Motion, feature_dims: int = 32, neighbours: int = 3) -> Dict[str, Any]:
    """fid, reference_fid, precision, recall, diversity, data_diversity, and (p10, p50, p90) distributions (docs/plausibility.md)."""
def options(set: str) -> List[Dict[str, Any]]:
    """The fields of an option set ("completion", "train"): name, keyword, flag, type, default, min, max, range, choices, help."""
def load_dataset(path: Union[str, PathLike]) -> Dataset: ...
def save_dataset(path: Union[str, PathLike], data: Dataset) -> None: ...
def import_bvh(files: Union[str, PathLike, Sequence[Union[str, PathLike]]], body: Union[str, BodyModel] = "procedural",
               scale: float = 0.0, up: str = "y", fps: float = 0.0, iterations: int = 150, fit_betas: bool = True,
               map: str = "") -> Dataset: ...
def import_amass(files: Union[str, PathLike, Sequence[Union[str, PathLike]]], body: Union[str, BodyModel] = "procedural",
                 fps: float = 0.0, up: str = "auto") -> Dataset: ...
def extract_cycles(raw: PathOrDataset, body: Union[str, BodyModel] = "procedural", anchors: int = 100, threshold: float = 0.8,
                   min_duration: float = 0.3, max_duration: float = 3.0) -> Dataset: ...
def anchor_dataset(raw: PathOrDataset, body: Union[str, BodyModel] = "procedural", anchors: int = 100) -> Dataset: ...
def synthesize_locomotion(count: int = 200, seed: int = 0, cycles: int = 1, body: Union[str, BodyModel] = "procedural") -> Dataset: ...
def train(config: Optional[Dict[str, Any]], data: PathOrDataset, out: str,
          callback: Optional[Callable[[Dict[str, Any]], Optional[bool]]] = None, resume: bool = False,
          device: Device = "cpu") -> Dict[str, Any]: ...
def write_motions(out: str, motion: Motion, body: Union[str, BodyModel] = "procedural", betas: Optional[torch.Tensor] = None,
                  prefix: str = "motion", glb: bool = True, meshes: str = "", fps: float = 30.0, bvh: bool = False,
                  bvh_unit: str = "m") -> List[str]: ...
