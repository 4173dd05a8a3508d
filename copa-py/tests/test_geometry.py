"""The copa Python package on the shipped example capture and on bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import copa

ROOT = Path(__file__).resolve().parents[2]
CAPTURE = ROOT / "fixtures" / "captures" / "tabletop"


def test_se3_round_trip_and_known_rotation():
    xi = np.array([0.1, -0.2, 0.3, 0.5, 0.0, -0.1])
    t = copa.se3_exp(xi)
    assert t.shape == (4, 4)
    np.testing.assert_allclose(t[:3, :3].T @ t[:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(copa.se3_log(t), xi, atol=1e-12)
    r = copa.so3_exp(np.array([0.0, 0.0, math.pi / 2]))
    np.testing.assert_allclose(r @ np.array([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-12)


def test_model_parts_of_the_example_capture():
    f = copa.read_capture_folder(CAPTURE)
    assert f["rgb"].shape == (480, 640, 3) and f["rgb"].dtype == np.uint8
    assert f["depth"].dtype == np.float32
    cam = {k: f[k] for k in ("fx", "fy", "cx", "cy")}
    handle = copa.read_mask(CAPTURE / "masks" / "hammer_handle.png")
    part = copa.model_part(
        handle, f["depth"], world_from_camera=f["world_from_camera"], name="handle", **cam
    )
    assert part["kind"] == "vector"
    axis = np.array([math.cos(0.5), math.sin(0.5), 0.0])
    angle = math.degrees(math.acos(min(1.0, abs(float(np.dot(part["direction"], axis))))))
    assert angle < 2.0
    book = copa.model_part(
        copa.read_mask(CAPTURE / "masks" / "book.png"),
        f["depth"],
        world_from_camera=f["world_from_camera"],
        **cam,
    )
    assert book["kind"] == "surface"
    assert abs(book["centre"][2] - 0.03) < 0.003

    cloud = copa.depth_to_cloud(f["depth"], world_from_camera=f["world_from_camera"], **cam)
    pts = cloud.reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    normal, d, inliers = copa.fit_plane_ransac(pts, threshold=0.0075, seed=3)
    assert abs(abs(normal[2]) - 1.0) < 1e-3
    assert abs(d) < 0.002
    assert len(inliers) > 0.8 * len(pts)


def test_errors_are_typed_and_name_the_problem():
    with pytest.raises(copa.CaptureError, match="camera.json"):
        copa.read_capture_folder(ROOT / "no-such-capture")
    with pytest.raises(copa.GeometryError, match=r"\(6,\)"):
        copa.se3_exp(np.zeros(5))
    assert issubclass(copa.GeometryError, ValueError)
    assert issubclass(copa.GeometryError, copa.CopaError)
    f = copa.read_capture_folder(CAPTURE)
    empty = np.zeros((480, 640), dtype=bool)
    with pytest.raises(ValueError, match="empty mug"):
        copa.model_part(
            empty,
            f["depth"],
            fx=f["fx"],
            fy=f["fy"],
            cx=f["cx"],
            cy=f["cy"],
            world_from_camera=f["world_from_camera"],
            name="empty mug",
        )
    bad_pose = np.eye(4)
    bad_pose[0, 0] = 2.0
    with pytest.raises(copa.GeometryError, match="not a rotation"):
        copa.depth_to_cloud(f["depth"], fx=1.0, fy=1.0, cx=0.0, cy=0.0, world_from_camera=bad_pose)
