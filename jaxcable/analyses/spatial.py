"""3-D modes of one configuration: the planar equilibrium, its in-plane modes (the planar model's) and the
out-of-plane transverse and torsional modes of the 3-D chain about it (`jaxcable.solvers.spatial_modes`).

The eigenproblem splits at a planar equilibrium, so the 3-D modes cost the planar solve plus the O(n)
subspace iterations of the out-of-plane block (3 n coordinates, block tridiagonal like the planar one).
"""

from __future__ import annotations

import equinox as eqx
import numpy as np

from ..physics.cable import Cable
from ..physics.model import Discretisation, EndCondition
from ..runtime.programs import stored_program
from ..solvers.modal import Modes, modes
from ..solvers.spatial_modes import TORSION_SEARCH_COUNT, SpatialModes, out_of_plane_modes
from ..solvers.statics import Equilibrium, equilibrium
from .footprint import modes_bytes
from .solve import prepare_configuration

__all__ = ["SpatialResult", "spatial_modes", "solve_spatial_modes"]


class SpatialResult(eqx.Module):
    """Equilibrium and the three families of modes of one configuration: ``in_plane`` (`Modes`, the planar
    model's), ``out_of_plane`` and ``torsional`` (`SpatialModes`)."""

    equilibrium: Equilibrium
    in_plane: Modes
    out_of_plane: SpatialModes
    torsional: SpatialModes


def spatial_modes(cable: Cable, tension_n, disc: Discretisation, count: int, torsion_count: int) -> SpatialResult:
    """The load-cell equilibrium at ``tension_n`` [N], its ``count`` lowest in-plane and out-of-plane
    transverse modes and its ``torsion_count`` lowest torsional modes (unbatched, un-jitted)."""
    eq = equilibrium(cable, tension_n, disc)
    out_of_plane, torsional = out_of_plane_modes(cable, eq, disc, count, torsion_count)
    return SpatialResult(eq, modes(cable, eq, disc, count), out_of_plane, torsional)


@stored_program
def _spatial(cable, tension_n, disc, count, torsion_count):
    return spatial_modes(cable, tension_n, disc, count, torsion_count)


def solve_spatial_modes(cable: Cable, tension_n: float, segment_count: int = 30, count: int = 6,
                        torsion_count: int = 2, end_condition: EndCondition = "pinned") -> SpatialResult:
    """`spatial_modes` at ``tension_n`` [N], jitted once per (segment count, counts, end condition).
    Configuration errors are one-line ValueErrors before anything is traced."""
    if int(torsion_count) != torsion_count or torsion_count < 0:
        raise ValueError(f"torsion_count={torsion_count!r} is invalid: it must be an integer >= 0")
    # the out-of-plane searches: as the in-plane one, and one narrow shifted search per torsional mode
    # (a bad segment count or count is named by prepare_configuration)
    size, width = (max(int(v), 1) if isinstance(v, int | np.integer) else 1 for v in (segment_count, count))
    extra = modes_bytes(size, width) + int(torsion_count) * modes_bytes(size, TORSION_SEARCH_COUNT)
    disc, tension = prepare_configuration(cable, tension_n, segment_count, end_condition, count, extra)
    return _spatial(cable, tension, disc, int(count), int(torsion_count))
