"""Actor-critic (Flax) and a running observation normaliser. CleanRL's continuous-action PPO layout:
orthogonal init, √2 hidden gain, 0.01 on the policy head and 1.0 on the value head; hidden sizes,
activation and a shared trunk are config. Two policies: "gaussian" (CleanRL: a state-independent
log std, actions used as sampled) and "tanh_normal" (Brax: the std is softplus(head) + 0.001, state
dependent, and the env gets tanh of the sample, so actions stay in [-1, 1])."""

from __future__ import annotations

import math
from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

from joshua.config import training as _names

# keys: the names joshua/config/training.py accepts (a test keeps the two lists equal)
ACTIVATIONS = {"relu": nn.relu, "tanh": nn.tanh, "elu": nn.elu, "swish": nn.swish, "gelu": nn.gelu}
LOG_2PI_E = math.log(2 * math.pi * math.e)
DISTRIBUTIONS = _names.DISTRIBUTIONS
MIN_STD = 0.001  # Brax's NormalTanhDistribution min_std


INITS = _names.NETWORK_INITS


def _dense(size: int, gain: float, init: str = "orthogonal") -> nn.Dense:
    """CleanRL's orthogonal init with this layer's gain, or Brax's lecun_uniform (no gain: Brax
    initialises every layer, heads too, the same way)."""
    kernel = nn.initializers.orthogonal(gain) if init == "orthogonal" else nn.initializers.lecun_uniform()
    return nn.Dense(size, kernel_init=kernel, bias_init=nn.initializers.zeros)


class MLP(nn.Module):
    hidden_sizes: Sequence[int]
    activation: str = "relu"
    weight_init: str = "orthogonal"

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = ACTIVATIONS[self.activation]
        for size in self.hidden_sizes:
            x = act(_dense(size, math.sqrt(2), self.weight_init)(x))
        return x


# The actor's and the critic's trunks as one module with stacked parameters (leading axis 2):
# each layer is one batched matmul for both nets, in the forward and the backward pass. PPO's
# minibatch steps on a GPU are bound by kernel count, not FLOPs, so this is the only layout of
# separate trunks.
TwinMLP = nn.vmap(MLP, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None, out_axes=0,
                  axis_size=2)


# Network settings a checkpoint's metadata may lack, at the values the checkpoints written before
# each setting existed were trained with.
OLDER_CHECKPOINT_NETWORK = {"activation": "relu", "shared_backbone": False, "init_log_std": 0.0,
                            "policy_distribution": "gaussian", "network_init": "orthogonal"}


# How separate trunks are saved: one stacked module, "trunks". Checkpoints record it in their network
# metadata; those without the record hold two modules ("actor", "critic"), a layout no longer built.
STACKED_TRUNKS = {"stacked_trunks": True}


def stacked_layout_error(network: dict) -> str | None:
    """Why a checkpoint's network metadata does not describe this ActorCritic's parameter layout,
    or None when it does."""
    if network.get("shared_backbone", False) or network.get("stacked_trunks", False):
        return None
    return ("the checkpoint holds its actor and critic trunks as two modules (its network metadata lacks "
            "stacked_trunks: true), an older layout that this version no longer builds: "
            "the trunks are one stacked MLP now; train a new policy")


class ActorCritic(nn.Module):
    """obs → (action mean, log std, value). Separate actor and critic trunks are held as one stack
    ("trunks", [actor, critic] on the leading axis), the same function as two MLPs in half the
    kernels; `shared_backbone`: one trunk ("trunk") under both heads."""

    action_size: int
    hidden_sizes: Sequence[int] = (256, 256)
    activation: str = "relu"
    shared_backbone: bool = False
    init_log_std: float = 0.0
    distribution: str = "gaussian"
    weight_init: str = "orthogonal"   # network_init: "orthogonal" (CleanRL) or "lecun_uniform" (Brax)

    @classmethod
    def from_metadata(cls, action_size: int, network: dict) -> ActorCritic:
        """The network a checkpoint's metadata ("network") describes; older checkpoints lack the
        later keys and get the settings they were trained with. A checkpoint with two-module trunks
        is a ValueError that says so."""
        n = {**OLDER_CHECKPOINT_NETWORK, **network}
        if (why := stacked_layout_error(n)) is not None:
            raise ValueError(why)
        return cls(action_size, tuple(n["hidden_sizes"]), n["activation"], n["shared_backbone"], n["init_log_std"],
                   n["policy_distribution"], n["network_init"])

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        if self.shared_backbone:
            trunk = MLP(self.hidden_sizes, self.activation, self.weight_init, name="trunk")(obs)
            pi, vf = trunk, trunk
        else:
            pi, vf = TwinMLP(self.hidden_sizes, self.activation, self.weight_init, name="trunks")(obs)
        squash = self.distribution == "tanh_normal"
        # the policy head first (Dense_0), the value head second (Dense_1): PPO_POLICY reads them by name
        head = _dense((2 if squash else 1) * self.action_size, 0.01, self.weight_init)(pi)
        value = _dense(1, 1.0, self.weight_init)(vf)[..., 0]
        if squash:  # [mean | raw scale]
            mean, raw_scale = jnp.split(head, 2, axis=-1)
            return mean, jnp.log(nn.softplus(raw_scale) + MIN_STD), value
        mean = head
        log_std = self.param("log_std", nn.initializers.constant(self.init_log_std), (self.action_size,))
        return mean, jnp.broadcast_to(log_std, mean.shape), value


