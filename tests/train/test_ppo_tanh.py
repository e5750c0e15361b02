"""Brax's tanh-normal policy (`policy_distribution: tanh_normal`): the network and its entropy with
the tanh correction (tests/models/test_ppo_deploy.py deploys it as PPO_POLICY)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from joshua.train.ppo.loss import ppo_loss
from joshua.train.ppo.networks import ActorCritic, env_action, gaussian_entropy, gaussian_log_prob


@pytest.fixture(scope="module")
def tanh_net():
    net = ActorCritic(3, (16, 16), "swish", distribution="tanh_normal")
    return net, net.init(jax.random.PRNGKey(0), jnp.zeros((1, 5)))


def test_std_is_per_state_and_starts_at_softplus_zero(tanh_net):
    net, params = tanh_net
    assert "log_std" not in params["params"]  # no free log-std parameter: the head outputs it
    obs = jax.random.normal(jax.random.PRNGKey(1), (64, 5))
    mean, log_std, value = net.apply(params, obs)
    assert mean.shape == log_std.shape == (64, 3) and value.shape == (64,)
    # small head weights → raw scale ≈ 0 → std ≈ softplus(0) + 0.001 = 0.694
    np.testing.assert_allclose(np.exp(np.asarray(log_std)), math.log(2) + 0.001, atol=0.02)
    assert float(jnp.std(log_std[:, 0])) > 0  # it depends on the state
    assert float(jnp.abs(env_action(jnp.asarray([-30.0, 0.5, 30.0]), True)).max()) <= 1.0


def test_entropy_counts_the_tanh_and_pulls_saturated_means_back(tanh_net):
    net, params = tanh_net
    obs = jax.random.normal(jax.random.PRNGKey(3), (32, 5))
    mean, log_std, value = net.apply(params, obs)
    action = mean + 2.5  # samples deep in the tanh's flat part
    batch = {"obs": obs, "action": action, "logp": gaussian_log_prob(action, mean, log_std), "value": value,
             "advantage": jnp.zeros(32), "target": value}
    loss = jax.jit(lambda p, squash: ppo_loss(p, net.apply, batch, 0.3, False, 0.5, 0.01, squash=squash),
                   static_argnums=1)  # one program each, not one compile per operation
    _, plain = loss(params, False)
    _, squashed = loss(params, True)
    assert float(plain["loss/entropy"]) == pytest.approx(float(jnp.mean(gaussian_entropy(log_std))), rel=1e-5)
    # log|d tanh/du| < 0 everywhere, far below 0 at u ≈ 2.5
    assert float(squashed["loss/entropy"]) < float(plain["loss/entropy"]) - 3 * 2.0
    # with zero advantages, the entropy bonus alone moves the means toward the tanh's linear range
    grads = jax.jit(jax.grad(lambda p: loss(p, True)[0]))(params)
    stepped = jax.tree.map(lambda p, g: p - 1e-2 * g, params, grads)
    new_mean, _, _ = net.apply(stepped, obs)
    # the samples u = mean + std·ε sit near +2.5: a lower mean brings them back toward u = 0
    assert float(jnp.mean(new_mean - mean)) < 0
