"""The one problem base (jaxcable.analyses.problem) and the one entry that runs any problem for one
configuration (`jaxcable.solve`): every problem is an `AbstractProblem`, validated when built; `solve` of a
problem equals the dedicated entry point of that problem (`solve_modes`, `solve_spatial_modes`,
`time_response`), padded or not."""

import equinox as eqx
import numpy as np
import pytest

import jaxcable as jc
from jaxcable import (
    AbstractProblem,
    Cable,
    GradientProblem,
    ModesProblem,
    ResponseProblem,
    SpatialProblem,
    plan_batch,
    run_batch,
)


def test_every_problem_is_an_abstract_problem_validated_when_built():
    """The modes, gradients, 3-D and response problems share one base (`AbstractProblem`): equinox refuses a
    subclass that leaves ``__call__`` or ``size`` undefined, ``size`` and ``end_condition`` are checked at
    construction, and the engine names anything else it is given, before it runs."""
    for kind in (ModesProblem, GradientProblem, SpatialProblem, ResponseProblem):
        assert issubclass(kind, AbstractProblem)
    with pytest.raises(ValueError, match="^size=1 is invalid: it must be an integer from 2"):
        ModesProblem(1, 3)
    with pytest.raises(ValueError, match="^end_condition='glued' is invalid"):
        SpatialProblem(12, 3, 0, "glued")

    class NoCall(AbstractProblem):
        size: int = eqx.field(static=True, default=4)

    with pytest.raises(TypeError):
        NoCall()
    with pytest.raises(ValueError, match="^problem=<function .* is invalid: give an AbstractProblem"):
        run_batch(lambda cable, tension, count: tension, plan_batch(Cable(), 100.0, 8))


def test_solve_runs_any_problem_as_its_own_entry_point_does():
    """`solve(ModesProblem(12, 4), ...)` is `solve_modes` to the bit, and padded to 16 segments to 1e-10;
    `solve(SpatialProblem(...))` is `solve_spatial_modes` (all three families, 1e-12); `solve` of a
    `response_problem` is `time_response` (the linearised record, 1e-12 of its peak).  Bad input is one line
    before anything runs."""
    cable = Cable(mass_damping_1_s=0.47)
    direct = jc.solve_modes(cable, 350.0, 12, 4)
    np.testing.assert_array_equal(jc.solve(ModesProblem(12, 4), cable, 350.0).modes.frequency_hz,
                                  direct.modes.frequency_hz)
    padded = jc.solve(ModesProblem(16, 4), cable, 350.0, 12)
    # padded, the arithmetic differs (inert segments, the equilibrium's Newton stopping at its tolerance): 1.1e-12
    np.testing.assert_allclose(padded.modes.frequency_hz, direct.modes.frequency_hz, rtol=1e-10)
    spatial = jc.solve(SpatialProblem(12, 3, 2), cable, 350.0)
    reference = jc.solve_spatial_modes(cable, 350.0, 12, 3, 2)
    for family in ("in_plane", "out_of_plane", "torsional"):
        np.testing.assert_allclose(getattr(spatial, family).frequency_hz, getattr(reference, family).frequency_hz,
                                   rtol=1e-12)
    rig, ham = jc.Rig(duration_s=0.2), jc.hammer(cable, 12, segment=3, peak_n=0.1)
    problem = jc.response_problem(cable, ham, 12, rig, jc.LinearResponse())
    record = jc.solve(problem, cable, 350.0).acceleration_m_s2
    expected = jc.time_response(cable, 350.0, ham, 12, rig, jc.LinearResponse()).acceleration_m_s2
    np.testing.assert_allclose(record, expected, rtol=0, atol=1e-12 * float(np.max(np.abs(expected))))
    for bad, message in (((ModesProblem(12, 4), cable, 350.0, 13), "segment_count=13 is invalid"),
                         ((ModesProblem(12, 4), cable, -5.0), "tension"),
                         ((lambda c, t, n: t, cable, 350.0), "problem=.* is invalid")):
        with pytest.raises(ValueError, match=message):
            jc.solve(*bad)
