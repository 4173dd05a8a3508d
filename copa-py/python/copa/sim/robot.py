"""The Panda for MuJoCo, generated from copa's own URDF and fitted collision spheres.

The kinematic tree (joint origins, axes, limits, the mimic finger) is read from ``panda.urdf`` with
``xml.etree``; nothing about the arm's geometry is written here by hand except what the URDF leaves
out: the links' masses (approximate published values) and their contact shapes, which are the
project's coarse fitted spheres (``collision_spheres.json``) for the arm and the hand, and box pads
for the fingers (the official meshes are not shipped). Every arm joint gets a position actuator; the
two fingers get one position actuator each and are tied together by an equality, as the URDF's
``mimic`` says. Gravity is compensated on every robot body, like the real arm's controller does.

All lengths are metres, angles radians; the MuJoCo world frame is the robot base frame
(``panda_link0``), z up.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Approximate link masses (kg), after Franka's published dynamic parameters; the URDF carries none.
LINK_MASS = {
    "panda_link0": 2.8,
    "panda_link1": 4.0,
    "panda_link2": 0.65,
    "panda_link3": 3.2,
    "panda_link4": 3.6,
    "panda_link5": 1.2,
    "panda_link6": 1.7,
    "panda_link7": 0.75,
    "panda_hand": 0.73,
    "panda_leftfinger": 0.015,
    "panda_rightfinger": 0.015,
}

#: Position gains (N m / rad) of the arm actuators, joints 1..7; damping is a tenth of the gain.
ARM_KP = (4500.0, 4500.0, 3500.0, 3500.0, 2000.0, 2000.0, 2000.0)

#: The geom name prefix of every robot geom (the harness's arm mask is every geom with it).
ROBOT_PREFIX = "robot/"

#: The arm joints in order.
ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))

#: The finger joints.
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")


@dataclass
class UrdfJoint:
    """One URDF joint: parent and child links, origin, axis, type and limits."""

    name: str
    kind: str
    parent: str
    child: str
    xyz: np.ndarray
    rpy: np.ndarray
    axis: np.ndarray
    lower: float = 0.0
    upper: float = 0.0
    velocity: float = 0.0
    effort: float = 0.0
    mimic: str | None = None

    def origin(self) -> np.ndarray:
        """The 4x4 ``parent_from_joint`` transform of the origin (before the joint moves)."""
        t = np.eye(4)
        t[:3, :3] = rpy_matrix(self.rpy)
        t[:3, 3] = self.xyz
        return t


@dataclass
class Urdf:
    """The parsed URDF: joints in file order, indexed by child link."""

    name: str
    joints: list[UrdfJoint] = field(default_factory=list)

    def joint(self, name: str) -> UrdfJoint:
        """The joint called ``name``; KeyError names it when absent."""
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(f"the URDF has no joint '{name}'")

    def children(self, link: str) -> list[UrdfJoint]:
        """The joints whose parent is ``link``, in file order."""
        return [j for j in self.joints if j.parent == link]

    def chain(self, base: str, tip: str) -> list[UrdfJoint]:
        """The joints from ``base`` to ``tip``; ValueError when ``tip`` is not below ``base``."""
        by_child = {j.child: j for j in self.joints}
        out: list[UrdfJoint] = []
        link = tip
        while link != base:
            j = by_child.get(link)
            if j is None:
                raise ValueError(f"link '{tip}' is not below '{base}' in the URDF")
            out.append(j)
            link = j.parent
        return out[::-1]

    def fk(self, q: np.ndarray, tip: str = "panda_hand_tcp", base: str = "panda_link0") -> np.ndarray:
        """``base_from_tip`` (4x4) at the movable joints' values ``q`` (in chain order)."""
        t = np.eye(4)
        k = 0
        for j in self.chain(base, tip):
            t = t @ j.origin()
            if j.kind in ("revolute", "continuous"):
                m = np.eye(4)
                m[:3, :3] = axis_angle_matrix(j.axis, float(q[k]))
                t = t @ m
                k += 1
            elif j.kind == "prismatic":
                m = np.eye(4)
                m[:3, 3] = j.axis * float(q[k])
                t = t @ m
                k += 1
        return t


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """The URDF's fixed-axis roll-pitch-yaw rotation, ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation about the unit ``axis`` by ``angle`` radians."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def matrix_quat(r: np.ndarray) -> np.ndarray:
    """A rotation matrix as a unit quaternion (w, x, y, z), MuJoCo's order."""
    w = math.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = math.sqrt(max(0.0, 1.0 + r[0, 0] - r[1, 1] - r[2, 2])) / 2
    y = math.sqrt(max(0.0, 1.0 - r[0, 0] + r[1, 1] - r[2, 2])) / 2
    z = math.sqrt(max(0.0, 1.0 - r[0, 0] - r[1, 1] + r[2, 2])) / 2
    x = math.copysign(x, r[2, 1] - r[1, 2])
    y = math.copysign(y, r[0, 2] - r[2, 0])
    z = math.copysign(z, r[1, 0] - r[0, 1])
    q = np.array([w, x, y, z])
    return q / np.linalg.norm(q)


