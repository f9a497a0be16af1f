"""Benchmark of issue 15: ``flexarm compare`` for both paper arms, 18–162 g.

The target: 3 controllers × 10 payloads × 5 seeds on both paper arms in ≤ 10 s on this
machine. Each arm is one ``flexarm compare ARM --payload 18g:162g:10 --seeds 5
--controller C --workers 2 --no-progress --out …parquet`` run as a subprocess (a fresh
interpreter: imports, kernels loaded from numba's on-disk cache, the Dask cluster's
start, each worker's designs — everything a user waits for). Printed: the wall time of
each command, its own "runs in … s" line, and the sum of the two arms. Then both arms'
scenarios in **one** ``run_sweep`` (one fresh interpreter, one cluster: the start-up
paid once), timed from before the first flexarm import; and the same scenarios with
``run_batch(..., workers=1)`` in one fresh interpreter (serial, no cluster).

    .venv/bin/python benchmarks/compare.py [--controllers nominal,adaptive,zvd] [--seeds 5]
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FLEXARM = Path(sys.executable).with_name("flexarm")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controllers", default="nominal,adaptive,zvd")
    parser.add_argument("--seeds", default="5")
    parser.add_argument("--payload", default="18g:162g:10")
    args = parser.parse_args()
    environment = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    total = 0.0
    with tempfile.TemporaryDirectory() as folder:
        for arm in ("single-mass", "two-mass"):
            out = Path(folder) / f"{arm}.parquet"
            command = [str(FLEXARM), "compare", arm, "--payload", args.payload, "--seeds",
                       args.seeds, "--controller", args.controllers, "--workers", "2",
                       "--no-progress", "--out", str(out)]
            started = time.perf_counter()
            done = subprocess.run(command, capture_output=True, text=True, env=environment,
                                  check=True)
            wall = time.perf_counter() - started
            total += wall
            print(f"{arm}: {wall:.1f} s wall ({done.stdout.splitlines()[0]})")
    print(f"both arms: {total:.1f} s (load average now {os.getloadavg()[0]:.2f})")
    print(f"both arms in one run_sweep: {_one_sweep(args, environment, 'sweep')}")
    print(f"both arms in one serial run_batch: {_one_sweep(args, environment, 'batch')}")


_ONE_SWEEP = """
import time
started = time.perf_counter()
from flexarm.analysis.compare import compare_scenarios
from flexarm.analysis.batch import run_batch
from flexarm.analysis.sweep import parse_range, run_sweep
payloads = parse_range({payload!r}, "kg", "--payload")
scenarios = [s for arm in ("single-mass", "two-mass")
             for s in compare_scenarios(arm, payloads, {controllers!r}.split(","),
                                        seeds=range({seeds}))]
if {how!r} == "sweep":
    table = run_sweep(scenarios, workers=2, progress=False)
else:
    table = run_batch(scenarios, workers=1)
print(f"{{len(table)}} runs, {{int(table['error'].notna().sum())}} failed, "
      f"{{time.perf_counter() - started:.1f}} s")
"""


def _one_sweep(args, environment, how: str) -> str:
    code = _ONE_SWEEP.format(payload=args.payload, controllers=args.controllers,
                             seeds=int(args.seeds), how=how)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=environment, check=True)
    return done.stdout.strip().splitlines()[-1]


if __name__ == "__main__":
    main()
