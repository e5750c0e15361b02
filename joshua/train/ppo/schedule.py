"""rsl_rl's KL-adaptive learning rate, as pure JAX inside the jitted update.

The rate lives in the optimiser state (`optax.inject_hyperparams`), so it is part of the
TrainState, donated with it, averaged nowhere (every device computes the same value from the
device-averaged KL) and saved in checkpoints; a resumed run continues at the adapted rate.
Rule (rsl_rl/algorithms/ppo.py, PPO.update): per minibatch, before its gradient step, with the
KL between the rollout policy and the current one: KL > 2·desired → lr / 1.5; 0 < KL < desired/2
→ lr × 1.5; clamped to [min_lr, max_lr].
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax

from joshua.config.training import LR_SCHEDULES

SCHEDULES = LR_SCHEDULES
DECREASE, INCREASE = 1.5, 1.5


def adaptive_learning_rate(
    lr: jax.Array, kl: jax.Array, desired_kl: float, min_lr: float = 1e-5, max_lr: float = 1e-2
) -> jax.Array:
    """The next learning rate given this minibatch's KL (rsl_rl's adaptive schedule)."""
    lower = jnp.maximum(lr / DECREASE, min_lr)
    higher = jnp.minimum(lr * INCREASE, max_lr)
    lr = jnp.where(kl > 2.0 * desired_kl, lower, lr)
    return jnp.where((kl < 0.5 * desired_kl) & (kl > 0.0), higher, lr)


def injectable_adam(learning_rate: float, eps: float, max_grad_norm: float) -> optax.GradientTransformation:
    """Global-norm clip + Adam with the learning rate held in the optimiser state."""

    def chain(learning_rate: float) -> optax.GradientTransformation:
        clip = [optax.clip_by_global_norm(max_grad_norm)] if max_grad_norm > 0 else []
        return optax.chain(*clip, optax.adam(learning_rate, eps=eps))

    return optax.inject_hyperparams(chain)(learning_rate=learning_rate)


def current_learning_rate(opt_state: Any) -> jax.Array:
    """The learning rate an `injectable_adam` state holds."""
    return opt_state.hyperparams["learning_rate"]


def with_learning_rate(opt_state: Any, lr: jax.Array) -> Any:
    """The same optimiser state with a new learning rate (dtype kept, so scans carry it)."""
    old = opt_state.hyperparams["learning_rate"]
    hyper = {**opt_state.hyperparams, "learning_rate": jnp.asarray(lr, old.dtype)}
    return opt_state._replace(hyperparams=hyper)
