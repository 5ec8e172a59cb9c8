"""Outlying test sets in a calibration: measured modes that no parameter set explains together with the rest.

A least-squares fit bends every parameter to accommodate a test that disagrees with the others (on the
paper's Table 3, the 91.4 N set drives EA to its lower bound and spoils the fit of four other tensions), and
a robust loss does not help once the optimiser sits in that basin.  So the test is explicit, by tension set
(a set shares one load-cell reading, the likeliest single cause): leave each set out in turn, refit the
rest, and call the set an outlier when

* the fit that includes it does not explain it: its worst relative frequency error there exceeds
  ``threshold`` (a set the full fit explains is consistent with the rest, however badly the others alone
  would extrapolate to it — a set at the end of the tension range is an extrapolation when left out);
* the rest is fitted much better without it: the root-mean-square relative frequency error of the other
  fitted modes drops below ``improvement`` (default 0.5) times its value in the full fit, and
* the refitted model predicts the left-out set badly: its worst relative frequency error exceeds both
  ``threshold`` (default 5 %) and five times that root-mean-square error of the rest;

of several such sets the one whose removal helps most is taken, and the test is repeated on the rest
(at most ``max_outlier_sets`` sets).  The result is the fit without the outliers, which are reported with
their prediction errors; they are predicted, like a hold-out, never silently dropped.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import equinox as eqx
import numpy as np

from ..runtime.inputs import check_integer
from .calibrate import Calibration, Fit, Holdout, calibrate
from .measurements import ModalData

__all__ = ["OutlierSet", "OutlierTest", "calibrate_with_outliers"]


@dataclass(frozen=True)
class OutlierSet:
    """A test set found to be an outlier: its load-cell tension [N], measured frequencies [Hz] and the
    worst relative frequency error of the model fitted without it."""

    tension_n: float
    measured_hz: tuple
    prediction_error: float

    def describe(self) -> str:
        freqs = ", ".join(f"{f:g}" for f in self.measured_hz)
        return (f"the {self.tension_n:g} N set ({freqs} Hz) is an outlier: no parameter set explains it with the "
                f"others (predicted {100 * self.prediction_error:.0f} % off when fitted without it); it is "
                "predicted, not fitted")


def _fitted_rms(cal: Calibration, data: ModalData, held: np.ndarray) -> float:
    err = cal.fit["model_hz"][~held] / data.measured_hz[~held] - 1.0
    return float(np.sqrt(np.nanmean(err**2)))


def _held(data: ModalData, tensions) -> np.ndarray:
    held = np.zeros(len(data), dtype=bool)
    for t in tensions:
        held |= np.isclose(data.tension_n, float(t), rtol=0, atol=1e-6)
    return held


class OutlierTest(eqx.Module):
    """The settings of the outlier test of the module docstring, validated when built: ``threshold``
    (worst relative frequency error a set must exceed), ``improvement`` (factor on the others' RMS error)
    and ``max_sets`` (sets it may set aside; 0 switches it off)."""

    threshold: float = eqx.field(static=True, default=0.05)
    improvement: float = eqx.field(static=True, default=0.5)
    max_sets: int = eqx.field(static=True, default=1)

    def __check_init__(self):
        for name in ("threshold", "improvement"):
            if not (isinstance(getattr(self, name), (int, float)) and 0 < getattr(self, name) < 1):
                raise ValueError(f"{name}={getattr(self, name)!r} is invalid: it must lie in (0, 1)")
        check_integer(self.max_sets, "max_sets", 0)


def calibrate_with_outliers(cable, data: ModalData, free, *, holdout: Holdout | None = None,
                            test: OutlierTest | None = None, fit: Fit | None = None, progress=None,
                            **options) -> tuple[Calibration, list[OutlierSet]]:
    """`calibrate`, then the leave-one-set-out outlier test of the module docstring (``test``, default
    `OutlierTest()`).

    Returns the calibration without the outlying sets (they are held out and predicted) and the list of
    `OutlierSet` found (empty: the full fit stands).  ``fit`` and ``options`` (``segment_count``,
    ``chain``) go to every `calibrate` call; the trial fits use one start."""
    holdout = Holdout() if holdout is None else holdout
    fit = Fit() if fit is None else fit
    test = OutlierTest() if test is None else test
    threshold, improvement = test.threshold, test.improvement
    say = progress or (lambda line: None)

    def held_out(tensions):
        return dataclasses.replace(holdout, tensions=tuple(tensions))

    held_tensions = list(holdout.tensions)
    current = calibrate(cable, data, free, holdout=holdout, fit=fit, progress=progress, **options)
    found: list[OutlierSet] = []
    trial_fit = dataclasses.replace(fit, starts=1)
    for _ in range(test.max_sets):
        held = _held(data, held_tensions)
        candidates = [float(t) for t in np.unique(data.tension_n[~held])]
        if len(candidates) < 3:  # too few sets left to call one of them inconsistent with the others
            break
        base_rms = _fitted_rms(current, data, held)
        full_error = np.abs(current.fit["model_hz"] / data.measured_hz - 1.0)
        candidates = [t for t in candidates if np.nanmax(full_error[np.isclose(data.tension_n, t)]) > threshold]
        best = None
        for t in candidates:
            say(f"outlier test: refitting without the {t:g} N set")
            trial = calibrate(cable, data, current.free, holdout=held_out(held_tensions + [t]), fit=trial_fit,
                              **options)
            held = _held(data, held_tensions + [t])
            left_out = np.isclose(data.tension_n, t)
            error = float(np.nanmax(np.abs(trial.fit["model_hz"][left_out] / data.measured_hz[left_out] - 1.0)))
            rms = _fitted_rms(trial, data, held)
            if (rms < improvement * base_rms and error > max(threshold, 5.0 * rms)
                    and (best is None or rms < best[0])):
                best = (rms, t, error, trial)
        if best is None:
            break
        _, t, error, trial = best
        found.append(OutlierSet(t, tuple(data.measured_hz[np.isclose(data.tension_n, t)].tolist()), error))
        held_tensions.append(t)
        # the final fit without the outliers, from every start, as the user asked for the first one
        current = calibrate(cable, data, current.free, holdout=held_out(held_tensions), fit=fit, progress=progress,
                            **options)
    return current, found
