"""How much memory a request may use, checked before anything is compiled.

`available_memory_bytes` is what the machine can give now (Linux ``MemAvailable``; elsewhere the
physical memory), or ``JAXCABLE_MEMORY_LIMIT_BYTES`` when set (a share of a machine that others use,
or a test).  `check_memory` turns an estimate beyond it into one line naming what was asked for; the
estimates themselves belong to the programs (`jaxcable.analyses.footprint`).
"""

from __future__ import annotations

import os

__all__ = ["available_memory_bytes", "check_memory", "format_bytes", "MEMORY_LIMIT_ENV"]

MEMORY_LIMIT_ENV = "JAXCABLE_MEMORY_LIMIT_BYTES"


def available_memory_bytes() -> int:
    """Bytes a new request may use: ``$JAXCABLE_MEMORY_LIMIT_BYTES``, else the memory available now."""
    override = os.environ.get(MEMORY_LIMIT_ENV)
    if override:
        try:
            return int(float(override))
        except ValueError:
            raise ValueError(f"{MEMORY_LIMIT_ENV}={override!r} is invalid: give a number of bytes") from None
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 1 << 62  # unknown: do not refuse anything


def format_bytes(count: float) -> str:
    """``1.2 GB``-style (decimal units)."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if count >= size:
            return f"{count / size:.3g} {unit}"
    return f"{int(count)} B"


def check_memory(estimate_bytes: float, request: str) -> None:
    """ValueError ``"REQUEST is invalid: it needs about X of memory, more than the Y available"`` when the
    estimate exceeds `available_memory_bytes`; ``request`` names the parameters and values, e.g.
    ``"duration_s=1e6 at sample_rate_hz=1000"``."""
    limit = available_memory_bytes()
    if estimate_bytes > limit:
        raise ValueError(f"{request} is invalid: it needs about {format_bytes(estimate_bytes)} of memory, more than "
                         f"the {format_bytes(limit)} available (set {MEMORY_LIMIT_ENV} to change the limit)")
