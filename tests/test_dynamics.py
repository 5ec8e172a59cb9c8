"""Time response: the integrator against closed forms, the chain's response against its eigen-analysis,
energy conservation, nonlinear against linearised, step-size independence, batching and gradients.

Cases share compiled programs (same segment count, sample count and sensor count) to keep the suite
fast; every tolerance is explicit and every comparison is against something independent.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import pytest
import scipy.signal

import jaxcable as jc
from jaxcable.physics.chains import PlanarChain, SpatialChain
from jaxcable.physics.model import mass_diagonal, material_point, point_force
from jaxcable.solvers.blocks import assemble_block_tridiagonal
from jaxcable.solvers.dynamics import (
    Motion,
    SegmentSpeed,
    acceleration_blocks,
    mechanical_energy,
    simulate,
    vector_field,
)
from jaxcable.solvers.integrators import exponential_propagator
from jaxcable.solvers.loads import InitialFields, initial_state
from jaxcable.solvers.modal import linearise
from jaxcable.solvers.statics import equilibrium, weighted_equilibrium

N = 30
TENSION = 350.0
DAMPED = jc.Cable(bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47)  # the calibrated damping of issue 4
UNDAMPED = jc.Cable()
SENSORS = np.array([1.8, 3.3])


def rms_error(a, b):
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2) / np.mean(np.asarray(b) ** 2)))


# --- the integrator alone -----------------------------------------------------------------------------


def _dense_alpha(rho_inf):
    """Generalised-alpha for a system that is no chain: its Newton systems solved by dense LU."""
    return jc.GeneralisedAlpha(rho_inf=rho_inf, linear_solver=lx.LU())


def _oscillator(t, y, args):
    omega2, zeta = args
    q, v = y
    return v, -omega2 * q - 2.0 * zeta * jnp.sqrt(omega2) * v


@pytest.mark.parametrize("rho_inf", [pytest.param(0.8, marks=pytest.mark.slow), 1.0])  # three programs each
def test_generalised_alpha_is_second_order_on_an_oscillator(rho_inf):
    """q'' + 2 zeta w q' + w^2 q = 0 against its closed form: the largest error over 1.05 s (an end time
    that is no zero of the phase error's sine) falls 4x per halving of the step."""
    omega, zeta, t1 = 2 * np.pi * 5.0, 0.01, 1.05
    exact_q = lambda t: np.exp(-zeta * omega * t) * np.cos(omega * np.sqrt(1 - zeta**2) * t)  # noqa: E731
    errors = []
    for steps in (200, 400, 800):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(_oscillator), _dense_alpha(rho_inf), 0.0, t1, t1 / steps,
            (jnp.array([1.0]), jnp.array([-zeta * omega])), args=(omega**2, zeta),
            stepsize_controller=diffrax.ConstantStepSize(), max_steps=steps + 1, saveat=diffrax.SaveAt(steps=True),
        )
        done = np.isfinite(np.asarray(sol.ts))
        errors.append(np.max(np.abs(np.asarray(sol.ys[0][done, 0]) - exact_q(np.asarray(sol.ts[done])))))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 3.5) & (ratios < 4.5)), ratios


def _amplification_radius(rho_inf, omega_h):
    """Spectral radius of one generalised-alpha step on q'' = -w^2 q, from Jansen et al.'s equations."""
    alpha_m, alpha_f = 0.5 * (3 - rho_inf) / (1 + rho_inf), 1 / (1 + rho_inf)
    gamma, h, eye = 0.5 + alpha_m - alpha_f, omega_h, np.eye(2)
    a = np.array([[0.0, 1.0], [-1.0, 0.0]])
    lhs = alpha_m * eye - alpha_f * gamma * h * a
    from_y = np.linalg.solve(lhs, a)
    from_rate = np.linalg.solve(lhs, alpha_f * h * (1 - gamma) * a - (1 - alpha_m) * eye)
    step = np.block([[eye + gamma * h * from_y, (1 - gamma) * h * eye + gamma * h * from_rate], [from_y, from_rate]])
    return np.max(np.abs(np.linalg.eigvals(step)))


