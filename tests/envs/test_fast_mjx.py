"""joshua/envs/fast_mjx.py: `solver.fused_solve` (MJX's small SPD solves as one Pallas kernel each,
in Pallas's interpreter on the CPU) and `solver.unroll_linesearch`. Each must be a faster way to
the same physics, and only for the code traced inside it."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from mujoco.mjx._src import smooth, solver

from joshua.config.errors import ConfigError
from joshua.envs.core import gpu_option
from joshua.envs.fast_mjx import patched, spd_solve

from .helpers import step_ant


def test_spd_solve_matches_a_float64_solve():
    rng = np.random.default_rng(0)
    for n in (1, 3, 14, 17):  # padded to 16 (or 32) inside
        q = rng.normal(size=(8, n, n))
        a = (q @ np.swapaxes(q, 1, 2) + n * np.eye(n)).astype(np.float32)
        b = rng.normal(size=(8, n)).astype(np.float32)
        x = np.asarray(jax.jit(jax.vmap(spd_solve))(a, b))
        ref = np.linalg.solve(a.astype(np.float64), b.astype(np.float64)[..., None])[..., 0]
        np.testing.assert_allclose(x, ref, rtol=1e-4, atol=1e-5 * np.abs(ref).max())


def test_the_patch_holds_only_inside_its_block():
    stock = smooth.factor_m, smooth.solve_m, solver._update_gradient, solver._while_loop_scan
    with patched(fused_solve=True, unroll_linesearch=True):
        assert solver._update_gradient is not stock[2] and smooth.solve_m is not stock[1]
        assert solver._while_loop_scan is not stock[3]
    assert (smooth.factor_m, smooth.solve_m, solver._update_gradient, solver._while_loop_scan) == stock
    with patched(fused_solve=False, unroll_linesearch=False):
        assert (smooth.factor_m, smooth.solve_m, solver._update_gradient, solver._while_loop_scan) == stock
    with pytest.raises(ConfigError, match="fused_solve: 'fast'; allowed: true, false, auto"):
        gpu_option({"fused_solve": "fast"}, "fused_solve", False)


@pytest.mark.slow
@pytest.mark.parametrize("option", ["fused_solve", "unroll_linesearch"])
def test_fast_forms_step_the_same_ant(option):
    """The ant (Newton, contacts, 5 substeps) stepped 4 control steps with stock MJX and with the
    fast form, from the same states with the same actions: the same observations and rewards."""
    finals = []
    for on in (False, True):
        env, obs, rewards = step_ant([f"++ai.training.task.solver.{option}={on}"], 4, envs=3, random_actions=True)
        assert getattr(env, option) is on
        finals.append((obs, rewards))
    assert np.abs(finals[0][0]).max() > 0.1  # the ant moved
    np.testing.assert_allclose(finals[1][0], finals[0][0], rtol=1e-3, atol=1e-3)
    np.testing.assert_allclose(finals[1][1], finals[0][1], rtol=1e-3, atol=1e-3)
