"""The lumped-segment model: kinematics, potential energy, dissipation, mass — the physics, written once.

State layout.  Generalised coordinates are the centre of mass G and the angle of each rigid segment,
``q`` of shape ``(size, 3)`` = ``(x_G [m], y_G [m], theta [rad])`` in the inertial frame (x along the span,
y up).  In these coordinates the kinetic energy of a rigid planar body is exactly
``m (xdot^2 + ydot^2) / 2 + J_G thetadot^2 / 2``, so the mass matrix is constant and diagonal (the paper's
body-frame gyrator terms of Eq. 8 vanish in inertial coordinates).

Joints.  Joint ``j`` (``0 <= j <= n``) links a left point to a right point: joint 0 links the left anchor to
B of segment 0, joint ``j`` links A of segment ``j-1`` to B of segment ``j`` (Eqs. 4-5), joint ``n`` links A of
the last segment to the right anchor.  The relative displacement right - left is expressed in the frame
of the segment to the right (Eq. 7); the wall joints use the frame of the segment they hold.  Each joint
carries an axial spring (local x), a shear spring (local y) and a torsional spring, each with a parallel
damper.  The wall joints stand for the half segment between the anchor and the first joint, so their
springs are twice as stiff (2 EA / l, ...): the axial compliance of the chain is then exactly L / EA for
every n.  A pinned end has no torsional spring at the wall; a clamped end has one of 2 EI / l.

Padding.  Arrays have a static length ``size``; only the first ``segment_count`` segments are real.  The
others are inert: decoupled from the chain, unit mass, stiffness -1, so their eigenvalues are exactly
-1 rad^2/s^2, below every real mode, and their equilibrium is q = 0.  One compiled program then serves
every segment count up to ``size``.

Supports.  The left anchor is at (0, 0), the right one at (span + stretch, 0).  Elastic supports
(`jaxcable.physics.supports`, `Cable`'s ``*_support_*`` fields) put springs and dampers between an anchor and
its wall joint; their massless node is eliminated exactly inside `joint_deflections`, so the coordinates
and every solver stay as they are.
"""

from __future__ import annotations

from typing import Literal, get_args

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .cable import Cable, SegmentConstants, require_float64, segment_constants
from .supports import ENDS, condense_walls, damping_name, stiffness_name, support_dissipation
from .trigonometry import sincos

__all__ = [
    "MAX_SEGMENTS",
    "END_CONDITIONS",
    "check_end_condition",
    "Discretisation",
    "discretise",
    "JointDeflections",
    "end_points",
    "anchors",
    "joint_points",
    "joint_deflections",
    "potential_energy",
    "dissipation",
    "mass_diagonal",
    "spring_energies",
    "kinetic_energy",
    "load_cell_force",
    "node_load_cell_force",
    "support_reaction",
    "support_reactions",
    "material_segment",
    "material_point",
    "point_force",
    "segment_mask",
    "joint_weights",
    "INERT_EIGENVALUE",
    "node_mask",
    "moving_node_cable",
    "node_springs",
    "node_anchors",
    "node_energy",
    "node_dissipation",
    "node_mass",
]

#: The most segments a chain may have: counts are int32 on the device and every solver's memory grows
#: with n, so a larger count is refused before anything is computed.
MAX_SEGMENTS = 1_000_000

#: How a chain's ends are held (3-D; in the plane both pinned kinds are the same pin):
#: ``"pinned"``: a ball joint whose twist is held as the twist component of the end's rotation vector
#: relative to the wall: axisymmetric about the chord (the wind's swung cable is exact with it), but at a
#: sagged end, inclined by theta, the axis it holds lies halfway between the span and the end tangent,
#: so it couples the twist to the bending out of the plane by theta / 2, and the torsional modes of a
#: sagged cable converge slowly in n (benchmarks/DECISIONS.md#end-twist);
#: ``"pinned_cardan"``: a universal (Cardan) joint: the end turns freely about the wall's z axis and
#: then about the turned y axis, and its twist about the cable's own axis is held (the z-y-x twist angle
#: of the end segment relative to the wall): no coupling in the vertical plane, torsional modes of order 2
#: in n, but not axisymmetric about the chord (a swung cable is then twisted at its ends);
#: ``"clamped"``: every rotation held (twist and both bendings).
EndCondition = Literal["pinned", "pinned_cardan", "clamped"]
END_CONDITIONS: tuple[str, ...] = get_args(EndCondition)
#: Eigenvalue (rad^2/s^2) of every coordinate of an inert padding segment.
INERT_EIGENVALUE = -1.0


