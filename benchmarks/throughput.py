"""Benchmark (b): batch throughput in simulated scenario-seconds per wall second.

The scenarios: the two-mass arm, ``--payloads`` tip masses from 20 g to 200 g (evenly
spaced, both included) × the nominal and the adaptive controller (default 500 × 2 =
1000 runs; nominal runs simulate 1.6 s, adaptive 4.9 s), seed 0, the default noise and
friction — exactly the grid of ``flexarm sweep two-mass --payload 20g:200g:P
--controller nominal,adaptive``. Everything a sweep pays per scenario is included: the
arm, the cached nominal design (once per worker process), the run, the run record.

- ``run_batch`` on 1 worker (in the calling process) and on 2 (a process pool):
  **steady state** — the processes already hold the kernels and both designs (for 2
  workers: a persistent pool warmed by one run of each controller per worker, then the
  chunks ``run_batch`` would submit, ``run_chunk`` each); and **with start-up** — one
  ``run_batch`` call in a fresh interpreter (imports, kernel loading from numba's cache,
  designs, worker spawning), timed inside it from before its first flexarm import;
- ``flexarm.analysis.sweep.run_sweep`` on a Dask ``LocalCluster`` of 2 single-threaded
  workers: steady state (the cluster started and warmed beforehand, its address passed
  as ``scheduler=``), and the CLI ``flexarm sweep ... --no-progress --out …parquet`` as a
  subprocess (wall time as a user sees it, and its own summary line).

``--profile N``: a cProfile summary (top 15 by cumulative and by own time) of ``run_chunk``
over N scenarios spread over the grid, in this process, warm — what one run costs in a
worker.

    .venv/bin/python benchmarks/throughput.py [--payloads P] [--workers 1,2] [--no-dask] [--no-cli]
                                              [--profile N]
"""

import argparse
import cProfile
import io
import json
import logging
import math
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
import multiprocessing
import pstats
from pathlib import Path

from flexarm.analysis.batch import records_frame, run_batch, run_chunk
from flexarm.analysis.sweep import parse_range, run_sweep, scenario_grid

ARM = "two-mass"
KINDS = ("nominal", "adaptive")


def scenarios(payloads: int) -> list:
    return scenario_grid(ARM, parse_range(f"20g:200g:{payloads}", "kg", "--payload"), list(KINDS))


def warm(pause: float = 0.0) -> int:
    """In a worker: import, load the kernels, design both controllers; its pid."""
    from flexarm.analysis.batch import Scenario, run_chunk

    run_chunk([Scenario(ARM, 0.1, kind) for kind in KINDS])
    time.sleep(pause)  # keep this worker busy so that the next warm-up goes to another
    return os.getpid()


def line(label: str, workers: int, table, wall: float, extra: str = "") -> str:
    simulated = float(table["duration_s"].sum())
    failed = int(table["error"].notna().sum())
    per_run = float(table["wall_time_s"].mean()) * 1e3
    return (f"{label:28s} {workers:2d} {len(table):6d} {simulated:9.0f} {wall:8.2f} "
            f"{simulated / wall:9.0f} {per_run:9.2f} {failed:4d}{extra}")


def header() -> str:
    return (f"{'':28s} {'w':>2s} {'runs':>6s} {'sim s':>9s} {'wall s':>8s} {'sim s/s':>9s} "
            f"{'ms/run*':>9s} {'fail':>4s}")


FRESH = r"""
import json, sys, time
t0 = time.perf_counter()
from flexarm.analysis.batch import run_batch
from flexarm.analysis.sweep import parse_range, scenario_grid
items = scenario_grid("two-mass", parse_range(f"20g:200g:{sys.argv[1]}", "kg", "--payload"),
                      ["nominal", "adaptive"])
table = run_batch(items, workers=int(sys.argv[2]))
wall = time.perf_counter() - t0
table.to_pickle(sys.argv[3])
print(json.dumps({"wall": wall}))
"""


def fresh_batch(payloads: int, workers: int, env: dict):
    import pandas as pd

    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "table.pkl")
        start = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", FRESH, str(payloads), str(workers), path],
                             env=env, check=True, capture_output=True, text=True).stdout
        process = time.perf_counter() - start
        wall = json.loads(out.strip().splitlines()[-1])["wall"]
        return pd.read_pickle(path), wall, process


