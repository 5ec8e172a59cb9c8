"""Out-of-plane and torsional modes of the 3-D chain about a planar equilibrium.

Nothing loads a cable out of its plane at a planar equilibrium, so the reflection z -> -z is a symmetry:
the 3-D tangent stiffness, damping and mass split into the in-plane block -- exactly the planar model's
(`modal`), tested to round-off -- and an out-of-plane block in the coordinates (z, twist phi_x, bending
phi_y) of each segment (`jaxcable.physics.spatial`).  This module builds the out-of-plane block by
autodiff of the 3-D energy and dissipation (Hessian-vector products at the planar state; the block is block
tridiagonal, 3 x 3 blocks, like the planar one), solves its undamped eigenproblem -- densely up to
`DENSE_MAX_SEGMENTS`, beyond in O(n) with the planar model's shift-invert subspace iteration
(`modal.lowest_modes`) -- and sorts its modes into families by where
their kinetic energy lies: *out-of-plane* transverse (z), *torsional* (the twist) and the kHz out-of-plane
*shear* modes.  The transverse modes are the lowest of the block; the torsional ones lie far above them
for a solid section (~390 Hz against ~5 Hz for the paper cable: dozens of transverse modes between), so
each is found on its own by Rayleigh-quotient iteration from the torsional wave equation's shape, vmapped
over the modes; a stranded cable's low GJ brings them among the transverse ones, which the iteration
handles alike (tested against the dense spectrum).
Damping ratios are the modal projections ``phi^T C phi / (2 omega phi^T M phi)`` (first order in the
damping: exact for mass-proportional damping, and within ~zeta^2 otherwise), ``phi^T C phi`` taken as twice
the 3-D dissipation at the rates ``phi`` of each mode reported, so C itself is assembled only where a
caller asks for it (`out_of_plane_linearisation`).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..physics.cable import Cable
from ..physics.model import Discretisation
from ..physics.spatial import embed_planar, out_of_plane_mass, spatial_dissipation, spatial_energy
from ..physics.supports import support_masses
from .blocks import block_matvec, factor_block_tridiagonal, probe_block_tridiagonal, solve_factored
from .modal import ANTISYMMETRIC, SYMMETRIC, Linearisation, lowest_modes, undamped_modes
from .statics import Equilibrium
from .support_modes import dense_pairs, out_of_plane_node_linearisation

__all__ = ["SpatialModes", "out_of_plane_linearisation", "out_of_plane_modes", "TORSIONAL",
           "OUT_OF_PLANE_SHEAR", "SPATIAL_KIND_NAMES", "DENSE_MAX_SEGMENTS", "METHODS", "check_method",
           "check_torsion_count"]

#: Family codes beyond the planar `modal.SYMMETRIC` / `ANTISYMMETRIC` (which label out-of-plane
#: transverse modes by their symmetry about midspan).
TORSIONAL, OUT_OF_PLANE_SHEAR, _INERT = 5, 6, 7
SPATIAL_KIND_NAMES = {SYMMETRIC: "out_of_plane_symmetric", ANTISYMMETRIC: "out_of_plane_antisymmetric",
                      TORSIONAL: "torsional", OUT_OF_PLANE_SHEAR: "out_of_plane_shear"}


class SpatialModes(eqx.Module):
    """Modes of one family of the out-of-plane block, lowest first (``count`` of them).

    Attributes:
        frequency_hz: ``(count,)`` undamped natural frequencies [Hz]; NaN where the block has fewer.
        damping_ratio: ``(count,)`` modal damping ratios (first-order projection).
        kind: ``(count,)`` family codes (`SPATIAL_KIND_NAMES`).
        shape: ``(count, size, 3)`` mass-normalised shapes in (z [m], twist [rad], bending [rad]).
        valid: ``(count,)`` True where the mode exists.
    """

    frequency_hz: jax.Array
    damping_ratio: jax.Array
    kind: jax.Array
    shape: jax.Array
    valid: jax.Array


def _out_of_plane_coordinates(eq: Equilibrium):
    """``(state, rates)``: the 3-D state at the planar equilibrium ``eq`` displaced by, and the 3-D rates
    of, out-of-plane coordinates ``(size, 3)`` (z [m], phi_x [rad], phi_y [rad])."""
    position, theta, _ = embed_planar(eq.coordinates)

    def state(u):
        return position.at[:, 2].set(u[:, 0]), theta, u[:, 1:]

    def rates(u_dot):
        return jnp.zeros_like(position).at[:, 2].set(u_dot[:, 0]), jnp.zeros_like(theta), u_dot[:, 1:]

    return state, rates


def out_of_plane_linearisation(cable: Cable, eq: Equilibrium, disc: Discretisation) -> Linearisation:
    """The out-of-plane block at the planar equilibrium ``eq`` as a `modal.Linearisation` in the
    coordinates (z [m], phi_x [rad], phi_y [rad]) of each segment: the mass diagonal ``(3 size,)`` and the
    block-tridiagonal stiffness and damping, each from 9 Hessian-vector products of the 3-D energy and
    dissipation (``.stiffness`` / ``.damping`` assemble the dense ``(3 size, 3 size)`` matrices)."""
    state, rates = _out_of_plane_coordinates(eq)
    zero = jnp.zeros((disc.size, 3))
    # the Hessian's reads component by component: 2-3x faster (`spatial.spatial_deflections`)
    force = jax.grad(lambda u: spatial_energy(state(u), eq.stretch_m, cable, disc, stacked=False))
    damping_force = jax.grad(lambda v: spatial_dissipation(state(zero), rates(v), eq.stretch_m, cable, disc))
    return Linearisation(out_of_plane_mass(cable, disc).reshape(-1),
                         probe_block_tridiagonal(lambda v: jax.jvp(force, (zero,), (v,))[1], disc.size),
                         probe_block_tridiagonal(damping_force, disc.size))


def _damping_form(cable: Cable, eq: Equilibrium, disc: Discretisation):
    """``shapes (3 size, k) -> (k,)``: ``phi^T C phi`` of each column of the out-of-plane block, as twice
    the 3-D dissipation at the rates ``phi`` (it is quadratic in them): forward mode through the joint
    kinematics, without probing C: what the modal damping ratios need, for the picked modes only, at
    half the cost of C's 9 probes (benchmarks/DECISIONS.md#out-of-plane-solvers)."""
    state, rates = _out_of_plane_coordinates(eq)
    rest = state(jnp.zeros((disc.size, 3)))

    def form(shape):
        return 2.0 * spatial_dissipation(rest, rates(shape.reshape(disc.size, 3)), eq.stretch_m, cable, disc)

    return lambda shapes: jax.vmap(form, in_axes=1)(shapes)