class Discretisation(eqx.Module):
    """How the cable is cut: ``segment_count`` real segments in arrays of static length ``size``.

    ``segment_count`` is a traced integer (so padded batches mix counts in one program); ``size`` and
    ``end_condition`` set shapes and code paths and are static.
    """

    segment_count: jax.Array
    size: int = eqx.field(static=True)
    end_condition: EndCondition = eqx.field(static=True, default="pinned")


def discretise(
    segment_count: int, size: int | None = None, end_condition: EndCondition = "pinned"
) -> Discretisation:
    """Build a `Discretisation`, checking the configuration (and that JAX runs in float64) before anything
    is traced."""
    require_float64()
    if isinstance(segment_count, jax.core.Tracer):
        if size is None:
            raise ValueError("size must be given when segment_count is traced")
    else:
        if int(segment_count) != segment_count or not 2 <= int(segment_count) <= MAX_SEGMENTS:
            raise ValueError(f"segment_count={segment_count!r} is invalid: it must be an integer from 2 to "
                             f"{MAX_SEGMENTS:,}")
        segment_count = int(segment_count)
    size = segment_count if size is None else size
    if int(size) != size or (not isinstance(segment_count, jax.core.Tracer) and size < segment_count):
        raise ValueError(f"size={size!r} is invalid: it must be an integer >= segment_count")
    check_end_condition(end_condition)
    # a numpy scalar is still a dynamic (traced) leaf for filter_jit, without a device transfer per call
    count = segment_count if isinstance(segment_count, jax.core.Tracer) else np.int32(segment_count)
    return Discretisation(count, int(size), end_condition)


def check_end_condition(end_condition) -> None:
    """ValueError naming ``end_condition`` unless it is one of `END_CONDITIONS`."""
    if end_condition not in END_CONDITIONS:
        raise ValueError(f"end_condition={end_condition!r} is invalid: use one of {', '.join(END_CONDITIONS)}")


class JointDeflections(eqx.Module):
    """Spring deflections of the ``size + 1`` joints, shape ``(size + 1,)`` each.

    axial_m, shear_m: relative displacement of the right point from the left point in the joint frame
    [m] (axial > 0 is extension); bend_rad: relative rotation right minus left [rad].  At the two wall
    joints these are the joint's own share when the support is elastic (`jaxcable.physics.supports`);
    support_m ``(2, 2)``: the left and right support nodes' displacement (x, y) [m] and support_rad ``(2,)``
    their rotation [rad] (zero for rigid supports); support_energy_j: the support springs' energy [J].
    """

    axial_m: jax.Array
    shear_m: jax.Array
    bend_rad: jax.Array
    support_m: jax.Array
    support_rad: jax.Array
    support_energy_j: jax.Array


def segment_mask(disc: Discretisation) -> jax.Array:
    """Bool ``(size,)``: True for real segments."""
    return jnp.arange(disc.size) < disc.segment_count


def joint_weights(disc: Discretisation):
    """Per-joint multipliers ``(size + 1,)`` of the segment spring constants: (translational, torsional)."""
    j = jnp.arange(disc.size + 1)
    active = j <= disc.segment_count
    end = (j == 0) | (j == disc.segment_count)
    translational = jnp.where(end, 2.0, 1.0) * active
    wall_torsion = 2.0 if disc.end_condition == "clamped" else 0.0  # a pin of either kind bends freely
    torsional = jnp.where(end, wall_torsion, 1.0) * active
    return translational, torsional


def end_points(q: jax.Array, length_m) -> tuple[jax.Array, jax.Array]:
    """Points A (right end) and B (left end) of each segment, each ``(size, 2)`` [m] (Eqs. 4-5)."""
    half = 0.5 * length_m * jnp.stack(sincos(q[:, 2]), axis=-1)
    return q[:, :2] + half, q[:, :2] - half


def anchors(cable: Cable, stretch_m) -> tuple[jax.Array, jax.Array]:
    """Left and right anchor positions ``(2,)`` [m]."""
    zero = jnp.zeros_like(stretch_m)
    return jnp.stack([zero, zero]), jnp.stack([cable.span_m + stretch_m, zero])


