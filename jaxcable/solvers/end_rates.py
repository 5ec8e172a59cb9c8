"""Saving an integrator's rates beside its states, for the price of the states alone.

A record's sensors read accelerations, so a time response needs the rate ``dy/dt = f(t, y)`` at every
sample as well as the state ``y``.  diffrax saves states only, and evaluating ``f`` again at every saved
state costs one vector-field evaluation per sample, a tenth to a seventh of an exponential record's
instructions (benchmarks/DECISIONS.md#record-rates).  An explicit integrator that evaluates ``f`` at each
step's end state anyway (`ExponentialRK2`: it starts the next step) already holds that rate.
`WithEndRate` makes it part of what the integrator advances: its state is ``(y, rate)``, so
``SaveAt(ts=...)`` saves both.

Generalised-alpha has no such rate: its end acceleration satisfies the equation of motion at
``t_n + alpha_f h``, not at the end state, and differs from ``f(t_{n+1}, y_{n+1})``: read as the sensors'
accelerations of the planar 2 s hammer record at n = 30, by 0.6 % of their peak (0.4 % RMS; 2e-4 after
the first 0.1 s), the size of the method's own error there.  A record made with it evaluates the field at
the samples instead.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import diffrax
import jax
import jax.numpy as jnp

__all__ = ["WithEndRate", "StateAndRateTerm", "StateAndRateInterpolation", "has_end_rate"]


def has_end_rate(solver) -> bool:
    """Whether the diffrax solver ``solver`` holds the vector field at each step's end state in its
    solver state (it has ``end_rate(solver_state)``), so that `WithEndRate` can save it."""
    return callable(getattr(solver, "end_rate", None))


class StateAndRateTerm(diffrax.AbstractTerm):
    """The term of `WithEndRate`'s ``(y, rate)``: ``term`` (the vector field of ``y``) for ``y``; the
    ``rate`` part is carried, not integrated, and its own rate reads zero."""

    term: diffrax.AbstractTerm

    def vf(self, t, y, args):
        rate = self.term.vf(t, y[0], args)
        return rate, jax.tree_util.tree_map(jnp.zeros_like, rate)

    def contr(self, t0, t1, **kwargs):
        return self.term.contr(t0, t1, **kwargs)

    def prod(self, vf, control):
        return self.term.prod(vf[0], control), self.term.prod(vf[1], control)


class _StateTerm(diffrax.AbstractTerm):
    """The term of ``y`` alone, for the wrapped solver, from the ``(y, rate)`` terms diffrax hands
    `WithEndRate` (a `StateAndRateTerm`, possibly inside diffrax's own wrappers)."""

    terms: diffrax.AbstractTerm

    def vf(self, t, y, args):
        return self.terms.vf(t, (y, None), args)[0]  # the rate part is never read

    def contr(self, t0, t1, **kwargs):
        return self.terms.contr(t0, t1, **kwargs)

    def prod(self, vf, control):
        return self.terms.prod((vf, vf), control)[0]


class StateAndRateInterpolation(diffrax.AbstractLocalInterpolation):
    """Over one step: the wrapped solver's own interpolation of the state, and the rate linear between
    the step's end-point rates (exact at the end points, the sample times of a record)."""

    t0: float
    t1: float
    state: diffrax.AbstractLocalInterpolation
    rate: diffrax.LocalLinearInterpolation

    def __init__(self, *, t0, t1, state_cls, state, rate0, rate1):
        self.t0, self.t1 = t0, t1
        self.state = state_cls(t0=t0, t1=t1, **state)
        self.rate = diffrax.LocalLinearInterpolation(t0=t0, t1=t1, y0=rate0, y1=rate1)

    def evaluate(self, t0, t1=None, left: bool = True):
        return self.state.evaluate(t0, t1, left), self.rate.evaluate(t0, t1, left)


class WithEndRate(diffrax.AbstractSolver):
    """The integrator ``solver`` advancing ``(y, rate)``: ``y`` as ``solver`` does, and ``rate`` the vector
    field at ``y``, read from ``solver``'s state (``solver.end_rate``; see `has_end_rate`).  Its term is
    a `StateAndRateTerm` of the term ``solver`` integrates.

    The ``rate`` part of ``y0`` is what diffrax saves where it saves the initial state itself; give the
    field at ``y0`` there.  Steps never read it: each starts from ``solver``'s state.  Same step rules,
    order and results as ``solver``.
    """

    solver: diffrax.AbstractSolver

    term_structure: ClassVar = StateAndRateTerm

    def __check_init__(self):
        if not has_end_rate(self.solver):
            raise ValueError(f"solver={self.solver!r} is invalid: it holds no end-of-step rate (end_rate)")

    @property
    def interpolation_cls(self) -> Callable[..., StateAndRateInterpolation]:
        state_cls = self.solver.interpolation_cls
        return lambda **info: StateAndRateInterpolation(state_cls=state_cls, **info)

    def order(self, terms):
        return self.solver.order(terms)

    def init(self, terms, t0, t1, y0, args):
        return self.solver.init(_StateTerm(terms), t0, t1, y0[0], args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        rate0 = self.solver.end_rate(solver_state)
        y1, error, dense_info, solver_state, result = self.solver.step(_StateTerm(terms), t0, t1, y0[0], args,
                                                                       solver_state, made_jump)
        rate1 = self.solver.end_rate(solver_state)
        info = dict(state=dense_info, rate0=rate0, rate1=rate1)
        return (y1, rate1), error, info, solver_state, result

    def func(self, terms, t0, y0, args):
        rate = self.solver.func(_StateTerm(terms), t0, y0[0], args)
        return rate, jax.tree_util.tree_map(jnp.zeros_like, rate)
