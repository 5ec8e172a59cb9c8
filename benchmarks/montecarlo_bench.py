"""Monte Carlo throughput: the shipped study (sweeps/monte_carlo.toml: 4 uncertain parameters, n = 30,
4 modes; its per-sample gradients turned off, modes only, as the baseline) at ``--samples`` samples, run by
``jaxcable sweep`` in-process, on a Dask LocalCluster of 1 and of
2 workers, against its baseline, the batched `jaxcable.sweep` of the same samples at the same chunk size in
this process.  Also: the peak memory of each run (largest process), the Dask layer's cost per chunk, and the
time a rerun takes to skip a complete store.

    .venv/bin/python benchmarks/montecarlo_bench.py [--samples 100000] [--chunk-size 1000]
    .venv/bin/python benchmarks/montecarlo_bench.py --per-chunk 20 [--chunk-size 1000]

``--per-chunk R`` measures the Dask layer's cost per chunk alone, interleaved: R rounds, each one chunk
computed in this process and the same chunk on a warm one-worker LocalCluster (the product's settings,
submitted and gathered as `montecarlo_study._chunk_results` does), in alternating order, so both see the
same machine; it prints every round's ratio and their median.

Each ``jaxcable sweep`` runs as a child process; the persistent compilation cache is warmed first, so every
run loads its one program instead of compiling it (as a cluster's workers would after the first).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
JAXCABLE = [sys.executable, "-m", "jaxcable.cli"]


def _study(folder: Path, samples: int, chunk_size: int) -> Path:
    text = (ROOT / "sweeps" / "monte_carlo.toml").read_text()
    text = text.replace("samples = 2000", f"samples = {samples}").replace("chunk_size = 250",
                                                                          f"chunk_size = {chunk_size}")
    # modes only, as the baseline (the shipped study also computes per-sample gradients: ~2x the work)
    text = text.replace("\ngradients = true", "\ngradients = false")
    if "gradients = false" not in text:
        raise SystemExit("sweeps/monte_carlo.toml changed: the benchmark cannot turn its gradients off")
    path = folder / "mc.toml"
    path.write_text(text)
    return path


def _run(args: list[str]) -> tuple[float, dict, int]:
    """Wall time [s], the --json summary and the largest descendant's peak RSS [kB] of one command."""
    wrapper = ("import resource, subprocess, sys; p = subprocess.run(sys.argv[1:], stdout=subprocess.PIPE); "
               "sys.stdout.buffer.write(p.stdout); "
               "print('\\nMAXRSS', resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(p.returncode)")
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", wrapper, *args], capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode:
        raise SystemExit(f"{' '.join(args)} failed: {proc.stderr[-2000:]}")
    body, _, rss = proc.stdout.rpartition("MAXRSS")
    return wall, json.loads(body), int(rss)


def _baseline(study_path: Path, samples: int, chunk_size: int) -> float:
    """The batched sweep of the same samples at the same chunk size, in this process (warm)."""
    import jaxcable as jc
    from jaxcable.io.montecarlo_study import compute_chunk
    try:
        from jaxcable.io.kinds import load_sweep_study as load_study
    except ImportError:  # older checkouts
        from jaxcable.io.study import load_study

    study = load_study(study_path)
    core = {k: study[k] for k in ("distributions", "seed", "sampling", "tension_n", "segment_count", "modes",
                                  "chunk_size", "cable_file", "parameter_names", "gradients")}
    compute_chunk(core, (0, chunk_size))  # warm: compile or load the program
    from jaxcable.analyses.montecarlo import sample_parameters

    values = sample_parameters(study["distributions"], study["seed"], 0, samples, study["sampling"])
    values = {k.split(".", 1)[1]: v for k, v in values.items()}
    cable_file = study["cable_file"]
    tension = cable_file.cable_tension_n(values.pop("tension_n"))
    fields = {name: getattr(cable_file.cable, name) for name in jc.Cable.__dataclass_fields__}
    cable = jc.Cable(**{**fields, **values})
    start = time.perf_counter()
    chunks = ({"batching": jc.Batching(chunk_size=chunk_size)} if hasattr(jc, "Batching")
              else {"chunk_size": chunk_size})  # older checkouts
    result = jc.sweep(cable, tension, study["segment_count"], study["modes"], **chunks)
    np.asarray(result.ok)
    return time.perf_counter() - start


def _cluster_startup(workers: int) -> float:
    """Seconds to start a LocalCluster of ``workers`` processes, connect a client and close both."""
    from distributed import Client, LocalCluster

    start = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        client.run(os.getpid)
    return time.perf_counter() - start


