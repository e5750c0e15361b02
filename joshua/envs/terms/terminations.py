"""Termination terms: `fn(ctx, step, **params) -> bool`. `max_steps` is a truncation (time limit):
PPO bootstraps through it instead of treating it as a terminal state."""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
from mujoco import mjx

from joshua.envs.context import StepView, TaskContext
from joshua.envs.mjx_private import jax_data
from joshua.envs.terms.registry import register


@register("terminations", truncation=True)
def max_steps(ctx: TaskContext, step: StepView, steps: int = 0) -> jax.Array:
    """Time limit: `steps` control steps (0 = the task's episode_length)."""
    return step.info["step"] >= (steps or ctx.episode_length)


@register("terminations")
def out_of_bounds(
    ctx: TaskContext,
    step: StepView,
    point: str = "object",
    low: Sequence[float] = (-1.0, -1.0, -0.1),
    high: Sequence[float] = (1.0, 1.0, 2.0),
) -> jax.Array:
    p = ctx.point(step.data, step.info, point)
    return jnp.any((p < jnp.asarray(low)) | (p > jnp.asarray(high)))


@register("terminations")
def fallen(
    ctx: TaskContext, step: StepView, point: str = "root", min_z: float = 0.2, max_z: float = 1.0
) -> jax.Array:
    """Height of a point outside [min_z, max_z] (Brax ant's unhealthy test on the torso)."""
    z = ctx.point(step.data, step.info, point)[2]
    return (z < min_z) | (z > max_z)


@register("terminations")
def self_collision(ctx: TaskContext, step: StepView, min_dist: float = 0.0) -> jax.Array:
    """A contact between two geoms of the robot (not world, not the task's object) deeper than
    `min_dist`. Only contacts the MJCF enables (pairs/contype) are seen."""
    import numpy as np

    robot = np.zeros(ctx.mj_model.ngeom, dtype=bool)
    robot_bodies = set(ctx.params.get("robot_bodies", []))
    for g in range(ctx.mj_model.ngeom):
        robot[g] = int(ctx.mj_model.geom_bodyid[g]) in robot_bodies
    contact = jax_data(step.data).contact
    if contact.dist.shape[0] == 0:
        return jnp.zeros((), dtype=bool)
    both = jnp.asarray(robot)[contact.geom1] & jnp.asarray(robot)[contact.geom2]
    return jnp.any(both & (contact.dist < -min_dist))


def state_nonfinite(data: mjx.Data) -> jax.Array:
    """NaN/inf in qpos or qvel (the env core's divergence guard builds on it)."""
    return ~(jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel)))


@register("terminations")
def nonfinite(ctx: TaskContext, step: StepView) -> jax.Array:
    """The simulation diverged (NaN/inf state)."""
    return state_nonfinite(step.data)
