"""Block-tridiagonal algebra against dense numpy: probing recovers every block, the block LU solves
non-symmetric and complex systems, and `ChainSolver` (plain and bordered) solves through lineax."""

import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import pytest

import jaxcable as jc
from jaxcable.solvers.blocks import (
    ChainSolver,
    assemble_block_tridiagonal,
    block_matvec,
    block_tridiagonal,
    factor_block_tridiagonal,
    probe_block_tridiagonal,
    solve_block_tridiagonal,
    solve_factored,
)
from jaxcable.solvers.modal import linearise


def _random_blocks(n, rng, dtype=float, symmetric=False, b=3):
    """A diagonally dominant block-tridiagonal matrix of n blocks of b (dense numpy)."""
    dense = np.zeros((b * n, b * n), dtype)
    for i in range(n):
        for j in range(max(0, i - 1), min(n, i + 2)):
            block = rng.normal(size=(b, b))
            if np.issubdtype(dtype, np.complexfloating):
                block = block + 1j * rng.normal(size=(b, b))
            dense[b * i : b * i + b, b * j : b * j + b] = block
    if symmetric:
        dense = dense + dense.T
    return dense + 4.0 * b * np.eye(b * n)


@pytest.mark.parametrize("n", [1, 2, 7, 200, 201])
@pytest.mark.parametrize("dtype", [float, complex])
def test_block_lu_solves_non_symmetric_systems(dtype, n):
    """Solutions of a non-symmetric (and a complex) block-tridiagonal system equal numpy's dense solve
    to 1e-12 relative, for one right-hand side and for several: the shortest chains, and from
    `TWIST_MIN_BLOCKS` on, where the elimination runs from both ends, an even and an odd one."""
    assert jc.solvers.blocks.TWIST_MIN_BLOCKS in (200, 201)  # so that both sides of it are tested here
    rng = np.random.default_rng(n)
    dense = _random_blocks(n, rng, dtype)
    rhs = rng.normal(size=(3 * n,)) + (1j * rng.normal(size=(3 * n,)) if dtype is complex else 0)
    blocks = block_tridiagonal(jnp.asarray(dense))
    x = np.asarray(solve_block_tridiagonal(blocks, jnp.asarray(rhs)))
    exact = np.linalg.solve(dense, rhs)
    assert np.max(np.abs(x - exact)) < 1e-12 * np.max(np.abs(exact))
    many = rng.normal(size=(n, 3, 4))
    xs = np.asarray(solve_factored(factor_block_tridiagonal(blocks), jnp.asarray(many)))
    exact_many = np.linalg.solve(dense, many.reshape(3 * n, 4)).reshape(n, 3, 4)
    assert np.max(np.abs(xs - exact_many)) < 1e-12 * np.max(np.abs(exact_many))


def test_probing_recovers_every_block():
    """9 products of a block-tridiagonal map give its blocks exactly; assembling them gives the matrix."""
    rng = np.random.default_rng(1)
    n = 8
    dense = jnp.asarray(_random_blocks(n, rng))
    probed = probe_block_tridiagonal(lambda v: (dense @ v.reshape(-1)).reshape(n, 3), n)
    assert np.array_equal(np.asarray(assemble_block_tridiagonal(probed)), np.asarray(dense))
    x = rng.normal(size=(n, 3))
    assert np.allclose(np.asarray(block_matvec(probed, jnp.asarray(x))).reshape(-1),
                       np.asarray(dense) @ x.reshape(-1), rtol=1e-14, atol=1e-13)


@pytest.mark.parametrize("n", [1, 2, 9])
def test_block_products_equal_the_dense_ones_for_real_and_complex_vectors(n):
    """`block_matvec` (a dot for real vectors, elementwise sums for complex ones) equals the dense
    product to 1e-14, for one vector and for several columns, real and complex blocks."""
    rng = np.random.default_rng(10 + n)
    for dtype in (float, complex):
        dense = _random_blocks(n, rng, dtype)
        blocks = block_tridiagonal(jnp.asarray(dense))
        for x in (rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) + 1j * rng.normal(size=(n, 3)),
                  rng.normal(size=(n, 3, 4)) + 1j * rng.normal(size=(n, 3, 4))):
            got = np.asarray(block_matvec(blocks, jnp.asarray(x))).reshape(3 * n, -1)
            exact = dense @ x.reshape(3 * n, -1)
            assert np.max(np.abs(got - exact)) < 1e-14 * np.max(np.abs(exact)), (dtype, x.shape)


def test_six_wide_blocks_probe_and_solve():
    """The 3-D chain's blocks of 6: 18 products recover every block exactly, and `ChainSolver` (each 6 x 6
    pivot inverted, the solves written as products and sums) solves a non-symmetric system to 1e-12 of the
    dense solve."""
    rng = np.random.default_rng(3)
    n, b = 7, 6
    dense = jnp.asarray(_random_blocks(n, rng, b=b))
    matvec = lambda v: (dense @ v.reshape(-1)).reshape(n, b)  # noqa: E731
    probed = probe_block_tridiagonal(matvec, n, block=b)
    assert np.array_equal(np.asarray(assemble_block_tridiagonal(probed)), np.asarray(dense))
    rhs = jnp.asarray(rng.normal(size=(n, b)))
    operator = lx.FunctionLinearOperator(matvec, jax.ShapeDtypeStruct((n, b), jnp.float64))
    x = np.asarray(lx.linear_solve(operator, rhs, ChainSolver()).value).reshape(-1)
    exact = np.linalg.solve(np.asarray(dense), np.asarray(rhs).reshape(-1))
    assert np.max(np.abs(x - exact)) < 1e-12 * np.max(np.abs(exact))


