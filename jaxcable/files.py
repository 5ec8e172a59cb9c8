"""Atomic output: every file a command writes goes through `write_atomically`."""

from __future__ import annotations

import os
import tempfile

__all__ = ["write_atomically"]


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
