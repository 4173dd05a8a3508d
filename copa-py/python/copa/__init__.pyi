from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str

class CopaError(Exception): ...
class GeometryError(CopaError, ValueError): ...
class CaptureError(CopaError, OSError): ...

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
