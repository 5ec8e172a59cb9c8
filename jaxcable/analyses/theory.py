"""Continuum theory for validation and plots (numpy, float64): the pinned beam-string, the linear theory
of a suspended elastic cable (Irvine & Caughey), the catenary / parabola sag, and the taut string between
elastic supports (springs and masses).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "beam_string_frequencies_hz",
    "beam_string_frequency_derivatives",
    "irvine_lambda2",
    "irvine_symmetric_frequencies_hz",
    "taut_string_antisymmetric_frequencies_hz",
    "parabolic_sag_m",
    "catenary_sag_m",
    "elastic_string_frequencies_hz",
    "continuum_curves",
]


def beam_string_frequencies_hz(tension_n, span_m, mass_per_length_kg_m, bending_stiffness_n_m2, count):
    """f_k = (k / 2L) sqrt(T / mu) sqrt(1 + (k pi)^2 EI / (T L^2)), k = 1..count, pinned-pinned [Hz]."""
    k = np.arange(1, count + 1)
    t = np.asarray(tension_n, dtype=float)[..., None]
    return (
        k / (2.0 * span_m) * np.sqrt(t / mass_per_length_kg_m)
        * np.sqrt(1.0 + (k * np.pi) ** 2 * bending_stiffness_n_m2 / (t * span_m**2))
    )


def beam_string_frequency_derivatives(tension_n, span_m, mass_per_length_kg_m, bending_stiffness_n_m2, count):
    """Analytic d f_k / d T [Hz/N] and d f_k / d EI [Hz/(N m^2)] of `beam_string_frequencies_hz`."""
    k = np.arange(1, count + 1)
    t = float(tension_n)
    f = beam_string_frequencies_hz(t, span_m, mass_per_length_kg_m, bending_stiffness_n_m2, count)
    # f^2 = (k / 2L)^2 (T + (k pi / L)^2 EI) / mu
    c = (k / (2.0 * span_m)) ** 2 / mass_per_length_kg_m
    return c / (2.0 * f), c * (k * np.pi / span_m) ** 2 / (2.0 * f)


def parabolic_sag_m(horizontal_tension_n, span_m, weight_per_length_n_m):
    """d = w L^2 / (8 H) [m]."""
    return weight_per_length_n_m * span_m**2 / (8.0 * np.asarray(horizontal_tension_n, dtype=float))


def catenary_sag_m(horizontal_tension_n, span_m, weight_per_length_n_m):
    """Midspan sag of a catenary of parameter a = H / w over chord L: a (cosh(L / 2a) - 1) [m]."""
    a = np.asarray(horizontal_tension_n, dtype=float) / weight_per_length_n_m
    return a * (np.cosh(span_m / (2.0 * a)) - 1.0)


def irvine_lambda2(horizontal_tension_n, span_m, weight_per_length_n_m, axial_stiffness_n):
    """Irvine's parameter lambda^2 = (w L / H)^2 L / (H L_e / EA), L_e = L (1 + 8 (d / L)^2)."""
    h = np.asarray(horizontal_tension_n, dtype=float)
    sag = parabolic_sag_m(h, span_m, weight_per_length_n_m)
    effective_length = span_m * (1.0 + 8.0 * (sag / span_m) ** 2)
    return (weight_per_length_n_m * span_m / h) ** 2 * span_m / (h * effective_length / axial_stiffness_n)


def irvine_symmetric_frequencies_hz(
    horizontal_tension_n, span_m, mass_per_length_kg_m, lambda2, count
) -> np.ndarray:
    """Symmetric in-plane modes of a suspended cable: roots of tan(b/2) = b/2 - (4 / lambda^2) (b/2)^3,
    omega = (b / L) sqrt(H / mu).  The k-th root has b/2 in ((k - 1/2) pi, (k + 1/2) pi) (the left side
    minus the right is increasing there), found by bisection."""
    h = float(horizontal_tension_n)
    roots = []
    for k in range(1, count + 1):
        lo, hi = (k - 0.5) * np.pi + 1e-12, (k + 0.5) * np.pi - 1e-12
        for _ in range(200):
            x = 0.5 * (lo + hi)
            g = np.tan(x) - x + 4.0 * x**3 / lambda2
            lo, hi = (lo, x) if g > 0 else (x, hi)
        roots.append(lo + hi)  # b = 2 x
    beta = np.asarray(roots)
    return beta / span_m * np.sqrt(h / mass_per_length_kg_m) / (2.0 * np.pi)


