"""Virtual experiments, jitted: the hammer and release tests of the paper and the modal test built on them.

`time_response` pre-tensions the cable to the target load-cell reading, applies an excitation — a
`Hammer`, a `Release` (experiment B: a weight hung at midspan, its string cut at t = 0) or
`InitialFields` — and returns the sampled sensor signals, nonlinear (`dynamics.simulate`) or linearised
(`dynamics.linear_response`).  `modal_test` runs a hammer test, forms H1 FRFs of the accelerations,
identifies modes by LSCF and compares them with the eigen-analysis at the same equilibrium.

Configuration errors raise one-line ValueErrors before anything is traced; one program is compiled per
(segment count, sample count, method, integrator, substeps, samples covering the hammer pulse, sensor
count, excitation kind).
"""

from __future__ import annotations

from dataclasses import dataclass

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .cable import Cable
from .dynamics import INTEGRATORS, Response, linear_response, pulse_sample_count, resolve_substeps, simulate
from .identify import IdentifiedModes, Stabilisation, frf_h1, identify_modes, stabilisation
from .loads import Hammer, as_excitation, check_position
from .modal import Modes, modes
from .model import Discretisation, EndCondition, discretise
from .statics import Equilibrium, check_tension, equilibrium

__all__ = [
    "paper_sensors_m",
    "time_response",
    "response_at",
    "check_sampling",
    "check_test",
    "check_band",
    "ModalTest",
    "modal_test",
]


def paper_sensors_m(cable: Cable) -> np.ndarray:
    """The paper's accelerometer positions as arclengths from the left support [m]: midspan (which is
    also 1.8 m from the right end of the 3.6 m cable) and 0.3 m from the right end."""
    span = float(np.asarray(cable.span_m))
    return np.array([0.5 * span, span - 0.3])


