"""A MuJoCo world: the table, the Panda, two RGB-D cameras and a task's objects.

Frames and units: the world frame is the robot base frame (``panda_link0``), z up, metres; the table
top is the plane z = 0. Camera poses are given as ``world_from_camera`` in copa's optical convention
(x right, y down, z forward); MuJoCo's cameras look along their -z with y up, and the conversion
happens here. Depth images are float32 metres along the optical axis, NaN where nothing was hit.
Segmentation maps each pixel to a geom; geoms are named ``<part>#<k>`` for object parts and
``robot/...`` for the robot, so a part's mask is the union of its geoms' pixels.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from copa.sim.robot import ARM_JOINTS, FINGER_JOINTS, ROBOT_PREFIX, panda_mjcf_body

#: Image size the pipeline is tuned for.
WIDTH, HEIGHT = 640, 480
#: Focal length in pixels at 640x480 (the shipped example capture's).
FOCAL = 600.0
#: The arm's start configuration (the hand above the table, fingers down, open).
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
#: Finger opening per finger when open / closed (m).
OPEN, CLOSED = 0.04, 0.0


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``world_from_camera`` (optical frame) of a camera at ``eye`` looking at ``target``."""
    eye = np.asarray(eye, float)
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = x, y, z, eye
    return t


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole camera of the world: name, pose and image size (fx = fy, centred principal point)."""

    name: str
    world_from_camera: np.ndarray
    width: int = WIDTH
    height: int = HEIGHT

    @property
    def K(self) -> np.ndarray:
        """The 3x3 intrinsics, focal length scaled with the width."""
        f = FOCAL * self.width / WIDTH
        return np.array([[f, 0, (self.width - 1) / 2], [0, f, (self.height - 1) / 2], [0, 0, 1.0]])

    @property
    def fovy_deg(self) -> float:
        """MuJoCo's vertical field of view."""
        f = self.K[1, 1]
        return math.degrees(2 * math.atan(self.height / 2 / f))


def default_cameras(width: int = WIDTH, height: int = HEIGHT) -> list[CameraSpec]:
    """Two cameras at opposite ends of the table, both looking at the workspace.

    ``front`` (the pipeline's view, across the table facing the robot, as in the shipped example
    capture) and ``back`` (behind and above the robot's base, looking forward).
    """
    return [
        CameraSpec("front", look_at((1.05, 0.0, 0.62), (0.5, 0.0, 0.0)), width, height),
        CameraSpec("back", look_at((-0.2, -0.7, 1.1), (0.55, 0.05, 0.0)), width, height),
    ]


def find_robot_dir() -> Path:
    """The folder holding ``panda.urdf`` and ``collision_spheres.json``.

    ``COPA_ROBOT_DIR`` when set; otherwise ``fixtures/robots/panda`` in the first of the current
    directory and its parents that has it. FileNotFoundError says where it looked.
    """
    env = os.environ.get("COPA_ROBOT_DIR")
    if env:
        return Path(env)
    here = Path.cwd().resolve()
    for d in (here, *here.parents):
        p = d / "fixtures" / "robots" / "panda"
        if (p / "panda.urdf").is_file():
            return p
    raise FileNotFoundError(
        "no fixtures/robots/panda/panda.urdf in the current directory or its parents; set COPA_ROBOT_DIR"
    )


def mjcf(
    objects_xml: str, cameras: list[CameraSpec], robot_dir: Path | None = None, assets: str = "", contact: str = ""
) -> str:
    """The whole world as MJCF text: options, table, lights, cameras, robot, ``objects_xml`` and
    the ``contact`` section's pairs and exclusions."""
    robot_dir = robot_dir or find_robot_dir()
    default, body, actuators = panda_mjcf_body(robot_dir / "panda.urdf", robot_dir / "collision_spheres.json")
    width = max(c.width for c in cameras)
    height = max(c.height for c in cameras)
    cams = []
    for c in cameras:
        m = c.world_from_camera.copy()
        # MuJoCo's camera: x right, y up, looking along -z.
        x, y = m[:3, 0], -m[:3, 1]
        cams.append(
            f'<camera name="{c.name}" pos="{" ".join(f"{v:.6f}" for v in m[:3, 3])}" '
            f'xyaxes="{" ".join(f"{v:.6f}" for v in (*x, *y))}" fovy="{c.fovy_deg:.6f}"/>'
        )
    return f"""<mujoco model="copa-sim">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <size memory="64M"/>
  <visual>
    <global offwidth="{width}" offheight="{height}"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.45 0.45 0.45" specular="0 0 0"/>
    <map znear="0.02" zfar="10"/>
  </visual>
  <asset>{assets}</asset>
  <default>
    <default class="object">
      <geom contype="1" conaffinity="3" friction="1.0 0.01 0.001" condim="4" solref="0.004 1"/>
    </default>
    {default}
  </default>
  <worldbody>
    <light pos="0.5 0 2.0" dir="0 0 -1" castshadow="false" diffuse="0.35 0.35 0.35"/>
    <geom name="table#0" type="box" size="0.75 0.6 0.025" pos="0.45 0 -0.025" rgba="0.67 0.59 0.47 1"
          class="object"/>
    {"".join(cams)}
    {body}
    {objects_xml}
  </worldbody>
  <contact>{contact}</contact>
  {actuators}
</mujoco>
"""


