"""Elastic supports: the anchors held by springs and dampers instead of rigidly, condensed exactly.

Each end of the cable is held by a support with three translational springs (x along the span, y up, z
across; stiffness [N/m]) and three rotational ones (rx about the span axis -- the twist --, ry about the
vertical, rz about the lateral axis -- in-plane bending; [N m/rad]), each with a parallel damper
([N s/m], [N m s/rad]).  They are `Cable` fields (`SUPPORT_FIELDS`: ``left_support_x_stiffness_n_m``, ...),
traced like every other parameter, so they can be swept, sampled and calibrated.  Their default, None, is
a rigid, undamped support that adds nothing to the traced program; ``inf`` is rigid too, traced.

The support node is massless, so it sits where the springs on its two sides balance: the wall joint's
springs (stiffness ``K``, diagonal in the joint frame) in series with the support's (compliance ``C``,
diagonal in the inertial frame, rotated into the joint frame).  Both sets are linear in the node's
position, so the node is eliminated exactly: for a total deflection ``d`` of anchor to cable end, the joint
keeps ``d_j = (I + C K)^-1 d`` and the support takes ``u = C K d_j``; the energy is the joint's
``d_j^T K d_j / 2`` plus the support's ``f^T C f / 2`` with ``f = K d_j`` the force through both.
In compliance form a rigid support (``C = 0``) is the wall joint unchanged, and every derivative (forces,
reactions, the load cell, the tangent stiffness) stays autodiff of one energy.  A rotational spring acts in
series with the wall joint's rotational spring, so it matters where that joint carries a moment: the twist
(restrained at every end) and, at a clamped end, the bendings; at a pinned end the bending springs of the
support carry nothing.

The dampers see the rate of the node's motion ``u`` in the inertial frame (the node follows the springs:
exact to first order in the damping, the order of the modal damping ratios).

A support *mass* (``left_support_mass_kg``, ``right_support_mass_kg``: a point mass at the node, the same
in x, y and z; a pole's modal mass, a fitting, a load cell on a sledge) makes the node a degree of freedom
of its own: it can no longer sit where the springs balance.  The statics do not change (at rest the node
sits where it balances, the condensed state above; the anchor is where the node sits under its own
weight, so the mass's weight is the support's and does not load the cable), and the modes (planar and
3-D, `jaxcable.solvers.support_modes`) take the node's translations as coordinates beside the segments'
-- each translation with a finite spring; one left rigid (None) stays at the anchor.  The node's
rotations stay condensed (a support's rotary inertia is not modelled).  So do the time responses: the
linearised one (`dynamics.linear_response`, the same node linearisations) and the nonlinear one
(`dynamics.simulate`: the nodes' translations beside the segments' coordinates, forces by autodiff of
the same node energy and dissipation, `jaxcable.physics.chains`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["SUPPORT_FIELDS", "SUPPORT_STIFFNESS_FIELDS", "SUPPORT_DAMPING_FIELDS", "SUPPORT_MASS_FIELDS", "ENDS",
           "TRANSLATIONS", "ROTATIONS", "support_compliance", "support_damping", "series_deflection", "condense_walls",
           "support_dissipation", "support_masses", "check_support_masses", "SUPPORT_MASS_MAX_SEGMENTS",
           "stiffness_name", "damping_name", "OUT_OF_PLANE_SUPPORT_FIELDS", "planar_ignored_fields"]

ENDS = ("left", "right")
TRANSLATIONS = ("x", "y", "z")
ROTATIONS = ("rx", "ry", "rz")


def stiffness_name(end: str, dof: str) -> str:
    return f"{end}_support_{dof}_stiffness_" + ("n_m" if dof in TRANSLATIONS else "n_m_rad")


def damping_name(end: str, dof: str) -> str:
    return f"{end}_support_{dof}_damping_" + ("n_s_m" if dof in TRANSLATIONS else "n_m_s_rad")


#: The `Cable` fields of the supports: stiffnesses (positive, ``inf`` = rigid) and dampers (>= 0); None
#: (the default) leaves one rigid and undamped.
SUPPORT_STIFFNESS_FIELDS = tuple(stiffness_name(e, d) for e in ENDS for d in TRANSLATIONS + ROTATIONS)
SUPPORT_DAMPING_FIELDS = tuple(damping_name(e, d) for e in ENDS for d in TRANSLATIONS + ROTATIONS)
#: The support nodes' point masses [kg] (positive; None, the default: a massless node, condensed).
SUPPORT_MASS_FIELDS = tuple(f"{e}_support_mass_kg" for e in ENDS)
SUPPORT_FIELDS = SUPPORT_STIFFNESS_FIELDS + SUPPORT_DAMPING_FIELDS + SUPPORT_MASS_FIELDS
#: The support springs and dampers that act only out of the (x, y) plane: the lateral translation z, the
#: twist rx and the out-of-plane rotation ry.  The planar model has none of these motions.
OUT_OF_PLANE_SUPPORT_FIELDS = tuple(name(e, d) for name in (stiffness_name, damping_name) for e in ENDS
                                    for d in ("z", "rx", "ry"))


def planar_ignored_fields(cable) -> list[str]:
    """The fields of ``cable`` set to values that the planar model cannot feel (a z spring, a twist
    damper, a torsion damper): a run of the planar model should say so rather than ignore them."""
    names = [f for f in OUT_OF_PLANE_SUPPORT_FIELDS if getattr(cable, f) is not None]
    damping = getattr(cable, "torsional_damping_n_m2_s", None)
    if damping is not None and not isinstance(damping, jax.core.Tracer) and np.any(np.asarray(damping) != 0):
        names.append("torsional_damping_n_m2_s")
    return names


def support_masses(cable) -> tuple:
    """The ends (of `ENDS`) whose support node has a mass, in order (static: decided by which fields are
    set, so the set of coordinates is a shape)."""
    return tuple(end for end, name in zip(ENDS, SUPPORT_MASS_FIELDS, strict=True) if getattr(cable, name) is not None)


#: Support masses make the modal problem dense (`jaxcable.solvers.support_modes`, O(n^3)): at most this
#: many (padded) segments.
SUPPORT_MASS_MAX_SEGMENTS = 200


def check_support_masses(cable, size: int) -> None:
    """One-line ValueError (before tracing) for support masses on a chain whose padded ``size`` exceeds
    `SUPPORT_MASS_MAX_SEGMENTS` (their modes are solved densely).  Nothing when no support mass is set."""
    ends = support_masses(cable)
    if ends and size > SUPPORT_MASS_MAX_SEGMENTS:
        raise ValueError(f"{ends[0]}_support_mass_kg is invalid with segment_count={size!r}: the modes with support "
                         f"masses are solved densely, for at most {SUPPORT_MASS_MAX_SEGMENTS} segments")


def support_compliance(cable, end: str, dofs):
    """Compliances ``(len(dofs),)`` [m/N or rad/(N m)] of the ``end`` support in ``dofs``: 1 / stiffness,
    0 for a rigid (infinite or unset) one; None when every one of them is unset (nothing to condense: the
    traced program is the rigid one)."""
    values = [getattr(cable, stiffness_name(end, d)) for d in dofs]
    if all(v is None for v in values):
        return None
    return jnp.stack([jnp.zeros(()) if v is None else 1.0 / v for v in values])


def support_damping(cable, end: str, dofs):
    """Damper constants ``(len(dofs),)`` [N s/m or N m s/rad] of the ``end`` support in ``dofs`` (0 where
    unset); None when none is set."""
    values = [getattr(cable, damping_name(end, d)) for d in dofs]
    if all(v is None for v in values):
        return None
    return jnp.stack([jnp.zeros(()) if v is None else v for v in values])


def series_deflection(total, stiffness, compliance, frame):
    """The wall joint's share of a deflection with a support in series.

    ``total (k,)``: deflection of the cable end from the anchor in the joint frame; ``stiffness (k,)``: the
    wall joint's springs there; ``compliance (k,)``: the support's, in the inertial frame; ``frame (k, k)``:
    the joint frame's axes as columns in the inertial frame.  Returns ``(joint (k,), support (k,),
    support_energy)``: the joint's deflection, the support node's displacement in the inertial frame and
    the support springs' energy [J].  ``compliance=None`` (no support spring set): the rigid wall joint,
    ``(total, 0, 0)``, with nothing traced."""
    if compliance is None:
        return total, jnp.zeros_like(total), 0.0
    local = frame.T @ (compliance[:, None] * frame)  # C in the joint frame
    joint = _solve_small(jnp.eye(total.shape[0]) + local * stiffness[None, :], total)
    force = stiffness * joint
    return joint, compliance * (frame @ force), 0.5 * force @ (local @ force)


def condense_walls(cable, dofs, deflection, walls, wall_stiffness, wall_frame):
    """The two wall joints of ``deflection (size + 1, k)`` (the joints' deflections in components ``dofs``)
    in series with the supports' springs in ``dofs``, by `series_deflection`.

    ``walls = (0, n)``: the wall joints' indices; ``wall_stiffness(j) (k,)`` and ``wall_frame(j) (k, k)``:
    the wall joint's springs and its frame's axes (see `series_deflection`), called only for an end whose
    support sets a spring in ``dofs`` (an unset end traces nothing).  Returns ``(deflection, nodes (2, k),
    energy)``: the deflections with the walls' shares, the left and right support nodes' displacement in
    the inertial frame and the support springs' energy [J]."""
    j = jnp.arange(deflection.shape[0])
    nodes, energy = jnp.zeros((2, len(dofs))), 0.0
    for side, (end, j_wall) in enumerate(zip(ENDS, walls, strict=True)):
        compliance = support_compliance(cable, end, dofs)
        if compliance is None:
            continue
        joint, node, e = series_deflection(deflection[j_wall], wall_stiffness(j_wall), compliance,
                                           wall_frame(j_wall))
        deflection = jnp.where((j == j_wall)[:, None], joint[None], deflection)
        sign = 1.0 if end == "left" else -1.0  # the right node moves opposite to right-minus-left
        nodes, energy = nodes.at[side].set(sign * node), energy + e
    return deflection, nodes, energy


def support_dissipation(cable, dofs, node_rates):
    """Dissipation [W] of the supports' dampers in ``dofs`` at the left and right nodes' rates
    ``node_rates (2, k)`` (0 where no damper is set)."""
    total = 0.0
    for side, end in enumerate(ENDS):
        damping = support_damping(cable, end, dofs)
        if damping is not None:
            total = total + 0.5 * jnp.sum(damping * node_rates[side] ** 2)
    return total


def _solve_small(matrix, rhs):
    """``matrix^-1 rhs`` for a 1 x 1, 2 x 2 or 3 x 3 system by Cramer's rule: elementwise arithmetic,
    which compiles and differentiates (inside Hessians, vmap and forward-mode Jacobians) far more cheaply
    than a LAPACK call; these systems are ``I + C K`` with ``C K`` >= 0, well conditioned."""
    size = rhs.shape[0]
    if size == 1:
        return rhs / matrix[0, 0]
    if size == 2:
        (a, b), (c, d) = matrix[0], matrix[1]
        return jnp.stack([d * rhs[0] - b * rhs[1], a * rhs[1] - c * rhs[0]]) / (a * d - b * c)
    columns = [matrix[:, i] for i in range(3)]
    det = jnp.dot(columns[0], jnp.cross(columns[1], columns[2]))
    replaced = [jnp.dot(rhs, jnp.cross(columns[1], columns[2])), jnp.dot(columns[0], jnp.cross(rhs, columns[2])),
                jnp.dot(columns[0], jnp.cross(columns[1], rhs))]
    return jnp.stack(replaced) / det
