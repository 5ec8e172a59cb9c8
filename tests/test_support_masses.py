"""Support masses (jaxcable.physics.supports, jaxcable.solvers.support_modes): the support node as a
coordinate of its own.  The condensed (massless) node is where a massive node balances; two heavy nodes on
axial springs joined by the cable are the two-degree-of-freedom system; a string between mass-spring
supports follows the continuum frequency equation in and out of the plane; a light mass leaves the
massless supports' modes; the refined damped poles are eigenvalues of the dense state space; the
linearised time response is the node linearisation's, integrated independently, and rings at the modes;
the nonlinear one meets it at small amplitude, conserves energy undamped and moves the nodes by Newton's
law; bad support masses are refused before computing."""

import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jaxcable as jc
from jaxcable.analyses.theory import elastic_string_frequencies_hz
from jaxcable.physics.model import (
    joint_deflections,
    load_cell_force,
    node_energy,
    node_load_cell_force,
    point_force,
    potential_energy,
)
from jaxcable.physics.spatial import embed_planar, spatial_energy, spatial_node_energy
from jaxcable.solvers.dynamics import Motion, mechanical_energy, pulse_sample_count, vector_field
from jaxcable.solvers.support_modes import node_linearisation

N = 20


def _node_cable(**change):
    """Both ends held by x and y springs with dampers and (unless None) a support mass, gravity on: every
    test of this module with masses in the plane uses this PyTree, so one compiled program per entry."""
    fields = dict(left_support_x_stiffness_n_m=2e5, left_support_y_stiffness_n_m=5e4,
                  right_support_x_stiffness_n_m=1e5, right_support_y_stiffness_n_m=8e4,
                  left_support_x_damping_n_s_m=4.0, left_support_y_damping_n_s_m=1.0, right_support_y_damping_n_s_m=2.0,
                  left_support_mass_kg=3.0, right_support_mass_kg=2.0, mass_damping_1_s=0.3)
    fields.update(change)
    return jc.Cable(**{k: v for k, v in fields.items() if v is not None})


#: A pole-like pair of supports: vertical and lateral springs and a support mass at each end (the 3-D tests'
#: and the CLI tests' cable, so they share programs).
_POLE = {**{f"{end}_support_{dof}_stiffness_n_m": 2e4 for end in ("left", "right") for dof in ("y", "z")},
         "left_support_mass_kg": 1.5, "right_support_mass_kg": 0.7}


def _pole_file(tmp_path):
    """A cable file of `_POLE`."""
    path = tmp_path / "pole.cable.toml"
    path.write_text("[cable]\n" + "".join(f"{k} = {v!r}\n" for k, v in _POLE.items()))
    return path


_linearise = eqx.filter_jit(node_linearisation)
_node_gradients = eqx.filter_jit(lambda q, nodes, stretch, cable, disc: (
    node_energy(q, nodes, stretch, cable, disc), jax.grad(node_energy, argnums=(0, 1))(q, nodes, stretch, cable, disc)))
_spatial_gradients = eqx.filter_jit(lambda state, nodes, stretch, cable, disc: (
    spatial_node_energy(state, nodes, stretch, cable, disc), spatial_energy(state, stretch, cable, disc),
    jax.grad(spatial_node_energy, argnums=1)(state, nodes, stretch, cable, disc)))


@pytest.mark.slow  # its gradient programs (~50 s of compiling on a 2-core machine)
def test_the_condensed_node_is_where_a_massive_node_balances():
    """At the (condensed) equilibrium with support masses, `node_energy` at the condensed nodes equals the
    potential energy to 1e-12 relative and its gradient in the segments and the nodes is the equilibrium's
    residual (below 1e-7 N against a 350 N tension), and the load cell read at the node's joint is the
    condensed model's to 1e-12; the 3-D node energy likewise at the planar state."""
    cable = _node_cable()
    disc = jc.discretise(N)
    eq = jc.solve_modes(cable, 350.0, N, 4).equilibrium
    nodes = joint_deflections(eq.coordinates, eq.stretch_m, cable, disc).support_m
    assert float(nodes[0, 0]) == pytest.approx(350.0 / 2e5, rel=0.02)  # the left x spring takes ~T
    energy = float(potential_energy(eq.coordinates, eq.stretch_m, cable, disc))
    value, (grad_q, grad_nodes) = _node_gradients(eq.coordinates, nodes, eq.stretch_m, cable, disc)
    assert float(value) == pytest.approx(energy, rel=1e-12)
    assert float(jnp.max(jnp.abs(grad_q))) < 1e-7 and float(jnp.max(jnp.abs(grad_nodes))) < 1e-7
    cell = float(node_load_cell_force(eq.coordinates, nodes, eq.stretch_m, cable, disc))  # the node's joint pulls
    assert cell == pytest.approx(float(load_cell_force(eq.coordinates, eq.stretch_m, cable, disc)), rel=1e-12)
    nodes3 = jnp.concatenate([nodes, jnp.zeros((2, 1))], axis=1)
    value3, energy3, grad3 = _spatial_gradients(embed_planar(eq.coordinates), nodes3, eq.stretch_m, cable, disc)
    assert float(value3) == pytest.approx(float(energy3), rel=1e-12)
    assert float(jnp.max(jnp.abs(grad3))) < 1e-7


