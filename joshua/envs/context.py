"""What terms may know about a task: static indices and constants, fixed when the env is built.

A TaskContext is plain Python/numpy (hashable by identity), so terms index MJX arrays with constant
indices inside `jit`; nothing in it changes during training. `StepView` is what reward and
termination terms see for one control step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from joshua.config.errors import ConfigError


class StepView(NamedTuple):
    """One control step as terms see it: physics after and before, the (clipped) action, info."""

    data: mjx.Data
    prev_data: mjx.Data
    action: jax.Array
    info: dict[str, Any]


@dataclass(eq=False)
class TaskContext:
    """Static facts about one task on one model (indices are numpy, constants are numpy)."""

    name: str
    mj_model: mujoco.MjModel
    dt: float                           # control step (s)
    episode_length: int
    joint_names: list[str]
    joint_qpos: np.ndarray              # qpos addresses of the robot's controlled joints
    joint_qvel: np.ndarray
    init_qpos: np.ndarray
    init_qvel: np.ndarray
    init_ctrl: np.ndarray
    # "torque": ctrl = action; "position": ctrl = center + scale·action, except the joints marked
    # in `action_relative`, whose ctrl = their measured position + scale·action (a step from where
    # the joint is: smooth exploration, and a deployed policy needs no memory of its last command)
    action_mode: str
    action_center: np.ndarray
    action_scale: np.ndarray
    ctrl_lower: np.ndarray
    ctrl_upper: np.ndarray
    points: dict[str, tuple[str, int]] = field(default_factory=dict)   # name → ("site"|"body"|"info", id)
    root_qpos: int = -1                 # qpos address of a free root joint (-1: none)
    root_qvel: int = -1
    target_mocap: int = -1              # mocap index showing info["target"] (-1: none)
    default_target: np.ndarray = field(default_factory=lambda: np.zeros(3))
    params: dict[str, Any] = field(default_factory=dict)
    action_limit: float = 1.0           # actions are clipped to ±this (Isaac ports: effort limit / (gear·scale))
    action_relative: np.ndarray | None = None  # bool per action: position mode, relative to the measured position

    @property
    def action_size(self) -> int:
        return len(self.action_center)

    def point(self, data: mjx.Data, info: dict[str, Any], name: str) -> jax.Array:
        """World position of a named point: a task point (end_effector, object, target, root) or
        any body/site of the model."""
        kind, idx = self.resolve_point(name)
        if kind == "info":
            return info["target"]
        if kind == "site":
            return data.site_xpos[idx]
        return data.xpos[idx]

    def resolve_point(self, name: str) -> tuple[str, int]:
        if name in self.points:
            return self.points[name]
        site = mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_SITE, name)
        if site >= 0:
            return ("site", site)
        body = mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_BODY, name)
        if body >= 0:
            return ("body", body)
        raise ConfigError(
            f"task {self.name}: unknown point {name!r}; task points: {', '.join(self.points)}, "
            "or any body/site name of the MJCF"
        )

    def action_to_ctrl(self, action: jax.Array, joint_positions: jax.Array | None = None) -> jax.Array:
        """The actuators' ctrl for an action; `joint_positions` (the controlled joints' measured
        positions) is needed when some actions are relative."""
        action = jnp.clip(action, -self.action_limit, self.action_limit)
        if self.action_mode == "torque":
            return action
        center = self.action_center
        if self.action_relative is not None and self.action_relative.any():
            center = jnp.where(self.action_relative, joint_positions, center)
        ctrl = center + self.action_scale * action
        return jnp.clip(ctrl, self.ctrl_lower, self.ctrl_upper)

    def ctrl_to_action(self, ctrl: np.ndarray) -> np.ndarray:
        """Inverse of action_to_ctrl (host side, for deployment and tests)."""
        if self.action_mode == "torque":
            return np.asarray(ctrl)
        return (np.asarray(ctrl) - self.action_center) / self.action_scale


def floating_torque_context(
    name: str, model: mujoco.MjModel, dt: float, episode_length: int, joints: list[int],
    init_qpos: np.ndarray, params: dict[str, Any], points: dict[str, tuple[str, int]] | None = None, **extra: Any,
) -> TaskContext:
    """A legged robot on a free root joint, its actuators driven by torque (ctrl = action): the
    context ant, isaac_ant and trileg share; `joints` are the controlled joints' ids."""
    root = next(j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE)
    return TaskContext(
        name=name,
        mj_model=model,
        dt=dt,
        episode_length=episode_length,
        joint_names=[mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints],
        joint_qpos=np.array([model.jnt_qposadr[j] for j in joints]),
        joint_qvel=np.array([model.jnt_dofadr[j] for j in joints]),
        init_qpos=init_qpos,
        init_qvel=np.zeros(model.nv),
        init_ctrl=np.zeros(model.nu),
        action_mode="torque",
        action_center=np.zeros(model.nu),
        action_scale=np.ones(model.nu),
        ctrl_lower=model.actuator_ctrlrange[:, 0].copy(),
        ctrl_upper=model.actuator_ctrlrange[:, 1].copy(),
        points={"root": ("body", int(model.jnt_bodyid[root])), **(points or {})},
        root_qpos=int(model.jnt_qposadr[root]),
        root_qvel=int(model.jnt_dofadr[root]),
        params=dict(params),
        **extra,
    )

