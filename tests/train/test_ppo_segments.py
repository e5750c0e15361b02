"""Brax's scheme (`scheme: brax`): the rollout cut into segments, GAE recomputed in every minibatch
with the current value function. Checked against the CleanRL scheme where the two must agree."""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.sharding import PartitionSpec as P

from joshua.config.compose import compose_system_config
from joshua.envs import make_env
from joshua.train.ppo.gae import compute_gae
from joshua.train.ppo.loss import normalize_advantages, ppo_loss, segment_ppo_loss
from joshua.train.ppo.networks import ActorCritic, Normalizer, gaussian_log_prob
from joshua.train.ppo.rollout import collect
from joshua.train.ppo.schemes import brax, cleanrl
from joshua.train.ppo.schemes.brax import cut_segments, to_segments
from joshua.train.ppo.update import (
    PPOSettings,
    init_train_state,
    init_train_states,
    make_mesh,
    make_optimizer,
    make_update,
    replicate,
    reset_envs,
)
from tests.conftest import TINY_ARM


def test_segments_keep_each_env_in_time_order_with_the_obs_after_them():
    steps, envs, length = 6, 3, 2
    t, e = np.meshgrid(np.arange(steps), np.arange(envs), indexing="ij")
    code = jnp.asarray(100 * t + e, jnp.float32)  # (T, E): step t of env e
    seg = np.asarray(to_segments(code, length))
    assert seg.shape == (steps // length * envs, length)
    for s in range(steps // length):
        for env in range(envs):
            np.testing.assert_array_equal(seg[s * envs + env], [100 * (s * length + k) + env for k in range(length)])
    traj = {name: code for name in ("action", "logp", "value", "reward", "done", "truncation")}
    traj["obs"] = code[..., None]
    last = jnp.asarray(100 * steps + np.arange(envs), jnp.float32)[:, None]
    scale_down = Normalizer(jnp.zeros(1), jnp.full(1, 1e8), jnp.ones(()))  # obs / 1e4, inside the ±10 clip
    data = cut_segments(traj, scale_down, last, length)
    after = np.round(np.asarray(data["bootstrap_obs"])[:, 0] * 1e4)
    # the obs after segment s of env e is step (s + 1)·L of env e; after the last one, `last` (coded alike)
    np.testing.assert_array_equal(after, [100 * (s + 1) * length + env for s in range(steps // length)
                                          for env in range(envs)])


@pytest.mark.slow
def test_segment_loss_equals_the_cleanrl_loss_on_per_segment_gae():
    segments, length, obs_size, gamma, lam = 6, 4, 5, 0.97, 0.95
    net = ActorCritic(2, (16, 16))
    params = net.init(jax.random.PRNGKey(0), jnp.zeros((1, obs_size)))
    k = jax.random.split(jax.random.PRNGKey(1), 4)
    obs = jax.random.normal(k[0], (segments, length, obs_size))
    after = jax.random.normal(k[1], (segments, obs_size))
    reward = jax.random.normal(k[2], (segments, length))
    done = jnp.zeros((segments, length)).at[1, 2].set(1.0).at[3, 3].set(1.0)
    truncation = jnp.zeros((segments, length)).at[3, 3].set(1.0)  # segment 3 ends in a time-out
    mean, log_std, value = net.apply(params, obs)
    action = mean + 0.2 * jax.random.normal(k[3], mean.shape)
    batch = {"obs": obs, "bootstrap_obs": after, "action": action, "logp": gaussian_log_prob(action, mean, log_std),
             "value": value, "reward": reward, "done": done, "truncation": truncation}
    gae = partial(compute_gae, gamma=gamma, gae_lambda=lam)
    # jitted as training runs them: one program each, not one compile per operation
    seg = jax.jit(lambda p: segment_ppo_loss(p, net.apply, batch, gae, True, None, 0.3, False, 0.5, 0.01))
    loss, stats = seg(params)

    _, _, boot = net.apply(params, after)
    adv, target = compute_gae(reward.T, value.T, boot, done.T, truncation.T, gamma, lam)
    flat = {"obs": obs.reshape(-1, obs_size), "action": action.reshape(-1, 2), "logp": batch["logp"].ravel(),
            "value": value.ravel(), "advantage": normalize_advantages(adv.T.ravel()), "target": target.T.ravel()}
    ref_fn = jax.jit(lambda p: ppo_loss(p, net.apply, flat, 0.3, False, 0.5, 0.01))
    ref_loss, ref_stats = ref_fn(params)
    assert float(loss) == pytest.approx(float(ref_loss), rel=1e-5, abs=1e-6)
    assert float(stats["loss/value"]) == pytest.approx(float(ref_stats["loss/value"]), rel=1e-5)
    # the gradient flows through the policy and the value head, never through the GAE targets
    grads = jax.jit(jax.grad(lambda p: seg(p)[0]))(params)
    ref = jax.jit(jax.grad(lambda p: ref_fn(p)[0]))(params)
    for a, b in zip(jax.tree.leaves(grads), jax.tree.leaves(ref), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-4, atol=1e-6)


@pytest.fixture(scope="module")
def reach_env():
    config = compose_system_config("train", [*TINY_ARM, "ai.training.task.episode_length=6",
                                             "ai.training.task.physics_substeps=2"])
    return make_env(config.ai.training.task)


def params_after_two_updates(env, cfg: PPOSettings, seed: int = 0, update=None):
    """The parameters after two updates from `seed` on one device (finite losses checked). `update`:
    one made by `make_update(env, cfg, one-device mesh)` already, so several seeds compile it once."""
    mesh = make_mesh(jax.devices()[:1])
    update = update or make_update(env, cfg, mesh)
    ts = replicate(init_train_state(env, cfg, seed), mesh)
    es = reset_envs(env, jax.random.PRNGKey(3 + seed), cfg.num_envs, mesh)
    for _ in range(2):
        ts, es, metrics = update(ts, es)
    assert np.isfinite(float(metrics["loss/value"]))
    return jax.device_get(ts.params)


@pytest.mark.slow
@pytest.mark.parametrize("policy_scheme", ["cleanrl", "brax"])
def test_one_segment_per_unroll_gives_the_cleanrl_update(reach_env, policy_scheme):
    """One minibatch, one epoch, no obs normalisation, λ = 1 (where Brax's vtrace advantage is GAE's):
    Brax's step on one segment per unroll, recomputing GAE with the params that collected it, must
    give CleanRL's step exactly (up to float round-off), for either scheme's policy. No entropy bonus:
    the schemes' policies count it differently (tests/train/test_ppo_tanh.py)."""
    base = dict(num_envs=8, num_steps=8, update_epochs=1, num_minibatches=1, hidden_sizes=(16, 16),
                learning_rate=1e-2, normalize_observations=False, gamma=0.97, gae_lambda=1.0, reward_scale=10.0,
                ent_coef=0.0)
    owner = PPOSettings(**base, scheme=policy_scheme, segment_length=8) if policy_scheme == "brax" else \
        PPOSettings(**base)
    apply_fn = owner.network(reach_env.action_size).apply
    mesh = make_mesh(jax.devices()[:1])
    ts = init_train_state(reach_env, owner, 0)
    es = jax.jit(jax.vmap(reach_env.reset))(jax.random.split(jax.random.PRNGKey(3), owner.num_envs))
    es, traj = jax.jit(lambda s: collect(reach_env, apply_fn, ts.params, ts.normalizer, s, jax.random.PRNGKey(4),
                                         owner.num_steps, squash=owner.squash))(es)

    def step(learn, cfg):
        def run(ts, traj, last_obs):
            return learn(cfg, apply_fn, make_optimizer(cfg), None, ts, ts.normalizer, traj, last_obs,
                         jax.random.PRNGKey(5))[0]
        return jax.jit(jax.shard_map(run, mesh=mesh, in_specs=(P(), P(), P()), out_specs=P(), check_vma=False))(
            ts, traj, es.obs)

    params = [jax.tree.leaves(step(cleanrl.learn, PPOSettings(**base))),
              jax.tree.leaves(step(brax.learn, PPOSettings(**base, scheme="brax", segment_length=8)))]
    for a, b in zip(*params, strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-3, atol=1e-5)
    assert not np.allclose(np.asarray(params[0][0]), np.asarray(jax.tree.leaves(ts.params)[0]))  # it learned


def test_bad_segment_lengths_name_the_field():
    with pytest.raises(ValueError, match="segment_length = 3 must divide num_steps = 8"):
        PPOSettings(scheme="brax", num_steps=8, segment_length=3)
    with pytest.raises(ValueError, match="norm_adv_batch"):
        PPOSettings(scheme="brax", num_steps=8, segment_length=4, norm_adv_batch=True)
    PPOSettings(num_steps=8, segment_length=3)  # the cleanrl scheme reads no segment length


@pytest.mark.slow
def test_seeds_in_one_vmapped_update_are_the_separate_runs(reach_env):
    """`make_update(seeds=2)`: two seeds' runs stacked in one update land where each seed's own run
    does (a batched run for curve statistics must not change what a run learns)."""
    cfg = PPOSettings(num_envs=8, num_steps=8, update_epochs=2, num_minibatches=2, hidden_sizes=(16, 16),
                      learning_rate=1e-2, gamma=0.97, ent_coef=0.01)
    seeds = [0, 5]
    mesh = make_mesh(jax.devices()[:1])
    one_seed = make_update(reach_env, cfg, mesh)  # the seed is in the state: one program serves both
    alone = [params_after_two_updates(reach_env, cfg, seed, one_seed) for seed in seeds]
    update = make_update(reach_env, cfg, mesh, seeds=len(seeds))
    ts = replicate(init_train_states(reach_env, cfg, seeds), mesh)
    es = reset_envs(reach_env, jnp.stack([jax.random.PRNGKey(3 + seed) for seed in seeds]), cfg.num_envs, mesh)
    assert es.obs.shape == (2, cfg.num_envs, reach_env.observation_size)
    for _ in range(2):
        ts, es, metrics = update(ts, es)
    assert metrics["loss/value"].shape == (2,)
    together = jax.device_get(ts.params)
    for i in range(len(seeds)):
        for a, b in zip(jax.tree.leaves(alone[i]), jax.tree.leaves(together), strict=True):
            np.testing.assert_allclose(np.asarray(b)[i], np.asarray(a), rtol=1e-4, atol=1e-5)
    # the two seeds' runs differ: the stack is not one run repeated
    first = jax.tree.leaves(together)[0]
    assert not np.allclose(np.asarray(first)[0], np.asarray(first)[1])
