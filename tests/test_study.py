"""Study files and ``jaxcable sweep``: validation naming the key, outputs written atomically, JSON."""

import json
from pathlib import Path

import numpy as np
import pytest

import jaxcable as jc
from jaxcable.cli import main
from jaxcable.io.kinds import load_sweep_study as load_study, run_study


def write(tmp_path, text, name="study.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


SMALL_SWEEP = """
study = "tension_sweep"
name = "small"
[cable]
gravity_m_s2 = 9.81
[sweep]
tension_n = { start = 120.0, stop = 380.0, count = 9 }
segment_count = 12
modes = 3
"""


@pytest.mark.parametrize(
    "text, message",
    [
        ('study = "tension_sweep"\n[sweep]\ntension = 3.0\n', "sweep.tension is an unknown key"),
        ('study = "tension_sweep"\ncolour = 1\n', "colour is an unknown key"),
        ('study = "tension_sweep"\n[cable]\nyoung = 1.0\n', "cable.young is an unknown key"),
        ('study = "tension_sweep"\n[sweep]\ntension_n = {start = 1.0, stop = 2.0}\n', "sweep.tension_n.count"),
        ('study = "tension_sweep"\n[sweep]\nmodes = "six"\n', "sweep.modes='six'"),
        ('study = "walk"\n', "study='walk'"),
        ('study = "convergence"\n[convergence]\naccuracy = -1\n', "convergence.accuracy=-1"),
        ('study = "tension_sweep"\nname = "../escaped"\n', "name='../escaped' is invalid: it must be a plain"),
        ('study = [unclosed\n', "not valid TOML"),
        ('study = "tension_sweep"\n[cable]\nspan_m = -3.6\n', "span_m"),
    ],
)
def test_malformed_study_files_name_the_key(tmp_path, text, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("(", r"\(")):
        load_study(write(tmp_path, text))


def test_tension_sweep_writes_csv_json_png(tmp_path):
    summary = run_study(load_study(write(tmp_path, SMALL_SWEEP)), tmp_path)
    assert summary["configurations"] == 9 and summary["failed"] == 0
    assert set(summary["files"]) == {"csv", "json", "png"}
    rows = np.genfromtxt(summary["files"]["csv"], delimiter=",", names=True)
    assert rows.size == 9 and np.all(np.diff(rows["tension_n"]) > 0)
    document = json.loads(open(summary["files"]["json"]).read())
    assert document["summary"]["crossover_tension_n"] == pytest.approx(summary["crossover_tension_n"])
    assert 150.0 < summary["crossover_tension_n"] < 300.0  # Irvine: lambda^2 = 4 pi^2 near H = 230 N
    assert open(summary["files"]["png"], "rb").read(8) == b"\x89PNG\r\n\x1a\n"


def test_a_failed_run_leaves_no_file(tmp_path):
    text = SMALL_SWEEP.replace('[sweep]', '[figure]\nmeasured = "missing.csv"\n[sweep]')
    with pytest.raises(ValueError, match="missing.csv"):
        run_study(load_study(write(tmp_path, text)), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.toml"]


def test_sweep_command_json_and_one_line_errors(tmp_path, capsys, cli):
    study = write(tmp_path, SMALL_SWEEP)
    assert main(["sweep", str(study), "--out", str(tmp_path), "--json"]) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    assert result["study"] == "tension_sweep" and result["failed"] == 0
    assert captured.err == ""  # --json is quiet
    bad = write(tmp_path, 'study = "tension_sweep"\n[sweep]\nsegments = 3\n', "bad.toml")
    code, out, err = cli("sweep", bad)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "sweep.segments is an unknown key" in err
    nested = tmp_path / "new" / "nested"  # --out creates the folder, parents too
    assert main(["sweep", str(study), "--out", str(nested), "--json"]) == 0
    assert sorted(p.suffix for p in nested.iterdir()) == sorted(Path(p).suffix for p in result["files"].values())
    capsys.readouterr()
    code, _, err = cli("sweep", study, "--out", study)  # a file where the folder should be
    assert code == 2 and err.count("\n") == 1 and "the folder cannot be created" in err


def test_progress_bar_on_stderr_unless_quiet(tmp_path, capsys):
    study = write(tmp_path, SMALL_SWEEP)
    assert main(["sweep", str(study), "--out", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert "9/9" in captured.err and "wrote csv" in captured.out
    assert main(["sweep", str(study), "--out", str(tmp_path), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_shipped_study_files_load():
    for name in ("tension_sweep", "convergence", "monte_carlo"):
        study = load_study(Path(__file__).resolve().parents[1] / "sweeps" / f"{name}.toml")
        assert study["study"] == name


def test_each_command_points_to_the_other_for_the_wrong_study_kind(tmp_path):
    from jaxcable.io.kinds import load_calibration_study

    with pytest.raises(ValueError, match="jaxcable calibrate"):
        load_study(write(tmp_path, 'study = "calibration"\ndata = "table3"\n'))
    with pytest.raises(ValueError, match="jaxcable sweep"):
        load_calibration_study(write(tmp_path, SMALL_SWEEP))


def test_a_sweep_where_every_configuration_fails_says_why_without_warnings(tmp_path, cli):
    """Mass damping 1e6 1/s overdamps every mode at every tension (the program of SMALL_SWEEP, other
    values): exit 1, each tension's reason in the CSV, JSON and summary, None where no range exists, a
    figure that says so, and no numpy or matplotlib warning."""
    import warnings

    study = write(tmp_path, SMALL_SWEEP.replace("gravity_m_s2 = 9.81", "mass_damping_1_s = 1e6"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code, out, err = cli("sweep", study, "--out", tmp_path, "--json")
    assert code == 1, err
    summary = json.loads(out)
    assert summary["failed"] == 9 and summary["min_mac"] is None
    assert all(low is None and high is None for low, high in summary["frequency_range_hz"].values())
    assert len(summary["failures"]) == 5 and all("overdamped" in f["reason"] for f in summary["failures"])
    document = json.loads((tmp_path / "small.json").read_text())
    assert all(r.startswith("modes 1, 2, 3: overdamped") for r in document["results"]["reason"])
    assert (tmp_path / "small.png").stat().st_size > 10_000 and "reason" in (tmp_path / "small.csv").read_text()


def test_the_progress_bar_estimates_the_time_left():
    """From the first chunk (compilation included) until a second has run, then from the later chunks."""
    import io

    from jaxcable.analyses.sweeps import progress_bar

    now = [0.0]
    stream = io.StringIO()
    show = progress_bar("study", stream, clock=lambda: now[0])
    show(0, 100)
    now[0] = 10.0
    show(10, 100)  # the first chunk took 10 s: 90 left at 1 per second
    now[0] = 11.0
    show(20, 100)  # later chunks run at 10 per second: 80 left, 8 s
    now[0] = 12.0
    show(100, 100)
    frames = stream.getvalue().split("\r")[1:]
    assert frames[0].endswith(" 0/100 0 s")  # started: no estimate yet
    assert frames[1].endswith("10/100 10 s, 1/s, ~90 s left") and frames[2].endswith("20/100 11 s, 10/s, ~8 s left")
    assert frames[3].endswith("100/100 12 s, 8.33/s\n")  # the whole run's throughput


@pytest.mark.slow
def test_a_3d_convergence_study_file_writes_both_families(tmp_path):
    """``model = "3d"`` in a convergence study: the CSV gains the out-of-plane columns, the JSON its
    ``out_of_plane`` limits and orders (order 2, the first mode below the sag-raised in-plane one), the
    Zarr store its variables, and they equal `convergence_study` called directly."""
    import xarray

    from jaxcable.analyses.convergence import convergence_study

    path = tmp_path / "conv3d.toml"
    path.write_text('study = "convergence"\nname = "c"\ndataset = true\n[convergence]\nsegment_counts = [6, 12, 24]\n'
                    'modes = 2\nsensitivities = false\nmodel = "3d"\n', encoding="utf-8")
    out = run_study(load_study(path), tmp_path)
    lateral = out["out_of_plane"]
    assert out["model"] == "3d" and out["failed"] == 0
    np.testing.assert_allclose(lateral["observed_order"], 2.0, atol=0.1)
    assert lateral["extrapolated_hz"][0] < out["extrapolated_hz"][0]
    direct = convergence_study(jc.Cable(), 350.0, [6, 12, 24], 2, sensitivities=False,
                               chain=jc.SpatialChain()).out_of_plane
    np.testing.assert_allclose(lateral["extrapolated_hz"], direct.extrapolated_hz, rtol=1e-12)
    header = (tmp_path / "c.csv").read_text().splitlines()[0].split(",")
    assert header[-5:] == ["oop_ok", "oop_mode1_hz", "oop_mode1_rel_error", "oop_mode2_hz", "oop_mode2_rel_error"]
    ds = xarray.open_zarr(tmp_path / "c.zarr")
    np.testing.assert_allclose(ds["out_of_plane_frequency_hz"].values, direct.frequency_hz, rtol=1e-12)
