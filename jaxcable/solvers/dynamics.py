"""Time response of the chain: equations of motion from the energy and dissipation of `model`, sensors,
and two solutions of them.

Equations of motion.  For the `Chain` that moves -- the planar model or the 3-D chain
(`jaxcable.physics.chains`) -- with its constant diagonal mass M,
``M dv/dt = -dV/dq - dD/dv + Q_hammer(t, q)`` and ``dq/dt = v`` (`vector_field`, a diffrax vector field):
the forces are autodiff gradients of the chain's energy and dissipation, the hammer's generalised force
is the gradient of its virtual work (`loads`).  The right support stays where pre-tensioning put it.
Support masses add the moving support-node translations to the state (`Chain.node_energy`).

Solutions.  `simulate` integrates the nonlinear equations with diffrax and one of two solvers of
`integrators`, both with fixed steps sized for the modes of interest: `GeneralisedAlpha` (implicit, kHz
modes damped numerically; robust at any amplitude) or `ExponentialRK2` (the linearised dynamics, kHz
modes included, carried exactly by a matrix exponential; fastest and most accurate for small motions).
The measurements behind these choices: benchmarks/DECISIONS.md#integrators.  `linear_response` is the exact
response of the equations linearised at the equilibrium (M, C, K of `modal.linearise`): the state is
propagated between samples by one matrix exponential, the half-sine pulse is carried exactly by two
extra oscillator states, so there is no discretisation error at all — the reference for small
amplitudes, and 10-100x cheaper.  In 3-D the linearisation at the planar equilibrium splits into the
in-plane block (the planar model's) and the out-of-plane block (`spatial_modes`); each is superposed on
its own and the two responses add.

Sensors.  Each channel reads, at a material point (arclength from the left support) and along a unit
direction (vertical +y by default; horizontal +z across the line in 3-D), the displacement, velocity and
acceleration of the point from its rest position, by forward-mode autodiff of its position; the load
cell reads the left wall joint's axial force.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..physics.cable import Cable
from ..physics.chains import Chain, PlanarChain
from ..physics.model import Discretisation, joint_deflections, node_load_cell_force, node_mask, segment_mask
from ..physics.supports import support_masses
from . import sequential
from .blocks import BlockTridiagonal, probe_block_tridiagonal
from .end_rates import StateAndRateTerm, WithEndRate, has_end_rate
from .integrators import INTEGRATORS, ExponentialRK2, GeneralisedAlpha, exponential_propagator, steps_per_sample
from .loads import Hammer
from .modal import Linearisation, linearise, undamped_modes
from .spatial_modes import out_of_plane_linearisation
from .statics import Equilibrium
from .support_modes import NodeLinearisation, node_linearisation, out_of_plane_node_linearisation

__all__ = [
    "LinearResponse",
    "RESPONSE_SOLVERS",
    "Record",
    "Motion",
    "Response",
    "vector_field",
    "mechanical_energy",
    "with_support_nodes",
    "SegmentSpeed",
    "acceleration_blocks",
    "simulate",
    "linear_response",
    "sample_times",
    "pulse_sample_count",
    "pulse_steps_per_sample",
    "check_propagator_step",
    "resolve_substeps",
    "channel_directions",
    "linear_blocks",
]


class Motion(eqx.Module):
    """The arguments of `vector_field`: the cable, its discretisation, the fixed end stretch [m], an
    optional hammer and the `Chain` that moves (static; default the planar model)."""

    cable: Cable
    disc: Discretisation
    stretch_m: jax.Array
    hammer: Hammer | None = None
    chain: Chain = eqx.field(static=True, default=PlanarChain())


def vector_field(t, y, motion: Motion):
    """``dy/dt`` for ``y = (q, v)``, each ``(size, width)`` in the chain's coordinates and their rates
    (planar: [m, m, rad]; 3-D: [m, m, rad, m, rad, rad]); inert padding segments stay at rest.  With
    support masses (static: which `Cable` fields are set) ``y = ((q, nodes), (v, node_v))``, the nodes
    ``(2, len(chain.node_dofs))`` [m] and their rates beside the segments'; inert node entries stay at rest."""
    q, v = y
    cable, disc, chain = motion.cable, motion.disc, motion.chain
    masses = bool(support_masses(cable))
    if masses:
        (q, nodes), (v, node_v) = q, v
        force, node_force = chain.node_forces(q, nodes, v, node_v, motion.stretch_m, cable, disc)
    else:
        force = chain.forces(q, v, motion.stretch_m, cable, disc)
    if motion.hammer is not None:
        force = force + chain.point_force(q, motion.hammer.force_vector_n(t), motion.hammer.arclength_m, cable, disc)
    real = segment_mask(disc)[:, None]
    acceleration = jnp.where(real, force / chain.mass_diagonal(cable, disc), 0.0)
    if not masses:
        return v, acceleration
    moving = node_mask(cable, chain.node_dofs)
    return (v, node_v), (acceleration, jnp.where(moving, node_force / chain.node_mass(cable), 0.0))


