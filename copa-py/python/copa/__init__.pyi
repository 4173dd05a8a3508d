from pathlib import Path
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str

class CopaError(Exception):
    """Base class of every copa error."""

class GeometryError(CopaError, ValueError):
    """Unusable geometric input: shapes, non-finite values, a K or pose that is not valid."""

class CaptureError(CopaError, OSError):
    """A capture could not be read or written; the message names the file and field."""

class PlanningError(CopaError):
    """A planning scene, request or planner setting could not be used."""

class SceneError(PlanningError, ValueError):
    """A scene or request file could not be read or parsed."""

class ConstraintError(CopaError, ValueError):
    """Constraint text, JSON or an element list could not be parsed."""

    line: int | None
    """The 1-based line of the problem, when it has one."""

class IkError(CopaError):
    """No IK solution within the tolerances."""

    position_error: float
    """Remaining tip position error, metres."""
    rotation_error: float
    """Remaining tip rotation error, radians."""
    tries: int
    q: list[float]
    """The best configuration reached."""

class PipelineError(CopaError):
    """A pipeline stage failed."""

    stage: str
    """The stage: observe, grasp-object, grasp-part, grasp-proposal, task-parts, modelling,
    constraints, solve, ik, planning, output."""
    kind: str
    """bad-input, infeasible or provider."""

class VlmError(CopaError):
    """A vision-language model client could not be opened or failed."""

class RobotError(CopaError, ValueError):
    """A URDF, chain or joint vector that cannot be used."""

