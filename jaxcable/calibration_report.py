"""Calibration studies: the study file, the run, and its report (JSON, CSV, PNG) — `jaxcable calibrate`.

Study file (TOML; every key optional; unknown keys are errors naming the key)::

    study = "calibration"
    name = "calibrate_table3"                 # output file stem
    data = "table3" | "path/to/modes.csv"     # measured modes (see jaxcable.measurements)
    free = ["axial_stiffness_n", ...]         # names from jaxcable.calibrate.PARAMETERS
    holdout_n = [230.8]                       # tensions predicted, not fitted
    segment_count = 30
    starts = 3
    [weights]   frequency = 1.0   damping = 0.02
    [cable]     any jaxcable.Cable field held fixed (SI units)
    [start]     start values of free parameters (physical units)
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np

from .files import csv_text, json_ready, write_atomically

__all__ = ["load_calibration_study", "run_calibration", "agreement_counts"]

_TOP = {"study", "name", "data", "free", "holdout_n", "segment_count", "starts", "weights", "cable", "start"}


def _fail(key, value, why):
    raise ValueError(f"{key}={value!r} is invalid: {why}")


def load_calibration_study(path: str | Path | None) -> dict:
    """Read a calibration study file (``None``: all defaults, the shipped Table 3)."""
    from .cable import Cable
    from .calibrate import DEFAULT_FREE, PARAMETERS, check_free

    raw, base = {}, Path(".")
    if path is not None:
        path = Path(path)
        base = path.parent
        try:
            raw = tomllib.loads(path.read_text())
        except OSError as err:
            _fail("study", str(path), err.strerror)
        except tomllib.TOMLDecodeError as err:
            raise ValueError(f"study={str(path)!r} is not valid TOML: {err}") from None
    if raw.get("study", "calibration") != "calibration":
        _fail("study", raw["study"], "jaxcable calibrate runs study = 'calibration' (use jaxcable sweep for others)")
    for key in raw:
        if key not in _TOP:
            raise ValueError(f"{key} is an unknown key (known: {', '.join(sorted(_TOP))})")
    study = {"name": str(raw.get("name", path.stem if path else "calibration"))}
    data = raw.get("data", "table3")
    if not isinstance(data, str) or not data:
        _fail("data", data, "'table3' or a CSV / JSON file path")
    study["data"] = data if data == "table3" or Path(data).is_absolute() else str(base / data)
    free = raw.get("free", list(DEFAULT_FREE))
    if not isinstance(free, list):
        _fail("free", free, "a list of parameter names")
    study["free"] = list(check_free(free))
    holdout = raw.get("holdout_n", [])
    if not isinstance(holdout, list) or not all(isinstance(t, (int, float)) for t in holdout):
        _fail("holdout_n", holdout, "a list of tensions [N]")
    study["holdout_n"] = [float(t) for t in holdout]
    for key, default, low in (("segment_count", 30, 2), ("starts", 3, 1)):
        value = raw.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            _fail(key, value, f"an integer >= {low}")
        study[key] = value
    weights = raw.get("weights", {})
    for key in weights:
        if key not in ("frequency", "damping"):
            raise ValueError(f"weights.{key} is an unknown key (known: damping, frequency)")
    study["weights"] = (float(weights.get("frequency", 1.0)), float(weights.get("damping", 0.02)))
    if not all(math.isfinite(w) and w >= 0 for w in study["weights"]) or sum(study["weights"]) == 0:
        _fail("weights", study["weights"], "non-negative, not both zero")
    cable_fields = raw.get("cable", {})
    for key in cable_fields:
        if key not in Cable.__dataclass_fields__:
            raise ValueError(f"cable.{key} is an unknown key (a jaxcable.Cable field)")
    study["cable"] = Cable(**cable_fields).validate()
    study["cable_fields"] = dict(cable_fields)
    start = raw.get("start", {})
    for key, value in start.items():
        if key not in study["free"]:
            raise ValueError(f"start.{key} is an unknown key (the free parameters: {', '.join(study['free'])})")
        _, lo, hi, _, _ = PARAMETERS[key]
        if not isinstance(value, (int, float)) or not (lo < value < hi):
            _fail(f"start.{key}", value, f"inside the bounds ({lo:g}, {hi:g})")
    study["start"] = dict(start)
    return study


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
    from .calibrate import PARAMETERS, calibrate
    from .measurements import load_modal_data, table3

    if out_dir is not None and not Path(out_dir).is_dir():
        _fail("out", str(out_dir), "the folder does not exist")
    data = table3() if study["data"] == "table3" else load_modal_data(study["data"])
    cal = calibrate(study["cable"], data, study["free"], holdout_tensions=study["holdout_n"],
                    segment_count=study["segment_count"], weights=study["weights"], starts=study["starts"],
                    progress=progress, start_values=study["start"])
    fit = cal.fit
    held = fit["holdout"]
    report = {
        "name": study["name"],
        "data": data.source,
        "parameters": {name: {"value": cal.values[i], "standard_error": cal.standard_errors[i],
                              "unit": PARAMETERS[name][4]} for i, name in enumerate(cal.free)},
        "correlation": np.round(cal.correlation, 4),
        "warnings": cal.warnings,
        "loss": cal.loss,
        "starts_loss": cal.starts,
        "iterations": cal.iterations,
        "wall_time_s": cal.wall_time_s,
        "modes": [
            {"tension_n": data.tension_n[i], "measured_hz": data.measured_hz[i],
             "model_hz": fit["model_hz"][i], "measured_damping_ratio": data.measured_damping_ratio[i],
             "model_damping_ratio": fit["model_damping_ratio"][i], "holdout": bool(held[i]),
             "paper_hz": data.paper_hz[i], "paper_damping_ratio": data.paper_damping_ratio[i]}
            for i in range(len(data))
        ],
    }
    args = (data.measured_hz, fit["model_hz"], data.measured_damping_ratio, fit["model_damping_ratio"])
    report["agreement"] = {"all": agreement_counts(*args)}
    if held.any():
        report["agreement"]["fitted"] = agreement_counts(*(a[~held] for a in args))
        report["agreement"]["holdout"] = agreement_counts(*(a[held] for a in args))
    if np.isfinite(data.paper_hz).any():
        paper = (data.measured_hz, data.paper_hz, data.measured_damping_ratio, data.paper_damping_ratio)
        report["agreement"]["paper_simulation"] = agreement_counts(*paper)
    report = json_ready(report)
    if out_dir is not None:
        from .plot import calibration_png

        stem = Path(out_dir) / study["name"]
        paths = {"json": f"{stem}.json", "csv": f"{stem}.csv", "png": f"{stem}.png"}
        report["files"] = paths
        modes = report["modes"]
        write_atomically({paths["json"]: json.dumps(report, indent=1),
                          paths["csv"]: csv_text(list(modes[0]), [list(m.values()) for m in modes]),
                          paths["png"]: calibration_png(data, fit)})
    return report
