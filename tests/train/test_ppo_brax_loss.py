"""The Brax scheme (segments, tanh_normal, lecun_uniform, the vtrace advantage) against
Brax's own GAE and PPO loss (brax 0.14.2, installed): the same weights, normaliser and minibatch give the
same loss and the same gradient. The entropy bonus is left out (ent_coef 0): Brax estimates it from
a fresh sample, ours from the rollout's, which agree only in expectation."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import linen as nn

from joshua.train.ppo.gae import compute_gae
from joshua.train.ppo.loss import segment_ppo_loss
from joshua.train.ppo.networks import ActorCritic, Normalizer, gaussian_log_prob, tanh_log_det_jacobian
from joshua.train.ppo.update import PPOSettings

brax_losses = pytest.importorskip("brax.training.agents.ppo.losses")
from brax.training import types  # noqa: E402
from brax.training.acme import running_statistics, specs  # noqa: E402
from brax.training.agents.ppo import networks as brax_networks  # noqa: E402

SEGMENTS, LENGTH, OBS, ACT, HIDDEN = 8, 5, 6, 3, (16, 16)
GAMMA, LAMBDA, CLIP, REWARD_SCALE = 0.97, 0.95, 0.3, 10.0


def as_brax(params: dict) -> brax_losses.PPONetworkParams:
    """Our separate-trunk ActorCritic's weights in Brax's layout: hidden_0/1 the trunk (ours stacked,
    [actor, critic] on the leading axis), hidden_2 the head."""
    p = params["params"]

    def mlp(trunk: int, head: str) -> dict:
        layers = {f"hidden_{i}": jax.tree.map(lambda w: w[trunk], p["trunks"][f"Dense_{i}"]) for i in (0, 1)}
        return {"params": {**layers, "hidden_2": p[head]}}

    return brax_losses.PPONetworkParams(policy=mlp(0, "Dense_0"), value=mlp(1, "Dense_1"))


def test_vtrace_advantage_is_braxs_and_the_targets_are_shared():
    """The "vtrace" form (scheme brax) is Brax's own compute_gae: the same value targets as "gae",
    advantages r_t + γ·G^λ_{t+1} − V_t, across terminations and truncations."""
    g, lam = 0.97, 0.95
    keys = jax.random.split(jax.random.PRNGKey(7), 4)
    rewards = jax.random.normal(keys[0], (6, 5))
    values = jax.random.normal(keys[1], (6, 5))
    boot = jax.random.normal(keys[2], (5,))
    ends = jax.random.randint(keys[3], (6, 5), 0, 3)  # 0 running, 1 terminated, 2 truncated
    truncation = (ends == 2).astype(jnp.float32)
    done = (ends > 0).astype(jnp.float32)
    assert float(truncation.sum()) > 0 and float((ends == 1).sum()) > 0
    target_brax, adv_brax = brax_losses.compute_gae(truncation, done * (1 - truncation), rewards, values, boot, lam, g)
    adv, target = compute_gae(rewards, values, boot, done, truncation, g, lam, "vtrace")
    np.testing.assert_allclose(adv, adv_brax, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(target, target_brax, rtol=1e-5, atol=1e-6)
    adv_gae, target_gae = compute_gae(rewards, values, boot, done, truncation, g, lam)
    np.testing.assert_allclose(target_gae, target_brax, rtol=1e-5, atol=1e-6)
    assert float(jnp.max(jnp.abs(adv_gae - adv_brax))) > 1e-2  # another estimator, on the same targets
    with pytest.raises(ValueError, match="allowed gae, vtrace"):
        compute_gae(rewards, values, boot, done, truncation, g, lam, "retrace")
    with pytest.raises(ValueError, match="ai.training.ppo.scheme 'brx'"):
        PPOSettings(scheme="brx")


@pytest.mark.slow
@pytest.mark.parametrize("form", ["vtrace", "gae"])
def test_segment_loss_is_braxs_ppo_loss(form):
    net = ActorCritic(ACT, HIDDEN, "swish", distribution="tanh_normal", weight_init="lecun_uniform")
    params = net.init(jax.random.PRNGKey(0), jnp.zeros((1, OBS)))
    k = jax.random.split(jax.random.PRNGKey(1), 6)
    obs = 2.0 * jax.random.normal(k[0], (SEGMENTS, LENGTH, OBS)) + 1.0
    next_obs = jnp.concatenate([obs[:, 1:], 2.0 * jax.random.normal(k[1], (SEGMENTS, 1, OBS)) + 1.0], axis=1)
    reward = jax.random.normal(k[2], (SEGMENTS, LENGTH))
    # a termination inside a segment, a time-out inside one and one at a segment's end
    done = jnp.zeros((SEGMENTS, LENGTH)).at[1, 2].set(1.0).at[3, 4].set(1.0).at[5, 1].set(1.0)
    truncation = jnp.zeros((SEGMENTS, LENGTH)).at[3, 4].set(1.0).at[5, 1].set(1.0)

    stats = running_statistics.update(running_statistics.init_state(specs.Array((OBS,), jnp.float32)),
                                      obs.reshape(-1, OBS))
    normalizer = Normalizer(stats.mean, jnp.square(stats.std), jnp.asarray(SEGMENTS * LENGTH, jnp.float32))
    mean, log_std, value = net.apply(params, normalizer(obs))
    raw_action = mean + jnp.exp(log_std) * jax.random.normal(k[3], mean.shape)
    # a behaviour policy other than the current one, so that ratios leave the clip range
    logp = gaussian_log_prob(raw_action, mean, log_std) + 0.5 * jax.random.normal(k[4], reward.shape)

    batch = {"obs": normalizer(obs), "bootstrap_obs": normalizer(next_obs[:, -1]), "action": raw_action,
             "logp": logp, "value": value, "reward": reward, "done": done, "truncation": truncation}

    def gae(rewards, values, bootstrap, dones, truncations):
        return compute_gae(rewards * REWARD_SCALE, values, bootstrap, dones, truncations, GAMMA, LAMBDA, form)

    def ours(p):
        return segment_ppo_loss(p, net.apply, batch, gae, True, None, CLIP, False, 0.5, 0.0, squash=True)

    brax_net = brax_networks.make_ppo_networks(OBS, ACT, preprocess_observations_fn=running_statistics.normalize,
                                               policy_hidden_layer_sizes=HIDDEN, value_hidden_layer_sizes=HIDDEN,
                                               activation=nn.swish)
    data = types.Transition(
        observation=obs, action=jnp.tanh(raw_action), reward=reward, discount=1.0 - done, next_observation=next_obs,
        extras={"policy_extras": {"raw_action": raw_action,
                                  # Brax's log-probability is of the squashed action: the Jacobian term
                                  # is the same under both policies, so the ratio is ours
                                  "log_prob": logp - tanh_log_det_jacobian(raw_action),
                                  # the rollout policy's head, which Brax reads for its KL statistic only
                                  "distribution_params": brax_net.policy_network.apply(
                                      stats, as_brax(params).policy, obs)},
                "state_extras": {"truncation": truncation}})

    def theirs(bp):
        return brax_losses.compute_ppo_loss(bp, stats, data, jax.random.PRNGKey(9), brax_net, entropy_cost=0.0,
                                            discounting=GAMMA, reward_scaling=REWARD_SCALE, gae_lambda=LAMBDA,
                                            clipping_epsilon=CLIP, normalize_advantage=True, vf_coefficient=0.5)

    # jitted as training runs them: one program each, not one compile per operation
    (loss, our_stats), grads = jax.jit(jax.value_and_grad(ours, has_aux=True))(params)
    (brax_loss, metrics), brax_grads = jax.jit(jax.value_and_grad(theirs, has_aux=True))(as_brax(params))
    assert 0.0 < float(our_stats["loss/clip_fraction"]) < 1.0  # the clipped branch is exercised
    if form == "gae":  # Brax's policy term uses its own advantage: only "vtrace" is its loss
        head, brax_head = as_brax(grads).policy["params"]["hidden_2"], brax_grads.policy["params"]["hidden_2"]
        gap = float(jnp.linalg.norm(head["kernel"] - brax_head["kernel"]) / jnp.linalg.norm(brax_head["kernel"]))
        assert gap > 0.01, gap  # 2.9 % here
        assert float(our_stats["loss/value"]) * 0.5 == pytest.approx(float(metrics["v_loss"]), rel=1e-4)
        return
    assert float(loss) == pytest.approx(float(brax_loss), rel=1e-4, abs=1e-5)
    assert float(our_stats["loss/policy"]) == pytest.approx(float(metrics["policy_loss"]), rel=1e-4, abs=1e-5)
    for ours_leaf, brax_leaf in zip(jax.tree.leaves(as_brax(grads)), jax.tree.leaves(brax_grads), strict=True):
        np.testing.assert_allclose(np.asarray(ours_leaf), np.asarray(brax_leaf), rtol=2e-3, atol=1e-5)


def test_the_brax_replica_is_a_set_of_overrides_and_an_experiment():
    """`scheme: brax` composes to the settings above, and `experiment=ant_brax` is that scheme with
    the bench's shared (Brax's published) hyperparameters."""
    from joshua.config.compose import compose_system_config
    from joshua.train.trainer import ppo_settings

    replica = ["algo.scheme=brax", "algo.segment_length=5", "+algo.adam_eps=1e-8"]
    cfg = ppo_settings(compose_system_config("train", ["task=ant", *replica]).ai.training.ppo)
    assert (cfg.segment_length, cfg.policy_distribution, cfg.network_init) == (5, "tanh_normal", "lecun_uniform")
    assert cfg.adam_eps == 1e-8 and cfg.scheme == "brax" and cfg.squash
    assert ppo_settings(compose_system_config("train", ["task=ant"]).ai.training.ppo).scheme == "cleanrl"

    training = compose_system_config("train", ["experiment=ant_brax"]).ai.training
    brax = ppo_settings(training.ppo)
    assert training.task.name == "ant"
    for name in ("scheme", "segment_length", "policy_distribution", "network_init", "adam_eps"):
        assert getattr(brax, name) == getattr(cfg, name), name
    assert (brax.num_envs, brax.num_steps, brax.update_epochs, brax.num_minibatches) == (2048, 80, 4, 32)
    assert (brax.gamma, brax.gae_lambda, brax.clip_coef, brax.ent_coef) == pytest.approx((GAMMA, LAMBDA, CLIP, 0.01))
    assert (brax.reward_scale, brax.learning_rate, brax.max_grad_norm) == pytest.approx((REWARD_SCALE, 3e-4, 0.0))