def _floats(text: str | None, n: int, default: float = 0.0) -> np.ndarray:
    if text is None:
        return np.full(n, default)
    vals = [float(v) for v in text.split()]
    if len(vals) != n:
        raise ValueError(f"expected {n} numbers, got '{text}'")
    return np.array(vals)


def parse_urdf(path: str | Path) -> Urdf:
    """Reads the joints of a URDF file (links' geometry is not needed here).

    Raises ValueError naming the joint and attribute when a number is malformed, and OSError when
    the file cannot be read.
    """
    root = ET.parse(str(path)).getroot()
    urdf = Urdf(name=root.get("name", "robot"))
    for j in root.iter("joint"):
        name = j.get("name", "?")
        try:
            parent = j.find("parent")
            child = j.find("child")
            if parent is None or child is None:
                raise ValueError("missing parent or child")
            origin = j.find("origin")
            axis = j.find("axis")
            limit = j.find("limit")
            mimic = j.find("mimic")
            joint = UrdfJoint(
                name=name,
                kind=j.get("type", "fixed"),
                parent=parent.get("link", ""),
                child=child.get("link", ""),
                xyz=_floats(origin.get("xyz") if origin is not None else None, 3),
                rpy=_floats(origin.get("rpy") if origin is not None else None, 3),
                axis=_floats(axis.get("xyz") if axis is not None else "1 0 0", 3),
                mimic=mimic.get("joint") if mimic is not None else None,
            )
            if limit is not None:
                joint.lower = float(limit.get("lower", "0"))
                joint.upper = float(limit.get("upper", "0"))
                joint.velocity = float(limit.get("velocity", "0"))
                joint.effort = float(limit.get("effort", "0"))
        except ValueError as e:
            raise ValueError(f"{path}: joint '{name}': {e}") from None
        urdf.joints.append(joint)
    return urdf


def _fmt(v) -> str:
    return " ".join(f"{float(x):.10g}" for x in v)


def _sphere_geoms(link: str, spheres: list[list[float]], rgba: str) -> list[str]:
    out = []
    for k, (x, y, z, r) in enumerate(spheres):
        out.append(
            f'<geom name="{ROBOT_PREFIX}{link}/{k}" type="sphere" size="{r:.5f}" '
            f'pos="{x:.5f} {y:.5f} {z:.5f}" rgba="{rgba}" class="robot"/>'
        )
    return out


def _finger_geoms(link: str, side: float) -> list[str]:
    """A finger: an outer plate and an inner friction pad, in the finger's frame.

    The pads' inner faces meet at y = 0 when the finger joint is 0; they span the last 2.2 cm
    before the fingertip (the TCP is 4.5 cm past the finger joint origin). Pad and plate are
    1.2 cm thick together and 2 cm wide, Franka's published finger dimensions (the ones copa's
    grasp proposals assume), so a finger fits where the proposals say it does.
    """
    s = side
    return [
        f'<geom name="{ROBOT_PREFIX}{link}/plate" type="box" size="0.010 0.004 0.024" '
        f'pos="0 {s * 0.008:.4f} 0.022" rgba="0.85 0.85 0.85 1" class="robot"/>',
        f'<geom name="{ROBOT_PREFIX}{link}/pad" type="box" size="0.009 0.002 0.012" '
        f'pos="0 {s * 0.002:.4f} 0.034" rgba="0.2 0.2 0.2 1" class="pad"/>',
    ]


