"""Reward terms: `fn(ctx, step, **params) -> scalar`; the task sums weight × term."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from joshua.envs.context import StepView, TaskContext
from joshua.envs.terms import register


def _distance(ctx: TaskContext, step: StepView, a: str, b: str) -> jax.Array:
    return jnp.linalg.norm(ctx.point(step.data, step.info, a) - ctx.point(step.data, step.info, b))


@register("rewards")
def distance_reward(
    ctx: TaskContext,
    step: StepView,
    a: str = "end_effector",
    b: str = "target",
    kind: str = "tanh",
    scale: float = 0.1,
) -> jax.Array:
    """Closeness of points a and b: `linear` −d, `tanh` 1 − tanh(d/scale), `exp` exp(−d²/scale²)."""
    d = _distance(ctx, step, a, b)
    if kind == "linear":
        return -d
    if kind == "tanh":
        return 1.0 - jnp.tanh(d / scale)
    if kind == "exp":
        return jnp.exp(-jnp.square(d / scale))
    raise ValueError(f"distance_reward: kind {kind!r} is not one of linear, tanh, exp")


@register("rewards")
def success_bonus(
    ctx: TaskContext, step: StepView, a: str = "end_effector", b: str = "target", threshold: float = 0.05
) -> jax.Array:
    """1 while points a and b are closer than `threshold` (m)."""
    return (_distance(ctx, step, a, b) < threshold).astype(jnp.float32)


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
