"""The two chains a time response can move: the planar model's and the 3-D one, behind one interface.

A `Chain` says, for one unbatched configuration in its own coordinates ``q (size, width)``, what the
dynamics needs: the potential energy and the dissipation (everything else by autodiff), the constant mass
diagonal, where a material point is, what the load cell reads, and how a planar equilibrium sits in its
coordinates.  `PlanarChain` is `jaxcable.physics.model` (``width`` 3: x, y, theta); `SpatialChain` is
`jaxcable.physics.spatial` with the columns (x, y, theta, z, phi_x, phi_y), so its first three columns
are the planar model's coordinates and a planar state is the 3-D state with zeros in the last three.

The 3-D chain's mass matrix is taken constant: its value at the planar state, where it is exact (m for
x, y, z; J_G for theta and phi_y; m d^2 / 8 for the twist phi_x).  Away from the plane the angles' rates
couple: with the twist applied last (`jaxcable.physics.spatial`), at first order in the out-of-plane
rotation only through the twist inertia m d^2 / 8 (the body rate about the axis is phi_x' - phi_y theta'
to first order), otherwise at second order, so the kinetic energy left out is a small part of the
rotational one, itself a small part of a hammer test's.  The equations of motion keep a conserved energy
(kinetic with this mass plus potential) and are exact to first order in the amplitude, which is what
the modal tests need.

Support masses (`jaxcable.physics.supports`) make the moving support-node translations coordinates of their
own: ``nodes (2, k)`` [m], the left and right node's displacement from its anchor in ``node_dofs`` (x, y in
the plane; x, y, z in 3-D; entries that do not move, `model.node_mask`, are inert).  A chain gives their
energy, dissipation, load cell and rest position (where they balance, the condensed node) beside the
segments'; `node_forces` is autodiff of the first two.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .cable import Cable
from .model import (
    Discretisation,
    dissipation,
    joint_deflections,
    load_cell_force,
    mass_diagonal,
    material_point,
    node_dissipation,
    node_energy,
    node_load_cell_force,
    node_mask,
    node_mass,
    potential_energy,
    segment_mask,
)
from .spatial import (
    out_of_plane_mass,
    spatial_deflections,
    spatial_dissipation,
    spatial_energy,
    spatial_forces,
    spatial_load_cell_force,
    spatial_material_point,
    spatial_node_dissipation,
    spatial_node_energy,
    spatial_node_load_cell_force,
)
from .supports import TRANSLATIONS

__all__ = ["Chain", "PlanarChain", "SpatialChain", "PLANAR", "SPATIAL", "CHAINS", "chain_for", "check_chain",
           "spatial_state"]


class Chain(eqx.Module):
    """The interface of a chain model (see the module docstring); subclasses define the physics."""

    #: coordinates per segment
    width: ClassVar[int]
    #: the name of the model (`CHAINS`)
    name: ClassVar[str]
    #: the support-node translations a support mass moves (the columns of ``nodes``)
    node_dofs: ClassVar[tuple[str, ...]]
    #: which family each coordinate column and each node translation belongs to: families decouple in the
    #: linearisation about a planar state (`decoupled_groups`)
    column_families: ClassVar[tuple[int, ...]]
    node_families: ClassVar[tuple[int, ...]]
    #: whether the chain moves out of its plane (z, phi_x, phi_y): then the analyses report the
    #: out-of-plane and torsional families beside the in-plane one
    out_of_plane: ClassVar[bool]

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

    def decoupled_groups(self, q) -> tuple[tuple[int, ...], ...]:
        """The families of the flattened coordinates (`jax.flatten_util.ravel_pytree` order) of ``q``
        (``(size, width)``, or ``(q, nodes)`` with support masses) as static index tuples: coordinates of
        different families do not couple in the linearisation about a planar state (the plane is a mirror
        plane of the chain: x, y, theta are even under the reflection z -> -z, z, phi_x, phi_y odd).  One
        group for the planar chain; in 3-D the in-plane (x, y, theta; node x, y) and the out-of-plane
        (z, phi_x, phi_y; node z) family."""
        segments, nodes = q if isinstance(q, tuple) else (q, None)
        labels = [np.broadcast_to(np.asarray(self.column_families), segments.shape).ravel()]
        if nodes is not None:
            labels.append(np.broadcast_to(np.asarray(self.node_families), nodes.shape).ravel())
        labels = np.concatenate(labels)
        return tuple(tuple(int(i) for i in np.flatnonzero(labels == f)) for f in np.unique(labels))

    def kinetic_energy(self, v, cable: Cable, disc: Discretisation):
        """Kinetic energy [J] of the velocities ``v (size, width)`` over the real segments."""
        real = segment_mask(disc)[:, None]
        return 0.5 * jnp.sum(jnp.where(real, self.mass_diagonal(cable, disc) * v**2, 0.0))

    def point_force(self, q, force_n, arclength_m, cable: Cable, disc: Discretisation):
        """Generalised force ``(size, width)`` of a force ``force_n (3,)`` [N] (inertial frame) at the
        material point ``arclength_m``: the gradient of its virtual work."""
        return jax.grad(lambda qq: jnp.dot(force_n, self.material_point(qq, arclength_m, cable, disc)))(q)

    # -- support masses: the moving node translations ``nodes (2, len(node_dofs))`` beside ``q`` --

    def node_energy(self, q, nodes, stretch_m, cable: Cable, disc: Discretisation):
        """Potential energy [J] with the support nodes at ``nodes``; at `rest_nodes` it is `potential_energy`."""
        raise NotImplementedError

    def node_dissipation(self, q, nodes, v, node_v, stretch_m, cable: Cable, disc: Discretisation):
        """Dissipation [W] at the rates ``v`` and ``node_v`` (the nodes' own dampers on ``node_v``)."""
        raise NotImplementedError

    def node_load_cell_force(self, q, nodes, stretch_m, cable: Cable, disc: Discretisation):
        """The load cell [N] of the left wall joint, which ends at the moved left node."""
        raise NotImplementedError

    def condensed_nodes(self, q, stretch_m, cable: Cable, disc: Discretisation):
        """``(2, len(node_dofs))`` [m]: where massless nodes would sit for the segments at ``q`` (the
        condensed supports' displacement)."""
        raise NotImplementedError

    def rest_nodes(self, q, stretch_m, cable: Cable, disc: Discretisation):
        """The node coordinates ``(2, len(node_dofs))`` [m] that balance the segments at ``q``: the
        condensed displacement where a node moves (`model.node_mask`), 0 in the inert entries."""
        moving = node_mask(cable, self.node_dofs)
        return jnp.where(moving, self.condensed_nodes(q, stretch_m, cable, disc), 0.0)

    def node_mass(self, cable: Cable):
        """``(2, len(node_dofs))`` [kg]: the support masses of the moving entries, 1 for the inert ones."""
        return node_mass(cable, self.node_dofs)

    def node_forces(self, q, nodes, v, node_v, stretch_m, cable: Cable, disc: Discretisation):
        """The generalised forces ``(on q (size, width), on nodes (2, k))`` of `node_energy` and
        `node_dissipation`, by autodiff."""
        energy = jax.grad(self.node_energy, argnums=(0, 1))(q, nodes, stretch_m, cable, disc)
        damping = jax.grad(self.node_dissipation, argnums=(2, 3))(q, nodes, v, node_v, stretch_m, cable, disc)
        return tuple(-(a + b) for a, b in zip(energy, damping, strict=True))


class PlanarChain(Chain):
    """The planar model (`jaxcable.physics.model`): coordinates (x, y, theta) per segment."""

    width: ClassVar[int] = 3
    name: ClassVar[str] = "planar"
    node_dofs: ClassVar[tuple[str, ...]] = ("x", "y")
    column_families: ClassVar[tuple[int, ...]] = (0, 0, 0)
    node_families: ClassVar[tuple[int, ...]] = (0, 0)
    out_of_plane: ClassVar[bool] = False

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

    def node_energy(self, q, nodes, stretch_m, cable, disc):
        return node_energy(q, nodes, stretch_m, cable, disc)

    def node_dissipation(self, q, nodes, v, node_v, stretch_m, cable, disc):
        return node_dissipation(q, nodes, v, node_v, stretch_m, cable, disc)

    def node_load_cell_force(self, q, nodes, stretch_m, cable, disc):
        return node_load_cell_force(q, nodes, stretch_m, cable, disc)

    def condensed_nodes(self, q, stretch_m, cable, disc):
        return joint_deflections(q, stretch_m, cable, disc).support_m


def spatial_state(q):
    """The `spatial` state ``(position (size, 3), theta (size,), phi (size, 2))`` of ``q (size, 6)``."""
    return jnp.stack([q[:, 0], q[:, 1], q[:, 3]], axis=1), q[:, 2], q[:, 4:6]


class SpatialChain(Chain):
    """The 3-D chain (`jaxcable.physics.spatial`): coordinates (x, y, theta, z, phi_x, phi_y) per segment
    [m, m, rad, m, rad, rad]."""

    width: ClassVar[int] = 6
    name: ClassVar[str] = "3d"
    node_dofs: ClassVar[tuple[str, ...]] = TRANSLATIONS
    column_families: ClassVar[tuple[int, ...]] = (0, 0, 0, 1, 1, 1)  # (x, y, theta) | (z, phi_x, phi_y)
    node_families: ClassVar[tuple[int, ...]] = (0, 0, 1)  # node x, y | z
    out_of_plane: ClassVar[bool] = True

    def embed(self, q_planar):
        return jnp.concatenate([q_planar, jnp.zeros_like(q_planar)], axis=1)

    def potential_energy(self, q, stretch_m, cable, disc):
        return spatial_energy(spatial_state(q), stretch_m, cable, disc)

    def dissipation(self, q, v, stretch_m, cable, disc):
        return spatial_dissipation(spatial_state(q), spatial_state(v), stretch_m, cable, disc)

    def mass_diagonal(self, cable, disc):
        return jnp.concatenate([mass_diagonal(cable, disc), out_of_plane_mass(cable, disc)], axis=1)

    def material_point(self, q, arclength_m, cable, disc):
        return spatial_material_point(spatial_state(q), arclength_m, cable, disc)

    def load_cell_force(self, q, stretch_m, cable, disc):
        return spatial_load_cell_force(spatial_state(q), stretch_m, cable, disc)

    def node_energy(self, q, nodes, stretch_m, cable, disc):
        return spatial_node_energy(spatial_state(q), nodes, stretch_m, cable, disc)

    def node_dissipation(self, q, nodes, v, node_v, stretch_m, cable, disc):
        return spatial_node_dissipation(spatial_state(q), nodes, spatial_state(v), node_v, stretch_m, cable, disc)

    def node_load_cell_force(self, q, nodes, stretch_m, cable, disc):
        return spatial_node_load_cell_force(spatial_state(q), nodes, stretch_m, cable, disc)

    def condensed_nodes(self, q, stretch_m, cable, disc):
        return spatial_deflections(spatial_state(q), stretch_m, cable, disc)[2][0]

    def forces(self, q, v, stretch_m, cable, disc):  # the joint kinematics shared (`spatial_forces`)
        position, theta, phi = spatial_forces(spatial_state(q), spatial_state(v), stretch_m, cable, disc)
        return jnp.stack([position[:, 0], position[:, 1], theta, position[:, 2], phi[:, 0], phi[:, 1]], axis=1)


#: The planar model's and the 3-D chain (the ``chain`` argument of the analyses).
PLANAR = PlanarChain()
SPATIAL = SpatialChain()

#: The chain models by their names: what ``model`` means in the CLI (``--model``), study and cable files.
CHAINS = {"planar": PLANAR, "3d": SPATIAL}


def chain_for(model: str) -> Chain:
    """The `Chain` of the name ``model`` (``"planar"`` or ``"3d"``: the CLI and the file readers parse
    names here, the analyses take the instance); one-line ValueError otherwise."""
    if model not in CHAINS:
        raise ValueError(f"model={model!r} is invalid: use {' or '.join(map(repr, CHAINS))}")
    return CHAINS[model]


def check_chain(chain) -> Chain:
    """``chain`` when it is a `Chain` instance; a one-line ValueError naming it otherwise (a name such as
    ``"3d"`` is for the CLI and the files: `chain_for`)."""
    if not isinstance(chain, Chain):
        raise ValueError(f"chain={chain!r} is invalid: give jaxcable.PlanarChain() or jaxcable.SpatialChain()"
                         + (f" (the name {chain!r} is for the CLI and the files)" if isinstance(chain, str) else ""))
    return chain
