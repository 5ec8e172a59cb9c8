"""Calibration studies: the study file, the run, and its report (JSON, CSV, PNG) — `jaxcable calibrate`.

Study file (TOML; every key optional; unknown keys are errors naming the key)::

    study = "calibration"
    name = "calibrate_table3"                 # output file stem
    data = "table3" | "path/to/modes.csv"     # measured modes (see jaxcable.load_modal_data)
    free = ["axial_stiffness_n", ...]         # names from jaxcable.CALIBRATION_PARAMETERS
    holdout_n = [230.8]                       # tensions predicted, not fitted
    damping_holdout_n = [91.4]                # tensions whose damping ratios are predicted, not fitted
    outlier_sets = 1                          # tension sets the outlier test may set aside (0: no test)
    segment_count = 30
    starts = 3
    model = "planar" | "3d"                   # 3d: in-plane and out-of-plane modes, matched across both
    [per_test_tension]  prior_width = 0.05  frequency_sigma = 0.02   # present: one tension per test set
    [weights]   frequency = 1.0   damping = 0.02
    cable_file = "nominal" | "paper" | "path/to/x.cable.toml"   # the starting cable (default nominal)
    [cable]     single jaxcable.Cable fields over it (SI units); the fields not freed stay fixed
    [start]     start values of free parameters (physical units; default the cable's own values, and its
                load-cell calibration for tension_scale / tension_offset_n, where inside the bounds)
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..physics.chains import CHAINS, chain_for
from ..physics.rig import LoadCell
from . import studyfile
from .cablefile import CableFile, cable_file_text, cable_record, study_cable, today
from .files import csv_text, json_ready
from .tables import Table, check_name, check_number

__all__ = ["CalibrationStudy", "run_calibration", "run_calibration_fit", "calibrated_cable",
           "load_calibration", "agreement_counts"]

_OUTPUTS = ("json", "csv", "png", "cable.toml")
_TOP = {"study", "name", "data", "free", "holdout_n", "damping_holdout_n", "outlier_sets", "segment_count", "starts",
        "weights", "cable_file", "cable", "start", "model", "per_test_tension"}


def _fail(key, value, why):
    raise ValueError(f"{key}={value!r} is invalid: {why}")


def load_calibration(raw: dict, path: Path | None) -> dict:
    """The ``calibration`` study of the table ``raw`` read from ``path`` (None: all defaults, the shipped
    Table 3); see the module docstring."""
    from ..analyses.calibrate import DEFAULT_FREE, PARAMETERS, PerTestTension, check_free

    top = Table(raw, "", _TOP)
    base = Path(".") if path is None else path.parent
    study = {"name": check_name(raw.get("name"), path.stem if path else "calibration")}
    data = top.string("data", "table3", what="'table3' or a CSV / JSON file path")
    if not data:
        _fail("data", data, "'table3' or a CSV / JSON file path")
    study["data"] = data if data == "table3" or Path(data).is_absolute() else str(base / data)
    study["free"] = list(check_free(top.list("free", list(DEFAULT_FREE), "a list of parameter names")))
    holdout = top.list("holdout_n", [], "a list of tensions [N]")
    study["holdout_n"] = [check_number(t, "holdout_n", positive=False) for t in holdout]
    damping_holdout = top.list("damping_holdout_n", [], "a list of tensions [N]")
    study["damping_holdout_n"] = [check_number(t, "damping_holdout_n", positive=False) for t in damping_holdout]
    study["outlier_sets"] = top.integer("outlier_sets", 1, 0)
    study["segment_count"] = top.integer("segment_count", 30, 2)
    study["starts"] = top.integer("starts", 3, 1)
    study["chain"] = chain_for(top.string("model", "planar", tuple(CHAINS)))
    study["per_test_tension"] = None
    if "per_test_tension" in top:
        prior = top.table("per_test_tension", {"prior_width", "frequency_sigma"})
        study["per_test_tension"] = PerTestTension(prior.number("prior_width", 0.05),
                                                   prior.number("frequency_sigma", 0.02))
    weights = top.table("weights", {"frequency", "damping"})
    study["weights"] = (weights.number("frequency", 1.0, positive=False, minimum=0.0),
                        weights.number("damping", 0.02, positive=False, minimum=0.0))
    if sum(study["weights"]) == 0:
        _fail("weights", study["weights"], "non-negative, not both zero")
    study["top"], study["path"] = top, path
    set_study_cable(study)
    start = top.table("start", set(study["free"]))
    for key, value in start.raw.items():
        _, lo, hi, _, _ = PARAMETERS[key]
        if not (lo < check_number(value, start.name(key), positive=False) < hi):
            _fail(f"start.{key}", value, f"inside the bounds ({lo:g}, {hi:g})")
    study["start"] = dict(start.raw)
    return study


def set_study_cable(study: dict, replace: str | None = None) -> None:
    """Set the study's cable (its ``cable_file`` and ``[cable]``, or ``replace`` as the base) and the start
    values it implies for the free parameters: a cable file given explicitly starts the fit at its own
    values (where inside the bounds); without one, the fit starts from `PARAMETERS`' defaults."""
    from ..analyses.calibrate import PARAMETERS

    cable_file, _ = study_cable(study["top"], study["path"], replace)
    study["cable_file"], study["cable"] = cable_file, cable_file.cable
    own = {name: float(np.asarray(getattr(cable_file.cable, name))) for name in study["free"]
           if getattr(cable_file.cable, name, None) is not None}  # an unset support field starts at the default
    own["tension_scale"] = float(np.asarray(cable_file.load_cell.scale))
    own["tension_offset_n"] = float(np.asarray(cable_file.load_cell.offset_n))
    explicit = replace is not None or "cable_file" in study["top"]
    study["cable_start"] = {k: v for k, v in own.items()
                            if explicit and k in study["free"] and PARAMETERS[k][1] < v < PARAMETERS[k][2]}


