"""How a cable is strung between its supports: the paper's moved end, or a fixed span.

The paper tensions its cable by moving one support until the load cell reads the target (the supports'
distance is the unknown: `jaxcable.equilibrium`).  A line is strung the other way: its supports stay where
they are, and the unknown is how much cable hangs between them -- the *unstretched length* -- chosen so
that the load cell's tension, the horizontal tension H or the midspan sag has the value the engineer
specifies.  `FixedSpan` says which; `jaxcable.fixed_span_equilibrium` solves for it.

In the model the unstretched length is `Cable.span_m` (the segments are ``span_m / n`` long): a fixed-span
solution is the cable with its ``span_m`` replaced by the solved length (`strung_cable`) at the end
stretch ``support_distance_m - length``, so every solver above the equilibrium takes it unchanged.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .cable import Cable

__all__ = ["FixedSpan", "FIXED_SPAN_TARGETS", "strung_cable"]

#: What a fixed-span tensioning specifies: the load-cell reading [N], the horizontal tension H [N] or the
#: midspan sag below the chord [m].
FIXED_SPAN_TARGETS = ("tension_n", "horizontal_tension_n", "sag_m")


def _f64(x) -> jax.Array:
    return jnp.asarray(x, dtype=jnp.float64)


class FixedSpan(eqx.Module):
    """Supports ``support_distance_m`` [m] apart on a level line; the unstretched length is solved for so
    that ``target`` (one of `FIXED_SPAN_TARGETS`) equals ``value`` [N or m].

    ``support_distance_m`` and ``value`` are traced float64 (sweepable, differentiable: the solution's
    derivatives come from the implicit function theorem); ``target`` is static.  Construction validates:
    a known target, a positive finite distance and value, and a sag below half the support distance (a
    line is strung shallow; deeper than that the starting catenary and Newton are not what they are made
    for).  One-line ValueErrors name the field."""

    support_distance_m: jax.Array = eqx.field(converter=_f64)
    value: jax.Array = eqx.field(converter=_f64)
    target: str = eqx.field(static=True, default="tension_n")

    def __check_init__(self):
        if self.target not in FIXED_SPAN_TARGETS:
            raise ValueError(f"target={self.target!r} is invalid: use one of {', '.join(FIXED_SPAN_TARGETS)}")
        for name in ("support_distance_m", "value"):
            value = getattr(self, name)
            if isinstance(value, jax.core.Tracer):
                continue
            arr = np.asarray(value)
            bad = ~np.isfinite(arr) | (arr <= 0)
            if np.any(bad):
                raise ValueError(f"{name}={float(arr[bad].flat[0])!r} is invalid: it must be a positive finite "
                                 f"number")
        if self.target == "sag_m" and not isinstance(self.value, jax.core.Tracer) \
                and not isinstance(self.support_distance_m, jax.core.Tracer):
            deep = np.asarray(self.value) >= 0.5 * np.asarray(self.support_distance_m)
            if np.any(deep):
                raise ValueError(f"sag_m={float(np.broadcast_to(self.value, deep.shape)[deep].flat[0])!r} is "
                                 f"invalid: a sag must be less than half the support distance, "
                                 f"{0.5 * float(np.min(self.support_distance_m)):g} m")

    def check(self, cable: Cable) -> None:
        """Raise ValueError (before tracing) for a target this cable cannot reach: a sag without gravity,
        or a load-cell tension below half the weight of the cable between the supports."""
        if isinstance(cable.gravity_m_s2, jax.core.Tracer) or isinstance(self.value, jax.core.Tracer):
            return
        if self.target == "sag_m" and np.any(np.asarray(cable.gravity_m_s2) == 0):
            raise ValueError(f"sag_m={float(np.min(self.value))!r} cannot be reached: without gravity the "
                             f"cable hangs straight")
        if self.target == "tension_n" and not isinstance(self.support_distance_m, jax.core.Tracer):
            least = 0.5 * np.asarray(cable.weight_per_length_n_m) * np.asarray(self.support_distance_m)
            low = np.asarray(self.value) <= least
            if np.any(low):
                raise ValueError(f"tension_n={float(np.broadcast_to(self.value, low.shape)[low].flat[0])!r} "
                                 f"cannot be reached: the load cell reads at least half the weight of the cable "
                                 f"between the supports, {float(np.max(least)):.4g} N")


def strung_cable(cable: Cable, length_m) -> Cable:
    """``cable`` with the unstretched length ``length_m`` [m] between its supports (its ``span_m``)."""
    return eqx.tree_at(lambda c: c.span_m, cable, jnp.asarray(length_m, dtype=jnp.float64))
