"""pick_place: the sim arm picks the box off the table and places it at the goal (on the table or
in the air). Success means placed, not passed through: at the episode's end the box has been
within `success_threshold` (m) of the goal for the last `hold_s` seconds.

Two latches are carried in `info` across the steps of an episode: `reached` (the gripper has been
within `reach_threshold` of the box; rewards for moving the box are gated on it, so pushing the
box around without grasping it pays nothing — MuJoCo Playground's PandaPickCube gates its
box-to-target reward the same way) and `at_goal` (consecutive steps with the box at the goal).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from joshua.envs.tasks.arm import ARM_MJCF, build_arm_context
from joshua.envs.tasks.registry import TaskSpec, register_task

SUCCESS_THRESHOLD = 0.03   # m, box centre to goal
HOLD_S = 0.5               # the box stays there this long at the end
REACH_THRESHOLD = 0.02     # m, end effector to box centre: the "reached" latch


def _param(ctx, name: str, default: float) -> float:
    return float(ctx.params.get(name, default))


def hold_steps(ctx) -> int:
    """Control steps the box must stay at the goal for a success."""
    return max(1, math.ceil(_param(ctx, "hold_s", HOLD_S) / ctx.dt - 1e-9))


def _init_info(ctx) -> dict:
    return {"reached": jnp.zeros((), jnp.float32), "at_goal": jnp.zeros((), jnp.int32)}


def _update_info(ctx, data, info) -> dict:
    ee, box = ctx.point(data, info, "end_effector"), ctx.point(data, info, "object")
    near = jnp.linalg.norm(ee - box) < _param(ctx, "reach_threshold", REACH_THRESHOLD)
    at_goal = jnp.linalg.norm(box - info["target"]) < _param(ctx, "success_threshold", SUCCESS_THRESHOLD)
    return {**info,
            "reached": jnp.maximum(info["reached"], near.astype(jnp.float32)),
            "at_goal": jnp.where(at_goal, info["at_goal"] + 1, 0).astype(jnp.int32)}


def _success(ctx, data, info) -> jax.Array:
    return info["at_goal"] >= hold_steps(ctx)


SPEC = register_task(
    TaskSpec(
        name="pick_place",
        default_mjcf=ARM_MJCF,
        build_context=lambda m, p, dt, n: build_arm_context("pick_place", m, p, dt, n),
        success=_success,
        init_info=_init_info,
        update_info=_update_info,
    )
)
