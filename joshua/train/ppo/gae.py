"""Generalized Advantage Estimation with time-limit truncation (Brax's convention: a truncated
step neither bootstraps across the reset nor contributes a learning signal), and Brax's policy
advantage on the same λ-returns."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from joshua.config.training import ADVANTAGE_FORMS as ADVANTAGE_NAMES

ADVANTAGE_FORMS = ADVANTAGE_NAMES
FULL_UNROLL_MAX = 16  # recursions this short are unrolled (Brax's 5-step segments); longer ones stay a loop


def compute_gae(
    rewards: jax.Array,
    values: jax.Array,
    bootstrap_value: jax.Array,
    dones: jax.Array,
    truncations: jax.Array,
    gamma: float,
    gae_lambda: float,
    form: str = "gae",
) -> tuple[jax.Array, jax.Array]:
    """Time-major (T, ...) arrays; `values[t] = V(obs_t)`, `dones[t]` / `truncations[t]` say that
    the step from obs_t ended the episode (by termination / by time). Returns (advantages, value
    targets); the targets are the λ-returns G^λ_t. `form` "gae": advantage G^λ_t − V_t; "vtrace":
    r_t + γ·G^λ_{t+1} − V_t, Brax's PPO (brax/training/agents/ppo/losses.py, after IMPALA's
    V-trace), which weighs the next step's λ-return fully instead of by λ."""
    if form not in ADVANTAGE_FORMS:
        raise ValueError(f"advantage form {form!r}: allowed {', '.join(ADVANTAGE_FORMS)}")
    next_values = jnp.concatenate([values[1:], bootstrap_value[None]], axis=0)
    terminations = dones * (1.0 - truncations)
    keep = 1.0 - truncations
    deltas = (rewards + gamma * (1.0 - terminations) * next_values - values) * keep

    def backward(acc: jax.Array, x: tuple[jax.Array, ...]) -> tuple[jax.Array, jax.Array]:
        delta, done, kept = x
        acc = delta + gamma * gae_lambda * (1.0 - done) * kept * acc
        return acc, acc

    # A short recursion unrolled is straight-line elementwise code that XLA fuses, where a rolled
    # scan is a device loop of a few tiny kernels per step: Brax's scheme runs it on 5-step segments
    # in every minibatch. An 80-step unroll stays rolled (once per update; unrolled it compiles
    # slowly and still makes a kernel per step).
    steps = rewards.shape[0]
    _, advantages = jax.lax.scan(
        backward, jnp.zeros_like(bootstrap_value), (deltas, dones, keep), reverse=True,
        unroll=steps if steps <= FULL_UNROLL_MAX else 1,
    )
    targets = advantages + values
    if form == "vtrace":
        next_targets = jnp.concatenate([targets[1:], bootstrap_value[None]], axis=0)
        advantages = (rewards + gamma * (1.0 - terminations) * next_targets - values) * keep
    return advantages, targets