def agreement_counts(measured_hz, model_hz, measured_zeta, model_zeta) -> dict:
    """Counts of modes within 3 % / 5 % in frequency and within a factor 1.5 in damping ratio."""
    f_err = np.abs(model_hz / measured_hz - 1.0)
    z_ratio = np.maximum(model_zeta / measured_zeta, measured_zeta / model_zeta)
    return {
        "modes": int(measured_hz.size),
        "modelled": int(np.isfinite(model_hz).sum()),
        "frequency_within_3pct": int(np.sum(f_err <= 0.03)),
        "frequency_within_5pct": int(np.sum(f_err <= 0.05)),
        "damping_within_x1.5": int(np.sum(z_ratio <= 1.5)),
    }


def run_calibration(study: dict, out_dir: str | Path | None, progress=None) -> dict:
    """Calibrate, write ``NAME.json``, ``NAME.csv``, ``NAME.png`` into ``out_dir`` (if given) and return
    the report (the JSON that ``jaxcable calibrate --json`` prints)."""
    if out_dir is not None:
        files = studyfile.check_outputs(out_dir, study["name"], _OUTPUTS)  # checked before the fit
    report, cal, data, calibrated = run_calibration_fit(study, progress)
    fit = cal.fit
    if out_dir is not None:
        from .plot import calibration_png

        report["files"] = files
        modes = report["modes"]
        studyfile.write_outputs(out_dir, study["name"], {
            "json": json.dumps(report, indent=1),
            "csv": csv_text(list(modes[0]), [list(m.values()) for m in modes]),
            "png": calibration_png(data, fit, np.array([m["outlier"] for m in report["modes"]]),
                                   f"calibration '{study['name']}' to {report['data']}"),
            "cable.toml": cable_file_text(calibrated)})
    return report