def test_two_heavy_support_masses_on_axial_springs_are_the_two_dof_system():
    """Gravity off, a 50 kg mass on a 1e5 N/m axial spring at each end, joined by the cable (0.95 kg,
    EA / L = 1.2e5 N/m): the two modes of the nodes' axial motion (in phase, 7.08 Hz; against each other,
    39.6 Hz) are the two-degree-of-freedom system of the two masses, the springs and the cable as a rod
    (stiffness EA / L, consistent mass m_c / 6 [[2, 1], [1, 2]]) within 5e-6, while a massless rod is
    0.16-0.5 % off; more than 99 % of their kinetic energy is the nodes' axial motion (a straight cable's
    axial and transverse motions decouple, so the vertical springs do not enter), and `modes` leaves
    them out of the cable's modes."""
    mass, spring, tension = 50.0, 1e5, 350.0
    cable = _node_cable(gravity_m_s2=0.0, left_support_x_stiffness_n_m=spring, right_support_x_stiffness_n_m=spring,
                        left_support_mass_kg=mass, right_support_mass_kg=mass)
    disc = jc.discretise(N)
    res = jc.solve_modes(cable, tension, N, 4)
    lin = _linearise(cable, res.equilibrium, disc)
    scale = 1.0 / np.sqrt(np.asarray(lin.mass))
    omega2, vectors = np.linalg.eigh(scale[:, None] * np.asarray(lin.stiffness) * scale[None, :])
    vectors = scale[:, None] * vectors
    axial = np.sum(np.asarray(lin.mass)[[-4, -2], None] * vectors[[-4, -2]] ** 2, axis=0)  # left x, right x
    picked = axial > 0.5
    node_modes = np.sqrt(omega2[picked]) / (2 * np.pi)
    cable_mass = float(cable.mass_per_length_kg_m * cable.span_m)
    rod = float(cable.axial_stiffness_n / cable.span_m)
    stiffness = np.array([[spring + rod, -rod], [-rod, spring + rod]])
    consistent = np.array([[mass + cable_mass / 3, cable_mass / 6], [cable_mass / 6, mass + cable_mass / 3]])
    two_dof = np.sqrt(scipy.linalg.eigh(stiffness, consistent, eigvals_only=True)) / (2 * np.pi)
    massless_rod = np.sqrt(np.linalg.eigvalsh(stiffness / mass)) / (2 * np.pi)
    np.testing.assert_allclose(node_modes, two_dof, rtol=5e-6)
    assert np.all(np.abs(massless_rod / two_dof - 1) > 1e-3)  # 0.48 % and 0.16 %: the rod's mass is resolved
    assert np.all(axial[picked] > 0.99)
    reported = np.asarray(res.modes.frequency_hz)
    assert np.all(np.min(np.abs(reported[:, None] / node_modes[None, :] - 1), axis=0) > 1e-3)


