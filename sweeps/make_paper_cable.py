"""Regenerate the named cable ``paper`` (jaxcable/data/paper.cable.toml): the calibration of the shipped
study sweeps/calibrate_table3.toml to the paper's Table 3, written as a cable file.

Run:  .venv/bin/python sweeps/make_paper_cable.py      (about a minute on 2 cores; prints the file)

It is what ``jaxcable calibrate sweeps/calibrate_table3.toml --out DIR`` writes as
``DIR/calibrate_table3.cable.toml``, renamed ``paper``.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from jaxcable.io.cablefile import cable_file_text
from jaxcable.io.calibration_report import run_calibration_fit
from jaxcable.io.kinds import load_calibration_study

ROOT = Path(__file__).resolve().parent.parent
TARGET = ROOT / "jaxcable" / "data" / "paper.cable.toml"


def main() -> None:
    study = load_calibration_study(ROOT / "sweeps" / "calibrate_table3.toml")
    *_, calibrated = run_calibration_fit(study, progress=lambda line: print(line, file=sys.stderr))
    cable_file = dataclasses.replace(
        calibrated, name="paper", source="paper",
        description="the paper's cable calibrated to its Table 3 (sweeps/calibrate_table3.toml, 91.4 N held out)")
    TARGET.write_text(cable_file_text(cable_file), encoding="utf-8")
    print(TARGET.read_text(encoding="utf-8"))


if __name__ == "__main__":
    main()