class World:
    """A loaded MuJoCo world with rendering, ground-truth masks and a position controller.

    ``xml`` is the MJCF text (see :func:`mjcf`); ``cameras`` the camera specs it was built with.
    """

    def __init__(self, xml: str, cameras: list[CameraSpec]):
        import mujoco

        self.mj = mujoco
        self.xml = xml
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.cameras = {c.name: c for c in cameras}
        self._renderers: dict[tuple[int, int], object] = {}
        m = self.model
        self.arm_qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in ARM_JOINTS])
        self.arm_dof = np.array([m.jnt_dofadr[m.joint(n).id] for n in ARM_JOINTS])
        self.finger_qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in FINGER_JOINTS])
        self.arm_act = np.array([m.actuator(f"act_{n}").id for n in ARM_JOINTS])
        self.finger_act = np.array([m.actuator(f"act_{n}").id for n in FINGER_JOINTS])
        self.tcp_site = m.site("panda_hand_tcp").id
        self.geom_part: dict[int, str] = {}
        self.robot_geoms: set[int] = set()
        for g in range(m.ngeom):
            name = m.geom(g).name
            if name.startswith(ROBOT_PREFIX):
                self.robot_geoms.add(g)
            elif "#" in name:
                self.geom_part[g] = name.split("#", 1)[0]
        self.monitors: list = []

    # -- state ---------------------------------------------------------------------------------
    def reset(self, q: np.ndarray = READY, opening: float = OPEN) -> None:
        """Puts the arm at ``q``, the fingers at ``opening``, the controls on them, and recomputes."""
        mj = self.mj
        mj.mj_resetData(self.model, self.data)
        self.data.qpos[self.arm_qpos] = q
        self.data.qpos[self.finger_qpos] = opening
        self.data.ctrl[self.arm_act] = q
        self.data.ctrl[self.finger_act] = opening
        mj.mj_forward(self.model, self.data)

    def joints(self) -> np.ndarray:
        """The arm's 7 joint positions (rad)."""
        return self.data.qpos[self.arm_qpos].copy()

    def joint_state(self) -> dict[str, float]:
        """Every robot joint's position, by URDF name."""
        out = {n: float(v) for n, v in zip(ARM_JOINTS, self.joints())}
        for n, a in zip(FINGER_JOINTS, self.finger_qpos):
            out[n] = float(self.data.qpos[a])
        return out

    def tcp(self) -> np.ndarray:
        """``world_from_tcp`` (4x4) from MuJoCo's state."""
        t = np.eye(4)
        t[:3, :3] = self.data.site_xmat[self.tcp_site].reshape(3, 3)
        t[:3, 3] = self.data.site_xpos[self.tcp_site]
        return t

    def body_pose(self, name: str) -> np.ndarray:
        """``world_from_body`` (4x4) of the body called ``name``."""
        b = self.model.body(name).id
        t = np.eye(4)
        t[:3, :3] = self.data.xmat[b].reshape(3, 3)
        t[:3, 3] = self.data.xpos[b]
        return t

    def joint_value(self, name: str) -> float:
        """The position of a 1-dof joint (metres or radians)."""
        return float(self.data.qpos[self.model.jnt_qposadr[self.model.joint(name).id]])

    def warnings(self) -> dict[str, int]:
        """MuJoCo's warning counters that are non-zero, by warning name."""
        out = {}
        for k in range(len(self.data.warning)):
            n = int(self.data.warning[k].number)
            if n:
                out[self.mj.mjtWarning(k).name] = n
        return out

    # -- stepping and control ------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advances the physics ``n`` steps, calling every monitor after each."""
        for _ in range(n):
            self.mj.mj_step(self.model, self.data)
            for m in self.monitors:
                m(self)

    def hold(self, seconds: float) -> None:
        """Keeps the current controls for ``seconds``."""
        self.step(max(1, int(round(seconds / self.model.opt.timestep))))

    def set_gripper(self, opening: float, seconds: float = 0.6) -> None:
        """Commands both fingers to ``opening`` (m each) and waits ``seconds``."""
        self.data.ctrl[self.finger_act] = opening
        self.hold(seconds)

    def follow(self, times: np.ndarray, positions: np.ndarray, settle: float = 0.3) -> float:
        """Tracks a joint trajectory with the position actuators: the reference is the trajectory
        linearly interpolated at the physics time, with its velocity fed forward (a position
        actuator's force is ``kp (ctrl - q) - kv qdot``, so the command leads the reference by
        ``kv / kp`` times the reference velocity: a PD law on position and velocity, which does
        not lag behind a moving reference), then the last point is held for ``settle`` seconds.
        Returns the largest joint tracking error (rad) seen along the way.
        """
        times = np.asarray(times, float)
        positions = np.asarray(positions, float)
        if len(times) == 0:
            return 0.0
        dt = self.model.opt.timestep
        t0 = times[0]
        steps = int(math.ceil((times[-1] - t0) / dt))
        if len(times) > 1:
            span = np.maximum(np.diff(times), 1e-9)[:, None]
            slopes = np.diff(positions, axis=0) / span
        else:
            slopes = np.zeros((1, positions.shape[1]))
        lead = np.asarray(self.model.actuator_biasprm[self.arm_act, 2], float) / np.maximum(
            np.asarray(self.model.actuator_gainprm[self.arm_act, 0], float), 1e-9
        )
        worst = 0.0
        for k in range(steps + 1):
            t = t0 + k * dt
            ref = np.array([np.interp(t, times, positions[:, j]) for j in range(7)])
            seg = min(max(int(np.searchsorted(times, t, side="right")) - 1, 0), len(slopes) - 1)
            vel = slopes[seg] if t < times[-1] else np.zeros(7)
            # biasprm[2] is -kv: the lead kv / kp is its negation over the gain.
            self.data.ctrl[self.arm_act] = ref - lead * vel
            self.step()
            worst = max(worst, float(np.max(np.abs(self.joints() - ref))))
        self.data.ctrl[self.arm_act] = positions[-1]
        self.hold(settle)
        return worst

    # -- rendering -----------------------------------------------------------------------------
    def _renderer(self, width: int, height: int):
        key = (width, height)
        if key not in self._renderers:
            self._renderers[key] = self.mj.Renderer(self.model, height, width)
        return self._renderers[key]

    def render(self, camera: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Colour (H, W, 3) uint8, depth (H, W) float32 metres (NaN: no hit) and geom ids (H, W)
        int32 (-1: background) seen by ``camera``."""
        spec = self.cameras[camera]
        r = self._renderer(spec.width, spec.height)
        r.update_scene(self.data, camera)
        rgb = r.render().copy()
        r.enable_depth_rendering()
        r.update_scene(self.data, camera)
        depth = r.render().astype(np.float32).copy()
        r.disable_depth_rendering()
        r.enable_segmentation_rendering()
        r.update_scene(self.data, camera)
        seg = r.render().copy()
        r.disable_segmentation_rendering()
        geom_type = int(self.mj.mjtObj.mjOBJ_GEOM)
        ids = np.where(seg[..., 1] == geom_type, seg[..., 0], -1).astype(np.int32)
        depth[ids < 0] = np.nan
        return rgb, depth, ids

    def part_masks(self, ids: np.ndarray) -> dict[str, np.ndarray]:
        """One boolean mask per object part visible in a geom-id image (the table included)."""
        out: dict[str, np.ndarray] = {}
        for g, part in self.geom_part.items():
            m = ids == g
            if m.any():
                out[part] = out[part] | m if part in out else m
        return out

    def robot_mask(self, ids: np.ndarray) -> np.ndarray:
        """The pixels that show the robot."""
        if not self.robot_geoms:
            return np.zeros(ids.shape, bool)
        return np.isin(ids, np.fromiter(self.robot_geoms, dtype=np.int32))

    def close(self) -> None:
        """Frees the renderers' GL contexts."""
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()
