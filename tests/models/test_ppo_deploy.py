"""PPO_POLICY runs training's own network: on observations of the training env itself, the deployed
model's observation, action and joint command equal what training computes (the env's observation
terms; the network applied to the normalised observation, `env_action` and the env's clip, as the
evaluation acts; `TaskContext.action_to_ctrl`), for the shipped pick_place policy and for reach
checkpoints of each network layout. The jitted policy compiles once, at load."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from google.protobuf import json_format

from joshua.config.compose import compose_system_config
from joshua.envs import make_env
from joshua.models import Observation, build_model
from joshua.proto import joshua_pb2
from joshua.train import checkpoint as ckpt
from joshua.train.ppo.networks import ActorCritic, Normalizer, env_action
from joshua.train.ppo.update import init_train_state
from joshua.train.trainer import ppo_settings

REPO_ROOT = Path(__file__).resolve().parents[2]
SHIPPED = REPO_ROOT / "docs/results/pick_place_policy"
ATOL = 1e-5


def env_observations(env, n: int, seed: int):
    """n start states of the env with random joint velocities, and their observations as training
    computes them."""
    def one(key):
        k_reset, k_vel = jax.random.split(key)
        state = env.reset(k_reset)
        data = state.data.replace(qvel=0.5 * jax.random.normal(k_vel, state.data.qvel.shape))
        return data, state.info, env._observe(data, state.info)

    return jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(seed), n))


def deploy_observation(env, data, info, i: int) -> Observation:
    """What the node hands the model for env i: /joint_states (in another joint order than the
    policy's), the goal marker and the box pose."""
    ctx = env.ctx
    order = list(reversed(range(len(ctx.joint_names))))
    q, qd = np.asarray(data.qpos[i])[ctx.joint_qpos], np.asarray(data.qvel[i])[ctx.joint_qvel]
    extras = {"target_position": np.asarray(info["target"][i], np.float64)}
    if "object" in ctx.points:
        body = ctx.points["object"][1]
        extras["object_pose"] = np.concatenate([np.asarray(data.xpos[i, body]), np.asarray(data.xquat[i, body])])
    return Observation(joint_names=[ctx.joint_names[j] for j in order], joint_positions=q[order],
                       joint_velocities=qd[order], extras=extras)


def check_against_training(model, sampled, apply_fn, params, normalizer: Normalizer, squash: bool):
    env, data, info, obs = sampled
    ctx = env.ctx
    compiled = model.policy._act._cache_size()
    for i in range(obs.shape[0]):
        observation = deploy_observation(env, data, info, i)
        np.testing.assert_allclose(model.builder(observation), obs[i], atol=ATOL)
        mean, _, _ = apply_fn(params, normalizer(obs[i]))
        action = jnp.clip(env_action(mean, squash), -ctx.action_limit, ctx.action_limit)
        out = model.forward(observation)
        np.testing.assert_allclose(out["policy_action"], action, atol=ATOL)
        command = ctx.action_to_ctrl(action, data.qpos[i][ctx.joint_qpos])
        np.testing.assert_allclose(out["actions"], command, atol=ATOL)
    assert model.policy._act._cache_size() == compiled == 1  # compiled at load, never again


@pytest.fixture(scope="module")
def shipped_env():
    meta = json.loads((SHIPPED / "metadata.json").read_text())
    task = json_format.ParseDict(meta["config"]["ai"]["training"]["task"], joshua_pb2.TaskConfig())
    env = make_env(task)
    return (env, *env_observations(env, 8, 0))


@pytest.mark.slow
def test_the_shipped_pick_place_policy_acts_as_training_evaluates_it(shipped_env):
    env = shipped_env[0]
    model = build_model(joshua_pb2.ModelConfig(type=joshua_pb2.PPO_POLICY, checkpoint=str(SHIPPED), action_dim=7))
    meta, state = ckpt.load_metadata(SHIPPED), ckpt.load_state(SHIPPED)
    assert env.metadata()["observation_layout"] == meta["observation_layout"]
    norm = state["normalizer"]
    normalizer = Normalizer(jnp.asarray(norm["mean"]), jnp.asarray(norm["var"]), jnp.asarray(norm["count"]),
                            meta["ppo"]["obs_clip"])
    net = ActorCritic.from_metadata(meta["action_size"], meta["network"])
    assert model.policy.squash and model.relative[:6].all()
    check_against_training(model, shipped_env, net.apply, state["params"], normalizer, squash=True)


@pytest.fixture(scope="module")
def reach_env():
    env = make_env(compose_system_config("train", ["task=reach"]).ai.training.task)
    return (env, *env_observations(env, 8, 0))


LAYOUTS = {
    "gaussian": ["algo.activation=elu"],                     # CleanRL's Gaussian policy, separate trunks
    "tanh_normal": ["algo.scheme=brax", "algo.activation=swish"],   # Brax's tanh-normal, lecun_uniform
    "shared": ["algo.shared_backbone=true", "algo.activation=gelu", "algo.hidden_sizes=[32,16,8]",
               "algo.init_log_std=-0.5", "algo.obs_clip=-1"],
}


def reach_checkpoint(env, overrides: list[str], folder: Path):
    """A reach checkpoint of this layout with weights and observation statistics far from their
    initial values (so that actions span the clip), written as the trainer writes it."""
    config = compose_system_config("train", ["task=reach", *overrides])
    cfg = ppo_settings(config.ai.training.ppo)
    ts = init_train_state(env, cfg, 0)
    keys = iter(jax.random.split(jax.random.PRNGKey(1), 64))
    params = jax.tree.map(lambda p: p + 0.3 * jax.random.normal(next(keys), p.shape), ts.params)
    batch = 0.5 + 2.0 * jax.random.normal(next(keys), (256, env.observation_size))
    ts = ts.replace(params=params, normalizer=ts.normalizer.update(batch))
    network = {"hidden_sizes": list(cfg.hidden_sizes), "activation": cfg.activation,
               "shared_backbone": cfg.shared_backbone, "init_log_std": cfg.init_log_std,
               "policy_distribution": cfg.policy_distribution, "network_init": cfg.network_init,
               "stacked_trunks": True}
    meta = {**env.metadata(), "network": network, "ppo": {"obs_clip": cfg.obs_clip},
            "config": json_format.MessageToDict(config, preserving_proto_field_name=True)}
    ckpt.save_checkpoint(folder, ts, meta)
    return cfg, ts


@pytest.mark.slow
@pytest.mark.parametrize("layout", LAYOUTS)
def test_reach_checkpoints_of_every_layout_act_as_training_evaluates_them(reach_env, layout, tmp_path):
    env = reach_env[0]
    cfg, ts = reach_checkpoint(env, LAYOUTS[layout], tmp_path)
    model = build_model(joshua_pb2.ModelConfig(type=joshua_pb2.PPO_POLICY, checkpoint=str(tmp_path), action_dim=7))
    assert model.obs_clip == ts.normalizer.clip
    check_against_training(model, reach_env, cfg.network(env.action_size).apply, ts.params, ts.normalizer,
                           cfg.squash)


@pytest.mark.slow
def test_a_sampling_policy_draws_as_the_rollout_does(reach_env, tmp_path):
    """ppo_policy.deterministic=false: mean + std·noise (the rollout's sample), then the env's map."""
    env, data, info, obs = reach_env
    cfg, ts = reach_checkpoint(env, LAYOUTS["tanh_normal"], tmp_path)
    config = joshua_pb2.ModelConfig(type=joshua_pb2.PPO_POLICY, checkpoint=str(tmp_path), action_dim=7, seed=3,
                                    ppo_policy=joshua_pb2.PPOPolicyParams(deterministic=False))
    model = build_model(config)
    noise = np.random.default_rng(3).standard_normal((2, env.action_size))
    for i in range(2):
        mean, log_std, _ = cfg.network(env.action_size).apply(ts.params, ts.normalizer(obs[i]))
        expected = jnp.clip(env_action(mean + jnp.exp(log_std) * noise[i], True), -1.0, 1.0)
        out = model.forward(deploy_observation(env, data, info, i))
        np.testing.assert_allclose(out["policy_action"], expected, atol=ATOL)
