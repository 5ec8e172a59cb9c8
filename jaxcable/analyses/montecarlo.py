"""Monte Carlo studies: parameter distributions, samples that are a pure function of (seed, index),
chunked runs through the one batching engine, and the summary statistics of the results.

A sample's parameters depend only on the study's seed and the sample's index: plain sampling draws its
uniforms with ``jax.random.uniform(fold_in(key(seed), index))``, quasi-random sampling takes point
``index`` of a scrambled Sobol sequence (``scipy.stats.qmc.Sobol``, fast-forwarded); both go through each
distribution's inverse CDF.  So any chunking, and a run resumed after an interruption, gives the same
samples, bit for bit.
"""

from __future__ import annotations

import math
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..physics.cable import Cable
from .batching import Batching
from .sweeps import sweep

__all__ = ["Distribution", "DISTRIBUTIONS", "sample_uniforms", "sample_parameters", "run_samples",
           "summary_statistics", "chunk_bounds"]

#: distribution kind -> its parameters, in the order `Distribution.arguments` holds them
DISTRIBUTIONS = {"normal": ("mean", "std"), "lognormal": ("median", "sigma"), "uniform": ("low", "high"),
                 "truncated_normal": ("mean", "std", "low", "high")}


class Distribution(eqx.Module):
    """One uncertain parameter's distribution, validated at construction (one-line ValueError naming
    ``name``): ``normal`` (mean, std), ``lognormal`` (median, sigma of the logarithm), ``uniform``
    (low, high), ``truncated_normal`` (mean, std, low, high)."""

    name: str = eqx.field(static=True)
    kind: str = eqx.field(static=True)
    arguments: tuple = eqx.field(static=True)

    def __check_init__(self):
        if self.kind not in DISTRIBUTIONS:
            raise ValueError(f"{self.name}.distribution={self.kind!r} is invalid: use "
                             f"{', '.join(repr(k) for k in DISTRIBUTIONS)}")
        keys = DISTRIBUTIONS[self.kind]
        if len(self.arguments) != len(keys) or not all(math.isfinite(a) for a in self.arguments):
            raise ValueError(f"{self.name} is invalid: a {self.kind} distribution takes finite {', '.join(keys)}")
        values = self.values
        for key in ("std", "sigma"):
            if key in values and values[key] <= 0:
                raise ValueError(f"{self.name}.{key}={values[key]!r} is invalid: it must be positive")
        if "low" in values and not values["low"] < values["high"]:
            raise ValueError(f"{self.name}.low={values['low']!r} is invalid: it must be below high = "
                             f"{values['high']!r}")
        if self.kind == "lognormal" and values["median"] <= 0:
            raise ValueError(f"{self.name}.median={values['median']!r} is invalid: it must be positive")

    @property
    def values(self) -> dict[str, float]:
        """``{argument name: value}``, e.g. ``{"mean": 350.0, "std": 7.0}``."""
        return dict(zip(DISTRIBUTIONS[self.kind], self.arguments, strict=True))

    @property
    def lowest(self) -> float:
        """The lowest value the distribution gives in practice (8 standard deviations below the centre)."""
        v = self.values
        return {"normal": lambda: v["mean"] - 8 * v["std"],
                "lognormal": lambda: v["median"] * math.exp(-8 * v["sigma"]),
                "uniform": lambda: v["low"], "truncated_normal": lambda: v["low"]}[self.kind]()

    def poincare_scale(self, x: np.ndarray) -> np.ndarray:
        """Per sample ``x``, the factor ``s(x)`` with ``S_T <= E[(s(x) df/dx)^2] / Var(f)`` (the Poincare
        bound of `jaxcable.analyses.sensitivity`): ``sqrt(C)`` for a distribution with Poincare constant
        ``C`` (normal: ``std``; uniform: ``(high - low) / pi``; truncated normal: ``min(std, (high - low) /
        pi)``, both bounds of a log-concave density on an interval), and for a log-normal, which has no
        Poincare constant, ``dx/dz = sigma x`` of its standard-normal variable ``z`` (C = 1; a Sobol index
        does not change under a one-to-one map of its input)."""
        v = self.values
        x = np.asarray(x, dtype=float)
        if self.kind == "lognormal":
            return v["sigma"] * x
        scale = {"normal": lambda: v["std"], "uniform": lambda: (v["high"] - v["low"]) / math.pi,
                 "truncated_normal": lambda: min(v["std"], (v["high"] - v["low"]) / math.pi)}[self.kind]()
        return np.full(x.shape, scale)

    def inverse_cdf(self, u: np.ndarray) -> np.ndarray:
        """Values at the probabilities ``u`` in (0, 1) (float64 numpy arrays)."""
        from scipy import special  # imported here: `import jaxcable` stays without scipy's import time

        v = self.values
        if self.kind == "normal":
            return v["mean"] + v["std"] * special.ndtri(u)
        if self.kind == "lognormal":
            return v["median"] * np.exp(v["sigma"] * special.ndtri(u))
        if self.kind == "uniform":
            return v["low"] + (v["high"] - v["low"]) * u
        lo, hi = (special.ndtr((v[k] - v["mean"]) / v["std"]) for k in ("low", "high"))
        return np.clip(v["mean"] + v["std"] * special.ndtri(lo + u * (hi - lo)), v["low"], v["high"])


@jax.jit
def _random_uniforms(seed, indices, dimensions_template):
    key = jax.random.key(seed)
    draw = lambda i: jax.random.uniform(jax.random.fold_in(key, i), dimensions_template.shape,  # noqa: E731
                                        dtype=jnp.float64, minval=1e-16, maxval=1.0)
    return jax.vmap(draw)(indices)


