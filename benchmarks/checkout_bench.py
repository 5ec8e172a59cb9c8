"""This checkout against another one (a previous commit), side by side: steady and first-call times of a
1,000-tension `sweep` and of `solve_modes`, the `paper` cable, 6 modes, n = 30, XLA defaults, no cache.

Each measurement runs in a fresh process, the two checkouts alternately (``--rounds`` times), so both see
the same machine; ratios are printed at the end.  The other checkout is imported through PYTHONPATH.

Run: git worktree add /tmp/old REV && .venv/bin/python benchmarks/checkout_bench.py --old /tmp/old
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

_MEASURE = r"""
import json, os, statistics, time
os.environ["JAXCABLE_NO_CACHE"] = "1"; os.environ["JAXCABLE_NO_STORED_PROGRAMS"] = "1"
import jax, numpy as np, jaxcable as jc
cable = jc.read_cable_file("paper").cable
tensions = np.linspace(50.0, 500.0, 1000)
start = time.perf_counter(); result = jc.sweep(cable, tensions, 30, 6); first_sweep = time.perf_counter() - start
steady_sweep = []
for _ in range(3):
    start = time.perf_counter(); jc.sweep(cable, tensions, 30, 6); steady_sweep.append(time.perf_counter() - start)
start = time.perf_counter(); jax.block_until_ready(jc.solve_modes(cable, 350.0, 30, 6))
first_modes = time.perf_counter() - start
steady_modes = []
for k in range(20):
    start = time.perf_counter(); jax.block_until_ready(jc.solve_modes(cable, 350.0 + 1e-3 * k, 30, 6))
    steady_modes.append(time.perf_counter() - start)
print(json.dumps({"first sweep [s]": first_sweep, "steady sweep [s]": min(steady_sweep),
                  "first solve_modes [s]": first_modes,
                  "steady solve_modes [ms]": 1e3 * statistics.median(steady_modes),
                  "frequency_hz": np.asarray(result.modes.frequency_hz)[500, :3].tolist()}))
"""


def _run(path: str | None) -> dict:
    env = dict(os.environ)
    if path:
        env["PYTHONPATH"] = path
    out = subprocess.run([sys.executable, "-c", _MEASURE], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", required=True, help="the other checkout's root folder")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    runs = {"old": [], "new": []}
    for round_ in range(args.rounds):
        for label, path in (("old", args.old), ("new", None)):
            runs[label].append(_run(path))
            print(f"round {round_ + 1} {label}: {runs[label][-1]}", flush=True)
    print(f"\n{'case':<24} {'old':>22} {'new':>22} {'new/old':>8}")
    for key in runs["old"][0]:
        if key == "frequency_hz":
            continue
        old, new = ([r[key] for r in runs[label]] for label in ("old", "new"))
        print(f"{key:<24} {', '.join(f'{v:.3g}' for v in old):>22} {', '.join(f'{v:.3g}' for v in new):>22} "
              f"{statistics.median(new) / statistics.median(old):>8.2f}")
    same = all(r["frequency_hz"] == runs["old"][0]["frequency_hz"] for r in runs["old"] + runs["new"])
    print(f"frequencies at the 500th tension identical in every run: {same}")


if __name__ == "__main__":
    main()
