"""One closed-loop episode: observe, grasp, observe again, plan the motion, execute, test success.

The pipeline runs through copa's Python API (``copa.grasp``, ``copa.plan_grasp``, ``copa.motion``,
``copa.plan_motion``); the answers come from copa's ground-truth oracle (``copa.Vlm.oracle``), fed with
the part masks of the simulator's segmentation of the very image the pipeline sees, or from a real
provider (``copa.Vlm.open``). The harness only renders, executes and checks: every trajectory is
tracked by the arm's position actuators in the physics, and success is read from the physics state.

A failed episode records the stage that failed: a ``copa.PipelineError``'s ``stage`` (``grasp-object``,
``ik``, ``planning``, ...), or the harness's own ``execution`` (the arm could not follow, the object
was not held) and ``success-test`` (everything ran, the task is not done).
"""

from __future__ import annotations

import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from copa.sim import tasks as task_defs
from copa.sim.world import CLOSED, OPEN, READY, CameraSpec, World, default_cameras, mjcf

#: The ablations of the paper's Table I, by the names the harness and copa.PipelineSettings use.
METHODS = {
    "copa": "none",
    "no_coarse_to_fine": "no_coarse_to_fine",
    "no_constraints": "no_constraints",
    "rule_based": "rule_based",
}


@dataclass
class Outcome:
    """What happened in one episode."""

    task: str
    seed: int
    method: str
    success: bool = False
    stage: str | None = None
    message: str = ""
    timings: dict[str, float] = field(default_factory=dict)
    grasp_part: str | None = None
    #: How the object moved in the hand, measured on O1 (``shift`` m, ``turn`` rad), or why not.
    hold: dict | None = None

    def to_json(self) -> dict:
        """A JSON-ready dict."""
        return asdict(self)


@dataclass
class Scene:
    """A task variation loaded into a world."""

    variation: task_defs.Variation
    world: World

    def close(self) -> None:
        """Frees the world's renderers."""
        self.world.close()


def load(task: str, seed: int, cameras: list[CameraSpec] | None = None, robot_dir: Path | None = None) -> Scene:
    """Builds the world of variation ``seed`` of ``task``, arm at :data:`READY`, objects settled.

    The objects are let fall and settle for 0.4 s before the episode starts.
    """
    var = task_defs.variation(task, seed)
    cams = cameras or default_cameras()
    world = World(mjcf(var.objects_xml(), cams, robot_dir, contact=var.contact_xml()), cams)
    world.reset(READY, OPEN)
    world.hold(0.4)
    return Scene(var, world)


def frame(world: World, camera: str):
    """Renders ``camera`` as a ``copa.CameraFrame`` plus its geom-id image."""
    import copa

    rgb, depth, ids = world.render(camera)
    spec = world.cameras[camera]
    stamp = int(round(world.data.time * 1e9))
    cam = copa.CameraFrame(camera, rgb, depth, spec.K, spec.world_from_camera, stamp_ns=stamp)
    return cam, ids


def _stage_of(err: BaseException, default: str) -> str:
    stage = getattr(err, "stage", None)
    if isinstance(stage, str) and stage:
        return stage
    name = type(err).__name__
    return {"IkError": "ik", "PlanningError": "planning", "VlmError": "vlm"}.get(name, default)


class _Failed(Exception):
    def __init__(self, stage: str, message: str):
        super().__init__(message)
        self.stage = stage


def _call(stage: str, fn, *args, **kwargs):
    """Runs one pipeline call; any error becomes a failure at its own stage or ``stage``."""
    try:
        return fn(*args, **kwargs)
    except Exception as e:  # noqa: BLE001 - every failure is recorded with its stage
        raise _Failed(_stage_of(e, stage), f"{type(e).__name__}: {e}") from None


#: The lift is left out when the motion's first pose is this close to the grasp (m).
LIFT_SKIP = 0.02
#: How far (m) an object must have moved between O0 and O1 to count as carried by the hand, so
#: that its measured hold corrects the motion.
CARRIED = 0.02


def execute(world: World, execution, tracking_limit: float = 0.25, upto: str | None = None) -> float:
    """Runs an ``copa.Execution`` in the physics: tracks its trajectory with the position
    actuators, and at every named configuration switches the gripper to the state the plan gives
    after it; with ``upto``, stops once the configuration of that name is reached and its gripper
    switched. Returns the worst tracking error (rad); raises a failure at stage ``execution`` when
    it exceeds ``tracking_limit`` at a configuration.
    """
    times = np.asarray(execution.times, float)
    positions = np.asarray(execution.positions, float)
    if len(times) == 0:
        return 0.0
    # Where each named configuration is reached along the trajectory.
    cuts: list[tuple[int, str]] = []
    start = 0
    for name, q, gripper in execution.configurations:
        d = np.linalg.norm(positions[start:] - np.asarray(q, float), axis=1)
        k = start + int(np.argmin(d))
        cuts.append((k, gripper))
        start = k
        if name == upto:
            break
    worst = 0.0
    begin = 0
    for k, gripper in cuts:
        if k > begin:
            worst = max(worst, world.follow(times[begin : k + 1], positions[begin : k + 1], settle=0.15))
        err = float(np.max(np.abs(world.joints() - positions[k])))
        if err > tracking_limit:
            raise _Failed("execution", f"the arm is {err:.3f} rad off the planned configuration")
        want = CLOSED if gripper == "closed" else OPEN
        current = float(world.data.ctrl[world.finger_act[0]])
        if abs(current - want) > 1e-9:
            world.set_gripper(want, 0.6)
        begin = k
    if upto is None and begin < len(times) - 1:
        worst = max(worst, world.follow(times[begin:], positions[begin:], settle=0.3))
    return worst


