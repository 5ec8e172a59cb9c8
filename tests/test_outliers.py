"""The calibration's outlier test on the paper's Table 3, through the CLI: the 91.4 N set is found, named
and predicted while the rest is fitted; with that set held out by hand, consistent data are left alone.
(The test itself, leave-one-set-out refits, is `jaxcable.analyses.outliers`.)"""

import json

import numpy as np
import pytest

from jaxcable.io.cablefile import read_cable_file


@pytest.mark.slow
def test_the_default_calibration_names_the_outlying_set_and_fits_the_rest(tmp_path, cli):
    """`jaxcable calibrate` on all 18 Table 3 modes (here at n = 12, one start): the leave-one-set-out test
    names the 91.4 N set as the outlier, and the rest fits as the hand-made study does: at least 13 of 18
    frequencies within 3 % and 12 of 18 damping ratios within x1.5 (the issue's target)."""
    study = tmp_path / "default.toml"
    study.write_text("segment_count = 12\nstarts = 1\n", encoding="utf-8")
    code, out, err = cli("calibrate", study, "--json", "--out", tmp_path)
    assert code == 0, err[-2000:]
    out = json.loads(out)
    assert [o["tension_n"] for o in out["outliers"]] == [91.4]
    assert any("91.4 N set (2.37, 4.52, 6.88 Hz) is an outlier" in w for w in out["warnings"])
    assert all(m["outlier"] == (m["tension_n"] == 91.4) for m in out["modes"])
    counts = out["agreement"]["all"]
    assert counts["frequency_within_3pct"] >= 13 and counts["damping_within_x1.5"] >= 12, counts
    errors = np.array([abs(m["model_hz"] / m["measured_hz"] - 1) for m in out["modes"]])
    outlier = np.array([m["outlier"] for m in out["modes"]])
    assert np.all(errors[~outlier] < 0.10) and errors[outlier][0] > 0.10  # 91.4 N shows no sag raise
    # the four files, and the calibrated cable exactly as fitted
    assert sorted(p.name for p in tmp_path.iterdir()) == ["default.cable.toml", "default.csv", "default.json",
                                                           "default.png", "default.toml"]
    written = read_cable_file(tmp_path / "default.cable.toml")
    for name, parameter in out["parameters"].items():
        value = written.load_cell.scale if name == "tension_scale" else getattr(written.cable, name)
        assert float(value) == parameter["value"], name
    assert written.provenance["free"] == list(out["parameters"]) and written.provenance["loss"] == out["loss"]
    assert out["cable"]["cable"]["axial_stiffness_n"] == out["parameters"]["axial_stiffness_n"]["value"]


@pytest.mark.slow
def test_with_the_outlier_held_out_by_hand_the_rest_is_left_alone(tmp_path, cli):
    """Consistent data are left alone: with 91.4 N held out by hand (n = 12, one start), the leave-one-set-out
    test finds nothing in the other five sets, and the fit is the default calibration's to 1e-9."""
    losses = {}
    for name, extra in (("default", ""), ("held", "holdout_n = [91.4]\n")):
        study = tmp_path / f"{name}.toml"
        study.write_text(f"segment_count = 12\nstarts = 1\n{extra}", encoding="utf-8")
        code, out, err = cli("calibrate", study, "--json", "--out", tmp_path)
        assert code == 0, err[-2000:]
        losses[name] = json.loads(out)
    assert losses["held"]["outliers"] == []
    assert losses["held"]["loss"] == pytest.approx(losses["default"]["loss"], rel=1e-9)
