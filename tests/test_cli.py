"""The ``jaxcable`` command: JSON schema, tables, one-line errors with exit code 2, figures."""

import json
import os

import numpy as np
import pytest
from conftest import run_cli_subprocess

from jaxcable import SUPPORT_FIELDS, Cable
from jaxcable.analyses.theory import beam_string_frequencies_hz
from jaxcable.cli import main


def test_modes_json_schema_and_values(capsys, tmp_path):
    """The default cable is the shipped Table 3 calibration: the JSON echoes it whole, solves at the
    calibrated cable tension (scale x reading), numbers the modes with integers and, with --shapes, gives
    the shapes at the joints from support to support (zero at the pins)."""
    plot = tmp_path / "modes.png"
    code = main(["modes", "--tension", "350", "--tension", "91.4", "--segments", "20", "--count", "3",
                 "--json", "--shapes", "--plot", str(plot)])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["segments"] == 20 and out["gravity"] is True and out["failed"] == 0 and out["warnings"] == []
    record = out["cable"]
    stated = set(Cable.__dataclass_fields__) - set(SUPPORT_FIELDS)  # rigid supports are left unstated
    assert record["name"] == "paper" and set(record["cable"]) == stated
    scale = record["load_cell"]["scale"]
    assert 0.9 < scale < 1.1 and record["provenance"]["data"] == "table3 (paper, Table 3)"
    assert [r["tension_n"] for r in out["results"]] == [350.0, 91.4]
    for res in out["results"]:
        assert res["cable_tension_n"] == pytest.approx(scale * res["tension_n"] + record["load_cell"]["offset_n"])
        assert set(res) >= {"tension_n", "stretch_m", "sag_m", "modes", "shapes", "converged"}
        freqs = [m["frequency_hz"] for m in res["modes"]]
        assert len(freqs) == 3 and freqs == sorted(freqs)
        assert [m["mode"] for m in res["modes"]] == [1, 2, 3]
        assert {m["kind"] for m in res["modes"]} <= {"symmetric", "antisymmetric"}
        shapes = np.asarray(res["shapes"]["normal_displacement"])
        x = np.asarray(res["shapes"]["x_m"])
        assert shapes.shape == (3, 21) and x[0] == pytest.approx(0.0, abs=1e-4)  # the pin, where its springs hold it
        assert x[-1] == pytest.approx(3.6 + res["stretch_m"], abs=1e-4)
        assert np.abs(shapes[:, [0, -1]]).max() < 1e-3 and np.abs(shapes).max() == pytest.approx(1.0)
        assert max(res["shapes"]["y_m"]) <= 1e-12 and min(res["shapes"]["y_m"]) == pytest.approx(-res["sag_m"],
                                                                                                  rel=0.02)
    assert plot.stat().st_size > 10_000


@pytest.mark.slow  # a 3-D program (~35 s of compiling on a 2-core machine)
def test_modes_3d_json_reports_every_family_as_the_api_computes_it(cli):
    """``modes --model 3d``: each result holds the in-plane modes as the planar model gives them, and the
    out-of-plane and torsional families with their kinds, equal to `solve_spatial_modes` (the program the
    option test compiles: n = 8, 2 modes, 2 torsional); ``--torsion-count`` without ``--model 3d`` is refused
    in one line, exit 2."""
    import jaxcable as jc

    code, out, err = cli("modes", "--tension", "200", "--segments", "8", "--count", "2", "--model", "3d", "--json")
    assert code == 0, err
    out = json.loads(out)
    res = out["results"][0]
    assert out["model"] == "3d" and {m["family"] for m in res["modes"]} == {"in_plane"}
    cable_file = jc.read_cable_file("paper")
    api = jc.solve_spatial_modes(cable_file.cable, res["cable_tension_n"], 8, count=2, torsion_count=2)
    for key, family, name in (("modes", api.in_plane, "in_plane"), ("out_of_plane_modes", api.out_of_plane,
                                                                      "out_of_plane"),
                              ("torsional_modes", api.torsional, "torsional")):
        assert [m["family"] for m in res[key]] == [name] * 2
        np.testing.assert_allclose([m["frequency_hz"] for m in res[key]], family.frequency_hz, rtol=1e-12)
    assert {m["kind"] for m in res["out_of_plane_modes"]} <= {"out_of_plane_symmetric", "out_of_plane_antisymmetric"}
    assert {m["kind"] for m in res["torsional_modes"]} == {"torsional"}
    code, _, err = cli("modes", "--torsion-count", "3")
    assert code == 2 and err.count("\n") == 1 and "--torsion-count=3 is invalid: it needs --model 3d" in err


