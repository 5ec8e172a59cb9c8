"""Public, jitted entry points for one configuration: equilibrium at a target tension plus its modes.

Configuration errors (segment count, mode count, tension, material values) raise ValueError before
anything is traced.  Each entry point compiles once per (size, end condition, count): changing the
tension or any material value reuses the compiled program.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..physics.cable import Cable
from ..physics.model import Discretisation, EndCondition, discretise
from ..physics.supports import check_support_masses
from ..runtime.memory import check_memory
from ..runtime.programs import stored_program
from ..solvers.modal import Modes, modes
from ..solvers.statics import Equilibrium, check_tension, equilibrium
from .footprint import modes_bytes
from .problem import AbstractProblem, check_problem

__all__ = ["ModalResult", "equilibrium_and_modes", "ModesProblem", "GradientProblem", "solve", "solve_equilibrium",
           "solve_modes", "prepare_configuration", "modal_problem"]


class ModalResult(eqx.Module):
    """Equilibrium and modes of one configuration."""

    equilibrium: Equilibrium
    modes: Modes


def equilibrium_and_modes(cable: Cable, tension_n, disc: Discretisation, count: int) -> ModalResult:
    """The load-cell equilibrium at ``tension_n`` [N] and its ``count`` lowest transverse modes (unbatched,
    un-jitted): the one composition every modal analysis (solve, sweeps, convergence, calibration) uses."""
    eq = equilibrium(cable, tension_n, disc)
    return ModalResult(eq, modes(cable, eq, disc, count))


class ModesProblem(AbstractProblem):
    """`equilibrium_and_modes` as a problem of the batching engine (`jaxcable.analyses.batching`): static padded
    ``size``, mode ``count`` and ``end_condition``; called with one cable, tension [N] and segment count."""

    size: int = eqx.field(static=True)
    count: int = eqx.field(static=True)
    end_condition: EndCondition = eqx.field(static=True, default="pinned")

    def __call__(self, cable: Cable, tension_n, segment_count) -> ModalResult:
        disc = discretise(segment_count, size=self.size, end_condition=self.end_condition)
        return equilibrium_and_modes(cable, tension_n, disc, self.count)


class GradientProblem(AbstractProblem):
    """`ModesProblem` plus the gradients of the ``count`` frequencies with respect to ``parameters``
    (``"tension_n"`` or `Cable` field names; static): returns ``(ModalResult, (P, count))`` with entry
    ``[p, j]`` = d f_j / d parameter_p [Hz per SI unit].  Forward mode (``jacfwd`` with the modal result as
    auxiliary output), so the P tangents ride on the one primal solve; the equilibrium is differentiated
    through its implicit adjoint.  A mode that is not resolved has a meaningless gradient (mask by
    ``modes.valid``)."""

    size: int = eqx.field(static=True)
    count: int = eqx.field(static=True)
    parameters: tuple = eqx.field(static=True)
    end_condition: EndCondition = eqx.field(static=True, default="pinned")

    def __check_init__(self):
        unknown = [p for p in self.parameters if p != "tension_n" and p not in Cable.__dataclass_fields__]
        if unknown or not self.parameters:
            raise ValueError(f"parameters={self.parameters!r} is invalid: give 'tension_n' or Cable field names")

    def __call__(self, cable: Cable, tension_n, segment_count):
        disc = discretise(segment_count, size=self.size, end_condition=self.end_condition)
        fields = [p for p in self.parameters if p != "tension_n"]
        unset = [f for f in fields if getattr(cable, f) is None]
        if unset:  # a support field left at None (rigid) is no parameter of the program
            raise ValueError(f"gradients={unset[0]!r} is invalid: the cable leaves it unset (a rigid support); "
                             "give it a value (inf is rigid) to differentiate with respect to it")

        def frequencies(values):
            named = dict(zip(self.parameters, values, strict=True))
            cable_p = eqx.tree_at(lambda c: [getattr(c, f) for f in fields], cable, [named[f] for f in fields]) \
                if fields else cable
            result = equilibrium_and_modes(cable_p, named.get("tension_n", tension_n), disc, self.count)
            return result.modes.frequency_hz, result

        values = jnp.stack([jnp.asarray(tension_n if p == "tension_n" else getattr(cable, p), jnp.float64)
                            for p in self.parameters])
        jacobian, result = jax.jacfwd(frequencies, has_aux=True)(values)
        return result, jacobian.T


def modal_problem(size: int, count: int, end_condition: EndCondition = "pinned", gradients: tuple[str, ...] = ()):
    """The batching engine's problem for modes at padded ``size``: `ModesProblem`, or `GradientProblem` when
    ``gradients`` names parameters (its output is then ``(ModalResult, (P, count))``)."""
    if gradients:
        return GradientProblem(int(size), int(count), tuple(gradients), end_condition)
    return ModesProblem(int(size), int(count), end_condition)


@stored_program
def _equilibrium(cable, tension_n, disc):
    return equilibrium(cable, tension_n, disc)


@stored_program
def _modes(cable, tension_n, disc, count):
    return equilibrium_and_modes(cable, tension_n, disc, count)


def prepare_configuration(cable: Cable, tension_n, segment_count, end_condition, count: int | None = None,
                          footprint=modes_bytes):
    """Validate one configuration before anything is traced (one-line ValueErrors naming the argument): the
    cable, the tension, the segment count and, if given, the mode ``count``; the memory its program needs,
    ``footprint(padded size, count)`` bytes (default `footprint.modes_bytes`).  Returns
    ``(Discretisation, float64 tension [N])``; ``tension_n=None`` (a configuration tensioned otherwise,
    `FixedSpan`) skips the tension."""
    if not isinstance(cable, Cable):
        raise TypeError(f"cable must be a jaxcable.Cable, not {type(cable).__name__}")
    if count is not None:
        if int(count) != count or count < 1:
            raise ValueError(f"count={count!r} is invalid: it must be an integer >= 1")
        if count > segment_count - 1:
            raise ValueError(f"count={count!r} is invalid: a {segment_count}-segment chain resolves at most "
                             f"{segment_count - 1} transverse modes")
    disc = discretise(segment_count, end_condition=end_condition)
    check_memory(footprint(disc.size, 1 if count is None else int(count)), f"segment_count={segment_count!r}")
    cable.validate()
    check_support_masses(cable, disc.size)
    if tension_n is None:
        return disc, None
    check_tension(cable, tension_n)
    return disc, np.float64(tension_n)


@stored_program
def _solve(problem, cable, tension_n, segment_count):
    return problem(cable, tension_n, segment_count)


def solve(problem: AbstractProblem, cable: Cable, tension_n, segment_count: int | None = None):
    """Any problem (`AbstractProblem`) for ONE configuration, jitted once per problem's static fields: the
    counterpart of `batching.run_batch` (many configurations) and what `solve_modes`,
    `solve_spatial_modes` and `time_response` are for their problems.  ``segment_count`` defaults to the
    problem's ``size`` (a smaller count runs padded).  The problem, the cable, the count and the tension
    are checked before anything is traced (one-line errors; a problem's own counts when it is built)."""
    check_problem(problem)
    count = problem.size if segment_count is None else segment_count
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or not 2 <= count <= problem.size:
        raise ValueError(f"segment_count={count!r} is invalid: it must be an integer from 2 to the problem's size "
                         f"{problem.size}")
    if not isinstance(cable, Cable):
        raise TypeError(f"cable must be a jaxcable.Cable, not {type(cable).__name__}")
    cable.validate()
    check_support_masses(cable, problem.size)
    check_tension(cable, tension_n)
    return _solve(problem, cable, np.float64(tension_n), np.int32(count))


def solve_equilibrium(
    cable: Cable, tension_n: float, segment_count: int = 30, end_condition: EndCondition = "pinned"
) -> Equilibrium:
    """Sagged equilibrium at which the left load cell reads ``tension_n`` [N] (jitted)."""
    disc, tension = prepare_configuration(cable, tension_n, segment_count, end_condition)
    return _equilibrium(cable, tension, disc)


def solve_modes(
    cable: Cable,
    tension_n: float,
    segment_count: int = 30,
    count: int = 6,
    end_condition: EndCondition = "pinned",
) -> ModalResult:
    """Equilibrium at the cable tension ``tension_n`` [N] and its ``count`` lowest transverse cable modes
    (jitted).  ``tension_n`` is what the cable carries, not a load-cell reading: the CLI's ``--tension``
    is a reading, which a cable file's load cell turns into this (``cable_file.cable_tension_n(reading)``)."""
    disc, tension = prepare_configuration(cable, tension_n, segment_count, end_condition, count)
    return _modes(cable, tension, disc, int(count))