def sample_uniforms(seed: int, start: int, stop: int, dimensions: int, method: str = "random") -> np.ndarray:
    """``(stop - start, dimensions)`` probabilities in (0, 1) for samples ``start .. stop - 1``."""
    if method == "sobol":
        from scipy import stats

        engine = stats.qmc.Sobol(dimensions, scramble=True, seed=seed)
        if start:
            engine.fast_forward(start)
        with warnings.catch_warnings():  # a chunk is a slice of the sequence, not a power-of-2 prefix of it
            warnings.filterwarnings("ignore", message=".*balance properties.*")
            points = engine.random(stop - start)
        return np.clip(points, 1e-16, 1.0 - 1e-16)
    if method != "random":
        raise ValueError(f"sampling={method!r} is invalid: use 'random' or 'sobol'")
    indices = jnp.arange(start, stop, dtype=jnp.uint32)
    return np.asarray(_random_uniforms(jnp.uint32(seed), indices, jnp.zeros(dimensions)))


def sample_parameters(distributions: tuple[Distribution, ...], seed: int, start: int, stop: int,
                      method: str = "random") -> dict[str, np.ndarray]:
    """``{name: (stop - start,) values}`` of samples ``start .. stop - 1``: a pure function of the seed and
    the indices."""
    u = sample_uniforms(seed, start, stop, len(distributions), method)
    return {d.name: d.inverse_cdf(u[:, j]) for j, d in enumerate(distributions)}


def run_samples(cable: Cable, tension_n: np.ndarray, fields: dict[str, np.ndarray], segment_count: int, count: int,
                chunk_size: int, gradients: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Equilibrium and ``count`` modes of each sample (tensions ``(B,)``, swept `Cable` fields ``(B,)``) in
    programs of ``chunk_size`` configurations: frequency_hz, damping_ratio, kind, status ``(B, count)``,
    ok ``(B,)`` and, for ``gradients`` (``"tension_n"`` or Cable field names), frequency_gradient
    ``(B, count, P)`` d f / d parameter [Hz per SI unit]."""
    swept = Cable(**{**{name: getattr(cable, name) for name in Cable.__dataclass_fields__}, **fields})
    result = sweep(swept, tension_n, segment_count, count, gradients=tuple(gradients),
                   batching=Batching(chunk_size=chunk_size))
    md = result.modes
    out = {"frequency_hz": np.asarray(md.frequency_hz), "damping_ratio": np.asarray(md.damping_ratio),
           "kind": np.asarray(md.kind).astype(np.int8), "status": np.asarray(md.status).astype(np.int8),
           "ok": np.asarray(result.ok)}
    if gradients:
        out["frequency_gradient"] = np.swapaxes(np.asarray(result.frequency_gradient), 1, 2)
    return out


def _ranks(values: np.ndarray) -> np.ndarray:
    from scipy import stats

    return stats.rankdata(values, axis=0)


def summary_statistics(parameters: dict[str, np.ndarray], frequency_hz: np.ndarray, ok: np.ndarray,
                       quantiles=(0.05, 0.5, 0.95), gradients: np.ndarray | None = None,
                       distributions: dict[str, Distribution] | None = None) -> dict:
    """Per mode, over the ``ok`` samples: mean, std (ddof 1), quantiles, and per parameter the sensitivity
    measures of `jaxcable.analyses.sensitivity`: Pearson and Spearman (rank) correlation, the first-order
    Sobol index (given data) and, with ``gradients (N, modes, P)`` (d f / d parameter, parameters in the
    order of ``parameters``) and their ``distributions``, the mean derivative, the DGSM and the upper
    bound on the total Sobol index."""
    from .sensitivity import derivative_measures, first_order_indices, first_order_resolution

    f = frequency_hz[ok]
    names = list(parameters)
    first = {name: first_order_indices(parameters[name][ok], f) for name in names}
    derivative = {}
    if gradients is not None and f.shape[0] > 1:
        for p, name in enumerate(names):
            scale = distributions[name].poincare_scale(parameters[name][ok])
            derivative[name] = derivative_measures(scale, gradients[ok][:, :, p], f)
    out = {"samples": int(ok.size), "ok": int(ok.sum()), "quantiles": list(quantiles),
           "first_order_resolution": first_order_resolution(int(ok.sum())), "modes": []}
    finite = lambda v: float(v) if np.isfinite(v) else None  # noqa: E731
    for j in range(f.shape[1]):
        column = f[:, j]
        mode = {"mode": j + 1, "mean_hz": float(column.mean()) if column.size else None,
                "std_hz": float(column.std(ddof=1)) if column.size > 1 else None,
                "quantiles_hz": [float(q) for q in np.quantile(column, quantiles)] if column.size else None,
                "pearson": {}, "spearman": {}, "sobol_first_order": {}}
        for name in names:
            x = parameters[name][ok]
            varies = column.size > 2 and np.ptp(x) > 0 and np.ptp(column) > 0
            mode["pearson"][name] = float(np.corrcoef(x, column)[0, 1]) if varies else None
            mode["spearman"][name] = float(np.corrcoef(_ranks(x), _ranks(column))[0, 1]) if varies else None
            mode["sobol_first_order"][name] = finite(first[name][j])
        for measure in ("mean_gradient", "dgsm", "total_index_bound") if gradients is not None else ():
            mode[measure] = {name: finite(derivative[name][measure][j]) if derivative else None for name in names}
        out["modes"].append(mode)
    return out


def chunk_bounds(samples: int, chunk_size: int) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` of the study's chunks."""
    return [(start, min(start + chunk_size, samples)) for start in range(0, samples, chunk_size)]

