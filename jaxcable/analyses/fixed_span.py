"""Fixed-span configurations: the supports where the line puts them, the unstretched length solved for a
target tension, horizontal tension or sag (`jaxcable.physics.stringing.FixedSpan`), and the modes there.
"""

from __future__ import annotations

import equinox as eqx

from ..physics.cable import Cable
from ..physics.model import Discretisation, EndCondition
from ..physics.stringing import FixedSpan
from ..runtime.programs import stored_program
from ..solvers.modal import Modes, modes
from ..solvers.statics import Equilibrium, fixed_span_equilibrium
from .solve import prepare_configuration

__all__ = ["FixedSpanResult", "fixed_span_modes", "solve_fixed_span"]


class FixedSpanResult(eqx.Module):
    """A fixed-span configuration: ``cable`` as strung (its ``span_m`` the solved unstretched length [m]),
    its ``equilibrium`` (``stretch_m`` = support distance - length) and its ``modes``."""

    cable: Cable
    equilibrium: Equilibrium
    modes: Modes

    @property
    def unstretched_length_m(self):
        return self.cable.span_m


def fixed_span_modes(cable: Cable, spec: FixedSpan, disc: Discretisation, count: int) -> FixedSpanResult:
    """`fixed_span_equilibrium` and its ``count`` lowest transverse modes (unbatched, un-jitted)."""
    strung, eq = fixed_span_equilibrium(cable, spec, disc)
    return FixedSpanResult(strung, eq, modes(strung, eq, disc, count))


@stored_program
def _fixed_span(cable, spec, disc, count):
    return fixed_span_modes(cable, spec, disc, count)


def solve_fixed_span(cable: Cable, spec: FixedSpan, segment_count: int = 30, count: int = 6,
                     end_condition: EndCondition = "pinned") -> FixedSpanResult:
    """`fixed_span_modes`, jitted once per (segment count, count, end condition, target).  Configuration
    errors (one-line ValueErrors naming the value: a target this cable cannot reach, a bad count) come
    before anything is traced."""
    if not isinstance(spec, FixedSpan):
        raise TypeError(f"spec must be a jaxcable.FixedSpan, not {type(spec).__name__}")
    disc, _ = prepare_configuration(cable, None, segment_count, end_condition, count)
    spec.check(cable)
    return _fixed_span(cable, spec, disc, int(count))
