"""The ten task scenes: counterparts of the CoPa paper's tasks, built from primitives with named parts.

Every task makes seeded variations (:meth:`Task.variation`): object sizes, colours and poses change,
and a distractor is placed. A variation holds the MJCF of its objects, the instruction, the oracle's
answer key (the part to grasp, the task-relevant parts and the constraint template in the paper's
constraint language, with ``{part}`` / ``{part.id}`` placeholders that copa's oracle fills with the
element labels it hands out), and the success test, which reads only the physics state.

World frame = robot base frame, z up, metres; the table top is z = 0 and the robot stands at the
origin facing +x. Geoms are named ``<part>#<k>``: the harness's ground-truth masks are unions of a
part's geoms in the segmentation image.

Numbers in the constraint templates are centimetres, as the paper's constraint text writes them;
target boxes are computed from the ground-truth pose of the target object (what a model that reads
the scene correctly would write).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

# Colours (RGBA strings) that stand apart from the table's light brown.
PALETTE = {
    "red": "0.80 0.15 0.15 1",
    "blue": "0.15 0.30 0.80 1",
    "green": "0.15 0.60 0.20 1",
    "yellow": "0.90 0.80 0.10 1",
    "purple": "0.55 0.20 0.70 1",
    "orange": "0.95 0.50 0.10 1",
    "teal": "0.10 0.60 0.60 1",
    "pink": "0.95 0.45 0.70 1",
    "grey": "0.45 0.45 0.50 1",
    "dark": "0.15 0.15 0.18 1",
    "white": "0.95 0.95 0.95 1",
    "silver": "0.75 0.75 0.80 1",
}


def _c(v: float) -> str:
    return f"{v:.5g}"


def _vec(v) -> str:
    return " ".join(_c(float(x)) for x in v)


@dataclass
class Geom:
    """One primitive of a body: ``part`` names the ground-truth part it belongs to."""

    part: str
    kind: str
    size: tuple
    pos: tuple = (0.0, 0.0, 0.0)
    rgba: str = PALETTE["grey"]
    euler: tuple = (0.0, 0.0, 0.0)
    mass: float | None = None
    extra: str = ""


@dataclass
class Body:
    """A body of a scene: free (a loose object), fixed, or on a slide/hinge joint."""

    name: str
    pos: tuple
    geoms: list[Geom]
    yaw: float = 0.0
    free: bool = True
    joint: str = ""
    children: list["Body"] = field(default_factory=list)

    def xml(self, counter: dict[str, int]) -> str:
        """The body's MJCF; ``counter`` numbers geoms per part across the scene."""
        quat = (math.cos(self.yaw / 2), 0.0, 0.0, math.sin(self.yaw / 2))
        out = [f'<body name="{self.name}" pos="{_vec(self.pos)}" quat="{_vec(quat)}">']
        if self.free:
            out.append(f'<freejoint name="{self.name}"/>')
        if self.joint:
            out.append(self.joint)
        for g in self.geoms:
            k = counter.get(g.part, 0)
            counter[g.part] = k + 1
            mass = f' mass="{g.mass}"' if g.mass is not None else ""
            out.append(
                f'<geom name="{g.part}#{k}" type="{g.kind}" size="{_vec(g.size)}" pos="{_vec(g.pos)}" '
                f'euler="{_vec(g.euler)}" rgba="{g.rgba}" class="object"{mass} {g.extra}/>'
            )
        for c in self.children:
            out.append(c.xml(counter))
        out.append("</body>")
        return "\n".join(out)


@dataclass
class Variation:
    """One seeded instance of a task."""

    task: str
    seed: int
    instruction: str
    rule_instruction: str
    bodies: list[Body]
    grasp_part: str
    task_parts: list[str]
    constraints: str
    #: Ground-truth numbers the success test and scripted states use (positions, joint names).
    truth: dict
    success: Callable[["object", "Variation"], bool]
    scripted: Callable[["object", "Variation"], None]
    #: Whether the episode should watch a quantity during execution (name -> function of the world).
    watch: dict[str, Callable[["object"], float]] = field(default_factory=dict)
    #: The fraction of the Panda's velocity and acceleration limits the post-grasp motion is timed
    #: at: a kettle is tipped slowly, or the water is flung out rather than poured.
    motion_speed: float = 1.0

    def objects_xml(self) -> str:
        """The MJCF of every body of the scene."""
        counter: dict[str, int] = {}
        return "\n".join(b.xml(counter) for b in self.bodies)

    def contact_xml(self) -> str:
        """Contact exclusions: a part on a joint (a nail, a button's cap, a drawer) does not
        collide with the body it is mounted in; its joint and range hold it there. (A fixed body
        is welded to the world, where MuJoCo's parent filter does not apply, so the nail would
        stand on its block and the cap on its base.)"""
        out = []

        def walk(b: Body) -> None:
            for c in b.children:
                if c.joint:
                    out.append(f'<exclude body1="{b.name}" body2="{c.name}"/>')
                walk(c)

        for b in self.bodies:
            walk(b)
        return "\n".join(out)


