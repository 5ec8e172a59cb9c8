"""Excitations of a time response, one concept behind one interface: `Rest`, `Hammer`, `Release`
(experiment B) and `InitialFields` are `Excitation`s.  Each says, for one unbatched configuration,

* ``initial_state(cable, eq, disc, chain)``: the state ``(q, v)`` the motion starts from, in the
  coordinates of the `Chain` that moves (planar or 3-D), and whether it is valid;
* ``pulse``: the `Hammer` that pushes during the motion, or None (a force in time that the integrators and
  the exact linearised response both know how to carry);
* ``check(cable, disc)``: a one-line ValueError for values that cannot be, before anything is traced.

The time response asks these three questions and nothing else, so a new excitation is a new class here.

Loads act at material points (`model.material_point`, named by arclength along the unstretched cable):
a force there becomes the generalised force ``grad_q (F . P(q))`` (virtual work, `model.point_force`),
and a sensor there reads ``P``, ``dP/dt`` and ``d^2P/dt^2`` by forward-mode autodiff, so no kinematics is
written twice.  The released weight of experiment B starts from `statics.weighted_equilibrium`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..physics.cable import Cable
from ..physics.chains import PlanarChain
from ..physics.limits import check_load
from ..physics.model import Discretisation
from ..physics.rig import check_position, direction_vector
from .statics import Equilibrium, weighted_equilibrium

__all__ = [
    "Excitation",
    "Rest",
    "Hammer",
    "hammer",
    "Release",
    "release",
    "InitialFields",
    "initial_state",
    "as_excitation",
]

_PLANAR = PlanarChain()


class Excitation(eqx.Module):
    """What starts a free or forced vibration of the pre-tensioned cable (see the module docstring)."""

    def initial_state(self, cable: Cable, eq: Equilibrium, disc: Discretisation, chain=_PLANAR):
        """``((q, v), ok)``: the starting state, each ``(size, chain.width)``, and a bool; default: at rest at
        ``eq``."""
        return initial_state(eq, chain=chain), eq.converged

    @property
    def pulse(self) -> Hammer | None:
        """The force that acts during the motion, or None."""
        return None

    def check(self, cable: Cable, disc: Discretisation, chain=_PLANAR) -> None:
        """ValueError for values that cannot be on the `Chain` that moves (concrete values only; tracers are
        skipped)."""


class Rest(Excitation):
    """No excitation: the cable stays at its equilibrium (a check of the integrators)."""


def _direction_array(value) -> jax.Array:
    return jnp.asarray(value, dtype=jnp.float64)


class Hammer(Excitation):
    """A half-sine force pulse along ``direction``, starting at t = 0, from rest.

    Attributes:
        arclength_m: impact point along the cable from the left support [m].
        peak_n: peak force [N] along ``direction``.
        duration_s: pulse length tau [s]; the impulse is 2 peak tau / pi.
        direction: ``(3,)`` the push's direction (x along the span, y up, z across the line), normalised
            where it acts; default vertical, +y (up).  A planar model takes only x and y.
    """

    arclength_m: jax.Array
    peak_n: jax.Array
    duration_s: jax.Array
    direction: jax.Array = eqx.field(default=(0.0, 1.0, 0.0), converter=_direction_array)

    def force_n(self, t) -> jax.Array:
        """Force magnitude [N] at time ``t`` [s]."""
        on = (t >= 0.0) & (t <= self.duration_s)
        return jnp.where(on, self.peak_n * jnp.sin(jnp.pi * jnp.clip(t, 0.0, None) / self.duration_s), 0.0)

    @property
    def unit_direction(self) -> jax.Array:
        """``(3,)`` the unit vector of ``direction``."""
        return self.direction / jnp.linalg.norm(self.direction, axis=-1, keepdims=True)

    def force_vector_n(self, t) -> jax.Array:
        """Force ``(3,)`` [N] at time ``t`` [s]."""
        return self.force_n(t) * self.unit_direction

    @property
    def impulse_n_s(self) -> jax.Array:
        return 2.0 * self.peak_n * self.duration_s / jnp.pi

    @property
    def pulse(self) -> Hammer:
        return self

    def check(self, cable: Cable, disc: Discretisation, chain=_PLANAR) -> None:
        check_position("position_m", self.arclength_m, cable)
        if isinstance(self.direction, jax.core.Tracer):
            return
        unit = direction_vector("hammer direction", np.asarray(self.direction))
        if chain.width == 3 and abs(unit[2]) > 0.0:
            raise ValueError(f"hammer direction={unit!r} is invalid for the planar model: it pushes out of the "
                             "cable's plane (z); use the 3-D chain (chain=SpatialChain(), --model 3d)")


def hammer(
    cable: Cable,
    segment_count: int,
    segment: int | None = None,
    position_m: float | None = None,
    peak_n: float | None = None,
    impulse_n_s: float | None = None,
    duration_s: float = 0.003,
    direction="vertical",
) -> Hammer:
    """A `Hammer` at the centre of ``segment`` (1-based, as the paper's "7th of 30") or at arclength
    ``position_m`` [m], given its ``peak_n`` [N] or its ``impulse_n_s`` [N s] (default peak 1 N: ~0.1 mm
    at midspan at 350 N, in the linear range), pushing along ``direction``: a name of `DIRECTIONS`
    (``"vertical"``, up; ``"horizontal"``, across the line; ``"oblique"``, 45 degrees between them;
    ``"axial"``) or a vector (x, y, z).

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
    if impulse_n_s is not None:
        check_load("impulse_n_s", impulse_n_s, peak_n, cable)
    check_load("peak_n", peak_n, peak_n, cable)
    unit = direction_vector("hammer direction", direction)
    f64 = lambda x: jnp.asarray(x, dtype=jnp.float64)  # noqa: E731
    return Hammer(f64(position_m), f64(peak_n), f64(duration_s), unit)


def initial_state(
    eq: Equilibrium, displacement=None, velocity=None, chain=_PLANAR
) -> tuple[jax.Array, jax.Array]:
    """State ``(q, v)``, each ``(size, chain.width)``: the equilibrium coordinates (in the `Chain`'s
    coordinates) plus ``displacement`` and the velocity ``velocity`` (generalised coordinates, planar
    (x [m], y [m], theta [rad]) or 3-D (x, y, theta, z [m], phi_x, phi_y [rad]), and their rates; default
    zero)."""
    q = chain.embed(eq.coordinates)
    dq = jnp.zeros_like(q) if displacement is None else jnp.asarray(displacement, dtype=q.dtype)
    v = jnp.zeros_like(q) if velocity is None else jnp.asarray(velocity, dtype=q.dtype)
    if dq.shape != q.shape or v.shape != q.shape:
        raise ValueError(f"displacement and velocity must have shape {q.shape}, not {dq.shape} / {v.shape}")
    return q + dq, v


class Release(Excitation):
    """Experiment B: a weight ``mass_kg * g`` [kg] hung at ``arclength_m`` [m] (from the left support) on
    the tensioned cable, released at t = 0 from rest: the motion starts at `weighted_equilibrium`."""

    mass_kg: jax.Array
    arclength_m: jax.Array

    def initial_state(self, cable: Cable, eq: Equilibrium, disc: Discretisation, chain=_PLANAR):
        loaded = weighted_equilibrium(cable, eq, disc, self.mass_kg, self.arclength_m)
        q = chain.embed(loaded.coordinates)
        return (q, jnp.zeros_like(q)), loaded.converged

    def check(self, cable: Cable, disc: Discretisation, chain=_PLANAR) -> None:
        check_position("release position_m", self.arclength_m, cable)
        if isinstance(self.mass_kg, jax.core.Tracer):
            return
        mass = np.asarray(self.mass_kg)
        if not (np.all(np.isfinite(mass)) and np.all(mass > 0)):
            raise ValueError(f"release_mass_kg={float(np.ravel(mass)[0])!r} is invalid: it must be a positive mass")


def release(cable: Cable, mass_kg: float, position_m: float | None = None) -> Release:
    """A `Release` of ``mass_kg`` [kg] hung at ``position_m`` [m] from the left support (default midspan)."""
    if not (np.isfinite(mass_kg) and mass_kg > 0):
        raise ValueError(f"release_mass_kg={mass_kg!r} is invalid: it must be a positive mass in kg")
    check_load("release_mass_kg", mass_kg, mass_kg * np.asarray(cable.gravity_m_s2), cable)
    position = 0.5 * float(np.asarray(cable.span_m)) if position_m is None else position_m
    check_position("release position_m", position, cable)
    return Release(jnp.float64(mass_kg), jnp.float64(position))


class InitialFields(Excitation):
    """Free vibration from the equilibrium plus ``displacement`` and with ``velocity``, each
    ``(size, width)`` in the generalised coordinates of the model that moves (planar: width 3, (x [m],
    y [m], theta [rad]); 3-D: width 6, (x, y, theta, z [m], phi_x, phi_y [rad])) and their rates."""

    displacement: jax.Array
    velocity: jax.Array

    def initial_state(self, cable: Cable, eq: Equilibrium, disc: Discretisation, chain=_PLANAR):
        return initial_state(eq, self.displacement, self.velocity, chain), eq.converged

    def check(self, cable: Cable, disc: Discretisation, chain=_PLANAR) -> None:
        shape = (disc.size, chain.width)
        if self.displacement.shape != shape or self.velocity.shape != shape:
            raise ValueError(f"InitialFields must have shape {shape} for this model, not "
                             f"{self.displacement.shape} / {self.velocity.shape}")


def as_excitation(excitation) -> Excitation:
    """``excitation`` itself, or `Rest` for None; TypeError for anything that is not an `Excitation`."""
    if excitation is None:
        return Rest()
    if not isinstance(excitation, Excitation):
        raise TypeError(f"excitation must be a jaxcable Excitation (Hammer, Release, InitialFields or Rest), "
                        f"not {type(excitation).__name__}")
    return excitation
