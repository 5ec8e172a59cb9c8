"""The ``monte_carlo`` study kind (`jaxcable sweep`): uncertain parameters in, a resumable Zarr store of
per-sample results and CSV / JSON / PNG summaries out.

Schema (unknown keys are errors naming the key)::

    study = "monte_carlo"
    name = "..."                      cable_file = "paper"      [cable]  (as for every study)
    [monte_carlo]
    samples = 2000 (required)   seed = 0   sampling = "random" | "sobol"
    tension_n = 350.0            # the load-cell reading when the tension is not a parameter
    segment_count = 30   modes = 4   chunk_size = 256   end_condition = "pinned"
    gradients = false            # true: also d f / d parameter per sample (derivative-based measures)
    [parameters.NAME]            # NAME: tension_n or any Cable field
    distribution = "normal" (mean, std) | "lognormal" (median, sigma) | "uniform" (low, high)
                 | "truncated_normal" (mean, std, low, high)

Outputs in ``--out``: ``NAME.zarr`` (a Zarr group readable as an xarray Dataset: the parameters over
``sample``, ``frequency_hz``, ``damping_ratio``, ``kind``, ``status`` over ``sample x mode``, ``ok``,
``chunk_done`` over ``chunk`` and, with ``gradients = true``, ``frequency_gradient`` over ``sample x mode x
parameter`` (the load-cell reading's derivative for ``tension_n``); attributes hold the study and the
versions), ``NAME.json`` (summary: mean, std, quantiles and the sensitivity measures of
`jaxcable.analyses.sensitivity` per mode and parameter), ``NAME.csv`` (one row per mode and parameter) and
``NAME.png`` (histograms, scatter against the leading parameter, sensitivity bars).

Resumable: each chunk's results are written, then its ``chunk_done`` flag; a rerun computes only the
chunks not flagged, so an interrupted run loses at most the chunks in flight and a chunk half written
when the process died is computed again.  A store written by a different study (another fingerprint) is
refused unless ``--overwrite``.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from pathlib import Path

import numpy as np

from ..physics.model import END_CONDITIONS, MAX_SEGMENTS
from . import studyfile
from .files import csv_text, json_ready

__all__ = ["MonteCarloStudy", "load_monte_carlo", "run_monte_carlo", "local_cluster", "compute_chunk"]

_TOP = {"study", "name", "cable_file", "cable", "monte_carlo", "parameters"}
_MC = {"samples", "seed", "sampling", "tension_n", "segment_count", "modes", "chunk_size", "end_condition",
       "gradients"}
_OUTPUTS = ("json", "csv", "png")
#: The per-mode, per-parameter measures of the summary (the last three only with ``gradients = true``).
SENSITIVITY_MEASURES = ("pearson", "spearman", "sobol_first_order", "mean_gradient", "dgsm", "total_index_bound")


def load_monte_carlo(raw: dict, path: Path | None) -> dict:
    """The ``monte_carlo`` study of the table ``raw`` (see the module docstring), validated."""
    from ..analyses.montecarlo import DISTRIBUTIONS, Distribution
    from ..physics.cable import POSITIVE_FIELDS, Cable

    path = Path("monte_carlo.toml") if path is None else path
    top, study = studyfile.study_header(raw, path, "monte_carlo", _TOP)
    table = top.table("monte_carlo", _MC)
    if "samples" not in table:
        raise ValueError("monte_carlo.samples is missing: give the number of samples")
    study["samples"] = table.integer("samples", None, 1)
    study["seed"] = table.integer("seed", 0, 0, 2**32 - 1)  # jax.random.key takes a uint32
    study["sampling"] = table.string("sampling", "random", ("random", "sobol"))
    study["tension_n"] = table.number("tension_n", 350.0)
    study["segment_count"] = table.integer("segment_count", 30, 2, MAX_SEGMENTS)
    study["modes"] = table.integer("modes", 4, 1)
    study["chunk_size"] = table.integer("chunk_size", 256, 1)
    study["end_condition"] = table.string("end_condition", "pinned", END_CONDITIONS)
    study["gradients"] = table.boolean("gradients", False)
    if study["modes"] > study["segment_count"] - 1:
        raise ValueError(f"monte_carlo.modes={study['modes']!r} is invalid: a {study['segment_count']}-segment chain "
                         f"resolves at most {study['segment_count'] - 1} modes")
    allowed = {"tension_n"} | set(Cable.__dataclass_fields__)
    parameters = top.table("parameters", allowed)
    if not parameters.raw:
        raise ValueError("parameters is missing: give at least one [parameters.NAME] distribution")
    distributions = []
    for name in parameters.raw:
        spec = parameters.table(name, {"distribution"} | {k for ks in DISTRIBUTIONS.values() for k in ks})
        kind = spec.string("distribution", None, tuple(DISTRIBUTIONS))
        unknown = set(spec.raw) - {"distribution", *DISTRIBUTIONS[kind]}
        if unknown:
            raise ValueError(f"parameters.{name}.{sorted(unknown)[0]} is an unknown key for a {kind} distribution "
                             f"(it takes {', '.join(DISTRIBUTIONS[kind])})")
        arguments = tuple(spec.number(k, None, positive=False) for k in DISTRIBUTIONS[kind])
        distribution = Distribution(f"parameters.{name}", kind, arguments)
        positive = name == "tension_n" or name in POSITIVE_FIELDS
        if distribution.lowest < 0 or (positive and distribution.lowest <= 0):
            raise ValueError(f"parameters.{name} is invalid: a {kind} distribution with {dict(spec.raw)} gives values "
                             f"<= 0 (lowest {distribution.lowest:g}); use a lognormal or truncated_normal")
        distributions.append(distribution)
    study["distributions"] = tuple(distributions)
    study["parameter_names"] = [d.name.split(".", 1)[1] for d in distributions]
    return study


def _fingerprint(study: dict) -> str:
    """A digest of everything the samples' results depend on (the cable as run, after any ``--cable``)."""
    record = {k: study[k] for k in ("samples", "seed", "sampling", "tension_n", "segment_count", "modes",
                                    "chunk_size", "end_condition", "gradients")}
    record["distributions"] = [(d.name, d.kind, d.arguments) for d in study["distributions"]]
    record["cable"], record["load_cell"] = study["cable"]["cable"], study["cable"]["load_cell"]
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()


