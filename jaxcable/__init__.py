"""jaxcable: a differentiable lumped-segment model of vibrating cables in JAX (float64 throughout).

Importing jaxcable enables ``jax_enable_x64``: omega^2 spans 1e2 to 1e10 rad^2/s^2 and float32 would
destroy the low modes.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from .blocks import ChainSolver, block_tridiagonal, probe_block_tridiagonal, solve_block_tridiagonal  # noqa: E402
from .cable import (  # noqa: E402
    DEFAULT_POISSON_RATIO,
    DEFAULT_SHEAR_COEFFICIENT,
    TABLE1,
    TABLE2_EI_N_M2,
    Cable,
    SegmentConstants,
    segment_constants,
)
from .calibrate import PARAMETERS as CALIBRATION_PARAMETERS  # noqa: E402
from .calibrate import Calibration, calibrate, match_modes, predict  # noqa: E402
from .convergence import ConvergenceStudy, convergence_study, richardson  # noqa: E402
from .dynamics import Motion, Response, linear_response, mechanical_energy, simulate, vector_field  # noqa: E402
from .experiment import (  # noqa: E402
    InitialFields,
    ModalTest,
    Release,
    modal_test,
    paper_sensors_m,
    release,
    response_at,
    time_response,
)
from .identify import FRF, IdentifiedModes, Stabilisation, frf_h1, identify_modes, lscf_poles, stabilisation  # noqa: E402
from .integrators import ExponentialPropagator, ExponentialRK2, GeneralisedAlpha, exponential_propagator  # noqa: E402
from .loads import Hammer, hammer, material_point, point_force, weighted_equilibrium  # noqa: E402
from .measurements import ModalData, load_modal_data, table3  # noqa: E402
from .modal import (  # noqa: E402
    KIND_NAMES,
    Linearisation,
    Modes,
    linearise,
    lowest_modes,
    modes,
    state_space_eigenvalues,
    transverse_shapes,
    undamped_modes,
)
from .model import (  # noqa: E402
    INERT_EIGENVALUE,
    Discretisation,
    JointDeflections,
    discretise,
    dissipation,
    joint_deflections,
    joint_points,
    load_cell_force,
    mass_diagonal,
    potential_energy,
    support_reaction,
)
from .solve import ModalResult, solve_equilibrium, solve_modes  # noqa: E402
from .statics import (  # noqa: E402
    TENSION_RTOL,
    Equilibrium,
    catenary_guess,
    equilibrium,
    equilibrium_at_stretch,
    midspan_sag,
    minimum_tension_n,
)
from .sweep import (  # noqa: E402
    Sweep,
    TrackedModes,
    broadcast_cable,
    progress_bar,
    response_sweep,
    sweep,
    track_modes,
)

__all__ = [
    "Cable",
    "SegmentConstants",
    "segment_constants",
    "TABLE1",
    "TABLE2_EI_N_M2",
    "DEFAULT_POISSON_RATIO",
    "DEFAULT_SHEAR_COEFFICIENT",
    "Discretisation",
    "discretise",
    "JointDeflections",
    "joint_points",
    "joint_deflections",
    "potential_energy",
    "dissipation",
    "mass_diagonal",
    "load_cell_force",
    "support_reaction",
    "INERT_EIGENVALUE",
    "Equilibrium",
    "equilibrium",
    "equilibrium_at_stretch",
    "catenary_guess",
    "midspan_sag",
    "minimum_tension_n",
    "TENSION_RTOL",
    "Linearisation",
    "Modes",
    "linearise",
    "undamped_modes",
    "lowest_modes",
    "modes",
    "state_space_eigenvalues",
    "transverse_shapes",
    "KIND_NAMES",
    "ModalResult",
    "solve_equilibrium",
    "solve_modes",
    "block_tridiagonal",
    "solve_block_tridiagonal",
    "probe_block_tridiagonal",
    "ChainSolver",
    "Sweep",
    "sweep",
    "broadcast_cable",
    "progress_bar",
    "TrackedModes",
    "track_modes",
    "ConvergenceStudy",
    "convergence_study",
    "richardson",
    "ModalData",
    "load_modal_data",
    "table3",
    "CALIBRATION_PARAMETERS",
    "Calibration",
    "calibrate",
    "match_modes",
    "predict",
    "Motion",
    "Response",
    "vector_field",
    "mechanical_energy",
    "simulate",
    "linear_response",
    "GeneralisedAlpha",
    "ExponentialRK2",
    "ExponentialPropagator",
    "exponential_propagator",
    "Hammer",
    "hammer",
    "material_point",
    "point_force",
    "weighted_equilibrium",
    "Release",
    "release",
    "InitialFields",
    "paper_sensors_m",
    "time_response",
    "response_at",
    "response_sweep",
    "ModalTest",
    "modal_test",
    "FRF",
    "frf_h1",
    "lscf_poles",
    "Stabilisation",
    "stabilisation",
    "IdentifiedModes",
    "identify_modes",
]
