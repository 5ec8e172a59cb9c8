"""jaxcable: a differentiable lumped-segment model of vibrating cables in JAX (float64 throughout).

Importing jaxcable enables ``jax_enable_x64`` for the whole process: omega^2 spans 1e2 to 1e10 rad^2/s^2
and float32 would destroy the low modes.  Switching it off again afterwards makes every `Cable` and entry
point raise a one-line RuntimeError (`require_float64`) rather than compute in float32.

Importing jaxcable also turns on JAX's persistent compilation cache in the user's cache folder, unless
JAX already has one or ``JAXCABLE_NO_CACHE=1`` (see `jaxcable.runtime.cache`): a second run of the same
program loads it from disk instead of compiling it again; the public entry points also store their traced
programs there (`jaxcable.runtime.programs`), so a second process does not trace them again either.

Nothing else outside jaxcable changes: equinox's runtime checks (inside diffrax, optimistix, lineax) return
NaN only inside jaxcable's own programs (`jaxcable.runtime.programs.jaxcable_errors`), where jaxcable
reports every solver failure through its own per-result flags; a user's own equinox code keeps its
``EQX_ON_ERROR`` behaviour.

Every public name is re-exported here explicitly (``name as name``); the modules hold the code.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from .runtime.cache import default_cache_dir as default_cache_dir, enable_compilation_cache as _enable_compilation_cache

_enable_compilation_cache()

from .analyses.batching import (
    Batch as Batch,
    Batching as Batching,
    batch_trace_count as batch_trace_count,
    plan_batch as plan_batch,
    run_batch as run_batch,
    vmap_configurations as vmap_configurations,
)
from .analyses.calibrate import (
    FAMILY_NAMES as FAMILY_NAMES,
    PARAMETERS as CALIBRATION_PARAMETERS,  # noqa: F401 (the calibration's parameter table)
    Calibration as Calibration,
    Fit as Fit,
    Holdout as Holdout,
    PerTestTension as PerTestTension,
    calibrate as calibrate,
    match_modes as match_modes,
    match_pooled as match_pooled,
    predict as predict,
)
from .analyses.convergence import (
    ConvergenceStudy as ConvergenceStudy,
    convergence_study as convergence_study,
    richardson as richardson,
)
from .analyses.experiment import (
    Identification as Identification,
    ModalTest as ModalTest,
    PreparedTest as PreparedTest,
    modal_test as modal_test,
    prepare_test as prepare_test,
    response_at as response_at,
    run_test as run_test,
    time_response as time_response,
)
from .analyses.fixed_span import (
    FixedSpanResult as FixedSpanResult,
    fixed_span_modes as fixed_span_modes,
    solve_fixed_span as solve_fixed_span,
)
from .analyses.identify import (
    FRF as FRF,
    IdentifiedModes as IdentifiedModes,
    Stabilisation as Stabilisation,
    combination_columns as combination_columns,
    combination_tone as combination_tone,
    frf_h1 as frf_h1,
    identify_modes as identify_modes,
    lscf_poles as lscf_poles,
    stabilisation as stabilisation,
)
from .analyses.loaded import LoadedResult as LoadedResult, solve_loaded_modes as solve_loaded_modes
from .analyses.measurements import ModalData as ModalData, load_modal_data as load_modal_data, table3 as table3
from .analyses.montecarlo import (
    Distribution as Distribution,
    sample_parameters as sample_parameters,
    summary_statistics as summary_statistics,
)
from .analyses.outliers import (
    OutlierSet as OutlierSet,
    OutlierTest as OutlierTest,
    calibrate_with_outliers as calibrate_with_outliers,
)
from .analyses.solve import (
    GradientProblem as GradientProblem,
    ModalResult as ModalResult,
    ModesProblem as ModesProblem,
    equilibrium_and_modes as equilibrium_and_modes,
    solve_equilibrium as solve_equilibrium,
    solve_modes as solve_modes,
)
from .analyses.spatial import (
    SpatialProblem as SpatialProblem,
    SpatialResult as SpatialResult,
    SpatialSweep as SpatialSweep,
    solve_spatial_modes as solve_spatial_modes,
    spatial_modes as spatial_modes,
    spatial_sweep as spatial_sweep,
)
from .analyses.sweeps import (
    ResponseProblem as ResponseProblem,
    Sweep as Sweep,
    TrackedModes as TrackedModes,
    broadcast_cable as broadcast_cable,
    progress_bar as progress_bar,
    response_problem as response_problem,
    response_sweep as response_sweep,
    sweep as sweep,
    track_modes as track_modes,
)
from .io.cablefile import (
    NAMED_CABLES as NAMED_CABLES,
    CableFile as CableFile,
    cable_file_text as cable_file_text,
    read_cable_file as read_cable_file,
)
from .io.datasets import open_results as open_results
from .physics.cable import (
    DEFAULT_POISSON_RATIO as DEFAULT_POISSON_RATIO,
    DEFAULT_SHEAR_COEFFICIENT as DEFAULT_SHEAR_COEFFICIENT,
    TABLE1 as TABLE1,
    TABLE2_EI_N_M2 as TABLE2_EI_N_M2,
    Cable as Cable,
    SegmentConstants as SegmentConstants,
    require_float64 as require_float64,
    segment_constants as segment_constants,
)
from .physics.chains import PlanarChain as PlanarChain, SpatialChain as SpatialChain
from .physics.conditions import (
    Connection as Connection,
    Foundation as Foundation,
    PointMass as PointMass,
    PointSpring as PointSpring,
    Support as Support,
    Tensioning as Tensioning,
)
from .physics.members import Member as Member, Section as Section, round_section as round_section
from .physics.model import (
    INERT_EIGENVALUE as INERT_EIGENVALUE,
    Discretisation as Discretisation,
    JointDeflections as JointDeflections,
    discretise as discretise,
    dissipation as dissipation,
    joint_deflections as joint_deflections,
    joint_points as joint_points,
    kinetic_energy as kinetic_energy,
    load_cell_force as load_cell_force,
    mass_diagonal as mass_diagonal,
    material_point as material_point,
    point_force as point_force,
    potential_energy as potential_energy,
    spring_energies as spring_energies,
    support_reaction as support_reaction,
    support_reactions as support_reactions,
)
from .physics.rig import LoadCell as LoadCell, Rig as Rig, paper_sensors_m as paper_sensors_m
from .physics.spatial import spatial_kinetic_energy as spatial_kinetic_energy
from .physics.static_loads import (
    StaticLoad as StaticLoad,
    combine_loads as combine_loads,
    lateral_load as lateral_load,
    point_load as point_load,
)
from .physics.stringing import (
    FIXED_SPAN_TARGETS as FIXED_SPAN_TARGETS,
    FixedSpan as FixedSpan,
    strung_cable as strung_cable,
)
from .physics.structure import Structure as Structure, cable_structure as cable_structure
from .physics.supports import SUPPORT_FIELDS as SUPPORT_FIELDS
from .physics.wind import (
    blowout_angle_rad as blowout_angle_rad,
    check_wind as check_wind,
    swung_cable as swung_cable,
    swung_state as swung_state,
)
from .solvers.blocks import (
    ChainSolver as ChainSolver,
    assemble_block_tridiagonal as assemble_block_tridiagonal,
    block_matvec as block_matvec,
    block_tridiagonal as block_tridiagonal,
    factor_block_tridiagonal as factor_block_tridiagonal,
    probe_block_tridiagonal as probe_block_tridiagonal,
    solve_block_tridiagonal as solve_block_tridiagonal,
    solve_factored as solve_factored,
)
from .solvers.dynamics import (
    LinearResponse as LinearResponse,
    Motion as Motion,
    Record as Record,
    Response as Response,
    SegmentSpeed as SegmentSpeed,
    acceleration_blocks as acceleration_blocks,
    linear_response as linear_response,
    mechanical_energy as mechanical_energy,
    simulate as simulate,
    vector_field as vector_field,
)
from .solvers.end_rates import (
    StateAndRateTerm as StateAndRateTerm,
    WithEndRate as WithEndRate,
)
from .solvers.integrators import (
    INTEGRATORS as INTEGRATORS,
    ExponentialPropagator as ExponentialPropagator,
    ExponentialRK2 as ExponentialRK2,
    GeneralisedAlpha as GeneralisedAlpha,
    exponential_propagator as exponential_propagator,
    integrator_name as integrator_name,
)
from .solvers.loaded import (
    LOADED_MAX_SEGMENTS as LOADED_MAX_SEGMENTS,
    SHARE_NAMES as SHARE_NAMES,
    LoadedEquilibrium as LoadedEquilibrium,
    LoadedModes as LoadedModes,
    loaded_equilibrium as loaded_equilibrium,
    loaded_modes as loaded_modes,
)
from .solvers.loads import (
    Excitation as Excitation,
    Hammer as Hammer,
    InitialFields as InitialFields,
    Release as Release,
    Rest as Rest,
    hammer as hammer,
    release as release,
)
from .solvers.modal import (
    KIND_NAMES as KIND_NAMES,
    Linearisation as Linearisation,
    Modes as Modes,
    joint_shapes as joint_shapes,
    linearise as linearise,
    lowest_modes as lowest_modes,
    modes as modes,
    state_space_eigenvalues as state_space_eigenvalues,
    transverse_shapes as transverse_shapes,
    undamped_modes as undamped_modes,
)
from .solvers.spatial_modes import (
    SPATIAL_KIND_NAMES as SPATIAL_KIND_NAMES,
    SpatialModes as SpatialModes,
    out_of_plane_linearisation as out_of_plane_linearisation,
    out_of_plane_modes as out_of_plane_modes,
)
from .solvers.statics import (
    BALANCE_RTOL as BALANCE_RTOL,
    TENSION_RTOL as TENSION_RTOL,
    Equilibrium as Equilibrium,
    catenary_guess as catenary_guess,
    equilibrium as equilibrium,
    equilibrium_at_stretch as equilibrium_at_stretch,
    fixed_span_equilibrium as fixed_span_equilibrium,
    midspan_sag as midspan_sag,
    minimum_tension_n as minimum_tension_n,
    weighted_equilibrium as weighted_equilibrium,
)
from .solvers.structures import (
    StructureEquilibrium as StructureEquilibrium,
    StructureModes as StructureModes,
    structure_equilibrium as structure_equilibrium,
    structure_modes as structure_modes,
)
