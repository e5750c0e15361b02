"""pick_place: the sim arm lifts the box and places it at the goal (success: box within
`success_threshold` of the goal)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from joshua.envs.tasks import TaskSpec, register_task
from joshua.envs.tasks.arm import ARM_MJCF, build_arm_context


def _success(ctx, data, info) -> jax.Array:
    d = jnp.linalg.norm(ctx.point(data, info, "object") - info["target"])
    return d < ctx.params.get("success_threshold", 0.05)


SPEC = register_task(
    TaskSpec(
        name="pick_place",
        default_mjcf=ARM_MJCF,
        build_context=lambda m, p, dt, n: build_arm_context("pick_place", m, p, dt, n),
        success=_success,
    )
)