def mechanical_energy(y, motion: Motion) -> jax.Array:
    """Kinetic plus potential energy [J] of the state ``y`` (of `vector_field`; inert padding segments and
    node entries stay at 0 and contribute nothing)."""
    q, v = y
    chain, cable, disc = motion.chain, motion.cable, motion.disc
    if not support_masses(cable):
        return chain.kinetic_energy(v, cable, disc) + chain.potential_energy(q, motion.stretch_m, cable, disc)
    (q, nodes), (v, node_v) = q, v
    moving = node_mask(cable, chain.node_dofs)
    node_kinetic = 0.5 * jnp.sum(jnp.where(moving, chain.node_mass(cable) * node_v**2, 0.0))
    return (chain.kinetic_energy(v, cable, disc) + node_kinetic
            + chain.node_energy(q, nodes, motion.stretch_m, cable, disc))


def with_support_nodes(y0, stretch_m, cable: Cable, disc: Discretisation, chain: Chain):
    """The state of `vector_field` with support masses for the segments' state ``y0 = (q, v)``: the nodes
    start where they balance it (`Chain.rest_nodes`, the massless nodes' place) with the rate of that place
    along ``v``, so every excitation that starts at rest (a hammer, a release) starts the nodes at rest;
    ``y0`` itself without support masses."""
    if not support_masses(cable):
        return y0
    q, v = y0
    nodes, node_v = jax.jvp(lambda qq: chain.rest_nodes(qq, stretch_m, cable, disc), (q,), (v,))
    return (q, nodes), (v, node_v)


def acceleration_blocks(t, y, motion: Motion) -> tuple[BlockTridiagonal, BlockTridiagonal]:
    """The Jacobian of `vector_field`'s accelerations at ``(t, y)``, ``y = (q, v)`` each ``(size, width)``,
    with respect to ``q`` and to ``v``: two `BlockTridiagonal` of width-wide blocks [1/s^2, 1/s], from
    ``3 width`` Jacobian-vector products each (`probe_block_tridiagonal`: joint j couples only segments
    j - 1 and j), where a dense Jacobian takes ``size width``.  Without support masses (their nodes border
    the blocks)."""
    q, v = y
    size, width = q.shape

    def along(tangent_q, tangent_v):
        return jax.jvp(lambda qq, vv: vector_field(t, (qq, vv), motion)[1], (q, v), (tangent_q, tangent_v))[1]

    zero = jnp.zeros_like(q)
    return (probe_block_tridiagonal(lambda d: along(d, zero), size, q.dtype, width),
            probe_block_tridiagonal(lambda d: along(zero, d), size, q.dtype, width))


class SegmentSpeed(eqx.Module):
    """The largest speed [m/s] of a velocity-like state ``v`` of `vector_field`: per segment the speed
    ``sqrt(sum_c (r_c v_c)^2)`` whose kinetic energy ``m / 2 speed^2`` is the segment's (``r_c =
    sqrt(M_cc / m)``: 1 for a translation, the radius of gyration [m] about the axis of a rotation), per
    moving support node the magnitude of its velocity; `GeneralisedAlpha`'s Newton tolerance.

    ``radius``: ``(size, width)`` [1 or m], 1 on inert padding (which stays at rest)."""

    radius: jax.Array
    nodes: bool = eqx.field(static=True, default=False)

    @classmethod
    def of(cls, chain: Chain, cable: Cable, disc: Discretisation) -> SegmentSpeed:
        mass = chain.mass_diagonal(cable, disc)
        return cls(jnp.sqrt(mass / mass[:, :1]), bool(support_masses(cable)))

    def __call__(self, v) -> jax.Array:
        segments, node_v = v if self.nodes else (v, None)
        speed = jnp.max(jnp.sqrt(jnp.sum((self.radius * segments) ** 2, axis=-1)))
        if node_v is None:
            return speed
        return jnp.maximum(speed, jnp.max(jnp.sqrt(jnp.sum(node_v**2, axis=-1))))


