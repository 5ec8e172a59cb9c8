"""Experimental modal analysis of a (simulated) hammer test: H1 frequency response functions, the
least-squares complex-frequency-domain (LSCF, "PolyMAX"-style) estimator of the poles, its stabilisation
diagram, and the choice of the physical modes from it.

This is post-processing of sampled signals, written in numpy (it is not differentiated).  The estimator
is the common-denominator LSCF of Guillaume et al. (2003): per output o, ``H_o(w) ~ N_o(z) / D(z)`` with
``z = exp(i w dt_fit)`` and real polynomial coefficients; the numerators are eliminated in closed form
(reduced normal equations) and the denominator solved with its highest coefficient fixed to 1.  The band
is mapped onto the unit half-circle (``dt_fit = 1 / (2 f_max)``), which keeps the z-basis well conditioned.

Hammer records are usually too short for a lightly damped cable to die out; an exponential window
``exp(-t / tau)`` on force and response removes the leakage and adds exactly ``1 / tau`` to every pole's
decay rate, which `identify_modes` subtracts again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "combination_tone",
    "combination_columns",
    "FRF",
    "frf_h1",
    "lscf_poles",
    "Stabilisation",
    "stabilisation",
    "IdentifiedModes",
    "identify_modes",
]


@dataclass(frozen=True)
class FRF:
    """H1 estimate ``H (F, k)`` [response units / N] at frequencies ``frequency_hz (F,)``, with the
    coherence ``(F, k)`` (1 for a single noise-free record) and the window's decay rate [1/s]."""

    frequency_hz: np.ndarray
    h: np.ndarray
    coherence: np.ndarray
    window_decay_1_s: float
    sample_interval_s: float


def frf_h1(force_n, response, sample_interval_s: float, window_decay_1_s: float = 0.0) -> FRF:
    """H1 = S_xf / S_ff averaged over records.

    force_n: ``(T,)`` or ``(R, T)`` force records [N]; response: ``(T, k)`` or ``(R, T, k)``.
    window_decay_1_s: rate of the exponential window applied to both (0: none).
    """
    force = np.atleast_2d(np.asarray(force_n, dtype=float))
    resp = np.asarray(response, dtype=float)
    resp = resp[None] if resp.ndim == 2 else resp
    if resp.shape[:2] != force.shape:
        raise ValueError(f"response shape {resp.shape} does not match force shape {force.shape}")
    t = np.arange(force.shape[1]) * sample_interval_s
    w = np.exp(-window_decay_1_s * t)
    f_spec = np.fft.rfft(force * w, axis=1)  # (R, F)
    x_spec = np.fft.rfft(resp * w[None, :, None], axis=1)  # (R, F, k)
    s_xf = np.mean(x_spec * np.conj(f_spec)[..., None], axis=0)
    s_ff = np.mean(np.abs(f_spec) ** 2, axis=0)[:, None]
    s_xx = np.mean(np.abs(x_spec) ** 2, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        h = s_xf / s_ff
        coherence = np.abs(s_xf) ** 2 / (s_ff * s_xx)
    freq = np.fft.rfftfreq(force.shape[1], sample_interval_s)
    return FRF(freq, h, np.nan_to_num(coherence), float(window_decay_1_s), float(sample_interval_s))


def _band(frf: FRF, band_hz):
    lo, hi = band_hz
    keep = (frf.frequency_hz >= lo) & (frf.frequency_hz <= hi)
    if np.count_nonzero(keep) < 8:
        raise ValueError(f"band_hz={band_hz!r} holds fewer than 8 spectral lines")
    return frf.frequency_hz[keep], frf.h[keep]


def lscf_poles(frequency_hz, h, order: int, dt: float) -> np.ndarray:
    """Poles [rad/s] (upper half-plane, all of them) of the order-``order`` common-denominator LSCF fit of
    ``h (F, k)`` at ``frequency_hz (F,)``, in the z-domain of the interval ``dt`` [s]
    (``1 / (2 f_max)`` maps the band onto the upper half of the unit circle)."""
    basis = np.exp(1j * 2 * np.pi * np.asarray(frequency_hz)[:, None] * dt * np.arange(order + 1))  # (F, p+1)
    r = np.real(basis.conj().T @ basis)
    m = np.zeros((order + 1, order + 1))
    r_inv = np.linalg.pinv(r)
    for column in np.asarray(h).T:
        y = -column[:, None] * basis
        s = np.real(basis.conj().T @ y)
        t = np.real(y.conj().T @ y)
        m += t - s.T @ r_inv @ s
    a = np.append(np.linalg.solve(m[:order, :order], -m[:order, order]), 1.0)
    z = np.roots(a[::-1])
    lam = np.log(z.astype(complex)) / dt
    return lam[lam.imag > 0]


@dataclass(frozen=True)
class Stabilisation:
    """Poles per model order: ``orders (P,)``, and per order arrays of frequency [Hz], damping ratio and a
    status code per pole: 0 new, 1 frequency stable, 2 frequency and damping stable ("s")."""

    orders: np.ndarray
    frequency_hz: list
    damping_ratio: list
    status: list
    frf: FRF
    band_hz: tuple


def _modal(lam: np.ndarray, window_decay: float):
    lam = lam + window_decay  # undo the exponential window: it shifted every pole left by its rate
    return np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam)


