"""Memory footprints of jaxcable's programs, estimated from their sizes before anything is compiled.

The coefficients are XLA's own accounting (``Compiled.memory_analysis()``: arguments, outputs and
temporaries) of the compiled programs on CPU, measured at several sizes (jaxcable 0.x, jax 0.10,
float64), rounded up, plus the host copies the commands make of the outputs:

* `modes_bytes`: equilibrium and modes of one configuration, ~9.0 kB per segment for 6 modes (at
  n = 100, 400, 1600: 9005, 8965, 8955 B), linear in the subspace width; the equilibrium alone is
  ~3.2 kB per segment, which the modes include.  Since the damped refinement's residual estimate
  (2026-12-21) 3 modes take 85,148 B at n = 12 and 678,620 B at n = 100 (7.1 and 6.8 kB per segment).
* `response_bytes`: one time response, per sample and segment ~137 B (linear) and ~400 B (nonlinear,
  generalised-alpha), plus the dense work on the (6 size)^2 state matrix (the linear response's
  eigen-decomposition and matrix exponential); the signals' host copies (numpy arrays, JSON or CSV text)
  add ~1 kB per sample.  The 3-D chain: ~150 B (linear) and ~600 B (nonlinear) per sample and
  segment, and the dense work on its (12 size)^2 state matrix.  (The nonlinear 3-D record took 2.75 kB
  per sample and segment while its propagator's Jacobian was a dense jacfwd and the sensors' vector
  field one vmap over all samples; 442,749 B in all at n = 8 and 101 samples since both changed.)

tests/test_footprint.py checks each estimate against ``memory_analysis`` of the real program: never
below it, and within a factor 3.
"""

from __future__ import annotations

from ..solvers.modal import subspace_width

__all__ = ["modes_bytes", "response_bytes"]

_MODES_PER_SEGMENT_PER_VECTOR = 800.0  # bytes per segment per Ritz vector (~9.0 kB / 14 vectors at 6 modes)
_MODES_PER_SEGMENT = 1000.0
#: bytes per sample and segment by (linear, coordinates per segment): the planar chain and the 3-D one, whose
#: nonlinear record keeps six coordinates per segment and their rates, twice the planar ones
_RESPONSE_PER_SAMPLE_SEGMENT = {(True, 3): 160.0, (False, 3): 450.0, (True, 6): 320.0, (False, 6): 600.0}
_RESPONSE_HOST_PER_SAMPLE = 1000.0
_RESPONSE_PER_STATE_SQUARED = 40.0  # the dense eigen / expm work on the (2 width size)^2 system


def modes_bytes(segment_count: int, count: int, configurations: int = 1, tangents: int = 0) -> float:
    """Bytes to compute equilibrium and ``count`` modes of ``configurations`` configurations at once,
    each carrying ``tangents`` forward-mode tangents (a Jacobian in parameters)."""
    width = subspace_width(count, segment_count)
    per = segment_count * (_MODES_PER_SEGMENT_PER_VECTOR * width + _MODES_PER_SEGMENT)
    return float(per) * configurations * (1 + tangents)


def response_bytes(segment_count: int, sample_count: int, linear: bool, width: int = 3) -> float:
    """Bytes of one time response of ``sample_count`` samples on ``segment_count`` segments of a chain with
    ``width`` coordinates per segment (3 planar, 6 in 3-D), host copies of the signals included."""
    device = _RESPONSE_PER_SAMPLE_SEGMENT[bool(linear), int(width)] * segment_count
    fixed = _RESPONSE_PER_STATE_SQUARED * (2 * width * segment_count) ** 2
    return float(sample_count) * (device + _RESPONSE_HOST_PER_SAMPLE) + fixed
