"""Virtual experiments, jitted: the hammer and release tests of the paper and the modal test built on them.

`time_response` pre-tensions the cable to the target load-cell reading, applies an `Excitation` — a
`Hammer`, a `Release` (experiment B: a weight hung at midspan, its string cut at t = 0),
`InitialFields` or `Rest` — and returns the sampled sensor signals, nonlinear (`dynamics.simulate`, by an
integrator instance) or linearised (`dynamics.linear_response`).  `modal_test` runs a hammer test, forms
H1 FRFs of the accelerations, identifies modes by LSCF and compares them with the eigen-analysis at the
same equilibrium.  What is recorded and how the cable is held is a `Rig`.

Configuration errors raise one-line ValueErrors before anything is traced (`prepare_test`, once per
call); one program is compiled per (segment count, rig, method, integrator, substeps, samples covering
the hammer pulse, excitation kind).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..physics.cable import Cable
from ..physics.chains import PLANAR, Chain, PlanarChain, check_chain
from ..physics.model import Discretisation, discretise
from ..physics.rig import Rig
from ..physics.supports import check_support_masses
from ..runtime.inputs import check_integer
from ..runtime.memory import check_memory
from ..runtime.programs import stored_program
from ..solvers.dynamics import (
    LinearResponse,
    Record,
    Response,
    check_propagator_step,
    linear_response,
    pulse_sample_count,
    pulse_steps_per_sample,
    resolve_substeps,
    simulate,
)
from ..solvers.integrators import GeneralisedAlpha
from ..solvers.loads import as_excitation
from ..solvers.modal import Modes, modes
from ..solvers.spatial_modes import SpatialModes, out_of_plane_modes
from ..solvers.statics import Equilibrium, check_tension, equilibrium
from .footprint import response_bytes
from .identify import IdentifiedModes, Stabilisation, frf_h1, identify_modes, stabilisation

__all__ = [
    "time_response",
    "response_at",
    "PreparedTest",
    "prepare_test",
    "run_test",
    "run_spatial_test",
    "check_band",
    "check_identifiable",
    "MIN_PULSE_SAMPLES",
    "ModalTest",
    "FamilyTest",
    "Identification",
    "modal_test",
]


def response_at(
    cable: Cable,
    eq: Equilibrium,
    disc: Discretisation,
    excitation,
    record: Record,
    solver=None,
    chain: Chain | None = None,
) -> Response:
    """The response to ``excitation`` of the cable pre-tensioned to ``eq``, recorded as ``record`` says
    (unbatched, un-jitted): by `dynamics.simulate` with the integrator instance ``solver`` (default
    generalised-alpha), or by `dynamics.linear_response` for ``LinearResponse()``; the `Chain` that moves
    defaults to the planar model."""
    excitation = as_excitation(excitation)
    chain = PlanarChain() if chain is None else chain
    hammer = excitation.pulse
    y0, start_ok = excitation.initial_state(cable, eq, disc, chain)
    if isinstance(solver, LinearResponse):
        response = linear_response(cable, eq, disc, y0, record, hammer, solver, chain)
    else:
        response, _ = simulate(cable, eq, disc, y0, record, hammer, solver, chain)
    return eqx.tree_at(lambda r: r.ok, response, response.ok & start_ok)


@dataclass(frozen=True)
class PreparedTest:
    """A validated virtual test: the discretisation, the rig, the channels' sensor arclengths ``(k,)`` [m],
    the solver instance (an integrator or `LinearResponse`), its steps per sample, the samples covering
    the hammer pulse, the channels' unit directions ``(k, 3)`` and the `Chain` that moves (all static; for
    the linearised response the step settings are fixed, since none of them enters it)."""

    disc: Discretisation
    rig: Rig
    sensors_m: np.ndarray
    solver: object
    substeps: int
    pulse_samples: int
    directions: np.ndarray
    chain: Chain

    @property
    def linear(self) -> bool:
        """Whether the solver is the linearised response."""
        return isinstance(self.solver, LinearResponse)

    @property
    def record(self) -> Record:
        """The `dynamics.Record` of the rig's channels and samples."""
        return Record(jnp.asarray(self.sensors_m), jnp.float64(self.rig.sample_interval_s), self.rig.sample_count,
                      jnp.asarray(self.directions), self.pulse_samples)


