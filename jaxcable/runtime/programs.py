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

A stored file is data only, never pickled objects: one line of JSON (the format, the plain-text key and
the output's tree structure as class names, field names and static values) and the serialised export.
Loading it executes no code: a class named in it must be an ``equinox.Module`` of an already imported
jaxcable module (or a tuple, list, dict or None), a static value must be JSON, the key must be the one
asked for and the program's inputs and outputs must match the call; anything else is a cache miss (the
program is exported again and the file replaced).

Every call runs inside `jaxcable_errors`: equinox's runtime checks in jaxcable's own programs (inside
diffrax, optimistix, lineax) return NaN rather than raise, since jaxcable reports solver failures through
its own per-result flags and a program with the checks' host callbacks cannot be stored.  The setting is
scoped to these calls and their traces (a JAX user context keeps their compiled programs apart), so a
user's own equinox code in the same process keeps its ``EQX_ON_ERROR`` behaviour.  A user who sets
``EQX_ON_ERROR`` in the environment gets that mode in jaxcable's programs too.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import json
import os
import stat
import sys
from importlib import metadata
from pathlib import Path

import equinox as eqx
import jax
import numpy as np

__all__ = ["stored_program", "stored_program_dir", "stored_program_counts", "jaxcable_errors", "error_mode"]

_PACKAGES = ("jax", "jaxlib", "equinox", "diffrax", "optimistix", "lineax")
_COUNTS = {"exported": 0, "loaded": 0, "jit": 0}
_SUFFIX = ".jaxexport"
_FORMAT = 2  # 1 was a pickle; such files are read as misses and replaced
_MAX_FILE_BYTES = 256 << 20  # stored programs are ~0.1-1 MB
_CONTEXT = jax.make_user_context(None)  # jaxcable's traces are cached apart from the user's


def error_mode() -> str:
    """Equinox's error mode inside jaxcable's programs: the user's ``EQX_ON_ERROR`` if set, else ``nan``."""
    return os.environ.get("EQX_ON_ERROR", "nan")


@contextlib.contextmanager
def jaxcable_errors():
    """Run jaxcable's programs with equinox's runtime checks in `error_mode`, for this block only.

    Equinox reads its mode from a module global at trace time; it is set for the block and restored after
    it, and the block's traces carry a JAX user context so that no program traced here is reused by code
    outside it (nor the other way round)."""
    from equinox import _errors  # the module global equinox's `error_if` reads when it traces

    before = _errors.EQX_ON_ERROR
    _errors.EQX_ON_ERROR = error_mode()
    try:
        with _CONTEXT(f"jaxcable:{_errors.EQX_ON_ERROR}"):
            yield
    finally:
        _errors.EQX_ON_ERROR = before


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
    digest.update(error_mode().encode())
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
    try:
        temporary.write_bytes(payload)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def stored_program(fn):
    """``equinox.filter_jit(fn)``, with the traced program stored on disk (see the module docstring).

    ``fn``'s array arguments are traced, everything else is static, as for ``filter_jit``; its outputs
    must be a PyTree of arrays (and None) whose nodes are jaxcable's equinox Modules, tuples, lists or
    dicts with string keys, and whose static fields are JSON values (others are not stored)."""
    jitted = eqx.filter_jit(fn)
    name = f"{fn.__module__}.{fn.__qualname__}"
    loaded: dict[str, tuple] = {}

    @functools.wraps(fn)
    def call(*args):
        with jaxcable_errors():
            return _call(*args)

    def _call(*args):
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
            path = folder / f"{key}{_SUFFIX}"
            loaded[key] = _load(path, key, leaves) or _export(jitted, args, leaves, treedef, static, path, key)
        program, out_def = loaded[key]
        if program is None:
            _COUNTS["jit"] += 1
            return jitted(*args)
        return jax.tree.unflatten(out_def, program(*leaves))

    return call


def _load(path: Path, key: str, leaves):
    """The stored program and its output structure, or None: a missing, damaged, foreign or mismatched
    file is a miss (see the module docstring); nothing in it is executed as Python."""
    try:
        info = path.stat()  # a link to a device or a planted giant is a miss, not a read without end
        if not stat.S_ISREG(info.st_mode) or info.st_size > _MAX_FILE_BYTES:
            return None
        head, _, body = path.read_bytes().partition(b"\n")
        meta = json.loads(head)
        if meta.get("format") != _FORMAT or meta.get("key") != key:
            return None
        out_def = jax.tree.structure(_decode(meta["skeleton"]))
        exported = jax.export.deserialize(bytearray(body))
        avals = [(tuple(np.shape(x)), np.dtype(x.dtype)) for x in leaves]
        if [(tuple(a.shape), np.dtype(a.dtype)) for a in exported.in_avals] != avals:
            return None
        if len(exported.out_avals) != out_def.num_leaves:
            return None
    except Exception:  # noqa: BLE001 (missing, damaged, planted or foreign: a miss, exported again)
        return None
    _COUNTS["loaded"] += 1
    return jax.jit(exported.call), out_def


