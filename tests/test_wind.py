"""A steady wind across the line (jaxcable.physics.wind): the swung cable against the full 3-D chain.

The claim of the module is exact, so it is tested against the 3-D model without the symmetry: the swung
state is a stationary point of the 3-D energy with the wind's potential, and the spectrum of the full
3-D Hessian there, with the exact (configuration-dependent) rigid-body mass matrix built by autodiff of
the segments' kinetic energy, is the planar model's at the resultant gravity together with the 3-D
chain's out-of-plane and torsional modes."""

import json
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jaxcable as jc
from jaxcable.physics.cable import segment_constants
from jaxcable.physics.chains import SpatialChain, spatial_state
from jaxcable.physics.spatial import spatial_kinetic_energy
from jaxcable.physics.wind import blowout_angle_rad, swung_cable, swung_state

N, COUNT = 8, 2  # the sizes of test_fixed_span's 3-D program (one compiled program, shared through the cache)
WIND = 3.0  # N/m: a blowout of 49 degrees for the paper cable


@eqx.filter_jit
def _full_3d(cable, wind, coordinates, stretch_m, disc):
    """Gradient, Hessian and the exact mass matrix of the 3-D chain under gravity and the wind at
    ``coordinates (size, 6)``: the mass matrix is the Hessian of `spatial_kinetic_energy`, m |v|^2 / 2 +
    omega_b . I omega_b / 2 with the body rate omega_b = 2 vec(conj(Q) dQ/dt) of the orientation quaternion."""
    seg = segment_constants(cable, disc.segment_count)
    chain = SpatialChain()
    size = coordinates.shape[0]

    def energy(flat):
        q = flat.reshape(size, 6)
        return chain.potential_energy(q, stretch_m, cable, disc) - wind * seg.length_m * jnp.sum(q[:, 3])

    def kinetic(rates):
        return spatial_kinetic_energy(spatial_state(coordinates), spatial_state(rates.reshape(size, 6)), cable, disc)

    flat = coordinates.reshape(-1)
    return jax.grad(energy)(flat), jax.hessian(energy)(flat), jax.hessian(kinetic)(jnp.zeros_like(flat))


@pytest.mark.slow  # the full 3-D Hessian program (~30 s with its modes)
def test_the_swung_cable_is_the_3d_equilibrium_and_its_modes_under_the_wind():
    """The paper cable (undamped) at 200 N under 3 N/m of wind: the swung planar equilibrium at
    g_eff = sqrt(g^2 + (q / mu)^2), turned by psi = atan(q / mu g) = 49 degrees, is stationary in the 3-D energy
    with the wind (gradient below 1e-7 N, the equilibrium's own tolerance, against 200 N), its lateral
    deflection over its drop is tan psi to 1e-12, and the lowest eigenvalues of the full 3-D problem there
    are the in-plane and out-of-plane modes of `solve_spatial_modes` of the swung cable, and its torsional
    one, to 1e-9 relative."""
    cable = jc.Cable()
    disc = jc.discretise(N)
    swung = swung_cable(cable, WIND)
    res = jc.solve_spatial_modes(swung, 200.0, N, COUNT, torsion_count=1)
    psi = float(blowout_angle_rad(cable, WIND))
    assert math.degrees(psi) == pytest.approx(math.degrees(math.atan(WIND / float(cable.weight_per_length_n_m))),
                                              rel=1e-12)
    state = swung_state(res.equilibrium.coordinates, psi)
    mid = N // 2
    assert float(state[mid, 3] / -state[mid, 1]) == pytest.approx(math.tan(psi), rel=1e-12)
    gradient, stiffness, mass = _full_3d(cable, WIND, state, res.equilibrium.stretch_m, disc)
    assert float(jnp.max(jnp.abs(gradient))) < 1e-7
    omega2 = scipy.linalg.eigh(np.asarray(stiffness), np.asarray(mass), eigvals_only=True)
    frequency = np.sqrt(omega2[omega2 > 0]) / (2 * np.pi)
    transverse = np.sort(np.concatenate([np.asarray(res.in_plane.undamped_frequency_hz),
                                         np.asarray(res.out_of_plane.frequency_hz)]))
    np.testing.assert_allclose(frequency[:2 * COUNT], transverse, rtol=1e-9)
    torsional = float(res.torsional.frequency_hz[0])
    assert np.min(np.abs(frequency / torsional - 1)) < 1e-9
    # the wind matters: the heavier resultant load sags the swung plane more, which raises its first
    # symmetric mode (Irvine's lambda^2 grows with the load squared) above the windless one
    calm = jc.solve_spatial_modes(cable, 200.0, N, COUNT, torsion_count=1)
    symmetric = np.asarray(res.in_plane.kind) == 0
    assert symmetric.any() and bool(np.all(np.asarray(calm.in_plane.kind) == np.asarray(res.in_plane.kind)))
    raised = np.asarray(res.in_plane.frequency_hz)[symmetric] / np.asarray(calm.in_plane.frequency_hz)[symmetric]
    assert np.all(raised > 1.01), raised