@pytest.mark.slow  # a 3-D program at n = 40 (~50 s); the planar 2-DOF limit stays in the default tier
def test_a_string_between_mass_spring_supports_follows_the_continuum_equation():
    """Gravity off, EI ~ 0, n = 40: at each end a 0.2 kg support mass on vertical and lateral springs
    k = 2 T / L.  In-plane and out-of-plane modes follow the string's frequency equation with the ends'
    dynamic stiffness k - M omega^2 (`theory.elastic_string_frequencies_hz`) within 1e-3 (the chain's
    discretisation: 4e-4 measured), while the massless supports' equation is 10-25 % higher."""
    tension, span, mass = 140.0, 3.6, 0.2
    spring = 2.0 * tension / span
    cable = jc.Cable(gravity_m_s2=0.0, bending_stiffness_n_m2=1e-6,
                     left_support_y_stiffness_n_m=spring, right_support_y_stiffness_n_m=spring,
                     left_support_z_stiffness_n_m=spring, right_support_z_stiffness_n_m=spring,
                     left_support_mass_kg=mass, right_support_mass_kg=mass)
    res = jc.solve_spatial_modes(cable, tension, 40, count=3, torsion_count=1)
    mu = float(cable.mass_per_length_kg_m)
    theory = elastic_string_frequencies_hz(tension, span, mu, spring, 3, support_mass_kg=mass)
    massless = elastic_string_frequencies_hz(tension, span, mu, spring, 3)
    for family in (res.in_plane, res.out_of_plane):
        assert bool(np.all(family.valid))
        np.testing.assert_allclose(np.asarray(family.frequency_hz), theory, rtol=1e-3)
    assert np.all(massless > 1.1 * theory)


@pytest.mark.slow  # its own program for the massless supports: ~15 s
def test_a_light_support_mass_leaves_the_massless_supports_modes():
    """1e-6 kg on the nodes of damped elastic supports, gravity on: the in-plane frequencies and damping
    ratios equal the massless (condensed) supports' within 1e-6 (the node's own mode is ~10^5 Hz)."""
    light = jc.solve_modes(_node_cable(left_support_mass_kg=1e-6, right_support_mass_kg=1e-6), 350.0, N, 4)
    condensed = jc.solve_modes(_node_cable(left_support_mass_kg=None, right_support_mass_kg=None), 350.0, N, 4)
    assert bool(np.all(light.modes.valid))
    np.testing.assert_allclose(np.asarray(light.modes.frequency_hz), np.asarray(condensed.modes.frequency_hz),
                               rtol=1e-6)
    np.testing.assert_allclose(np.asarray(light.modes.damping_ratio), np.asarray(condensed.modes.damping_ratio),
                               rtol=1e-6)


def test_damped_poles_with_support_masses_are_eigenvalues_of_the_state_space():
    """Support masses of 0.5 and 2 kg on damped springs, gravity on: every refined pole of `modes` is an
    eigenvalue of the dense first-order system of the node linearisation within 1e-9 relative, and the
    support dampers alone (no cable damping) damp the modes (a support damper used to be ignored when the
    cable's own dampers were zero)."""
    cable = _node_cable(left_support_y_stiffness_n_m=2e3, right_support_y_stiffness_n_m=3e3,
                        left_support_y_damping_n_s_m=20.0, left_support_mass_kg=0.5, right_support_mass_kg=2.0,
                        left_support_x_damping_n_s_m=0.0, right_support_y_damping_n_s_m=0.0, mass_damping_1_s=0.0)
    disc = jc.discretise(N)
    res = jc.solve_modes(cable, 350.0, N, 4)
    lin = _linearise(cable, res.equilibrium, disc)
    inv_m = 1.0 / np.asarray(lin.mass)[:, None]
    size = lin.mass.shape[0]
    state = np.block([[np.zeros((size, size)), np.eye(size)],
                      [-inv_m * np.asarray(lin.stiffness), -inv_m * np.asarray(lin.damping)]])
    poles = np.linalg.eigvals(state)
    for lam in np.asarray(res.modes.eigenvalue):
        assert np.min(np.abs(poles - lam)) < 1e-9 * abs(lam)
    assert np.all(np.asarray(res.modes.damping_ratio) > 1e-3)


