"""A steady wind across the line: the cable swings out of the vertical plane (blowout).

A uniform load ``q`` [N/m] across the span (+z) acts beside the weight ``w = mu g`` [N/m] (-y).  The chain is
axisymmetric about its chord: the anchors lie on the x axis, the joints have equal springs and dampers
about both transverse axes, and the segments' mass and inertia are those of round cylinders.  A rotation
about the chord therefore maps equilibria and modes onto equilibria and modes, and the uniform resultant
load ``sqrt(w^2 + q^2)`` is the weight turned by the blowout angle ``psi = atan2(q, w)``.  So the 3-D
equilibrium under the wind is the planar equilibrium under gravity ``g_eff = sqrt(g^2 + (q / mu)^2)``,
turned about the chord by ``psi`` (downwind, +z); its in-plane modes (in the swung plane) are the planar
model's at ``g_eff`` and its out-of-plane and torsional modes are the 3-D chain's at ``g_eff``: exact, not
a small-angle approximation (tested against the full 3-D energy and a consistent 3-D mass matrix at the
swung state).  Every modal entry therefore takes a wind as the cable `swung_cable` returns; `swung_state`
gives the 3-D coordinates of the swung equilibrium.

The symmetry needs axisymmetric supports: rigid, or elastic with equal y and z springs and dampers and
equal ry and rz ones (`swung_cable` refuses others).  The wind's own aerodynamic damping and the
turbulence are not modelled: this is the mean (static) wind.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .cable import Cable
from .spatial import orientation_angles
from .supports import ENDS, damping_name, stiffness_name

__all__ = ["swung_cable", "blowout_angle_rad", "swung_state", "check_wind"]

#: The pairs of support fields that the swing's symmetry needs equal: y with z, ry with rz.
_AXISYMMETRIC_PAIRS = tuple((name(end, a), name(end, b)) for end in ENDS for a, b in (("y", "z"), ("ry", "rz"))
                            for name in (stiffness_name, damping_name))


def check_wind(cable: Cable, wind_load_n_m) -> None:
    """One-line ValueError (before tracing) for a wind load that is not a finite number >= 0 [N/m], or
    supports that are not axisymmetric about the chord (the swing's symmetry needs them: see the module);
    without wind (every value 0) the supports are not restricted."""
    value = np.asarray(wind_load_n_m, dtype=float)
    if np.any(~np.isfinite(value) | (value < 0)):
        raise ValueError(f"wind_load_n_m={float(value[~np.isfinite(value) | (value < 0)].flat[0])!r} is invalid: it "
                         "must be a finite number >= 0 [N/m]")
    if not np.any(value > 0):
        return
    for a, b in _AXISYMMETRIC_PAIRS:
        va, vb = getattr(cable, a), getattr(cable, b)
        if va is None and vb is None:
            continue
        if (va is None) != (vb is None) or not np.array_equal(np.asarray(va), np.asarray(vb)):
            raise ValueError(f"{b}={None if vb is None else float(np.asarray(vb).flat[0])!r} is invalid with a wind: "
                             f"a swung cable needs axisymmetric supports, {b} equal to {a}")


def blowout_angle_rad(cable: Cable, wind_load_n_m) -> jax.Array:
    """The blowout angle psi [rad] of the swung plane from the vertical: ``atan2(q, mu g)``."""
    return jnp.arctan2(jnp.asarray(wind_load_n_m, dtype=jnp.float64), cable.weight_per_length_n_m)


def swung_cable(cable: Cable, wind_load_n_m) -> Cable:
    """``cable`` with the gravity ``g_eff = sqrt(g^2 + (q / mu)^2)`` [m/s^2] of the weight and a wind of
    ``wind_load_n_m`` q [N/m] across the span: its planar equilibrium and modes are the swung cable's, in the
    swung plane (module docstring).  Traced in both arguments (vmap over winds); configuration checks
    are `check_wind`'s."""
    q = jnp.asarray(wind_load_n_m, dtype=jnp.float64)
    gravity = jnp.sqrt(cable.gravity_m_s2**2 + (q / cable.mass_per_length_kg_m) ** 2)
    return eqx.tree_at(lambda c: c.gravity_m_s2, cable, gravity)


def swung_state(q_planar, angle_rad) -> jax.Array:
    """The 3-D chain's coordinates ``(size, 6)`` (x, y, theta, z, phi_x, phi_y; `chains.SpatialChain`) of a
    planar state ``q_planar (size, 3)`` turned about the chord by ``angle_rad`` psi, downwind (+z).

    Positions: ``(x, y cos psi, -y sin psi)``.  Each segment turns about the swung plane's normal
    ``n = (0, sin psi, cos psi)`` by its planar angle theta (no twist): the quaternion
    ``(cos(theta / 2), sin(theta / 2) n)``, in the 3-D chain's angles (`spatial.orientation_angles`)."""
    cos, sin = jnp.cos(angle_rad), jnp.sin(angle_rad)
    x, y, theta = q_planar[:, 0], q_planar[:, 1], q_planar[:, 2]
    ct, st = jnp.cos(0.5 * theta), jnp.sin(0.5 * theta)
    turned, phi_x, phi_y = orientation_angles(ct, jnp.zeros_like(ct), st * sin, st * cos)
    return jnp.stack([x, cos * y, turned, -sin * y, phi_x, phi_y], axis=1)
