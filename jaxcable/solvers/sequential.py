"""Dense LAPACK calls that run one matrix at a time under ``vmap``: jaxcable's programs make theirs here
(the unbatched dense reference `solvers.modal.state_space_eigenvalues` aside).

Why: jaxlib's CPU LAPACK kernels (QR, eigh, LU, Cholesky, triangular solves) split a batch of matrices
into chunks scheduled on XLA's intra-op thread pool and then block their own thread until the chunks are
done (``ParallelBatchMap``, jaxlib/cpu/lapack_kernels.cc).  When the XLA:CPU runtime runs two or more such
kernels at once on the pool's threads (the 3-D modes search both families concurrently; a linearised
response computes two matrix exponentials at once), every pool thread can end up blocked waiting for
chunks that no free thread is left to run: the process deadlocks at 0 % CPU in ``BlockUntilReady``.  A
kernel given one matrix runs inline and cannot deadlock, so under ``vmap`` (and for explicit stacks of
matrices) these functions loop over the matrices (`jax.custom_batching.sequential_vmap`).  Outside any
batch they are the plain LAPACK call, bit for bit.  The reproducers and measurements are in
`benchmarks/hang_repro.py` and `benchmarks/xla_lapack_deadlock.py` (benchmarks/DECISIONS.md#lapack-hang).

Derivatives: `eigh` carries the standard first-order perturbation rule (as `jax.numpy.linalg.eigh`),
`solve` and `inv` are linear solves (`jax.lax.custom_linear_solve`: forward and reverse mode), `expm`
is differentiated as JAX's algorithm around `solve`, so its derivatives in either mode solve here too.
`qr`, `cholesky` and `solve_triangular` are for gradient-stopped iterations and carry none.  Shapes,
conventions and results are those of the jax.numpy / jax.scipy functions of the same names; leading
dimensions are a stack of matrices.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

# The steps of jax.scipy.linalg.expm around its one solve, differentiated by `expm`'s rule
# (tests/test_sequential.py checks its tangent and gradient against jax's):
from jax._src.scipy.linalg import _calc_P_Q as _pade_step, _squaring
from jax.custom_batching import sequential_vmap

__all__ = ["qr", "eigh", "solve", "inv", "expm", "cholesky", "solve_triangular"]


def _one_at_a_time(fn, core_dims: tuple[int, ...]):
    """``fn`` of unbatched arrays with ``core_dims`` dimensions each, looping over every leading (stack or
    vmap) dimension of its arguments."""
    sequential = sequential_vmap(fn)

    @functools.wraps(fn)
    def call(*args):
        stack = args[0].ndim - core_dims[0]
        looped = sequential
        for _ in range(stack):
            looped = jax.vmap(looped)
        return looped(*args)

    return call


_qr = _one_at_a_time(lambda a: tuple(jnp.linalg.qr(a)), (2,))
_eigh = _one_at_a_time(lambda a: tuple(jnp.linalg.eigh(a)), (2,))
_solve = _one_at_a_time(jnp.linalg.solve, (2, 2))
_cholesky = _one_at_a_time(jnp.linalg.cholesky, (2,))


def qr(matrix: jax.Array):
    """Reduced QR of ``matrix (..., m, k)``: ``(q (..., m, k), r (..., k, k))``; no derivatives."""
    return _qr(jax.lax.stop_gradient(matrix))


def cholesky(matrix: jax.Array) -> jax.Array:
    """Lower Cholesky factor of a symmetric positive definite ``matrix (..., k, k)``; no derivatives."""
    return _cholesky(jax.lax.stop_gradient(matrix))


def solve_triangular(matrix: jax.Array, rhs: jax.Array, lower: bool) -> jax.Array:
    """``matrix^-1 rhs`` for a triangular ``matrix (..., k, k)`` and ``rhs (..., k, j)``; no derivatives."""
    fn = _one_at_a_time(lambda a, b: jax.scipy.linalg.solve_triangular(a, b, lower=lower), (2, 2))
    return fn(jax.lax.stop_gradient(matrix), jax.lax.stop_gradient(rhs))


@jax.custom_jvp
def eigh(matrix: jax.Array):
    """Eigenvalues ``(..., k)`` ascending and eigenvectors ``(..., k, k)`` of the symmetric part of
    ``matrix (..., k, k)``, as `jax.numpy.linalg.eigh`, with its derivative rule."""
    return _eigh(matrix)


@eigh.defjvp
def _eigh_jvp(primals, tangents):
    (matrix,), (dot,) = primals, tangents
    values, vectors = _eigh(matrix)
    dot = 0.5 * (dot + jnp.swapaxes(dot, -1, -2))  # eigh sees the symmetric part
    projected = jnp.swapaxes(vectors, -1, -2) @ dot @ vectors
    eye = jnp.eye(values.shape[-1], dtype=values.dtype)
    gaps = 1.0 / (eye + values[..., None, :] - values[..., :, None]) - eye  # 1 / (w_j - w_i), 0 on the diagonal
    return (values, vectors), (jnp.diagonal(projected, axis1=-2, axis2=-1), vectors @ (gaps * projected))


def solve(matrix: jax.Array, rhs: jax.Array) -> jax.Array:
    """``matrix^-1 rhs`` for ``matrix (k, k)`` and ``rhs (k,)`` or ``(k, j)`` (LU with partial pivoting),
    differentiable in both arguments, forward and reverse."""
    if matrix.ndim > 2:
        return jax.vmap(solve)(matrix, rhs)
    column = rhs.ndim == 1
    b = rhs[:, None] if column else rhs

    def times(x):
        return matrix @ x

    def forward(_, r):
        return _solve(matrix, r)

    def backward(_, r):
        return _solve(matrix.T, r)

    x = jax.lax.custom_linear_solve(times, b, forward, backward)
    return x[:, 0] if column else x


def inv(matrix: jax.Array) -> jax.Array:
    """The inverse of ``matrix (..., k, k)``, as `jax.numpy.linalg.inv` (``solve`` with the identity)."""
    eye = jnp.broadcast_to(jnp.eye(matrix.shape[-1], dtype=matrix.dtype), matrix.shape)
    return solve(matrix, eye)


@functools.cache
def _expm_of(max_squarings: int):
    return _one_at_a_time(functools.partial(jax.scipy.linalg.expm, max_squarings=max_squarings), (2,))


def _expm_composed(matrix: jax.Array, max_squarings: int) -> jax.Array:
    """jax's scaling-and-squaring Pade algorithm, step for step (its Pade step and its squaring loop are
    called as they are), with its one LAPACK call, the solve of the Pade quotient, made by `solve`; one
    matrix ``(k, k)``.  Differentiated, it is jax's derivative with every solve looped."""
    numerator, denominator, squarings = _pade_step(matrix)
    result = _squaring(solve(denominator, numerator), squarings, max_squarings)
    return jnp.where(squarings > max_squarings, jnp.nan, result)


@functools.partial(jax.custom_jvp, nondiff_argnums=(1,))
def expm(matrix: jax.Array, max_squarings: int = 16) -> jax.Array:
    """The matrix exponential of ``matrix (..., k, k)``, as `jax.scipy.linalg.expm` (``max_squarings``
    static, its default 16; NaN where more squarings are needed), differentiable forward and reverse.

    The value is jax's, one matrix at a time under vmap, so that each matrix squares only as often as its
    norm needs (a vmapped ``lax.cond`` would square every matrix ``max_squarings`` times).  Differentiated,
    it is `_expm_composed` (the same value, bit for bit): jax's algorithm around `solve`, so its solves
    (the Frechet derivative's, and their transposes in reverse mode) run one matrix at a time under vmap
    as well."""
    return _expm_of(max_squarings)(matrix)


@expm.defjvp
def _expm_jvp(max_squarings, primals, tangents):
    (matrix,), (dot,) = primals, tangents
    composed = jnp.vectorize(functools.partial(_expm_composed, max_squarings=max_squarings),
                             signature="(n,n)->(n,n)")
    return jax.jvp(composed, (matrix,), (dot,))  # its value is jax's too, the one the tangent needs
