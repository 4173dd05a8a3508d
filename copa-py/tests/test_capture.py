"""Camera frames, observations and copa's ROS 2 MCAP capture from Python: validation, the shipped
capture, and a write -> open round trip with two cameras and a joint state."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import copa

ROOT = Path(__file__).resolve().parents[2]
CAPTURE = ROOT / "fixtures" / "captures" / "tabletop"

K = np.array([[500.0, 0.0, 32.0], [0.0, 510.0, 24.0], [0.0, 0.0, 1.0]])


def pose(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    t = np.eye(4)
    # Looking down: optical z along world -z.
    t[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
    t[:3, 3] = [x, y, z]
    return t


def frame(name: str, seed: int, **kw) -> copa.CameraFrame:
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, size=(48, 64, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 1.5, size=(48, 64)).astype(np.float32)
    depth[0, :5] = np.nan
    depth[1, :3] = 0.0
    return copa.CameraFrame(name, rgb, depth, K, pose(0.4, 0.1 * seed, 1.0, 0.3 * seed), **kw)


def test_a_frame_keeps_its_arrays_read_only() -> None:
    f = frame("front", 1, stamp_ns=42)
    assert (f.name, f.width, f.height, f.stamp_ns) == ("front", 64, 48, 42)
    assert f.rgb.shape == (48, 64, 3) and f.rgb.dtype == np.uint8
    assert f.depth.shape == (48, 64) and f.depth.dtype == np.float32
    np.testing.assert_array_equal(f.K, K)
    np.testing.assert_allclose(f.world_from_camera, pose(0.4, 0.1, 1.0, 0.3), atol=1e-12)
    with pytest.raises(ValueError):
        f.rgb[0, 0, 0] = 1
    with pytest.raises(ValueError):
        f.world_from_camera[0, 3] = 1.0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"rgb": np.zeros((48, 64), dtype=np.uint8)}, "rgb"),
        ({"rgb": np.zeros((48, 64, 3), dtype=np.float32)}, "uint8"),
        ({"depth": np.zeros((47, 64), dtype=np.float32)}, "depth"),
        ({"depth": -np.ones((48, 64), dtype=np.float32)}, "not a distance"),
        ({"K": np.eye(2)}, "K"),
        ({"K": np.array([[500.0, 1.0, 32.0], [0.0, 500.0, 24.0], [0.0, 0.0, 1.0]])}, "skew"),
        ({"K": np.array([[-5.0, 0.0, 32.0], [0.0, 500.0, 24.0], [0.0, 0.0, 1.0]])}, "K"),
        ({"K": np.array([[500.0, 0.0, 32.0], [0.0, 500.0, 24.0], [0.0, 0.1, 1.0]])}, "last row"),
        ({"world_from_camera": np.full((4, 4), np.nan)}, "non-finite"),
        ({"world_from_camera": np.diag([2.0, 1.0, 1.0, 1.0])}, "rotation"),
        ({"name": ""}, "name"),
    ],
)
def test_invalid_frames_name_the_argument(change: dict, message: str) -> None:
    args = {
        "name": "front",
        "rgb": np.zeros((48, 64, 3), dtype=np.uint8),
        "depth": np.ones((48, 64), dtype=np.float32),
        "K": K,
        "world_from_camera": np.eye(4),
    }
    args.update(change)
    with pytest.raises(copa.GeometryError, match=message) as e:
        copa.CameraFrame(args["name"], args["rgb"], args["depth"], args["K"], args["world_from_camera"])
    assert isinstance(e.value, ValueError) and isinstance(e.value, copa.CopaError)


def test_depth_in_float64_is_converted() -> None:
    f = copa.CameraFrame("c", np.zeros((4, 5, 3), np.uint8), np.full((4, 5), 0.75), K, np.eye(4))
    assert f.depth.dtype == np.float32 and float(f.depth[2, 3]) == 0.75


def test_the_shipped_capture_opens() -> None:
    obs = copa.open_capture(str(CAPTURE))
    assert obs.world_frame == "world" and obs.joint_state is None
    (cam,) = obs.cameras
    legacy = copa.read_capture_folder(CAPTURE)
    np.testing.assert_array_equal(cam.rgb, legacy["rgb"])
    np.testing.assert_array_equal(np.nan_to_num(cam.depth), np.nan_to_num(legacy["depth"]))
    np.testing.assert_allclose(cam.world_from_camera, legacy["world_from_camera"], atol=1e-12)
    assert cam.K[0, 0] == legacy["fx"] and cam.K[1, 2] == legacy["cy"]


def test_write_then_open_round_trips(tmp_path: Path) -> None:
    front, side = frame("front", 1), frame("side", 2)
    joints = {f"panda_joint{i}": 0.1 * i for i in range(1, 8)}
    path = tmp_path / "capture.mcap"
    copa.write_capture(str(path), [front, side], joint_state=joints, stamp_ns=1_000_000_000)

    obs = copa.open_capture(str(path), world_frame="world")
    assert obs.world_frame == "world"
    by_name = {c.name: c for c in obs.cameras}
    assert sorted(by_name) == ["front", "side"]
    for orig in (front, side):
        got = by_name[orig.name]
        np.testing.assert_array_equal(got.rgb, orig.rgb)
        # NaN and 0 both mean "no reading"; every reading is exact.
        np.testing.assert_array_equal(np.nan_to_num(got.depth), np.nan_to_num(orig.depth))
        np.testing.assert_allclose(got.K, orig.K, atol=1e-12)
        np.testing.assert_allclose(got.world_from_camera, orig.world_from_camera, atol=1e-9)
    assert obs.joint_state == pytest.approx(joints)
    assert obs.stamp_ns == 1_000_000_000


def test_an_observation_from_frames_runs_like_a_capture() -> None:
    cam = copa.open_capture(str(CAPTURE)).cameras[0]
    obs = copa.Observation([cam], {"panda_joint1": 0.5})
    assert obs.cameras[0].name == cam.name and obs.joint_state == {"panda_joint1": 0.5}
    with pytest.raises(copa.CaptureError):
        copa.Observation(["not a frame"])


def test_bad_writes_and_reads_are_capture_errors(tmp_path: Path) -> None:
    with pytest.raises(copa.CaptureError, match="twice"):
        copa.write_capture(str(tmp_path / "a.mcap"), [frame("front", 1), frame("front", 2)])
    with pytest.raises(copa.CaptureError, match="letters"):
        copa.write_capture(str(tmp_path / "b.mcap"), [frame("front camera", 1)])
    with pytest.raises(copa.CaptureError, match="finite"):
        copa.write_capture(str(tmp_path / "c.mcap"), [frame("front", 1)], joint_state={"j": float("nan")})
    bad = tmp_path / "broken.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
    with pytest.raises(copa.CaptureError, match="broken.mcap") as e:
        copa.open_capture(str(bad))
    assert isinstance(e.value, OSError)
    with pytest.raises(copa.CaptureError, match="frame"):
        copa.open_capture(str(CAPTURE), frame=5)