def test_generalised_alpha_damps_stiff_modes_by_rho_inf():
    """A mode with omega h = 1000 decays per step by the spectral radius of the scheme's amplification
    matrix (within 1 %), and that radius tends to rho_inf as omega h grows."""
    omega, h, rho_inf, steps = 1e5, 1e-2, 0.6, 200
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_oscillator), _dense_alpha(rho_inf), 0.0, steps * h, h,
        (jnp.array([1.0]), jnp.array([0.0])), args=(omega**2, 0.0),
        stepsize_controller=diffrax.ConstantStepSize(), saveat=diffrax.SaveAt(steps=True), max_steps=steps + 1,
    )
    q = np.abs(np.asarray(sol.ys[0][:steps, 0]))
    observed = (q[-1] / q[steps // 2]) ** (1.0 / (steps - 1 - steps // 2))
    assert abs(observed / _amplification_radius(rho_inf, omega * h) - 1) < 0.01
    assert abs(_amplification_radius(rho_inf, 1e6) / rho_inf - 1) < 0.002
    assert _amplification_radius(rho_inf, 0.05) > 0.9999  # the modes of interest are not damped


_DUFFING_CALLS = [0]


def _duffing(t, y, args):
    omega2, beta = args
    q, v = y
    jax.debug.callback(lambda: _DUFFING_CALLS.__setitem__(0, _DUFFING_CALLS[0] + 1))  # vector-field evaluations
    return v, -omega2 * q - beta * q**3


def test_newton_leaves_no_more_error_than_its_tolerance_on_a_hardening_oscillator():
    """q'' + w^2 q + beta q^3 = 0 from q = 1 at rest, 1,000 steps over 1 s (5 Hz), beta = 3 and 10 w^2 (the
    cubic force 3-10x the linear one at q = 1, so the Jacobian frozen at the start is 4-11x the one at
    q = 0): the default Newton's velocities lie within ``steps * newton_rtol * max |v|`` of the same
    scheme's with Newton converged to round-off -- each step may leave its tolerance, no more.  (With the
    contraction rate carried over unmeasured, the rule stopped after one iteration at a stale rate: a 2.4 %
    error at beta = 3 w^2.)  And it iterates at most half as often as the converged one."""
    omega2, steps = (2 * np.pi * 5.0) ** 2, 1000
    default = jc.GeneralisedAlpha(linear_solver=lx.LU())
    converged = jc.GeneralisedAlpha(linear_solver=lx.LU(), newton_rtol=1e-14, newton_atol=1e-15, max_newton_steps=40)

    def run(solver, beta):
        _DUFFING_CALLS[0] = 0
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(_duffing), solver, 0.0, 1.0, 1.0 / steps, (jnp.array([1.0]), jnp.array([0.0])),
            args=(omega2, beta * omega2), stepsize_controller=diffrax.ConstantStepSize(),
            max_steps=steps + 1, saveat=diffrax.SaveAt(steps=True))
        assert sol.result == diffrax.RESULTS.successful
        return np.asarray(sol.ys[1][:steps, 0]), _DUFFING_CALLS[0]

    for beta in (3.0, 10.0):
        (v, calls), (reference, reference_calls) = run(default, beta), run(converged, beta)
        bound = steps * default.newton_rtol * np.max(np.abs(reference))
        assert np.max(np.abs(v - reference)) < bound, (beta, np.max(np.abs(v - reference)), bound)
        assert calls < 0.5 * reference_calls, (beta, calls, reference_calls)


def _stiff_pair(t, y, args):
    """A slow hardening oscillator (coordinate 0, 5 Hz) beside a fast, light one (coordinate 1, 400 Hz,
    started at 0.03, where its cubic term is 0.3 % of the linear one: the twist of a 3-D segment, whose
    rates in rad/s dwarf the translations' m/s)."""
    q, v = y
    omega2 = jnp.array([(2 * np.pi * 5.0) ** 2, (2 * np.pi * 400.0) ** 2])
    return v, -omega2 * q - 3.0 * omega2 * q**3


def test_newton_measures_its_error_in_the_velocity_norm_it_is_given():
    """`GeneralisedAlpha.velocity_norm`: the slow oscillator in m/s beside the fast one in rad/s, whose
    speed counts through a radius of 1e-3 m.  With that norm, the default Newton's velocities lie within
    ``steps * newton_rtol * max |v|`` of the converged scheme's, both measured in it, and it iterates less
    than the plain largest-entry norm, in which the fast coordinate's increments set the count."""
    steps = 1000
    weights = jnp.array([1.0, 1e-3])
    norm = jax.tree_util.Partial(lambda w, v: jnp.sqrt(jnp.sum((w * v) ** 2)), weights)
    solvers = {"plain": jc.GeneralisedAlpha(linear_solver=lx.LU()),
               "weighted": jc.GeneralisedAlpha(linear_solver=lx.LU(), velocity_norm=norm),
               "converged": jc.GeneralisedAlpha(linear_solver=lx.LU(), newton_rtol=1e-14, newton_atol=1e-15,
                                                max_newton_steps=40)}
    counts, velocities = {}, {}
    for name, solver in solvers.items():
        _DUFFING_CALLS[0] = 0

        def counted(t, y, args):
            jax.debug.callback(lambda: _DUFFING_CALLS.__setitem__(0, _DUFFING_CALLS[0] + 1))
            return _stiff_pair(t, y, args)

        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(counted), solver, 0.0, 0.2, 0.2 / steps, (jnp.array([1.0, 0.03]), jnp.zeros(2)),
            stepsize_controller=diffrax.ConstantStepSize(), max_steps=steps + 1, saveat=diffrax.SaveAt(steps=True))
        assert sol.result == diffrax.RESULTS.successful, name
        velocities[name], counts[name] = np.asarray(sol.ys[1][:steps]), _DUFFING_CALLS[0]
    speed = lambda v: np.sqrt(np.sum((np.asarray(weights) * v) ** 2, axis=-1))  # noqa: E731
    bound = steps * solvers["weighted"].newton_rtol * np.max(speed(velocities["converged"]))
    error = np.max(speed(velocities["weighted"] - velocities["converged"]))
    assert error < bound, (error, bound)
    assert counts["weighted"] < counts["plain"], counts


@pytest.mark.parametrize("chain", [PlanarChain(), SpatialChain()],
                         ids=["planar", "3d"])
