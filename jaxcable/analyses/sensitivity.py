"""Global sensitivity measures of a Monte Carlo study: which uncertain parameter drives the scatter.

Three families, all from the study's one set of samples (no extra model runs):

* **correlation-based**: Pearson and Spearman (rank) correlation of each frequency with each parameter
  (`jaxcable.analyses.montecarlo.summary_statistics`);
* **variance-based**: first-order Sobol indices ``S_i = Var(E[f | x_i]) / Var(f)`` by the given-data
  (binning) estimator, `first_order_indices`: the samples sorted by ``x_i`` and cut into ``M ~ sqrt(N)``
  bins of equal count, the variance of the bin means corrected for their sampling noise (one-way
  ANOVA: ``(SS_between - (M - 1) MS_within) / SS_total``).  Honest within the budget for first-order
  indices only; total indices would need ``N (d + 2)`` runs of a Saltelli design.  The noise correction
  assumes independent samples: scrambled Sobol points are stratified, so an input without influence has
  nearly equal bin means and comes out at about ``-(M - 1) / (N - M)`` (-0.022 at N = 2000); values within
  `first_order_resolution` of 0 are 0;
* **derivative-based** (when the study records gradients): per parameter the mean derivative, the DGSM
  ``nu_i = E[(df/dx_i)^2]`` and the Poincare upper bound on the *total* Sobol index
  ``S_T,i <= C_i nu_i / Var(f)`` (Lamboni et al. 2013), with ``C_i`` the distribution's Poincare
  constant (`Distribution.poincare_scale`).  For a function linear in ``x_i`` the bound is the index.
"""

from __future__ import annotations

import numpy as np

__all__ = ["first_order_indices", "first_order_resolution", "derivative_measures"]


def first_order_resolution(samples: int) -> float:
    """The first-order estimator's resolution at ``samples`` samples: ``(M - 1) / (N - M)`` with its
    ``M = round(sqrt(N))`` bins, the size of its noise correction (see the module docstring)."""
    m = int(np.clip(round(np.sqrt(samples)), 2, max(samples // 2, 2)))
    return (m - 1) / max(samples - m, 1)


def first_order_indices(x: np.ndarray, y: np.ndarray, bins: int | None = None) -> np.ndarray:
    """First-order Sobol indices ``(k,)`` of the outputs ``y (N, k)`` to the input ``x (N,)`` (given data,
    ``bins`` equal-count bins, default ``round(sqrt(N))``); NaN where ``x`` or a column of ``y`` does not
    vary or ``N < 8``.  The noise correction can give a slightly negative value for an input with no
    influence; it is kept, not clipped, so that the estimator stays unbiased."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float).reshape(len(x), -1)
    n = x.size
    out = np.full(y.shape[1], np.nan)
    if n < 8 or np.ptp(x) == 0:
        return out
    m = int(np.clip(round(np.sqrt(n)) if bins is None else bins, 2, n // 2))
    order = np.argsort(x, kind="stable")
    groups = np.array_split(order, m)
    mean = y.mean(axis=0)
    total = ((y - mean) ** 2).sum(axis=0)
    between = sum(len(g) * (y[g].mean(axis=0) - mean) ** 2 for g in groups)
    within = total - between
    varies = total > 0
    corrected = between - (m - 1) * within / (n - m)
    out[varies] = corrected[varies] / total[varies]
    return out


def derivative_measures(scale: np.ndarray, gradient: np.ndarray, y: np.ndarray) -> dict[str, np.ndarray]:
    """Derivative-based measures of the outputs ``y (N, k)`` to one input, from its derivatives
    ``gradient (N, k)`` = d y / d x [output per input unit] and the Poincare scale ``scale (N,)`` of its
    distribution at the samples (`Distribution.poincare_scale`: ``sqrt(C)`` or, for a log-normal, the
    derivative of ``x`` with respect to its standard-normal variable): ``mean_gradient``,
    ``dgsm = E[(d y / d x)^2]`` and ``total_index_bound = E[(scale d y / d x)^2] / Var(y)``, each ``(k,)``."""
    gradient, y = np.asarray(gradient, dtype=float), np.asarray(y, dtype=float)
    scale = np.asarray(scale, dtype=float)[:, None]
    variance = y.var(axis=0, ddof=1) if y.shape[0] > 1 else np.full(y.shape[1], np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(variance > 0, ((scale * gradient) ** 2).mean(axis=0) / variance, np.nan)
    return {"mean_gradient": gradient.mean(axis=0), "dgsm": (gradient**2).mean(axis=0),
            "total_index_bound": bound}
