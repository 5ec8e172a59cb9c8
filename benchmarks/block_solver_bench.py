"""The block Thomas algorithm (jaxcable.solvers.blocks, a sequential `lax.scan` over the segments) against
block cyclic reduction (log2 n vectorised levels; written here, not in the package), side by side in one
run: the factor-and-solve alone, and inside `solve_modes` / `solve_spatial_modes`, where every block solve
of the equilibrium's Newton steps and of the modes' shift-invert iterations goes through it.

Cyclic reduction eliminates the even rows of a block-tridiagonal system in favour of the odd ones, level
by level (the reduced rows' blocks are Schur complements: positive definite for the stiffness of a
tensioned chain), solves the one row left and substitutes back; the system is padded to 2^k - 1 rows with
identity blocks.  The question it answers: is the scan's per-step latency (a few microseconds on XLA:CPU,
n steps per solve) the bottleneck of the large-n modes, as benchmarks/RESULTS.md supposed?

Run (no persistent compilation cache or stored programs, so each variant compiles its own programs):
    cd benchmarks && ../.venv/bin/python block_solver_bench.py [--segments 30 400 2000]
    cd benchmarks && ../.venv/bin/python block_solver_bench.py --breakdown 2000   # the stages, Thomas only
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

os.environ.setdefault("JAXCABLE_NO_CACHE", "1")  # the two variants must not share stored programs

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from dynamics_bench import timed  # noqa: E402  (the benchmarks' one timing helper: run from this folder)

import jaxcable as jc  # noqa: E402
from jaxcable.solvers import blocks, modal, spatial_modes  # noqa: E402
from jaxcable.solvers.modal import linearise, lowest_modes, modes  # noqa: E402
from jaxcable.solvers.spatial_modes import out_of_plane_modes  # noqa: E402
from jaxcable.solvers.statics import equilibrium  # noqa: E402


def _solve_pivots(factor, rhs):
    """Solve with batched pivot factors (`blocks._pivot_factor` of a stack of pivots)."""
    return blocks._pivot_solve(factor, rhs)


def _levels(n: int) -> int:
    return max(1, int(np.ceil(np.log2(n + 1))))


def cyclic_factor(tridiagonal):
    """Block cyclic reduction of ``(lower (n-1,b,b), diag (n,b,b), upper (n-1,b,b))``."""
    lower, diag, upper = tridiagonal
    n, b, _ = diag.shape
    rows = 2 ** _levels(n) - 1
    zero, pad = jnp.zeros((1, b, b), diag.dtype), jnp.zeros((rows - n, b, b), diag.dtype)
    low = jnp.concatenate([zero, lower, pad])
    up = jnp.concatenate([upper, zero, pad])
    d = jnp.concatenate([diag, jnp.broadcast_to(jnp.eye(b, dtype=diag.dtype), (rows - n, b, b))])
    levels = []
    while d.shape[0] > 1:
        pivots = blocks._pivot_factor(d[0::2])
        gain_low, gain_up = _solve_pivots(pivots, low[0::2]), _solve_pivots(pivots, up[0::2])
        odd_low, odd_up = low[1::2], up[1::2]
        d = d[1::2] - odd_low @ gain_up[:-1] - odd_up @ gain_low[1:]
        low, up = -odd_low @ gain_low[:-1], -odd_up @ gain_up[1:]
        levels.append((pivots, gain_low, gain_up, odd_low, odd_up))
    return n, levels, blocks._pivot_factor(d)


def cyclic_solve(factors, rhs):
    """Solve with `cyclic_factor`'s factors for ``rhs (n, b)`` or ``(n, b, k)``."""
    n, levels, last = factors
    vector = rhs.ndim == 2
    r = rhs[..., None] if vector else rhs
    r = jnp.concatenate([r, jnp.zeros((2 ** _levels(n) - 1 - n,) + r.shape[1:], r.dtype)])
    partial = []
    for pivots, _, _, odd_low, odd_up in levels:
        y = _solve_pivots(pivots, r[0::2])
        partial.append(y)
        r = r[1::2] - odd_low @ y[:-1] - odd_up @ y[1:]
    x = _solve_pivots(last, r)
    for (_, gain_low, gain_up, _, _), y in zip(reversed(levels), reversed(partial), strict=True):
        zero = jnp.zeros((1,) + x.shape[1:], x.dtype)
        even = y - gain_low @ jnp.concatenate([zero, x]) - gain_up @ jnp.concatenate([x, zero])
        x = jnp.zeros((even.shape[0] + x.shape[0],) + x.shape[1:], x.dtype).at[0::2].set(even).at[1::2].set(x)
    x = x[:n]
    return x[..., 0] if vector else x


def use_cyclic_reduction():
    """Route the package's block solves through cyclic reduction (this process only)."""
    for module in (blocks, modal, spatial_modes):
        module.factor_block_tridiagonal = cyclic_factor
        module.solve_factored = cyclic_solve

    def solve_flat(tridiagonal, rhs):
        n, b, _ = tridiagonal[1].shape
        return cyclic_solve(cyclic_factor(tridiagonal), rhs.reshape(n, b)).reshape(-1)

    blocks.solve_block_tridiagonal = modal.solve_block_tridiagonal = solve_flat


def median_ms(call, reps):
    """Median [ms] of ``reps`` steady calls (the benchmarks' one timing helper, after a warm-up call)."""
    return 1e3 * timed(call, reps)


def first_s(call):
    start = time.perf_counter()
    out = jax.block_until_ready(call())
    return time.perf_counter() - start, out