class Response(eqx.Module):
    """Sampled sensor signals of one simulation (``T`` samples, ``k`` channels).

    Attributes:
        time_s: ``(T,)`` sample times [s], from 0.
        positions_m: ``(k,)`` each channel's sensor arclength from the left support [m].
        displacement_m, velocity_m_s, acceleration_m_s2: ``(T, k)`` motion of each channel's material point
            along its direction, displacement from its rest position.
        load_cell_n: ``(T,)`` left load-cell force [N].
        force_n: ``(T,)`` hammer force [N] (zero without a hammer).
        ok: bool; False when the integration failed (Newton did not converge, non-finite state).
        directions: ``(k, 3)`` each channel's unit direction (x along the span, y up, z across).
    """

    time_s: jax.Array
    positions_m: jax.Array
    displacement_m: jax.Array
    velocity_m_s: jax.Array
    acceleration_m_s2: jax.Array
    load_cell_n: jax.Array
    force_n: jax.Array
    ok: jax.Array
    directions: jax.Array


def sample_times(sample_interval_s, sample_count: int) -> jax.Array:
    """``(sample_count,)`` times ``k * sample_interval_s`` [s]."""
    return jnp.arange(sample_count) * sample_interval_s


def _hammer_history(hammer: Hammer | None, times):
    return jnp.zeros_like(times) if hammer is None else jax.vmap(hammer.force_n)(times)


def channel_directions(positions_m, directions=None) -> jax.Array:
    """``(k, 3)`` unit directions of ``k`` channels: ``directions`` (``(k, 3)``) or vertical (+y) for each."""
    if directions is None:
        return jnp.tile(jnp.array([0.0, 1.0, 0.0]), (jnp.shape(positions_m)[0], 1))
    return jnp.asarray(directions, dtype=jnp.float64)


def _sensor_readings(q, positions_m, directions, chain: Chain, cable: Cable, disc: Discretisation) -> jax.Array:
    """``(k,)`` positions [m] of the material points at ``positions_m`` along ``directions (k, 3)``."""
    return jax.vmap(lambda s, d: jnp.dot(d, chain.material_point(q, s, cable, disc)))(positions_m, directions)


def _read_sensors(times, states, accelerations, motion: Motion, eq: Equilibrium, positions_m, directions=None):
    """Sensor signals of states ``(q, v)`` and their accelerations ``a`` (structure of ``v``) sampled at
    ``times``."""
    cable, disc, chain = motion.cable, motion.disc, motion.chain
    directions = channel_directions(positions_m, directions)
    masses = bool(support_masses(cable))

    def one(q, v, a):
        if masses:  # the sensors sit on the segments; the load cell's joint ends at the moving left node
            (q, nodes), v, a = q, v[0], a[0]
            load = chain.node_load_cell_force(q, nodes, motion.stretch_m, cable, disc)
        else:
            load = chain.load_cell_force(q, motion.stretch_m, cable, disc)

        def point_and_rate(qq, vv):
            return jax.jvp(lambda x: _sensor_readings(x, positions_m, directions, chain, cable, disc), (qq,), (vv,))

        (y, y_dot), (_, y_ddot) = jax.jvp(point_and_rate, (q, v), (v, a))
        return y, y_dot, y_ddot, load

    y, y_dot, y_ddot, load = jax.vmap(one)(states[0], states[1], accelerations)
    rest = _sensor_readings(chain.embed(eq.coordinates), positions_m, directions, chain, cable, disc)
    return Response(times, positions_m, y - rest, y_dot, y_ddot, load, _hammer_history(motion.hammer, times), True,
                    directions)


PULSE_STEPS = 48  # fewest integration steps across the hammer pulse

#: Samples per chunk where the vector field is evaluated at every sample of a record (the sensors'
#: accelerations) because the integrator does not hold it (generalised-alpha; the exponential
#: integrator's records save the rates it integrated, `end_rates`): faster than one vmap over the whole
#: record, at every n measured (benchmarks/DECISIONS.md#record-rates).
SAMPLE_CHUNK = 16


class LinearResponse(eqx.Module):
    """The linearised response as a solver instance, beside the integrators `GeneralisedAlpha` and
    `ExponentialRK2`: give ``solver=LinearResponse()`` to a time response, a response sweep or a modal test
    for the modal superposition of the equations linearised at the equilibrium (`linear_response`: exact
    in time, no integrator setting enters it).  ``cutoff_hz`` [Hz]: the modes above it are left out (None,
    the default: 0.45 / sample interval, the ideal anti-aliasing filter; ``inf``: every mode)."""

    cutoff_hz: float | None = None

    def __check_init__(self):
        if self.cutoff_hz is not None and not (float(self.cutoff_hz) > 0):
            raise ValueError(f"cutoff_hz={self.cutoff_hz!r} is invalid: it must be a positive number of Hz (inf: "
                             "every mode)")


#: Every time-response solver: the integrators' classes and `LinearResponse`.
RESPONSE_SOLVERS = (*INTEGRATORS.values(), LinearResponse)


