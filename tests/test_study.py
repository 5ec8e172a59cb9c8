"""Study files and ``jaxcable sweep``: validation naming the key, outputs written atomically, JSON."""

import json
from pathlib import Path

import numpy as np
import pytest

from jaxcable.cli import main
from jaxcable.io.study import load_study, run_study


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
    for name in ("tension_sweep", "convergence"):
        study = load_study(Path(__file__).resolve().parents[1] / "sweeps" / f"{name}.toml")
        assert study["study"] == name


def test_each_command_points_to_the_other_for_the_wrong_study_kind(tmp_path):
    from jaxcable.io.calibration_report import load_calibration_study

    with pytest.raises(ValueError, match="jaxcable calibrate"):
        load_study(write(tmp_path, 'study = "calibration"\ndata = "table3"\n'))
    with pytest.raises(ValueError, match="jaxcable sweep"):
        load_calibration_study(write(tmp_path, SMALL_SWEEP))
