"""Fixed-span tensioning (`jaxcable.FixedSpan`): the unstretched length between fixed supports for a target
load-cell tension, horizontal tension or sag, against the paper's moved end, a closed form and finite
differences; bad specifications are refused before anything is computed."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcable as jc
from jaxcable.analyses.fixed_span import fixed_span_modes
from jaxcable.solvers.statics import TENSION_RTOL

N = 30
CABLE = jc.Cable()


@pytest.fixture(scope="module")
def moved():
    """The paper's way: the right support moved until the load cell reads 230.8 N."""
    return jc.solve_modes(CABLE, 230.8, N, 4)


@eqx.filter_jit
def _strung(cable, spec, disc):
    return jc.fixed_span_equilibrium(cable, spec, disc)


@pytest.mark.parametrize("target", [t if t == "tension_n" else pytest.param(t, marks=pytest.mark.slow)  # ~12 s each
                                    for t in jc.FIXED_SPAN_TARGETS])
def test_a_fixed_span_is_the_moved_end_state_that_it_describes(moved, target):
    """Supports where the moved end put them (3.6 m + stretch), and the moved-end state's load-cell tension,
    H or sag as the target: the solved unstretched length is the cable's 3.6 m to 1e-12 relative, the
    coordinates agree to 1e-12 m and the target is met to `TENSION_RTOL`."""
    eq = moved.equilibrium
    value = {"tension_n": eq.tension_n, "horizontal_tension_n": eq.horizontal_tension_n, "sag_m": eq.sag_m}[target]
    spec = jc.FixedSpan(3.6 + eq.stretch_m, value, target)
    strung, fixed = _strung(CABLE, spec, jc.discretise(N))
    assert bool(fixed.converged)
    assert abs(float(strung.span_m) / 3.6 - 1) < 1e-12
    assert np.max(np.abs(np.asarray(fixed.coordinates - eq.coordinates))) < 1e-12
    reached = {"tension_n": fixed.tension_n, "horizontal_tension_n": fixed.horizontal_tension_n,
               "sag_m": fixed.sag_m}[target]
    assert abs(float(reached) / float(value) - 1) <= TENSION_RTOL


def test_the_modes_of_the_fixed_span_are_those_of_the_same_moved_end_state(moved):
    """`solve_fixed_span` at the moved-end state's support distance and tension: the same four
    frequencies and damping ratios to 1e-9 relative."""
    spec = jc.FixedSpan(3.6 + moved.equilibrium.stretch_m, 230.8)
    res = jc.solve_fixed_span(CABLE, spec, N, 4)
    np.testing.assert_allclose(res.modes.frequency_hz, moved.modes.frequency_hz, rtol=1e-9)
    np.testing.assert_allclose(res.modes.damping_ratio, moved.modes.damping_ratio, rtol=1e-9, atol=1e-15)
    assert float(res.unstretched_length_m) == pytest.approx(3.6, rel=1e-12)


@pytest.mark.slow  # two 3-D programs (~30 s)
def test_the_3d_modes_of_the_fixed_span_are_those_of_the_same_moved_end_state():
    """``chain=jc.SpatialChain()``: the in-plane, out-of-plane and torsional frequencies and damping ratios of the fixed
    span at the moved-end state's support distance and sag equal `solve_spatial_modes` at its tension to
    1e-9 relative (the same equilibrium, the same 3-D eigenproblems)."""
    moved3 = jc.solve_spatial_modes(CABLE, 230.8, 8, 2, torsion_count=1)
    # the moved-end state's sag as the target: the CLI test's programs (target, sizes), compiled once
    spec = jc.FixedSpan(3.6 + moved3.equilibrium.stretch_m, moved3.equilibrium.sag_m, "sag_m")
    res = jc.solve_fixed_span(CABLE, spec, 8, 2, chain=jc.SpatialChain(), torsion_count=1)
    for got, want in ((res.modes, moved3.in_plane), (res.out_of_plane, moved3.out_of_plane),
                      (res.torsional, moved3.torsional)):
        assert bool(np.all(got.valid))
        np.testing.assert_allclose(got.frequency_hz, want.frequency_hz, rtol=1e-9)
        np.testing.assert_allclose(got.damping_ratio, want.damping_ratio, rtol=1e-9, atol=1e-15)
    assert jc.solve_fixed_span(CABLE, spec, 8, 2).out_of_plane is None  # the planar model has no such family
    with pytest.raises(ValueError, match="^chain='2d' is invalid"):
        jc.solve_fixed_span(CABLE, spec, 8, 2, chain="2d")


def test_without_gravity_the_length_is_the_span_shortened_by_the_strain():
    """A straight cable: the unstretched length that carries T between supports D apart is D / (1 + T / EA)
    exactly (to round-off), for any D."""
    cable = jc.Cable(gravity_m_s2=0.0)
    for distance, tension in ((3.6, 300.0), (50.0, 2000.0)):
        strung, eq = _strung(cable, jc.FixedSpan(distance, tension), jc.discretise(N))
        expected = distance / (1 + tension / float(cable.axial_stiffness_n))
        assert bool(eq.converged) and abs(float(strung.span_m) / expected - 1) < 1e-13, (distance, tension)