def resolve_substeps(solver) -> int:
    """Steps per sample of the solver instance ``solver`` (an integrator's ``substeps``, else its
    ``default_substeps``; 1 for `LinearResponse`, which has no steps); TypeError for a solver that is not
    one of `RESPONSE_SOLVERS`."""
    if not isinstance(solver, RESPONSE_SOLVERS):
        raise TypeError(f"solver={solver!r} is invalid: use a solver instance, "
                        f"{' or '.join(k.__name__ + '()' for k in RESPONSE_SOLVERS)}")
    return 1 if isinstance(solver, LinearResponse) else steps_per_sample(solver)


class Record(eqx.Module):
    """What a time response records, for one unbatched run: ``sample_count`` samples (static), every
    ``sample_interval_s`` [s] from t = 0, of the channels at the material points ``positions_m (k,)`` [m]
    (arclength from the left support), each read along its unit direction ``directions (k, 3)`` (None:
    vertical, +y).  ``pulse_samples`` (static): the first samples, which a hammer's pulse must lie within,
    integrated with at least `PULSE_STEPS` steps across them (None: ``ceil(tau / dt)`` from concrete
    values; 0: no pulse phase).  `jaxcable.Rig` is the user's description; `prepare_test` turns it into
    this."""

    positions_m: jax.Array
    sample_interval_s: jax.Array | float
    sample_count: int = eqx.field(static=True, converter=int)
    directions: jax.Array | None = None
    pulse_samples: int | None = eqx.field(static=True, default=None)

    @property
    def channel_directions(self) -> jax.Array:
        """``(k, 3)`` unit directions of the channels (vertical where none are given)."""
        return channel_directions(self.positions_m, self.directions)


def pulse_sample_count(hammer: Hammer | None, sample_interval_s) -> int | None:
    """Samples that cover the hammer pulse, ``ceil(tau / dt)``; 0 without a hammer, None when the duration
    or the interval is traced (call it before tracing, as `jaxcable.time_response` does)."""
    if hammer is None:
        return 0
    if isinstance(hammer.duration_s, jax.core.Tracer) or isinstance(sample_interval_s, jax.core.Tracer):
        return None
    return max(1, int(np.ceil(float(hammer.duration_s) / float(sample_interval_s) - 1e-9)))


def pulse_steps_per_sample(substeps: int, pulse_samples: int) -> int:
    """Steps per sample over the first ``pulse_samples`` samples (the hammer pulse; 0: none): at least
    `PULSE_STEPS` across the pulse and a multiple of ``substeps``; ``substeps`` where there is no pulse."""
    if not pulse_samples:
        return substeps
    return substeps * max(1, _ceil_div(_ceil_div(PULSE_STEPS, pulse_samples), substeps))


def check_propagator_step(propagator, sample_interval_s, steps_per_sample: int) -> None:
    """ValueError unless a given `ExponentialPropagator` is for the record's finest step,
    ``sample_interval_s / steps_per_sample`` (`pulse_steps_per_sample`); silent where either is traced."""
    step, finest = propagator.step_s, sample_interval_s / steps_per_sample
    if isinstance(step, jax.core.Tracer) or isinstance(finest, jax.core.Tracer):
        return
    if abs(float(step) - float(finest)) > 1e-9 * abs(float(finest)):
        raise ValueError(f"propagator is invalid: its step is {float(step)!r} s, but this record's finest step is "
                         f"{float(finest)!r} s (sample interval / {steps_per_sample}); build it for that step")


