"""Traced programs stored on disk, so that a second process neither traces nor compiles them again.

JAX's persistent compilation cache (`runtime.cache`) saves only the XLA compilation; every new process
still traces the Python code again (diffrax, optimistix and autodiff of the energy: 3 s for a 2 s hammer
test, most of a second `jaxcable simulate`).  `stored_program` closes that gap for the public entry
points: on the first call with a given signature it exports the traced program (``jax.export``,
StableHLO), writes it next to the compilation cache, and calls the exported program; a later process
with the same signature loads it, skips tracing, and its compilation is a compilation-cache hit.

The signature (the file's key) is everything that shapes the traced program: the function, the tree
structure and static values of its arguments, the shape, dtype and weak type of every array, the source
of the jaxcable package, the versions of jax, jaxlib, equinox, diffrax, optimistix and lineax, the
backend and equinox's error mode.  Static values whose ``repr`` is not reproducible (it holds a memory
address) and calls under a JAX transformation (tracer arguments: ``grad``, ``vmap``, an outer ``jit``)
use the ordinary ``equinox.filter_jit`` path, as does any program that cannot be exported (one with a host
callback, e.g. equinox's runtime checks when ``EQX_ON_ERROR=raise``).  A stored program gives the same
numbers as the ``filter_jit`` path: it is the same StableHLO.

Where: ``<JAX compilation cache folder>/jaxcable-programs``; nothing is stored when there is no cache
folder or ``JAXCABLE_NO_STORED_PROGRAMS=1``.  Files are written atomically (temporary name, then rename).
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
from importlib import metadata
from pathlib import Path

import equinox as eqx
import jax
import numpy as np

__all__ = ["stored_program", "stored_program_dir", "stored_program_counts"]

_PACKAGES = ("jax", "jaxlib", "equinox", "diffrax", "optimistix", "lineax")
_COUNTS = {"exported": 0, "loaded": 0, "jit": 0}
_SUFFIX = ".jaxexport"


def stored_program_dir() -> Path | None:
    """The folder stored programs go to, or None when they are off (no JAX compilation cache folder, or
    ``JAXCABLE_NO_STORED_PROGRAMS`` set to anything but ``0``)."""
    if os.environ.get("JAXCABLE_NO_STORED_PROGRAMS", "").strip() not in ("", "0"):
        return None
    cache = jax.config.jax_compilation_cache_dir
    return Path(cache) / "jaxcable-programs" if cache else None


def stored_program_counts() -> dict[str, int]:
    """How many calls in this process exported a program, loaded one from disk, or used plain
    ``filter_jit`` (a copy)."""
    return dict(_COUNTS)


@functools.cache
def _environment_digest() -> str:
    """Source of the jaxcable package, library versions, backend, error mode and float64 flag."""
    digest = hashlib.sha256()
    package = Path(__file__).resolve().parent.parent
    for path in sorted(package.rglob("*.py")):
        digest.update(str(path.relative_to(package)).encode())
        digest.update(path.read_bytes())
    for name in _PACKAGES:
        try:
            digest.update(f"{name}={metadata.version(name)}".encode())
        except metadata.PackageNotFoundError:
            digest.update(f"{name}=?".encode())
    digest.update(jax.default_backend().encode())
    digest.update(os.environ.get("EQX_ON_ERROR", "raise").encode())
    return digest.hexdigest()


def _signature(name: str, dynamic_leaves, treedef, static) -> str | None:
    """The key of one call, or None when a static value has no reproducible repr."""
    static_leaves, static_def = jax.tree.flatten(static)
    text = "\n".join([name, repr(treedef), repr(static_def), repr(static_leaves),
                      repr(bool(jax.config.jax_enable_x64))])
    if " at 0x" in text:
        return None
    avals = [(np.shape(x), str(x.dtype), bool(getattr(x, "weak_type", False))) for x in dynamic_leaves]
    return hashlib.sha256((text + repr(avals) + _environment_digest()).encode()).hexdigest()


def _write_atomically(path: Path, payload: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    temporary.write_bytes(payload)
    os.replace(temporary, path)


def stored_program(fn):
    """``equinox.filter_jit(fn)``, with the traced program stored on disk (see the module docstring).

    ``fn``'s array arguments are traced, everything else is static, as for ``filter_jit``; its outputs
    must be a PyTree of arrays (and None) whose nodes can be pickled (equinox Modules, tuples, dicts)."""
    jitted = eqx.filter_jit(fn)
    name = f"{fn.__module__}.{fn.__qualname__}"
    loaded: dict[str, tuple] = {}

    @functools.wraps(fn)
    def call(*args):
        folder = stored_program_dir()
        dynamic, static = eqx.partition(args, eqx.is_array)
        leaves, treedef = jax.tree.flatten(dynamic)
        if folder is None or any(isinstance(x, jax.core.Tracer) for x in leaves):
            _COUNTS["jit"] += 1
            return jitted(*args)
        key = _signature(name, leaves, treedef, static)
        if key is None:
            _COUNTS["jit"] += 1
            return jitted(*args)
        if key not in loaded:
            loaded[key] = _load(folder / f"{key}{_SUFFIX}") or _export(jitted, args, leaves, treedef, static,
                                                                      folder / f"{key}{_SUFFIX}")
        program, out_def = loaded[key]
        if program is None:
            _COUNTS["jit"] += 1
            return jitted(*args)
        return jax.tree.unflatten(out_def, program(*leaves))

    return call


def _load(path: Path):
    try:
        payload = pickle.loads(path.read_bytes())
        exported = jax.export.deserialize(bytearray(payload["program"]))
    except FileNotFoundError:
        return None
    except Exception:  # noqa: BLE001 (a damaged or foreign file: export again and replace it)
        return None
    _COUNTS["loaded"] += 1
    return jax.jit(exported.call), jax.tree.structure(payload["skeleton"])


def _export(jitted, args, leaves, treedef, static, path: Path):
    def flat(*dynamic_leaves):
        return jax.tree.leaves(jitted(*eqx.combine(jax.tree.unflatten(treedef, dynamic_leaves), static)))

    try:
        out_shape = eqx.filter_eval_shape(jitted, *args)
        out_leaves, out_def = jax.tree.flatten(out_shape)
        exported = jax.export.export(jax.jit(flat))(*leaves)
        skeleton = jax.tree.unflatten(out_def, list(range(len(out_leaves))))
        payload = pickle.dumps({"program": exported.serialize(), "skeleton": skeleton})
    except Exception:  # noqa: BLE001 (not exportable, e.g. a host callback: the filter_jit path serves it)
        return None, None
    try:
        _write_atomically(path, payload)
    except OSError:  # a read-only cache folder: the program still runs, it is just not kept
        pass
    _COUNTS["exported"] += 1
    return jax.jit(exported.call), out_def
