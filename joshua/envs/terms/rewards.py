"""Reward terms: `fn(ctx, step, **params) -> scalar`; the task sums weight × term."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from joshua.envs.context import StepView, TaskContext
from joshua.envs.mjx_private import jax_data
from joshua.envs.terms.registry import register


def _distance(ctx: TaskContext, step: StepView, a: str, b: str) -> jax.Array:
    return jnp.linalg.norm(ctx.point(step.data, step.info, a) - ctx.point(step.data, step.info, b))


def _gated(step: StepView, value: jax.Array, gate: str) -> jax.Array:
    """`value` where the task's info flag `gate` is set (e.g. pick_place's "reached": the gripper
    has been at the box this episode), else 0; no gate: `value`."""
    if not gate:
        return value
    if gate not in step.info:
        raise ValueError(f"reward gate {gate!r}: the task keeps no such flag (has {', '.join(sorted(step.info))})")
    return value * step.info[gate].astype(value.dtype)


@register("rewards")
def distance_reward(
    ctx: TaskContext,
    step: StepView,
    a: str = "end_effector",
    b: str = "target",
    kind: str = "tanh",
    scale: float = 0.1,
    gate: str = "",
) -> jax.Array:
    """Closeness of points a and b: `linear` −d, `tanh` 1 − tanh(d/scale), `exp` exp(−d²/scale²);
    only while the info flag `gate` is set, if one is named."""
    d = _distance(ctx, step, a, b)
    if kind == "linear":
        value = -d
    elif kind == "tanh":
        value = 1.0 - jnp.tanh(d / scale)
    elif kind == "exp":
        value = jnp.exp(-jnp.square(d / scale))
    else:
        raise ValueError(f"distance_reward: kind {kind!r} is not one of linear, tanh, exp")
    return _gated(step, value, gate)


@register("rewards")
def success_bonus(
    ctx: TaskContext, step: StepView, a: str = "end_effector", b: str = "target", threshold: float = 0.05,
    gate: str = "",
) -> jax.Array:
    """1 while points a and b are closer than `threshold` (m) (and the info flag `gate` is set)."""
    return _gated(step, (_distance(ctx, step, a, b) < threshold).astype(jnp.float32), gate)


@register("rewards")
def contact_penalty(ctx: TaskContext, step: StepView, pairs: tuple[str, ...] = ("left_table", "right_table")) -> jax.Array:
    """−1 while any of the MJCF's named contact `pairs` touches (e.g. the fingers on the table)."""
    import mujoco
    import numpy as np

    ids = [mujoco.mj_name2id(ctx.mj_model, mujoco.mjtObj.mjOBJ_PAIR, p) for p in pairs]
    missing = [p for p, i in zip(pairs, ids, strict=True) if i < 0]
    if missing:
        raise ValueError(f"contact_penalty: the MJCF has no contact pair {missing}")
    geoms = {(int(ctx.mj_model.pair_geom1[i]), int(ctx.mj_model.pair_geom2[i])) for i in ids}
    contact = jax_data(step.data).contact
    if contact.dist.shape[0] == 0:
        return jnp.zeros(())
    g1, g2 = np.array([g[0] for g in geoms]), np.array([g[1] for g in geoms])
    match = ((contact.geom1[:, None] == g1) & (contact.geom2[:, None] == g2)).any(axis=1)
    return -jnp.any(match & (contact.dist < 0)).astype(jnp.float32)


@register("rewards")
def energy_penalty(ctx: TaskContext, step: StepView, kind: str = "action") -> jax.Array:
    """−Σ action² (`action`, Brax's ctrl cost), −Σ qvel² of the robot joints (`velocity`) or
    −Σ actuator force² (`torque`)."""
    if kind == "action":
        return -jnp.sum(jnp.square(step.action))
    if kind == "velocity":
        return -jnp.sum(jnp.square(step.data.qvel[ctx.joint_qvel]))
    if kind == "torque":
        return -jnp.sum(jnp.square(step.data.actuator_force))
    raise ValueError(f"energy_penalty: kind {kind!r} is not one of action, velocity, torque")


@register("rewards")
def alive_bonus(ctx: TaskContext, step: StepView) -> jax.Array:
    return jnp.ones(())


@register("rewards")
def forward_velocity(ctx: TaskContext, step: StepView, point: str = "root", axis: int = 0) -> jax.Array:
    """Velocity of a point along a world axis over the control step (Brax ant's forward reward)."""
    after = ctx.point(step.data, step.info, point)
    before = ctx.point(step.prev_data, step.info, point)
    return (after[axis] - before[axis]) / ctx.dt


@register("rewards")
def lift_reward(
    ctx: TaskContext, step: StepView, point: str = "object", height: float = 0.1, rest_z: float = 0.025
) -> jax.Array:
    """Fraction of `height` (m) that a point is lifted above its resting height, in [0, 1]."""
    z = ctx.point(step.data, step.info, point)[2]
    return jnp.clip((z - rest_z) / height, 0.0, 1.0)


@register("rewards")
def action_rate_penalty(ctx: TaskContext, step: StepView) -> jax.Array:
    """−Σ (ctrl − previous ctrl)²: smooth commands."""
    return -jnp.sum(jnp.square(step.data.ctrl - step.prev_data.ctrl))
