"""Global sensitivity measures (jaxcable.analyses.sensitivity) against functions whose Sobol indices are
known in closed form: the Ishigami function (first-order indices) and linear functions (for which the
derivative-based bound on the total index is the index itself)."""

import numpy as np
import pytest

from jaxcable.analyses.montecarlo import Distribution
from jaxcable.analyses.sensitivity import derivative_measures, first_order_indices


def test_first_order_indices_of_the_ishigami_function():
    """f = sin x1 + 7 sin^2 x2 + 0.1 x3^4 sin x1, x ~ U(-pi, pi)^3: S1 = 0.3139, S2 = 0.4424, S3 = 0.
    The given-data estimator's scatter at N = 8192 (measured over 20 seeds): 0.007, 0.011, 0.002; the
    tolerance is 3 of those."""
    a, b = 7.0, 0.1
    variance = a**2 / 8 + b * np.pi**4 / 5 + b**2 * np.pi**8 / 18 + 0.5
    exact = [0.5 * (1 + b * np.pi**4 / 5) ** 2 / variance, a**2 / 8 / variance, 0.0]
    x = np.random.default_rng(1).uniform(-np.pi, np.pi, (8192, 3))
    f = np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])
    found = [first_order_indices(x[:, i], f[:, None])[0] for i in range(3)]
    np.testing.assert_allclose(found, exact, atol=0.035)


def test_first_order_indices_of_an_input_that_does_not_vary_are_nan():
    y = np.random.default_rng(0).normal(size=(50, 2))
    assert np.isnan(first_order_indices(np.ones(50), y)).all()
    assert np.isnan(first_order_indices(np.arange(5.0), y[:5])).all()  # too few samples


def test_the_derivative_bound_equals_the_index_of_a_linear_function():
    """f = 2 x1 + 3 x2 + 0.5 log(x3): x1 normal (std 1.5), x2 uniform (0, 2), x3 log-normal (sigma 0.4).
    The Sobol indices are the variance shares 4 * 2.25, 9 * 4/12, 0.25 * 0.16; the Poincare bound is
    exact for the normal and the log-normal (linear in the standard-normal variable) and, for the
    uniform, pi^2 / 12 times less sharp (its Poincare constant (b - a)^2 / pi^2 against the variance
    (b - a)^2 / 12)."""
    rng = np.random.default_rng(2)
    distributions = (Distribution("x1", "normal", (0.0, 1.5)), Distribution("x2", "uniform", (0.0, 2.0)),
                     Distribution("x3", "lognormal", (1.0, 0.4)))
    x = [d.inverse_cdf(rng.uniform(size=40_000)) for d in distributions]
    f = (2 * x[0] + 3 * x[1] + 0.5 * np.log(x[2]))[:, None]
    gradients = [np.full_like(x[0], 2.0), np.full_like(x[0], 3.0), 0.5 / x[2]]
    shares = np.array([4 * 2.25, 9 * 4 / 12, 0.25 * 0.16])
    exact = shares / shares.sum()
    for i, d in enumerate(distributions):
        m = derivative_measures(d.poincare_scale(x[i]), gradients[i][:, None], f)
        sharpness = 12 / np.pi**2 if d.kind == "uniform" else 1.0
        assert m["total_index_bound"][0] == pytest.approx(exact[i] * sharpness, rel=0.02), d.name
        assert m["dgsm"][0] == pytest.approx(np.mean(gradients[i] ** 2), rel=1e-12)
        assert first_order_indices(x[i], f)[0] == pytest.approx(exact[i], abs=0.02), d.name


def test_an_input_without_influence_is_within_the_resolution_of_zero():
    """Random samples: an input that does not enter f scatters around 0 within a few resolutions;
    stratified (scrambled Sobol) samples put it at about minus one resolution (the noise correction
    assumes independent samples; jaxcable.analyses.sensitivity)."""
    from scipy.stats import qmc

    from jaxcable.analyses.sensitivity import first_order_resolution

    n = 2000
    resolution = first_order_resolution(n)
    assert resolution == pytest.approx(44 / 1955)  # 45 bins
    for u in (np.random.default_rng(3).uniform(size=(n, 2)), qmc.Sobol(2, scramble=True, seed=3).random_base2(11)[:n]):
        f = np.sin(2 * np.pi * u[:, 0])[:, None]
        assert abs(first_order_indices(u[:, 1], f)[0]) < 3 * resolution
        assert first_order_indices(u[:, 0], f)[0] == pytest.approx(1.0, abs=0.01)
