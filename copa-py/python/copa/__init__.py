"""copa: language-guided robot manipulation from RGB-D captures (CoPa).

The Python face of copa's Rust crates. Conventions: SI units (metres, radians), the world frame is the
robot base frame with z up, cameras use the optical frame (x right, y down, z forward), poses are 4x4
homogeneous matrices named by the frames they map (``world_from_camera``), and SE(3) tangent vectors
are ordered (omega, v).

Errors raised by copa are subclasses of :class:`CopaError`; geometry errors are also ``ValueError``.

Motion planning: :class:`PlanningScene` (also available as ``Checker``) loads a MoveIt
PlanningScene YAML file or text around copa's Franka Panda and answers ``is_valid(q)``,
``motion_valid(a, b)``, ``check(q)`` (the links and objects in contact) and
``plan(start, goals, seed=..., range=..., time_limit=...)`` (RRT-Connect, shortcutting, time
parameterisation and a final check at 64 samples per radian). Joint vectors are the 7 arm joints
in radians. Planner errors are :class:`PlanningError`; unreadable or malformed YAML is
:class:`SceneError`, which is also a ``ValueError``.
"""

from __future__ import annotations

from copa import _native
from copa._native import (
    PlanningError,
    PlanningScene,
    SceneError,
    __version__,
    depth_to_cloud,
    fit_plane_ransac,
    model_part,
    read_capture_folder,
    read_mask,
    se3_exp,
    se3_log,
    so3_exp,
)

CopaError = _native.CopaError


class GeometryError(_native.GeometryError, ValueError):
    """A geometric computation got unusable input (shapes, non-finite values, too few points)."""


class CaptureError(_native.CaptureError, OSError):
    """A capture file or folder could not be read; the message names the file and field."""


def _translate(func):
    import functools

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except _native.GeometryError as e:
            raise GeometryError(str(e)) from None
        except _native.CaptureError as e:
            raise CaptureError(str(e)) from None

    return wrapper


se3_exp = _translate(se3_exp)
se3_log = _translate(se3_log)
so3_exp = _translate(so3_exp)
depth_to_cloud = _translate(depth_to_cloud)
fit_plane_ransac = _translate(fit_plane_ransac)
model_part = _translate(model_part)
read_capture_folder = _translate(read_capture_folder)
read_mask = _translate(read_mask)

Checker = PlanningScene
"""The collision checker and planner of a scene: another name for :class:`PlanningScene`."""

__all__ = [
    "CaptureError",
    "Checker",
    "CopaError",
    "GeometryError",
    "PlanningError",
    "PlanningScene",
    "SceneError",
    "__version__",
    "depth_to_cloud",
    "fit_plane_ransac",
    "model_part",
    "read_capture_folder",
    "read_mask",
    "se3_exp",
    "se3_log",
    "so3_exp",
]
