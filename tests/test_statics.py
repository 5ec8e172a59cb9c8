"""Equilibrium: load cell on target, sag against the catenary, robustness, exact gradients."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcable import Cable, discretise, solve_equilibrium
from jaxcable.analyses.theory import catenary_sag_m, parabolic_sag_m
from jaxcable.solvers.statics import equilibrium, equilibrium_at_stretch

EPS = np.finfo(float).eps


@pytest.mark.parametrize("gravity", [9.81, 0.0])
@pytest.mark.parametrize("tension", [10.0, 91.4, 350.0, 5000.0])
def test_load_cell_reads_target_from_10_n_to_5_kn(tension, gravity):
    cable = Cable(gravity_m_s2=gravity)
    for n in (2, 30, 160):
        eq = solve_equilibrium(cable, tension, n)
        assert bool(eq.converged), (n, tension)
        assert abs(float(eq.tension_n) / tension - 1) <= 1e-9
        if gravity == 0.0:  # straight: stretch = T L / EA exactly (the chain's compliance is L / EA)
            assert float(eq.stretch_m) == pytest.approx(tension * 3.6 / float(cable.axial_stiffness_n), rel=1e-9)


def test_low_tension_needs_ends_closer_than_the_length():
    eq = solve_equilibrium(Cable(), 10.0, 30)
    assert float(eq.stretch_m) < 0.0 and float(eq.sag_m) > 0.3


@pytest.mark.parametrize("tension", [20.0, 91.4, 350.0])
def test_sag_matches_catenary(tension):
    # Catenary theory is for a perfectly flexible cable; the Table 2 EI lifts the sag by ~2 % at 20 N.
    cable = Cable(bending_stiffness_n_m2=1e-8)
    w = float(cable.weight_per_length_n_m)
    eq = solve_equilibrium(cable, tension, 120)
    h, chord = float(eq.horizontal_tension_n), 3.6 + float(eq.stretch_m)
    cat = catenary_sag_m(h, chord, w)
    assert float(eq.sag_m) == pytest.approx(cat, rel=1e-4)
    assert float(eq.sag_m) == pytest.approx(parabolic_sag_m(h, chord, w), rel=0.02)
    # vertical reaction carries half the weight of the (stretched) cable
    assert float(jnp.hypot(eq.horizontal_tension_n, 0.5 * w * 3.6)) == pytest.approx(tension, rel=1e-3)


def test_bending_stiffness_reduces_sag():
    stiff = solve_equilibrium(Cable(), 20.0, 60).sag_m
    limp = solve_equilibrium(Cable(bending_stiffness_n_m2=1e-8), 20.0, 60).sag_m
    assert 0.0 < float(limp - stiff) < 0.05 * float(limp)


def test_equilibrium_at_stretch_inverts_equilibrium_at_tension():
    cable, disc = Cable(), discretise(30)
    eq_t = eqx.filter_jit(equilibrium)(cable, 150.0, disc)
    eq_s = eqx.filter_jit(equilibrium_at_stretch)(cable, eq_t.stretch_m, disc)
    assert bool(eq_s.converged)
    assert float(eq_s.tension_n) == pytest.approx(150.0, rel=1e-9)
    np.testing.assert_allclose(eq_s.coordinates, eq_t.coordinates, atol=1e-12)


def _fd(f, x, step):
    # Outputs carry ~1e-12 relative round-off (stiff 1e7 N/m springs times position ulps), so the central
    # difference uses the step eps^(1/3) * scale that balances round-off against O(h^2) truncation.
    h = np.max(np.abs(step))
    return (f(x + step) - f(x - step)) / (2 * h)


GRADIENT_FIELDS = ("tension", "axial_stiffness_n", "density_kg_m3", "bending_stiffness_n_m2", "gravity_m_s2", "span_m")
GRADIENT_POINT = np.array([150.0, 5e6, 9537.0, 0.5, 9.81, 3.6])  # each field's value, also its FD scale


@pytest.fixture(scope="module")
def equilibrium_jacobians():
    """Forward-mode, reverse-mode and central-difference Jacobians ``(3, 6)`` of (stretch, sag, H) with
    respect to the tension and five cable fields at 150 N, n = 20: one program per mode for all fields."""
    disc = discretise(20)

    @jax.jit
    def outputs(x):
        cable = Cable(**dict(zip(GRADIENT_FIELDS[1:], x[1:], strict=True)))
        eq = equilibrium(cable, x[0], disc)
        return jnp.stack([eq.stretch_m, eq.sag_m, eq.horizontal_tension_n])

    x0 = jnp.asarray(GRADIENT_POINT)
    steps = np.diag(EPS ** (1 / 3) * GRADIENT_POINT)
    # the forward-mode program also returns the value (aux): the differences need no program of their own
    forward = jax.jit(jax.jacfwd(lambda x: (outputs(x),) * 2, has_aux=True))
    fd = np.stack([_fd(lambda x: np.asarray(forward(x)[1]), x0, step) for step in steps], axis=1)
    jacobian, value = forward(x0)
    return jacobian, jax.jacrev(outputs)(x0), fd, np.asarray(value)


@pytest.mark.slow  # a forward-mode program (~25 s of compiling on a 2-core machine); test_modal checks gradients
@pytest.mark.parametrize("column, field", list(enumerate(GRADIENT_FIELDS)))
def test_equilibrium_gradients_match_finite_differences(equilibrium_jacobians, column, field):
    forward, reverse, fd, value = equilibrium_jacobians
    grad, rev, fd = forward[:, column], reverse[:, column], fd[:, column]
    # compare normalised sensitivities (x / |y|) dy/dx, so that outputs that barely depend on x (FD noise
    # only) are judged on an absolute scale
    norm = GRADIENT_POINT[column] / np.abs(value)
    # (H carries ~3e-12 relative round-off from the 1e7 N/m shear springs: +-2e-7 in these units)
    np.testing.assert_allclose(grad * norm, fd * norm, rtol=2e-5, atol=1e-6)
    # forward and reverse mode solve differently-ordered linear systems: cond(J) ~ 4e7 times eps
    np.testing.assert_allclose(rev * norm, grad * norm, rtol=1e-7, atol=1e-12)


def test_bad_tension_is_rejected_before_tracing():
    with pytest.raises(ValueError, match=r"^tension_n=-1.0 is invalid"):
        solve_equilibrium(Cable(), -1.0)
    with pytest.raises(ValueError, match=r"^tension_n=4.0 cannot be reached"):
        solve_equilibrium(Cable(), 4.0)
    with pytest.raises(ValueError, match=r"^segment_count=1 is invalid"):
        solve_equilibrium(Cable(), 100.0, 1)
    with pytest.raises(ValueError, match=r"^tension_n=nan is invalid"):
        solve_equilibrium(Cable(), float("nan"))
