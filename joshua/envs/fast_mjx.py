"""Faster forms of two MJX internals, swapped in only while our env's step traces.

`solver.fused_solve`: one fused kernel for each small dense SPD solve in an MJX step.

MJX solves two symmetric positive-definite systems per physics step, both with jax.scipy's
`cho_factor` + `cho_solve`: M·a = f for the smooth acceleration (`smooth.factor_m` / `solve_m`)
and H·δ = g for each Newton step (`solver._update_gradient`, H = M + JᵀDJ). On a GPU each is a
cuSOLVER batched Cholesky and two cuBLAS batched triangular solves: three launches over tiny
(nv × nv) matrices. The ant (nv = 14, Newton with one iteration, 5 substeps) makes 45 of them per
control step; a profile put them at ~19 ms of a 174 ms rollout (docs/bench_ppo.md).

Here each solve is one Pallas kernel: Gauss–Jordan elimination on [A | b], without pivoting, which
is stable for SPD matrices (every pivot is a Schur complement of an SPD matrix, so positive). The
physics is the same up to float round-off (tests/envs/test_fast_mjx.py steps the ant both ways).

`solver.unroll_linesearch`: MJX runs the Newton solver's line search as a `lax.scan` of
`ls_iterations` steps (4 on the ant) inside every substep: 400 short device loops per PPO update.
Unrolled, XLA sees straight-line code (no loop overhead per iteration, fusion across iterations),
as `unroll_substeps` does for the substep loop (+7 % on an H100). Same computation.

`patched()` swaps MJX's functions only while code is traced inside it (our env's step), so any
other MJX user in the process (Brax's env in the benchmark) keeps stock MJX. With the fused
solves, qLD (the Cholesky factor MJX keeps in Data) is no longer refreshed: nothing in MJX's dense
step reads it except `solve_m`, which no longer needs it.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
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


def _fused_functions(smooth, solver, support):
    """Replacements for MJX's smooth.factor_m / smooth.solve_m / solver._update_gradient in the dense
    case (the others fall through to MJX's own). The Newton step is written from its definition:
    H = M + Jᵀ·diag(D·active)·J, symmetrised; δ = H⁻¹·grad."""
    factor_m, solve_m, update_gradient = smooth.factor_m, smooth.solve_m, solver._update_gradient

    def fused_factor_m(m, d):
        return factor_m(m, d) if support.is_sparse(m) else d  # solve_m solves with M itself

    def fused_solve_m(m, d, x):
        if support.is_sparse(m):
            return solve_m(m, d, x)
        if x.ndim != 1:  # several right-hand sides: MJX's own, on a fresh factor
            return solve_m(m, factor_m(m, d), x)
        return spd_solve(d._impl.M, x)

    def fused_update_gradient(m, d, ctx):
        if m.opt.solver != solver.SolverType.NEWTON or m.opt.cone == solver.ConeType.ELLIPTIC:
            return update_gradient(m, d, ctx)
        grad = ctx.Ma - d.qfrc_smooth - ctx.qfrc_constraint
        jac = d._impl.efc_J
        hessian = support.full_m(m, d) + (jac.T * (d._impl.efc_D * ctx.active)) @ jac
        hessian = 0.5 * (hessian + hessian.T)
        return ctx.replace(grad=grad, Mgrad=spd_solve(hessian, grad))

    return fused_factor_m, fused_solve_m, fused_update_gradient


def _unrolled_while_loop_scan(cond_fun, body_fun, init_val, max_iter):
    """MJX's bounded while loop (run `body_fun` while `cond_fun`, at most `max_iter` times) as an
    unrolled scan: after the condition fails, the carry passes through unchanged."""

    def step(carry, _):
        value, running = carry
        nxt = body_fun(value)
        value = jax.tree.map(lambda new, old: jnp.where(running, new, old), nxt, value)
        return (value, running & cond_fun(value)), None

    (value, _), _ = jax.lax.scan(step, (init_val, jnp.asarray(cond_fun(init_val))), None, length=max_iter,
                                 unroll=True)
    return value


@contextmanager
def patched(fused_solve: bool = True, unroll_linesearch: bool = False) -> Iterator[None]:
    """Within the block, tracing an MJX step uses the fused solves and/or the unrolled line search
    (a no-op when both are off)."""
    from mujoco.mjx._src import smooth, solver, support

    targets = []
    if fused_solve:
        targets += list(zip((smooth, smooth, solver), ("factor_m", "solve_m", "_update_gradient"),
                            _fused_functions(smooth, solver, support), strict=True))
    if unroll_linesearch:
        targets.append((solver, "_while_loop_scan", _unrolled_while_loop_scan))
    saved = [(module, name, getattr(module, name)) for module, name, _ in targets]
    for module, name, replacement in targets:
        setattr(module, name, replacement)
    try:
        yield
    finally:
        for module, name, original in saved:
            setattr(module, name, original)
