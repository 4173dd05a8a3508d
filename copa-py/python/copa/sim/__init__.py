"""copa.sim: CoPa's ten tasks in MuJoCo, run in closed loop with copa.

The harness builds a world from copa's own Panda URDF (kinematics and limits from the file, the
project's fitted spheres as contact shapes, position-controlled joints and a two-finger gripper), a
table and two RGB-D cameras at opposite ends of it, and one of ten task scenes made of primitives
with named parts. An episode observes (colour, metric depth and ground-truth segmentation), asks
copa for a task-oriented grasp and the post-grasp motion (answers from copa's ground-truth oracle on
the rendered part masks, or from a real model), executes both trajectories with the controller in
the physics and reads success from the physics state.

Conventions: the world frame is the robot base frame (z up, metres, radians); the table top is
z = 0; cameras are posed as ``world_from_camera`` in the optical frame (x right, y down, z forward);
depth is float32 metres, NaN where nothing was hit. Rendering needs an OpenGL backend: headless,
set ``MUJOCO_GL=egl``. Randomness comes only from the variation's seed.

Example::

    from copa.sim import load, run_episode
    scene = load("hammer", seed=3)             # a World and the task variation
    rgb, depth, ids = scene.world.render("front")
    outcome = run_episode("hammer", seed=3)     # Outcome(success=..., stage=...)

Command line: ``python -m copa.sim eval --trials 10 --out sim-out`` prints the paper's Table I.
"""

from __future__ import annotations

import os as _os

# Headless machines have no display for MuJoCo's default GLFW backend; EGL renders offscreen.
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"

from copa.sim.episode import METHODS, Outcome, Scene, execute, frame, load, run_episode
from copa.sim.robot import parse_urdf, panda_mjcf_body
from copa.sim.tasks import TASKS, Variation, variation
from copa.sim.world import READY, CameraSpec, World, default_cameras, find_robot_dir, look_at, mjcf

__all__ = [
    "METHODS",
    "READY",
    "TASKS",
    "CameraSpec",
    "Outcome",
    "Scene",
    "Variation",
    "World",
    "default_cameras",
    "execute",
    "find_robot_dir",
    "frame",
    "load",
    "look_at",
    "mjcf",
    "panda_mjcf_body",
    "parse_urdf",
    "run_episode",
    "variation",
]