def test_the_linearised_response_with_support_masses_is_the_dense_systems():
    """A 1 N hammer at segment 7 of the cable on mass-spring supports (3 and 2 kg), gravity on: the exact
    linearised response (`linear_response`, every mode kept: modal superposition, the nodes' start by
    condensation) against the node linearisation M x'' + C x' + K x = f(t) propagated in its physical
    coordinates (matrix exponentials of the first-order system, the half-sine carried by two oscillator
    states and dropped at its end) over 0.3 s.  The two sensors' vertical displacement agree within 1e-8
    of its peak, and the load cell within 1e-7 of its swing, where the reference's load cell is Newton's
    law for the left node: the joint force on it is m u'' + k u + c u' (node mass, its springs, its
    dampers), read along the first segment's axis, which turns with it."""
    from jaxcable.physics.model import material_point

    cable = _node_cable()
    disc = jc.discretise(N)
    eq = jc.solve_modes(cable, 350.0, N, 4).equilibrium  # the module's program
    ham = jc.hammer(cable, N, segment=7, peak_n=1.0)
    sensors = jnp.asarray(jc.paper_sensors_m(cable))
    dt, samples = 1e-3, 301
    y0 = (eq.coordinates, jnp.zeros_like(eq.coordinates))
    response = eqx.filter_jit(jc.linear_response)(cable, eq, disc, y0, jc.Record(sensors, dt, samples), ham,
                                                  jc.LinearResponse(cutoff_hz=jnp.inf))
    assert bool(response.ok)

    lin = _linearise(cable, eq, disc)
    m, c_mat, k_mat = (np.asarray(a) for a in (lin.mass, lin.damping, lin.stiffness))
    chain, dofs = 3 * N, m.size
    force = np.concatenate([np.asarray(point_force(eq.coordinates, jnp.array([0.0, 1.0]), ham.arclength_m, cable,
                                                      disc)).reshape(-1), np.zeros(dofs - chain)])
    tau = float(ham.duration_s)
    omega_p = np.pi / tau
    system = np.zeros((2 * dofs + 2, 2 * dofs + 2))  # z = (x, v, sin, cos) of the pulse
    system[:dofs, dofs:2 * dofs] = np.eye(dofs)
    system[dofs:2 * dofs, :dofs] = -k_mat / m[:, None]
    system[dofs:2 * dofs, dofs:2 * dofs] = -c_mat / m[:, None]
    system[dofs:2 * dofs, -2] = force / m
    system[-2, -1], system[-1, -2] = omega_p, -omega_p
    times = np.arange(samples) * dt
    start = np.zeros(2 * dofs + 2)
    start[-1] = 1.0
    at_tau = scipy.linalg.expm(system * tau) @ start
    at_tau[-2:] = 0.0  # the pulse ends
    after = times > tau
    first = int(np.argmax(after))
    z = [scipy.linalg.expm(system * t) @ start for t in times[~after]]
    z.append(scipy.linalg.expm(system * (times[first] - tau)) @ at_tau)
    step = scipy.linalg.expm(system * dt)
    while len(z) < samples:
        z.append(step @ z[-1])
    states = np.stack(z, axis=1)  # (2 dofs + 2, T)

    sensing = np.stack([np.asarray(jax.jacfwd(lambda q, s=s: material_point(q, s, cable, disc)[1])(eq.coordinates))
                        .reshape(-1) for s in np.asarray(sensors)])
    displacement = (sensing @ states[:chain]).T
    peak = np.max(np.abs(displacement))
    assert np.max(np.abs(np.asarray(response.displacement_m) - displacement)) < 1e-8 * peak

    node = slice(chain, chain + 2)  # the left node's (x, y)
    accel = (system @ states)[dofs:2 * dofs][node]
    stiff = np.array([cable.left_support_x_stiffness_n_m, cable.left_support_y_stiffness_n_m])[:, None]
    damp = np.array([cable.left_support_x_damping_n_s_m, cable.left_support_y_damping_n_s_m])[:, None]
    joint_change = float(cable.left_support_mass_kg) * accel + stiff * states[node] + damp * states[dofs:2 * dofs][node]
    rest_nodes = np.asarray(joint_deflections(eq.coordinates, eq.stretch_m, cable, disc).support_m)
    theta0 = float(eq.coordinates[0, 2])
    axis, normal = np.array([np.cos(theta0), np.sin(theta0)]), np.array([-np.sin(theta0), np.cos(theta0)])
    cell_change = axis @ joint_change + (stiff[:, 0] * rest_nodes[0]) @ normal * states[2]
    measured = np.asarray(response.load_cell_n) - float(eq.tension_n)
    assert np.max(np.abs(measured - cell_change)) < 1e-7 * np.ptp(cell_change)


_simulate = eqx.filter_jit(jc.simulate)
_energy = eqx.filter_jit(jax.vmap(mechanical_energy, in_axes=(0, None)))
_rates = eqx.filter_jit(jax.vmap(vector_field, in_axes=(0, 0, None)))