def se3_exp(xi: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """exp of an SE(3) tangent (omega, v), shape (6,), as a 4x4 matrix."""

def se3_log(t: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """log of a 4x4 rigid transform as an SE(3) tangent (omega, v), shape (6,)."""

def so3_exp(omega: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """exp of a rotation vector, shape (3,), as a 3x3 rotation matrix."""

def depth_to_cloud(
    depth: npt.NDArray[np.float32],
    *,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    world_from_camera: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """H x W float32 depth (metres, NaN or 0 = none) to an H x W x 3 world-frame cloud (NaN = none)."""

def fit_plane_ransac(
    points: npt.NDArray[np.float64], *, threshold: float = 0.005, iterations: int = 1000, seed: int = 0
) -> tuple[npt.NDArray[np.float64], float, npt.NDArray[np.uint64]]:
    """Seeded RANSAC plane: (unit normal, d, inlier indices) with normal . p + d = 0."""

def model_part(
    mask: npt.NDArray[np.bool_],
    depth: npt.NDArray[np.float32],
    *,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    world_from_camera: npt.NDArray[np.float64],
    name: str = "part",
    aspect_threshold: float = 3.0,
    robot_base: npt.NDArray[np.float64] | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """CoPa part modelling: a dict with kind ("vector" or "surface"), point, direction, and tail/tip
    (vectors) or centre/inlier_fraction (surfaces), world frame, metres."""

def read_capture_folder(path: str | Path, frame: str | None = None) -> dict[str, Any]:
    """One frame of a capture folder: rgb, depth, fx, fy, cx, cy, world_from_camera, frame."""

def read_mask(path: str | Path) -> npt.NDArray[np.bool_]:
    """A mask image (non-zero = set) as an H x W bool array."""

JointVector = npt.NDArray[np.float64] | Sequence[float]

class PlanningRobot:
    """The robot a PlanningScene plans for: the shipped Panda, or another URDF arm with its
    collision spheres (as ``copa robot fit-collision`` writes them)."""

    @staticmethod
    def panda() -> PlanningRobot:
        """The shipped Panda (panda_link0 -> panda_hand, Franka's acceleration limits)."""

    @staticmethod
    def from_urdf(
        urdf: str | Path,
        *,
        spheres: str | Path,
        tip: str,
        base: str | None = None,
        srdf: str | Path | None = None,
        acceleration_limits: Sequence[float] | None = None,
    ) -> PlanningRobot:
        """The chain base (the URDF's root by default) -> tip, modelled by the spheres; srdf
        names the link pairs that never touch. Velocity limits from the URDF (0: none);
        acceleration_limits: one value for every joint or one per joint (10 by default).
        PlanningError names the file or the value that cannot be used."""

    @property
    def dof(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def acceleration_limits(self) -> list[float]: ...

class PlanningScene:
    """A MoveIt planning scene around a robot (copa's Franka Panda unless ``robot`` is given:
    chain panda_link0 -> panda_hand, fingers open at 0.04 m), for collision checks and
    RRT-Connect. Joint vectors: one value per planned joint (7 for the Panda), in radians."""

    @staticmethod
    def from_file(
        path: str | Path,
        *,
        finger_opening: float | None = None,
        robot: PlanningRobot | None = None,
    ) -> PlanningScene:
        """Reads MoveIt PlanningScene YAML; SceneError names the file, line and field.
        ``finger_opening`` (metres per finger) holds the fingers there instead of at 0.04 m,
        kept as given even beyond the URDF's limit, as MoveIt does with a request's start state.
        ``robot``: the robot to plan for (the shipped Panda by default)."""

    @staticmethod
    def from_yaml(
        text: str,
        *,
        name: str = "<scene>",
        finger_opening: float | None = None,
        robot: PlanningRobot | None = None,
    ) -> PlanningScene:
        """Parses MoveIt PlanningScene YAML text; ``name`` appears in error messages.
        ``finger_opening`` and ``robot`` as for ``from_file``."""

    @property
    def dof(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def lower(self) -> npt.NDArray[np.float64]: ...
    @property
    def upper(self) -> npt.NDArray[np.float64]: ...
    @property
    def object_ids(self) -> list[str]: ...
    @property
    def resolution(self) -> float:
        """Motion resolution of motion_valid and plan (samples per radian)."""

    def is_valid(self, q: JointVector) -> bool:
        """Within the joint limits and free of collisions (fast and conservative)."""

    def motion_valid(self, a: JointVector, b: JointVector, *, resolution: float | None = None) -> bool:
        """The straight joint-space motion a -> b, tested every 1 / resolution radians."""

    def check(self, q: JointVector) -> dict[str, Any]:
        """valid, status ("valid", "outside_limits", "collision"), links, objects, contacts
        (first, second, kind) and message."""

    def plan(
        self,
        start: JointVector,
        goals: JointVector | npt.NDArray[np.float64] | Sequence[JointVector],
        *,
        seed: int = 0,
        range: float = 1.0,
        time_limit: float = 1.0,
        max_iterations: int = 100000,
        resolution: float | None = None,
        domain_radius: float | None = None,
        rate_hz: float = 100.0,
        velocity_scale: float = 1.0,
        acceleration_scale: float = 1.0,
    ) -> dict[str, Any]:
        """RRT-Connect with dynamic-domain sampling (``domain_radius`` in rad, 4 by default,
        0 for off), then shortcutting, time parameterisation and a final check at 64 samples
        per radian: status, solved, message, path (N, 7), raw_path, iterations, nodes,
        steps, redrawn, goal_index, planning_time, simplify_time (s), length_before, length_after (rad),
        contacts, trajectory (times, positions, velocities, accelerations) or None."""

Checker = PlanningScene

Pose = npt.NDArray[np.float64]
"""A 4x4 homogeneous transform (float64)."""
Mask = npt.NDArray[np.bool_]
"""An (H, W) bool mask."""
Step = tuple[str, Pose, str]
"""(name, world_from_hand 4x4, gripper "open" | "closed")."""

HAMMER_CONSTRAINTS: str
"""The oracle's constraint template of the shipped hammer example."""
ABLATIONS: tuple[str, ...]
"""The ablations PipelineSettings accepts."""

class CameraFrame:
    """One camera's registered colour and depth with its intrinsics and pose (validated;
    attributes are read-only copies)."""

    def __init__(
        self,
        name: str,
        rgb: npt.NDArray[np.uint8],
        depth: npt.ArrayLike,
        K: npt.ArrayLike,
        world_from_camera: npt.ArrayLike,
        *,
        stamp_ns: int = 0,
    ) -> None:
        """rgb (H, W, 3) uint8, depth (H, W) metres (0 or NaN = none), K 3x3 without skew,
        world_from_camera 4x4 (optical frame). Raises GeometryError naming the argument."""
    @property
    def name(self) -> str: ...
    @property
    def stamp_ns(self) -> int: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def rgb(self) -> npt.NDArray[np.uint8]: ...
    @property
    def depth(self) -> npt.NDArray[np.float32]: ...
    @property
    def K(self) -> npt.NDArray[np.float64]: ...
    @property
    def world_from_camera(self) -> Pose: ...

class Observation:
    """One moment of a capture: cameras (the first is the pipeline's), joint state, world frame."""

    def __init__(
        self,
        cameras: Sequence[CameraFrame],
        joint_state: dict[str, float] | None = None,
        *,
        world_frame: str = "world",
        stamp_ns: int = 0,
    ) -> None: ...
    @property
    def cameras(self) -> list[CameraFrame]: ...
    @property
    def joint_state(self) -> dict[str, float] | None: ...
    @property
    def world_frame(self) -> str: ...
    @property
    def stamp_ns(self) -> int: ...

def open_capture(path: str | Path, frame: int = 0, world_frame: str | None = None) -> Observation:
    """A capture folder or MCAP file (ROS 2 or Foxglove): frame ``frame`` of every camera."""

def write_capture(
    path: str | Path,
    cameras: Sequence[CameraFrame],
    joint_state: dict[str, float] | None = None,
    stamp_ns: int = 0,
    *,
    world_frame: str = "world",
) -> None:
    """Writes copa's ROS 2 MCAP capture (colour, 32FC1 depth, camera infos, /tf, joint state)."""

class OracleTask:
    """What the oracle answers: the part to grasp, the task parts (grasped object's first) and
    the constraint template ({name} = element label, {name.id} = its id)."""

    def __init__(self, grasp_part: str, task_parts: Sequence[str], constraints: str) -> None: ...
    @property
    def grasp_part(self) -> str: ...
    @property
    def task_parts(self) -> list[str]: ...
    @property
    def constraints(self) -> str: ...

class PipelineSettings:
    """Seed of every random choice and the ablation: none, no_coarse_to_fine, no_constraints,
    rule_based (ValueError otherwise)."""

    def __init__(self, seed: int = 0, ablation: str = "none") -> None: ...
    @property
    def seed(self) -> int: ...
    @property
    def ablation(self) -> str: ...
    @staticmethod
    def ablations() -> list[str]: ...

class Vlm:
    """A vision-language model client: a provider, a replayed transcript or the oracle."""

    @staticmethod
    def open(spec: str, transcript: str | Path | None = None) -> Vlm:
        """openai:MODEL, anthropic:MODEL, gemini:MODEL, openai-compatible:URL:MODEL or
        replay:FILE.jsonl; keys from the environment; exchanges recorded to ``transcript``."""
    @staticmethod
    def oracle(
        camera: CameraFrame,
        parts: dict[str, Mask],
        task: OracleTask,
        settings: PipelineSettings,
        transcript: str | Path | None = None,
        arm: Mask | None = None,
    ) -> Vlm:
        """The ground-truth oracle on ``camera``'s view (robot pixels ``arm`` left out)."""

class Grasp:
    """A task-oriented grasp P0 with its pre-grasp and lift poses."""

    @property
    def world_from_hand(self) -> Pose: ...
    @property
    def pre_grasp(self) -> Pose: ...
    @property
    def lift(self) -> Pose: ...
    @property
    def width(self) -> float: ...
    @property
    def score(self) -> float: ...
    @property
    def object(self) -> int: ...
    @property
    def object_name(self) -> str: ...
    @property
    def part(self) -> int: ...
    @property
    def part_name(self) -> str: ...
    @property
    def part_mask(self) -> Mask: ...
    @property
    def object_mask(self) -> Mask: ...
    @property
    def kept(self) -> int: ...
    @property
    def candidates(self) -> int: ...
    @property
    def camera_name(self) -> str: ...
    def held_moved(self, in_hand: Pose) -> Grasp:
        """The grasp for an object held ``in_hand`` away from where it put it (``Hold.in_hand``)."""
    def write_images(self, dir: str | Path) -> None:
        """Writes the grasping stage's images (Set-of-Mark, candidates)."""

class Motion:
    """The post-grasp poses P1..PN and how they were found."""

    @property
    def steps(self) -> list[Step]: ...
    @property
    def alternatives(self) -> list[list[Step]]: ...
    @property
    def constraints(self) -> list[str]: ...
    @property
    def actions(self) -> list[str]: ...
    @property
    def loss(self) -> float | None: ...
    @property
    def elements(self) -> list[dict[str, Any]]:
        """name, id, kind ("vector" | "surface"), point, direction, object, part, grasped; a vector
        also has tail and tip, and its point is the tip (what ``Point N`` constrains)."""
    def held_moved(self, in_hand: Pose) -> Motion:
        """The hand poses for an object held ``in_hand`` away from where the grasp put it: P1
        moved so the object reaches its solved pose, the follow-up actions applied again from it."""
    def write_images(self, dir: str | Path) -> None: ...

class Hold:
    """How the grasped object sits in the hand (:func:`measure_hold`)."""

    @property
    def in_hand(self) -> Pose:
        """``hand_from_object = in_hand @ hand_from_object_assumed``; identity for a rigid grasp."""
    @property
    def shift(self) -> float: ...
    @property
    def turn(self) -> float: ...
    @property
    def object_moved(self) -> float:
        """Metres the object moved in the world between the views (0 for a fixed part held)."""
    @property
    def rms(self) -> float: ...
    @property
    def inlier_fraction(self) -> float: ...
    @property
    def iterations(self) -> int: ...

def measure_hold(
    grasp: Grasp,
    camera: CameraFrame,
    hand: Pose,
    *,
    arm: Mask | None = None,
    others: Sequence[CameraFrame] | None = None,
    min_fraction: float | None = None,
    max_rms: float | None = None,
    max_shift: float | None = None,
    max_turn: float | None = None,
) -> Hold:
    """Registers the grasp view's points of the object to ``camera``'s (taken with the TCP at
    ``hand``, the object in the hand). Raises PipelineError (stage modelling) when untrusted:
    fewer than ``min_fraction`` of the points paired (default 0.25), a root mean square distance
    over ``max_rms`` m (default 0.0012, for noise-free depth: raise it for a real sensor), or a
    move over ``max_shift`` m (0.05) or ``max_turn`` rad (40 degrees)."""

class Execution:
    """A checked joint trajectory through named configurations."""

    @property
    def grasp_candidate(self) -> int | None: ...
    @property
    def grasp(self) -> Grasp | None: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def times(self) -> npt.NDArray[np.float64]: ...
    @property
    def positions(self) -> npt.NDArray[np.float64]: ...
    @property
    def velocities(self) -> npt.NDArray[np.float64]: ...
    @property
    def configurations(self) -> list[tuple[str, npt.NDArray[np.float64], str]]: ...
    @property
    def start(self) -> npt.NDArray[np.float64]: ...
    @property
    def hand_path(self) -> npt.NDArray[np.float64]: ...
    @property
    def ik_seconds(self) -> float: ...
    @property
    def plan_seconds(self) -> float: ...
    @property
    def alternative(self) -> int | None: ...
    @property
    def duration(self) -> float: ...

class RunResult:
    """What run() produced."""

    grasp: Grasp
    motion: Motion
    execution: Execution | None
    plan_json: str

def grasp(
    vlm: Vlm,
    instruction: str,
    camera: CameraFrame,
    settings: PipelineSettings,
    *,
    arm: Mask | None = None,
    others: list[CameraFrame] | None = None,
) -> Grasp:
    """Task-oriented grasping on ``camera``'s view, the robot's pixels ``arm`` left out; the
    grippers of the proposals must miss the points of the ``others`` cameras too (raises
    PipelineError with the stage)."""

def motion(
    vlm: Vlm,
    instruction: str,
    camera: CameraFrame,
    grasp: Grasp,
    settings: PipelineSettings,
    same_view: bool = False,
    arm: Mask | None = None,
    hand: Pose | None = None,
) -> Motion:
    """Task-aware motion planning on O1 (``same_view``: the grasp's own camera, grasp applied;
    ``arm``: the robot's pixels, left out, an object next to them counts as held; ``hand``: the
    TCP pose when ``camera`` saw the scene, default the grasp's lift pose)."""

def plan_grasp(
    camera: CameraFrame,
    grasp: Grasp,
    start: JointVector | None = None,
    others: Sequence[CameraFrame] | None = None,
    seed: int = 0,
    *,
    arm: Mask | None = None,
    velocity_scale: float = 1.0,
    acceleration_scale: float = 1.0,
) -> Execution:
    """start (None: the ready pose) -> pre-grasp -> grasp -> lift; the gripper closes at "grasp";
    the robot's own points at ``start`` (and the pixels ``arm``) are left out. The trajectory is
    timed at ``velocity_scale`` and ``acceleration_scale`` (in (0, 1]) of the Panda's limits."""

def plan_motion(
    camera: CameraFrame,
    grasp: Grasp,
    motion: Motion,
    start: JointVector,
    others: Sequence[CameraFrame] | None = None,
    seed: int = 0,
    arm: Mask | None = None,
    *,
    velocity_scale: float = 1.0,
    acceleration_scale: float = 1.0,
    straight_actions: bool = True,
) -> Execution:
    """From the current configuration through P1..PN with the object attached; the robot's and
    the held object's own points are left out of the collision world. Timed as in
    ``plan_grasp``. With ``straight_actions`` the follow-up actions (P2 on) move the hand in a
    straight line, turning evenly, where IK can follow it; otherwise they are planned."""

def run(
    vlm: Vlm,
    instruction: str,
    capture: str | Path | Observation,
    out: str | Path | None = None,
    settings: PipelineSettings | None = None,
    after_grasp: str | Path | Observation | None = None,
    *,
    no_motion: bool = False,
) -> RunResult:
    """The whole ``copa run``; with ``out``: plan.json, plan.mcap and images/ there."""

class Robot:
    """A URDF serial chain: FK, Jacobian (rows omega then v, base frame), IK."""

    @staticmethod
    def panda() -> Robot:
        """copa's Panda, panda_link0 -> panda_hand_tcp."""
    @staticmethod
    def from_urdf(path: str | Path, base: str, tip: str) -> Robot: ...
    @property
    def dof(self) -> int: ...
    @property
    def base(self) -> str: ...
    @property
    def tip(self) -> str: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def lower(self) -> npt.NDArray[np.float64]: ...
    @property
    def upper(self) -> npt.NDArray[np.float64]: ...
    def fk(self, q: JointVector, link: str | None = None) -> Pose:
        """base_from_tip (or base_from_link for a link on the chain), 4x4."""
    def jacobian(self, q: JointVector) -> npt.NDArray[np.float64]:
        """(6, n): rows (omega, v) in the base frame, v of the tip frame's origin."""
    def ik(
        self,
        target: Pose,
        seed: JointVector | None = None,
        *,
        position_tolerance: float = 1e-5,
        rotation_tolerance: float = 1e-5,
        max_tries: int = 200,
        time_limit: float | None = None,
        random_seed: int = 0,
    ) -> tuple[npt.NDArray[np.float64], dict[str, Any]]:
        """(q, report); raises IkError with the residual when it fails."""

class Constraints:
    """Constraints parsed and checked against their elements."""

    @property
    def constraints(self) -> list[str]: ...
    @property
    def actions(self) -> list[str]: ...
    def to_text(self) -> str: ...
    def to_json(self) -> str: ...
    def __len__(self) -> int: ...

def parse_constraints(text: str, elements: Sequence[dict[str, Any]] | dict[str, Any]) -> Constraints:
    """The reference text form or JSON; ConstraintError names the line and the reason."""

def solve(elements: Sequence[dict[str, Any]] | dict[str, Any], constraints: Constraints | str) -> dict[str, Any]:
    """status, converged, loss, residuals, transform, pose (hand after), hand_before, steps."""
