"""The planner bindings on small scenes written here: collision checks, plans and errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import copa

READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
# The hand hangs at (0.307, 0, 0.59) at READY, fingers pointing down to about z = 0.48; turning
# joint 1 by +-1.2 rad swings it around the base at that height.
LEFT = READY + np.array([-1.2, 0, 0, 0, 0, 0, 0])
RIGHT = READY + np.array([1.2, 0, 0, 0, 0, 0, 0])

FLOOR = """
    - id: floor
      primitives: [{type: box, dimensions: [2.0, 2.0, 0.02]}]
      primitive_poses: [{position: [0.0, 0.0, -0.02], orientation: [0, 0, 0, 1]}]
"""


def scene_text(*objects: str) -> str:
    return "world:\n  collision_objects:\n" + FLOOR + "".join(objects)


def block(name: str, centre, size) -> str:
    return f"""
    - id: {name}
      primitives: [{{type: box, dimensions: [{size[0]}, {size[1]}, {size[2]}]}}]
      primitive_poses: [{{position: [{centre[0]}, {centre[1]}, {centre[2]}], orientation: [0, 0, 0, 1]}}]
"""


# A post in the way of the hand's swing: its top (z = 0.53) is above the fingertips.
POST = block("post", (0.307, 0.0, 0.43), (0.08, 0.08, 0.2))


def test_free_and_colliding_configurations():
    free = copa.PlanningScene.from_yaml(scene_text())
    assert free.dof == 7
    assert free.joint_names[0] == "panda_joint1" and free.joint_names[-1] == "panda_joint7"
    assert free.object_ids == ["floor"]
    assert free.is_valid(READY)
    assert free.is_valid(list(READY))  # any sequence of numbers works
    assert free.check(READY) == {
        "valid": True,
        "message": "valid",
        "status": "valid",
        "contacts": [],
        "links": [],
        "objects": [],
    }

    blocked = copa.PlanningScene.from_yaml(scene_text(POST))
    assert blocked.is_valid(LEFT) and blocked.is_valid(RIGHT)
    assert not blocked.is_valid(READY)
    report = blocked.check(READY)
    assert report["status"] == "collision" and not report["valid"]
    assert report["objects"] == ["post"]
    assert set(report["links"]) & {"panda_hand", "panda_leftfinger", "panda_rightfinger"}
    assert all(c["kind"] == "world" and c["second"] == "post" for c in report["contacts"])
    # The straight swing passes through the post; the free scene lets it through.
    assert not blocked.motion_valid(LEFT, RIGHT)
    assert free.motion_valid(LEFT, RIGHT)


def test_limits_are_part_of_validity():
    scene = copa.PlanningScene.from_yaml(scene_text())
    q = READY.copy()
    q[3] = 0.5  # joint 4 must stay below -0.07
    assert not scene.is_valid(q)
    report = scene.check(q)
    assert report["status"] == "outside_limits"
    assert report["joint"] == "panda_joint4" and report["value"] == 0.5
    assert report["upper"] < 0.0
    assert np.all(scene.lower < scene.upper) and scene.lower.shape == (7,)


def test_plan_goes_around_the_post_and_every_motion_is_valid():
    scene = copa.PlanningScene.from_yaml(scene_text(POST))
    out = scene.plan(LEFT, RIGHT, seed=3, time_limit=5.0)
    assert out["status"] == "solved" and out["solved"], out["message"]
    path = out["path"]
    assert path.dtype == np.float64 and path.ndim == 2 and path.shape[1] == 7
    assert len(path) >= 3  # the straight line is blocked, so there is a detour
    np.testing.assert_allclose(path[0], LEFT)
    np.testing.assert_allclose(path[-1], RIGHT)
    for a, b in zip(path, path[1:]):
        assert scene.motion_valid(a, b, resolution=64.0)
    assert out["iterations"] >= 1 and out["nodes"] >= 2
    assert out["planning_time"] > 0.0 and out["simplify_time"] >= 0.0
    assert out["length_after"] <= out["length_before"] + 1e-9
    traj = out["trajectory"]
    assert traj["positions"].shape[1] == 7
    assert np.all(np.diff(traj["times"]) > 0.0)
    np.testing.assert_allclose(traj["positions"][-1], RIGHT, atol=1e-9)
    np.testing.assert_allclose(traj["velocities"][0], 0.0, atol=1e-12)


def test_plans_are_seeded():
    scene = copa.PlanningScene.from_yaml(scene_text(POST))
    first = scene.plan(LEFT, [RIGHT], seed=11, time_limit=5.0)
    again = scene.plan(LEFT, np.stack([RIGHT]), seed=11, time_limit=5.0)
    assert first["solved"] and again["solved"]
    np.testing.assert_array_equal(first["raw_path"], again["raw_path"])
    np.testing.assert_array_equal(first["path"], again["path"])


def test_dynamic_domains_can_be_turned_off_and_a_bad_radius_is_named():
    scene = copa.PlanningScene.from_yaml(scene_text(POST))
    off = scene.plan(LEFT, [RIGHT], seed=11, time_limit=5.0, domain_radius=0.0)
    assert off["solved"] and off["redrawn"] == 0
    assert off["steps"] >= len(off["raw_path"]) - 1 >= 1
    default = scene.plan(LEFT, [RIGHT], seed=11, time_limit=5.0)
    assert default["solved"] and default["redrawn"] <= default["iterations"]
    with pytest.raises(copa.PlanningError, match="domain_radius"):
        scene.plan(LEFT, [RIGHT], domain_radius=-1.0)


def test_planning_outcomes_are_statuses():
    scene = copa.PlanningScene.from_yaml(scene_text(POST))
    start_hit = scene.plan(READY, RIGHT, time_limit=1.0)
    assert start_hit["status"] == "start_in_collision" and not start_hit["solved"]
    assert ("panda_hand", "post") in start_hit["contacts"] or any(
        second == "post" for _, second in start_hit["contacts"]
    )
    assert start_hit["path"].shape == (0, 7) and start_hit["trajectory"] is None
    goal_hit = scene.plan(LEFT, READY, time_limit=1.0)
    assert goal_hit["status"] == "goal_in_collision"
    far = READY.copy()
    far[0] = 4.0
    assert scene.plan(LEFT, far, time_limit=1.0)["status"] == "goal_outside_limits"


def test_scene_from_a_file(tmp_path):
    path = tmp_path / "scene.yaml"
    path.write_text(scene_text(POST), encoding="utf-8")
    scene = copa.PlanningScene.from_file(path)
    assert scene.object_ids == ["floor", "post"]
    assert not scene.is_valid(READY)
    assert copa.Checker is copa.PlanningScene


def test_finger_opening_is_kept_as_given():
    # Slabs on both sides of the fingertips, 8 cm from the hand's middle: clear of fingers open
    # at their 0.04 m limit, in the way of fingers at MotionBenchMaker's 0.065 m.
    text = scene_text(
        block("left", (0.307, 0.08, 0.48), (0.1, 0.01, 0.02)),
        block("right", (0.307, -0.08, 0.48), (0.1, 0.01, 0.02)),
    )
    assert copa.PlanningScene.from_yaml(text).is_valid(READY)
    assert copa.PlanningScene.from_yaml(text, finger_opening=0.04).is_valid(READY)
    wide = copa.PlanningScene.from_yaml(text, finger_opening=0.065)
    report = wide.check(READY)
    assert report["links"] == ["panda_leftfinger", "panda_rightfinger"]
    assert report["objects"] == ["left", "right"]
    with pytest.raises(copa.PlanningError, match="finger_opening"):
        copa.PlanningScene.from_yaml(text, finger_opening=float("nan"))
    with pytest.raises(copa.PlanningError, match="finger_opening"):
        copa.PlanningScene.from_yaml(text, finger_opening=-0.01)


def test_errors():
    with pytest.raises(copa.SceneError) as bad_yaml:
        copa.PlanningScene.from_yaml("world: [unclosed", name="broken.yaml")
    assert isinstance(bad_yaml.value, ValueError)
    assert isinstance(bad_yaml.value, copa.PlanningError)
    assert isinstance(bad_yaml.value, copa.CopaError)
    assert "broken.yaml" in str(bad_yaml.value)

    with pytest.raises(copa.SceneError, match="dimensions"):
        copa.PlanningScene.from_yaml(scene_text(block("bad", (0, 0, 0), (0.1, -0.1, 0.1))))

    with pytest.raises(copa.SceneError):
        copa.PlanningScene.from_file("no/such/scene.yaml")

    scene = copa.PlanningScene.from_yaml(scene_text())
    with pytest.raises(copa.PlanningError, match="7 joint values"):
        scene.is_valid(np.zeros(6))
    with pytest.raises(copa.PlanningError):
        scene.is_valid("not a vector")
    with pytest.raises(copa.PlanningError, match="range"):
        scene.plan(LEFT, RIGHT, range=-1.0)
    with pytest.raises(copa.PlanningError, match="time_limit"):
        scene.plan(LEFT, RIGHT, time_limit=0.0)


# The example arm of fixtures/robots/arm3 (its spheres are what ``copa robot fit-collision``
# fitted to it).
ARM3 = Path(__file__).resolve().parents[2] / "fixtures" / "robots" / "arm3"


def test_a_urdf_arm_plans_around_a_post(tmp_path):
    urdf, spheres = ARM3 / "arm3.urdf", ARM3 / "collision_spheres.json"
    robot = copa.PlanningRobot.from_urdf(urdf, spheres=spheres, tip="tool")
    assert robot.dof == 3 and robot.joint_names == ["j1", "j2", "j3"]
    assert robot.acceleration_limits == [10.0, 10.0, 10.0]
    scene = copa.PlanningScene.from_file(ARM3 / "post_scene.yaml", robot=robot)
    assert scene.joint_names == ["j1", "j2", "j3"]
    start, goal = [-1.2, 0.9, 0.6], [1.2, 0.9, 0.6]
    # Turning the first joint alone sweeps the last link through the post.
    assert not scene.motion_valid(start, goal)
    out = scene.plan(start, goal, seed=1)
    assert out["solved"], out["message"]
    assert out["path"].shape[1] == 3 and len(out["path"]) >= 3
    np.testing.assert_allclose(out["trajectory"]["positions"][-1], goal, atol=1e-9)
    slow = copa.PlanningRobot.from_urdf(urdf, spheres=spheres, tip="tool", acceleration_limits=[0.5])
    assert slow.acceleration_limits == [0.5] * 3
    slow_out = copa.PlanningScene.from_file(ARM3 / "post_scene.yaml", robot=slow).plan(
        start, goal, seed=1
    )
    assert slow_out["trajectory"]["times"][-1] > out["trajectory"]["times"][-1] + 0.5
    # The Panda's fingers are not this arm's.
    with pytest.raises(copa.PlanningError, match="no finger joint"):
        copa.PlanningScene.from_yaml("world: {}", robot=robot, finger_opening=0.03)
    with pytest.raises(copa.PlanningError, match="no_such.json"):
        copa.PlanningRobot.from_urdf(urdf, spheres=tmp_path / "no_such.json", tip="tool")
    with pytest.raises(copa.PlanningError, match="acceleration_limits"):
        copa.PlanningRobot.from_urdf(urdf, spheres=spheres, tip="tool", acceleration_limits=[1.0, 2.0])
    assert copa.PlanningRobot.panda().dof == 7
