"""copa: language-guided robot manipulation from RGB-D captures (CoPa).

The Python face of copa's Rust crates. Conventions: SI units (metres, radians, seconds), the world
frame is the robot base frame with z up, cameras use the optical frame (x right, y down, z
forward), poses are 4x4 float64 homogeneous matrices named by the frames they map
(``world_from_camera``, ``world_from_hand``; the hand frame is the TCP between the fingertips, z
the approach, y the closing direction), SE(3) tangent vectors are ordered (omega, v), joint
vectors are float64 arrays in the chain's joint order (the Panda's 7 arm joints). Images are
(H, W, 3) uint8, depth (H, W) float32 metres (0 or NaN = no reading), masks (H, W) bool, and
intrinsics the 3x3 matrix K.

The pipeline, one step at a time (the GIL is released in every long call)::

    import copa

    obs = copa.open_capture("fixtures/captures/tabletop")
    camera = obs.cameras[0]
    vlm = copa.Vlm.open("replay:fixtures/vlm/tabletop_pipeline.jsonl")
    settings = copa.PipelineSettings(seed=0)
    grasp = copa.grasp(vlm, "hammer the nail into the block", camera, settings)
    reach = copa.plan_grasp(camera, grasp)                  # start -> pre-grasp -> grasp -> lift
    grasp = reach.grasp                                     # the candidate executed (maybe a fall-back)
    motion = copa.motion(vlm, "hammer the nail into the block", camera, grasp, settings,
                         same_view=True)
    after = copa.plan_motion(camera, grasp, motion, start=reach.configurations[-1][1])

or all at once, writing what ``copa run`` writes: ``copa.run(vlm, instruction, capture,
out="copa-out")``. ``copa.Vlm.oracle`` answers copa's questions from ground-truth part masks.

Also here: captures (:class:`CameraFrame`, :class:`Observation`, :func:`open_capture`,
:func:`write_capture` for copa's ROS 2 MCAP), the robot model (:class:`Robot`: FK, Jacobian,
IK), constraints (:func:`parse_constraints`, :func:`solve`), motion planning in MoveIt scenes
(:class:`PlanningScene`) and geometry (``se3_exp``, ``depth_to_cloud``, ``model_part``, ...).

Errors are subclasses of :class:`CopaError`: :class:`GeometryError` and :class:`ConstraintError`
(also ``ValueError``), :class:`CaptureError` (also ``OSError``), :class:`PipelineError`
(``.stage``, ``.kind``), :class:`IkError` (``.position_error``, ``.rotation_error``),
:class:`PlanningError`, :class:`SceneError` (also ``ValueError``), :class:`RobotError` (also
``ValueError``) and :class:`VlmError`.
"""

from __future__ import annotations

from copa import _native
from copa._native import (
    HAMMER_CONSTRAINTS,
    CameraFrame,
    CaptureError,
    ConstraintError,
    Constraints,
    CopaError,
    Execution,
    GeometryError,
    Grasp,
    Hold,
    IkError,
    Motion,
    Observation,
    OracleTask,
    PipelineError,
    PipelineSettings,
    PlanningError,
    PlanningRobot,
    PlanningScene,
    Robot,
    RobotError,
    RunResult,
    SceneError,
    Vlm,
    VlmError,
    __version__,
    depth_to_cloud,
    fit_plane_ransac,
    grasp,
    measure_hold,
    model_part,
    motion,
    open_capture,
    parse_constraints,
    plan_grasp,
    plan_motion,
    read_capture_folder,
    read_mask,
    run,
    se3_exp,
    se3_log,
    so3_exp,
    solve,
    write_capture,
)

Checker = PlanningScene
"""The collision checker and planner of a scene: another name for :class:`PlanningScene`."""

ABLATIONS = tuple(PipelineSettings.ablations())
"""The ablations :class:`PipelineSettings` accepts (the paper's Table I)."""

__all__ = [
    "ABLATIONS",
    "HAMMER_CONSTRAINTS",
    "CameraFrame",
    "CaptureError",
    "Checker",
    "ConstraintError",
    "Constraints",
    "CopaError",
    "Execution",
    "GeometryError",
    "Grasp",
    "Hold",
    "IkError",
    "Motion",
    "Observation",
    "OracleTask",
    "PipelineError",
    "PipelineSettings",
    "PlanningError",
    "PlanningRobot",
    "PlanningScene",
    "Robot",
    "RobotError",
    "RunResult",
    "SceneError",
    "Vlm",
    "VlmError",
    "__version__",
    "depth_to_cloud",
    "fit_plane_ransac",
    "grasp",
    "measure_hold",
    "model_part",
    "motion",
    "open_capture",
    "parse_constraints",
    "plan_grasp",
    "plan_motion",
    "read_capture_folder",
    "read_mask",
    "run",
    "se3_exp",
    "se3_log",
    "so3_exp",
    "solve",
    "write_capture",
]