@pytest.mark.parametrize("dtype", [float, complex])
def test_six_wide_solves_complex_and_stiff_systems(dtype):
    """6-wide blocks, several right-hand sides: a complex system to 1e-12 of numpy's dense solve, and a
    symmetric one whose coordinates are scaled 1e-3.5 .. 1e3.5 within each block (condition ~1e14, the
    3-D chain's mix of axial, shear and twist stiffnesses exaggerated) to 1e-10: the explicit pivot
    inverses must not lose what a pivoted LU keeps (5e-13 measured with either)."""
    rng = np.random.default_rng(4)
    n, b = 9, 6
    dense = _random_blocks(n, rng, dtype, b=b)
    if dtype is float:
        scale = np.tile(10.0 ** np.linspace(-3.5, 3.5, b), n)
        dense = scale[:, None] * (dense + dense.T) * scale[None, :]
        assert np.linalg.cond(dense) > 1e13
    rhs = rng.normal(size=(n, b, 3)) + (1j * rng.normal(size=(n, b, 3)) if dtype is complex else 0)
    blocks = block_tridiagonal(jnp.asarray(dense), block=b)
    x = np.asarray(solve_factored(factor_block_tridiagonal(blocks), jnp.asarray(rhs)))
    exact = np.linalg.solve(dense, rhs.reshape(b * n, 3)).reshape(n, b, 3)
    tolerance = 1e-12 if dtype is complex else 1e-10
    assert np.max(np.abs(x - exact)) < tolerance * np.max(np.abs(exact))


@pytest.mark.parametrize("bordered", [False, True])
def test_chain_solver_through_lineax(bordered):
    """`ChainSolver` as a lineax solver: for a block-tridiagonal operator, and for one bordered by a full
    row and column (the equilibrium's stretch unknown), the solution equals the dense solve to 1e-11."""
    rng = np.random.default_rng(2)
    n = 6
    k = _random_blocks(n, rng)
    if bordered:
        col, row, corner = rng.normal(size=3 * n), rng.normal(size=3 * n), 5.0
        dense = np.block([[k, col[:, None]], [row[None, :], np.array([[corner]])]])

        def mv(x):
            q, s = x
            flat_q = q.reshape(-1)
            top = (jnp.asarray(k) @ flat_q + jnp.asarray(col) * s).reshape(n, 3)
            return top, jnp.asarray(row) @ flat_q + corner * s

        structure = (jax.ShapeDtypeStruct((n, 3), jnp.float64), jax.ShapeDtypeStruct((), jnp.float64))
        rhs = (jnp.asarray(rng.normal(size=(n, 3))), jnp.asarray(1.5))
        flat_rhs = np.concatenate([np.asarray(rhs[0]).reshape(-1), [1.5]])
    else:
        dense = k

        def mv(x):
            return (jnp.asarray(k) @ x.reshape(-1)).reshape(n, 3)

        structure = jax.ShapeDtypeStruct((n, 3), jnp.float64)
        rhs = jnp.asarray(rng.normal(size=(n, 3)))
        flat_rhs = np.asarray(rhs).reshape(-1)
    operator = lx.FunctionLinearOperator(mv, structure)
    solution = lx.linear_solve(operator, rhs, ChainSolver())
    value = solution.value
    if bordered:
        flat = np.concatenate([np.asarray(value[0]).reshape(-1), [float(value[1])]])
    else:
        flat = np.asarray(value).reshape(-1)
    exact = np.linalg.solve(dense, flat_rhs)
    assert np.max(np.abs(flat - exact)) < 1e-11 * np.max(np.abs(exact))


def test_the_block_lu_solves_a_tensioned_chain_stiffness_to_near_its_condition():
    """The paper cable's K at 350 N (n = 30, condition ~3e6: axial EA/l against transverse T/l in one
    pivot) is solved to 1e-9 of numpy's dense solve; LU of each 3 x 3 pivot gives ~2e-11, an explicit
    pivot inverse ~1e-8, which stalls the modes' subspace iteration above its tolerance."""
    cable = jc.read_cable_file("paper").cable
    disc = jc.discretise(30)
    eq = jc.solve_equilibrium(cable, 350.0, 30)
    blocks = jax.jit(lambda c, e: linearise(c, e, disc).stiffness_blocks)(cable, eq)
    dense = np.asarray(assemble_block_tridiagonal(blocks))
    rhs = np.random.default_rng(3).normal(size=(30, 3, 4))
    x = np.asarray(solve_factored(factor_block_tridiagonal(blocks), jnp.asarray(rhs)))
    exact = np.linalg.solve(dense, rhs.reshape(90, 4)).reshape(30, 3, 4)
    assert np.max(np.abs(x - exact)) < 1e-9 * np.max(np.abs(exact))
