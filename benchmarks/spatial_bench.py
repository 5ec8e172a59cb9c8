"""3-D modes against the planar ones, side by side in one run: the cost of the out-of-plane block.

Measures, steady state (compiled once, median of --reps calls), on the paper cable at 350 N:
* planar `solve_modes` (``count`` in-plane modes) against `solve_spatial_modes` (the same in-plane modes
  plus ``count`` out-of-plane transverse and ``torsion_count`` torsional ones), at several segment counts:
  the ratio is the issue's "3-D <= 2x planar" target at n = 30;
* the out-of-plane block alone, ``method="subspace"`` (O(n): shift-invert subspace iteration and shifted
  torsional searches) against ``"dense"`` (``eigh`` of the whole block), which ``"auto"`` picks up to
  `DENSE_MAX_SEGMENTS`: the crossover that sets it;
* n = 2,000 with the lowest 10 of each family (target <= 0.2 s);
* with ``--sweep-tensions B``: a B-tension sweep at n = 30, 6 modes per family, `jaxcable.sweep` against
  `jaxcable.spatial_sweep` (target <= 2x), steady state (median of 3);
* with ``--hammer``: a 2 s hammer response at n = 30 (1 kHz, the paper's two sensors), planar (vertical
  hit, vertical channels) against 3-D (oblique hit, vertical and horizontal channels) for each integrator
  and the linearised response (target <= 2x), steady state (9 adjacent pairs: each model's fastest and
  the median pair ratio), and the first call (compile).

Run: .venv/bin/python benchmarks/spatial_bench.py [--segments 30 100 400 2000] [--reps 10]
"""

from __future__ import annotations

import argparse
import platform

import jax
import numpy as np
from dynamics_bench import timed  # the benchmarks' one timing helper (run from this folder's script)

import jaxcable as jc
from jaxcable.solvers.spatial_modes import out_of_plane_modes


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--segments", type=int, nargs="+", default=[30, 100, 400, 1000, 2000])
    parser.add_argument("--reps", type=int, default=10)
    parser.add_argument("--dense-limit", type=int, default=400, help="largest n of the dense reference")
    parser.add_argument("--sweep-tensions", type=int, default=0, help="also time a sweep of this many tensions")
    parser.add_argument("--hammer", action="store_true", help="also time 2 s hammer responses, planar and 3-D")
    args = parser.parse_args()
    cable = jc.read_cable_file("paper").cable
    print(f"# {platform.processor() or platform.machine()}, {jax.device_count()} {jax.default_backend()} "
          f"device(s), jax {jax.__version__}")
    print("n, count, planar [s], 3-D auto [s], 3-D / planar, out-of-plane subspace [s], dense [s], dense / subspace, "
          "max |f_subspace / f_dense - 1|")
    for n in args.segments:
        print(row(cable, n, args.reps, args.dense_limit), flush=True)
    if args.sweep_tensions:
        tensions = np.linspace(50.0, 500.0, args.sweep_tensions)
        planar = timed(lambda: jc.sweep(cable, tensions, 30, count=6).modes.frequency_hz, 3)
        spatial = timed(lambda: jc.spatial_sweep(cable, tensions, 30, count=6, torsion_count=6).out_of_plane
                       .frequency_hz, 3)
        print(f"sweep of {args.sweep_tensions} tensions, n = 30, 6 modes per family: planar {planar:.3f} s, "
              f"3-D {spatial:.3f} s, 3-D / planar {spatial / planar:.2f}")
    if args.hammer:
        hammer_rows(cable)


def hammer_rows(cable, pairs=9):
    """2 s hammer responses at n = 30: planar against 3-D, per integrator: the first call of each, then
    ``pairs`` adjacent (planar, 3-D) calls, reported as each model's fastest and the median of the pairs'
    ratios (a machine whose speed drifts between calls slows both calls of a pair alike)."""
    import time

    n = 30
    vertical = jc.hammer(cable, n, segment=7, peak_n=1.0)
    oblique = jc.hammer(cable, n, segment=7, peak_n=1.0, direction="oblique")
    rig2, rig3 = jc.Rig(), jc.Rig(sensor_directions=("vertical", "horizontal"))
    print(f"2 s hammer response, n = 30, {pairs} adjacent pairs: integrator, planar first call [s], 3-D first "
          "call [s], planar fastest [s], 3-D fastest [s], 3-D / planar (fastest), 3-D / planar (median pair)")

    def once(call):
        start = time.perf_counter()
        jax.block_until_ready(call())
        return time.perf_counter() - start

    for name, solver in (("generalised-alpha", jc.GeneralisedAlpha()), ("exponential", jc.ExponentialRK2()),
                         ("linear", jc.LinearResponse())):
        calls = [lambda ham=ham, rig=rig, chain=chain, solver=solver: jc.time_response(
            cable, 350.0, ham, n, rig, solver=solver, chain=chain).acceleration_m_s2
            for ham, rig, chain in ((vertical, rig2, jc.PlanarChain()), (oblique, rig3, jc.SpatialChain()))]
        first = [once(call) for call in calls]
        for call in calls:
            once(call)  # warm
        timings = np.array([[once(call) for call in calls] for _ in range(pairs)])
        fastest = timings.min(axis=0)
        median = float(np.median(timings[:, 1] / timings[:, 0]))
        print(f"{name}, {first[0]:.1f}, {first[1]:.1f}, {fastest[0]:.3f}, {fastest[1]:.3f}, "
              f"{fastest[1] / fastest[0]:.2f}, {median:.2f}", flush=True)


def row(cable, n, reps, dense_limit):
    count = 6 if n <= 100 else 10
    torsion = 2 if n <= 100 else 10
    planar = timed(lambda: jc.solve_modes(cable, 350.0, n, count=count).modes.frequency_hz, reps)
    spatial = timed(lambda: jc.solve_spatial_modes(cable, 350.0, n, count=count, torsion_count=torsion)
                     .out_of_plane.frequency_hz, reps)
    eq = jc.solve_equilibrium(cable, 350.0, n)
    disc = jc.discretise(n)
    fast = jax.jit(lambda c, e: out_of_plane_modes(c, e, disc, count, torsion, "subspace"))
    block = timed(lambda: fast(cable, eq)[0].frequency_hz, reps)
    dense_text = ", , "
    if n <= dense_limit:
        dense = jax.jit(lambda c, e: out_of_plane_modes(c, e, disc, count, torsion, "dense"))
        dense_time = timed(lambda: dense(cable, eq)[0].frequency_hz, reps)
        found = [np.concatenate([np.asarray(m.frequency_hz) for m in f(cable, eq)]) for f in (fast, dense)]
        error = float(np.max(np.abs(found[0] / found[1] - 1)))
        dense_text = f"{dense_time:.4f}, {dense_time / block:.2f}, {error:.1e}"
    return (f"{n}, {count}+{count}+{torsion}, {planar:.4f}, {spatial:.4f}, {spatial / planar:.2f}, {block:.4f}, "
            f"{dense_text}")


if __name__ == "__main__":
    main()
