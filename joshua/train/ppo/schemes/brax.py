"""Brax's PPO update step (brax/training/agents/ppo/train.py, losses.py): the unroll cut into
segments of `segment_length` steps, each with the obs after it; epochs of shuffled whole segments,
each minibatch recomputing its advantages with the current value function (GAE, bootstrapped from
the obs after each segment, with vtrace's policy advantage r_t + γ·G^λ_{t+1} − V_t), normalising them
and taking one Adam step on the clipped PPO loss."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax

from joshua.train.ppo.epochs import fit
from joshua.train.ppo.gae import compute_gae
from joshua.train.ppo.loss import segment_ppo_loss
from joshua.train.ppo.networks import Normalizer
from joshua.train.ppo.rollout import Apply
from joshua.train.ppo.settings import PPOSettings


def to_segments(x: jax.Array, length: int) -> jax.Array:
    """Time-major (T, E, ...) → (E·T/length, length, ...): segment s of env e is row s·E + e."""
    x = x.reshape((x.shape[0] // length, length) + x.shape[1:])
    return jnp.swapaxes(x, 1, 2).reshape((-1, length) + x.shape[3:])


def cut_segments(traj: dict[str, jax.Array], normalizer: Normalizer, last_obs: jax.Array,
                 length: int) -> dict[str, jax.Array]:
    """The rollout cut into segments, each with the (normalised) obs after it for its bootstrap value;
    `last_obs` is the obs after the whole unroll."""
    obs = normalizer(jnp.concatenate([traj["obs"], last_obs[None]], axis=0))
    after = obs[length::length]  # (T/length, E, obs)
    data = {name: to_segments(traj[name], length)
            for name in ("action", "logp", "value", "reward", "done", "truncation")}
    data["obs"] = to_segments(obs[:-1], length)
    data["bootstrap_obs"] = after.reshape((-1,) + after.shape[2:])
    return data


def learn(cfg: PPOSettings, apply_fn: Apply, optimizer: optax.GradientTransformation, mb_axis: str | None,
          ts: Any, normalizer: Normalizer, traj: dict[str, jax.Array], last_obs: jax.Array,
          key: jax.Array) -> tuple[Any, Any, dict[str, jax.Array]]:
    """As cleanrl.learn: the unroll `traj` collected with `ts`, `normalizer` updated with its obs,
    `last_obs` the obs after it → new parameters, optimiser state, statistics' means."""
    data = cut_segments(traj, normalizer, last_obs, cfg.segment_length)
    if cfg.adaptive_lr:  # the rollout policy, for KL(old ‖ new) per minibatch
        data["old_mean"], data["old_log_std"], _ = apply_fn(
            ts.params, ts.normalizer(to_segments(traj["obs"], cfg.segment_length)))

    def gae(rewards, values, bootstrap, dones, truncations):
        return compute_gae(rewards * cfg.reward_scale, values, bootstrap, dones, truncations, cfg.gamma,
                           cfg.gae_lambda, "vtrace")

    def loss(params: Any, batch: dict[str, jax.Array]):
        return segment_ppo_loss(params, apply_fn, batch, gae, cfg.norm_adv, mb_axis, cfg.clip_coef, cfg.clip_vloss,
                                cfg.vf_coef, cfg.ent_coef, cfg.squash)

    return fit(cfg, optimizer, ts.params, ts.opt_state, data, loss, key, mb_axis)
