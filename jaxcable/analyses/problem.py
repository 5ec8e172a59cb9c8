"""The one interface of everything the batching engine runs: a problem of ONE configuration.

A problem is an `AbstractProblem`: an ``equinox.Module`` whose static fields set the shapes (``size``, the
segments its arrays hold, and whatever counts and options it has) and whose ``__call__(cable, tension_n,
segment_count)`` computes one unbatched configuration (a scalar `Cable`, a scalar tension [N], a traced
segment count), written once in the physics and solver floors.  `jaxcable.analyses.batching` adds the batch
axes.  The modes (`ModesProblem`, `GradientProblem`, `SpatialProblem`), the time responses
(`ResponseProblem`) and the calibration's model are problems; equinox checks that a subclass defines the
abstract members, and `__check_init__` validates the shape every problem has.
"""

from __future__ import annotations

import abc

import equinox as eqx
import numpy as np

from ..physics.model import MAX_SEGMENTS, check_end_condition

__all__ = ["AbstractProblem", "check_problem"]


class AbstractProblem(eqx.Module):
    """One configuration's computation (see the module docstring); ``size`` (static) the padded segment
    count of its arrays, validated at construction with one-line errors (and ``end_condition`` where the
    problem has one)."""

    size: eqx.AbstractVar[int]

    @abc.abstractmethod
    def __call__(self, cable, tension_n, segment_count):
        """The result PyTree of one configuration."""

    def __check_init__(self):
        size = self.size
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not 2 <= size <= MAX_SEGMENTS:
            raise ValueError(f"size={size!r} is invalid: it must be an integer from 2 to {MAX_SEGMENTS:,}")
        if hasattr(self, "end_condition"):
            check_end_condition(self.end_condition)


def check_problem(problem) -> AbstractProblem:
    """``problem`` when it is an `AbstractProblem`; a one-line ValueError naming it otherwise."""
    if not isinstance(problem, AbstractProblem):
        raise ValueError(f"problem={problem!r} is invalid: give an AbstractProblem (ModesProblem, SpatialProblem, "
                         "GradientProblem, ResponseProblem or a subclass of your own)")
    return problem
