"""Static (dead) loads on the 3-D chain beyond gravity: forces along the span that need not lie in the
vertical plane -- a wind over part of the span, a lateral pull at a point (a drop wire, a spacer, a pole's
crossarm pulling sideways).

A `StaticLoad` holds forces of fixed direction in the inertial frame (x along the span, y up, z across):
a force per unit length on each segment, applied at its centre (``segment_force_n_m (size, 3)`` [N/m]),
and point forces ``point_force_n (k, 3)`` [N] at material points ``point_arclength_m (k,)`` [m] (from the
left support along the unstretched cable).  Its potential is minus their work, `load_potential`: the
equilibrium under it and the load stiffness of a point force applied off a segment's centre come by
autodiff, as every other force does.  A uniform wind is exact by axisymmetry (`jaxcable.physics.wind`);
this is for everything else.  Values are traced; the number of point forces is a shape.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .cable import Cable, segment_constants
from .model import Discretisation, segment_mask
from .spatial import spatial_material_point

__all__ = ["StaticLoad", "lateral_load", "point_load", "combine_loads", "load_potential", "check_static_load"]


class StaticLoad(eqx.Module):
    """Dead loads on the 3-D chain (module docstring).

    Attributes:
        segment_force_n_m: ``(size, 3)`` force per unit length on each segment [N/m], at its centre.
        point_force_n: ``(k, 3)`` point forces [N].
        point_arclength_m: ``(k,)`` where each point force acts [m] from the left support.
    """

    segment_force_n_m: jax.Array
    point_force_n: jax.Array
    point_arclength_m: jax.Array


def _arclength(cable: Cable, value, name: str) -> float:
    value = float(value)
    span = float(np.asarray(cable.span_m))
    if not (np.isfinite(value) and 0.0 <= value <= span):
        raise ValueError(f"{name}={value!r} is invalid: it must lie on the cable, in [0, {span:g}] m")
    return value


def lateral_load(cable: Cable, segment_count: int, load_n_m: float, start_m: float = 0.0,
                 stop_m: float | None = None, size: int | None = None) -> StaticLoad:
    """A load of ``load_n_m`` [N/m] across the line (+z) on the segments whose centres lie between the
    arclengths ``start_m`` and ``stop_m`` [m] (default the whole span): a wind over part of the span.
    ``size``: the padded segment count (default ``segment_count``)."""
    stop_m = float(np.asarray(cable.span_m)) if stop_m is None else stop_m
    start, stop = _arclength(cable, start_m, "start_m"), _arclength(cable, stop_m, "stop_m")
    if not start < stop:
        raise ValueError(f"start_m={start!r} is invalid: it must lie before stop_m={stop!r}")
    if not np.isfinite(load_n_m):
        raise ValueError(f"load_n_m={load_n_m!r} is invalid: it must be a finite force per length in N/m")
    size = segment_count if size is None else size
    centres = (np.arange(size) + 0.5) * float(np.asarray(cable.span_m)) / segment_count
    on = (np.arange(size) < segment_count) & (centres >= start) & (centres <= stop)
    force = np.zeros((size, 3))
    force[on, 2] = load_n_m
    return StaticLoad(jnp.asarray(force), jnp.zeros((0, 3)), jnp.zeros((0,)))


def point_load(cable: Cable, segment_count: int, force_n, arclength_m: float, size: int | None = None) -> StaticLoad:
    """A point force ``force_n (3,)`` [N] (x along the span, y up, z across) at ``arclength_m`` [m]."""
    force = np.asarray(force_n, dtype=float)
    if force.shape != (3,) or not np.all(np.isfinite(force)):
        raise ValueError(f"force_n={force_n!r} is invalid: it must be three finite components (x, y, z) in N")
    position = _arclength(cable, arclength_m, "arclength_m")
    size = segment_count if size is None else size
    return StaticLoad(jnp.zeros((size, 3)), jnp.asarray(force)[None], jnp.asarray([position]))


def combine_loads(*loads: StaticLoad) -> StaticLoad:
    """The loads acting together (their distributed parts added, their point forces listed)."""
    return StaticLoad(sum(load.segment_force_n_m for load in loads),
                      jnp.concatenate([load.point_force_n for load in loads]),
                      jnp.concatenate([load.point_arclength_m for load in loads]))


def check_static_load(load: StaticLoad, disc: Discretisation, cable: Cable) -> None:
    """One-line ValueError (before tracing) for a load that does not fit the discretisation, has
    non-finite forces or puts a point force off the ``cable`` (its ``point_arclength_m`` outside
    [0, span], as `point_load` refuses; a hand-built `StaticLoad` too)."""
    if not isinstance(load, StaticLoad):
        raise TypeError(f"load must be a jaxcable.StaticLoad, not {type(load).__name__}")
    shape = tuple(jnp.shape(load.segment_force_n_m))
    if shape != (disc.size, 3):
        raise ValueError(f"segment_force_n_m has shape {shape}: it must be ({disc.size}, 3) for this discretisation")
    if jnp.shape(load.point_force_n) != (jnp.shape(load.point_arclength_m)[0], 3):
        raise ValueError(f"point_force_n has shape {tuple(jnp.shape(load.point_force_n))}: it must be "
                         f"({jnp.shape(load.point_arclength_m)[0]}, 3), one row per point_arclength_m")
    if not all(np.all(np.isfinite(np.asarray(x))) for x in (load.segment_force_n_m, load.point_force_n)):
        raise ValueError("load is invalid: its forces must be finite")
    for i, arclength in enumerate(np.asarray(load.point_arclength_m).tolist()):
        _arclength(cable, arclength, f"point_arclength_m[{i}]")


def load_potential(state, load: StaticLoad, cable: Cable, disc: Discretisation) -> jax.Array:
    """Minus the work [J] of ``load`` at the 3-D state ``state`` (`jaxcable.physics.spatial`): the
    distributed forces at the real segments' centres (each over its length l), the point forces at their
    material points."""
    position = state[0]
    length = segment_constants(cable, disc.segment_count).length_m
    real = segment_mask(disc)[:, None]
    distributed = length * jnp.sum(jnp.where(real, load.segment_force_n_m * position, 0.0))
    points = jax.vmap(lambda f, s: jnp.dot(f, spatial_material_point(state, s, cable, disc)))(
        load.point_force_n, load.point_arclength_m)
    return -(distributed + jnp.sum(points))
