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

import dataclasses
import sys
import time
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..physics.cable import Cable
from ..physics.chains import PLANAR, Chain, PlanarChain
from ..physics.model import MAX_SEGMENTS, EndCondition, discretise, mass_diagonal
from ..physics.rig import Rig
from ..physics.supports import check_support_masses
from ..runtime.memory import available_memory_bytes, check_memory
from ..solvers.dynamics import Record, Response
from ..solvers.modal import MODE_RESOLVED, MODE_STATUS, Modes
from ..solvers.statics import Equilibrium, check_tension, equilibrium, minimum_tension_n
from .batching import Batching, broadcast_cable, check_batching, plan_batch, run_batch
from .experiment import prepare_test, response_at
from .footprint import modes_bytes
from .problem import AbstractProblem
from .solve import modal_problem

__all__ = ["Sweep", "sweep", "configuration_reasons", "equilibrium_failure", "memory_batching",
           "broadcast_cable", "track_modes", "TrackedModes", "progress_bar", "response_sweep",
           "ResponseProblem",
           "response_problem", "validate_sweep"]


class Sweep(eqx.Module):
    """Results of a batch of ``B`` configurations (every leaf has a leading axis ``B``).

    Attributes:
        tension_n: ``(B,)`` target load-cell tensions [N].
        segment_count: ``(B,)`` segment counts.
        cable: the per-element `Cable` (each field ``(B,)``).
        equilibrium: batched `Equilibrium` (coordinates padded to ``size``).
        modes: batched `Modes` with ``(B, count)`` fields.
        ok: ``(B,)`` True where the equilibrium converged and all ``count`` modes are valid.
        frequency_gradient: ``(B, P, count)`` d f / d parameter for the sweep's ``gradients`` [Hz per SI
            unit], or None when none were asked for.
    """

    tension_n: jax.Array
    segment_count: jax.Array
    cable: Cable
    equilibrium: Equilibrium
    modes: Modes
    ok: jax.Array
    frequency_gradient: jax.Array | None = None


def progress_bar(label: str, stream=None, clock=time.perf_counter) -> Callable[[int, int], None]:
    """A progress callback ``(done, total)`` drawing a one-line bar on stderr with the elapsed time, the
    throughput (configurations or samples per second) and an estimate of the time left: from the first
    chunk alone (compilation included, so an upper bound) until a second chunk has run, then from the
    chunks after the first (the compiled program's pace)."""
    stream = sys.stderr if stream is None else stream
    start = clock()
    first: list = []  # (time, done) when the first chunk finished

    def show(done: int, total: int) -> None:
        now = clock()
        width = 30
        filled = int(width * done / max(total, 1))
        timing = f" {_duration(now - start)}"
        if 0 < done < total:
            if not first:
                first.append((now, done))
            t1, d1 = first[0]
            rate = (done - d1) / (now - t1) if done > d1 and now > t1 else done / max(now - start, 1e-9)
            timing += f", {rate:.3g}/s, ~{_duration((total - done) / max(rate, 1e-12))} left"
        elif done >= total and now > start:
            timing += f", {done / (now - start):.3g}/s"
        end = "\n" if done >= total else ""
        stream.write(f"\r{label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}{timing}{end}")
        stream.flush()

    return show