def _open_store(path: Path, study: dict, overwrite: bool):
    import zarr

    from .datasets import result_attributes

    if path.exists():
        if overwrite:
            shutil.rmtree(path)
        else:
            group = zarr.open_group(str(path), mode="r+")
            found = group.attrs.get("fingerprint")
            if found != study["fingerprint"]:
                raise ValueError(f"out={str(path)!r} is invalid: the store holds another study (fingerprint "
                                 f"{str(found)[:12]}, this one {study['fingerprint'][:12]}); use --overwrite or "
                                 "another name")
            return group
    group = zarr.open_group(str(path), mode="w")
    samples, modes = study["samples"], study["modes"]
    chunk = min(study["chunk_size"], samples)
    chunks = -(-samples // study["chunk_size"])
    for name in study["parameter_names"]:
        group.create_array(name, shape=(samples,), chunks=(chunk,), dtype="float64", fill_value=np.nan,
                           dimension_names=["sample"])
    for name, dtype, fill in (("frequency_hz", "float64", np.nan), ("damping_ratio", "float64", np.nan),
                              ("kind", "int8", -1), ("status", "int8", -1)):
        group.create_array(name, shape=(samples, modes), chunks=(chunk, modes), dtype=dtype, fill_value=fill,
                           dimension_names=["sample", "mode"])
    group.create_array("ok", shape=(samples,), chunks=(chunk,), dtype="bool", fill_value=False,
                       dimension_names=["sample"])
    if study["gradients"]:
        names = study["parameter_names"]
        group.create_array("parameter", shape=(len(names),), dtype=str, dimension_names=["parameter"])[:] = \
            np.asarray(names)
        group.create_array("frequency_gradient", shape=(samples, modes, len(names)), chunks=(chunk, modes, len(names)),
                           dtype="float64", fill_value=np.nan, dimension_names=["sample", "mode", "parameter"])
    group.create_array("chunk_done", shape=(chunks,), chunks=(chunks,), dtype="bool", fill_value=False,
                       dimension_names=["chunk"])
    group.attrs.update({**result_attributes(study, study["cable"]), "fingerprint": study["fingerprint"],
                        "chunk_size": study["chunk_size"]})
    return group


def local_cluster(workers: int):
    """A Dask ``LocalCluster`` of ``workers`` single-threaded worker processes for a study's chunks.

    Dask starts its workers with ``MALLOC_TRIM_THRESHOLD_`` set (64 kB).  Setting glibc's trim threshold at
    all turns off its dynamic mmap threshold (glibc's mallopt documentation), and a worker then ran a chunk
    slower than this process (benchmarks/DECISIONS.md#dask-malloc).
    The workers get glibc's default instead, as this process has it."""
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
        return LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True, dashboard_address=None)