def env_action(raw: jax.Array, squash: bool) -> jax.Array:
    """The policy's sample (or mean) → the action the env gets: tanh for the tanh_normal policy."""
    return jnp.tanh(raw) if squash else raw


def tanh_log_det_jacobian(raw: jax.Array) -> jax.Array:
    """log |d tanh(u)/du| summed over action dims, in the stable form 2 (log 2 − u − softplus(−2u))."""
    return jnp.sum(2.0 * (math.log(2.0) - raw - jax.nn.softplus(-2.0 * raw)), axis=-1)


def gaussian_log_prob(x: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    z = (x - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * jnp.square(z) - log_std - 0.5 * math.log(2 * math.pi), axis=-1)


def gaussian_kl(old_mean: jax.Array, old_log_std: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """KL(old ‖ new) of diagonal Gaussians, summed over action dims (rsl_rl's adaptive-lr KL)."""
    var_ratio = jnp.exp(2.0 * (old_log_std - log_std))
    return jnp.sum(log_std - old_log_std + 0.5 * (var_ratio + jnp.square(old_mean - mean) * jnp.exp(-2.0 * log_std))
                   - 0.5, axis=-1)


def gaussian_entropy(log_std: jax.Array) -> jax.Array:
    return jnp.sum(log_std + 0.5 * LOG_2PI_E, axis=-1)


# CleanRL's ± clip of normalised observations: the setting's default, and that of checkpoints older than it
CLEANRL_OBS_CLIP = _names.CLEANRL_OBS_CLIP


def observation_clip(obs_clip: float) -> float:
    """The bound that the `algo.obs_clip` setting means: itself, or inf (no clipping) when ≤ 0
    (the config turns an unset 0 into the default before this). Training and the deployed policy
    both read the setting through this."""
    return obs_clip if obs_clip > 0 else math.inf


@struct.dataclass
class Normalizer:
    """Running mean/variance of observations (parallel Welford; summed over devices). Normalised
    observations are clipped to ±`clip` (CleanRL's 10); `clip` = inf leaves them as they are (Brax's
    PPO normalises without clipping)."""

    mean: jax.Array
    var: jax.Array
    count: jax.Array
    clip: float = struct.field(pytree_node=False, default=CLEANRL_OBS_CLIP)

    @classmethod
    def create(cls, size: int, clip: float = CLEANRL_OBS_CLIP) -> Normalizer:
        # a strongly typed count: a weak one turns strong after the first update, and the jitted
        # update would compile a second time for the changed input type
        return cls(jnp.zeros(size), jnp.ones(size), jnp.asarray(1e-4, jnp.float32), clip)

    def update(self, batch: jax.Array, axis_name: str | None = None) -> Normalizer:
        x = batch.reshape(-1, batch.shape[-1])
        n = jnp.asarray(x.shape[0], jnp.float32)
        total, sq = jnp.sum(x, 0), jnp.sum(jnp.square(x), 0)
        if axis_name is not None:
            n, total, sq = jax.lax.psum((n, total, sq), axis_name)
        b_mean = total / n
        b_var = jnp.maximum(sq / n - jnp.square(b_mean), 0.0)
        count = self.count + n
        delta = b_mean - self.mean
        mean = self.mean + delta * n / count
        m2 = self.var * self.count + b_var * n + jnp.square(delta) * self.count * n / count
        return Normalizer(mean, m2 / count, count, self.clip)

    def __call__(self, obs: jax.Array) -> jax.Array:
        normalised = (obs - self.mean) / jnp.sqrt(self.var + 1e-8)
        return normalised if math.isinf(self.clip) else jnp.clip(normalised, -self.clip, self.clip)
