"""The 3-D chain (jaxcable.physics.spatial, jaxcable.solvers.spatial_modes): the planar model as its
in-plane restriction, out-of-plane modes against the taut string with bending (gravity off) and against
the unraised string at the horizontal tension (a sagged cable), torsional modes against the torsional wave
equation, and gradients of the out-of-plane and torsional frequencies against finite differences."""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcable as jc
from jaxcable.analyses.spatial import spatial_modes
from jaxcable.analyses.theory import beam_string_frequencies_hz
from jaxcable.physics.model import potential_energy
from jaxcable.physics.spatial import (
    body_angular_velocity,
    embed_planar,
    orientation,
    orientation_angles,
    rotation_vector,
    spatial_deflections,
    spatial_energy,
    spatial_material_point,
)
from jaxcable.solvers.modal import ANTISYMMETRIC, SYMMETRIC
from jaxcable.solvers.spatial_modes import TORSIONAL, out_of_plane_linearisation
from jaxcable.solvers.statics import catenary_guess


def test_the_rotation_vector_inverts_the_exponential_map_on_both_sides_of_its_series():
    """`rotation_vector` of ``exp(r) = (cos(|r| / 2), sin(|r| / 2) r / |r|)`` is ``r``, to 1e-13 relative, for
    angles from 1e-9 rad (its series branch, below ``|v|^2 = 1e-12``) through the switch to 3 rad; its
    Jacobian in the quaternion's vector part is 2 I at the identity (where the series is used) and is
    continuous across the switch (the two branches' Jacobians differ by <= 1e-11 there)."""
    directions = jax.random.normal(jax.random.key(3), (7, 3))
    directions = directions / jnp.linalg.norm(directions, axis=1, keepdims=True)

    def quaternion(r):
        angle = jnp.linalg.norm(r, axis=-1, keepdims=True)
        return jnp.concatenate([jnp.cos(angle / 2), jnp.sin(angle / 2) * r / angle], axis=-1)

    for angle in (1e-9, 1e-7, 1.999e-6, 2.001e-6, 1e-3, 0.5, 3.0):
        r = angle * directions
        np.testing.assert_allclose(rotation_vector(quaternion(r)), r, rtol=1e-13, atol=1e-13 * angle)

    def of_vector(v):  # the unit quaternion with vector part v
        return rotation_vector(jnp.concatenate([jnp.sqrt(1.0 - jnp.sum(v * v))[None], v]))

    jacobian = jax.jit(jax.jacfwd(of_vector))
    np.testing.assert_allclose(jacobian(jnp.zeros(3)), 2.0 * np.eye(3), rtol=0, atol=1e-15)
    below, above = (jacobian(s * directions[0]) for s in (0.9999e-6, 1.0001e-6))  # |v|^2 = 1e-12 between
    assert float(jnp.max(jnp.abs(below - above))) < 1e-11



def test_the_twist_turns_a_segment_about_its_own_axis_and_the_angles_invert_the_orientation():
    """At any orientation (angles up to 1.2 rad, out of the plane too), a change of the twist phi_x is a turn
    about the segment's own axis alone: the body rate it gives is ``(d alpha / d phi_x, 0, 0)`` with the
    Cayley angle ``alpha = 2 atan(phi_x / 2)`` (transverse parts below 1e-15), so no point of its axis moves
    (<= 1e-15 m per rad) and the twist's generalised force is the torque about the axis alone.  (The
    simultaneous form ``normalise(1, phi_x / 2, phi_y / 2, 0)`` turned it about z by phi_y / 2 per rad.)
    `orientation_angles` gives the angles back to 1e-14 rad."""
    cable, disc = jc.Cable(), jc.discretise(4)
    angles = jax.random.uniform(jax.random.key(5), (3, disc.size), minval=-1.2, maxval=1.2)
    theta, phi = angles[0], angles[1:].T
    twist_rate = jnp.stack([jnp.ones(disc.size), jnp.zeros(disc.size)], axis=1)
    omega = body_angular_velocity(theta, phi, jnp.zeros(disc.size), twist_rate)
    np.testing.assert_allclose(omega[:, 0], 1.0 / (1.0 + phi[:, 0] ** 2 / 4), rtol=1e-14)
    assert float(jnp.max(jnp.abs(omega[:, 1:]))) < 1e-15
    length = float(cable.span_m) / 4
    state = (jnp.zeros((disc.size, 3)), theta, phi)
    for end in (0.0, 0.999 * length):  # the first segment's two ends (the joint itself is the next one's)
        def point(twist, end=end):
            return spatial_material_point((state[0], theta, phi.at[0, 0].add(twist)), end, cable, disc)
        assert float(jnp.max(jnp.abs(jax.jacfwd(point)(0.0)))) < 1e-15
    back = orientation_angles(*orientation(theta, phi[:, 0], phi[:, 1]))
    np.testing.assert_allclose(jnp.stack(back), jnp.stack([theta, phi[:, 0], phi[:, 1]]), rtol=0, atol=1e-14)


