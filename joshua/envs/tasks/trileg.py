"""trileg: a three-legged walker (joshua/envs/assets/trileg.xml) with the Isaac ant's locomotion
terms, torques and timing, so both robots train under the same rewards and PPO settings.

Its joints carry the armature of small geared motors (0.1; damping 0.1 as the Isaac ant's), and it
steps with the Isaac ant's RK4 settings. Armature 0.1 keeps Euler bounded under random saturated
torques, but trained policies find its edge: in 78 s GPU training runs on Euler, up to 6 % of
episode endings were blow-ups once the policy ran at 10+ m/s, where isaac_ant on RK4 had none
(docs/isaac_port.md).

Start pose: torso at 0.5 m, hips 0, knees 45° (the shin 45° below the horizontal, as the ant's
feet), so the feet start 2 cm above the ground and the robot settles onto its three feet.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco

from joshua.envs.context import TaskContext
from joshua.envs.tasks.isaac_ant import ISAAC_SOLVER
from joshua.envs.tasks.locomotion import build_locomotion_context
from joshua.envs.tasks.registry import TaskSpec, register_task

TRILEG_MJCF = "joshua/envs/assets/trileg.xml"
KNEE_START = math.radians(45.0)
START_JOINTS = {f"knee_{i}": KNEE_START for i in (1, 2, 3)}


def build_trileg_context(model: mujoco.MjModel, params: dict[str, Any], dt: float, episode_length: int) -> TaskContext:
    return build_locomotion_context("trileg", model, params, dt, episode_length, START_JOINTS)


SPEC = register_task(
    TaskSpec(name="trileg", default_mjcf=TRILEG_MJCF, build_context=build_trileg_context, default_solver=ISAAC_SOLVER)
)
