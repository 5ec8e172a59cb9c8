"""Generalised-alpha's Newton, three ways, on the same hammer test:

* ``dense``: the fourth session's frozen-Jacobian Newton (a dense ``(3n, 3n)`` inverse once per solve, a
  dense matrix-vector product per iteration), kept below as the baseline;
* ``chain``: jaxcable's `GeneralisedAlpha` now: the same iteration and stopping rule, the Newton matrix
  probed and factored once per solve by `ChainSolver` (O(n) per iteration);
* ``library``: diffrax's ``VeryChord`` with `ChainSolver`, the way diffrax's own implicit solvers use it.
  Its state holds a linearised operator (a jaxpr), which diffrax's step loop cannot carry from step to
  step, so it re-linearises every step (9 Jacobian-vector products and a factorisation), and it always
  iterates at least twice.

Case: the hammer test of dynamics_bench.py (350 N, calibrated damping, 1 N / 3 ms half-sine at segment 7,
2 s at 1 kHz, 4 substeps) at n = 30, 60, 120 and 240 segments.  Wall time is the best of 5 jitted calls after
compilation; compile time is the first call's.  The two must agree to well inside the integrator's own
error (relative RMS over 2 s at midspan, against the dense baseline).

Run: .venv/bin/python benchmarks/chord_bench.py [--quick]
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable
from typing import ClassVar

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax.flatten_util import ravel_pytree

import jaxcable as jc

CABLE = jc.Cable(bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47)
TENSION = 350.0


def _acceleration_jacobian(terms, t0, y0, args):
    q0, v0 = y0
    flat_q, unravel_q = ravel_pytree(q0)
    flat_v, unravel_v = ravel_pytree(v0)

    def acceleration(fq, fv):
        return ravel_pytree(terms.vf(t0, (unravel_q(fq), unravel_v(fv)), args)[1])[0]

    return jax.jacfwd(acceleration, argnums=(0, 1))(flat_q, flat_v)


class DenseNewtonAlpha(jc.GeneralisedAlpha):
    """The fourth session's generalised-alpha step: dense frozen Newton with Hairer & Wanner's rule."""

    newton_rtol: float = 1e-7
    newton_atol: float = 1e-10
    interpolation_cls: ClassVar[Callable[..., diffrax.AbstractLocalInterpolation]] = (
        diffrax.ThirdOrderHermitePolynomialInterpolation
    )

    def init(self, terms, t0, t1, y0, args):
        rate = terms.vf(t0, y0, args)
        j_vq, j_vv = _acceleration_jacobian(terms, t0, y0, args)
        alpha_m, alpha_f, gamma = self.coefficients
        c = alpha_f * gamma * (t1 - t0)
        eye = jnp.eye(j_vq.shape[0], dtype=j_vq.dtype)
        newton_inverse = jnp.linalg.inv(alpha_m**2 * eye - alpha_m * c * j_vv - c**2 * j_vq)
        return rate, newton_inverse, jnp.asarray(1.0, j_vq.dtype)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        rate0, newton_inverse, theta0 = solver_state
        q0, v0 = y0
        aq0, av0 = rate0
        alpha_m, alpha_f, gamma = self.coefficients
        h = t1 - t0
        t_alpha = t0 + alpha_f * h
        flat_av0, unravel_v = ravel_pytree(av0)
        tree = jax.tree_util.tree_map

        def states(flat_av1):
            av1 = unravel_v(flat_av1)
            v1 = tree(lambda v, a0, a1: v + h * a0 + gamma * h * (a1 - a0), v0, av0, av1)
            v_alpha = tree(lambda a, b: a + alpha_f * (b - a), v0, v1)
            aq1 = tree(lambda a0, va: a0 + (va - a0) / alpha_m, aq0, v_alpha)
            q1 = tree(lambda q, a0, a1: q + h * a0 + gamma * h * (a1 - a0), q0, aq0, aq1)
            q_alpha = tree(lambda a, b: a + alpha_f * (b - a), q0, q1)
            return (q1, v1), (aq1, av1), (q_alpha, v_alpha)

        def residual(flat_av1):
            _, _, y_alpha = states(flat_av1)
            force = ravel_pytree(terms.vf(t_alpha, y_alpha, args)[1])[0]
            return flat_av0 + alpha_m * (flat_av1 - flat_av0) - force

        def tolerance(flat_av1):
            v1 = ravel_pytree(states(flat_av1)[0][1])[0]
            return self.newton_rtol * jnp.max(jnp.abs(v1)) + self.newton_atol

        def remaining(change, theta):
            return jnp.where(theta < 1.0, theta / (1.0 - theta), jnp.inf) * change

        def body(carry):
            flat_av1, change, theta, it = carry
            increment = -alpha_m * (newton_inverse @ residual(flat_av1))
            new_change = gamma * h * jnp.max(jnp.abs(increment))
            theta = jnp.where(it >= 1, new_change / jnp.maximum(change, 1e-300), theta)
            return flat_av1 + increment, new_change, theta, it + 1

        def cond(carry):
            flat_av1, change, theta, it = carry
            done = (it >= 1) & (remaining(change, theta) <= tolerance(flat_av1))
            return (it < self.max_newton_steps) & ~done

        init = (flat_av0, jnp.asarray(jnp.inf, flat_av0.dtype), theta0, 0)
        flat_av1, change, theta, _ = jax.lax.while_loop(cond, body, init)
        y1, rate1, _ = states(flat_av1)
        ok = (remaining(change, theta) <= tolerance(flat_av1)) & jnp.all(jnp.isfinite(flat_av1))
        result = diffrax.RESULTS.where(ok, diffrax.RESULTS.successful, diffrax.RESULTS.nonlinear_divergence)
        k0 = tree(lambda a: h * a, rate0)
        k1 = tree(lambda a: h * a, rate1)
        dense_info = dict(y0=y0, y1=y1, k0=k0, k1=k1)
        return y1, None, dense_info, (rate1, newton_inverse, jnp.clip(theta, 1e-6, 1.0)), result


class LibraryChordAlpha(jc.GeneralisedAlpha):
    """Generalised-alpha with each step's implicit equation for a_{n+1} solved by diffrax.VeryChord."""

    def init(self, terms, t0, t1, y0, args):
        return terms.vf(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        rate0 = solver_state
        alpha_m, alpha_f, gamma = self.coefficients
        h = t1 - t0
        t_alpha = t0 + alpha_f * h
        (q0, v0), (aq0, av0) = y0, rate0
        tree = jax.tree_util.tree_map

        def states(av1):
            v1 = tree(lambda v, a0, a1: v + h * a0 + gamma * h * (a1 - a0), v0, av0, av1)
            v_alpha = tree(lambda a, b: a + alpha_f * (b - a), v0, v1)
            aq1 = tree(lambda a0, va: a0 + (va - a0) / alpha_m, aq0, v_alpha)
            q1 = tree(lambda q, a0, a1: q + h * a0 + gamma * h * (a1 - a0), q0, aq0, aq1)
            q_alpha = tree(lambda a, b: a + alpha_f * (b - a), q0, q1)
            return (q1, v1), (aq1, av1), (q_alpha, v_alpha)

        def relation(av1, args):
            acceleration = terms.vf(t_alpha, states(av1)[2], args)[1]
            return tree(lambda a0, a1, f: a0 + alpha_m * (a1 - a0) - f, av0, av1, acceleration)

        chord = diffrax.VeryChord(rtol=1e-7, atol=1e-6, linear_solver=jc.ChainSolver())
        solution = optx.root_find(relation, chord, av0, args, throw=False, max_steps=self.max_newton_steps)
        y1, rate1, _ = states(solution.value)
        ok = solution.result == optx.RESULTS.successful
        result = diffrax.RESULTS.where(ok, diffrax.RESULTS.successful, diffrax.RESULTS.nonlinear_divergence)
        dense_info = dict(y0=y0, y1=y1, k0=tree(lambda a: h * a, rate0), k1=tree(lambda a: h * a, rate1))
        return y1, None, dense_info, rate1, result


def timed(solver, n, reps):
    rig = jc.Rig()
    run = lambda: jax.block_until_ready(  # noqa: E731
        jc.time_response(CABLE, TENSION, jc.hammer(CABLE, n, segment=7, peak_n=1.0), n, rig, solver))
    start = time.perf_counter()
    response = run()
    first = time.perf_counter() - start
    walls = []
    for _ in range(reps):
        start = time.perf_counter()
        run()
        walls.append(time.perf_counter() - start)
    return response, first, min(walls)


def rms(a, b):
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)) / np.sqrt(np.mean(np.asarray(b) ** 2)))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="n = 30 only, 2 repetitions")
    args = parser.parse_args()
    sizes, reps = ((30,), 2) if args.quick else ((30, 60, 120, 240), 5)
    print(f"# {platform.machine()} {platform.processor() or ''}, {jax.device_count()} {jax.default_backend()} "
          f"device(s), jax {jax.__version__}, diffrax {diffrax.__version__}")
    print("wall [s] of a 2 s response (first call, compile included, in brackets); ratios dense / other; "
          "differences: relative RMS at midspan against dense (displacement, velocity, acceleration)")
    print("| n | dense | chain | library | dense/chain | dense/library | chain vs dense | library vs dense |")
    print("|---|---|---|---|---|---|---|---|")
    for n in sizes:
        runs = {name: timed(solver, n, reps) for name, solver in
                (("dense", DenseNewtonAlpha()), ("chain", jc.GeneralisedAlpha()), ("library", LibraryChordAlpha()))}
        assert all(bool(r[0].ok) for r in runs.values())
        dense = runs["dense"][0]

        def diffs(resp, dense=dense):
            return "/".join(f"{rms(getattr(resp, f)[:, 0], getattr(dense, f)[:, 0]):.1e}"
                            for f in ("displacement_m", "velocity_m_s", "acceleration_m_s2"))

        walls = {k: r[2] for k, r in runs.items()}
        cells = " | ".join(f"{r[2]:.3f} ({r[1]:.1f})" for r in runs.values())
        print(f"| {n} | {cells} | {walls['dense'] / walls['chain']:.2f} | {walls['dense'] / walls['library']:.2f} | "
              f"{diffs(runs['chain'][0])} | {diffs(runs['library'][0])} |", flush=True)


if __name__ == "__main__":
    main()