@pytest.mark.slow  # a forward-mode program (~20 s); test_modal's frequency gradients go through the moved end
def test_gradients_through_the_fixed_span_match_finite_differences():
    """d(unstretched length, first frequency) / d(support distance, target sag) through the implicit function
    theorem (forward mode) against central differences with relative steps 1e-3: 2e-5 relative (the
    differences' truncation error is ~1e-6 and the frequency's round-off, ~1e-11 of 5 Hz, is 1e-6 of the
    difference at this step)."""
    disc = jc.discretise(N)

    def outputs(p):
        res = fixed_span_modes(CABLE, jc.FixedSpan(p[0], p[1], "sag_m"), disc, 1)
        out = jnp.stack([res.cable.span_m, res.modes.frequency_hz[0]])
        return out, out

    derivative = jax.jit(jax.jacfwd(outputs, has_aux=True))
    p = jnp.array([3.6, 0.02])
    jacobian, value = (np.asarray(a) for a in derivative(p))
    assert np.all(np.isfinite(jacobian)) and value[0] > 3.6  # a 2 cm sag needs more cable than the chord
    for i in range(2):
        h = 1e-3 * float(p[i])
        fd = (np.asarray(derivative(p.at[i].add(h))[1]) - np.asarray(derivative(p.at[i].add(-h))[1])) / (2 * h)
        np.testing.assert_allclose(jacobian[:, i], fd, rtol=2e-5, err_msg=f"parameter {i}")


@pytest.mark.parametrize("build, message", [
    (lambda: jc.FixedSpan(3.6, 0.1, "slack"), "^target='slack' is invalid: use one of tension_n"),
    (lambda: jc.FixedSpan(-3.6, 100.0), "^support_distance_m=-3.6 is invalid: it must be a positive finite"),
    (lambda: jc.FixedSpan(3.6, np.nan), "^value=nan is invalid"),
    (lambda: jc.FixedSpan(3.6, 1.9, "sag_m"), "^sag_m=1.9 is invalid: a sag must be less than half the support"),
])
def test_bad_specifications_are_named_at_construction(build, message):
    with pytest.raises(ValueError, match=message):
        build()


@pytest.mark.parametrize("cable, spec, message", [
    (jc.Cable(gravity_m_s2=0.0), jc.FixedSpan(3.6, 0.05, "sag_m"), "^sag_m=0.05 cannot be reached: without gravity"),
    (CABLE, jc.FixedSpan(3.6, 1.0), "^tension_n=1.0 cannot be reached: the load cell reads at least half"),
])
def test_unreachable_targets_are_refused_before_computing(cable, spec, message, no_computation):
    with pytest.raises(ValueError, match=message):
        jc.solve_fixed_span(cable, spec, N, 4)


@pytest.mark.slow  # 3-D fixed-span programs through the CLI (~50 s of compiling on a 2-core machine)
def test_modes_command_strings_a_fixed_span(cli):
    """``jaxcable modes --support-distance D --sag S --json``: the result states the target and the solved
    unstretched length, and its frequencies and sag are the library's `solve_fixed_span` at the same
    target (the same program), with ``--model 3d`` for all three families; a target flag without
    --support-distance, a bad torsion count or an unreachable sag is one line before anything runs."""
    import json

    code, out, err = cli("modes", "--cable", "nominal", "--segments", "8", "--count", "2", "--support-distance",
                         "3.6", "--sag", "0.012", "--json")
    assert code == 0, err
    (result,) = json.loads(out)["results"]
    assert result["fixed_span"]["target"] == "sag_m" and result["sag_m"] == pytest.approx(0.012, rel=1e-9)
    ref = jc.solve_fixed_span(jc.Cable(), jc.FixedSpan(3.6, 0.012, "sag_m"), 8, 2)
    assert result["fixed_span"]["unstretched_length_m"] == pytest.approx(float(ref.unstretched_length_m), rel=1e-12)
    expected = np.asarray(ref.modes.frequency_hz)
    assert [m["frequency_hz"] for m in result["modes"]] == pytest.approx(expected, rel=1e-12)
    code, out, err = cli("modes", "--cable", "nominal", "--segments", "8", "--count", "2", "--support-distance",
                         "3.6", "--sag", "0.012", "--model", "3d", "--torsion-count", "1", "--json")
    assert code == 0, err
    (result,) = json.loads(out)["results"]
    ref = jc.solve_fixed_span(jc.Cable(), jc.FixedSpan(3.6, 0.012, "sag_m"), 8, 2, chain=jc.SpatialChain(),
                              torsion_count=1)
    assert result["fixed_span"]["target"] == "sag_m" and result["sag_m"] == pytest.approx(0.012, rel=1e-9)
    for key, family in (("modes", ref.modes), ("out_of_plane_modes", ref.out_of_plane),
                        ("torsional_modes", ref.torsional)):
        assert [m["frequency_hz"] for m in result[key]] == pytest.approx(np.asarray(family.frequency_hz), rel=1e-12)
    assert {m["family"] for m in result["out_of_plane_modes"]} == {"out_of_plane"}
    for args, message in ((["--horizontal-tension", "300"], "--horizontal-tension is invalid without"),
                          (["--support-distance", "3.6", "--sag", "0.01", "--model", "3d", "--torsion-count", "-1"],
                           "--torsion-count=-1 is invalid"),
                          (["--support-distance", "3.6", "--sag", "1.9"], "--sag=1.9 is invalid")):
        code, out, err = cli("modes", *args)
        assert code == 2 and out == "" and message in err and len(err.strip().splitlines()) == 1, err
