"""Static equilibrium: the sagged shape at a given end stretch, and the stretch that gives a target
load-cell tension.

Both are root finds of the energy gradient with optimistix Newton; its implicit adjoint makes gradients
of the equilibrium (and everything computed from it) exact with respect to every cable parameter and the
target tension.  The solver starts from an analytic catenary, so no start on the singular straight,
untensioned, gravity-loaded configuration is ever needed.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx

from ..physics.cable import Cable
from ..physics.model import (
    Discretisation,
    joint_points,
    load_cell_force,
    material_point,
    potential_energy,
    segment_mask,
    support_reaction,
)
from ..physics.stringing import FixedSpan, strung_cable
from .blocks import ChainSolver

__all__ = [
    "all_finite",
    "Equilibrium",
    "equilibrium",
    "equilibrium_at_stretch",
    "fixed_span_equilibrium",
    "catenary_guess",
    "minimum_tension_n",
    "check_tension",
    "joint_positions",
    "midspan_sag",
    "weighted_equilibrium",
    "newton_root_find",
    "TENSION_RTOL",
    "BALANCE_RTOL",
]

#: Relative accuracy to which the load cell must read the target tension.
TENSION_RTOL = 1e-9
#: Largest force imbalance [N] at any coordinate, relative to the tension, that accepts an equilibrium
#: whose Newton iteration stalled at round-off.
BALANCE_RTOL = 1e-9
# Residuals are made dimensionless (forces / EA, tension error / T) so that one `atol` means "tension to
# 1e-10 relative, forces to 1e-10 EA"; Newton itself is invariant to this scaling of the equations.
# Every Newton step probes the block-tridiagonal Jacobian with ~11 products and solves it in O(n)
# (`ChainSolver`), instead of materialising a dense (3n+1)^2 Jacobian; the implicit adjoint uses it too.
_NEWTON = optx.Newton(rtol=1e-10, atol=1e-10, linear_solver=ChainSolver())


class _TangentSolver(ChainSolver):
    """`ChainSolver` for the implicit adjoint: the tangent of an equilibrium that failed (a non-finite
    root, already flagged by ``converged``) is 0 instead of an exception that would abort a whole batch,
    a Jacobian or an optimiser's rejected trial step."""

    def compute(self, state, vector, options):
        finite = jax.tree_util.tree_map(lambda x: jnp.where(jnp.isfinite(x), x, 0.0), vector)
        solution, result, stats = super().compute(state, finite, options)
        return jax.tree_util.tree_map(lambda x: jnp.where(jnp.isfinite(x), x, 0.0), solution), result, stats


_ADJOINT = optx.ImplicitAdjoint(linear_solver=_TangentSolver())
_MAX_STEPS = 64


class Equilibrium(eqx.Module):
    """A static equilibrium.

    Attributes:
        coordinates: ``(size, 3)`` generalised coordinates (x_G [m], y_G [m], theta [rad]).
        stretch_m: displacement of the right support from the unstretched length [m] (negative when a
            sagged cable needs its ends closer than its length).
        tension_n: load-cell reading at the left end [N].
        horizontal_tension_n: horizontal component of the support force H [N].
        sag_m: depth of the centreline below the chord at midspan [m].
        converged: bool; False when Newton failed, or when the load cell misses the target by more than
            `TENSION_RTOL` (for `equilibrium`).
        steps: Newton iterations taken.
    """

    coordinates: jax.Array
    stretch_m: jax.Array
    tension_n: jax.Array
    horizontal_tension_n: jax.Array
    sag_m: jax.Array
    converged: jax.Array
    steps: jax.Array


def minimum_tension_n(cable: Cable) -> jax.Array:
    """Lowest reachable load-cell tension [N]: a suspended cable's end carries at least half its weight."""
    return 0.5 * cable.weight_per_length_n_m * cable.span_m


def check_tension(cable: Cable, tension_n) -> None:
    """Raise ValueError (before tracing) for a non-positive, non-finite or unreachable tension."""
    if isinstance(tension_n, jax.core.Tracer):
        return
    t = np.asarray(tension_n, dtype=float)
    bad = ~np.isfinite(t) | (t <= 0)
    if np.any(bad):
        raise ValueError(f"tension_n={float(t[bad].flat[0])!r} is invalid: it must be a positive finite number")
    if isinstance(cable.gravity_m_s2, jax.core.Tracer) or isinstance(cable.span_m, jax.core.Tracer):
        return
    t_min = np.asarray(minimum_tension_n(cable))
    low = t <= t_min
    if np.any(low):
        raise ValueError(
            f"tension_n={float(np.broadcast_to(t, low.shape)[low].flat[0])!r} cannot be reached: the load cell "
            f"reads at least half the cable weight, {float(np.max(t_min)):.4g} N"
        )


