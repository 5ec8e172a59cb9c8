"""Gradient-based calibration of physical parameters to measured modal data (e.g. the paper's Table 3).

One parameter set is shared by all test tensions.  Free parameters (`PARAMETERS`: the cable's stiffness
and damping, the load cell's scale and offset, and any elastic-support spring or damper of
`jaxcable.physics.supports`) are mapped to an unconstrained vector u by a log-sigmoid (positive,
bounded) or sigmoid (signed, bounded) transform, so positivity and bounds hold by construction.  The loss is

    L = sum_i rho(sqrt(w_f) (f_i - f_i^meas) / f_i^meas; 0.05) + rho(sqrt(w_z) log(zeta_i / zeta_i^meas); 0.5)

over the fitted measured modes i, with rho(r; d) = r^2 for |r| << d (least squares) growing only
linearly beyond d (soft-L1, the default ``Fit(robust=True)``): a few modes no planar model can explain (the
paper's 91.4 N set) then cannot drag the whole fit.  ``Fit(robust=False)`` gives plain least squares.

At each tension the measured modes are matched to the model's lowest modes by an order-preserving
assignment that minimises the squared log-frequency distance (dynamic programming), recomputed after every
least-squares solve: it survives mode crossings (frequencies, not ranks or labels, are matched) and modes
the test missed.  With ``chain=SpatialChain()`` the model's modes are those of both transverse families of
the 3-D chain (in-plane and out-of-plane, `jaxcable.analyses.spatial`), pooled and sorted: for a cost convex in the
log-frequency distance the order-preserving assignment over the pooled list is the minimum-cost assignment
across families, and each measured mode reports the family it matched.

Per-test tensions (`PerTestTension`): each test set k may carry its own cable tension
``T_k = (scale * reading_k + offset) * exp(tau_k)``, a nuisance parameter with the Gaussian prior
``tau_k ~ N(0, prior_width^2)`` (the load cell's accuracy and the drift of a tension over a test).  Against
frequency errors of standard deviation ``frequency_sigma`` that prior is the residual
``sqrt(w_f) * frequency_sigma * tau_k / prior_width`` (a maximum a posteriori fit).

Gradients flow through the equilibrium (optimistix implicit adjoint) and the eigen-analysis (Rayleigh-
quotient / implicit-function derivatives) — no finite differences: one compiled function returns the
residual vector and its forward-mode Jacobian in u (one tangent per free parameter and per-test factor),
which gives the matching, the progress lines and, at the end, the Gauss-Newton covariance. The loss is a sum
of squares, so the optimiser is optimistix's Levenberg-Marquardt (its own trust-region control, no hand line
search), alternated with the mode matching: solve with the matching fixed, match again at the solution,
until the matching holds; from several starts, the best kept.

Uncertainty: Gauss-Newton covariance s^2 (J^T J)^-1 of the physical parameters from the residual
Jacobian (forward-mode autodiff), s^2 = RSS / (m - p); correlations; warnings for parameters whose
relative standard error exceeds 50 %, that sit at a bound, or whose J^T J direction is near-singular.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ..physics.cable import Cable
from ..physics.chains import PLANAR, Chain, check_chain
from ..physics.supports import SUPPORT_DAMPING_FIELDS, SUPPORT_FIELDS, SUPPORT_MASS_FIELDS, SUPPORT_STIFFNESS_FIELDS
from ..runtime.inputs import check_integer
from ..runtime.memory import check_memory
from ..runtime.programs import stored_program
from ..solvers.statics import check_tension
from .batching import vmap_configurations
from .footprint import modes_bytes
from .measurements import ModalData
from .solve import ModesProblem
from .spatial import SpatialProblem

__all__ = ["PARAMETERS", "Calibration", "calibrate", "predict", "match_modes", "check_free", "DEFAULT_FREE",
           "PerTestTension", "Fit", "Holdout", "FAMILY_NAMES"]

#: name -> (kind, lower, upper, default start, unit).  Cable fields keep their Cable names.
PARAMETERS = {
    "axial_stiffness_n": ("log", 1e4, 1e8, 1e6, "N"),
    "bending_stiffness_n_m2": ("log", 1e-3, 10.0, 0.5153, "N m^2"),
    "tension_scale": ("log", 0.8, 1.25, 1.0, "-"),
    "tension_offset_n": ("linear", -20.0, 20.0, 0.0, "N"),
    "axial_damping_n_s": ("log", 1e-4, 1e4, 1.0, "N s"),
    "shear_damping_n_s": ("log", 1e-4, 1e4, 1.0, "N s"),
    "bending_damping_n_m2_s": ("log", 1e-7, 1.0, 1e-4, "N m^2 s"),
    "mass_damping_1_s": ("log", 1e-4, 10.0, 0.1, "1/s"),
}
DEFAULT_FREE = ("axial_stiffness_n", "tension_scale", "axial_damping_n_s", "bending_damping_n_m2_s",
                "mass_damping_1_s")


def _support_parameter(name: str) -> tuple:
    """Bounds, start and unit of an elastic-support field freed in a calibration (log transform): springs
    from soft to all but rigid, dampers over eight decades, masses from a fitting's to a pole's."""
    if name in SUPPORT_MASS_FIELDS:
        return ("log", 1e-3, 1e4, 1.0, "kg")
    translational = name.endswith(("_n_m", "_n_s_m"))
    if name in SUPPORT_STIFFNESS_FIELDS:
        return ("log", 1e2, 1e10, 1e7, "N/m") if translational else ("log", 1e-2, 1e6, 1e3, "N m/rad")
    return ("log", 1e-4, 1e4, 1.0, "N s/m") if translational else ("log", 1e-6, 1e2, 1e-2, "N m s/rad")


PARAMETERS.update({name: _support_parameter(name) for name in SUPPORT_FIELDS})
_CABLE_FREE = ("axial_stiffness_n", "bending_stiffness_n_m2", "axial_damping_n_s", "shear_damping_n_s",
               "bending_damping_n_m2_s", "mass_damping_1_s", *SUPPORT_FIELDS)


#: Family of each model mode a measured mode can match (codes in ``Calibration.fit["family"]``).
FAMILY_NAMES = ("in_plane", "out_of_plane")


class PerTestTension(eqx.Module):
    """Per-test tension nuisance parameters of a calibration (see the module docstring).

    Attributes:
        prior_width: relative standard deviation of each test's true tension about the load cell's calibrated
            reading (default 0.05: a load cell of a few tenths of a percent plus the creep and thermal drift of
            a tension held over a test series, and its seating after re-tensioning).
        frequency_sigma: relative standard deviation of a measured frequency the prior is weighed against
            (default 0.02: a peak read off the FFT of a short hammer record).
    Validated at construction (one-line ValueError naming the field): both positive and finite."""

    prior_width: float = eqx.field(static=True, default=0.05, converter=float)
    frequency_sigma: float = eqx.field(static=True, default=0.02, converter=float)

    def __check_init__(self):
        for name in ("prior_width", "frequency_sigma"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"per_test_tension.{name}={value!r} is invalid: it must be a positive number")

    @property
    def prior_scale(self) -> float:
        """Multiplier of ``sqrt(w_f) tau_k`` in the prior residual."""
        return self.frequency_sigma / self.prior_width


class Fit(eqx.Module):
    """How a calibration fits (validated at construction; one-line ValueErrors naming the field).

    Attributes:
        weights: ``(w_f, w_z)`` on the relative frequency errors and the log damping ratios (>= 0, not
            both 0; default (1, 0.02)).
        robust: soft-L1 residuals (a few modes no planar model can explain do not dominate) or plain
            least squares.
        starts: optimisations, from the default start (or ``start_values``) and random points of the
            parameter box.
        max_steps: Levenberg-Marquardt steps per least-squares solve; max_rounds: alternations of a solve
            with the mode matching held fixed and a new matching, per start.
        seed: of the random starts.
        start_values: ``{name: physical value}`` starts of free parameters (others: `PARAMETERS`').
        per_test_tension: a `PerTestTension` frees one tension factor per test set with its prior (None:
            every test at the load cell's calibrated reading)."""

    weights: tuple = eqx.field(static=True, default=(1.0, 0.02), converter=lambda w: tuple(float(x) for x in w))
    robust: bool = eqx.field(static=True, default=True)
    starts: int = eqx.field(static=True, default=3)
    max_steps: int = eqx.field(static=True, default=200)
    max_rounds: int = eqx.field(static=True, default=5)
    seed: int = eqx.field(static=True, default=0)
    start_values: dict | None = None
    per_test_tension: PerTestTension | None = None

    def __check_init__(self):
        if len(self.weights) != 2 or not all(math.isfinite(w) and w >= 0 for w in self.weights) \
                or sum(self.weights) == 0:
            raise ValueError(f"weights={self.weights!r} is invalid: two non-negative numbers (w_f, w_z), not both 0")
        if not isinstance(self.robust, bool):
            raise ValueError(f"robust={self.robust!r} is invalid: it must be True or False")
        for name, minimum in (("starts", 1), ("max_steps", 1), ("max_rounds", 1), ("seed", 0)):
            check_integer(getattr(self, name), name, minimum)
        if self.start_values is not None and not isinstance(self.start_values, dict):
            raise ValueError(f"start_values={self.start_values!r} is invalid: a dict of parameter values or None")
        if self.per_test_tension is not None and not isinstance(self.per_test_tension, PerTestTension):
            raise ValueError(f"per_test_tension={self.per_test_tension!r} is invalid: give a PerTestTension or None")


class Holdout(eqx.Module):
    """The test sets a calibration does not fit, by load-cell reading [N]: ``tensions`` are predicted, not
    fitted; ``damping_tensions`` have their frequencies fitted and their damping ratios only predicted (a
    set whose damping another mechanism sets, e.g. a different rig, must not pull the damping parameters
    of the others).  Each must name a tension of the data (checked by `calibrate`)."""

    tensions: tuple = eqx.field(static=True, default=(), converter=lambda t: tuple(float(x) for x in t))
    damping_tensions: tuple = eqx.field(static=True, default=(), converter=lambda t: tuple(float(x) for x in t))


def check_free(free, label: str = "free") -> tuple:
    """The free-parameter names as a tuple; ValueError naming ``label`` for an unknown, repeated or empty
    choice."""
    free = tuple(free)
    for name in free:
        if name not in PARAMETERS:
            raise ValueError(f"{label}={name!r} is invalid: choose from {', '.join(PARAMETERS)}")
    if not free or len(set(free)) != len(free):
        raise ValueError(f"{label}={free!r} is invalid: name each free parameter once, at least one")
    return free


def _mode_count(rows, segment_count: int) -> int:
    """Model modes per tension: the most measured at any tension plus 2 (room for missed modes)."""
    return min(max(len(r) for r in rows) + 2, segment_count - 1)


def _per_mode(rows, f, z, assignment, size: int, count: int):
    """Model frequency, damping ratio and family code ``(size,)`` for each measured mode from the assigned
    model modes (model mode ``j`` of a tension belongs to family ``j // count``)."""
    model_hz, model_zeta, family = np.full(size, np.nan), np.full(size, np.nan), np.zeros(size, dtype=int)
    for t, r in enumerate(rows):
        idx = np.asarray(assignment[t])
        model_hz[r], model_zeta[r], family[r] = f[t, idx], z[t, idx], idx // count
    return model_hz, model_zeta, family


def _to_physical(name, u):
    kind, lo, hi, _, _ = PARAMETERS[name]
    s = jax.nn.sigmoid(u)
    if kind == "log":
        return jnp.exp(math.log(lo) + (math.log(hi) - math.log(lo)) * s)
    return lo + (hi - lo) * s


def _to_unconstrained(name, value):
    kind, lo, hi, _, _ = PARAMETERS[name]
    s = (math.log(value) - math.log(lo)) / (math.log(hi) - math.log(lo)) if kind == "log" else (value - lo) / (hi - lo)
    s = min(max(s, 1e-9), 1 - 1e-9)
    return math.log(s / (1 - s))


def _configure(cable: Cable, params: dict) -> tuple[Cable, jax.Array, jax.Array]:
    fields = [k for k in params if k in _CABLE_FREE]
    # a support field the cable leaves unset (None: rigid) is given its value here
    cable = eqx.tree_at(lambda c: [getattr(c, f) for f in fields], cable, [params[f] for f in fields],
                        is_leaf=lambda x: x is None)
    return cable, params.get("tension_scale", 1.0), params.get("tension_offset_n", 0.0)


@stored_program
def _model_modes(cable, params, tensions, log_factors, segment_count, count, chain: Chain = PLANAR):
    """Frequencies, damping ratios and validity ``(T, F count)`` at the measured tensions ``(T,)``, each
    scaled by its per-test factor ``exp(log_factors)`` ``(T,)``: the ``count`` lowest modes of each of the
    model's ``F`` families (planar: in-plane; 3-D: in-plane, then out-of-plane)."""
    cable, scale, offset = _configure(cable, params)
    shared = (None,) * len(jax.tree_util.tree_leaves(cable))  # one cable for every tension
    cable_tensions = (scale * tensions + offset) * jnp.exp(log_factors)
    if not chain.out_of_plane:
        md = vmap_configurations(ModesProblem(segment_count, count), cable, cable_tensions, segment_count,
                                 shared).modes
        return md.frequency_hz, md.damping_ratio, md.valid
    res = vmap_configurations(SpatialProblem(segment_count, count, 0), cable, cable_tensions, segment_count,
                              shared)
    families = (res.in_plane, res.out_of_plane)
    return tuple(jnp.concatenate([getattr(m, name) for m in families], axis=1)
                 for name in ("frequency_hz", "damping_ratio", "valid"))


def match_pooled(model_hz: np.ndarray, measured_hz: np.ndarray) -> np.ndarray:
    """`match_modes` for model modes ``(m,)`` in any order (several families pooled): the assignment of the
    sorted list, as indices into ``model_hz``."""
    order = np.argsort(np.where(np.isfinite(model_hz), model_hz, np.inf), kind="stable")
    return order[match_modes(model_hz[order], measured_hz)]


def match_modes(model_hz: np.ndarray, measured_hz: np.ndarray) -> np.ndarray:
    """Order-preserving assignment of measured modes ``(k,)`` to model modes ``(m,)``, m >= k, minimising
    the sum of squared log-frequency ratios (dynamic programming).  Returns model indices ``(k,)``;
    model modes that are NaN (invalid) are never chosen."""
    k, m = measured_hz.size, model_hz.size
    with np.errstate(invalid="ignore"):
        cost = np.log(model_hz[None, :] / measured_hz[:, None]) ** 2
    cost = np.where(np.isfinite(cost), cost, np.inf)
    best = np.full((k + 1, m + 1), np.inf)
    best[0, :] = 0.0
    take = np.zeros((k + 1, m + 1), dtype=bool)
    for i in range(1, k + 1):
        for j in range(i, m + 1):
            skip, use = best[i, j - 1], best[i - 1, j - 1] + cost[i - 1, j - 1]
            take[i, j] = use <= skip
            best[i, j] = min(skip, use)
    out, j = np.empty(k, dtype=int), m
    for i in range(k, 0, -1):
        while not take[i, j]:
            j -= 1
        out[i - 1] = j - 1
        j -= 1
    return out


class Calibration(eqx.Module):
    """Result of `calibrate` (numpy / Python values).

    Attributes: free (names); values, standard_errors ``(p,)`` physical units; correlation ``(p, p)``;
    warnings (strings); loss; iterations (Levenberg-Marquardt steps over all starts); starts (final loss
    of each start); cable (calibrated Cable); tension_scale, tension_offset_n; fit (dict of arrays per
    measured mode: model_hz, model_damping_ratio, holdout, damping_holdout, family (codes into
    `FAMILY_NAMES`)); wall_time_s;
    chain (the `Chain` calibrated); tests (dict of arrays per test set, ascending load-cell reading:
    tension_n (the reading), cable_tension_n (the fitted true tension), cable_tension_error_n (its standard
    error; NaN where it has none), log_factor (tau_k, 0 without per-test tensions)).
    """

    free: tuple
    values: np.ndarray
    standard_errors: np.ndarray
    correlation: np.ndarray
    warnings: tuple
    loss: float
    iterations: int
    starts: tuple
    cable: Cable
    tension_scale: float
    tension_offset_n: float
    fit: dict
    wall_time_s: float
    chain: Chain = PLANAR
    tests: dict | None = None


def _layout(data: ModalData):
    tensions = np.unique(data.tension_n)
    rows = [np.flatnonzero(data.tension_n == t) for t in tensions]
    return tensions, [r[np.argsort(data.measured_hz[r])] for r in rows]


def _robust(r, scale):
    """Pseudo-residual with r~^2 = soft-L1 rho(r) = 2 d^2 (sqrt(1 + (r/d)^2) - 1), smooth at 0."""
    return r * jnp.sqrt(2.0 / (jnp.sqrt(1.0 + (r / scale) ** 2) + 1.0))


class _Problem(eqx.Module):
    """Everything fixed during a calibration; `residual` maps u (p,) to the residual vector."""

    cable: Cable
    free: tuple = eqx.field(static=True)
    tensions: jax.Array
    rows: tuple
    f_meas: jax.Array
    z_meas: jax.Array
    fitted: jax.Array
    sqrt_weights: jax.Array  # (2,): frequency, damping; values, not shapes: traced
    robust: jax.Array  # bool: soft-L1 or plain least squares, traced (both are cheap)
    prior_scale: jax.Array  # sqrt(w_f) frequency_sigma / prior_width of the per-test tensions (unused without)
    segment_count: int = eqx.field(static=True)
    count: int = eqx.field(static=True)
    chain: Chain = eqx.field(static=True, default=PLANAR)
    per_test: bool = eqx.field(static=True, default=False)

    def residual(self, u, assignment):
        p = len(self.free)
        params = {name: _to_physical(name, u[i]) for i, name in enumerate(self.free)}
        log_factors = u[p:] if self.per_test else jnp.zeros_like(self.tensions)
        f, z, valid = _model_modes(self.cable, params, self.tensions, log_factors, self.segment_count, self.count,
                                   self.chain)
        fm = jnp.concatenate([f[t, idx] for t, idx in enumerate(assignment)])
        zm = jnp.concatenate([z[t, idx] for t, idx in enumerate(assignment)])
        rf = self.sqrt_weights[0] * (fm - self.f_meas) / self.f_meas
        known = jnp.isfinite(self.z_meas)
        rz = self.sqrt_weights[1] * jnp.log(jnp.maximum(zm, 1e-12) / jnp.where(known, self.z_meas, 1.0))
        rz = jnp.where(known, rz, 0.0)
        rf = jnp.where(self.robust, _robust(rf, 0.05), rf)
        rz = jnp.where(self.robust, _robust(rz, 0.5), rz)
        r = jnp.concatenate([rf, rz]) * jnp.concatenate([self.fitted, self.fitted])
        if self.per_test:  # the Gaussian prior of each test's tension factor
            r = jnp.concatenate([r, self.prior_scale * log_factors])
        return r, (f, z, valid)


@stored_program
def _residual_and_jacobian(problem: _Problem, u, assignment):
    def with_value(v):
        r, aux = problem.residual(v, assignment)
        return r, (r, aux)

    jac, (r, aux) = jax.jacfwd(with_value, has_aux=True)(u)
    return r, jac, aux


_SOLVER = optx.LevenbergMarquardt(rtol=1e-10, atol=1e-12)


def _finite_residual(u, args):
    """The residual with non-finite entries (a trial point where the equilibrium or the modes fail)
    replaced by a large constant, so the solver rejects that step instead of aborting."""
    problem, assignment = args
    r = problem.residual(u, assignment)[0]
    return jnp.where(jnp.isfinite(r), r, 1e3)


@stored_program
def _least_squares(problem: _Problem, u, assignment, max_steps: int):
    """Levenberg-Marquardt from ``u`` with the mode ``assignment`` fixed: (solution u, steps taken)."""
    solution = optx.least_squares(_finite_residual, _SOLVER, u, args=(problem, assignment), max_steps=max_steps,
                                  throw=False)
    return solution.value, solution.stats["num_steps"]


def calibrate(
    cable: Cable,
    data: ModalData,
    free=DEFAULT_FREE,
    *,
    holdout: Holdout | None = None,
    segment_count: int = 30,
    chain: Chain = PLANAR,
    fit: Fit | None = None,
    progress: Callable[[str], None] | None = None,
) -> Calibration:
    """Fit the ``free`` parameters (names from `PARAMETERS`) of the model (``cable`` cut into
    ``segment_count`` segments; ``chain``: `PlanarChain` for the in-plane modes, `SpatialChain` for the
    in-plane and out-of-plane families, matched across both) to ``data`` at the tensions the `Holdout`
    does not hold out, as the `Fit` says (default ``Fit()``).

    Each of the fit's starts alternates, for at most ``max_rounds`` rounds, a least-squares solve with the
    mode matching held fixed (optimistix Levenberg-Marquardt, at most ``max_steps`` steps, rtol 1e-10 on
    the loss) and a new matching at its solution, until the matching no longer changes.  ``progress``
    receives one line per round.
    """
    t0 = time.perf_counter()
    fit = Fit() if fit is None else fit
    holdout = Holdout() if holdout is None else holdout
    if not isinstance(fit, Fit) or not isinstance(holdout, Holdout):
        bad = ("fit", fit) if not isinstance(fit, Fit) else ("holdout", holdout)
        raise ValueError(f"{bad[0]}={bad[1]!r} is invalid: give a jaxcable.{bad[0].title()}(...) or None")
    setup = _setup(cable, data, free, holdout, segment_count, fit, chain)
    free, rows, count, nuisance = setup.free, setup.rows, setup.count, setup.nuisance
    starts, max_rounds, max_steps = fit.starts, fit.max_rounds, fit.max_steps
    rng = np.random.default_rng(fit.seed)
    defaults = {name: PARAMETERS[name][3] for name in free}
    defaults.update({k: v for k, v in (fit.start_values or {}).items() if k in defaults})
    u_default = np.asarray([_to_unconstrained(n, defaults[n]) for n in free] + [0.0] * nuisance)
    results, total_iterations = [], 0
    for start in range(starts):
        # every start puts each test at its reading: the prior's centre
        u = u_default if start == 0 else np.concatenate([rng.uniform(-2.5, 2.5, size=len(free)), np.zeros(nuisance)])
        result, iterations = _fit_from(setup, data, u, f"start {start + 1}/{starts}", max_rounds, max_steps,
                                       progress or (lambda line: None))
        results.append(result)
        total_iterations += iterations
    best_loss, u_best, assignment, (r, jac_u, f, z) = min(
        results, key=lambda item: item[0] if np.isfinite(item[0]) else np.inf
    )
    if not np.isfinite(best_loss):
        raise ValueError("calibration failed: the loss is not finite at any start (check the data and bounds)")
    p = len(free)
    values = np.asarray([float(_to_physical(n, u_best[i])) for i, n in enumerate(free)])
    errors, correlation, warnings, covariance = _uncertainty(free, u_best, values, r, jac_u, nuisance)
    warnings = setup.unfreed + warnings
    model_hz, model_zeta, family = _per_mode(rows, f, z, assignment, len(data), count)
    fitted, scale, offset = _configure(cable, {n: jnp.asarray(values[i]) for i, n in enumerate(free)})
    per_mode = {"model_hz": model_hz, "model_damping_ratio": model_zeta, "holdout": setup.held, "family": family,
                "damping_holdout": setup.damping_held & ~setup.held}
    tests = _test_tensions(free, setup.tensions, values, u_best[p:], covariance, float(scale), float(offset))
    return Calibration(free, values, errors[:p], correlation[:p, :p], tuple(warnings), best_loss, total_iterations,
                       tuple(item[0] for item in results), fitted, float(scale), float(offset), per_mode,
                       time.perf_counter() - t0, chain, tests)


class _Setup(NamedTuple):
    """A calibration's validated configuration: the problem and the layout of its data."""

    problem: _Problem
    free: tuple
    unfreed: list
    held: np.ndarray
    damping_held: np.ndarray
    tensions: np.ndarray
    rows: list
    count: int
    nuisance: int
    families: int


def _setup(cable, data, free, holdout: Holdout, segment_count, fit: Fit, chain) -> _Setup:
    """Validate a calibration (before anything is traced) and build its `_Problem`."""
    free = check_free(free)
    check_chain(chain)
    per_test_tension, weights = fit.per_test_tension, fit.weights
    held = _tension_sets(data, holdout.tensions, "holdout")
    if held.all():
        raise ValueError("holdout is invalid: it holds out every tension, nothing is left to fit")
    damping_held = _tension_sets(data, holdout.damping_tensions, "damping_holdout")
    fitted_zeta = np.where(held | damping_held, np.nan, data.measured_damping_ratio)
    free, unfreed = _informed(free, fitted_zeta)
    cable.validate()
    check_tension(cable, data.tension_n)
    tensions, rows = _layout(data)
    order = np.concatenate(rows)
    count = _mode_count(rows, segment_count)
    nuisance = len(tensions) if per_test_tension is not None else 0
    families = 2 if chain.out_of_plane else 1
    # the residual's Jacobian: every tension at once, one forward-mode tangent per free parameter
    check_memory(families * modes_bytes(int(segment_count), int(count), len(tensions), len(free) + nuisance),
                 f"segment_count={segment_count!r} with {len(tensions)} tensions and {len(free) + nuisance} free "
                 "parameters")
    prior_scale = 0.0 if per_test_tension is None else math.sqrt(weights[0]) * per_test_tension.prior_scale
    problem = _Problem(
        cable, free, jnp.asarray(tensions), tuple(jnp.asarray(r) for r in rows),
        jnp.asarray(data.measured_hz[order]), jnp.asarray(fitted_zeta[order]),
        jnp.asarray((~held[order]).astype(float)), jnp.sqrt(jnp.asarray(weights, dtype=jnp.float64)),
        jnp.asarray(fit.robust), jnp.asarray(prior_scale, dtype=jnp.float64),
        int(segment_count), int(count), chain, per_test_tension is not None,
    )
    return _Setup(problem, free, unfreed, held, damping_held, tensions, rows, count, nuisance, families)


def _assign(setup: _Setup, data, f):
    """The mode matching of model frequencies ``f`` to the measured modes, per test set."""
    f = np.where(np.isfinite(f), f, np.nan)
    return tuple(jnp.asarray(match_pooled(f[t], data.measured_hz[r])) for t, r in enumerate(setup.rows))


def _evaluate(setup: _Setup, u, assignment):
    """``(loss, gradient, (residual, Jacobian, frequencies, damping ratios))`` at ``u`` for a matching."""
    r, jac, (f, z, valid) = _residual_and_jacobian(setup.problem, jnp.asarray(u), assignment)
    f = np.where(np.asarray(valid), np.asarray(f), np.nan)
    return float(jnp.sum(r**2)), np.asarray(2.0 * jac.T @ r), (np.asarray(r), np.asarray(jac), f, np.asarray(z))


def _fit_from(setup: _Setup, data, u, label: str, max_rounds: int, max_steps: int, say):
    """One start: least squares with the matching held, a new matching at the solution, until the matching
    is stable or ``max_rounds``; ``((loss, u, matching, evaluation), Levenberg-Marquardt steps)``."""
    count, families, iterations = setup.count, setup.families, 0
    _, _, (_, _, f, _) = _evaluate(setup, u, _assign(setup, data, np.full((len(setup.rows), families * count), 1.0)))
    assignment = _assign(setup, data, f)
    at_solution = None  # _evaluate(u, assignment) once both are final, kept to avoid a second call
    for round_ in range(1, max_rounds + 1):
        u_new, steps = _least_squares(setup.problem, jnp.asarray(u), assignment, max_steps)
        iterations += int(steps)
        new = _evaluate(setup, np.asarray(u_new), assignment)
        if not np.isfinite(new[0]):
            break
        u, (loss, grad, (_, _, f, _)) = np.asarray(u_new), new
        say(f"{label} round {round_}: loss {loss:.6e}  |grad| {np.linalg.norm(grad):.2e}  "
            f"({int(steps)} Levenberg-Marquardt steps)")
        matched = _assign(setup, data, f)
        if all(np.array_equal(a, b) for a, b in zip(matched, assignment, strict=True)):
            at_solution = new  # the mode matching is stable: this is a minimum of the matched problem
            break
        assignment = matched
    loss, _, final = _evaluate(setup, u, assignment) if at_solution is None else at_solution
    return (loss, np.asarray(u), assignment, final), iterations


def _test_tensions(free, readings, values, log_factors, covariance, scale, offset) -> dict:
    """Each test's fitted cable tension ``T_k = (scale R_k + offset) exp(tau_k)`` and its standard error
    (delta method over the free scale, offset and tau_k; NaN where the covariance has none)."""
    p, nuisance = len(free), len(log_factors)
    log_factors = np.asarray(log_factors, dtype=float) if nuisance else np.zeros(len(readings))
    tension = (scale * readings + offset) * np.exp(log_factors)
    gradient = np.zeros((len(readings), p + nuisance))
    for i, name in enumerate(free):
        if name == "tension_scale":
            gradient[:, i] = readings * np.exp(log_factors)
        elif name == "tension_offset_n":
            gradient[:, i] = np.exp(log_factors)
    if nuisance:
        gradient[:, p:] = np.diag(tension)
    variance = np.einsum("ti,ij,tj->t", gradient, np.nan_to_num(covariance), gradient)
    # a standard error where the tension was fitted at all and every covariance entry it needs exists
    used = gradient != 0.0
    defined = np.array([u.any() and np.all(np.isfinite(covariance[np.ix_(u, u)])) for u in used])
    error = np.where(defined, np.sqrt(np.maximum(variance, 0.0)), np.nan)
    return {"tension_n": np.asarray(readings, dtype=float), "cable_tension_n": tension,
            "cable_tension_error_n": error, "log_factor": log_factors}


_DAMPING_PARAMETERS = ("axial_damping_n_s", "shear_damping_n_s", "bending_damping_n_m2_s", "mass_damping_1_s",
                       *SUPPORT_DAMPING_FIELDS)


def _tension_sets(data: ModalData, tensions, name: str) -> np.ndarray:
    """``(len(data),)`` bool: the modes of the test sets at ``tensions`` [N]; one-line error (naming the
    key ``name``) for a tension with no measured mode."""
    chosen = np.zeros(len(data), dtype=bool)
    for t in tensions:
        match = np.isclose(data.tension_n, float(t), rtol=0, atol=1e-6)
        if not match.any():
            raise ValueError(f"{name}={t!r} is invalid: no measured mode at that tension ({data.tensions_n.tolist()})")
        chosen |= match
    return chosen


def _informed(free, fitted_zeta) -> tuple[tuple, list[str]]:
    """The free parameters the data can inform, and a warning for each one they cannot: without a
    measured damping ratio among the fitted ones (``fitted_zeta``, NaN where none is fitted), no damping
    parameter is freed (it would only fit noise of nothing and report a meaningless standard error)."""
    if np.isfinite(fitted_zeta).any():
        return free, []
    dropped = [name for name in free if name in _DAMPING_PARAMETERS]
    kept = tuple(name for name in free if name not in _DAMPING_PARAMETERS)
    if not kept:
        raise ValueError(f"free={free!r} is invalid: the data hold no damping ratio, so none of these can be fitted")
    return kept, [f"{name} is not freed: the data hold no damping ratio to inform it (kept at the cable's value)"
                  for name in dropped]


def _uncertainty(free, u, values, r, jac_u, nuisance: int = 0):
    """Gauss-Newton covariance s^2 (J^T J)^-1 of the physical parameters (J by the chain rule from the
    Jacobian in u) followed by the ``nuisance`` per-test log tension factors (their own physical values),
    their correlation, warnings for what the data do not constrain, and the covariance itself."""
    d_theta_d_u = np.asarray([float(jax.grad(lambda v, n=n: _to_physical(n, v))(float(u[i])))
                              for i, n in enumerate(free)] + [1.0] * nuisance)
    values = np.concatenate([values, np.asarray(u[len(free):], dtype=float)])
    jac = jac_u / d_theta_d_u[None, :]
    keep = np.any(jac != 0.0, axis=1) | (r != 0.0)  # drop the zeroed rows of held-out modes
    keep[len(keep) - nuisance:] = True  # a prior row counts even where its factor sits at the prior's centre
    r, jac = r[keep], jac[keep]
    m, p = jac.shape
    s2 = float(r @ r) / max(m - p, 1)
    scale = np.where(values != 0, np.abs(values), 1.0)
    jn = jac * scale[None, :]  # relative parameters: better conditioned
    gram = jn.T @ jn
    eig = np.linalg.eigvalsh(gram)
    cov = np.linalg.pinv(gram, rcond=1e-12) * s2 * np.outer(scale, scale)
    errors = np.sqrt(np.maximum(np.diag(cov), 0.0))
    # What the data cannot support has no standard error (NaN, null in JSON): a parameter the residuals do
    # not depend on, or a fit with no residual degrees of freedom (the errors would be 0/0).
    column = np.linalg.norm(jn, axis=0)
    unidentified = column <= 1e-8 * max(float(column.max()), 1e-300)
    if m <= p:
        unidentified[:] = True
    errors = np.where(unidentified, np.nan, errors)
    d = np.sqrt(np.maximum(np.diag(cov), 1e-300))
    correlation = cov / np.outer(d, d)
    warnings = []
    for i, name in enumerate(free):
        rel = errors[i] / abs(values[i]) if values[i] != 0 else np.inf
        _, lo, hi, _, _ = PARAMETERS[name]
        if unidentified[i] and m > p:
            warnings.append(f"{name} is not identified by the data (the residuals do not depend on it): "
                            "no standard error")
        elif rel > 0.5:
            warnings.append(f"{name} is poorly constrained by the data (standard error {100 * rel:.0f} %)")
        if abs(float(u[i])) > 6.0:  # within ~0.25 % of the box (in the transformed scale) of a bound
            warnings.append(f"{name}={values[i]:.4g} sits at a bound of [{lo:g}, {hi:g}]")
    if eig[0] <= 1e-10 * eig[-1]:
        warnings.append("the data do not separate all free parameters (J^T J is near-singular)")
    if m <= p:
        warnings.append(f"{m} informative residuals for {p} parameters: no standard errors")
    return errors, correlation, warnings, np.where(np.isnan(errors)[:, None] | np.isnan(errors)[None, :], np.nan, cov)


def predict(cable: Cable, data: ModalData, segment_count: int = 30, tension_scale=1.0, tension_offset_n=0.0,
            chain: Chain = PLANAR) -> dict:
    """Model frequencies, damping ratios and families (codes into `FAMILY_NAMES`) matched to every measured
    mode of ``data`` (numpy arrays); ``chain`` as in `calibrate`."""
    check_chain(chain)
    tensions, rows = _layout(data)
    count = _mode_count(rows, segment_count)
    params = {"tension_scale": jnp.asarray(tension_scale), "tension_offset_n": jnp.asarray(tension_offset_n)}
    tensions = jnp.asarray(tensions)
    f, z, valid = (np.asarray(a) for a in _model_modes(cable, params, tensions, jnp.zeros_like(tensions),
                                                       segment_count, count, chain))
    f = np.where(valid, f, np.nan)
    assignment = [match_pooled(f[t], data.measured_hz[r]) for t, r in enumerate(rows)]
    model_hz, model_zeta, family = _per_mode(rows, f, z, assignment, len(data), count)
    return {"model_hz": model_hz, "model_damping_ratio": model_zeta, "family": family}
