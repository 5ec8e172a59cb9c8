"""Time responses of the 3-D chain: energy conservation, the planar response as its in-plane part, the
nonlinear response against the linearised one, and bad directions named before anything runs.

The 3-D oblique modal test (both families identified, spectral peaks at both families' eigenfrequencies)
is in test_identify, beside the planar one it is compared with.  The nonlinear 3-D programs take about a
minute each to compile, so these tests are in the slow tier (``pytest -m slow``) except the bad-input ones.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcable as jc
from jaxcable.physics.chains import SpatialChain
from jaxcable.solvers.dynamics import Motion, mechanical_energy, simulate, vector_field, with_support_nodes
from jaxcable.solvers.integrators import exponential_propagator
from jaxcable.solvers.loads import InitialFields, initial_state
from jaxcable.solvers.statics import equilibrium

N = 30
TENSION = 350.0
SPATIAL = jc.SpatialChain()
DAMPED = jc.Cable(bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47)
UNDAMPED = jc.Cable()
BOTH = ("vertical", "horizontal")


def rms_error(a, b):
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2) / np.mean(np.asarray(b) ** 2)))


@eqx.filter_jit
def _free_vibration_3d(cable, tension, fields, sample_count):
    disc = jc.discretise(N)
    chain = SpatialChain()
    eq = equilibrium(cable, tension, disc)
    y0 = initial_state(eq, fields.displacement, fields.velocity, chain)
    _, states = simulate(cable, eq, disc, y0, jc.Record(jnp.asarray([1.8]), 1e-3, sample_count),
                         solver=jc.GeneralisedAlpha(rho_inf=1.0), chain=chain)
    motion = Motion(cable, disc, eq.stretch_m, chain=chain)
    return jax.vmap(lambda q, v: mechanical_energy((q, v), motion))(*states)


def _undamped_energy_drift(field):
    """(energy given [J], largest change of the mechanical energy over 1 s [J]) of the undamped 3-D
    chain's free vibration (rho_inf = 1) from the displacement ``field (size, 6)`` at rest."""
    zero = np.zeros_like(field)
    energy = np.asarray(_free_vibration_3d(UNDAMPED, TENSION, InitialFields(jnp.asarray(field), jnp.asarray(zero)),
                                           1001))
    rest = float(_free_vibration_3d(UNDAMPED, TENSION, InitialFields(jnp.asarray(zero), jnp.asarray(zero)), 1001)[0])
    return energy[0] - rest, float(np.max(np.abs(energy - energy[0])))


@pytest.mark.slow
def test_the_undamped_3d_chain_conserves_energy():
    """Undamped, non-dissipative scheme (rho_inf = 1), free vibration from the lowest in-plane and the
    lowest out-of-plane mode shapes (~0.5 mm each, so both families and their nonlinear coupling move)
    for 1 s: the mechanical energy changes by less than 5e-6 of the energy given."""
    spatial = jc.solve_spatial_modes(UNDAMPED, TENSION, N, 2, 0)
    in_plane = np.asarray(spatial.in_plane.shapes[0])
    out_of_plane = np.asarray(spatial.out_of_plane.shape[0])
    field = np.concatenate([in_plane, out_of_plane], axis=1)
    field = 5e-4 * field / np.max(np.abs(field[:, [1, 3]]))
    given, drift = _undamped_energy_drift(field)
    assert given > 0
    assert drift < 5e-6 * given, drift / given



