"""The 3-D chain under static loads out of its plane: the equilibrium and the coupled modes there.

A `StaticLoad` (`jaxcable.physics.static_loads`: a partial-span wind, a lateral point force) applied to
the tensioned cable moves it out of the vertical plane where no symmetry brings it back (a uniform wind
does: `jaxcable.physics.wind`).  `loaded_equilibrium` keeps the supports where pre-tensioning put them
(the load is applied after tensioning, as a released weight is) and solves the 3-D force balance by
Newton from the planar equilibrium, in ``load_steps`` equal increments of the load (each a Newton root find
with the block-tridiagonal `ChainSolver`, 6 coordinates per segment; the implicit adjoint of the last
one makes the state differentiable in every parameter and in the load).

`loaded_modes` linearises there without the plane's symmetry: K is the Hessian of the 3-D energy plus the
load's potential (a point force off a segment's centre has a load stiffness), C the Hessian of the
dissipation, and M the Hessian of the exact rigid-body kinetic energy at the loaded state (away from the
plane the angles' rates couple: M is block diagonal, not diagonal).  The
coupled eigenproblem is solved densely (``eigh`` of 6 n coordinates after a Cholesky of M; at most
`LOADED_MAX_SEGMENTS` segments) and its modes are described by where their kinetic energy lies: along the
span, vertical, across, in the twist -- in-plane and out-of-plane families mix once the cable leaves its
plane.  Damping ratios are the first-order modal projections.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..physics.cable import Cable
from ..physics.chains import SpatialChain, spatial_state
from ..physics.model import Discretisation, segment_mask
from ..physics.spatial import kinetic_energy_parts, spatial_dissipation, spatial_kinetic_energy
from ..physics.static_loads import StaticLoad, load_potential
from . import sequential
from .statics import Equilibrium, newton_root_find

__all__ = ["LoadedEquilibrium", "LoadedModes", "loaded_equilibrium", "loaded_modes", "LOADED_MAX_SEGMENTS",
           "SHARE_NAMES"]

_CHAIN = SpatialChain()
#: The loaded modes are solved densely (6 n coordinates): at most this many (padded) segments.
LOADED_MAX_SEGMENTS = 100
#: The columns of `LoadedModes.energy_share`: where a mode's kinetic energy lies.
SHARE_NAMES = ("along_span", "vertical", "across", "twist", "bending_rotation")


class LoadedEquilibrium(eqx.Module):
    """A 3-D equilibrium under a `StaticLoad`.

    Attributes:
        coordinates: ``(size, 6)`` the 3-D chain's coordinates (x, y, theta, z, phi_x, phi_y) [m, m, rad, m,
            rad, rad] (`jaxcable.physics.chains.SpatialChain`).
        stretch_m: the end stretch [m], that of the planar equilibrium the load was applied to.
        tension_n: what the load cell reads with the load on [N].
        converged: bool, every load increment's Newton converged and the planar start had.
    """

    coordinates: jax.Array
    stretch_m: jax.Array
    tension_n: jax.Array
    converged: jax.Array


def _residual(q, args):
    cable, disc, stretch_m, load, fraction = args

    def energy(qq):
        return (_CHAIN.potential_energy(qq, stretch_m, cable, disc)
                + fraction * load_potential(spatial_state(qq), load, cable, disc))

    return jax.grad(energy)(q) / cable.axial_stiffness_n


def loaded_equilibrium(cable: Cable, eq: Equilibrium, disc: Discretisation, load: StaticLoad,
                       load_steps: int = 4) -> LoadedEquilibrium:
    """The equilibrium of the cable tensioned to the planar ``eq`` with ``load`` on (supports fixed), by
    Newton in ``load_steps`` (static) equal increments from ``eq``.  Unbatched and un-jitted."""
    def increment(carry, fraction):  # one Newton root find per load increment, compiled once (a scan)
        q, ok = carry
        q, step_ok, _ = newton_root_find(_residual, q, (cable, disc, eq.stretch_m, load, fraction))
        return (q, ok & step_ok), None

    fractions = jnp.arange(1, int(load_steps) + 1, dtype=jnp.float64) / int(load_steps)
    (q, ok), _ = jax.lax.scan(increment, (_CHAIN.embed(eq.coordinates), eq.converged), fractions)
    return LoadedEquilibrium(q, eq.stretch_m, _CHAIN.load_cell_force(q, eq.stretch_m, cable, disc), ok)


class LoadedModes(eqx.Module):
    """The lowest transverse modes at a loaded 3-D equilibrium (``count`` of them, lowest first).

    Attributes:
        frequency_hz: ``(count,)`` undamped natural frequencies [Hz]; NaN where fewer exist.
        damping_ratio: ``(count,)`` first-order modal damping ratios.
        energy_share: ``(count, 5)`` each mode's kinetic energy fractions (`SHARE_NAMES`: translation along
            the span, vertical, across the line; rotation about the segment axis, and the two bendings).
        shape: ``(count, size, 6)`` mass-normalised shapes in the chain's coordinates.
        valid: ``(count,)`` True where the mode exists.
    """

    frequency_hz: jax.Array
    damping_ratio: jax.Array
    energy_share: jax.Array
    shape: jax.Array
    valid: jax.Array


def loaded_modes(cable: Cable, leq: LoadedEquilibrium, disc: Discretisation, load: StaticLoad,
                 count: int) -> LoadedModes:
    """The ``count`` lowest transverse modes at ``leq`` (module docstring): those whose kinetic energy is
    mostly translation across the chord (vertical and lateral), not along it nor rotation.  Dense;
    unbatched and un-jitted."""
    size = disc.size
    q = leq.coordinates
    state = spatial_state(q)
    flat = q.reshape(-1)
    real = jnp.repeat(segment_mask(disc), 6)

    def energy(x):
        qq = x.reshape(size, 6)
        return (_CHAIN.potential_energy(qq, leq.stretch_m, cable, disc)
                + load_potential(spatial_state(qq), load, cable, disc))

    def kinetic(v):  # the inert padding moves with unit mass, away from the real spectrum (K = -1 there)
        rates = v.reshape(size, 6)
        return (spatial_kinetic_energy(state, spatial_state(rates), cable, disc)
                + 0.5 * jnp.sum(jnp.where(real, 0.0, v**2)))

    def dissipation(v):
        return spatial_dissipation(state, spatial_state(v.reshape(size, 6)), leq.stretch_m, cable, disc)

    zero = jnp.zeros_like(flat)
    stiffness = jax.hessian(energy)(flat)
    mass = jax.hessian(kinetic)(zero)
    damping = jax.hessian(dissipation)(zero)
    stiffness, mass, damping = (0.5 * (a + a.T) for a in (stiffness, mass, damping))

    factor = sequential.cholesky(mass)
    inverse = sequential.solve_triangular(factor, jnp.eye(flat.shape[0]), lower=True)
    _, vectors = sequential.eigh(jax.lax.stop_gradient(inverse @ stiffness @ inverse.T))
    shapes = jax.lax.stop_gradient(inverse.T @ vectors)  # M-orthonormal columns
    modal_mass = jnp.sum(shapes * (mass @ shapes), axis=0)  # 1, with its derivative in the parameters
    omega2 = jnp.sum(shapes * (stiffness @ shapes), axis=0) / modal_mass  # Rayleigh quotients: exact gradients
    omega = jnp.sqrt(jnp.maximum(omega2, 0.0))
    zeta = jnp.sum(shapes * (damping @ shapes), axis=0) / (2.0 * jnp.where(omega > 0, omega, 1.0) * modal_mass)

    # each mode's kinetic energy by where it lies: the translations (x, y, z), the twist, the bendings
    per_mode = shapes.T.reshape(-1, size, 6)

    def shares(mode):
        parts = kinetic_energy_parts(state, spatial_state(mode), cable, disc)
        parts = jnp.concatenate([parts[:4], parts[4:].sum(keepdims=True)])
        return parts / jnp.maximum(jnp.sum(parts), 1e-300)

    energy_share = jax.vmap(shares)(jax.lax.stop_gradient(per_mode))
    transverse = (energy_share[:, 1] + energy_share[:, 2]) > 0.5
    wanted = transverse & (omega2 > 0)  # the inert padding's pairs have omega^2 = -1 and no real energy
    order = jnp.argsort(jnp.where(wanted, jax.lax.stop_gradient(omega2), jnp.inf))[:count]
    valid = wanted[order]
    nan = jnp.where(valid, 1.0, jnp.nan)
    return LoadedModes(omega[order] / (2.0 * jnp.pi) * nan, zeta[order] * nan, energy_share[order],
                       per_mode[order], valid)

