"""The conditions that hold and tie a structure's members: supports, connections, point springs and masses,
distributed (foundation) springs.  Each is a small `equinox.Module` of traced values and static indices,
validated at construction; their energy, dissipation and mass are written once in
`jaxcable.physics.structure`.

- `Support`: a member's end held by the ground through a joint like the chain's wall joint: the half
  segment's springs (``2 EA / l``, ...), translations held, rotations by the end condition
  (`jaxcable.physics.model.EndCondition`: pinned holds the twist, clamped every rotation).  Its anchor is the
  member's end moved by ``displacement_m``: the moved end of a tensioned cable; the derivative of the energy
  by it is the support's reaction.  An elastic support's node can carry a mass: its translations are then
  coordinates of the structure (the chain's support masses, `jaxcable.physics.supports`).
- `Connection`: a member's end joined to a material point of another member (the *host*), pinned or
  clamped, rigid or elastic (springs in series with the half segment, in the joint frame).  At the host's
  own end (``host_end``), the host's half end segment is in series too, so that two members joined end to
  end are one member.
- `PointSpring`: springs and dampers from the ground to a material point of a member, translations in the
  inertial frame [N/m], rotations about the member's reference axes [N m/rad] (a pole's butt on the soil,
  an elastic support).
- `PointMass`: a mass and rotary inertia carried at a material point (a crossarm, an insulator, a fitting).
- `Tensioning`: pre-tensioning as a condition: a support's anchor moved (the paper's moved end) or a
  member's unstretched length (fixed-span stringing) solved with the coordinates so that a load cell, a
  horizontal tension or a sag reads its target.
- `Foundation`: springs and dampers per length along a member, on each segment centre's displacement from
  the reference line, across it and along it [N/m^2] (soil along a pole's embedded length: constant with
  depth for clay, ``n_h z`` for sand -- data per segment).
"""

from __future__ import annotations

from typing import Literal

import equinox as eqx
import jax
import numpy as np

from .cable import as_float64, as_float64_or_none
from .model import EndCondition, check_end_condition

__all__ = ["Support", "Connection", "PointSpring", "PointMass", "Foundation", "Tensioning", "MemberEnd",
           "MEMBER_ENDS", "TENSIONING_TARGETS"]

MemberEnd = Literal["start", "end"]
#: What a `Tensioning` reads: the load cell, the horizontal tension, the sag (the fixed-span targets).
TENSIONING_TARGETS = ("tension_n", "horizontal_tension_n", "sag_m")
MEMBER_ENDS = ("start", "end")


def _check(name: str, value, shape: tuple[int, ...] | None, *, positive=False, infinite=False):
    """One-line ValueError unless ``value`` has ``shape`` and is >= 0 (> 0 if ``positive``), finite unless
    ``infinite``; tracers pass (they are checked per element where they are computed)."""
    if shape is not None and value.shape != shape:
        raise ValueError(f"{name} has shape {value.shape}: it must have shape {shape}")
    if isinstance(value, jax.core.Tracer):
        return
    arr = np.asarray(value)
    bad = np.isnan(arr) | ((arr <= 0) if positive else (arr < 0))
    if not infinite:
        bad |= np.isinf(arr)
    if np.any(bad):
        need = "a positive" if positive else "a"
        raise ValueError(f"{name}={float(arr[bad].flat[0])!r} is invalid: it must be {need} "
                         f"{'number (inf: rigid)' if infinite else 'finite number'}{'' if positive else ' >= 0'}")


def _check_index(name: str, value: int):
    if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < 0:
        raise ValueError(f"{name}={value!r} is invalid: it must be a member's index, an integer >= 0")


def _check_end(name: str, value: str):
    if value not in MEMBER_ENDS:
        raise ValueError(f"{name}={value!r} is invalid: use 'start' or 'end'")


