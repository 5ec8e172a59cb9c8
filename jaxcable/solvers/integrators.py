"""A diffrax solver for stiff second-order systems: generalised-alpha with a frozen-Jacobian Newton.

Why this solver.  The chain's axial and shear springs put modes near 1-12 kHz next to the 2-20 Hz modes of
interest.  Explicit schemes are bound to the kHz stability limit (dt ~ 2e-5 s); adaptive implicit schemes
(diffrax Kvaerno5 + PID) resolve the kHz transients they excite and re-factor a dense Jacobian every step.
The generalised-alpha method of Chung & Hulbert, in the first-order form of Jansen, Whiting & Hulbert
(2000), is the structural-dynamics answer: second order, unconditionally stable, and with a user-chosen
spectral radius ``rho_inf`` at infinite frequency, so modes with omega h >> 1 are damped out in a few
steps while modes with omega h << 1 see an algorithmic damping of order (omega h)^3.  Steps are then sized
for the modes of interest alone.

The implicit equations are solved by Newton's method with the Jacobian of the vector field frozen at the
initial state or at a state it is given, e.g. the equilibrium of the motion (simplified Newton), started
from the end acceleration extrapolated from the last three steps' (quadratic in time; linear on the
second step, the start's on the first).  For ``y = (q, v)``
with ``q' = v`` the q-rows of the Newton system are eliminated exactly, leaving one matrix
``alpha_m I - c J_vv - (c^2 / alpha_m) J_vq`` for the end acceleration.  For the chain it is block
tridiagonal, and `ChainSolver` (a lineax solver) probes it with 9 Jacobian-vector products and factors it
in O(n) once per solve; each Newton iteration is then one vector-field evaluation and one O(n) block
solve.  Around a static equilibrium the frozen Jacobian is the exact tangent to first order in the
amplitude, and the extrapolated start leaves it only the step's departure from a quadratic to remove.
The contraction rate that the stopping rule needs is measured whenever a step iterates twice and, when
carried over unmeasured, inflated from step to step (Hairer & Wanner), so a stale small rate cannot stop a
changing motion's iteration early: fewer iterations and a smaller Newton error than the previous step's
acceleration with the rate carried unchanged.  An iteration that fails to converge is reported in the
solution's ``result``.  Why this loop and not diffrax's ``VeryChord`` (its state cannot be carried from
step to step, and it always iterates twice): benchmarks/DECISIONS.md#newton.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
from jax.flatten_util import ravel_pytree

from . import sequential
from .blocks import BlockTridiagonal, ChainSolver, assemble_block_tridiagonal

__all__ = ["check_substeps", "steps_per_sample", "GeneralisedAlpha", "ExponentialRK2", "ExponentialPropagator",
           "exponential_propagator", "INTEGRATORS", "integrator_name"]


def check_substeps(substeps):
    """``substeps`` as an int >= 1, or None (the integrator's default); a one-line ValueError otherwise."""
    if substeps is None:
        return None
    number = isinstance(substeps, (int, float, np.number)) and not isinstance(substeps, bool)
    if not (number and np.isfinite(substeps) and int(substeps) == substeps and substeps >= 1):
        raise ValueError(f"substeps={substeps!r} is invalid: it must be an integer >= 1")
    return int(substeps)


def steps_per_sample(solver) -> int:
    """The fixed steps per sample interval of the integrator instance ``solver``: its ``substeps``, else
    its ``default_substeps``."""
    return solver.default_substeps if solver.substeps is None else solver.substeps


def _acceleration_jacobian(terms, t0, y0, args) -> tuple[jax.Array, jax.Array]:
    """``(d a / d q, d a / d v)``, each ``(N, N)``, of the acceleration part ``a`` of the vector field at
    ``(t0, y0)``, ``y0 = (q, v)``, in the flattened coordinates of `ravel_pytree`."""
    q0, v0 = y0
    flat_q, unravel_q = ravel_pytree(q0)
    flat_v, unravel_v = ravel_pytree(v0)

    def acceleration(fq, fv):
        return ravel_pytree(terms.vf(t0, (unravel_q(fq), unravel_v(fv)), args)[1])[0]

    return jax.jacfwd(acceleration, argnums=(0, 1))(flat_q, flat_v)


class AbstractFixedStepSolver(diffrax.AbstractSolver):
    """What jaxcable's two integrators share: second order, fixed steps (``diffrax.StepTo``), cubic
    Hermite dense output from the end-point states and rates, and ``substeps`` per sample of a time
    response (each class's ``default_substeps`` where None)."""

    default_substeps: ClassVar[int]
    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar[Callable[..., diffrax.AbstractLocalInterpolation]] = (
        diffrax.ThirdOrderHermitePolynomialInterpolation
    )

    def order(self, terms):
        return 2


class GeneralisedAlpha(AbstractFixedStepSolver):
    """Generalised-alpha (first-order form) for ``y = (q, v)`` with ``dq/dt = v``, fixed steps only.

    Attributes:
        rho_inf: spectral radius at infinite frequency in [0, 1]; 1 is the (non-dissipative) trapezoidal
            rule, smaller values damp high-frequency modes harder.
        newton_rtol, newton_atol: Newton stops once the velocity error it estimates it leaves (the last
            increment's size times theta / (1 - theta), theta the contraction rate) is below
            ``newton_rtol * |v| + newton_atol``, per step, sizes measured by ``velocity_norm``: the
            record's Newton error is the sum over its steps.  The default atol, 1e-10, sits just above
            the round-off floor of the chain's velocity increments (forces of 1e7 N/m springs on
            coordinates of ~1 m carry ~1e-9 N of round-off).
        velocity_norm: the size [m/s] of a velocity-like PyTree shaped like ``v``; None: its largest
            entry's magnitude.  `dynamics.simulate` sets `dynamics.SegmentSpeed`, the largest speed of a
            segment (the speed whose kinetic energy is the segment's), so that a rotation rate counts
            through its inertia and the size does not depend on the direction of the motion: the twist's
            fast, light rotations (m d^2 / 8, ~1/270 of the bending inertia at n = 30) and an oblique
            hit's split into two directions do not set the iteration count of a 3-D record
            (benchmarks/DECISIONS.md#newton).
        max_newton_steps: iterations per step before the step is reported as failed.
        substeps: fixed steps per sample interval of a time response (static; None: ``default_substeps``).
        linearisation: the state ``(q, v)`` (structure of ``y0``) whose Jacobian the Newton matrix is
            built from; None: each solve's initial state.  `dynamics.simulate` sets the equilibrium the
            motion vibrates about (at rest), which the exponential integrator linearises at too: over a
            free decay it is the mean state, where the state a free phase starts from (the end of a
            hammer pulse, displaced at the hit) is an extreme one, and for the 3-D chain it is planar, so
            the out-of-plane rows do not carry the start's couplings, and an oblique 3-D hit iterates
            fewer times (benchmarks/DECISIONS.md#newton).
        linear_solver: the lineax solver of the Newton systems, factored once per solve: `ChainSolver`
            (O(n); needs ``v`` of shape ``(size, b)``, the chain's coordinates, or ``((size, b), nodes)``
            with the support nodes' translations as its border) or any other, e.g.
            ``lineax.LU()`` for a system that is no chain.

    Use with ``diffrax.StepTo`` or ``diffrax.ConstantStepSize``: the Newton matrix is built for the first
    step's size.  Dense output is cubic Hermite from the end-point states and rates.
    """

    rho_inf: float = 0.8
    newton_rtol: float = 1e-7
    newton_atol: float = 1e-10
    max_newton_steps: int = 12
    linear_solver: lx.AbstractLinearSolver = ChainSolver()
    velocity_norm: Callable | None = None
    linearisation: tuple | None = None
    substeps: int | None = eqx.field(static=True, default=None, converter=check_substeps)

    #: steps per sample of a time response when ``substeps`` is None (~0.2 % error on a 1 kHz hammer test)
    default_substeps: ClassVar[int] = 4

    def __check_init__(self):
        if not 0.0 <= self.rho_inf <= 1.0:
            raise ValueError(f"rho_inf={self.rho_inf!r} is invalid: it must lie in [0, 1]")
        if self.velocity_norm is not None and not callable(self.velocity_norm):
            raise ValueError(f"velocity_norm={self.velocity_norm!r} is invalid: it must be None or a function of v")

    @property
    def coefficients(self) -> tuple[float, float, float]:
        """(alpha_m, alpha_f, gamma) of Jansen, Whiting & Hulbert (2000), Eqs. 19-20."""
        rho = self.rho_inf
        alpha_m = 0.5 * (3.0 - rho) / (1.0 + rho)
        alpha_f = 1.0 / (1.0 + rho)
        return alpha_m, alpha_f, 0.5 + alpha_m - alpha_f

    def newton_operator(self, terms, t0, t1, y0, args) -> lx.FunctionLinearOperator:
        """The Newton matrix of a step from ``t0`` to ``t1``, linearised at ``(t0, y0)``: the derivative of
        the step's implicit equation with respect to the end acceleration,
        ``alpha_m I - c J_vv - (c^2 / alpha_m) J_vq`` with ``c = alpha_f gamma h``, one Jacobian-vector
        product of the vector field per application."""
        alpha_m, alpha_f, gamma = self.coefficients
        c = alpha_f * gamma * (t1 - t0)
        q0, v0 = y0
        tree = jax.tree_util.tree_map

        def acceleration(q, v):
            return terms.vf(t0, (q, v), args)[1]

        def newton_matrix(d):
            tangent = tree(lambda x: (c**2 / alpha_m) * x, d), tree(lambda x: c * x, d)
            change = jax.jvp(acceleration, (q0, v0), tangent)[1]
            return tree(lambda x, a: alpha_m * x - a, d, change)

        return lx.FunctionLinearOperator(newton_matrix, jax.eval_shape(lambda: v0))

    def newton_solve(self, factored, residual):
        """The Newton matrix's inverse applied to ``residual`` (structure of ``v``), from `init`'s factors."""
        return self.linear_solver.compute(factored, residual, {})[0]

    def step_states(self, y0, rate0, h):
        """The states of a step of size ``h`` from ``y0`` with rates ``rate0`` as a function of the end
        acceleration ``a1``: ``a1 -> (y1, rate1, y_alpha)``, the q-rows solved exactly (the rate of q at
        t_{n+alpha_m} equals v at t_{n+alpha_f})."""
        alpha_m, alpha_f, gamma = self.coefficients
        (q0, v0), (aq0, av0) = y0, rate0
        tree = jax.tree_util.tree_map

        def states(av1):
            v1 = tree(lambda v, a0, a1: v + h * a0 + gamma * h * (a1 - a0), v0, av0, av1)
            v_alpha = tree(lambda a, b: a + alpha_f * (b - a), v0, v1)
            aq1 = tree(lambda a0, va: a0 + (va - a0) / alpha_m, aq0, v_alpha)
            q1 = tree(lambda q, a0, a1: q + h * a0 + gamma * h * (a1 - a0), q0, aq0, aq1)
            q_alpha = tree(lambda a, b: a + alpha_f * (b - a), q0, q1)
            return (q1, v1), (aq1, av1), (q_alpha, v_alpha)

        return states

    def init(self, terms, t0, t1, y0, args):
        rate = terms.vf(t0, y0, args)
        at = y0 if self.linearisation is None else self.linearisation
        factored = self.linear_solver.init(self.newton_operator(terms, t0, t1, at, args), {})
        flat = ravel_pytree(rate[1])[0]
        # theta = 1: iterate twice at first; no earlier accelerations yet (history length 0)
        return rate, factored, jnp.asarray(1.0, flat.dtype), (flat, flat, jnp.asarray(0, jnp.int32))

    @staticmethod
    def predicted(flat_av0, history, made_jump) -> jax.Array:
        """The start of the Newton iteration for the end acceleration: the quadratic through this step's
        start ``flat_av0`` and the two before it (``history = (a_{n-1}, a_{n-2}, known)``, ``known`` of them
        recorded), at the step's end, equal steps; linear with one earlier value, ``flat_av0`` with none or
        after a jump of the vector field (``made_jump``), where the history says nothing."""
        previous, before, known = history
        known = jnp.where(made_jump, 0, known)
        linear = 2.0 * flat_av0 - previous
        quadratic = 3.0 * (flat_av0 - previous) + before
        return jnp.where(known >= 2, quadratic, jnp.where(known == 1, linear, flat_av0))

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        rate0, factored, theta0, history = solver_state
        alpha_m, alpha_f, gamma = self.coefficients
        h = t1 - t0
        t_alpha = t0 + alpha_f * h
        flat_av0, unravel_v = ravel_pytree(rate0[1])
        tree = jax.tree_util.tree_map
        tree_states = self.step_states(y0, rate0, h)

        def states(flat_av1):
            return tree_states(unravel_v(flat_av1))

        def residual(flat_av1):
            _, _, y_alpha = states(flat_av1)
            force = ravel_pytree(terms.vf(t_alpha, y_alpha, args)[1])[0]
            return flat_av0 + alpha_m * (flat_av1 - flat_av0) - force

        # Hairer & Wanner's stopping rule for simplified Newton: with the contraction rate theta (the ratio
        # of successive increments, or the carried-over rate when only one increment exists), the remaining
        # error after an increment d is about theta / (1 - theta) d; stop once that is below tolerance.
        # Where the start is good and theta small, one vector-field evaluation per step suffices.
        def size(flat):  # of a velocity-like flat vector
            if self.velocity_norm is None:
                return jnp.max(jnp.abs(flat))
            return self.velocity_norm(unravel_v(flat))

        def tolerance(flat_av1):
            return self.newton_rtol * size(ravel_pytree(states(flat_av1)[0][1])[0]) + self.newton_atol

        def remaining(change, theta):
            return jnp.where(theta < 1.0, theta / (1.0 - theta), jnp.inf) * change

        def body(carry):
            flat_av1, change, theta, it = carry
            increment = -ravel_pytree(self.newton_solve(factored, unravel_v(residual(flat_av1))))[0]
            new_change = gamma * h * size(increment)
            theta = jnp.where(it >= 1, new_change / jnp.maximum(change, 1e-300), theta)
            return flat_av1 + increment, new_change, theta, it + 1

        def cond(carry):
            flat_av1, change, theta, it = carry
            done = (it >= 1) & (remaining(change, theta) <= tolerance(flat_av1))
            return (it < self.max_newton_steps) & ~done

        # The contraction rate is measured only in steps that iterate twice; carried over without a new
        # measurement it grows as theta^0.8 per step (Hairer & Wanner's RADAU5), so that a stale small
        # rate cannot keep stopping the iteration after one increment while the motion changes.
        theta_start = jnp.maximum(theta0, jnp.finfo(flat_av0.dtype).eps) ** 0.8
        init = (self.predicted(flat_av0, history, made_jump), jnp.asarray(jnp.inf, flat_av0.dtype), theta_start, 0)
        flat_av1, change, theta, _ = jax.lax.while_loop(cond, body, init)
        y1, rate1, _ = states(flat_av1)
        ok = (remaining(change, theta) <= tolerance(flat_av1)) & jnp.all(jnp.isfinite(flat_av1))
        result = diffrax.RESULTS.where(ok, diffrax.RESULTS.successful, diffrax.RESULTS.nonlinear_divergence)
        k0 = tree(lambda a: h * a, rate0)
        k1 = tree(lambda a: h * a, rate1)
        dense_info = dict(y0=y0, y1=y1, k0=k0, k1=k1)
        known = jnp.where(made_jump, 0, jnp.minimum(history[2] + 1, 2))  # a_n is from before a jump at t_n
        state = (rate1, factored, jnp.minimum(theta, 1.0), (flat_av0, history[0], known))
        return y1, None, dense_info, state, result

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)