@pytest.mark.slow
def test_a_displacement_without_its_rotations_conserves_energy_in_3d():
    """Undamped, rho_inf = 1, free vibration from a 0.3 mm half-sine displacement down and across the span
    with the segments' angles left at the equilibrium's: the joints' shear springs kick every segment's
    rotation at kHz (0.23 J given, ~20 rad/s, against the twist's light inertia m d^2 / 8).  Over 1 s the
    mechanical energy changes by less than 1e-5 of the energy given (2.6e-6 measured).  With the twist
    also turning the segment about z, as the simultaneous parametrisation did, the record diverged in its
    first millisecond.  (At 1 mm, 2.6 J, the frozen-Jacobian Newton of the undamped scheme fails; with the
    default rho_inf = 0.8, which damps the kHz modes, the record runs.)"""
    disc = jc.discretise(N)
    shape = 3e-4 * np.sin(np.pi * (np.arange(disc.size) + 0.5) / N)
    field = np.zeros((disc.size, 6))
    field[:, 1] = field[:, 3] = shape
    given, drift = _undamped_energy_drift(field)
    assert given > 0
    assert drift < 1e-5 * given, drift / given


@pytest.fixture(scope="module")
def hits():
    """1 s, vertical and horizontal channels: a 0.1 N vertical hit, planar and 3-D (both integrators),
    and a 0.1 N oblique hit, nonlinear (exponential) and linearised."""
    rig3, rig2 = jc.Rig(duration_s=1.0, sensor_directions=BOTH), jc.Rig(duration_s=1.0)
    vertical = jc.hammer(DAMPED, N, segment=7, peak_n=0.1)
    oblique = jc.hammer(DAMPED, N, segment=7, peak_n=0.1, direction="oblique")
    out = {}
    for name, solver in (("alpha", jc.GeneralisedAlpha()), ("exponential", jc.ExponentialRK2())):
        out["planar_" + name] = jc.time_response(DAMPED, TENSION, vertical, N, rig2, solver=solver)
        out["3d_" + name] = jc.time_response(DAMPED, TENSION, vertical, N, rig3, solver=solver, chain=SPATIAL)
    out["oblique"] = jc.time_response(DAMPED, TENSION, oblique, N, rig3, solver=jc.ExponentialRK2(), chain=SPATIAL)
    out["oblique_linear"] = jc.time_response(DAMPED, TENSION, oblique, N, rig3, solver=jc.LinearResponse(),
                                             chain=SPATIAL)
    return out


@pytest.mark.slow
@pytest.mark.parametrize(("integrator", "tolerance", "cell_tolerance"),
                         [("alpha", 5e-6, 5e-6), ("exponential", 1e-5, 3e-5)])
def test_a_vertical_hit_moves_the_3d_chain_as_the_planar_one(hits, integrator, tolerance, cell_tolerance):
    """Nothing pushes the chain out of its plane: the 3-D response's vertical channels and load cell equal the
    planar model's, and the horizontal channels stay exactly at zero. Not to round-off: the two programs differ
    in their arithmetic -- generalised-alpha's Newton stops at its tolerance, and round-off decides differently
    in the two records whether a step iterates again (1.1e-6 of the peak apart since both are linearised at
    rest, 1e-6 before; each record's own Newton error against converged Newton is ~4e-6 of the peak at a 1 N
    hit, benchmarks/RESULTS.md, so 5e-6 is asserted), and the exponential integrator's records differ by 5.3e-6
    of the acceleration's peak (1e-5 asserted) and 8.9e-6 of the load cell's change, which carries the kHz axial
    mode (3e-5 asserted). Not its propagator: the 3-D in-plane block is now built alone
    (`Chain.decoupled_groups`), the planar matrix, and the agreement was the same (4e-6, 1.1e-5) with one
    exponential of the whole 3-D system. Measured (benchmarks/RESULTS.md): the difference does not scale with
    the hit -- 3e-7 m/s^2 over 0.2 s at 0.1 N and at 1 N, 7-9e-7 over 1 s -- while the inputs agree (in-plane
    propagator blocks to 6e-13, forces to 6e-15): the two chains' force round-off (cosines against quaternions),
    which builds up over the record and which nothing in an explicit step damps."""
    planar, spatial = hits["planar_" + integrator], hits["3d_" + integrator]
    assert bool(planar.ok) and bool(spatial.ok)
    directions = np.asarray(spatial.directions)
    vertical, horizontal = directions[:, 1] == 1.0, directions[:, 2] == 1.0
    for channel in ("displacement_m", "acceleration_m_s2"):
        reference = np.asarray(getattr(planar, channel))
        got = np.asarray(getattr(spatial, channel))
        assert np.max(np.abs(got[:, vertical] - reference)) < tolerance * np.max(np.abs(reference)), channel
        assert np.max(np.abs(got[:, horizontal])) == 0.0, channel
    change = np.asarray(planar.load_cell_n) - TENSION
    cell = np.max(np.abs(np.asarray(spatial.load_cell_n) - np.asarray(planar.load_cell_n))) / np.max(np.abs(change))
    assert cell < cell_tolerance, cell


