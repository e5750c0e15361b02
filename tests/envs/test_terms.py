"""Term functions on real MJX data of the real sim arm / ant models (eager JAX, no env compile)."""

from __future__ import annotations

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
from joshua.envs.terms import REGISTRY, bind_terms
from joshua.envs.terms import observations as obs_terms
from joshua.envs.terms import resets as reset_terms
from joshua.envs.terms import rewards as reward_terms
from joshua.envs.terms import terminations as term_terms


@pytest.fixture(scope="module")
def reach_env():
    return make_env(compose_system_config("train", ["task=reach"]).ai.training.task)


@pytest.fixture(scope="module")
def arm_data(reach_env):
    """MJX data at a non-trivial arm pose, plus the same pose through MuJoCo's C kinematics."""
    ctx = reach_env.ctx
    qpos = ctx.init_qpos.copy()
    qpos[ctx.joint_qpos[:6]] += np.array([0.3, -0.2, 0.1, 0.4, -0.3, 0.2])
    data = mjx.make_data(reach_env.model).replace(qpos=jnp.asarray(qpos, jnp.float32))
    data = jax.jit(mjx.kinematics)(reach_env.model, data)  # one program, not one compile per operation
    ref = mujoco.MjData(reach_env.mj_model)
    ref.qpos[:] = qpos
    mujoco.mj_kinematics(reach_env.mj_model, ref)
    return data, ref, qpos


def test_every_kind_has_the_seed_terms():
    assert {"joint_positions", "joint_velocities", "end_effector_pos", "target_position", "body_pose",
            "contact_forces"} <= set(REGISTRY["observations"])
    assert {"distance_reward", "energy_penalty", "success_bonus", "alive_bonus", "forward_velocity"} <= set(
        REGISTRY["rewards"])
    assert {"out_of_bounds", "max_steps", "self_collision", "fallen"} <= set(REGISTRY["terminations"])
    assert {"randomize_target", "randomize_init", "domain_randomize"} <= set(REGISTRY["resets"])


