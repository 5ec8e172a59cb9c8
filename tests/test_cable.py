import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcable as jc
from jaxcable import Cable
from jaxcable.physics.cable import segment_constants


def test_defaults_are_table1_and_derived_quantities():
    c = Cable()
    assert float(c.span_m) == 3.6 and float(c.density_kg_m3) == 9537.0
    assert float(c.axial_stiffness_n) == pytest.approx(195e9 * 2.78e-5, rel=1e-15)
    assert float(c.diameter_m) == pytest.approx(math.sqrt(4 * 2.78e-5 / math.pi), rel=1e-15)
    assert float(c.bending_stiffness_n_m2) == pytest.approx((0.555 + 0.444 + 0.547) / 3, rel=1e-15)
    # kappa G A with nu = 0.3, kappa = 0.9, following E and A of this cable
    assert float(Cable(youngs_modulus_pa=100e9).shear_stiffness_n) == pytest.approx(
        0.9 * 100e9 / 2.6 * 2.78e-5, rel=1e-14
    )
    seg = segment_constants(c, 30)
    m = 9537 * 2.78e-5 * 0.12
    assert float(seg.mass_kg) == pytest.approx(m, rel=1e-14)
    d = math.sqrt(4 * 2.78e-5 / math.pi)
    assert float(seg.inertia_kg_m2) == pytest.approx(m * (0.75 * d**2 + 0.12**2) / 12, rel=1e-14)  # Eq. 3
    assert float(seg.axial_n_m) == pytest.approx(195e9 * 2.78e-5 / 0.12, rel=1e-14)  # Eq. 1


def test_all_fields_are_float64_arrays_and_differentiable():
    c = Cable(span_m=3, gravity_m_s2=0)
    leaves = jax.tree_util.tree_leaves(c)
    # the support fields left unset (None: rigid, undamped) are not leaves, so they trace nothing
    assert len(leaves) == len(Cable.__dataclass_fields__) - len(jc.SUPPORT_FIELDS) == 15
    assert len(jax.tree_util.tree_leaves(Cable(left_support_x_stiffness_n_m=1e5))) == 16
    assert all(leaf.dtype == jnp.float64 for leaf in leaves)
    g = jax.grad(lambda e: segment_constants(Cable(youngs_modulus_pa=e), 10).axial_n_m)(195e9)
    assert float(g) == pytest.approx(2.78e-5 / 0.36, rel=1e-12)


@pytest.mark.parametrize(
    "field, value", [("density_kg_m3", -1.0), ("area_m2", 0.0), ("bending_stiffness_n_m2", float("nan")),
                     ("axial_damping_n_s", -0.1), ("axial_stiffness_n", float("inf"))]
)
def test_construction_validates_and_names_the_field_and_value(field, value):
    with pytest.raises(ValueError, match=f"^{field}={value!r} is invalid"):
        Cable(**{field: value})
    changed = eqx.tree_at(lambda c: getattr(c, field), Cable(), jnp.float64(value))  # bypasses construction
    with pytest.raises(ValueError, match=f"^{field}={value!r} is invalid"):
        changed.validate()


def test_traced_fields_skip_the_value_checks():
    """Inside jit the values are unknown: construction must not fail on a tracer (nor on a NaN in it)."""
    out = jax.jit(lambda span: Cable(span_m=span).mass_per_length_kg_m * span)(jnp.nan)
    assert np.isnan(float(out))


def test_zero_gravity_and_zero_ei_are_allowed():
    c = Cable(gravity_m_s2=0.0, bending_stiffness_n_m2=0.0)
    assert float(c.weight_per_length_n_m) == 0.0  # no gravity: a weightless cable, not an error
    assert float(c.mass_per_length_kg_m) == pytest.approx(9537.0 * 2.78e-5, rel=1e-15)
    assert float(segment_constants(c, 10).bending_n_m) == 0.0


def test_float32_mode_is_refused_with_one_line():
    """Importing jaxcable enables float64; code that switches it off again gets a clear error, not float32."""
    from jaxcable import discretise

    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(RuntimeError, match="^jax_enable_x64 is off"):
            Cable()
        with pytest.raises(RuntimeError, match="^jax_enable_x64 is off"):
            discretise(10)
    finally:
        jax.config.update("jax_enable_x64", True)
    assert Cable().span_m.dtype == jnp.float64
