"""Property tests (hypothesis) of the batched sweep over random *valid* configurations: tension, segment
count, EA, EI, span, damping and gravity on or off.  Whatever the configuration, an element reported ``ok``
has finite, positive, ascending frequencies and finite damping ratios in [0, 1) (to round-off); a resolved
mode has finite values even where its configuration failed; every failed configuration carries a reason.

All examples share one compiled program (6 configurations padded to 16 segments): the CI profile runs
``JAXCABLE_PROPERTY_EXAMPLES`` (default 25) batches in well under a minute; ``benchmarks/property_profile.py``
runs a long profile."""

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings, strategies as st

from jaxcable import Batching, Cable, batch_trace_count, sweep
from jaxcable.analyses.sweeps import configuration_reasons
from jaxcable.solvers.modal import MODE_RESOLVED

BATCH, SIZE, COUNT = 6, 16, 3
EXAMPLES = int(os.environ.get("JAXCABLE_PROPERTY_EXAMPLES", "25"))


def _log_uniform(low, high):
    return st.floats(np.log10(low), np.log10(high)).map(lambda e: float(10.0**e))


CONFIGURATION = st.fixed_dictionaries({
    "segment_count": st.integers(COUNT + 1, SIZE),
    "span_m": st.floats(1.0, 20.0),
    "axial_stiffness_n": _log_uniform(1e4, 1e8),
    "bending_stiffness_n_m2": _log_uniform(1e-3, 10.0),
    "gravity_m_s2": st.sampled_from([0.0, 9.81]),
    "axial_damping_n_s": st.one_of(st.just(0.0), _log_uniform(1e-2, 1e2)),
    "mass_damping_1_s": st.one_of(st.just(0.0), _log_uniform(1e-2, 5.0)),
    # the load-cell tension as a multiple of the lowest reachable one at full gravity (valid either way)
    "tension_ratio": _log_uniform(1.05, 1e3),
})


def _run(configurations):
    fields = {key: np.array([c[key] for c in configurations]) for key in configurations[0]}
    ratio, counts = fields.pop("tension_ratio"), fields.pop("segment_count")
    lowest = 0.5 * np.asarray(Cable().weight_per_length_n_m) * fields["span_m"]  # at 9.81 m/s^2
    return sweep(Cable(**fields), ratio * lowest, counts, COUNT, batching=Batching(chunk_size=BATCH, size=SIZE))


@pytest.mark.slow  # ~55 s of compiling on a 2-core machine; test_sweeps checks a batch against single calls
@settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(CONFIGURATION, min_size=BATCH, max_size=BATCH))
def test_every_element_is_finite_and_ascending_where_ok_and_has_a_reason_where_not(configurations):
    traced = batch_trace_count()
    result = _run(configurations)
    ok = np.asarray(result.ok)
    f, zeta = np.asarray(result.modes.frequency_hz), np.asarray(result.modes.damping_ratio)
    resolved = np.asarray(result.modes.status) == MODE_RESOLVED
    assert np.all(np.isfinite(f[resolved]) & (f[resolved] > 0)), "a resolved mode has no finite frequency"
    # passive dampers (C positive semidefinite) give zeta >= 0; a mode a damper does not touch (a transverse
    # mode of a taut cable with an axial damper, found by this test) has zeta = 0 to round-off: -3e-48
    assert np.all(np.isfinite(zeta[resolved]) & (zeta[resolved] >= -1e-12) & (zeta[resolved] < 1))
    assert np.all(np.diff(f[ok], axis=1) >= 0), "frequencies of an ok element are not ascending"
    assert np.all(resolved[ok]), "an ok element has a mode that is not resolved"
    event(f"{int((~ok).sum())} of {BATCH} configurations failed")  # --hypothesis-show-statistics
    reasons = configuration_reasons(result)
    for b in np.flatnonzero(~ok):
        assert reasons[b], f"configuration {configurations[b]} failed without a reason"
        event("failure: " + reasons[b].split(": ", 1)[-1].split(":")[0][:60])
    assert batch_trace_count() - traced <= 1  # one program for every example (traced by the first)
