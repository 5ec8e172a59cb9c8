"""Reproducer of the XLA:CPU deadlock of batched 3-D programs (issue 44): fresh processes under a timeout.

Each run is a new Python process that makes the case's call(s) and prints how long it took; a run that does not
finish within ``--timeout`` seconds is counted as a hang (the hung process sits at 0 % CPU in
``BlockUntilReady``; its CPU time is printed to tell a hang from a slow run).  Arms alternate
(ABAB...), so the machine's load is shared fairly between them.

Arms:
  today      this checkout (every dense LAPACK call one matrix at a time: jaxcable.solvers.sequential)
  old        the checkout given by ``--old`` (e.g. a git worktree of 398b99a, before the fix)
  unfixed    the same older checkout with its two workarounds taken out (``--unfixed``: a worktree of
             398b99a with `hang_unfixed.patch` applied), to show that the ``uniform`` and
             ``response64`` cases still trigger the deadlock that the workarounds hid
  minimal    no jaxcable: `xla_lapack_deadlock.py`, four batched QRs in one loop body (the upstream report)

Usage: git worktree add /tmp/old 398b99a &&
       python benchmarks/hang_repro.py --old /tmp/old [--runs 20] [--timeout 240] [--arms today,old] [--case sweep]
       git worktree add /tmp/unfixed 398b99a && git -C /tmp/unfixed apply "$PWD/benchmarks/hang_unfixed.patch" &&
       python benchmarks/hang_repro.py --unfixed /tmp/unfixed --arms today,unfixed --case uniform
Cases: ``sweep`` (jc.spatial_sweep over n = 100, 100, 200, 200 with a z spring: the issue's call) and
``convergence`` (a 3-D convergence study over n = 5, 10, 100, 200 with the same spring) and ``response``
(the slow tier's linearised 3-D response sweep at three tensions, which hung there three times);
``uniform`` (a 3-D sweep of 64 tensions at n = 30 with the subspace searches, four calls: the trigger of
the first workaround, the batch's one segment count compiled in) and ``response64`` (a linearised planar
response sweep of 64 tensions, four calls: the trigger of the second, the hammer and the sensors
compiled in).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# the 3-D chain: `chain=jc.SpatialChain()` here, `model='3d'` in the older checkouts
_SPATIAL = "**({'chain': jc.SpatialChain()} if hasattr(jc, 'SpatialChain') else {'model': '3d'})"
_CASES = {
    "sweep": "jc.spatial_sweep(jc.Cable(right_support_z_stiffness_n_m=2e4), [350, 91.4, 350, 91.4], "
             "[100, 100, 200, 200], count=6, torsion_count=1)",
    "convergence": "jc.convergence_study(jc.Cable(right_support_z_stiffness_n_m=2e4), 350.0, [5, 10, 100, 200], "
                   "count=4, " + _SPATIAL + ")",
}

# the linearised response: `solver=jc.LinearResponse()` here, `linear=True` in the older checkouts
_LINEAR = "**({'solver': jc.LinearResponse()} if hasattr(jc, 'LinearResponse') else {'linear': True})"
_CASES["response"] = (
    "jc.response_sweep(jc.Cable(bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47), [200.0, 300.0, 400.0], "
    "jc.hammer(jc.Cable(bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47), 30, segment=7, peak_n=0.1, "
    "direction='oblique'), 30, jc.Rig(duration_s=1.0, sensor_directions=('vertical', 'horizontal')), "
    + _SPATIAL + ", " + _LINEAR + ")")

_CASES["uniform"] = ("[jc.spatial_sweep(jc.read_cable_file('paper').cable, __import__('numpy').linspace(50.0, "
                     "500.0, 64), 30, count=6, torsion_count=6, method='subspace') for _ in range(4)]")
_CASES["response64"] = (
    "[jc.response_sweep(jc.Cable(bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47), "
    "__import__('numpy').linspace(150.0, 450.0, 64), jc.hammer(jc.Cable(), 30, segment=7, peak_n=0.1), 30, "
    "jc.Rig(duration_s=1.0), " + _LINEAR + ") for _ in range(4)]")




def _script(arm: str, case: str) -> str:
    if arm == "minimal":
        return Path(__file__).with_name("xla_lapack_deadlock.py").read_text()
    return f"import jaxcable as jc\nr = {_CASES[case]}\n"


def _run(arm: str, case: str, timeout: float, cache: str, checkouts: dict) -> tuple[str, float, float]:
    env = dict(os.environ, JAXCABLE_CACHE_DIR=os.path.join(cache, arm), PYTHONUNBUFFERED="1",
               JAXCABLE_STALL_S="0")
    if arm in checkouts:  # the older checkouts ("old", "unfixed") are imported from their folders
        env["PYTHONPATH"] = checkouts[arm]
    start = time.perf_counter()
    process = subprocess.Popen([sys.executable, "-c", _script(arm, case)], env=env, cwd=cache,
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
    parser.add_argument("--arms", default="today,old")
    parser.add_argument("--old", help="the older checkout, for the 'old' arm")
    parser.add_argument("--unfixed", help="the older checkout without its workarounds, for the 'unfixed' arm")
    parser.add_argument("--case", default="sweep", choices=sorted(_CASES))
    args = parser.parse_args()
    arms = args.arms.split(",")
    tally = {arm: {"ok": 0, "hang": 0, "other": 0} for arm in arms}
    checkouts = {"old": args.old, "unfixed": args.unfixed}
    with tempfile.TemporaryDirectory() as cache:
        for i in range(args.runs):
            for arm in arms:
                outcome, wall, cpu = _run(arm, args.case, args.timeout, cache, checkouts)
                key = outcome if outcome in ("ok", "hang") else "other"
                tally[arm][key] += 1
                print(f"run {i + 1:3d} {arm:8s} {outcome:6s} {wall:7.1f} s wall"
                      + (f", {cpu:.1f} s CPU when killed" if outcome == "hang" else ""), flush=True)
    for arm, counts in tally.items():
        print(f"{arm:8s} {counts['ok']} completed, {counts['hang']} hung, {counts['other']} failed "
              f"of {args.runs} ({args.case}, timeout {args.timeout:.0f} s)")


if __name__ == "__main__":
    main()