def _ceil_div(a: int, b: int) -> int:
    return -(-a // b)


def _state_and_acceleration(t, y, args):
    """What a record saves of `WithEndRate`'s ``(state, rate)``: the state and the rate's v-rows."""
    del t, args
    state, (_, acceleration) = y
    return state, acceleration


def _integrate(solver, y0, motion: Motion, times, substeps: int):
    """Fixed steps, ``substeps`` per sample interval, across ``times`` (``(T,)``, uniform); the states, the
    accelerations (`vector_field`'s v-rows) at ``times`` and whether every step succeeded.  The
    accelerations are the solver's own rates where it holds them (`end_rates.has_end_rate`; the rates' q-rows,
    the velocities, are not saved twice), else one field evaluation per sample."""
    steps = (times.shape[0] - 1) * substeps
    grid = times[0] + jnp.arange(steps + 1) * ((times[1] - times[0]) / substeps)
    grid = grid.at[::substeps].set(times)  # sample times are step ends, bit for bit
    term, saves_rates = diffrax.ODETerm(vector_field), has_end_rate(solver)
    if saves_rates:
        term, solver, y0 = StateAndRateTerm(term), WithEndRate(solver), (y0, vector_field(times[0], y0, motion))
    solution = diffrax.diffeqsolve(
        term,
        solver,
        t0=grid[0],
        t1=grid[-1],
        dt0=None,
        y0=y0,
        args=motion,
        saveat=diffrax.SaveAt(ts=times, fn=_state_and_acceleration) if saves_rates else diffrax.SaveAt(ts=times),
        stepsize_controller=diffrax.StepTo(ts=grid),
        max_steps=steps + 1,
        throw=False,
        # the Newton while-loop inside each step has no reverse-mode rule: derivatives are forward mode
        # (jax.jvp / jacfwd; cheap for a few parameters); reverse mode is available on `linear_response`
        adjoint=diffrax.ForwardMode(),
    )
    ok = solution.result == diffrax.RESULTS.successful
    if saves_rates:
        return *solution.ys, ok
    # the accelerations at the samples in chunks: a vmap over all of them streams every intermediate of
    # the vector field through memory (the 3-D chain at n = 30: 45 against 28 ms for 2,001 samples)
    accelerations = jax.lax.map(lambda x: vector_field(x[0], (x[1], x[2]), motion)[1], (times, *solution.ys),
                                batch_size=SAMPLE_CHUNK)
    return solution.ys, accelerations, ok


def simulate(
    cable: Cable,
    eq: Equilibrium,
    disc: Discretisation,
    y0,
    record: Record,
    hammer: Hammer | None = None,
    solver: GeneralisedAlpha | ExponentialRK2 | None = None,
    chain: Chain | None = None,
) -> tuple[Response, tuple[jax.Array, jax.Array]]:
    """Nonlinear response of the `Chain` ``chain`` (default the planar model) from the state
    ``y0 = (q, v)`` (each ``(size, chain.width)``) at the supports of ``eq``, recorded as ``record`` says
    (the channels' positions and directions, the sample interval and count).

    The integrator instance ``solver`` (default ``GeneralisedAlpha()``) takes its ``substeps`` fixed
    steps per sample (static; default its ``default_substeps``: 4 for generalised-alpha, 1 for
    exponential): `GeneralisedAlpha` (implicit, spectral radius ``rho_inf``; robust at any amplitude) or
    `ExponentialRK2` (explicit with the kHz modes carried exactly, linearised about ``eq``; for the
    near-linear motions of hammer tests, where it is more accurate per step, but its error grows with the
    nonlinearity: benchmarks/DECISIONS.md#integrators).  Both are linearised about the rest state at
    ``eq`` unless the instance says otherwise (generalised-alpha's ``linearisation``, a given
    ``propagator``, which must be for the finest step: the sample interval over the steps per sample
    across the pulse, `pulse_steps_per_sample`).
    With a hammer the first ``record.pulse_samples`` samples (static; default ``ceil(tau / dt)`` from
    concrete values) are integrated with at least 48 steps across them and the rest without the hammer's
    (then zero) force; with a traced hammer and no ``pulse_samples``, generalised-alpha integrates the
    whole record with the hammer at ``substeps``.  The sensors' accelerations are the vector field at the
    samples: the exponential integrator's own rates at its step ends (`end_rates.WithEndRate`), one more
    evaluation per sample for generalised-alpha.  Unbatched and un-jitted.

    With support masses (`jaxcable.physics.supports`) the moving support-node translations are
    coordinates of their own: ``y0`` stays the segments' state, the nodes start where they balance it
    (`with_support_nodes`), the sensors read the segments and the load cell the joint at the moving left
    node; the implicit integrator's Newton systems are the chain's, bordered by the nodes.

    Returns the sensor `Response` and the states ``(q, v)``, each ``(T, size, width)``, at the samples
    (with support masses ``((q, nodes), (v, node_v))``, the nodes ``(T, 2, len(chain.node_dofs))``).
    Differentiable in forward mode (``jax.jvp``, ``jax.jacfwd``) with respect to every cable parameter and
    the load.
    """
    solver = GeneralisedAlpha() if solver is None else solver
    chain = PlanarChain() if chain is None else chain
    substeps = resolve_substeps(solver)
    sample_interval_s, sample_count, pulse_samples = record.sample_interval_s, record.sample_count, record.pulse_samples
    y0 = with_support_nodes(y0, eq.stretch_m, cable, disc, chain)
    exponential = isinstance(solver, ExponentialRK2)
    motion = Motion(cable, disc, eq.stretch_m, hammer, chain)
    # both integrators linearise about the equilibrium the motion vibrates about, at rest
    q_rest = chain.embed(eq.coordinates)
    at_rest = with_support_nodes((q_rest, jnp.zeros_like(q_rest)), eq.stretch_m, cable, disc, chain)
    solver = _with_defaults(solver, y0, at_rest, chain, cable, disc)
    pulse = pulse_sample_count(hammer, sample_interval_s) if pulse_samples is None else int(pulse_samples)
    if pulse is None and exponential:
        raise ValueError("pulse_samples is needed by the exponential integrator when the hammer is traced")
    pulse = 0 if pulse is None else min(pulse, sample_count - 1)  # traced hammer: one phase, hammer throughout
    fine = pulse_steps_per_sample(substeps, pulse)
    solver_for = _solver_for(solver, at_rest, motion, sample_interval_s, fine)

    # the free phase drops the hammer: its force must be over by then (a flag, not a runtime error: a
    # program with an error callback cannot be kept in the persistent compilation cache)
    covered = True if not (pulse and hammer is not None) else pulse * sample_interval_s >= hammer.duration_s
    if not isinstance(covered, jax.core.Tracer) and not bool(covered):
        raise ValueError(f"pulse_samples={pulse!r} is invalid: {pulse} samples of {float(sample_interval_s)!r} s do "
                         f"not cover the hammer pulse of {float(hammer.duration_s)!r} s")
    times = sample_times(sample_interval_s, sample_count)
    states, accelerations, ok = _two_phases(solver_for, y0, motion, times, pulse, fine, substeps)
    response = _read_sensors(times, states, accelerations, motion, eq, record.positions_m, record.directions)
    finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(states)]))
    return eqx.tree_at(lambda r: r.ok, response, ok & finite & eq.converged & covered), states