@pytest.mark.parametrize("end_condition", ["pinned_cardan", "pinned"])
def test_a_cardan_end_holds_the_twist_about_the_cable_axis_a_pinned_one_about_a_tilted_one(end_condition):
    """The wall joints' twist, at end segments inclined by theta in the plane (a sagged cable's ends):
    ``"pinned_cardan"`` (a universal joint) reads the end segment's own twist, d twist / d phi_x = 1 and
    d twist / d phi_y = 0 (the bending out of the plane turns nothing about the axis); ``"pinned"`` reads
    the rotation vector's x component, (theta / 2) cot(theta / 2) phi_x - (theta / 2) phi_y: twist and
    bending coupled (the right-hand Jacobian inverse of the rotation vector theta e_z).  To 1e-13."""
    cable, disc = jc.Cable(), jc.discretise(5, end_condition=end_condition)
    theta = jnp.linspace(-0.3, 0.25, disc.size)  # the ends at -0.3 and 0.25 rad
    position = jnp.zeros((disc.size, 3))

    def wall_twists(phi):
        _, rotation, _ = spatial_deflections((position, theta, phi), 0.0, cable, disc)
        return jnp.stack([rotation[0, 0], rotation[disc.segment_count, 0]])

    jacobian = jax.jacfwd(wall_twists)(jnp.zeros((disc.size, 2)))  # (wall, segment, phi_x | phi_y)
    # the right wall reads the inverse rotation (the wall seen from the segment): its twist is negated
    ends = [(0, 0, float(theta[0]), 1.0), (1, disc.size - 1, float(theta[-1]), -1.0)]
    for wall, segment, angle, sign in ends:
        d_twist, d_bend = np.asarray(jacobian[wall, segment]) * sign
        half = 0.5 * angle
        if end_condition == "pinned_cardan":
            assert abs(d_twist - 1.0) < 1e-13 and abs(d_bend) < 1e-13, (wall, d_twist, d_bend)
        else:
            assert abs(d_twist - half / np.tan(half)) < 1e-13, (wall, d_twist)
            assert abs(d_bend + half) < 1e-13, (wall, d_bend)
        assert abs(float(jnp.sum(jnp.abs(jacobian[wall]))) - abs(d_twist) - abs(d_bend)) < 1e-13  # no other segment


def test_with_cardan_ends_the_torsional_frequencies_converge_at_order_two_in_n():
    """``"pinned_cardan"`` ends: the first three torsional modes at 91.4 N (the Table 3 tension with the
    most sag), n = 20, 40, 80 in one padded sweep: the observed order log2(|f_20 - f_40| / |f_40 - f_80|) is
    2 within 0.01 (measured 1.9997, 1.9983, 1.9962).  With the default ``"pinned"`` ends (the twist held
    about the rotation vector's axis) the first mode's order is 5.9 here and 0.2 between n = 100, 200 and
    400 (benchmarks/DECISIONS.md#end-twist; the slow tier checks it)."""
    res = jc.spatial_sweep(jc.Cable(mass_damping_1_s=0.47), [91.4] * 3, [20, 40, 80], count=1, torsion_count=3,
                           end_condition="pinned_cardan")
    f = np.asarray(res.torsional.frequency_hz)
    assert np.all(np.asarray(res.ok))
    order = np.log2(np.abs(f[0] - f[1]) / np.abs(f[1] - f[2]))
    assert np.all(np.abs(order - 2.0) < 0.01), order