def _family(shape, mass, disc: Discretisation):
    """Family code of a mass-normalised shape ``(size, 3)``."""
    energy = mass * shape**2
    real = jnp.arange(disc.size) < disc.segment_count
    shares = jnp.sum(jnp.where(real[:, None], energy, 0.0), axis=0)
    z = shape[:, 0]
    mirror = jnp.clip(disc.segment_count - 1 - jnp.arange(disc.size), 0, disc.size - 1)
    symmetric = jnp.sum(jnp.where(real, z * z[mirror], 0.0)) >= 0
    transverse = jnp.where(symmetric, SYMMETRIC, ANTISYMMETRIC)
    kind = jnp.where(shares[0] > 0.5, transverse, jnp.where(shares[1] > 0.5, TORSIONAL, OUT_OF_PLANE_SHEAR))
    return jnp.where(jnp.sum(shares) < 0.5, _INERT, kind)


def _modal_data(mass, omega2, shapes, converged, disc: Discretisation, node_share=None):
    """Frequencies [Hz], shapes ``(k, size, 3)`` and family codes of pairs ``omega^2 (k,)``, shapes
    ``(N, k)`` (the segments' ``3 size`` coordinates first, then any support nodes'), with the segments'
    mass ``(size, 3)``; a pair is usable where it converged, omega^2 > 0 and, with support masses, less
    than half its kinetic energy ``node_share`` is the nodes'."""
    size = disc.size
    omega = jnp.sqrt(jnp.maximum(omega2, 0.0))
    per_mode = shapes[:3 * size].T.reshape(-1, size, 3)
    kinds = jax.vmap(lambda s: _family(s, mass, disc))(jax.lax.stop_gradient(per_mode))
    usable = converged & (omega2 > 0)
    if node_share is not None:
        usable = usable & (node_share <= 0.5)
    return omega / (2.0 * jnp.pi), kinds, per_mode, usable