@pytest.mark.parametrize("wind, cable, message", [
    (-1.0, jc.Cable(), "^wind_load_n_m=-1.0 is invalid"),
    (float("nan"), jc.Cable(), "^wind_load_n_m=nan is invalid"),
    (2.0, jc.Cable(left_support_y_stiffness_n_m=1e4), "^left_support_z_stiffness_n_m=None is invalid with a wind"),
    (2.0, jc.Cable(right_support_y_stiffness_n_m=1e4, right_support_z_stiffness_n_m=2e4),
     "^right_support_z_stiffness_n_m=20000.0 is invalid with a wind"),
])
def test_bad_winds_are_refused(wind, cable, message):
    with pytest.raises(ValueError, match=message):
        jc.check_wind(cable, wind)


def test_without_wind_any_support_is_accepted():
    """A support elastic in one direction only (a pole top's lateral spring) has no swing to spoil at zero
    wind: `modes` used to refuse it there (issue 44)."""
    jc.check_wind(jc.Cable(right_support_z_stiffness_n_m=2e4), 0.0)
    with pytest.raises(ValueError, match="invalid with a wind"):
        jc.check_wind(jc.Cable(right_support_z_stiffness_n_m=2e4), 0.5)


@pytest.mark.slow  # a 3-D program (~30 s of compiling on a 2-core machine)
def test_modes_command_swings_the_cable_in_the_wind(cli):
    """``modes --model 3d --wind Q --json``: the blowout angle, the vertical and lateral parts of the
    swung sag, and the frequencies of `solve_spatial_modes` on the swung cable (the same program); a
    negative wind is one line before anything runs."""
    code, out, err = cli("modes", "--cable", "nominal", "--tension", "200", "--segments", N, "--count", COUNT,
                         "--model", "3d", "--torsion-count", 1, "--wind", WIND, "--json")
    assert code == 0, err
    report = json.loads(out)
    (result,) = report["results"]
    cable = jc.Cable()
    psi = float(blowout_angle_rad(cable, WIND))
    assert report["wind_load_n_m"] == WIND and report["blowout_deg"] == pytest.approx(math.degrees(psi), rel=1e-12)
    ref = jc.solve_spatial_modes(swung_cable(cable, WIND), 200.0, N, COUNT, torsion_count=1)
    assert [m["frequency_hz"] for m in result["out_of_plane_modes"]] == pytest.approx(
        np.asarray(ref.out_of_plane.frequency_hz), rel=1e-12)
    assert result["lateral_deflection_m"] == pytest.approx(float(ref.equilibrium.sag_m) * math.sin(psi), rel=1e-12)
    assert result["vertical_sag_m"] == pytest.approx(float(ref.equilibrium.sag_m) * math.cos(psi), rel=1e-12)
    code, out, err = cli("modes", "--wind", "-2")
    assert code == 2 and out == "" and "--wind=-2.0 is invalid" in err and len(err.strip().splitlines()) == 1