@pytest.mark.slow  # two 3-D programs at n = 400 (~3 min)
def test_the_tilted_twist_axis_is_what_keeps_the_torsional_modes_from_converging():
    """Between n = 100, 200 and 400 at 91.4 N, the first torsional mode converges at order 2 within 0.01
    with ``"pinned_cardan"`` ends and below order 1 with ``"pinned"`` ones (measured 0.21): the wall
    joints' twist stiffness 2 GJ / l grows with n while its coupling to the end's bending out of the plane,
    theta / 2, does not vanish at a sagged end."""
    orders = {}
    for end_condition in ("pinned_cardan", "pinned"):
        res = jc.spatial_sweep(jc.Cable(mass_damping_1_s=0.47), [91.4] * 3, [100, 200, 400], count=1,
                               torsion_count=1, end_condition=end_condition)
        f = np.asarray(res.torsional.frequency_hz)[:, 0]
        orders[end_condition] = np.log2(abs(f[0] - f[1]) / abs(f[1] - f[2]))
    assert abs(orders["pinned_cardan"] - 2.0) < 0.01, orders
    assert orders["pinned"] < 1.0, orders


def test_the_planar_model_is_the_in_plane_restriction_of_the_3d_energy():
    """At any planar state (here a perturbed catenary, n = 6, clamped ends so every spring is loaded):
    the 3-D energy is the planar energy, its gradient has no out-of-plane component (the reflection
    symmetry that splits the eigenproblem), and its in-plane Hessian is the planar stiffness."""
    cable = jc.Cable(gravity_m_s2=9.81)
    disc = jc.discretise(6, end_condition="clamped")
    sagged, chord = catenary_guess(cable, 200.0, disc)
    q = sagged + 1e-3 * jax.random.normal(jax.random.key(0), sagged.shape)
    stretch = chord - cable.span_m

    def spatial_in_plane(qq):
        return spatial_energy(embed_planar(qq), stretch, cable, disc)

    planar = float(potential_energy(q, stretch, cable, disc))
    assert float(spatial_in_plane(q)) == pytest.approx(planar, rel=1e-13, abs=1e-13)
    position, theta, phi = embed_planar(q)
    g = jax.jit(jax.grad(lambda s: spatial_energy(s, stretch, cable, disc)))((position, theta, phi))
    assert float(jnp.max(jnp.abs(g[0][:, 2]))) == 0.0 and float(jnp.max(jnp.abs(g[2]))) == 0.0
    k3 = jax.jit(jax.hessian(spatial_in_plane))(q).reshape(18, 18)
    k2 = jax.jit(jax.hessian(lambda qq: potential_energy(qq, stretch, cable, disc)))(q).reshape(18, 18)
    np.testing.assert_allclose(k3, k2, rtol=1e-10, atol=1e-10 * float(jnp.max(jnp.abs(k2))))


def _random_state(cable, disc, key):
    """A random 3-D state near the catenary at 200 N (1 mm, 0.01 rad) and its end stretch [m]."""
    sagged, chord = catenary_guess(cable, 200.0, disc)
    keys = jax.random.split(key, 3)
    position, theta, phi = embed_planar(sagged)
    state = (position + 1e-3 * jax.random.normal(keys[0], position.shape),
             theta + 1e-2 * jax.random.normal(keys[1], theta.shape), 1e-2 * jax.random.normal(keys[2], phi.shape))
    return state, chord - cable.span_m


def test_the_shared_kinematics_forces_are_the_gradients_of_energy_and_dissipation():
    """`spatial_forces` (one linearisation of the joint kinematics, transposed once) equals
    ``-(dV/dq + dD/dv)`` by two gradients, to 1e-13 relative, at a random 3-D state and rates with every
    damper and an elastic, damped support active."""
    from jaxcable.physics.spatial import spatial_dissipation, spatial_forces

    cable = jc.Cable(axial_damping_n_s=2.0, shear_damping_n_s=1.0, bending_damping_n_m2_s=1e-3,
                     torsional_damping_n_m2_s=1e-4, mass_damping_1_s=0.5, right_support_z_stiffness_n_m=1e4,
                     right_support_z_damping_n_s_m=3.0)
    disc = jc.discretise(5, size=6, end_condition="clamped")
    state, stretch = _random_state(cable, disc, jax.random.key(1))
    keys = jax.random.split(jax.random.key(4), 3)
    rates = tuple(jax.random.normal(k, x.shape) for k, x in zip(keys, state, strict=True))

    @jax.jit
    def both(state, rates):
        shared = spatial_forces(state, rates, stretch, cable, disc)
        dv = jax.grad(spatial_energy)(state, stretch, cable, disc)
        dd = jax.grad(spatial_dissipation, argnums=1)(state, rates, stretch, cable, disc)
        return shared, jax.tree_util.tree_map(lambda a, b: -(a + b), dv, dd)

    shared, reference = both(state, rates)
    for a, b in zip(jax.tree_util.tree_leaves(shared), jax.tree_util.tree_leaves(reference), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13 * float(jnp.max(jnp.abs(b))))


