"""The 3-D chain (jaxcable.physics.spatial, jaxcable.solvers.spatial_modes): the planar model as its
in-plane restriction, out-of-plane modes against the taut string with bending (gravity off) and against
the unraised string at the horizontal tension (a sagged cable), torsional modes against the torsional wave
equation, and gradients of the out-of-plane and torsional frequencies against finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcable as jc
from jaxcable.analyses.theory import beam_string_frequencies_hz
from jaxcable.physics.model import potential_energy
from jaxcable.physics.spatial import embed_planar, spatial_energy
from jaxcable.solvers.modal import ANTISYMMETRIC, SYMMETRIC
from jaxcable.solvers.spatial_modes import TORSIONAL


def test_the_planar_model_is_the_in_plane_restriction_of_the_3d_energy():
    """At any planar state (here a perturbed catenary, n = 6, clamped ends so every spring is loaded):
    the 3-D energy is the planar energy, its gradient has no out-of-plane component (the reflection
    symmetry that splits the eigenproblem), and its in-plane Hessian is the planar stiffness."""
    cable = jc.Cable(gravity_m_s2=9.81)
    disc = jc.discretise(6, end_condition="clamped")
    sagged, chord = jc.catenary_guess(cable, 200.0, disc)
    q = sagged + 1e-3 * jax.random.normal(jax.random.key(0), sagged.shape)
    stretch = chord - cable.span_m

    def spatial_in_plane(qq):
        return spatial_energy(embed_planar(qq), stretch, cable, disc)

    planar = float(potential_energy(q, stretch, cable, disc))
    assert float(spatial_in_plane(q)) == pytest.approx(planar, rel=1e-13, abs=1e-13)
    position, theta, phi = embed_planar(q)
    g = jax.jit(jax.grad(lambda s: spatial_energy(s, stretch, cable, disc)))((position, theta, phi))
    assert float(jnp.max(jnp.abs(g[0][:, 2]))) == 0.0 and float(jnp.max(jnp.abs(g[2]))) == 0.0
    k3 = jax.jit(jax.hessian(spatial_in_plane))(q).reshape(18, 18)
    k2 = jax.jit(jax.hessian(lambda qq: potential_energy(qq, stretch, cable, disc)))(q).reshape(18, 18)
    np.testing.assert_allclose(k3, k2, rtol=1e-10, atol=1e-10 * float(jnp.max(jnp.abs(k2))))


def test_without_gravity_out_of_plane_modes_are_the_in_plane_ones_and_the_beam_string():
    """A straight cable is symmetric about its axis: at g = 0 the out-of-plane transverse modes equal the
    in-plane ones (to round-off) and the pinned beam-string formula at n = 80 within 1e-3; the torsional
    modes follow the torsional wave equation with both ends restrained, f_k = k / (2 L) sqrt(GJ / (mu d^2
    / 8)), to the chain's discretisation error (a lumped string: below the formula by ~(k pi)^2 / (24 n^2)
    = 0.41 (k / n)^2; the test allows 0.5 (k / n)^2).  Damping: the mass-proportional alpha gives the
    out-of-plane modes the in-plane modes' ratios (1e-3: a first-order projection against refined poles),
    and a torsion damper eta parallel to GJ gives omega eta / (2 GJ) (stiffness-proportional, exact)."""
    eta = 1e-5
    cable = jc.Cable(gravity_m_s2=0.0, mass_damping_1_s=0.47, torsional_damping_n_m2_s=eta)
    n = 80
    res = jc.solve_spatial_modes(cable, 350.0, n, count=3, torsion_count=3)
    in_plane, out = np.asarray(res.in_plane.frequency_hz), np.asarray(res.out_of_plane.frequency_hz)
    np.testing.assert_allclose(out, in_plane, rtol=1e-9)
    assert list(np.asarray(res.out_of_plane.kind)) == [SYMMETRIC, ANTISYMMETRIC, SYMMETRIC]
    mu = float(cable.mass_per_length_kg_m)
    theory = beam_string_frequencies_hz(350.0, 3.6, mu, float(cable.bending_stiffness_n_m2), 3)
    np.testing.assert_allclose(out, theory, rtol=1e-3)
    k = np.arange(1, 4)
    torsion = k / (2 * 3.6) * np.sqrt(float(cable.torsional_stiffness_n_m2) / (mu * float(cable.diameter_m) ** 2 / 8))
    found = np.asarray(res.torsional.frequency_hz)
    assert list(np.asarray(res.torsional.kind)) == [TORSIONAL] * 3
    assert np.all(np.abs(found / torsion - 1) < 0.5 * (k / n) ** 2), found / torsion - 1
    np.testing.assert_allclose(res.out_of_plane.damping_ratio, res.in_plane.damping_ratio, rtol=1e-3)
    np.testing.assert_allclose(res.torsional.damping_ratio,
                               2 * np.pi * found * eta / (2 * float(cable.torsional_stiffness_n_m2)), rtol=1e-9)


def test_sag_raises_the_first_in_plane_symmetric_mode_but_not_the_out_of_plane_ones():
    """Irvine: the out-of-plane modes of a shallow sagged cable are those of a taut string at the
    horizontal tension H, f_k = k / (2 L) sqrt(H / mu), symmetric or not; only the in-plane symmetric ones
    are raised.  Nearly no bending (EI = 1e-6, as the planar Irvine test), n = 80, the three Table 3
    tensions where the sag matters most.  Tolerance 1 %, that of the planar antisymmetric modes against the
    same formula: the string is in fact longer than its chord and its tension grows toward the supports
    (both effects of order (sag / span)^2 = 2e-4 .. 8e-4 here), and the chain's discretisation error is
    0.37 (k / n)^2 <= 6e-4."""
    cable = jc.Cable(bending_stiffness_n_m2=1e-6)
    mu = float(cable.mass_per_length_kg_m)
    for tension in (91.4, 140.6, 230.8):
        res = jc.solve_spatial_modes(cable, tension, 80, count=3, torsion_count=3)
        h = float(res.equilibrium.horizontal_tension_n)
        string = np.arange(1, 4) / (2 * 3.6) * np.sqrt(h / mu)
        np.testing.assert_allclose(res.out_of_plane.frequency_hz, string, rtol=0.01, err_msg=f"T={tension}")
        in_plane = np.asarray(res.in_plane.frequency_hz)
        first_symmetric = in_plane[np.asarray(res.in_plane.kind) == SYMMETRIC][0]
        assert first_symmetric > 1.2 * string[0], f"T={tension}: no sag raise in the plane"


def test_out_of_plane_and_torsional_frequency_gradients_match_finite_differences():
    """d f / d (T, EI, GJ, EA) of the first out-of-plane and the first torsional mode (n = 8, gravity on,
    through the equilibrium's implicit adjoint and the dense eigen-decomposition) against central
    differences with relative steps of 1e-4: agreement to 1e-5 relative.  The out-of-plane mode's
    dependence on GJ (twist coupled to bending through the sag's curvature) is below what differences can
    see -- the dense eigenvalues carry ~1e-10 relative round-off (their spectrum spans 1e2 .. 1e10 rad^2/s^2)
    -- so there the test asserts that autodiff finds it negligible (< 1e-8 normalised)."""
    disc = jc.discretise(8)

    def frequencies(p):
        cable = jc.Cable(bending_stiffness_n_m2=p[1], torsional_stiffness_n_m2=p[2], axial_stiffness_n=p[3])
        res = jc.spatial_modes(cable, p[0], disc, 1, 1)
        f = jnp.stack([res.out_of_plane.frequency_hz[0], res.torsional.frequency_hz[0]])
        return f, f

    derivatives = jax.jit(jax.jacfwd(frequencies, has_aux=True))  # one program for the values too
    p = jnp.array([230.8, 0.5153, 0.3, 4.4e5])
    jacobian, f = (np.asarray(a) for a in derivatives(p))
    normalised = jacobian * np.asarray(p)[None, :] / f[:, None]  # d log f / d log p
    assert abs(normalised[0, 2]) < 1e-8
    assert normalised[1, 2] == pytest.approx(0.5, rel=1e-4)  # torsion: f ~ sqrt(GJ) (less 1.4e-6: the bending)
    for mode, i in ((0, 0), (0, 1), (0, 3), (1, 0), (1, 1), (1, 2), (1, 3)):
        h = 1e-4 * float(p[i])
        fd = (float(derivatives(p.at[i].add(h))[1][mode]) - float(derivatives(p.at[i].add(-h))[1][mode])) / (2 * h)
        noise = 1e-9 * f[mode] / h  # the eigenvalues' round-off through the difference
        assert abs(jacobian[mode, i] - fd) <= 1e-5 * abs(fd) + noise, (mode, i, jacobian[mode, i], fd)
