"""Output: every file a command writes goes through `write_atomically`; `json_ready` and `csv_text`
turn results into the text that is written (and, for JSON, printed)."""

from __future__ import annotations

import csv
import io
import math
import os
import tempfile

import numpy as np

__all__ = ["write_atomically", "json_ready", "csv_text"]


def json_ready(value):
    """JSON-ready copy: arrays and tuples to lists, numpy scalars to Python, non-finite numbers to null."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.ndarray):
        return [json_ready(v) for v in value.tolist()] if value.ndim else json_ready(value.item())
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, (np.integer, np.bool_)):
        return value.item()
    return value


def csv_text(header: list[str], rows: list[list]) -> str:
    """CSV text with one header line; None cells are empty."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buffer.getvalue()


def write_atomically(files: dict[str, bytes | str]) -> None:
    """Write every file to a temporary name in its folder, then rename them all; on any failure remove
    the temporaries, so no file is ever half written."""
    staged = []
    umask = os.umask(0)
    os.umask(umask)
    try:
        for path, content in files.items():
            fd, tmp = tempfile.mkstemp(dir=os.path.dirname(os.path.abspath(path)), suffix=".part")
            with os.fdopen(fd, "wb") as handle:
                handle.write(content.encode() if isinstance(content, str) else content)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file normal permissions
            staged.append((tmp, path))
        for tmp, path in staged:
            os.replace(tmp, path)
    finally:
        for tmp, _ in staged:
            if os.path.exists(tmp):
                os.remove(tmp)
