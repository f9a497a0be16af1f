"""Benchmark of issue 15: ``flexarm compare`` for both paper arms, 18–162 g.

The target: the comparison of both paper arms over 18–162 g, 3 controllers × 10
payloads × 5 seeds, in ≤ 10 s on this machine. Timed exactly so: the wall time of

    flexarm compare single-mass two-mass --payload 18g:162g:10 --seeds 5
            --controller nominal,adaptive,zvd --no-progress --out …parquet --plot …png

run as a subprocess (a fresh interpreter: imports, kernels loaded from numba's on-disk
cache, the designs, the 300 runs, the Parquet table, the figure — everything a user
waits for), ``--repeat`` times. For comparison, unless ``--target-only``: the same
command with ``--engine dask`` (every run on a 2-worker cluster), and the two arms as
two such commands (the way before one command took both arms). Each line gives the
command's own "runs in … s" line and the load average (2 cores shared with other
developers: timings vary with it).

    .venv/bin/python benchmarks/compare.py [--repeat 3] [--target-only]
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FLEXARM = Path(sys.executable).with_name("flexarm")
ARMS = ("single-mass", "two-mass")
OPTIONS = ["--payload", "18g:162g:10", "--seeds", "5", "--controller", "nominal,adaptive,zvd",
           "--no-progress"]


def _timed(arms, folder: Path, engine: str, environment) -> tuple[float, str]:
    out = folder / f"{'+'.join(arms)}-{engine}.parquet"
    command = [str(FLEXARM), "compare", *arms, *OPTIONS, "--engine", engine, "--out", str(out),
               "--plot", str(out.with_suffix(".png"))]
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env=environment, check=True)
    return time.perf_counter() - started, done.stdout.splitlines()[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--target-only", action="store_true")
    args = parser.parse_args()
    environment = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        for _ in range(args.repeat):
            wall, line = _timed(ARMS, folder, "auto", environment)
            print(f"target, one command: {wall:.1f} s wall ({line}; load "
                  f"{os.getloadavg()[0]:.2f})")
        if args.target_only:
            return
        wall, line = _timed(ARMS, folder, "dask", environment)
        print(f"one command, --engine dask: {wall:.1f} s wall ({line}; load "
              f"{os.getloadavg()[0]:.2f})")
        total = 0.0
        for arm in ARMS:
            wall, line = _timed((arm,), folder, "dask", environment)
            total += wall
            print(f"  {arm} alone, --engine dask: {wall:.1f} s wall ({line})")
        print(f"two commands, --engine dask: {total:.1f} s (load {os.getloadavg()[0]:.2f})")


if __name__ == "__main__":
    main()