#: What a chunk's computation needs of a study (a small picklable dict, sent to Dask workers).
_CORE = ("distributions", "seed", "sampling", "tension_n", "segment_count", "modes", "chunk_size", "cable_file",
         "parameter_names", "gradients")


def compute_chunk(core: dict, bounds: tuple[int, int]):
    """One chunk of a Monte Carlo study, ``bounds = (start, stop)``: its samples and results, a pure
    function of the study and the bounds (what a Dask worker runs)."""
    from ..analyses.montecarlo import run_samples, sample_parameters
    from ..solvers.statics import check_tension

    a, b = bounds
    cable_file = core["cable_file"]
    values = sample_parameters(core["distributions"], core["seed"], a, b, core["sampling"])
    values = {name: values[f"parameters.{name}"] for name in core["parameter_names"]}
    readings = values.get("tension_n", np.full(b - a, core["tension_n"]))
    tension = np.asarray(cable_file.cable_tension_n(readings), dtype=float)
    check_tension(cable_file.cable, tension)
    fields = {name: v for name, v in values.items() if name != "tension_n"}
    names = tuple(core["parameter_names"]) if core["gradients"] else ()
    result = run_samples(cable_file.cable, tension, fields, core["segment_count"], core["modes"], core["chunk_size"],
                         names)
    if "tension_n" in names:  # d f / d reading = d f / d T * d T / d reading (the load cell's scale)
        scale = np.where(np.asarray(names) == "tension_n", float(cable_file.load_cell.scale), 1.0)
        result["frequency_gradient"] = result["frequency_gradient"] * scale
    return values, result


def _connect(workers: int | None, scheduler: str | None):
    """The Dask client a study's chunks run on (None: this process), connected before anything is written:
    a scheduler that does not answer within 10 s is a one-line ValueError naming ``--scheduler``."""
    if workers is None and scheduler is None:
        return None, None
    from distributed import Client

    if scheduler is None:
        cluster = local_cluster(workers)
        return Client(cluster), cluster
    try:
        return Client(scheduler, timeout="10s"), None
    except (OSError, TimeoutError, ValueError, TypeError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"--scheduler={scheduler!r} is invalid: no Dask scheduler answered there within 10 s "
                         f"({reason})") from None


def _chunk_results(core: dict, bounds, todo, client):
    """``(chunk index, (values, results))`` for every chunk in ``todo``: in this process (``client`` None)
    or on the Dask workers of ``client``.  Dask reruns the chunk of a worker that dies elsewhere; results
    come back to this process, which alone writes the store."""
    if client is None:
        for k in todo:
            yield k, compute_chunk(core, bounds[k])
        return
    from distributed import as_completed

    futures = {client.submit(compute_chunk, core, bounds[k], pure=False, retries=2): k for k in todo}
    for future in as_completed(futures):
        yield futures[future], future.result()


def _check_tensions(study: dict) -> None:
    """The lowest tension the study can draw (or its one tension) checked before the store is made."""
    from ..solvers.statics import check_tension

    names = study["parameter_names"]
    lowest = (study["distributions"][names.index("tension_n")].lowest if "tension_n" in names
              else study["tension_n"])
    label = "parameters.tension_n" if "tension_n" in names else "monte_carlo.tension_n"
    try:
        check_tension(study["cable_file"].cable, float(study["cable_file"].cable_tension_n(lowest)))
    except ValueError as exc:
        raise ValueError(f"{label} (lowest {lowest:g} N) {str(exc).split(' ', 1)[1]}") from None