def stabilisation(
    frf: FRF,
    band_hz=(1.0, 25.0),
    orders=range(4, 41, 2),
    frequency_tol: float = 0.01,
    damping_tol: float = 0.05,
) -> Stabilisation:
    """The stabilisation diagram: LSCF at every order, poles in the band with positive damping, each
    compared with the nearest pole of the previous order (stable when the frequency moved less than
    ``frequency_tol`` and the damping ratio less than ``damping_tol``, both relative)."""
    freq, h = _band(frf, band_hz)
    orders = np.asarray(list(orders))
    out_f, out_z, out_s = [], [], []
    prev_f = prev_z = np.array([])
    for p in orders:
        f, z = _modal(lscf_poles(freq, h, int(p), 0.5 / band_hz[1]), frf.window_decay_1_s)
        keep = (f >= band_hz[0]) & (f <= band_hz[1]) & (z > 0) & (z < 1)
        f, z = f[keep], z[keep]
        order = np.argsort(f)
        f, z = f[order], z[order]
        status = np.zeros(f.shape, dtype=int)
        if prev_f.size:
            nearest = np.argmin(np.abs(f[:, None] - prev_f[None, :]), axis=1)
            df = np.abs(f - prev_f[nearest]) / f
            dz = np.abs(z - prev_z[nearest]) / z
            status = np.where(df < frequency_tol, np.where(dz < damping_tol, 2, 1), 0)
        out_f.append(f)
        out_z.append(z)
        out_s.append(status)
        prev_f, prev_z = f, z
    return Stabilisation(orders, out_f, out_z, out_s, frf, tuple(band_hz))


@dataclass(frozen=True)
class IdentifiedModes:
    """Physical modes read off a stabilisation diagram: ``frequency_hz (m,)``, ``damping_ratio (m,)``
    (medians over the stable poles of each column) and ``support (m,)``, the number of orders in which the
    mode was stable."""

    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    support: np.ndarray