def _hit(cable, peak_n, solver, samples=301):
    """The nonlinear response of ``cable`` (the `_node_cable` PyTree) at 350 N to a hammer of ``peak_n`` at
    segment 7, sampled every 1 ms, and its equilibrium: one program per solver for the whole module."""
    disc = jc.discretise(N)
    eq = jc.solve_modes(cable, 350.0, N, 4).equilibrium
    ham = jc.hammer(cable, N, segment=7, peak_n=peak_n)
    y0 = (eq.coordinates, jnp.zeros_like(eq.coordinates))
    record = jc.Record(jnp.asarray(jc.paper_sensors_m(cable)), 1e-3, samples,
                       pulse_samples=pulse_sample_count(ham, 1e-3))
    response, states = _simulate(cable, eq, disc, y0, record, ham, solver)
    return response, states, eq


@pytest.mark.slow  # ~35 s of compiling on a 2-core machine
def test_the_nonlinear_response_on_support_masses_is_the_linearised_one_at_small_amplitude():
    """A 0.01 N hammer on the 3 and 2 kg mass-spring supports, 0.3 s: the nonlinear response (exponential
    integrator; the nodes' translations are coordinates) agrees with the exact linearised one (every mode
    kept, itself checked against the node system above) within 1e-3 of the peak at the sensors and 1e-2 of
    the swing at the load cell (3.6e-4 and 5.0e-3 measured).  The load cell's difference is the quadratic
    term: ~50 % at 1 N, 100 times the 0.01 N one, where massless supports leave ~3.5 % at 1 N."""
    cable = _node_cable()
    response, states, eq = _hit(cable, 0.01, jc.ExponentialRK2())
    assert bool(response.ok)
    disc = jc.discretise(N)
    ham = jc.hammer(cable, N, segment=7, peak_n=0.01)
    y0 = (eq.coordinates, jnp.zeros_like(eq.coordinates))
    record = jc.Record(jnp.asarray(jc.paper_sensors_m(cable)), 1e-3, 301)
    linear = eqx.filter_jit(jc.linear_response)(cable, eq, disc, y0, record, ham, jc.LinearResponse(cutoff_hz=jnp.inf))
    reference = np.asarray(linear.displacement_m)
    assert np.max(np.abs(np.asarray(response.displacement_m) - reference)) < 1e-3 * np.max(np.abs(reference))
    cell = np.asarray(linear.load_cell_n)
    assert np.max(np.abs(np.asarray(response.load_cell_n) - cell)) < 1e-2 * np.ptp(cell)
    (_, nodes), _ = states
    assert np.ptp(np.asarray(nodes)[:, 0, 1]) > 1e-9  # the left node moves vertically


@pytest.mark.slow  # the nonlinear record on support nodes (~40 s of compiling on a 2-core machine)
def test_the_nonlinear_response_on_undamped_support_masses_conserves_energy_and_newtons_law():
    """The same supports, every damper at 0, a 1 N hit, the non-dissipative generalised-alpha (rho_inf = 1):
    after the pulse the mechanical energy (the nodes' kinetic energy included) stays within 2e-5 of the
    energy the hit gave (6.5e-6 measured); and the load cell (the joint's pull on the anchor, read along
    the first segment's axis) is the force that moves the left node by Newton's law, m u'' + k u with u''
    the node's acceleration in the equations of motion, within 1e-9 of its swing.  (Central differences of
    the sampled node motion miss ~1.6 % of the swing: the undamped kHz wall-joint modes, aliased at 1 ms.)"""
    undamped = _node_cable(left_support_x_damping_n_s_m=0.0, left_support_y_damping_n_s_m=0.0,
                           right_support_y_damping_n_s_m=0.0, mass_damping_1_s=0.0)
    response, states, eq = _hit(undamped, 1.0, jc.GeneralisedAlpha(rho_inf=1.0), samples=501)
    assert bool(response.ok)
    motion = Motion(undamped, jc.discretise(N), eq.stretch_m)
    energy = np.asarray(_energy(states, motion))
    pulse = pulse_sample_count(jc.hammer(undamped, N, segment=7, peak_n=1.0), 1e-3)
    given = energy[pulse + 1] - energy[0]
    assert given > 0
    assert np.max(np.abs(energy[pulse + 1:] - energy[pulse + 1])) < 2e-5 * given

    q, nodes = (np.asarray(x) for x in states[0])
    left = nodes[:, 0, :]  # (T, 2): the left node's (x, y) displacement from its anchor
    times = np.arange(left.shape[0]) * 1e-3
    accel = np.asarray(_rates(times, states, motion)[1][1])[:, 0, :]  # the left node's, from the forces on it
    spring = np.array([undamped.left_support_x_stiffness_n_m, undamped.left_support_y_stiffness_n_m])
    pull = float(undamped.left_support_mass_kg) * accel + spring * left
    newton = pull[:, 0] * np.cos(q[:, 0, 2]) + pull[:, 1] * np.sin(q[:, 0, 2])
    cell = np.asarray(response.load_cell_n)
    assert np.max(np.abs(newton - cell)[pulse + 1:]) < 1e-9 * np.ptp(cell)
    assert np.ptp(accel[:, 1]) > 0.0


