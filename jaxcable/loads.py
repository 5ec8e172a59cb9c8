"""Excitations of a time response: material points of the chain, the hammer pulse, the released weight of
experiment B, and initial displacement / velocity fields.

A material point is named by its arclength ``s`` [m] along the unstretched cable from the left support;
it lies on segment ``i = floor(s / l)`` at ``s - (i + 1/2) l`` from that segment's centre along its axis.
Its position is a differentiable function of the coordinates, so a force applied there becomes the
generalised force ``grad_q (F . P(q))`` (virtual work) and a sensor there reads ``P``, ``dP/dt`` and
``d^2P/dt^2`` by forward-mode autodiff: no kinematics is written twice.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .cable import Cable, segment_constants
from .model import Discretisation, potential_energy
from .statics import Equilibrium, _finish, _root_find

__all__ = [
    "Hammer",
    "hammer",
    "material_point",
    "point_force",
    "weighted_equilibrium",
    "initial_state",
    "check_position",
]


def check_position(name: str, arclength_m, cable: Cable) -> None:
    """Raise ValueError (before tracing) unless ``0 <= arclength_m <= span``."""
    if isinstance(arclength_m, jax.core.Tracer) or isinstance(cable.span_m, jax.core.Tracer):
        return
    s = np.atleast_1d(np.asarray(arclength_m, dtype=float))
    span = float(np.max(np.asarray(cable.span_m)))
    bad = ~np.isfinite(s) | (s < 0) | (s > span)
    if np.any(bad):
        raise ValueError(f"{name}={float(s[bad][0])!r} is invalid: it must lie on the cable, in [0, {span:g}] m")


def material_point(q, arclength_m, cable: Cable, disc: Discretisation) -> jax.Array:
    """Position ``(2,)`` [m] of the material point at arclength ``arclength_m`` for coordinates ``q``.

    A point on a joint (within 1e-9 of a segment length) belongs to the segment on its right: the two
    segment ends there are distinct points joined by the axial and shear springs, and a tie left to
    round-off would pick either end depending on how the division was compiled (their accelerations differ
    by the kHz spring modes).
    """
    length = segment_constants(cable, disc.segment_count).length_m
    index = jnp.clip(jnp.floor(arclength_m / length + 1e-9), 0, disc.segment_count - 1).astype(jnp.int32)
    offset = arclength_m - (index + 0.5) * length
    x, y, theta = q[index, 0], q[index, 1], q[index, 2]
    return jnp.stack([x + offset * jnp.cos(theta), y + offset * jnp.sin(theta)])


def point_force(q, force_n, arclength_m, cable: Cable, disc: Discretisation) -> jax.Array:
    """Generalised force ``(size, 3)`` of a force ``force_n (2,)`` [N] (inertial frame) applied at the
    material point ``arclength_m``: the gradient of its virtual work."""
    return jax.grad(lambda qq: jnp.dot(force_n, material_point(qq, arclength_m, cable, disc)))(q)


class Hammer(eqx.Module):
    """A half-sine force pulse normal to the span (+y is up), starting at t = 0.

    Attributes:
        arclength_m: impact point along the cable from the left support [m].
        peak_n: peak force [N]; positive pushes up.
        duration_s: pulse length tau [s]; the impulse is 2 peak tau / pi.
    """

    arclength_m: jax.Array
    peak_n: jax.Array
    duration_s: jax.Array

    def force_n(self, t) -> jax.Array:
        """Force [N] at time ``t`` [s]."""
        on = (t >= 0.0) & (t <= self.duration_s)
        return jnp.where(on, self.peak_n * jnp.sin(jnp.pi * jnp.clip(t, 0.0, None) / self.duration_s), 0.0)

    @property
    def impulse_n_s(self) -> jax.Array:
        return 2.0 * self.peak_n * self.duration_s / jnp.pi


def hammer(
    cable: Cable,
    segment_count: int,
    segment: int | None = None,
    position_m: float | None = None,
    peak_n: float | None = None,
    impulse_n_s: float | None = None,
    duration_s: float = 0.003,
) -> Hammer:
    """A `Hammer` at the centre of ``segment`` (1-based, as the paper's "7th of 30") or at arclength
    ``position_m`` [m], given its ``peak_n`` [N] or its ``impulse_n_s`` [N s] (default peak 1 N: ~0.1 mm
    at midspan at 350 N, in the linear range).

    Checks the configuration before anything is traced.
    """
    if (segment is None) == (position_m is None):
        raise ValueError("give exactly one of segment (1-based) and position_m")
    if segment is not None:
        if int(segment) != segment or not 1 <= int(segment) <= segment_count:
            raise ValueError(f"segment={segment!r} is invalid: it must be an integer in [1, {segment_count}]")
        position_m = (int(segment) - 0.5) * cable.span_m / segment_count
    check_position("position_m", position_m, cable)
    if not np.isfinite(duration_s) or duration_s <= 0:
        raise ValueError(f"duration_s={duration_s!r} is invalid: it must be a positive number of seconds")
    if peak_n is not None and impulse_n_s is not None:
        raise ValueError("give at most one of peak_n and impulse_n_s")
    if impulse_n_s is not None:
        if not np.isfinite(impulse_n_s):
            raise ValueError(f"impulse_n_s={impulse_n_s!r} is invalid: it must be finite")
        peak_n = np.pi * impulse_n_s / (2.0 * duration_s)
    peak_n = 1.0 if peak_n is None else peak_n
    if not np.isfinite(peak_n):
        raise ValueError(f"peak_n={peak_n!r} is invalid: it must be finite")
    f64 = lambda x: jnp.asarray(x, dtype=jnp.float64)  # noqa: E731
    return Hammer(f64(position_m), f64(peak_n), f64(duration_s))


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
    q, ok, steps = _root_find(_weighted_residual, eq.coordinates, args)
    return _finish(q, eq.stretch_m, cable, disc, ok & eq.converged, steps)


def initial_state(
    eq: Equilibrium, displacement=None, velocity=None
) -> tuple[jax.Array, jax.Array]:
    """State ``(q, v)``, each ``(size, 3)``: the equilibrium coordinates plus ``displacement`` and the
    velocity ``velocity`` (generalised (x [m], y [m], theta [rad]) and their rates; default zero)."""
    q = eq.coordinates
    dq = jnp.zeros_like(q) if displacement is None else jnp.asarray(displacement, dtype=q.dtype)
    v = jnp.zeros_like(q) if velocity is None else jnp.asarray(velocity, dtype=q.dtype)
    if dq.shape != q.shape or v.shape != q.shape:
        raise ValueError(f"displacement and velocity must have shape {q.shape}, not {dq.shape} / {v.shape}")
    return q + dq, v
