"""Context of an Isaac-style locomotion task (isaac_ant, trileg): torques as Isaac Lab applies
them, a fixed walk target, and the default start state.

Isaac Lab's LocomotionEnv._apply_action sets joint effort = action_scale · joint_gear · action,
and the articulation clips the effort at `effort_limit_sim` (isaaclab_assets robots/ant.py:
30 N·m); actions themselves are not clipped by rsl_rl's wrapper. Here the actuator gear becomes
action_scale · joint_gear (7.5) with ctrl = action, and actions are clipped at effort_limit /
gear (±4), which is the same torque. The robot's joints are listed in actuator order, so joint j
of every joint observation pairs with action j, as in Isaac.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np

from joshua.config.errors import ConfigError
from joshua.envs.context import TaskContext, floating_torque_context

# isaaclab_tasks/direct/ant/ant_env.py (AntEnvCfg) and isaaclab_assets/robots/ant.py (ANT_CFG)
DEFAULTS = {
    "joint_gear": 15.0,            # AntEnvCfg.joint_gears (all 15)
    "action_scale": 0.5,           # AntEnvCfg.action_scale
    "effort_limit": 30.0,          # ANT_CFG actuators.body.effort_limit_sim
    "start_height": 0.5,           # ANT_CFG init_state.pos z
    "target": [1000.0, 0.0, 0.0],  # LocomotionEnv.targets (+ env origin)
}
# Checked by the env core against what the terms build (AntEnvCfg.observation_space / action_space).
SIZE_PARAMS = {"observation_size", "action_size"}
PARAMS = set(DEFAULTS) | SIZE_PARAMS


def build_locomotion_context(
    name: str, model: mujoco.MjModel, params: dict[str, Any], dt: float, episode_length: int,
    start_joints: Mapping[str, float], extra_params: set[str] = frozenset(),
) -> TaskContext:
    """Sets the actuator gears and ranges on `model` (in place, before MJX copies it) and returns
    the context: joints in actuator order, start = torso at start_height, upright, joints at
    `start_joints` (others 0), zero velocity."""
    unknown = set(params) - PARAMS - set(extra_params)
    if unknown:
        raise ConfigError(f"ai.training.task.params ({name}): unknown {sorted(unknown)}; "
                          f"accepted: {', '.join(sorted(PARAMS | set(extra_params)))}")
    p = {**DEFAULTS, **{k: v for k, v in params.items() if k not in SIZE_PARAMS}}
    gear = float(p["joint_gear"]) * float(p["action_scale"])
    limit = float(p["effort_limit"]) / gear
    model.actuator_gear[:, 0] = gear
    model.actuator_ctrlrange[:] = [-limit, limit]
    model.actuator_ctrllimited[:] = 1
    # constants MuJoCo derives at compile time from masses/armature (constraint scaling)
    mujoco.mj_setConst(model, mujoco.MjData(model))
    joints = [int(j) for j in model.actuator_trnid[:, 0]]
    if any(model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE for j in joints):
        raise ConfigError(f"task {name}: every actuator must drive a hinge joint")
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints]
    missing = set(start_joints) - set(names)
    if missing:
        raise ConfigError(f"task {name}: start pose names unknown joints {sorted(missing)}; joints: {names}")
    root = next(j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE)
    root_qpos = int(model.jnt_qposadr[root])
    qpos = model.qpos0.copy()
    qpos[root_qpos : root_qpos + 7] = [0.0, 0.0, float(p["start_height"]), 1.0, 0.0, 0.0, 0.0]
    for joint, value in start_joints.items():
        qpos[model.jnt_qposadr[joints[names.index(joint)]]] = value
    return floating_torque_context(
        name, model, dt, episode_length, joints, qpos, params, points={"target": ("info", -1)},
        default_target=np.asarray(p["target"], dtype=np.float64), action_limit=limit,
    )