def catenary_guess(cable: Cable, horizontal_tension_n, disc: Discretisation):
    """Coordinates ``(size, 3)`` and chord [m] of an inextensible catenary of length L (1 + H / EA).

    Segment end points are placed at equal arclength on the catenary (closed form); with no gravity the
    cable is straight.  Inert segments are at 0.
    """
    n = disc.segment_count
    h = horizontal_tension_n
    w = cable.weight_per_length_n_m
    length = cable.span_m * (1.0 + h / cable.axial_stiffness_n)
    sagged = w * length / h > 1e-9
    w_safe = jnp.where(sagged, w, 1.0)
    a = h / w_safe  # catenary parameter [m]
    half = 0.5 * length / a
    chord = jnp.where(sagged, 2.0 * a * jnp.arcsinh(half), length)
    s = length * jnp.arange(disc.size + 1) / n  # arclength of joint j
    # Arclength from the left end is a (sinh((x - c/2)/a) + sinh(c/(2a))), and sinh(c/(2a)) = half.
    x_sag = 0.5 * chord + a * jnp.arcsinh(s / a - half)
    y_sag = a * (jnp.cosh((x_sag - 0.5 * chord) / a) - jnp.sqrt(1.0 + half**2))
    x = jnp.where(sagged, x_sag, s)
    y = jnp.where(sagged, y_sag, 0.0)
    mid = 0.5 * jnp.stack([x[1:] + x[:-1], y[1:] + y[:-1]], axis=-1)
    theta = jnp.arctan2(y[1:] - y[:-1], x[1:] - x[:-1])
    q = jnp.concatenate([mid, theta[:, None]], axis=-1)
    q = jnp.where(segment_mask(disc)[:, None], q, 0.0)
    return jax.lax.stop_gradient(q), jax.lax.stop_gradient(chord)


def joint_positions(q, stretch_m, cable: Cable, disc: Discretisation) -> jax.Array:
    """Centreline points ``(size + 1, 2)`` [m]: midpoints of the two points each joint links."""
    left, right = joint_points(q, stretch_m, cable, disc)
    return 0.5 * (left + right)


def midspan_sag(q, stretch_m, cable: Cable, disc: Discretisation) -> jax.Array:
    """Depth [m] of the centreline below the chord at x = chord / 2 (linear interpolation)."""
    p = joint_positions(q, stretch_m, cable, disc)
    j = jnp.arange(disc.size + 1)
    # Inert joints go beyond the right support, keeping x increasing for interp.
    x = jnp.where(j <= disc.segment_count, p[:, 0], cable.span_m * (2.0 + j))
    return -jnp.interp(0.5 * (cable.span_m + stretch_m), x, p[:, 1])


def _gradient(q, stretch_m, cable, disc):
    return jax.grad(potential_energy)(q, stretch_m, cable, disc)


def _stretch_residual(q, args):
    cable, disc, stretch_m = args
    return _gradient(q, stretch_m, cable, disc) / cable.axial_stiffness_n


def _tension_residual(y, args):
    cable, disc, tension_n = args
    q, stretch_m = y
    force = _gradient(q, stretch_m, cable, disc) / cable.axial_stiffness_n
    return force, load_cell_force(q, stretch_m, cable, disc) / tension_n - 1.0


def all_finite(tree) -> jax.Array:
    """Whether every leaf of ``tree`` is finite everywhere (a scalar bool array)."""
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)]))


def _polish(residual, y, args):
    """One more Newton step on the value only.  Newton stops once the step is below its tolerance, so this
    step takes the solution to round-off (quadratic convergence); gradients still come from the implicit
    adjoint of the root find, which this step does not touch."""
    y_fixed, args_fixed = jax.lax.stop_gradient((y, args))
    value, linear = jax.linearize(lambda z: residual(z, args_fixed), y_fixed)
    operator = lx.FunctionLinearOperator(linear, jax.eval_shape(lambda: y_fixed))
    step = lx.linear_solve(operator, value, ChainSolver(), throw=False).value
    finite = all_finite(step)
    return jax.tree_util.tree_map(lambda a, b: a - jnp.where(finite, b, 0.0), y, step)


