"""A trained PPO policy as the robot runs it, from training's own pieces: the network is
`ActorCritic.from_metadata` (the Flax module training optimised), the observation normaliser is
training's `Normalizer` with the saved statistics and clip, and the action is what the env gets in
training's evaluation (the mean through `env_action`) or rollout (mean + std·noise), clipped to
±action_limit as `MjxEnv.step` clips it. Nothing here re-implements a layer, an activation or
the std head; a checkpoint of any layout training writes deploys unchanged.

The apply function is jitted once and compiled at load (`DeployedPolicy.__init__` runs it on a
zero observation), so the first control cycle does not pay for a compile.
"""

from __future__ import annotations

import os
from functools import partial
from pathlib import Path
from typing import Any

# A deployed policy is a few kilobytes of weights: on a robot computer with a GPU, JAX must not take
# most of its memory up front (its default), which the camera pipeline or a VLA beside it needs.
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

import jax  # noqa: E402 - after the allocator setting
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from joshua.train import checkpoint as ckpt  # noqa: E402
from joshua.train.ppo.networks import CLEANRL_OBS_CLIP, ActorCritic, Normalizer, env_action, observation_clip


def policy_action(apply_fn: Any, params: Any, normalizer: Normalizer, obs: jax.Array, noise: jax.Array | None,
                  squash: bool, action_limit: float) -> jax.Array:
    """The env's action for raw observations: without `noise` the deterministic one that training's
    evaluation takes (the mean), with it the sample that its rollout takes (mean + std·noise)."""
    mean, log_std, _ = apply_fn(params, normalizer(obs))
    raw = mean if noise is None else mean + jnp.exp(log_std) * noise
    return jnp.clip(env_action(raw, squash), -action_limit, action_limit)


def jax_device(device: str) -> jax.Device:
    """A JOSHUA device string ("cpu", "cuda:N") → the JAX device the policy runs on."""
    platform, _, index = (device or "cpu").partition(":")
    platform = {"cuda": "gpu"}.get(platform, platform)
    try:
        return jax.devices(platform)[int(index or 0)]
    except (RuntimeError, IndexError) as err:
        raise ValueError(f"PPO_POLICY: ai.model.device {device!r} names no JAX device ({err})") from err


def saved_normalizer(state: dict[str, Any], metadata: dict[str, Any]) -> Normalizer:
    """The normaliser a checkpoint holds, clipping as its run did (`algo.obs_clip`; checkpoints
    older than that setting clipped at CleanRL's bound)."""
    norm = state["normalizer"]
    clip = observation_clip(float(metadata.get("ppo", {}).get("obs_clip", CLEANRL_OBS_CLIP)))
    return Normalizer(jnp.asarray(norm["mean"]), jnp.asarray(norm["var"]), jnp.asarray(norm["count"]), clip)


class DeployedPolicy:
    """A checkpoint folder's policy on one device: `policy(obs)` → the env action (numpy)."""

    def __init__(self, path: str | Path, device: str = "cpu", deterministic: bool = True):
        self.checkpoint_dir = ckpt.find_checkpoint(path)
        self.metadata = ckpt.load_metadata(self.checkpoint_dir)
        state = ckpt.load_state(self.checkpoint_dir)
        self.action_size = int(self.metadata["action_size"])
        self.observation_size = int(self.metadata["observation_size"])
        self.network = ActorCritic.from_metadata(self.action_size, self.metadata.get("network", {}))
        self.squash = self.network.distribution == "tanh_normal"
        self.deterministic = deterministic
        self.device = jax_device(device)
        self.params = jax.device_put(state["params"], self.device)
        self.normalizer = jax.device_put(saved_normalizer(state, self.metadata), self.device)
        act = partial(policy_action, self.network.apply, squash=self.squash,
                      action_limit=float(self.metadata.get("action_limit", 1.0)))
        # one compiled function per model: the mode does not change after load
        self._act = jax.jit((lambda params, normalizer, obs: act(params, normalizer, obs, None)) if deterministic
                            else act)
        self(np.zeros(self.observation_size), None if deterministic else np.zeros(self.action_size))  # compile now

    @property
    def obs_clip(self) -> float:
        return self.normalizer.clip

    def __call__(self, obs: np.ndarray, noise: np.ndarray | None = None) -> np.ndarray:
        """One observation (observation_size,) → its action (action_size,); `noise` (standard normal,
        action_size) is required when the policy samples and ignored when it is deterministic."""
        # host arrays go to the parameters' device inside the call; an explicit device_put costs as much
        x = np.asarray(obs, np.float32)
        if self.deterministic:
            return np.asarray(self._act(self.params, self.normalizer, x))
        return np.asarray(self._act(self.params, self.normalizer, x, np.asarray(noise, np.float32)))
