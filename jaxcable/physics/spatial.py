"""The chain in three dimensions: the planar model's segments free to leave their plane and to twist.

State.  Each segment has its centre ``(x, y, z)`` [m] (x along the span, y up, z across) and an
orientation, the unit quaternion ``Q_i = Q_z(theta_i) (x) Q_y(phi_y,i) (x) Q_x(phi_x,i)``: the planar
model's in-plane angle ``theta``, then in the body frame a bending out of the plane ``phi_y`` and, last, a
twist ``phi_x`` about the segment's own axis, each of the two in the Cayley form ``Q_y(phi_y) =
normalise(1, 0, phi_y / 2, 0)``, ``Q_x(phi_x) = normalise(1, phi_x / 2, 0, 0)`` (a turn by
``2 atan(phi / 2)``).  Why this parametrisation: it is smooth and differentiable everywhere the cable goes
(no rotation logarithm's 0 / 0 at a straight cable; its one singular place, a bending of 90 degrees out of
the plane, is no cable's), it is the planar model exactly at ``z = phi = 0``, and the mass matrix there is
diagonal: ``m`` for x, y, z, ``J_G`` (Eq. 3) for theta and phi_y, ``m d^2 / 8`` for the twist phi_x.  At an
equilibrium, where every generalised force vanishes, the tangent stiffness and so the modes do not depend
on the choice of coordinates.  The twist comes last so that a change of ``phi_x`` turns the segment about
its own axis alone, whatever its other angles: its ends do not move, and the twist's generalised force is
the torque about the axis (with the simultaneous form ``normalise(1, phi_x / 2, phi_y / 2, 0)`` it was
not, and the constant-mass time responses diverged: benchmarks/DECISIONS.md#twist-last).

Joints.  As in the plane (`model`): joint ``j`` links A of segment ``j - 1`` (or the left anchor) to B of
segment ``j`` (or the right anchor); the relative displacement, in the frame of the segment to the right
(the left one at the right wall), loads an axial spring (local x) and two shear springs (local y, z);
the relative rotation ``Q_left^* Q_right``, as a rotation vector in the left frame, loads a torsion spring
(GJ / l, about local x) and two bending springs (EI / l about local y and z), each with a parallel
damper.  The wall joints' translational springs are doubled (the half segment to the anchor), as in the
plane.  End conditions (`physics.model.EndCondition`): *pinned* is a ball joint whose twist is restrained
(2 GJ / l at the wall: a cable clamp or dead-end grip does not let the cable turn about its axis, and a
free twist would add a zero-frequency rigid rotation), as the twist component of the wall joint's
rotation vector; *pinned_cardan* restrains instead the twist about the end segment's own axis (a
universal joint); *clamped* also restrains both bendings (2 EI / l).  Elastic supports put
the `jaxcable.physics.supports` springs and dampers in series with the wall joints.

Everything else (forces, the tangent stiffness, damping and mass matrices) is autodiff of
`spatial_energy` and `spatial_dissipation`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from . import rotations as rot
from .cable import Cable, segment_constants
from .model import (
    Discretisation,
    anchors,
    joint_weights,
    material_segment,
    moving_node_cable,
    node_mask,
    node_springs,
    segment_mask,
)
from .rotations import body_angular_velocity, orientation, orientation_angles, rotation_vector
from .supports import ROTATIONS, TRANSLATIONS, condense_walls, support_dissipation
from .trigonometry import materialised

__all__ = ["spatial_energy", "spatial_dissipation", "spatial_node_energy", "spatial_node_dissipation", "spatial_forces",
           "spatial_deflections", "out_of_plane_mass", "embed_planar", "rotation_vector", "orientation",
           "orientation_angles", "spatial_material_point", "spatial_load_cell_force", "spatial_node_load_cell_force",
           "spatial_kinetic_energy", "kinetic_energy_parts", "body_angular_velocity", "rotary_inertia"]

# The kinematics are written on components (`jaxcable.physics.rotations`), and the chain's coordinates are
# stacked as rows ``(6, size)`` (x, y, z, theta, phi_x, phi_y).


def _unstack(stacked):
    """The rows of ``stacked (k, ...)`` as a tuple, by `jnp.split`: its transpose is one concatenation,
    where indexing each row transposes to a padded array per row."""
    return tuple(jnp.squeeze(row, 0) for row in jnp.split(stacked, stacked.shape[0]))


def embed_planar(q):
    """The 3-D state ``(position (size, 3), theta (size,), phi (size, 2))`` of planar coordinates
    ``q (size, 3)``: z = 0, no twist, no out-of-plane rotation."""
    size = q.shape[0]
    return jnp.concatenate([q[:, :2], jnp.zeros((size, 1))], axis=1), q[:, 2], jnp.zeros((size, 2))


def _rows(state):
    """``(6, size)``: the rows x, y, z, theta, phi_x, phi_y of a 3-D state."""
    position, theta, phi = state
    return jnp.concatenate([position.T, theta[None], phi.T], axis=0)


def _state(rows):
    """The 3-D state of ``rows (6, size)`` (the inverse of `_rows`)."""
    position, theta, phi = jnp.split(rows, [3, 4])
    return position.T, jnp.squeeze(theta, 0), phi.T


def _neighbours(quaternion, a, b, left_anchor, right_anchor, at_right_wall, stacked: bool):
    """What each joint reads of its neighbours, component by component ``(size + 1,)``: the left and right
    orientations (the identity at the walls), the joint frame (the right one, the left one at the right
    wall) and the separation of the right neighbour's end B from the left one's end A (the anchors at the
    walls), from the segments' orientations ``quaternion`` and ends ``a``, ``b`` (tuples of rows).

    ``stacked`` chooses how, for speed alone (the values are the same): True reads each quantity's
    components as stacked rows through one concatenation, which XLA:CPU runs in the fewest kernels for
    values and first derivatives; False reads them one by one, which second derivatives need: there XLA
    fuses the stacked reads' derivatives into one kernel per quantity that recomputes its inputs per
    element, 2-3x slower (benchmarks/DECISIONS.md#xla-cpu-layout)."""
    identity = (1.0, 0.0, 0.0, 0.0)
    if stacked:  # one concatenation per quantity, the components as rows
        ident = jnp.array(identity)[:, None]
        quaternion = jnp.stack(quaternion)
        q_left = jnp.concatenate([ident, quaternion], axis=1)
        q_right = jnp.where(at_right_wall, ident, jnp.concatenate([quaternion, ident], axis=1))
        left = jnp.concatenate([left_anchor[:, None], jnp.stack(a)], axis=1)
        right = jnp.where(at_right_wall, right_anchor[:, None],
                          jnp.concatenate([jnp.stack(b), right_anchor[:, None]], axis=1))
        return (_unstack(q_left), _unstack(q_right), _unstack(jnp.where(at_right_wall, q_left, q_right)),
                _unstack(right - left))
    q_left = tuple(jnp.concatenate([jnp.full((1,), f), r]) for f, r in zip(identity, quaternion, strict=True))
    q_right = tuple(jnp.where(at_right_wall, f, jnp.concatenate([r, jnp.full((1,), f)]))
                    for r, f in zip(quaternion, identity, strict=True))
    left = tuple(jnp.concatenate([f[None], r]) for f, r in zip(left_anchor, a, strict=True))
    right = tuple(jnp.where(at_right_wall, f, jnp.concatenate([r, f[None]]))
                  for r, f in zip(b, right_anchor, strict=True))
    frame = tuple(jnp.where(at_right_wall, ql, qr) for ql, qr in zip(q_left, q_right, strict=True))
    return q_left, q_right, frame, tuple(r - s for r, s in zip(right, left, strict=True))


def _joint_rows(rows, length_m, disc: Discretisation, left_anchor, right_anchor, stacked: bool):
    """The joints' deflections ``(6, size + 1)`` (axial, shear y, shear z [m]; twist, bending y, bending z
    [rad]) of the coordinates ``rows (6, size)``, with the joint frames and the left segments' orientations,
    each ``(4, size + 1)``: the two ends of each segment and its orientation are computed once per
    segment, then each joint reads its left and right neighbour (the anchors at the walls; ``stacked`` as in
    `_neighbours`)."""
    x, y, z, theta, phi_x, phi_y = _unstack(rows)
    quaternion = materialised(*orientation(theta, phi_x, phi_y))  # read by every joint kernel (`materialised`)
    half = tuple(0.5 * length_m * e for e in rot.axis(*quaternion))
    a = tuple(p + h for p, h in zip((x, y, z), half, strict=True))
    b = tuple(p - h for p, h in zip((x, y, z), half, strict=True))
    at_right_wall = jnp.arange(disc.size + 1) == disc.segment_count
    q_left, q_right, frame, separation = _neighbours(quaternion, a, b, left_anchor, right_anchor, at_right_wall,
                                                     stacked)
    translation = rot.rotate(rot.conjugate(frame), separation)
    relative = materialised(*rot.relative(q_left, q_right))
    rotation = _wall_twist(rot.log(*relative), relative, disc)
    return jnp.stack(translation + rotation), jnp.stack(frame), jnp.stack(q_left)


def _wall_twist(rotation, relative, disc: Discretisation):
    """The rotation vectors ``rotation`` (3 rows ``(size + 1,)``) with, for ``"pinned_cardan"`` ends, the
    wall joints' twist replaced by the Cardan twist of the end segment's orientation relative to the wall
    (`rotations.cardan_twist` of the quaternions ``relative``).  The rotation
    vector's own twist, which ``"pinned"`` keeps, is measured about an axis halfway between the span and
    the end tangent (`physics.model.EndCondition`)."""
    if disc.end_condition != "pinned_cardan":
        return rotation
    j = jnp.arange(disc.size + 1)
    left, right = rot.cardan_twist(relative, True), rot.cardan_twist(relative, False)
    twist = jnp.where(j == 0, left, jnp.where(j == disc.segment_count, right, rotation[0]))
    return (twist, *rotation[1:])


def _row_deflections(rows, stretch_m, cable: Cable, disc: Discretisation, anchor_points=None, stacked=True):
    """`spatial_deflections` of the coordinates as rows ``(6, size)`` (`_rows`)."""
    n = disc.segment_count
    seg = segment_constants(cable, n)
    left_anchor, right_anchor = (anchor_points if anchor_points is not None else
                                 (jnp.concatenate([p, jnp.zeros(1)]) for p in anchors(cable, stretch_m)))
    deflection, frame, q_left = _joint_rows(rows, seg.length_m, disc, left_anchor, right_anchor, stacked)
    translation, rotation = (part.T for part in jnp.split(deflection, 2))
    # the wall joints in series with the elastic supports (the massless support node eliminated exactly);
    # a support left unset (None) traces nothing here
    translational, bending_weight = joint_weights(disc)
    walls = (0, n)
    translation, nodes, e_t = condense_walls(
        cable, TRANSLATIONS, translation, walls,
        lambda j_wall: translational[j_wall] * jnp.stack([seg.axial_n_m, seg.shear_n_m, seg.shear_n_m]),
        lambda j_wall: rot.matrix(frame[:, j_wall]))
    rotation, turns, e_r = condense_walls(
        cable, ROTATIONS, rotation, walls,
        lambda j_wall: jnp.stack([translational[j_wall] * cable.torsional_stiffness_n_m2 / seg.length_m,
                                  bending_weight[j_wall] * seg.bending_n_m, bending_weight[j_wall] * seg.bending_n_m]),
        lambda j_wall: rot.matrix(q_left[:, j_wall]))
    return translation, rotation, (nodes, turns, e_t + e_r)


def spatial_deflections(state, stretch_m, cable: Cable, disc: Discretisation, anchor_points=None, *,
                        stacked: bool = True):
    """Joint deflections of a 3-D state: ``(translation (size + 1, 3), rotation (size + 1, 3), supports)``
    -- the relative displacement in the joint frame (axial, shear y, shear z) [m] and the relative rotation
    vector (twist, bending y, bending z) [rad], at the walls the joint's share when the support is elastic;
    ``supports = (node (2, 3) [m], node rotation (2, 3) [rad], energy [J])``: the left and right support
    nodes' displacement and rotation in the inertial frame and the support springs' energy
    (`jaxcable.physics.supports`).  ``anchor_points`` (optional): the left and right anchors ``(3,)`` [m]
    instead of those of ``stretch_m``.  ``stacked`` (speed alone, the values are the same): leave it True,
    except for second derivatives (Hessians), which run 2-3x faster with False (`_neighbours`)."""
    return _row_deflections(_rows(state), stretch_m, cable, disc, anchor_points, stacked)


def _joint_sum(translation, rotation, axial, shear, bending, twist, disc: Discretisation):
    # the twist is held at the walls for either end condition, as the translations are: doubled there
    translational, bending_weight = joint_weights(disc)
    weights = jnp.stack([translational * axial, translational * shear, translational * shear, translational * twist,
                         bending_weight * bending, bending_weight * bending], axis=1)
    return 0.5 * jnp.sum(weights * jnp.concatenate([translation, rotation], axis=1) ** 2)


def _spring_energy(deflections, cable: Cable, disc: Discretisation):
    """The springs' energy [J] as a function of the joint deflections (`spatial_deflections`' output)."""
    seg = segment_constants(cable, disc.segment_count)
    translation, rotation, (_, _, support_energy) = deflections
    return _joint_sum(translation, rotation, seg.axial_n_m, seg.shear_n_m, seg.bending_n_m,
                      cable.torsional_stiffness_n_m2 / seg.length_m, disc) + support_energy


def _damper_dissipation(deflection_rates, cable: Cable, disc: Discretisation):
    """The joint and support dampers' dissipation [W] as a function of the deflections' rates."""
    seg = segment_constants(cable, disc.segment_count)
    translation, rotation, (node, turn, _) = deflection_rates
    joints = _joint_sum(translation, rotation, seg.axial_damping_n_s_m, seg.shear_damping_n_s_m,
                        seg.bending_damping_n_m_s, cable.torsional_damping_n_m2_s / seg.length_m, disc)
    return joints + support_dissipation(cable, TRANSLATIONS, node) + support_dissipation(cable, ROTATIONS, turn)


def _body_energy(state, cable: Cable, disc: Discretisation):
    """Gravity in -y on the real segments and the inert padding's -q^2 / 2 [J]: the energy that does not
    pass through the joints."""
    seg = segment_constants(cable, disc.segment_count)
    position, theta, phi = state
    real = segment_mask(disc)[:, None]
    up = jnp.array([0.0, 1.0, 0.0])
    gravity = seg.mass_kg * cable.gravity_m_s2 * jnp.sum(jnp.where(real, position * up, 0.0))
    padding = jnp.sum(jnp.where(real, 0.0, jnp.concatenate([position, theta[:, None], phi], axis=1) ** 2))
    return gravity - 0.5 * padding


def _air_dissipation(rates, cable: Cable, disc: Discretisation):
    """-alpha m v on each centre of mass, as a dissipation [W]."""
    seg = segment_constants(cable, disc.segment_count)
    velocity = jnp.where(segment_mask(disc)[:, None], rates[0], 0.0)
    return 0.5 * cable.mass_damping_1_s * seg.mass_kg * jnp.sum(velocity**2)


def spatial_energy(state, stretch_m, cable: Cable, disc: Discretisation, *, stacked: bool = True):
    """Potential energy [J] of a 3-D state (springs, gravity in -y, inert padding at eigenvalue -1);
    ``stacked`` as in `spatial_deflections` (False for Hessians)."""
    return _spring_energy(spatial_deflections(state, stretch_m, cable, disc, stacked=stacked), cable, disc) + (
        _body_energy(state, cable, disc))


def spatial_dissipation(state, rates, stretch_m, cable: Cable, disc: Discretisation):
    """Rayleigh dissipation [W] at the 3-D state with coordinate rates ``rates`` (same structure): the
    joint dampers on the rates of their springs' deflections, and -alpha m v on each centre of mass."""
    _, deflection_rates = jax.jvp(lambda s: spatial_deflections(s, stretch_m, cable, disc), (state,), (rates,))
    return _damper_dissipation(deflection_rates, cable, disc) + _air_dissipation(rates, cable, disc)


def _node_anchors(nodes, stretch_m, cable: Cable):
    """The anchors ``(left (3,), right (3,))`` [m] moved by the moving node translations of ``nodes (2, 3)``."""
    moved = jnp.where(node_mask(cable, TRANSLATIONS), nodes, 0.0)
    left, right = (jnp.concatenate([p, jnp.zeros(1)]) for p in anchors(cable, stretch_m))
    return left + moved[0], right + moved[1]


def spatial_node_energy(state, nodes, stretch_m, cable: Cable, disc: Discretisation, *, stacked: bool = True):
    """`spatial_energy` [J] with the moving support-node translations as coordinates ``nodes (2, 3)`` [m]
    (the left and right node's x, y, z displacement from its anchor; `model.node_energy` in 3-D)."""
    free = moving_node_cable(cable, TRANSLATIONS)
    deflections = spatial_deflections(state, stretch_m, free, disc, _node_anchors(nodes, stretch_m, cable),
                                      stacked=stacked)
    return (_spring_energy(deflections, free, disc) + _body_energy(state, cable, disc)
            + node_springs(cable, nodes, TRANSLATIONS))


def spatial_node_dissipation(state, nodes, rates, node_rates, stretch_m, cable: Cable, disc: Discretisation):
    """`spatial_dissipation` [W] with the moving support-node translations as coordinates (``nodes`` and
    their rates ``node_rates``, each ``(2, 3)``)."""
    free = moving_node_cable(cable, TRANSLATIONS)
    _, deflection_rates = jax.jvp(
        lambda s, u: spatial_deflections(s, stretch_m, free, disc, _node_anchors(u, stretch_m, cable)),
        (state, nodes), (rates, node_rates))
    return (_damper_dissipation(deflection_rates, free, disc) + _air_dissipation(rates, cable, disc)
            + node_springs(cable, node_rates, TRANSLATIONS, kind="damping"))


def spatial_forces(state, rates, stretch_m, cable: Cable, disc: Discretisation):
    """The generalised force ``-(dV/dq + dD/dv)`` (structure of ``state``) of `spatial_energy` and
    `spatial_dissipation`, by autodiff with the joint kinematics shared: the deflections d(q) are
    linearised once, J(q) v gives their rates, and both the springs' and the dampers' forces are
    ``J(q)^T`` applied to one vector, ``dE/dd + dE_damp/dd'`` (one linearisation and one transpose instead
    of a gradient of each function; equal to them to round-off, tested)."""
    rows = _rows(state)
    deflections, tangent = jax.linearize(lambda r: _row_deflections(r, stretch_m, cable, disc), rows)
    through_joints = jax.tree_util.tree_map(
        jnp.add, jax.grad(_spring_energy)(deflections, cable, disc),
        jax.grad(_damper_dissipation)(tangent(_rows(rates)), cable, disc))
    (joint_force,) = jax.linear_transpose(tangent, rows)(through_joints)
    body = jax.grad(_body_energy)(state, cable, disc)
    air = jax.grad(_air_dissipation)(rates, cable, disc)
    return jax.tree_util.tree_map(lambda a, b, c: -(a + b + c), _state(joint_force), body, air)


def out_of_plane_mass(cable: Cable, disc: Discretisation):
    """Diagonal ``(size, 3)`` of the mass matrix of the out-of-plane coordinates (z, twist phi_x, bending
    phi_y) at a planar state: (m, m d^2 / 8, J_G) [kg, kg m^2, kg m^2]; 1 for inert padding."""
    seg = segment_constants(cable, disc.segment_count)
    per_segment = jnp.stack([seg.mass_kg, seg.mass_kg * cable.diameter_m**2 / 8.0, seg.inertia_kg_m2])
    return jnp.where(segment_mask(disc)[:, None], per_segment[None, :], 1.0)


def rotary_inertia(cable: Cable, disc: Discretisation) -> jax.Array:
    """``(3,)`` a segment's principal moments of inertia [kg m^2] about its axis and the two transverse
    axes: ``(m d^2 / 8, J_G, J_G)``."""
    seg = segment_constants(cable, disc.segment_count)
    return jnp.stack([seg.mass_kg * cable.diameter_m**2 / 8.0, seg.inertia_kg_m2, seg.inertia_kg_m2])


def kinetic_energy_parts(state, rates, cable: Cable, disc: Discretisation) -> jax.Array:
    """``(6,)`` the real segments' kinetic energy [J] at ``state`` with coordinate rates ``rates`` (same
    structure), by where it lies: translation along x, y, z (``m v_i^2 / 2``) and rotation about each
    segment's axis and its two transverse axes (``I_k omega_k^2 / 2``, `body_angular_velocity`,
    `rotary_inertia`)."""
    omega = body_angular_velocity(state[1], state[2], rates[1], rates[2])
    real = segment_mask(disc)[:, None]
    mass = segment_constants(cable, disc.segment_count).mass_kg
    translation = 0.5 * mass * jnp.sum(jnp.where(real, rates[0] ** 2, 0.0), axis=0)
    rotation = 0.5 * jnp.sum(jnp.where(real, rotary_inertia(cable, disc) * omega**2, 0.0), axis=0)
    return jnp.concatenate([translation, rotation])


def spatial_kinetic_energy(state, rates, cable: Cable, disc: Discretisation) -> jax.Array:
    """The exact rigid-body kinetic energy [J] of the real segments at ``state`` with coordinate rates
    ``rates``: ``m |v|^2 / 2 + omega_b . I omega_b / 2``, the sum of `kinetic_energy_parts`.  Its Hessian in
    the rates is the configuration-dependent mass matrix (block diagonal: one 3 x 3 rotational block per
    segment); at a planar state it is the planar mass and `out_of_plane_mass`, diagonal."""
    return jnp.sum(kinetic_energy_parts(state, rates, cable, disc))


def spatial_material_point(state, arclength_m, cable: Cable, disc: Discretisation) -> jax.Array:
    """Position ``(3,)`` [m] of the material point at arclength ``arclength_m`` [m] from the left support:
    on segment ``i``, at its offset from the centre along the segment's axis (`model.material_segment`)."""
    position, theta, phi = state
    index, offset = material_segment(arclength_m, cable, disc)
    axis = rot.axis(*orientation(theta[index], phi[index, 0], phi[index, 1]))
    return position[index] + offset * jnp.stack(axis)


def spatial_load_cell_force(state, stretch_m, cable: Cable, disc: Discretisation, anchor_points=None) -> jax.Array:
    """What the in-line load cell at the left end reads [N]: the axial force of the left wall joint's
    spring, in the frame of the first segment (with an elastic support, the force through the series);
    ``anchor_points`` as in `spatial_deflections`."""
    translation, _, _ = spatial_deflections(state, stretch_m, cable, disc, anchor_points)
    translational, _ = joint_weights(disc)
    return translational[0] * segment_constants(cable, disc.segment_count).axial_n_m * translation[0, 0]


def spatial_node_load_cell_force(state, nodes, stretch_m, cable: Cable, disc: Discretisation) -> jax.Array:
    """`spatial_load_cell_force` [N] with the moving support-node translations as coordinates ``nodes
    (2, 3)`` [m] (`model.node_load_cell_force` in 3-D): the left wall joint ends at the moved node."""
    free = moving_node_cable(cable, TRANSLATIONS)
    return spatial_load_cell_force(state, stretch_m, free, disc, _node_anchors(nodes, stretch_m, cable))
