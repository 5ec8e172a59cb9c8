"""3-D modes of one configuration: the planar equilibrium, its in-plane modes (the planar model's) and the
out-of-plane transverse and torsional modes of the 3-D chain about it (`jaxcable.solvers.spatial_modes`).

The eigenproblem splits at a planar equilibrium, so the 3-D modes cost the planar solve plus the O(n)
subspace iterations of the out-of-plane block (3 n coordinates, block tridiagonal like the planar one).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..physics.cable import Cable
from ..physics.model import Discretisation, EndCondition, discretise
from ..runtime.programs import stored_program
from ..solvers.modal import Modes, modes
from ..solvers.spatial_modes import METHODS, SpatialModes, check_method, check_torsion_count, out_of_plane_modes
from ..solvers.statics import Equilibrium, equilibrium
from .batching import Batching, check_batching, plan_batch, run_batch
from .footprint import modes_bytes
from .problem import AbstractProblem
from .solve import prepare_configuration
from .sweeps import memory_batching, validate_sweep

__all__ = ["SpatialResult", "spatial_modes", "solve_spatial_modes", "SpatialProblem", "SpatialSweep", "spatial_sweep",
           "METHODS"]


class SpatialResult(eqx.Module):
    """Equilibrium and the three families of modes of one configuration: ``in_plane`` (`Modes`, the planar
    model's), ``out_of_plane`` and ``torsional`` (`SpatialModes`)."""

    equilibrium: Equilibrium
    in_plane: Modes
    out_of_plane: SpatialModes
    torsional: SpatialModes


def spatial_modes(cable: Cable, tension_n, disc: Discretisation, count: int, torsion_count: int,
                  method: str = "auto") -> SpatialResult:
    """The load-cell equilibrium at ``tension_n`` [N], its ``count`` lowest in-plane and out-of-plane
    transverse modes and its ``torsion_count`` lowest torsional modes (unbatched, un-jitted; ``method``:
    the out-of-plane eigensolver, see `out_of_plane_modes`)."""
    eq = equilibrium(cable, tension_n, disc)
    out_of_plane, torsional = out_of_plane_modes(cable, eq, disc, count, torsion_count, method)
    return SpatialResult(eq, modes(cable, eq, disc, count), out_of_plane, torsional)


@stored_program
def _spatial(cable, tension_n, disc, count, torsion_count, method):
    return spatial_modes(cable, tension_n, disc, count, torsion_count, method)


def solve_spatial_modes(cable: Cable, tension_n: float, segment_count: int = 30, count: int = 6,
                        torsion_count: int = 2, end_condition: EndCondition = "pinned",
                        method: str = "auto") -> SpatialResult:
    """`spatial_modes` at ``tension_n`` [N], jitted once per (segment count, counts, end condition).
    Configuration errors are one-line ValueErrors before anything is traced."""
    check_torsion_count(torsion_count)
    check_method(method)
    disc, tension = prepare_configuration(cable, tension_n, segment_count, end_condition, count,
                                          _footprint(int(torsion_count)))
    return _spatial(cable, tension, disc, int(count), int(torsion_count), method)


def _footprint(torsion_count: int):
    """Bytes of one 3-D configuration as a function of (padded size, count): the planar modes', the
    out-of-plane search as much again, and one single-vector iteration per torsional mode."""
    return lambda size, count: 2 * modes_bytes(size, count) + torsion_count * modes_bytes(size, 1)


class SpatialProblem(AbstractProblem):
    """`spatial_modes` as a problem of the batching engine: static padded ``size``, counts, end condition
    and out-of-plane ``method``; called with one cable, tension [N] and segment count."""

    size: int = eqx.field(static=True)
    count: int = eqx.field(static=True)
    torsion_count: int = eqx.field(static=True)
    end_condition: EndCondition = eqx.field(static=True, default="pinned")
    method: str = eqx.field(static=True, default="auto")

    def __call__(self, cable: Cable, tension_n, segment_count) -> SpatialResult:
        disc = discretise(segment_count, size=self.size, end_condition=self.end_condition)
        return spatial_modes(cable, tension_n, disc, self.count, self.torsion_count, self.method)


class SpatialSweep(eqx.Module):
    """3-D modes of ``B`` configurations (every leaf has a leading axis ``B``): ``tension_n``,
    ``segment_count``, the per-element ``cable``, the planar ``equilibrium``, the ``in_plane`` `Modes` and
    the ``out_of_plane`` / ``torsional`` `SpatialModes` (fields ``(B, count)``); ``ok`` ``(B,)``: the
    equilibrium converged and every mode of the three families is valid."""

    tension_n: jax.Array
    segment_count: jax.Array
    cable: Cable
    equilibrium: Equilibrium
    in_plane: Modes
    out_of_plane: SpatialModes
    torsional: SpatialModes
    ok: jax.Array


def spatial_sweep(cable: Cable, tension_n, segment_count=30, count: int = 6, torsion_count: int = 2, *,
                  end_condition: EndCondition = "pinned", method: str = "auto",
                  batching: Batching | None = None) -> SpatialSweep:
    """`sweep` in 3-D: the in-plane, out-of-plane and torsional modes of ``B`` configurations (tensions,
    segment counts and cable fields broadcast as in `sweep`, run as ``batching`` says) in one compiled
    program per chunk shape.
    Configuration errors are one-line ValueErrors before anything is traced; per-element failures appear
    in ``ok``, ``equilibrium.converged`` and each family's ``valid``."""
    batching = check_batching(batching)
    batch = plan_batch(cable, tension_n, segment_count)
    counts = batch.segment_count
    size = int(counts.max()) if batching.size is None else batching.size
    check_torsion_count(torsion_count)
    check_method(method)
    validate_sweep(cable, batch.tension_n, counts, count, size)
    per_configuration = _footprint(int(torsion_count))(size, int(count))
    batching = memory_batching(batching, per_configuration, f"segment_count={size!r}", batch.size)
    problem = SpatialProblem(size, int(count), int(torsion_count), end_condition, method)
    result = run_batch(problem, batch, batching)
    ok = np.asarray(result.equilibrium.converged)
    for family in (result.in_plane, result.out_of_plane, result.torsional):
        ok = ok & np.all(np.asarray(family.valid), axis=-1)
    return SpatialSweep(jnp.asarray(batch.tension_n), jnp.asarray(counts.astype(np.int32)), batch.wide_cable(),
                        result.equilibrium, result.in_plane, result.out_of_plane, result.torsional, jnp.asarray(ok))
