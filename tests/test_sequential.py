"""jaxcable.solvers.sequential: dense LAPACK calls one matrix at a time under vmap (issue 44's deadlock).

The deadlock needs a LAPACK kernel given a *batch* of matrices (jaxlib splits it over XLA's thread pool
and blocks); a kernel given one matrix cannot deadlock.  So the regression guard is structural: every
LAPACK call in the lowered batched programs of jaxcable, and in their gradients, has
``num_batch_dims = "0"``.  The control case (jax's own functions under vmap) shows that the check sees a
batched call when there is one.  Values: outside a batch each function is the jax function bit for
bit; under vmap and in derivatives it agrees with jax to round-off.
"""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcable as jc
from jaxcable.solvers import sequential

RNG = np.random.default_rng(44)
STACK = jnp.asarray(RNG.normal(size=(4, 7, 7)))
SPD = jnp.einsum("bij,bkj->bik", STACK, STACK) + 7.0 * jnp.eye(7)
RHS = jnp.asarray(RNG.normal(size=(4, 7, 3)))


def lapack_calls(fn, *args) -> tuple[int, list[str]]:
    """How many LAPACK custom calls ``jit(fn)(*args)``'s StableHLO makes, and the names of those that take
    a batch of matrices."""
    text = jax.jit(fn).lower(*args).as_text()
    calls = [line for line in text.splitlines() if "custom_call @lapack_" in line]
    assert all("num_batch_dims" in line for line in calls), "jaxlib's LAPACK calls no longer name their batch"
    return len(calls), [re.search(r"@(\w+)", line).group(1) for line in calls
                        if re.search(r'num_batch_dims = "(\d+)"', line).group(1) != "0"]


def batched_lapack_calls(fn, *args) -> list[str]:
    """The LAPACK custom calls of ``jit(fn)(*args)`` that take a batch of matrices."""
    return lapack_calls(fn, *args)[1]


def expm_loss(fn):
    return lambda a: jnp.sum(jnp.sin(fn(0.3 * a)))


CASES = {  # name: (sequential function, jax's, a stack of arguments (4, ...))
    "qr": (sequential.qr, lambda a: tuple(jnp.linalg.qr(a)), (STACK,)),
    "eigh": (sequential.eigh, lambda a: tuple(jnp.linalg.eigh(a)), (SPD,)),
    "solve": (sequential.solve, jnp.linalg.solve, (STACK, RHS)),
    "inv": (sequential.inv, jnp.linalg.inv, (STACK,)),
    "expm": (sequential.expm, jax.scipy.linalg.expm, (STACK,)),
    "cholesky": (sequential.cholesky, jnp.linalg.cholesky, (SPD,)),
    "solve_triangular": (lambda a, b: sequential.solve_triangular(a, b, lower=True),
                         lambda a, b: jax.scipy.linalg.solve_triangular(a, b, lower=True), (SPD, RHS)),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_one_matrix_is_the_jax_call_bit_for_bit(name):
    ours, theirs, stacked = CASES[name]
    one = tuple(a[0] for a in stacked)
    for mine, reference in zip(jax.tree.leaves(ours(*one)), jax.tree.leaves(theirs(*one)), strict=True):
        assert np.array_equal(np.asarray(mine), np.asarray(reference)), name


@pytest.mark.parametrize("name", sorted(CASES))
def test_under_vmap_no_lapack_call_is_batched_and_values_agree(name):
    ours, theirs, stacked = CASES[name]
    assert batched_lapack_calls(jax.vmap(theirs), *stacked), "control: jax's own call is batched"
    count, batched = lapack_calls(jax.vmap(ours), *stacked)
    assert batched == []
    assert count > 0  # the loop still calls LAPACK, once per matrix
    mine, reference = jax.vmap(ours)(*stacked), jax.vmap(theirs)(*stacked)
    if name == "qr":  # QR factors and eigenvectors are unique up to signs: compare what is unique
        np.testing.assert_allclose(mine[0] @ mine[1], STACK, atol=1e-12)
        np.testing.assert_allclose(jnp.abs(mine[1]), jnp.abs(reference[1]), atol=1e-12)
    elif name == "eigh":
        values, vectors = mine
        np.testing.assert_allclose(values, reference[0], rtol=1e-13)
        np.testing.assert_allclose(vectors @ (values[..., None] * jnp.swapaxes(vectors, -1, -2)), SPD, atol=1e-11)
    else:
        np.testing.assert_allclose(mine, reference, rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(reference))))


