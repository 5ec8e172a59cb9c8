"""Batched sweeps: equal to single-configuration calls, one trace for mixed segment counts, per-element
failure flags, chunking, sharding over two (virtual) devices, and MAC tracking through the crossover."""

import json
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcable import Batching, Cable, ModesProblem, batch_trace_count, plan_batch, run_batch, solve_modes
from jaxcable.analyses.sweeps import sweep, track_modes
from jaxcable.solvers.modal import ANTISYMMETRIC, SYMMETRIC

RTOL = 1e-9


def test_batch_of_tensions_and_cable_parameters_equals_single_calls():
    tension = np.array([60.0, 91.4, 230.8, 400.0])
    ea = np.array([5.42e6, 2e6, 1e6, 5e5])  # a swept cable field
    cable = Cable(axial_stiffness_n=ea, axial_damping_n_s=0.5)
    result = sweep(cable, tension, 20, count=4)
    assert np.all(np.asarray(result.ok))
    for b in range(tension.size):
        single = solve_modes(Cable(axial_stiffness_n=ea[b], axial_damping_n_s=0.5), tension[b], 20, 4)
        np.testing.assert_allclose(result.modes.frequency_hz[b], single.modes.frequency_hz, rtol=RTOL)
        np.testing.assert_allclose(result.modes.damping_ratio[b], single.modes.damping_ratio, rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(result.equilibrium.stretch_m[b], single.equilibrium.stretch_m, rtol=RTOL)
        np.testing.assert_array_equal(result.modes.kind[b], single.modes.kind)


@pytest.mark.slow
def test_mixed_segment_counts_run_in_one_trace_and_equal_per_n_results():
    counts = np.array([5, 24])
    cable = Cable(bending_damping_n_m2_s=1e-3)
    jax.clear_caches()  # this worker may have traced the program in an earlier module
    before = batch_trace_count()
    padded = sweep(cable, 140.6, counts, count=4, batching=Batching(size=24))
    again = sweep(cable, 300.0, counts[::-1], count=4, batching=Batching(size=24))  # other values, same program
    assert batch_trace_count() - before == 1
    assert np.all(np.asarray(padded.ok)) and np.all(np.asarray(again.ok))
    for i, n in enumerate(counts):
        single = solve_modes(cable, 140.6, int(n), 4)
        np.testing.assert_allclose(padded.modes.frequency_hz[i], single.modes.frequency_hz, rtol=RTOL)
        np.testing.assert_allclose(padded.modes.damping_ratio[i], single.modes.damping_ratio, rtol=RTOL)
        np.testing.assert_allclose(padded.equilibrium.sag_m[i], single.equilibrium.sag_m, rtol=RTOL)


@pytest.mark.slow
def test_chunks_reuse_one_program_and_match_an_unchunked_run():
    tension = np.linspace(80.0, 420.0, 10)
    jax.clear_caches()
    before = batch_trace_count()
    calls = []
    chunked = sweep(Cable(), tension, 12, 3,
                    batching=Batching(chunk_size=4, progress=lambda done, total: calls.append((done, total))))
    assert batch_trace_count() - before == 1  # 3 chunks (last one padded), one trace
    assert calls == [(0, 10), (4, 10), (8, 10), (10, 10)]  # a start, then once per chunk (the padded tail
    # counted as its real 2)
    whole = sweep(Cable(), tension, 12, 3)
    # two programs (batches of 4 and 10): a vmapped Newton runs until its slowest element converges, so an
    # element may take one more step in the larger batch; both stop within the solvers' 1e-10 tolerance
    # (measured: 6e-12 under the suite's compile options, 1e-12 under XLA's defaults)
    np.testing.assert_allclose(chunked.modes.frequency_hz, whole.modes.frequency_hz, rtol=1e-10)


@pytest.mark.slow
def test_a_failing_element_is_flagged_and_does_not_disturb_the_others():
    tension = jnp.array([91.4, jnp.nan, 350.0])  # NaN bypasses validation on purpose: the solver must flag it
    counts = jnp.full(3, 12, dtype=jnp.int32)
    result = run_batch(ModesProblem(12, 3), plan_batch(Cable(), tension, counts))  # the engine, unvalidated
    eq, md = result.equilibrium, result.modes
    assert list(np.asarray(eq.converged)) == [True, False, True]
    assert not np.any(np.asarray(md.valid[1]))
    assert np.all(np.asarray(md.valid)[[0, 2]])
    np.testing.assert_allclose(md.frequency_hz[2], solve_modes(Cable(), 350.0, 12, 3).modes.frequency_hz, rtol=RTOL)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"tension_n": [100.0, -1.0]}, "tension_n=-1.0"),
        ({"tension_n": 100.0, "segment_count": [10, 1]}, "segment_count=1"),
        ({"tension_n": 100.0, "count": 10}, "count=10"),
        ({"tension_n": [1.0, 2.0, 3.0], "segment_count": [10, 12]}, "batch length"),
    ],
)
def test_bad_configurations_fail_before_tracing(kwargs, message):
    with pytest.raises(ValueError, match=message):
        sweep(Cable(), kwargs.pop("tension_n"), **{"segment_count": 10, **kwargs})


@pytest.mark.slow  # its own sweep program (~30 s of compiling on a 2-core machine)
def test_tracking_keeps_mode_identity_through_the_sag_crossover():
    tension = np.linspace(120.0, 400.0, 41)
    result = sweep(Cable(), tension, 24, 4)
    sorted_kind = np.asarray(result.modes.kind)
    # the sorted order changes: the first symmetric and antisymmetric modes cross inside the range
    assert sorted_kind[0, 0] == ANTISYMMETRIC and sorted_kind[-1, 0] == SYMMETRIC
    tracked = track_modes(result)
    kind = np.asarray(tracked.kind)
    assert np.all(kind == kind[0])  # every tracked mode keeps its label
    assert np.min(np.asarray(tracked.mac)) > 0.9
    f = np.asarray(tracked.frequency_hz)
    assert np.max(np.abs(np.diff(f, axis=0)) / f[:-1]) < 0.05  # continuous branches, no jumps


@pytest.mark.slow
def test_two_devices_give_the_same_results_as_one(tmp_path):
    script = textwrap.dedent(
        """
        import json, sys
        import jax, numpy as np
        import jaxcable as jc
        from jaxcable.analyses.sweeps import sweep
        assert len(jax.devices()) == 2, jax.devices()
        t = np.linspace(80.0, 400.0, 6)
        two = sweep(jc.Cable(), t, 10, 3, batching=jc.Batching(chunk_size=3))
        one = sweep(jc.Cable(), t, 10, 3, batching=jc.Batching(chunk_size=3, devices=jax.devices()[:1]))
        json.dump({"two": np.asarray(two.modes.frequency_hz).tolist(),
                   "one": np.asarray(one.modes.frequency_hz).tolist()}, sys.stdout)
        """
    )
    # on top of the suite's fast-compile flags (tests/conftest.py), which the subprocess inherits
    flags = (os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2").strip()
    env = dict(os.environ, XLA_FLAGS=flags, JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    # equal to round-off: XLA may vectorise a half-size shard's arithmetic differently (seen: 4e-12)
    np.testing.assert_allclose(out["two"], out["one"], rtol=1e-10)

