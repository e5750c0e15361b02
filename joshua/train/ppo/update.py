"""One PPO update as one jitted function: rollout scan → GAE → epochs × minibatches of Adam steps.

The function runs under `jax.shard_map` over a 1-D mesh of all `jax.devices()` (axis "d"): envs
(and their transitions) are split across devices, parameters and optimiser state are replicated,
and gradients, advantage statistics, normaliser statistics and metrics are averaged/summed over
"d". One device is the same code with a mesh of one. The train and env states are donated, so
the update reuses their buffers.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct
from jax.flatten_util import ravel_pytree
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from joshua.config.training import PPOValues, check_minibatches
from joshua.envs.core import EnvState, MjxEnv
from joshua.train.ppo.gae import compute_gae
from joshua.train.ppo.loss import KL_STAT, STATS, normalize_advantages, ppo_loss, segment_ppo_loss
from joshua.train.ppo.networks import ActorCritic, Normalizer, observation_clip
from joshua.train.ppo.rollout import collect, episode_metrics
from joshua.train.ppo.schedule import (
    adaptive_learning_rate,
    current_learning_rate,
    injectable_adam,
    with_learning_rate,
)

AXIS = "d"


@dataclass(frozen=True)
class PPOSettings(PPOValues):
    """PPOConfig with defaults applied (plain Python: static under jit). The fields, their defaults
    and their allowed values are PPOValues' (joshua/config/training.py), declared there once."""

    @property
    def adaptive_lr(self) -> bool:
        return self.lr_schedule == "adaptive"

    @property
    def squash(self) -> bool:
        return self.policy_distribution == "tanh_normal"

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def num_updates(self) -> int:
        return max(1, -(-self.total_timesteps // self.batch_size))

    def network(self, action_size: int) -> ActorCritic:
        return ActorCritic(action_size, tuple(self.hidden_sizes), self.activation, self.shared_backbone,
                           self.init_log_std, self.policy_distribution, self.network_init)


@struct.dataclass
class TrainState:
    params: Any
    opt_state: Any
    normalizer: Normalizer
    key: jax.Array            # legacy uint32 PRNG key (serialisable)
    env_steps: jax.Array      # int, total env steps so far
    update: jax.Array         # int, updates done so far


def make_optimizer(cfg: PPOSettings) -> optax.GradientTransformation:
    if cfg.adaptive_lr:  # the rate is state (set per minibatch inside the update)
        return injectable_adam(cfg.learning_rate, cfg.adam_eps, cfg.max_grad_norm)
    steps_per_update = cfg.update_epochs * cfg.num_minibatches
    lr = (optax.linear_schedule(cfg.learning_rate, 0.0, cfg.num_updates * steps_per_update)
          if cfg.anneal_lr else cfg.learning_rate)
    chain = [optax.clip_by_global_norm(cfg.max_grad_norm)] if cfg.max_grad_norm > 0 else []
    return optax.chain(*chain, optax.adam(lr, eps=cfg.adam_eps))


def init_train_state(env: MjxEnv, cfg: PPOSettings, seed: int) -> TrainState:
    key = jax.random.PRNGKey(seed)
    key, init_key = jax.random.split(key)
    net = cfg.network(env.action_size)
    params = net.init(init_key, jnp.zeros((1, env.observation_size)))
    return TrainState(
        params=params,
        opt_state=make_optimizer(cfg).init(ravel_pytree(params)[0]),  # the minibatch steps' flat vector
        normalizer=Normalizer.create(env.observation_size, observation_clip(cfg.obs_clip)),
        key=key,
        env_steps=jnp.zeros((), jnp.int64 if jax.config.jax_enable_x64 else jnp.int32),
        update=jnp.zeros((), jnp.int32),
    )


def make_mesh(devices: list | None = None) -> Mesh:
    return Mesh(np.array(devices or jax.devices()), (AXIS,))


def init_train_states(env: MjxEnv, cfg: PPOSettings, seeds: list[int]) -> TrainState:
    """Independent runs side by side: each seed's initial state, stacked on a leading seed axis (the
    input of `make_update(..., seeds=len(seeds))`)."""
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *(init_train_state(env, cfg, s) for s in seeds))


def env_spec(seeds: int) -> P:
    """How env states lie on the mesh: envs split over devices, behind the seed axis if there is one."""
    return P(None, AXIS) if seeds else P(AXIS)


def reset_envs(env: MjxEnv, key: jax.Array, num_envs: int, mesh: Mesh) -> EnvState:
    """All envs reset from one key (so the split does not depend on the device count), sharded.
    Each process places only its own devices' slices of the keys (multi-process meshes). A stack of
    keys (seeds, 2) resets each seed's envs from its own key: (seeds, num_envs, ...)."""
    stacked = np.ndim(key) == 2
    split = jax.vmap(lambda k: jax.random.split(k, num_envs)) if stacked else partial(jax.random.split, num=num_envs)
    host = np.asarray(split(key))
    sharding = NamedSharding(mesh, env_spec(len(host) if stacked else 0))
    keys = jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])
    reset = jax.vmap(jax.vmap(env.reset)) if stacked else jax.vmap(env.reset)
    return jax.jit(reset, out_shardings=sharding)(keys)


