"""Output: every file a command writes goes through `write_atomically`; `check_writable` proves, before
anything is computed, that it will be able to; `json_ready` and `csv_text` turn results into the text
that is written (and, for JSON, printed).

Temporaries are named ``.jaxcable-PID-RANDOM.part`` in the folder of the file (or, for a Zarr store, the
folder) they become.  Each one is
registered for removal before it exists, so an interrupt at any moment (`runtime.interrupts`) leaves
none; a process killed outright (SIGKILL, power loss) can, and the next write into that folder removes
the temporaries of processes that no longer run.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import os
import re
import secrets
import shutil
import stat
from collections.abc import Callable

import numpy as np

from ..runtime import interrupts

__all__ = ["write_atomically", "check_writable", "remove_stale_temporaries", "json_ready", "csv_text"]

_TEMPORARY = re.compile(r"\.jaxcable-(\d+)-[0-9a-f]{8}\.part")
_LIVE: set[str] = set()  # this process's temporaries that still exist (or are about to)


def _remove(path: str) -> None:
    """Remove a temporary file or folder (a staged Zarr store)."""
    if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            os.remove(path)


def _remove_live() -> None:
    for path in list(_LIVE):
        with contextlib.suppress(OSError):
            _remove(path)
        _LIVE.discard(path)


interrupts.on_exit(_remove_live)


def _create_temporary(folder: str) -> tuple[int, str]:
    """A new temporary file in ``folder``, registered before it is created: ``(descriptor, path)``."""
    while True:
        path = os.path.join(folder, f".jaxcable-{os.getpid()}-{secrets.token_hex(4)}.part")
        _LIVE.add(path)
        try:
            return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), path  # 0o666 less the umask
        except FileExistsError:
            _LIVE.discard(path)
        except BaseException:
            _LIVE.discard(path)
            raise


def _discard(path: str) -> None:
    _remove(path)
    _LIVE.discard(path)


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def remove_stale_temporaries(folder: str) -> list[str]:
    """Remove the temporaries in ``folder`` left by jaxcable processes that no longer run; returns them."""
    removed = []
    with contextlib.suppress(OSError):
        for entry in os.scandir(folder):
            match = _TEMPORARY.fullmatch(entry.name)
            if match and int(match.group(1)) != os.getpid() and not _running(int(match.group(1))):
                with contextlib.suppress(OSError):
                    _remove(entry.path)
                    removed.append(entry.path)
    return removed


def check_writable(path: str, parameter: str, folder_output: bool = False) -> str:
    """Before any computation: ``path`` can be written (its folder exists and accepts a new file, and it is
    not a folder unless ``folder_output``: a Zarr store replaces the one there); ValueError naming
    ``parameter`` otherwise.  Returns ``path``."""
    full = os.path.abspath(path)
    folder = os.path.dirname(full)
    if os.path.isdir(full) and not folder_output:
        raise ValueError(f"{parameter}={path!r} is invalid: it is a folder, not a file name")
    _check_replaceable(path, parameter)
    if not os.path.isdir(folder):
        raise ValueError(f"{parameter}={path!r} is invalid: its folder {folder!r} does not exist")
    try:
        descriptor, probe = _create_temporary(folder)
    except OSError as err:
        raise ValueError(f"{parameter}={path!r} is invalid: its folder {folder!r} is not writable "
                         f"({err.strerror})") from None
    os.close(descriptor)
    _discard(probe)
    return path


def _check_replaceable(path: str, parameter: str) -> None:
    """An output may replace only a regular file or a folder (a store): a rename onto a device, a FIFO or
    a socket (``/dev/null`` as root) would replace that node with the output."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return
    except OSError as err:
        raise ValueError(f"{parameter}={path!r} is invalid: {err.strerror}") from None
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        raise ValueError(f"{parameter}={path!r} is invalid: it exists and is not a regular file "
                         "(a device, a FIFO or a socket), so it cannot be replaced by the output")


def write_atomically(files: dict[str, bytes | str | Callable[[str], None]]) -> None:
    """Write every file to a temporary in its folder, then rename them all (a signal during the renames
    waits for them); on any failure remove the temporaries, so no file is ever half written.  A callable
    content writes a folder (a Zarr store) at the path it is given; it replaces a folder already there."""
    staged, replaced = [], []
    try:
        for path, content in files.items():
            folder = os.path.dirname(os.path.abspath(path))
            remove_stale_temporaries(folder)
            descriptor, temporary = _create_temporary(folder)
            staged.append((temporary, path))
            if callable(content):
                os.close(descriptor)
                os.remove(temporary)  # still registered: the writer makes a folder of that name
                content(temporary)
                continue
            with os.fdopen(descriptor, "wb") as handle:
                handle.write(content.encode() if isinstance(content, str) else content)
        for _, path in staged:  # checked again right before the renames: the path may have changed since
            _check_replaceable(path, "output")
        with interrupts.deferred():
            for temporary, path in staged:
                if os.path.isdir(path) and not os.path.islink(path):  # an earlier run's store
                    descriptor, old = _create_temporary(os.path.dirname(os.path.abspath(path)))
                    os.close(descriptor)
                    os.remove(old)  # the name stays registered: the old store moves there, then goes
                    replaced.append(old)
                    os.replace(path, old)
                os.replace(temporary, path)
                _LIVE.discard(temporary)
    finally:
        for temporary in [t for t, _ in staged] + replaced:
            _discard(temporary)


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
