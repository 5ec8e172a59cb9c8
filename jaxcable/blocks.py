"""Block-tridiagonal linear algebra for the segment chain (blocks of 3 coordinates per segment).

Joint j couples only segments j-1 and j, so M, C, K and every Q(lambda) = lambda^2 M + lambda C + K are
block tridiagonal.  Solving with the block Thomas algorithm costs O(n) instead of the O(n^3) of a dense LU.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["BlockTridiagonal", "block_tridiagonal", "solve_block_tridiagonal"]

BlockTridiagonal = tuple[jax.Array, jax.Array, jax.Array]  # lower (n-1,b,b), diag (n,b,b), upper (n-1,b,b)


def block_tridiagonal(matrix: jax.Array, block: int = 3) -> BlockTridiagonal:
    """Blocks (lower, diagonal, upper) of a ``(n b, n b)`` matrix; entries outside the band are dropped."""
    n = matrix.shape[0] // block
    m4 = matrix.reshape(n, block, n, block)
    i = jnp.arange(n)
    diag = m4[i, :, i, :]
    upper = m4[i[:-1], :, i[:-1] + 1, :]
    lower = m4[i[:-1] + 1, :, i[:-1], :]
    return lower, diag, upper


def solve_block_tridiagonal(blocks: BlockTridiagonal, rhs: jax.Array) -> jax.Array:
    """Solve ``A x = rhs`` for block-tridiagonal ``A`` (no pivoting between blocks); ``rhs (n b,)``."""
    lower, diag, upper = blocks
    n, b, _ = diag.shape
    r = rhs.reshape(n, b)

    def forward(carry, inputs):
        prev_inv_upper, prev_y = carry  # D'_{i-1}^{-1} U_{i-1}, D'_{i-1}^{-1} y_{i-1}
        low, d, up, ri = inputs
        pivot = d - low @ prev_inv_upper
        y = ri - low @ prev_y
        inv_upper = jnp.linalg.solve(pivot, up)
        inv_y = jnp.linalg.solve(pivot, y[:, None])[:, 0]
        return (inv_upper, inv_y), (inv_upper, inv_y)

    zeros_bb = jnp.zeros((b, b), dtype=diag.dtype)
    low_pad = jnp.concatenate([zeros_bb[None], lower], axis=0)
    up_pad = jnp.concatenate([upper, zeros_bb[None]], axis=0)
    init = (zeros_bb, jnp.zeros(b, dtype=diag.dtype))
    _, (inv_upper, inv_y) = jax.lax.scan(forward, init, (low_pad, diag, up_pad, r.astype(diag.dtype)))

    def backward(x_next, inputs):
        g, z = inputs
        x = z - g @ x_next
        return x, x

    _, x = jax.lax.scan(backward, jnp.zeros(b, dtype=diag.dtype), (inv_upper, inv_y), reverse=True)
    return x.reshape(n * b)