class Support(eqx.Module):
    """The ``end`` (``"start"`` or ``"end"``) of member ``member`` held by the ground with ``condition``;
    its anchor displaced by ``displacement_m (3,)`` [m] from the member's end (default 0).

    Elastic (optional): ``stiffness (6,)`` springs between the anchor and a massless support node, in the
    inertial frame (x, y, z [N/m]; about x, y, z [N m/rad]; ``inf``: rigid), in series with the end joint and
    condensed exactly (`jaxcable.physics.supports.series_deflection`), with parallel dampers ``damping
    (6,)`` [N s/m, N m s/rad] on the node's motion; None (the default) traces nothing.  A rotational spring
    carries what the end joint carries: the twist, and the bendings at a clamped end.

    ``mass_kg`` [kg] (optional, with finite translational springs: `Structure` checks those it moves): the
    node is a point mass, its x, y, z
    translation from the anchor coordinates of the structure (its rotations stay condensed: no rotary
    inertia).  Its weight is the springs' preload, as in the chain: the anchor is where the node sits
    under its own weight."""

    member: int = eqx.field(static=True)
    end: MemberEnd = eqx.field(static=True)
    condition: EndCondition = eqx.field(static=True, default="pinned")
    displacement_m: jax.Array = eqx.field(converter=as_float64, default=(0.0, 0.0, 0.0))
    stiffness: jax.Array | None = eqx.field(converter=as_float64_or_none, default=None)
    damping: jax.Array | None = eqx.field(converter=as_float64_or_none, default=None)
    mass_kg: jax.Array | None = eqx.field(converter=as_float64_or_none, default=None)

    def __check_init__(self):
        _check_index("member", self.member)
        _check_end("end", self.end)
        check_end_condition(self.condition)
        if self.displacement_m.shape != (3,):
            raise ValueError(f"displacement_m has shape {self.displacement_m.shape}: it must have shape (3,)")
        if self.stiffness is not None:
            _check("stiffness", self.stiffness, (6,), positive=True, infinite=True)
        if self.damping is not None:
            if self.stiffness is None:
                raise ValueError("damping is invalid without stiffness: a support's dampers act on its node, "
                                 "which springs hold")
            _check("damping", self.damping, (6,))
        if self.mass_kg is not None:
            if self.stiffness is None:
                raise ValueError("mass_kg is invalid without stiffness: a support's mass sits on its node, which "
                                 "springs hold")
            _check("mass_kg", self.mass_kg, (), positive=True)


class Connection(eqx.Module):
    """The ``end`` of member ``member`` joined to member ``host``: at the host's own end ``host_end``
    (``"start"`` / ``"end"``), or else at the host's material point ``host_arclength_m`` [m] from its
    start; ``condition`` ``"pinned"`` (the twist held, the bendings free) or ``"clamped"``; ``stiffness``
    (6,) optional springs in series with the joint's (axial, shear, shear [N/m], twist, bending, bending
    [N m/rad], joint frame; ``inf``: rigid, the default)."""

    member: int = eqx.field(static=True)
    end: MemberEnd = eqx.field(static=True)
    host: int = eqx.field(static=True)
    host_end: MemberEnd | None = eqx.field(static=True, default=None)
    host_arclength_m: jax.Array = eqx.field(converter=as_float64, default=0.0)
    condition: Literal["pinned", "clamped"] = eqx.field(static=True, default="clamped")
    stiffness: jax.Array = eqx.field(converter=as_float64, default=(np.inf,) * 6)

    def __check_init__(self):
        _check_index("member", self.member)
        _check_index("host", self.host)
        if self.host == self.member:
            raise ValueError(f"host={self.host!r} is invalid: a member cannot be connected to itself")
        _check_end("end", self.end)
        if self.host_end is not None:
            _check_end("host_end", self.host_end)
        if self.condition not in ("pinned", "clamped"):
            raise ValueError(f"condition={self.condition!r} is invalid: use 'pinned' or 'clamped'")
        _check("host_arclength_m", self.host_arclength_m, ())
        _check("stiffness", self.stiffness, (6,), positive=True, infinite=True)


class PointSpring(eqx.Module):
    """Springs from the ground to the material point ``arclength_m`` [m] of member ``member``:
    ``stiffness (6,)`` translations x, y, z [N/m] (inertial frame) and rotations about the member's
    reference axes e1, e2, e3 [N m/rad]; ``damping (6,)`` the parallel dampers [N s/m, N m s/rad]."""

    member: int = eqx.field(static=True)
    arclength_m: jax.Array = eqx.field(converter=as_float64)
    stiffness: jax.Array = eqx.field(converter=as_float64, default=(0.0,) * 6)
    damping: jax.Array = eqx.field(converter=as_float64, default=(0.0,) * 6)

    def __check_init__(self):
        _check_index("member", self.member)
        _check("arclength_m", self.arclength_m, ())
        _check("stiffness", self.stiffness, (6,))
        _check("damping", self.damping, (6,))


