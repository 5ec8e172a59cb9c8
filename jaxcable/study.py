"""Study files (TOML in ``sweeps/``): a tension sweep or a segment-count convergence study, run and
written as CSV + JSON + PNG.

Schema (every key optional unless marked; unknown keys are errors naming the key)::

    study = "tension_sweep" | "convergence"        # required
    name = "..."                                   # output file stem, default the study file's stem
    [cable]                                        # any jaxcable.Cable field, SI units
    [sweep]                                        # study = "tension_sweep"
    tension_n = {start = 50.0, stop = 500.0, count = 200} | [91.4, 350.0, ...]
    segment_count = 30        modes = 6        end_condition = "pinned" | "clamped"
    chunk_size = 256
    [convergence]                                  # study = "convergence"
    tension_n = 350.0         segment_counts = [5, 10, 20, 40, 80, 160]      modes = 4
    accuracy = 1e-4           sensitivities = true      end_condition = "pinned"
    [figure]
    measured = "table3" | "path/to/modes.csv" | ""  # measured points on the sweep figure
    continuum = true                                # Irvine / taut-string curves on the sweep figure

All outputs are computed first and then each file is written to a temporary name and renamed, so a run
that fails leaves no half-written file.
"""

from __future__ import annotations

import json
import math
import time
import tomllib
from pathlib import Path

import numpy as np

from .files import csv_text, json_ready, write_atomically

__all__ = ["load_study", "run_study"]

_TOP = {"study", "name", "cable", "sweep", "convergence", "figure"}
_SWEEP = {"tension_n", "segment_count", "modes", "end_condition", "chunk_size"}
_CONVERGENCE = {"tension_n", "segment_counts", "modes", "accuracy", "sensitivities", "end_condition"}
_FIGURE = {"measured", "continuum"}
_RANGE = {"start", "stop", "count"}


def _check_keys(table: dict, known: set, where: str) -> None:
    if not isinstance(table, dict):
        raise ValueError(f"{where}={table!r} is invalid: it must be a table")
    for key in table:
        if key not in known:
            name = f"{where}.{key}" if where else key
            raise ValueError(f"{name} is an unknown key (known: {', '.join(sorted(known))})")


def _number(value, name: str, positive=True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name}={value!r} is invalid: it must be a finite number")
    if positive and value <= 0:
        raise ValueError(f"{name}={value!r} is invalid: it must be positive")
    return float(value)


def _integer(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name}={value!r} is invalid: it must be an integer >= {minimum}")
    return value


def _tensions(value, name: str) -> np.ndarray:
    if isinstance(value, dict):
        _check_keys(value, _RANGE, name)
        missing = _RANGE - set(value)
        if missing:
            raise ValueError(f"{name}.{sorted(missing)[0]} is missing: a range needs start, stop and count")
        start, stop = _number(value["start"], f"{name}.start"), _number(value["stop"], f"{name}.stop")
        return np.linspace(start, stop, _integer(value["count"], f"{name}.count", 1))
    if isinstance(value, list) and value:
        return np.asarray([_number(v, name) for v in value])
    return np.asarray([_number(value, name)])


