"""The PPO objective: clipped surrogate + (optionally clipped) value loss − entropy bonus, on
precomputed advantages (CleanRL) or on short segments whose advantages it recomputes (Brax)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from joshua.train.ppo.networks import gaussian_entropy, gaussian_kl, gaussian_log_prob, tanh_log_det_jacobian

# The minibatch statistics the loss reports, in this order ("loss/kl" too when the batch holds
# the rollout policy, for the adaptive learning rate).
STATS = ("loss/policy", "loss/value", "loss/entropy", "loss/approx_kl", "loss/clip_fraction", "policy/std")
KL_STAT = "loss/kl"


def normalize_advantages(adv: jax.Array, axis_name: str | None = None, axis: int | None = None) -> jax.Array:
    """Zero mean, unit std over the minibatch (over all devices' shares when sharded). `axis`: the
    minibatches are rows of `adv` stacked on the other axes, each normalised on its own (an epoch
    does all its minibatches at once, outside the loop of Adam steps)."""
    keep = axis is not None
    mean, sq = jnp.mean(adv, axis=axis, keepdims=keep), jnp.mean(jnp.square(adv), axis=axis, keepdims=keep)
    if axis_name is not None:
        mean, sq = jax.lax.pmean((mean, sq), axis_name)
    return (adv - mean) / (jnp.sqrt(jnp.maximum(sq - mean**2, 0.0)) + 1e-8)


def policy_loss_terms(ratio: jax.Array, adv: jax.Array, clip_coef: float) -> jax.Array:
    """Per sample: the clipped surrogate, negated (the loss is its mean)."""
    return -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - clip_coef, 1 + clip_coef) * adv)


def value_loss_terms(value: jax.Array, old_value: jax.Array, target: jax.Array, clip_coef: float,
                     clip: bool) -> jax.Array:
    """Per sample: half the squared error, or CleanRL's clipped form (the loss is its mean)."""
    unclipped = jnp.square(value - target)
    if not clip:
        return 0.5 * unclipped
    clipped = old_value + jnp.clip(value - old_value, -clip_coef, clip_coef)
    return 0.5 * jnp.maximum(unclipped, jnp.square(clipped - target))


def policy_loss(ratio: jax.Array, adv: jax.Array, clip_coef: float) -> jax.Array:
    return jnp.mean(policy_loss_terms(ratio, adv, clip_coef))


def value_loss(value: jax.Array, old_value: jax.Array, target: jax.Array, clip_coef: float, clip: bool) -> jax.Array:
    return jnp.mean(value_loss_terms(value, old_value, target, clip_coef, clip))


def ppo_loss(
    params: Any,
    apply_fn: Callable[..., tuple[jax.Array, jax.Array, jax.Array]],
    batch: dict[str, jax.Array],
    clip_coef: float,
    clip_vloss: bool,
    vf_coef: float,
    ent_coef: float,
    squash: bool = False,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """`batch`: obs (normalised), action, logp, value, advantage (normalised), target; optionally
    old_mean/old_log_std (the policy before this update) for the analytic KL stat. `squash`: the
    tanh_normal policy, whose entropy counts the tanh (see `_entropy`)."""
    mean, log_std, value = apply_fn(params, batch["obs"])
    return _objective(mean, log_std, value, batch, batch["advantage"], batch["target"], clip_coef, clip_vloss,
                      vf_coef, ent_coef, squash)


def segment_ppo_loss(
    params: Any,
    apply_fn: Callable[..., tuple[jax.Array, jax.Array, jax.Array]],
    batch: dict[str, jax.Array],
    gae: Callable[..., tuple[jax.Array, jax.Array]],
    norm_adv: bool,
    axis_name: str | None,
    clip_coef: float,
    clip_vloss: bool,
    vf_coef: float,
    ent_coef: float,
    squash: bool = False,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Brax's PPO loss: a minibatch of short segments (B, L) whose advantages and value targets are
    recomputed here with the current value function, bootstrapped from `bootstrap_obs` (the obs
    after each segment). `gae(rewards, values, bootstrap, dones, truncations)` is time-major."""
    length = batch["action"].shape[1]
    obs = jnp.concatenate([batch["obs"], batch["bootstrap_obs"][:, None]], axis=1)
    mean, log_std, value = apply_fn(params, obs)
    fixed = jax.lax.stop_gradient(value)
    advantage, target = gae(batch["reward"].T, fixed[:, :length].T, fixed[:, length],
                            batch["done"].T, batch["truncation"].T)
    advantage, target = advantage.T, target.T
    if norm_adv:
        advantage = normalize_advantages(advantage, axis_name)
    return _objective(mean[:, :length], log_std[:, :length], value[:, :length], batch, advantage, target,
                      clip_coef, clip_vloss, vf_coef, ent_coef, squash)


def _objective(
    mean: jax.Array,
    log_std: jax.Array,
    value: jax.Array,
    batch: dict[str, jax.Array],
    advantage: jax.Array,
    target: jax.Array,
    clip_coef: float,
    clip_vloss: bool,
    vf_coef: float,
    ent_coef: float,
    squash: bool,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    logp = gaussian_log_prob(batch["action"], mean, log_std)
    log_ratio = logp - batch["logp"]
    ratio = jnp.exp(log_ratio)
    sg = jax.lax.stop_gradient
    per_sample = dict(zip(STATS, (
        policy_loss_terms(ratio, advantage, clip_coef),
        value_loss_terms(value, batch["value"], target, clip_coef, clip_vloss),
        _entropy(mean, log_std, batch["action"], squash),
        sg((ratio - 1.0) - log_ratio),
        sg((jnp.abs(ratio - 1.0) > clip_coef).astype(jnp.float32)),
        sg(jnp.mean(jnp.exp(log_std), axis=-1)),
    ), strict=True))
    if "old_mean" in batch:  # analytic KL to the pre-update policy (the adaptive learning rate reads it)
        per_sample[KL_STAT] = sg(gaussian_kl(batch["old_mean"], batch["old_log_std"], mean, log_std))
    # Every mean in one reduction: on a GPU each separate one is a kernel of its own, and a
    # minibatch step's time is set by its kernel count, not its FLOPs.
    names = list(per_sample)
    stacked = jnp.stack([per_sample[name] for name in names], axis=-1)
    means = jnp.mean(stacked.reshape(-1, len(names)), axis=0)
    stats = dict(zip(names, means, strict=True))
    loss = stats["loss/policy"] + vf_coef * stats["loss/value"] - ent_coef * stats["loss/entropy"]
    return loss, stats


def _entropy(mean: jax.Array, log_std: jax.Array, action: jax.Array, squash: bool) -> jax.Array:
    """The Gaussian's entropy; for tanh_normal, Brax's one-sample estimate of the squashed entropy,
    H(u) + E[log |d tanh(u)/du|], which penalises saturating the tanh. The sample is the rollout's own
    u, rewritten as mean + std · ε (ε fixed) so that the gradient reaches both mean and std."""
    entropy = gaussian_entropy(log_std)
    if not squash:
        return entropy
    eps = jax.lax.stop_gradient((action - mean) * jnp.exp(-log_std))
    return entropy + tanh_log_det_jacobian(mean + jnp.exp(log_std) * eps)
