"""Acting: one `lax.scan` over the unroll (policy → vmapped env step), and a deterministic
evaluation of full episodes. Both run inside jit; the host sees only their results."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from joshua.envs.core import EnvState, MjxEnv
from joshua.train.ppo.networks import Normalizer, env_action, gaussian_log_prob

Apply = Callable[..., tuple[jax.Array, jax.Array, jax.Array]]


def collect(
    env: MjxEnv,
    apply_fn: Apply,
    params: Any,
    normalizer: Normalizer,
    env_state: EnvState,
    key: jax.Array,
    num_steps: int,
    noise_slice: Callable[[jax.Array], jax.Array] | None = None,
    squash: bool = False,
) -> tuple[EnvState, dict[str, jax.Array]]:
    """Unroll `num_steps` steps of all (local) envs. The action noise of the whole unroll is drawn
    before it, in one call, (num_steps, envs, actions): `noise_slice(key)` may draw it for the global
    batch and return this device's envs, so results do not depend on the device count. `squash`:
    the env gets tanh of the sample (tanh_normal policy); the transitions keep the sample itself,
    whose Gaussian log-probability the PPO ratio needs. Returns the last env state and time-major
    transitions."""
    step_fn = jax.vmap(env.step)

    def one(state: EnvState, noise: jax.Array) -> tuple[EnvState, dict]:
        mean, log_std, value = apply_fn(params, normalizer(state.obs))
        action = mean + jnp.exp(log_std) * noise
        logp = gaussian_log_prob(action, mean, log_std)
        nxt = step_fn(state, env_action(action, squash))
        transition = {
            "obs": state.obs,
            "action": action,
            "logp": logp,
            "value": value,
            "reward": nxt.reward,
            "done": nxt.done,
            "truncation": nxt.truncation,
            "metrics": nxt.metrics,
        }
        return nxt, transition

    env_state = jax.vmap(env.refresh)(env_state)  # new start states for episodes ending in this unroll
    noise = (noise_slice(key) if noise_slice is not None
             else jax.random.normal(key, (num_steps, env_state.obs.shape[0], env.action_size)))
    env_state, traj = jax.lax.scan(one, env_state, noise)
    return env_state, traj


def episode_metrics(traj: dict[str, Any], axis_name: str | None = None) -> dict[str, jax.Array]:
    """Means over the episodes that ended in this rollout (episode_*, success) and over all
    steps (reward/*); summed over devices first when sharded. `running/episode_return` and
    `running/episode_length`: the mean over all envs of the episode in progress at the unroll's
    last step (its return so far), which exists even when no episode ended in this unroll."""
    done = traj["done"]
    sums = {"episodes": jnp.sum(done), "steps": jnp.asarray(done.size, jnp.float32),
            "envs": jnp.asarray(done.shape[-1], jnp.float32)}
    for name in ("episode_return", "episode_length"):
        if name in traj["metrics"]:
            sums[f"running/{name}"] = jnp.sum(traj["metrics"][name][-1])
    for name, value in traj["metrics"].items():
        if name.startswith("reward/"):
            sums[name] = jnp.sum(value)
        else:
            sums[name] = jnp.sum(value * done)
    if axis_name is not None:
        sums = jax.lax.psum(sums, axis_name)
    episodes = jnp.maximum(sums["episodes"], 1.0)
    out = {"episodes": sums["episodes"]}
    for name, value in sums.items():
        if name.startswith("reward/"):
            out[name] = value / sums["steps"]
        elif name.startswith("running/"):
            out[name] = value / sums["envs"]
        elif name not in ("episodes", "steps", "envs"):
            out[name] = value / episodes
    return out


def evaluate(
    env: MjxEnv, apply_fn: Apply, params: Any, normalizer: Normalizer, key: jax.Array, num_envs: int,
    squash: bool = False,
) -> dict[str, jax.Array]:
    """Mean return (and success) of `num_envs` full episodes with the deterministic (mean) policy."""
    state = jax.vmap(env.reset)(jax.random.split(key, num_envs))
    step_fn = jax.vmap(env.step)

    def one(carry: tuple, _: None) -> tuple[tuple, None]:
        state, alive, ret, length, success = carry
        mean, _, _ = apply_fn(params, normalizer(state.obs))
        nxt = step_fn(state, env_action(mean, squash))
        ret = ret + alive * nxt.reward
        length = length + alive
        if "success" in nxt.metrics:
            success = jnp.where((alive > 0) & (nxt.done > 0), nxt.metrics["success"], success)
        alive = alive * (1.0 - nxt.done)
        return (nxt, alive, ret, length, success), None

    zeros = jnp.zeros(num_envs)
    carry = (state, jnp.ones(num_envs), zeros, zeros, zeros)
    (_, _, ret, length, success), _ = jax.lax.scan(one, carry, None, length=env.episode_length)
    out = {"eval/episode_return": jnp.mean(ret), "eval/episode_length": jnp.mean(length)}
    if env.spec.success is not None:
        out["eval/success_rate"] = jnp.mean(success)
    return out