def joint_points(q, stretch_m, cable: Cable, disc: Discretisation, supports=None) -> tuple[jax.Array, jax.Array]:
    """The two points ``(size + 1, 2)`` [m] each joint links: left (anchor, A_0, ...) and right (B_0, ...,
    anchor at joint n).  ``supports``: the anchors ``(left (2,), right (2,))`` [m], default `anchors`."""
    n = disc.segment_count
    a, b = end_points(q, segment_constants(cable, n).length_m)
    left_anchor, right_anchor = anchors(cable, stretch_m) if supports is None else supports
    j = jnp.arange(disc.size + 1)
    left = jnp.concatenate([left_anchor[None], a], axis=0)  # joint j: wall, A_0, ..., A_{size-1}
    right = jnp.concatenate([b, right_anchor[None]], axis=0)  # joint j: B_0, ..., B_{size-1}, wall
    return left, jnp.where((j == n)[:, None], right_anchor, right)


def joint_deflections(q, stretch_m, cable: Cable, disc: Discretisation, supports=None) -> JointDeflections:
    """Deflections of all joints for coordinates ``q (size, 3)`` and end stretch ``stretch_m`` [m] (or the
    anchor positions ``supports``, see `joint_points`)."""
    n = disc.segment_count
    left, right = joint_points(q, stretch_m, cable, disc, supports)
    j = jnp.arange(disc.size + 1)
    theta = q[:, 2]
    theta_right = jnp.concatenate([theta, jnp.zeros(1)])  # segment to the right of joint j (0 at a wall)
    theta_left = jnp.concatenate([jnp.zeros(1), theta])  # segment to the left of joint j
    theta_right = jnp.where(j == n, 0.0, theta_right)
    delta = right - left
    # the frame's cos and sin from the segments' (`sincos`, as `end_points` reads them): no second evaluation
    wall = jnp.array([1.0, 0.0])[:, None]
    segment = jnp.stack(sincos(theta))
    right_of, left_of = jnp.concatenate([segment, wall], axis=1), jnp.concatenate([wall, segment], axis=1)
    c, s = jnp.where(j == n, left_of, right_of)
    axial = c * delta[:, 0] + s * delta[:, 1]
    shear = -s * delta[:, 0] + c * delta[:, 1]
    bend = theta_right - theta_left
    # the wall joints in series with the elastic supports (exact: the massless support node eliminated);
    # a support left unset (None) traces nothing here
    seg = segment_constants(cable, n)
    translational, torsional = joint_weights(disc)
    walls = (0, n)

    def rotation_2d(j_wall):
        return jnp.stack([jnp.stack([c[j_wall], -s[j_wall]]), jnp.stack([s[j_wall], c[j_wall]])])

    translation, nodes, e_t = condense_walls(
        cable, ("x", "y"), jnp.stack([axial, shear], axis=1), walls,
        lambda j_wall: translational[j_wall] * jnp.stack([seg.axial_n_m, seg.shear_n_m]), rotation_2d)
    turned, turns, e_r = condense_walls(cable, ("rz",), bend[:, None], walls,
                                        lambda j_wall: (torsional[j_wall] * seg.bending_n_m)[None],
                                        lambda j_wall: jnp.eye(1))
    axial, shear, bend, turns, energy = translation[:, 0], translation[:, 1], turned[:, 0], turns[:, 0], e_t + e_r
    return JointDeflections(axial, shear, bend, nodes, turns, energy)


def _joint_energy(defl: JointDeflections, k_axial, k_shear, k_bend, disc: Discretisation):
    translational, torsional = joint_weights(disc)
    return 0.5 * jnp.sum(
        translational * (k_axial * defl.axial_m**2 + k_shear * defl.shear_m**2)
        + torsional * k_bend * defl.bend_rad**2
    )


def _support_damping(rates: JointDeflections, cable: Cable):
    """Dissipation [W] of the support dampers at the support nodes' rates (`JointDeflections` of rates)."""
    return support_dissipation(cable, ("x", "y"), rates.support_m) + support_dissipation(cable, ("rz",),
                                                                                         rates.support_rad[:, None])