def prepare_test(cable: Cable, tension_n, excitation, segment_count: int, rig: Rig | None = None,
                 solver=None, chain: Chain = PLANAR) -> PreparedTest:
    """Validate a virtual test before anything is traced (``tension_n=None``: the tensions are checked
    elsewhere, as for a batch).  ``chain``: `PlanarChain` or `SpatialChain` (`jaxcable.physics.chains`)."""
    check_chain(chain)
    if not isinstance(cable, Cable):
        raise TypeError(f"cable must be a jaxcable.Cable, not {type(cable).__name__}")
    rig = Rig() if rig is None else rig
    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a jaxcable.Rig, not {type(rig).__name__}")
    disc = discretise(segment_count, end_condition=rig.end_condition)
    cable.validate()
    check_support_masses(cable, disc.size)
    if tension_n is not None:
        check_tension(cable, tension_n)
    solver = GeneralisedAlpha() if solver is None else solver
    substeps = resolve_substeps(solver)
    linear = isinstance(solver, LinearResponse)
    sensors, directions = rig.channels(cable)
    if not chain.out_of_plane and rig.out_of_plane:
        raise ValueError(f"sensor_directions={rig.sensor_directions!r} is invalid for the planar model: a "
                         "direction across the line (z) reads nothing in the plane; use the 3-D chain "
                         "(chain=SpatialChain(), --model 3d)")
    excitation = as_excitation(excitation)
    excitation.check(cable, disc, chain)
    if excitation.pulse is not None and not isinstance(excitation.pulse.duration_s, jax.core.Tracer):
        pulse_s = float(np.max(np.asarray(excitation.pulse.duration_s)))
        if pulse_s >= rig.duration_s:
            raise ValueError(f"pulse_duration={pulse_s!r} s is invalid: the hammer pulse must end inside the "
                             f"{rig.duration_s:g} s record (give a shorter pulse or a longer duration)")
    pulse = pulse_sample_count(excitation.pulse, rig.sample_interval_s)
    if not linear and getattr(solver, "propagator", None) is not None:  # a given exponential propagator
        check_propagator_step(solver.propagator, rig.sample_interval_s,
                              pulse_steps_per_sample(substeps, min(pulse or 0, rig.sample_count - 1)))
    check_memory(response_bytes(disc.size, rig.sample_count, linear, chain.width),
                 f"duration_s={rig.duration_s!r} at sample_rate_hz={rig.sample_rate_hz!r} ({rig.sample_count:,} "
                 f"samples at n = {disc.size})")
    if linear:  # no step setting enters the linearised response: one program serves them all
        substeps, pulse = 1, 0
    return PreparedTest(disc, rig, sensors, solver, substeps, pulse, directions, chain)


@stored_program
def _test_program(cable, tension_n, disc, excitation, record, solver, model_count, chain):
    """The response of one virtual test and, when ``model_count`` (static) > 0, the model's lowest
    ``model_count`` in-plane modes (and, in 3-D, out-of-plane transverse modes), all from one equilibrium."""
    eq = equilibrium(cable, tension_n, disc)
    response = response_at(cable, eq, disc, excitation, record, solver, chain)
    if not model_count:
        return response, None, None
    out_of_plane = out_of_plane_modes(cable, eq, disc, model_count)[0] if chain.out_of_plane else None
    return response, modes(cable, eq, disc, model_count), out_of_plane