@pytest.mark.slow  # the massless supports' nonlinear program: ~20 s
def test_a_light_support_mass_leaves_the_massless_supports_nonlinear_response():
    """1e-6 kg nodes, every damper at 0, a 1 N hit (nonlinear: large enough that the load cell's
    second-order part shows): generalised-alpha gives the massless supports' response within 1e-5 of the
    peak at the sensors (2.6e-7 measured) and 5e-3 of the swing at the load cell (2e-3 measured, at one
    sample, the same for 1e-8 kg: the Newton tolerance's imprint on the stiff wall joint -- with it at
    1e-12 the first 250 samples agree within 6e-6)."""
    undamped = dict(left_support_x_damping_n_s_m=0.0, left_support_y_damping_n_s_m=0.0,
                    right_support_y_damping_n_s_m=0.0, mass_damping_1_s=0.0)
    light, _, _ = _hit(_node_cable(**undamped, left_support_mass_kg=1e-6, right_support_mass_kg=1e-6), 1.0,
                       jc.GeneralisedAlpha())
    massless, _, _ = _hit(_node_cable(**undamped, left_support_mass_kg=None, right_support_mass_kg=None), 1.0,
                          jc.GeneralisedAlpha())
    assert bool(light.ok) and bool(massless.ok)
    reference, cell = np.asarray(massless.displacement_m), np.asarray(massless.load_cell_n)
    assert np.max(np.abs(np.asarray(light.displacement_m) - reference)) < 1e-5 * np.max(np.abs(reference))
    assert np.max(np.abs(np.asarray(light.load_cell_n) - cell)) < 5e-3 * np.ptp(cell)


@pytest.mark.slow  # the 3-D linearised response at n = 40: ~45 s (the default tier's check is planar)
def test_a_hammer_on_support_masses_rings_at_the_modes_in_and_out_of_the_plane():
    """The linearised 3-D response (4 s) of the cable on mass-spring supports, undamped, hit obliquely at
    segment 14 of 40:
    the vertical channels' spectral peaks lie within 0.5 % of the in-plane modes with the masses, the
    horizontal channels' within 0.5 % of the out-of-plane ones (symmetric modes at midspan, antisymmetric
    at 3.3 m) for the first three of each.
    (The spectra also ring at the node-dominated modes, which `modes` leaves out: ~18 Hz here.)"""
    cable = jc.Cable(**_POLE)  # the CLI test's PyTree
    n = 40
    rig = jc.Rig(duration_s=4.0, sensor_directions=("vertical", "horizontal"))
    ham = jc.hammer(cable, n, segment=14, peak_n=1.0, direction="oblique")
    response = jc.time_response(cable, 300.0, ham, n, rig, solver=jc.LinearResponse(), chain=jc.SpatialChain())
    modes = jc.solve_spatial_modes(cable, 300.0, n, 3, torsion_count=1)  # the CLI test's program
    directions = np.asarray(response.directions)
    for family, column in ((modes.in_plane, 1), (modes.out_of_plane, 2)):
        channels = np.flatnonzero(directions[:, column] == 1.0)  # the sensor at midspan first, then 3.3 m
        for k in range(3):
            f_k = float(family.frequency_hz[k])
            signal = np.asarray(response.displacement_m[:, channels[0 if int(family.kind[k]) == 0 else 1]])
            spectrum = np.abs(np.fft.rfft(signal * np.hanning(signal.size), 64 * signal.size))
            freq = np.fft.rfftfreq(64 * signal.size, 1e-3)
            near = (freq > 0.9 * f_k) & (freq < 1.1 * f_k)
            assert abs(freq[near][np.argmax(spectrum[near])] / f_k - 1) < 0.005, (column, k, f_k)