def kernel_rows(segments, reps):
    """Factor + solve of a random diagonally dominant system of 3 x 3 blocks with 14 right-hand sides."""
    rng = np.random.default_rng(0)
    rows = []
    for n in segments:
        a = rng.normal(size=(n, 3, 3, 3))
        tri = (jnp.asarray(a[:-1, 0]), jnp.asarray(a[:, 1] + 12 * np.eye(3)), jnp.asarray(a[:-1, 2]))
        rhs = jnp.asarray(rng.normal(size=(n, 3, 14)))
        thomas = jax.jit(lambda t, r: blocks.solve_factored(blocks.factor_block_tridiagonal(t), r))
        cyclic = jax.jit(lambda t, r: cyclic_solve(cyclic_factor(t), r))
        x_t, x_c = thomas(tri, rhs), cyclic(tri, rhs)
        agree = float(jnp.max(jnp.abs(x_t - x_c)) / jnp.max(jnp.abs(x_t)))
        rows.append((n, median_ms(lambda f=thomas, t=tri, r=rhs: f(t, r), reps),
                     median_ms(lambda f=cyclic, t=tri, r=rhs: f(t, r), reps), agree))
    return rows


def model_rows(segments, reps):
    cable = jc.read_cable_file("paper").cable
    rows = []
    for n in segments:
        count = 6 if n <= 30 else 10
        planar = lambda n=n, count=count: jc.solve_modes(cable, 350.0, n, count=count)  # noqa: E731
        spatial = lambda n=n, count=count: jc.solve_spatial_modes(cable, 350.0, n, count=count,  # noqa: E731
                                                                   torsion_count=2 if n <= 30 else count)
        compile_p, res = first_s(planar)
        compile_s, res3 = first_s(spatial)
        rows.append((n, compile_p, median_ms(planar, reps), compile_s, median_ms(spatial, reps),
                     np.asarray(res.modes.frequency_hz), np.asarray(res3.out_of_plane.frequency_hz)))
    return rows


def breakdown(n: int, reps: int) -> dict:
    """Where `solve_modes` (10 modes) and the out-of-plane block spend their time at ``n`` segments: each
    stage jitted alone on the same equilibrium (median ms)."""
    cable = jc.read_cable_file("paper").cable
    disc = jc.discretise(n)
    eq = jax.jit(lambda c: equilibrium(c, 350.0, disc))(cable)
    lin = jax.jit(lambda c, e: linearise(c, e, disc))(cable, eq)
    stages = {
        "equilibrium": (jax.jit(lambda c: equilibrium(c, 350.0, disc)), (cable,)),
        "linearise": (jax.jit(lambda c, e: linearise(c, e, disc)), (cable, eq)),
        "lowest_modes (undamped subspace iteration)": (jax.jit(lambda li: lowest_modes(li, disc, 10)), (lin,)),
        "modes (the above + damped refinement)": (jax.jit(lambda c, e: modes(c, e, disc, 10)), (cable, eq)),
        "out_of_plane_modes (10 + 10 torsional)": (
            jax.jit(lambda c, e: out_of_plane_modes(c, e, disc, 10, 10, "subspace")), (cable, eq)),
    }
    return {name: median_ms(lambda f=f, a=a: f(*a), reps) for name, (f, a) in stages.items()}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--segments", type=int, nargs="+", default=[30, 400, 2000])
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--variant", choices=("thomas", "cyclic"), help="(internal) time the modes in this process")
    parser.add_argument("--breakdown", type=int, metavar="N", help="only time the stages of the modes at N segments")
    args = parser.parse_args()
    if args.breakdown:
        for name, ms in breakdown(args.breakdown, args.reps).items():
            print(f"  n = {args.breakdown}: {name}: {ms:.1f} ms")
        return
    if args.variant:  # one variant per process: a jitted entry point keeps the solver it was traced with
        if args.variant == "cyclic":
            use_cyclic_reduction()
        rows = model_rows(args.segments, args.reps)
        print(json.dumps([[n, cp, p, cs, sp, f.tolist(), g.tolist()] for n, cp, p, cs, sp, f, g in rows]))
        return
    print(f"# {platform.machine()} {os.cpu_count()} cores, jax {jax.__version__}, {time.strftime('%Y-%m-%d')}")
    print("factor + solve, 3 x 3 blocks, 14 right-hand sides (median ms): n | Thomas | cyclic | ratio | agree")
    for n, t, c, agree in kernel_rows(args.segments, args.reps):
        print(f"  {n:5d} | {t:8.3f} | {c:8.3f} | {c / t:5.2f} | {agree:.1e}")

    def variant(name):
        command = [sys.executable, __file__, "--variant", name, "--reps", str(args.reps), "--segments",
                   *map(str, args.segments)]
        return json.loads(subprocess.run(command, check=True, capture_output=True, text=True).stdout.splitlines()[-1])

    thomas, cyclic = variant("thomas"), variant("cyclic")
    print("solve_modes / solve_spatial_modes (fresh process each): n | first call [s] Thomas, cyclic | steady [ms] "
          "Thomas, cyclic, ratio (planar; 3-D) | max rel. frequency difference")
    for t, c in zip(thomas, cyclic, strict=True):
        diff = max(float(np.max(np.abs(np.divide(c[5], t[5]) - 1))), float(np.max(np.abs(np.divide(c[6], t[6]) - 1))))
        print(f"  {t[0]:5d} | planar {t[1]:5.1f}, {c[1]:5.1f}; 3-D {t[3]:5.1f}, {c[3]:5.1f} | planar {t[2]:7.1f}, "
              f"{c[2]:7.1f}, {c[2] / t[2]:4.2f}; 3-D {t[4]:7.1f}, {c[4]:7.1f}, {c[4] / t[4]:4.2f} | {diff:.1e}")


if __name__ == "__main__":
    main()