def _box(part, half, pos=(0, 0, 0), rgba=PALETTE["grey"], **kw) -> Geom:
    return Geom(part, "box", tuple(half), tuple(pos), rgba, **kw)


def _distractor(rng: np.random.Generator, avoid: list[tuple[float, float]]) -> Body:
    """A block or a can somewhere on the table, clear of the ``avoid`` points by 14 cm."""
    for _ in range(100):
        x, y = rng.uniform(0.35, 0.72), rng.uniform(-0.32, 0.32)
        if all(math.hypot(x - a, y - b) > 0.14 for a, b in avoid):
            break
    colour = PALETTE[str(rng.choice(["purple", "teal", "orange", "pink"]))]
    if rng.random() < 0.5:
        h = rng.uniform(0.02, 0.04)
        g = _box("distractor", (0.025, 0.025, h), (0, 0, h), colour, mass=0.1)
    else:
        h = rng.uniform(0.03, 0.05)
        g = Geom("distractor", "cylinder", (0.025, h), (0, 0, h), colour, mass=0.1)
    return Body("distractor", (x, y, 0.0), [g], yaw=float(rng.uniform(-1, 1)))


def _box_text(lo, hi) -> str:
    """A constraint's box corners in centimetres."""
    lo_cm = ", ".join(f"{100 * v:.0f}" for v in lo)
    hi_cm = ", ".join(f"{100 * v:.0f}" for v in hi)
    return f"({lo_cm}) cm to ({hi_cm}) cm"


def _above(x: float, y: float, z0: float, z1: float, r: float = 0.01) -> str:
    return _box_text((x - r, y - r, z0), (x + r, y + r, z1))


def _point_in_local(world, body: str, local) -> np.ndarray:
    t = world.body_pose(body)
    return t[:3, :3] @ np.asarray(local, float) + t[:3, 3]


