"""Block-tridiagonal linear algebra for the segment chain (blocks of b coordinates per segment: 3 in the
plane, 6 for the 3-D chain's time integration).

Joint j couples only segments j-1 and j, so M, C, K and every Q(lambda) = lambda^2 M + lambda C + K are
block tridiagonal.  This module exploits that once, for everything:

* `probe_block_tridiagonal` recovers all blocks of such a linear map from 3 b products (3 colours x b
  coordinates) instead of the b size products a dense Jacobian or Hessian needs;
* `factor_block_tridiagonal` / `solve_factored` are the block Thomas algorithm, O(n) instead of O(n^3);
* `ChainSolver` is a lineax solver built from both, for the Newton steps of the equilibrium (optionally
  bordered by one extra unknown, the end stretch, and one extra equation, the load-cell reading) and of
  the implicit integrator (bordered by the support nodes' translations when support masses move).
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import lineax as lx

from . import sequential

__all__ = [
    "BlockTridiagonal",
    "block_tridiagonal",
    "assemble_block_tridiagonal",
    "probe_block_tridiagonal",
    "block_matvec",
    "factor_block_tridiagonal",
    "solve_factored",
    "solve_block_tridiagonal",
    "ChainSolver",
]

BlockTridiagonal = tuple[jax.Array, jax.Array, jax.Array]  # lower (n-1,b,b), diag (n,b,b), upper (n-1,b,b)
_B = 3  # coordinates per segment of the planar chain


def block_tridiagonal(matrix: jax.Array, block: int = _B) -> BlockTridiagonal:
    """Blocks (lower, diagonal, upper) of a ``(n b, n b)`` matrix; entries outside the band are dropped."""
    n = matrix.shape[0] // block
    m4 = matrix.reshape(n, block, n, block)
    i = jnp.arange(n)
    diag = m4[i, :, i, :]
    upper = m4[i[:-1], :, i[:-1] + 1, :]
    lower = m4[i[:-1] + 1, :, i[:-1], :]
    return lower, diag, upper


def assemble_block_tridiagonal(blocks: BlockTridiagonal) -> jax.Array:
    """The dense ``(n b, n b)`` matrix of ``blocks`` (the inverse of `block_tridiagonal`)."""
    lower, diag, upper = blocks
    n, b, _ = diag.shape
    m4 = jnp.zeros((n, b, n, b), dtype=diag.dtype)
    i = jnp.arange(n)
    m4 = m4.at[i, :, i, :].set(diag)
    m4 = m4.at[i[:-1], :, i[:-1] + 1, :].set(upper)
    m4 = m4.at[i[:-1] + 1, :, i[:-1], :].set(lower)
    return m4.reshape(n * b, n * b)


def probe_block_tridiagonal(matvec, size: int, dtype=jnp.float64, block: int = _B) -> BlockTridiagonal:
    """Blocks of a linear map ``matvec: (size, b) -> (size, b)`` that is block tridiagonal (``b = block``).

    Seed c*b + d is 1 at coordinate d of every segment i with i mod 3 == c: the columns of one colour are
    three blocks apart, so no row block sees two of them and 3 b products give every block exactly.
    """
    b = int(block)
    i = jnp.arange(size)
    colour = (i[None, :] % 3 == jnp.arange(3)[:, None]).astype(dtype)  # (3, size)
    seeds = colour[:, None, :, None] * jnp.eye(b, dtype=dtype)[None, :, None, :]  # (3, b, size, b)
    products = jax.vmap(matvec)(seeds.reshape(3 * b, size, b)).reshape(3, b, size, b)

    def blocks(row, col):  # entry [r, c] of block (row, col) is products[col % 3, c, row, r]
        return jnp.swapaxes(products[col % 3, :, row, :], -1, -2)

    return blocks(i[1:], i[:-1]), blocks(i, i), blocks(i[:-1], i[1:])


def block_matvec(blocks: BlockTridiagonal, x: jax.Array) -> jax.Array:
    """``A x`` for ``x`` of shape ``(n, b)`` or ``(n, b, k)``.

    A complex ``x`` (the damped refinement's vectors) is multiplied as elementwise products and sums
    (`_product`), several times faster than XLA:CPU's complex dot of these batched 3 x 3 blocks
    (benchmarks/DECISIONS.md#xla-cpu-layout); for a real ``x`` the dot is the faster one."""
    lower, diag, upper = blocks
    if jnp.iscomplexobj(x):
        column = x.ndim == 2

        def times(a, v):
            y = _product(a, v[..., None] if column else v)
            return y[..., 0] if column else y
    else:
        def times(a, v):
            return jnp.einsum("nij,nj...->ni...", a, v)
    y = times(diag, x)
    y = y.at[1:].add(times(lower, x[:-1]))
    return y.at[:-1].add(times(upper, x[1:]))


def _lu3(matrix: jax.Array):
    """LU of ``(..., 3, 3)`` matrices without pivoting, in closed form (Doolittle: unit lower L): elementwise
    arithmetic that vectorises over a batch far better than batched LAPACK calls on 3 x 3 matrices.  For a
    symmetric (or complex-symmetric) matrix it is LDL^T; it is backward stable for the positive definite
    pivots of a tensioned chain (whose condition numbers reach ~1e7: axial EA/l against transverse T/l)
    and for the Newton matrices of an implicit integrator, which the mass matrix dominates.
    Returns (l10, l20, l21, u) with u the 6 entries (u00, u01, u02, u11, u12, u22)."""
    a = matrix
    u00, u01, u02 = a[..., 0, 0], a[..., 0, 1], a[..., 0, 2]
    l10 = a[..., 1, 0] / u00
    l20 = a[..., 2, 0] / u00
    u11 = a[..., 1, 1] - l10 * u01
    u12 = a[..., 1, 2] - l10 * u02
    l21 = (a[..., 2, 1] - l20 * u01) / u11
    u22 = a[..., 2, 2] - l20 * u02 - l21 * u12
    return l10, l20, l21, (u00, u01, u02, u11, u12, u22)


def _lu3_solve(factor, rhs: jax.Array) -> jax.Array:
    """Solve with the `_lu3` factors for ``rhs (..., 3, k)``."""
    l10, l20, l21, u = factor
    l10, l20, l21 = l10[..., None], l20[..., None], l21[..., None]
    u00, u01, u02, u11, u12, u22 = (x[..., None] for x in u)
    y0 = rhs[..., 0, :]
    y1 = rhs[..., 1, :] - l10 * y0
    y2 = rhs[..., 2, :] - l20 * y0 - l21 * y1
    x2 = y2 / u22
    x1 = (y1 - u12 * x2) / u11
    x0 = (y0 - u01 * x1 - u02 * x2) / u00
    return jnp.stack([x0, x1, x2], axis=-2)


def _product(a: jax.Array, x: jax.Array) -> jax.Array:
    """``a @ x`` for small blocks ``a (..., b, c)`` and ``x (..., c, k)`` written as products and a sum:
    XLA:CPU fuses them, where a matrix product of blocks wider than 3 inside a scan is a call per product
    (the 6-wide block solve of the 3-D time response; benchmarks/DECISIONS.md#xla-cpu-layout)."""
    return jnp.sum(a[..., :, :, None] * x[..., None, :, :], axis=-2)


def _pivot_factor(matrix: jax.Array):
    """Factors of one pivot block (or a stack of them): the closed-form `_lu3` for 3 x 3 blocks; for any
    other width the inverse, from LAPACK's partially pivoted LU, so that solves are `_product` s."""
    if matrix.shape[-1] == 3:
        return _lu3(matrix)
    return sequential.inv(matrix)


def _pivot_solve(factor, rhs: jax.Array) -> jax.Array:
    """Solve with `_pivot_factor`'s factors for ``rhs (..., b, k)``."""
    if isinstance(factor, tuple):
        return _lu3_solve(factor, rhs)
    return _product(factor, rhs)


#: From this many blocks on, `factor_block_tridiagonal` eliminates from both ends (twisted); below, from
#: the top alone.  Halving the scans pays where a scan step's kernel launches dominate (one chain, large
#: n); in a batch of small chains the steps are work, and the halves' folding costs more than it saves
#: (benchmarks/DECISIONS.md#twisted-scans).
TWIST_MIN_BLOCKS = 200


def _fold(top: jax.Array, bottom: jax.Array) -> jax.Array:
    """Stack the chain's top half ``(m, ...)`` and its bottom half ``(p, ...)``, given in reverse order
    (``p = m`` or ``m - 1``), as ``(m, 2, ...)``; an odd chain's bottom half starts with one zero entry."""
    if bottom.shape[0] < top.shape[0]:
        bottom = jnp.concatenate([jnp.zeros_like(top[:1]), bottom], axis=0)
    return jnp.stack([top, bottom], axis=1)


def factor_block_tridiagonal(blocks: BlockTridiagonal):
    """Block LU without pivoting between blocks; from `TWIST_MIN_BLOCKS` blocks on *twisted*: eliminated
    from both ends at once towards the middle, so that every sequential scan of `factor_block_tridiagonal`
    and `solve_factored` has ceil(n / 2) steps, each on the two halves side by side.  On XLA:CPU a scan
    step costs a few kernel launches whatever its width, and these scans are most of the large-n modes'
    and equilibria's time (benchmarks/DECISIONS.md#twisted-scans).  Exact for any block-tridiagonal matrix whose pivots
    (from both ends) and middle Schur complement are nonsingular; stable for the positive definite K of a
    tensioned chain, for Q(lambda) = lambda^2 M + lambda C + K near its low poles, which K dominates, and
    for the Newton matrices of `GeneralisedAlpha`, which M dominates.  Blocks of 3 use the closed-form
    `_lu3`, other widths (the 3-D chain's 6) the inverse of each pivot block (`_pivot_factor`).  (An
    explicit inverse of the 3 x 3 pivots too would save kernels, but it solves the chain's K, whose pivots
    mix axial EA/l with transverse T/l, three orders of magnitude less accurately, and the modes' subspace
    iteration then stalls above its tolerance: benchmarks/DECISIONS.md#twisted-scans.)

    Returns ``(lower, pivot factors, gains, middle, coupling)``: one-sided, the first three ``(n, 1, ...)``
    (with pivot inverses, ``lower`` premultiplied by them: ``P_i^-1 L_i``) and the last two None;
    twisted, the first three ``(m, 2, ...)``, the halves side by side (the bottom half reversed, so that
    its recurrence reads like the top one, with the roles of the lower and upper blocks swapped; m =
    ceil(n / 2)), ``middle`` the factors of the Schur complement of row m (the bottom half's last) and
    ``coupling (b, b)`` its block in column m - 1.
    """
    lower, diag, upper = blocks
    n, b, _ = diag.shape
    m = (n + 1) // 2
    twisted = n >= TWIST_MIN_BLOCKS
    zero = jnp.zeros((1, b, b), dtype=diag.dtype)
    if not twisted:  # one-sided: the whole chain as the top "half"
        low, d, up = (a[:, None] for a in (jnp.concatenate([zero, lower]), diag, jnp.concatenate([upper, zero])))
    else:  # top half: rows 0 .. m-1; bottom half reversed: rows n-1 .. m, its "lower" the upper blocks
        low = _fold(jnp.concatenate([zero, lower[:m - 1]]), jnp.concatenate([zero, upper[m:][::-1]]))
        up = _fold(jnp.concatenate([upper, zero])[:m], lower[m - 1:][::-1])
        eye = jnp.eye(b, dtype=diag.dtype)[None]
        bottom_diag = diag[m:][::-1] if n - m == m else jnp.concatenate([eye, diag[m:][::-1]])  # odd: I first
        d = _fold(diag[:m], bottom_diag)

    def forward(carry, inputs):  # the carry keeps the last pivot too where the middle row needs it
        prev_gain, _ = carry
        low_i, d_i, up_i = inputs
        pivot = d_i - _product(low_i, prev_gain)
        factor = _pivot_factor(pivot)
        gain = _pivot_solve(factor, up_i)
        return (gain, pivot if twisted else None), (factor, gain)

    zeros = jnp.zeros(d.shape[1:], dtype=diag.dtype)
    init = (zeros, zeros if twisted else None)
    (last_gain, last_pivot), (pivots, gains) = jax.lax.scan(forward, init, (low, d, up))
    if not twisted:
        if _premultiplies_lower(pivots, one_sided=True):
            low = _product(pivots, low)
        return low, pivots, gains, None, None
    # the middle row m, whose lower block couples it to row m - 1, the top half's last: its Schur
    # complement S = Q_m - L_m P_{m-1}^{-1} U_{m-1} (the twist of a symmetrically permuted LU: as stable)
    coupling = up[-1, 1]
    middle = _pivot_factor(last_pivot[1] - _product(coupling, last_gain[0]))
    return low, pivots, gains, middle, coupling


def _premultiplies_lower(pivots, one_sided: bool) -> bool:
    """Whether `factor_block_tridiagonal` stores the lower blocks premultiplied by the pivots, ``P_i^-1 L_i``
    (and `solve_factored` reads them so): on the one-sided path with pivot inverses (blocks wider than 3;
    the 3x3 closed-form LU keeps its pivots as tuples of factors)."""
    return one_sided and not isinstance(pivots, tuple)


def solve_factored(factors, rhs: jax.Array) -> jax.Array:
    """Solve ``A x = rhs`` with the factors of `factor_block_tridiagonal`; ``rhs (n, b)`` or ``(n, b, k)``."""
    low, pivots, gains, middle, coupling = factors
    vector = rhs.ndim == 2
    r = (rhs[..., None] if vector else rhs).astype(gains.dtype)
    n, m = r.shape[0], gains.shape[0]
    folded = r[:, None] if middle is None else _fold(r[:m], r[m:][::-1])

    def forward(carry, inputs):  # the carry keeps the last reduced right-hand side for the middle row
        prev_y, _ = carry
        low_i, pivot, ri = inputs
        reduced = ri - _product(low_i, prev_y)
        y = _pivot_solve(pivot, reduced)
        return (y, None if middle is None else reduced), y

    zero = jnp.zeros_like(folded[0])
    if _premultiplies_lower(pivots, one_sided=middle is None):
        # the lower blocks premultiplied by the pivot inverses P_i^-1: y_i = P_i^-1 r_i - (P_i^-1 L_i) y_{i-1},
        # the first term for all rows at once, so that each scan step reads two blocks fewer.  That brings
        # the 6-wide scan under XLA:CPU's small-loop threshold (1 kB read per step,
        # `xla_cpu_small_while_loop_byte_threshold`), which runs a loop as one kernel instead of ~5 per
        # step (benchmarks/DECISIONS.md#xla-cpu-layout).
        def recurrence(prev_y, inputs):
            gain_i, z_i = inputs
            y = z_i - _product(gain_i, prev_y)
            return y, y

        _, y = jax.lax.scan(recurrence, zero, (low, _product(pivots, folded)))
    else:
        (last, reduced), y = jax.lax.scan(forward, (zero, None if middle is None else zero), (low, pivots, folded))
    if middle is None:
        start = zero
    else:  # x_m from its Schur complement, x_{m-1} = y_{m-1} - G_{m-1} x_m
        x_bottom = _pivot_solve(middle, reduced[1] - _product(coupling, last[0]))
        # each half's back substitution starts from the other half's middle row: x_m above, x_{m-1} below
        start = jnp.stack([x_bottom, last[0] - _product(gains[-1, 0], x_bottom)])

    def backward(x_next, inputs):
        gain, yi = inputs
        x = yi - _product(gain, x_next)
        return x, x

    _, x = jax.lax.scan(backward, start, (gains, y), reverse=True)
    x = x[:, 0] if middle is None else jnp.concatenate([x[:, 0], x[::-1, 1][:n - m]], axis=0)
    return x[..., 0] if vector else x


def solve_block_tridiagonal(blocks: BlockTridiagonal, rhs: jax.Array) -> jax.Array:
    """Solve ``A x = rhs`` for block-tridiagonal ``A``; ``rhs (n b,)`` flat."""
    n, b, _ = blocks[1].shape
    return solve_factored(factor_block_tridiagonal(blocks), rhs.reshape(n, b)).reshape(n * b)


def _transpose_blocks(blocks: BlockTridiagonal) -> BlockTridiagonal:
    lower, diag, upper = blocks
    t = lambda a: jnp.swapaxes(a, -1, -2)  # noqa: E731
    return t(upper), t(diag), t(lower)


class ChainSolver(lx.AbstractLinearSolver):
    """lineax solver for the Jacobian of the chain's equilibrium equations, in O(n).

    The operator acts either on ``q (size, b)`` (block tridiagonal, b coordinates per segment) or on
    ``(q, s)`` with a few extra unknowns ``s`` (any small shape, ``m`` entries: the end stretch of the
    equilibrium, a scalar; the support nodes' translations of a time response, ``(2, k)``):
    ``[[K, col], [row^T, corner]]`` with K block tridiagonal and full border columns ``col (size, b, m)``
    and rows ``row (size, b, m)``.  `init` probes K with 3 b operator products, takes ``col`` and
    ``corner (m, m)`` from m more and ``row`` from m transposed products, and factors K; `compute` solves
    by the Schur complement of the border (an ``m x m`` system).
    """

    def init(self, operator, options: dict[str, Any]):
        del options
        structure = operator.in_structure()
        bordered = isinstance(structure, tuple)
        q_struct = structure[0] if bordered else structure
        size, dtype, width = q_struct.shape[0], q_struct.dtype, q_struct.shape[1]
        if bordered:
            s_shape = structure[1].shape
            zero_q = jnp.zeros(q_struct.shape, dtype)
            blocks = probe_block_tridiagonal(lambda v: operator.mv((v, jnp.zeros(s_shape, dtype)))[0], size, dtype,
                                             width)
            if s_shape == ():  # one unknown (the equilibrium's stretch): one product each way, no batch axis
                col, corner = operator.mv((zero_q, jnp.ones((), dtype)))
                row = operator.transpose().mv((zero_q, jnp.ones((), dtype)))[0]
                border = (col, row, corner)
            else:
                m = math.prod(s_shape)
                units = jnp.eye(m, dtype=dtype).reshape((m, *s_shape))
                col, corner = jax.vmap(lambda e: operator.mv((zero_q, e)))(units)  # (m, size, b), (m, *s_shape)
                row = jax.vmap(lambda e: operator.transpose().mv((zero_q, e))[0])(units)
                border = (jnp.moveaxis(col, 0, -1), jnp.moveaxis(row, 0, -1), corner.reshape(m, m).T)
        else:
            blocks = probe_block_tridiagonal(operator.mv, size, dtype, width)
            border = None
        return blocks, factor_block_tridiagonal(blocks), border

    def compute(self, state, vector, options: dict[str, Any]):
        del options
        _, factors, border = state
        if border is None:
            return solve_factored(factors, vector), lx.RESULTS.successful, {}
        col, row, corner = border  # (size, b[, m]) each, corner () or (m, m)
        r_q, r_s = vector
        if corner.ndim == 0:  # one unknown: a division, not a LAPACK call inside a batch
            both = solve_factored(factors, jnp.stack([r_q, col], axis=-1))
            x_r, x_col = both[..., 0], both[..., 1]
            s = (r_s - jnp.sum(row * x_r)) / (corner - jnp.sum(row * x_col))
            return (x_r - x_col * s, s), lx.RESULTS.successful, {}
        both = solve_factored(factors, jnp.concatenate([r_q[..., None], col], axis=-1))
        x_r, x_col = both[..., 0], both[..., 1:]
        schur = corner - jnp.einsum("nbi,nbj->ij", row, x_col)
        s = sequential.solve(schur, jnp.ravel(r_s) - jnp.einsum("nbi,nb->i", row, x_r))
        return (x_r - x_col @ s, s.reshape(jnp.shape(r_s))), lx.RESULTS.successful, {}

    def transpose(self, state, options: dict[str, Any]):
        blocks, _, border = state
        blocks_t = _transpose_blocks(blocks)
        border_t = None if border is None else (border[1], border[0], border[2].T)
        return (blocks_t, factor_block_tridiagonal(blocks_t), border_t), options

    def conj(self, state, options: dict[str, Any]):
        blocks, _, border = state
        blocks_c = tuple(jnp.conj(b) for b in blocks)
        border_c = None if border is None else tuple(jnp.conj(b) for b in border)
        return (blocks_c, factor_block_tridiagonal(blocks_c), border_c), options

    def assume_full_rank(self):
        return True