def test_both_neighbour_layouts_give_the_same_energy_gradient_and_hessian():
    """`spatial_energy`'s ``stacked`` switch changes how each joint reads its neighbours (for speed) and
    nothing else: at a random 3-D state of a padded chain (5 segments in 6) with an elastic support, the
    energy, its gradient and its Hessian agree to 1e-13 relative between the two layouts."""
    cable = jc.Cable(right_support_z_stiffness_n_m=1e4, left_support_x_stiffness_n_m=5e5)
    disc = jc.discretise(5, size=6, end_condition="clamped")
    state, stretch = _random_state(cable, disc, jax.random.key(2))

    def flat(stacked):
        def energy(x):
            p, t, f = x[:18].reshape(6, 3), x[18:24], x[24:].reshape(6, 2)
            return spatial_energy((p, t, f), stretch, cable, disc, stacked=stacked)
        return energy

    x = jnp.concatenate([state[0].reshape(-1), state[1], state[2].reshape(-1)])
    results = [jax.jit(lambda y, s=s: (flat(s)(y), jax.grad(flat(s))(y), jax.hessian(flat(s))(y)))(x)
               for s in (True, False)]
    for a, b in zip(*results, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13 * float(jnp.max(jnp.abs(a))))


def test_without_gravity_out_of_plane_modes_are_the_in_plane_ones_and_the_beam_string():
    """A straight cable is symmetric about its axis: at g = 0 the out-of-plane transverse modes equal the
    in-plane ones (to round-off) and the pinned beam-string formula at n = 80 within 1e-3; the torsional
    modes follow the torsional wave equation with both ends restrained, f_k = k / (2 L) sqrt(GJ / (mu d^2
    / 8)), to the chain's discretisation error (a lumped string: below the formula by ~(k pi)^2 / (24 n^2)
    = 0.41 (k / n)^2; the test allows 0.5 (k / n)^2).  Damping: the mass-proportional alpha gives the
    out-of-plane modes the in-plane modes' ratios (1e-3: a first-order projection against refined poles),
    and a torsion damper eta parallel to GJ gives omega eta / (2 GJ) (stiffness-proportional, exact)."""
    eta = 1e-5
    cable = jc.Cable(gravity_m_s2=0.0, mass_damping_1_s=0.47, torsional_damping_n_m2_s=eta)
    n = 80
    res = jc.solve_spatial_modes(cable, 350.0, n, count=3, torsion_count=3)
    in_plane, out = np.asarray(res.in_plane.frequency_hz), np.asarray(res.out_of_plane.frequency_hz)
    np.testing.assert_allclose(out, in_plane, rtol=1e-9)
    assert list(np.asarray(res.out_of_plane.kind)) == [SYMMETRIC, ANTISYMMETRIC, SYMMETRIC]
    mu = float(cable.mass_per_length_kg_m)
    theory = beam_string_frequencies_hz(350.0, 3.6, mu, float(cable.bending_stiffness_n_m2), 3)
    np.testing.assert_allclose(out, theory, rtol=1e-3)
    k = np.arange(1, 4)
    torsion = k / (2 * 3.6) * np.sqrt(float(cable.torsional_stiffness_n_m2) / (mu * float(cable.diameter_m) ** 2 / 8))
    found = np.asarray(res.torsional.frequency_hz)
    assert list(np.asarray(res.torsional.kind)) == [TORSIONAL] * 3
    assert np.all(np.abs(found / torsion - 1) < 0.5 * (k / n) ** 2), found / torsion - 1
    np.testing.assert_allclose(res.out_of_plane.damping_ratio, res.in_plane.damping_ratio, rtol=1e-3)
    np.testing.assert_allclose(res.torsional.damping_ratio,
                               2 * np.pi * found * eta / (2 * float(cable.torsional_stiffness_n_m2)), rtol=1e-9)