def test_segment_speed_is_the_speed_of_the_segments_kinetic_energy(chain):
    """`SegmentSpeed` (the Newton norm `simulate` gives generalised-alpha): of a random rate state, the
    largest over the segments of the speed whose kinetic energy m / 2 s^2 is the segment's (the chain's
    kinetic energy of that segment's rates alone, to 1e-13), and unchanged when a segment's translational
    velocity is turned in space."""
    disc = jc.discretise(N)
    rng = np.random.default_rng(7)
    v = jnp.asarray(rng.normal(size=(disc.size, chain.width)))
    mass = np.asarray(chain.mass_diagonal(DAMPED, disc))[:, 0]
    norm = SegmentSpeed.of(chain, DAMPED, disc)
    energy = [float(chain.kinetic_energy(jnp.where(jnp.arange(disc.size)[:, None] == i, v, 0.0), DAMPED, disc))
              for i in range(disc.size)]
    expected = np.max(np.sqrt(2.0 * np.asarray(energy) / mass))
    np.testing.assert_allclose(float(norm(v)), expected, rtol=1e-13)
    translations = [0, 1] if chain.width == 3 else [0, 1, 3]
    turn = np.linalg.qr(rng.normal(size=(len(translations), len(translations))))[0]
    turned = v.at[:, translations].set(v[:, translations] @ jnp.asarray(turn))
    np.testing.assert_allclose(float(norm(turned)), float(norm(v)), rtol=1e-13)


def test_the_newton_start_extrapolates_the_last_accelerations():
    """The start of each step's Newton iteration: exact for accelerations quadratic in time (equal steps)
    with two earlier values known, linear with one, the step's own start with none or after a jump."""
    quadratic = lambda n: 2.0 - 0.5 * n + 0.25 * n**2  # noqa: E731  a at steps n = 0, 1, 2, 3
    linear = lambda n: 1.0 + 3.0 * n  # noqa: E731
    start = jc.GeneralisedAlpha.predicted
    a = lambda f, n: jnp.array([f(n), -f(n)])  # noqa: E731
    np.testing.assert_allclose(start(a(quadratic, 2), (a(quadratic, 1), a(quadratic, 0), 2), False), a(quadratic, 3),
                               rtol=1e-15)
    np.testing.assert_allclose(start(a(linear, 1), (a(linear, 0), a(linear, 0), 1), False), a(linear, 2), rtol=1e-15)
    for known, jump in ((0, False), (2, True)):
        np.testing.assert_array_equal(start(a(quadratic, 2), (a(quadratic, 1), a(quadratic, 0), known), jump),
                                      a(quadratic, 2))


def test_generalised_alpha_rejects_bad_rho_and_norm():
    with pytest.raises(ValueError, match="rho_inf=1.5"):
        jc.GeneralisedAlpha(rho_inf=1.5)
    with pytest.raises(ValueError, match="velocity_norm=2.0"):
        jc.GeneralisedAlpha(velocity_norm=2.0)


def _forced_oscillator(t, y, args):
    omega2, zeta, force, cubic = args
    q, v = y
    return v, -omega2 * q - 2.0 * zeta * jnp.sqrt(omega2) * v + force - cubic * q**3


def _exponential_solve(args, q0, t1, steps, propagator=None):
    return diffrax.diffeqsolve(
        diffrax.ODETerm(_forced_oscillator), jc.ExponentialRK2(propagator), 0.0, t1, t1 / steps,
        (jnp.array([q0]), jnp.array([0.0])), args=args, stepsize_controller=diffrax.ConstantStepSize(),
        max_steps=steps + 1,
    )


def test_exponential_rk2_is_exact_for_a_stiff_linear_oscillator():
    """q'' + 2 zeta w q' + w^2 q = f with w h = 100 (far past any explicit stability limit): the 50-step
    solution equals the closed form to 1e-10 of the amplitude, the kHz-like mode neither blown up nor
    damped numerically."""
    omega, zeta, force, t1, steps = 1e4, 1e-3, 2e8, 0.5, 50
    sol = _exponential_solve((omega**2, zeta, force, 0.0), 1.0, t1, steps)
    rest = force / omega**2
    wd = omega * np.sqrt(1 - zeta**2)
    decay = np.exp(-zeta * omega * t1)
    exact = rest + (1 - rest) * decay * (np.cos(wd * t1) + zeta * omega / wd * np.sin(wd * t1))
    assert abs(float(sol.ys[0][-1, 0]) - exact) < 1e-10 * abs(1 - rest)


def test_exponential_rk2_is_second_order_on_a_nonlinear_oscillator():
    """q'' = -w^2 q - eps q^3 from q = 1 (the cubic term is 30 % of the linear one) against Tsit5 at rtol
    1e-12: the error at t = 1.05 s falls 4x (3.5-4.5) per halving of the step (400-1600 steps)."""
    args, t1 = ((2 * np.pi * 5.0) ** 2, 0.0, 0.0, 300.0), 1.05
    reference = diffrax.diffeqsolve(
        diffrax.ODETerm(_forced_oscillator), diffrax.Tsit5(), 0.0, t1, 1e-4, (jnp.array([1.0]), jnp.array([0.0])),
        args=args, stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-12), max_steps=10**6,
    ).ys[0][-1, 0]
    errors = [abs(float(_exponential_solve(args, 1.0, t1, steps).ys[0][-1, 0] - reference))
              for steps in (400, 800, 1600)]
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 3.5) & (ratios < 4.5)), ratios