def _pick(frequency, kinds, per_mode, shapes, wanted, count, damping_form):
    """The ``count`` lowest ``wanted`` pairs as `SpatialModes`, their damping ratios the first-order
    projections ``phi^T C phi / (2 omega)`` of the mass-normalised shapes (``damping_form``: shapes
    ``(N, k)`` -> ``phi^T C phi (k,)``), taken for the picked pairs only."""
    order = jnp.argsort(jnp.where(wanted, jax.lax.stop_gradient(frequency), jnp.inf))[:count]
    valid = wanted[order]
    nan = jnp.where(valid, 1.0, jnp.nan)
    omega = 2.0 * jnp.pi * frequency[order]
    zeta = damping_form(shapes[:, order]) / (2.0 * jnp.where(omega > 0, omega, 1.0))
    return SpatialModes(frequency[order] * nan, zeta * nan, kinds[order], per_mode[order], valid)


_RQI_STEPS = 12  # Rayleigh-quotient iterations at most (from the wave equation's shape: ~3 needed)
_RQI_STOP_RTOL = 1e-8  # stop at this relative residual (or 100 times its round-off floor)
_RQI_VALID_RTOL = 1e-6  # a pair counts as converged below this (or 1e4 times the floor)


def _torsional_pair(lin: Linearisation, disc: Discretisation, k):
    """The ``k``-th torsional pair by Rayleigh-quotient iteration from the wave equation's twist shape
    sin(k pi (i + 1/2) / n): ``(omega^2, shape (3 size,), converged)``.  Each step solves
    (K - rho M) w = M v by the block LU (O(n)), rho the current quotient; it converges cubically to the
    pair the start is made of, so a twist shape lands on its torsional mode even where transverse modes lie
    close by (they share almost none of its kinetic energy).  omega^2 is the Rayleigh quotient of the
    converged (gradient-stopped) shape with the differentiable K: exact first derivatives."""
    size = disc.size
    mass = jax.lax.stop_gradient(lin.mass).reshape(size, 3)
    lower, diag, upper = k_blocks = jax.lax.stop_gradient(lin.stiffness_blocks)
    i = jnp.arange(size)
    twist = jnp.where(i < disc.segment_count, jnp.sin(k * jnp.pi * (i + 0.5) / disc.segment_count), 0.0)
    start = jnp.zeros((size, 3)).at[:, 1].set(twist)
    start = start / jnp.sqrt(jnp.sum(mass * start**2))
    floor = jnp.finfo(jnp.float64).eps * jnp.max(jnp.diagonal(diag, axis1=-2, axis2=-1) / mass)

    def quotient(v):
        """``(rho, relative residual, relative round-off floor)`` of an M-normalised ``v``."""
        kv = block_matvec(k_blocks, v)
        rho = jnp.sum(v * kv)
        scale = jnp.maximum(jnp.abs(rho), 1e-300)
        return rho, jnp.sqrt(jnp.sum((kv - rho * mass * v) ** 2 / mass)) / scale, floor / scale

    def cond(carry):
        _, (_, residual, relative_floor), it = carry
        return (residual > jnp.maximum(_RQI_STOP_RTOL, 100.0 * relative_floor)) & (it < _RQI_STEPS)

    def body(carry):
        v, (rho, _, _), it = carry
        factors = factor_block_tridiagonal((lower, diag - rho * jax.vmap(jnp.diag)(mass), upper))
        w = solve_factored(factors, mass * v)
        w = w / jnp.sqrt(jnp.sum(mass * w**2))
        v = jnp.where(jnp.all(jnp.isfinite(w)), w, v)
        return v, quotient(v), it + 1

    v, (_, residual, relative_floor), _ = jax.lax.while_loop(cond, body, (start, quotient(start), 0))
    converged = residual <= jnp.maximum(_RQI_VALID_RTOL, 1e4 * relative_floor)
    v = jax.lax.stop_gradient(v)
    rayleigh = jnp.sum(v * block_matvec(lin.stiffness_blocks, v)) / jnp.sum(lin.mass.reshape(size, 3) * v**2)
    return rayleigh, v.reshape(-1), converged


