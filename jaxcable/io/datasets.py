"""Results as xarray Datasets in Zarr stores: the form a Monte Carlo study always writes
(`montecarlo_study`), and a tension sweep or a convergence study writes on request (``dataset = true`` in
the study file).  `open_results` reads any of them.

* tension sweep: dimensions ``tension_n`` (the load-cell readings [N], ascending) x ``mode`` (the mode
  names of the CSV, e.g. ``antisymmetric_1``); variables frequency_hz, damping_ratio, mac over
  ``tension_n x mode``; ok, reason, stretch_m, sag_m, horizontal_tension_n over ``tension_n``;
* convergence: dimensions ``segment_count`` x ``mode`` (coordinate ``mode`` = 1, 2, ...) and, with
  sensitivities, ``parameter``; variables frequency_hz, relative_error over ``segment_count x mode``, ok
  over ``segment_count``, extrapolated_hz, observed_order, required_segments over ``mode``, sensitivity
  over ``parameter x segment_count x mode`` [Hz per SI unit];

and the attributes: the study kind and name, the study file, the cable record and the versions.  The store
is written into a temporary folder and renamed into place with the study's other files, all or none.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .files import json_ready

__all__ = ["open_results", "tension_sweep_dataset", "convergence_dataset", "zarr_writer", "result_attributes"]


def open_results(path: str | Path):
    """The results in the Zarr store at ``path`` (a Monte Carlo study's ``NAME.zarr``, or a tension sweep's
    or convergence study's written with ``dataset = true``) as an xarray Dataset."""
    import xarray

    return xarray.open_zarr(str(path), consolidated=False)


def _strings(values) -> np.ndarray:
    """Variable-length strings (Zarr v3's specified ``string`` type; fixed-width numpy strings are not)."""
    return np.asarray(list(values), dtype=np.dtypes.StringDType())


def result_attributes(study: dict, cable: dict) -> dict:
    """The attributes every results store carries: study kind and name, the study file, the cable record
    and the versions."""
    import jax

    from ..runtime import jaxcable_version

    return {"study": study["study"], "name": study["name"], "study_file": json_ready(study.get("study_file", {})),
            "cable": json_ready(cable), "jaxcable": jaxcable_version(), "jax": jax.__version__}


def tension_sweep_dataset(data: dict, study: dict, cable: dict):
    """The Dataset of a tension sweep from its ``results`` table (`jaxcable.io.study`)."""
    import xarray

    names = list(data["modes"])
    per_mode = {key: (("tension_n", "mode"), np.stack([data["modes"][n][key] for n in names], axis=1))
                for key in ("frequency_hz", "damping_ratio", "mac")}
    per_tension = {key: ("tension_n", np.asarray(data[key])) for key in ("ok", "stretch_m", "sag_m",
                                                                         "horizontal_tension_n")}
    per_tension["reason"] = ("tension_n", _strings(data["reason"]))
    return xarray.Dataset({**per_mode, **per_tension},
                          coords={"tension_n": np.asarray(data["tension_n"]), "mode": _strings(names)},
                          attrs=result_attributes(study, cable))


def convergence_dataset(result, parameters, study: dict, cable: dict):
    """The Dataset of a convergence study from its `ConvergenceStudy` ``result``; ``parameters`` names the
    sensitivities' parameters (empty without sensitivities)."""
    import xarray

    modes = np.arange(1, result.frequency_hz.shape[1] + 1)
    variables = {
        "frequency_hz": (("segment_count", "mode"), result.frequency_hz),
        "relative_error": (("segment_count", "mode"), result.relative_error),
        "ok": ("segment_count", np.asarray(result.ok)),
        "extrapolated_hz": ("mode", result.extrapolated_hz),
        "observed_order": ("mode", result.order),
        "required_segments": ("mode", result.required_segments(study["accuracy"])),
    }
    coords = {"segment_count": np.asarray(result.segment_count), "mode": modes}
    if parameters:
        variables["sensitivity"] = (("parameter", "segment_count", "mode"), result.sensitivity)
        variables["extrapolated_sensitivity"] = (("parameter", "mode"), result.extrapolated_sensitivity)
        coords["parameter"] = _strings(parameters)
    lateral = getattr(result, "out_of_plane", None)
    if lateral is not None:  # a 3-D study: the out-of-plane family's variables, prefixed
        variables.update({
            "out_of_plane_frequency_hz": (("segment_count", "mode"), lateral.frequency_hz),
            "out_of_plane_relative_error": (("segment_count", "mode"), lateral.relative_error),
            "out_of_plane_ok": ("segment_count", np.asarray(lateral.ok)),
            "out_of_plane_extrapolated_hz": ("mode", lateral.extrapolated_hz),
            "out_of_plane_observed_order": ("mode", lateral.order),
        })
    return xarray.Dataset(variables, coords=coords, attrs=result_attributes(study, cable))


def zarr_writer(dataset):
    """The content for `files.write_atomically` that writes ``dataset`` as a Zarr store at the path given."""
    def write(path: str) -> None:
        dataset.to_zarr(path, mode="w", consolidated=False)

    return write
