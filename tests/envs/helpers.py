"""Shared by the env tests: the ant stepped in one form of its compiled step."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from joshua.config.compose import compose_system_config
from joshua.envs import make_env


def step_ant(overrides: list[str], steps: int, envs: int = 2, random_actions: bool = False):
    """(env, obs, rewards (steps, envs)) after `steps` control steps of `envs` ants from seed 0's
    starts: constant 0.5 actions, or the same uniform random ones for every form."""
    env = make_env(compose_system_config("train", ["task=ant", *overrides]).ai.training.task)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), envs))
    step = jax.jit(jax.vmap(env.step))
    rewards = []
    for i in range(steps):
        action = (jax.random.uniform(jax.random.PRNGKey(i), (envs, env.action_size), minval=-1, maxval=1)
                  if random_actions else jnp.full((envs, env.action_size), 0.5))
        state = step(state, action)
        rewards.append(np.asarray(state.reward))
    return env, np.asarray(state.obs), np.asarray(rewards)
