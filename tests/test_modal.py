"""Modes against the beam-string formula, Irvine's suspended-cable theory, and the dense state-space
eigenproblem; damping against the first-order estimate; no retracing."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import programs_lowered

from jaxcable import Cable, discretise, solve_modes
from jaxcable.analyses.theory import (
    beam_string_frequencies_hz,
    irvine_lambda2,
    irvine_symmetric_frequencies_hz,
    taut_string_antisymmetric_frequencies_hz,
)
from jaxcable.physics.model import mass_diagonal
from jaxcable.solvers.modal import ANTISYMMETRIC, SYMMETRIC, linearise, modes, state_space_eigenvalues, undamped_modes
from jaxcable.solvers.statics import equilibrium

TABLE3_TENSIONS = (91.4, 140.6, 230.8, 300.7, 350.0, 400.0)


def test_beam_string_without_gravity():
    cable = Cable(gravity_m_s2=0.0)
    res = solve_modes(cable, 350.0, 80, count=3)
    theory = beam_string_frequencies_hz(
        350.0, 3.6, float(cable.mass_per_length_kg_m), float(cable.bending_stiffness_n_m2), 3
    )
    np.testing.assert_allclose(res.modes.frequency_hz, theory, rtol=1e-3)
    assert list(np.asarray(res.modes.kind)) == [SYMMETRIC, ANTISYMMETRIC, SYMMETRIC]


@pytest.mark.parametrize("segments, tol", [(60, 0.015), pytest.param(120, 0.01, marks=pytest.mark.slow)])
def test_sagged_cable_against_irvine(segments, tol):
    cable = Cable(bending_stiffness_n_m2=1e-6)
    mu, w, ea = float(cable.mass_per_length_kg_m), float(cable.weight_per_length_n_m), float(cable.axial_stiffness_n)
    for tension in TABLE3_TENSIONS:
        res = solve_modes(cable, tension, segments, count=8)
        h = float(res.equilibrium.horizontal_tension_n)
        f = np.asarray(res.modes.frequency_hz)
        kind = np.asarray(res.modes.kind)
        lam2 = irvine_lambda2(h, 3.6, w, ea)
        sym = irvine_symmetric_frequencies_hz(h, 3.6, mu, lam2, 2)
        anti = taut_string_antisymmetric_frequencies_hz(h, 3.6, mu, 2)
        np.testing.assert_allclose(f[kind == SYMMETRIC][:2], sym, rtol=tol, err_msg=f"T={tension}")
        np.testing.assert_allclose(f[kind == ANTISYMMETRIC][:2], anti, rtol=0.01, err_msg=f"T={tension}")


def test_symmetric_and_antisymmetric_cross_inside_table3_range():
    cable = Cable()
    low = solve_modes(cable, 91.4, 30, count=2).modes.kind
    high = solve_modes(cable, 400.0, 30, count=2).modes.kind
    assert list(np.asarray(low)) == [ANTISYMMETRIC, SYMMETRIC]  # lambda^2 >> 4 pi^2
    assert list(np.asarray(high)) == [SYMMETRIC, ANTISYMMETRIC]  # lambda^2 < 4 pi^2


def _damped_cable(scale):
    return Cable(axial_damping_n_s=5.0 * scale, shear_damping_n_s=1.0 * scale, bending_damping_n_m2_s=2e-3 * scale)


def test_refined_poles_equal_dense_state_space_eigenvalues():
    cable, disc = _damped_cable(10.0), discretise(20)
    res = solve_modes(cable, 230.8, 20, count=8)
    dense_poles = eqx.filter_jit(lambda c, eq: state_space_eigenvalues(linearise(c, eq, disc)))
    dense = np.asarray(dense_poles(cable, res.equilibrium))
    for lam in np.asarray(res.modes.eigenvalue):
        nearest = dense[np.argmin(np.abs(dense - lam))]
        assert abs(nearest - lam) <= 1e-9 * abs(lam)
    assert np.all(np.asarray(res.modes.valid))


@eqx.filter_jit
def _first_order_damping(cable, eq, disc, index):
    """First-order damping ratios phi^T C phi / (2 omega) of the undamped modes ``index``."""
    lin = linearise(cable, eq, disc)
    omega2, shapes = undamped_modes(lin)
    phi = shapes[:, index]
    return jnp.einsum("ik,ij,jk->k", phi, lin.damping, phi) / (2 * jnp.sqrt(omega2[index]))


@pytest.mark.slow  # two programs of its own (~20 s); test_refined_poles checks damped poles
def test_damped_tends_to_undamped_and_light_damping_matches_first_order():
    disc = discretise(20)
    errors = []
    for scale in (1e-1, 1e-2, 1e-3):
        cable = _damped_cable(scale)
        res = solve_modes(cable, 300.7, 20, count=6)
        md = res.modes
        omega_n = 2 * np.pi * np.asarray(md.undamped_frequency_hz)
        errors.append(np.max(np.abs(np.asarray(md.eigenvalue) / (1j * omega_n) - 1)))
        np.testing.assert_allclose(md.damping_ratio, _first_order_damping(cable, res.equilibrium, disc, md.index),
                                   rtol=5 * scale)
    # the poles approach +-i omega linearly in the damping
    assert 0.8e-2 < errors[2] / errors[0] < 1.2e-2 and 0.08 < errors[1] / errors[0] < 0.12


@pytest.mark.slow
def test_damping_ratio_gradient_matches_finite_differences():
    disc = discretise(16)

    @jax.jit
    def zeta(c_bend):
        cable = Cable(axial_damping_n_s=50.0, bending_damping_n_m2_s=c_bend)
        eq = equilibrium(cable, 200.0, disc)
        md = modes(cable, eq, disc, 3)
        return jnp.concatenate([md.damping_ratio, md.damped_frequency_hz])

    # Eigenvalues carry up to ~eps ||K|| / omega^2 relative noise (omega^2 spans 1e2..1e10), so the
    # central-difference step is 3e-3 of the value rather than sqrt(eps) (measured: FD converges to the
    # autodiff value as h shrinks to 3e-3 x, then noise takes over).
    x0 = 0.02
    h = 3e-3 * x0
    fd = (zeta(x0 + h) - zeta(x0 - h)) / (2 * h)
    np.testing.assert_allclose(jax.jacfwd(zeta)(x0), fd, rtol=2e-5)


def test_frequency_gradients_match_beam_string_derivatives():
    disc = discretise(80)
    cable0 = Cable(gravity_m_s2=0.0)

    def f(tension, ei):
        cable = Cable(gravity_m_s2=0.0, bending_stiffness_n_m2=ei)
        return modes(cable, equilibrium(cable, tension, disc), disc, 3).frequency_hz

    d_t, d_ei = jax.jit(jax.jacfwd(f, argnums=(0, 1)))(350.0, cable0.bending_stiffness_n_m2)
    from jaxcable.analyses.theory import beam_string_frequency_derivatives

    th_t, th_ei = beam_string_frequency_derivatives(
        350.0, 3.6, float(cable0.mass_per_length_kg_m), float(cable0.bending_stiffness_n_m2), 3
    )
    np.testing.assert_allclose(d_t, th_t, rtol=2e-3)
    np.testing.assert_allclose(d_ei, th_ei, rtol=2e-2)


def test_changing_values_does_not_retrace():
    """`solve_modes` with other tensions and material values reuses its program: nothing is traced or
    lowered again (counted by JAX's own monitoring events, through the public entry point)."""
    assert bool(solve_modes(Cable(), 150.0, 20, count=4).equilibrium.converged)  # compiles (or reuses)
    before = programs_lowered()
    for tension, ea, ei in ((100.0, 5e6, 0.5), (200.0, 4e6, 0.3), (350.0, 1e6, 0.9)):
        out = solve_modes(Cable(axial_stiffness_n=ea, bending_stiffness_n_m2=ei), tension, 20, count=4)
        assert bool(out.equilibrium.converged)
    assert programs_lowered() == before


@pytest.mark.slow  # clears every cache (~25 s); test_changing_values_does_not_retrace guards retracing
def test_public_entry_point_compiles_once_per_segment_count():
    jax.clear_caches()  # this worker may have compiled the program in an earlier module
    before = programs_lowered()
    solve_modes(Cable(gravity_m_s2=9.0), 100.0, 11, count=3)
    assert programs_lowered() > before  # a new segment count is a new program
    before = programs_lowered()
    for tension, ei in ((120.0, 0.4), (220.0, 0.6), (320.0, 0.2)):
        solve_modes(Cable(bending_stiffness_n_m2=ei, gravity_m_s2=9.0), tension, 11, count=3)
    assert programs_lowered() == before


@pytest.mark.slow  # two programs at n = 120 (~35 s of compiling on a 2-core machine)
def test_clamped_ends_raise_frequencies_as_tensioned_beam_asymptotics():
    # Tensioned beam, eps = sqrt(EI / (T L^2)) small: clamped / pinned - 1 = 2 eps + 4 eps^2 + O(eps^3)
    cable = Cable(gravity_m_s2=0.0)
    tension = 20.0
    eps = np.sqrt(float(cable.bending_stiffness_n_m2) / (tension * 3.6**2))
    pinned = solve_modes(cable, tension, 120, count=2).modes.frequency_hz
    clamped = solve_modes(cable, tension, 120, count=2, end_condition="clamped").modes.frequency_hz
    np.testing.assert_allclose(clamped / pinned - 1, 2 * eps + 4 * eps**2, rtol=0.05)


def test_count_larger_than_resolvable_is_rejected():
    with pytest.raises(ValueError, match=r"^count=12 is invalid"):
        solve_modes(Cable(), 200.0, 10, count=12)


def test_mass_proportional_damping_gives_alpha_over_two_omega():
    alpha = 0.4
    res = solve_modes(Cable(mass_damping_1_s=alpha), 300.0, 20, count=4)
    omega = 2 * np.pi * np.asarray(res.modes.undamped_frequency_hz)
    # only translations are damped: zeta = alpha / (2 omega) times the translational share of the modal mass
    # (the rotational share, J theta^2, grows like (k pi l / L)^2 / 12: 3 % for mode 4 at n = 20)
    m = np.asarray(mass_diagonal(Cable(), discretise(20)))
    u = np.asarray(res.modes.shapes)
    translational = np.sum(m[:, :2] * u[..., :2] ** 2, axis=(1, 2)) / np.sum(m * u**2, axis=(1, 2))
    assert np.all(translational < 1.0) and np.all(translational > 0.95)
    np.testing.assert_allclose(np.asarray(res.modes.damping_ratio), alpha * translational / (2 * omega), rtol=1e-3)


def test_at_the_crossover_the_modes_stay_ascending_labelled_and_valid():
    """Damped, exactly at the symmetric / antisymmetric crossover T* (where the computed undamped pair is
    an arbitrary mixture of the two modes) and 1e-7 N to either side: both modes are resolved, one of each
    symmetry, in ascending frequency, and their values continue smoothly through T*."""
    from scipy.optimize import brentq

    cable = Cable(axial_damping_n_s=4.77, bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47)

    def gap(tension):
        md = solve_modes(cable, tension, 30, count=2).modes
        f, kind = np.asarray(md.undamped_frequency_hz), np.asarray(md.kind)
        return f[kind == SYMMETRIC][0] - f[kind == ANTISYMMETRIC][0]

    crossover = brentq(gap, 220.0, 236.0, xtol=1e-12)
    rows = []
    for tension in crossover + 1e-7 * np.arange(-4, 5):
        md = solve_modes(cable, tension, 30, count=2).modes
        assert np.all(np.asarray(md.valid)), tension
        f = np.asarray(md.frequency_hz)
        assert f[0] <= f[1] and sorted(np.asarray(md.kind).tolist()) == [SYMMETRIC, ANTISYMMETRIC]
        by_kind = dict(zip(np.asarray(md.kind).tolist(), zip(f, np.asarray(md.damping_ratio), strict=True),
                           strict=True))
        rows.append([*by_kind[SYMMETRIC], *by_kind[ANTISYMMETRIC]])
    rows = np.asarray(rows)
    # each mode's frequency and damping ratio move by round-off-sized steps, monotonically, through T*
    steps = np.diff(rows, axis=0)
    assert np.all(np.abs(steps) < 1e-7 * np.abs(rows[1:]))
    assert np.all(np.sign(steps[:, 0]) == np.sign(steps[0, 0])) and np.all(np.sign(steps[:, 2]) == np.sign(steps[0, 2]))


def test_an_overdamped_mode_is_reported_per_mode_and_the_count_is_kept():
    """Mass-proportional damping alpha = 100 1/s gives zeta = alpha / (2 omega): > 1 for the first mode at
    300 N (~5 Hz), < 1 for the next three.  Four modes come back: three resolved (ascending, zeta as the
    formula) and one marked overdamped with its reason."""
    from jaxcable.solvers.modal import MODE_OVERDAMPED, MODE_RESOLVED, MODE_STATUS

    alpha = 100.0
    res = solve_modes(Cable(mass_damping_1_s=alpha), 300.0, 20, count=4)
    undamped = solve_modes(Cable(), 300.0, 20, count=4).modes
    omega = 2 * np.pi * np.asarray(undamped.undamped_frequency_hz)
    md = res.modes
    status = np.asarray(md.status).tolist()
    assert status == [MODE_RESOLVED] * 3 + [MODE_OVERDAMPED] and "overdamped" in MODE_STATUS[MODE_OVERDAMPED]
    assert alpha / (2 * omega[0]) > 1 > alpha / (2 * omega[1])
    # zeta = alpha / (2 omega) times the translational share of the modal mass, as in the test above
    m = np.asarray(mass_diagonal(Cable(), discretise(20)))
    u = np.asarray(undamped.shapes)
    translational = np.sum(m[:, :2] * u[..., :2] ** 2, axis=(1, 2)) / np.sum(m * u**2, axis=(1, 2))
    np.testing.assert_allclose(np.asarray(md.damping_ratio)[:3], alpha * translational[1:] / (2 * omega[1:]),
                               rtol=0.01)
    assert np.all(np.diff(np.asarray(md.frequency_hz)[:3]) > 0)