def _solver_for(solver, at_rest, motion: Motion, sample_interval_s, fine: int):
    """``steps_per_sample -> integrator``: generalised-alpha as it is; the exponential integrator with the
    propagator of its step, composed from the finest step's (``sample_interval_s / fine``), which is
    computed once about the rest state (the chain's decoupled families one exponential each, the Jacobian
    probed as blocks where no support node borders them) unless the instance brings it."""
    if not isinstance(solver, ExponentialRK2):
        return lambda steps_per_sample: solver
    if solver.propagator is None:  # one linearisation, about the equilibrium of the motion
        blocks = None if support_masses(motion.cable) else acceleration_blocks(0.0, at_rest, motion)
        exact = exponential_propagator(diffrax.ODETerm(vector_field), 0.0, at_rest, motion, sample_interval_s / fine,
                                       groups=motion.chain.decoupled_groups(at_rest[0]), jacobian=blocks)
    else:  # given: it must be the finest step's, from which the coarser ones are composed
        check_propagator_step(solver.propagator, sample_interval_s, fine)
        exact = solver.propagator
    # coarser steps: the fine propagator composed, no second matrix exponential
    return lambda steps_per_sample: eqx.tree_at(lambda s: s.propagator, solver, exact.times(fine // steps_per_sample),
                                                is_leaf=lambda x: x is None)


def _with_defaults(solver, y0, at_rest, chain: Chain, cable: Cable, disc: Discretisation):
    """The integrator with what it leaves to the motion filled in: generalised-alpha's velocity norm (the
    chain's segment speed) and its linearisation (the rest state at the equilibrium; a given one must be
    shaped like the motion's state)."""
    if not isinstance(solver, GeneralisedAlpha):
        return solver
    if solver.velocity_norm is None:
        solver = eqx.tree_at(lambda s: s.velocity_norm, solver, SegmentSpeed.of(chain, cable, disc),
                             is_leaf=lambda x: x is None)
    if solver.linearisation is None:
        return eqx.tree_at(lambda s: s.linearisation, solver, at_rest, is_leaf=lambda x: x is None)
    if (shapes := jax.tree_util.tree_map(jnp.shape, y0)) != jax.tree_util.tree_map(jnp.shape, solver.linearisation):
        raise ValueError(f"linearisation is invalid: it must be a state shaped like the motion's {shapes}")
    return solver


def _two_phases(solver_for, y0, motion: Motion, times, pulse: int, fine: int, substeps: int):
    """``(states, accelerations, ok)`` of a record: the first ``pulse`` samples (the hammer's) at ``fine``
    steps per sample, the rest without the hammer at ``substeps`` (one phase when ``pulse`` is 0);
    ``solver_for(steps_per_sample)`` gives the integrator for a step."""
    if pulse == 0:
        return _integrate(solver_for(substeps), y0, motion, times, substeps)
    states, accelerations, ok = _integrate(solver_for(fine), y0, motion, times[: pulse + 1], fine)
    if pulse < times.shape[0] - 1:
        end = jax.tree_util.tree_map(lambda x: x[-1], states)
        free = Motion(motion.cable, motion.disc, motion.stretch_m, None, motion.chain)
        *rest, ok_rest = _integrate(solver_for(substeps), end, free, times[pulse:], substeps)
        states, accelerations = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b[1:]]),
                                                       (states, accelerations), tuple(rest))
        ok = ok & ok_rest
    return states, accelerations, ok


