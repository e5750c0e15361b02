"""The PPO objective: clipped surrogate + (optionally clipped) value loss − entropy bonus."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from joshua.train.ppo.networks import gaussian_entropy, gaussian_kl, gaussian_log_prob


def normalize_advantages(adv: jax.Array, axis_name: str | None = None) -> jax.Array:
    """Zero mean, unit std over the minibatch (over all devices' shares when sharded)."""
    mean, sq = jnp.mean(adv), jnp.mean(jnp.square(adv))
    if axis_name is not None:
        mean, sq = jax.lax.pmean((mean, sq), axis_name)
    return (adv - mean) / (jnp.sqrt(jnp.maximum(sq - mean**2, 0.0)) + 1e-8)


def policy_loss(ratio: jax.Array, adv: jax.Array, clip_coef: float) -> jax.Array:
    return -jnp.mean(jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - clip_coef, 1 + clip_coef) * adv))


def value_loss(value: jax.Array, old_value: jax.Array, target: jax.Array, clip_coef: float, clip: bool) -> jax.Array:
    unclipped = jnp.square(value - target)
    if not clip:
        return 0.5 * jnp.mean(unclipped)
    clipped = old_value + jnp.clip(value - old_value, -clip_coef, clip_coef)
    return 0.5 * jnp.mean(jnp.maximum(unclipped, jnp.square(clipped - target)))


def ppo_loss(
    params: Any,
    apply_fn: Callable[..., tuple[jax.Array, jax.Array, jax.Array]],
    batch: dict[str, jax.Array],
    clip_coef: float,
    clip_vloss: bool,
    vf_coef: float,
    ent_coef: float,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """`batch`: obs (normalised), action, logp, value, advantage (normalised), target; optionally
    old_mean/old_log_std (the policy before this update) for the analytic KL stat."""
    mean, log_std, value = apply_fn(params, batch["obs"])
    logp = gaussian_log_prob(batch["action"], mean, log_std)
    log_ratio = logp - batch["logp"]
    ratio = jnp.exp(log_ratio)
    pg = policy_loss(ratio, batch["advantage"], clip_coef)
    vl = value_loss(value, batch["value"], batch["target"], clip_coef, clip_vloss)
    entropy = jnp.mean(gaussian_entropy(log_std))
    loss = pg + vf_coef * vl - ent_coef * entropy
    stats = {
        "loss/policy": pg,
        "loss/value": vl,
        "loss/entropy": entropy,
        "loss/approx_kl": jnp.mean((ratio - 1.0) - log_ratio),
        "loss/clip_fraction": jnp.mean((jnp.abs(ratio - 1.0) > clip_coef).astype(jnp.float32)),
    }
    if "old_mean" in batch:  # analytic KL to the pre-update policy (the adaptive learning rate reads it)
        kl = gaussian_kl(batch["old_mean"], batch["old_log_std"], mean, log_std)
        stats["loss/kl"] = jax.lax.stop_gradient(jnp.mean(kl))
    return loss, stats
