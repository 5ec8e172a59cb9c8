"""Issue 40's two checks against the pre-redesign commit, side by side in one run: the results unchanged
(the worst relative difference per quantity, to be within 1e-9) and no slower (the median of the paired
new / old time ratios, to be within 1.05).

Quantities, the `paper` cable: the modes at n = 30 (frequencies, damping ratios, shapes) and n = 2,000
(frequencies), a 1,000-tension planar `sweep` and 3-D `spatial_sweep` (each family's frequencies), the
2 s hammer records with each integrator and the linearised response (the sensors' accelerations), and a
calibration to Table 3 (one start, n = 12: the fitted values).  Each arm runs in a fresh process with no
cache, the two checkouts alternately (``--rounds`` times); the other checkout is imported through
PYTHONPATH, and each calls the API its version has (``substeps``, ``solver=LinearResponse()`` against
``linear=True``, ``fit=Fit(...)`` against ``starts=``).

Run: git worktree add /tmp/pre ef7b9c8 && .venv/bin/python benchmarks/redesign_bench.py --old /tmp/pre
(ef7b9c8 is the last commit before issue 40's first change.)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

import numpy as np

_MEASURE = r"""
import json, os, time
os.environ["JAXCABLE_NO_CACHE"] = "1"; os.environ["JAXCABLE_NO_STORED_PROGRAMS"] = "1"
import jax, numpy as np, jaxcable as jc

cable = jc.read_cable_file("paper").cable
damped = jc.Cable(bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47)
values, times = {}, {}

def timed(name, call, repeats=3):
    jax.block_until_ready(call())  # compile
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter(); out = jax.block_until_ready(call()); best = min(best, time.perf_counter() - start)
    times[name] = best
    return out

res = timed("modes n = 30", lambda: jc.solve_modes(cable, 350.0, 30, 6), 20)
values["modes n = 30: frequency_hz"] = res.modes.frequency_hz
values["modes n = 30: damping_ratio"] = res.modes.damping_ratio
values["modes n = 30: |shapes|"] = np.abs(np.asarray(res.modes.shapes))
res = timed("modes n = 2,000", lambda: jc.solve_modes(cable, 350.0, 2000, 6))
values["modes n = 2,000: frequency_hz"] = res.modes.frequency_hz
tensions = np.linspace(50.0, 500.0, 1000)
sw = timed("sweep, 1,000 tensions", lambda: jc.sweep(cable, tensions, 30, 6).modes.frequency_hz, 2)
values["sweep: frequency_hz"] = sw
sp = timed("spatial_sweep, 1,000 tensions", lambda: jc.spatial_sweep(cable, tensions, 30, count=6, torsion_count=2), 2)
for family in ("in_plane", "out_of_plane", "torsional"):
    values[f"spatial_sweep: {family} frequency_hz"] = getattr(sp, family).frequency_hz
ham = jc.hammer(damped, 30, segment=7, peak_n=1.0)
linear = {"solver": jc.LinearResponse()} if hasattr(jc, "LinearResponse") else {"linear": True}
for name, options in (("generalised-alpha", {"solver": jc.GeneralisedAlpha()}),
                      ("exponential", {"solver": jc.ExponentialRK2()}), ("linearised", linear)):
    record = lambda o=options: jc.time_response(damped, 350.0, ham, 30, **o).acceleration_m_s2  # noqa: E731
    r = timed(f"2 s hammer record, {name}", record)
    values[f"hammer record, {name}: acceleration"] = r
data = jc.table3()
free = ("axial_stiffness_n", "tension_scale", "mass_damping_1_s")
fit = {"fit": jc.Fit(starts=1)} if hasattr(jc, "Fit") else {"starts": 1}
start = time.perf_counter()
cal = jc.calibrate(cable, data, free, segment_count=12, **fit)
times["calibration (first call, compile included)"] = time.perf_counter() - start
values["calibration: values"] = cal.values
print(json.dumps({"values": {k: np.asarray(v, dtype=float).tolist() for k, v in values.items()}, "times": times}))
"""


def _run(path: str | None) -> dict:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    if path:
        env["PYTHONPATH"] = path
    out = subprocess.run([sys.executable, "-c", _MEASURE], env=env, capture_output=True, text=True, check=True,
                         cwd="/tmp")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _worst(new, old) -> float:
    """The largest relative difference over the finite entries (relative to the entry, or to the largest
    entry's magnitude where the entry is ~0)."""
    a, b = np.asarray(new, dtype=float), np.asarray(old, dtype=float)
    if a.shape != b.shape:
        return float("inf")
    scale = np.maximum(np.abs(b), 1e-6 * np.nanmax(np.abs(b)))
    finite = np.isfinite(a) & np.isfinite(b)
    if not np.array_equal(np.isfinite(a), np.isfinite(b)):
        return float("inf")
    return float(np.max(np.abs(a - b)[finite] / scale[finite])) if finite.any() else 0.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", required=True, help="the pre-redesign checkout's root folder")
    parser.add_argument("--new", default=None, help="this checkout's root (default: the installed jaxcable)")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    runs = {"old": [], "new": []}
    for round_ in range(args.rounds):
        order = (("old", args.old), ("new", args.new)) if round_ % 2 == 0 else (("new", args.new), ("old", args.old))
        for label, path in order:
            runs[label].append(_run(path))
            print(f"round {round_ + 1} {label}: " + json.dumps(runs[label][-1]["times"]), flush=True)
    print(f"\n{'quantity':<52} {'worst relative difference':>26}")
    for key, old in runs["old"][0]["values"].items():
        print(f"{key:<52} {_worst(runs['new'][0]['values'][key], old):>26.2e}")
    print(f"\n{'case':<48} {'old [s]':>9} {'new [s]':>9} {'new/old (median of pairs)':>27}")
    for key in runs["old"][0]["times"]:
        ratios = [n["times"][key] / o["times"][key] for n, o in zip(runs["new"], runs["old"], strict=True)]
        old_t = statistics.median(o["times"][key] for o in runs["old"])
        new_t = statistics.median(n["times"][key] for n in runs["new"])
        print(f"{key:<48} {old_t:>9.3f} {new_t:>9.3f} {statistics.median(ratios):>27.3f}")


if __name__ == "__main__":
    main()
