from pathlib import Path
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str

class CopaError(Exception): ...
class GeometryError(CopaError, ValueError): ...
class CaptureError(CopaError, OSError): ...
class PlanningError(CopaError): ...
class SceneError(PlanningError, ValueError): ...

def se3_exp(xi: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """exp of an SE(3) tangent (omega, v), shape (6,), as a 4x4 matrix."""

def se3_log(t: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """log of a 4x4 rigid transform as an SE(3) tangent (omega, v), shape (6,)."""

def so3_exp(omega: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """exp of a rotation vector, shape (3,), as a 3x3 rotation matrix."""

def depth_to_cloud(
    depth: npt.NDArray[np.float32],
    *,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    world_from_camera: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """H x W float32 depth (metres, NaN or 0 = none) to an H x W x 3 world-frame cloud (NaN = none)."""

def fit_plane_ransac(
    points: npt.NDArray[np.float64], *, threshold: float = 0.005, iterations: int = 1000, seed: int = 0
) -> tuple[npt.NDArray[np.float64], float, npt.NDArray[np.uint64]]:
    """Seeded RANSAC plane: (unit normal, d, inlier indices) with normal . p + d = 0."""

def model_part(
    mask: npt.NDArray[np.bool_],
    depth: npt.NDArray[np.float32],
    *,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    world_from_camera: npt.NDArray[np.float64],
    name: str = "part",
    aspect_threshold: float = 3.0,
    robot_base: npt.NDArray[np.float64] | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """CoPa part modelling: a dict with kind ("vector" or "surface"), point, direction, and tail/tip
    (vectors) or centre/inlier_fraction (surfaces), world frame, metres."""

def read_capture_folder(path: str | Path, frame: str | None = None) -> dict[str, Any]:
    """One frame of a capture folder: rgb, depth, fx, fy, cx, cy, world_from_camera, frame."""

def read_mask(path: str | Path) -> npt.NDArray[np.bool_]:
    """A mask image (non-zero = set) as an H x W bool array."""

JointVector = npt.NDArray[np.float64] | Sequence[float]

class PlanningScene:
    """A MoveIt planning scene around copa's Franka Panda (chain panda_link0 -> panda_hand, fingers
    open at 0.04 m), for collision checks and RRT-Connect. Joint vectors: 7 values in radians."""

    @staticmethod
    def from_file(path: str | Path) -> PlanningScene:
        """Reads MoveIt PlanningScene YAML; SceneError names the file, line and field."""

    @staticmethod
    def from_yaml(text: str, *, name: str = "<scene>") -> PlanningScene:
        """Parses MoveIt PlanningScene YAML text; ``name`` appears in error messages."""

    @property
    def dof(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def lower(self) -> npt.NDArray[np.float64]: ...
    @property
    def upper(self) -> npt.NDArray[np.float64]: ...
    @property
    def object_ids(self) -> list[str]: ...
    @property
    def resolution(self) -> float:
        """Motion resolution of motion_valid and plan (samples per radian)."""

    def is_valid(self, q: JointVector) -> bool:
        """Within the joint limits and free of collisions (fast and conservative)."""

    def motion_valid(self, a: JointVector, b: JointVector, *, resolution: float | None = None) -> bool:
        """The straight joint-space motion a -> b, tested every 1 / resolution radians."""

    def check(self, q: JointVector) -> dict[str, Any]:
        """valid, status ("valid", "outside_limits", "collision"), links, objects, contacts
        (first, second, kind) and message."""

    def plan(
        self,
        start: JointVector,
        goals: JointVector | npt.NDArray[np.float64] | Sequence[JointVector],
        *,
        seed: int = 0,
        range: float = 1.0,
        time_limit: float = 1.0,
        max_iterations: int = 100000,
        resolution: float | None = None,
        rate_hz: float = 100.0,
        velocity_scale: float = 1.0,
        acceleration_scale: float = 1.0,
    ) -> dict[str, Any]:
        """RRT-Connect, then shortcutting, time parameterisation and a final check at 64 samples
        per radian: status, solved, message, path (N, 7), raw_path, iterations, nodes,
        goal_index, planning_time, simplify_time (s), length_before, length_after (rad),
        contacts, trajectory (times, positions, velocities, accelerations) or None."""

Checker = PlanningScene
