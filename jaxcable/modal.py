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

from .blocks import block_tridiagonal, solve_block_tridiagonal
from .cable import Cable, segment_constants
from .model import (
    Discretisation,
    _joint_weights,
    dissipation,
    joint_deflections,
    mass_diagonal,
    potential_energy,
    segment_mask,
)
from .statics import Equilibrium

__all__ = [
    "Linearisation",
    "Modes",
    "linearise",
    "undamped_modes",
    "modes",
    "state_space_eigenvalues",
    "transverse_shapes",
    "KIND_NAMES",
    "SYMMETRIC",
    "ANTISYMMETRIC",
    "AXIAL",
    "SHEAR",
    "INERT",
]

SYMMETRIC, ANTISYMMETRIC, AXIAL, SHEAR, INERT = 0, 1, 2, 3, 4
KIND_NAMES = ("symmetric", "antisymmetric", "axial", "shear", "inert")
_DAMPED_ITERATIONS = 30
# Stop the (v, lambda) Newton iteration at this relative step.  lambda itself carries ~1e-12 relative
# round-off, so a tighter stop would never be met; the closing Rayleigh-quotient correction squares the
# remaining eigenvector error, so the value still ends at round-off.
_DAMPED_STEP_RTOL = 1e-10
_DAMPED_STALL_RTOL = 1e-7  # a refinement stalled above this is reported as not converged


class Linearisation(eqx.Module):
    """M, C, K at an equilibrium, in flattened coordinates of length ``3 size``.

    mass: ``(3 size,)`` diagonal of M [kg, kg, kg m^2 per segment]; stiffness, damping: ``(3 size, 3 size)``
    [N/m, N, N m ...] and [N s/m, ...].
    """

    mass: jax.Array
    stiffness: jax.Array
    damping: jax.Array


def linearise(cable: Cable, eq: Equilibrium, disc: Discretisation) -> Linearisation:
    """M, C, K about ``eq`` with both supports held (the stretch is fixed after pre-tensioning)."""
    q = eq.coordinates
    shape = q.shape

    def energy(flat):
        return potential_energy(flat.reshape(shape), eq.stretch_m, cable, disc)

    def power(flat_dot):
        return dissipation(q, flat_dot.reshape(shape), eq.stretch_m, cable, disc)

    flat = q.reshape(-1)
    stiffness = jax.hessian(energy)(flat)
    damping = jax.hessian(power)(jnp.zeros_like(flat))
    return Linearisation(mass_diagonal(cable, disc).reshape(-1), stiffness, damping)


def undamped_modes(lin: Linearisation) -> tuple[jax.Array, jax.Array]:
    """All eigenpairs of K phi = omega^2 M phi: ``omega^2 (3 size,)`` ascending [rad^2/s^2] and mass-
    normalised shapes ``(3 size, 3 size)`` (columns; phi^T M phi = 1)."""
    scale = 1.0 / jnp.sqrt(lin.mass)
    reduced = scale[:, None] * lin.stiffness * scale[None, :]
    omega2, vectors = jnp.linalg.eigh(0.5 * (reduced + reduced.T))
    return omega2, scale[:, None] * vectors


def _classify(shapes, omega2, eq: Equilibrium, cable: Cable, disc: Discretisation):
    """Kind code and mirror-symmetry index per mode for shapes ``(3 size, k)``."""
    size = disc.size
    real = segment_mask(disc)
    u = shapes.T.reshape(-1, size, 3)  # (k, size, 3)
    theta = eq.coordinates[:, 2]
    tangent = jnp.cos(theta) * u[..., 0] + jnp.sin(theta) * u[..., 1]
    normal = -jnp.sin(theta) * u[..., 0] + jnp.cos(theta) * u[..., 1]
    m = mass_diagonal(cable, disc)
    kinetic_tangent = jnp.sum(jnp.where(real, m[:, 0] * tangent**2, 0.0), axis=-1)
    kinetic_total = jnp.sum(jnp.where(real[:, None], m * u**2, 0.0), axis=(-1, -2))

    def shear_energy(mode):
        _, rate = jax.jvp(
            lambda qq: joint_deflections(qq, eq.stretch_m, cable, disc).shear_m,
            (eq.coordinates,),
            (mode,),
        )
        translational, _ = _joint_weights(disc)
        return jnp.sum(translational * segment_constants(cable, disc.segment_count).shear_n_m * rate**2)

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