def newton_root_find(residual, y0, args):
    """Newton root find of ``residual(y, args)`` with the implicit adjoint (`ChainSolver` for the Jacobian:
    ``y`` is a chain's coordinates ``(size, b)``, optionally bordered), then a value-only polish; returns
    ``(value, ok, steps)``."""
    sol = optx.root_find(
        residual, _NEWTON, y0, args=args, max_steps=_MAX_STEPS, throw=False, adjoint=_ADJOINT
    )
    value = _polish(residual, sol.value, args)
    return value, (sol.result == optx.RESULTS.successful) & all_finite(value), sol.stats["num_steps"]


def _finish(q, stretch_m, cable, disc, ok, steps) -> Equilibrium:
    return Equilibrium(
        coordinates=q,
        stretch_m=stretch_m,
        tension_n=load_cell_force(q, stretch_m, cable, disc),
        horizontal_tension_n=support_reaction(q, stretch_m, cable, disc)[0],
        sag_m=midspan_sag(q, stretch_m, cable, disc),
        converged=ok,
        steps=steps,
    )


def _horizontal_from_tension(cable: Cable, tension_n):
    vertical = 0.5 * cable.weight_per_length_n_m * cable.span_m * (1.0 + tension_n / cable.axial_stiffness_n)
    return jnp.sqrt(jnp.maximum(tension_n**2 - vertical**2, (1e-3 * tension_n) ** 2))


def equilibrium(cable: Cable, tension_n, disc: Discretisation) -> Equilibrium:
    """Equilibrium at which the load cell reads ``tension_n`` [N]; the stretch is solved for.

    Unbatched and un-jitted: call it inside your own jit / vmap, or use `jaxcable.solve_equilibrium` / `sweep`.
    """
    tension_n = jnp.asarray(tension_n, dtype=jnp.float64)
    q0, chord = catenary_guess(cable, _horizontal_from_tension(cable, tension_n), disc)
    y0 = (q0, chord - cable.span_m)
    (q, stretch), ok, steps = newton_root_find(_tension_residual, y0, (cable, disc, tension_n))
    eq = _finish(q, stretch, cable, disc, ok, steps)
    on_target = jnp.abs(eq.tension_n - tension_n) <= TENSION_RTOL * jnp.abs(tension_n)
    return eqx.tree_at(lambda e: e.converged, eq, _accepted(eq, cable, disc, ok, tension_n) & on_target)


def _accepted(eq: Equilibrium, cable: Cable, disc: Discretisation, ok, tension_n):
    """Newton converged, or its polished state balances.  Newton's step test cannot pass where round-off
    in forces of order EA moves the weakly held coordinates by more than its tolerance (tension ~1e-7 EA,
    a stiff rod; found by the property tests): the state is accepted when its forces balance to
    BALANCE_RTOL of the tension or to the round-off floor of the axial springs, (EA / l) * eps * L =
    n eps EA, whichever is larger."""
    imbalance = jnp.max(jnp.abs(_gradient(eq.coordinates, eq.stretch_m, cable, disc)))
    floor = 16.0 * disc.segment_count * jnp.finfo(jnp.float64).eps * cable.axial_stiffness_n
    return ok | (jnp.isfinite(imbalance) & (imbalance <= BALANCE_RTOL * jnp.abs(tension_n) + floor))


def _measured(target: str, q, stretch_m, cable: Cable, disc: Discretisation):
    """The quantity a `FixedSpan` target names, at a state."""
    if target == "tension_n":
        return load_cell_force(q, stretch_m, cable, disc)
    if target == "horizontal_tension_n":
        return support_reaction(q, stretch_m, cable, disc)[0]
    return midspan_sag(q, stretch_m, cable, disc)


def _fixed_span_residual(y, args):
    cable, disc, spec = args
    q, length = y
    strung = strung_cable(cable, length)
    stretch = spec.support_distance_m - length
    force = _gradient(q, stretch, strung, disc) / cable.axial_stiffness_n
    return force, _measured(spec.target, q, stretch, strung, disc) / spec.value - 1.0


