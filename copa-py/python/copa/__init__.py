"""copa: language-guided robot manipulation from RGB-D captures (CoPa).

The Python face of copa's Rust crates. Conventions: SI units (metres, radians), the world frame is the
robot base frame with z up, cameras use the optical frame (x right, y down, z forward), poses are 4x4
homogeneous matrices named by the frames they map (``world_from_camera``), and SE(3) tangent vectors
are ordered (omega, v).

Errors raised by copa are subclasses of :class:`CopaError`; geometry errors are also ``ValueError``.
"""

from __future__ import annotations

from copa import _native
from copa._native import (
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

__all__ = [
    "CaptureError",
    "CopaError",
    "GeometryError",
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