class ExponentialPropagator(eqx.Module):
    """The exact step of ``du/dt = A u + B F`` for ``F`` linear in time over a step of ``step_s`` [s], for
    ``A`` block diagonal over ``groups`` of the coordinates.

    ``u = scale * (y - origin)`` in coordinates balanced by each coordinate's own frequency ``omega``:
    per group the scale ``(omega[g], 1)`` ``(2 N_g,)``; ``origin = (q0, 0)`` ``(2N,)``; ``B`` puts ``F``
    ``(N,)`` into the v-rows.  ``groups`` (static): tuples of indices into the N flattened coordinates that
    partition them, each group's coordinates and rates coupled to no other group's in ``A`` (one group holds
    everything by default; the 3-D chain's in-plane and out-of-plane families decouple at a planar state).
    Per group g of ``N_g`` coordinates, with ``u_g = (u[g], u[N + g])`` ``(2 N_g,)``: ``propagator[g] =
    exp(h A_g)`` ``(2 N_g, 2 N_g)``, ``phi_1[g] = h phi_1(h A_g) B_g`` and ``phi_2[g] = h phi_2(h A_g) B_g``
    ``(2 N_g, N_g)``; ``linear[g]``: the group's ``[J_vq, J_vv]`` in unbalanced coordinates, a dense
    ``(N_g, 2 N_g)`` matrix or, for a group of whole columns of a chain's blocks, its band rows
    ``(size, b_g, 6 b_g)`` on the balanced coordinates (`_band_rows`, applied in O(N_g): `linear_part`).
    ``layout`` (static): ``(size, width, columns)`` where the coordinates are a chain's ``(size, width)``
    and each group takes whole columns (``columns``, one tuple per group), so that the groups are
    separated by slicing columns; None: by gathers.
    """

    propagator: tuple
    phi_1: tuple
    phi_2: tuple
    step_s: jax.Array
    linear: tuple
    scale: tuple
    origin: jax.Array
    groups: tuple = eqx.field(static=True)
    layout: tuple | None = eqx.field(static=True, default=None)

    def _order(self) -> np.ndarray | None:
        """The static permutation of the 2N entries of ``u`` that lists each group's ``u_g`` in turn; None
        where that is the identity (one group), so that no gather is traced."""
        nd = sum(len(g) for g in self.groups)
        return _unless_identity(np.concatenate([np.concatenate([np.asarray(g), nd + np.asarray(g)])
                                                for g in self.groups]))

    def _by_columns(self) -> bool:
        """Whether the groups are separated by column slices (several groups and a `layout`): XLA:CPU
        fuses slices into the kernels that read them, where a gather is a kernel of its own per use
        (benchmarks/DECISIONS.md#xla-cpu-layout)."""
        return self.layout is not None and len(self.groups) > 1

    def _columns_of(self, flat: jax.Array) -> tuple:
        """Each group's entries of one flattened ``(size, width)`` array ``flat (N,)``, group-major."""
        size, width, columns = self.layout
        return tuple(_take_columns(flat.reshape(size, width), c).ravel() for c in columns)

    def split(self, u: jax.Array) -> tuple:
        """``(u_g, ...)`` of ``u (2N,)``."""
        if self._by_columns():
            q, v = jnp.split(u, 2)
            return tuple(jnp.concatenate(parts) for parts in zip(self._columns_of(q), self._columns_of(v),
                                                                   strict=True))
        order = self._order()
        ordered = u if order is None else u[order]
        return tuple(jnp.split(ordered, np.cumsum([2 * len(g) for g in self.groups])[:-1]))

    def merge(self, parts) -> jax.Array:
        """``u (2N,)`` of ``parts = (u_g, ...)`` (the inverse of `split`)."""
        if self._by_columns():
            size, width, columns = self.layout
            halves = [jnp.split(part, 2) for part in parts]
            return jnp.concatenate([_place_columns([h[k].reshape(size, len(c)) for h, c in
                                                    zip(halves, columns, strict=True)], columns, width).ravel()
                                    for k in (0, 1)])
        order = self._order()
        joined = jnp.concatenate(parts)
        return joined if order is None else joined[np.argsort(order)]

    def split_forces(self, force: jax.Array) -> tuple:
        """``(F[g], ...)`` of a v-row vector ``F (N,)``, by column slices or one gather (none for one group)."""
        if self._by_columns():
            return self._columns_of(force)
        order = _unless_identity(np.concatenate([np.asarray(g) for g in self.groups]))
        ordered = force if order is None else force[order]
        return tuple(jnp.split(ordered, np.cumsum([len(g) for g in self.groups])[:-1]))

    def balanced(self, flat: jax.Array) -> tuple:
        """The groups' balanced coordinates ``(u_g, ...)`` of the flattened state ``flat = (q, v)`` ``(2N,)``."""
        return tuple(s * u for s, u in zip(self.scale, self.split(flat - self.origin), strict=True))

    def unbalanced(self, parts) -> jax.Array:
        """The flattened state ``(q, v)`` ``(2N,)`` of the groups' balanced coordinates (inverse of `balanced`)."""
        return self.origin + self.merge([u / s for u, s in zip(parts, self.scale, strict=True)])

    def linear_part(self, index: int, u: jax.Array) -> jax.Array:
        """``[J_vq, J_vv] (u_g / scale_g)`` ``(N_g,)``: the linear part's v-rows of group ``index`` (static)
        at its balanced coordinates ``u (2 N_g,)``."""
        linear = self.linear[index]
        if linear.ndim == 2:  # dense, in unbalanced coordinates
            return linear @ (u / self.scale[index])
        size, width = linear.shape[:2]  # band rows (`_band_rows`): the scale is folded in
        segments = jnp.concatenate([part.reshape(size, width) for part in jnp.split(u, 2)], axis=1)
        padded = jnp.pad(segments, ((1, 1), (0, 0)))
        neighbours = jnp.concatenate([padded[:-2], padded[1:-1], padded[2:]], axis=1)  # (size, 6 width)
        return jnp.sum(linear * neighbours[:, None, :], axis=-1).reshape(-1)

    def then(self, other: ExponentialPropagator) -> ExponentialPropagator:
        """The propagator of this step followed by ``other`` (same linearisation), by the block algebra of
        the augmented exponential ``[[exp(hA), h phi_1 B, h^2 phi_2 B], [0, I, h I], [0, 0, I]]``."""
        h1, h2 = self.step_s, other.step_s
        blocks = []
        for e1, p1, q1, e2, p2, q2 in zip(self.propagator, self.phi_1, self.phi_2, other.propagator, other.phi_1,
                                          other.phi_2, strict=True):
            r = e2 @ (q1 * h1) + h1 * p2 + q2 * h2
            blocks.append((e2 @ e1, e2 @ p1 + p2, r / (h1 + h2)))
        propagator, phi_1, phi_2 = (tuple(x) for x in zip(*blocks, strict=True))
        return eqx.tree_at(lambda x: (x.propagator, x.phi_1, x.phi_2, x.step_s), self,
                           (propagator, phi_1, phi_2, h1 + h2))

    def times(self, count: int) -> ExponentialPropagator:
        """The propagator of ``count`` (static) consecutive steps, by repeated doubling."""
        result, power = None, self
        while count:
            if count & 1:
                result = power if result is None else result.then(power)
            count >>= 1
            if count:
                power = power.then(power)
        return result