def pool_steady(items, workers: int):
    context = multiprocessing.get_context("spawn")  # as run_batch
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as executor:
        pids = {f.result() for f in [executor.submit(warm, 1.0) for _ in range(workers)]}
        if len(pids) != workers:
            print(f"  (warning: the warm-up reached {len(pids)} of {workers} workers)")
        size = max(1, math.ceil(len(items) / (4 * workers)))  # run_batch's default chunks
        chunks = [items[i:i + size] for i in range(0, len(items), size)]
        start = time.perf_counter()
        futures = [executor.submit(run_chunk, chunk) for chunk in chunks]
        table = records_frame([r for f in futures for r in f.result()])
        return table, time.perf_counter() - start


def dask_steady(items, workers: int):
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=None, silence_logs=logging.ERROR)
    try:
        with Client(cluster, set_as_default=False) as client:
            client.run(warm)  # on every worker
        start = time.perf_counter()
        table = run_sweep(items, scheduler=cluster.scheduler_address, progress=False)
        return table, time.perf_counter() - start
    finally:
        cluster.close()


def profile(items) -> None:
    run_chunk(items[:4])  # kernels loaded, both designs cached
    start = time.perf_counter()
    records = run_chunk(items)
    wall = time.perf_counter() - start
    simulated = sum(r["duration_s"] for r in records)
    print(f"run_chunk of {len(items)} scenarios, warm, no profiler: {wall:.3f} s, "
          f"{wall / len(items) * 1e3:.2f} ms per run, {simulated / wall:.0f} sim s per wall s")
    profiler = cProfile.Profile()
    profiler.enable()
    run_chunk(items)
    profiler.disable()
    for order in ("cumulative", "tottime"):
        text = io.StringIO()
        pstats.Stats(profiler, stream=text).sort_stats(order).print_stats(15)
        body = [x for x in text.getvalue().splitlines() if x.strip()]
        start_at = next(i for i, x in enumerate(body) if "ncalls" in x)
        print(f"\ncProfile, top 15 by {order} time (the profiler inflates Python-side costs):")
        print("  " + body[0].strip())
        for x in body[start_at:]:
            print(x)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--payloads", type=int, default=500,
                        help="tip masses 20 g…200 g; runs = 2 × this (default 500)")
    parser.add_argument("--workers", default="1,2", help="comma list (default 1,2)")
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask steady state")
    parser.add_argument("--no-cli", action="store_true", help="skip the flexarm sweep CLI")
    parser.add_argument("--profile", type=int, default=0, metavar="N",
                        help="only profile run_chunk over N scenarios of the grid (warm)")
    args = parser.parse_args()
    if args.profile:
        items = scenarios(args.payloads)
        profile(items[::max(1, len(items) // args.profile)][:args.profile])
        return
    items = scenarios(args.payloads)
    worker_counts = [int(w) for w in args.workers.split(",")]
    env = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))

    print(f"{len(items)} two-mass runs: payload 20-200 g x {', '.join(KINDS)}")
    print(header())
    run_batch(items[:4], workers=1)  # this process: kernels loaded, both designs cached
    for workers in worker_counts:
        if workers == 1:
            start = time.perf_counter()
            table = run_batch(items, workers=1)
            print(line("run_batch steady", 1, table, time.perf_counter() - start))
        else:
            table, wall = pool_steady(items, workers)
            print(line("run_batch steady (warm pool)", workers, table, wall))
        table, wall, process = fresh_batch(args.payloads, workers, env)
        print(line("run_batch with start-up", workers, table, wall,
                   f"   (process {process:.2f} s incl. interpreter)"))
    if not args.no_dask:
        workers = max(worker_counts)
        table, wall = dask_steady(items, workers)
        print(line("run_sweep (Dask) steady", workers, table, wall))
    if not args.no_cli:
        workers = max(worker_counts)
        with tempfile.TemporaryDirectory() as folder:
            out = Path(folder) / "sweep.parquet"
            command = ["flexarm", "sweep", ARM, "--payload", f"20g:200g:{args.payloads}",
                       "--controller", ",".join(KINDS), "--workers", str(workers),
                       "--no-progress", "--out", str(out)]
            executable = Path(sys.executable).with_name("flexarm")
            start = time.perf_counter()
            done = subprocess.run([str(executable), *command[1:]], env=env, check=True,
                                  capture_output=True, text=True)
            wall = time.perf_counter() - start
            import pandas as pd

            table = pd.read_parquet(out)
            print(line("flexarm sweep CLI (all in)", workers, table, wall))
            summary = [x for x in done.stdout.splitlines() if " runs in " in x]
            print(f"  $ {' '.join(command[:-1])} /tmp/x.parquet")
            print(f"  its summary: {summary[0] if summary else done.stdout.strip()}")
    print("* ms/run: mean wall_time_s of the records (the run in its worker: arm, "
          "simulate, run record; the first run per process and kind also the design)")


if __name__ == "__main__":
    main()
