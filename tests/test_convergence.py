"""Convergence in n: Richardson on synthetic data; with gravity off, the extrapolated frequencies and
their sensitivities against the pinned beam-string formula and its analytic derivatives; order 2."""

import numpy as np
import pytest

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
    return convergence_study(Cable(gravity_m_s2=0.0), 350.0, [5, 10, 20, 40, 80, 160], 4, accuracy=1e-4)


def test_extrapolated_frequencies_match_the_beam_string_formula_with_order_two(study):
    cable = Cable(gravity_m_s2=0.0)
    mu, ei = float(cable.mass_per_length_kg_m), float(cable.bending_stiffness_n_m2)
    theory = beam_string_frequencies_hz(350.0, float(cable.span_m), mu, ei, 4)
    assert np.all(study.ok)
    np.testing.assert_allclose(study.extrapolated_hz, theory, rtol=1e-4)
    np.testing.assert_allclose(study.order, 2.0, atol=0.2)
    # the predicted n for 1e-4 indeed reaches it: error(n) ~ error(160) (160 / n)^p
    predicted = study.relative_error[-1] * (160.0 / study.required_segments) ** study.order
    assert np.all(predicted <= 1e-4 * 1.0001)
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
