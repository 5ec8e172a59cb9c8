"""Support masses (jaxcable.physics.supports, jaxcable.solvers.support_modes): the support node as a
coordinate of its own.  The condensed (massless) node is where a massive node balances; two heavy nodes on
axial springs joined by the cable are the two-degree-of-freedom system; a string between mass-spring
supports follows the continuum frequency equation in and out of the plane; a light mass leaves the
massless supports' modes; the refined damped poles are eigenvalues of the dense state space; and what
does not model the mass (time responses) refuses it before computing."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jaxcable as jc
from jaxcable.analyses.theory import elastic_string_frequencies_hz
from jaxcable.physics.model import joint_deflections, node_energy
from jaxcable.physics.spatial import embed_planar, spatial_energy, spatial_node_energy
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


_linearise = eqx.filter_jit(node_linearisation)
_node_gradients = eqx.filter_jit(lambda q, nodes, stretch, cable, disc: (
    node_energy(q, nodes, stretch, cable, disc), jax.grad(node_energy, argnums=(0, 1))(q, nodes, stretch, cable, disc)))
_spatial_gradients = eqx.filter_jit(lambda state, nodes, stretch, cable, disc: (
    spatial_node_energy(state, nodes, stretch, cable, disc), spatial_energy(state, stretch, cable, disc),
    jax.grad(spatial_node_energy, argnums=1)(state, nodes, stretch, cable, disc)))


def test_the_condensed_node_is_where_a_massive_node_balances():
    """At the (condensed) equilibrium with support masses, `node_energy` at the condensed nodes equals the
    potential energy to 1e-12 relative and its gradient in the segments and the nodes is the equilibrium's
    residual (below 1e-7 N against a 350 N tension); the 3-D node energy likewise at the planar state."""
    cable = _node_cable()
    disc = jc.discretise(N)
    eq = jc.solve_modes(cable, 350.0, N, 4).equilibrium
    nodes = joint_deflections(eq.coordinates, eq.stretch_m, cable, disc).support_m
    assert float(nodes[0, 0]) == pytest.approx(350.0 / 2e5, rel=0.02)  # the left x spring takes ~T
    energy = float(jc.potential_energy(eq.coordinates, eq.stretch_m, cable, disc))
    value, (grad_q, grad_nodes) = _node_gradients(eq.coordinates, nodes, eq.stretch_m, cable, disc)
    assert float(value) == pytest.approx(energy, rel=1e-12)
    assert float(jnp.max(jnp.abs(grad_q))) < 1e-7 and float(jnp.max(jnp.abs(grad_nodes))) < 1e-7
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
    (lambda: jc.time_response(jc.Cable(left_support_y_stiffness_n_m=1e4, left_support_mass_kg=1.0), 300.0,
                              segment_count=8),
     "^left_support_mass_kg is invalid for a time response"),
    (lambda: jc.solve_modes(jc.Cable(right_support_y_stiffness_n_m=1e4, right_support_mass_kg=1.0), 300.0, 250, 2),
     "^right_support_mass_kg is invalid with segment_count=250"),
])
def test_support_masses_where_they_are_not_modelled_are_refused_before_computing(make, message, no_computation):
    with pytest.raises(ValueError, match=message):
        make()


def test_the_cli_reads_support_masses_from_a_cable_file(tmp_path, cli):
    """A cable file with a support mass: ``modes --json`` gives the library's frequencies; ``simulate``
    refuses it in one line before computing."""
    import json

    fields = {f"{end}_support_{dof}_stiffness_n_m": 2e4 for end in ("left", "right") for dof in ("y", "z")}
    fields.update(left_support_mass_kg=1.5, right_support_mass_kg=0.7)
    path = tmp_path / "pole.cable.toml"
    path.write_text("[cable]\n" + "".join(f"{k} = {v!r}\n" for k, v in fields.items()))
    # the continuum test's program (the same fields set, n, counts)
    code, out, err = cli("modes", "--cable", path, "--tension", "300", "--segments", 40, "--count", 3, "--model", "3d",
                         "--torsion-count", 1, "--json")
    assert code == 0, err
    (result,) = json.loads(out)["results"]
    ref = jc.solve_spatial_modes(jc.Cable(**fields), 300.0, 40, 3, torsion_count=1)
    assert [m["frequency_hz"] for m in result["out_of_plane_modes"]] == pytest.approx(
        np.asarray(ref.out_of_plane.frequency_hz), rel=1e-12)
    code, out, err = cli("simulate", "--cable", path, "--tension", "300", "--segments", "8", "--json")
    assert code == 2 and out == "" and "left_support_mass_kg is invalid for a time response" in err
    assert len(err.strip().splitlines()) == 1, err