def test_exponential_propagator_composes_to_longer_steps():
    """`ExponentialPropagator.times(k)` of a step h equals the propagator built at step k h (k = 6, by
    doubling and one product), to 1e-12 of its largest entry; and solving with it reproduces the solve
    that builds its own propagator."""
    args = ((2 * np.pi * 50.0) ** 2, 0.05, 3.0, 0.0)
    y0 = (jnp.array([0.2]), jnp.array([0.0]))
    term = diffrax.ODETerm(_forced_oscillator)
    short = exponential_propagator(term, 0.0, y0, args, 1e-3)
    long = exponential_propagator(term, 0.0, y0, args, 6e-3)
    composed = short.times(6)
    for name in ("propagator", "phi_1", "phi_2"):
        (a,), (b,) = getattr(composed, name), getattr(long, name)
        assert np.max(np.abs(a - b)) < 1e-12 * np.max(np.abs(b)), name
    assert abs(float(composed.step_s) - 6e-3) < 1e-18
    own = _exponential_solve(args, 0.2, 0.6, 100).ys[0][-1, 0]
    given = _exponential_solve(args, 0.2, 0.6, 100, composed).ys[0][-1, 0]
    assert abs(float(own - given)) < 1e-12


# --- the chain --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def damped():
    result = jc.solve_modes(DAMPED, TENSION, N, 4)
    return jc.discretise(N), result.equilibrium, result.modes


@eqx.filter_jit
def _jacobians(cable, eq, disc):
    motion = Motion(cable, disc, eq.stretch_m)
    q = eq.coordinates

    def acceleration(dq, v):
        return vector_field(0.0, (q + dq.reshape(q.shape), v.reshape(q.shape)), motion)[1].reshape(-1)

    zero = jnp.zeros(q.size)
    j_q, j_v = jax.jacfwd(acceleration, argnums=(0, 1))(zero, zero)
    lin = linearise(cable, eq, disc)
    return j_q, j_v, lin.stiffness / lin.mass[:, None], lin.damping / lin.mass[:, None], acceleration(zero, zero)


def test_vector_field_jacobian_is_the_linearisation(damped):
    """d(acceleration)/d(q, v) of the vector field at rest equals -M^-1 K and -M^-1 C of `linearise`."""
    disc, eq, _ = damped
    j_q, j_v, k_over_m, c_over_m, at_rest = _jacobians(DAMPED, eq, disc)
    assert np.max(np.abs(j_q + k_over_m)) < 1e-9 * np.max(np.abs(k_over_m))
    assert np.max(np.abs(j_v + c_over_m)) < 1e-9 * np.max(np.abs(c_over_m))
    assert np.max(np.abs(at_rest)) < 1e-5 * 9.81  # the equilibrium is at rest (to its solver tolerance)


@eqx.filter_jit
def _free_vibration(cable, tension, fields, sample_count, rho_inf):
    disc = jc.discretise(N)
    eq = equilibrium(cable, tension, disc)
    y0 = initial_state(eq, fields.displacement, fields.velocity)
    response, states = simulate(cable, eq, disc, y0, jc.Record(jnp.asarray(SENSORS), 1e-3, sample_count),
                                solver=jc.GeneralisedAlpha(rho_inf=rho_inf))
    motion = Motion(cable, disc, eq.stretch_m)
    energy = jax.vmap(lambda q, v: mechanical_energy((q, v), motion))(*states)
    return response, energy


def _mode_fields(shapes, amplitudes, velocity=False):
    field = jnp.einsum("k,kij->ij", jnp.asarray(amplitudes), shapes)
    zero = jnp.zeros_like(field)
    return InitialFields(zero, field) if velocity else InitialFields(field, zero)