@pytest.mark.slow  # the nonlinear 3-D program with support nodes: ~100 s of compiling
def test_the_nonlinear_3d_response_on_support_masses_is_the_linearised_one_at_small_amplitude():
    """A 0.01 N oblique hit on the pole-like supports (vertical and lateral springs, 1.5 and 0.7 kg), n = 20,
    0.3 s: the nonlinear 3-D response (exponential integrator; the nodes' x, y, z are coordinates) agrees
    with the linearised one (both node blocks) within 2e-3 of each channel's peak, vertical and
    horizontal, and the horizontal channels move (the out-of-plane family rings)."""
    cable = jc.Cable(**_POLE)
    rig = jc.Rig(duration_s=0.3, sensor_directions=("vertical", "horizontal"))
    ham = jc.hammer(cable, N, segment=7, peak_n=0.01, direction="oblique")
    nonlinear = jc.time_response(cable, 300.0, ham, N, rig, solver=jc.ExponentialRK2(), chain=jc.SpatialChain())
    linear = jc.time_response(cable, 300.0, ham, N, rig, solver=jc.LinearResponse(), chain=jc.SpatialChain())
    assert bool(nonlinear.ok) and bool(linear.ok)
    reference = np.asarray(linear.displacement_m)
    peaks = np.max(np.abs(reference), axis=0)
    assert np.all(peaks > 0.0)
    assert np.all(np.max(np.abs(np.asarray(nonlinear.displacement_m) - reference), axis=0) < 2e-3 * peaks)


@pytest.mark.slow  # two sweep programs (with and without gradients): ~50 s
def test_frequency_gradients_with_respect_to_support_mass_and_spring_match_finite_differences():
    """d f / d (left support mass, left vertical spring) of the first two in-plane modes by the sweep's
    forward-mode gradients against central differences of the same program, within 1e-5 relative."""
    fields = ("left_support_mass_kg", "left_support_y_stiffness_n_m")
    base = {"left_support_mass_kg": 0.4, "left_support_y_stiffness_n_m": 4e3}

    def cable(**change):
        return jc.Cable(**{**base, **change}, right_support_y_stiffness_n_m=4e3, right_support_mass_kg=0.4)

    grad = jc.sweep(cable(), 300.0, N, count=2, gradients=fields)
    for i, name in enumerate(fields):
        step = 1e-4 * base[name]
        up = jc.sweep(cable(**{name: base[name] + step}), 300.0, N, count=2).modes.frequency_hz
        down = jc.sweep(cable(**{name: base[name] - step}), 300.0, N, count=2).modes.frequency_hz
        np.testing.assert_allclose(np.asarray(grad.frequency_gradient)[0, i], np.asarray((up - down) / (2 * step))[0],
                                   rtol=1e-5, err_msg=name)


@pytest.mark.parametrize("make, message", [
    (lambda: jc.Cable(left_support_mass_kg=-1.0), "^left_support_mass_kg=-1.0 is invalid"),
    (lambda: jc.Cable(right_support_mass_kg=0.0), "^right_support_mass_kg=0.0 is invalid"),
    (lambda: jc.Cable(left_support_mass_kg=1.0, left_support_z_stiffness_n_m=np.inf),
     "^left_support_z_stiffness_n_m=inf is invalid with left_support_mass_kg set"),
    (lambda: jc.solve_modes(jc.Cable(right_support_y_stiffness_n_m=1e4, right_support_mass_kg=1.0), 300.0, 250, 2),
     "^right_support_mass_kg is invalid with segment_count=250"),
])
def test_bad_support_masses_are_refused_before_computing(make, message, no_computation):
    with pytest.raises(ValueError, match=message):
        make()


@pytest.mark.slow  # a 3-D program at n = 40 (~55 s of compiling on a 2-core machine)
def test_the_cli_reads_support_masses_from_a_cable_file(tmp_path, cli):
    """A cable file with a support mass: ``modes --json`` gives the library's frequencies (``simulate``
    with it: the slow tier's next test)."""
    path = _pole_file(tmp_path)
    # the continuum test's program (the same fields set, n, counts)
    code, out, err = cli("modes", "--cable", path, "--tension", "300", "--segments", 40, "--count", 3, "--model", "3d",
                         "--torsion-count", 1, "--json")
    assert code == 0, err
    (result,) = json.loads(out)["results"]
    ref = jc.solve_spatial_modes(jc.Cable(**_POLE), 300.0, 40, 3, torsion_count=1)
    assert [m["frequency_hz"] for m in result["out_of_plane_modes"]] == pytest.approx(
        np.asarray(ref.out_of_plane.frequency_hz), rel=1e-12)