def run_test(test: PreparedTest, cable: Cable, tension_n, excitation, model_count: int = 0):
    """Run a `prepare_test`-validated test (jitted): ``(Response, Modes or None)``; the modes (the lowest
    ``model_count`` in-plane ones) come from the same equilibrium as the response (`run_spatial_test` also
    gives the out-of-plane ones)."""
    response, in_plane, _ = run_spatial_test(test, cable, tension_n, excitation, model_count)
    return response, in_plane


def run_spatial_test(test: PreparedTest, cable: Cable, tension_n, excitation, model_count: int = 0):
    """`run_test` with the out-of-plane modes: ``(Response, Modes or None, SpatialModes or None)`` (the
    last only for the 3-D model and ``model_count > 0``)."""
    return _test_program(cable, jnp.float64(tension_n), test.disc, excitation, test.record, test.solver,
                         int(model_count), test.chain)


#: The sampled hammer force must hold at least this many samples inside the pulse.
MIN_PULSE_SAMPLES = 2


def check_identifiable(cable: Cable, hammer, rig: Rig) -> None:
    """ValueError (before any computation) for a modal test that cannot identify anything: an undamped
    cable (its poles sit on the imaginary axis, every FRF peak is unbounded) or a hammer pulse shorter
    than `MIN_PULSE_SAMPLES` sample intervals (the sampled force is ~zero, so H1 = S_xf / S_ff is 0/0)."""
    if not any(isinstance(c, jax.core.Tracer) for c in jax.tree.leaves(cable)):
        if not np.any(np.asarray(cable.damping_coefficients) > 0):
            raise ValueError("the cable is undamped (every damping field is 0): an undamped cable has no poles to "
                             "identify; give it damping (e.g. the calibrated cable 'paper')")
    duration = float(np.asarray(hammer.duration_s))
    if duration * rig.sample_rate_hz < MIN_PULSE_SAMPLES:
        raise ValueError(f"pulse_duration={duration:g} s is invalid at sample_rate={rig.sample_rate_hz:g} Hz: the "
                         f"{1e3 * duration:g} ms pulse spans fewer than {MIN_PULSE_SAMPLES} samples, so the sampled "
                         f"force is ~zero; use a sample rate >= {MIN_PULSE_SAMPLES / duration:g} Hz or a pulse "
                         f">= {MIN_PULSE_SAMPLES / rig.sample_rate_hz:g} s")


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
    rig: Rig | None = None,
    solver=None,
    chain: Chain = PLANAR,
) -> Response:
    """Sensor signals of the cable tensioned to ``tension_n`` [N] and excited by ``excitation`` (an
    `Excitation`: `Hammer` from `jaxcable.hammer`, `Release`, `InitialFields`, or None for `Rest`),
    recorded as ``rig`` says (default `Rig()`: 2 s at 1 kHz at the paper's sensors, vertical, pinned ends).

    ``chain``: `PlanarChain()` (default: exact for the in-plane motion a vertical hit excites, and half the
    coordinates) or `SpatialChain()` (the 3-D chain: a hammer or sensors with a horizontal component,
    out-of-plane and torsional motion; at a vertical hit it equals the planar response).

    ``solver`` is the solver instance: the nonlinear integrators ``GeneralisedAlpha(rho_inf=0.8)`` (the
    robust default) or ``ExponentialRK2()`` (faster and more accurate at the small amplitudes of a hammer
    test; see `dynamics.simulate`), each taking its ``substeps`` steps per sample (default 4 and 1), or
    ``LinearResponse()``, the modal-superposition response of the linearised system.
    """
    test = prepare_test(cable, tension_n, excitation, segment_count, rig, solver, chain)
    return run_test(test, cable, tension_n, excitation)[0]