def _hand_argument(fn, world_from_hand: np.ndarray) -> dict:
    """The keyword that tells ``copa.motion`` where the hand is now, when this build takes one."""
    sig = getattr(fn, "__text_signature__", None) or ""
    for name in ("world_from_hand", "hand"):
        if name in sig:
            return {name: world_from_hand}
    return {}


def _oracle(copa, cam, ids, world: World, var, settings, transcript, arm):
    parts = world.part_masks(ids)
    task = copa.OracleTask(var.grasp_part, list(var.task_parts), var.constraints)
    kwargs = {"transcript": transcript} if transcript else {}
    if arm is not None:
        kwargs["arm"] = arm
    return copa.Vlm.oracle(cam, parts, task, settings, **kwargs)


def run_episode(
    task: str,
    seed: int,
    method: str = "copa",
    vlm_spec: str | None = None,
    out: Path | None = None,
    strip: bool = False,
    captures: bool = False,
    robot_dir: Path | None = None,
    cameras: list[CameraSpec] | None = None,
    fuse_cameras: bool = False,
    motion_view: str = "grasp",
    measure_hold: bool = True,
) -> Outcome:
    """Runs one episode of ``task`` (variation ``seed``) with ``method`` (a key of :data:`METHODS`).

    ``vlm_spec`` uses a real provider instead of the oracle. With ``out``, ``strip`` writes a PNG
    strip of the front camera at the key moments and ``captures`` the two observations as copa
    MCAP files (``<task>-<seed>-<method>-O0.mcap``, ``-O1.mcap``). ``fuse_cameras`` adds the other
    cameras' points to the planner's collision world (``others=``); by default the planner sees the
    pipeline's camera only, as ``copa run`` does with one capture. ``motion_view`` is ``"grasp"``
    (the default: the task-relevant parts are grounded on O0, where the hand does not hide the held
    object, with the grasp applied, ``same_view=True``, as ``copa run`` does with a single capture;
    O1 still gives the planner its collision world and the start) or ``"after"`` (grounded on O1,
    rendered after the lift, with the hand's measured pose). ``measure_hold`` registers the held
    object's O0 points to O1 (:func:`copa.measure_hold`) and corrects the motion and the attached
    object for how it moved in the hand; without it, or when the measurement is not trusted, the
    grasp is taken as rigid. Never raises for a pipeline failure: the outcome names the stage.
    """
    outcome = Outcome(task, seed, method)
    try:
        import copa
    except ImportError as e:  # pragma: no cover - the package is this one's parent
        outcome.stage, outcome.message = "setup", str(e)
        return outcome
    scene = None
    images: list[np.ndarray] = []
    try:
        t = time.perf_counter()
        scene = load(task, seed, cameras, robot_dir)
        world, var = scene.world, scene.variation
        outcome.grasp_part = var.grasp_part
        for name, fn in var.watch.items():
            key = f"{name}_min"
            var.truth[key] = fn(world)

            def watch(w, fn=fn, key=key):
                v = fn(w)
                if v < var.truth[key]:
                    var.truth[key] = v

            world.monitors.append(watch)
        outcome.timings["load"] = time.perf_counter() - t
        missing = [n for n in ("grasp", "plan_grasp", "motion", "plan_motion", "PipelineSettings", "Vlm") if not hasattr(copa, n)]
        if missing:
            raise _Failed("unavailable", "copa lacks " + ", ".join(missing))
        ablation = METHODS[method]
        settings = _call("setup", copa.PipelineSettings, seed=seed, ablation=ablation)
        instruction = var.rule_instruction if method == "rule_based" else var.instruction
        prefix = f"{task}-{seed}-{method}"
        transcript = str(out / f"{prefix}.transcript.jsonl") if out is not None and vlm_spec else None

        # O0: observe, ground the grasp, plan and execute it.
        t = time.perf_counter()
        cam0, ids0 = frame(world, "front")
        others = [frame(world, c)[0] for c in world.cameras if c != "front"]
        images.append(cam0.rgb)
        if captures and out is not None:
            copa.write_capture(str(out / f"{prefix}-O0.mcap"), [cam0, *others], joint_state=world.joint_state())
        if vlm_spec:
            vlm = _call("vlm", copa.Vlm.open, vlm_spec, transcript)
        else:
            vlm = _call("grasp-object", _oracle, copa, cam0, ids0, world, var, settings, None, None)
        vlm0 = vlm
        outcome.timings["observe"] = time.perf_counter() - t
        t = time.perf_counter()
        grasp = _call("grasp", copa.grasp, vlm, instruction, cam0, settings, others=others)
        outcome.timings["grasp"] = time.perf_counter() - t
        t = time.perf_counter()
        plan = _call(
            "planning", copa.plan_grasp, cam0, grasp, start=world.joints(), others=others if fuse_cameras else [], seed=seed
        )
        outcome.timings["plan_grasp"] = time.perf_counter() - t
        # The grasp executed (a fall-back candidate when the chosen one was out of reach).
        grasp = getattr(plan, "grasp", None) or grasp
        motion = None
        upto = None
        if motion_view == "grasp":
            # Grounded on O0 with the grasp applied, the motion is known before the grasp is
            # executed: when its first pose keeps the hand where it grasps (a drawer pulled, a
            # handle turned), the lift is left out, which would pull the fingers off a fixed part.
            t = time.perf_counter()
            motion = _call("constraints", copa.motion, vlm0, instruction, cam0, grasp, settings, same_view=True)
            outcome.timings["motion"] = time.perf_counter() - t
            if motion.steps and np.linalg.norm(motion.steps[0][1][:3, 3] - grasp.world_from_hand[:3, 3]) < LIFT_SKIP:
                upto = "grasp"
        t = time.perf_counter()
        execute(world, plan, upto=upto)
        outcome.timings["execute_grasp"] = time.perf_counter() - t

        # O1: observe again with the object in the hand, plan and execute the motion.
        t = time.perf_counter()
        cam1, ids1 = frame(world, "front")
        others1 = [frame(world, c)[0] for c in world.cameras if c != "front"]
        images.append(cam1.rgb)
        if captures and out is not None:
            copa.write_capture(str(out / f"{prefix}-O1.mcap"), [cam1, *others1], joint_state=world.joint_state())
        arm = world.robot_mask(ids1)
        if not vlm_spec and motion_view != "grasp":
            vlm = _call("task-parts", _oracle, copa, cam1, ids1, world, var, settings, None, arm)
        outcome.timings["observe_after"] = time.perf_counter() - t
        rigid = (grasp, motion)
        if measure_hold:
            t = time.perf_counter()
            try:
                hold = copa.measure_hold(grasp, cam1, world.tcp(), arm=arm)
            except copa.PipelineError as e:
                outcome.hold = {"error": str(e)}
            else:
                outcome.hold = {"shift": hold.shift, "turn": hold.turn, "rms": hold.rms, "moved": hold.object_moved}
                # Only an object the hand carried: a fixed part held (a drawer's handle) did not
                # move, and what the registration measures then is the hand's own offset.
                if hold.object_moved >= CARRIED:
                    # A motion grounded on O0 assumed the grasp rigid; one grounded on O1 saw the
                    # object where it is. The held object the planner attaches comes from O0
                    # either way.
                    if motion is not None:
                        motion = motion.held_moved(hold.in_hand)
                    grasp = grasp.held_moved(hold.in_hand)
            outcome.timings["hold"] = time.perf_counter() - t
        if motion is None:
            t = time.perf_counter()
            kw = _hand_argument(copa.motion, world.tcp())
            motion = _call("constraints", copa.motion, vlm, instruction, cam1, grasp, settings, arm=arm, **kw)
            outcome.timings["motion"] = time.perf_counter() - t
        t = time.perf_counter()

        def plan_after(grasp, motion):
            return _call(
                "planning", copa.plan_motion, cam1, grasp, motion, start=world.joints(),
                others=others1 if fuse_cameras else [], seed=seed, arm=arm,
                velocity_scale=var.motion_speed, acceleration_scale=var.motion_speed,
            )

        try:
            plan2 = plan_after(grasp, motion)
        except _Failed as f:
            # The corrected poses can be out of reach where the uncorrected ones are not (an
            # object turned in the hand asks the hand to turn the other way): those are executed.
            if grasp is rigid[0] or f.stage not in ("ik", "planning"):
                raise
            grasp, motion = rigid[0], rigid[1] if rigid[1] is not None else motion
            plan2 = plan_after(grasp, motion)
            outcome.hold["executed"] = "rigid"
        outcome.timings["plan_motion"] = time.perf_counter() - t
        t = time.perf_counter()
        execute(world, plan2)
        world.hold(1.0)
        outcome.timings["execute_motion"] = time.perf_counter() - t
        images.append(world.render("front")[0])
        outcome.success = bool(var.success(world, var))
        if not outcome.success:
            outcome.stage = "success-test"
    except _Failed as f:
        outcome.stage, outcome.message = f.stage, str(f)
    except Exception as e:  # noqa: BLE001 - a harness error is recorded, not raised
        outcome.stage = "harness"
        outcome.message = f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=3)}"
    finally:
        if strip and out is not None and images:
            from copa.sim.images import write_png

            write_png(out / f"{task}-{seed}-{method}.png", np.concatenate(images, axis=1))
        if scene is not None:
            scene.close()
    return outcome
