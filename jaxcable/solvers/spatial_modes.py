"""Out-of-plane and torsional modes of the 3-D chain about a planar equilibrium.

Nothing loads a cable out of its plane at a planar equilibrium, so the reflection z -> -z is a symmetry:
the 3-D tangent stiffness, damping and mass split into the in-plane block -- exactly the planar model's
(`modal`), tested to round-off -- and an out-of-plane block in the coordinates (z, twist phi_x, bending
phi_y) of each segment (`jaxcable.physics.spatial`).  This module builds the out-of-plane block by
autodiff of the 3-D energy and dissipation (Hessian-vector products at the planar state; the block is block
tridiagonal, 3 x 3 blocks, like the planar one), solves its undamped eigenproblem in O(n) with the planar
model's shift-invert subspace iteration (`modal.lowest_modes`) and sorts its modes into families by where
their kinetic energy lies: *out-of-plane* transverse (z), *torsional* (the twist) and the kHz out-of-plane
*shear* modes.  The transverse modes are the lowest of the block; the torsional ones lie far above them
for a solid section (~390 Hz against ~17 Hz for the paper cable), so each is found by its own shifted
iteration, vmapped over the shifts, aimed at the torsional wave equation's estimate k pi c / L,
c = sqrt(GJ / (mu d^2 / 8)); a stranded cable's low GJ brings them among the transverse ones, which the
shifted iteration handles alike.
Damping ratios are the modal projections ``phi^T C phi / (2 omega phi^T M phi)`` (first order in the
damping: exact for mass-proportional damping, and within ~zeta^2 otherwise).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..physics.cable import Cable, segment_constants
from ..physics.model import Discretisation
from ..physics.spatial import embed_planar, out_of_plane_mass, spatial_dissipation, spatial_energy
from .blocks import block_matvec, probe_block_tridiagonal
from .modal import ANTISYMMETRIC, SYMMETRIC, Linearisation, lowest_modes
from .statics import Equilibrium

__all__ = ["SpatialModes", "out_of_plane_linearisation", "out_of_plane_modes", "torsional_estimates", "TORSIONAL",
           "OUT_OF_PLANE_SHEAR", "SPATIAL_KIND_NAMES", "TORSION_SEARCH_COUNT"]

#: Family codes beyond the planar `modal.SYMMETRIC` / `ANTISYMMETRIC` (which label out-of-plane
#: transverse modes by their symmetry about midspan).
TORSIONAL, OUT_OF_PLANE_SHEAR, _INERT = 5, 6, 7
SPATIAL_KIND_NAMES = {SYMMETRIC: "out_of_plane_symmetric", ANTISYMMETRIC: "out_of_plane_antisymmetric",
                      TORSIONAL: "torsional", OUT_OF_PLANE_SHEAR: "out_of_plane_shear"}


class SpatialModes(eqx.Module):
    """Modes of one family of the out-of-plane block, lowest first (``count`` of them).

    Attributes:
        frequency_hz: ``(count,)`` undamped natural frequencies [Hz]; NaN where the block has fewer.
        damping_ratio: ``(count,)`` modal damping ratios (first-order projection).
        kind: ``(count,)`` family codes (`SPATIAL_KIND_NAMES`).
        shape: ``(count, size, 3)`` mass-normalised shapes in (z [m], twist [rad], bending [rad]).
        valid: ``(count,)`` True where the mode exists.
    """

    frequency_hz: jax.Array
    damping_ratio: jax.Array
    kind: jax.Array
    shape: jax.Array
    valid: jax.Array


def out_of_plane_linearisation(cable: Cable, eq: Equilibrium, disc: Discretisation) -> Linearisation:
    """The out-of-plane block at the planar equilibrium ``eq`` as a `modal.Linearisation` in the
    coordinates (z [m], phi_x [rad], phi_y [rad]) of each segment: the mass diagonal ``(3 size,)`` and the
    block-tridiagonal stiffness and damping, each from 9 Hessian-vector products of the 3-D energy and
    dissipation (``.stiffness`` / ``.damping`` assemble the dense ``(3 size, 3 size)`` matrices)."""
    position, theta, _ = embed_planar(eq.coordinates)

    def state(u):
        return position.at[:, 2].set(u[:, 0]), theta, u[:, 1:]

    def rates(u_dot):
        return jnp.zeros_like(position).at[:, 2].set(u_dot[:, 0]), jnp.zeros_like(theta), u_dot[:, 1:]

    zero = jnp.zeros((disc.size, 3))
    force = jax.grad(lambda u: spatial_energy(state(u), eq.stretch_m, cable, disc))
    damping_force = jax.grad(lambda v: spatial_dissipation(state(zero), rates(v), eq.stretch_m, cable, disc))
    return Linearisation(out_of_plane_mass(cable, disc).reshape(-1),
                         probe_block_tridiagonal(lambda v: jax.jvp(force, (zero,), (v,))[1], disc.size),
                         probe_block_tridiagonal(damping_force, disc.size))


def _family(shape, mass, disc: Discretisation):
    """Family code of a mass-normalised shape ``(size, 3)``."""
    energy = mass * shape**2
    real = jnp.arange(disc.size) < disc.segment_count
    shares = jnp.sum(jnp.where(real[:, None], energy, 0.0), axis=0)
    z = shape[:, 0]
    mirror = jnp.clip(disc.segment_count - 1 - jnp.arange(disc.size), 0, disc.size - 1)
    symmetric = jnp.sum(jnp.where(real, z * z[mirror], 0.0)) >= 0
    transverse = jnp.where(symmetric, SYMMETRIC, ANTISYMMETRIC)
    kind = jnp.where(shares[0] > 0.5, transverse, jnp.where(shares[1] > 0.5, TORSIONAL, OUT_OF_PLANE_SHEAR))
    return jnp.where(jnp.sum(shares) < 0.5, _INERT, kind)


def _modal_data(lin: Linearisation, omega2, shapes, converged, disc: Discretisation):
    """Frequencies [Hz], first-order damping ratios and family codes of pairs ``omega^2 (k,)``, shapes
    ``(3 size, k)``; a pair is usable where it converged and omega^2 > 0."""
    size = disc.size
    mass = lin.mass.reshape(size, 3)
    omega = jnp.sqrt(jnp.maximum(omega2, 0.0))
    damped = block_matvec(lin.damping_blocks, shapes.reshape(size, 3, -1)).reshape(3 * size, -1)
    zeta = jnp.sum(shapes * damped, axis=0) / (2.0 * jnp.where(omega > 0, omega, 1.0))
    per_mode = shapes.T.reshape(-1, size, 3)
    kinds = jax.vmap(lambda s: _family(s, mass, disc))(jax.lax.stop_gradient(per_mode))
    return omega / (2.0 * jnp.pi), zeta, kinds, per_mode, converged & (omega2 > 0)


def _pick(frequency, zeta, kinds, shapes, wanted, count):
    order = jnp.argsort(jnp.where(wanted, jax.lax.stop_gradient(frequency), jnp.inf))[:count]
    valid = wanted[order]
    nan = jnp.where(valid, 1.0, jnp.nan)
    return SpatialModes(frequency[order] * nan, zeta[order] * nan, kinds[order], shapes[order], valid)


def torsional_estimates(cable: Cable, disc: Discretisation, torsion_count: int):
    """omega^2 [rad^2/s^2] ``(torsion_count,)`` of the torsional wave equation with both ends' twist held:
    (k pi c / L)^2, c = sqrt(GJ / (mu d^2 / 8)) over the span L -- the shifts of the torsional search."""
    seg = segment_constants(cable, disc.segment_count)
    polar = seg.mass_kg * cable.diameter_m**2 / 8.0 / seg.length_m  # [kg m] per metre
    k = jnp.arange(1, torsion_count + 1)
    return (k * jnp.pi / cable.span_m) ** 2 * cable.torsional_stiffness_n_m2 / polar


#: ``count`` of each shifted torsional search: 6 Ritz vectors, the 4 pairs nearest the shift converged.
TORSION_SEARCH_COUNT = 2


def out_of_plane_modes(cable: Cable, eq: Equilibrium, disc: Discretisation, count: int, torsion_count: int = 0):
    """The ``count`` lowest out-of-plane transverse modes and the ``torsion_count`` lowest torsional modes
    at the planar equilibrium ``eq`` (unbatched, un-jitted, O(n)): ``(transverse, torsional)``
    `SpatialModes`.  A mode the searches did not find (too few among the converged pairs) is NaN with
    ``valid`` False."""
    lin = out_of_plane_linearisation(cable, eq, disc)
    omega2, shapes, converged = lowest_modes(lin, disc, count, sign_coordinate=0)
    frequency, zeta, kinds, per_mode, usable = _modal_data(lin, omega2, shapes, converged, disc)
    transverse = _pick(frequency, zeta, kinds, per_mode, usable & (kinds <= ANTISYMMETRIC), count)
    if torsion_count == 0:
        return transverse, _pick(frequency, zeta, kinds, per_mode, jnp.zeros_like(usable), 0)

    def near(shift):  # the torsional pair nearest one shift
        omega2, shapes, converged = lowest_modes(lin, disc, TORSION_SEARCH_COUNT, shift=shift, sign_coordinate=1)
        frequency, zeta, kinds, per_mode, usable = _modal_data(lin, omega2, shapes, converged, disc)
        wanted = usable & (kinds == TORSIONAL)
        first = jnp.argmax(wanted)  # the pairs come nearest the shift first
        return frequency[first], zeta[first], kinds[first], per_mode[first], wanted[first]

    found = jax.vmap(near)(torsional_estimates(cable, disc, torsion_count))
    return transverse, _pick(*found, torsion_count)