def run_monte_carlo(study: dict, out_dir, progress=None) -> dict:
    """Run (or resume) a loaded Monte Carlo study into ``OUT/NAME.zarr`` and write its summaries;
    ``study["overwrite"]`` (``--overwrite``) replaces a store of another study; ``study["workers"]``
    (``--workers N``: a Dask LocalCluster) or ``study["scheduler"]`` (``--scheduler ADDRESS``) run the
    chunks on Dask workers."""
    from .cablefile import cable_record

    start_time = time.perf_counter()
    studyfile.check_outputs(out_dir, study["name"], _OUTPUTS)
    study = {**study, "cable": cable_record(study["cable_file"])}  # the cable as run (after any --cable)
    study["fingerprint"] = _fingerprint(study)
    _check_tensions(study)
    client, cluster = _connect(study.get("workers"), study.get("scheduler"))  # before the store is made
    try:
        return _run_into_store(study, out_dir, client, progress, start_time)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def _run_into_store(study: dict, out_dir, client, progress, start_time: float) -> dict:
    from ..analyses.montecarlo import chunk_bounds, summary_statistics

    store_path = Path(out_dir) / f"{study['name']}.zarr"
    group = _open_store(store_path, study, bool(study.get("overwrite")))
    bounds = chunk_bounds(study["samples"], study["chunk_size"])
    done = np.asarray(group["chunk_done"][:])
    todo = [k for k in range(len(bounds)) if not done[k]]
    completed = int(sum(b - a for k, (a, b) in enumerate(bounds) if done[k]))
    if progress:
        progress(completed, study["samples"])
    core = {key: study[key] for key in _CORE}
    for k, (values, result) in _chunk_results(core, bounds, todo, client):
        a, b = bounds[k]
        for name, v in values.items():
            group[name][a:b] = v
        for name in ("frequency_hz", "damping_ratio", "kind", "status", "ok", "frequency_gradient"):
            if name in result:
                group[name][a:b] = result[name]
        group["chunk_done"][k] = True  # after the chunk's data: a chunk half written is not counted
        completed += b - a
        if progress:
            progress(completed, study["samples"])
    parameters = {name: np.asarray(group[name][:]) for name in study["parameter_names"]}
    f, ok = np.asarray(group["frequency_hz"][:]), np.asarray(group["ok"][:])
    gradients = np.asarray(group["frequency_gradient"][:]) if study["gradients"] else None
    distributions = dict(zip(study["parameter_names"], study["distributions"], strict=True))
    summary = summary_statistics(parameters, f, ok, gradients=gradients, distributions=distributions)
    summary.update(study="monte_carlo", name=study["name"], store=str(store_path), computed_chunks=len(todo),
                   chunks=len(bounds), wall_time_s=time.perf_counter() - start_time,
                   failed=int((~ok).sum()))
    files = studyfile.output_paths(out_dir, study["name"], _OUTPUTS)
    summary["files"] = {**files, "zarr": str(store_path)}
    measures = [key for key in SENSITIVITY_MEASURES if key in summary["modes"][0]]
    header = ["mode", "parameter", "mean_hz", "std_hz", *(f"q{int(100 * q)}_hz" for q in summary["quantiles"]),
              *measures]
    rows = [[m["mode"], name, m["mean_hz"], m["std_hz"], *(m["quantiles_hz"] or [None] * len(summary["quantiles"])),
             *(m[key][name] for key in measures)] for m in summary["modes"] for name in parameters]
    from .plot import monte_carlo_png

    studyfile.write_outputs(out_dir, study["name"], {
        "json": json.dumps(json_ready({"summary": summary, "cable": study["cable"]}), indent=1),
        "csv": csv_text(header, rows),
        "png": monte_carlo_png(parameters, f, ok, summary, f"Monte Carlo '{study['name']}': {study['samples']} "
                               f"samples, n = {study['segment_count']}, cable '{study['cable_file'].name}'")})
    return json_ready(summary)


class MonteCarloStudy(studyfile.StudyKind):
    """``study = "monte_carlo"``: sampled parameters, their modes and sensitivities (`jaxcable sweep`)."""

    name, command = "monte_carlo", "sweep"
    load, run = staticmethod(load_monte_carlo), staticmethod(run_monte_carlo)