@pytest.mark.slow
def test_an_oblique_hit_matches_the_linearised_3d_response_at_small_amplitude(hits):
    """0.1 N at 45 degrees: the nonlinear (exponential) and the linearised 3-D responses agree within 1 %
    RMS on the displacement of every channel, vertical and horizontal."""
    nonlinear, linear = hits["oblique"], hits["oblique_linear"]
    assert bool(nonlinear.ok) and bool(linear.ok)
    for c in range(np.asarray(linear.displacement_m).shape[1]):
        assert rms_error(nonlinear.displacement_m[:, c], linear.displacement_m[:, c]) < 0.01, c


@pytest.mark.slow  # two 3-D propagator programs (~80 s of compiling on a 2-core machine)
@pytest.mark.parametrize("masses", [False, True])
def test_the_split_propagator_is_the_whole_one_at_a_planar_state(masses):
    """About a planar rest state the 3-D chain's in-plane and out-of-plane families decouple, so the
    exponential integrator's propagator built per family (`Chain.decoupled_groups`, two matrix
    exponentials of half the size) equals the one built whole: every block to 1e-12 of the largest entry,
    and every entry the split drops below 1e-12 of it (measured: 9e-15, and the dropped entries are
    exactly 0, the forces' cross-family derivatives vanishing identically there).  With support masses
    (elastic x, y, z supports, node masses) the node translations join their families (node x, y
    in-plane, z out-of-plane).  n = 8.  The massless case is the same check without the nodes; the
    case with them holds the segments' families too."""
    n = 8
    springs = dict(left_support_x_stiffness_n_m=2e5, left_support_y_stiffness_n_m=5e4,
                   left_support_z_stiffness_n_m=4e4, right_support_z_stiffness_n_m=6e4,
                   left_support_mass_kg=3.0, right_support_mass_kg=2.0) if masses else {}
    cable = jc.Cable(bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47, **springs)
    disc, chain = jc.discretise(n), SpatialChain()
    eq = equilibrium(cable, TENSION, disc)
    q = chain.embed(eq.coordinates)
    at_rest = with_support_nodes((q, jnp.zeros_like(q)), eq.stretch_m, cable, disc, chain)
    groups = chain.decoupled_groups(at_rest[0])
    nd = 6 * n + (6 if masses else 0)
    assert len(groups) == 2 and sorted(i for g in groups for i in g) == list(range(nd))
    if masses:  # the flattened nodes (2, 3) follow the segments: node z entries are out-of-plane
        assert {6 * n + 2, 6 * n + 5} <= set(groups[1]) and {6 * n, 6 * n + 4} <= set(groups[0])
    term, motion = diffrax.ODETerm(vector_field), Motion(cable, disc, eq.stretch_m, chain=chain)

    @jax.jit  # one program for both (op by op, the 3-D Jacobian compiles each primitive alone)
    def propagators(at_rest, motion):
        return (exponential_propagator(term, 0.0, at_rest, motion, 2.5e-4),
                exponential_propagator(term, 0.0, at_rest, motion, 2.5e-4, groups=groups))

    whole, split = propagators(at_rest, motion)
    for name in ("propagator", "phi_1", "phi_2"):
        (full,), parts = getattr(whole, name), getattr(split, name)
        full = np.asarray(full)
        kept = np.zeros(full.shape, bool)
        for g, part in zip(groups, parts, strict=True):
            rows = np.concatenate([np.asarray(g), nd + np.asarray(g)])
            cols = rows if full.shape[1] == 2 * nd else np.asarray(g)
            assert np.max(np.abs(full[np.ix_(rows, cols)] - np.asarray(part))) < 1e-12 * np.max(np.abs(full)), name
            kept[np.ix_(rows, cols)] = True
        assert np.max(np.abs(full[~kept])) < 1e-12 * np.max(np.abs(full)), name