def spring_energies(defl: JointDeflections, cable: Cable, disc: Discretisation) -> jax.Array:
    """Energy ``(3,)`` [J] stored in the axial, shear and torsional springs of all joints at ``defl``."""
    seg = segment_constants(cable, disc.segment_count)
    translational, torsional = joint_weights(disc)
    return 0.5 * jnp.stack([
        jnp.sum(translational * seg.axial_n_m * defl.axial_m**2),
        jnp.sum(translational * seg.shear_n_m * defl.shear_m**2),
        jnp.sum(torsional * seg.bending_n_m * defl.bend_rad**2),
    ])


def potential_energy(q, stretch_m, cable: Cable, disc: Discretisation, supports=None) -> jax.Array:
    """Total potential energy [J]: axial, shear and bending springs, gravity, and the inert padding.

    ``supports`` (optional): the anchor positions ``(left (2,), right (2,))`` [m] instead of those of
    ``stretch_m``; the support reactions are the energy's derivatives with respect to them."""
    seg: SegmentConstants = segment_constants(cable, disc.segment_count)
    defl = joint_deflections(q, stretch_m, cable, disc, supports)
    springs = _joint_energy(defl, seg.axial_n_m, seg.shear_n_m, seg.bending_n_m, disc) + defl.support_energy_j
    real = segment_mask(disc)
    gravity = seg.mass_kg * cable.gravity_m_s2 * jnp.sum(jnp.where(real, q[:, 1], 0.0))
    inert = 0.5 * INERT_EIGENVALUE * jnp.sum(jnp.where(real[:, None], 0.0, q**2))
    return springs + gravity + inert


def dissipation(q, q_dot, stretch_m, cable: Cable, disc: Discretisation, stretch_rate_m_s=0.0):
    """Rayleigh dissipation function [W]: half the power lost in the parallel dampers and in the
    mass-proportional damping (a force -alpha m v on each centre of mass).

    Each damper sees the rate of change of its spring's deflection, obtained by forward-mode autodiff of
    `joint_deflections`; generalised damping forces are ``-d dissipation / d q_dot``.
    """
    _, rates = jax.jvp(
        lambda qq, ss: joint_deflections(qq, ss, cable, disc),
        (q, jnp.asarray(stretch_m, dtype=q.dtype)),
        (q_dot, jnp.asarray(stretch_rate_m_s, dtype=q.dtype)),
    )
    return _damper_dissipation(rates, q_dot, cable, disc)


def _damper_dissipation(rates: JointDeflections, q_dot, cable: Cable, disc: Discretisation):
    """The joint and support dampers' dissipation at the deflections' ``rates`` and the air damping's at
    the segments' velocities ``q_dot`` [W]."""
    seg = segment_constants(cable, disc.segment_count)
    joints = _joint_energy(rates, seg.axial_damping_n_s_m, seg.shear_damping_n_s_m, seg.bending_damping_n_m_s, disc)
    joints = joints + _support_damping(rates, cable)
    translation = jnp.sum(jnp.where(segment_mask(disc)[:, None], q_dot[:, :2] ** 2, 0.0))
    return joints + 0.5 * cable.mass_damping_1_s * seg.mass_kg * translation


def node_mask(cable: Cable, dofs=("x", "y")) -> np.ndarray:
    """Static bool ``(2, len(dofs))``: which translations of the left and right support node are
    coordinates of their own -- at an end with a support mass, each translation with a set (finite) spring;
    the rest (no mass, or a rigid direction) stay where `joint_deflections` puts them."""
    return np.array([[getattr(cable, f"{end}_support_mass_kg") is not None
                      and getattr(cable, stiffness_name(end, dof)) is not None for dof in dofs] for end in ENDS])


def moving_node_cable(cable: Cable, dofs=("x", "y")) -> Cable:
    """``cable`` with the springs and dampers of the moving node translations (`node_mask`) unset: the
    wall joint then ends at the node itself, whose springs `node_energy` adds."""
    mask = node_mask(cable, dofs)
    names = [name for (side, end) in enumerate(ENDS) for (i, dof) in enumerate(dofs) if mask[side, i]
             for name in (stiffness_name(end, dof), damping_name(end, dof))]
    return eqx.tree_at(lambda c: [getattr(c, name) for name in names], cable, [None] * len(names),
                       is_leaf=lambda x: x is None)