def linear_blocks(chain: Chain, cable: Cable, eq: Equilibrium, disc: Discretisation):
    """The decoupled blocks of the chain's linearisation at the planar equilibrium ``eq``: pairs of a
    `modal.Linearisation` (3 coordinates per segment) and the chain's columns it acts on -- the in-plane
    block (the planar model's, columns 0-2) and, in 3-D, the out-of-plane block (z, phi_x, phi_y: columns
    3-5), which the reflection z -> -z decouples from it.  With support masses each block is the
    `support_modes.NodeLinearisation`: the moving support nodes' translations follow the segments'
    coordinates (in the plane 4: left x, y, right x, y; out of it 2: left z, right z)."""
    masses = bool(support_masses(cable))
    blocks = [((node_linearisation if masses else linearise)(cable, eq, disc), (0, 1, 2))]
    if chain.width == 6:
        blocks.append(((out_of_plane_node_linearisation if masses else out_of_plane_linearisation)(cable, eq, disc),
                       (3, 4, 5)))
    return blocks


def _superpose(lin: Linearisation | NodeLinearisation, columns, embed, reading, cell_reading, y0, q_eq,
               hammer: Hammer | None, sample_interval_s, sample_count: int, cutoff_hz):
    """The exact linear response of one block: sensor readings ``(T, k)`` (displacement, velocity,
    acceleration), the load-cell change ``(T,)``, whether it is finite, and the pulse's unit sine ``(T,)``
    (see `linear_response`).  The block's coordinates are the segments' ``3 size`` and, for a
    `NodeLinearisation`, the support nodes' after them: ``cell_reading(q, nodes)`` is given their
    displacement, and they start where they balance the starting state (static condensation
    ``-K_nn^-1 K_nc`` of its displacement and velocity: every excitation starts at rest)."""
    nd = lin.mass.shape[0]
    size = q_eq.shape[0]
    chain_dofs = 3 * size
    omega2, shapes = undamped_modes(lin)  # (nd,), (nd, nd) with shapes^T M shapes = I
    cutoff = 0.45 / sample_interval_s if cutoff_hz is None else cutoff_hz
    kept = (omega2 > 0.0) & (omega2 <= (2.0 * jnp.pi * cutoff) ** 2)
    shapes = jnp.where(kept[None, :], shapes, 0.0)
    omega = jnp.sqrt(jnp.where(kept, omega2, 0.0))
    modal_damping = shapes.T @ lin.damping @ shapes
    cols = jnp.asarray(columns)

    nodes = nd - chain_dofs  # static: the support nodes' coordinates of the block (0 without masses)
    if nodes:
        k_nodes = lin.stiffness[chain_dofs:]
        condensation = -sequential.solve(k_nodes[:, chain_dofs:], k_nodes[:, :chain_dofs])  # (nodes, 3 size)

    def block(x):  # the block's coordinates (nd,) of a chain array (size, width)
        segments = x[:, cols].reshape(-1)
        return jnp.concatenate([segments, condensation @ segments]) if nodes else segments

    def chain_force(f):  # a generalised force on the segments (size, width) in the block's coordinates
        return jnp.concatenate([f[:, cols].reshape(-1), jnp.zeros(nodes)])

    if hammer is None:
        drive = jnp.zeros(nd)
        omega_p, tau = jnp.asarray(jnp.pi), jnp.asarray(jnp.inf)
    else:
        drive = hammer.peak_n * (shapes.T @ chain_force(embed(hammer.arclength_m)))
        tau = hammer.duration_s
        omega_p = jnp.pi / tau
    diag = jnp.diag(omega)
    top = jnp.concatenate([jnp.zeros((nd, nd)), diag, jnp.zeros((nd, 2))], axis=1)
    middle = jnp.concatenate([-diag, -modal_damping, drive[:, None], jnp.zeros((nd, 1))], axis=1)
    oscillator = jnp.zeros((2, 2 * nd + 2)).at[0, -1].set(omega_p).at[1, -2].set(-omega_p)
    system = jnp.concatenate([top, middle, oscillator], axis=0)

    weight = lin.mass[:, None] * shapes  # eta = Phi^T M dq
    eta0 = weight.T @ block(y0[0] - q_eq)
    eta_dot0 = weight.T @ block(y0[1])
    on = 0.0 if hammer is None else 1.0
    z0 = jnp.concatenate([omega * eta0, eta_dot0, jnp.array([0.0, on])])
    dt = sample_interval_s
    propagator = sequential.expm(system * dt)
    if hammer is None:
        switch, kick = jnp.int32(sample_count + 1), jnp.zeros(2 * nd + 2)
    else:  # the second sine, started at tau, at the first sample after tau
        switch = jnp.floor(tau / dt).astype(jnp.int32) + 1
        kick = sequential.expm(system * (switch * dt - tau))[:, -1]

    def advance(z, k):
        z_next = propagator @ z + jnp.where(k + 1 == switch, kick, 0.0)
        return z_next, z_next

    _, rest = jax.lax.scan(advance, z0, jnp.arange(sample_count - 1))
    states = jnp.concatenate([z0[None], rest], axis=0)  # (T, 2 nd + 2)

    def displaced(d):  # the chain's coordinates displaced by the segments' part of d (nd,) in this block
        return q_eq.at[:, cols].add(d[:chain_dofs].reshape(size, 3))

    sensing = jax.jacfwd(lambda d: reading(displaced(d)))(jnp.zeros(nd)) @ shapes  # (k, nd)
    cell = jax.grad(lambda d: cell_reading(displaced(d), d[chain_dofs:]))(jnp.zeros(nd)) @ shapes
    eta = states[:, :nd] / jnp.where(kept, omega, 1.0)
    eta_dot = states[:, nd : 2 * nd]
    eta_ddot = states @ system[nd : 2 * nd].T
    signals = (eta @ sensing.T, eta_dot @ sensing.T, eta_ddot @ sensing.T)
    return signals, eta @ cell, jnp.all(jnp.isfinite(states)), states[:, -2]


