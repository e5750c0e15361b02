"""Isaac-style locomotion terms: the observations and rewards of Isaac Lab's direct `LocomotionEnv`
(isaaclab_tasks/direct/locomotion/locomotion_env.py), which its Ant and Humanoid share, as small
pure functions over `mjx.Data`.

Frames: the torso's rotation is `data.xmat[body]` (body → world). Isaac's `heading_vec` and
`up_vec` are its x and z columns (start rotation identity); `vel_loc`/`angvel_loc` are the root
velocities in the torso frame (MuJoCo's free joint holds linear velocity in world and angular
velocity already in the body frame). The walk target is `info["target"]` (Isaac: 1000 m along +x).
Every constant named in docs/isaac_port.md is a parameter here with Isaac's value as default.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from joshua.config.errors import ConfigError
from joshua.envs.context import StepView, TaskContext
from joshua.envs.terms.registry import register


# -- frame helpers (not terms) ----------------------------------------------------------------
def _body(ctx: TaskContext, point: str) -> int:
    kind, idx = ctx.resolve_point(point)
    if kind != "body":
        raise ConfigError(f"task {ctx.name}: locomotion terms need a body as point, got {point!r} ({kind})")
    return idx


def _rotation(ctx: TaskContext, data: mjx.Data, point: str) -> jax.Array:
    return data.xmat[_body(ctx, point)].reshape(3, 3)


def _root_qvel(ctx: TaskContext) -> int:
    if ctx.root_qvel < 0:
        raise ConfigError(f"task {ctx.name}: this term needs a free root joint (ctx.root_qvel)")
    return ctx.root_qvel


def _to_target_xy(ctx: TaskContext, data: mjx.Data, info: dict[str, Any], point: str) -> jax.Array:
    """Target − torso with z zeroed (Isaac's `to_target[:, 2] = 0`)."""
    d = info["target"] - data.xpos[_body(ctx, point)]
    return d.at[2].set(0.0)


def wrap_angle(x: jax.Array) -> jax.Array:
    """Isaac's normalize_angle: atan2(sin x, cos x), into (−π, π]."""
    return jnp.arctan2(jnp.sin(x), jnp.cos(x))


def roll_yaw(quat: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Roll and yaw of a (w, x, y, z) quaternion, extrinsic XYZ (isaacsim get_euler_xyz), in (−π, π]."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    roll = jnp.arctan2(2.0 * (w * x + y * z), w * w - x * x - y * y + z * z)
    yaw = jnp.arctan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)
    return roll, yaw


def joint_ranges(ctx: TaskContext) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper limits of the task's joints, in ctx order (static)."""
    ids = [mujoco.mj_name2id(ctx.mj_model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ctx.joint_names]
    rng = ctx.mj_model.jnt_range[ids]
    return rng[:, 0].copy(), rng[:, 1].copy()


def scaled_joint_positions(ctx: TaskContext, data: mjx.Data) -> jax.Array:
    """Joint positions mapped from [lower, upper] onto [−1, 1] (Isaac's `unscale`)."""
    lower, upper = joint_ranges(ctx)
    return (2.0 * data.qpos[ctx.joint_qpos] - upper - lower) / (upper - lower)


def up_projection_of(ctx: TaskContext, data: mjx.Data, point: str = "root") -> jax.Array:
    """World-z component of the torso's up axis (1 upright, 0 on its side)."""
    return _rotation(ctx, data, point)[2, 2]


def heading_projection_of(ctx: TaskContext, data: mjx.Data, info: dict[str, Any], point: str = "root") -> jax.Array:
    """Torso x axis · unit planar direction to the target (1 facing the target)."""
    heading = _rotation(ctx, data, point)[:, 0]
    to_target = _to_target_xy(ctx, data, info, point)
    return jnp.dot(heading, to_target / (jnp.linalg.norm(to_target) + 1e-9))


# -- observations ------------------------------------------------------------------------------
@register("observations")
def root_height(ctx: TaskContext, data: mjx.Data, info: dict[str, Any], point: str = "root") -> jax.Array:
    """Torso z (Isaac: torso_position[:, 2])."""
    return data.xpos[_body(ctx, point)][2:3]


@register("observations")
def root_linear_velocity_local(
    ctx: TaskContext, data: mjx.Data, info: dict[str, Any], point: str = "root", scale: float = 1.0
) -> jax.Array:
    """Root linear velocity in the torso frame (Isaac: vel_loc = quat_rotate_inverse(q, v_world))."""
    v = data.qvel[_root_qvel(ctx) : _root_qvel(ctx) + 3]
    return _rotation(ctx, data, point).T @ v * scale


@register("observations")
def root_angular_velocity_local(ctx: TaskContext, data: mjx.Data, info: dict[str, Any], scale: float = 1.0) -> jax.Array:
    """Root angular velocity in the torso frame × scale (Isaac: angvel_loc × angular_velocity_scale)."""
    return data.qvel[_root_qvel(ctx) + 3 : _root_qvel(ctx) + 6] * scale


@register("observations")
def root_yaw(ctx: TaskContext, data: mjx.Data, info: dict[str, Any], point: str = "root") -> jax.Array:
    return roll_yaw(data.xquat[_body(ctx, point)])[1][None]


@register("observations")
def root_roll(ctx: TaskContext, data: mjx.Data, info: dict[str, Any], point: str = "root") -> jax.Array:
    return roll_yaw(data.xquat[_body(ctx, point)])[0][None]


@register("observations")
def angle_to_target(
    ctx: TaskContext, data: mjx.Data, info: dict[str, Any], point: str = "root", target_axis: int = 2
) -> jax.Array:
    """wrap(atan2(target[a] − torso[a], target[x] − torso[x]) − yaw). Isaac's compute_rot uses
    a = 2 (z, an IsaacGym y-up legacy); a = 1 is the planar bearing. With the target 1000 m away
    both are ≈ −yaw."""
    pos = data.xpos[_body(ctx, point)]
    target = info["target"]
    axis = int(target_axis)  # config numbers arrive as floats
    walk = jnp.arctan2(target[axis] - pos[axis], target[0] - pos[0])
    return wrap_angle(walk - roll_yaw(data.xquat[_body(ctx, point)])[1])[None]


@register("observations")
def up_projection(ctx: TaskContext, data: mjx.Data, info: dict[str, Any], point: str = "root") -> jax.Array:
    return up_projection_of(ctx, data, point)[None]


@register("observations")
def heading_projection(ctx: TaskContext, data: mjx.Data, info: dict[str, Any], point: str = "root") -> jax.Array:
    return heading_projection_of(ctx, data, info, point)[None]


@register("observations")
def joint_positions_scaled(ctx: TaskContext, data: mjx.Data, info: dict[str, Any]) -> jax.Array:
    """Joint positions on [−1, 1] over their limits (Isaac: dof_pos_scaled)."""
    return scaled_joint_positions(ctx, data)


@register("observations")
def last_action(ctx: TaskContext, data: mjx.Data, info: dict[str, Any], scale: float = 1.0) -> jax.Array:
    """The action applied at the previous step (zeros at an episode start)."""
    return info["last_action"] * scale


# -- rewards (weights in config carry Isaac's scales) ----------------------------------------------
@register("rewards")
def progress_to_target(ctx: TaskContext, step: StepView, point: str = "root", potential_dt: float = 0.0) -> jax.Array:
    """potential − prev_potential with potential = −‖target − torso‖_xy / dt. Isaac divides by the
    physics dt (cfg.sim.dt, 1/120) while a step is 2 of them, so this is 2× the speed toward the
    target; `potential_dt` 0 = the model's timestep, as Isaac."""
    dt = potential_dt or float(ctx.mj_model.opt.timestep)
    before = jnp.linalg.norm(_to_target_xy(ctx, step.prev_data, step.info, point))
    after = jnp.linalg.norm(_to_target_xy(ctx, step.data, step.info, point))
    return (before - after) / dt


@register("rewards")
def upright_bonus(ctx: TaskContext, step: StepView, point: str = "root", threshold: float = 0.93) -> jax.Array:
    """1 while the up projection exceeds `threshold` (Isaac: up_reward, weight up_weight)."""
    return (up_projection_of(ctx, step.data, point) > threshold).astype(jnp.float32)


@register("rewards")
def heading_reward(ctx: TaskContext, step: StepView, point: str = "root", threshold: float = 0.8) -> jax.Array:
    """1 above `threshold`, else projection / threshold (Isaac: heading_reward, weight heading_weight)."""
    proj = heading_projection_of(ctx, step.data, step.info, point)
    return jnp.where(proj > threshold, 1.0, proj / threshold)


@register("rewards")
def power_penalty(ctx: TaskContext, step: StepView, velocity_scale: float = 0.2) -> jax.Array:
    """−Σ |action · joint velocity · velocity_scale| over the actuated joints (Isaac: electricity_cost,
    motor_effort_ratio 1)."""
    model = ctx.mj_model
    dofs = model.jnt_dofadr[model.actuator_trnid[:, 0]]
    return -jnp.sum(jnp.abs(step.action * step.data.qvel[dofs] * velocity_scale))


@register("rewards")
def joints_at_limit(ctx: TaskContext, step: StepView, threshold: float = 0.98) -> jax.Array:
    """−(number of joints whose scaled position exceeds `threshold`). Isaac counts the upper side
    only (dof_pos_scaled > 0.98); kept so."""
    return -jnp.sum(scaled_joint_positions(ctx, step.data) > threshold).astype(jnp.float32)


@register("rewards", replaces_sum=True)
def death_cost(ctx: TaskContext, step: StepView) -> jax.Array:
    """1 on a terminating step; with weight −2 the step's whole reward becomes −2 (Isaac:
    `torch.where(reset_terminated, death_cost, total_reward)`)."""
    return step.info["terminated"].astype(jnp.float32)
