"""Reset terms: `fn(ctx, key, start, **params) -> start`, applied in config order to the start
dict {qpos, qvel, ctrl, target, dr} before the first physics step of an episode."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp

from joshua.envs.context import TaskContext
from joshua.envs.terms.registry import register

Start = dict[str, Any]


@register("resets")
def randomize_init(
    ctx: TaskContext, key: jax.Array, start: Start, noise: float = 0.1, velocity_noise: float = 0.1,
    joints: str = "all",
) -> Start:
    """qpos += U(−noise, noise), qvel = velocity_noise · N(0, 1); on `all` qpos entries (Brax's
    ant reset, quaternion included) or only the `robot` joints."""
    k1, k2 = jax.random.split(key)
    qpos, qvel = start["qpos"], start["qvel"]
    if joints == "all":
        qpos = qpos + jax.random.uniform(k1, qpos.shape, minval=-noise, maxval=noise)
        qvel = velocity_noise * jax.random.normal(k2, qvel.shape)
    elif joints == "robot":
        n = len(ctx.joint_qpos)
        qpos = qpos.at[ctx.joint_qpos].add(jax.random.uniform(k1, (n,), minval=-noise, maxval=noise))
        qvel = qvel.at[ctx.joint_qvel].set(velocity_noise * jax.random.normal(k2, (n,)))
    else:
        raise ValueError(f"randomize_init: joints {joints!r} is not one of all, robot")
    return {**start, "qpos": qpos, "qvel": qvel}


@register("resets")
def randomize_target(
    ctx: TaskContext, key: jax.Array, start: Start,
    low: Sequence[float] = (0.25, -0.3, 0.05), high: Sequence[float] = (0.6, 0.3, 0.4),
    table_fraction: float = 0.0, table_z: float = 0.025,
) -> Start:
    """Target position uniform in the box [low, high] (world frame, m); with probability
    `table_fraction` its height is `table_z` instead (a goal on the table: pick_place's box
    resting there)."""
    k1, k2 = jax.random.split(key)
    target = jax.random.uniform(k1, (3,), minval=jnp.asarray(low), maxval=jnp.asarray(high))
    if table_fraction > 0:
        target = target.at[2].set(jnp.where(jax.random.uniform(k2) < table_fraction, table_z, target[2]))
    return {**start, "target": target}


@register("resets")
def randomize_object(
    ctx: TaskContext, key: jax.Array, start: Start, body: str = "object",
    low: Sequence[float] = (0.35, -0.15), high: Sequence[float] = (0.55, 0.15), yaw: float = 0.0,
) -> Start:
    """The object's free-joint x, y uniform in [low, high], and its yaw uniform in ±`yaw` rad."""
    import mujoco

    bid = mujoco.mj_name2id(ctx.mj_model, mujoco.mjtObj.mjOBJ_BODY, body)
    adr = int(ctx.mj_model.jnt_qposadr[ctx.mj_model.body_jntadr[bid]])
    k1, k2 = jax.random.split(key)
    xy = jax.random.uniform(k1, (2,), minval=jnp.asarray(low), maxval=jnp.asarray(high))
    qpos = start["qpos"].at[adr : adr + 2].set(xy)
    if yaw > 0:
        angle = jax.random.uniform(k2, (), minval=-yaw, maxval=yaw)
        qpos = qpos.at[adr + 3 : adr + 7].set(jnp.array([jnp.cos(angle / 2), 0.0, 0.0, jnp.sin(angle / 2)]))
    return {**start, "qpos": qpos}


@register("resets")
def domain_randomize(
    ctx: TaskContext, key: jax.Array, start: Start,
    friction: Sequence[float] = (1.0, 1.0), mass: Sequence[float] = (1.0, 1.0),
    damping: Sequence[float] = (1.0, 1.0),
) -> Start:
    """Per-episode scale factors, uniform in each [lo, hi], for geom friction, body mass and dof
    damping; the env core applies them to the model of that env."""
    k1, k2, k3 = jax.random.split(key, 3)
    dr = {
        "friction": jax.random.uniform(k1, (), minval=friction[0], maxval=friction[1]),
        "mass": jax.random.uniform(k2, (), minval=mass[0], maxval=mass[1]),
        "damping": jax.random.uniform(k3, (), minval=damping[0], maxval=damping[1]),
    }
    return {**start, "dr": dr}
