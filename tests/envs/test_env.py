"""The env core: reset/step shapes, determinism, auto-reset (fresh and cached), solver settings."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from joshua.config.compose import compose_system_config
from joshua.config.errors import ConfigError
from joshua.envs import make_env
from joshua.envs.core import gpu_option, load_model

from .helpers import step_ant


def _ant(auto_reset: str, length: int = 3):
    task = compose_system_config(
        "train", ["task=ant", f"ai.training.task.episode_length={length}", f"ai.training.task.auto_reset={auto_reset}"]
    ).ai.training.task
    return make_env(task)


@pytest.mark.slow
def test_reset_step_shapes_determinism_and_auto_reset():
    env = _ant("fresh")
    n = 3
    reset = jax.jit(jax.vmap(env.reset))
    step = jax.jit(jax.vmap(env.step))
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    s0 = reset(keys)
    assert s0.obs.shape == (n, 27) and s0.reward.shape == (n,) and s0.done.shape == (n,)
    action = jnp.full((n, 8), 0.3)
    a1 = step(s0, action)
    b1 = step(reset(keys), action)  # same keys, same actions → same states
    np.testing.assert_array_equal(np.asarray(a1.obs), np.asarray(b1.obs))
    assert not np.allclose(np.asarray(a1.obs[0]), np.asarray(a1.obs[1]))  # envs differ (reset noise)
    s = a1
    for _ in range(2):
        s = step(s, action)
    # episode_length 3: the third step ends every episode by time and auto-resets it
    np.testing.assert_array_equal(np.asarray(s.done), 1.0)
    np.testing.assert_array_equal(np.asarray(s.truncation), 1.0)
    np.testing.assert_array_equal(np.asarray(s.info["step"]), 0)
    assert np.all(np.asarray(s.metrics["episode_length"]) == 3)
    assert float(jnp.abs(s.info["episode_return"]).max()) == 0.0
    # without a refresh an env restarts from its stored start state ...
    np.testing.assert_allclose(np.asarray(s.obs), np.asarray(s0.obs), atol=1e-6)
    # ... and `refresh` (once per rollout, auto_reset: fresh) samples a new one from the env's RNG
    refreshed = jax.jit(jax.vmap(env.refresh))(s)
    s = refreshed
    for _ in range(3):
        s = step(s, action)
    np.testing.assert_array_equal(np.asarray(s.done), 1.0)
    np.testing.assert_allclose(np.asarray(s.obs), np.asarray(refreshed.first[1]), atol=1e-6)
    assert not np.allclose(np.asarray(s.obs), np.asarray(s0.obs))
    ret = np.asarray(s.metrics["episode_return"])
    parts = sum(np.asarray(v) for k, v in s.metrics.items() if k.startswith("reward/"))
    assert np.all(np.isfinite(ret)) and parts.shape == (n,)


def test_solver_settings_and_errors():
    model = load_model("brax:envs/assets/ant.xml", {"iterations": 2, "ls_iterations": 3, "solver": "cg",
                                                    "max_contact_points": 4}, 0.005)
    assert model.opt.iterations == 2 and model.opt.ls_iterations == 3 and model.opt.timestep == 0.005
    with pytest.raises(ConfigError, match="task.solver.iteratons: unknown setting"):
        load_model("brax:envs/assets/ant.xml", {"iteratons": 2}, None)
    with pytest.raises(ConfigError, match="no pair named"):
        load_model("joshua/envs/assets/sim_arm.xml", {"contact_pairs": ["nope"]}, None)
    with pytest.raises(ConfigError, match="not found"):
        load_model("does/not/exist.xml", {}, None)
    arm = load_model("joshua/envs/assets/sim_arm.xml", {"contact_pairs": ["object_table"]}, None)
    assert arm.npair == 1


@pytest.mark.slow
def test_unrolled_substeps_step_the_same_physics():
    """`solver.unroll_substeps` changes how the loop compiles, not what it computes; "auto" rolls it
    on the CPU (unrolled is slower there) and any other value is a clear error."""
    assert gpu_option({}, "unroll_substeps", "auto") is (jax.default_backend() == "gpu")
    assert gpu_option({"unroll_substeps": True}, "unroll_substeps", "auto") is True
    with pytest.raises(ConfigError, match="unroll_substeps: 'yes'; allowed: true, false, auto"):
        gpu_option({"unroll_substeps": "yes"}, "unroll_substeps", "auto")
    finals = []
    for unroll in (False, True):
        env, obs, _ = step_ant([f"++ai.training.task.solver.unroll_substeps={unroll}"], 3)
        assert env.unroll_substeps is unroll
        finals.append(obs)
    np.testing.assert_allclose(finals[0], finals[1], atol=1e-4)