@pytest.mark.slow
def test_no_gravity_table_matches_beam_string(capsys):
    assert main(["modes", "--cable", "nominal", "--tension", "350", "--segments", "40", "--no-gravity", "--count",
                 "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    freqs = [m["frequency_hz"] for m in out["results"][0]["modes"]]
    np.testing.assert_allclose(freqs, beam_string_frequencies_hz(350.0, 3.6, 9537 * 2.78e-5, 1.546 / 3, 2), rtol=2e-3)
    assert main(["modes", "--tension", "350", "--segments", "10", "--count", "2"]) == 0
    text = capsys.readouterr().out
    assert "antisymmetric" in text and "cable 'paper'" in text and "load cell" in text


def test_a_failing_tension_is_reported_per_result_and_the_others_are_kept(cli):
    """4.7 N (load cell) sags the cable by more than a metre: a warning names the support's move; 5 N does
    not converge: that result says so and why, the others are printed, the exit code is 1."""
    code, out, err = cli("modes", "--tension", "350", "--tension", "4.7", "--tension", "5", "--segments", "30",
                         "--count", "2", "--json")
    assert code == 1
    out = json.loads(out)
    converged = [r["converged"] for r in out["results"]]
    assert converged == [True, True, False] and out["failed"] == 1
    assert "did not converge" in out["results"][2]["reason"] and "modes" not in out["results"][2]
    assert "nearly slack" in out["results"][2]["reason"]  # 5 N is 1.09 times the least reachable tension
    assert len(out["results"][0]["modes"]) == 2
    assert len(out["warnings"]) == 1 and "--tension=4.7 N" in out["warnings"][0] and "inward" in out["warnings"][0]
    assert "jaxcable: warning:" in err


def test_a_reading_and_a_cable_tension_are_named_apart(cli):
    """Issue 44: ``--tension`` is the load cell's reading, ``--cable-tension`` what the cable carries; the
    JSON names both, and the Python API's ``tension_n`` (a cable tension) gives the CLI's numbers when the
    reading goes through the cable file's load cell."""
    import jaxcable as jc

    code, out, _ = cli("modes", "--tension", "350", "--segments", "30", "--count", "2", "--json")
    assert code == 0
    by_reading = json.loads(out)["results"][0]
    paper = jc.read_cable_file("paper")
    tension = float(paper.cable_tension_n(350.0))
    assert by_reading["load_cell_reading_n"] == 350.0 and by_reading["cable_tension_n"] == pytest.approx(tension, 1e-15)
    code, out, _ = cli("modes", "--cable-tension", repr(tension), "--segments", "30", "--count", "2", "--json")
    by_tension = json.loads(out)["results"][0]
    assert code == 0 and by_tension["load_cell_reading_n"] == pytest.approx(350.0, rel=1e-14)
    api = jc.solve_modes(paper.cable, tension, 30, 2).modes.frequency_hz
    for result in (by_reading, by_tension):
        np.testing.assert_allclose([m["frequency_hz"] for m in result["modes"]], api, rtol=1e-12)
    assert float(paper.load_cell_reading_n(tension)) == pytest.approx(350.0, rel=1e-15)


def test_a_support_option_and_the_planar_models_warning(cli):
    """``--support right.z=2e4`` sets the cable's lateral support spring; the planar model cannot feel it,
    says so on stderr, and gives the rigid support's in-plane modes exactly."""
    code, out, err = cli("modes", "--support", "right.z=2e4", "--segments", "30", "--count", "2", "--json")
    assert code == 0
    assert "the planar model ignores right_support_z_stiffness_n_m" in err
    assert json.loads(out)["cable"]["cable"]["right_support_z_stiffness_n_m"] == 2e4
    code, rigid, err = cli("modes", "--segments", "30", "--count", "2", "--json")
    assert code == 0 and "ignores" not in err
    assert ([m["frequency_hz"] for m in json.loads(out)["results"][0]["modes"]]
            == [m["frequency_hz"] for m in json.loads(rigid)["results"][0]["modes"]])


@pytest.mark.parametrize(
    "args, message",
    [
        (["--tension", "-5"], "--tension=-5.0 is invalid"),
        (["--tension", "350", "--tension", "3"], "--tension=3.0 (cable tension 3.06"),
        (["--cable", "no/such.toml"], "--cable='no/such.toml' is invalid: no such file"),
        (["--segments", "1"], "--segments=1 is invalid"),
        (["--ea", "nan"], "--ea=nan is invalid"),
        (["--ei", "-1"], "--ei=-1.0 is invalid"),
        (["--axial-damping", "-2"], "--axial-damping=-2.0 is invalid"),
        (["--count", "50"], "--count=50 is invalid"),
        (["--tension", "abc"], "invalid float value: 'abc'"),
    ],
)
def test_bad_input_is_one_line_exit_2_without_traceback(args, message, tmp_path, cli):
    plot = tmp_path / "never.png"
    code, out, err = cli("modes", *args, "--plot", str(plot))
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert out == ""
    assert not plot.exists() and os.listdir(tmp_path) == []


@pytest.mark.slow
def test_simulate_json_csv_and_plot(capsys, tmp_path):
    """``simulate --json``: one object with time_s and per-sensor channels whose midspan displacement
    equals the library call's; the CSV has the same numbers; the figure is written."""
    csv_path, plot = tmp_path / "sim.csv", tmp_path / "sim.png"
    code = main(["simulate", "--cable", "nominal", "--tension", "350", "--segments", "30", "--hammer-segment", "7",
                 "--duration", "0.5",
                 "--linear", "--mass-damping", "0.47", "--json", "--csv", str(csv_path), "--plot", str(plot)])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["time_s"]) == 501 and out["time_s"][1] == pytest.approx(1e-3)
    assert [round(s["from_right_m"], 9) for s in out["sensors"]] == [1.8, 0.3]
    assert out["excitation"]["kind"] == "hammer" and out["excitation"]["segment"] == 7
    import jaxcable as jc

    cable = jc.Cable(mass_damping_1_s=0.47)
    ref = jc.time_response(cable, 350.0, jc.hammer(cable, 30, segment=7), 30, jc.Rig(duration_s=0.5),
                           solver=jc.LinearResponse())
    assert np.allclose(out["sensors"][0]["acceleration_m_s2"], ref.acceleration_m_s2[:, 0], rtol=1e-9, atol=1e-12)
    table = np.loadtxt(csv_path, delimiter=",", skiprows=1)
    assert table.shape == (501, 9)
    assert np.allclose(table[:, 3], out["sensors"][0]["displacement_m"], rtol=1e-8, atol=1e-15)
    assert plot.stat().st_size > 10_000


@pytest.mark.slow
def test_modaltest_json_identifies_the_model_modes(tmp_path):
    """``modaltest --json`` (nonlinear, 1 N hit), end to end in a fresh process: every model mode in 1-25 Hz
    is identified within 0.5 % in frequency and 10 % in damping ratio; the stabilisation diagram is written."""
    plot = tmp_path / "stab.png"
    code, out, err = run_cli_subprocess("modaltest", "--cable", "nominal", "--tension", "350", "--bending-damping",
                                        "2.8e-3", "--mass-damping", "0.47", "--json", "--plot", plot)
    assert code == 0, err
    out = json.loads(out)
    assert len(out["model"]) == 4
    for mode in out["model"]:
        assert abs(mode["frequency_error"]) < 0.005 and abs(mode["damping_error"]) < 0.10, mode
    assert out["stabilisation"]["poles"] and plot.stat().st_size > 10_000


@pytest.mark.parametrize(
    "args, message",
    [
        (["simulate", "--hammer-segment", "31"], "segment=31 is invalid"),
        (["simulate", "--release-mass", "0"], "--release-mass=0.0 is invalid"),
        (["simulate", "--duration", "-1"], "--duration=-1.0 is invalid"),
        (["simulate", "--sample-rate", "0"], "--sample-rate=0.0 is invalid"),
        (["simulate", "--sensor", "9"], "--sensor=9.0 is invalid"),
        (["simulate", "--hammer-position", "-0.5"], "--hammer-position=-0.5 is invalid"),
        (["simulate", "--tension", "2"], "--tension=2.0 (cable tension 2.04"),
        (["modaltest", "--cable", "nominal"], "the cable is undamped (every damping field is 0)"),
        (["modaltest", "--sample-rate", "200"], "--pulse-duration=0.003 s is invalid at sample_rate=200 Hz"),
        (["simulate", "--integrator", "rk4"], "argument --integrator: invalid choice: 'rk4'"),
        (["modaltest", "--band", "30", "10"], "--band=(30.0, 10.0) is invalid"),
    ],
)
def test_experiment_bad_input_is_one_line_exit_2(args, message, tmp_path, cli):
    plot, csv_path = tmp_path / "never.png", tmp_path / "never.csv"
    extra = ["--csv", str(csv_path)] if args[0] == "simulate" else []
    code, out, err = cli(*args, "--plot", str(plot), *extra)
    assert code == 2, err
    assert message in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert out == "" and os.listdir(tmp_path) == []


def test_bad_input_end_to_end_in_a_fresh_process(tmp_path):
    """The installed entry point itself: a bad value is one stderr line, exit 2, no traceback, no file."""
    plot = tmp_path / "never.png"
    code, out, err = run_cli_subprocess("modes", "--tension", "-5", "--plot", plot)
    assert code == 2 and out == ""
    assert err.strip().splitlines() == [
        "jaxcable: error: --tension=-5.0 is invalid: it must be a positive number of newtons"]
    assert os.listdir(tmp_path) == []


def test_a_closed_pipe_ends_quietly(monkeypatch, capsys):
    """``jaxcable modes --json | head -c 10``: the reader goes away; exit 141 (SIGPIPE's), no traceback."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    with os.fdopen(write_end, "w") as closed:
        monkeypatch.setattr("sys.stdout", closed)
        code = main(["modes", "--tension", "350", "--segments", "6", "--count", "2", "--json"])
        monkeypatch.undo()
    assert code == 141
    assert capsys.readouterr().err == ""


def test_version_is_the_installed_distribution(cli):
    from importlib.metadata import version

    code, out, _ = cli("--version")
    assert code == 0 and out.strip() == f"jaxcable {version('jaxcable')}"


@pytest.mark.slow  # a record program each (~25 s of compiling on a 2-core machine)
@pytest.mark.parametrize("segments, duration", [(8, "0.1"), (30, "0.5")])
def test_the_default_hammer_sits_at_the_papers_arclength_for_every_n(segments, duration, cli):
    code, out, err = cli("simulate", "--tension", "300", "--segments", segments, "--duration", duration, "--linear",
                         "--json")
    assert code == 0, err
    excitation = json.loads(out)["excitation"]
    assert excitation["position_m"] == pytest.approx(0.78, abs=1e-12) and excitation["segment"] is None