def test_sag_raises_the_first_in_plane_symmetric_mode_but_not_the_out_of_plane_ones():
    """Irvine: the out-of-plane modes of a shallow sagged cable are those of a taut string at the
    horizontal tension H, f_k = k / (2 L) sqrt(H / mu), symmetric or not; only the in-plane symmetric ones
    are raised.  Nearly no bending (EI = 1e-6, as the planar Irvine test), n = 80, the three Table 3
    tensions where the sag matters most.  Tolerance 1 %, that of the planar antisymmetric modes against the
    same formula: the string is in fact longer than its chord and its tension grows toward the supports
    (both effects of order (sag / span)^2 = 2e-4 .. 8e-4 here), and the chain's discretisation error is
    0.37 (k / n)^2 <= 6e-4."""
    cable = jc.Cable(bending_stiffness_n_m2=1e-6)
    mu = float(cable.mass_per_length_kg_m)
    for tension in (91.4, 140.6, 230.8):
        res = jc.solve_spatial_modes(cable, tension, 80, count=3, torsion_count=3)
        h = float(res.equilibrium.horizontal_tension_n)
        string = np.arange(1, 4) / (2 * 3.6) * np.sqrt(h / mu)
        np.testing.assert_allclose(res.out_of_plane.frequency_hz, string, rtol=0.01, err_msg=f"T={tension}")
        in_plane = np.asarray(res.in_plane.frequency_hz)
        first_symmetric = in_plane[np.asarray(res.in_plane.kind) == SYMMETRIC][0]
        assert first_symmetric > 1.2 * string[0], f"T={tension}: no sag raise in the plane"


@pytest.mark.slow  # six gradient directions through 3-D programs (~50 s): run with -m slow
def test_out_of_plane_and_torsional_frequency_gradients_match_finite_differences():
    """d f / d (T, EI, GJ, EA, support stiffness) of the first out-of-plane, torsional and in-plane mode
    (n = 8, gravity on, elastic left support in x (along the span), z (across) and rx (twist), through
    the equilibrium's implicit adjoint and the searches' Rayleigh quotients) against central differences
    with relative steps of 1e-4: agreement to 1e-5 relative.  The out-of-plane mode's dependence on GJ
    (twist coupled to bending through the sag's curvature) is below what differences can see -- the
    eigenvalues carry ~1e-10 relative round-off (the block's spectrum spans 1e2 .. 1e10 rad^2/s^2) -- so
    there the test asserts that autodiff finds it negligible (< 1e-8 normalised)."""
    disc = jc.discretise(8)

    def frequencies(p):
        cable = jc.Cable(bending_stiffness_n_m2=p[1], torsional_stiffness_n_m2=p[2], axial_stiffness_n=p[3],
                         left_support_x_stiffness_n_m=p[4], left_support_z_stiffness_n_m=p[5],
                         left_support_rx_stiffness_n_m_rad=p[6])
        res = spatial_modes(cable, p[0], disc, 1, 1)
        f = jnp.stack([res.out_of_plane.frequency_hz[0], res.torsional.frequency_hz[0], res.in_plane.frequency_hz[0]])
        return f, f

    derivatives = jax.jit(jax.jacfwd(frequencies, has_aux=True))  # one program for the values too
    p = jnp.array([230.8, 0.5153, 0.3, 4.4e5, 2e5, 500.0, 1.0])
    jacobian, f = (np.asarray(a) for a in derivatives(p))
    normalised = jacobian * np.asarray(p)[None, :] / f[:, None]  # d log f / d log p
    assert abs(normalised[0, 2]) < 1e-8
    # each support spring is felt by the family it holds: x by the sagged in-plane mode, z by the
    # out-of-plane one, rx by the torsion
    assert normalised[2, 4] > 1e-3 and normalised[0, 5] > 1e-3 and normalised[1, 6] > 1e-3
    for mode, i in ((0, 0), (0, 1), (0, 3), (1, 0), (1, 1), (1, 2), (1, 3), (0, 5), (1, 6), (2, 0), (2, 3), (2, 4)):
        h = 1e-4 * float(p[i])
        fd = (float(derivatives(p.at[i].add(h))[1][mode]) - float(derivatives(p.at[i].add(-h))[1][mode])) / (2 * h)
        noise = 1e-9 * f[mode] / h  # the eigenvalues' round-off through the difference
        assert abs(jacobian[mode, i] - fd) <= 1e-5 * abs(fd) + noise, (mode, i, jacobian[mode, i], fd)


