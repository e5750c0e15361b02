"""ant: quadruped forward locomotion on Brax's own ant.xml (loaded from the installed brax
package, `brax:envs/assets/ant.xml`), with Brax's MJX solver settings, start pose, reset noise,
reward and termination, so returns compare one to one with `brax.envs.get_environment("ant")`."""

from __future__ import annotations

from typing import Any

import mujoco

from joshua.envs.context import TaskContext, floating_torque_context
from joshua.envs.tasks.registry import TaskSpec, register_task

ANT_MJCF = "brax:envs/assets/ant.xml"
# brax/envs/ant.py, backend="mjx": Newton, 1 iteration, 4 line-search iterations, no Euler damping.
BRAX_MJX_SOLVER = {"solver": "newton", "iterations": 1, "ls_iterations": 4, "eulerdamp": False}


def build_ant_context(model: mujoco.MjModel, params: dict[str, Any], dt: float, episode_length: int) -> TaskContext:
    hinges = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    init = model.qpos0.copy()
    nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, "init_qpos")
    if nid >= 0:  # Brax's sys.init_q comes from this custom numeric
        adr, size = model.numeric_adr[nid], model.numeric_size[nid]
        init = model.numeric_data[adr : adr + size].copy()
    return floating_torque_context("ant", model, dt, episode_length, hinges, init, params)


SPEC = register_task(
    TaskSpec(name="ant", default_mjcf=ANT_MJCF, build_context=build_ant_context, default_solver=BRAX_MJX_SOLVER)
)
