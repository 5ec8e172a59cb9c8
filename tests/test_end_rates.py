"""jaxcable.solvers.end_rates: `WithEndRate` advances the wrapped integrator's states unchanged and saves
the vector field at them; a chain record made with the exponential integrator reads its accelerations
from those rates and so evaluates the field twice per step and never per sample."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcable as jc
from jaxcable.physics.chains import chain_for
from jaxcable.solvers import dynamics
from jaxcable.solvers.end_rates import StateAndRateTerm, WithEndRate, has_end_rate


def _oscillator(t, y, args):
    """q'' = -w^2 q - c q' - eps q^3 + f cos(t): stiff, damped, nonlinear and forced."""
    q, v = y
    w2, c, eps, f = args
    return v, -w2 * q - c * v - eps * q**3 + f * jnp.cos(t)


_ARGS = (1e6, 3.0, 400.0, 50.0)


def _solve(solver, term, y0, ts):
    return diffrax.diffeqsolve(term, solver, ts[0], ts[-1], None, y0, args=_ARGS, saveat=diffrax.SaveAt(ts=ts),
                               stepsize_controller=diffrax.StepTo(ts=ts), max_steps=ts.size)


class _NoEndRate(jc.ExponentialRK2):
    """The exponential integrator with its end rate hidden: records evaluate the field per sample."""

    end_rate = None


def test_with_end_rate_keeps_the_states_and_saves_the_field_at_them():
    """On a stiff nonlinear forced oscillator (w h = 10): the states equal the plain integrator's to the bit,
    and the saved rates are the field at them, to 1e-12 of the largest."""
    ts = jnp.linspace(0.0, 0.2, 2001)
    y0 = (jnp.array([1.0, -0.5]), jnp.array([0.0, 20.0]))
    plain = jax.jit(lambda y: _solve(jc.ExponentialRK2(), diffrax.ODETerm(_oscillator), y, ts).ys)(y0)
    start = (y0, _oscillator(0.0, y0, _ARGS))
    term = StateAndRateTerm(diffrax.ODETerm(_oscillator))
    states, rates = jax.jit(lambda y: _solve(WithEndRate(jc.ExponentialRK2()), term, y, ts).ys)(start)
    for a, b in zip(states, plain, strict=True):
        np.testing.assert_array_equal(a, b)
    field = jax.vmap(lambda t, q, v: _oscillator(t, (q, v), _ARGS))(ts, *states)
    for rate, expected in zip(rates, field, strict=True):
        np.testing.assert_allclose(rate, expected, rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(expected))))


def test_the_saved_rate_is_linear_between_step_ends():
    """Saved halfway through each step, the rate is the mean of the step ends' (the states are the wrapped
    solver's cubic Hermite interpolation)."""
    steps = jnp.linspace(0.0, 0.01, 11)
    halves = 0.5 * (steps[:-1] + steps[1:])
    y0 = (jnp.array([1.0]), jnp.array([0.0]))
    start = (y0, _oscillator(0.0, y0, _ARGS))

    def solve(y, ts):
        term = StateAndRateTerm(diffrax.ODETerm(_oscillator))
        return diffrax.diffeqsolve(term, WithEndRate(jc.ExponentialRK2()), steps[0], steps[-1], None, y, args=_ARGS,
                                   saveat=diffrax.SaveAt(ts=ts), stepsize_controller=diffrax.StepTo(ts=steps),
                                   max_steps=steps.size).ys[1]

    ends, middles = solve(start, steps), solve(start, halves)
    for end, middle in zip(ends, middles, strict=True):
        np.testing.assert_allclose(middle, 0.5 * (end[:-1] + end[1:]), rtol=1e-14, atol=1e-9)


def test_only_a_solver_that_holds_its_end_rate_is_wrapped():
    assert has_end_rate(jc.ExponentialRK2())
    assert not has_end_rate(jc.GeneralisedAlpha())  # its end acceleration is the equation at t + alpha_f h
    with pytest.raises(ValueError, match="solver=.*GeneralisedAlpha.*end_rate"):
        WithEndRate(jc.GeneralisedAlpha())


def _hammer_record(model, solver, count=None, sample_count=200, segment_count=12):
    """A short hammer record of ``model`` at 350 N: the response and the states; with ``count`` (a list),
    the field's evaluations at run time are added to ``count[0]``."""
    cable = jc.read_cable_file("paper").cable
    eq = jc.solve_equilibrium(cable, 350.0, segment_count)
    disc, chain = jc.discretise(segment_count), chain_for(model)
    direction = "vertical" if model == "planar" else "oblique"
    hammer = jc.hammer(cable, segment_count, segment=3, peak_n=1.0, direction=direction)
    q0 = chain.embed(eq.coordinates)
    directions = jnp.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    record = dynamics.Record(jnp.array([1.0, 3.0]), 1e-3, sample_count, directions)
    return jax.jit(lambda y: dynamics.simulate(cable, eq, disc, y, record, hammer, solver, chain))(
        (q0, jnp.zeros_like(q0)))


@pytest.mark.parametrize("model", ["planar", pytest.param("3d", marks=pytest.mark.slow)])
def test_an_exponential_record_reads_the_rates_it_integrated(model):
    """The chain's exponential record with its end rates equals the one that evaluates the field at every
    sample: the states to the bit, the sensors' accelerations to 1e-7 of the largest.  That floor is the
    field's rounding: a 1-ulp change of the coordinates moves the accelerations by ~1e-8 of the largest
    at n = 30 (the kHz axial springs multiply position rounding by omega^2 ~ 1e8)."""
    (response, states), (reference, reference_states) = (_hammer_record(model, s) for s in
                                                         (jc.ExponentialRK2(), _NoEndRate()))
    assert bool(response.ok) and bool(reference.ok)
    for a, b in zip(jax.tree_util.tree_leaves(states), jax.tree_util.tree_leaves(reference_states), strict=True):
        np.testing.assert_array_equal(a, b)
    scale = float(jnp.max(jnp.abs(reference.acceleration_m_s2)))
    np.testing.assert_allclose(response.acceleration_m_s2, reference.acceleration_m_s2, rtol=0, atol=1e-7 * scale)


def test_an_exponential_record_evaluates_the_field_twice_per_step(monkeypatch):
    """Counted at run time: two field evaluations per step, two at each phase's start (the hammer pulse
    and the free decay: the integrator's first rate and the one saved there) and two probes of the
    linearisation (the Jacobian-vector products, batched); none per sample (the field per sample would
    add one per chunk of `dynamics.SAMPLE_CHUNK` samples)."""
    count = [0]
    field = dynamics.vector_field

    def counted(t, y, motion):
        jax.debug.callback(lambda: count.__setitem__(0, count[0] + 1))
        return field(t, y, motion)

    monkeypatch.setattr(dynamics, "vector_field", counted)
    sample_count = 200
    jax.block_until_ready(_hammer_record("planar", jc.ExponentialRK2(), sample_count=sample_count)[0])
    cable = jc.read_cable_file("paper").cable
    pulse = dynamics.pulse_sample_count(jc.hammer(cable, 12, segment=3, peak_n=1.0), 1e-3)
    steps = pulse * dynamics.pulse_steps_per_sample(1, pulse) + (sample_count - 1 - pulse)
    assert count[0] == 2 * steps + 2 * 2 + 2, (count[0], steps)
