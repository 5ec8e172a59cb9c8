"""Static loads out of the plane (jaxcable.physics.static_loads, jaxcable.solvers.loaded): the 3-D
equilibrium by Newton without the plane's symmetry and the coupled modes there, against the exact swung
cable of a uniform wind (jaxcable.physics.wind), the split families of an unloaded cable, the continuum
beam-string under a lateral point force, and finite differences."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcable as jc
from jaxcable.physics.chains import SpatialChain, spatial_state
from jaxcable.physics.spatial import spatial_kinetic_energy
from jaxcable.physics.wind import blowout_angle_rad, swung_cable, swung_state
from jaxcable.solvers.modal import modes
from jaxcable.solvers.spatial_modes import out_of_plane_modes
from jaxcable.solvers.statics import equilibrium, equilibrium_at_stretch

N, COUNT, TENSION, WIND = 8, 2, 200.0, 3.0  # 3 N/m: a blowout of 49 degrees for the nominal cable
# (N, COUNT and torsion_count=1 are test_fixed_span's and test_wind's 3-D program: shared through the cache)


@eqx.filter_jit
def _swung_at(cable, wind, stretch_m, disc, count):
    """The exact swung cable (wind module) at the end stretch ``stretch_m``: its 3-D coordinates and its
    in-plane and out-of-plane frequencies."""
    swung = swung_cable(cable, wind)
    eq = equilibrium_at_stretch(swung, stretch_m, disc)
    out_of_plane, _ = out_of_plane_modes(swung, eq, disc, count, 0)
    return (swung_state(eq.coordinates, blowout_angle_rad(cable, wind)), modes(swung, eq, disc, count).frequency_hz,
            out_of_plane.frequency_hz)


@pytest.mark.slow  # the loaded program (~90 s of compiling on a 2-core machine)
def test_a_uniform_lateral_load_is_the_exact_swung_cable():
    """3 N/m across the whole span of the nominal cable tensioned to 200 N (then loaded, supports fixed):
    Newton on the full 3-D chain (4 load steps) lands on the wind module's swung state at the same end
    stretch within 1e-9 m, and the coupled modes there (the exact configuration-dependent mass matrix) are
    the swung cable's in-plane and out-of-plane modes within 1e-8 relative -- the wind module's symmetry
    argument checked by a solver that does not use it.  The load cell reads more with the wind on."""
    cable = jc.Cable()
    disc = jc.discretise(N)
    result = jc.solve_loaded_modes(cable, TENSION, jc.lateral_load(cable, N, WIND), N, 2 * COUNT)
    assert bool(result.loaded.converged)
    state, in_plane, out_of_plane = _swung_at(cable, WIND, result.loaded.stretch_m, disc, COUNT)
    assert float(jnp.max(jnp.abs(result.loaded.coordinates - state))) < 1e-9
    expected = np.sort(np.concatenate([np.asarray(in_plane), np.asarray(out_of_plane)]))
    np.testing.assert_allclose(np.asarray(result.modes.frequency_hz), expected, rtol=1e-8)
    assert float(result.loaded.tension_n) > TENSION * 1.01
    # the swung plane is 49 degrees from the vertical: every transverse mode moves both ways
    psi = float(blowout_angle_rad(cable, WIND))
    share = np.asarray(result.modes.energy_share)  # along, vertical, across, twist, bending rotation
    assert math.degrees(psi) > 45
    assert np.all(share[:, 1] > 0.2) and np.all(share[:, 2] > 0.2), share
    assert np.all(share[:, 1] + share[:, 2] + share[:, 4] > 0.999), share  # no twist, no axial motion


@pytest.mark.slow  # the loaded program (~100 s of compiling on a 2-core machine)
def test_without_a_load_the_modes_split_into_the_plane_and_out_of_it():
    """A zero load (the same program): the equilibrium stays planar (|z|, |phi| below 1e-12), and the
    coupled modes are the in-plane and out-of-plane modes of `solve_spatial_modes` within 1e-9, none with
    more than 1e-9 of its kinetic energy in the other family's directions (in-plane: across and twist;
    out of the plane: along the span and vertical)."""
    cable = jc.Cable()
    result = jc.solve_loaded_modes(cable, TENSION, jc.lateral_load(cable, N, 0.0), N, 2 * COUNT)
    assert bool(result.loaded.converged)
    assert float(jnp.max(jnp.abs(result.loaded.coordinates[:, 3:]))) < 1e-12
    spatial = jc.solve_spatial_modes(cable, TENSION, N, COUNT, torsion_count=1)
    planar, lateral = np.asarray(spatial.in_plane.frequency_hz), np.asarray(spatial.out_of_plane.frequency_hz)
    frequency = np.asarray(result.modes.frequency_hz)
    np.testing.assert_allclose(frequency, np.sort(np.concatenate([planar, lateral])), rtol=1e-9)
    share = np.asarray(result.modes.energy_share)  # along, vertical, across, twist, bending rotation
    for k, f in enumerate(frequency):
        in_plane = np.min(np.abs(planar / f - 1)) < np.min(np.abs(lateral / f - 1))
        other = share[k, 2] + share[k, 3] if in_plane else share[k, 0] + share[k, 1]
        assert other < 1e-9, (k, f, share[k])


def _beam_string_deflection(force, tension, bending, span, a):
    """Lateral deflection at the load of a pinned tensioned beam (T, EI) under a point force at a."""
    k, b = math.sqrt(tension / bending), span - a
    return force / tension * (a * b / span - math.sinh(k * a) * math.sinh(k * b) / (k * math.sinh(k * span)))


@pytest.mark.slow  # its own program (n = 40, one point force): ~60 s
def test_a_lateral_point_force_deflects_a_taut_cable_as_a_beam_string():
    """Gravity off, 350 N, EI = 20 N m^2 (a stiff conductor: the bending length sqrt(EI / T) = 0.24 m spans
    several of the 40 segments), a 0.5 N lateral force at midspan (a joint): the deflection under the force
    is the continuum beam-string's P / T (a b / L - sinh(k a) sinh(k b) / (k sinh k L)), k = sqrt(T / EI),
    at the loaded tension T, within 5e-3 (2.7e-3 measured; 9.9e-3 at n = 20: second order); the cable
    does not move vertically (|y| < 1e-12 m), and the load cell reads the stretch the deflection
    adds: within 10 % of the taut string's EA / L * delta^2 (1 / a + 1 / b) / 2 (1.10 N against 1.04 N;
    the 6 % was not analysed)."""
    cable = jc.Cable(gravity_m_s2=0.0, bending_stiffness_n_m2=20.0)
    n, a = 40, 1.8
    result = jc.solve_loaded_modes(cable, 350.0, jc.point_load(cable, n, [0.0, 0.0, 0.5], a), n, 4)
    assert bool(result.loaded.converged)
    q = result.loaded.coordinates
    under = float(SpatialChain().material_point(q, a, cable, jc.discretise(n))[2])
    span, tension = float(cable.span_m), float(result.loaded.tension_n)
    theory = _beam_string_deflection(0.5, tension, 20.0, span, a)
    assert under == pytest.approx(theory, rel=5e-3)
    assert float(jnp.max(jnp.abs(q[:, 1]))) < 1e-12
    stretch = 0.5 * under**2 * (1 / a + 1 / (span - a))
    assert tension - 350.0 == pytest.approx(float(cable.axial_stiffness_n) / span * stretch, rel=0.1)


def test_the_kinetic_energy_is_the_diagonal_mass_at_a_planar_state():
    """At a planar state `spatial_kinetic_energy`'s Hessian in the rates is the diagonal mass of the time
    response's 3-D chain (m, m, J_G, m, m d^2 / 8, J_G) to round-off."""
    cable, disc = jc.Cable(), jc.discretise(N)
    eq = jc.solve_equilibrium(cable, TENSION, N)
    chain = SpatialChain()
    q = chain.embed(eq.coordinates)
    mass = jax.hessian(lambda v: spatial_kinetic_energy(spatial_state(q), spatial_state(v.reshape(N, 6)), cable,
                                                        disc))(jnp.zeros(6 * N))
    np.testing.assert_allclose(np.asarray(mass), np.diag(np.asarray(chain.mass_diagonal(cable, disc)).reshape(-1)),
                               rtol=1e-12, atol=1e-18)


