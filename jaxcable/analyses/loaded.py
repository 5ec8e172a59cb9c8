"""The cable under static loads out of its plane, one configuration: pre-tensioned to the load-cell target
in the plane, then loaded (a partial-span wind, a lateral point force: `jaxcable.StaticLoad`), its 3-D
equilibrium and the coupled modes there (`jaxcable.solvers.loaded`).  Jitted once per (segment count,
count, number of point forces, load steps)."""

from __future__ import annotations

import equinox as eqx

from ..physics.cable import Cable
from ..physics.model import EndCondition
from ..physics.static_loads import StaticLoad, check_static_load
from ..physics.supports import support_masses
from ..runtime.programs import stored_program
from ..solvers.loaded import LOADED_MAX_SEGMENTS, LoadedEquilibrium, LoadedModes, loaded_equilibrium, loaded_modes
from ..solvers.statics import Equilibrium, equilibrium
from .footprint import modes_bytes
from .solve import prepare_configuration

__all__ = ["LoadedResult", "solve_loaded_modes"]


class LoadedResult(eqx.Module):
    """``planar``: the equilibrium tensioned in the plane (before the load); ``loaded``: the 3-D equilibrium
    with the load on (`LoadedEquilibrium`); ``modes``: the lowest transverse modes there (`LoadedModes`)."""

    planar: Equilibrium
    loaded: LoadedEquilibrium
    modes: LoadedModes


@stored_program
def _loaded(cable, tension_n, disc, load, count, load_steps):
    eq = equilibrium(cable, tension_n, disc)
    leq = loaded_equilibrium(cable, eq, disc, load, load_steps)
    return LoadedResult(eq, leq, loaded_modes(cable, leq, disc, load, count))


def _footprint(size: int, count: int) -> float:
    """The dense 6 n x 6 n matrices (K, M, C, the Cholesky inverse and the eigenvectors) and their Hessian
    intermediates, over the planar modes' footprint."""
    return modes_bytes(size, count) + 16 * (6 * size) ** 2 * 8


def solve_loaded_modes(cable: Cable, tension_n: float, load: StaticLoad, segment_count: int = 30, count: int = 6,
                       load_steps: int = 4, end_condition: EndCondition = "pinned") -> LoadedResult:
    """The cable pre-tensioned to ``tension_n`` [N] at the load cell, then loaded by ``load`` (supports
    fixed; ``load_steps`` Newton increments), and the ``count`` lowest transverse modes of the loaded 3-D
    state (jitted).  Configuration errors are one-line ValueErrors before anything is traced."""
    if int(load_steps) != load_steps or load_steps < 1:
        raise ValueError(f"load_steps={load_steps!r} is invalid: it must be an integer >= 1")
    if segment_count > LOADED_MAX_SEGMENTS:
        raise ValueError(f"segment_count={segment_count!r} is invalid for the loaded 3-D modes: they are solved "
                         f"densely, for at most {LOADED_MAX_SEGMENTS} segments")
    disc, tension = prepare_configuration(cable, tension_n, segment_count, end_condition, count, _footprint)
    ends = support_masses(cable)
    if ends:
        raise ValueError(f"{ends[0]}_support_mass_kg is invalid for the loaded 3-D modes: support "
                         "masses are modelled about planar equilibria only")
    check_static_load(load, disc, cable)
    return _loaded(cable, tension, disc, load, int(count), int(load_steps))