def test_observation_terms_match_mujoco(reach_env, arm_data):
    ctx = reach_env.ctx
    data, ref, qpos = arm_data
    info = {"target": jnp.array([0.4, 0.1, 0.2])}
    np.testing.assert_allclose(obs_terms.joint_positions(ctx, data, info), qpos[ctx.joint_qpos], atol=1e-6)
    ee = ref.site_xpos[mujoco.mj_name2id(reach_env.mj_model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")]
    np.testing.assert_allclose(obs_terms.end_effector_pos(ctx, data, info), ee, atol=1e-5)
    rel = obs_terms.relative_position(ctx, data, info, a="end_effector", b="target")
    np.testing.assert_allclose(rel, np.array([0.4, 0.1, 0.2]) - ee, atol=1e-5)
    pose = obs_terms.object_pose(ctx, data, info)
    np.testing.assert_allclose(pose[:3], ref.xpos[mujoco.mj_name2id(reach_env.mj_model, mujoco.mjtObj.mjOBJ_BODY, "object")], atol=1e-6)
    assert obs_terms.joint_velocities(ctx, data, info, scale=0.1).shape == (7,)


def test_reward_terms_hand_computed(reach_env, arm_data):
    ctx = reach_env.ctx
    data, ref, _ = arm_data
    ee = np.asarray(obs_terms.end_effector_pos(ctx, data, {}))
    target = ee + np.array([0.03, 0.0, 0.04])  # 5 cm away
    action = jnp.array([0.5, -0.5, 0.0, 0.0, 0.0, 0.0, 1.0])
    view = StepView(data, data, action, {"target": jnp.asarray(target)})
    assert float(reward_terms.distance_reward(ctx, view, kind="linear")) == pytest.approx(-0.05, abs=1e-5)
    assert float(reward_terms.distance_reward(ctx, view, kind="tanh", scale=0.1)) == pytest.approx(
        1 - np.tanh(0.5), abs=1e-5)
    assert float(reward_terms.distance_reward(ctx, view, kind="exp", scale=0.05)) == pytest.approx(np.exp(-1), abs=1e-5)
    assert float(reward_terms.success_bonus(ctx, view, threshold=0.06)) == 1.0
    assert float(reward_terms.success_bonus(ctx, view, threshold=0.04)) == 0.0
    assert float(reward_terms.energy_penalty(ctx, view, kind="action")) == pytest.approx(-1.5)
    assert float(reward_terms.alive_bonus(ctx, view)) == 1.0


def test_forward_velocity_and_fallen_on_ant():
    env = make_env(compose_system_config("train", ["task=ant"]).ai.training.task)
    ctx = env.ctx
    assert env.mj_model.opt.iterations == 1 and env.mj_model.opt.ls_iterations == 4  # Brax's mjx settings
    assert env.dt == pytest.approx(0.05) and env.observation_size == 27 and env.action_size == 8
    d0 = mjx.make_data(env.model).replace(qpos=jnp.asarray(ctx.init_qpos, jnp.float32))
    d0 = mjx.kinematics(env.model, d0)
    moved = ctx.init_qpos.copy()
    moved[0] += 0.1  # torso 10 cm forward
    d1 = mjx.kinematics(env.model, d0.replace(qpos=jnp.asarray(moved, jnp.float32)))
    view = StepView(d1, d0, jnp.zeros(8), {})
    assert float(reward_terms.forward_velocity(ctx, view)) == pytest.approx(0.1 / 0.05, rel=1e-4)
    assert not bool(term_terms.fallen(ctx, view, min_z=0.2, max_z=1.0))
    low = moved.copy()
    low[2] = 0.1
    d2 = mjx.kinematics(env.model, d0.replace(qpos=jnp.asarray(low, jnp.float32)))
    assert bool(term_terms.fallen(ctx, StepView(d2, d0, jnp.zeros(8), {}), min_z=0.2, max_z=1.0))


def test_termination_terms(reach_env, arm_data):
    ctx = reach_env.ctx
    data, _, _ = arm_data
    view = StepView(data, data, jnp.zeros(7), {"step": jnp.asarray(ctx.episode_length), "target": jnp.zeros(3)})
    assert bool(term_terms.max_steps(ctx, view))
    assert not bool(term_terms.max_steps(ctx, view, steps=ctx.episode_length + 1))
    assert not bool(term_terms.out_of_bounds(ctx, view, point="object"))
    assert bool(term_terms.out_of_bounds(ctx, view, point="object", low=[0.5, -1, -1], high=[1, 1, 1]))


def test_reset_terms(reach_env):
    ctx = reach_env.ctx
    start = {"qpos": jnp.asarray(ctx.init_qpos), "qvel": jnp.zeros(reach_env.mj_model.nv),
             "ctrl": jnp.zeros(7), "target": jnp.zeros(3), "dr": {}}
    low, high = np.array([0.25, -0.3, 0.05]), np.array([0.55, 0.3, 0.35])
    targets = np.stack([np.asarray(reset_terms.randomize_target(ctx, jax.random.PRNGKey(i), start, low, high)["target"])
                        for i in range(20)])
    assert np.all(targets >= low) and np.all(targets <= high) and targets.std(0).min() > 0.03
    out = reset_terms.randomize_init(ctx, jax.random.PRNGKey(0), start, noise=0.05, velocity_noise=0.0, joints="robot")
    delta = np.asarray(out["qpos"]) - ctx.init_qpos
    assert np.all(np.abs(delta) <= 0.05) and np.abs(delta[ctx.joint_qpos]).max() > 0
    others = np.setdiff1d(np.arange(len(delta)), ctx.joint_qpos)
    assert np.abs(delta[others]).max() < 1e-6  # float32 round-off only
    dr = reset_terms.domain_randomize(ctx, jax.random.PRNGKey(1), start, friction=(0.5, 1.5), mass=(0.9, 1.1))["dr"]
    assert 0.5 <= float(dr["friction"]) <= 1.5 and 0.9 <= float(dr["mass"]) <= 1.1 and float(dr["damping"]) == 1.0


def test_unknown_terms_and_params_are_clear_errors():
    with pytest.raises(ConfigError, match=r"unknown reward term 'distance_rewrd'.*did you mean \"distance_reward\""):
        bind_terms("rewards", [{"name": "distance_rewrd", "weight": 1.0}], "ai.training.task")
    with pytest.raises(ConfigError, match=r"rewards\[0\] \(distance_reward\): unknown parameter 'threshhold'"):
        bind_terms("rewards", [{"name": "distance_reward", "weight": 1.0, "params": {"threshhold": 1}}], "t")
    task = compose_system_config("train", ["task=reach", "ai.training.task.name=reech"]).ai.training.task
    with pytest.raises(ConfigError, match="unknown task 'reech'.*did you mean \"reach\""):
        make_env(task)