@dataclass(frozen=True)
class FamilyTest:
    """One family's identification in a 3-D modal test: the channels it used (indices into the
    response's), the stabilisation diagram, the identified modes, the model's modes of the family and, for
    each, the nearest identified one (``matched`` index, -1 where none lies within 2 %).  ``diagram`` and
    ``identified`` are None when no channel reads the family or the hit does not excite it (a vertical
    hammer leaves the out-of-plane family at rest)."""

    channels: np.ndarray
    diagram: Stabilisation | None
    identified: IdentifiedModes | None
    model: SpatialModes
    matched: np.ndarray


@dataclass(frozen=True)
class ModalTest:
    """A virtual hammer modal test: the `Response`, the stabilisation diagram (with its FRFs), the
    identified modes, the model's modes at the same equilibrium, and for each model mode in the band the
    nearest identified one (``matched (m,)`` index, -1 where none lies within 2 %).  In 3-D these are the
    in-plane family's, from the in-plane channels (vertical, axial), and ``out_of_plane`` is the
    `FamilyTest` of the out-of-plane transverse family, from the horizontal channels (None in the plane)."""

    response: Response
    diagram: Stabilisation
    identified: IdentifiedModes
    model: Modes
    matched: np.ndarray
    out_of_plane: FamilyTest | None = None
    channels: np.ndarray | None = None  # the response channels the in-plane family was identified from


def _identify(frf, channels, band_hz, orders):
    """Stabilisation diagram and identified modes of the FRF columns ``channels``; (None, None) when there
    are none, or when they read nothing: the hit does not excite what they see (a vertical hammer and the
    horizontal channels of the 3-D chain, whose FRFs are then zero to round-off)."""
    if len(channels) == 0:
        return None, None
    if np.max(np.abs(frf.h[:, channels])) <= 1e-9 * np.max(np.abs(frf.h)):
        return None, None
    part = replace(frf, h=frf.h[:, channels], coherence=frf.coherence[:, channels])
    diagram = stabilisation(part, band_hz, orders)
    return diagram, identify_modes(diagram)


def _match(model_f, found: IdentifiedModes | None, lo: float, hi: float) -> np.ndarray:
    """For each model frequency in ``[lo, hi]`` the index of the nearest identified mode within 2 %, else -1."""
    matched = np.full(len(model_f), -1)
    for i, f in enumerate(model_f):
        if found is not None and found.frequency_hz.size and lo <= f <= hi:
            j = int(np.argmin(np.abs(found.frequency_hz - f)))
            if abs(found.frequency_hz[j] - f) <= 0.02 * f:
                matched[i] = j
    return matched


class Identification(eqx.Module):
    """How a modal test identifies modes from its record (validated when built): the frequency band
    ``band_hz`` [Hz] (low, high; checked against the sample rate by `modal_test`), the LSCF model
    ``orders``, the exponential window's decay rate ``window_decay_1_s`` [1/s] (None: to 1 % at the end of
    the record; its damping is removed from the identified poles) and ``model_count``, the eigen-analysis
    modes per family it is compared with."""

    band_hz: tuple = eqx.field(static=True, default=(1.0, 25.0), converter=lambda b: tuple(float(x) for x in b))
    orders: tuple = eqx.field(static=True, default=tuple(range(4, 41, 2)),
                              converter=lambda o: tuple(int(x) for x in o))
    window_decay_1_s: float | None = eqx.field(static=True, default=None)
    model_count: int = eqx.field(static=True, default=8)

    def __check_init__(self):
        if len(self.band_hz) != 2 or not (0 <= self.band_hz[0] < self.band_hz[1]):
            raise ValueError(f"band_hz={self.band_hz!r} is invalid: give (low, high) with 0 <= low < high")
        if not self.orders or min(self.orders) < 1:
            raise ValueError(f"orders={self.orders!r} is invalid: give model orders >= 1")
        decay = self.window_decay_1_s
        if decay is not None and not (isinstance(decay, (int, float)) and np.isfinite(decay) and decay >= 0):
            raise ValueError(f"window_decay_1_s={decay!r} is invalid: a decay rate >= 0 [1/s], or None")
        check_integer(self.model_count, "model_count", 1)


