"""The two chains a time response can move: the planar model's and the 3-D one, behind one interface.

A `Chain` says, for one unbatched configuration in its own coordinates ``q (size, width)``, what the
dynamics needs: the potential energy and the dissipation (everything else by autodiff), the constant mass
diagonal, where a material point is, what the load cell reads, and how a planar equilibrium sits in its
coordinates.  `PlanarChain` is `jaxcable.physics.model` (``width`` 3: x, y, theta); `SpatialChain` is
`jaxcable.physics.spatial` with the columns (x, y, theta, z, phi_x, phi_y), so its first three columns
are the planar model's coordinates and a planar state is the 3-D state with zeros in the last three.

The 3-D chain's mass matrix is taken constant: its value at the planar state, where it is exact (m for
x, y, z; J_G for theta and phi_y; m d^2 / 8 for the twist phi_x).  Away from the plane the Gibbs
parametrisation couples the angular rates at first order in the out-of-plane rotation, so the kinetic
energy it leaves out is a fraction ~|phi| of the rotational one -- ~1e-4 at the rotations of a hammer
test, whose rotational energy is itself a small part of the kinetic energy.  The equations of motion
keep a conserved energy (kinetic with this mass plus potential) and are exact to first order in the
amplitude, which is what the modal tests need.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp

from .cable import Cable
from .model import (
    Discretisation,
    dissipation,
    load_cell_force,
    mass_diagonal,
    material_point,
    potential_energy,
    segment_mask,
)
from .spatial import (
    out_of_plane_mass,
    spatial_dissipation,
    spatial_energy,
    spatial_forces,
    spatial_load_cell_force,
    spatial_material_point,
)

__all__ = ["Chain", "PlanarChain", "SpatialChain", "CHAINS", "chain_for"]


class Chain(eqx.Module):
    """The interface of a chain model (see the module docstring); subclasses define the physics."""

    #: coordinates per segment
    width: ClassVar[int]
    #: the name of the model (`CHAINS`)
    name: ClassVar[str]

    def embed(self, q_planar):
        """This chain's coordinates ``(size, width)`` of planar coordinates ``(size, 3)``."""
        raise NotImplementedError

    def potential_energy(self, q, stretch_m, cable: Cable, disc: Discretisation):
        raise NotImplementedError

    def dissipation(self, q, v, stretch_m, cable: Cable, disc: Discretisation):
        raise NotImplementedError

    def mass_diagonal(self, cable: Cable, disc: Discretisation):
        """``(size, width)`` diagonal of the constant mass matrix [kg, kg m^2]; 1 for inert padding."""
        raise NotImplementedError

    def material_point(self, q, arclength_m, cable: Cable, disc: Discretisation):
        """Position ``(3,)`` [m] (x along the span, y up, z across) of the material point at arclength
        ``arclength_m`` [m] from the left support."""
        raise NotImplementedError

    def load_cell_force(self, q, stretch_m, cable: Cable, disc: Discretisation):
        raise NotImplementedError

    def forces(self, q, v, stretch_m, cable: Cable, disc: Discretisation):
        """The generalised force ``-(dV/dq + dD/dv)`` ``(size, width)`` of the energy and the dissipation."""
        return -(jax.grad(self.potential_energy)(q, stretch_m, cable, disc)
                 + jax.grad(self.dissipation, argnums=1)(q, v, stretch_m, cable, disc))

    def kinetic_energy(self, v, cable: Cable, disc: Discretisation):
        """Kinetic energy [J] of the velocities ``v (size, width)`` over the real segments."""
        real = segment_mask(disc)[:, None]
        return 0.5 * jnp.sum(jnp.where(real, self.mass_diagonal(cable, disc) * v**2, 0.0))

    def point_force(self, q, force_n, arclength_m, cable: Cable, disc: Discretisation):
        """Generalised force ``(size, width)`` of a force ``force_n (3,)`` [N] (inertial frame) at the
        material point ``arclength_m``: the gradient of its virtual work."""
        return jax.grad(lambda qq: jnp.dot(force_n, self.material_point(qq, arclength_m, cable, disc)))(q)


class PlanarChain(Chain):
    """The planar model (`jaxcable.physics.model`): coordinates (x, y, theta) per segment."""

    width: ClassVar[int] = 3
    name: ClassVar[str] = "planar"

    def embed(self, q_planar):
        return q_planar

    def potential_energy(self, q, stretch_m, cable, disc):
        return potential_energy(q, stretch_m, cable, disc)

    def dissipation(self, q, v, stretch_m, cable, disc):
        return dissipation(q, v, stretch_m, cable, disc)

    def mass_diagonal(self, cable, disc):
        return mass_diagonal(cable, disc)

    def material_point(self, q, arclength_m, cable, disc):
        return jnp.concatenate([material_point(q, arclength_m, cable, disc), jnp.zeros(1, q.dtype)])

    def load_cell_force(self, q, stretch_m, cable, disc):
        return load_cell_force(q, stretch_m, cable, disc)


def _state(q):
    """The `spatial` state ``(position (size, 3), theta (size,), phi (size, 2))`` of ``q (size, 6)``."""
    return jnp.stack([q[:, 0], q[:, 1], q[:, 3]], axis=1), q[:, 2], q[:, 4:6]


class SpatialChain(Chain):
    """The 3-D chain (`jaxcable.physics.spatial`): coordinates (x, y, theta, z, phi_x, phi_y) per segment
    [m, m, rad, m, rad, rad]."""

    width: ClassVar[int] = 6
    name: ClassVar[str] = "3d"

    def embed(self, q_planar):
        return jnp.concatenate([q_planar, jnp.zeros_like(q_planar)], axis=1)

    def potential_energy(self, q, stretch_m, cable, disc):
        return spatial_energy(_state(q), stretch_m, cable, disc)

    def dissipation(self, q, v, stretch_m, cable, disc):
        return spatial_dissipation(_state(q), _state(v), stretch_m, cable, disc)

    def mass_diagonal(self, cable, disc):
        return jnp.concatenate([mass_diagonal(cable, disc), out_of_plane_mass(cable, disc)], axis=1)

    def material_point(self, q, arclength_m, cable, disc):
        return spatial_material_point(_state(q), arclength_m, cable, disc)

    def load_cell_force(self, q, stretch_m, cable, disc):
        return spatial_load_cell_force(_state(q), stretch_m, cable, disc)

    def forces(self, q, v, stretch_m, cable, disc):  # the joint kinematics shared (`spatial_forces`)
        position, theta, phi = spatial_forces(_state(q), _state(v), stretch_m, cable, disc)
        return jnp.stack([position[:, 0], position[:, 1], theta, position[:, 2], phi[:, 0], phi[:, 1]], axis=1)


#: The chain models by their names (the ``model`` argument of the time responses and the CLI).
CHAINS = {"planar": PlanarChain(), "3d": SpatialChain()}


def chain_for(model: str) -> Chain:
    """The `Chain` of ``model`` (``"planar"`` or ``"3d"``); one-line ValueError otherwise."""
    if model not in CHAINS:
        raise ValueError(f"model={model!r} is invalid: use {' or '.join(map(repr, CHAINS))}")
    return CHAINS[model]
