"""The MuJoCo harness's worlds: the Panda built from copa's URDF, the ten task scenes, the cameras,
and the success tests."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
os.environ.setdefault("COPA_ROBOT_DIR", str(ROOT / "fixtures" / "robots" / "panda"))
os.environ.setdefault("MUJOCO_GL", "egl")

mujoco = pytest.importorskip("mujoco")

from copa.sim import TASKS, World, default_cameras, load, mjcf, parse_urdf, variation  # noqa: E402
from copa.sim.world import READY  # noqa: E402

URDF = ROOT / "fixtures" / "robots" / "panda" / "panda.urdf"
SMALL = default_cameras(160, 120)


def random_q(rng: np.random.Generator, urdf) -> np.ndarray:
    lo = np.array([urdf.joint(f"panda_joint{i}").lower for i in range(1, 8)])
    hi = np.array([urdf.joint(f"panda_joint{i}").upper for i in range(1, 8)])
    return rng.uniform(lo, hi)


def test_mujoco_tcp_matches_urdf_kinematics():
    urdf = parse_urdf(URDF)
    world = World(mjcf("", SMALL), SMALL)
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = random_q(rng, urdf)
        world.data.qpos[world.arm_qpos] = q
        mujoco.mj_forward(world.model, world.data)
        np.testing.assert_allclose(world.tcp(), urdf.fk(q), atol=1e-6)
    # The URDF's own numbers: at zero the TCP sits 0.088 m forward, 0.333 + 0.316 + 0.384 - 0.107 - 0.1034 m up.
    np.testing.assert_allclose(urdf.fk(np.zeros(7))[:3, 3], [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107 - 0.1034], atol=1e-9)


def test_mujoco_tcp_matches_copa_robot_when_bound():
    import copa

    if not hasattr(copa, "Robot"):
        print("SKIP test_mujoco_tcp_matches_copa_robot_when_bound: copa.Robot is not in this build")
        pytest.skip("copa.Robot is not in this build")
    robot = copa.Robot.panda()
    urdf = parse_urdf(URDF)
    world = World(mjcf("", SMALL), SMALL)
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = random_q(rng, urdf)
        world.data.qpos[world.arm_qpos] = q
        mujoco.mj_forward(world.model, world.data)
        np.testing.assert_allclose(world.tcp(), robot.fk(q), atol=1e-6)


def test_position_control_holds_and_tracks():
    world = World(mjcf("", SMALL), SMALL)
    world.reset(READY)
    world.hold(0.5)
    assert np.max(np.abs(world.joints() - READY)) < 1e-3
    goal = READY + np.array([0.3, 0.2, -0.2, 0.3, 0.2, -0.2, 0.3])
    times = np.linspace(0.0, 1.5, 16)
    path = READY + np.outer(times / times[-1], goal - READY)
    world.follow(times, path, settle=0.5)
    assert np.max(np.abs(world.joints() - goal)) < 5e-3
    # A fast move (about 2 rad/s on the wrist) is tracked without lagging behind: the reference
    # velocity is fed forward.
    back = np.linspace(0.0, 0.3, 31)
    fast = goal + np.outer(back / back[-1], READY - goal) * np.array([1, 1, 1, 1, 1, 1, 2])
    worst = world.follow(back, fast, settle=0.2)
    assert worst < 0.03, f"lagged {worst:.3f} rad behind a fast move"
    # The fingers follow their command together (the URDF's mimic joint).
    world.set_gripper(0.01, 0.8)
    fingers = world.data.qpos[world.finger_qpos]
    assert abs(fingers[0] - 0.01) < 2e-3 and abs(fingers[1] - fingers[0]) < 1e-3
    assert world.warnings() == {}


@pytest.mark.parametrize("task", list(TASKS))
def test_scene_loads_steps_and_renders(task):
    scene = load(task, 0, cameras=SMALL)
    world, var = scene.world, scene.variation
    world.step(200)
    assert world.warnings() == {}, f"{task}: MuJoCo warnings {world.warnings()}"
    assert np.all(np.isfinite(world.data.qpos))
    for name, spec in world.cameras.items():
        rgb, depth, ids = world.render(name)
        assert rgb.shape == (spec.height, spec.width, 3) and rgb.dtype == np.uint8
        assert depth.shape == (spec.height, spec.width) and depth.dtype == np.float32
        assert ids.shape == depth.shape
        seen = np.isfinite(depth)
        assert seen.mean() > 0.5, f"{task}/{name}: only {seen.mean():.0%} of pixels have depth"
        assert np.all((depth[seen] > 0.2) & (depth[seen] < 3.0))
        assert np.all(ids[seen] >= 0) and np.all(ids[~seen] < 0)
        assert rgb.std() > 5
    rgb, depth, ids = world.render("front")
    parts = world.part_masks(ids)
    # The part to grasp and the scene's target parts are in view of the pipeline's camera.
    assert var.grasp_part in parts, f"{task}: {var.grasp_part} not visible in {sorted(parts)}"
    for p in var.task_parts:
        assert p in parts, f"{task}: {p} not visible in {sorted(parts)}"
    scene.close()


@pytest.mark.parametrize("task, body, joint, travel", [("hammer", "nail", "nail_slide", -0.005), ("button", "button_cap", "button_press", -0.006)])
def test_mounted_parts_give_way_when_pushed(task, body, joint, travel):
    # The nail and the button's cap sit on their block and base; pushed down hard enough they
    # move (their mount does not hold them up).
    scene = load(task, 0, cameras=SMALL)
    world = scene.world
    world.hold(0.2)
    assert world.joint_value(joint) > travel
    b = world.model.body(body).id
    world.data.xfrc_applied[b, 2] = -60.0
    world.hold(0.5)
    assert world.joint_value(joint) <= travel, f"{task}: {joint} at {world.joint_value(joint):.4f} under 60 N"
    scene.close()


@pytest.mark.parametrize("task", list(TASKS))
def test_success_test_false_at_start_true_when_scripted(task):
    scene = load(task, 1, cameras=SMALL)
    world, var = scene.world, scene.variation
    assert not var.success(world, var), f"{task}: success at the initial state"
    var.scripted(world, var)
    assert var.success(world, var), f"{task}: no success at the scripted state"
    scene.close()


def _cloud(depth: np.ndarray, K: np.ndarray, world_from_camera: np.ndarray) -> np.ndarray:
    v, u = np.indices(depth.shape)
    z = depth
    x = (u - K[0, 2]) / K[0, 0] * z
    y = (v - K[1, 2]) / K[1, 1] * z
    p = np.stack([x, y, z], axis=-1)
    return p @ world_from_camera[:3, :3].T + world_from_camera[:3, 3]


def test_depth_is_metric_along_the_optical_axis_and_segmentation_names_parts():
    scene = load("hammer", 0)  # the pipeline's full 640x480 view
    world = scene.world
    spec = world.cameras["front"]
    rgb, depth, ids = world.render("front")
    pts = _cloud(depth, spec.K, spec.world_from_camera)
    parts = world.part_masks(ids)
    table = parts["table"] & np.isfinite(depth)
    # The table top is the plane z = 0: its back-projected pixels lie on it to a millimetre.
    assert np.abs(pts[table][:, 2]).max() < 2e-3
    # The nail stands in its block: its pixels are between the block top and the nail head.
    nail = pts[parts["nail"]]
    assert nail[:, 2].min() > 0.035 and nail[:, 2].max() < 0.11
    bx, by = scene.variation.truth["block"]
    assert np.abs(nail[:, 0] - bx).max() < 0.012 and np.abs(nail[:, 1] - by).max() < 0.012
    # The robot's pixels are its own.
    arm = world.robot_mask(ids)
    assert not (arm & table).any()
    scene.close()


def test_variations_differ_and_repeat():
    a, b, a2 = variation("spoon", 2), variation("spoon", 3), variation("spoon", 2)
    assert a.objects_xml() == a2.objects_xml() and a.constraints == a2.constraints
    assert a.objects_xml() != b.objects_xml()
    with pytest.raises(KeyError, match="unknown task"):
        variation("juggle", 0)


def test_render_command_writes_both_views(tmp_path):
    from copa.sim.__main__ import main

    out = tmp_path / "view.png"
    assert main(["render", "drawer", "4", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["render", "juggle", "0", str(out)]) == 2


def test_captures_are_copa_mcap_with_both_cameras(tmp_path):
    import copa

    if not hasattr(copa, "write_capture"):
        print("SKIP test_captures_are_copa_mcap_with_both_cameras: copa.write_capture is not in this build")
        pytest.skip("copa.write_capture is not in this build")
    from copa.sim import frame

    scene = load("glasses", 5)
    world = scene.world
    frames = [frame(world, c)[0] for c in world.cameras]
    path = tmp_path / "o0.mcap"
    copa.write_capture(str(path), frames, joint_state=world.joint_state())
    obs = copa.open_capture(str(path))
    assert sorted(c.name for c in obs.cameras) == ["back", "front"]
    front = next(c for c in obs.cameras if c.name == "front")
    np.testing.assert_array_equal(front.rgb, frames[0].rgb)
    np.testing.assert_allclose(front.world_from_camera, world.cameras["front"].world_from_camera, atol=1e-9)
    np.testing.assert_allclose(front.K, world.cameras["front"].K)
    assert abs(obs.joint_state["panda_joint4"] - READY[3]) < 1e-3
    scene.close()
