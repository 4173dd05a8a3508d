"""Closed-loop episodes: copa's pipeline through the Python API, executed in MuJoCo, one per task,
and the eval command's table and JSON."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
os.environ.setdefault("COPA_ROBOT_DIR", str(ROOT / "fixtures" / "robots" / "panda"))
os.environ.setdefault("MUJOCO_GL", "egl")

pytest.importorskip("mujoco")

import copa  # noqa: E402
from copa.sim import TASKS, run_episode  # noqa: E402

NEEDED = ("grasp", "plan_grasp", "motion", "plan_motion", "PipelineSettings", "Vlm", "OracleTask", "CameraFrame")
MISSING = [n for n in NEEDED if not hasattr(copa, n)]

#: Stages an episode may end in besides success (the pipeline's stages and the harness's own).
STAGES = {
    "observe", "grasp-object", "grasp-part", "grasp-proposal", "task-parts", "modelling", "constraints",
    "solve", "ik", "planning", "execution", "success-test", "grasp", "vlm",
}


def _skip_without_pipeline(name: str) -> None:
    if MISSING:
        print(f"SKIP {name}: copa lacks {', '.join(MISSING)}")
        pytest.skip(f"copa lacks {', '.join(MISSING)}")


#: Tasks whose first variation must succeed: the nail driven 5 mm, the book lifted off the
#: scissors and set down aside, the button pressed with the stick, the drawer pulled open by its
#: handle (the hand landed on the handle while the simulated fingers were thicker than Franka's),
#: the kettle tilted over the cup until three of its balls are in it, the eraser dropped into the open drawer, the glasses set on
#: the shelf, the spoon's bowl in the cup, the nuts swept; checked on the physics state after both
#: trajectories were executed (seeded, so repeatable).
MUST_SUCCEED = {"hammer", "scissors", "button", "drawer", "pour", "eraser", "glasses", "spoon", "sweep"}


@pytest.mark.parametrize("task", list(TASKS))
def test_closed_loop_episode_runs_to_an_outcome(task, tmp_path):
    _skip_without_pipeline(f"test_closed_loop_episode_runs_to_an_outcome[{task}]")
    o = run_episode(task, 0, "copa", out=tmp_path, strip=True)
    print(f"{task}: success={o.success} stage={o.stage} {o.message[:200]}")
    # An outcome is recorded: success, or a named pipeline or harness stage (never a harness bug).
    assert o.success or o.stage in STAGES, f"{task}: {o.stage}: {o.message}"
    assert o.timings["load"] > 0 and o.timings["observe"] > 0
    assert (tmp_path / f"{task}-0-copa.png").is_file()
    if task in MUST_SUCCEED:
        assert o.success, f"{task}: {o.stage}: {o.message}"
        assert o.stage is None and o.timings["execute_motion"] > 0


def test_a_drawer_is_pulled_by_its_handle_without_a_lift():
    _skip_without_pipeline("test_a_drawer_is_pulled_by_its_handle_without_a_lift")
    # The first pose keeps the hand at the handle, so the lift (which would pull the fingers off
    # the fixed handle) is left out and the pull opens the drawer 8 cm or more.
    o = run_episode("drawer", 1, "copa")
    assert o.success, f"drawer: {o.stage}: {o.message}"


def test_a_handle_with_few_grasps_from_its_object_gets_its_own_proposals():
    _skip_without_pipeline("test_a_handle_with_few_grasps_from_its_object_gets_its_own_proposals")
    # Variation 7's handle keeps only two of the cabinet's proposals (both on the cabinet's top
    # edge, out of reach), fewer than the part filter asks for: the handle is proposed on by
    # itself, and its grasp opens the drawer.
    o = run_episode("drawer", 7, "copa")
    assert o.success, f"drawer: {o.stage}: {o.message}"


def test_a_kettle_turned_far_in_the_hand_is_measured_and_still_pours():
    _skip_without_pipeline("test_a_kettle_turned_far_in_the_hand_is_measured_and_still_pours")
    # Variation 9's kettle turns by about 33 degrees in the fingers as it is lifted: the measured
    # hold is trusted (up to 40 degrees) and corrects the motion, so the balls still land in the
    # cup (taken as rigid, the kettle poured beside it).
    o = run_episode("pour", 9, "copa")
    assert o.hold is not None and "turn" in o.hold, o.hold
    assert math.degrees(o.hold["turn"]) > 25.0, o.hold
    assert o.success, f"pour: {o.stage}: {o.message}"


def test_glasses_gripped_across_frame_and_lens_stay_in_the_fingers():
    _skip_without_pipeline("test_glasses_gripped_across_frame_and_lens_stay_in_the_fingers")
    # Variation 3 is gripped 4 cm from the middle, across the frame and a lens. The lens sits
    # against the frame, so the far pad presses both as one; while the lens floated 2 mm behind
    # the frame, the pad slid off its edge on the way and the glasses fell beside the shelf.
    o = run_episode("glasses", 3, "copa")
    assert o.success, f"glasses: {o.stage}: {o.message}"


def test_a_stem_gripped_beside_its_blossom_is_gripped_square_and_goes_in():
    _skip_without_pipeline("test_a_stem_gripped_beside_its_blossom_is_gripped_square_and_goes_in")
    # Variation 4's best grasp by score closes askew to the stem beside the blossom (the
    # neighbourhood's principal axes lean toward it): the stem squared up and turned in the
    # fingers, and missed the vase. Grasps on a slender part rank by how square they close.
    o = run_episode("flower", 4, "copa")
    assert o.success, f"flower: {o.stage}: {o.message}"


def test_an_episode_grounded_on_the_view_after_the_grasp_succeeds():
    _skip_without_pipeline("test_an_episode_grounded_on_the_view_after_the_grasp_succeeds")
    # The book's motion grounded on O1 (the hand's measured pose) rather than on O0.
    o = run_episode("scissors", 0, "copa", motion_view="after")
    assert o.success, f"scissors: {o.stage}: {o.message}"
    assert o.stage is None and o.timings["execute_motion"] > 0


def _grasp_planned(task: str, seed: int):
    """A scene with its O0 observed, the oracle, the grasp and its plan: (scene, world, var,
    settings, camera, vlm, grasp, plan); close the scene."""
    from copa.sim import episode as ep

    scene = ep.load(task, seed)
    world, var = scene.world, scene.variation
    settings = copa.PipelineSettings(seed=seed)
    cam, ids = ep.frame(world, "front")
    vlm = ep._oracle(copa, cam, ids, world, var, settings, None, None)
    grasp = copa.grasp(vlm, var.instruction, cam, settings)
    plan = copa.plan_grasp(cam, grasp, start=world.joints(), seed=seed)
    return scene, world, var, settings, cam, vlm, grasp, plan


def test_the_grasp_executed_is_handed_back():
    _skip_without_pipeline("test_the_grasp_executed_is_handed_back")
    import numpy as np

    # Sweep variation 0: the best candidate tilts a finger into the table; plan_grasp falls back
    # to another candidate inside the handle and hands back that grasp, its own lift included.
    scene, world, var, settings, cam, vlm, grasp, plan = _grasp_planned("sweep", 0)
    try:
        used = plan.grasp
        assert isinstance(used, copa.Grasp)
        assert not np.allclose(np.asarray(used.world_from_hand), np.asarray(grasp.world_from_hand))
        assert 0 <= plan.grasp_candidate < grasp.candidates
        names = [c[0] for c in plan.configurations]
        assert names == ["pre-grasp", "grasp", "lift"]
        lift = np.asarray(used.lift)
        # 10 cm up along the fitted table's normal.
        up = lift[:3, 3] - np.asarray(used.world_from_hand)[:3, 3]
        assert abs(np.linalg.norm(up) - 0.10) < 1e-6 and up[2] > 0.0995
        assert used.part_name == grasp.part_name
    finally:
        scene.close()


def test_the_held_object_is_measured_in_the_hand():
    _skip_without_pipeline("test_the_held_object_is_measured_in_the_hand")
    from copa.sim import episode as ep
    import numpy as np

    # Spoon variation 7: the fingers turn the handle about 10 degrees as they close and it sags
    # about a centimetre on the lift. Registering its O0 points to O1 measures that as the
    # simulator's body poses give it (a point-to-plane fit alone slides the thin handle 1 cm
    # sideways), and the motion and the grasp follow.
    scene, world, var, settings, cam, vlm, grasp, plan = _grasp_planned("spoon", 7)
    try:
        grasp = plan.grasp or grasp
        motion = copa.motion(vlm, var.instruction, cam, grasp, settings, same_view=True)
        # The handle is a vector: its point is its tip, and it points from tail to tip.
        handle = [e for e in motion.elements if e["kind"] == "vector"]
        assert handle and handle[0]["grasped"], motion.elements
        tail, tip = np.asarray(handle[0]["tail"]), np.asarray(handle[0]["tip"])
        np.testing.assert_allclose(handle[0]["point"], tip, atol=0)
        np.testing.assert_allclose(handle[0]["direction"], (tip - tail) / np.linalg.norm(tip - tail), atol=1e-9)
        before = world.body_pose("spoon")
        ep.execute(world, plan)
        cam1, ids1 = ep.frame(world, "front")
        hand = world.tcp()
        hold = copa.measure_hold(grasp, cam1, hand, arm=world.robot_mask(ids1))
        g = np.asarray(grasp.world_from_hand)
        truth = np.linalg.inv(hand) @ world.body_pose("spoon") @ np.linalg.inv(before) @ g
        d = np.asarray(hold.in_hand)
        err = np.linalg.inv(truth) @ d
        turn = np.degrees(np.arccos(np.clip((np.trace(truth[:3, :3]) - 1) / 2, -1, 1)))
        assert turn > 4 and np.linalg.norm(truth[:3, 3]) > 0.008, "the spoon was expected to move in the hand"
        assert np.linalg.norm(err[:3, 3]) < 0.003, (d, truth)
        assert np.degrees(np.arccos(np.clip((np.trace(err[:3, :3]) - 1) / 2, -1, 1))) < 1.5
        assert abs(hold.shift - np.linalg.norm(d[:3, 3])) < 1e-12 and hold.rms < 0.003
        # Carried: lifted 10 cm with the hand.
        assert hold.object_moved > 0.05
        assert abs(hold.object_moved - np.linalg.norm(world.body_pose("spoon")[:3, 3] - before[:3, 3])) < 0.02
        back = np.linalg.inv(d)
        for (name, pose, grip), (name2, moved, grip2) in zip(motion.steps, motion.held_moved(d).steps):
            assert (name, grip) == (name2, grip2)
            np.testing.assert_allclose(np.asarray(moved), np.asarray(pose) @ back, atol=1e-12)
        np.testing.assert_allclose(np.asarray(grasp.held_moved(d).world_from_hand), g @ back, atol=1e-12)
        with pytest.raises(ValueError, match="min_fraction"):
            copa.measure_hold(grasp, cam1, hand, min_fraction=1.5)
        # A view without the object in it has nothing to register to.
        with pytest.raises(copa.PipelineError, match="held object"):
            copa.measure_hold(grasp, cam1, hand @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.5], [0, 0, 0, 1.0]]))
    finally:
        scene.close()


def test_eval_prints_table_and_json(tmp_path, capsys):
    from copa.sim.eval import main

    assert main(["--tasks", "drawer", "--trials", "1", "--ablation", "copa", "rule_based", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    summary = json.loads(out[-1])
    assert summary["bench"] == "sim" and summary["tasks"] == 1 and summary["trials"] == 1
    assert set(summary["success"]) == {"copa", "rule_based"}
    assert any(line.startswith("| drawer |") for line in out)
    results = json.loads((tmp_path / "results.json").read_text())
    assert [(e["task"], e["method"]) for e in results["episodes"]] == [("drawer", "copa"), ("drawer", "rule_based")]
    for e in results["episodes"]:
        assert e["success"] or e["stage"]
    assert (tmp_path / "table.md").read_text().startswith("| task | CoPa | w/o foundation model |")


def test_eval_rejects_bad_arguments():
    from copa.sim.eval import main

    with pytest.raises(SystemExit):
        main(["--tasks", "juggle"])
    with pytest.raises(SystemExit):
        main(["--trials", "0"])
