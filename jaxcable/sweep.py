"""Batched studies: equilibrium + modes for many configurations in one compiled program.

`sweep` evaluates a batch of configurations — tensions, any `Cable` parameter, and segment counts — with
one ``vmap`` of the single-configuration functions.  Mixed segment counts are padded to the largest with
inert segments (see `model`), so one program serves them all.  Large batches run in chunks of fixed size
(one compile, bounded memory) with a progress bar, and each chunk is sharded over all ``jax.devices()``
along the batch axis.  Nothing is hidden: each element carries its own convergence flags.

`track_modes` reorders the modes of a sweep so that each keeps its identity through crossings, by the
modal assurance criterion (MAC) between neighbouring configurations.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .cable import Cable
from .dynamics import Response
from .experiment import check_test, response_at
from .modal import Modes, modes
from .model import EndCondition, discretise, mass_diagonal
from .statics import Equilibrium, check_tension, equilibrium

__all__ = ["Sweep", "sweep", "broadcast_cable", "track_modes", "TrackedModes", "progress_bar", "response_sweep",
           "clear_programs"]


class Sweep(eqx.Module):
    """Results of a batch of ``B`` configurations (every leaf has a leading axis ``B``).

    Attributes:
        tension_n: ``(B,)`` target load-cell tensions [N].
        segment_count: ``(B,)`` segment counts.
        cable: the per-element `Cable` (each field ``(B,)``).
        equilibrium: batched `Equilibrium` (coordinates padded to ``size``).
        modes: batched `Modes` with ``(B, count)`` fields.
        ok: ``(B,)`` True where the equilibrium converged and all ``count`` modes are valid.
    """

    tension_n: jax.Array
    segment_count: jax.Array
    cable: Cable
    equilibrium: Equilibrium
    modes: Modes
    ok: jax.Array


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

    names = [f.name for f in cable.__dataclass_fields__.values()]
    return eqx.tree_at(lambda c: [getattr(c, n) for n in names], cable, [widen(n, getattr(cable, n)) for n in names])


@eqx.debug.assert_max_traces(max_traces=None)  # counts traces: tests check one per (size, count)
def _batched_traced(cable, tension_n, segment_count, size, end_condition, count, cable_axes=None):
    """vmap of equilibrium + modes; ``cable_axes`` (static): per Cable leaf 0 if swept, None if shared
    (default: all swept).  Shared leaves stay unbatched, so e.g. an undamped cable keeps the damped
    refinement switched off for the whole batch instead of computing both branches."""
    treedef = jax.tree_util.tree_structure(cable)
    axes = 0 if cable_axes is None else jax.tree_util.tree_unflatten(treedef, list(cable_axes))

    def one(cable_i, tension_i, n_i):
        disc = discretise(n_i, size=size, end_condition=end_condition)
        eq = equilibrium(cable_i, tension_i, disc)
        return eq, modes(cable_i, eq, disc, count)

    return jax.vmap(one, in_axes=(axes, 0, 0))(cable, tension_n, segment_count)


_batched = eqx.filter_jit(_batched_traced)


def progress_bar(label: str, stream=None) -> Callable[[int, int], None]:
    """A progress callback ``(done, total)`` drawing a one-line bar on stderr."""
    stream = sys.stderr if stream is None else stream

    def show(done: int, total: int) -> None:
        width = 30
        filled = int(width * done / max(total, 1))
        end = "\n" if done >= total else ""
        stream.write(f"\r{label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}{end}")
        stream.flush()

    return show


def _validate(cable: Cable, tension_n: np.ndarray, counts: np.ndarray, count: int, size: int):
    if not isinstance(cable, Cable):
        raise TypeError(f"cable must be a jaxcable.Cable, not {type(cable).__name__}")
    bad = (counts < 2) | (counts != np.round(counts))
    if np.any(bad):
        value = counts[bad][0].item()
        value = int(value) if value == int(value) else value
        raise ValueError(f"segment_count={value!r} is invalid: it must be an integer >= 2")
    if size < counts.max():
        raise ValueError(f"size={size!r} is invalid: it must be >= the largest segment count {int(counts.max())}")
    if int(count) != count or count < 1 or count > counts.min() - 1:
        raise ValueError(f"count={count!r} is invalid: it must be an integer in [1, {int(counts.min()) - 1}] "
                         f"(a {int(counts.min())}-segment chain resolves {int(counts.min()) - 1} transverse modes)")
    cable.validate()
    check_tension(cable, tension_n)


def sweep(
    cable: Cable,
    tension_n,
    segment_count=30,
    count: int = 6,
    *,
    size: int | None = None,
    end_condition: EndCondition = "pinned",
    chunk_size: int = 1024,
    progress: Callable[[int, int], None] | None = None,
    devices=None,
) -> Sweep:
    """Equilibrium and the ``count`` lowest transverse modes of ``B`` configurations.

    Args:
        cable: a `Cable` whose fields are scalars (shared) or ``(B,)`` arrays (swept).
        tension_n: ``(B,)`` or scalar target load-cell tensions [N].
        segment_count: ``(B,)`` or scalar segment counts; mixed counts are padded to ``size``.
        count: modes per configuration (at most the smallest segment count - 1).
        size: padded length (static); defaults to the largest segment count.
        chunk_size: configurations per compiled call (memory bound); the last chunk is padded by
            repeating its last element, so every chunk reuses one program.
        progress: ``(done, total)`` callback after each chunk (e.g. `progress_bar`).
        devices: devices to shard the batch axis over (default ``jax.devices()``).

    Config errors raise ValueError before tracing.  Per-element failures appear in ``Sweep.ok``,
    ``equilibrium.converged`` and ``modes.valid`` (their numbers are not to be used).
    """
    tension = np.atleast_1d(np.asarray(tension_n, dtype=np.float64))
    leaves, treedef = jax.tree_util.tree_flatten(cable) if isinstance(cable, Cable) else ([], None)
    host_leaves = [np.asarray(leaf) for leaf in leaves]
    batch = max([tension.size, np.size(segment_count)] + [leaf.size for leaf in host_leaves])
    counts = np.atleast_1d(np.asarray(segment_count, dtype=np.float64))
    for name, values in (("tension_n", tension), ("segment_count", counts)):
        if values.shape not in ((1,), (batch,)):
            raise ValueError(f"{name} of shape {values.shape} is invalid: tensions, segment counts and swept "
                             f"cable fields must share one batch length ({batch}) or be scalars")
    tension, counts = np.broadcast_to(tension, (batch,)), np.broadcast_to(counts, (batch,))
    size = int(counts.max()) if size is None else int(size)
    _validate(cable, tension, counts, count, size)
    wide = broadcast_cable(cable, batch)
    counts = counts.astype(np.int32)
    devices = list(jax.devices() if devices is None else devices)
    chunk = min(int(chunk_size), batch)
    chunk = -(-chunk // len(devices)) * len(devices)  # a multiple of the device count
    sharding = NamedSharding(Mesh(np.asarray(devices), ("batch",)), PartitionSpec("batch"))
    cable_axes = tuple(0 if leaf.ndim == 1 else None for leaf in host_leaves)
    pieces = []
    for start in range(0, batch, chunk):
        take = np.minimum(np.arange(start, start + chunk), batch - 1)  # pad the tail with its last element
        swept = [leaf[take] if axis == 0 else None for leaf, axis in zip(host_leaves, cable_axes, strict=True)]
        swept, tension_c, counts_c = jax.device_put((swept, tension[take], counts[take]), sharding)
        chunk_cable = jax.tree_util.tree_unflatten(
            treedef, [s if axis == 0 else leaf for s, leaf, axis in zip(swept, leaves, cable_axes, strict=True)]
        )
        eq, md = _batched(chunk_cable, tension_c, counts_c, size, end_condition, int(count), cable_axes)
        keep = min(chunk, batch - start)
        pieces.append(jax.tree_util.tree_map(lambda a, k=keep: np.asarray(a)[:k], (eq, md)))
        if progress is not None:
            progress(start + keep, batch)
    eq, md = jax.tree_util.tree_map(lambda *parts: np.concatenate(parts), *pieces)
    ok = np.asarray(eq.converged) & np.all(np.asarray(md.valid), axis=-1)
    return Sweep(jnp.asarray(tension), jnp.asarray(counts), wide, eq, md, jnp.asarray(ok))


class TrackedModes(eqx.Module):
    """Modes of a sweep reordered to follow each mode through crossings.

    Attributes: order ``(B, count)`` index into the sweep's modes for tracked mode j at element b;
    frequency_hz, damping_ratio, kind ``(B, count)`` in tracked order; mac ``(B, count)`` MAC of each
    tracked mode with itself at the previous element (1 at the first element); a value below ~0.5 means
    the identity was lost (a mode left the computed window, or the step between configurations is too
    coarse).
    """

    order: jax.Array
    frequency_hz: jax.Array
    damping_ratio: jax.Array
    kind: jax.Array
    mac: jax.Array


def _mac(a, b, weight):
    """MAC matrix ``(k, k)`` of shapes ``a, b (k, dof)`` with a positive weight ``(dof,)`` (the mass)."""
    cross = jnp.einsum("id,jd->ij", a * weight, b)
    return cross**2 / (jnp.sum(weight * a * a, -1)[:, None] * jnp.sum(weight * b * b, -1)[None, :])


@jax.jit
def _track(shapes, weight):
    count = shapes.shape[1]

    def assign(mac):  # greedy: repeatedly take the largest remaining MAC
        def pick(state, _):
            taken_rows, taken_cols, order = state
            masked = jnp.where(taken_rows[:, None] | taken_cols[None, :], -1.0, mac)
            flat = jnp.argmax(masked)
            i, j = flat // count, flat % count
            taken = (taken_rows.at[i].set(True), taken_cols.at[j].set(True))
            return (*taken, order.at[i].set(j.astype(jnp.int32))), None

        init = (jnp.zeros(count, bool), jnp.zeros(count, bool), jnp.zeros(count, jnp.int32))
        (_, _, order), _ = jax.lax.scan(pick, init, None, length=count)
        return order

    def step(previous, inputs):
        current, w = inputs
        mac = _mac(previous, current, w)
        order = assign(mac)
        tracked = current[order]
        return tracked, (order, mac[jnp.arange(count), order])

    first = shapes[0]
    _, (orders, macs) = jax.lax.scan(step, first, (shapes[1:], weight[1:]))
    orders = jnp.concatenate([jnp.arange(count, dtype=jnp.int32)[None], orders])
    macs = jnp.concatenate([jnp.ones((1, count)), macs])
    return orders, macs


def track_modes(result: Sweep) -> TrackedModes:
    """Follow each mode along the batch order of ``result`` (e.g. ascending tension) by MAC.

    Neighbouring elements must share the segment count; the shapes are compared with mass weighting.
    Tracked mode j starts as the j-th lowest mode of the first element.
    """
    n = np.asarray(result.segment_count)
    if np.any(n != n[0]):
        raise ValueError("segment_count is invalid for tracking: all elements of the sweep must share it")
    md = result.modes
    batch, count, size, _ = md.shapes.shape
    disc = discretise(int(n[0]), size=size)
    weight = jax.vmap(lambda c: mass_diagonal(c, disc).reshape(-1))(result.cable)
    order, mac = _track(jnp.asarray(md.shapes).reshape(batch, count, -1), weight)
    take = lambda a: jnp.take_along_axis(jnp.asarray(a), order, axis=1)  # noqa: E731
    return TrackedModes(order, take(md.frequency_hz), take(md.damping_ratio), take(md.kind), mac)


def _batched_response_traced(cable, tension_n, disc, excitation, sensors_m, sample_interval_s, sample_count, linear,
                             substeps, rho_inf, integrator, pulse_samples, batch_size, cable_axes):
    leaves, treedef = jax.tree_util.tree_flatten(cable)

    def one(swept_i, tension_i):
        swept_leaves = iter(swept_i)
        cable_i = jax.tree_util.tree_unflatten(
            treedef, [next(swept_leaves) if axis == 0 else leaf for leaf, axis in zip(leaves, cable_axes, strict=True)]
        )
        eq = equilibrium(cable_i, tension_i, disc)
        return response_at(cable_i, eq, disc, excitation, sensors_m, sample_interval_s, sample_count, linear,
                           substeps, rho_inf, integrator, pulse_samples)

    swept = [leaf for leaf, axis in zip(leaves, cable_axes, strict=True) if axis == 0]
    if batch_size is None:
        return jax.vmap(one)(swept, tension_n)
    # batch_size elements vmapped at a time, the groups looped over inside the program (1: no vmap at all,
    # so the integrators' matrix-vector products stay unbatched)
    return jax.lax.map(lambda args: one(*args), (swept, tension_n), batch_size=None if batch_size == 1 else batch_size)


_PROGRAMS: dict = {}


def clear_programs() -> None:
    """Forget the response programs `response_sweep` compiled (each holds its excitation as constants);
    with ``jax.clear_caches()`` this releases their memory mappings."""
    _PROGRAMS.clear()


def _constant_excitation_program(excitation, sensors, sample_interval_s):
    """A jitted `_batched_response` with the excitation, sensor positions and sample interval baked in as
    constants, one program per distinct value.

    Workaround: on the CPU backend (jax 0.10.2), the vmapped linearised response with the hammer and the
    sensor positions as traced arguments deadlocks in execution (reproducibly at 64 tensions: 0 % CPU in
    ``block_until_ready``); the same program with them as constants, or unbatched, runs.  A sweep shares
    one excitation and one set of sensors, so baking them in costs one compile per distinct test.
    """
    sensors = np.asarray(sensors, dtype=np.float64)
    key = (type(excitation).__name__, tuple(np.asarray(x).tobytes() for x in jax.tree_util.tree_leaves(excitation)),
           sensors.tobytes(), float(sample_interval_s))
    if key not in _PROGRAMS:
        fixed = jax.tree_util.tree_map(np.asarray, excitation)
        positions, interval = np.asarray(sensors), float(sample_interval_s)
        _PROGRAMS[key] = eqx.filter_jit(
            lambda cable, tension, disc, *rest: _batched_response_traced(cable, tension, disc, fixed, positions,
                                                                         interval, *rest))
    return _PROGRAMS[key]


def response_sweep(
    cable: Cable,
    tension_n,
    excitation=None,
    segment_count: int = 30,
    sensors_m=None,
    duration_s: float = 2.0,
    sample_rate_hz: float = 1000.0,
    linear: bool = False,
    substeps: int | None = None,
    rho_inf: float = 0.8,
    end_condition: EndCondition = "pinned",
    devices=None,
    integrator: str = "generalised-alpha",
    batch_size: int | None = None,
) -> Response:
    """`experiment.time_response` for ``B`` tensions (and any ``(B,)`` cable fields) in one vmapped program,
    sharded over ``devices`` along the batch axis.  Every leaf of the returned `Response` has a leading
    axis ``B``; ``ok (B,)`` flags each element's own failure (its signals are then not to be used).

    ``batch_size`` (static): vmap that many elements at a time and loop over the groups inside the
    program (`jax.lax.map`); None vmaps all at once.  On a CPU the per-element dense matrices of the
    integrators make wide batches memory-bound: the exponential integrator runs 2x faster with
    ``batch_size=1`` than vmapped 64 wide (benchmarks/RESULTS.md)."""
    tension = np.atleast_1d(np.asarray(tension_n, dtype=np.float64))
    if not isinstance(cable, Cable):
        raise TypeError(f"cable must be a jaxcable.Cable, not {type(cable).__name__}")
    leaves, treedef = jax.tree_util.tree_flatten(cable)  # (checked first: its fields set the batch size)
    host_leaves = [np.asarray(leaf) for leaf in leaves]
    batch = max([tension.size] + [leaf.size for leaf in host_leaves])
    if tension.shape not in ((1,), (batch,)):
        raise ValueError(f"tension_n of shape {tension.shape} is invalid: it must be a scalar or ({batch},)")
    tension = np.broadcast_to(tension, (batch,))
    if batch_size is not None and (int(batch_size) != batch_size or batch_size < 1):
        raise ValueError(f"batch_size={batch_size!r} is invalid: it must be None or an integer >= 1")
    disc, sample_count, sensors, substeps, pulse = check_test(cable, tension, excitation, segment_count, sensors_m,
                                                              duration_s, sample_rate_hz, substeps, rho_inf,
                                                              end_condition, integrator)
    broadcast_cable(cable, batch)  # checks every swept field's shape
    devices = list(jax.devices() if devices is None else devices)
    padded = -(-batch // len(devices)) * len(devices)
    take = np.minimum(np.arange(padded), batch - 1)
    cable_axes = tuple(0 if leaf.ndim == 1 else None for leaf in host_leaves)
    sharding = NamedSharding(Mesh(np.asarray(devices), ("batch",)), PartitionSpec("batch"))
    swept = [leaf[take] if axis == 0 else leaf for leaf, axis in zip(host_leaves, cable_axes, strict=True)]
    tension_b = jnp.asarray(tension[take])
    if len(devices) > 1:
        swept = [jax.device_put(leaf, sharding) if axis == 0 else leaf
                 for leaf, axis in zip(swept, cable_axes, strict=True)]
        tension_b = jax.device_put(tension_b, sharding)
    program = _constant_excitation_program(excitation, sensors, 1.0 / sample_rate_hz)
    out = program(
        jax.tree_util.tree_unflatten(treedef, swept), tension_b, disc, sample_count, bool(linear), substeps,
        float(rho_inf), integrator, pulse, None if batch_size is None else int(batch_size), cable_axes,
    )
    return jax.tree_util.tree_map(lambda a: a[:batch], out)