def run_calibration_fit(study: dict, progress=None):
    """The fit of a loaded calibration study, nothing written: ``(report, Calibration, ModalData,
    CableFile)`` — the report (JSON-ready), the fit, the measured data and the calibrated cable."""
    from ..analyses.calibrate import FAMILY_NAMES, PARAMETERS, Fit, Holdout
    from ..analyses.measurements import load_modal_data, table3
    from ..analyses.outliers import OutlierTest, calibrate_with_outliers

    start = time.perf_counter()
    data = table3() if study["data"] == "table3" else load_modal_data(study["data"])
    fit = Fit(weights=study["weights"], starts=study["starts"], start_values={**study["cable_start"], **study["start"]},
              per_test_tension=study["per_test_tension"])
    cal, outliers = calibrate_with_outliers(
        study["cable"], data, study["free"], holdout=Holdout(study["holdout_n"], study["damping_holdout_n"]),
        test=OutlierTest(max_sets=study["outlier_sets"]), fit=fit, progress=progress,
        segment_count=study["segment_count"], chain=study["chain"])
    fit = cal.fit
    outlier = np.zeros(len(data), dtype=bool)
    for found in outliers:
        outlier |= np.isclose(data.tension_n, found.tension_n)
    held = fit["holdout"] & ~outlier
    damping_held = fit["damping_holdout"] & ~outlier
    prior = study["per_test_tension"]
    tests = cal.tests
    report = {
        "name": study["name"],
        "data": data.source,
        "model": cal.chain.name,
        "per_test_tension": None if prior is None else {"prior_width": prior.prior_width,
                                                        "frequency_sigma": prior.frequency_sigma},
        "tests": [{"tension_n": tests["tension_n"][k], "cable_tension_n": tests["cable_tension_n"][k],
                   "standard_error_n": tests["cable_tension_error_n"][k], "log_factor": tests["log_factor"][k]}
                  for k in range(len(tests["tension_n"]))],
        "parameters": {name: {"value": cal.values[i], "standard_error": cal.standard_errors[i],
                              "unit": PARAMETERS[name][4]} for i, name in enumerate(cal.free)},
        "correlation": np.round(cal.correlation, 4),
        "outliers": [{"tension_n": o.tension_n, "measured_hz": list(o.measured_hz),
                      "prediction_error": o.prediction_error} for o in outliers],
        "warnings": [o.describe() for o in outliers] + list(cal.warnings),
        "loss": cal.loss,
        "starts_loss": cal.starts,
        "iterations": cal.iterations,
        "wall_time_s": time.perf_counter() - start,
        "modes": [
            {"tension_n": data.tension_n[i], "measured_hz": data.measured_hz[i],
             "model_hz": fit["model_hz"][i], "measured_damping_ratio": data.measured_damping_ratio[i],
             "model_damping_ratio": fit["model_damping_ratio"][i], "family": FAMILY_NAMES[fit["family"][i]],
             "holdout": bool(held[i]), "damping_holdout": bool(damping_held[i]),
             "outlier": bool(outlier[i]),
             "paper_hz": data.paper_hz[i], "paper_damping_ratio": data.paper_damping_ratio[i]}
            for i in range(len(data))
        ],
    }
    args = (data.measured_hz, fit["model_hz"], data.measured_damping_ratio, fit["model_damping_ratio"])
    report["agreement"] = {"all": agreement_counts(*args)}
    if held.any() or outlier.any():
        report["agreement"]["fitted"] = agreement_counts(*(a[~(held | outlier)] for a in args))
    if held.any():
        report["agreement"]["holdout"] = agreement_counts(*(a[held] for a in args))
    if damping_held.any():  # their frequencies fitted, their damping ratios predicted
        report["agreement"]["damping_holdout"] = agreement_counts(*(a[damping_held] for a in args))
    if outlier.any():
        report["agreement"]["outliers"] = agreement_counts(*(a[outlier] for a in args))
    if np.isfinite(data.paper_hz).any():
        paper = (data.measured_hz, data.paper_hz, data.measured_damping_ratio, data.paper_damping_ratio)
        report["agreement"]["paper_simulation"] = agreement_counts(*paper)
    calibrated = calibrated_cable(study, report, cal)
    report["cable"] = cable_record(calibrated)
    return json_ready(report), cal, data, calibrated


def calibrated_cable(study: dict, report: dict, cal) -> CableFile:
    """The cable file of a calibration: the calibrated cable, its load cell and the fit's provenance."""
    from ..runtime import jaxcable_version

    counts = report["agreement"].get("fitted", report["agreement"]["all"])
    provenance = {"study": study["name"], "data": report["data"], "date": today(), "free": list(cal.free),
                  "loss": float(cal.loss), "iterations": int(cal.iterations),
                  "frequency_within_3pct": int(counts["frequency_within_3pct"]),
                  "damping_within_factor_1_5": int(counts["damping_within_x1.5"]), "jaxcable": jaxcable_version()}
    return CableFile(study["name"], cal.cable, LoadCell(cal.tension_scale, cal.tension_offset_n),
                     f"calibrated to {report['data']} by jaxcable calibrate", provenance, study["name"])


class CalibrationStudy(studyfile.StudyKind):
    """``study = "calibration"``: a fit of the model to measured modes (`jaxcable calibrate`)."""

    name, command = "calibration", "calibrate"
    load, run = staticmethod(load_calibration), staticmethod(run_calibration)
