"""The learning phase both schemes share: epochs × minibatches of Adam steps over a batch of samples
(single steps or whole segments) packed into one matrix. rsl_rl's KL-adaptive rate and CleanRL's
target_kl early stop are options of either scheme, so they live here."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.flatten_util import ravel_pytree

from joshua.train.ppo.loss import KL_STAT, STATS
from joshua.train.ppo.schedule import adaptive_learning_rate, current_learning_rate, with_learning_rate
from joshua.train.ppo.settings import PPOSettings

AXIS = "d"  # the mesh axis the envs are split over

# loss(params, minibatch) → (loss, stats)
Loss = Callable[[Any, dict[str, jax.Array]], tuple[jax.Array, dict[str, jax.Array]]]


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


def stat_names(cfg: PPOSettings) -> tuple[str, ...]:
    """The minibatch statistics an update reports, in order ("loss/kl" with the adaptive rate)."""
    return STATS + ((KL_STAT,) if cfg.adaptive_lr else ())


def fit(
    cfg: PPOSettings,
    optimizer: optax.GradientTransformation,
    params: Any,
    opt_state: Any,
    data: dict[str, jax.Array],
    loss: Loss,
    key: jax.Array,
    mb_axis: str | None,
    prepare: Callable[[jax.Array, Columns], jax.Array] | None = None,
) -> tuple[Any, Any, dict[str, jax.Array]]:
    """`cfg.update_epochs` passes over `data` (one row per shuffled unit), each shuffled and split
    into `cfg.num_minibatches` Adam steps on `loss`. `prepare(minibatches, columns)` edits an
    epoch's minibatches, all at once, before its steps. `mb_axis`: the device axis the gradients
    and statistics are averaged over (None on one device). Returns the new parameters, optimiser
    state and the statistics' means over every step."""
    names = stat_names(cfg)

    def sgd_step(carry: tuple, rows: jax.Array, columns: Columns, unravel) -> tuple[tuple, jax.Array]:
        """One Adam step. The carry holds the parameters and Adam's moments as one flat vector each
        (one buffer per carried tree, where the tree is a buffer per leaf); the loss sees the tree."""
        params, opt_state, stop = carry
        grads, stats = jax.grad(lambda p, batch: loss(unravel(p), batch), has_aux=True)(params, columns.unpack(rows))
        stats = jnp.stack([stats[name] for name in names])  # one vector: one all-reduce, one output
        if mb_axis:
            grads, stats = jax.lax.pmean((grads, stats), mb_axis)
        if cfg.adaptive_lr:  # rsl_rl: this minibatch's KL sets the rate of its own step
            lr = adaptive_learning_rate(current_learning_rate(opt_state), stats[names.index(KL_STAT)],
                                        cfg.desired_kl, cfg.min_learning_rate, cfg.max_learning_rate)
            opt_state = with_learning_rate(opt_state, lr)
        updates, new_opt_state = optimizer.update(grads, opt_state, params)
        new_params = optax.apply_updates(params, updates)
        if cfg.target_kl > 0:  # CleanRL's early stop, as a mask inside the scan
            keep = ~stop
            new_params = jax.tree.map(lambda n, o: jnp.where(keep, n, o), new_params, params)
            new_opt_state = jax.tree.map(lambda n, o: jnp.where(keep, n, o), new_opt_state, opt_state)
            stop = stop | (stats[names.index("loss/approx_kl")] > cfg.target_kl)
        return (new_params, new_opt_state, stop), stats

    def epoch(carry: tuple, key: jax.Array, packed: jax.Array, columns: Columns, unravel) -> tuple[tuple, jax.Array]:
        perm = jax.random.permutation(key, packed.shape[0])
        shuffled = packed[perm].reshape((cfg.num_minibatches, -1, packed.shape[-1]))
        if prepare is not None:
            shuffled = prepare(shuffled, columns)
        return jax.lax.scan(lambda c, rows: sgd_step(c, rows, columns, unravel), carry, shuffled)

    # Different shuffles per device (their data differ anyway); one stream per update.
    key = jax.random.fold_in(key, jax.lax.axis_index(AXIS))
    flat, unravel = ravel_pytree(params)
    carry = (flat, opt_state, jnp.zeros((), bool))
    columns = Columns.of(data)
    packed = columns.pack(data)
    (flat, opt_state, _), stats = jax.lax.scan(
        lambda c, k: epoch(c, k, packed, columns, unravel), carry, jax.random.split(key, cfg.update_epochs))
    means = jnp.mean(stats.reshape(-1, len(names)), axis=0)
    return unravel(flat), opt_state, dict(zip(names, means, strict=True))