def replicate(tree: Any, mesh: Mesh) -> Any:
    return jax.device_put(tree, NamedSharding(mesh, P()))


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


@dataclass(frozen=True)
class Columns:
    """Per-sample arrays side by side in one (samples, columns) float32 matrix. An epoch's shuffle is
    then one gather and a minibatch one slice, where each array would take a kernel of its own."""

    shapes: dict[str, tuple[int, ...]]
    dtypes: dict[str, Any]

    @classmethod
    def of(cls, data: dict[str, jax.Array]) -> Columns:
        return cls({k: v.shape[1:] for k, v in data.items()}, {k: v.dtype for k, v in data.items()})

    def span(self, name: str) -> slice:
        start = 0
        for key, shape in self.shapes.items():
            size = int(np.prod(shape))
            if key == name:
                return slice(start, start + size)
            start += size
        raise KeyError(name)

    def pack(self, data: dict[str, jax.Array]) -> jax.Array:
        n = next(iter(data.values())).shape[0]
        return jnp.concatenate([data[k].reshape(n, -1).astype(jnp.float32) for k in self.shapes], axis=1)

    def unpack(self, rows: jax.Array) -> dict[str, jax.Array]:
        lead = rows.shape[:-1]
        return {k: rows[..., self.span(k)].reshape(lead + shape).astype(self.dtypes[k])
                for k, shape in self.shapes.items()}