def _refine_damped(lin: Linearisation, omega2, shape):
    """Root lambda (complex) of Q(lambda) v = 0 near the undamped pair (omega^2, shape)."""
    m = lin.mass
    k_blocks = block_tridiagonal(lin.stiffness)
    c_blocks = block_tridiagonal(lin.damping)
    mass_blocks = jax.vmap(jnp.diag)(m.reshape(-1, 3))

    def q_blocks(lam):
        lower = lam * c_blocks[0] + k_blocks[0]
        upper = lam * c_blocks[2] + k_blocks[2]
        diag = lam**2 * mass_blocks + lam * c_blocks[1] + k_blocks[1]
        return lower, diag, upper

    omega = jnp.sqrt(jnp.abs(omega2))
    zeta1 = shape @ (lin.damping @ shape) / (2.0 * jnp.maximum(omega, 1e-300))
    lam0 = omega * (-zeta1 + 1j * jnp.sqrt(jnp.clip(1.0 - zeta1**2, 0.0, None)))
    normal = (m * shape).astype(jnp.complex128)

    def body(carry):
        lam, v, rel, _, it = carry
        dq_v = 2.0 * lam * (m * v) + lin.damping @ v
        a = solve_block_tridiagonal(q_blocks(lam), dq_v)
        step = 1.0 / (normal @ a)
        return lam - step, a * step, jnp.abs(step) / jnp.abs(lam), rel, it + 1

    def cond(carry):
        _, _, rel, rel_prev, it = carry
        # stop when converged, or when round-off stalls the quadratic convergence
        stalled = (it >= 3) & (rel > 0.5 * rel_prev)
        return (rel > _DAMPED_STEP_RTOL) & (it < _DAMPED_ITERATIONS) & ~stalled

    inf = jnp.asarray(jnp.inf)
    init = (lam0.astype(jnp.complex128), shape.astype(jnp.complex128), inf, inf, 0)
    lam, v, rel, _, _ = jax.lax.while_loop(cond, body, jax.lax.stop_gradient(init))
    lam, v = jax.lax.stop_gradient((lam, v))
    # One differentiable Newton correction in lambda: value unchanged at convergence, derivative equal
    # to -(v^T dQ v) / (v^T Q'(lambda) v), the implicit-function formula for complex-symmetric Q.
    quad = lam**2 * (v @ (m * v)) + lam * (v @ (lin.damping @ v)) + v @ (lin.stiffness @ v)
    slope = 2.0 * lam * (v @ (m * v)) + v @ (lin.damping @ v)
    return lam - quad / slope, rel <= _DAMPED_STALL_RTOL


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
        index: position of each mode in the full ascending undamped spectrum.
        valid: False where fewer than ``count`` cable modes exist or the damped refinement failed.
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
    valid: jax.Array


def modes(cable: Cable, eq: Equilibrium, disc: Discretisation, count: int = 6) -> Modes:
    """Undamped and damped modal data of the ``count`` lowest transverse cable modes at ``eq``."""
    lin = linearise(cable, eq, disc)
    omega2, shapes = undamped_modes(lin)
    kind, symmetry = _classify(shapes, omega2, eq, cable, disc)
    is_cable = kind <= ANTISYMMETRIC
    (index,) = jnp.nonzero(is_cable, size=count, fill_value=0)
    found = jnp.arange(count) < jnp.sum(is_cable)
    sel_omega2 = omega2[index]
    sel_shapes = shapes[:, index]
    def damped(_):
        return jax.vmap(lambda w2, s: _refine_damped(lin, w2, s), in_axes=(0, 1))(sel_omega2, sel_shapes)

    def undamped(_):  # C == 0 exactly: the poles are +-i omega, no refinement needed
        omega = jnp.sqrt(jnp.abs(sel_omega2))
        return (1j * omega).astype(jnp.complex128), jnp.ones(count, dtype=bool)

    lam, ok = jax.lax.cond(jnp.any(lin.damping != 0.0), damped, undamped, None)
    magnitude = jnp.abs(lam)
    two_pi = 2.0 * jnp.pi
    return Modes(
        frequency_hz=magnitude / two_pi,
        damped_frequency_hz=jnp.abs(lam.imag) / two_pi,
        undamped_frequency_hz=jnp.sqrt(jnp.abs(sel_omega2)) / two_pi,
        damping_ratio=0.0 - lam.real / magnitude,
        eigenvalue=lam,
        kind=kind[index],
        symmetry=symmetry[index],
        shapes=sel_shapes.T.reshape(count, disc.size, 3),
        index=index,
        valid=found & ok & eq.converged,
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
