"""Every figure the commands write, inspected before it is rendered: each axes that holds data has axis
labels, those of physical quantities with a unit in brackets; legend entries are unique and none names an
empty series; figures state their parameters (title)."""

import json
import re

import numpy as np
import pytest

import jaxcable as jc
from jaxcable.io import plot
from jaxcable.io.kinds import load_sweep_study as load_study, run_study

_UNITLESS = ("model order", "normal displacement", "damping ratio", "|f_n - f_inf| / f_inf", "segments n",
             "relative error")


@pytest.fixture
def figures(monkeypatch):
    """The matplotlib figures the code under test renders (checked, then rendered as usual)."""
    seen = []
    render = plot.figure_bytes

    def capture(fig):
        seen.append(_describe(fig))
        return render(fig)

    monkeypatch.setattr(plot, "figure_bytes", capture)
    return seen


def _describe(fig) -> dict:
    axes = []
    for ax in fig.axes:
        lines = [ln for ln in ax.get_lines() if ln.get_label() and not ln.get_label().startswith("_")]
        legend = ax.get_legend()
        axes.append({"xlabel": ax.get_xlabel(), "ylabel": ax.get_ylabel(), "title": ax.get_title(),
                     "has_data": any(np.size(ln.get_xdata()) for ln in ax.get_lines()),
                     "legend": [t.get_text() for t in legend.get_texts()] if legend else [],
                     "series": {ln.get_label(): int(np.sum(np.isfinite(np.asarray(ln.get_ydata(), float))))
                                for ln in lines}})
    return {"suptitle": fig._suptitle.get_text() if fig._suptitle else "", "axes": axes}


def _check(figure: dict, title_pattern: str) -> None:
    titles = " ".join([figure["suptitle"]] + [a["title"] for a in figure["axes"]])
    assert re.search(title_pattern, titles), titles
    for ax in figure["axes"]:
        if not ax["has_data"]:
            continue
        for label in (ax["xlabel"], ax["ylabel"]):
            if label:
                assert "[" in label or label.startswith(_UNITLESS), label
        assert ax["xlabel"] or ax["ylabel"]
        assert len(ax["legend"]) == len(set(ax["legend"])), ax["legend"]
        for entry in ax["legend"]:
            if entry in ax["series"]:
                assert ax["series"][entry] > 0, entry


def test_mode_figures(figures, tmp_path, cli):
    code, _, err = cli("modes", "--tension", "91.4", "--tension", "350", "--segments", "20", "--count", "3",
                       "--plot", tmp_path / "few.png")
    assert code == 0, err
    tensions = [a for t in (100, 150, 200, 250, 300, 350) for a in ("--tension", str(t))]
    code, _, err = cli("modes", *tensions, "--segments", "20", "--count", "3", "--plot", tmp_path / "many.png")
    assert code == 0, err
    few, many = figures
    assert len(few["axes"]) == 4  # two tensions: shapes and the sag profile on a twin axis
    assert len(many["axes"]) == 1 and many["axes"][0]["xlabel"] == "load-cell tension [N]"
    assert "measured" in many["axes"][0]["legend"]  # the paper cable: Table 3 on the figure
    for figure in figures:
        _check(figure, r"cable 'paper': n = 20, EA = .* N, EI = .* N m², g = 9.81")


def _three_d_result(tension):
    x = np.linspace(0.0, 3.6, 21)
    shapes = np.stack([np.sin((k + 1) * np.pi * x / 3.6) for k in range(3)])
    return {"tension_n": tension, "x_m": x, "y_m": -0.01 * np.sin(np.pi * x / 3.6), "shapes": shapes,
            "frequency_hz": np.array([5.3, 10.2, 15.4]) * tension / 350.0,
            "kind": ["symmetric", "antisymmetric", "symmetric"],
            "out_of_plane": {"x_m": x, "shapes": shapes, "frequency_hz": np.array([5.1, 10.2, 15.4]) * tension / 350,
                             "kind": ["out_of_plane_symmetric", "out_of_plane_antisymmetric",
                                      "out_of_plane_symmetric"]}}


