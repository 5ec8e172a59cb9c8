"""Out-of-plane and torsional modes of the 3-D chain about a planar equilibrium.

Nothing loads a cable out of its plane at a planar equilibrium, so the reflection z -> -z is a symmetry:
the 3-D tangent stiffness, damping and mass split into the in-plane block -- exactly the planar model's
(`modal`), tested to round-off -- and an out-of-plane block in the coordinates (z, twist phi_x, bending
phi_y) of each segment (`jaxcable.physics.spatial`).  This module builds the out-of-plane block by
autodiff of the 3-D energy and dissipation (Hessians at the planar state), solves its undamped eigenproblem
(dense, symmetric: ``M^-1/2 K M^-1/2``) and sorts its modes into families by where their kinetic energy
lies: *out-of-plane* transverse (z), *torsional* (the twist) and the kHz out-of-plane *shear* modes.
Damping ratios are the modal projections ``phi^T C phi / (2 omega phi^T M phi)`` (first order in the
damping: exact for mass-proportional damping, and within ~zeta^2 otherwise).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..physics.cable import Cable
from ..physics.model import Discretisation
from ..physics.spatial import embed_planar, out_of_plane_mass, spatial_dissipation, spatial_energy
from .modal import ANTISYMMETRIC, SYMMETRIC
from .statics import Equilibrium

__all__ = ["SpatialModes", "out_of_plane_linearisation", "out_of_plane_modes", "TORSIONAL", "OUT_OF_PLANE_SHEAR",
           "SPATIAL_KIND_NAMES"]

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


def out_of_plane_linearisation(cable: Cable, eq: Equilibrium, disc: Discretisation):
    """The out-of-plane block at the planar equilibrium ``eq``: mass diagonal ``(size, 3)`` and damping and
    stiffness matrices ``(3 size, 3 size)`` in the coordinates (z, phi_x, phi_y) of each segment."""
    position, theta, phi = embed_planar(eq.coordinates)
    size = disc.size

    def state(u):
        u = u.reshape(size, 3)
        return position.at[:, 2].set(u[:, 0]), theta, u[:, 1:]

    def rates(u_dot):
        u_dot = u_dot.reshape(size, 3)
        return jnp.zeros_like(position).at[:, 2].set(u_dot[:, 0]), jnp.zeros_like(theta), u_dot[:, 1:]

    zero = jnp.zeros(3 * size)
    stiffness = jax.hessian(lambda u: spatial_energy(state(u), eq.stretch_m, cable, disc))(zero)
    damping = jax.hessian(lambda v: spatial_dissipation(state(zero), rates(v), eq.stretch_m, cable, disc))(zero)
    return out_of_plane_mass(cable, disc), damping, stiffness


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


def _pick(frequency, zeta, kinds, shapes, wanted, count):
    order = jnp.argsort(jnp.where(wanted, frequency, jnp.inf))[:count]
    valid = wanted[order]
    nan = jnp.where(valid, 1.0, jnp.nan)
    return SpatialModes(frequency[order] * nan, zeta[order] * nan, kinds[order], shapes[order], valid)


def out_of_plane_modes(cable: Cable, eq: Equilibrium, disc: Discretisation, count: int, torsion_count: int = 0):
    """The ``count`` lowest out-of-plane transverse modes and the ``torsion_count`` lowest torsional modes
    at the planar equilibrium ``eq`` (unbatched, un-jitted): ``(transverse, torsional)`` `SpatialModes`."""
    mass, damping, stiffness = out_of_plane_linearisation(cable, eq, disc)
    scale = 1.0 / jnp.sqrt(mass.reshape(-1))
    eigenvalues, vectors = jnp.linalg.eigh(scale[:, None] * stiffness * scale[None, :])
    shapes = (scale[:, None] * vectors).T.reshape(-1, disc.size, 3)  # mass-normalised
    omega = jnp.sqrt(jnp.maximum(eigenvalues, 0.0))
    flat = shapes.reshape(shapes.shape[0], -1)
    zeta = jnp.einsum("ki,ij,kj->k", flat, damping, flat) / (2.0 * jnp.where(omega > 0, omega, 1.0))
    kinds = jax.vmap(lambda s: _family(s, mass, disc))(shapes)
    frequency = omega / (2.0 * jnp.pi)
    positive = eigenvalues > 0
    transverse = positive & ((kinds == SYMMETRIC) | (kinds == ANTISYMMETRIC))
    torsional = positive & (kinds == TORSIONAL)
    return (_pick(frequency, zeta, kinds, shapes, transverse, count),
            _pick(frequency, zeta, kinds, shapes, torsional, torsion_count))