def node_springs(cable: Cable, nodes, dofs=("x", "y"), kind: str = "stiffness"):
    """Half the sum of the moving node translations' springs (``kind="stiffness"``) or dampers
    (``"damping"``) times ``nodes (2, len(dofs))`` squared: their energy [J] or dissipation [W]; the
    inert entries (not moving) carry ``-nodes^2 / 2`` (eigenvalue -1, like padding) for the stiffness."""
    mask = node_mask(cable, dofs)
    total = 0.0
    for side, end in enumerate(ENDS):
        for i, dof in enumerate(dofs):
            if mask[side, i]:
                value = getattr(cable, (stiffness_name if kind == "stiffness" else damping_name)(end, dof))
                total = total + (0.0 if value is None else 0.5 * value * nodes[side, i] ** 2)
            elif kind == "stiffness":
                total = total + 0.5 * INERT_EIGENVALUE * nodes[side, i] ** 2
    return total


def node_anchors(cable: Cable, stretch_m, nodes) -> tuple[jax.Array, jax.Array]:
    """Where the wall joints end with the support nodes moved: the anchors (`anchors`) displaced by the
    moving entries (`node_mask`) of ``nodes (2, 2)`` [m], as ``(left (2,), right (2,))`` [m] for the
    ``supports`` argument of `potential_energy`, `joint_deflections` and `load_cell_force`."""
    left, right = anchors(cable, jnp.asarray(stretch_m, dtype=nodes.dtype))
    moved = jnp.where(node_mask(cable), nodes, 0.0)
    return left + moved[0], right + moved[1]


def node_energy(q, nodes, stretch_m, cable: Cable, disc: Discretisation) -> jax.Array:
    """`potential_energy` [J] with the moving support-node translations as coordinates: ``nodes (2, 2)``
    [m], the left and right node's (x, y) displacement from its anchor (entries that do not move, see
    `node_mask`, are inert).  At the condensed nodes (`JointDeflections.support_m`) it equals
    `potential_energy`, and its gradient in ``nodes`` vanishes (tested).  The node mass's weight is the
    support's (`jaxcable.physics.supports`): it does not enter."""
    chain = potential_energy(q, stretch_m, moving_node_cable(cable), disc, node_anchors(cable, stretch_m, nodes))
    return chain + node_springs(cable, nodes)


def node_dissipation(q, nodes, q_dot, node_rates, stretch_m, cable: Cable, disc: Discretisation) -> jax.Array:
    """`dissipation` [W] with the moving support-node translations as coordinates (``nodes``, their rates
    ``node_rates``, each ``(2, 2)`` [m, m/s]; see `node_energy`): the wall joints' dampers see the node's
    motion, the node's own dampers its rate."""
    free = moving_node_cable(cable)

    def deflections(qq, uu):
        return joint_deflections(qq, stretch_m, free, disc, node_anchors(cable, stretch_m, uu))

    _, rates = jax.jvp(deflections, (q, nodes), (q_dot, node_rates))
    return _damper_dissipation(rates, q_dot, free, disc) + node_springs(cable, node_rates, kind="damping")


def node_mass(cable: Cable, dofs=("x", "y")) -> jax.Array:
    """Mass ``(2, len(dofs))`` [kg] of the node coordinates: the support mass where the node moves, 1 for
    the inert entries."""
    mask = node_mask(cable, dofs)
    masses = [getattr(cable, f"{end}_support_mass_kg") for end in ENDS]
    return jnp.stack([jnp.where(mask[side], 1.0 if m is None else m, 1.0) for side, m in enumerate(masses)])


def mass_diagonal(cable: Cable, disc: Discretisation) -> jax.Array:
    """Diagonal of the constant mass matrix, ``(size, 3)``: (m, m, J_G) [kg, kg, kg m^2]; 1 when inert."""
    seg = segment_constants(cable, disc.segment_count)
    real = segment_mask(disc)[:, None]
    per_segment = jnp.stack([seg.mass_kg, seg.mass_kg, seg.inertia_kg_m2])
    return jnp.where(real, per_segment[None, :], 1.0)