@pytest.mark.slow  # the dense 3-D reference and the searches (~45 s of compiling on a 2-core machine)
@pytest.mark.parametrize("torsional_stiffness", [None, 0.01], ids=["solid", "stranded"])
def test_the_o_n_searches_find_the_lowest_dense_eigenpairs_of_each_family(torsional_stiffness):
    """The O(n) searches (subspace iteration for the transverse modes, one shifted search per torsional
    mode) against the dense ``eigh`` of the same out-of-plane block, n = 30, 140.6 N, gravity on: the
    frequencies found are the lowest 4 transverse and lowest 3 torsional of the dense spectrum (families
    by where the kinetic energy lies), to 1e-8 relative -- for a solid section (torsion at ~390 Hz, far
    above) and for a low GJ = 0.01 N m^2 (a stranded cable: torsion at ~13 Hz, among the transverse).
    Every damper is on, and the damping ratios found are the projections on the assembled damping matrix
    (`damping_ratios_match_the_assembled_damping_matrix`)."""
    fields = {} if torsional_stiffness is None else {"torsional_stiffness_n_m2": torsional_stiffness}
    cable = jc.Cable(**fields, **_DAMPERS)
    disc = jc.discretise(30)
    res = jax.jit(spatial_modes, static_argnums=(2, 3, 4, 5))(cable, 140.6, disc, 4, 3, "subspace")
    block = jax.jit(lambda c, e: (lambda lin: (lin.mass, lin.stiffness, lin.damping))(
        out_of_plane_linearisation(c, e, disc)))
    mass, stiffness, damping = (np.asarray(a) for a in block(cable, res.equilibrium))
    damping_ratios_match_the_assembled_damping_matrix(res, damping)
    omega2, vectors = np.linalg.eigh(stiffness / np.sqrt(mass[:, None] * mass[None, :]))
    shapes = (vectors / np.sqrt(mass)[:, None]).T.reshape(-1, 30, 3)
    shares = np.sum(mass.reshape(30, 3) * shapes**2, axis=1)  # kinetic share of (z, twist, bending)
    frequency = np.sqrt(np.maximum(omega2, 0.0)) / (2 * np.pi)
    transverse = frequency[(shares[:, 0] > 0.5) & (omega2 > 0)][:4]
    torsional = frequency[(shares[:, 1] > 0.5) & (omega2 > 0)][:3]
    np.testing.assert_allclose(res.out_of_plane.frequency_hz, transverse, rtol=1e-8)
    np.testing.assert_allclose(res.torsional.frequency_hz, torsional, rtol=1e-8)
    if torsional_stiffness is not None:  # the torsional modes do lie among the transverse ones
        assert torsional[0] < transverse[-1]


#: every damper of the 3-D chain on (axial, shear, bending, torsion, air)
_DAMPERS = dict(axial_damping_n_s=2.0, shear_damping_n_s=0.5, bending_damping_n_m2_s=3e-3,
                torsional_damping_n_m2_s=2e-5, mass_damping_1_s=0.47)


def damping_ratios_match_the_assembled_damping_matrix(res, damping):
    """The out-of-plane and torsional damping ratios of ``res`` come from the 3-D dissipation at each
    mode's shape, ``phi^T C phi = 2 D(phi)``, without probing C: they must be ``phi^T C phi / (2 omega)``
    with the out-of-plane block's C assembled from its 9 probes (``damping``), to 1e-10 relative."""
    for family in (res.out_of_plane, res.torsional):
        shapes = np.asarray(family.shape).reshape(len(family.frequency_hz), -1)
        omega = 2 * np.pi * np.asarray(family.frequency_hz)
        expected = np.einsum("ki,ij,kj->k", shapes, damping, shapes) / (2 * omega)
        assert np.all(expected > 1e-6)
        np.testing.assert_allclose(family.damping_ratio, expected, rtol=1e-10)


