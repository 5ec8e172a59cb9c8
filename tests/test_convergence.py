"""Convergence in n: Richardson on synthetic data; with gravity off, the extrapolated frequencies and
their sensitivities against the pinned beam-string formula and its analytic derivatives; order 2."""

import numpy as np
import pytest

import jaxcable as jc
from jaxcable import Cable
from jaxcable.analyses.convergence import convergence_study, richardson
from jaxcable.analyses.theory import beam_string_frequencies_hz, beam_string_frequency_derivatives


def test_richardson_recovers_limit_and_order_of_a_power_law():
    n = np.array([7.0, 13.0, 29.0, 50.0])
    values = np.stack([1.0 + 3.0 * n**-2.5, 2.0 - 0.5 * n**-1.0], axis=1)
    limit, order = richardson(n, values)
    np.testing.assert_allclose(limit, [1.0, 2.0], rtol=1e-10)
    np.testing.assert_allclose(order, [2.5, 1.0], rtol=1e-8)


@pytest.fixture(scope="module")
def study():
    return convergence_study(Cable(gravity_m_s2=0.0), 350.0, [5, 10, 20, 40, 80, 160], 4)


def test_extrapolated_frequencies_match_the_beam_string_formula_with_order_two(study):
    cable = Cable(gravity_m_s2=0.0)
    mu, ei = float(cable.mass_per_length_kg_m), float(cable.bending_stiffness_n_m2)
    theory = beam_string_frequencies_hz(350.0, float(cable.span_m), mu, ei, 4)
    assert np.all(study.ok)
    np.testing.assert_allclose(study.extrapolated_hz, theory, rtol=1e-4)
    np.testing.assert_allclose(study.order, 2.0, atol=0.2)
    # the predicted n for 1e-4 indeed reaches it: error(n) ~ error(160) (160 / n)^p
    for accuracy in (1e-3, 1e-4):
        required = study.required_segments(accuracy)
        predicted = study.relative_error[-1] * (160.0 / required) ** study.order
        assert np.all(predicted <= accuracy * 1.0001)
        # and one segment fewer would not: the smallest such n (rounded up from the fitted law)
        assert np.all(study.relative_error[-1] * (160.0 / (required - 1)) ** study.order > accuracy)
    for bad in (0.0, 1.0, -1e-3, float("nan"), "1e-3"):
        with pytest.raises(ValueError, match=f"^accuracy={bad!r} is invalid"):
            study.required_segments(bad)
    assert np.all(np.diff(study.relative_error, axis=0) < 0)  # monotone convergence


def test_sensitivities_converge_to_the_analytic_beam_string_derivatives(study):
    cable = Cable(gravity_m_s2=0.0)
    mu, ei, ea = float(cable.mass_per_length_kg_m), float(cable.bending_stiffness_n_m2), float(cable.axial_stiffness_n)
    d_tension, d_ei = beam_string_frequency_derivatives(350.0, float(cable.span_m), mu, ei, 4)
    np.testing.assert_allclose(study.extrapolated_sensitivity[0], d_tension, rtol=1e-3)
    np.testing.assert_allclose(study.extrapolated_sensitivity[1], d_ei, rtol=1e-3)
    # without sag the frequencies hardly depend on EA: normalised sensitivity ~ T / (2 EA) = 3e-5
    normalised = study.extrapolated_sensitivity[2] * ea / study.extrapolated_hz
    assert np.all(np.abs(normalised) < 1e-4)
    # and the finite-n sensitivities approach the limit as n grows
    err = np.abs(study.sensitivity[0] - study.extrapolated_sensitivity[0])
    assert np.all(err[-1] < err[0])


def test_bad_segment_counts_are_rejected():
    with pytest.raises(ValueError, match="segment_counts"):
        convergence_study(Cable(), 350.0, [10, 5, 20], 2)


@pytest.mark.slow
def test_3d_convergence_follows_the_out_of_plane_family_to_its_limits():
    """``chain=jc.SpatialChain()``: the out-of-plane family converges at order 2 like the in-plane one; without gravity
    its Richardson limits are the beam-string frequencies (1e-4), with gravity the first out-of-plane mode
    converges below the sag-raised in-plane one and within 1 % of the taut string at H (Irvine: sag does
    not raise out-of-plane modes)."""
    counts = [10, 20, 40, 80]
    taut = convergence_study(Cable(gravity_m_s2=0.0), 350.0, counts, 3, sensitivities=False, chain=jc.SpatialChain())
    cable = Cable(gravity_m_s2=0.0)
    theory = beam_string_frequencies_hz(350.0, float(cable.span_m), float(cable.mass_per_length_kg_m),
                                        float(cable.bending_stiffness_n_m2), 3)
    lateral = taut.out_of_plane
    assert np.all(lateral.ok) and np.all(np.isnan(lateral.sensitivity))
    np.testing.assert_allclose(lateral.extrapolated_hz, theory, rtol=1e-4)
    np.testing.assert_allclose(lateral.order, 2.0, atol=0.2)
    sagged = convergence_study(Cable(), 200.0, counts, 2, sensitivities=False, chain=jc.SpatialChain())
    first_in_plane, first_lateral = sagged.extrapolated_hz[0], sagged.out_of_plane.extrapolated_hz[0]
    assert first_lateral < first_in_plane
    eq = jc.solve_equilibrium(Cable(), 200.0, 80)
    string = beam_string_frequencies_hz(float(eq.horizontal_tension_n), float(Cable().span_m),
                                        float(Cable().mass_per_length_kg_m), float(Cable().bending_stiffness_n_m2), 1)
    assert abs(first_lateral / string[0] - 1) < 0.01
    with pytest.raises(ValueError, match="chain='2d' is invalid"):
        convergence_study(Cable(), 350.0, counts, 2, chain="2d")
