"""The batching engine: one place that turns a function of one configuration into a batched study.

A *problem* (`jaxcable.analyses.problem.AbstractProblem`) is ``problem(cable, tension_n, segment_count)
-> PyTree`` for ONE unbatched configuration (a scalar `Cable`, a scalar tension [N], a traced integer
segment count), written once in the physics / solver floors.  Its settings that set shapes or code paths
(padded size, mode count, end condition, ...) are static fields of the ``equinox.Module``, so equal
problems share one compiled program.

The engine adds everything batch-shaped, and nothing else does:

* `plan_batch` broadcasts ``B`` configurations: tensions ``(B,)`` or scalar, segment counts ``(B,)`` or
  scalar, and every `Cable` field a scalar (shared: stays unbatched, ``in_axes=None``) or ``(B,)`` (swept);
  shape errors are one-line ValueErrors before anything is traced;
* `vmap_configurations` is the traced core (usable inside the caller's own jit / grad, as calibration
  does): ``vmap`` over the swept fields, or ``lax.map`` over groups of ``batch_size``;
* `run_batch` is the host-side driver: chunks of ``chunk_size`` configurations (the last one padded by
  repeating its last element, so every chunk reuses one program), each sharded over the devices along the
  batch axis, an optional ``progress(done, total)`` callback after each chunk, results as numpy arrays.

Mixed segment counts are padded by the problem itself (inert segments of `model`), so the engine never
needs to know what a segment is.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ..physics.cable import Cable
from ..runtime.programs import stored_program
from .problem import check_problem

__all__ = ["Batch", "Batching", "check_batching", "plan_batch", "vmap_configurations", "run_batch", "broadcast_cable",
           "batch_trace_count"]


def _positive_or_none(name: str, value) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name}={value!r} is invalid: it must be None or an integer >= 1")
    return int(value)


class Batching(eqx.Module):
    """How a batched study runs, not what it computes (results do not depend on it), validated when built:

    * ``chunk_size``: configurations per compiled call (default 1024; None: all at once), the last chunk
      padded by repeating its last configuration so that every chunk reuses one program;
    * ``batch_size``: inside a call, vmap that many configurations at a time and loop over the groups
      (`jax.lax.map`; 1: one by one); None vmaps the whole chunk;
    * ``devices``: to shard the batch axis over (None: ``jax.devices()``);
    * ``progress``: ``progress(done, total)``, once before the first chunk and after each;
    * ``size``: the segments every configuration's arrays hold (None: the largest count), so that studies
      of different counts can share one program."""

    chunk_size: int | None = eqx.field(static=True, default=1024)
    batch_size: int | None = eqx.field(static=True, default=None)
    devices: tuple | None = eqx.field(static=True, default=None, converter=lambda d: None if d is None else tuple(d))
    progress: Callable[[int, int], None] | None = eqx.field(static=True, default=None)
    size: int | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        for name in ("chunk_size", "batch_size", "size"):
            _positive_or_none(name, getattr(self, name))
        if self.devices is not None and not self.devices:
            raise ValueError("devices=() is invalid: give at least one device, or None for all")
        if self.progress is not None and not callable(self.progress):
            raise ValueError(f"progress={self.progress!r} is invalid: it must be None or a function (done, total)")


def check_batching(batching) -> Batching:
    """``batching`` (None: ``Batching()``) when it is a `Batching`; a one-line ValueError otherwise."""
    if batching is None:
        return Batching()
    if not isinstance(batching, Batching):
        raise ValueError(f"batching={batching!r} is invalid: give a jaxcable.Batching(...) or None")
    return batching


@dataclass(frozen=True)
class Batch:
    """``B`` configurations on the host, ready to be run.

    Attributes:
        size: ``B``.
        tension_n: ``(B,)`` float64 [N].
        segment_count: ``(B,)`` int32.
        cable: the `Cable` as given (scalar or ``(B,)`` fields).
        cable_axes: per `Cable` leaf, 0 if swept (``(B,)``) or None if shared (scalar); static.
    """

    size: int
    tension_n: np.ndarray
    segment_count: np.ndarray
    cable: Cable
    cable_axes: tuple

    def cable_leaves(self) -> list[np.ndarray]:
        return [np.asarray(leaf) for leaf in jax.tree_util.tree_leaves(self.cable)]

    def wide_cable(self) -> Cable:
        """The cable with every field ``(B,)`` (shared fields broadcast)."""
        return broadcast_cable(self.cable, self.size)


def plan_batch(cable: Cable, tension_n, segment_count) -> Batch:
    """Broadcast tensions, segment counts and cable fields to one batch length ``B`` (the largest); each
    must be a scalar or ``(B,)``.  ValueError / TypeError naming the argument otherwise."""
    if not isinstance(cable, Cable):
        raise TypeError(f"cable must be a jaxcable.Cable, not {type(cable).__name__}")
    tension = np.atleast_1d(np.asarray(tension_n, dtype=np.float64))
    counts = np.atleast_1d(np.asarray(segment_count, dtype=np.float64))
    leaves = [np.asarray(leaf) for leaf in jax.tree_util.tree_leaves(cable)]
    batch = max([tension.size, counts.size] + [leaf.size for leaf in leaves])
    for name, values in (("tension_n", tension), ("segment_count", counts)):
        if values.shape not in ((1,), (batch,)):
            raise ValueError(f"{name} of shape {values.shape} is invalid: tensions, segment counts and swept "
                             f"cable fields must share one batch length ({batch}) or be scalars")
    broadcast_cable(cable, batch)  # checks every swept field's shape
    axes = tuple(0 if leaf.ndim == 1 else None for leaf in leaves)
    return Batch(batch, np.broadcast_to(tension, (batch,)), np.broadcast_to(counts, (batch,)), cable, axes)


def broadcast_cable(cable: Cable, batch: int) -> Cable:
    """A `Cable` whose every field has shape ``(batch,)``; fields may be scalars or ``(batch,)`` already."""
    def widen(name, value):
        value = jnp.asarray(value, dtype=jnp.float64)
        if value.ndim == 0:
            return jnp.broadcast_to(value, (batch,))
        if value.shape != (batch,):
            raise ValueError(
                f"{name}={value.shape} is invalid: a cable field must be a scalar or have shape ({batch},)"
            )
        return value

    names = [f.name for f in cable.__dataclass_fields__.values() if getattr(cable, f.name) is not None]
    return eqx.tree_at(lambda c: [getattr(c, n) for n in names], cable, [widen(n, getattr(cable, n)) for n in names])


def vmap_configurations(problem: Callable, cable: Cable, tension_n, segment_count, cable_axes=None,
                        batch_size: int | None = None):
    """``problem`` over a batch, traced: ``cable`` leaves batched along axis 0 where ``cable_axes`` says 0
    (None: shared; default all batched), ``tension_n (B,)``, ``segment_count (B,)`` or one Python int
    for the whole batch, compiled in as a constant (`run_batch` passes the counts traced, so one program
    serves every count up to the batch's size).

    ``batch_size`` (static): vmap that many configurations at a time and loop over the groups inside the
    program (`jax.lax.map`; 1 runs them one by one, unbatched); None vmaps all at once."""
    leaves, treedef = jax.tree_util.tree_flatten(cable)
    axes = [0] * len(leaves) if cable_axes is None else list(cable_axes)
    swept = [leaf for leaf, axis in zip(leaves, axes, strict=True) if axis == 0]
    uniform = isinstance(segment_count, int | np.integer)

    def one(swept_i, tension_i, count_i=None):
        values = iter(swept_i)
        cable_i = jax.tree_util.tree_unflatten(
            treedef, [next(values) if axis == 0 else leaf for leaf, axis in zip(leaves, axes, strict=True)])
        return problem(cable_i, tension_i, int(segment_count) if uniform else count_i)

    batched = (swept, tension_n) if uniform else (swept, tension_n, segment_count)
    if batch_size is None:
        return jax.vmap(one)(*batched)
    return jax.lax.map(lambda args: one(*args), batched, batch_size=None if batch_size == 1 else batch_size)


@eqx.debug.assert_max_traces(max_traces=None)  # counts traces: `batch_trace_count`
def _run_chunk_traced(problem, cable, tension_n, segment_count, cable_axes, batch_size):
    return vmap_configurations(problem, cable, tension_n, segment_count, cable_axes, batch_size)


_run_chunk = stored_program(_run_chunk_traced)


def batch_trace_count() -> int:
    """How many chunk programs the engine has traced in this process (one per distinct problem, chunk
    size and cable layout): a diagnostic that a study of many chunks compiled once."""
    return eqx.debug.get_num_traces(_run_chunk_traced)


def run_batch(problem, batch: Batch, batching: Batching | None = None):
    """Run ``problem`` on every configuration of ``batch`` as ``batching`` says (default `Batching()`; its
    ``size`` is the problem's business, not the engine's); returns the problem's output PyTree with a
    leading axis ``B``, as numpy arrays.  Chunks are rounded up to a multiple of the device count."""
    check_problem(problem)
    batching = check_batching(batching)
    chunk_size, batch_size, progress = batching.chunk_size, batching.batch_size, batching.progress
    devices = list(jax.devices() if batching.devices is None else batching.devices)
    total = batch.size
    chunk = total if chunk_size is None else min(int(chunk_size), total)
    chunk = -(-chunk // len(devices)) * len(devices)  # a multiple of the device count
    sharding = NamedSharding(Mesh(np.asarray(devices), ("batch",)), PartitionSpec("batch"))
    leaves, treedef = jax.tree_util.tree_flatten(batch.cable)
    host = batch.cable_leaves()
    counts = batch.segment_count.astype(np.int32)
    pieces = []
    if progress is not None:
        progress(0, total)  # started: a bar (or a line) before the first chunk compiles and runs
    for start in range(0, total, chunk):
        take = np.minimum(np.arange(start, start + chunk), total - 1)  # pad the tail with its last element
        swept = [h[take] if axis == 0 else None for h, axis in zip(host, batch.cable_axes, strict=True)]
        swept, tension = jax.device_put((swept, batch.tension_n[take]), sharding)
        count = jax.device_put(counts[take], sharding)
        cable = jax.tree_util.tree_unflatten(
            treedef, [s if axis == 0 else leaf for s, leaf, axis in zip(swept, leaves, batch.cable_axes, strict=True)])
        out = _run_chunk(problem, cable, tension, count, batch.cable_axes,
                         None if batch_size is None else int(batch_size))
        keep = min(chunk, total - start)
        pieces.append(jax.tree_util.tree_map(lambda a, k=keep: np.asarray(a)[:k], out))
        if progress is not None:
            progress(start + keep, total)
    return jax.tree_util.tree_map(lambda *parts: np.concatenate(parts), *pieces)