def taut_string_antisymmetric_frequencies_hz(horizontal_tension_n, span_m, mass_per_length_kg_m, count):
    """Antisymmetric in-plane modes, unaffected by sag: f_k = (k / L) sqrt(H / mu) [Hz]."""
    k = np.arange(1, count + 1)
    return k / span_m * np.sqrt(float(horizontal_tension_n) / mass_per_length_kg_m)


def elastic_string_frequencies_hz(tension_n, span_m, mass_per_length_kg_m, spring_n_m, count, support_mass_kg=0.0):
    """The ``count`` lowest frequencies [Hz] of a taut string (no bending) between two equal elastic
    supports: a spring ``spring_n_m`` k [N/m] and a mass ``support_mass_kg`` M [kg] at each end, moving
    across the string.  At an end T u' = +-(k - M omega^2) u with omega = beta sqrt(T / mu), so with
    k_eff = k - M beta^2 T / mu symmetric modes solve T beta tan(beta L / 2) = k_eff and antisymmetric ones
    T beta cot(beta L / 2) = -k_eff (written without poles, roots bracketed on a fine grid)."""
    from scipy.optimize import brentq

    t, span, mu = float(tension_n), float(span_m), float(mass_per_length_kg_m)

    def k_eff(b):
        return spring_n_m - support_mass_kg * b * b * t / mu

    def symmetric(b):
        return np.sin(b * span / 2) * t * b - k_eff(b) * np.cos(b * span / 2)

    def antisymmetric(b):
        return np.cos(b * span / 2) * t * b + k_eff(b) * np.sin(b * span / 2)

    grid = np.linspace(1e-6, (count + 2) * np.pi / span, 400 * (count + 2))
    roots = []
    for g in (symmetric, antisymmetric):
        values = g(grid)
        roots += [brentq(g, a, b) for a, b, va, vb in zip(grid[:-1], grid[1:], values[:-1], values[1:], strict=True)
                  if va * vb < 0]
    return np.sort(roots)[:count] * np.sqrt(t / mu) / (2.0 * np.pi)


def continuum_curves(cable, horizontal_tension_n, symmetric_count: int, antisymmetric_count: int) -> dict:
    """The continuum theory along a tension sweep, at the model's horizontal tensions ``(T,)`` [N]:
    ``{"symmetric_hz": (T, symmetric_count), "antisymmetric_hz": (T, antisymmetric_count)}`` — Irvine's
    symmetric modes (the taut string's odd modes without gravity) and the taut string's antisymmetric ones."""
    mu, w = float(cable.mass_per_length_kg_m), float(cable.weight_per_length_n_m)
    span, ea = float(cable.span_m), float(cable.axial_stiffness_n)
    sym_curve, anti_curve = [], []
    for h in np.atleast_1d(np.asarray(horizontal_tension_n, dtype=float)):
        if w > 0:
            sym_curve.append(irvine_symmetric_frequencies_hz(h, span, mu, irvine_lambda2(h, span, w, ea),
                                                             symmetric_count))
        else:
            sym_curve.append((2 * np.arange(symmetric_count) + 1) / (2 * span) * np.sqrt(h / mu))
        anti_curve.append(taut_string_antisymmetric_frequencies_hz(h, span, mu, antisymmetric_count))
    return {"symmetric_hz": np.asarray(sym_curve), "antisymmetric_hz": np.asarray(anti_curve)}