def linear_response(cable: Cable, eq: Equilibrium, disc: Discretisation, y0, record: Record,
                    hammer: Hammer | None = None, solver: LinearResponse | None = None,
                    chain: Chain | None = None) -> Response:
    """Response of the equations linearised at ``eq`` from ``y0 = (q, v)``, by modal superposition,
    recorded as ``record`` says.

    The undamped modes (K phi = omega^2 M phi, mass-normalised) below the ``cutoff_hz`` of ``solver``
    (default ``LinearResponse()``) are kept — by default
    0.45 / sample_interval_s, the ideal anti-aliasing filter of a delta-sigma acquisition; ``inf`` keeps
    all modes, which makes the result the exact response of the linearised system.  The modal
    damping matrix Phi^T C Phi of the kept modes is kept whole (C is not proportional).  The modal state
    ``z = (omega eta, d eta / dt, s, c)`` (balanced for the matrix exponential) with an oscillator
    ``(sin, cos)(pi t / tau)`` driving the hammer is propagated sample to sample by ``expm(A dt)``, and the
    pulse is switched off at t = tau exactly by superposing a second sine started at tau
    (``sin(pi (t - tau) / tau) = -sin(pi t / tau)``): no time-discretisation error at all
    (`Record.pulse_samples` does not enter).  Sensors and load cell are the linearisations of their
    nonlinear readings.  In 3-D (``chain`` a `SpatialChain`) each decoupled block (`linear_blocks`) is
    superposed on its own and the responses add.  With support masses the blocks carry the support nodes
    (`linear_blocks`); the load cell then ends at the moving left node (`model.node_load_cell_force`).
    """
    chain = PlanarChain() if chain is None else chain
    cutoff_hz = (LinearResponse() if solver is None else solver).cutoff_hz
    positions_m, sample_interval_s, sample_count = record.positions_m, record.sample_interval_s, record.sample_count
    q_eq = chain.embed(eq.coordinates)
    directions = record.channel_directions

    def embed(arclength_m):  # the generalised force of a unit force along the hammer at the point
        return chain.point_force(q_eq, hammer.unit_direction, arclength_m, cable, disc)

    def reading(q):
        return _sensor_readings(q, positions_m, directions, chain, cable, disc)

    def cell_reading(q, nodes):  # nodes: the block's node displacements, (4,) in the plane, (2,) or (0,) else
        if nodes.shape[0] == 4:  # in the plane, the left node moves the load cell's joint (to first order
            # the in-plane block's reading is the planar model's: its out-of-plane columns stay zero)
            rest = joint_deflections(eq.coordinates, eq.stretch_m, cable, disc).support_m  # (2, 2) [m]
            return node_load_cell_force(q[:, :3], rest + nodes.reshape(2, 2), eq.stretch_m, cable, disc)
        return chain.load_cell_force(q, eq.stretch_m, cable, disc)  # even in z: no first-order change

    parts = [_superpose(lin, columns, embed, reading, cell_reading, y0, q_eq, hammer, sample_interval_s,
                        sample_count, cutoff_hz) for lin, columns in linear_blocks(chain, cable, eq, disc)]
    signals = [sum(part[0][i] for part in parts) for i in range(3)]
    cell = sum(part[1] for part in parts)
    ok = eq.converged
    for part in parts:
        ok = ok & part[2]
    times = sample_times(sample_interval_s, sample_count)
    force = jnp.zeros(sample_count) if hammer is None else hammer.peak_n * parts[0][3]  # the oscillator's sine
    return Response(times, positions_m, *signals, eq.tension_n + cell, force, ok, directions)
