"""Wall time of ``jaxcable`` commands in fresh processes: without the persistent compilation cache (the
baseline: every call compiles), and with it, first call (empty cache) and second call (cache filled by the
first).  Each command runs in a new Python process, as a user types it.

Targets (issue 11, 2-core CI machine): second `modes` <= 3 s, second `simulate` (2 s, n = 30) <= 4 s,
second `calibrate sweeps/calibrate_table3.toml` <= 20 s.

Run: .venv/bin/python benchmarks/cli_latency.py [--skip-calibrate]
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
COMMANDS = {
    "modes": ["modes", "--tension", "350", "--json"],
    "simulate": ["simulate", "--tension", "350", "--segments", "30", "--duration", "2", "--json"],
    "calibrate": ["calibrate", str(ROOT / "sweeps" / "calibrate_table3.toml"), "--json", "--quiet"],
}


def wall(args, env, out_dir) -> float:
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "jaxcable.cli", *args, *(["--out", out_dir] if args[0] == "calibrate"
                                                                          else [])],
                          env=env, capture_output=True, text=True, cwd=out_dir)
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed: {done.stderr.strip()}")
    return elapsed


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-calibrate", action="store_true")
    options = parser.parse_args()
    print(f"# {platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}")
    print("| command | no cache [s] | first call [s] | second call [s] | no cache / second |")
    print("|---|---|---|---|---|")
    base = {k: v for k, v in os.environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR", "JAXCABLE_CACHE_DIR")}
    for name, args in COMMANDS.items():
        if name == "calibrate" and options.skip_calibrate:
            continue
        folder = tempfile.mkdtemp(prefix="jaxcable-latency-")
        try:
            cold = wall(args, {**base, "JAXCABLE_NO_CACHE": "1"}, folder)
            cached = {**base, "JAXCABLE_CACHE_DIR": os.path.join(folder, "cache")}
            first = wall(args, cached, folder)
            second = wall(args, cached, folder)
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        print(f"| {name} | {cold:.1f} | {first:.1f} | {second:.1f} | {cold / second:.1f} |", flush=True)


if __name__ == "__main__":
    main()