def check_sampling(duration_s: float, sample_rate_hz: float) -> int:
    """Sample count ``round(duration * rate) + 1``; ValueError for a bad duration or rate."""
    if not (np.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise ValueError(f"sample_rate_hz={sample_rate_hz!r} is invalid: it must be a positive number")
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s={duration_s!r} is invalid: it must be a positive number of seconds")
    count = int(round(duration_s * sample_rate_hz)) + 1
    if count < 8:
        raise ValueError(f"duration_s={duration_s!r} is invalid: it holds fewer than 8 samples at {sample_rate_hz} Hz")
    return count


def response_at(
    cable: Cable,
    eq: Equilibrium,
    disc: Discretisation,
    excitation,
    sensors_m,
    sample_interval_s,
    sample_count: int,
    linear: bool = False,
    substeps: int | None = None,
    rho_inf: float = 0.8,
    integrator: str = "generalised-alpha",
    pulse_samples: int | None = None,
) -> Response:
    """The response to ``excitation`` of the cable pre-tensioned to ``eq`` (unbatched, un-jitted; the
    arguments after ``linear`` are those of `dynamics.simulate`)."""
    excitation = as_excitation(excitation)
    hammer = excitation.pulse
    y0, start_ok = excitation.initial_state(cable, eq, disc)
    if linear:
        response = linear_response(cable, eq, disc, y0, sensors_m, sample_interval_s, sample_count, hammer)
    else:
        response, _ = simulate(cable, eq, disc, y0, sensors_m, sample_interval_s, sample_count, hammer, substeps,
                               rho_inf, integrator, pulse_samples)
    return eqx.tree_at(lambda r: r.ok, response, response.ok & start_ok)


@eqx.filter_jit
def _time_response(cable, tension_n, disc, excitation, sensors_m, sample_interval_s, sample_count, linear,
                   substeps, rho_inf, integrator, pulse_samples):
    eq = equilibrium(cable, tension_n, disc)
    return response_at(cable, eq, disc, excitation, sensors_m, sample_interval_s, sample_count, linear,
                       substeps, rho_inf, integrator, pulse_samples)


def check_test(cable, tension_n, excitation, segment_count, sensors_m, duration_s, sample_rate_hz, substeps,
               rho_inf, end_condition, integrator="generalised-alpha"):
    """Validate a virtual test before anything is traced; returns (discretisation, sample count, sensor
    arclengths ``(k,)`` as numpy, steps per sample, samples covering the hammer pulse)."""
    if not isinstance(cable, Cable):
        raise TypeError(f"cable must be a jaxcable.Cable, not {type(cable).__name__}")
    disc = discretise(segment_count, end_condition=end_condition)
    cable.validate()
    if tension_n is not None:  # None: a test set up for tensions checked elsewhere (a batch)
        check_tension(cable, tension_n)
    sample_count = check_sampling(duration_s, sample_rate_hz)
    substeps = resolve_substeps(integrator, substeps)
    if not 0.0 <= rho_inf <= 1.0:
        raise ValueError(f"rho_inf={rho_inf!r} is invalid: it must lie in [0, 1]")
    sensors = paper_sensors_m(cable) if sensors_m is None else np.atleast_1d(np.asarray(sensors_m, dtype=float))
    check_position("sensor position_m", sensors, cable)
    excitation = as_excitation(excitation)
    excitation.check(cable, disc)
    pulse = pulse_sample_count(excitation.pulse, 1.0 / sample_rate_hz)
    return disc, sample_count, sensors, substeps, pulse


def check_band(band_hz, sample_rate_hz: float) -> tuple[float, float]:
    """(low, high) [Hz]; ValueError unless 0 <= low < high <= sample_rate_hz / 2."""
    lo, hi = band_hz
    if not (0 <= lo < hi <= 0.5 * sample_rate_hz):
        raise ValueError(f"band_hz={tuple(band_hz)!r} is invalid: it must satisfy 0 <= low < high <= sample rate / 2")
    return lo, hi


def time_response(
    cable: Cable,
    tension_n: float,
    excitation=None,
    segment_count: int = 30,
    sensors_m=None,
    duration_s: float = 2.0,
    sample_rate_hz: float = 1000.0,
    linear: bool = False,
    substeps: int | None = None,
    rho_inf: float = 0.8,
    end_condition: EndCondition = "pinned",
    integrator: str = "generalised-alpha",
) -> Response:
    """Sensor signals of the cable tensioned to ``tension_n`` [N] and excited by ``excitation`` (a `Hammer`
    from `jaxcable.hammer`, a `Release`, `InitialFields`, or None for rest), ``duration_s`` [s] sampled at
    ``sample_rate_hz`` [Hz] at ``sensors_m`` (arclengths [m], default `paper_sensors_m`).

    ``linear=True`` gives the modal-superposition response of the linearised system instead of the
    nonlinear solution by ``integrator`` (``"generalised-alpha"``, the robust default, or
    ``"exponential"``, faster and more accurate at the small amplitudes of a hammer test; see
    `dynamics.simulate`) with ``substeps`` steps per sample (default 4 for generalised-alpha, 1 for
    exponential; spectral radius ``rho_inf`` for generalised-alpha).
    """
    disc, sample_count, sensors, substeps, pulse = check_test(cable, tension_n, excitation, segment_count,
                                                              sensors_m, duration_s, sample_rate_hz, substeps,
                                                              rho_inf, end_condition, integrator)
    if linear:  # no integrator setting enters the linearised response: one program serves them all
        substeps, rho_inf, integrator, pulse = 1, 0.8, INTEGRATORS[0], 0
    return _time_response(
        cable, jnp.float64(tension_n), disc, excitation, jnp.asarray(sensors), jnp.float64(1.0 / sample_rate_hz),
        sample_count, bool(linear), substeps, float(rho_inf), integrator, pulse,
    )


@dataclass(frozen=True)
class ModalTest:
    """A virtual hammer modal test: the `Response`, the stabilisation diagram (with its FRFs), the
    identified modes, the model's modes at the same equilibrium, and for each model mode in the band the
    nearest identified one (``matched (m,)`` index, -1 where none lies within 2 %)."""

    response: Response
    diagram: Stabilisation
    identified: IdentifiedModes
    model: Modes
    matched: np.ndarray


@eqx.filter_jit
def _modal_test_run(cable, tension_n, disc, excitation, sensors_m, sample_interval_s, sample_count, linear,
                    integrator, pulse_samples, model_count):
    """The hammer test's response and the model's modes, from one equilibrium."""
    eq = equilibrium(cable, tension_n, disc)
    response = response_at(cable, eq, disc, excitation, sensors_m, sample_interval_s, sample_count, linear,
                           integrator=integrator, pulse_samples=pulse_samples)
    return response, modes(cable, eq, disc, model_count)


def modal_test(
    cable: Cable,
    tension_n: float,
    excitation: Hammer,
    segment_count: int = 30,
    sensors_m=None,
    duration_s: float = 4.0,
    sample_rate_hz: float = 1000.0,
    band_hz=(1.0, 25.0),
    orders=range(4, 41, 2),
    window_decay_1_s: float | None = None,
    linear: bool = False,
    model_count: int = 8,
    integrator: str = "generalised-alpha",
    end_condition: EndCondition = "pinned",
) -> ModalTest:
    """Hammer test -> H1 FRFs of the accelerations -> LSCF stabilisation diagram -> modes, compared with
    the eigen-analysis at the same equilibrium (solved once for both).  The exponential window defaults
    to a decay to 1 % at the end of the record (its damping is removed from the identified poles)."""
    if not isinstance(excitation, Hammer):
        raise TypeError(f"excitation must be a Hammer for a modal test, not {type(excitation).__name__}")
    disc, sample_count, sensors, _, pulse = check_test(cable, tension_n, excitation, segment_count, sensors_m,
                                                       duration_s, sample_rate_hz, None, 0.8, end_condition,
                                                       integrator)
    lo, hi = check_band(band_hz, sample_rate_hz)
    if linear:
        integrator, pulse = INTEGRATORS[0], 0
    count = min(model_count, segment_count - 1)
    response, model = _modal_test_run(cable, jnp.float64(tension_n), disc, excitation, jnp.asarray(sensors),
                                      jnp.float64(1.0 / sample_rate_hz), sample_count, bool(linear), integrator,
                                      pulse, int(count))
    decay = np.log(100.0) / duration_s if window_decay_1_s is None else float(window_decay_1_s)
    frf = frf_h1(np.asarray(response.force_n), np.asarray(response.acceleration_m_s2),
                 1.0 / sample_rate_hz, decay)
    diagram = stabilisation(frf, band_hz, orders)
    found = identify_modes(diagram)
    model_f = np.asarray(model.frequency_hz)
    matched = np.full(count, -1)
    for i, f in enumerate(model_f):
        if found.frequency_hz.size and lo <= f <= hi:
            j = int(np.argmin(np.abs(found.frequency_hz - f)))
            if abs(found.frequency_hz[j] - f) <= 0.02 * f:
                matched[i] = j
    return ModalTest(response, diagram, found, model, matched)
