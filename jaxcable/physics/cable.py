"""Physical parameters of a cable: one PyTree of traced float64 arrays, SI units.

Defaults are the paper's Table 1 (stainless steel 7x7 wire rope, 3.6 m span) and Table 2 (measured EI,
mean of the three lengths).  Per-segment quantities (length, mass, rotational inertia, spring and damper
constants) are *derived* from a `Cable` and a segment count, never stored.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .supports import ENDS, SUPPORT_DAMPING_FIELDS, SUPPORT_MASS_FIELDS, SUPPORT_STIFFNESS_FIELDS, stiffness_name

__all__ = [
    "require_float64",
    "as_float64",
    "as_float64_or_none",
    "Cable",
    "SegmentConstants",
    "segment_constants",
    "TABLE1",
    "TABLE2_EI_N_M2",
    "DEFAULT_POISSON_RATIO",
    "DEFAULT_SHEAR_COEFFICIENT",
    "POSITIVE_FIELDS",
    "NON_NEGATIVE_FIELDS",
    "POSITIVE_OR_INFINITE_FIELDS",
]

#: Table 1 of the paper: span [m], density [kg/m^3], Young's modulus [Pa], area [m^2].
TABLE1 = {"span_m": 3.6, "density_kg_m3": 9537.0, "youngs_modulus_pa": 195e9, "area_m2": 2.78e-5}
#: Table 2 of the paper: measured EI [N m^2] for specimen lengths 205, 364 and 400 mm.
TABLE2_EI_N_M2 = (0.555, 0.444, 0.547)
#: Default shear stiffness is kappa * G * A with G = E / (2 (1 + nu)); the paper gives none.
DEFAULT_POISSON_RATIO = 0.3
DEFAULT_SHEAR_COEFFICIENT = 0.9

_EI_DEFAULT = float(np.mean(TABLE2_EI_N_M2))
#: `Cable` fields that must be positive, and those that may be zero (`Cable.validate`).
POSITIVE_FIELDS = ("span_m", "density_kg_m3", "youngs_modulus_pa", "area_m2", "diameter_m", "axial_stiffness_n",
                   "shear_stiffness_n", "torsional_stiffness_n_m2", *SUPPORT_MASS_FIELDS)
NON_NEGATIVE_FIELDS = ("bending_stiffness_n_m2", "gravity_m_s2", "axial_damping_n_s", "shear_damping_n_s",
                       "bending_damping_n_m2_s", "mass_damping_1_s", "torsional_damping_n_m2_s",
                       *SUPPORT_DAMPING_FIELDS)
#: Fields that must be positive and may be infinite (a rigid support).
POSITIVE_OR_INFINITE_FIELDS = SUPPORT_STIFFNESS_FIELDS


def require_float64() -> None:
    """Raise RuntimeError unless JAX computes in float64.

    Importing jaxcable switches ``jax_enable_x64`` on for the whole process (omega^2 spans 1e2 to 1e10
    rad^2/s^2; float32 would destroy the low modes).  Code in the same process that switches it off again
    gets this one-line error from every `Cable` and every entry point, instead of silent float32 results.
    """
    if not jax.config.jax_enable_x64:
        raise RuntimeError("jax_enable_x64 is off: jaxcable computes in float64 only (importing jaxcable turns it "
                           "on); call jax.config.update('jax_enable_x64', True) again")


def as_float64(x) -> jax.Array:
    """``x`` as a float64 array, after `require_float64`: the converter of every traced parameter field."""
    require_float64()
    return jnp.asarray(x, dtype=jnp.float64)


def as_float64_or_none(x):
    """`as_float64`, None left as None (a field left unset)."""
    return None if x is None else as_float64(x)



class Cable(eqx.Module):
    """A planar cable between two pinned supports at equal height.

    Constructing one validates it (`validate`): a NaN, infinite, negative or meaningless zero value is a
    one-line ValueError naming the field, raised before anything is computed.

    Every field is a float64 array (scalar for one cable, or with leading batch axes inside `vmap`), so
    changing a value never retraces a jitted function and `grad` sees every parameter.

    Attributes (SI units):
        span_m: distance between the supports before pre-tensioning, and the unstretched length [m].
        density_kg_m3: material density [kg/m^3]; mass per length is density * area.
        youngs_modulus_pa: Young's modulus E [Pa].
        area_m2: metallic cross-section A [m^2].
        diameter_m: outer diameter d used in J_G of Eq. 3 [m]; default sqrt(4 A / pi).
        bending_stiffness_n_m2: EI [N m^2]; default the mean of Table 2 (0.5153).
        axial_stiffness_n: effective EA [N]; default E * A.  Override for stranded cables / fittings.
        shear_stiffness_n: kappa G A [N]; default 0.9 * E / (2 * 1.3) * A (nu = 0.3, kappa = 0.9),
            computed from E and A of this cable.
        gravity_m_s2: gravitational acceleration acting in -y, in the plane of motion [m/s^2]; may be 0.
        axial_damping_n_s: damping per unit length of the axial dampers, c_axial = value / l [N s].
        shear_damping_n_s: likewise for the shear dampers [N s].
        bending_damping_n_m2_s: likewise for the bending dampers, c_bend = value / l [N m^2 s].
        mass_damping_1_s: mass-proportional (aerodynamic / external) damping alpha: a force -alpha m v on
            each segment's centre of mass [1/s]; it gives a damping ratio alpha / (2 omega).
        torsional_stiffness_n_m2: GJ [N m^2] of the torsion springs (3-D model only); default a solid
            round section of diameter d, G pi d^4 / 32 with G = E / (2 (1 + nu)), nu = 0.3.  A stranded
            cable's GJ is much lower: override it.
        torsional_damping_n_m2_s: likewise for the torsion dampers, c_twist = value / l [N m^2 s].
        left_support_x_stiffness_n_m, ... (`SUPPORT_FIELDS`): the elastic supports of
            `jaxcable.physics.supports`, at each end (left, right) a stiffness for x (along the span), y
            (up), z (across) [N/m] and rx, ry, rz (rotations about them) [N m/rad] (``inf``: rigid), and a
            parallel damper for each [N s/m, N m s/rad], and a point mass at each support node
            (``left_support_mass_kg``, ``right_support_mass_kg`` [kg]; its translations with a set spring
            must then have a finite one).  Their default None is a rigid, undamped, massless support and
            adds nothing to the traced program (the PyTree has no leaf there); a given value is traced.

    Damper constants scale like the springs they sit beside (a damper of "modulus" eta gives eta / l),
    so that the damping of the continuum limit does not depend on the segment count.
    """

    span_m: jax.Array = eqx.field(converter=as_float64, default=TABLE1["span_m"])
    density_kg_m3: jax.Array = eqx.field(converter=as_float64, default=TABLE1["density_kg_m3"])
    youngs_modulus_pa: jax.Array = eqx.field(converter=as_float64, default=TABLE1["youngs_modulus_pa"])
    area_m2: jax.Array = eqx.field(converter=as_float64, default=TABLE1["area_m2"])
    diameter_m: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    bending_stiffness_n_m2: jax.Array = eqx.field(converter=as_float64, default=_EI_DEFAULT)
    axial_stiffness_n: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    shear_stiffness_n: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    gravity_m_s2: jax.Array = eqx.field(converter=as_float64, default=9.81)
    axial_damping_n_s: jax.Array = eqx.field(converter=as_float64, default=0.0)
    shear_damping_n_s: jax.Array = eqx.field(converter=as_float64, default=0.0)
    bending_damping_n_m2_s: jax.Array = eqx.field(converter=as_float64, default=0.0)
    mass_damping_1_s: jax.Array = eqx.field(converter=as_float64, default=0.0)
    torsional_stiffness_n_m2: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    torsional_damping_n_m2_s: jax.Array = eqx.field(converter=as_float64, default=0.0)
    left_support_x_stiffness_n_m: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    left_support_y_stiffness_n_m: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    left_support_z_stiffness_n_m: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    left_support_rx_stiffness_n_m_rad: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    left_support_ry_stiffness_n_m_rad: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    left_support_rz_stiffness_n_m_rad: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    right_support_x_stiffness_n_m: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    right_support_y_stiffness_n_m: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    right_support_z_stiffness_n_m: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    right_support_rx_stiffness_n_m_rad: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    right_support_ry_stiffness_n_m_rad: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    right_support_rz_stiffness_n_m_rad: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    left_support_x_damping_n_s_m: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    left_support_y_damping_n_s_m: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    left_support_z_damping_n_s_m: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    left_support_rx_damping_n_m_s_rad: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    left_support_ry_damping_n_m_s_rad: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    left_support_rz_damping_n_m_s_rad: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    right_support_x_damping_n_s_m: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    right_support_y_damping_n_s_m: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    right_support_z_damping_n_s_m: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    right_support_rx_damping_n_m_s_rad: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    right_support_ry_damping_n_m_s_rad: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    right_support_rz_damping_n_m_s_rad: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    left_support_mass_kg: jax.Array = eqx.field(converter=as_float64_or_none, default=None)
    right_support_mass_kg: jax.Array = eqx.field(converter=as_float64_or_none, default=None)

    def __post_init__(self):
        # Defaults that depend on other fields are filled in here, so the PyTree always holds arrays.
        if self.diameter_m is None:
            object.__setattr__(self, "diameter_m", jnp.sqrt(4.0 * self.area_m2 / math.pi))
        if self.axial_stiffness_n is None:
            object.__setattr__(self, "axial_stiffness_n", self.youngs_modulus_pa * self.area_m2)
        shear_modulus = self.youngs_modulus_pa / (2.0 * (1.0 + DEFAULT_POISSON_RATIO))
        if self.shear_stiffness_n is None:
            object.__setattr__(
                self, "shear_stiffness_n", DEFAULT_SHEAR_COEFFICIENT * shear_modulus * self.area_m2
            )
        if self.torsional_stiffness_n_m2 is None:
            object.__setattr__(self, "torsional_stiffness_n_m2", shear_modulus * math.pi * self.diameter_m**4 / 32.0)

    def __check_init__(self):
        # Validated once, at construction and before anything is traced; fields that are tracers (a Cable
        # built inside jit / vmap / grad) skip the value checks, and failures there are per-element flags.
        self.validate()

    @property
    def mass_per_length_kg_m(self) -> jax.Array:
        """mu = density * area [kg/m]."""
        return self.density_kg_m3 * self.area_m2

    @property
    def damping_coefficients(self) -> jax.Array:
        """``(k,)``: every damping input (axial, shear, bending dampers, mass-proportional, then each set
        support damper); all zero means C = 0 exactly."""
        supports = [value for name in SUPPORT_DAMPING_FIELDS if (value := getattr(self, name)) is not None]
        return jnp.stack(
            [self.axial_damping_n_s, self.shear_damping_n_s, self.bending_damping_n_m2_s, self.mass_damping_1_s,
             *supports]
        )

    @property
    def weight_per_length_n_m(self) -> jax.Array:
        """w = mu * g [N/m]."""
        return self.mass_per_length_kg_m * self.gravity_m_s2

    def validate(self) -> Cable:
        """Raise ValueError naming the first bad field (NaN, infinite, negative, or zero where a zero is
        meaningless).  Skips fields that are tracers.  Returns self so calls can be chained.

        Construction already calls it; call it again on a Cable changed with ``eqx.tree_at``."""
        positive, non_negative, rigid = POSITIVE_FIELDS, NON_NEGATIVE_FIELDS, POSITIVE_OR_INFINITE_FIELDS
        for name in positive + non_negative + rigid:
            value = getattr(self, name)
            if value is None or isinstance(value, jax.core.Tracer):  # None: a support left rigid
                continue
            arr = np.asarray(value)
            if name in rigid:
                bad = np.isnan(arr) | (arr <= 0)
            else:
                bad = ~np.isfinite(arr) | ((arr <= 0) if name in positive else (arr < 0))
            if np.any(bad):
                shown = float(arr[bad].flat[0])
                need = ("a positive number of N/m or N m/rad (inf: rigid)" if name in rigid
                        else "a positive finite number" if name in positive else "a finite number >= 0")
                raise ValueError(f"{name}={shown!r} is invalid: it must be {need}")
        for end, mass in zip(ENDS, SUPPORT_MASS_FIELDS, strict=True):  # a moving node needs finite springs
            if getattr(self, mass) is None:
                continue
            for dof in ("x", "y", "z"):
                value = getattr(self, stiffness_name(end, dof))
                if value is not None and not isinstance(value, jax.core.Tracer) and np.any(np.isinf(value)):
                    raise ValueError(f"{stiffness_name(end, dof)}=inf is invalid with {mass} set: a support node "
                                     "with a mass needs a finite spring (None leaves that direction rigid)")
        return self


class SegmentConstants(eqx.Module):
    """Per-segment constants of the lumped model (all scalars, SI units) for a given segment count."""

    length_m: jax.Array  # l = L / n
    mass_kg: jax.Array  # m = mu l
    inertia_kg_m2: jax.Array  # J_G = m (3 d^2 / 4 + l^2) / 12   (Eq. 3)
    axial_n_m: jax.Array  # EA / l   (Eq. 1)
    shear_n_m: jax.Array  # kappa G A / l
    bending_n_m: jax.Array  # EI / l   (Eq. 2), per radian
    axial_damping_n_s_m: jax.Array
    shear_damping_n_s_m: jax.Array
    bending_damping_n_m_s: jax.Array


def segment_constants(cable: Cable, segment_count) -> SegmentConstants:
    """Derive the per-segment constants of Eqs. 1-3 for `segment_count` segments (int or int array)."""
    length = cable.span_m / jnp.asarray(segment_count, dtype=jnp.float64)
    mass = cable.mass_per_length_kg_m * length
    inertia = mass * (0.75 * cable.diameter_m**2 + length**2) / 12.0
    return SegmentConstants(
        length_m=length,
        mass_kg=mass,
        inertia_kg_m2=inertia,
        axial_n_m=cable.axial_stiffness_n / length,
        shear_n_m=cable.shear_stiffness_n / length,
        bending_n_m=cable.bending_stiffness_n_m2 / length,
        axial_damping_n_s_m=cable.axial_damping_n_s / length,
        shear_damping_n_s_m=cable.shear_damping_n_s / length,
        bending_damping_n_m_s=cable.bending_damping_n_m2_s / length,
    )