#: The out-of-plane eigensolvers of `out_of_plane_modes`.
METHODS = ("auto", "dense", "subspace")
#: Up to this segment count `out_of_plane_modes` diagonalises the block densely (``eigh`` of 3 n
#: coordinates), which is faster there than the O(n) searches' sequential block solves
#: (benchmarks/DECISIONS.md#out-of-plane-solvers).
DENSE_MAX_SEGMENTS = 50


def check_method(method) -> None:
    """Raise ValueError (before tracing) unless ``method`` is one of `METHODS`."""
    if method not in METHODS:
        raise ValueError(f"method={method!r} is invalid: use one of {', '.join(map(repr, METHODS))}")


def check_torsion_count(torsion_count) -> None:
    """Raise ValueError (before tracing) unless ``torsion_count`` is an integer >= 0."""
    if int(torsion_count) != torsion_count or torsion_count < 0:
        raise ValueError(f"torsion_count={torsion_count!r} is invalid: it must be an integer >= 0")


def out_of_plane_modes(cable: Cable, eq: Equilibrium, disc: Discretisation, count: int, torsion_count: int = 0,
                       method: str = "auto"):
    """The ``count`` lowest out-of-plane transverse modes and the ``torsion_count`` lowest torsional modes
    at the planar equilibrium ``eq`` (unbatched, un-jitted): ``(transverse, torsional)`` `SpatialModes`.
    A mode the searches did not find (too few among the converged pairs) is NaN with ``valid`` False.

    ``method`` (one of `METHODS`): ``"dense"`` diagonalises the whole block (``eigh``, O(n^3)) and takes
    both families from it; ``"subspace"`` runs the O(n) searches (the transverse modes by `lowest_modes`,
    each torsional one by Rayleigh-quotient iteration); ``"auto"`` (default) takes the dense one up to
    `DENSE_MAX_SEGMENTS` padded segments.  Both give the same modes to ~1e-10 (tests/test_spatial.py)."""
    check_method(method)
    mass = out_of_plane_mass(cable, disc)
    if support_masses(cable):  # the nodes' z are coordinates: the dense system of `support_modes`
        node_lin = out_of_plane_node_linearisation(cable, eq, disc)
        omega2, shapes, node_share = dense_pairs(node_lin, 3 * disc.size)
        data = _modal_data(mass, omega2, shapes, jnp.ones(omega2.shape, dtype=bool), disc, node_share)
        damping_form = lambda x: jnp.sum(x * (node_lin.damping @ x), axis=0)  # noqa: E731
        dense = True
    else:
        lin = out_of_plane_linearisation(cable, eq, disc)
        damping_form = _damping_form(cable, eq, disc)  # C's probes are then dead code, removed by XLA
        dense = method == "dense" or (method == "auto" and disc.size <= DENSE_MAX_SEGMENTS)
        if dense:
            omega2, shapes = undamped_modes(lin)
            converged = jnp.ones(omega2.shape, dtype=bool)
        else:
            omega2, shapes, converged = lowest_modes(lin, disc, count, sign_coordinate=0)
        data = _modal_data(mass, omega2, shapes, converged, disc)
    frequency, kinds, per_mode, usable = data
    transverse = _pick(frequency, kinds, per_mode, shapes, usable & (kinds <= ANTISYMMETRIC), count, damping_form)
    if not dense and torsion_count > 0:  # the subspace holds the lowest pairs only: search each torsional one
        omega2, shapes, converged = jax.vmap(lambda k: _torsional_pair(lin, disc, k))(jnp.arange(1, torsion_count + 1))
        shapes = shapes.T
        frequency, kinds, per_mode, usable = _modal_data(mass, omega2, shapes, converged, disc)
    return transverse, _pick(frequency, kinds, per_mode, shapes, usable & (kinds == TORSIONAL), torsion_count,
                             damping_form)
