"""Dense LAPACK factorisations that run one configuration at a time under ``vmap``.

Why: jaxlib's CPU LAPACK kernels (QR, eigh, LU, Cholesky, triangular solves) split a batch of matrices
into chunks scheduled on XLA's intra-op thread pool and then block their own thread until the chunks are
done (``ParallelBatchMap``, jaxlib/cpu/lapack_kernels.cc).  When the XLA:CPU runtime runs two such
kernels at once on the pool's threads (the 3-D modes search both families concurrently) every pool
thread can end up blocked waiting for chunks that no free thread is left to run: the process deadlocks at
0 % CPU in ``BlockUntilReady``.  A kernel given one matrix at a time runs inline and cannot deadlock, so
under ``vmap`` these wrappers loop over the batch (`jax.custom_batching.sequential_vmap`).  The
reproducer and its measurements are in `benchmarks/hang_repro.py` (benchmarks/DECISIONS.md#lapack-hang).

They carry no derivatives (a ``sequential_vmap`` function has no reverse-mode rule): they are for the
gradient-stopped iterations of the mode searches, whose values are differentiated through the Rayleigh
quotient instead.  Shapes and results are those of `jax.numpy.linalg.qr` and `jax.numpy.linalg.eigh`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.custom_batching import sequential_vmap

__all__ = ["qr", "eigh"]


@sequential_vmap
def _qr(matrix):
    return jnp.linalg.qr(matrix)


@sequential_vmap
def _eigh(matrix):
    return jnp.linalg.eigh(matrix)


def qr(matrix: jax.Array):
    """Reduced QR of ``matrix (m, k)``: ``(q (m, k), r (k, k))``, one matrix at a time under vmap."""
    q, r = _qr(jax.lax.stop_gradient(matrix))
    return q, r


def eigh(matrix: jax.Array):
    """Eigenvalues ``(k,)`` ascending and eigenvectors ``(k, k)`` of a symmetric ``matrix (k, k)``, one
    matrix at a time under vmap."""
    values, vectors = _eigh(jax.lax.stop_gradient(matrix))
    return values, vectors
