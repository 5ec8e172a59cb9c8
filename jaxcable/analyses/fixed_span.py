"""Fixed-span configurations: the supports where the line puts them, the unstretched length solved for a
target tension, horizontal tension or sag (`jaxcable.physics.stringing.FixedSpan`), and the modes there:
the planar model's, or the 3-D chain's three families (``chain=SpatialChain()``; in-plane, out-of-plane, torsional).
"""

from __future__ import annotations

import equinox as eqx

from ..physics.cable import Cable
from ..physics.chains import PLANAR, Chain, check_chain
from ..physics.model import Discretisation, EndCondition
from ..physics.stringing import FixedSpan
from ..runtime.programs import stored_program
from ..solvers.modal import Modes, modes
from ..solvers.spatial_modes import SpatialModes, check_method, check_torsion_count, out_of_plane_modes
from ..solvers.statics import Equilibrium, fixed_span_equilibrium
from .solve import prepare_configuration

__all__ = ["FixedSpanResult", "fixed_span_modes", "solve_fixed_span"]


class FixedSpanResult(eqx.Module):
    """A fixed-span configuration: ``cable`` as strung (its ``span_m`` the solved unstretched length [m]),
    its ``equilibrium`` (``stretch_m`` = support distance - length) and its in-plane ``modes``; with
    the 3-D chain also its ``out_of_plane`` and ``torsional`` `SpatialModes` (None for the planar model)."""

    cable: Cable
    equilibrium: Equilibrium
    modes: Modes
    out_of_plane: SpatialModes | None = None
    torsional: SpatialModes | None = None

    @property
    def unstretched_length_m(self):
        return self.cable.span_m


def fixed_span_modes(cable: Cable, spec: FixedSpan, disc: Discretisation, count: int, chain: Chain = PLANAR,
                     torsion_count: int = 2, method: str = "auto") -> FixedSpanResult:
    """`fixed_span_equilibrium` and its ``count`` lowest transverse modes (unbatched, un-jitted).

    The 3-D ``chain`` (`SpatialChain`) adds its ``count`` lowest out-of-plane and ``torsion_count`` lowest
    torsional modes about the same (planar) equilibrium, by `out_of_plane_modes` with ``method``; its
    in-plane modes are the planar model's (they equal the 3-D chain's at a planar equilibrium)."""
    strung, eq = fixed_span_equilibrium(cable, spec, disc)
    in_plane = modes(strung, eq, disc, count)
    if not chain.out_of_plane:
        return FixedSpanResult(strung, eq, in_plane)
    out_of_plane, torsional = out_of_plane_modes(strung, eq, disc, count, torsion_count, method)
    return FixedSpanResult(strung, eq, in_plane, out_of_plane, torsional)


@stored_program
def _fixed_span(cable, spec, disc, count, chain, torsion_count, method):
    return fixed_span_modes(cable, spec, disc, count, chain, torsion_count, method)


def solve_fixed_span(cable: Cable, spec: FixedSpan, segment_count: int = 30, count: int = 6,
                     end_condition: EndCondition = "pinned", chain: Chain = PLANAR, torsion_count: int = 2,
                     method: str = "auto") -> FixedSpanResult:
    """`fixed_span_modes`, jitted once per (segment count, counts, end condition, target, chain).
    Configuration errors (one-line ValueErrors naming the value: a target this cable cannot reach, a bad
    count, chain or method) come before anything is traced."""
    if not isinstance(spec, FixedSpan):
        raise TypeError(f"spec must be a jaxcable.FixedSpan, not {type(spec).__name__}")
    check_chain(chain)
    check_method(method)
    check_torsion_count(torsion_count)
    disc, _ = prepare_configuration(cable, None, segment_count, end_condition, count)
    spec.check(cable)
    return _fixed_span(cable, spec, disc, int(count), chain, int(torsion_count), method)