def _take_columns(x: jax.Array, columns: tuple) -> jax.Array:
    """``x[:, columns]`` ``(size, len(columns))`` of ``x (size, width)`` for static ascending ``columns``,
    as slices of its runs of consecutive columns (no gather)."""
    runs, start = [], 0
    for k in range(1, len(columns) + 1):
        if k == len(columns) or columns[k] != columns[k - 1] + 1:
            runs.append(x[:, columns[start] : columns[k - 1] + 1])
            start = k
    return runs[0] if len(runs) == 1 else jnp.concatenate(runs, axis=1)


def _place_columns(blocks, columns, width: int) -> jax.Array:
    """``(size, width)`` whose ``columns[g]`` are ``blocks[g]`` ``(size, len(columns[g]))`` (the inverse of
    `_take_columns` over groups that partition the columns)."""
    where = {c: (g, k) for g, cols in enumerate(columns) for k, c in enumerate(cols)}
    return jnp.concatenate([blocks[where[c][0]][:, where[c][1] : where[c][1] + 1] for c in range(width)], axis=1)


def _unless_identity(order: np.ndarray) -> np.ndarray | None:
    """A static permutation, or None where it is the identity (nothing to gather)."""
    return None if np.array_equal(order, np.arange(order.size)) else order


def _band_rows(stiffness: BlockTridiagonal, damping: BlockTridiagonal, scale: jax.Array) -> jax.Array:
    """``(size, b, 6 b)``: per segment i the rows of ``[J_vq, J_vv]`` that act on segments i - 1, i, i + 1,
    as one row over their balanced coordinates ``(omega dq, v)`` side by side (zero past the ends):
    ``[K_(i,i-1) / w, C_(i,i-1), K_(i,i) / w, C_(i,i), K_(i,i+1) / w, C_(i,i+1)]`` with ``scale = (w, 1)``.
    One elementwise product and a sum apply it, which XLA:CPU fuses, where two `block_matvec` calls are
    dots and shifted adds of their own (benchmarks/DECISIONS.md#xla-cpu-layout)."""
    size, width = stiffness[1].shape[:2]
    zero = jnp.zeros((1, width, width), stiffness[1].dtype)

    def neighbours(blocks):  # the blocks of row i acting on segments i - 1, i, i + 1 (zero past the ends)
        lower, diag, upper = blocks
        return jnp.concatenate([zero, lower]), diag, jnp.concatenate([upper, zero])

    # 1 / omega of segments i - 1, i, i + 1, as columns (1 past the ends, where the blocks are zero)
    inverse = jnp.pad(1.0 / scale[: size * width].reshape(size, width), ((1, 1), (0, 0)), constant_values=1.0)
    parts = []
    for k, k_block, c_block in zip((0, 1, 2), neighbours(stiffness), neighbours(damping), strict=True):
        parts += [k_block * inverse[k : k + size][:, None, :], c_block]
    return jnp.concatenate(parts, axis=2)


