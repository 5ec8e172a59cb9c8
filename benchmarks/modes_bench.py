"""Modes of one tension: jaxcable.solve_modes against a straightforward dense baseline, side by side.

Baseline = what one writes first: Newton on the augmented (q, stretch) system with a full autodiff Hessian
(jax.hessian) at every iteration and a dense solve, then eigh, then the dense state-space eig for the
damped poles — jitted as well, so the ratio measures the algorithm, not Python.

Run: .venv/bin/python benchmarks/modes_bench.py [--segments 10 30 60 100 160] [--reps 20]
Prints compile time, steady-state time (median) and ratios; record them in benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxcable as jc
from jaxcable.physics.model import load_cell_force, potential_energy
from jaxcable.solvers.modal import linearise, state_space_eigenvalues
from jaxcable.solvers.statics import _horizontal_from_tension, catenary_guess


def baseline(cable, tension_n, disc, iterations=8):
    q0, chord = catenary_guess(cable, _horizontal_from_tension(cable, tension_n), disc)
    z0 = jnp.concatenate([q0.reshape(-1), (chord - cable.span_m)[None]])

    def lagrangian(z):  # stationary point <=> equilibrium at the target load-cell tension
        q, s = z[:-1].reshape(q0.shape), z[-1]
        return potential_energy(q, s, cable, disc), load_cell_force(q, s, cable, disc) - tension_n

    def residual(z):
        grad = jax.grad(lambda zz: lagrangian(zz)[0])(z)[:-1]
        return jnp.concatenate([grad, lagrangian(z)[1][None]])

    def newton(_, z):
        return z - jnp.linalg.solve(jax.jacfwd(residual)(z), residual(z))

    z = jax.lax.fori_loop(0, iterations, newton, z0)
    q, s = z[:-1].reshape(q0.shape), z[-1]
    eq = jc.Equilibrium(q, s, load_cell_force(q, s, cable, disc), s, s, jnp.asarray(True), jnp.asarray(iterations))
    lin = linearise(cable, eq, disc)
    scale = 1.0 / jnp.sqrt(lin.mass)
    omega2 = jnp.linalg.eigvalsh(scale[:, None] * lin.stiffness * scale[None, :])
    return omega2, state_space_eigenvalues(lin)


def time_call(fn, reps):
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    return compile_s, statistics.median(times)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--segments", type=int, nargs="+", default=[10, 30, 60, 100, 160])
    parser.add_argument("--reps", type=int, default=20)
    parser.add_argument("--tension", type=float, default=350.0)
    args = parser.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {jax.devices()[0].platform}, jax {jax.__version__}")
    print("| n | case | jaxcable compile [s] | jaxcable steady [ms] | baseline compile [s] | baseline steady [ms] "
          "| speed-up |")
    print("|---|---|---|---|---|---|---|")
    baseline_jit = jax.jit(baseline, static_argnums=(3,))
    for n in args.segments:
        disc = jc.discretise(n)
        for case, cable in (("undamped", jc.Cable()),
                            ("damped", jc.Cable(axial_damping_n_s=20.0, bending_damping_n_m2_s=0.01))):
            c_ours, t_ours = time_call(lambda cable=cable, n=n: jc.solve_modes(cable, args.tension, n, 6), args.reps)
            base_reps = max(3, args.reps // (1 + n // 40))
            c_base, t_base = time_call(
                lambda cable=cable, disc=disc: baseline_jit(cable, jnp.asarray(args.tension), disc), base_reps
            )
            print(f"| {n} | {case} | {c_ours:.2f} | {t_ours * 1e3:.2f} | {c_base:.2f} | {t_base * 1e3:.1f} "
                  f"| {t_base / t_ours:.1f}x |", flush=True)
            # the two must agree: lowest transverse frequencies present in the baseline spectrum
            ours = np.asarray(jc.solve_modes(cable, args.tension, n, 6).modes.undamped_frequency_hz)
            base = np.sqrt(np.abs(np.asarray(baseline_jit(cable, jnp.asarray(args.tension), disc)[0]))) / (2 * np.pi)
            assert all(np.min(np.abs(base / f - 1)) < 1e-8 for f in ours), "baseline and jaxcable disagree"


if __name__ == "__main__":
    main()
