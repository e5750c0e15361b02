"""CleanRL's PPO update step (cleanrl/ppo_continuous_action.py): the advantages and value targets
once per update, by GAE over the whole unroll with the values the rollout recorded; then epochs of
shuffled single steps, the advantages normalised per minibatch (or once over the whole batch with
`norm_adv_batch`, rsl_rl's habit), each minibatch one Adam step on the clipped PPO loss."""

from __future__ import annotations

from typing import Any

import jax
import optax

from joshua.train.ppo.epochs import AXIS, Columns, fit
from joshua.train.ppo.gae import compute_gae
from joshua.train.ppo.loss import normalize_advantages, ppo_loss
from joshua.train.ppo.networks import Normalizer
from joshua.train.ppo.rollout import Apply
from joshua.train.ppo.settings import PPOSettings


def learn(cfg: PPOSettings, apply_fn: Apply, optimizer: optax.GradientTransformation, mb_axis: str | None,
          ts: Any, normalizer: Normalizer, traj: dict[str, jax.Array], last_obs: jax.Array,
          key: jax.Array) -> tuple[Any, Any, dict[str, jax.Array]]:
    """`ts`: the TrainState the unroll `traj` (time-major) was collected with; `normalizer`: its
    normaliser updated with the unroll's obs; `last_obs`: the obs after the unroll. Returns the new
    parameters, optimiser state and the minibatch statistics' means."""
    _, _, bootstrap = apply_fn(ts.params, ts.normalizer(last_obs))
    advantages, targets = compute_gae(traj["reward"] * cfg.reward_scale, traj["value"], bootstrap, traj["done"],
                                      traj["truncation"], cfg.gamma, cfg.gae_lambda)
    flat = lambda x: x.reshape((-1,) + x.shape[2:])  # noqa: E731  (T, E, ...) → (T·E, ...)
    data = {
        "obs": flat(normalizer(traj["obs"])),
        "action": flat(traj["action"]),
        "logp": flat(traj["logp"]),
        "value": flat(traj["value"]),
        "advantage": flat(advantages),
        "target": flat(targets),
    }
    if cfg.norm_adv and cfg.norm_adv_batch:
        data["advantage"] = normalize_advantages(data["advantage"], AXIS)
    if cfg.adaptive_lr:  # the rollout policy, for KL(old ‖ new) per minibatch
        data["old_mean"], data["old_log_std"], _ = apply_fn(ts.params, ts.normalizer(flat(traj["obs"])))

    def per_minibatch(minibatches: jax.Array, columns: Columns) -> jax.Array:
        """Each minibatch's advantages to zero mean, unit std: all of an epoch's at once."""
        adv = columns.span("advantage")
        return minibatches.at[..., adv].set(normalize_advantages(minibatches[..., adv], mb_axis, axis=1))

    def loss(params: Any, batch: dict[str, jax.Array]):
        return ppo_loss(params, apply_fn, batch, cfg.clip_coef, cfg.clip_vloss, cfg.vf_coef, cfg.ent_coef,
                        cfg.squash)

    return fit(cfg, optimizer, ts.params, ts.opt_state, data, loss, key, mb_axis,
               per_minibatch if cfg.norm_adv and not cfg.norm_adv_batch else None)
