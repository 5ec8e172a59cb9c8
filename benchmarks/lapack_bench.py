"""What running the LAPACK calls one configuration at a time (`jaxcable.solvers.sequential`) costs: this
checkout against an older one, side by side, steady times of the batched programs it changed.

Cases (the `paper` cable, n = 30, no compilation cache): the planar and the 3-D 1,000-tension sweeps
(6 modes; 3-D with 2 torsional), the issue-44 3-D sweep over n = 100, 100, 200, 200, and the linearised
3-D response sweep at 3 tensions (1 s, both channels).  Each round runs every case once in a fresh
process per checkout, the checkouts alternately; the median per-case ratio (this / old) is printed, and
the largest relative difference of the results between the checkouts.  A case that does not finish
within ``--timeout`` seconds counts as hung (the old checkout deadlocks on some of them).

Run: git worktree add /tmp/old 398b99a && .venv/bin/python benchmarks/lapack_bench.py --old /tmp/old
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

_MEASURE = r"""
import json, os, sys, time
os.environ["JAXCABLE_NO_CACHE"] = "1"; os.environ["JAXCABLE_NO_STORED_PROGRAMS"] = "1"
import jax, numpy as np, jaxcable as jc
case = sys.argv[1]
cable = jc.read_cable_file("paper").cable
tensions = np.linspace(50.0, 500.0, 1000)
def run():
    if case == "planar sweep":
        r = jc.sweep(cable, tensions, 30, 6); return np.asarray(r.modes.frequency_hz)
    if case == "3-D sweep":
        r = jc.spatial_sweep(cable, tensions, 30, count=6, torsion_count=2)
        return np.concatenate([np.asarray(r.in_plane.frequency_hz), np.asarray(r.out_of_plane.frequency_hz)], 1)
    if case == "3-D sweep, n = 100 .. 200":
        r = jc.spatial_sweep(jc.Cable(right_support_z_stiffness_n_m=2e4), [350, 91.4, 350, 91.4],
                             [100, 100, 200, 200], count=6, torsion_count=1)
        return np.asarray(r.out_of_plane.frequency_hz)
    damped = jc.Cable(bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47)
    hit = jc.hammer(damped, 30, segment=7, peak_n=0.1, direction="oblique")
    rig = jc.Rig(duration_s=1.0, sensor_directions=("vertical", "horizontal"))
    linear = {"solver": jc.LinearResponse()} if hasattr(jc, "LinearResponse") else {"linear": True}  # older checkouts
    spatial = {"chain": jc.SpatialChain()} if hasattr(jc, "SpatialChain") else {"model": "3d"}  # older checkouts
    r = jc.response_sweep(damped, [200.0, 300.0, 400.0], hit, 30, rig, **spatial, **linear)
    return np.asarray(r.acceleration_m_s2)
values = run()
times = []
for _ in range(3):
    start = time.perf_counter(); run(); times.append(time.perf_counter() - start)
print(json.dumps({"steady [s]": min(times), "values": np.nan_to_num(values).ravel().tolist()}))
"""

CASES = ("planar sweep", "3-D sweep", "3-D sweep, n = 100 .. 200", "3-D response sweep")


def _measure(root: str, case: str, timeout: float):
    env = dict(os.environ, PYTHONPATH=root)
    try:
        done = subprocess.run([sys.executable, "-c", _MEASURE, case], env=env, capture_output=True, text=True,
                              timeout=timeout, cwd=root)
    except subprocess.TimeoutExpired:
        return None
    if done.returncode != 0:
        raise RuntimeError(f"{root} {case}: {done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--old", required=True, help="a checkout of the older commit (git worktree)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--timeout", type=float, default=300.0)
    parser.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of: {', '.join(CASES)}")
    args = parser.parse_args()
    cases = [c.strip() for c in args.cases.split(",")]
    unknown = sorted(set(cases) - set(CASES))
    if unknown:
        parser.error(f"--cases: unknown {unknown[0]!r}")
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    ratios = {case: [] for case in cases}
    for r in range(args.rounds):
        for case in cases:
            new, old = _measure(here, case, args.timeout), _measure(args.old, case, args.timeout)
            line = f"round {r + 1} {case:28s} this {_shown(new)}  old {_shown(old)}"
            if new and old:
                ratios[case].append(new["steady [s]"] / old["steady [s]"])
                a, b = (json_array(x["values"]) for x in (new, old))
                scale = max(max(abs(v) for v in b), 1e-300)
                worst = max(abs(x - y) for x, y in zip(a, b, strict=True)) / scale
                line += f"  ratio {ratios[case][-1]:.3f}  max |diff| / max |old| {worst:.1e}"
            print(line, flush=True)
    for case, values in ratios.items():
        if values:
            print(f"{case:28s} median ratio this / old {statistics.median(values):.3f} over {len(values)} rounds")


def json_array(values):
    return [float(v) for v in values]


def _shown(result) -> str:
    return "HUNG   " if result is None else f"{result['steady [s]']:7.3f} s"


if __name__ == "__main__":
    main()