def make_update(env: MjxEnv, cfg: PPOSettings, mesh: Mesh, seeds: int = 0):
    """(TrainState, EnvState) → (TrainState, EnvState, metrics), jitted and donated. `seeds` > 0:
    that many independent runs in one update, vmapped over a leading seed axis of both states (and
    of the metrics): the curves of several seeds for little more than one run's time, since one
    run's kernels are too small to fill a GPU."""
    n_dev = mesh.devices.size
    check_minibatches(cfg, n_dev)
    local_envs = cfg.num_envs // n_dev
    segment = cfg.segment_length
    # the shuffled units: single steps, or (Brax) whole segments of `segment` steps
    local_batch = local_envs * (cfg.num_steps // segment if segment else cfg.num_steps)
    net = cfg.network(env.action_size)
    apply_fn = net.apply
    optimizer = make_optimizer(cfg)
    # The per-minibatch reductions over devices; with one device there is nothing to reduce (XLA
    # would still emit a one-member all-reduce, a copy per Adam step).
    mb_axis = AXIS if n_dev > 1 else None

    def noise_slice(key: jax.Array) -> jax.Array:
        full = jax.random.normal(key, (cfg.num_steps, cfg.num_envs, env.action_size))
        return jax.lax.dynamic_slice_in_dim(full, jax.lax.axis_index(AXIS) * local_envs, local_envs, axis=1)

    stat_names = STATS + ((KL_STAT,) if cfg.adaptive_lr else ())

    def sgd_step(carry: tuple, rows: jax.Array, columns: Columns, unravel) -> tuple[tuple, jax.Array]:
        """One Adam step. The carry holds the parameters and Adam's moments as one flat vector each
        (one buffer per carried tree, where the tree is a buffer per leaf); the loss sees the tree."""
        params, opt_state, stop = carry
        batch = columns.unpack(rows)
        if segment:
            grads, stats = jax.grad(lambda p, *a: segment_ppo_loss(unravel(p), *a), has_aux=True)(
                params, apply_fn, batch, gae, cfg.norm_adv, mb_axis, cfg.clip_coef, cfg.clip_vloss, cfg.vf_coef,
                cfg.ent_coef, cfg.squash)
        else:
            grads, stats = jax.grad(lambda p, *a: ppo_loss(unravel(p), *a), has_aux=True)(
                params, apply_fn, batch, cfg.clip_coef, cfg.clip_vloss, cfg.vf_coef, cfg.ent_coef, cfg.squash)
        stats = jnp.stack([stats[name] for name in stat_names])  # one vector: one all-reduce, one output
        if mb_axis:
            grads, stats = jax.lax.pmean((grads, stats), mb_axis)
        if cfg.adaptive_lr:  # rsl_rl: this minibatch's KL sets the rate of its own step
            lr = adaptive_learning_rate(current_learning_rate(opt_state), stats[stat_names.index(KL_STAT)],
                                        cfg.desired_kl, cfg.min_learning_rate, cfg.max_learning_rate)
            opt_state = with_learning_rate(opt_state, lr)
        updates, new_opt_state = optimizer.update(grads, opt_state, params)
        new_params = optax.apply_updates(params, updates)
        if cfg.target_kl > 0:  # CleanRL's early stop, as a mask inside the scan
            keep = ~stop
            new_params = jax.tree.map(lambda n, o: jnp.where(keep, n, o), new_params, params)
            new_opt_state = jax.tree.map(lambda n, o: jnp.where(keep, n, o), new_opt_state, opt_state)
            stop = stop | (stats[stat_names.index("loss/approx_kl")] > cfg.target_kl)
        return (new_params, new_opt_state, stop), stats

    def gae(rewards, values, bootstrap, dones, truncations):
        return compute_gae(rewards * cfg.reward_scale, values, bootstrap, dones, truncations, cfg.gamma,
                           cfg.gae_lambda, cfg.advantage_form)

    def epoch(carry: tuple, key: jax.Array, packed: jax.Array, columns: Columns, unravel) -> tuple[tuple, jax.Array]:
        perm = jax.random.permutation(key, local_batch)
        shuffled = packed[perm].reshape((cfg.num_minibatches, -1, packed.shape[-1]))
        if cfg.norm_adv and not cfg.norm_adv_batch and not segment:  # per minibatch, all at once
            adv = columns.span("advantage")
            shuffled = shuffled.at[..., adv].set(normalize_advantages(shuffled[..., adv], mb_axis, axis=1))
        return jax.lax.scan(partial(sgd_step, columns=columns, unravel=unravel), carry, shuffled)

    def update(ts: TrainState, env_state: EnvState) -> tuple[TrainState, EnvState, dict[str, jax.Array]]:
        key, roll_key, perm_key = jax.random.split(ts.key, 3)
        env_state, traj = collect(env, apply_fn, ts.params, ts.normalizer, env_state, roll_key,
                                  cfg.num_steps, noise_slice, cfg.squash)
        normalizer = ts.normalizer.update(traj["obs"], AXIS) if cfg.normalize_observations else ts.normalizer
        if segment:
            data = cut_segments(traj, normalizer, env_state.obs, segment)
            flat = partial(to_segments, length=segment)
        else:
            _, _, bootstrap = apply_fn(ts.params, ts.normalizer(env_state.obs))
            advantages, targets = gae(traj["reward"], traj["value"], bootstrap, traj["done"], traj["truncation"])
            flat = lambda x: x.reshape((-1,) + x.shape[2:])  # noqa: E731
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
            old_mean, old_log_std, _ = apply_fn(ts.params, ts.normalizer(flat(traj["obs"])))
            data["old_mean"], data["old_log_std"] = old_mean, old_log_std
        # Different shuffles per device (their data differ anyway); one stream per update.
        perm_key = jax.random.fold_in(perm_key, jax.lax.axis_index(AXIS))
        params, unravel = ravel_pytree(ts.params)
        carry = (params, ts.opt_state, jnp.zeros((), bool))
        columns = Columns.of(data)
        (params, opt_state, _), stats = jax.lax.scan(
            partial(epoch, packed=columns.pack(data), columns=columns, unravel=unravel), carry,
            jax.random.split(perm_key, cfg.update_epochs)
        )
        params = unravel(params)
        metrics = episode_metrics(traj, AXIS)
        metrics.update(zip(stat_names, jnp.mean(stats.reshape(-1, len(stat_names)), axis=0), strict=True))
        if cfg.adaptive_lr:
            metrics["learning_rate"] = current_learning_rate(opt_state)
        new_ts = TrainState(
            params=params, opt_state=opt_state, normalizer=normalizer, key=key,
            env_steps=ts.env_steps + cfg.batch_size, update=ts.update + 1,
        )
        return new_ts, env_state, metrics

    envs = env_spec(seeds)
    sharded = jax.shard_map(
        jax.vmap(update) if seeds else update, mesh=mesh, in_specs=(P(), envs), out_specs=(P(), envs, P()),
        check_vma=False,
    )
    # Outputs pinned to the input shardings: left to XLA, zero-size env leaves (e.g. contact arrays
    # of a contact-free model) come back replicated and the second call compiles the update again.
    replicated, split = NamedSharding(mesh, P()), NamedSharding(mesh, envs)
    return jax.jit(sharded, donate_argnums=(0, 1), out_shardings=(replicated, split, replicated))
