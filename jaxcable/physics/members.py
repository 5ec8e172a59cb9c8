"""Members: chains of rigid segments along a straight reference line in 3-D, their sections data.

A `Member` runs from ``start_m`` to ``end_m`` (any orientation: a span is horizontal, a pole vertical) and
is cut into ``n`` rigid segments of equal length ``l = |end - start| / n``.  Its `Section` gives each
segment's properties, arrays ``(n,)``: a taper, a decayed zone or a splice is data, not code.  Between two
segments a joint carries the compliance of a half segment on each side (the springs of the two halves in
series: ``k = (2 / l) a b / (a + b)`` for the moduli ``a``, ``b`` of the two segments; ``a / l`` for a
uniform member, Eqs. 1-2 of the paper); a joint at a member's end (`jaxcable.physics.conditions`) carries the
half segment it holds, ``2 a / l``.  Each segment is a uniform cylinder: mass ``mu l``, rotary inertia
about its axis ``rho I_p l`` and about a transverse axis ``rho I l + m l^2 / 12`` (for a solid round
section, ``m d^2 / 8`` and J_G of Eq. 3).

The reference frame of a member (`Member.frame`): ``e1`` along the member, ``e2`` the upward direction
(+y) made normal to ``e1`` (for a vertical member, ``-x``), ``e3 = e1 x e2``.  For today's cable (along
+x) it is the inertial frame; for a pole (along +y) ``e1 = y``, ``e2 = -x``, ``e3 = z``.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .cable import Cable, as_float64, as_float64_or_none

__all__ = ["Section", "Member", "round_section", "cable_section", "STIFFNESS_MODULI", "DAMPING_MODULI"]

#: The six springs of a joint, in the joint frame: axial, shear (local y), shear (local z), twist,
#: bending about local y, bending about local z; the `Section` field of each spring's modulus, and of its
#: damper's.
STIFFNESS_MODULI = ("axial_stiffness_n", "shear_stiffness_n", "shear_stiffness_n", "torsional_stiffness_n_m2",
                    "bending_stiffness_n_m2", "bending_stiffness_n_m2")
DAMPING_MODULI = ("axial_damping_n_s", "shear_damping_n_s", "shear_damping_n_s", "torsional_damping_n_m2_s",
                  "bending_damping_n_m2_s", "bending_damping_n_m2_s")
_POSITIVE = ("mass_per_length_kg_m", "axial_stiffness_n", "shear_stiffness_n", "torsional_stiffness_n_m2",
             "axial_inertia_kg_m", "transverse_inertia_kg_m")
_NON_NEGATIVE = ("bending_stiffness_n_m2", "axial_damping_n_s", "shear_damping_n_s", "bending_damping_n_m2_s",
                 "torsional_damping_n_m2_s")


def _concrete(value) -> np.ndarray | None:
    return None if isinstance(value, jax.core.Tracer) else np.asarray(value)


class Section(eqx.Module):
    """Section properties per segment, each an array ``(n,)`` [SI] (a scalar is broadcast by the builders).

    Attributes:
        mass_per_length_kg_m: mu = rho A [kg/m].
        axial_stiffness_n: EA [N].
        shear_stiffness_n: kappa G A [N], both transverse directions.
        bending_stiffness_n_m2: EI [N m^2], both bending planes (round sections); may be 0 (a string).
        torsional_stiffness_n_m2: GJ [N m^2].
        axial_inertia_kg_m: rho I_p, the rotary inertia per length about the axis [kg m].
        transverse_inertia_kg_m: rho I, the section's rotary inertia per length about a transverse axis
            [kg m] (the segment's own ``m l^2 / 12`` is added by the member).
        axial_damping_n_s, shear_damping_n_s, bending_damping_n_m2_s, torsional_damping_n_m2_s: damper
            moduli beside each spring [N s, N s, N m^2 s, N m^2 s]: a joint's damper is the modulus over the
            length it stands for, like its spring, so the damping does not depend on ``n``.
    """

    mass_per_length_kg_m: jax.Array = eqx.field(converter=as_float64)
    axial_stiffness_n: jax.Array = eqx.field(converter=as_float64)
    shear_stiffness_n: jax.Array = eqx.field(converter=as_float64)
    bending_stiffness_n_m2: jax.Array = eqx.field(converter=as_float64)
    torsional_stiffness_n_m2: jax.Array = eqx.field(converter=as_float64)
    axial_inertia_kg_m: jax.Array = eqx.field(converter=as_float64)
    transverse_inertia_kg_m: jax.Array = eqx.field(converter=as_float64)
    axial_damping_n_s: jax.Array = eqx.field(converter=as_float64)
    shear_damping_n_s: jax.Array = eqx.field(converter=as_float64)
    bending_damping_n_m2_s: jax.Array = eqx.field(converter=as_float64)
    torsional_damping_n_m2_s: jax.Array = eqx.field(converter=as_float64)

    def __check_init__(self):
        shape = self.mass_per_length_kg_m.shape
        if len(shape) != 1 or shape[0] < 1:
            raise ValueError(f"mass_per_length_kg_m has shape {shape}: a Section holds one value per segment")
        for name in _POSITIVE + _NON_NEGATIVE:
            value = getattr(self, name)
            if value.shape != shape:
                raise ValueError(f"{name} has shape {value.shape}: every Section field must have shape {shape}")
            arr = _concrete(value)
            if arr is None:
                continue
            bad = ~np.isfinite(arr) | ((arr <= 0) if name in _POSITIVE else (arr < 0))
            if np.any(bad):
                need = "a positive finite number" if name in _POSITIVE else "a finite number >= 0"
                raise ValueError(f"{name}={float(arr[bad].flat[0])!r} is invalid: it must be {need}")

    @property
    def segment_count(self) -> int:
        return self.mass_per_length_kg_m.shape[0]

    def moduli(self, names: tuple[str, ...]) -> jax.Array:
        """``(n, 6)``: the moduli of the six joint springs (`STIFFNESS_MODULI`) or dampers (`DAMPING_MODULI`)."""
        return jnp.stack([getattr(self, name) for name in names], axis=1)


def round_section(
    diameter_m,
    segment_count: int,
    youngs_modulus_pa,
    shear_modulus_pa,
    density_kg_m3,
    *,
    bore_m=0.0,
    shear_coefficient=0.9,
    damping_n_s=(0.0, 0.0, 0.0, 0.0),
) -> Section:
    """The `Section` of a round member: outer diameter ``diameter_m`` (scalar or ``(n,)`` per segment [m]),
    an inner void of diameter ``bore_m`` (scalar or ``(n,)`` [m], 0: solid), modulus E, shear modulus G
    [Pa] and density [kg/m^3] (scalars or ``(n,)``).  ``A = pi (d^2 - b^2) / 4``, ``I = pi (d^4 - b^4) / 64``,
    ``J = 2 I``; shear stiffness ``kappa G A`` (``shear_coefficient`` kappa, 0.9 as for the cable; a solid
    circle's Timoshenko value is 6 (1 + nu) / (7 + 6 nu), 0.89 at nu = 0.3).  ``damping_n_s``: the axial,
    shear, bending and torsional damper moduli [N s, N s, N m^2 s, N m^2 s]."""
    n = int(segment_count)
    full = [jnp.broadcast_to(as_float64(v), (n,)) for v in (diameter_m, bore_m, youngs_modulus_pa, shear_modulus_pa,
                                                       density_kg_m3)]
    d, b, e, g, rho = full
    arr = _concrete(b), _concrete(d)
    if arr[0] is not None and arr[1] is not None and np.any((arr[0] < 0) | (arr[0] >= arr[1])):
        raise ValueError(f"bore_m={float(np.max(arr[0]))!r} is invalid: it must be >= 0 and below the diameter")
    area = math.pi * (d**2 - b**2) / 4.0
    inertia = math.pi * (d**4 - b**4) / 64.0
    axial, shear, bending, torsion = (jnp.broadcast_to(as_float64(v), (n,)) for v in damping_n_s)
    return Section(mass_per_length_kg_m=rho * area, axial_stiffness_n=e * area,
                   shear_stiffness_n=shear_coefficient * g * area, bending_stiffness_n_m2=e * inertia,
                   torsional_stiffness_n_m2=2.0 * g * inertia, axial_inertia_kg_m=2.0 * rho * inertia,
                   transverse_inertia_kg_m=rho * inertia, axial_damping_n_s=axial, shear_damping_n_s=shear,
                   bending_damping_n_m2_s=bending, torsional_damping_n_m2_s=torsion)


def cable_section(cable: Cable, segment_count: int) -> Section:
    """The uniform `Section` of a `Cable` cut into ``segment_count`` segments: its EA, kappa G A, EI, GJ and
    dampers, mass per length rho A, and the rotary inertias of a solid round section of its diameter
    (``mu d^2 / 8`` about the axis, ``mu d^2 / 16`` across: with ``m l^2 / 12``, J_G of Eq. 3)."""
    mu = cable.mass_per_length_kg_m
    values = (mu, cable.axial_stiffness_n, cable.shear_stiffness_n, cable.bending_stiffness_n_m2,
              cable.torsional_stiffness_n_m2, mu * cable.diameter_m**2 / 8.0, mu * cable.diameter_m**2 / 16.0,
              cable.axial_damping_n_s, cable.shear_damping_n_s, cable.bending_damping_n_m2_s,
              cable.torsional_damping_n_m2_s)
    return Section(*(jnp.broadcast_to(v, (int(segment_count),)) for v in values))


class Member(eqx.Module):
    """A chain of ``section.segment_count`` rigid segments from ``start_m (3,)`` to ``end_m (3,)`` [m]
    (x along the span, y up, z across), with its `Section` and its mass-proportional (air) damping
    ``mass_damping_1_s`` [1/s], a force ``-alpha m v`` on each segment's centre, and optionally an
    ``unstretched_length_m`` [m] other than ``|end - start|`` (a strung conductor: its segments are that
    length over n, its reference line still the chord, so the reference configuration is stretched).
    Its coordinates are, per
    segment, the centre's displacement from the reference line and the orientation relative to the
    member's reference frame (`jaxcable.physics.structure`)."""

    start_m: jax.Array = eqx.field(converter=as_float64)
    end_m: jax.Array = eqx.field(converter=as_float64)
    section: Section
    mass_damping_1_s: jax.Array = eqx.field(converter=as_float64, default=0.0)
    unstretched_length_m: jax.Array | None = eqx.field(converter=as_float64_or_none, default=None)

    def __check_init__(self):
        for name in ("start_m", "end_m"):
            value = getattr(self, name)
            if value.shape != (3,):
                raise ValueError(f"{name} has shape {value.shape}: a member's end is a point (x, y, z) [m]")
            arr = _concrete(value)
            if arr is not None and not np.all(np.isfinite(arr)):
                raise ValueError(f"{name}={arr.tolist()!r} is invalid: every coordinate must be finite")
        start, end, alpha = _concrete(self.start_m), _concrete(self.end_m), _concrete(self.mass_damping_1_s)
        if start is not None and end is not None and not np.linalg.norm(end - start) > 0:
            raise ValueError(f"end_m={end.tolist()!r} is invalid: a member must have a length (end_m != start_m)")
        if alpha is not None and (alpha.shape != () or not (np.isfinite(alpha) and alpha >= 0)):
            raise ValueError(f"mass_damping_1_s={alpha!r} is invalid: it must be a finite number >= 0")
        length = None if self.unstretched_length_m is None else _concrete(self.unstretched_length_m)
        if length is not None and (length.shape != () or not (np.isfinite(length) and length > 0)):
            raise ValueError(f"unstretched_length_m={length!r} is invalid: it must be a positive finite number")

    @property
    def segment_count(self) -> int:
        return self.section.segment_count

    @property
    def length_m(self) -> jax.Array:
        return jnp.linalg.norm(self.end_m - self.start_m)

    @property
    def segment_length_m(self) -> jax.Array:
        """The unstretched length of a segment [m]."""
        length = self.length_m if self.unstretched_length_m is None else self.unstretched_length_m
        return length / self.segment_count

    def frame(self) -> jax.Array:
        """``(3, 3)``: the reference frame's axes ``e1`` (along the member), ``e2``, ``e3`` as columns."""
        e1 = (self.end_m - self.start_m) / self.length_m
        up = jnp.array([0.0, 1.0, 0.0])
        normal = up - jnp.dot(up, e1) * e1
        size = jnp.linalg.norm(normal)
        vertical = size < 1e-9  # a vertical member: e2 = -x
        e2 = jnp.where(vertical, jnp.array([-1.0, 0.0, 0.0]), normal / jnp.where(vertical, 1.0, size))
        return jnp.stack([e1, e2, jnp.cross(e1, e2)], axis=1)

    def centres(self) -> jax.Array:
        """``(n, 3)``: the segments' centres on the reference line [m]."""
        s = (jnp.arange(self.segment_count) + 0.5) / self.segment_count
        return self.start_m + s[:, None] * (self.end_m - self.start_m)

    def masses(self) -> tuple[jax.Array, jax.Array]:
        """``(mass (n,) [kg], rotary inertia (n, 3) [kg m^2])``: each segment's mass and principal moments
        about its axis and its two transverse axes."""
        length = self.segment_length_m
        sec = self.section
        mass = sec.mass_per_length_kg_m * length
        transverse = sec.transverse_inertia_kg_m * length + mass * length**2 / 12.0
        return mass, jnp.stack([sec.axial_inertia_kg_m * length, transverse, transverse], axis=1)
