"""Segment-count convergence: frequencies and their sensitivities against n, Richardson extrapolation,
observed order of convergence, and the n needed for a requested accuracy.

All segment counts run in one padded, compiled program (the batching engine).  Sensitivities are
forward-mode autodiff derivatives of each frequency with respect to the tension, EI and EA, through the
equilibrium (implicit adjoint) and the eigen-analysis — the derivatives a gradient-based calibration relies
on — carried as tangents of the same solve that gives the frequencies.

``chain=SpatialChain()`` also follows the out-of-plane transverse family of the 3-D chain (`jaxcable.analyses.spatial`)
over the same counts, in one more padded program; its study is ``out_of_plane`` (frequencies, Richardson
limits, orders and required counts; its sensitivities are not computed).  The in-plane study is the
planar one: the in-plane block of the 3-D chain is the planar model.
"""

from __future__ import annotations

import equinox as eqx
import numpy as np

from ..physics.cable import Cable
from ..physics.chains import PLANAR, Chain, check_chain
from ..physics.model import EndCondition
from .batching import Batching, check_batching, plan_batch, run_batch
from .solve import modal_problem
from .spatial import SpatialProblem
from .sweeps import validate_sweep

__all__ = ["ConvergenceStudy", "convergence_study", "richardson", "check_accuracy", "SENSITIVITY_PARAMETERS"]

#: Parameters whose frequency sensitivities the study reports: (``"tension_n"`` or a Cable field, unit).
SENSITIVITY_PARAMETERS = (
    ("tension_n", "Hz/N"),
    ("bending_stiffness_n_m2", "Hz/(N m^2)"),
    ("axial_stiffness_n", "Hz/N"),
)


class ConvergenceStudy(eqx.Module):
    """Convergence of the ``k`` lowest modes over ``N`` segment counts (numpy arrays).

    Attributes:
        segment_count: ``(N,)`` ascending.
        frequency_hz: ``(N, k)``.
        extrapolated_hz: ``(k,)`` Richardson limit from the three finest counts.
        relative_error: ``(N, k)`` |f_n - f_inf| / f_inf.
        order: ``(k,)`` observed order of convergence p (error ~ n^-p).
        sensitivity: ``(P, N, k)`` d f / d parameter for `SENSITIVITY_PARAMETERS` (NaN when not computed).
        extrapolated_sensitivity: ``(P, k)`` Richardson limits of the sensitivities (same order p).
        kind: ``(N, k)`` mode kinds; ok: ``(N,)`` per-count convergence flags.
        out_of_plane: with the 3-D chain, the `ConvergenceStudy` of the out-of-plane transverse modes
            (kinds from `SPATIAL_KIND_NAMES`, sensitivities NaN); None for the planar model.
    """

    segment_count: np.ndarray
    frequency_hz: np.ndarray
    extrapolated_hz: np.ndarray
    relative_error: np.ndarray
    order: np.ndarray
    sensitivity: np.ndarray
    extrapolated_sensitivity: np.ndarray
    kind: np.ndarray
    ok: np.ndarray
    out_of_plane: ConvergenceStudy | None = None

    def required_segments(self, accuracy: float = 1e-3) -> np.ndarray:
        """``(k,)`` the smallest n whose relative frequency error is below ``accuracy`` by the fitted law
        ``error ~ n^-p`` through the finest count (at least 2; NaN where the order is unknown)."""
        check_accuracy(accuracy)
        n = float(self.segment_count[-1])
        with np.errstate(divide="ignore", invalid="ignore"):
            needed = n * (self.relative_error[-1] / accuracy) ** (1.0 / self.order)
        return np.where(np.isfinite(needed), np.ceil(np.maximum(needed, 2)), np.nan)


def check_accuracy(accuracy) -> float:
    """``accuracy`` as a float in (0, 1); a one-line ValueError naming it otherwise."""
    if not (isinstance(accuracy, (int, float, np.floating)) and 0 < accuracy < 1):
        raise ValueError(f"accuracy={accuracy!r} is invalid: a relative accuracy in (0, 1)")
    return float(accuracy)


