"""The Isaac ports (isaac_ant, trileg): every locomotion term against a hand-computed value on a
known MJX state, the observation layout, the model settings taken from Isaac, reset and death."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from joshua.config.compose import compose_system_config
from joshua.config.errors import ConfigError
from joshua.envs import make_env
from joshua.envs.context import StepView
from joshua.envs.terms import REGISTRY
from joshua.envs.terms import locomotion as loco
from joshua.envs.terms import rewards as reward_terms

ISAAC_ANT_LAYOUT = [("root_height", 1), ("root_linear_velocity_local", 3), ("root_angular_velocity_local", 3),
                    ("root_yaw", 1), ("root_roll", 1), ("angle_to_target", 1), ("up_projection", 1),
                    ("heading_projection", 1), ("joint_positions_scaled", 8), ("joint_velocities", 8),
                    ("last_action", 8)]
YAW, ROLL = math.radians(30.0), math.radians(10.0)


def _task(overrides: list[str]):
    return compose_system_config("train", overrides).ai.training.task


@pytest.fixture(scope="module")
def ant():
    return make_env(_task(["task=isaac_ant"]))


@pytest.fixture(scope="module")
def trileg():
    return make_env(_task(["task=trileg"]))


def _quat(yaw: float, roll: float) -> np.ndarray:
    """R = Rz(yaw)·Rx(roll) (extrinsic x then z), as a (w, x, y, z) quaternion."""
    qz = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    qx = np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, qz, qx)
    return out


def _state(env, pos=(1.0, 2.0, 0.45), yaw=YAW, roll=ROLL, joints=None, qvel=None) -> mjx.Data:
    ctx = env.ctx
    qpos = ctx.init_qpos.copy()
    qpos[0:3] = pos
    qpos[3:7] = _quat(yaw, roll)
    for name, value in (joints or {}).items():
        qpos[ctx.joint_qpos[ctx.joint_names.index(name)]] = value
    vel = np.zeros(env.mj_model.nv) if qvel is None else np.asarray(qvel, float)
    data = mjx.make_data(env.model).replace(qpos=jnp.asarray(qpos, jnp.float32), qvel=jnp.asarray(vel, jnp.float32))
    return mjx.kinematics(env.model, data)


def _info(env, last_action=None, terminated=False):
    return {"target": jnp.asarray(env.ctx.default_target, jnp.float32),
            "last_action": jnp.zeros(env.action_size) if last_action is None else jnp.asarray(last_action),
            "terminated": jnp.asarray(terminated)}


def test_isaac_ant_model_and_layout_follow_isaac(ant):
    m = ant.mj_model
    assert ant.observation_size == 36 and ant.action_size == 8
    assert [(t["name"], t["size"]) for t in ant.observation_layout] == ISAAC_ANT_LAYOUT
    assert ant.dt == pytest.approx(1 / 60) and m.opt.timestep == pytest.approx(1 / 120)  # decimation 2
    assert ant.episode_length == 900                                                      # 15 s
    np.testing.assert_allclose(m.actuator_gear[:, 0], 7.5)        # action_scale 0.5 × joint_gears 15
    np.testing.assert_allclose(m.actuator_ctrlrange, [[-4.0, 4.0]] * 8)   # effort limit 30 N·m / 7.5
    assert ant.ctx.action_limit == pytest.approx(4.0)
    # joints listed in actuator order: joint j pairs with action j
    assert ant.ctx.joint_names == [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in m.actuator_trnid[:, 0]]
    lower, upper = loco.joint_ranges(ant.ctx)
    hips = [i for i, n in enumerate(ant.ctx.joint_names) if n.startswith("hip")]
    np.testing.assert_allclose(np.degrees(upper[hips]), 40.0, atol=1e-4)   # nv_ant.xml hips ±40°
    assert sorted(np.round(np.degrees(upper[[i for i in range(8) if i not in hips]]))) == [-30, -30, 100, 100]
    hinge_dofs = ant.ctx.joint_qvel
    np.testing.assert_allclose(m.dof_armature[hinge_dofs], 0.01)
    np.testing.assert_allclose(m.dof_damping[hinge_dofs], 0.1)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4      # Euler diverges with these joints


def test_backend_isaac_task_ant_is_the_isaac_port_and_mjx_ant_is_unchanged():
    assert _task(["backend=isaac", "task=ant"]) == _task(["task=isaac_ant"])
    brax = _task(["task=ant", "backend=mjx"])
    assert brax.name == "ant" and brax.control_dt == pytest.approx(0.05) and len(brax.observations) == 4
    assert _task(["backend=isaac", "task=trileg"]) == _task(["task=trileg"])


@pytest.mark.slow
def test_observation_terms_hand_computed(ant):
    ctx = ant.ctx
    v_world = np.array([0.5, -0.2, 0.1])
    w_local = np.array([0.1, 0.2, 0.3])
    qvel = np.zeros(ant.mj_model.nv)
    qvel[0:3], qvel[3:6] = v_world, w_local
    ankle_1 = ctx.joint_qvel[ctx.joint_names.index("ankle_1")]
    qvel[ankle_1] = 2.0
    data = _state(ant, joints={"hip_1": 0.2, "ankle_1": 1.0}, qvel=qvel)
    info = _info(ant, last_action=np.arange(8) * 0.1)
    rot = np.array([[math.cos(YAW), -math.sin(YAW), 0], [math.sin(YAW), math.cos(YAW), 0], [0, 0, 1]]) @ np.array(
        [[1, 0, 0], [0, math.cos(ROLL), -math.sin(ROLL)], [0, math.sin(ROLL), math.cos(ROLL)]])
    assert float(loco.root_height(ctx, data, info)[0]) == pytest.approx(0.45, abs=1e-6)
    np.testing.assert_allclose(loco.root_linear_velocity_local(ctx, data, info), rot.T @ v_world, atol=1e-5)
    np.testing.assert_allclose(loco.root_angular_velocity_local(ctx, data, info, scale=0.5), 0.5 * w_local, atol=1e-6)
    # the same two vectors from MuJoCo's own local-frame body velocity (C, independent of our terms)
    ref = mujoco.MjData(ant.mj_model)
    ref.qpos[:], ref.qvel[:] = np.asarray(data.qpos), qvel
    mujoco.mj_forward(ant.mj_model, ref)
    local = np.zeros(6)
    mujoco.mj_objectVelocity(ant.mj_model, ref, mujoco.mjtObj.mjOBJ_BODY, ctx.points["root"][1], local, 1)
    np.testing.assert_allclose(loco.root_angular_velocity_local(ctx, data, info), local[:3], atol=1e-5)
    np.testing.assert_allclose(loco.root_linear_velocity_local(ctx, data, info), local[3:], atol=1e-5)
    assert float(loco.root_yaw(ctx, data, info)[0]) == pytest.approx(YAW, abs=1e-5)
    assert float(loco.root_roll(ctx, data, info)[0]) == pytest.approx(ROLL, abs=1e-5)
    # Isaac's compute_rot: atan2(target_z − z, target_x − x) − yaw; the planar bearing with axis 1
    assert float(loco.angle_to_target(ctx, data, info)[0]) == pytest.approx(math.atan2(-0.45, 999.0) - YAW, abs=1e-5)
    assert float(loco.angle_to_target(ctx, data, info, target_axis=1)[0]) == pytest.approx(
        math.atan2(-2.0, 999.0) - YAW, abs=1e-5)
    assert float(loco.up_projection(ctx, data, info)[0]) == pytest.approx(math.cos(ROLL), abs=1e-5)
    to_target = np.array([999.0, -2.0, 0.0]) / math.hypot(999.0, 2.0)
    heading = np.array([math.cos(YAW), math.sin(YAW), 0.0])
    assert float(loco.heading_projection(ctx, data, info)[0]) == pytest.approx(heading @ to_target, abs=1e-5)
    scaled = np.asarray(loco.joint_positions_scaled(ctx, data, info))
    i_hip, i_ankle = ctx.joint_names.index("hip_1"), ctx.joint_names.index("ankle_1")
    assert scaled[i_hip] == pytest.approx(0.2 / math.radians(40), abs=1e-5)
    lo, hi = math.radians(30), math.radians(100)
    assert scaled[i_ankle] == pytest.approx((2 * 1.0 - hi - lo) / (hi - lo), abs=1e-5)
    obs = np.asarray(ant._observe(data, info))
    assert obs.shape == (36,)
    assert obs[-8 - 8 + i_ankle] == pytest.approx(0.2 * 2.0, abs=1e-6)       # joint velocity × dof_vel_scale
    np.testing.assert_allclose(obs[-8:], np.arange(8) * 0.1, atol=1e-6)     # previous actions


def test_reward_terms_hand_computed(ant):
    ctx = ant.ctx
    before = _state(ant, pos=(1.0, 2.0, 0.45))
    after = _state(ant, pos=(1.05, 2.0, 0.45))
    action = jnp.asarray([0.5, -1.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0])
    view = StepView(after, before, action, _info(ant))
    expected = (math.hypot(999.0, 2.0) - math.hypot(998.95, 2.0)) * 120.0   # ÷ sim dt 1/120
    assert float(loco.progress_to_target(ctx, view)) == pytest.approx(expected, rel=1e-3)
    assert float(loco.progress_to_target(ctx, view, potential_dt=1 / 60)) == pytest.approx(expected / 2, rel=1e-3)
    assert float(loco.upright_bonus(ctx, view)) == 1.0                       # cos 10° = 0.985 > 0.93
    tilted = StepView(_state(ant, roll=math.radians(30)), before, action, _info(ant))
    assert float(loco.upright_bonus(ctx, tilted)) == 0.0                     # cos 30° = 0.866
    assert float(loco.heading_reward(ctx, view)) == 1.0                      # proj ≈ 0.866 > 0.8
    turned = StepView(_state(ant, yaw=math.radians(60)), before, action, _info(ant))
    proj = math.cos(math.radians(60) + math.atan2(2.0, 999.0))
    assert float(loco.heading_reward(ctx, turned)) == pytest.approx(proj / 0.8, abs=1e-4)
    assert float(reward_terms.energy_penalty(ctx, view, kind="action")) == pytest.approx(-(0.25 + 1 + 4 + 1))
    # power: Σ|a_k · q̇(joint of actuator k) · 0.2|
    qvel = np.zeros(ant.mj_model.nv)
    qvel[ctx.joint_qvel] = [1.0, 2.0, -3.0, 0.5, 0.0, 0.0, 0.0, -1.0]      # actuator (= ctx) order
    moving = StepView(_state(ant, qvel=qvel), before, action, _info(ant))
    assert float(loco.power_penalty(ctx, moving)) == pytest.approx(
        -0.2 * (0.5 * 1 + 1.0 * 2 + 0 + 2.0 * 0.5 + 1.0 * 1.0), abs=1e-5)
    # joints at limit: upper side only (Isaac: dof_pos_scaled > 0.98)
    at_limit = _state(ant, joints={"ankle_1": math.radians(99.9), "ankle_2": math.radians(-30.05),
                                   "hip_3": math.radians(-39.9)})
    view_limit = StepView(at_limit, before, action, _info(ant))
    assert float(loco.joints_at_limit(ctx, view_limit)) == -2.0   # ankle_1 top, ankle_2 at its −30° top
    assert float(loco.death_cost(ctx, view)) == 0.0
    assert float(loco.death_cost(ctx, StepView(after, before, action, _info(ant, terminated=True)))) == 1.0
    assert "death_cost" in REGISTRY["rewards"]


@pytest.mark.slow
def test_reset_step_and_death(ant):
    ctx = ant.ctx
    reset, step = jax.jit(ant.reset), jax.jit(ant.step)
    s0 = reset(jax.random.PRNGKey(3))
    qpos = np.asarray(s0.data.qpos)
    np.testing.assert_allclose(qpos[:7], [0, 0, 0.5, 1, 0, 0, 0], atol=1e-6)       # ANT_CFG init_state
    feet = {n: qpos[ctx.joint_qpos[i]] for i, n in enumerate(ctx.joint_names) if n.startswith("ankle")}
    assert feet == pytest.approx({"ankle_1": 0.785398, "ankle_2": -0.785398, "ankle_3": -0.785398,
                                  "ankle_4": 0.785398}, abs=1e-6)
    np.testing.assert_array_equal(np.asarray(reset(jax.random.PRNGKey(4)).obs), np.asarray(s0.obs))  # no noise
    # a healthy step: the reward is the weighted sum of the terms
    s1 = step(s0, jnp.full(8, 9.0))    # beyond the ±4 limit: clipped
    np.testing.assert_allclose(np.asarray(s1.obs[-8:]), 4.0)
    parts = {k: float(v) for k, v in s1.metrics.items() if k.startswith("reward/")}
    assert float(s1.done) == 0.0 and float(s1.reward) == pytest.approx(sum(parts.values()), rel=1e-5)
    assert parts["reward/energy_penalty"] == pytest.approx(-0.005 * 8 * 16)
    # torso below the 0.31 m termination height: done (not a time-out), and the reward is −2
    low = s0.data.replace(qpos=s0.data.qpos.at[2].set(0.25))
    dying = step(s0.replace(data=low), jnp.zeros(8))
    assert float(dying.done) == 1.0 and float(dying.truncation) == 0.0
    assert float(dying.reward) == pytest.approx(-2.0)
    assert float(dying.metrics["episode_return"]) == pytest.approx(-2.0)
    np.testing.assert_allclose(np.asarray(dying.obs), np.asarray(s0.obs), atol=1e-6)    # auto-reset
    # the time limit truncates
    state = s0.replace(info={**s0.info, "step": jnp.asarray(899, jnp.int32)})
    timed = step(state, jnp.zeros(8))
    assert float(timed.done) == 1.0 and float(timed.truncation) == 1.0 and float(timed.reward) > 0


def test_trileg_asset_layout_and_passive_stand(trileg):
    m = trileg.mj_model
    assert trileg.action_size == 9 and trileg.observation_size == 39
    assert [t["size"] for t in trileg.observation_layout] == [1, 3, 3, 1, 1, 1, 1, 1, 9, 9, 9]
    assert trileg.ctx.joint_names == [f"{j}_{i}" for i in (1, 2, 3) for j in ("hip_yaw", "hip_pitch", "knee")]
    np.testing.assert_allclose(m.actuator_gear[:, 0], 7.5)
    np.testing.assert_allclose(m.dof_armature[trileg.ctx.joint_qvel], 0.1)   # geared motors
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4      # trained policies broke Euler
    assert 0.7 < float(m.body_subtreemass[1]) < 0.8                  # 0.76 kg
    d = mujoco.MjData(m)
    d.qpos[:] = trileg.ctx.init_qpos
    mujoco.mj_kinematics(m, d)
    feet = [d.geom_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"foot_{i}")] for i in (1, 2, 3)]
    angles = sorted(round(math.degrees(math.atan2(f[1], f[0])) % 360) for f in feet)
    assert angles == [60, 180, 300]                                   # three legs at 120°
    assert all(0.0 < f[2] - 0.08 < 0.05 for f in feet)                # feet just above the ground
    # unpowered, the joint stops carry it: 2 s of zero torque leave the torso above 0.31 m (MuJoCo C)
    for _ in range(240):
        d.ctrl[:] = 0.0
        mujoco.mj_step(m, d)
    assert 0.33 < d.qpos[2] < 0.45


def _bang_bang(env, record, envs: int = 16, steps: int = 300):
    """`record(state)` after each of `steps` vmapped steps of random ±effort-limit actions."""
    limit = env.ctx.action_limit
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), envs))

    def step(state, key):
        state = jax.vmap(env.step)(state, limit * jnp.sign(jax.random.normal(key, (envs, env.action_size))))
        return state, record(state)

    return jax.jit(lambda s: jax.lax.scan(step, s, jax.random.split(jax.random.PRNGKey(1), steps))[1])(state)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ant", "trileg"])
def test_saturated_torques_stay_bounded(name, request):
    """Bang-bang actions at the effort limit, 300 steps: with Euler and the Isaac ant's joints both
    robots diverged to |qvel| ~1e12 (the reason for RK4 and the trileg's armature)."""
    peak = _bang_bang(request.getfixturevalue(name), lambda s: jnp.abs(s.data.qvel).max())
    assert np.isfinite(peak).all() and float(peak.max()) < 500.0, float(peak.max())


@pytest.mark.slow
def test_a_blown_up_env_ends_its_episode_unrewarded():
    """Euler on the Isaac ant's joints blows up under saturated torques (the test above): the env
    core ends those episodes, zeroes their step reward and counts them, so returns stay sane."""
    env = make_env(_task(["task=isaac_ant", "ai.training.task.solver.integrator=euler"]))
    diverged, reward, speed = _bang_bang(
        env, lambda s: (s.metrics["diverged"], s.reward, jnp.abs(s.data.qvel).max()))
    assert float(diverged.sum()) > 0                       # blow-ups happened and were caught
    assert float(jnp.abs(reward).max()) < 1e4              # no -1e10 step rewards
    assert float(speed.max()) <= 1e3                       # every blown-up env restarted


def test_bad_isaac_config_is_a_clear_error():
    with pytest.raises(ConfigError, match=r"params.observation_size: 37 expected, the task gives 36"):
        make_env(_task(["task=isaac_ant", "ai.training.task.params.observation_size=37"]))
    with pytest.raises(ConfigError, match=r"params \(isaac_ant\): unknown \['gear'\]"):
        make_env(_task(["task=isaac_ant", "+ai.training.task.params.gear=3"]))
    with pytest.raises(ConfigError, match=r"unknown reward term 'death_cots'.*did you mean \"death_cost\""):
        make_env(_task(["task=isaac_ant", "ai.training.task.rewards.7.name=death_cots"]))