def panda_mjcf_body(urdf_path: str | Path, spheres_path: str | Path, base_pos=(0.0, 0.0, 0.0)) -> tuple[str, str, str]:
    """The Panda as MJCF fragments: ``(default, body, actuator_and_equality)``.

    ``default`` holds the robot's geom classes, ``body`` the kinematic tree under a body at
    ``base_pos``, the last the actuators and the finger equality. Bodies are named after the URDF
    links, joints after the URDF joints; the TCP is a site ``panda_hand_tcp``.
    """
    urdf = parse_urdf(urdf_path)
    data = json.loads(Path(spheres_path).read_text())
    links = {entry["link"]: entry for entry in data.get("links", [])}

    def inertial(link: str) -> str:
        mass = LINK_MASS.get(link, 0.01)
        entry = links.get(link)
        if entry is None:
            return f'<inertial pos="0 0 0" mass="{mass}" diaginertia="1e-4 1e-4 1e-4"/>'
        x, y, z, r = entry["bound"]
        i = max(0.4 * mass * r * r, 1e-6)
        return f'<inertial pos="{x:.5f} {y:.5f} {z:.5f}" mass="{mass}" diaginertia="{i:.6g} {i:.6g} {i:.6g}"/>'

    def geoms(link: str) -> list[str]:
        if link == "panda_leftfinger":
            return _finger_geoms(link, 1.0)
        if link == "panda_rightfinger":
            return _finger_geoms(link, -1.0)
        entry = links.get(link)
        if entry is None:
            return []
        rgba = "0.95 0.95 0.95 1" if link not in ("panda_hand", "panda_link7") else "0.3 0.3 0.3 1"
        return _sphere_geoms(link, entry["coarse"], rgba)

    def body(link: str, indent: str) -> list[str]:
        out: list[str] = []
        out.append(indent + inertial(link))
        for g in geoms(link):
            out.append(indent + g)
        if link == "panda_hand_tcp":
            out.append(indent + '<site name="panda_hand_tcp" size="0.005" rgba="1 0 0 0"/>')
        for j in urdf.children(link):
            o = j.origin()
            quat = matrix_quat(o[:3, :3])
            out.append(f'{indent}<body name="{j.child}" pos="{_fmt(o[:3, 3])}" quat="{_fmt(quat)}" gravcomp="1">')
            sub = indent + "  "
            if j.kind in ("revolute", "continuous"):
                rng = f' range="{j.lower} {j.upper}"' if j.kind == "revolute" else ""
                out.append(
                    f'{sub}<joint name="{j.name}" type="hinge" axis="{_fmt(j.axis)}"{rng} '
                    f'armature="0.1" damping="1"/>'
                )
            elif j.kind == "prismatic":
                out.append(
                    f'{sub}<joint name="{j.name}" type="slide" axis="{_fmt(j.axis)}" '
                    f'range="{j.lower} {j.upper}" armature="0.05" damping="5"/>'
                )
            out.extend(body(j.child, sub))
            out.append(f"{indent}</body>")
        return out

    default = """
    <default class="robot">
      <geom contype="2" conaffinity="1" group="1" friction="0.8 0.01 0.001" solref="0.004 1"/>
    </default>
    <default class="pad">
      <geom contype="2" conaffinity="1" group="1" friction="1.5 0.05 0.002" condim="4" solref="0.004 1"
            solimp="0.95 0.99 0.001"/>
    </default>"""
    root = urdf.chain("panda_link0", "panda_link1")[0].parent
    lines = [f'<body name="{root}" pos="{_fmt(base_pos)}" gravcomp="1">']
    lines.extend(body(root, "  "))
    lines.append("</body>")

    acts = ["<actuator>"]
    for name, kp in zip(ARM_JOINTS, ARM_KP):
        j = urdf.joint(name)
        acts.append(
            f'  <position name="act_{name}" joint="{name}" kp="{kp}" kv="{kp / 10}" '
            f'ctrlrange="{j.lower} {j.upper}" forcerange="{-j.effort} {j.effort}"/>'
        )
    for name in FINGER_JOINTS:
        j = urdf.joint(name)
        acts.append(
            f'  <position name="act_{name}" joint="{name}" kp="5000" kv="40" '
            f'ctrlrange="{j.lower} {j.upper}" forcerange="-70 70"/>'
        )
    acts.append("</actuator>")
    mimic = urdf.joint(FINGER_JOINTS[1]).mimic or FINGER_JOINTS[0]
    acts.append(
        f'<equality><joint joint1="{FINGER_JOINTS[1]}" joint2="{mimic}" polycoef="0 1 0 0 0" '
        f'solref="0.005 1"/></equality>'
    )
    return default, "\n".join(lines), "\n".join(acts)
