"""The linearisation with massive support nodes: the segments' coordinates and the moving translations of
the support nodes together (`jaxcable.physics.supports`, `jaxcable.physics.model.node_energy`).

A support mass makes its node a coordinate of its own, coupled to the chain through the wall joint alone:
the structure of DESIGN.md's "chain blocks + a small interface system".  This module assembles that
system densely -- K and C as Hessians of `node_energy` and `node_dissipation` in the flattened
coordinates ``(3 size + 4,)`` (the segments' ``(size, 3)`` first, then the nodes' ``(2, 2)``), M diagonal --
which `modal.modes` diagonalises with ``eigh`` (O(n^3): meant for the tens of segments a modal study of a
span uses; an O(n) bordered solve is the next step when a line of spans needs it).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..physics.cable import Cable
from ..physics.model import Discretisation, joint_deflections, mass_diagonal, node_dissipation, node_energy, node_mass
from ..physics.spatial import embed_planar, out_of_plane_mass, spatial_node_dissipation, spatial_node_energy
from . import sequential
from .statics import Equilibrium

__all__ = ["NodeLinearisation", "node_linearisation", "out_of_plane_node_linearisation", "dense_pairs"]


class NodeLinearisation(eqx.Module):
    """M, C, K at an equilibrium with the support nodes' translations as coordinates, flattened to ``N``:
    the segments' ``3 size`` coordinates first, then the nodes' (in the plane: left x, left y, right x,
    right y; out of it: left z, right z).  ``mass (N,)`` [kg, kg m^2], ``stiffness (N, N)`` and
    ``damping (N, N)`` (dense, SI units)."""

    mass: jax.Array
    stiffness: jax.Array
    damping: jax.Array


def _assemble(energy, dissipation, start, mass) -> NodeLinearisation:
    """K and C as the Hessians of ``energy(x)`` at ``start`` and of ``dissipation(v)`` (quadratic) at 0."""
    stiffness = jax.hessian(energy)(start)
    damping = jax.hessian(dissipation)(jnp.zeros_like(start))
    return NodeLinearisation(mass, 0.5 * (stiffness + stiffness.T), 0.5 * (damping + damping.T))


def node_linearisation(cable: Cable, eq: Equilibrium, disc: Discretisation) -> NodeLinearisation:
    """The in-plane `NodeLinearisation` about ``eq`` (the condensed equilibrium, where the nodes balance:
    the same state), ``N = 3 size + 4``.  K and C by autodiff of `model.node_energy` and
    `model.node_dissipation`."""
    q = eq.coordinates
    nodes = joint_deflections(q, eq.stretch_m, cable, disc).support_m
    chain = 3 * disc.size

    def split(x):
        return x[:chain].reshape(disc.size, 3), x[chain:].reshape(2, 2)

    return _assemble(lambda x: node_energy(*split(x), eq.stretch_m, cable, disc),
                     lambda v: node_dissipation(q, nodes, *split(v), eq.stretch_m, cable, disc),
                     jnp.concatenate([q.reshape(-1), nodes.reshape(-1)]),
                     jnp.concatenate([mass_diagonal(cable, disc).reshape(-1), node_mass(cable).reshape(-1)]))


def out_of_plane_node_linearisation(cable: Cable, eq: Equilibrium, disc: Discretisation) -> NodeLinearisation:
    """The out-of-plane `NodeLinearisation` about the planar equilibrium ``eq``, ``N = 3 size + 2``: the
    segments' (z, twist phi_x, bending phi_y) and the nodes' z, by autodiff of
    `spatial.spatial_node_energy` and `spatial.spatial_node_dissipation` (the nodes' in-plane
    displacement held at equilibrium: at a planar state the families decouple, as without masses)."""
    position, theta, _ = embed_planar(eq.coordinates)
    in_plane = joint_deflections(eq.coordinates, eq.stretch_m, cable, disc).support_m
    chain = 3 * disc.size

    def state(x):
        u = x[:chain].reshape(disc.size, 3)
        return (position.at[:, 2].set(u[:, 0]), theta, u[:, 1:]), jnp.concatenate([in_plane, x[chain:, None]], axis=1)

    def rates(v):
        u = v[:chain].reshape(disc.size, 3)
        return ((jnp.zeros_like(position).at[:, 2].set(u[:, 0]), jnp.zeros_like(theta), u[:, 1:]),
                jnp.concatenate([jnp.zeros_like(in_plane), v[chain:, None]], axis=1))

    rest, nodes = state(jnp.zeros(chain + 2))
    return _assemble(lambda x: spatial_node_energy(*state(x), eq.stretch_m, cable, disc, stacked=False),
                     lambda v: spatial_node_dissipation(rest, nodes, *rates(v), eq.stretch_m, cable, disc),
                     jnp.zeros(chain + 2),
                     jnp.concatenate([out_of_plane_mass(cable, disc).reshape(-1),
                                      node_mass(cable, ("z",)).reshape(-1)]))


def dense_pairs(lin: NodeLinearisation, chain: int):
    """All undamped pairs of ``lin`` (``eigh``): ``omega^2 (N,)`` as Rayleigh quotients (differentiable in
    K), mass-normalised shapes ``(N, N)`` (columns, no derivatives) and each pair's share of its kinetic
    energy in the node coordinates (those past the first ``chain``)."""
    scale = 1.0 / jnp.sqrt(lin.mass)
    _, vectors = sequential.eigh(scale[:, None] * lin.stiffness * scale[None, :])
    shapes = jax.lax.stop_gradient(scale[:, None] * vectors)
    omega2 = jnp.sum(shapes * (lin.stiffness @ shapes), axis=0) / jnp.sum(lin.mass[:, None] * shapes**2, axis=0)
    node_share = jnp.sum(lin.mass[chain:, None] * shapes[chain:] ** 2, axis=0)
    return omega2, shapes, node_share
