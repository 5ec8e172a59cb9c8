"""Measured modal data: the paper's Table 3 (shipped) and users' own modal tests in the same format.

Format (CSV with ``#`` comment lines, or JSON): one record per identified mode with the keys

    tension_n               load-cell tension of the test [N]                  required
    measured_hz             identified natural frequency [Hz]                  required
    measured_damping_ratio  identified damping ratio, a fraction (not %)       optional (empty = unknown)
                            of critical in (0, 0.3): 0.3 and above can only be percent and are refused
    mode                    the mode's rank at that tension, an integer 1, 2, ...   optional
    paper_hz, paper_damping_ratio   a reference simulation to compare with     optional

JSON is either a list of such records or ``{"modes": [records]}``.
"""

from __future__ import annotations

import csv
import io
import json
from importlib import resources
from pathlib import Path

import numpy as np

from ..runtime.inputs import DATA_FILE_LIMIT, read_text

__all__ = ["ModalData", "load_modal_data", "table3"]

_REQUIRED = ("tension_n", "measured_hz")
_OPTIONAL = ("measured_damping_ratio", "mode", "paper_hz", "paper_damping_ratio")
_EXTRA = "\0extra fields"  # DictReader's key for the fields of a row beyond the header
#: Damping ratios at or above this are refused as values that can only be percent: a cable's modes are
#: damped ~1e-4 to 1e-2 of critical, Table 3's most damped 0.164 (the 91.4 N set).
MAX_DAMPING_RATIO = 0.3
#: Measured frequencies at or above this are refused: beyond any accelerometer's band (and the model's
#: highest axial modes, ~12 kHz at n = 30).
MAX_MEASURED_HZ = 1e5


class ModalData:
    """Measured modes, one entry per mode, as float64 numpy arrays of shape ``(modes,)`` (NaN = unknown).

    Attributes: tension_n [N], measured_hz [Hz], measured_damping_ratio [-], mode (rank at its tension),
    paper_hz [Hz], paper_damping_ratio [-], source (a description).
    """

    def __init__(self, records: list[dict], source: str):
        if not records:
            raise ValueError(f"data={source!r} is invalid: it holds no modes")
        for number, record in enumerate(records, start=1):
            unknown = set(record) - set(_REQUIRED) - set(_OPTIONAL)
            if unknown:
                raise ValueError(f"{sorted(unknown)[0]}={record[sorted(unknown)[0]]!r} is invalid: unknown key "
                                 f"in record {number} of {source} (known: {', '.join(_REQUIRED + _OPTIONAL)})")
            for key in _REQUIRED:
                if record.get(key) in (None, ""):
                    raise ValueError(f"{key}=None is invalid: missing in record {number} of {source}")
        self.source = source

        def column(key):
            values = []
            for number, record in enumerate(records, start=1):
                raw = record.get(key, "")
                try:
                    values.append(np.nan if raw in (None, "") else float(raw))
                except (TypeError, ValueError):
                    raise ValueError(f"{key}={raw!r} is invalid: not a number (record {number} of {source})") from None
            return np.asarray(values, dtype=np.float64)

        self.tension_n = column("tension_n")
        self.measured_hz = column("measured_hz")
        self.measured_damping_ratio = column("measured_damping_ratio")
        self.paper_hz = column("paper_hz")
        self.paper_damping_ratio = column("paper_damping_ratio")
        mode = column("mode")
        given = mode[~np.isnan(mode)]
        bad = (given < 1) | (given != np.round(given)) | ~np.isfinite(given)
        if np.any(bad):
            raise ValueError(f"mode={given[bad][0].item()!r} is invalid: a mode's rank is an integer 1, 2, ... "
                             f"({source})")
        if np.any(np.isnan(mode)):  # rank by frequency within each tension
            mode = np.empty_like(self.tension_n)
            for t in np.unique(self.tension_n):
                at = np.flatnonzero(self.tension_n == t)
                mode[at[np.argsort(self.measured_hz[at])]] = np.arange(1, at.size + 1)
        self.mode = mode.astype(int)
        _check_duplicates(self.tension_n, self.measured_hz, self.mode, source)
        for key, values, low in (("tension_n", self.tension_n, 0.0), ("measured_hz", self.measured_hz, 0.0)):
            bad = ~(values > low) | ~np.isfinite(values)
            if np.any(bad):
                raise ValueError(f"{key}={values[bad][0].item()!r} is invalid: it must be a positive number ({source})")
        bad = self.measured_hz >= MAX_MEASURED_HZ
        if np.any(bad):
            raise ValueError(f"measured_hz={self.measured_hz[bad][0].item()!r} is invalid: a measured mode lies below "
                             f"{MAX_MEASURED_HZ:g} Hz, beyond any accelerometer's band ({source})")
        zeta = self.measured_damping_ratio
        bad = ~np.isnan(zeta) & ~((zeta > 0) & (zeta < MAX_DAMPING_RATIO))
        if np.any(bad):
            value = zeta[bad][0].item()
            percent = " (a value in percent? give the fraction: 0.88 % is 0.0088)" if value >= MAX_DAMPING_RATIO else ""
            raise ValueError(f"measured_damping_ratio={value!r} is invalid: a fraction of critical in (0, "
                             f"{MAX_DAMPING_RATIO:g}){percent} ({source})")

    @property
    def tensions_n(self) -> np.ndarray:
        """The distinct test tensions, ascending [N]."""
        return np.unique(self.tension_n)

    def __len__(self) -> int:
        return int(self.tension_n.size)

    def records(self) -> list[dict]:
        keys = ("tension_n", "mode", "measured_hz", "measured_damping_ratio", "paper_hz", "paper_damping_ratio")
        out = []
        for i in range(len(self)):
            row = {k: getattr(self, k)[i].item() for k in keys}
            out.append({k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in row.items()})
        return out


