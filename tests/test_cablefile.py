"""Cable files: exact round trips, the named cables, overrides, one-line errors, and that the shipped
`paper` cable is the calibration it says it is."""

import json

import numpy as np
import pytest

import jaxcable as jc
from jaxcable.io.cablefile import (
    NAMED_CABLES,
    CableFile,
    cable_file_text,
    cable_record,
    read_cable_file,
    with_overrides,
)


def test_a_written_cable_file_reads_back_exactly(tmp_path):
    cable = jc.Cable(axial_stiffness_n=4.4458840153726493e5, mass_damping_1_s=0.1 + 0.2, span_m=30.0)
    original = CableFile("mine", cable, jc.LoadCell(1.0213655580007643, -0.75), "a test cable",
                         {"data": "x.csv", "free": ["axial_stiffness_n"], "loss": 1e-3, "iterations": 7})
    path = tmp_path / "mine.cable.toml"
    path.write_text(cable_file_text(original), encoding="utf-8")
    back = read_cable_file(path)
    assert back.name == "mine" and back.description == "a test cable"
    assert cable_record(back)["cable"] == cable_record(original)["cable"]  # every field, to the bit
    assert float(back.load_cell.scale) == 1.0213655580007643 and float(back.load_cell.offset_n) == -0.75
    assert back.provenance == original.provenance
    assert back.cable_tension_n(100.0) == pytest.approx(1.0213655580007643 * 100 - 0.75, rel=1e-15)


def test_named_cables_and_overrides():
    assert set(NAMED_CABLES) == {"nominal", "paper"}
    nominal = read_cable_file("nominal")
    assert cable_record(nominal)["cable"] == cable_record(CableFile("x", jc.Cable()))["cable"]
    assert float(nominal.load_cell.scale) == 1.0
    changed = with_overrides(nominal, axial_stiffness_n=1e6, bending_stiffness_n_m2=None)
    assert float(changed.cable.axial_stiffness_n) == 1e6
    assert float(changed.cable.bending_stiffness_n_m2) == float(nominal.cable.bending_stiffness_n_m2)
    assert changed.provenance["overridden"] == ["axial_stiffness_n"]
    json.dumps(cable_record(read_cable_file("paper")))  # the echo is plain JSON


@pytest.mark.parametrize("text, message", [
    ('format = "other/9"', "format='other/9' is invalid"),
    ("[cable]\ncolour = 1.0", "cable.colour is an unknown key"),
    ('[cable]\nspan_m = "abc"', "cable.span_m='abc' is invalid"),
    ("[cable]\nspan_m = -1.0", "span_m=-1.0 is invalid"),
    ("[load_cell]\nscale = 0.0", "load_cell.scale=0.0 is invalid"),
    ("[provenance]\nwho = 1", "provenance.who is an unknown key"),
    ("span_m = ", "is not valid TOML"),
])
def test_bad_cable_files_are_one_line_naming_the_key(tmp_path, text, message):
    path = tmp_path / "bad.cable.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match=None) as err:
        read_cable_file(path)
    assert message in str(err.value) and "\n" not in str(err.value)
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(ValueError, match="must be UTF-8"):
        read_cable_file(path)
    with pytest.raises(ValueError, match="no such file .*named cable: nominal, paper"):
        read_cable_file(tmp_path / "missing.toml")


@pytest.mark.slow  # the Table 3 prediction at n = 30 (~20 s of compiling on a 2-core machine)
def test_the_paper_cable_is_the_calibration_it_records():
    """The shipped `paper` cable predicts Table 3 as its provenance says (sweeps/make_paper_cable.py):
    the same count of the 15 fitted modes within 3 % in frequency and within x1.5 in damping."""
    paper = read_cable_file("paper")
    data = jc.table3()
    assert paper.provenance["data"] == data.source and float(paper.load_cell.offset_n) == 0.0
    fit = jc.predict(paper.cable, data, 30, float(paper.load_cell.scale), float(paper.load_cell.offset_n))
    fitted = ~np.isclose(data.tension_n, 91.4)  # the study holds 91.4 N out
    f_err = np.abs(fit["model_hz"] / data.measured_hz - 1)[fitted]
    ratio = np.maximum(fit["model_damping_ratio"] / data.measured_damping_ratio,
                       data.measured_damping_ratio / fit["model_damping_ratio"])[fitted]
    assert int(np.sum(f_err <= 0.03)) == paper.provenance["frequency_within_3pct"]
    assert int(np.sum(ratio <= 1.5)) == paper.provenance["damping_within_factor_1_5"]


def test_modes_takes_a_cable_file_and_single_fields_override_it(tmp_path, cli):
    path = tmp_path / "stiff.cable.toml"
    path.write_text(cable_file_text(CableFile("stiff", jc.Cable(axial_stiffness_n=1e6), jc.LoadCell(0.5, 10.0))))
    code, out, err = cli("modes", "--cable", path, "--tension", "200", "--segments", "8", "--count", "2", "--json")
    assert code == 0, err
    out = json.loads(out)
    assert out["cable"]["name"] == "stiff" and out["cable"]["cable"]["axial_stiffness_n"] == 1e6
    assert out["results"][0]["cable_tension_n"] == 110.0
    direct = jc.solve_modes(jc.Cable(axial_stiffness_n=1e6), 110.0, 8, 2)
    np.testing.assert_allclose([m["frequency_hz"] for m in out["results"][0]["modes"]], direct.modes.frequency_hz,
                               rtol=1e-12)
    code, out, _ = cli("modes", "--cable", path, "--ea", "2e6", "--tension", "200", "--segments", "8", "--count",
                       "2", "--json")
    out = json.loads(out)
    assert out["cable"]["cable"]["axial_stiffness_n"] == 2e6 and out["cable"]["provenance"]["overridden"] == [
        "axial_stiffness_n"]
