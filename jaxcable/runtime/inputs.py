"""Inputs refused before anything runs: files read with bounds, and counts checked (`check_integer`).

Input files: a regular file of at most a stated size, decoded as UTF-8.

A path given by a user may name anything: ``/dev/zero`` or a FIFO (read whole, it never ends and takes
the machine's memory), a folder, or a file of gigabytes.  `read_text` refuses, before reading, what is
not a regular file and what is larger than its limit, with one line naming the parameter and the value.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np

__all__ = ["read_text", "check_integer", "TEXT_FILE_LIMIT", "DATA_FILE_LIMIT"]

#: Study and cable files (TOML): a few kB in practice.
TEXT_FILE_LIMIT = 1 << 20
#: Measured modal data (CSV or JSON): Table 3 is 1.4 kB; 4 MiB holds ~100,000 rows.
DATA_FILE_LIMIT = 4 << 20


def check_integer(value, name: str, minimum: int, maximum: int | None = None) -> int:
    """``value`` (a Python or numpy integer, not a bool) as an int from ``minimum`` to ``maximum`` (None:
    no bound); one-line ValueError naming ``name`` otherwise: a study file's key, an option's field."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name}={value!r} is invalid: it must be an integer >= {minimum}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name}={value!r} is invalid: it must be an integer from {minimum} to {maximum:,}")
    return int(value)


def read_text(path: str | Path, parameter: str, limit: int = TEXT_FILE_LIMIT) -> str:
    """The text of ``path`` (UTF-8, a byte-order mark dropped); ValueError ``parameter='path' is invalid:
    ...`` when it is missing, not a regular file, larger than ``limit`` bytes or not UTF-8."""
    name = str(path)
    try:
        descriptor = os.open(name, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))  # a FIFO must not block here
    except OSError as err:
        raise ValueError(f"{parameter}={name!r} is invalid: {err.strerror}") from None
    info = os.fstat(descriptor)
    if not stat.S_ISREG(info.st_mode) or info.st_size > limit:
        os.close(descriptor)
        if stat.S_ISDIR(info.st_mode):
            raise ValueError(f"{parameter}={name!r} is invalid: it is a folder")
        if not stat.S_ISREG(info.st_mode):
            raise ValueError(f"{parameter}={name!r} is invalid: it is not a regular file (a device, a FIFO or a "
                             "socket)")
        raise ValueError(f"{parameter}={name!r} is invalid: it is {info.st_size:,} bytes, more than the "
                         f"{limit:,} such a file may have")
    with os.fdopen(descriptor, "rb") as handle:
        data = handle.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"{parameter}={name!r} is invalid: it is more than {limit:,} bytes")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise ValueError(f"{parameter}={name!r} is invalid: it must be UTF-8 text (byte {err.start} is "
                         f"0x{err.object[err.start]:02x})") from None
