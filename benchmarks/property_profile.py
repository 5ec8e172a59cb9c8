"""The long profile of the sweep property tests (tests/test_sweep_properties.py): the same test with many
more hypothesis examples than CI runs, and the statistics of what it drew (how many configurations
failed, and that each failure had a reason).

    .venv/bin/python benchmarks/property_profile.py [--examples 1000]
"""

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=1000, help="hypothesis examples (batches of 6)")
    args = parser.parse_args()
    env = {**os.environ, "JAXCABLE_PROPERTY_EXAMPLES": str(args.examples)}
    start = time.perf_counter()
    run = subprocess.run([sys.executable, "-m", "pytest", "-n", "0", "-q", "-p", "no:cacheprovider",
                          "--hypothesis-show-statistics", "tests/test_sweep_properties.py"],
                         cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    print(run.stdout[-4000:])
    print(f"{args.examples} examples ({6 * args.examples} configurations) in {wall:.1f} s, rc {run.returncode}")
    return run.returncode


if __name__ == "__main__":
    sys.exit(main())