def _duration(seconds: float) -> str:
    """``42 s``, ``3.5 min``, ``2.1 h``."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.1f} min" if seconds < 7200 else f"{seconds / 3600:.1f} h"


def validate_sweep(cable: Cable, tension_n: np.ndarray, counts: np.ndarray, count: int, size: int) -> None:
    """One-line ValueErrors for a modal study's configuration (segment counts, padded size, mode count,
    cable values, tensions), before anything is traced."""
    if not isinstance(cable, Cable):
        raise TypeError(f"cable must be a jaxcable.Cable, not {type(cable).__name__}")
    bad = (counts < 2) | (counts > MAX_SEGMENTS) | (counts != np.round(counts))
    if np.any(bad):
        value = counts[bad][0].item()
        value = int(value) if value == int(value) else value
        raise ValueError(f"segment_count={value!r} is invalid: it must be an integer from 2 to {MAX_SEGMENTS:,}")
    if size < counts.max():
        raise ValueError(f"size={size!r} is invalid: it must be >= the largest segment count {int(counts.max())}")
    if int(count) != count or count < 1 or count > counts.min() - 1:
        raise ValueError(f"count={count!r} is invalid: it must be an integer in [1, {int(counts.min()) - 1}] "
                         f"(a {int(counts.min())}-segment chain resolves {int(counts.min()) - 1} transverse modes)")
    cable.validate()
    check_support_masses(cable, size)
    check_tension(cable, tension_n)


def sweep(
    cable: Cable,
    tension_n,
    segment_count=30,
    count: int = 6,
    *,
    end_condition: EndCondition = "pinned",
    gradients: tuple[str, ...] = (),
    batching: Batching | None = None,
) -> Sweep:
    """Equilibrium and the ``count`` lowest transverse modes of ``B`` configurations.

    Args:
        cable: a `Cable` whose fields are scalars (shared) or ``(B,)`` arrays (swept).
        tension_n: ``(B,)`` or scalar target load-cell tensions [N].
        segment_count: ``(B,)`` or scalar segment counts; mixed counts are padded to ``batching.size``
            (default the largest count).
        count: modes per configuration (at most the smallest segment count - 1).
        batching: how the batch runs (`Batching`: chunks of ``chunk_size`` configurations, made smaller
            where memory is short; ``progress``, e.g. `progress_bar`; ``devices``; the padded ``size``).
        gradients: ``"tension_n"`` and / or `Cable` field names: also return each frequency's gradient
            with respect to them (`GradientProblem`: forward mode, the tangents ride on the one solve).

    Config errors raise ValueError before tracing.  Per-element failures appear in ``Sweep.ok``,
    ``equilibrium.converged`` and ``modes.valid`` (their numbers are not to be used).  The batching itself
    (broadcasting, chunks, padding, sharding, progress) is `jaxcable.analyses.batching`'s.
    """
    batching = check_batching(batching)
    batch = plan_batch(cable, tension_n, segment_count)
    counts = batch.segment_count
    size = int(counts.max()) if batching.size is None else batching.size
    validate_sweep(cable, batch.tension_n, counts, count, size)
    gradients = tuple(gradients)
    per_configuration = modes_bytes(size, int(count)) * (1 + len(gradients))  # a tangent per parameter
    batching = memory_batching(batching, per_configuration, f"segment_count={size!r}", batch.size)
    out = run_batch(modal_problem(size, count, end_condition, gradients), batch, batching)
    result, gradient = out if gradients else (out, None)
    eq, md = result.equilibrium, result.modes
    ok = np.asarray(eq.converged) & np.all(np.asarray(md.valid), axis=-1)
    return Sweep(jnp.asarray(batch.tension_n), jnp.asarray(counts.astype(np.int32)), batch.wide_cable(), eq, md,
                 jnp.asarray(ok), None if gradient is None else jnp.asarray(gradient))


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


def memory_batching(batching: Batching, per_configuration_bytes: float, request: str, total: int) -> Batching:
    """``batching`` with its chunk (of a batch of ``total``) made smaller where that many configurations
    would not fit in memory at once; ValueError naming ``request`` when not even one configuration fits."""
    check_memory(per_configuration_bytes, request)
    fits = int(available_memory_bytes() // max(per_configuration_bytes, 1.0))
    chunk = total if batching.chunk_size is None else batching.chunk_size
    return dataclasses.replace(batching, chunk_size=max(1, min(chunk, fits)))


#: A failed equilibrium at a tension below this multiple of the least reachable one is reported as slack.
SLACK_FACTOR = 1.5


def equilibrium_failure(steps, tension_n=None, minimum_tension_n=None) -> str:
    """The reason given for an equilibrium that did not converge after ``steps`` Newton steps; with the
    cable tension and the least reachable one [N] (`solvers.statics.minimum_tension_n`), a tension within
    `SLACK_FACTOR` of it is named as the cause (the paper cable fails at a 5 N reading: a cable tension
    1.09 times its 4.68 N)."""
    reason = f"the equilibrium (Newton on the load-cell tension) did not converge in {int(steps)} steps"
    if tension_n is None or minimum_tension_n is None:
        return reason
    ratio = float(tension_n) / float(minimum_tension_n)
    if ratio >= SLACK_FACTOR:
        return reason
    return (f"{reason}: at {float(tension_n):.4g} N the cable hangs nearly slack (a hanging cable's end carries at "
            f"least half its weight, {float(minimum_tension_n):.4g} N, and this is {ratio:.2f} times that); "
            "raise the tension")


def configuration_reasons(result: Sweep) -> list[str]:
    """Per configuration, why it failed (``""`` where ``ok``): the equilibrium, or each mode without values
    with its `MODE_STATUS` reason, e.g. ``"mode 3: overdamped: ..."``."""
    converged = np.asarray(result.equilibrium.converged)
    status = np.asarray(result.modes.status)
    minimum = np.broadcast_to(np.asarray(minimum_tension_n(result.cable)), converged.shape)
    reasons = []
    for b in range(converged.size):
        if not converged[b]:
            reasons.append(equilibrium_failure(np.asarray(result.equilibrium.steps)[b],
                                               np.asarray(result.tension_n)[b], np.asarray(minimum)[b]))
            continue
        failed = np.flatnonzero(status[b] != MODE_RESOLVED)
        groups = {}
        for j in failed:
            groups.setdefault(int(status[b, j]), []).append(str(j + 1))
        reasons.append("; ".join(f"mode{'s' if len(m) > 1 else ''} {', '.join(m)}: {MODE_STATUS[code]}"
                                 for code, m in groups.items()))
    return reasons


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


def _frozen(value):
    """A hashable copy of a numpy value: nested tuples of Python numbers."""
    value = np.asarray(value).tolist()
    freeze = lambda v: tuple(freeze(x) for x in v) if isinstance(v, list) else v  # noqa: E731
    return freeze(value)


class ResponseProblem(AbstractProblem):
    """`experiment.time_response` of one configuration as a problem of the batching engine.

    The excitation and the sensor positions are arrays, traced and shared by every element of the batch,
    so one program serves every hammer and every sensor layout of a record; the settings that set shapes
    or pick code (size, rig, solver with its substeps, pulse length, directions, chain) are static."""

    size: int = eqx.field(static=True)
    rig: Rig = eqx.field(static=True)
    excitation: object
    sensors_m: jax.Array
    solver: object = eqx.field(static=True)
    pulse_samples: int | None = eqx.field(static=True)
    directions: tuple = eqx.field(static=True, default=((0.0, 1.0, 0.0),))
    chain: Chain = eqx.field(static=True, default=PlanarChain())

    def __call__(self, cable: Cable, tension_n, segment_count) -> Response:
        disc = discretise(segment_count, size=self.size, end_condition=self.rig.end_condition)
        eq = equilibrium(cable, tension_n, disc)
        directions = np.broadcast_to(np.asarray(self.directions), (self.sensors_m.shape[0], 3))
        record = Record(self.sensors_m, self.rig.sample_interval_s, self.rig.sample_count, directions,
                        self.pulse_samples)
        return response_at(cable, eq, disc, self.excitation, record, self.solver, self.chain)


def response_sweep(
    cable: Cable,
    tension_n,
    excitation=None,
    segment_count: int = 30,
    rig: Rig | None = None,
    solver=None,
    chain: Chain = PLANAR,
    batching: Batching | None = None,
) -> Response:
    """`experiment.time_response` for ``B`` tensions (and any ``(B,)`` cable fields) in one vmapped program,
    run as ``batching`` says (`Batching`: chunks, devices, progress); ``chain``: `PlanarChain()` or `SpatialChain()` (as
    `time_response`).
    Every leaf of the returned `Response` has a leading axis ``B``; ``ok (B,)`` flags each element's own
    failure (its signals are then not to be used).

    ``batching.batch_size`` (static): vmap that many elements at a time and loop over the groups inside
    the program (`jax.lax.map`); None vmaps all at once.  On a CPU the per-element dense matrices of the
    integrators make wide batches memory-bound: the exponential integrator runs faster with
    ``batch_size=1`` than vmapped wide (benchmarks/DECISIONS.md#response-batch-size)."""
    batching = check_batching(batching)
    batch = plan_batch(cable, tension_n, segment_count)
    check_tension(cable, batch.tension_n)
    problem = response_problem(cable, excitation, segment_count, rig, solver, chain)
    return run_batch(problem, batch, batching)


def response_problem(cable: Cable, excitation=None, segment_count: int = 30, rig: Rig | None = None, solver=None,
                     chain: Chain = PLANAR) -> ResponseProblem:
    """The validated `ResponseProblem` of a virtual test (arguments as `response_sweep`), for
    `batching.run_batch` over any batch of tensions and cables (which it does not check)."""
    test = prepare_test(cable, None, excitation, segment_count, rig, solver, chain)
    excitation = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=jnp.float64), excitation)
    return ResponseProblem(test.disc.size, test.rig, excitation, jnp.asarray(test.sensors_m, dtype=jnp.float64),
                           test.solver, test.pulse_samples,
                           _frozen(test.directions), test.chain)