def _per_chunk(rounds: int, chunk_size: int) -> None:
    """Round by round: one chunk in this process and the same chunk on a warm 1-worker LocalCluster."""
    from distributed import Client

    from jaxcable.io.montecarlo_study import _CORE, compute_chunk, local_cluster
    try:
        from jaxcable.io.kinds import load_sweep_study as load_study
    except ImportError:  # older checkouts
        from jaxcable.io.study import load_study

    with tempfile.TemporaryDirectory() as tmp:
        study = load_study(_study(Path(tmp), (rounds + 1) * chunk_size, chunk_size))
    core = {k: study[k] for k in _CORE}
    compute_chunk(core, (0, chunk_size))  # warm: compile or load the program here
    with local_cluster(1) as cluster, Client(cluster) as client:
        start = time.perf_counter()
        client.submit(compute_chunk, core, (0, chunk_size), pure=False).result()  # the worker's first chunk
        print(f"worker's first chunk (import, program from the cache): {time.perf_counter() - start:.2f} s", flush=True)
        ratios = []
        for r in range(rounds):
            bounds = ((r + 1) * chunk_size, (r + 2) * chunk_size)
            times = {}
            for where in (("here", "worker") if r % 2 == 0 else ("worker", "here")):
                start = time.perf_counter()
                if where == "here":
                    compute_chunk(core, bounds)
                else:
                    client.submit(compute_chunk, core, bounds, pure=False).result()
                times[where] = time.perf_counter() - start
            ratios.append(times["worker"] / times["here"])
            print(f"round {r + 1}: in-process {times['here']:.3f} s, worker {times['worker']:.3f} s, "
                  f"ratio {ratios[-1]:.3f}", flush=True)
    print(f"median worker / in-process per chunk of {chunk_size}: {np.median(ratios):.3f} "
          f"(quartiles {np.quantile(ratios, 0.25):.3f} .. {np.quantile(ratios, 0.75):.3f}, {rounds} rounds)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--chunk-size", type=int, default=1000)
    parser.add_argument("--per-chunk", type=int, default=0, metavar="ROUNDS",
                        help="only the interleaved per-chunk cost of one Dask worker, over ROUNDS rounds")
    args = parser.parse_args()
    if args.per_chunk:
        _per_chunk(args.per_chunk, args.chunk_size)
        return 0
    chunks = -(-args.samples // args.chunk_size)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        study = _study(tmp, args.samples, args.chunk_size)
        (tmp / "warm").mkdir()
        warm = _study(tmp / "warm", args.chunk_size, args.chunk_size)  # the same program: fills the cache
        _run([*JAXCABLE, "sweep", str(warm), "--out", str(tmp / "warm"), "--json"])
        baseline = _baseline(study, args.samples, args.chunk_size)
        print(f"baseline: jaxcable.sweep of {args.samples} samples in chunks of {args.chunk_size}: {baseline:.1f} s "
              f"({args.samples / baseline:.0f} samples/s)", flush=True)
        rows = {}
        for label, extra in (("in-process", []), ("1 Dask worker", ["--workers", "1"]),
                             ("2 Dask workers", ["--workers", "2"])):
            out = tmp / label.replace(" ", "_")
            out.mkdir()
            wall, summary, rss = _run([*JAXCABLE, "sweep", str(study), "--out", str(out), "--json", *extra])
            rows[label] = (wall, summary["wall_time_s"], rss)
            print(f"{label:>15}: {wall:7.1f} s wall (study {summary['wall_time_s']:.1f} s), "
                  f"{args.samples / summary['wall_time_s']:.0f} samples/s, peak RSS {rss / 1024:.0f} MiB, "
                  f"study / baseline {summary['wall_time_s'] / baseline:.3f}", flush=True)
            if label == "in-process":
                wall_again, again, _ = _run([*JAXCABLE, "sweep", str(study), "--out", str(out), "--json"])
                print(f"{'resume (done)':>15}: {wall_again:7.1f} s wall (study {again['wall_time_s']:.2f} s) to skip "
                      f"{chunks} complete chunks, {again['computed_chunks']} computed", flush=True)
        in_process = rows["in-process"][1]
        for workers, label in ((1, "1 Dask worker"), (2, "2 Dask workers")):
            startup = _cluster_startup(workers)
            extra = rows[label][1] - in_process
            print(f"{label}: {extra:+.1f} s over in-process ({100 * extra / in_process:+.1f} %); of which "
                  f"starting and closing the cluster {startup:.1f} s; the rest "
                  f"{1000 * (extra - startup) / chunks:+.1f} ms per chunk "
                  f"({100 * (extra - startup) / in_process:+.1f} %)")
    print(f"machine: {os.cpu_count()} cores; ratios from this one run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
