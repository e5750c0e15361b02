"""GAE against a hand-computed case, the loss pieces, the Gaussian and the normaliser."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from joshua.train.ppo.gae import compute_gae
from joshua.train.ppo.loss import normalize_advantages, policy_loss, ppo_loss, value_loss
from joshua.train.ppo.networks import MLP, ActorCritic, Normalizer, gaussian_entropy, gaussian_log_prob


def test_gae_hand_computed():
    g, lam = 0.9, 0.8
    rewards = jnp.array([[1.0], [2.0], [3.0]])
    values = jnp.array([[0.5], [1.0], [1.5]])
    boot = jnp.array([2.0])
    # no episode end: δ_t = r_t + γ V_{t+1} − V_t; A_t = δ_t + γλ A_{t+1}
    d = [1 + g * 1.0 - 0.5, 2 + g * 1.5 - 1.0, 3 + g * 2.0 - 1.5]
    a2 = d[2]
    a1 = d[1] + g * lam * a2
    a0 = d[0] + g * lam * a1
    adv, target = compute_gae(rewards, values, boot, jnp.zeros((3, 1)), jnp.zeros((3, 1)), g, lam)
    np.testing.assert_allclose(adv[:, 0], [a0, a1, a2], rtol=1e-6)
    np.testing.assert_allclose(target, adv + values, rtol=1e-6)
    # termination at t=1: no bootstrap from V_2 into step 1, no accumulation across it
    dones = jnp.array([[0.0], [1.0], [0.0]])
    adv, _ = compute_gae(rewards, values, boot, dones, jnp.zeros((3, 1)), g, lam)
    e1 = 2 - 1.0
    np.testing.assert_allclose(adv[:, 0], [d[0] + g * lam * e1, e1, d[2]], rtol=1e-6)
    # truncation at t=1: the step carries no signal and nothing flows across it
    adv, _ = compute_gae(rewards, values, boot, dones, jnp.array([[0.0], [1.0], [0.0]]), g, lam)
    np.testing.assert_allclose(adv[:, 0], [d[0], 0.0, d[2]], rtol=1e-6)


def test_short_gae_is_straight_line_code():
    """Brax's scheme runs GAE on 5-step segments in every minibatch: unrolled, it lowers without a
    device loop (a loop trip per step costs kernels and a host sync on a GPU); 80 steps stay a loop."""
    from functools import partial

    gae = jax.jit(partial(compute_gae, gamma=0.97, gae_lambda=0.95))

    def lowered(steps: int) -> str:
        t = jnp.zeros((steps, 4))
        return gae.lower(t, t, jnp.zeros(4), t, t).as_text()

    assert "while" not in lowered(5) and "while" in lowered(80)


def test_policy_and_value_loss_clipping():
    ratio = jnp.array([1.5, 0.5, 1.0])
    adv = jnp.array([1.0, 1.0, -1.0])
    # min(r·A, clip(r)·A): 1.2, 0.5, −1.0 → mean 0.2333, loss −0.2333
    assert float(policy_loss(ratio, adv, 0.2)) == pytest.approx(-(1.2 + 0.5 - 1.0) / 3)
    v, old, tgt = jnp.array([2.0]), jnp.array([1.0]), jnp.array([3.0])
    assert float(value_loss(v, old, tgt, 0.2, clip=False)) == pytest.approx(0.5)
    # clipped value 1.2 → (1.2 − 3)² = 3.24 > 1 → 0.5·3.24
    assert float(value_loss(v, old, tgt, 0.2, clip=True)) == pytest.approx(1.62)


def test_gaussian_and_advantage_normalisation():
    mean, log_std = jnp.array([[0.0, 1.0]]), jnp.log(jnp.array([[1.0, 2.0]]))
    x = jnp.array([[0.5, 0.0]])
    expected = sum(-0.5 * ((xi - m) / s) ** 2 - math.log(s) - 0.5 * math.log(2 * math.pi)
                   for xi, m, s in ((0.5, 0.0, 1.0), (0.0, 1.0, 2.0)))
    assert float(gaussian_log_prob(x, mean, log_std)[0]) == pytest.approx(expected, rel=1e-6)
    assert float(gaussian_entropy(log_std)[0]) == pytest.approx(
        sum(math.log(s) + 0.5 * math.log(2 * math.pi * math.e) for s in (1.0, 2.0)), rel=1e-6)
    adv = normalize_advantages(jnp.array([1.0, 2.0, 3.0, 6.0]))
    assert float(adv.mean()) == pytest.approx(0.0, abs=1e-6) and float(adv.std()) == pytest.approx(1.0, rel=1e-4)


@pytest.mark.slow
def test_ppo_loss_at_old_policy_is_minus_advantage_mean_and_has_gradients():
    net = ActorCritic(3, (16, 16))
    params = net.init(jax.random.PRNGKey(0), jnp.zeros((1, 5)))
    obs = jax.random.normal(jax.random.PRNGKey(1), (8, 5))
    mean, log_std, value = net.apply(params, obs)
    action = mean + 0.3
    adv = jax.random.normal(jax.random.PRNGKey(2), (8,))
    batch = {"obs": obs, "action": action, "logp": gaussian_log_prob(action, mean, log_std), "value": value,
             "advantage": adv, "target": value}
    loss, stats = ppo_loss(params, net.apply, batch, 0.2, False, 0.5, 0.0)
    assert float(stats["loss/policy"]) == pytest.approx(-float(adv.mean()), abs=1e-5)  # ratio 1
    assert float(stats["loss/value"]) == pytest.approx(0.0, abs=1e-8)
    assert float(stats["loss/approx_kl"]) == pytest.approx(0.0, abs=1e-6)
    grads = jax.grad(lambda p: ppo_loss(p, net.apply, batch, 0.2, False, 0.5, 0.01)[0])(params)
    assert float(jnp.abs(grads["params"]["log_std"]).sum()) > 0


def test_normalizer_matches_numpy():
    rng = np.random.default_rng(0)
    a, b = rng.normal(3.0, 2.0, (50, 4)), rng.normal(-1.0, 0.5, (70, 4))
    norm = Normalizer.create(4).update(jnp.asarray(a)).update(jnp.asarray(b))
    both = np.concatenate([a, b])
    np.testing.assert_allclose(norm.mean, both.mean(0), rtol=1e-4)
    np.testing.assert_allclose(norm.var, both.var(0), rtol=1e-3)
    assert np.abs(np.asarray(norm(jnp.asarray(both))).mean(0)).max() < 1e-3


def test_observation_clip_is_cleanrls_or_none():
    """Normalised observations clip at ±10 (CleanRL) by default; algo.obs_clip < 0 leaves them
    unclipped (Brax's PPO), through updates, jit and the train state built from the settings."""
    from joshua.config.compose import compose_system_config
    from joshua.envs import make_env
    from joshua.train.ppo.update import init_train_state
    from joshua.train.trainer import ppo_settings

    data = jnp.asarray(np.random.default_rng(0).normal(0.0, 1.0, (1000, 2)), jnp.float32)
    outlier = jnp.asarray([[50.0, -50.0]])
    clipped, unclipped = Normalizer.create(2).update(data), Normalizer.create(2, math.inf).update(data)
    np.testing.assert_allclose(clipped(outlier), [[10.0, -10.0]])
    assert float(jnp.abs(jax.jit(lambda norm, x: norm(x))(unclipped, outlier)).min()) > 40
    for overrides, clip in (([], 10.0), (["algo.obs_clip=-1"], math.inf)):
        training = compose_system_config("train", ["task=reach", *overrides]).ai.training
        assert init_train_state(make_env(training.task), ppo_settings(training.ppo), 0).normalizer.clip == clip


def test_stacked_trunks_are_an_actor_and_a_critic_mlp():
    """Separate trunks are one stacked module ("trunks", [actor, critic] on the leading axis): slice 0
    is the actor's MLP under the policy head, slice 1 the critic's under the value head, each
    initialised on its own."""
    net = ActorCritic(3, (16, 8), "swish")
    params = net.init(jax.random.PRNGKey(0), jnp.zeros((1, 5)))["params"]
    assert set(params) == {"trunks", "Dense_0", "Dense_1", "log_std"}
    assert params["trunks"]["Dense_1"]["kernel"].shape == (2, 16, 8)
    obs = jax.random.normal(jax.random.PRNGKey(1), (4, 5))
    mean, _, value = net.apply({"params": params}, obs)
    for i, (out, head) in enumerate(((mean, "Dense_0"), (value[..., None], "Dense_1"))):
        hidden = MLP((16, 8), "swish").apply({"params": jax.tree.map(lambda w, i=i: w[i], params["trunks"])}, obs)
        np.testing.assert_allclose(hidden @ params[head]["kernel"] + params[head]["bias"], out, rtol=1e-5, atol=1e-6)
    first = np.asarray(params["trunks"]["Dense_0"]["kernel"])
    assert not np.allclose(first[0], first[1])


def test_network_init_orthogonal_or_brax_lecun_uniform():
    """CleanRL's init: orthogonal hidden kernels (gain √2) and a policy head scaled to 0.01. Brax's:
    lecun_uniform everywhere, heads too, i.e. uniform within ±√(3 / fan_in)."""
    obs = jnp.zeros((1, 64))
    cleanrl = ActorCritic(4, (128, 128)).init(jax.random.PRNGKey(0), obs)["params"]
    brax = ActorCritic(4, (128, 128), weight_init="lecun_uniform").init(jax.random.PRNGKey(0), obs)["params"]
    hidden = lambda p: p["trunks"]["Dense_1"]["kernel"][0]  # noqa: E731 - the actor's
    w = np.asarray(hidden(cleanrl))
    np.testing.assert_allclose(w.T @ w, 2.0 * np.eye(128), atol=1e-4)  # orthogonal, gain √2
    assert np.abs(np.asarray(cleanrl["Dense_0"]["kernel"])).max() < 0.01  # the policy head
    for kernel, fan_in in ((hidden(brax), 128), (brax["Dense_0"]["kernel"], 128), (brax["Dense_1"]["kernel"], 128)):
        k = np.asarray(kernel)
        bound = math.sqrt(3.0 / fan_in)
        assert np.abs(k).max() <= bound and np.abs(k).max() > 0.9 * bound
        assert np.var(k) == pytest.approx(1.0 / fan_in, rel=0.15)


def test_the_scheme_picks_the_policy_and_an_unknown_scheme_is_a_clear_error():
    """cleanrl: CleanRL's Gaussian with orthogonal weights; brax: Brax's tanh-normal with lecun_uniform."""
    from joshua.train.ppo.update import PPOSettings

    cleanrl, brax = PPOSettings().network(4), PPOSettings(scheme="brax").network(4)
    assert (cleanrl.distribution, cleanrl.weight_init) == ("gaussian", "orthogonal")
    assert (brax.distribution, brax.weight_init) == ("tanh_normal", "lecun_uniform")
    with pytest.raises(ValueError, match="scheme 'brx': allowed cleanrl, brax"):
        PPOSettings(scheme="brx")