def _check_duplicates(tension_n, measured_hz, mode, source: str) -> None:
    """Two records of one mode (the same tension and rank, or the same tension and frequency) are an error
    naming both records: fitted twice, a mode would silently count double."""
    seen: dict = {}
    for number in range(1, tension_n.size + 1):
        t, f, rank = tension_n[number - 1].item(), measured_hz[number - 1].item(), int(mode[number - 1])
        for key, what in (((t, "mode", rank), f"mode {rank}"), ((t, "hz", f), f"{f!r} Hz")):
            if key in seen:
                raise ValueError(f"tension_n={t!r} is invalid: records {seen[key]} and {number} of {source} are "
                                 f"both {what} at that tension; remove the duplicate")
            seen[key] = number


def _parse(text: str, source: str) -> list[dict]:
    stripped = text.lstrip()
    if stripped.startswith("[") or stripped.startswith("{"):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise ValueError(f"data={source!r} is invalid: not valid JSON ({err.msg}, line {err.lineno})") from None
        if isinstance(data, dict):
            if set(data) != {"modes"}:
                raise ValueError(f"data={source!r} is invalid: a JSON object must have exactly the key 'modes'")
            data = data["modes"]
        if not isinstance(data, list) or not all(isinstance(r, dict) for r in data):
            raise ValueError(f"data={source!r} is invalid: JSON must be a list of mode records")
        return data
    numbered = [(number, line) for number, line in enumerate(text.splitlines(), start=1)
                if line.strip() and not line.lstrip().startswith("#")]
    if not numbered:
        return []
    reader = csv.DictReader(io.StringIO("\n".join(line for _, line in numbered)), restkey=_EXTRA, restval=None)
    records = []
    for (line_number, _), row in zip(numbered[1:], reader, strict=True):
        if _EXTRA in row or None in row.values():
            found = len(reader.fieldnames) + len(row.get(_EXTRA, [])) - sum(v is None for v in row.values())
            raise ValueError(f"data={source!r} is invalid: line {line_number} has {found} fields, the header "
                             f"has {len(reader.fieldnames)} ({', '.join(reader.fieldnames)})")
        records.append(dict(row))
    return records


def load_modal_data(path: str | Path) -> ModalData:
    """Read measured modes from a CSV or JSON file (format in the module docstring)."""
    text = read_text(path, "data", DATA_FILE_LIMIT)  # a byte-order mark is accepted and dropped
    return ModalData(_parse(text, str(path)), str(path))


def table3() -> ModalData:
    """The paper's Table 3: 18 measured modes at six tensions, with the paper's simulated values."""
    text = resources.files("jaxcable").joinpath("data/table3.csv").read_text(encoding="utf-8")
    return ModalData(_parse(text, "table3"), "table3 (paper, Table 3)")