def test_bad_directions_are_named_before_anything_runs():
    """A zero-length or unknown direction, and an out-of-plane hammer or sensor on the planar model, each
    raise one ValueError naming it (no program is compiled: these return at once)."""
    cable = jc.Cable()
    with pytest.raises(ValueError, match=r"hammer direction=\(0.0, 0.0, 0.0\) is invalid"):
        jc.hammer(cable, N, segment=7, direction=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="hammer direction='sideways' is invalid"):
        jc.hammer(cable, N, segment=7, direction="sideways")
    with pytest.raises(ValueError, match="sensor direction=.* is invalid"):
        jc.Rig(sensor_directions=[(0.0, 0.0, 0.0)])
    with pytest.raises(ValueError, match="sensor direction=.* is invalid"):
        jc.Rig(sensor_directions=[(1.0, np.nan, 0.0)])
    horizontal = jc.hammer(cable, N, segment=7, direction="horizontal")
    with pytest.raises(ValueError, match="hammer direction=.* is invalid for the planar model"):
        jc.time_response(cable, TENSION, horizontal, N)
    with pytest.raises(ValueError, match="sensor_directions=.* is invalid for the planar model"):
        jc.time_response(cable, TENSION, None, N, jc.Rig(sensor_directions="horizontal"))
    with pytest.raises(ValueError, match="chain='2d' is invalid"):
        jc.time_response(cable, TENSION, None, N, chain="2d")
    with pytest.raises(ValueError, match="InitialFields must have shape"):
        fields = InitialFields(jnp.zeros((N, 3)), jnp.zeros((N, 3)))
        jc.time_response(cable, TENSION, fields, N, chain=SPATIAL)


@pytest.mark.slow
def test_a_3d_response_sweep_equals_single_calls():
    """`response_sweep(..., chain=SPATIAL)`: an oblique hit at 3 tensions, linearised, in one vmapped program
    equals three `time_response` calls on every channel (vertical and horizontal) to 1e-8 of the largest
    acceleration.  (Round-off: the two programs differ by 5.7-7.2e-10 of it, the same before and after the
    3-D kinematics were rewritten on component rows, and by just over 1e-9 in one run beside another
    process: the stiff linearisation, K spanning ~1e9 against ~1e3 rad^2/s^2 for the low modes, leaves
    them ~1e-9 apart.  A batching error would be O(1).)"""
    ham = jc.hammer(DAMPED, N, segment=7, peak_n=0.1, direction="oblique")
    rig = jc.Rig(duration_s=1.0, sensor_directions=BOTH)
    tensions = np.array([200.0, 300.0, 400.0])
    batch = jc.response_sweep(DAMPED, tensions, ham, N, rig, solver=jc.LinearResponse(), chain=SPATIAL)
    assert np.all(batch.ok) and np.asarray(batch.directions).shape == (3, 4, 3)
    for i, t in enumerate(tensions):
        single = jc.time_response(DAMPED, t, ham, N, rig, solver=jc.LinearResponse(), chain=SPATIAL)
        scale = np.max(np.abs(single.acceleration_m_s2))
        assert np.allclose(batch.acceleration_m_s2[i], single.acceleration_m_s2, rtol=1e-8, atol=1e-8 * scale)
