"""Public, jitted entry points for one configuration: equilibrium at a target tension plus its modes.

Configuration errors (segment count, mode count, tension, material values) raise ValueError before
anything is traced.  Each entry point compiles once per (size, end condition, count): changing the
tension or any material value reuses the compiled program.
"""

from __future__ import annotations

import equinox as eqx
import numpy as np

from ..physics.cable import Cable
from ..physics.model import Discretisation, EndCondition, discretise
from ..runtime.memory import check_memory
from ..runtime.programs import stored_program
from ..solvers.modal import Modes, modes
from ..solvers.statics import Equilibrium, check_tension, equilibrium
from .footprint import modes_bytes

__all__ = ["ModalResult", "equilibrium_and_modes", "ModesProblem", "solve_equilibrium", "solve_modes"]


class ModalResult(eqx.Module):
    """Equilibrium and modes of one configuration."""

    equilibrium: Equilibrium
    modes: Modes


def equilibrium_and_modes(cable: Cable, tension_n, disc: Discretisation, count: int) -> ModalResult:
    """The load-cell equilibrium at ``tension_n`` [N] and its ``count`` lowest transverse modes (unbatched,
    un-jitted): the one composition every modal analysis (solve, sweeps, convergence, calibration) uses."""
    eq = equilibrium(cable, tension_n, disc)
    return ModalResult(eq, modes(cable, eq, disc, count))


class ModesProblem(eqx.Module):
    """`equilibrium_and_modes` as a problem of the batching engine (`jaxcable.analyses.batching`): static padded
    ``size``, mode ``count`` and ``end_condition``; called with one cable, tension [N] and segment count."""

    size: int = eqx.field(static=True)
    count: int = eqx.field(static=True)
    end_condition: EndCondition = eqx.field(static=True, default="pinned")

    def __call__(self, cable: Cable, tension_n, segment_count) -> ModalResult:
        disc = discretise(segment_count, size=self.size, end_condition=self.end_condition)
        return equilibrium_and_modes(cable, tension_n, disc, self.count)


@stored_program
def _equilibrium(cable, tension_n, disc):
    return equilibrium(cable, tension_n, disc)


@stored_program
def _modes(cable, tension_n, disc, count):
    return equilibrium_and_modes(cable, tension_n, disc, count)


def _prepare(cable: Cable, tension_n, segment_count, end_condition, count: int = 1):
    if not isinstance(cable, Cable):
        raise TypeError(f"cable must be a jaxcable.Cable, not {type(cable).__name__}")
    disc = discretise(segment_count, end_condition=end_condition)
    check_memory(modes_bytes(disc.size, count), f"segment_count={segment_count!r}")
    cable.validate()
    check_tension(cable, tension_n)
    return disc, np.float64(tension_n)


def solve_equilibrium(
    cable: Cable, tension_n: float, segment_count: int = 30, end_condition: EndCondition = "pinned"
) -> Equilibrium:
    """Sagged equilibrium at which the left load cell reads ``tension_n`` [N] (jitted)."""
    disc, tension = _prepare(cable, tension_n, segment_count, end_condition)
    return _equilibrium(cable, tension, disc)


def solve_modes(
    cable: Cable,
    tension_n: float,
    segment_count: int = 30,
    count: int = 6,
    end_condition: EndCondition = "pinned",
) -> ModalResult:
    """Equilibrium at ``tension_n`` [N] and its ``count`` lowest transverse cable modes (jitted)."""
    if int(count) != count or count < 1:
        raise ValueError(f"count={count!r} is invalid: it must be an integer >= 1")
    if count > segment_count - 1:
        raise ValueError(
            f"count={count!r} is invalid: a {segment_count}-segment chain resolves at most "
            f"{segment_count - 1} transverse modes"
        )
    disc, tension = _prepare(cable, tension_n, segment_count, end_condition, int(count))
    return _modes(cable, tension, disc, int(count))
