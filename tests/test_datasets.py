"""Results as xarray Datasets in Zarr stores (jaxcable.io.datasets): a tension sweep and a convergence
study written with ``dataset = true`` hold exactly the numbers of their JSON results, on named dimensions,
with the study and the cable as attributes."""

import json

import numpy as np
import pytest

from jaxcable.io.datasets import open_results
from jaxcable.io.kinds import load_sweep_study as load_study, run_study


def _run(tmp_path, text, name):
    (tmp_path / f"{name}.toml").write_text(text)
    out = tmp_path / "out"
    out.mkdir(exist_ok=True)
    summary = run_study(load_study(tmp_path / f"{name}.toml"), out)
    return summary, json.loads((out / f"{name}.json").read_text()), open_results(out / f"{name}.zarr")


def test_a_tension_sweep_dataset_holds_the_json_results(tmp_path):
    summary, document, data = _run(tmp_path, """study = "tension_sweep"
dataset = true
[sweep]
tension_n = [350.0, 100.0, 200.0, 120.0, 250.0, 300.0, 380.0, 150.0, 180.0]
segment_count = 12
modes = 3
""", "sw")  # 9 tensions, n = 12, 3 modes: test_study's program
    results = document["results"]
    assert summary["files"]["zarr"].endswith("sw.zarr") and dict(data.sizes) == {"tension_n": 9, "mode": 3}
    assert list(data.tension_n.values) == sorted(data.tension_n.values) == results["tension_n"]  # as the CSV
    assert list(data.mode.values) == list(results["modes"])
    for j, name in enumerate(results["modes"]):
        for key in ("frequency_hz", "damping_ratio"):
            np.testing.assert_array_equal(data[key].values[:, j], results["modes"][name][key])
    np.testing.assert_array_equal(data.sag_m.values, results["sag_m"])
    assert data.ok.values.all() and list(data.reason.values) == [""] * 9
    assert data.attrs["study"] == "tension_sweep" and data.attrs["cable"]["name"] == document["cable"]["name"]
    assert data.attrs["study_file"]["sweep"]["segment_count"] == 12
    first = next(iter(results["modes"]))
    at = results["tension_n"].index(200.0)
    assert float(data.frequency_hz.sel(tension_n=200.0, mode=first)) == results["modes"][first]["frequency_hz"][at]


@pytest.mark.slow
def test_a_convergence_dataset_holds_the_json_results(tmp_path):
    _, document, data = _run(tmp_path, """study = "convergence"
dataset = true
[convergence]
segment_counts = [4, 6, 8]
modes = 2
""", "cv")
    results = document["results"]
    assert dict(data.sizes) == {"segment_count": 3, "mode": 2, "parameter": 3}
    np.testing.assert_array_equal(data.frequency_hz.values, results["frequency_hz"])
    np.testing.assert_array_equal(data.extrapolated_hz.values, results["extrapolated_hz"])
    for p, name in enumerate(data.parameter.values):
        np.testing.assert_array_equal(data.sensitivity.values[p], results["sensitivity"][name]["values"])