def fixed_span_equilibrium(cable: Cable, spec: FixedSpan, disc: Discretisation) -> tuple[Cable, Equilibrium]:
    """Fixed-span tensioning: the unstretched length between supports ``spec.support_distance_m`` apart at
    which ``spec.target`` equals ``spec.value``; returns the strung cable (``span_m`` = that length [m]) and
    its equilibrium (``stretch_m`` = distance - length), which every solver above takes as they are.

    Newton on (coordinates, length) with the same bordered O(n) solves and implicit adjoint as
    `equilibrium`, from the catenary of the target's horizontal tension H0 through both supports (for a
    tension, H0 as in `equilibrium`; for a sag s, the parabola's w D^2 / (8 s)), whose length is
    2 a sinh(D / 2a) / (1 + H0 / EA), a = H0 / w.  ``converged`` also requires the target to be met to
    `TENSION_RTOL`.  Unbatched and un-jitted."""
    distance = spec.support_distance_m
    w = cable.weight_per_length_n_m
    at_distance = strung_cable(cable, distance)
    if spec.target == "tension_n":
        h0 = _horizontal_from_tension(at_distance, spec.value)
    elif spec.target == "horizontal_tension_n":
        h0 = spec.value
    else:
        h0 = w * distance**2 / (8.0 * spec.value)
    sagged = w > 0
    a = h0 / jnp.where(sagged, w, 1.0)
    hanging = jnp.where(sagged, 2.0 * a * jnp.sinh(0.5 * distance / a), distance)
    length0 = jax.lax.stop_gradient(hanging / (1.0 + h0 / cable.axial_stiffness_n))
    q0, _ = catenary_guess(strung_cable(cable, length0), h0, disc)
    (q, length), ok, steps = newton_root_find(_fixed_span_residual, (q0, length0), (cable, disc, spec))
    strung = strung_cable(cable, length)
    eq = _finish(q, distance - length, strung, disc, ok, steps)
    reached = _measured(spec.target, q, eq.stretch_m, strung, disc)
    on_target = jnp.abs(reached - spec.value) <= TENSION_RTOL * jnp.abs(spec.value)
    return strung, eqx.tree_at(lambda e: e.converged, eq, _accepted(eq, strung, disc, ok, eq.tension_n) & on_target)


def _chord_error(log_h, args):
    cable, disc, target = args
    return catenary_guess(cable, jnp.exp(log_h), disc)[1] - target


# Bisection in log H for the starting catenary: its chord grows monotonically with H.  The start only has
# to be close for Newton; 1e-12 in log H and 1e-10 m on the chord are far inside its basin.
_BISECTION = optx.Bisection(rtol=1e-12, atol=1e-10, flip=False)


def equilibrium_at_stretch(cable: Cable, stretch_m, disc: Discretisation) -> Equilibrium:
    """Equilibrium with the right support displaced by ``stretch_m`` [m] from the unstretched length.

    The starting catenary's horizontal tension is found by bisection (in log H, `optimistix.Bisection`) on
    its chord, bracketed by 1e-6 N and 10 EA.
    """
    stretch_m = jnp.asarray(stretch_m, dtype=jnp.float64)
    target = cable.span_m + stretch_m
    lower, upper = jnp.log(1e-6), jnp.log(10.0 * cable.axial_stiffness_n)
    start = optx.root_find(_chord_error, _BISECTION, 0.5 * (lower + upper), args=(cable, disc, target),
                           options=dict(lower=lower, upper=upper), max_steps=200, throw=False)
    q0, _ = catenary_guess(cable, jnp.exp(start.value), disc)
    q, ok, steps = newton_root_find(_stretch_residual, q0, (cable, disc, stretch_m))
    return _finish(q, stretch_m, cable, disc, ok, steps)


def _weighted_residual(q, args):
    cable, disc, stretch_m, mass_kg, arclength_m = args

    def energy(qq):
        lift = mass_kg * cable.gravity_m_s2 * material_point(qq, arclength_m, cable, disc)[1]
        return potential_energy(qq, stretch_m, cable, disc) + lift

    return jax.grad(energy)(q) / cable.axial_stiffness_n


def weighted_equilibrium(cable: Cable, eq: Equilibrium, disc: Discretisation, mass_kg, arclength_m) -> Equilibrium:
    """Equilibrium with a weight ``mass_kg * g`` [kg] hung at ``arclength_m`` and the supports where ``eq``
    has them (experiment B: the cable is tensioned first, then the weight hung on it).

    Newton from ``eq`` with the implicit adjoint, so the released state is differentiable in every
    parameter and in the mass.  ``tension_n`` of the result is the load cell's reading with the weight on.
    """
    args = (cable, disc, eq.stretch_m, jnp.asarray(mass_kg, jnp.float64), jnp.asarray(arclength_m, jnp.float64))
    q, ok, steps = newton_root_find(_weighted_residual, eq.coordinates, args)
    return _finish(q, eq.stretch_m, cable, disc, ok & eq.converged, steps)
