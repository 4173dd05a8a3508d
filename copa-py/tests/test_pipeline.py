"""The whole pipeline from Python on the shipped tabletop capture: `copa.run` against what
`copa run` gives, the split path grasp -> plan_grasp -> motion -> plan_motion with the oracle,
and the stage a failure names."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import copa

ROOT = Path(__file__).resolve().parents[2]
CAPTURE = ROOT / "fixtures" / "captures" / "tabletop"
REPLAY = ROOT / "fixtures" / "vlm" / "tabletop_pipeline.jsonl"
INSTRUCTION = "hammer the nail into the block"

# What `copa run --capture fixtures/captures/tabletop --instruction "hammer the nail into the
# block" --vlm replay:fixtures/vlm/tabletop_pipeline.jsonl` writes into plan.json (poses' positions).
CLI_POSES = {
    "pre-grasp": [0.43401054768268227, -0.18181987848645717, 0.11121442062356386],
    "grasp": [0.43400560910856045, -0.18181817727346833, 0.01121442075998203],
    "lift": [0.43401054768268227, -0.18181987848645717, 0.11121442062356383],
    "P1": [0.45376900710849866, 0.02854000481456473, 0.10427789925696486],
    "P2": [0.45376900710849866, 0.02854000481456473, 0.06427789925696487],
}


@pytest.fixture(scope="module")
def camera() -> copa.CameraFrame:
    return copa.open_capture(str(CAPTURE)).cameras[0]


@pytest.fixture(scope="module")
def parts() -> dict[str, np.ndarray]:
    return {p.stem: copa.read_mask(str(p)) for p in sorted((CAPTURE / "masks").glob("*.png"))}


def hammer_task() -> copa.OracleTask:
    return copa.OracleTask("hammer_handle", ["hammer_head", "nail"], copa.HAMMER_CONSTRAINTS)


def test_run_gives_what_the_command_gives(tmp_path: Path) -> None:
    vlm = copa.Vlm.open(f"replay:{REPLAY}")
    r = copa.run(vlm, INSTRUCTION, str(CAPTURE), out=str(tmp_path), settings=copa.PipelineSettings(seed=0))

    assert (r.grasp.object, r.grasp.part, r.grasp.part_name) == (2, 2, "object 2, part 2")
    assert r.grasp.score == pytest.approx(0.9438, abs=1e-3)
    assert 1 <= r.grasp.kept <= r.grasp.candidates
    assert r.motion.constraints == [
        "Surface 1 is parallel to the table surface.",
        "Point 1 is 13 cm above the table surface.",
        "Point 1 is 9 cm from Point 2.",
    ]
    assert r.motion.actions == ["Move down 4 cm."]
    assert r.motion.loss is not None and r.motion.loss < 1e-4

    plan = json.loads(r.plan_json)
    names = [p["name"] for p in plan["poses"]]
    assert names == list(CLI_POSES)
    for p in plan["poses"]:
        np.testing.assert_allclose(p["pose"]["translation"], CLI_POSES[p["name"]], atol=1e-6)
    assert len(plan["vlm_exchanges"]) == 6

    ex = r.execution
    assert ex is not None
    assert [c[0] for c in ex.configurations] == names
    t = ex.times
    assert ex.positions.shape == (len(t), 7) and ex.velocities.shape == (len(t), 7)
    assert ex.hand_path.shape == (len(t), 3)
    assert np.all(np.diff(t) > 0)
    np.testing.assert_allclose(ex.hand_path[-1], CLI_POSES["P2"], atol=1e-3)
    assert ex.joint_names[0] == "panda_joint1"
    # The grasp executed comes back with the execution (the chosen one or a fall-back).
    assert ex.grasp is not None and ex.grasp_candidate is not None
    assert ex.grasp.candidates == r.grasp.candidates and ex.grasp.object == r.grasp.object

    # The files of `copa run` (the transcript is the Vlm's own).
    written = json.loads((tmp_path / "plan.json").read_text())
    assert [p["name"] for p in written["poses"]] == names
    assert (tmp_path / "plan.mcap").stat().st_size > 0
    for im in written["images"]:
        assert (tmp_path / im["path"]).is_file(), im["path"]


def test_run_accepts_an_observation_and_stops_before_motion() -> None:
    obs = copa.open_capture(str(CAPTURE))
    r = copa.run(copa.Vlm.open(f"replay:{REPLAY}"), INSTRUCTION, obs, no_motion=True)
    assert r.execution is None
    assert [s[0] for s in r.motion.steps] == ["P1", "P2"]


def test_split_path_with_the_oracle(camera: copa.CameraFrame, parts, tmp_path: Path) -> None:
    settings = copa.PipelineSettings(seed=7)
    transcript = tmp_path / "oracle.jsonl"
    vlm = copa.Vlm.oracle(camera, parts, hammer_task(), settings, transcript=str(transcript))

    g = copa.grasp(vlm, INSTRUCTION, camera, settings)
    # The grasp's centre projects onto the handle.
    wfc = camera.world_from_camera
    c = np.linalg.inv(wfc) @ g.world_from_hand[:, 3]
    u, v, _ = camera.K @ (c[:3] / c[2])
    handle = parts["hammer_handle"]
    r0, c0 = int(round(v)), int(round(u))
    assert handle[max(r0 - 5, 0) : r0 + 6, max(c0 - 5, 0) : c0 + 6].any(), (u, v)
    assert g.part_mask.shape == handle.shape and g.part_mask.dtype == bool
    assert (g.part_mask & handle).sum() > 0.5 * g.part_mask.sum()
    assert g.object_mask.sum() >= g.part_mask.sum()
    # Pre-grasp 10 cm back along the approach (the hand's z axis).
    back = g.world_from_hand[:3, 3] - g.pre_grasp[:3, 3]
    np.testing.assert_allclose(back, 0.10 * g.world_from_hand[:3, 2], atol=1e-9)

    reach = copa.plan_grasp(camera, g, seed=7)
    assert [(n, grip) for n, _, grip in reach.configurations] == [
        ("pre-grasp", "open"),
        ("grasp", "closed"),
        ("lift", "closed"),
    ]
    panda = copa.Robot.panda()
    lift_q = reach.configurations[-1][1]
    np.testing.assert_allclose(panda.fk(lift_q), g.lift, atol=1e-4)
    np.testing.assert_allclose(reach.positions[-1], lift_q, atol=1e-9)
    np.testing.assert_allclose(reach.start, [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])

    m = copa.motion(vlm, INSTRUCTION, camera, g, settings, same_view=True)
    assert m.loss is not None and m.loss < 1e-4
    assert [(n, grip) for n, _, grip in m.steps] == [("P1", "closed"), ("P2", "closed")]
    assert len(m.elements) == 2, m.elements
    assert m.elements[0]["kind"] == "surface" and m.elements[0]["name"] == "Surface 1"
    assert m.elements[0]["grasped"] and not m.elements[1]["grasped"]
    # The solve put the head 13 cm above the table: the hand moved with it rigidly.
    np.testing.assert_allclose(m.steps[1][1][:3, 3] - m.steps[0][1][:3, 3], [0, 0, -0.04], atol=1e-9)

    after = copa.plan_motion(camera, g, m, start=lift_q, seed=7)
    assert [n for n, _, _ in after.configurations] == ["P1", "P2"]
    np.testing.assert_allclose(after.positions[0], lift_q, atol=1e-9)
    target = m.steps[-1][1] if after.alternative is None else m.alternatives[after.alternative][-1][1]
    np.testing.assert_allclose(after.hand_path[-1], target[:3, 3], atol=1e-3)
    np.testing.assert_allclose(panda.fk(after.configurations[-1][1]), target, atol=1e-4)

    # Slower timing: the same path, taking longer, within the scaled limits.
    slow = copa.plan_motion(camera, g, m, start=lift_q, seed=7, velocity_scale=0.5, acceleration_scale=0.25)
    np.testing.assert_allclose(slow.positions[-1], after.positions[-1], atol=1e-9)
    assert slow.times[-1] > 1.5 * after.times[-1], (slow.times[-1], after.times[-1])
    # Franka's joint velocity limits (rad/s).
    limits = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
    assert np.all(np.abs(np.asarray(slow.velocities)) <= 0.5 * limits + 1e-6)
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match="velocity_scale"):
            copa.plan_grasp(camera, g, seed=7, velocity_scale=bad)

    # The oracle's exchanges were recorded and replay to the same grasp.
    assert transcript.is_file()
    replayed = copa.grasp(copa.Vlm.open(f"replay:{transcript}"), INSTRUCTION, camera, settings)
    np.testing.assert_allclose(replayed.world_from_hand, g.world_from_hand, atol=1e-12)
    # A second camera that sees what the first sees rules out no grasp the first allowed.
    again = copa.grasp(copa.Vlm.open(f"replay:{transcript}"), INSTRUCTION, camera, settings, others=[camera])
    np.testing.assert_allclose(again.world_from_hand, g.world_from_hand, atol=1e-12)
    with pytest.raises(copa.PipelineError, match="others"):
        copa.grasp(copa.Vlm.open(f"replay:{transcript}"), INSTRUCTION, camera, settings, others=[1])


def test_the_oracle_with_an_unknown_part_fails_at_the_object_question(camera, parts) -> None:
    settings = copa.PipelineSettings()
    task = copa.OracleTask("spoon_handle", ["spoon_bowl"], "")
    vlm = copa.Vlm.oracle(camera, parts, task, settings)
    with pytest.raises(copa.PipelineError) as e:
        copa.grasp(vlm, "stir the tea", camera, settings)
    assert e.value.stage == "grasp-object"
    assert e.value.kind == "provider"
    assert "spoon_handle" in str(e.value)
    assert isinstance(e.value, copa.CopaError)


def test_a_replay_that_does_not_match_names_the_stage(camera) -> None:
    vlm = copa.Vlm.open(f"replay:{REPLAY}")
    with pytest.raises(copa.PipelineError) as e:
        copa.grasp(vlm, "put the book on the shelf", camera, copa.PipelineSettings())
    assert e.value.stage == "grasp-object"


def test_a_missing_capture_is_a_capture_error() -> None:
    vlm = copa.Vlm.open(f"replay:{REPLAY}")
    with pytest.raises(copa.CaptureError, match="nope"):
        copa.run(vlm, INSTRUCTION, str(ROOT / "fixtures" / "captures" / "nope"))


def test_settings_name_the_allowed_ablations() -> None:
    for a in ["none", "no_coarse_to_fine", "no_constraints", "rule_based"]:
        assert copa.PipelineSettings(seed=3, ablation=a).ablation == a
    with pytest.raises(ValueError, match="no_coarse_to_fine"):
        copa.PipelineSettings(ablation="no-foundation-model")


def test_bad_specs_and_masks_are_refused(camera, parts) -> None:
    with pytest.raises(copa.VlmError):
        copa.Vlm.open("telepathy:gpt")
    small = {"hammer_handle": np.zeros((4, 4), dtype=bool)}
    with pytest.raises(copa.VlmError, match="4x4"):
        copa.Vlm.oracle(camera, small, hammer_task(), copa.PipelineSettings())
    with pytest.raises(copa.PipelineError) as e:
        copa.motion(
            copa.Vlm.open(f"replay:{REPLAY}"),
            INSTRUCTION,
            camera,
            copa.grasp(copa.Vlm.open(f"replay:{REPLAY}"), INSTRUCTION, camera, copa.PipelineSettings()),
            copa.PipelineSettings(),
            arm=np.zeros((3, 3), dtype=bool),
        )
    assert e.value.stage == "observe" and e.value.kind == "bad-input"


def test_pixels_of_the_arm_are_left_out(camera, parts) -> None:
    # Pretend the book is the robot: with its pixels left out, no grasp or object touches them.
    arm = parts["book"]
    settings = copa.PipelineSettings(seed=7)
    vlm = copa.Vlm.oracle(camera, parts, hammer_task(), settings, arm=arm)
    g = copa.grasp(vlm, INSTRUCTION, camera, settings, arm=arm)
    assert not (g.object_mask & arm).any()
    assert (g.part_mask & parts["hammer_handle"]).sum() > 0.5 * g.part_mask.sum()
    reach = copa.plan_grasp(camera, g, seed=7, arm=arm)
    assert [n for n, _, _ in reach.configurations] == ["pre-grasp", "grasp", "lift"]
