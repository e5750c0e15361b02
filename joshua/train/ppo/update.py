"""One PPO update as one jitted function: rollout scan → the scheme's learning step (GAE and epochs ×
minibatches of Adam steps; joshua/train/ppo/schemes/) → the new TrainState.

The function runs under `jax.shard_map` over a 1-D mesh of all `jax.devices()` (axis "d"): envs
(and their transitions) are split across devices, parameters and optimiser state are replicated,
and gradients, advantage statistics, normaliser statistics and metrics are averaged/summed over
"d". One device is the same code with a mesh of one. The train and env states are donated, so
the update reuses their buffers.
"""

from __future__ import annotations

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

from joshua.config.training import check_minibatches
from joshua.envs.core import EnvState, MjxEnv
from joshua.train.ppo.epochs import AXIS
from joshua.train.ppo.networks import Normalizer, observation_clip
from joshua.train.ppo.rollout import collect, episode_metrics
from joshua.train.ppo.schedule import current_learning_rate, injectable_adam
from joshua.train.ppo.schemes import LEARN
from joshua.train.ppo.settings import PPOSettings

__all__ = ["AXIS", "PPOSettings", "TrainState", "init_train_state", "init_train_states", "make_mesh", "make_update",
           "make_optimizer", "replicate", "reset_envs"]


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


def make_update(env: MjxEnv, cfg: PPOSettings, mesh: Mesh, seeds: int = 0):
    """(TrainState, EnvState) → (TrainState, EnvState, metrics), jitted and donated. `seeds` > 0:
    that many independent runs in one update, vmapped over a leading seed axis of both states (and
    of the metrics): the curves of several seeds for little more than one run's time, since one
    run's kernels are too small to fill a GPU."""
    n_dev = mesh.devices.size
    check_minibatches(cfg, n_dev)
    local_envs = cfg.num_envs // n_dev
    apply_fn = cfg.network(env.action_size).apply
    optimizer = make_optimizer(cfg)
    learn = LEARN[cfg.scheme]
    # The per-minibatch reductions over devices; with one device there is nothing to reduce (XLA
    # would still emit a one-member all-reduce, a copy per Adam step).
    mb_axis = AXIS if n_dev > 1 else None

    def noise_slice(key: jax.Array) -> jax.Array:
        full = jax.random.normal(key, (cfg.num_steps, cfg.num_envs, env.action_size))
        return jax.lax.dynamic_slice_in_dim(full, jax.lax.axis_index(AXIS) * local_envs, local_envs, axis=1)

    def update(ts: TrainState, env_state: EnvState) -> tuple[TrainState, EnvState, dict[str, jax.Array]]:
        key, roll_key, perm_key = jax.random.split(ts.key, 3)
        env_state, traj = collect(env, apply_fn, ts.params, ts.normalizer, env_state, roll_key,
                                  cfg.num_steps, noise_slice, cfg.squash)
        normalizer = ts.normalizer.update(traj["obs"], AXIS) if cfg.normalize_observations else ts.normalizer
        params, opt_state, stats = learn(cfg, apply_fn, optimizer, mb_axis, ts, normalizer, traj, env_state.obs,
                                         perm_key)
        metrics = episode_metrics(traj, AXIS)
        metrics.update(stats)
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
