"""The energy, its derivatives and the kinematics, against finite differences and exact invariances."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcable import Cable, discretise, solve_equilibrium
from jaxcable.physics.model import dissipation, joint_deflections, potential_energy, support_reactions
from jaxcable.solvers.modal import linearise

EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def state():
    cable = Cable(axial_damping_n_s=3.0, shear_damping_n_s=1.0, bending_damping_n_m2_s=0.01)
    disc = discretise(12)
    eq = solve_equilibrium(cable, 200.0, 12)
    return cable, disc, eq


@eqx.filter_jit
def _matrices(cable, eq, disc):
    """K and C of `linearise` as dense matrices, in one compiled program (not op by op)."""
    lin = linearise(cable, eq, disc)
    return lin.stiffness, lin.damping


def test_stiffness_is_symmetric_and_matches_finite_differences_of_forces(state):
    cable, disc, eq = state
    k = np.asarray(_matrices(cable, eq, disc)[0])
    assert np.max(np.abs(k - k.T)) <= 1e-12 * np.max(np.abs(k))
    force = jax.jit(lambda q: -jax.grad(potential_energy)(q, eq.stretch_m, cable, disc).reshape(-1))
    q0 = eq.coordinates
    rng = np.random.default_rng(0)
    for col in rng.choice(q0.size, 6, replace=False):
        h = np.sqrt(EPS) * (1.0 if col % 3 == 2 else float(cable.span_m))
        e = jnp.zeros(q0.size).at[col].set(h).reshape(q0.shape)
        fd = -(force(q0 + e) - force(q0 - e)) / (2 * h)
        np.testing.assert_allclose(fd, k[:, col], rtol=0, atol=2e-6 * np.max(np.abs(k)))


def test_damping_matrix_is_hessian_of_dissipation_and_gives_damper_power(state):
    cable, disc, eq = state
    c = np.asarray(_matrices(cable, eq, disc)[1])
    v = np.random.default_rng(1).normal(size=eq.coordinates.size)
    two_d = 2 * dissipation(eq.coordinates, v.reshape(-1, 3), eq.stretch_m, cable, disc)
    assert float(two_d) == pytest.approx(v @ c @ v, rel=1e-12)
    assert np.all(np.linalg.eigvalsh(0.5 * (c + c.T)) > -1e-9 * np.max(np.abs(c)))


def test_energy_is_invariant_to_rigid_motion_without_supports_and_gravity():
    # Joint deflections of interior joints are frame-invariant: rotate and translate the whole chain.
    cable = Cable(gravity_m_s2=0.0)
    disc = discretise(6)
    rng = np.random.default_rng(2)
    q = jnp.asarray(rng.normal(scale=0.1, size=(6, 3)))
    d0 = joint_deflections(q, 0.0, cable, disc)
    phi, shift = 0.7, jnp.array([0.3, -0.2])
    rot = jnp.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    q1 = jnp.concatenate([q[:, :2] @ rot.T + shift, q[:, 2:] + phi], axis=1)
    d1 = joint_deflections(q1, 0.0, cable, disc)
    np.testing.assert_allclose(d1.axial_m[1:-1], d0.axial_m[1:-1], atol=1e-14)
    np.testing.assert_allclose(d1.shear_m[1:-1], d0.shear_m[1:-1], atol=1e-14)
    np.testing.assert_allclose(d1.bend_rad[1:-1], d0.bend_rad[1:-1], atol=1e-14)


def test_straight_chain_at_rest_is_unstrained_and_padding_is_inert():
    cable = Cable(gravity_m_s2=0.0)
    n, size = 5, 8
    disc = discretise(n, size=size)
    seg_len = float(cable.span_m) / n
    q = jnp.zeros((size, 3)).at[:n, 0].set(seg_len * (jnp.arange(n) + 0.5))
    assert float(potential_energy(q, 0.0, cable, disc)) == pytest.approx(0.0, abs=1e-20)
    # Moving a padding segment changes the energy only by its own inert term.
    moved = q.at[6].set(jnp.array([1.0, 2.0, 3.0]))
    assert float(potential_energy(moved, 0.0, cable, disc)) == pytest.approx(-0.5 * 14.0, rel=1e-14)


def test_support_reactions_balance_the_weight_and_match_the_wall_springs(state):
    """At equilibrium the two anchor reactions (derivatives of the energy with respect to the anchors) hold
    the cable's whole weight, pull apart with one horizontal tension H (statics of a free body), and equal
    the forces of the doubled wall springs written out by hand; the load cell is the left reaction along
    the first segment's axis."""
    from jaxcable.physics.cable import segment_constants
    from jaxcable.physics.model import load_cell_force

    cable, disc, eq = state
    q, stretch = eq.coordinates, eq.stretch_m
    left, right = (np.asarray(f) for f in support_reactions(q, stretch, cable, disc))
    weight = float(cable.weight_per_length_n_m * cable.span_m)
    scale = float(eq.tension_n)
    # the cable pulls the left anchor to the right (+x, toward it) and down; equilibrium of the free body
    np.testing.assert_allclose(left + right, [0.0, -weight], atol=1e-7 * scale)
    assert left[0] > 0 and right[0] < 0 and left[1] < 0 and right[1] < 0
    seg = segment_constants(cable, 12)
    defl = joint_deflections(q, stretch, cable, disc)
    theta0 = float(q[0, 2])
    local = 2.0 * np.array([float(seg.axial_n_m * defl.axial_m[0]), float(seg.shear_n_m * defl.shear_m[0])])
    rotation = np.array([[np.cos(theta0), -np.sin(theta0)], [np.sin(theta0), np.cos(theta0)]])
    np.testing.assert_allclose(left, rotation @ local, rtol=1e-10)
    axis = np.array([np.cos(theta0), np.sin(theta0)])
    np.testing.assert_allclose(float(load_cell_force(q, stretch, cable, disc)), left @ axis, rtol=1e-12)
    np.testing.assert_allclose(float(eq.horizontal_tension_n), left[0], rtol=1e-11)  # jitted vs eager round-off
