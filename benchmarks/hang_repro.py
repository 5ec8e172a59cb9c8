"""Reproducer of the XLA:CPU deadlock of batched 3-D programs (issue 44): fresh processes under a timeout.

Each run is a new Python process that makes one call and prints how long it took; a run that does not
finish within ``--timeout`` seconds is counted as a hang (the hung process sits at 0 % CPU in
``BlockUntilReady``; its CPU time is printed to tell a hang from a slow run).  Arms alternate
(ABAB...), so the machine's load is shared fairly between them.

Arms:
  today      jaxcable as it is (the subspace iteration's QR and eigh one configuration at a time)
  batched    the subspace iteration's QR and eigh as plain batched LAPACK calls (the code before the fix)
  minimal    `--minimal`: no jaxcable, two independent batched QRs in one program (the upstream report)

Usage: python benchmarks/hang_repro.py [--runs 20] [--timeout 240] [--arms today,batched] [--case sweep]
Cases: ``sweep`` (jc.spatial_sweep over n = 100, 100, 200, 200 with a z spring: the issue's call) and
``convergence`` (a 3-D convergence study over n = 5, 10, 200).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

_CASES = {
    "sweep": "jc.spatial_sweep(jc.Cable(right_support_z_stiffness_n_m=2e4), [350, 91.4, 350, 91.4], "
             "[100, 100, 200, 200], count=6, torsion_count=1)",
    "convergence": "jc.convergence_study(jc.Cable(), 350.0, [5, 10, 200], count=4, model='3d')",
}

_PATCH = """
import jax.numpy as jnp
import jaxcable.solvers.sequential as s
s._qr = jnp.linalg.qr
s._eigh = jnp.linalg.eigh
"""

# Two independent batched QRs of a size that jaxlib splits across the thread pool, inside one loop.
_MINIMAL = """
import jax, jax.numpy as jnp
jax.config.update("jax_enable_x64", True)
@jax.jit
def f(a, b):
    def body(i, c):
        x, y = c
        return jnp.linalg.qr(x)[0] + 1e-3 * i, jnp.linalg.qr(y)[0] - 1e-3 * i
    return jax.lax.fori_loop(0, 200, body, (a, b))
a = jax.random.normal(jax.random.key(0), (8, 600, 12))
jax.block_until_ready(f(a, 2.0 * a))
"""


def _script(arm: str, case: str) -> str:
    if arm == "minimal":
        return _MINIMAL
    return "import jaxcable as jc\n" + (_PATCH if arm == "batched" else "") + f"r = {_CASES[case]}\n"


def _run(arm: str, case: str, timeout: float, cache: str) -> tuple[str, float, float]:
    env = dict(os.environ, JAXCABLE_CACHE_DIR=os.path.join(cache, arm), PYTHONUNBUFFERED="1")
    start = time.perf_counter()
    process = subprocess.Popen([sys.executable, "-c", _script(arm, case)], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _, err = process.communicate(timeout=timeout)
        outcome = "ok" if process.returncode == 0 else f"exit {process.returncode}: {err.strip()[-200:]}"
        cpu = float("nan")
    except subprocess.TimeoutExpired:
        with open(f"/proc/{process.pid}/stat") as stat:  # utime + stime of the hung process, in ticks
            fields = stat.read().rsplit(")", 1)[1].split()
        cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        process.kill()
        process.communicate()
        outcome = "hang"
    return outcome, time.perf_counter() - start, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=20, help="runs per arm")
    parser.add_argument("--timeout", type=float, default=240.0, help="seconds before a run counts as hung")
    parser.add_argument("--arms", default="today,batched")
    parser.add_argument("--case", default="sweep", choices=sorted(_CASES))
    args = parser.parse_args()
    arms = args.arms.split(",")
    tally = {arm: {"ok": 0, "hang": 0, "other": 0} for arm in arms}
    with tempfile.TemporaryDirectory() as cache:
        for i in range(args.runs):
            for arm in arms:
                outcome, wall, cpu = _run(arm, args.case, args.timeout, cache)
                key = outcome if outcome in ("ok", "hang") else "other"
                tally[arm][key] += 1
                print(f"run {i + 1:3d} {arm:8s} {outcome:6s} {wall:7.1f} s wall"
                      + (f", {cpu:.1f} s CPU when killed" if outcome == "hang" else ""), flush=True)
    for arm, counts in tally.items():
        print(f"{arm:8s} {counts['ok']} completed, {counts['hang']} hung, {counts['other']} failed "
              f"of {args.runs} ({args.case}, timeout {args.timeout:.0f} s)")


if __name__ == "__main__":
    main()
