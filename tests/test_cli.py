"""The ``jaxcable`` command: JSON schema, tables, one-line errors with exit code 2, figures."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from jaxcable.cli import main
from jaxcable.theory import beam_string_frequencies_hz


def run_cli(*args):
    proc = subprocess.run(
        [sys.executable, "-m", "jaxcable.cli", *args], capture_output=True, text=True, timeout=300
    )
    return proc.returncode, proc.stdout, proc.stderr


def test_modes_json_schema_and_values(capsys, tmp_path):
    plot = tmp_path / "modes.png"
    code = main(["modes", "--tension", "350", "--tension", "91.4", "--segments", "20", "--count", "3",
                 "--json", "--plot", str(plot)])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["segments"] == 20 and out["gravity"] is True
    assert [r["tension_n"] for r in out["results"]] == [350.0, 91.4]
    for res in out["results"]:
        assert set(res) >= {"tension_n", "stretch_m", "sag_m", "modes"}
        freqs = [m["frequency_hz"] for m in res["modes"]]
        assert len(freqs) == 3 and freqs == sorted(freqs)
        assert {m["kind"] for m in res["modes"]} <= {"symmetric", "antisymmetric"}
    assert plot.stat().st_size > 10_000


def test_no_gravity_table_matches_beam_string(capsys):
    assert main(["modes", "--tension", "350", "--segments", "40", "--no-gravity", "--count", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    freqs = [m["frequency_hz"] for m in out["results"][0]["modes"]]
    np.testing.assert_allclose(freqs, beam_string_frequencies_hz(350.0, 3.6, 9537 * 2.78e-5, 1.546 / 3, 2), rtol=2e-3)
    assert main(["modes", "--tension", "350", "--segments", "10", "--count", "2"]) == 0
    assert "antisymmetric" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--tension", "-5"], "tension_n=-5.0 is invalid"),
        (["--tension", "3"], "tension_n=3.0 cannot be reached"),
        (["--segments", "1"], "segment_count=1 is invalid"),
        (["--ea", "nan"], "--ea=nan is invalid"),
        (["--ei", "-1"], "--ei=-1.0 is invalid"),
        (["--axial-damping", "-2"], "axial_damping_n_s=-2.0 is invalid"),
        (["--count", "50"], "count=50 is invalid"),
        (["--tension", "abc"], "invalid float value: 'abc'"),
    ],
)
def test_bad_input_is_one_line_exit_2_without_traceback(args, message, tmp_path):
    plot = tmp_path / "never.png"
    code, out, err = run_cli("modes", *args, "--plot", str(plot))
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert out == ""
    assert not plot.exists() and os.listdir(tmp_path) == []
