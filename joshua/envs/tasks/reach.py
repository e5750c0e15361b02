"""reach: the sim arm's end effector to a random 3-D target (success: within `success_threshold`)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from joshua.envs.tasks.arm import ARM_MJCF, build_arm_context
from joshua.envs.tasks.registry import TaskSpec, register_task


def _success(ctx, data, info) -> jax.Array:
    d = jnp.linalg.norm(ctx.point(data, info, "end_effector") - info["target"])
    return d < ctx.params.get("success_threshold", 0.05)


SPEC = register_task(
    TaskSpec(
        name="reach",
        default_mjcf=ARM_MJCF,
        build_context=lambda m, p, dt, n: build_arm_context("reach", m, p, dt, n),
        success=_success,
    )
)