@pytest.mark.slow  # a dense 3-D program (~25 s of compiling on a 2-core machine)
def test_dense_out_of_plane_damping_ratios_are_the_projections_on_the_assembled_damping_matrix():
    """`damping_ratios_match_the_assembled_damping_matrix` for the dense eigensolver (the O(n) searches
    are checked in the test below), every damper on, n = 8 (dense: the CLI test's program), 140.6 N,
    gravity on."""
    cable = jc.Cable(**_DAMPERS)
    disc = jc.discretise(8)
    res = jc.solve_spatial_modes(cable, 140.6, 8, count=2, torsion_count=2)
    damping = jax.jit(lambda c, e: out_of_plane_linearisation(c, e, disc).damping)(cable, res.equilibrium)
    damping_ratios_match_the_assembled_damping_matrix(res, np.asarray(damping))


@pytest.mark.slow  # 41 s of compiling; the 3-D calibration and the batching engine's tests share its paths
def test_a_3d_sweep_equals_single_calls_and_flags_a_failing_element():
    """`spatial_sweep` over three tensions and two segment counts (one program, padded to 24 segments)
    equals `solve_spatial_modes` at n = 12 (unpadded) to 1e-9 in every family; the same batch given to
    the engine past validation with a NaN tension flags that element only and leaves the others' bits."""
    cable = jc.Cable(mass_damping_1_s=0.47)
    tensions, counts = np.array([91.4, 230.8, 350.0]), np.array([12, 24, 12])
    result = jc.spatial_sweep(cable, tensions, counts, count=3, torsion_count=2)
    assert np.all(np.asarray(result.ok))
    for i in (0, 2):
        single = jc.solve_spatial_modes(cable, tensions[i], 12, count=3, torsion_count=2)
        for family in ("in_plane", "out_of_plane", "torsional"):
            np.testing.assert_allclose(getattr(result, family).frequency_hz[i], getattr(single, family).frequency_hz,
                                       rtol=1e-9, err_msg=f"{family} at {tensions[i]} N")
    bad = jc.run_batch(jc.SpatialProblem(24, 3, 2), jc.plan_batch(cable, np.array([91.4, np.nan, 350.0]), counts))
    assert list(np.asarray(bad.equilibrium.converged)) == [True, False, True]
    for i in (0, 2):
        assert np.array_equal(bad.out_of_plane.frequency_hz[i], result.out_of_plane.frequency_hz[i])


_DEADLOCK_CHECK = r"""
import numpy as np, jaxcable as jc
cable = jc.read_cable_file("paper").cable
tensions = np.linspace(50.0, 500.0, 64)
runs = [jc.spatial_sweep(cable, tensions, 30, count=6, torsion_count=6, method="subspace") for _ in range(4)]
dense = jc.spatial_sweep(cable, tensions, 30, count=6, torsion_count=6, method="dense")
for family in ("in_plane", "out_of_plane", "torsional"):
    first = np.asarray(getattr(runs[0], family).frequency_hz)
    assert all(np.array_equal(first, np.asarray(getattr(r, family).frequency_hz)) for r in runs), family
    error = np.max(np.abs(first / np.asarray(getattr(dense, family).frequency_hz) - 1))
    assert error <= 1e-8, (family, error)
assert all(bool(np.all(r.ok)) for r in runs)
"""


@pytest.mark.slow  # ~90 s: two programs compiled in a fresh process
def test_a_uniform_3d_sweep_with_the_subspace_searches_completes():
    """Regression guard for the LAPACK deadlock (`jaxcable.solvers.sequential`): 64 tensions at n = 30
    with the O(n) out-of-plane searches and the segment count traced, four calls in a fresh process
    (before the fix, without the constant count that then hid it, XLA:CPU deadlocked within two calls in
    5 of 5 runs), each equal bit for bit to the first, and to the dense eigensolver's frequencies within
    1e-8 in every family.  A deadlock fails the test through the timeout."""
    env = {**os.environ, "JAXCABLE_NO_CACHE": "1"}
    subprocess.run([sys.executable, "-c", _DEADLOCK_CHECK], check=True, timeout=600, env=env)