@pytest.mark.slow  # ~50 s of compiling (the equilibrium on elastic supports, the response, the dense modes)
def test_the_cli_simulates_support_masses(tmp_path, cli):
    """``simulate --linear --model 3d`` with a cable file holding support masses: an oblique hit moves
    every channel, vertical and horizontal (both node blocks), and the load cell swings; ``simulate``
    (nonlinear, planar) reads what ``simulate --linear`` reads within 5 % of the peak (the default hit)."""
    path = _pole_file(tmp_path)
    code, out, err = cli("simulate", "--cable", path, "--tension", "300", "--segments", "8", "--duration", "0.2",
                         "--linear", "--model", "3d", "--hammer-direction", "oblique", "--sensor-direction", "vertical",
                         "--sensor-direction", "horizontal", "--json")
    assert code == 0, err
    result = json.loads(out)
    assert {s["direction_name"] for s in result["sensors"]} == {"vertical", "horizontal"}
    for sensor in result["sensors"]:
        assert None not in sensor["displacement_m"] and max(map(abs, sensor["displacement_m"])) > 0.0, sensor
    assert max(result["load_cell_n"]) > min(result["load_cell_n"])
    # nonlinear (planar, the default): the same vertical channels within 5 % of their peak (2.3 % measured;
    # generalised-alpha at its default 4 steps per 1 ms sample leaves ~2.6 % on massless supports too)
    code, out, err = cli("simulate", "--cable", path, "--tension", "300", "--segments", "8", "--duration", "0.2",
                         "--json")
    assert code == 0, err
    code_l, out_l, err_l = cli("simulate", "--cable", path, "--tension", "300", "--segments", "8", "--duration", "0.2",
                               "--linear", "--json")
    assert code_l == 0, err_l
    for sensor, reference in zip(json.loads(out)["sensors"], json.loads(out_l)["sensors"], strict=True):
        signal, expected = np.array(sensor["displacement_m"]), np.array(reference["displacement_m"])
        assert np.max(np.abs(signal - expected)) < 5e-2 * np.max(np.abs(expected)), sensor["position_m"]


@pytest.mark.slow  # four response programs (batched and single, linearised and nonlinear): ~80 s
def test_a_response_sweep_over_support_masses_equals_single_linearised_responses():
    """`response_sweep(solver=jc.LinearResponse())` over two tensions on mass-spring supports: each element equals its
    own `time_response` within 1e-9 of the peak; the nonlinear sweep (generalised-alpha) within
    ``newton_rtol`` (1e-7) of it: the batched and the single program round differently, which can tip a
    step's Newton iteration over its stopping threshold (one iteration or two) and move the record by up to
    the Newton tolerance (measured: 1e-8 with the suite's compile options, 6e-11 with XLA's defaults, and
    2e-11 at newton_rtol = 1e-10)."""
    cable = jc.Cable(left_support_y_stiffness_n_m=2e4, right_support_y_stiffness_n_m=2e4, left_support_mass_kg=1.5,
                     right_support_mass_kg=0.7)
    ham, rig = jc.hammer(cable, 8, segment=3), jc.Rig(duration_s=0.2)
    swept = jc.response_sweep(cable, np.array([250.0, 300.0]), ham, 8, rig, solver=jc.LinearResponse())
    assert np.all(np.asarray(swept.ok))
    for i, tension in enumerate((250.0, 300.0)):
        one = np.asarray(jc.time_response(cable, tension, ham, 8, rig, solver=jc.LinearResponse()).displacement_m)
        assert np.max(np.abs(np.asarray(swept.displacement_m[i]) - one)) < 1e-9 * np.max(np.abs(one))
    swept = jc.response_sweep(cable, np.array([250.0, 300.0]), ham, 8, rig)
    assert np.all(np.asarray(swept.ok))
    for i, tension in enumerate((250.0, 300.0)):
        one = np.asarray(jc.time_response(cable, tension, ham, 8, rig).displacement_m)
        newton = jc.GeneralisedAlpha().newton_rtol
        assert np.max(np.abs(np.asarray(swept.displacement_m[i]) - one)) < newton * np.max(np.abs(one))