def _export(jitted, args, leaves, treedef, static, path: Path, key: str):
    def flat(*dynamic_leaves):
        return jax.tree.leaves(jitted(*eqx.combine(jax.tree.unflatten(treedef, dynamic_leaves), static)))

    try:
        out_shape = eqx.filter_eval_shape(jitted, *args)
        out_leaves, out_def = jax.tree.flatten(out_shape)
        skeleton = _encode(jax.tree.unflatten(out_def, [_LEAF_MARK] * len(out_leaves)), out_def)
        exported = jax.export.export(jax.jit(flat))(*leaves)
        head = json.dumps({"format": _FORMAT, "key": key, "skeleton": skeleton}).encode()
        payload = head + b"\n" + bytes(exported.serialize())
    except Exception:  # noqa: BLE001 (not exportable, e.g. a host callback: the filter_jit path serves it)
        return None, None
    try:
        _write_atomically(path, payload)
    except OSError:  # a read-only cache folder: the program still runs, it is just not kept
        pass
    _COUNTS["exported"] += 1
    return jax.jit(exported.call), out_def


_LEAF = {"leaf": True}
_LEAF_MARK = object()  # an array's place in the output skeleton
_JSON = (str, int, float, bool, type(None))


def _encode(node, out_def):
    """The output skeleton (arrays replaced by `_LEAF_MARK`) as JSON data; raises TypeError for anything
    that cannot be rebuilt from data alone (then the program is not stored)."""
    def encode(value):
        if value is _LEAF_MARK:
            return _LEAF
        if value is None:
            return {"none": True}
        if isinstance(value, tuple | list):
            return {"seq": type(value).__name__, "items": [encode(v) for v in value]}
        if isinstance(value, dict) and all(isinstance(k, str) for k in value):
            return {"dict": {k: encode(v) for k, v in value.items()}}
        if isinstance(value, eqx.Module) and type(value).__module__.startswith("jaxcable."):
            fields, statics = {}, {}
            for f in dataclasses.fields(value):
                if f.metadata.get("static", False):
                    statics[f.name] = _static(getattr(value, f.name))
                else:
                    fields[f.name] = encode(getattr(value, f.name))
            cls = type(value)
            return {"module": cls.__module__, "class": cls.__qualname__, "fields": fields, "static": statics}
        raise TypeError(f"{type(value).__name__} cannot be stored as data")

    encoded = encode(node)
    if jax.tree.structure(_decode(encoded)) != out_def:
        raise TypeError("the output structure does not survive its encoding")
    return encoded


def _static(value):
    if isinstance(value, _JSON):
        return value
    if isinstance(value, tuple) and all(isinstance(v, _JSON) for v in value):
        return {"tuple": list(value)}
    raise TypeError(f"a static {type(value).__name__} cannot be stored as data")


def _decode(data):
    """Rebuild a skeleton from `_encode`'s data, without running any code named in it."""
    if data == _LEAF:
        return _LEAF_MARK
    if data == {"none": True}:
        return None
    if "seq" in data:
        items = [_decode(v) for v in data["items"]]
        return {"tuple": tuple, "list": list}[data["seq"]](items)
    if "dict" in data:
        return {k: _decode(v) for k, v in data["dict"].items()}
    module = sys.modules.get(data["module"]) if str(data["module"]).startswith("jaxcable.") else None
    cls = getattr(module, data["class"], None)
    if not (isinstance(cls, type) and issubclass(cls, eqx.Module)) or cls.__qualname__ != data["class"]:
        raise TypeError(f"{data['module']}.{data['class']} is not one of jaxcable's Modules")
    names = {f.name: f.metadata.get("static", False) for f in dataclasses.fields(cls)}
    given = dict(data["fields"]) | dict(data["static"])
    if set(given) != set(names) or any(names[k] != (k in data["static"]) for k in given):
        raise TypeError(f"{cls.__qualname__}'s fields do not match")
    node = object.__new__(cls)
    for name, value in data["fields"].items():
        object.__setattr__(node, name, _decode(value))
    for name, value in data["static"].items():
        object.__setattr__(node, name, tuple(value["tuple"]) if isinstance(value, dict) else value)
    return node