def _set_free(world, body: str, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
    m = world.model
    j = m.joint(body).id
    a = m.jnt_qposadr[j]
    world.data.qpos[a : a + 3] = pos
    world.data.qpos[a + 3 : a + 7] = quat
    world.data.qvel[m.jnt_dofadr[j] : m.jnt_dofadr[j] + 6] = 0
    world.mj.mj_forward(m, world.data)


def _set_joint(world, name: str, value: float) -> None:
    m = world.model
    world.data.qpos[m.jnt_qposadr[m.joint(name).id]] = value
    world.mj.mj_forward(m, world.data)


def _yaw_quat(yaw: float) -> tuple:
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def _inside(p, lo, hi) -> bool:
    return bool(np.all(np.asarray(p) >= np.asarray(lo)) and np.all(np.asarray(p) <= np.asarray(hi)))


# --------------------------------------------------------------------------------------------------
# the tasks
# --------------------------------------------------------------------------------------------------


def hammer(seed: int) -> Variation:
    """Hammer a nail: the nail slides down in its block against friction; success when it went
    down by 5 mm or more."""
    rng = np.random.default_rng(seed)
    hx, hy, yaw = rng.uniform(0.38, 0.45), rng.uniform(-0.24, -0.14), rng.uniform(-0.35, 0.35)
    bx, by = rng.uniform(0.56, 0.64), rng.uniform(0.06, 0.18)
    handle_len = rng.uniform(0.085, 0.10)
    handle = PALETTE[str(rng.choice(["red", "blue", "orange", "yellow"]))]
    block = PALETTE[str(rng.choice(["green", "teal", "purple"]))]
    hammer_body = Body(
        "hammer",
        (hx, hy, 0.0),
        [
            _box("hammer_handle", (handle_len, 0.0125, 0.02), (0, 0, 0.045), handle, mass=0.12),
            _box("hammer_head", (0.025, 0.05, 0.0325), (handle_len + 0.025, 0, 0.0325), PALETTE["dark"], mass=0.3),
            _box("hammer_handle", (0.012, 0.014, 0.0325), (-handle_len + 0.012, 0, 0.0325), handle, mass=0.03),
        ],
        yaw=yaw,
    )
    nail = Body(
        "nail",
        (0, 0, 0.04),
        [
            Geom("nail", "cylinder", (0.004, 0.03), (0, 0, 0.03), PALETTE["silver"], mass=0.02),
            Geom("nail", "cylinder", (0.009, 0.003), (0, 0, 0.063), PALETTE["silver"], mass=0.01),
        ],
        free=False,
        joint='<joint name="nail_slide" type="slide" axis="0 0 1" range="-0.03 0" frictionloss="15" damping="20"/>',
    )
    block_body = Body("block", (bx, by, 0.0), [_box("block", (0.04, 0.04, 0.02), (0, 0, 0.02), block)], free=False, children=[nail])
    bodies = [hammer_body, block_body, _distractor(rng, [(hx, hy), (bx, by)])]
    constraints = f"""<Start Constraint>
1. Keep the current orientation.
2. Point {{hammer_head.id}} is inside the box from {_above(bx, by, 0.19, 0.20, 0.005)}.
<End Constraint>
<Start Subsequent Actions>
1. Move down 4 cm.
<End Subsequent Actions>"""
    watch = {"nail": lambda w: w.joint_value("nail_slide")}

    def success(world, var) -> bool:
        return min(var.truth.get("nail_min", 0.0), world.joint_value("nail_slide")) <= -0.005

    def scripted(world, var) -> None:
        _set_joint(world, "nail_slide", -0.012)

    return Variation(
        "hammer", seed, "hammer the nail into the block", "Hammer the nail.", bodies,
        "hammer_handle", ["hammer_head", "nail"], constraints, {"block": (bx, by)}, success, scripted, watch,
    )


def scissors(seed: int) -> Variation:
    """Find the scissors under a book: success when the book has been moved off them (its centre
    10 cm or more away from the scissors' centre, horizontally)."""
    rng = np.random.default_rng(seed)
    sx, sy, yaw = rng.uniform(0.48, 0.56), rng.uniform(-0.12, 0.05), rng.uniform(-0.3, 0.3)
    book_colour = PALETTE[str(rng.choice(["blue", "green", "purple", "teal"]))]
    scissors_body = Body(
        "scissors",
        (sx, sy, 0.0),
        [
            _box("scissors_blade", (0.05, 0.007, 0.003), (0.02, 0, 0.003), PALETTE["silver"], mass=0.03),
            _box("scissors_handle", (0.016, 0.02, 0.003), (-0.045, 0, 0.003), PALETTE["red"], mass=0.02),
        ],
        yaw=yaw,
    )
    bw = rng.uniform(0.03, 0.035)
    book = Body(
        "book",
        (sx + 0.025, sy, 0.027),
        [_box("book", (0.065, bw, 0.02), (0, 0, 0), book_colour, mass=0.2)],
        yaw=yaw + float(rng.uniform(-0.2, 0.2)),
    )
    tx, ty = sx + 0.02, sy + 0.2
    bodies = [scissors_body, book, _distractor(rng, [(sx, sy), (tx, ty)])]
    constraints = f"""<Start Constraint>
1. Surface {{book.id}} is parallel to the table surface.
2. Point {{book.id}} is inside the box from {_above(tx, ty, 0.12, 0.14)}.
<End Constraint>
<Start Subsequent Actions>
1. Move down 6 cm.
2. Open the gripper.
<End Subsequent Actions>"""

    def success(world, var) -> bool:
        b = world.body_pose("book")[:3, 3]
        s = world.body_pose("scissors")[:3, 3]
        return math.hypot(b[0] - s[0], b[1] - s[1]) >= 0.10

    def scripted(world, var) -> None:
        _set_free(world, "book", (tx, ty, 0.021))

    return Variation(
        "scissors", seed, "find the scissors hidden under the book", "Find the scissors.", bodies,
        "book", ["book"], constraints, {"target": (tx, ty)}, success, scripted,
    )


def button(seed: int) -> Variation:
    """Press a button with a stick: the button's cap is sprung; success when it went down 6 mm."""
    rng = np.random.default_rng(seed)
    sx, sy, yaw = rng.uniform(0.38, 0.45), rng.uniform(-0.24, -0.14), rng.uniform(-0.3, 0.3)
    bx, by = rng.uniform(0.56, 0.64), rng.uniform(0.05, 0.18)
    length = rng.uniform(0.10, 0.12)
    stick_colour = PALETTE[str(rng.choice(["yellow", "orange", "blue"]))]
    stick = Body("stick", (sx, sy, 0.0), [_box("stick", (length, 0.008, 0.02), (0, 0, 0.02), stick_colour, mass=0.08)], yaw=yaw)
    cap = Body(
        "button_cap",
        (0, 0, 0.05),
        [Geom("button", "cylinder", (0.022, 0.008), (0, 0, 0.008), PALETTE["red"], mass=0.02)],
        free=False,
        joint='<joint name="button_press" type="slide" axis="0 0 1" range="-0.012 0" stiffness="300" damping="3"/>',
    )
    base = Body("button_base", (bx, by, 0.0), [_box("button_base", (0.04, 0.04, 0.025), (0, 0, 0.025), PALETTE["dark"])], free=False, children=[cap])
    bodies = [stick, base, _distractor(rng, [(sx, sy), (bx, by)])]
    constraints = f"""<Start Constraint>
1. Vector {{stick.id}} is perpendicular to the table surface, pointing downward.
2. Point {{stick.id}} is inside the box from {_above(bx, by, 0.10, 0.12)}.
<End Constraint>
<Start Subsequent Actions>
1. Move down 6 cm.
2. Move up 5 cm.
<End Subsequent Actions>"""
    watch = {"button": lambda w: w.joint_value("button_press")}

    def success(world, var) -> bool:
        return min(var.truth.get("button_min", 0.0), world.joint_value("button_press")) <= -0.006

    def scripted(world, var) -> None:
        _set_joint(world, "button_press", -0.01)

    return Variation(
        "button", seed, "press the button with the stick", "Press the button with the stick.", bodies,
        "stick", ["stick", "button"], constraints, {"button": (bx, by)}, success, scripted, watch,
    )


def _cabinet(name: str, x: float, y: float, colour: str, drawer_colour: str, slide: bool, opened: float) -> Body:
    """A cabinet facing -y with one drawer; the drawer slides along -y (open = negative)."""
    w, d, h = 0.09, 0.09, 0.06  # half extents: x, y, z of the outer box
    t = 0.006
    walls = [
        _box("cabinet", (w, d, t / 2), (0, 0, t / 2), colour),
        _box("cabinet", (w, d, t / 2), (0, 0, 2 * h - t / 2), colour),
        _box("cabinet", (t / 2, d, h), (-w + t / 2, 0, h), colour),
        _box("cabinet", (t / 2, d, h), (w - t / 2, 0, h), colour),
        _box("cabinet", (w, t / 2, h), (0, d - t / 2, h), colour),
    ]
    iw, idp, ih = w - t - 0.002, d - t, h - t - 0.004
    drawer_geoms = [
        _box("drawer", (iw, 0.004, ih), (0, -idp + 0.004, ih), drawer_colour, mass=0.2),  # front
        _box("drawer_inside", (iw, idp - 0.01, 0.003), (0, 0, 0.003), drawer_colour, mass=0.1),
        _box("drawer_inside", (0.003, idp - 0.01, ih * 0.6), (-iw + 0.003, 0, ih * 0.6), drawer_colour, mass=0.05),
        _box("drawer_inside", (0.003, idp - 0.01, ih * 0.6), (iw - 0.003, 0, ih * 0.6), drawer_colour, mass=0.05),
        _box("drawer_inside", (iw, 0.003, ih * 0.6), (0, idp - 0.01, ih * 0.6), drawer_colour, mass=0.05),
        _box("drawer_handle", (0.05, 0.011, 0.015), (0, -idp - 0.036, ih + 0.01), PALETTE["dark"], mass=0.03),
        _box("drawer_handle", (0.006, 0.014, 0.006), (-0.04, -idp - 0.014, ih + 0.01), PALETTE["dark"], mass=0.01),
        _box("drawer_handle", (0.006, 0.014, 0.006), (0.04, -idp - 0.014, ih + 0.01), PALETTE["dark"], mass=0.01),
    ]
    joint = (
        '<joint name="drawer_slide" type="slide" axis="0 1 0" range="-0.15 0" frictionloss="2" damping="10"/>'
        if slide
        else ""
    )
    drawer = Body("drawer", (0, -opened, t + 0.002), drawer_geoms, free=False, joint=joint)
    return Body(name, (x, y, 0.0), walls, free=False, children=[drawer])


def drawer(seed: int) -> Variation:
    """Open a drawer: success when it slid out 8 cm or more."""
    rng = np.random.default_rng(seed)
    cx, cy = rng.uniform(0.52, 0.58), rng.uniform(0.18, 0.22)
    colour = PALETTE[str(rng.choice(["white", "grey"]))]
    dcol = PALETTE[str(rng.choice(["blue", "green", "teal", "purple"]))]
    cab = _cabinet("cabinet", cx, cy, colour, dcol, slide=True, opened=0.0)
    bodies = [cab, _distractor(rng, [(cx, cy), (cx, cy - 0.15)])]
    constraints = """<Start Constraint>
1. Keep the current orientation.
<End Constraint>
<Start Subsequent Actions>
1. Move right 12 cm.
2. Open the gripper.
<End Subsequent Actions>"""

    def success(world, var) -> bool:
        return world.joint_value("drawer_slide") <= -0.08

    def scripted(world, var) -> None:
        _set_joint(world, "drawer_slide", -0.12)

    return Variation(
        "drawer", seed, "open the drawer", "Open the drawer.", bodies, "drawer_handle", ["drawer_handle"],
        constraints, {"cabinet": (cx, cy)}, success, scripted,
    )


def _cup(name: str, x: float, y: float, colour: str, inner: float = 0.035, height: float = 0.09) -> Body:
    t = 0.005
    return Body(
        name,
        (x, y, 0.0),
        [
            _box("cup", (inner + t, inner + t, t / 2), (0, 0, t / 2), colour),
            _box("cup", (t / 2, inner + t, height / 2), (-inner - t / 2, 0, height / 2), colour),
            _box("cup", (t / 2, inner + t, height / 2), (inner + t / 2, 0, height / 2), colour),
            _box("cup", (inner, t / 2, height / 2), (0, -inner - t / 2, height / 2), colour),
            _box("cup", (inner, t / 2, height / 2), (0, inner + t / 2, height / 2), colour),
        ],
        free=False,
    )


def pour(seed: int) -> Variation:
    """Pour from a kettle into a cup: the kettle holds six balls; success when three or more end in
    the cup."""
    rng = np.random.default_rng(seed)
    # The handle is a flat tab standing 4 cm above the right (-y) rim and the spout juts out of
    # the left wall, toward the cup; the water runs out over the left rim. Gripped from above
    # across the tab, the kettle is carried upright and then tipped over its spout by tilting the
    # hand to the left; past a quarter turn the rim swings under the handle, so the spout is held
    # just beyond the cup and low over it (the answer places the spout: the handle's part, seen
    # from the front, also takes in the body's front wall, whose centre lies 3.5 cm off the
    # spout's line).
    kx, ky = rng.uniform(0.40, 0.46), rng.uniform(-0.24, -0.16)
    cx, cy = rng.uniform(0.40, 0.48), rng.uniform(0.04, 0.12)
    kcol = PALETTE[str(rng.choice(["red", "orange", "purple"]))]
    ccol = PALETTE[str(rng.choice(["blue", "green", "teal"]))]
    t, s, h = 0.004, 0.035, 0.10
    # Water runs out where balls would jam in a corner: the kettle's inside and the balls are
    # slippery (contacts take the larger friction of the two geoms, so the grip is unchanged).
    slick = 'friction="0.05 0.005 0.0001"'
    kettle = Body(
        "kettle",
        (kx, ky, 0.0),
        [
            _box("kettle_body", (s, s, t / 2), (0, 0, t / 2), kcol, mass=0.1, extra=slick),
            _box("kettle_body", (t / 2, s, h / 2), (-s + t / 2, 0, h / 2), kcol, mass=0.05, extra=slick),
            _box("kettle_body", (t / 2, s, h / 2), (s - t / 2, 0, h / 2), kcol, mass=0.05, extra=slick),
            _box("kettle_body", (s, t / 2, h / 2), (0, -s + t / 2, h / 2), kcol, mass=0.05, extra=slick),
            _box("kettle_body", (s, t / 2, h / 2), (0, s - t / 2, h / 2), kcol, mass=0.05, extra=slick),
            _box("kettle_handle", (s, 0.008, 0.02), (0, -s + 0.004, h + 0.02), PALETTE["dark"], mass=0.03),
            _box("kettle_spout", (0.007, 0.025, 0.007), (0, s + 0.019, h - 0.02), kcol, euler=(0.6, 0, 0), mass=0.01),
        ],
        yaw=float(rng.uniform(-0.25, 0.25)),
    )
    balls = []
    for k in range(6):
        px = kx + (-0.015 if k % 2 else 0.015)
        py = ky + (k // 2 - 1) * 0.02
        balls.append(Body(f"ball{k}", (px, py, 0.015 + 0.02 * (k % 3)), [Geom("water", "sphere", (0.009,), (0, 0, 0), PALETTE["white"], mass=0.005, extra=slick)]))
    cup = _cup("cup_body", cx, cy, ccol)
    bodies = [kettle, cup, *balls, _distractor(rng, [(kx, ky), (cx, cy)])]
    constraints = f"""<Start Constraint>
1. Keep the current orientation.
2. Point {{kettle_spout.id}} is inside the box from {_above(cx, cy + 0.1, 0.22, 0.24, 0.015)}.
<End Constraint>
<Start Subsequent Actions>
1. Tilt the end-effector 120 degrees to the left.
<End Subsequent Actions>"""

    def success(world, var) -> bool:
        n = 0
        for k in range(6):
            p = world.body_pose(f"ball{k}")[:3, 3]
            if _inside(p, (cx - 0.035, cy - 0.035, 0.0), (cx + 0.035, cy + 0.035, 0.09)):
                n += 1
        return n >= 3

    def scripted(world, var) -> None:
        for k in range(6):
            _set_free(world, f"ball{k}", (cx + (k % 2 - 0.5) * 0.03, cy + (k // 2 - 1) * 0.02, 0.015))

    return Variation(
        "pour", seed, "pour the water from the kettle into the cup", "Pour water from the kettle to the cup.",
        bodies, "kettle_handle", ["kettle_handle", "kettle_spout", "cup"], constraints, {"cup": (cx, cy)}, success, scripted,
        motion_speed=0.1,
    )


def eraser(seed: int) -> Variation:
    """Put an eraser with a cover into an open drawer: success when it lies inside the drawer."""
    rng = np.random.default_rng(seed)
    cx, cy = rng.uniform(0.54, 0.58), rng.uniform(0.2, 0.24)
    ex, ey, yaw = rng.uniform(0.42, 0.5), rng.uniform(-0.22, -0.1), rng.uniform(-0.5, 0.5)
    opened = 0.12
    cab = _cabinet("cabinet", cx, cy, PALETTE["white"], PALETTE[str(rng.choice(["green", "teal", "purple"]))], False, opened)
    cover = PALETTE[str(rng.choice(["blue", "red", "yellow"]))]
    er = Body(
        "eraser",
        (ex, ey, 0.0),
        [
            _box("eraser", (0.035, 0.016, 0.018), (0, 0, 0.018), PALETTE["white"], mass=0.02),
            _box("eraser_cover", (0.02, 0.0165, 0.0185), (-0.016, 0, 0.0185), cover, mass=0.01),
        ],
        yaw=yaw,
    )
    bodies = [cab, er, _distractor(rng, [(ex, ey), (cx, cy), (cx, cy - 0.15)])]
    # The drawer's floor centre, opened toward -y.
    dx, dy = cx, cy - opened
    constraints = f"""<Start Constraint>
1. Keep the current orientation.
2. Point {{eraser.id}} is inside the box from {_above(dx, dy, 0.17, 0.19, 0.02)}.
<End Constraint>
<Start Subsequent Actions>
1. Move down 2 cm.
2. Open the gripper.
<End Subsequent Actions>"""

    def success(world, var) -> bool:
        p = world.body_pose("eraser")[:3, 3]
        return _inside(p, (dx - 0.08, dy - 0.08, 0.0), (dx + 0.08, dy + 0.08, 0.11))

    def scripted(world, var) -> None:
        _set_free(world, "eraser", (dx, dy, 0.03))

    return Variation(
        "eraser", seed, "put the eraser with the cover into the drawer", "Put the eraser into the drawer.", bodies,
        "eraser_cover", ["eraser", "drawer_inside"], constraints, {"drawer": (dx, dy)}, success, scripted,
    )


def flower(seed: int) -> Variation:
    """Insert a flower into a vase: success when the stem's end is inside the vase, below its rim."""
    rng = np.random.default_rng(seed)
    fx, fy, yaw = rng.uniform(0.38, 0.45), rng.uniform(-0.24, -0.12), rng.uniform(-0.3, 0.3)
    vx, vy = rng.uniform(0.56, 0.63), rng.uniform(0.08, 0.18)
    stem_half = rng.uniform(0.085, 0.1)
    bloom = PALETTE[str(rng.choice(["red", "pink", "yellow", "purple"]))]
    fl = Body(
        "flower",
        (fx, fy, 0.0),
        [
            _box("flower_stem", (stem_half, 0.008, 0.008), (0.0, 0, 0.045), PALETTE["green"], mass=0.02),
            _box("flower_blossom", (0.03, 0.03, 0.03), (-stem_half - 0.026, 0, 0.03), bloom, mass=0.03),
            # A leaf near the blossom holds the stem off the table (where a hand takes a flower).
            _box("flower_stem", (0.008, 0.014, 0.019), (-stem_half + 0.045, 0, 0.019), PALETTE["green"], mass=0.003),
        ],
        yaw=yaw,
    )
    vcol = PALETTE[str(rng.choice(["blue", "teal", "white"]))]
    inner, height, t = 0.03, 0.13, 0.006
    vase = Body(
        "vase",
        (vx, vy, 0.0),
        [
            _box("vase", (inner + t, inner + t, t / 2), (0, 0, t / 2), vcol),
            _box("vase", (t / 2, inner + t, height / 2), (-inner - t / 2, 0, height / 2), vcol),
            _box("vase", (t / 2, inner + t, height / 2), (inner + t / 2, 0, height / 2), vcol),
            _box("vase", (inner, t / 2, height / 2), (0, -inner - t / 2, height / 2), vcol),
            _box("vase", (inner, t / 2, height / 2), (0, inner + t / 2, height / 2), vcol),
        ],
        free=False,
    )
    bodies = [fl, vase, _distractor(rng, [(fx, fy), (vx, vy)])]
    constraints = f"""<Start Constraint>
1. Vector {{flower_stem.id}} is perpendicular to the table surface, pointing downward.
2. Point {{flower_stem.id}} is inside the box from {_above(vx, vy, 0.15, 0.17, 0.015)}.
<End Constraint>
<Start Subsequent Actions>
1. Move down 6 cm.
2. Open the gripper.
<End Subsequent Actions>"""

    def success(world, var) -> bool:
        end = _point_in_local(world, "flower", (stem_half, 0, 0.045))
        return _inside(end, (vx - inner, vy - inner, 0.0), (vx + inner, vy + inner, height))

    def scripted(world, var) -> None:
        # Standing in the vase, stem down: the flower's +x axis turned to -z.
        q = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)
        _set_free(world, "flower", (vx - 0.045, vy, stem_half + 0.01), q)

    return Variation(
        "flower", seed, "insert the flower into the vase", "Put the flower into the vase.", bodies,
        "flower_stem", ["flower_stem", "vase"], constraints, {"vase": (vx, vy)}, success, scripted,
    )


def glasses(seed: int) -> Variation:
    """Put glasses on a shelf: success when they rest on the shelf's board."""
    rng = np.random.default_rng(seed)
    gx, gy, yaw = rng.uniform(0.4, 0.47), rng.uniform(-0.22, -0.12), rng.uniform(-0.3, 0.3)
    sx, sy = rng.uniform(0.58, 0.64), rng.uniform(0.1, 0.18)
    frame = PALETTE[str(rng.choice(["dark", "red", "blue"]))]
    # The lenses (4 mm thick) sit against the back of the frame, as in a real pair.
    gl = Body(
        "glasses",
        (gx, gy, 0.0),
        [
            _box("glasses_frame", (0.012, 0.06, 0.018), (0, 0, 0.018), frame, mass=0.03),
            _box("glasses_lens", (0.002, 0.022, 0.016), (-0.014, -0.03, 0.018), "0.7 0.85 0.95 1", mass=0.005),
            _box("glasses_lens", (0.002, 0.022, 0.016), (-0.014, 0.03, 0.018), "0.7 0.85 0.95 1", mass=0.005),
        ],
        yaw=yaw,
    )
    board_z = 0.15
    scol = PALETTE[str(rng.choice(["white", "teal", "green"]))]
    shelf = Body(
        "shelf",
        (sx, sy, 0.0),
        [
            _box("shelf_board", (0.08, 0.1, 0.006), (0, 0, board_z), scol),
            _box("shelf", (0.08, 0.006, board_z / 2), (0, -0.094, board_z / 2), scol),
            _box("shelf", (0.08, 0.006, board_z / 2), (0, 0.094, board_z / 2), scol),
        ],
        free=False,
    )
    bodies = [gl, shelf, _distractor(rng, [(gx, gy), (sx, sy)])]
    constraints = f"""<Start Constraint>
1. Keep the current orientation.
2. Point {{glasses_frame.id}} is inside the box from {_above(sx, sy, 0.24, 0.26, 0.02)}.
<End Constraint>
<Start Subsequent Actions>
1. Move down 6 cm.
2. Open the gripper.
<End Subsequent Actions>"""

    def success(world, var) -> bool:
        p = world.body_pose("glasses")[:3, 3]
        return _inside(p, (sx - 0.08, sy - 0.094, board_z), (sx + 0.08, sy + 0.094, board_z + 0.06))

    def scripted(world, var) -> None:
        _set_free(world, "glasses", (sx, sy, board_z + 0.007), _yaw_quat(yaw))

    return Variation(
        "glasses", seed, "put the glasses on the shelf", "Put the glasses into the shelf.", bodies,
        "glasses_frame", ["glasses_frame", "shelf_board"], constraints, {"shelf": (sx, sy)}, success, scripted,
    )


def spoon(seed: int) -> Variation:
    """Put a spoon into a cup: success when the bowl is inside the cup, below its rim."""
    rng = np.random.default_rng(seed)
    px, py, yaw = rng.uniform(0.38, 0.45), rng.uniform(-0.24, -0.12), rng.uniform(-0.3, 0.3)
    cx, cy = rng.uniform(0.57, 0.64), rng.uniform(0.06, 0.17)
    half = rng.uniform(0.065, 0.08)
    col = PALETTE[str(rng.choice(["silver", "orange", "yellow"]))]
    sp = Body(
        "spoon",
        (px, py, 0.0),
        [
            _box("spoon_handle", (half, 0.007, 0.025), (0, 0, 0.025), col, mass=0.03),
            _box("spoon_bowl", (0.022, 0.016, 0.012), (half + 0.022, 0, 0.012), col, mass=0.01),
        ],
        yaw=yaw,
    )
    cup = _cup("cup_body", cx, cy, PALETTE[str(rng.choice(["blue", "red", "green"]))], inner=0.035, height=0.08)
    bodies = [sp, cup, _distractor(rng, [(px, py), (cx, cy)])]
    constraints = f"""<Start Constraint>
1. Vector {{spoon_handle.id}} is perpendicular to the table surface, pointing upward.
2. Point {{spoon_bowl.id}} is inside the box from {_above(cx, cy, 0.12, 0.13, 0.005)}.
<End Constraint>
<Start Subsequent Actions>
1. Move down 5 cm.
2. Open the gripper.
<End Subsequent Actions>"""

    def success(world, var) -> bool:
        bowl = _point_in_local(world, "spoon", (half + 0.022, 0, 0.012))
        return _inside(bowl, (cx - 0.035, cy - 0.035, 0.0), (cx + 0.035, cy + 0.035, 0.08))

    def scripted(world, var) -> None:
        q = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)
        _set_free(world, "spoon", (cx - 0.012, cy, half + 0.05), q)

    return Variation(
        "spoon", seed, "put the spoon into the cup", "Put the spoon into the cup.", bodies,
        "spoon_handle", ["spoon_handle", "spoon_bowl", "cup"], constraints, {"cup": (cx, cy)}, success, scripted,
    )


def sweep(seed: int) -> Variation:
    """Choose a tool to sweep nuts: a brush and a pen lie on the table; success when at least two of
    the three nuts were pushed 4 cm or more toward +y."""
    rng = np.random.default_rng(seed)
    bx, by = rng.uniform(0.46, 0.52), rng.uniform(-0.24, -0.2)
    hcol = PALETTE[str(rng.choice(["orange", "yellow", "blue"]))]
    yaw = math.pi / 2 + float(rng.uniform(-0.08, 0.08))
    brush = Body(
        "brush",
        (bx, by, 0.0),
        [
            _box("brush_handle", (0.08, 0.01, 0.025), (0, 0, 0.025), hcol, mass=0.05),
            _box("brush_head", (0.015, 0.05, 0.025), (0.095, 0, 0.025), hcol, mass=0.05),
        ],
        yaw=yaw,
    )
    head_y = by + 0.095
    pen = Body(
        "pen",
        (rng.uniform(0.36, 0.42), rng.uniform(0.15, 0.25), 0.0),
        [Geom("pen", "box", (0.07, 0.006, 0.006), (0, 0, 0.006), PALETTE["purple"], mass=0.01)],
        yaw=float(rng.uniform(-0.5, 0.5)),
    )
    nuts = []
    start = []
    for k in range(3):
        p = (bx + (k - 1) * 0.03, head_y + 0.07 + float(rng.uniform(-0.01, 0.01)), 0.0)
        start.append(p)
        nuts.append(Body(f"nut{k}", p, [_box("nuts", (0.009, 0.009, 0.01), (0, 0, 0.01), PALETTE["silver"], mass=0.01)]))
    bodies = [brush, pen, *nuts]
    # The brush back where it was grasped, the head raised 1 cm off the table, then across.
    constraints = """<Start Constraint>
1. Keep the current orientation.
<End Constraint>
<Start Subsequent Actions>
1. Move up 1 cm.
2. Move left 18 cm.
<End Subsequent Actions>"""

    def success(world, var) -> bool:
        moved = 0
        for k in range(3):
            p = world.body_pose(f"nut{k}")[:3, 3]
            if p[1] - start[k][1] >= 0.04:
                moved += 1
        return moved >= 2

    def scripted(world, var) -> None:
        for k in range(3):
            _set_free(world, f"nut{k}", (start[k][0], start[k][1] + 0.08, 0.0))

    return Variation(
        "sweep", seed, "choose a tool to sweep the nuts to the left", "Sweep the nuts.", bodies,
        "brush_handle", ["brush_handle"], constraints, {"nuts": start}, success, scripted,
    )


#: Every task by name, in the paper's order.
TASKS: dict[str, Callable[[int], Variation]] = {
    "hammer": hammer,
    "scissors": scissors,
    "button": button,
    "drawer": drawer,
    "pour": pour,
    "eraser": eraser,
    "flower": flower,
    "glasses": glasses,
    "spoon": spoon,
    "sweep": sweep,
}


def variation(task: str, seed: int) -> Variation:
    """The seeded variation ``seed`` of ``task``; KeyError lists the task names when unknown."""
    try:
        make = TASKS[task]
    except KeyError:
        raise KeyError(f"unknown task '{task}'; the tasks are {', '.join(TASKS)}") from None
    return make(seed)
