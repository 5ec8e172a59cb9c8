"""JAX's persistent compilation cache, on by default for jaxcable (the CLI and the Python API).

Nearly all of a jaxcable command's wall time is XLA compilation of programs that then run for
milliseconds; the persistent cache keeps the compiled programs on disk, so the second call of a command
(in a new process) loads them instead of compiling again.

Where: the platform's user cache folder (``$XDG_CACHE_HOME`` or ``~/.cache`` on Linux,
``~/Library/Caches`` on macOS, ``%LOCALAPPDATA%`` on Windows), sub-folder ``jaxcable/jax``.
``JAXCABLE_CACHE_DIR=PATH`` moves it; ``JAXCABLE_CACHE_DIR=`` (empty) or ``JAXCABLE_NO_CACHE=1`` turns it
off.  A cache folder the user has configured for JAX itself (``JAX_COMPILATION_CACHE_DIR`` or
``jax.config.update("jax_compilation_cache_dir", ...)`` before importing jaxcable) is left as it is.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from pathlib import Path

import jax

__all__ = ["default_cache_dir", "enable_compilation_cache"]


def default_cache_dir(environ: Mapping[str, str] = os.environ, platform: str = sys.platform) -> Path | None:
    """The folder jaxcable's compiled programs go to, or None when the cache is switched off."""
    if environ.get("JAXCABLE_NO_CACHE", "").strip() not in ("", "0"):
        return None
    if "JAXCABLE_CACHE_DIR" in environ:
        chosen = environ["JAXCABLE_CACHE_DIR"].strip()
        return Path(chosen).expanduser() if chosen else None
    if platform.startswith("win"):
        base = Path(environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    elif platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "jaxcable" / "jax"


def enable_compilation_cache() -> Path | None:
    """Point JAX's persistent compilation cache at `default_cache_dir` unless JAX already has a cache
    folder or the user switched it off; returns the folder in use (None: no cache).  A folder that
    cannot be created leaves the cache off rather than failing the import."""
    current = jax.config.jax_compilation_cache_dir
    if current:
        return Path(current)
    folder = default_cache_dir()
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    # JAX keeps only programs that took >= 1 s to compile by default; a command's dozen small eager
    # programs (40 ms each) then compile again in every process.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return folder