def kinetic_energy(v, cable: Cable, disc: Discretisation) -> jax.Array:
    """Kinetic energy [J] of the generalised velocities ``v (size, 3)``: sum of m (xdot^2 + ydot^2) / 2 +
    J_G thetadot^2 / 2 over the real segments (the mass matrix is `mass_diagonal`)."""
    real = segment_mask(disc)[:, None]
    return 0.5 * jnp.sum(jnp.where(real, mass_diagonal(cable, disc) * v**2, 0.0))


def support_reactions(q, stretch_m, cable: Cable, disc: Discretisation, supports=None) -> tuple[jax.Array, jax.Array]:
    """Forces ``(2,)`` [N] that the cable pulls on the left and on the right anchor with, in the inertial
    frame: minus the derivative of `potential_energy` with respect to each anchor's position
    (``supports``: the anchor positions, default `anchors`; see `potential_energy`)."""
    supports = anchors(cable, jnp.asarray(stretch_m, dtype=q.dtype)) if supports is None else supports
    left, right = jax.grad(lambda s: potential_energy(q, stretch_m, cable, disc, s))(supports)
    return -left, -right


def support_reaction(q, stretch_m, cable: Cable, disc: Discretisation) -> jax.Array:
    """Force ``(2,)`` [N] that the cable pulls on the left anchor with, in the inertial frame.

    Its x component is the horizontal tension H of suspended-cable theory; its y component is (minus) the
    vertical support reaction.
    """
    return support_reactions(q, stretch_m, cable, disc)[0]


def load_cell_force(q, stretch_m, cable: Cable, disc: Discretisation, supports=None) -> jax.Array:
    """What the in-line load cell at the left end reads [N]: the left support reaction along the axis of
    the first segment (the axial force of the wall joint); ``supports`` as in `support_reactions`."""
    theta0 = q[0, 2]
    pull = support_reactions(q, stretch_m, cable, disc, supports)[0]
    return jnp.dot(pull, jnp.stack([jnp.cos(theta0), jnp.sin(theta0)]))


def node_load_cell_force(q, nodes, stretch_m, cable: Cable, disc: Discretisation) -> jax.Array:
    """`load_cell_force` [N] with the moving support-node translations as coordinates (``nodes (2, 2)``
    [m], see `node_energy`): the left wall joint, which ends at the moved node, pulls on it along the
    axis of the first segment.  At the condensed nodes it equals `load_cell_force` (tested)."""
    return load_cell_force(q, stretch_m, moving_node_cable(cable), disc, node_anchors(cable, stretch_m, nodes))


def material_segment(arclength_m, cable: Cable, disc: Discretisation) -> tuple[jax.Array, jax.Array]:
    """The segment ``i = floor(s / l)`` (int32) that holds the material point at arclength ``s`` [m] and the
    point's distance ``s - (i + 1/2) l`` [m] from that segment's centre along its axis (see
    `material_point` for the tie rule at a joint)."""
    length = segment_constants(cable, disc.segment_count).length_m
    index = jnp.clip(jnp.floor(arclength_m / length + 1e-9), 0, disc.segment_count - 1).astype(jnp.int32)
    return index, arclength_m - (index + 0.5) * length


def material_point(q, arclength_m, cable: Cable, disc: Discretisation) -> jax.Array:
    """Position ``(2,)`` [m] of the material point at arclength ``arclength_m`` [m] (along the unstretched
    cable from the left support) for coordinates ``q``: on segment ``i = floor(s / l)``, at ``s - (i + 1/2) l``
    from its centre along its axis.

    A point on a joint (within 1e-9 of a segment length) belongs to the segment on its right: the two
    segment ends there are distinct points joined by the axial and shear springs, and a tie left to
    round-off would pick either end depending on how the division was compiled (their accelerations differ
    by the kHz spring modes).
    """
    index, offset = material_segment(arclength_m, cable, disc)
    x, y, theta = q[index, 0], q[index, 1], q[index, 2]
    return jnp.stack([x + offset * jnp.cos(theta), y + offset * jnp.sin(theta)])


def point_force(q, force_n, arclength_m, cable: Cable, disc: Discretisation) -> jax.Array:
    """Generalised force ``(size, 3)`` of a force ``force_n (2,)`` [N] (inertial frame) applied at the
    material point ``arclength_m``: the gradient of its virtual work."""
    return jax.grad(lambda qq: jnp.dot(force_n, material_point(qq, arclength_m, cable, disc)))(q)