def test_3d_mode_figures(figures, tmp_path):
    """``modes --model 3d --plot``: for a few tensions two views per tension (in-plane from the side with
    the sag, out-of-plane from above), for many frequency against tension with the out-of-plane curves."""
    plot.plot_mode_shapes([_three_d_result(t) for t in (91.4, 350.0)], str(tmp_path / "few.png"), "cable 'x'")
    plot.plot_mode_shapes([_three_d_result(t) for t in range(100, 400, 50)], str(tmp_path / "many.png"), "cable 'x'")
    few, many = figures
    titles = [a["title"] for a in few["axes"]]
    assert sum("out-of-plane modes (seen from above)" in t for t in titles) == 2
    assert sum("in-plane modes (side view)" in t for t in titles) == 2
    assert any(a["ylabel"].startswith("lateral displacement z") for a in few["axes"])
    assert "model, out-of-plane (not raised by sag)" in many["axes"][0]["legend"]
    assert "model, in-plane symmetric" in many["axes"][0]["legend"]
    for figure in figures:
        _check(figure, r"cable 'x'")


@pytest.mark.slow  # three record programs (~50 s of compiling on a 2-core machine)
def test_experiment_figures(figures, tmp_path, cli):
    base = ["--tension", "300", "--segments", "8", "--linear", "--quiet"]  # the programs of test_cli_options
    assert cli("simulate", *base, "--duration", "0.1", "--plot", tmp_path / "hit.png")[0] == 0
    assert cli("simulate", *base, "--duration", "0.1", "--release-mass", "0.1", "--plot", tmp_path / "drop.png")[0] == 0
    code, out, err = cli("modaltest", *base, "--duration", "0.5", "--json", "--plot", tmp_path / "stab.png")
    assert code == 0, err
    hit, drop, stabilisation = figures
    assert "hammer force" in hit["axes"][0]["legend"] and "hammer force" not in drop["axes"][0]["legend"]
    assert [a["ylabel"] for a in hit["axes"]] == ["force [N]", "displacement [mm]", "acceleration [m/s²]",
                                                 "acceleration amplitude [m/s²]"]
    assert "model frequencies" in hit["axes"][3]["legend"]
    for figure in figures:
        _check(figure, r"load-cell tension 300 N \(cable .* N\), cable 'paper'")
    out = json.loads(out)
    frf = out["frf"]
    assert len(frf["frequency_hz"]) == len(frf["accelerance_real_m_s2_n"]) > 10
    assert min(frf["frequency_hz"]) >= 1.0 and max(frf["frequency_hz"]) <= 25.0
    assert all(len(m["shape_at_sensors"]) == 2 and max(abs(v) for v in m["shape_at_sensors"]) == 1.0
               for m in out["identified"])


@pytest.mark.slow
def test_study_and_calibration_figures(figures, tmp_path):
    study = tmp_path / "sweep.toml"
    study.write_text('study = "tension_sweep"\ncable_file = "paper"\n[sweep]\n'
                     'tension_n = {start = 120.0, stop = 380.0, count = 9}\nsegment_count = 12\nmodes = 3\n',
                     encoding="utf-8")
    run_study(load_study(study), tmp_path)
    study = tmp_path / "convergence.toml"
    study.write_text('study = "convergence"\n[convergence]\nsegment_counts = [4, 6, 8]\nmodes = 2\n'
                     'sensitivities = false\n', encoding="utf-8")
    run_study(load_study(study), tmp_path)
    data = jc.table3()
    own = jc.ModalData([{"tension_n": t, "measured_hz": f} for t, f in zip(data.tension_n, data.measured_hz,
                                                                           strict=True)], "mine.csv")
    fit = {"model_hz": own.measured_hz * 1.01, "model_damping_ratio": np.full(len(own), np.nan),
           "holdout": own.tension_n == 91.4}
    plot.calibration_png(own, fit, own.tension_n == 91.4, "calibration 'x' to mine.csv")
    sweep_figure, convergence, calibration = figures
    _check(sweep_figure, r"cable 'paper': n = 12")
    _check(convergence, r"load-cell tension 350 N, cable 'nominal': n up to 8")
    assert sorted(sweep_figure["axes"][0]["legend"][:2]) == ["model, antisymmetric", "model, symmetric"]
    _check(calibration, r"calibration 'x' to mine.csv")
    legend = calibration["axes"][1]["legend"]
    assert "paper's simulation" not in legend and "measured" not in legend  # no damping data, no paper values
