"""Linearisation at an equilibrium and modal analysis.

M is the constant mass matrix, K the Hessian of the potential energy and C the Hessian of the dissipation
function with respect to the velocities — all by autodiff of the functions in `model`, never by hand.

Undamped modes solve K phi = omega^2 M phi (symmetric, via M^-1/2 K M^-1/2).  Damped modes are the roots
of the quadratic eigenproblem Q(lambda) v = (lambda^2 M + lambda C + K) v = 0 with non-proportional C;
each requested mode is refined from its undamped pair by Newton's method on (v, lambda) with block-
tridiagonal solves.  A final Newton correction with differentiable Q gives exact first derivatives of
lambda (the implicit-function formula).  `state_space_eigenvalues` is the dense reference.

Mode kinds: each mode is labelled from its kinetic energy (tangential translation -> axial), its
shear-spring energy (-> shear), and otherwise as an in-plane transverse cable mode, symmetric or
antisymmetric about midspan by the sign of the mirror correlation of its normal displacement.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..physics.cable import Cable
from ..physics.model import (
    Discretisation,
    dissipation,
    joint_deflections,
    kinetic_energy,
    mass_diagonal,
    potential_energy,
    segment_mask,
    spring_energies,
)
from ..physics.supports import support_masses
from . import sequential
from .blocks import (
    BlockTridiagonal,
    assemble_block_tridiagonal,
    block_matvec,
    factor_block_tridiagonal,
    probe_block_tridiagonal,
    solve_block_tridiagonal,
    solve_factored,
)
from .statics import Equilibrium, joint_positions
from .support_modes import NodeLinearisation, dense_pairs, node_linearisation

__all__ = [
    "joint_shapes",
    "Linearisation",
    "Modes",
    "linearise",
    "undamped_modes",
    "lowest_modes",
    "subspace_width",
    "modes",
    "state_space_eigenvalues",
    "transverse_shapes",
    "KIND_NAMES",
    "MODE_STATUS",
    "MODE_STATUS_NAMES",
    "SYMMETRIC",
    "ANTISYMMETRIC",
    "AXIAL",
    "SHEAR",
    "INERT",
]

SYMMETRIC, ANTISYMMETRIC, AXIAL, SHEAR, INERT = 0, 1, 2, 3, 4
KIND_NAMES = ("symmetric", "antisymmetric", "axial", "shear", "inert")
MODE_RESOLVED, MODE_NOT_FOUND, MODE_OVERDAMPED, MODE_NOT_CONVERGED, MODE_EQUILIBRIUM_FAILED = 0, 1, 2, 3, 4
MODE_STATUS_NAMES = ("resolved", "not_found", "overdamped", "not_converged", "equilibrium_failed")
#: Why a mode has no values, by `Modes.status` code.
MODE_STATUS = (
    "resolved",
    "no such mode: fewer transverse cable modes than asked for among the lowest computed pairs (the rest are "
    "axial, shear or unconverged pairs; bending or shear stiffness may dominate the tension)",
    "overdamped: the damping ratio is at least 1, the pole pair is real and the mode does not oscillate",
    "the damped pole did not converge (Newton on the quadratic eigenproblem from the undamped mode)",
    "the equilibrium did not converge",
)
_DAMPED_ITERATIONS = 30
# Stop the (v, lambda) Newton iteration when the estimated relative error of the pole it returns is below
# this.  That pole is the Rayleigh functional rho of the iterate v (v^T Q(rho) v = 0, the closing
# correction), whose error is second order in v's: with the residual r = Q(rho) v, in the undamped modes'
# coordinates |rho - lambda| ~ |sum_j r_j^2 / q_j| / |v^T Q'(rho) v| <= ||r||^2_{M^-1} / (min_j |q_j|
# |v^T Q' v|), q_j ~ omega_j^2 - omega^2, at least omega^2 g (2 - g) for a nearest neighbour at the
# relative gap g.  After one step that estimate is at its round-off floor (r's entries carry
# eps (|K| |v|)_i), below the relative round-off that lambda itself carries from the products that form
# rho (benchmarks/DECISIONS.md#modal-iterations).
_DAMPED_STOP_RTOL = 1e-12
_DAMPED_STALL_RTOL = 1e-7  # a refinement that ends with a larger error estimate is reported as not converged
_OVERDAMPED_RTOL = 1e-9  # a converged pole with |Im| below this fraction of |lambda| is real: overdamped
_SUBSPACE_ITERATIONS = 200
_SUBSPACE_STOP_RTOL = 1e-8
_SUBSPACE_VALID_RTOL = 1e-6


class Linearisation(eqx.Module):
    """M, C, K at an equilibrium, for coordinates flattened to length ``3 size``.

    mass: ``(3 size,)`` diagonal of M [kg, kg, kg m^2 per segment]; stiffness_blocks, damping_blocks: the
    block-tridiagonal K [N/m, N, N m ...] and C [N s/m, ...] as (lower, diagonal, upper) 3 x 3 blocks.
    ``stiffness`` and ``damping`` assemble the dense ``(3 size, 3 size)`` matrices.
    """

    mass: jax.Array
    stiffness_blocks: BlockTridiagonal
    damping_blocks: BlockTridiagonal

    @property
    def stiffness(self) -> jax.Array:
        return assemble_block_tridiagonal(self.stiffness_blocks)

    @property
    def damping(self) -> jax.Array:
        return assemble_block_tridiagonal(self.damping_blocks)


def linearise(cable: Cable, eq: Equilibrium, disc: Discretisation) -> Linearisation:
    """M, C, K about ``eq`` with both supports held (the stretch is fixed after pre-tensioning).

    K is the Hessian of `potential_energy` and C the Hessian of `dissipation` in the velocities, each
    recovered from 9 Hessian-vector products (`probe_block_tridiagonal`) since the chain makes them block
    tridiagonal.
    """
    q = eq.coordinates

    def stiffness_product(v):
        force = lambda qq: jax.grad(potential_energy)(qq, eq.stretch_m, cable, disc)  # noqa: E731
        return jax.jvp(force, (q,), (v,))[1]

    def damping_product(v):  # the dissipation function is quadratic in the velocities
        return jax.grad(dissipation, argnums=1)(q, v, eq.stretch_m, cable, disc)

    return Linearisation(
        mass_diagonal(cable, disc).reshape(-1),
        probe_block_tridiagonal(stiffness_product, disc.size),
        probe_block_tridiagonal(damping_product, disc.size),
    )


def undamped_modes(lin: Linearisation) -> tuple[jax.Array, jax.Array]:
    """All eigenpairs of K phi = omega^2 M phi (dense ``eigh``, the reference): ``omega^2 (3 size,)``
    ascending [rad^2/s^2] and mass-normalised shapes ``(3 size, 3 size)`` (columns; phi^T M phi = 1)."""
    scale = 1.0 / jnp.sqrt(lin.mass)
    reduced = scale[:, None] * lin.stiffness * scale[None, :]
    omega2, vectors = sequential.eigh(0.5 * (reduced + reduced.T))
    return omega2, scale[:, None] * vectors


def subspace_width(count: int, size: int) -> int:
    """Static number of Ritz vectors `lowest_modes` iterates to return ``count`` cable modes."""
    return min(2 * count + 2, 3 * size)


#: Weight of the hashed noise beside the taut string's shapes in `_start_block`: half the iterations of
#: noise alone (benchmarks/DECISIONS.md#modal-iterations)
_START_NOISE = 1e-2


def _start_block(size: int, width: int, real_dofs, transverse: int) -> jax.Array:
    """Start vectors ``(size, 3, width)``: column k holds the taut string's (k + 1)-th shape
    sin((k + 1) pi (i + 1/2) / n) in the coordinate ``transverse`` of each real segment i (while k + 1 <= n),
    which the lowest transverse modes nearly are, plus `_START_NOISE` times a hash of (segment, coordinate,
    column) on every real coordinate, so that no mode is missing from the block (the same for every padding
    size); unit vectors on inert coordinates for the columns beyond the real dimension, so the block always
    has full rank."""
    i, d, k = jnp.meshgrid(jnp.arange(size), jnp.arange(3), jnp.arange(width), indexing="ij")
    flat = 3 * i + d
    real = flat < real_dofs
    segments = real_dofs // 3
    # one sine per (segment, column), stacked into the transverse coordinate alone: XLA fuses the sines into
    # the block's elementwise kernel, and a broadcast over the coordinates would evaluate each three times
    # (sines were most of the block's cost at n = 2,000, benchmarks/DECISIONS.md#xla-cpu-layout)
    column = jnp.arange(width)[None, :]
    sines = jnp.sin((column + 1) * jnp.pi * (jnp.arange(size)[:, None] + 0.5) / segments)
    sines = jnp.where(column < segments, sines, 0.0)
    string = jnp.stack([sines if c == transverse else jnp.zeros_like(sines) for c in range(3)], axis=1)
    unit = flat == k  # column k >= real_dofs: the inert coordinate k
    return jnp.where(k < real_dofs, jnp.where(real, string + _START_NOISE * _hash_noise(i, d, k), 0.0),
                     unit.astype(jnp.float64))


def _hash_noise(i: jax.Array, d: jax.Array, k: jax.Array) -> jax.Array:
    """Uniform pseudo-random numbers in [-0.5, 0.5) from the integer indices (segment, coordinate, column)
    alone (a multiply-xorshift hash of 32-bit words): the same for every padding size and every run, and
    integer arithmetic, not sines."""
    h = jnp.zeros(i.shape, jnp.uint32)
    for index, odd in zip((i, d, k), (0x9E3779B1, 0x85EBCA77, 0xC2B2AE3D), strict=True):
        h = (h ^ index.astype(jnp.uint32)) * jnp.uint32(odd)
        h = h ^ (h >> 15)
    h = (h ^ (h >> 16)) * jnp.uint32(0x7FEB352D)
    h = h ^ (h >> 15)
    return h.astype(jnp.float64) / 2.0**32 - 0.5


def lowest_modes(lin: Linearisation, disc: Discretisation, count: int, sign_coordinate: int = 1):
    """The lowest eigenpairs by shift-invert subspace iteration with block-tridiagonal solves, O(n).

    Returns ``omega^2 (width,)`` ascending, mass-normalised shapes ``(3 size, width)`` and a bool mask of
    converged pairs, where ``width = subspace_width(count, size)``.  The lowest ``count + 2`` real pairs
    are iterated until their relative residual ||K phi - omega^2 M phi||_{M^-1} / omega^2 is below 1e-8
    or 100 times its round-off floor eps ||M^-1 K|| / omega^2 (K spans ~1e10 times the lowest omega^2),
    at most 200 iterations; a pair counts as converged below 1e-6 (or 1e4 times the floor), where
    omega^2 is already exact to round-off (its error is quadratic in the residual).  ``sign_coordinate``
    (of 3) is the transverse coordinate of every segment (y in the plane, z out of it): the iteration starts
    from the taut string's shapes in it (`_start_block`), and each shape's sign makes sum_i (i + 1) x_i > 0
    there, independent of padding.  Values carry exact first derivatives through the Rayleigh quotient
    of the converged (gradient-stopped) vectors; the shapes carry none.
    """
    size = disc.size
    width = subspace_width(count, size)
    mass = jax.lax.stop_gradient(lin.mass).reshape(size, 3)
    k_blocks = jax.lax.stop_gradient(lin.stiffness_blocks)
    factors = factor_block_tridiagonal(k_blocks)
    real_dofs = 3 * disc.segment_count
    inert_columns = jnp.maximum(width - real_dofs, 0)
    tracked = jnp.arange(width) < jnp.minimum(count + 2 + inert_columns, width)
    root_m = jnp.sqrt(mass)[..., None]

    def rayleigh_ritz(x):
        # one configuration at a time under vmap: batched LAPACK kernels can deadlock (`sequential`)
        basis, _ = sequential.qr((root_m * x).reshape(3 * size, width))  # M-orthonormal columns
        x = basis.reshape(size, 3, width) / root_m
        kx = block_matvec(k_blocks, x)
        omega2, coeffs = sequential.eigh(jnp.einsum("ndk,ndl->kl", x, kx))
        x, kx = x @ coeffs, kx @ coeffs
        residual = jnp.sqrt(jnp.sum((kx - omega2 * mass[..., None] * x) ** 2 / mass[..., None], axis=(0, 1)))
        return omega2, x, residual / jnp.maximum(jnp.abs(omega2), 1e-300)

    def body(carry):
        _, x, rel, _, it = carry
        # two shift-invert products per Rayleigh-Ritz step: the block stays well conditioned (the lowest
        # and highest Ritz values differ by < ~1e3) and each step costs one QR and one small eigh
        x = solve_factored(factors, mass[..., None] * solve_factored(factors, mass[..., None] * x))
        omega2, x, rel_new = rayleigh_ritz(x)
        return omega2, x, rel_new, rel, it + 1

    # round-off floor of the relative residual: eps ||M^-1 K|| / omega^2, ||M^-1 K|| ~ max_i K_ii / M_ii
    spread = jnp.finfo(jnp.float64).eps * jnp.max(jnp.diagonal(k_blocks[1], axis1=-2, axis2=-1) / mass)

    def cond(carry):
        omega2, _, rel, _, it = carry
        floor = spread / jnp.maximum(jnp.abs(omega2), 1e-300)
        unconverged = rel > jnp.maximum(_SUBSPACE_STOP_RTOL, 100.0 * floor)
        return jnp.any(tracked & unconverged) & (it < _SUBSPACE_ITERATIONS)

    omega2, x, rel = rayleigh_ritz(_start_block(size, width, real_dofs, sign_coordinate))
    omega2, x, rel, _, _ = jax.lax.while_loop(cond, body, (omega2, x, rel, jnp.full_like(rel, jnp.inf), 0))
    converged = rel <= jnp.maximum(_SUBSPACE_VALID_RTOL, 1e4 * spread / jnp.maximum(jnp.abs(omega2), 1e-300))
    # fix each sign so that sum_i (i + 1) y_i > 0: independent of padding, so padded runs match unpadded
    sign = jnp.sign(jnp.sum((jnp.arange(size) + 1.0)[:, None] * x[:, sign_coordinate, :], axis=0))
    shapes = jax.lax.stop_gradient((x * jnp.where(sign == 0, 1.0, sign)).reshape(3 * size, width))
    stiffness_shapes = block_matvec(lin.stiffness_blocks, shapes.reshape(size, 3, width)).reshape(3 * size, -1)
    rayleigh = jnp.sum(shapes * stiffness_shapes, axis=0) / jnp.sum(lin.mass[:, None] * shapes**2, axis=0)
    return rayleigh, shapes, converged


def _classify(shapes, omega2, eq: Equilibrium, cable: Cable, disc: Discretisation):
    """Kind code and mirror-symmetry index per mode for shapes ``(3 size, k)``."""
    size = disc.size
    real = segment_mask(disc)
    u = shapes.T.reshape(-1, size, 3)  # (k, size, 3)
    theta = eq.coordinates[:, 2]
    tangent = jnp.cos(theta) * u[..., 0] + jnp.sin(theta) * u[..., 1]
    normal = -jnp.sin(theta) * u[..., 0] + jnp.cos(theta) * u[..., 1]
    # kinetic energy of each mode's motion, and of its motion along the segment axes alone
    along = jnp.stack([jnp.cos(theta) * tangent, jnp.sin(theta) * tangent, jnp.zeros_like(tangent)], axis=-1)
    kinetic_tangent = jax.vmap(lambda mode: kinetic_energy(mode, cable, disc))(along)
    kinetic_total = jax.vmap(lambda mode: kinetic_energy(mode, cable, disc))(u)

    def shear_energy(mode):  # twice the shear-spring energy of the mode's joint deflections
        _, rate = jax.jvp(lambda qq: joint_deflections(qq, eq.stretch_m, cable, disc), (eq.coordinates,), (mode,))
        return 2.0 * spring_energies(rate, cable, disc)[1]

    shear_fraction = jax.vmap(shear_energy)(u) / jnp.maximum(omega2, 1e-300)
    mirror = jnp.clip(disc.segment_count - 1 - jnp.arange(size), 0, size - 1)
    w = jnp.where(real, normal, 0.0)
    symmetry = jnp.sum(w * w[:, mirror], axis=-1) / jnp.maximum(jnp.sum(w**2, axis=-1), 1e-300)
    inert = jnp.sum(jnp.where(real[:, None], 0.0, u**2), axis=(-1, -2)) > 0.5 * jnp.sum(u**2, axis=(-1, -2))
    kind = jnp.where(symmetry >= 0, SYMMETRIC, ANTISYMMETRIC)
    kind = jnp.where(shear_fraction > 0.5, SHEAR, kind)
    kind = jnp.where(kinetic_tangent > 0.5 * kinetic_total, AXIAL, kind)
    kind = jnp.where(inert, INERT, kind)
    return kind, symmetry


#: Neighbouring undamped pairs closer than this relative gap in omega^2 are separated by the mirror.
_NEAR_DOUBLE_RTOL = 1e-3


def _mirror(shapes, disc: Discretisation):
    """The midspan mirror applied to shapes ``(3 size, k)``: segment i's (u_x, u_y, theta) becomes
    (-u_x, u_y, -theta) at segment n - 1 - i; inert (padding) coordinates are left in place."""
    size = disc.size
    u = shapes.reshape(size, 3, -1)
    real = segment_mask(disc)
    mirrored = u[jnp.where(real, disc.segment_count - 1 - jnp.arange(size), jnp.arange(size))]
    flip = jnp.where(real[:, None], jnp.asarray([-1.0, 1.0, -1.0])[None, :], 1.0)
    return (flip[..., None] * mirrored).reshape(3 * size, -1)


def _separate_near_doubles(lin: Linearisation, omega2, shapes, disc: Discretisation):
    """Rotate each pair of neighbouring undamped pairs that nearly coincide (relative gap in omega^2 below
    `_NEAR_DOUBLE_RTOL`) onto the eigenvectors of the midspan mirror within the pair (a Jacobi rotation).

    The chain is mirror symmetric (equal ends, uniform segments), so the mirror commutes with M, K and C
    and every mode is symmetric or antisymmetric.  Where a symmetric and an antisymmetric frequency cross
    (the sag-driven crossover), the two computed vectors are an arbitrary mixture of the two modes: the
    labels are then wrong, and damped refinements started from the mixture stall or land on the same
    pole.  The rotation makes them pure again; pure pairs are not turned (their mirror matrix is already
    diagonal).  Returns the Rayleigh quotients ``omega^2`` of the rotated shapes (exact to round-off and
    differentiable in K, as `lowest_modes`') and the shapes.
    """
    size = disc.size
    width = shapes.shape[1]
    gap = jax.lax.stop_gradient(omega2)
    shapes = jax.lax.stop_gradient(shapes)
    # the rotations act on the small (width x width) mirror matrix and accumulate in R; the shapes are
    # turned once at the end (R is exactly the identity, and the shapes unchanged, when no pair is near)
    mirror = shapes.T @ (jax.lax.stop_gradient(lin.mass)[:, None] * _mirror(shapes, disc))

    def rotate(k, carry):
        mirror, turn = carry
        pair = jax.lax.dynamic_slice(mirror, (k, k), (2, 2))
        w2 = jax.lax.dynamic_slice_in_dim(gap, k, 2)
        near = jnp.abs(w2[1] - w2[0]) <= _NEAR_DOUBLE_RTOL * jnp.abs(w2).max()
        angle = jnp.where(near & (pair[0, 1] != 0.0), 0.5 * jnp.arctan2(2.0 * pair[0, 1], pair[0, 0] - pair[1, 1]),
                          0.0)
        cos, sin = jnp.cos(angle), jnp.sin(angle)
        givens = jax.lax.dynamic_update_slice(jnp.eye(width), jnp.stack([jnp.stack([cos, -sin]),
                                                                         jnp.stack([sin, cos])]), (k, k))
        return givens.T @ mirror @ givens, turn @ givens

    _, turn = jax.lax.fori_loop(0, width - 1, rotate, (mirror, jnp.eye(width)))
    shapes = shapes @ turn
    stiffness_shapes = block_matvec(lin.stiffness_blocks, shapes.reshape(size, 3, width)).reshape(3 * size, -1)
    rayleigh = jnp.sum(shapes * stiffness_shapes, axis=0) / jnp.sum(lin.mass[:, None] * shapes**2, axis=0)
    return rayleigh, shapes


class _Operators(eqx.Module):
    """What the damped refinement needs of a linearisation: the mass diagonal ``(N,)``, products with C,
    K and ``|K|`` (entrywise: the round-off bound of K's products), and solves with
    Q(lambda) = lambda^2 M + lambda C + K (complex)."""

    mass: jax.Array
    damping_times: object
    stiffness_times: object
    stiffness_bound_times: object
    solve: object


def _block_operators(lin: Linearisation) -> _Operators:
    m = lin.mass
    k_blocks, c_blocks = lin.stiffness_blocks, lin.damping_blocks
    size = m.shape[0] // 3
    mass_blocks = jax.vmap(jnp.diag)(m.reshape(-1, 3))

    def times(blocks):
        return lambda v: block_matvec(blocks, v.reshape(size, 3)).reshape(-1)

    def solve(lam, rhs):
        lower = lam * c_blocks[0] + k_blocks[0]
        upper = lam * c_blocks[2] + k_blocks[2]
        diag = lam**2 * mass_blocks + lam * c_blocks[1] + k_blocks[1]
        return solve_block_tridiagonal((lower, diag, upper), rhs)

    return _Operators(m, times(c_blocks), times(k_blocks), times(jax.tree_util.tree_map(jnp.abs, k_blocks)), solve)


def _dense_operators(lin: NodeLinearisation) -> _Operators:
    def solve(lam, rhs):
        return sequential.solve(lam**2 * jnp.diag(lin.mass) + lam * lin.damping + lin.stiffness, rhs)

    return _Operators(lin.mass, lambda v: lin.damping @ v, lambda v: lin.stiffness @ v,
                      lambda v: jnp.abs(lin.stiffness) @ v, solve)


def _relative_gaps(omega2, index):
    """Relative distance ``min_j |omega_j - omega_i| / omega_i`` of the pairs ``index (k,)`` to their
    nearest neighbour among all computed pairs ``omega2 (N,)`` [rad^2/s^2] (1 where there is none)."""
    omega = jnp.sqrt(jnp.abs(jax.lax.stop_gradient(omega2)))
    distance = jnp.abs(omega[None, :] - omega[index][:, None])
    distance = jnp.where(jnp.arange(omega.shape[0])[None, :] == index[:, None], jnp.inf, distance)
    gap = jnp.min(distance, axis=1) / jnp.maximum(omega[index], 1e-300)
    return jnp.where(jnp.isfinite(gap), gap, 1.0)


def _refine_damped(ops: _Operators, omega2, shape, gap):
    """Root lambda (complex) of Q(lambda) v = 0 near the undamped pair (omega^2, shape), whose relative
    distance to the nearest other pair is ``gap`` (`_relative_gaps`)."""
    m, damping_times, stiffness_times = ops.mass, ops.damping_times, ops.stiffness_times
    omega = jnp.sqrt(jnp.abs(omega2))
    zeta1 = shape @ damping_times(shape) / (2.0 * jnp.maximum(omega, 1e-300))
    lam0 = omega * (-zeta1 + 1j * jnp.sqrt(jnp.clip(1.0 - zeta1**2, 0.0, None)))
    normal = (m * shape).astype(jnp.complex128)
    near = jnp.minimum(gap, 1.0)
    separation = near * (2.0 - near)  # min_j |omega_j^2 / omega^2 - 1| over the neighbours, at least

    def rayleigh(lam, v):
        """``(rho, M v, C v, K v)``: the Rayleigh functional of v near lam (one Newton correction of
        v^T Q(.) v = 0) and the products it is made of."""
        mv, cv, kv = m * v, damping_times(v), stiffness_times(v)
        vmv, vcv = v @ mv, v @ cv
        return lam - (lam**2 * vmv + lam * vcv + v @ kv) / (2.0 * lam * vmv + vcv), mv, cv, kv

    def estimate(lam, v):
        """``(error, floor)``: the estimated relative error of ``rayleigh(lam, v)`` and its round-off floor."""
        rho, mv, cv, kv = rayleigh(lam, v)
        residual = rho**2 * mv + rho * cv + kv
        scale = jnp.abs(2.0 * rho * (v @ mv) + v @ cv) * jnp.abs(rho) ** 3 * separation
        scale = jnp.maximum(scale, 1e-300)
        rounding = jnp.finfo(jnp.float64).eps * ops.stiffness_bound_times(jnp.abs(v))
        return jnp.sum(jnp.abs(residual) ** 2 / m) / scale, jnp.sum(rounding**2 / m) / scale

    def body(carry):
        lam, v, error, _, _, it = carry
        dq_v = 2.0 * lam * (m * v) + damping_times(v)
        a = ops.solve(lam, dq_v)
        step = 1.0 / (normal @ a)
        lam, v = lam - step, a * step
        new_error, floor = estimate(lam, v)
        return lam, v, new_error, error, floor, it + 1

    def cond(carry):
        _, _, error, error_prev, floor, it = carry
        # stop when converged, or when round-off stalls the decrease
        stalled = (it >= 3) & (error > 0.5 * error_prev)
        return (error > jnp.maximum(_DAMPED_STOP_RTOL, floor)) & (it < _DAMPED_ITERATIONS) & ~stalled

    inf = jnp.asarray(jnp.inf)
    init = (lam0.astype(jnp.complex128), shape.astype(jnp.complex128), inf, inf, jnp.asarray(0.0), 0)
    lam, v, error, _, floor, _ = jax.lax.while_loop(cond, body, jax.lax.stop_gradient(init))
    lam, v = jax.lax.stop_gradient((lam, v))
    # One differentiable Newton correction in lambda: value unchanged at convergence, derivative equal
    # to -(v^T dQ v) / (v^T Q'(lambda) v), the implicit-function formula for complex-symmetric Q.
    return rayleigh(lam, v)[0], error <= jnp.maximum(_DAMPED_STALL_RTOL, floor), zeta1


def _node_pairs(cable: Cable, eq: Equilibrium, disc: Discretisation):
    """All undamped pairs with the support nodes as coordinates (`support_modes.dense_pairs`) and the
    refinement's operators."""
    lin = node_linearisation(cable, eq, disc)
    return (*dense_pairs(lin, 3 * disc.size), _dense_operators(lin))


class Modes(eqx.Module):
    """The ``count`` lowest in-plane transverse cable modes (axial, shear and inert modes excluded).

    Attributes (shape ``(count,)`` unless stated):
        frequency_hz: natural frequency |lambda| / 2 pi of the damped pole [Hz] (what a modal test reports).
        damped_frequency_hz: Im(lambda) / 2 pi [Hz].
        undamped_frequency_hz: sqrt(eigenvalue of K phi = omega^2 M phi) / 2 pi [Hz].
        damping_ratio: -Re(lambda) / |lambda| [-].
        eigenvalue: complex pole lambda [rad/s].
        kind: int code, see `KIND_NAMES`.
        symmetry: mirror correlation of the normal displacement in [-1, 1].
        shapes: ``(count, size, 3)`` mass-normalised undamped shapes in (x, y, theta) coordinates.
        index: position of each mode among the computed undamped pairs (the full spectrum for
            ``method="dense"``, the Ritz pairs of `lowest_modes` otherwise; inert pairs come first).
        status: int code per mode, see `MODE_STATUS`: 0 resolved; otherwise why there is no mode.
        valid: ``status == 0``.  The modes come in ascending ``frequency_hz``, valid ones first.
    """

    frequency_hz: jax.Array
    damped_frequency_hz: jax.Array
    undamped_frequency_hz: jax.Array
    damping_ratio: jax.Array
    eigenvalue: jax.Array
    kind: jax.Array
    symmetry: jax.Array
    shapes: jax.Array
    index: jax.Array
    status: jax.Array
    valid: jax.Array


def modes(
    cable: Cable, eq: Equilibrium, disc: Discretisation, count: int = 6, method: str = "subspace"
) -> Modes:
    """Undamped and damped modal data of the ``count`` lowest transverse cable modes at ``eq``.

    ``method="subspace"`` (default) finds the lowest pairs by `lowest_modes`, O(n) per iteration;
    ``"dense"`` diagonalises the whole ``(3 size)^2`` problem with ``eigh`` (the reference).
    """
    if method not in ("subspace", "dense"):
        raise ValueError(f"method={method!r} is invalid: use 'subspace' or 'dense'")
    chain = 3 * disc.size
    if support_masses(cable):  # the nodes are coordinates: the dense system of `support_modes`
        omega2, full, node_share, ops = _node_pairs(cable, eq, disc)
        converged, moving = jnp.ones(omega2.shape, dtype=bool), node_share > 0.5
    else:
        lin = linearise(cable, eq, disc)
        if method == "subspace":
            omega2, full, converged = lowest_modes(lin, disc, count)
        else:
            omega2, full = undamped_modes(lin)
            converged = jnp.ones(omega2.shape, dtype=bool)
        omega2, full = _separate_near_doubles(lin, omega2, full, disc)
        ops, moving = _block_operators(lin), jnp.zeros(omega2.shape, dtype=bool)
    shapes = full[:chain]
    kind, symmetry = _classify(shapes, omega2, eq, cable, disc)
    is_cable = (kind <= ANTISYMMETRIC) & converged & ~moving  # a mode of the support masses is not a cable mode
    (index,) = jnp.nonzero(is_cable, size=count, fill_value=0)
    found = jnp.arange(count) < jnp.sum(is_cable)
    sel_omega2 = omega2[index]
    sel_shapes = full[:, index]

    def damped(_):
        return jax.vmap(lambda w2, s, g: _refine_damped(ops, w2, s, g), in_axes=(0, 1, 0))(
            sel_omega2, sel_shapes, _relative_gaps(omega2, index))

    def undamped(_):  # C == 0 exactly: the poles are +-i omega, no refinement needed
        omega = jnp.sqrt(jnp.abs(sel_omega2))
        return (1j * omega).astype(jnp.complex128), jnp.ones(count, dtype=bool), jnp.zeros(count)

    # decided from the cable alone, so that under vmap over tensions the predicate stays unbatched and
    # an undamped sweep skips the refinement instead of computing both branches
    has_damping = jnp.any(cable.damping_coefficients != 0.0)
    lam, ok, first_order_zeta = jax.lax.cond(has_damping, damped, undamped, None)
    magnitude = jnp.abs(lam)
    overdamped = (first_order_zeta >= 1.0) | (ok & (jnp.abs(lam.imag) <= _OVERDAMPED_RTOL * magnitude))
    status = jnp.select([~eq.converged, ~found, overdamped, ~ok | ~jnp.isfinite(magnitude)],
                        [MODE_EQUILIBRIUM_FAILED, MODE_NOT_FOUND, MODE_OVERDAMPED, MODE_NOT_CONVERGED],
                        MODE_RESOLVED).astype(jnp.int32)
    valid = status == MODE_RESOLVED
    # ascending in the reported (damped) frequency, valid modes first: damping can reorder two modes
    # whose undamped frequencies nearly coincide
    order = jnp.argsort(jnp.where(valid, jax.lax.stop_gradient(magnitude), jnp.inf))
    two_pi = 2.0 * jnp.pi
    lam, magnitude, sel_omega2, index, status, valid = (a[order] for a in (lam, magnitude, sel_omega2, index,
                                                                           status, valid))
    return Modes(
        frequency_hz=magnitude / two_pi,
        damped_frequency_hz=jnp.abs(lam.imag) / two_pi,
        undamped_frequency_hz=jnp.sqrt(jnp.abs(sel_omega2)) / two_pi,
        damping_ratio=0.0 - lam.real / magnitude,
        eigenvalue=lam,
        kind=kind[index],
        symmetry=symmetry[index],
        shapes=shapes[:, index].T.reshape(count, disc.size, 3),
        index=index,
        status=status,
        valid=valid,
    )


def state_space_eigenvalues(lin: Linearisation) -> jax.Array:
    """All ``6 size`` eigenvalues of the first-order system [[0, I], [-M^-1 K, -M^-1 C]] (dense, CPU only).

    The reference for the refined poles of `modes`; far slower (O((6 size)^3) non-symmetric eig)."""
    nd = lin.mass.shape[0]
    inv_m = (1.0 / lin.mass)[:, None]
    top = jnp.concatenate([jnp.zeros((nd, nd)), jnp.eye(nd)], axis=1)
    bottom = jnp.concatenate([-inv_m * lin.stiffness, -inv_m * lin.damping], axis=1)
    return jnp.linalg.eigvals(jnp.concatenate([top, bottom], axis=0))


def transverse_shapes(
    modal: Modes, eq: Equilibrium, cable: Cable, disc: Discretisation
) -> tuple[jax.Array, jax.Array]:
    """Mode shapes as displacement normal to the equilibrium curve along the span.

    Returns positions ``(size,)`` of the segment centres along x [m] (inert: NaN) and shapes
    ``(count, size)`` normalised to unit peak, sign fixed so the largest entry is positive.
    """
    theta = eq.coordinates[:, 2]
    u = modal.shapes
    normal = -jnp.sin(theta) * u[..., 0] + jnp.cos(theta) * u[..., 1]
    real = segment_mask(disc)
    normal = jnp.where(real, normal, 0.0)
    peak_index = jnp.argmax(jnp.abs(normal), axis=-1)
    peak = jnp.take_along_axis(normal, peak_index[:, None], axis=-1)
    x = jnp.where(real, eq.coordinates[:, 0], jnp.nan)
    return x, normal / peak


def joint_shapes(modal: Modes, eq: Equilibrium, cable: Cable, disc: Discretisation) -> tuple[jax.Array, jax.Array,
                                                                                             jax.Array]:
    """Mode shapes at the joints, from support to support: what a mode-shape figure draws.

    Returns the equilibrium centreline at the ``size + 1`` joints, x and y ``(size + 1,)`` [m] (joints
    beyond ``segment_count``: NaN), and the joint displacements normal to the equilibrium curve
    ``(count, size + 1)``: the forward-mode derivative of the joint positions along each mode shape,
    normalised to unit peak with the largest entry positive.  At a pinned wall the joint is the wall pin,
    whose displacement is the (tiny) deflection of the wall's springs.
    """
    stretch = eq.stretch_m

    def positions(q):
        return joint_positions(q, stretch, cable, disc)

    points = positions(eq.coordinates)
    tangent = jnp.gradient(points, axis=0)
    angle = jnp.arctan2(tangent[:, 1], tangent[:, 0])
    move = jax.vmap(lambda u: jax.jvp(positions, (eq.coordinates,), (u,))[1])(modal.shapes)
    normal = -jnp.sin(angle) * move[..., 0] + jnp.cos(angle) * move[..., 1]
    real = jnp.arange(disc.size + 1) <= disc.segment_count
    normal = jnp.where(real, normal, 0.0)
    peak_index = jnp.argmax(jnp.abs(normal), axis=-1)
    peak = jnp.take_along_axis(normal, peak_index[:, None], axis=-1)
    x = jnp.where(real, points[:, 0], jnp.nan)
    y = jnp.where(real, points[:, 1], jnp.nan)
    return x, y, normal / peak