def identify_modes(diagram: Stabilisation, min_support: float = 0.3, cluster_tol: float = 0.01) -> IdentifiedModes:
    """Columns of the diagram: stable poles ("s") grouped by frequency (a gap above ``cluster_tol``
    relative starts a new group); groups seen in at least ``min_support`` of the orders are modes."""
    stable = [s == 2 for s in diagram.status]
    f = np.concatenate([fi[si] for fi, si in zip(diagram.frequency_hz, stable, strict=True)])
    z = np.concatenate([zi[si] for zi, si in zip(diagram.damping_ratio, stable, strict=True)])
    if f.size == 0:
        return IdentifiedModes(np.array([]), np.array([]), np.array([], dtype=int))
    order = np.argsort(f)
    f, z = f[order], z[order]
    starts = np.concatenate([[0], np.nonzero(np.diff(f) / f[1:] > cluster_tol)[0] + 1, [f.size]])
    need = min_support * len(diagram.orders)
    freqs, damps, support = [], [], []
    for a, b in zip(starts[:-1], starts[1:], strict=True):
        if b - a >= need:
            freqs.append(np.median(f[a:b]))
            damps.append(np.median(z[a:b]))
            support.append(b - a)
    return IdentifiedModes(np.array(freqs), np.array(damps), np.array(support, dtype=int))


def combination_tone(frequency_hz: float, model_hz, tolerance: float = 0.015, mode_gap: float = 0.03) -> str | None:
    """``"f2 - f1"`` (1-based model modes) when ``frequency_hz`` [Hz] is the sum or difference of two model
    frequencies ``f_i, f_j`` within ``tolerance * (f_i + f_j)`` (the errors of both add, and a nonlinear
    test shifts them) and not within ``mode_gap`` (relative) of a model frequency: a combination tone of a
    nonlinear response, not a mode.  None otherwise."""
    model = np.asarray(model_hz, dtype=float)
    if model.size == 0 or np.min(np.abs(model - frequency_hz)) <= mode_gap * frequency_hz:
        return None
    best, best_error = None, np.inf
    for i in range(model.size):
        for j in range(i, model.size):
            for value, text in ((model[j] - model[i], f"f{j + 1} - f{i + 1}"),
                                (model[i] + model[j], f"f{i + 1} + f{j + 1}")):
                error = abs(value - frequency_hz)
                if value > 0 and error <= tolerance * (model[i] + model[j]) and error < best_error:
                    best, best_error = text, error
    return best


def combination_columns(diagram: Stabilisation, model_hz, tolerance: float = 0.015, min_orders: int = 3) -> list:
    """Stable columns of a stabilisation diagram that sit at sums or differences of the model frequencies
    ``model_hz`` [Hz] (and not at a model frequency; see `combination_tone`):
    ``[{"frequency_hz", "combination", "stable_orders"}]`` for each combination in the band with a
    frequency-stable pole near it (within ``tolerance * (f_i + f_j)``) at ``min_orders`` orders or more.
    ``frequency_hz`` is the median of those poles.  They read like extra modes and are not."""
    model = np.asarray(model_hz, dtype=float)
    lo, hi = diagram.band_hz
    found = {}
    for i in range(model.size):
        for j in range(i, model.size):
            for value, text in ((model[j] - model[i], f"f{j + 1} - f{i + 1}"),
                                (model[i] + model[j], f"f{i + 1} + f{j + 1}")):
                width = tolerance * (model[i] + model[j])
                if not lo <= value <= hi or text in found:
                    continue
                poles = [f[(np.abs(f - value) <= width) & (status >= 1)]
                         for f, status in zip(diagram.frequency_hz, diagram.status, strict=True)]
                orders = sum(p.size > 0 for p in poles)
                if orders < min_orders:
                    continue
                centre = float(np.median(np.concatenate(poles)))
                if combination_tone(centre, model, tolerance) is not None:
                    found[text] = {"frequency_hz": centre, "combination": text, "stable_orders": int(orders)}
    merged = []  # one entry per column: combinations that land on the same poles share it
    for tone in sorted(found.values(), key=lambda tone: tone["frequency_hz"]):
        if merged and abs(tone["frequency_hz"] - merged[-1]["frequency_hz"]) <= 0.005 * tone["frequency_hz"]:
            merged[-1]["combination"] += f" = {tone['combination']}"
            merged[-1]["stable_orders"] = max(merged[-1]["stable_orders"], tone["stable_orders"])
        else:
            merged.append(dict(tone))
    return merged
