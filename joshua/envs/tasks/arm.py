"""Context shared by the sim-arm tasks (reach, pick_place): joints, points and position actions."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from joshua.config.errors import ConfigError
from joshua.envs.context import TaskContext

ARM_MJCF = "joshua/envs/assets/sim_arm.xml"
ARM_JOINTS = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3", "gripper"]


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str, what: str) -> int:
    idx = mujoco.mj_name2id(model, kind, name)
    if idx < 0:
        raise ConfigError(f"sim arm MJCF has no {what} named {name!r}")
    return idx


def build_arm_context(
    name: str, model: mujoco.MjModel, params: dict[str, Any], dt: float, episode_length: int
) -> TaskContext:
    joints = list(params.get("joints", ARM_JOINTS))
    jids = [_id(model, mujoco.mjtObj.mjOBJ_JOINT, j, "joint") for j in joints]
    # One position actuator per joint, same name (the MJCF's convention).
    aids = [_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, j, "actuator") for j in joints]
    if aids != list(range(model.nu)):
        raise ConfigError(f"sim arm: actuators must be the joints {joints} in order")
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, params.get("keyframe", "home"))
    data = mujoco.MjData(model)
    if key >= 0:
        mujoco.mj_resetDataKeyframe(model, data, key)
    lower, upper = model.actuator_ctrlrange[:, 0].copy(), model.actuator_ctrlrange[:, 1].copy()
    center = data.ctrl.copy()
    scale = np.full(model.nu, float(params.get("action_scale", 1.0)))
    grip = joints.index("gripper") if "gripper" in joints else -1
    # relative_actions: the arm's actions are steps from its measured position (±action_scale rad);
    # the gripper's stays absolute, so "closed" squeezes with the actuator's full force.
    relative = np.full(model.nu, bool(params.get("relative_actions", False)))
    if grip >= 0:  # the gripper action spans its full range: −1 closed, +1 open
        center[grip] = 0.5 * (lower[grip] + upper[grip])
        scale[grip] = 0.5 * (upper[grip] - lower[grip])
        relative[grip] = False
    ee = _id(model, mujoco.mjtObj.mjOBJ_SITE, params.get("end_effector", "end_effector"), "site")
    obj = _id(model, mujoco.mjtObj.mjOBJ_BODY, params.get("object", "object"), "body")
    target_body = _id(model, mujoco.mjtObj.mjOBJ_BODY, params.get("target", "target"), "body")
    robot_bodies = [b for b in range(1, model.nbody) if b not in (obj, target_body)]
    return TaskContext(
        name=name,
        mj_model=model,
        dt=dt,
        episode_length=episode_length,
        joint_names=joints,
        joint_qpos=np.array([model.jnt_qposadr[j] for j in jids]),
        joint_qvel=np.array([model.jnt_dofadr[j] for j in jids]),
        init_qpos=data.qpos.copy(),
        init_qvel=np.zeros(model.nv),
        init_ctrl=data.ctrl.copy(),
        action_mode="position",
        action_center=center,
        action_scale=scale,
        action_relative=relative,
        ctrl_lower=lower,
        ctrl_upper=upper,
        points={"end_effector": ("site", ee), "object": ("body", obj), "target": ("info", -1)},
        target_mocap=int(model.body_mocapid[target_body]),
        default_target=data.mocap_pos[model.body_mocapid[target_body]].copy(),
        params={**params, "robot_bodies": robot_bodies},
    )