def test_expm_derivatives_in_both_modes_under_vmap_make_no_batched_lapack_call():
    """Reverse and forward mode of the matrix exponential under vmap (a fit of damping to a batch of
    records differentiates the linearised response's propagators): jax's own rule solves a batch (the
    control); sequential.expm's solves one matrix at a time, and its gradient is jax's to 1e-13."""
    grad_ours, grad_theirs = jax.grad(expm_loss(sequential.expm)), jax.grad(expm_loss(jax.scipy.linalg.expm))
    assert batched_lapack_calls(jax.vmap(grad_theirs), STACK)
    assert batched_lapack_calls(jax.vmap(grad_ours), STACK) == []
    reference = jax.vmap(grad_theirs)(STACK)
    np.testing.assert_allclose(jax.vmap(grad_ours)(STACK), reference, rtol=0, atol=1e-13 * np.max(np.abs(reference)))
    tangent = jnp.asarray(RNG.normal(size=STACK.shape))
    forward = jax.vmap(lambda a, e: jax.jvp(sequential.expm, (a,), (e,)))
    assert batched_lapack_calls(forward, STACK, tangent) == []
    _, ours = forward(STACK, tangent)
    _, theirs = jax.vmap(lambda a, e: jax.jvp(jax.scipy.linalg.expm, (a,), (e,)))(STACK, tangent)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-13 * np.max(np.abs(theirs)))
    step = 1e-6  # and against a central difference of the exponential itself
    fd = (sequential.expm(STACK[0] + step * tangent[0]) - sequential.expm(STACK[0] - step * tangent[0])) / (2 * step)
    np.testing.assert_allclose(ours[0], fd, rtol=0, atol=1e-7 * np.max(np.abs(fd)))


def test_expm_needing_more_squarings_than_allowed_is_nan_as_jax():
    big = -1e5 * SPD[0]  # a norm of ~1e7 needs 21 squarings; its exponential is finite (~0)
    assert np.all(np.isnan(np.asarray(sequential.expm(big))))
    assert np.all(np.isnan(np.asarray(jax.scipy.linalg.expm(big))))
    assert np.array_equal(np.asarray(sequential.expm(big, 64)),
                          np.asarray(jax.scipy.linalg.expm(big, max_squarings=64)))
    assert np.all(np.isfinite(np.asarray(sequential.expm(big, 64))))


def test_the_batched_programs_of_jaxcable_make_no_batched_lapack_call():
    """The programs that hung (issue 44): a 3-D sweep with mixed segment counts and the subspace searches,
    its gradient (the 3-D calibration's), and the linearised 3-D response sweep; none hands LAPACK a
    batch.  Lowered only, not compiled."""
    cable = jc.Cable(right_support_z_stiffness_n_m=2e4)
    tensions, counts = jnp.asarray([350.0, 91.4, 350.0, 91.4]), jnp.asarray([60, 60, 64, 64], dtype=jnp.int32)
    problem = jc.SpatialProblem(64, 3, 1, method="subspace")

    def sweep(c, t, n):
        return jc.vmap_configurations(problem, c, t, n, (None,) * len(jax.tree.leaves(c)))

    assert batched_lapack_calls(sweep, cable, tensions, counts) == []

    def fitted(ea):
        c = jc.Cable(right_support_z_stiffness_n_m=2e4, axial_stiffness_n=ea)
        out = jc.vmap_configurations(jc.SpatialProblem(12, 3, 0), c, tensions, 12, (None,) * len(jax.tree.leaves(c)))
        return jnp.sum(out.in_plane.frequency_hz) + jnp.sum(out.out_of_plane.frequency_hz)

    assert batched_lapack_calls(jax.grad(fitted), jnp.float64(1.6e6)) == []
    damped = jc.Cable(bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47)
    response = jc.response_problem(damped, jc.hammer(damped, 12, segment=5, peak_n=0.1, direction="oblique"), 12,
                                   jc.Rig(duration_s=0.2, sensor_directions=("vertical", "horizontal")),
                                   solver=jc.LinearResponse(), chain=jc.SpatialChain())

    def responses(c, t, n):
        return jc.vmap_configurations(response, c, t, n, (None,) * len(jax.tree.leaves(c)))

    assert batched_lapack_calls(responses, damped, tensions[:3], jnp.full(3, 12, dtype=jnp.int32)) == []