def richardson(n: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Limit and observed order from the three finest ``n`` (any spacing) of ``values (N, k)``.

    Solves f_i = f_inf + C n_i^-p through three points: p by bisection on the ratio of differences,
    then f_inf in closed form.  Returns (f_inf (k,), p (k,)); p is NaN where the differences do not
    shrink monotonically (already converged to round-off, or not yet asymptotic).
    """
    n1, n2, n3 = (float(x) for x in n[-3:])
    f1, f2, f3 = values[-3], values[-2], values[-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = (f1 - f2) / (f2 - f3)

    def model_ratio(p):
        return (n1**-p - n2**-p) / (n2**-p - n3**-p)

    lo, hi = np.full_like(ratio, 0.05), np.full_like(ratio, 12.0)
    for _ in range(200):  # model_ratio increases with p
        mid = 0.5 * (lo + hi)
        up = model_ratio(mid) < ratio
        lo, hi = np.where(up, mid, lo), np.where(up, hi, mid)
    p = 0.5 * (lo + hi)
    valid = np.isfinite(ratio) & (ratio > model_ratio(0.05)) & (ratio < model_ratio(12.0))
    p = np.where(valid, p, np.nan)
    return np.where(valid, _richardson_limit(n, values, p), f3), p


def _richardson_limit(n: np.ndarray, values: np.ndarray, order) -> np.ndarray:
    """f_inf = f_N - (f_{N-1} - f_N) n_N^-p / (n_{N-1}^-p - n_N^-p) for ``values (N, k)`` and order p."""
    n2, n3 = float(n[-2]), float(n[-1])
    return values[-1] - (values[-2] - values[-1]) * n3**-order / (n2**-order - n3**-order)


def convergence_study(
    cable: Cable,
    tension_n: float,
    segment_counts,
    count: int = 4,
    *,
    end_condition: EndCondition = "pinned",
    sensitivities: bool = True,
    chain: Chain = PLANAR,
    batching: Batching | None = None,
) -> ConvergenceStudy:
    """Frequencies of the ``count`` lowest modes for each of ``segment_counts`` (>= 3 counts, ascending),
    with the Richardson limit, the observed order (the counts needed for an accuracy:
    `ConvergenceStudy.required_segments`) and, optionally, the frequency sensitivities to tension, EI and
    EA against n; the 3-D ``chain`` (`SpatialChain`) adds the out-of-plane family's study
    (``out_of_plane``).  ``batching``: how the counts run (its ``progress``; every count is padded to the
    largest).  Config errors raise ValueError."""
    check_chain(chain)
    batching = check_batching(batching)
    n = np.asarray(segment_counts)
    if n.ndim != 1 or n.size < 3 or np.any(np.diff(n) <= 0):
        raise ValueError(f"segment_counts={list(n)!r} is invalid: give at least three ascending counts")
    batch = plan_batch(cable, tension_n, n)
    validate_sweep(cable, batch.tension_n, batch.segment_count, count, int(n.max()))
    names = tuple(name for name, _ in SENSITIVITY_PARAMETERS) if sensitivities else ()
    problem = modal_problem(int(n.max()), count, end_condition, names)
    out = run_batch(problem, batch, batching)
    result, jacobians = out if sensitivities else (out, None)
    ok = np.asarray(result.equilibrium.converged) & np.all(np.asarray(result.modes.valid), axis=-1)
    study = _study(n, np.asarray(result.modes.frequency_hz), np.asarray(result.modes.kind), ok, jacobians)
    if not chain.out_of_plane:
        return study
    spatial = run_batch(SpatialProblem(int(n.max()), count, 0, end_condition), batch, batching)
    family = spatial.out_of_plane
    ok = np.asarray(spatial.equilibrium.converged) & np.all(np.asarray(family.valid), axis=-1)
    lateral = _study(n, np.asarray(family.frequency_hz), np.asarray(family.kind), ok, None)
    return eqx.tree_at(lambda s: s.out_of_plane, study, lateral, is_leaf=lambda x: x is None)


def _study(n, f, kind, ok, jacobians) -> ConvergenceStudy:
    """The `ConvergenceStudy` of frequencies ``f (N, k)`` over counts ``n``, with the sensitivities of the
    Jacobians ``(N, P, k)`` (None: not computed)."""
    count = f.shape[1]
    limit, order = richardson(n, f)
    error = np.abs(f - limit) / np.abs(limit)
    sens = np.full((len(SENSITIVITY_PARAMETERS), n.size, count), np.nan)
    sens_limit = np.full((len(SENSITIVITY_PARAMETERS), count), np.nan)
    if jacobians is not None:
        sens = np.moveaxis(jacobians, 1, 0)  # (P, N, k)
        p = np.where(np.isfinite(order), order, 2.0)  # the frequencies' observed order
        sens_limit = np.stack([_richardson_limit(n, values, p) for values in sens])
    return ConvergenceStudy(
        segment_count=n,
        frequency_hz=f,
        extrapolated_hz=limit,
        relative_error=error,
        order=order,
        sensitivity=sens,
        extrapolated_sensitivity=sens_limit,
        kind=kind,
        ok=ok,
    )