def modal_test(
    cable: Cable,
    tension_n: float,
    excitation,
    segment_count: int = 30,
    rig: Rig | None = None,
    solver=None,
    identification: Identification | None = None,
    chain: Chain = PLANAR,
) -> ModalTest:
    """Hammer test -> H1 FRFs of the accelerations -> LSCF stabilisation diagram -> modes, compared with
    the eigen-analysis at the same equilibrium (solved once for both), as ``identification`` says (default
    `Identification()`: 1-25 Hz, orders 4-40).  ``rig`` defaults to ``Rig(duration_s=4.0)`` (in 3-D with
    vertical and horizontal channels).

    ``chain=SpatialChain()``: the 3-D chain, hit along the hammer's direction (an oblique hit excites both
    families).  Each family is identified from the channels that see only it -- in-plane from the
    vertical / axial channels, out-of-plane from the horizontal ones -- since at a planar equilibrium the
    families decouple and their antisymmetric modes lie within a fraction of a percent of each other,
    which one common-denominator fit over all channels would merge.  Oblique channels are recorded but
    not used."""
    from ..solvers.loads import Hammer

    if not isinstance(excitation, Hammer):
        raise TypeError(f"excitation must be a Hammer for a modal test, not {type(excitation).__name__}")
    check_chain(chain)
    identification = Identification() if identification is None else identification
    if not isinstance(identification, Identification):
        raise ValueError(f"identification={identification!r} is invalid: give a jaxcable.Identification(...)")
    band_hz, orders, model_count = identification.band_hz, identification.orders, identification.model_count
    window_decay_1_s = identification.window_decay_1_s
    if rig is None:
        rig = Rig(duration_s=4.0, sensor_directions=("vertical", "horizontal") if chain.out_of_plane else "vertical")
    test = prepare_test(cable, tension_n, excitation, segment_count, rig, solver, chain)
    lo, hi = check_band(band_hz, rig.sample_rate_hz)
    check_identifiable(cable, excitation, rig)
    count = min(model_count, segment_count - 1)
    response, in_plane, out_of_plane = run_spatial_test(test, cable, tension_n, excitation, count)
    if not bool(response.ok):
        raise ValueError(f"the {'linear' if test.linear else 'nonlinear'} simulation of the hammer test failed at "
                         f"tension_n={float(tension_n):g} with a {float(np.asarray(excitation.peak_n)):g} N peak "
                         "(the equilibrium or the integrator's Newton iteration did not converge); a smaller "
                         "peak or more substeps may help")
    decay = np.log(100.0) / rig.duration_s if window_decay_1_s is None else float(window_decay_1_s)
    frf = frf_h1(np.asarray(response.force_n), np.asarray(response.acceleration_m_s2), rig.sample_interval_s, decay)
    directions = np.asarray(test.directions)
    across = np.abs(directions[:, 2]) > 0.0
    in_line = np.linalg.norm(directions[:, :2], axis=1) > 0.0
    planar_channels = np.flatnonzero(~across) if chain.out_of_plane else np.arange(directions.shape[0])
    diagram, found = _identify(frf, planar_channels, band_hz, orders)
    if diagram is None:
        raise ValueError(f"sensor_directions={rig.sensor_directions!r} is invalid for a modal test: no channel "
                         "reads in the cable's plane (give 'vertical' among them)")
    family = None
    if chain.out_of_plane:
        channels = np.flatnonzero(across & ~in_line)
        oop_diagram, oop_found = _identify(frf, channels, band_hz, orders)
        family = FamilyTest(channels, oop_diagram, oop_found, out_of_plane,
                            _match(np.asarray(out_of_plane.frequency_hz), oop_found, lo, hi))
    return ModalTest(response, diagram, found, in_plane, _match(np.asarray(in_plane.frequency_hz), found, lo, hi),
                     family, planar_channels)
