"""Observation terms: `fn(ctx, data, info, **params) -> 1-D array`; the task concatenates them in
config order, so the observation layout is the config's term list."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from mujoco import mjx

from joshua.envs.context import TaskContext
from joshua.envs.mjx_private import jax_data
from joshua.envs.terms.registry import register


@register("observations")
def joint_positions(ctx: TaskContext, data: mjx.Data, info: dict[str, Any]) -> jax.Array:
    """Positions of the robot's controlled joints (config order of the task's joints)."""
    return data.qpos[ctx.joint_qpos]


@register("observations")
def joint_velocities(ctx: TaskContext, data: mjx.Data, info: dict[str, Any], scale: float = 1.0) -> jax.Array:
    return data.qvel[ctx.joint_qvel] * scale


@register("observations")
def end_effector_pos(ctx: TaskContext, data: mjx.Data, info: dict[str, Any]) -> jax.Array:
    return ctx.point(data, info, "end_effector")


@register("observations")
def target_position(ctx: TaskContext, data: mjx.Data, info: dict[str, Any]) -> jax.Array:
    return info["target"]


@register("observations")
def relative_position(
    ctx: TaskContext, data: mjx.Data, info: dict[str, Any], a: str = "end_effector", b: str = "target"
) -> jax.Array:
    """b − a, e.g. the vector from the end effector to the target."""
    return ctx.point(data, info, b) - ctx.point(data, info, a)


@register("observations")
def object_pose(ctx: TaskContext, data: mjx.Data, info: dict[str, Any], body: str = "object") -> jax.Array:
    """Position (3) and orientation quaternion (4) of a body."""
    _, idx = ctx.resolve_point(body)
    return jnp.concatenate([data.xpos[idx], data.xquat[idx]])


@register("observations")
def body_pose(ctx: TaskContext, data: mjx.Data, info: dict[str, Any], exclude_xy: bool = True) -> jax.Array:
    """The free root's qpos (x, y, z, quaternion); without x, y by default (Brax's ant layout)."""
    start = ctx.root_qpos + (2 if exclude_xy else 0)
    return data.qpos[start : ctx.root_qpos + 7]


@register("observations")
def root_velocity(ctx: TaskContext, data: mjx.Data, info: dict[str, Any]) -> jax.Array:
    """The free root's qvel (linear, angular)."""
    return data.qvel[ctx.root_qvel : ctx.root_qvel + 6]


@register("observations")
def contact_forces(
    ctx: TaskContext, data: mjx.Data, info: dict[str, Any], low: float = -1.0, high: float = 1.0
) -> jax.Array:
    """External (contact) wrench on every body but the world, clipped (Gym's ant cfrc_ext).
    Needs the full forward pass at reset (the env core does it when this term is used)."""
    return jnp.clip(jax_data(data).cfrc_ext[1:], low, high).ravel()


@register("observations")
def gripper_opening(ctx: TaskContext, data: mjx.Data, info: dict[str, Any], joint: str = "gripper") -> jax.Array:
    import mujoco

    jid = mujoco.mj_name2id(ctx.mj_model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    return data.qpos[ctx.mj_model.jnt_qposadr[jid]][None]


# Terms that read quantities only the full forward pass computes (the core then resets with forward).
NEEDS_FORWARD = {"contact_forces"}