@pytest.mark.parametrize("chain", [PlanarChain(), SpatialChain()], ids=["planar", "3d"])
def test_the_probed_jacobian_and_its_band_rows_are_the_dense_ones(chain):
    """`acceleration_blocks` (3 b probes per argument) equals jacfwd's dense Jacobian of the accelerations
    at a state off the plane and off rest (n = 8, every damper on), to 1e-12 of its largest entry, nothing
    outside the band; the exponential propagator built from them about the rest state equals the one built
    by jacfwd, and each family's linear part applied as band rows equals the dense product, to 1e-13; its
    column slices split a state into the families, and merge them back, exactly as jacfwd's gathers do."""
    n = 8
    disc = jc.discretise(n)
    eq = equilibrium(DAMPED, TENSION, disc)
    q_rest = chain.embed(eq.coordinates)
    rng = np.random.default_rng(3)
    q = q_rest + 1e-3 * rng.standard_normal(q_rest.shape)
    v = 1e-1 * rng.standard_normal(q_rest.shape)
    motion = Motion(DAMPED, disc, eq.stretch_m, chain=chain)
    term = diffrax.ODETerm(vector_field)
    at_rest = (q_rest, jnp.zeros_like(q_rest))
    groups = chain.decoupled_groups(q_rest)

    @jax.jit
    def compute(q, v, at_rest, motion):
        blocks = acceleration_blocks(0.0, (q, v), motion)
        dense = jax.jacfwd(lambda qq, vv: vector_field(0.0, (qq, vv), motion)[1], argnums=(0, 1))(q, v)
        probed = exponential_propagator(term, 0.0, at_rest, motion, 2.5e-4, groups=groups,
                                           jacobian=acceleration_blocks(0.0, at_rest, motion))
        return blocks, dense, probed, exponential_propagator(term, 0.0, at_rest, motion, 2.5e-4, groups=groups)

    blocks, dense, probed, reference = compute(q, v, at_rest, motion)
    for part, full in zip(blocks, dense, strict=True):
        full = np.asarray(full).reshape(q.size, q.size)
        assert np.max(np.abs(np.asarray(assemble_block_tridiagonal(part)) - full)) < 1e-12 * np.max(np.abs(full))
    for name in ("propagator", "phi_1", "phi_2"):
        for a, b in zip(getattr(probed, name), getattr(reference, name), strict=True):
            assert np.max(np.abs(np.asarray(a - b))) < 1e-13 * np.max(np.abs(np.asarray(b))), name
    for index, (banded, full) in enumerate(zip(probed.linear, reference.linear, strict=True)):
        assert banded.ndim == 3 and full.ndim == 2  # band rows against the dense (N_g, 2 N_g) matrix
        u = jnp.asarray(rng.standard_normal(2 * full.shape[0]))
        exact = reference.linear_part(index, u)
        assert np.max(np.abs(np.asarray(probed.linear_part(index, u) - exact))) < 1e-13 * np.max(np.abs(exact))
    # the blocks' propagator separates the families by column slices, jacfwd's by gathers: the same entries
    assert probed.layout is not None and reference.layout is None
    flat = jnp.asarray(rng.standard_normal(2 * q.size))
    for a, b in zip(probed.split(flat), reference.split(flat), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(probed.merge(probed.split(flat)), flat)
    for a, b in zip(probed.split_forces(flat[: q.size]), reference.split_forces(flat[: q.size]), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_given_propagator_must_be_for_the_finest_step():
    """The exponential integrator composes a record's coarser steps from its finest (48 steps across a
    hammer pulse): a propagator given for another step is named before anything runs (it was integrated
    with silently, 3.5x the peak wrong)."""
    ham = jc.hammer(DAMPED, N, segment=7)
    disc = jc.discretise(N)
    q = jnp.zeros((N, 3))
    motion = Motion(DAMPED, disc, jnp.asarray(0.0))
    given = exponential_propagator(diffrax.ODETerm(lambda t, y, args: (y[1], -1e4 * y[0])), 0.0,
                                      (q, jnp.zeros_like(q)), motion, 1e-3)
    with pytest.raises(ValueError, match=r"^propagator is invalid: its step is 0.001 s, but this record's finest "
                                         r"step is 6.25e-05 s \(sample interval / 16\)"):
        jc.time_response(DAMPED, TENSION, ham, N, solver=jc.ExponentialRK2(given))


def test_undamped_energy_is_conserved(damped):
    """Undamped, non-dissipative scheme (rho_inf = 1), free vibration of the two lowest modes with
    ~0.5 mm peak normal displacement for 1 s: the mechanical energy changes by less than 5e-6 of the
    energy given (1.1e-6 measured)."""
    disc = jc.discretise(N)
    md = jc.solve_modes(UNDAMPED, TENSION, N, 4).modes
    fields = _mode_fields(md.shapes[:2], [0.02, 0.02], velocity=True)  # m/s in mass-normalised units
    response, energy = _free_vibration(UNDAMPED, jnp.float64(TENSION), fields, 1001, 1.0)
    assert bool(response.ok)
    assert 1e-4 < np.max(np.abs(response.displacement_m)) < 2e-3
    work = energy - energy[0]
    scale = 0.5 * float(np.sum(mass_diagonal(UNDAMPED, disc) * fields.velocity**2))  # the kinetic energy given
    drift = np.max(np.abs(np.asarray(work))) / scale
    assert drift < 5e-6, drift  # measured 1.1e-6


@pytest.mark.slow  # its own record program (rho_inf = 0.8); the damping ratios' default-tier checks are test_modal's
def test_decay_rates_match_the_damping_ratios(damped):
    """Free decay from the shape of each of the two lowest modes: the log of its Hilbert envelope falls
    with the slope zeta * omega of the damped eigenvalue, within 5 %."""
    disc, eq, md = damped
    for k, sensor in ((0, 0), (1, 1)):  # the symmetric mode seen at midspan, the antisymmetric at 3.3 m
        amplitudes = np.zeros(md.shapes.shape[0])
        amplitudes[k] = 2e-5  # ~0.1 mm: linear regime
        fields = _mode_fields(md.shapes, amplitudes)
        response, _ = _free_vibration(DAMPED, jnp.float64(TENSION), fields, 1001, 0.8)
        signal = np.asarray(response.displacement_m[:, sensor])
        envelope = np.abs(scipy.signal.hilbert(signal - signal.mean()))
        t = np.asarray(response.time_s)
        keep = (t > 0.1) & (t < 0.9)  # away from the Hilbert transform's end effects
        slope = np.polyfit(t[keep], np.log(envelope[keep]), 1)[0]
        expected = -float(md.eigenvalue[k].real)
        assert abs(-slope / expected - 1) < 0.05, (k, -slope, expected)


@pytest.fixture(scope="module")
def hammer_responses():
    """Hammer at segment 7, 2 s: small (0.1 N) nonlinear at 4 substeps, its linearised response, and a large
    (10 N) one, nonlinear and linearised (two record programs)."""
    small = jc.hammer(DAMPED, N, segment=7, peak_n=0.1)
    large = jc.hammer(DAMPED, N, segment=7, peak_n=10.0)
    out = {}
    for name, ham in (("small", small), ("large", large)):
        out[name] = jc.time_response(DAMPED, TENSION, ham, N)
        out[name + "_linear"] = jc.time_response(DAMPED, TENSION, ham, N, solver=jc.LinearResponse())
    return out


@pytest.fixture(scope="module")
def refined_responses():
    """The small hit of `hammer_responses` at 8 substeps, and with the exponential integrator at one step
    per sample: two more record programs (~60 s of compiling on a 2-core machine), for the slow tier."""
    small = jc.hammer(DAMPED, N, segment=7, peak_n=0.1)
    return {"small_fine": jc.time_response(DAMPED, TENSION, small, N, solver=jc.GeneralisedAlpha(substeps=8)),
            "small_exponential": jc.time_response(DAMPED, TENSION, small, N, solver=jc.ExponentialRK2(substeps=1))}


def test_nonlinear_matches_linearised_at_small_amplitude(hammer_responses):
    """0.1 N hammer (~0.1 mm): nonlinear and linearised agree within 1 % RMS on every channel; a 10 N hit
    (~1 mm, a tenth of the sag) makes them differ by several per cent (quadratic sag nonlinearity)."""
    nl, lin = hammer_responses["small"], hammer_responses["small_linear"]
    assert bool(nl.ok) and bool(lin.ok)
    for channel in ("displacement_m", "velocity_m_s", "acceleration_m_s2"):
        assert rms_error(getattr(nl, channel), getattr(lin, channel)) < 0.01, channel
    assert rms_error(nl.load_cell_n - TENSION, lin.load_cell_n - TENSION) < 0.01
    big, big_lin = hammer_responses["large"], hammer_responses["large_linear"]
    assert rms_error(big.displacement_m, big_lin.displacement_m) > 0.05
    # the difference grows with the amplitude: relative difference ~ amplitude
    small_diff = rms_error(nl.displacement_m, lin.displacement_m)
    assert rms_error(big.displacement_m, big_lin.displacement_m) > 20 * small_diff


@pytest.mark.slow  # the 8-substep record: its own program
def test_response_is_step_size_independent(hammer_responses, refined_responses):
    """4 substeps per sample (the default) within 0.5 % RMS of 8."""
    assert rms_error(hammer_responses["small"].displacement_m, refined_responses["small_fine"].displacement_m) < 0.005


@pytest.mark.slow
def test_the_chain_response_converges_at_second_order(hammer_responses, refined_responses):
    """Substeps 2 -> 4 -> 8 on the chain: the displacement's error falls 2.5-6x per halving (second order;
    the oscillator test above shows the order in closed form, this one on the full nonlinear chain)."""
    coarse = jc.time_response(DAMPED, TENSION, jc.hammer(DAMPED, N, segment=7, peak_n=0.1), N,
                              solver=jc.GeneralisedAlpha(substeps=2))
    mid, fine = hammer_responses["small"].displacement_m, refined_responses["small_fine"].displacement_m
    d1, d2 = rms_error(coarse.displacement_m, fine), rms_error(mid, fine)
    assert 2.5 < d1 / d2 < 6.0, (d1, d2)


@pytest.mark.slow  # two record programs of their own; the exponential integrator's default-tier checks are the
# closed forms above (exact on a stiff linear oscillator, second order, composed propagators)
def test_exponential_integrator_matches_generalised_alpha(hammer_responses, refined_responses):
    """The exponential integrator at one step per sample (48 over the pulse) against generalised-alpha at
    8 substeps: displacement and velocity within 0.3 % RMS (both are within 0.1 % of a Tsit5 rtol 1e-11
    reference; benchmarks/RESULTS.md), and within 1 % of the linearised response."""
    exp, ga = refined_responses["small_exponential"], refined_responses["small_fine"]
    assert bool(exp.ok)
    for channel in ("displacement_m", "velocity_m_s"):
        assert rms_error(getattr(exp, channel), getattr(ga, channel)) < 0.003, channel
        assert rms_error(getattr(exp, channel), getattr(hammer_responses["small_linear"], channel)) < 0.01


def test_spectral_peaks_are_the_eigenfrequencies(hammer_responses, damped):
    """Peaks of the zero-padded, Hann-windowed spectrum of the 2 s nonlinear response lie within 0.5 % of
    the damped natural frequencies (symmetric modes at midspan, antisymmetric at 3.3 m)."""
    _, _, md = damped
    response = hammer_responses["small"]
    for k in range(4):
        sensor = 0 if int(md.kind[k]) == 0 else 1
        signal = np.asarray(response.displacement_m[:, sensor])
        spectrum = np.abs(np.fft.rfft(signal * np.hanning(signal.size), 64 * signal.size))
        freq = np.fft.rfftfreq(64 * signal.size, 1e-3)
        f_k = float(md.frequency_hz[k])
        near = (freq > 0.9 * f_k) & (freq < 1.1 * f_k)
        peak = freq[near][np.argmax(spectrum[near])]
        assert abs(peak / f_k - 1) < 0.005, (k, peak, f_k)


@pytest.mark.slow  # two programs of its own (~40 s of compiling on a 2-core machine)
def test_release_starts_from_the_loaded_equilibrium():
    """Experiment B: the response starts at rest at the weighted equilibrium; for a light weight the static
    deflection is the linear one K^-1 f (within 1 %) and the load cell reads more than the target."""
    mass = 0.01

    @eqx.filter_jit
    def static(cable):
        disc = jc.discretise(N)
        eq = equilibrium(cable, TENSION, disc)
        loaded = weighted_equilibrium(cable, eq, disc, mass, 1.8)
        load = point_force(eq.coordinates, jnp.array([0.0, -mass * 9.81]), 1.8, cable, disc).reshape(-1)
        linear = jnp.linalg.solve(linearise(cable, eq, disc).stiffness, load)
        return eq, loaded, linear

    eq, loaded, linear = static(DAMPED)
    assert bool(loaded.converged) and float(loaded.tension_n) > TENSION
    actual = np.asarray(loaded.coordinates - eq.coordinates).reshape(-1)
    assert np.linalg.norm(actual - linear) < 0.01 * np.linalg.norm(linear)
    response = jc.time_response(DAMPED, TENSION, jc.release(DAMPED, mass), N, jc.Rig(duration_s=0.5),
                                solver=jc.LinearResponse())
    rest = float(material_point(loaded.coordinates, 1.8, DAMPED, jc.discretise(N))[1]
                 - material_point(eq.coordinates, 1.8, DAMPED, jc.discretise(N))[1])
    assert abs(float(response.displacement_m[0, 0]) / rest - 1) < 1e-4  # modes above 450 Hz are cut
    assert abs(float(response.velocity_m_s[0, 0])) < 1e-12


@pytest.mark.slow
def test_batched_response_equals_single_calls_and_masks_failures():
    """response_sweep over 3 tensions equals three time_response calls within 1e-8 of the peak, vmapped at
    once or 2 at a time (lax.map); a NaN tension (past validation) flags only its own element.  (The
    1e-8 bound: measured 0.4e-9 .. 1.0e-9 of the peak acceleration and 2.7e-9 .. 4.3e-9 of the
    displacement with the segment count and the hammer traced (issue 44), 0.3e-9 .. 0.9e-9 and up to
    5.0e-9 with them compiled in before: round-off of a 2,000-step propagation.)"""
    ham = jc.hammer(DAMPED, N, segment=7, peak_n=0.1)
    tensions = np.array([200.0, 300.0, 400.0])
    rig = jc.Rig()  # the record of `hammer_responses`: its single-call program is reused
    batch = jc.response_sweep(DAMPED, tensions, ham, N, rig, solver=jc.LinearResponse())
    for i, t in enumerate(tensions):
        single = jc.time_response(DAMPED, t, ham, N, rig, solver=jc.LinearResponse())
        assert np.allclose(batch.acceleration_m_s2[i], single.acceleration_m_s2, rtol=0.0,
                           atol=1e-8 * np.max(np.abs(single.acceleration_m_s2)))
    assert np.all(batch.ok)
    looped = jc.response_sweep(DAMPED, tensions, ham, N, rig, solver=jc.LinearResponse(),
                               batching=jc.Batching(batch_size=2))
    assert np.allclose(looped.acceleration_m_s2, batch.acceleration_m_s2, rtol=1e-9,
                       atol=1e-9 * np.max(np.abs(batch.acceleration_m_s2)))
    problem = jc.response_problem(DAMPED, ham, N, rig, solver=jc.LinearResponse())  # the engine, unvalidated
    bad = jc.run_batch(problem, jc.plan_batch(DAMPED, np.array([200.0, np.nan, 400.0]), N))
    assert list(np.asarray(bad.ok)) == [True, False, True]
    assert np.allclose(bad.acceleration_m_s2[0], batch.acceleration_m_s2[0], rtol=1e-12, atol=1e-12)


@pytest.mark.slow  # three programs of ~10 s each for one option's plumbing
def test_the_linear_response_solver_passes_its_cutoff():
    """``solver=LinearResponse(cutoff_hz=12.0)`` keeps the modes below 12 Hz alone: its record equals
    `linear_response` called with ``cutoff_hz=12.0`` (to 1e-9 of the peak: the direct call runs op by op,
    the record jitted; measured 9e-11), and it differs from the default
    cutoff's (0.45 / dt = 450 Hz here) by more than 1 % of the peak."""
    ham = jc.hammer(DAMPED, 12, segment=3, peak_n=0.1)
    rig = jc.Rig(duration_s=0.3)
    cut = jc.time_response(DAMPED, TENSION, ham, 12, rig, solver=jc.LinearResponse(cutoff_hz=12.0)).acceleration_m_s2
    full = jc.time_response(DAMPED, TENSION, ham, 12, rig, solver=jc.LinearResponse()).acceleration_m_s2
    disc = jc.discretise(12)
    eq = equilibrium(DAMPED, TENSION, disc)
    y0, _ = ham.initial_state(DAMPED, eq, disc, PlanarChain())
    sensors, directions = rig.channels(DAMPED)
    record = jc.Record(jnp.asarray(sensors), rig.sample_interval_s, rig.sample_count, jnp.asarray(directions))
    direct = jc.linear_response(DAMPED, eq, disc, y0, record, ham, jc.LinearResponse(cutoff_hz=12.0)).acceleration_m_s2
    peak = float(jnp.max(jnp.abs(direct)))
    np.testing.assert_allclose(cut, direct, rtol=0, atol=1e-9 * peak)
    assert float(jnp.max(jnp.abs(full - cut))) > 1e-2 * float(jnp.max(jnp.abs(full)))


def test_bad_solver_rig_and_batch_size_are_named():
    ham = jc.hammer(DAMPED, N, segment=7)
    with pytest.raises(TypeError, match="^solver='rk4' is invalid: use a solver instance"):
        jc.time_response(DAMPED, TENSION, ham, N, solver="rk4")
    with pytest.raises(ValueError, match="^cutoff_hz=-1.0 is invalid"):
        jc.LinearResponse(cutoff_hz=-1.0)
    for solver in (jc.GeneralisedAlpha, jc.ExponentialRK2):
        for bad in (0, 2.5, float("nan"), True, "4"):
            with pytest.raises(ValueError, match=f"^substeps={bad!r} is invalid: it must be an integer >= 1"):
                solver(substeps=bad)
    with pytest.raises(ValueError, match="^duration_s=0.001 is invalid: it holds fewer than 8 samples"):
        jc.Rig(duration_s=1e-3)
    with pytest.raises(ValueError, match="^end_condition='glued' is invalid"):
        jc.Rig(end_condition="glued")
    with pytest.raises(ValueError, match=r"^sensor position_m=9.0 is invalid"):
        jc.time_response(DAMPED, TENSION, ham, N, jc.Rig(sensors_m=[1.0, 9.0]))
    for name in ("chunk_size", "batch_size", "size"):
        for bad in (0, 2.5, True):
            with pytest.raises(ValueError, match=f"^{name}={bad!r} is invalid: it must be None or an integer >= 1"):
                jc.Batching(**{name: bad})
    with pytest.raises(ValueError, match="^batching=8 is invalid: give a jaxcable.Batching"):
        jc.response_sweep(DAMPED, [200.0, 300.0], ham, N, batching=8)
    wrong = (jnp.zeros((N, 6)), jnp.zeros((N, 6)))  # a 3-D state for the planar chain
    with pytest.raises(ValueError, match=r"^linearisation is invalid: it must be a state shaped like"):
        jc.time_response(DAMPED, TENSION, ham, N, solver=jc.GeneralisedAlpha(linearisation=wrong))


def _loss(damping, target, linear):
    cable = eqx.tree_at(lambda c: (c.bending_damping_n_m2_s, c.mass_damping_1_s), DAMPED, (damping[0], damping[1]))
    ham = jc.hammer(DAMPED, N, segment=7, peak_n=0.1)
    disc = jc.discretise(N)
    eq = equilibrium(cable, TENSION, disc)
    solver = jc.LinearResponse() if linear else None
    response = jc.response_at(cable, eq, disc, ham, jc.Record(jnp.asarray(SENSORS), 1e-3, 301), solver)
    return jnp.mean((response.acceleration_m_s2 - target) ** 2)


@pytest.mark.slow  # a gradient program through a record (~40 s of compiling); the default tier's gradient checks
# are through the modes (test_modal)
@pytest.mark.parametrize("linear", [True, False], ids=["linear", "nonlinear"])
def test_response_loss_gradients_match_finite_differences(linear):
    """d(loss)/d(bending damping, mass damping) of a 0.3 s response loss: reverse mode through the
    linearised response against central differences with step sqrt(eps) times the value (rtol 1e-6), and
    forward mode through the nonlinear integration against steps of 1e-3 times the value (rtol 1e-3: the
    Newton tolerance, 1e-7 of the velocities, leaves noise in the loss that smaller steps amplify)."""
    base = jnp.array([2.8e-3, 0.47])
    target = jc.time_response(DAMPED, TENSION, jc.hammer(DAMPED, N, segment=7, peak_n=0.1), N, jc.Rig(duration_s=0.3),
                              solver=jc.LinearResponse()).acceleration_m_s2 * 1.01
    derivative, rel, rtol = (jax.grad, np.sqrt(np.finfo(float).eps), 1e-6) if linear else (jax.jacfwd, 1e-3, 1e-3)
    # one program gives the derivative and (as its aux output) the loss for the differences
    with_loss = jax.jit(derivative(lambda d: (_loss(d, target, linear),) * 2, has_aux=True))
    grad = np.asarray(with_loss(base)[0])
    h = rel * np.asarray(base)
    loss = lambda d: with_loss(d)[1]  # noqa: E731
    fd = np.array([(loss(base.at[i].add(h[i])) - loss(base.at[i].add(-h[i]))) / (2 * h[i]) for i in range(2)])
    assert np.allclose(grad, fd, rtol=rtol), (linear, grad, fd)
