"""Study files, once: the TOML reader, the key and type checks, the writer of a study's outputs, and the
registry of study kinds.

A study file is TOML with ``study = KIND``.  Each kind is registered in `STUDY_KINDS` (here, and only
here) with the command that runs it and the module that loads and runs it::

    study = "tension_sweep" | "convergence"   ->  jaxcable sweep      (jaxcable/io/study.py)
    study = "calibration"                     ->  jaxcable calibrate  (jaxcable/io/calibration_report.py)
    study = "monte_carlo"                     ->  jaxcable sweep      (jaxcable/io/montecarlo_study.py)

A kind's module provides ``load_<kind>(raw, path) -> dict`` (validated, normalised study) and
``run_<kind>(study, out_dir, progress) -> dict`` (the summary its command prints).  Every error is one
line naming the key and its value; outputs are written all at once (`files.write_atomically`).
"""

from __future__ import annotations

import importlib
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..runtime.inputs import read_text
from .cablefile import study_cable
from .files import check_writable, write_atomically
from .tables import Table, check_name

__all__ = ["StudyKind", "STUDY_KINDS", "read_study", "load_study", "run_study", "write_outputs", "output_paths",
           "check_outputs", "study_header"]


@dataclass(frozen=True)
class StudyKind:
    """A kind of study: the CLI command that runs it and the module holding ``load_<kind>`` / ``run_<kind>``."""

    command: str
    module: str

    def functions(self, kind: str):
        module = importlib.import_module(self.module)
        return getattr(module, f"load_{kind}"), getattr(module, f"run_{kind}")


STUDY_KINDS: dict[str, StudyKind] = {
    "tension_sweep": StudyKind("sweep", "jaxcable.io.study"),
    "convergence": StudyKind("sweep", "jaxcable.io.study"),
    "calibration": StudyKind("calibrate", "jaxcable.io.calibration_report"),
    "monte_carlo": StudyKind("sweep", "jaxcable.io.montecarlo_study"),
}


def read_study(path: str | Path) -> dict:
    """The TOML table of a study file; ValueError naming the file when it cannot be read or parsed."""
    path = Path(path)
    text = read_text(path, "study")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"study={str(path)!r} is not valid TOML: {err}") from None


def load_study(path: str | Path | None, command: str, default_kind: str | None = None) -> dict:
    """Read, check and normalise the study file at ``path`` for ``command`` (``"sweep"`` or
    ``"calibrate"``); ``path=None`` gives the defaults of ``default_kind``.  A kind that another command
    runs is an error that names that command."""
    raw = {} if path is None else read_study(path)
    kind = raw.get("study", default_kind)
    mine = sorted(k for k, v in STUDY_KINDS.items() if v.command == command)
    if kind not in STUDY_KINDS:
        raise ValueError(f"study={kind!r} is invalid: use {' or '.join(repr(k) for k in mine)}")
    if STUDY_KINDS[kind].command != command:
        raise ValueError(f"study={kind!r} is invalid here: run it with 'jaxcable {STUDY_KINDS[kind].command}' "
                         f"(jaxcable {command} runs {', '.join(mine)})")
    load, _ = STUDY_KINDS[kind].functions(kind)
    study = load(raw, None if path is None else Path(path))
    study["study"] = kind
    return study


def run_study(study: dict, out_dir: str | Path | None, progress=None) -> dict:
    """Run a study loaded by `load_study`; returns its command's summary."""
    _, run = STUDY_KINDS[study["study"]].functions(study["study"])
    return run(study, out_dir, progress)


def study_header(raw: dict, path: Path, kind: str, known) -> tuple[Table, dict]:
    """What every study kind reads first: the top-level `Table` (keys ``known``), the cable
    (``cable_file`` and ``[cable]``, `cablefile.study_cable`) and the ``name``; returns ``(top, study)``
    with ``study = {"study", "name", "cable_file", "top", "study_file"}`` (the table as read, recorded with
    the results)."""
    top = Table(raw, "", known)
    cable_file, _ = study_cable(top, path)
    name = check_name(raw.get("name"), path.stem)
    return top, {"study": kind, "name": name, "cable_file": cable_file, "top": top, "study_file": dict(raw)}


def check_outputs(out_dir: str | Path, name: str, extensions) -> dict:
    """Before any computation: ``{EXT: "OUT_DIR/NAME.EXT"}``, each checked writable
    (`files.check_writable`); ValueError naming ``out`` when the folder does not exist or refuses files."""
    if not Path(out_dir).is_dir():
        raise ValueError(f"out={str(out_dir)!r} is invalid: the folder does not exist")
    paths = output_paths(out_dir, name, extensions)
    for ext, path in paths.items():
        check_writable(path, "out", folder_output=ext == "zarr")  # a Zarr store is a folder
    return paths


def output_paths(out_dir: str | Path, name: str, extensions) -> dict:
    """``{EXT: "OUT_DIR/NAME.EXT"}``: where a study's outputs go."""
    return {ext: f"{Path(out_dir) / name}.{ext}" for ext in extensions}


def write_outputs(out_dir: str | Path, name: str, contents: dict) -> dict:
    """Write ``NAME.EXT`` for each ``{EXT: text or bytes}`` into ``out_dir``, all or none; returns
    ``{EXT: path}``."""
    paths = output_paths(out_dir, name, contents)
    write_atomically({paths[ext]: content for ext, content in contents.items()})
    return paths