def _column_group(group: np.ndarray, size: int, width: int) -> np.ndarray | None:
    """The columns of ``(size, width)`` blocks that the flattened indices ``group`` take whole (every
    segment's entries in those columns, segment by segment); None if they are not such a set."""
    columns = np.unique(group % width)
    whole = (np.arange(size)[:, None] * width + columns[None, :]).ravel()
    return columns if np.array_equal(group, whole) else None


def exponential_propagator(terms, t0, y0, args, step_s, groups=None,
                           jacobian: tuple[BlockTridiagonal, BlockTridiagonal] | None = None) -> ExponentialPropagator:
    """`ExponentialPropagator` of the vector field of ``terms`` linearised at ``(t0, y0)``, ``y0 = (q, v)``,
    for steps of ``step_s`` [s]: per group of ``groups`` (static index tuples partitioning the flattened
    coordinates of ``q``, whose Jacobian blocks between groups are dropped: exact only where they vanish,
    e.g. `jaxcable.physics.chains.Chain.decoupled_groups` at a planar state; default one group), one matrix
    exponential of the ``(4 N_g, 4 N_g)`` augmented matrix (Al-Mohy & Higham's construction of the phi
    functions), balanced so that scaling and squaring needs few squarings.  Two groups of N / 2 cost a
    quarter of one group's exponential and half its products per step.

    ``jacobian`` (optional): the Jacobian's ``(J_vq, J_vv)`` where ``q`` is a chain's ``(size, b)``, as
    `BlockTridiagonal` blocks of width b (`jaxcable.solvers.dynamics.acceleration_blocks`: 3 b
    Jacobian-vector products each, where ``jacfwd`` takes N); then each group that takes whole columns of
    the blocks applies its linear part as blocks, O(N_g) per step instead of a dense product, and where
    every group does, the groups are separated by column slices instead of gathers (``layout``).
    """
    flat_q = ravel_pytree(y0[0])[0]
    if jacobian is None:
        j_vq, j_vv = _acceleration_jacobian(terms, t0, y0, args)
    else:
        width = jacobian[0][1].shape[-1]
        if flat_q.shape != (jacobian[0][1].shape[0] * width,):
            raise ValueError(f"jacobian blocks of {jacobian[0][1].shape[0]} x {width} coordinates do not match the "
                             f"{flat_q.size} coordinates of q")
        j_vq, j_vv = (assemble_block_tridiagonal(blocks) for blocks in jacobian)
    nd = j_vq.shape[0]
    dtype = j_vq.dtype
    groups = (tuple(range(nd)),) if groups is None else tuple(tuple(int(i) for i in g) for g in groups)
    if sorted(i for g in groups for i in g) != list(range(nd)):
        raise ValueError(f"groups={groups!r} is invalid: they must partition the {nd} coordinates")
    omega = jnp.sqrt(jnp.abs(jnp.diagonal(j_vq)))
    omega = jnp.where(omega > 0.0, omega, 1.0)  # inert coordinates (zero rows) keep unit scale
    h = jnp.asarray(step_s, dtype)
    propagator, phi_1, phi_2, linear, scale, group_columns = [], [], [], [], [], []
    for group in groups:
        g = np.asarray(group)
        ng = g.size
        jq, jv, w = j_vq[np.ix_(g, g)], j_vv[np.ix_(g, g)], omega[g]
        zeros, eye = jnp.zeros((ng, ng), dtype), jnp.eye(ng, dtype=dtype)
        system = jnp.block([[zeros, jnp.diag(w)], [jq / w[None, :], jv]])  # A_g on (omega dq, v)
        augmented = jnp.block(
            [
                [h * system, h * jnp.concatenate([zeros, eye]), jnp.zeros((2 * ng, ng), dtype)],
                [jnp.zeros((ng, 3 * ng), dtype), h * eye],
                [jnp.zeros((ng, 4 * ng), dtype)],
            ]
        )
        exponential = sequential.expm(augmented, 64)
        propagator.append(exponential[: 2 * ng, : 2 * ng])
        phi_1.append(exponential[: 2 * ng, 2 * ng : 3 * ng])
        phi_2.append(exponential[: 2 * ng, 3 * ng :] / h)
        columns = None if jacobian is None else _column_group(g, jacobian[0][1].shape[0], width)
        group_columns.append(columns)
        scale.append(jnp.concatenate([w, jnp.ones_like(w)]))
        if columns is None:
            linear.append(jnp.concatenate([jq, jv], axis=1))
        else:  # the group's own blocks: rows and columns of the b-wide blocks in `columns`, as band rows
            own = (tuple(part[:, columns][:, :, columns] for part in blocks) for blocks in jacobian)
            linear.append(_band_rows(*own, scale[-1]))
    origin = jnp.concatenate([flat_q, jnp.zeros(nd, dtype)])
    whole_columns = all(c is not None for c in group_columns)
    layout = ((jacobian[0][1].shape[0], width, tuple(tuple(int(i) for i in c) for c in group_columns))
              if whole_columns else None)
    return ExponentialPropagator(tuple(propagator), tuple(phi_1), tuple(phi_2), h, tuple(linear), tuple(scale),
                                 origin, groups, layout)


