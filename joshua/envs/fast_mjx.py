"""`solver.fused_solve`: one fused kernel for each small dense SPD solve in an MJX step.

MJX solves two symmetric positive-definite systems per physics step, both with jax.scipy's
`cho_factor` + `cho_solve`: M·a = f for the smooth acceleration (`smooth.factor_m` / `solve_m`)
and H·δ = g for each Newton step (`solver._update_gradient`, H = M + JᵀDJ). On a GPU each is a
cuSOLVER batched Cholesky and two cuBLAS batched triangular solves: three launches over tiny
(nv × nv) matrices. The ant (nv = 14, Newton with one iteration, 5 substeps) makes 45 of them per
control step; a profile put them at ~19 ms of a 174 ms rollout (docs/bench_ppo.md).

Here each solve is one Pallas kernel: Gauss–Jordan elimination on [A | b], without pivoting, which
is stable for SPD matrices (every pivot is a Schur complement of an SPD matrix, so positive). The
physics is the same up to float round-off (tests/envs/test_fast_mjx.py steps a model both ways).
This module holds the kernel only; swapping it into MJX needs MJX's private functions, which
joshua/envs/mjx_private.py does behind a check of the installed MJX version.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jax.experimental import pallas as pl
from jax.experimental.pallas import triton as pl_triton


def _block(n: int) -> int:
    """Pallas (Triton) blocks have power-of-two sides."""
    return max(16, 1 << (n - 1).bit_length())


def _gauss_jordan_kernel(a_ref, b_ref, x_ref, *, n: int) -> None:
    a, b = a_ref[...], b_ref[...]
    size = a.shape[0]
    rows = jax.lax.broadcasted_iota(jnp.int32, (size, size), 0)
    cols = jax.lax.broadcasted_iota(jnp.int32, (size, size), 1)
    index = jax.lax.broadcasted_iota(jnp.int32, (size,), 0)
    for j in range(n):  # static: the kernel is straight-line code
        col = jnp.sum(jnp.where(cols == j, a, 0.0), axis=1)        # a[:, j]
        row = jnp.sum(jnp.where(rows == j, a, 0.0), axis=0)        # a[j, :]
        pivot = jnp.sum(jnp.where(index == j, col, 0.0))
        row, b_j = row / pivot, jnp.sum(jnp.where(index == j, b, 0.0)) / pivot
        others = jnp.where(index == j, 0.0, col)                   # eliminate column j from every other row
        a = jnp.where(rows == j, row[None, :], a - others[:, None] * row[None, :])
        b = jnp.where(index == j, b_j, b - others * b_j)
    x_ref[...] = b


def spd_solve(a: jax.Array, b: jax.Array) -> jax.Array:
    """x with a·x = b for one SPD matrix a (n, n) and vector b (n,), in one kernel (vmap adds a grid
    axis: one program per matrix). Padded to a power-of-two block with an identity corner."""
    n = a.shape[-1]
    size = _block(n)
    a_pad = jnp.eye(size, dtype=a.dtype).at[:n, :n].set(a)
    b_pad = jnp.zeros(size, b.dtype).at[:n].set(b)
    x = pl.pallas_call(
        partial(_gauss_jordan_kernel, n=n),
        out_shape=jax.ShapeDtypeStruct((size,), b.dtype),
        # one warp per matrix: its reductions stay within the warp (no shared-memory round trips)
        compiler_params=pl_triton.CompilerParams(num_warps=1, num_stages=1),
        interpret=jax.default_backend() != "gpu",  # CPU (tests): Pallas's interpreter
    )(a_pad, b_pad)
    return x[:n]