def load_study(path: str | Path) -> dict:
    """Read and validate a study file; returns a normalised dict (raises ValueError naming the key)."""
    from .cable import Cable

    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except OSError as err:
        raise ValueError(f"study={str(path)!r} is invalid: {err.strerror}") from None
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"study={str(path)!r} is not valid TOML: {err}") from None
    kind = raw.get("study")
    if kind == "calibration":
        raise ValueError("study='calibration' is invalid here: run calibration studies with 'jaxcable calibrate'")
    if kind not in ("tension_sweep", "convergence"):
        raise ValueError(f"study={kind!r} is invalid: use 'tension_sweep' or 'convergence'")
    _check_keys(raw, _TOP, "")
    cable_fields = raw.get("cable", {})
    _check_keys(cable_fields, set(Cable.__dataclass_fields__), "cable")
    for key, value in cable_fields.items():
        _number(value, f"cable.{key}", positive=False)
    study = {"study": kind, "name": str(raw.get("name", path.stem)), "cable": dict(cable_fields)}
    if kind == "tension_sweep":
        table = raw.get("sweep", {})
        _check_keys(table, _SWEEP, "sweep")
        study["tension_n"] = _tensions(table.get("tension_n", {"start": 50.0, "stop": 500.0, "count": 200}),
                                       "sweep.tension_n")
        study["segment_count"] = _integer(table.get("segment_count", 30), "sweep.segment_count", 2)
        study["modes"] = _integer(table.get("modes", 6), "sweep.modes", 1)
        study["chunk_size"] = _integer(table.get("chunk_size", 256), "sweep.chunk_size", 1)
        study["end_condition"] = table.get("end_condition", "pinned")
        figure = raw.get("figure", {})
        _check_keys(figure, _FIGURE, "figure")
        measured = figure.get("measured", "table3")
        if not isinstance(measured, str):
            raise ValueError(f"figure.measured={measured!r} is invalid: 'table3', a file path, or ''")
        if measured not in ("", "table3") and not Path(measured).is_absolute():
            measured = str(path.parent / measured)
        study["measured"] = measured
        continuum = figure.get("continuum", True)
        if not isinstance(continuum, bool):
            raise ValueError(f"figure.continuum={continuum!r} is invalid: true or false")
        study["continuum"] = continuum
    else:
        if "figure" in raw:
            raise ValueError("figure is an unknown key for study = 'convergence'")
        table = raw.get("convergence", {})
        _check_keys(table, _CONVERGENCE, "convergence")
        study["tension_n"] = _number(table.get("tension_n", 350.0), "convergence.tension_n")
        counts = table.get("segment_counts", [5, 10, 20, 40, 80, 160])
        if not isinstance(counts, list):
            raise ValueError(f"convergence.segment_counts={counts!r} is invalid: a list of integers")
        study["segment_counts"] = [_integer(c, "convergence.segment_counts", 2) for c in counts]
        study["modes"] = _integer(table.get("modes", 4), "convergence.modes", 1)
        study["accuracy"] = _number(table.get("accuracy", 1e-3), "convergence.accuracy")
        sens = table.get("sensitivities", True)
        if not isinstance(sens, bool):
            raise ValueError(f"convergence.sensitivities={sens!r} is invalid: true or false")
        study["sensitivities"] = sens
        study["end_condition"] = table.get("end_condition", "pinned")
    if study["end_condition"] not in ("pinned", "clamped"):
        raise ValueError(f"end_condition={study['end_condition']!r} is invalid: use 'pinned' or 'clamped'")
    study["cable_object"] = Cable(**study["cable"]).validate()
    return study


def _tension_sweep(study: dict, progress):
    from .modal import ANTISYMMETRIC, KIND_NAMES, SYMMETRIC
    from .sweep import sweep, track_modes
    from .theory import irvine_lambda2, irvine_symmetric_frequencies_hz, taut_string_antisymmetric_frequencies_hz

    cable, count = study["cable_object"], study["modes"]
    order = np.argsort(study["tension_n"])
    tension = study["tension_n"][order]
    result = sweep(cable, tension, study["segment_count"], count, end_condition=study["end_condition"],
                   chunk_size=study["chunk_size"], progress=progress)
    tracked = track_modes(result)
    eq = result.equilibrium
    f, kind, mac = (np.asarray(a) for a in (tracked.frequency_hz, tracked.kind, tracked.mac))
    zeta, ok = np.asarray(tracked.damping_ratio), np.asarray(result.ok)
    f = np.where(ok[:, None], f, np.nan)
    names = [f"{KIND_NAMES[k]}_{(kind[0, :j + 1] == k).sum()}" for j, k in enumerate(kind[0])]
    header = ["tension_n", "ok", "stretch_m", "sag_m", "horizontal_tension_n"]
    header += [f"{n}_{c}" for n in names for c in ("hz", "damping_ratio", "mac")]
    rows = []
    for b in range(tension.size):
        row = [tension[b], bool(ok[b]), float(eq.stretch_m[b]), float(eq.sag_m[b]),
               float(eq.horizontal_tension_n[b])]
        for j in range(count):
            row += [f[b, j], zeta[b, j], mac[b, j]]
        rows.append(row)
    # first symmetric / first antisymmetric crossover (the sag-driven change of the fundamental)
    sym = [j for j, k in enumerate(kind[0]) if k == SYMMETRIC]
    anti = [j for j, k in enumerate(kind[0]) if k == ANTISYMMETRIC]
    crossover = None
    if sym and anti:
        diff = f[:, sym[0]] - f[:, anti[0]]
        change = np.flatnonzero(np.diff(np.sign(diff)) != 0)
        if change.size:
            i = change[0]
            crossover = float(tension[i] - diff[i] * (tension[i + 1] - tension[i]) / (diff[i + 1] - diff[i]))
    continuum = None
    if study["continuum"]:
        mu, w = float(cable.mass_per_length_kg_m), float(cable.weight_per_length_n_m)
        span, ea = float(cable.span_m), float(cable.axial_stiffness_n)
        h = np.asarray(eq.horizontal_tension_n)
        n_sym, n_anti = max(len(sym), 1), max(len(anti), 1)
        sym_curve, anti_curve = [], []
        for hb in h:
            if w > 0:
                sym_curve.append(irvine_symmetric_frequencies_hz(hb, span, mu, irvine_lambda2(hb, span, w, ea), n_sym))
            else:  # no sag: the taut string's odd modes
                sym_curve.append((2 * np.arange(n_sym) + 1) / (2 * span) * np.sqrt(hb / mu))
            anti_curve.append(taut_string_antisymmetric_frequencies_hz(hb, span, mu, n_anti))
        continuum = {"symmetric_hz": np.asarray(sym_curve), "antisymmetric_hz": np.asarray(anti_curve)}
    measured = None
    if study["measured"]:
        from .measurements import load_modal_data, table3

        measured = table3() if study["measured"] == "table3" else load_modal_data(study["measured"])
    summary = {
        "configurations": int(tension.size),
        "failed": int((~ok).sum()),
        "segment_count": study["segment_count"],
        "modes": names,
        "min_mac": float(np.nanmin(mac)),
        "crossover_tension_n": crossover,
        "frequency_range_hz": {n: [float(np.nanmin(f[:, j])), float(np.nanmax(f[:, j]))]
                               for j, n in enumerate(names)},
    }
    data = {"tension_n": tension, "ok": ok, "stretch_m": np.asarray(eq.stretch_m), "sag_m": np.asarray(eq.sag_m),
            "horizontal_tension_n": np.asarray(eq.horizontal_tension_n),
            "modes": {n: {"frequency_hz": f[:, j], "damping_ratio": zeta[:, j], "mac": mac[:, j]}
                      for j, n in enumerate(names)}}
    figure = {"tension_n": tension, "frequency_hz": f, "names": names, "kind": kind[0],
              "continuum": continuum, "measured": measured}
    return summary, data, csv_text(header, rows), ("tension_sweep", figure)