class ExponentialRK2(AbstractFixedStepSolver):
    """Exponential Runge-Kutta of order 2 (Cox & Matthews 2002, ETD2RK) for ``y = (q, v)``, ``dq/dt = v``,
    with the linear part frozen; fixed steps only.

    Write ``u = (q - q0, v)`` and ``du/dt = A u + F(t, u)`` with ``A`` the Jacobian of the vector field at
    the linearisation point, and ``F`` the rest: the forcing, the nonlinearity and ``f`` there.  ``A`` is
    carried exactly by ``exp(h A)``, so the kHz axial and shear modes are neither unstable nor damped
    numerically: they keep their physical frequencies and damping at any step.  ``F`` (nonzero in the
    v-rows only) is interpolated linearly over the step::

        a = exp(h A) u_n + h phi_1(h A) F_n,    u_{n+1} = a + h phi_2(h A) (F(t_n + h, a) - F_n)

    Two vector-field evaluations and ~8 N_g^2 multiply-adds per step per group of a block-diagonal ``A``
    (`ExponentialPropagator`; the linear part's products O(N) where the propagator holds band rows, 4 N_g^2
    more where it is dense); no Newton iteration.  Each step continues from the balanced coordinates the
    last one ended with (carried in the solver state, so ``y0`` is not balanced again).

    Exact for linear systems with forcing linear in time over each step; second order otherwise, with an
    error constant proportional to the size of ``F``'s variation.  That makes it the method for the
    small, near-linear motions of a modal test; for large motions (``F`` comparable to ``A u``) the
    implicit `GeneralisedAlpha` with its Newton iteration is the robust choice.

    Attributes:
        propagator: an `ExponentialPropagator` for the step size used (e.g. from another solve, composed
            with `ExponentialPropagator.times`); None builds one at the initial state and first step.
        substeps: fixed steps per sample interval of a time response (static; None: ``default_substeps``).

    Use with ``diffrax.StepTo`` or ``diffrax.ConstantStepSize`` at the propagator's step size.
    """

    propagator: ExponentialPropagator | None = None
    substeps: int | None = eqx.field(static=True, default=None, converter=check_substeps)

    #: steps per sample of a time response when ``substeps`` is None (~0.04 % error on a 1 kHz hammer test)
    default_substeps: ClassVar[int] = 1

    def init(self, terms, t0, t1, y0, args):
        prop = exponential_propagator(terms, t0, y0, args, t1 - t0) if self.propagator is None else self.propagator
        rate = terms.vf(t0, y0, args)
        parts = prop.balanced(ravel_pytree(y0)[0])
        return rate, prop, self._remainder(prop, rate, parts), parts

    @staticmethod
    def _remainder(prop, rate, parts):
        """``F`` per group: the v-rows of ``rate`` minus the linear part at the balanced ``parts``."""
        forces = prop.split_forces(ravel_pytree(rate[1])[0])
        return tuple(f - prop.linear_part(i, u) for i, (f, u) in enumerate(zip(forces, parts, strict=True)))

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        # the step starts from the balanced coordinates it ended the last one with (y0 is their state)
        del made_jump
        rate0, prop, remainder0, parts0 = solver_state
        _, unravel = ravel_pytree(y0)

        def state(parts):
            return unravel(prop.unbalanced(parts))

        a = tuple(e @ u + p @ r for e, p, u, r in zip(prop.propagator, prop.phi_1, parts0, remainder0, strict=True))
        remainder_a = self._remainder(prop, terms.vf(t1, state(a), args), a)
        u1 = tuple(x + p @ (ra - r0) for x, p, ra, r0 in zip(a, prop.phi_2, remainder_a, remainder0, strict=True))
        y1 = state(u1)
        rate1 = terms.vf(t1, y1, args)
        ok = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in u1]))
        result = diffrax.RESULTS.where(ok, diffrax.RESULTS.successful, diffrax.RESULTS.nonlinear_divergence)
        tree = jax.tree_util.tree_map
        h = t1 - t0
        dense_info = dict(y0=y0, y1=y1, k0=tree(lambda r: h * r, rate0), k1=tree(lambda r: h * r, rate1))
        return y1, None, dense_info, (rate1, prop, self._remainder(prop, rate1, u1), u1), result

    @staticmethod
    def end_rate(solver_state):
        """The vector field at the last step's end state (at the initial state before the first step),
        which the next step starts from (`jaxcable.solvers.end_rates.WithEndRate` saves it)."""
        return solver_state[0]

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)


#: The nonlinear integrators by their command-line names.
INTEGRATORS = {"generalised-alpha": GeneralisedAlpha, "exponential": ExponentialRK2}


def integrator_name(solver) -> str:
    """The command-line name of an integrator instance (see `INTEGRATORS`)."""
    return next(name for name, kind in INTEGRATORS.items() if isinstance(solver, kind))
