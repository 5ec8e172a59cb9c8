"""Study files (TOML in ``sweeps/``): a tension sweep or a segment-count convergence study, run and
written as CSV + JSON + PNG (+ a Zarr store on request).

Schema (every key optional unless marked; unknown keys are errors naming the key)::

    study = "tension_sweep" | "convergence"        # required
    name = "..."                                   # output file stem, default the study file's stem
    cable_file = "nominal" | "paper" | "path/to/x.cable.toml"   # the cable (default nominal: Table 1/2)
    dataset = false                                # true: also NAME.zarr, the results as an xarray
                                                   # Dataset (`jaxcable.io.datasets.open_results`)
    [cable]                                        # single jaxcable.Cable fields over it, SI units
    [sweep]                                        # study = "tension_sweep"
    tension_n = {start = 50.0, stop = 500.0, count = 200} | [91.4, 350.0, ...]
    segment_count = 30        modes = 6        end_condition = "pinned" | "clamped"
    chunk_size = 256          max_configurations = 100000   # a larger sweep is refused
    [convergence]                                  # study = "convergence"
    tension_n = 350.0         segment_counts = [5, 10, 20, 40, 80, 160]      modes = 4
    accuracy = 1e-4           sensitivities = true      end_condition = "pinned"
    model = "planar" | "3d"   # 3d: also the out-of-plane family (CSV oop_mode<j>_*, JSON out_of_plane)
    [figure]
    measured = "table3" | "path/to/modes.csv" | ""  # measured points on the sweep figure
    continuum = true                                # Irvine / taut-string curves on the sweep figure

All outputs are computed first and then each file is written to a temporary name and renamed, so a run
that fails leaves no half-written file.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..physics.chains import CHAINS, chain_for
from ..physics.model import END_CONDITIONS, MAX_SEGMENTS
from . import studyfile
from .files import csv_text, json_ready
from .tables import Table, check_number

__all__ = ["TensionSweep", "Convergence", "load_tension_sweep", "load_convergence", "run_tension_sweep", "check_size",
           "MAX_CONFIGURATIONS",
           "run_convergence"]

_TOP = {"study", "name", "cable_file", "cable", "sweep", "convergence", "figure", "dataset"}
_SWEEP = {"tension_n", "segment_count", "modes", "end_condition", "chunk_size", "max_configurations"}
#: The most configurations a tension sweep runs unless its study (or ``--max-configurations``) allows more.
MAX_CONFIGURATIONS = 100_000
_CONVERGENCE = {"tension_n", "segment_counts", "modes", "accuracy", "sensitivities", "end_condition", "model"}
_FIGURE = {"measured", "continuum"}
_RANGE = {"start", "stop", "count"}
_OUTPUTS = ("csv", "json", "png")


def _tensions(table: Table, key: str, default) -> np.ndarray:
    value = table.raw.get(key, default)
    name = table.name(key)
    if isinstance(value, dict):
        bounds = Table(value, name, _RANGE)
        missing = _RANGE - set(value)
        if missing:
            raise ValueError(f"{name}.{sorted(missing)[0]} is missing: a range needs start, stop and count")
        return np.linspace(bounds.number("start"), bounds.number("stop"), bounds.integer("count", None, 1))
    if isinstance(value, list) and value:
        return np.asarray([check_number(v, name) for v in value])
    return np.asarray([check_number(value, name)])


def load_tension_sweep(raw: dict, path: Path) -> dict:
    """The ``tension_sweep`` study of the table ``raw`` read from ``path`` (see the module docstring)."""
    top, study = studyfile.study_header(raw, path, "tension_sweep", _TOP)
    table = top.table("sweep", _SWEEP)
    study["max_configurations"] = table.integer("max_configurations", MAX_CONFIGURATIONS, 1)
    study["tension_n"] = _tensions(table, "tension_n", {"start": 50.0, "stop": 500.0, "count": 200})
    study["segment_count"] = table.integer("segment_count", 30, 2, MAX_SEGMENTS)
    study["modes"] = table.integer("modes", 6, 1)
    study["chunk_size"] = table.integer("chunk_size", 256, 1)
    study["end_condition"] = table.string("end_condition", "pinned", END_CONDITIONS)
    figure = top.table("figure", _FIGURE)
    measured = figure.string("measured", "table3", what="'table3', a file path, or ''")
    if measured not in ("", "table3") and not Path(measured).is_absolute():
        measured = str(path.parent / measured)
    study["measured"] = measured
    study["continuum"] = figure.boolean("continuum", True)
    study["dataset"] = top.boolean("dataset", False)
    return study


def check_size(study: dict) -> None:
    """ValueError when a tension sweep holds more configurations than its ``max_configurations``."""
    size, limit = int(study["tension_n"].size), study["max_configurations"]
    if size > limit:
        raise ValueError(f"sweep.tension_n={size:,} configurations is invalid: more than max_configurations = "
                         f"{limit:,} (raise the limit with [sweep] max_configurations or --max-configurations; "
                         f"the progress bar estimates the time left after the first chunk)")


def load_convergence(raw: dict, path: Path) -> dict:
    """The ``convergence`` study of the table ``raw`` read from ``path`` (see the module docstring)."""
    top, study = studyfile.study_header(raw, path, "convergence", _TOP)
    if "figure" in top:
        raise ValueError("figure is an unknown key for study = 'convergence'")
    table = top.table("convergence", _CONVERGENCE)
    study["tension_n"] = table.number("tension_n", 350.0)
    study["segment_counts"] = table.integers("segment_counts", [5, 10, 20, 40, 80, 160], 2, MAX_SEGMENTS)
    study["modes"] = table.integer("modes", 4, 1)
    study["accuracy"] = table.number("accuracy", 1e-3)
    if study["accuracy"] >= 1:
        raise ValueError(f"convergence.accuracy={study['accuracy']!r} is invalid: a relative accuracy in (0, 1)")
    study["sensitivities"] = table.boolean("sensitivities", True)
    study["end_condition"] = table.string("end_condition", "pinned", END_CONDITIONS)
    study["chain"] = chain_for(table.string("model", "planar", tuple(CHAINS)))
    study["dataset"] = top.boolean("dataset", False)
    return study


def _finite_min(values) -> float | None:
    finite = np.asarray(values, dtype=float)[np.isfinite(values)]
    return float(finite.min()) if finite.size else None


def _finite_max(values) -> float | None:
    finite = np.asarray(values, dtype=float)[np.isfinite(values)]
    return float(finite.max()) if finite.size else None


def _failures(tension, reasons, shown: int = 5) -> list[dict]:
    """The first ``shown`` failed configurations with their reasons (all of them are in the CSV/JSON)."""
    return [{"tension_n": float(t), "reason": r} for t, r in zip(tension, reasons, strict=True) if r][:shown]


def _tension_sweep(study: dict, progress):
    from ..analyses.batching import Batching
    from ..analyses.sweeps import configuration_reasons, sweep, track_modes
    from ..analyses.theory import continuum_curves
    from ..solvers.modal import ANTISYMMETRIC, KIND_NAMES, SYMMETRIC
    from .cablefile import figure_title

    cable, count = study["cable_file"].cable, study["modes"]
    order = np.argsort(study["tension_n"])
    tension = study["tension_n"][order]  # load-cell readings: the axis of every output
    result = sweep(cable, study["cable_file"].cable_tension_n(tension), study["segment_count"], count,
                   end_condition=study["end_condition"],
                   batching=Batching(chunk_size=study["chunk_size"], progress=progress))
    tracked = track_modes(result)
    eq = result.equilibrium
    f, kind, mac = (np.asarray(a) for a in (tracked.frequency_hz, tracked.kind, tracked.mac))
    zeta, ok = np.asarray(tracked.damping_ratio), np.asarray(result.ok)
    # a failed configuration's numbers are not to be used: not in the table, the ranges or the MAC
    f, zeta, mac = (np.where(ok[:, None], a, np.nan) for a in (f, zeta, mac))
    names = [f"{KIND_NAMES[k]}_{(kind[0, :j + 1] == k).sum()}" for j, k in enumerate(kind[0])]
    reasons = configuration_reasons(result)
    header = ["tension_n", "ok", "reason", "stretch_m", "sag_m", "horizontal_tension_n"]
    header += [f"{n}_{c}" for n in names for c in ("hz", "damping_ratio", "mac")]
    rows = []
    for b in range(tension.size):
        row = [tension[b], bool(ok[b]), reasons[b], float(eq.stretch_m[b]), float(eq.sag_m[b]),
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
        continuum = continuum_curves(cable, np.asarray(eq.horizontal_tension_n), max(len(sym), 1),
                                     max(len(anti), 1))
    measured = None
    if study["measured"]:
        from ..analyses.measurements import load_modal_data, table3

        measured = table3() if study["measured"] == "table3" else load_modal_data(study["measured"])
    summary = {
        "configurations": int(tension.size),
        "failed": int((~ok).sum()),
        "segment_count": study["segment_count"],
        "modes": names,
        "min_mac": _finite_min(mac),
        "crossover_tension_n": crossover,
        "frequency_range_hz": {n: [_finite_min(f[:, j]), _finite_max(f[:, j])] for j, n in enumerate(names)},
        "failures": _failures(tension, reasons),
    }
    data = {"tension_n": tension, "ok": ok, "reason": reasons, "stretch_m": np.asarray(eq.stretch_m),
            "sag_m": np.asarray(eq.sag_m),
            "horizontal_tension_n": np.asarray(eq.horizontal_tension_n),
            "modes": {n: {"frequency_hz": f[:, j], "damping_ratio": zeta[:, j], "mac": mac[:, j]}
                      for j, n in enumerate(names)}}
    figure = {"tension_n": tension, "frequency_hz": f, "names": names, "kind": kind[0],
              "continuum": continuum, "measured": measured,
              "title": figure_title(study["cable_file"], study["segment_count"])}
    return summary, data, csv_text(header, rows), figure


def _convergence(study: dict, progress):
    from ..analyses.batching import Batching
    from ..analyses.convergence import SENSITIVITY_PARAMETERS, convergence_study

    cable_file = study["cable_file"]
    res = convergence_study(cable_file.cable, float(cable_file.cable_tension_n(study["tension_n"])),
                            study["segment_counts"], study["modes"], end_condition=study["end_condition"],
                            sensitivities=study["sensitivities"], chain=study["chain"],
                            batching=Batching(progress=progress))
    accuracy = study["accuracy"]
    count = study["modes"]
    lateral = res.out_of_plane
    header = ["segment_count", "ok"] + [f"mode{j + 1}_{c}" for j in range(count) for c in ("hz", "rel_error")]
    if study["sensitivities"]:
        header += [f"mode{j + 1}_d{name}" for name, _ in SENSITIVITY_PARAMETERS for j in range(count)]
    if lateral is not None:
        header += ["oop_ok"] + [f"oop_mode{j + 1}_{c}" for j in range(count) for c in ("hz", "rel_error")]
    rows = []
    for i, n in enumerate(res.segment_count):
        row = [int(n), bool(res.ok[i])]
        for j in range(count):
            row += [res.frequency_hz[i, j], res.relative_error[i, j]]
        if study["sensitivities"]:
            row += list(res.sensitivity[:, i, :].reshape(-1))
        if lateral is not None:
            row.append(bool(lateral.ok[i]))
            for j in range(count):
                row += [lateral.frequency_hz[i, j], lateral.relative_error[i, j]]
        rows.append(row)
    summary = {
        "segment_counts": [int(n) for n in res.segment_count],
        "extrapolated_hz": res.extrapolated_hz,
        "observed_order": res.order,
        "accuracy": accuracy,
        "required_segments": [int(n) if np.isfinite(n) else None for n in res.required_segments(accuracy)],
        "failed": int((~res.ok).sum()) + (0 if lateral is None else int((~lateral.ok).sum())),
        "model": study["chain"].name,
    }
    if lateral is not None:
        summary["out_of_plane"] = {
            "extrapolated_hz": lateral.extrapolated_hz, "observed_order": lateral.order,
            "required_segments": [int(n) if np.isfinite(n) else None for n in lateral.required_segments(accuracy)]}
    data = dict(summary)
    data.update({"frequency_hz": res.frequency_hz, "relative_error": res.relative_error,
                 "sensitivity": {name: {"unit": unit, "values": res.sensitivity[p],
                                        "extrapolated": res.extrapolated_sensitivity[p]}
                                 for p, (name, unit) in enumerate(SENSITIVITY_PARAMETERS)}})
    if lateral is not None:
        data["out_of_plane"] = dict(summary["out_of_plane"], frequency_hz=lateral.frequency_hz,
                                    relative_error=lateral.relative_error)
    return summary, data, csv_text(header, rows), res


def _outputs(study: dict) -> tuple[str, ...]:
    return _OUTPUTS + (("zarr",) if study.get("dataset") else ())


def _write(study: dict, out_dir, start: float, summary: dict, data: dict, table: str, png: bytes,
           dataset=None) -> dict:
    """Write the study's files; ``dataset(cable record) -> xarray.Dataset`` builds ``NAME.zarr`` when the
    study asks for it (``dataset = true``)."""
    from .cablefile import cable_record
    from .datasets import zarr_writer

    summary = {"study": study["study"], "name": study["name"], **summary, "wall_time_s": time.perf_counter() - start,
               "files": studyfile.output_paths(out_dir, study["name"], _outputs(study))}
    cable = cable_record(study["cable_file"])
    document = {"summary": summary, "cable": cable, "results": data}
    contents = {"csv": table, "json": json.dumps(json_ready(document), indent=1), "png": png}
    if study.get("dataset"):
        contents["zarr"] = zarr_writer(dataset(cable))
    studyfile.write_outputs(out_dir, study["name"], contents)
    return json_ready(summary)


def run_tension_sweep(study: dict, out_dir, progress=None) -> dict:
    """Run a loaded tension sweep and write ``NAME.csv``, ``NAME.json`` and ``NAME.png`` into ``out_dir``."""
    from . import plot
    from .datasets import tension_sweep_dataset

    start = time.perf_counter()
    check_size(study)
    studyfile.check_outputs(out_dir, study["name"], _outputs(study))
    summary, data, table, figure = _tension_sweep(study, progress)
    return _write(study, out_dir, start, summary, data, table, plot.tension_sweep_png(figure),
                  lambda cable: tension_sweep_dataset(data, study, cable))


def run_convergence(study: dict, out_dir, progress=None) -> dict:
    """Run a loaded convergence study and write ``NAME.csv``, ``NAME.json`` and ``NAME.png``."""
    from ..analyses.convergence import SENSITIVITY_PARAMETERS
    from . import plot
    from .cablefile import figure_title
    from .datasets import convergence_dataset

    start = time.perf_counter()
    studyfile.check_outputs(out_dir, study["name"], _outputs(study))
    summary, data, table, result = _convergence(study, progress)
    title = (f"load-cell tension {study['tension_n']:g} N, "
             + figure_title(study["cable_file"], max(study["segment_counts"])).replace("n = ", "n up to "))
    parameters = [name for name, _ in SENSITIVITY_PARAMETERS] if study["sensitivities"] else []
    return _write(study, out_dir, start, summary, data, table,
                  plot.convergence_png(result, study["accuracy"], title),
                  lambda cable: convergence_dataset(result, parameters, study, cable))


class TensionSweep(studyfile.StudyKind):
    """``study = "tension_sweep"``: modes against tension (`jaxcable sweep`)."""

    name, command = "tension_sweep", "sweep"
    load, run = staticmethod(load_tension_sweep), staticmethod(run_tension_sweep)


class Convergence(studyfile.StudyKind):
    """``study = "convergence"``: frequencies against the segment count (`jaxcable sweep`)."""

    name, command = "convergence", "sweep"
    load, run = staticmethod(load_convergence), staticmethod(run_convergence)