class PointMass(eqx.Module):
    """A mass ``mass_kg`` [kg] at the material point ``arclength_m`` [m] of member ``member``, with rotary
    inertia ``inertia_kg_m2 (3,)`` [kg m^2] about the carrying segment's axis and its two transverse axes."""

    member: int = eqx.field(static=True)
    arclength_m: jax.Array = eqx.field(converter=as_float64)
    mass_kg: jax.Array = eqx.field(converter=as_float64)
    inertia_kg_m2: jax.Array = eqx.field(converter=as_float64, default=(0.0, 0.0, 0.0))

    def __check_init__(self):
        _check_index("member", self.member)
        _check("arclength_m", self.arclength_m, ())
        _check("mass_kg", self.mass_kg, (), positive=True)
        _check("inertia_kg_m2", self.inertia_kg_m2, (3,))


class Foundation(eqx.Module):
    """Springs and dampers per length on member ``member``'s segments (each ``(n,)`` or a scalar):
    across the member ``lateral_n_m2`` [N/m^2] and along it ``axial_n_m2``, on each segment centre's
    displacement from the reference line (a segment of length l gets ``k l``); dampers
    ``lateral_damping_n_s_m2``, ``axial_damping_n_s_m2`` [N s/m^2]."""

    member: int = eqx.field(static=True)
    lateral_n_m2: jax.Array = eqx.field(converter=as_float64)
    axial_n_m2: jax.Array = eqx.field(converter=as_float64, default=0.0)
    lateral_damping_n_s_m2: jax.Array = eqx.field(converter=as_float64, default=0.0)
    axial_damping_n_s_m2: jax.Array = eqx.field(converter=as_float64, default=0.0)

    def __check_init__(self):
        _check_index("member", self.member)
        for name in ("lateral_n_m2", "axial_n_m2", "lateral_damping_n_s_m2", "axial_damping_n_s_m2"):
            value = getattr(self, name)
            if value.ndim > 1:
                raise ValueError(f"{name} has shape {value.shape}: it must be a scalar or one value per segment")
            _check(name, value, None)


class Tensioning(eqx.Module):
    """Pre-tensioning as a condition: one unknown, the *handle*, solved with the coordinates so that the
    *target* reads ``value``.

    Handle (exactly one): ``moved`` -- support ``moved``'s anchor travels along ``direction (3,)`` (a unit
    vector, default +x: the paper's moved end); or ``strung`` -- member ``strung``'s unstretched length
    (its supports stay where they are: fixed-span stringing).
    Target (static): ``"tension_n"``, the axial force in support ``cell``'s joint (an in-line load cell)
    [N]; ``"horizontal_tension_n"``, the horizontal component of the pull on support ``cell`` [N]; or
    ``"sag_m"``, the depth of member ``cell``'s centreline below its chord at the chord's midpoint [m]
    (`jaxcable.physics.structure.sag`)."""

    value: jax.Array = eqx.field(converter=as_float64)
    target: Literal["tension_n", "horizontal_tension_n", "sag_m"] = eqx.field(static=True, default="tension_n")
    cell: int = eqx.field(static=True, default=0)
    moved: int | None = eqx.field(static=True, default=None)
    strung: int | None = eqx.field(static=True, default=None)
    direction: jax.Array = eqx.field(converter=as_float64, default=(1.0, 0.0, 0.0))

    def __check_init__(self):
        if self.target not in TENSIONING_TARGETS:
            raise ValueError(f"target={self.target!r} is invalid: use one of {', '.join(TENSIONING_TARGETS)}")
        if (self.moved is None) == (self.strung is None):
            raise ValueError(f"moved={self.moved!r}, strung={self.strung!r} is invalid: give exactly one handle "
                             "(a support to move or a member to string)")
        for name in ("cell", "moved", "strung"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int | np.integer) or isinstance(value, bool)
                                      or value < 0):
                raise ValueError(f"{name}={value!r} is invalid: it must be an index, an integer >= 0")
        _check("value", self.value, (), positive=True)
        if self.direction.shape != (3,):
            raise ValueError(f"direction has shape {self.direction.shape}: it must have shape (3,)")
        if not isinstance(self.direction, jax.core.Tracer):
            size = float(np.linalg.norm(np.asarray(self.direction)))
            if not np.isfinite(size) or abs(size - 1.0) > 1e-9:
                raise ValueError(f"direction={np.asarray(self.direction).tolist()!r} is invalid: it must be a "
                                 "unit vector")
