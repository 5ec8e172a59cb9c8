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

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax.flatten_util import ravel_pytree

import jaxcable as jc
from jaxcable.solvers.blocks import ChainSolver

CABLE = jc.Cable(bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47)
TENSION = 350.0


class DenseNewtonAlpha(jc.GeneralisedAlpha):
    """The fourth session's generalised-alpha: the same iteration, its Newton matrix inverted densely once
    per solve ((3n)^3) and applied by a dense matrix-vector product ((3n)^2) per iteration."""

    def init(self, terms, t0, t1, y0, args):
        rate = terms.vf(t0, y0, args)
        operator = self.newton_operator(terms, t0, t1, y0, args)
        return rate, jnp.linalg.inv(operator.as_matrix()), jnp.asarray(1.0, jnp.float64)

    def newton_solve(self, newton_inverse, residual):
        flat, unravel = ravel_pytree(residual)
        return unravel(newton_inverse @ flat)


class LibraryChordAlpha(jc.GeneralisedAlpha):
    """Generalised-alpha with each step's implicit equation for a_{n+1} solved by diffrax.VeryChord."""

    def init(self, terms, t0, t1, y0, args):
        return terms.vf(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        rate0 = solver_state
        alpha_m, alpha_f, _ = self.coefficients
        h = t1 - t0
        states = self.step_states(y0, rate0, h)
        tree = jax.tree_util.tree_map

        def relation(av1, args):
            acceleration = terms.vf(t0 + alpha_f * h, states(av1)[2], args)[1]
            return tree(lambda a0, a1, f: a0 + alpha_m * (a1 - a0) - f, rate0[1], av1, acceleration)

        chord = diffrax.VeryChord(rtol=1e-7, atol=1e-6, linear_solver=ChainSolver())
        solution = optx.root_find(relation, chord, rate0[1], args, throw=False, max_steps=self.max_newton_steps)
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