@pytest.mark.slow  # the forward-mode tangent of the loaded program: ~60 s
def test_loaded_frequency_gradients_match_finite_differences():
    """d f / d (lateral load, EI) of the lowest two loaded modes (a wind over the left half of the span) by
    forward mode through the loaded equilibrium's implicit adjoint and the dense eigenproblem, against
    central differences within 1e-5 relative.  The step is 1e-3 of each value: measured, the quotient's
    truncation error there is ~1e-7 relative (1e-5 at a step of 1e-2 of the load), and its round-off ~1e-7
    (the loaded equilibrium's round-off, ~1e-11 Hz, over a frequency change of ~7e-6 Hz for EI; at a step of 1e-4 it
    reaches 1.5e-5 for d f / d EI and moves with any change of the solver's round-off)."""
    cable, disc = jc.Cable(), jc.discretise(N)

    def frequencies(load_n_m, bending):
        c = eqx.tree_at(lambda x: x.bending_stiffness_n_m2, cable, bending)
        eq = equilibrium(c, TENSION, disc)
        load = jc.StaticLoad(jnp.zeros((N, 3)).at[: N // 2, 2].set(load_n_m), jnp.zeros((0, 3)), jnp.zeros(0))
        leq = jc.loaded_equilibrium(c, eq, disc, load)
        return jc.loaded_modes(c, leq, disc, load, 2).frequency_hz

    base = (jnp.float64(2.0), jnp.float64(cable.bending_stiffness_n_m2))
    jac = eqx.filter_jit(jax.jacfwd(frequencies, argnums=(0, 1)))(*base)
    run = eqx.filter_jit(frequencies)
    for i, value in enumerate(base):
        step = 1e-3 * float(value)
        up = [*base]
        down = [*base]
        up[i], down[i] = value + step, value - step
        fd = (np.asarray(run(*up)) - np.asarray(run(*down))) / (2 * step)
        np.testing.assert_allclose(np.asarray(jac[i]), fd, rtol=1e-5, err_msg=str(i))


@pytest.mark.parametrize("make, message", [
    (lambda: jc.lateral_load(jc.Cable(), N, 1.0, start_m=2.0, stop_m=1.0), "^start_m=2.0 is invalid"),
    (lambda: jc.lateral_load(jc.Cable(), N, 1.0, stop_m=9.0), "^stop_m=9.0 is invalid"),
    (lambda: jc.lateral_load(jc.Cable(), N, float("nan")), "^load_n_m=nan is invalid"),
    (lambda: jc.point_load(jc.Cable(), N, [0.0, 1.0], 1.0), r"^force_n=\[0.0, 1.0\] is invalid"),
    (lambda: jc.point_load(jc.Cable(), N, [0.0, 0.0, 1.0], -0.5), "^arclength_m=-0.5 is invalid"),
    (lambda: jc.solve_loaded_modes(jc.Cable(), TENSION, jc.lateral_load(jc.Cable(), N + 1, 1.0), N),
     r"^segment_force_n_m has shape \(9, 3\)"),
    (lambda: jc.solve_loaded_modes(jc.Cable(), TENSION, jc.lateral_load(jc.Cable(), N, 1.0), N, load_steps=0),
     "^load_steps=0 is invalid"),
    (lambda: jc.solve_loaded_modes(jc.Cable(), TENSION, jc.StaticLoad(jnp.zeros((N, 3)), jnp.ones((1, 3)),
                                                                      jnp.array([-0.5])), N),
     r"^point_arclength_m\[0\]=-0.5 is invalid: it must lie on the cable"),
    (lambda: jc.solve_loaded_modes(jc.Cable(), TENSION, jc.StaticLoad(jnp.zeros((N, 3)).at[0, 2].set(jnp.nan),
                                                                      jnp.zeros((0, 3)), jnp.zeros(0)), N),
     "^load is invalid: its forces must be finite"),
    (lambda: jc.solve_loaded_modes(jc.Cable(), TENSION, jc.lateral_load(jc.Cable(), 120, 1.0), 120),
     "^segment_count=120 is invalid for the loaded 3-D modes"),
    (lambda: jc.solve_loaded_modes(jc.Cable(left_support_y_stiffness_n_m=1e4, left_support_mass_kg=1.0), TENSION,
                                   jc.lateral_load(jc.Cable(), N, 1.0), N),
     "^left_support_mass_kg is invalid for the loaded 3-D modes"),
])
def test_bad_static_loads_are_refused_before_computing(make, message, no_computation):
    with pytest.raises(ValueError, match=message):
        make()
