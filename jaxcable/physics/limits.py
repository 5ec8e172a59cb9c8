"""Plausibility bounds: finite inputs that no real cable, hammer or weight has are refused up front.

A value such as EA = 1e300 N is a valid float, and the solvers would take it: the equilibrium then
fails (the axial springs swamp the tension by 300 orders of magnitude) and the error blames the
tension.  These bounds turn such inputs into one line naming the field, the value and the bound,
before anything is computed.  They are deliberately loose, orders of magnitude beyond any cable:

* every stiffness, read as the modulus of the cable's own section (EA / A, kappa G A / A,
  EI / (pi d^4 / 64)), at most `MAX_MODULUS_PA` = 1e13 Pa: fifty times steel, ten times diamond;
* every damper, read as a viscosity of that section (c_axial / A, c_shear / A, c_bend / (pi d^4 / 64)),
  at most `MAX_VISCOSITY_PA_S` = 1e15 Pa s: a thousand times glass at its working point;
* a hammer's peak force or a released weight, at most `MAX_LOAD_STRAIN` = 1 % of EA: the static load
  that would strain the cable by 1 %, past the elastic limit of any steel wire, where the linear-elastic
  springs of the model no longer describe it.

They are checked where a user's numbers enter (the command line, study and cable files, `hammer`,
`release`); the physics functions themselves accept any finite value.
"""

from __future__ import annotations

import math

import jax
import numpy as np

from .cable import Cable

__all__ = ["MAX_MODULUS_PA", "MAX_VISCOSITY_PA_S", "MAX_LOAD_STRAIN", "MAX_TENSION_STRAIN", "check_plausible",
           "check_load", "check_tension_strain"]

MAX_MODULUS_PA = 1e13
MAX_VISCOSITY_PA_S = 1e15
MAX_LOAD_STRAIN = 0.01
#: A user's pre-tension, as a strain T / EA: 10 % is past the elastic limit of any cable material (steel
#: wire yields below 1 %); the solvers themselves take any reachable tension (the property tests go to
#: T / EA = 2.6), so this bounds what a user types (`check_tension_strain`), not the library.
MAX_TENSION_STRAIN = 0.1


def _value(x) -> float | None:
    if isinstance(x, jax.core.Tracer):
        return None
    arr = np.asarray(x)
    return float(arr.max()) if arr.size else None


def check_plausible(cable: Cable) -> Cable:
    """ValueError naming the first field beyond the bounds of the module docstring; returns ``cable``."""
    area = _value(cable.area_m2)
    diameter = _value(cable.diameter_m)
    if area is None or diameter is None:
        return cable
    second_moment = math.pi * diameter**4 / 64.0
    bounds = (("axial_stiffness_n", area, MAX_MODULUS_PA, "an axial modulus EA / A"),
              ("shear_stiffness_n", area, MAX_MODULUS_PA, "a shear modulus kappa G A / A"),
              ("bending_stiffness_n_m2", second_moment, MAX_MODULUS_PA, "a bending modulus EI / (pi d^4 / 64)"),
              ("axial_damping_n_s", area, MAX_VISCOSITY_PA_S, "an axial viscosity c / A"),
              ("shear_damping_n_s", area, MAX_VISCOSITY_PA_S, "a shear viscosity c / A"),
              ("bending_damping_n_m2_s", second_moment, MAX_VISCOSITY_PA_S, "a bending viscosity c / (pi d^4 / 64)"),
              ("torsional_stiffness_n_m2", 2 * second_moment, MAX_MODULUS_PA, "a shear modulus GJ / (pi d^4 / 32)"),
              ("torsional_damping_n_m2_s", 2 * second_moment, MAX_VISCOSITY_PA_S,
               "a torsion viscosity c / (pi d^4 / 32)"))
    for name, section, bound, what in bounds:
        value = _value(getattr(cable, name))
        if value is not None and value > bound * section:
            unit = "Pa" if bound == MAX_MODULUS_PA else "Pa s"
            raise ValueError(f"{name}={value!r} is invalid: on this cable's section (A = {area:.4g} m^2, d = "
                             f"{diameter:.4g} m) it is {what} of {value / section:.3g} {unit}, beyond any material "
                             f"(at most {bound * section:.4g}, {bound:g} {unit})")
    return cable


def check_load(name: str, value, force_n, cable: Cable) -> None:
    """ValueError naming ``name`` (shown with ``value``) when the static force ``force_n`` [N] it stands for
    exceeds `MAX_LOAD_STRAIN` of EA."""
    stiffness = _value(cable.axial_stiffness_n)
    if isinstance(force_n, jax.core.Tracer) or stiffness is None:
        return
    force = float(np.max(np.abs(np.asarray(force_n))))
    if force > MAX_LOAD_STRAIN * stiffness:
        raise ValueError(f"{name}={value!r} is invalid: its {force:.4g} N would strain the cable by "
                         f"{100 * force / stiffness:.3g} % (EA = {stiffness:.4g} N), past the elastic range the model "
                         f"describes (at most {MAX_LOAD_STRAIN * stiffness:.4g} N, {100 * MAX_LOAD_STRAIN:g} % of EA)")


def check_tension_strain(name: str, value, tension_n, cable: Cable) -> None:
    """ValueError naming ``name`` (shown with ``value``) when the cable tension ``tension_n`` [N] it stands
    for exceeds `MAX_TENSION_STRAIN` of EA (``--tension 1e300`` used to fail silently after 22 s)."""
    stiffness = _value(cable.axial_stiffness_n)
    if isinstance(tension_n, jax.core.Tracer) or stiffness is None:
        return
    tension = float(np.max(np.asarray(tension_n)))
    if tension > MAX_TENSION_STRAIN * stiffness:
        raise ValueError(f"{name}={value!r} is invalid: its cable tension {tension:.4g} N would stretch the cable "
                         f"by {100 * tension / stiffness:.3g} % (EA = {stiffness:.4g} N), past the elastic range the "
                         f"model describes (at most {MAX_TENSION_STRAIN * stiffness:.4g} N, "
                         f"{100 * MAX_TENSION_STRAIN:g} % of EA)")