def _convergence(study: dict, progress):
    from .convergence import SENSITIVITY_PARAMETERS, convergence_study

    res = convergence_study(study["cable_object"], study["tension_n"], study["segment_counts"], study["modes"],
                            accuracy=study["accuracy"], end_condition=study["end_condition"],
                            sensitivities=study["sensitivities"], progress=progress)
    count = study["modes"]
    header = ["segment_count", "ok"] + [f"mode{j + 1}_{c}" for j in range(count) for c in ("hz", "rel_error")]
    if study["sensitivities"]:
        header += [f"mode{j + 1}_d{name}" for name, _, _ in SENSITIVITY_PARAMETERS for j in range(count)]
    rows = []
    for i, n in enumerate(res.segment_count):
        row = [int(n), bool(res.ok[i])]
        for j in range(count):
            row += [res.frequency_hz[i, j], res.relative_error[i, j]]
        if study["sensitivities"]:
            row += list(res.sensitivity[:, i, :].reshape(-1))
        rows.append(row)
    summary = {
        "segment_counts": [int(n) for n in res.segment_count],
        "extrapolated_hz": res.extrapolated_hz,
        "observed_order": res.order,
        "accuracy": res.accuracy,
        "required_segments": res.required_segments,
        "failed": int((~res.ok).sum()),
    }
    data = dict(summary)
    data.update({"frequency_hz": res.frequency_hz, "relative_error": res.relative_error,
                 "sensitivity": {name: {"unit": unit, "values": res.sensitivity[p],
                                        "extrapolated": res.extrapolated_sensitivity[p]}
                                 for p, (name, _, unit) in enumerate(SENSITIVITY_PARAMETERS)}})
    return summary, data, csv_text(header, rows), ("convergence", res)


def run_study(study: dict, out_dir: str | Path, progress=None) -> dict:
    """Run a loaded study and write ``NAME.csv``, ``NAME.json`` and ``NAME.png`` into ``out_dir``.

    Returns the summary dict (with ``files`` and ``wall_time_s``), the same as ``jaxcable sweep --json``.
    """
    from . import plot

    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise ValueError(f"out={str(out_dir)!r} is invalid: the folder does not exist")
    start = time.perf_counter()
    runner = _tension_sweep if study["study"] == "tension_sweep" else _convergence
    summary, data, table, (figure_kind, figure) = runner(study, progress)
    stem = out_dir / study["name"]
    paths = {"csv": f"{stem}.csv", "json": f"{stem}.json", "png": f"{stem}.png"}
    png = plot.tension_sweep_png(figure) if figure_kind == "tension_sweep" else plot.convergence_png(figure)
    summary = {"study": study["study"], "name": study["name"], **summary,
               "wall_time_s": time.perf_counter() - start, "files": paths}
    document = {"summary": summary, "cable": study["cable"], "results": data}
    write_atomically(
        {paths["csv"]: table, paths["json"]: json.dumps(json_ready(document), indent=1), paths["png"]: png}
    )
    return json_ready(summary)
