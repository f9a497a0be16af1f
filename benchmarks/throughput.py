"""Benchmark (b): batch throughput in simulated scenario-seconds per wall second, on one
core and on all cores, for a payload × seed grid of each arm (nominal and adaptive).

Includes everything a sweep pays per scenario: loading the arm, the cached nominal design
(once per worker process), the simulation, the run record. Worker start-up (process spawn,
kernel loading from the numba cache) is included in the all-core figure, as a user sees it.

    .venv/bin/python benchmarks/throughput.py [--scenarios N] [--engine compiled|reference]
"""

import argparse
import time

import numpy as np

from flexarm.analysis.batch import Scenario, available_cores, nominal_design, run_batch


def grid(arm: str, count: int) -> list[Scenario]:
    payloads = np.linspace(0.03, 0.16, 8)
    items = []
    seed = 0
    while len(items) < count:
        for payload in payloads:
            for controller in ("nominal", "adaptive"):
                items.append(Scenario(arm, float(payload), controller, seed=seed))
        seed += 1
    return items[:count]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=int, default=3000)
    parser.add_argument("--engine", default="compiled", choices=("compiled", "reference"))
    args = parser.parse_args()
    cores = available_cores()
    for arm in ("single-mass", "two-mass"):
        scenarios = grid(arm, args.scenarios)
        for kind in ("nominal", "adaptive"):
            nominal_design(arm, kind)  # one core: design once, as a worker does
        run_batch(scenarios[:2], workers=1, engine=args.engine)  # kernels loaded
        for workers in sorted({1, cores}):
            startup = 0.0
            if workers > 1:  # process spawn, imports, kernel loading, one design per worker
                start = time.perf_counter()
                run_batch(scenarios[:2 * workers], workers=workers, engine=args.engine,
                          chunk_size=2)
                startup = time.perf_counter() - start
            start = time.perf_counter()
            table = run_batch(scenarios, workers=workers, engine=args.engine)
            wall = time.perf_counter() - start
            simulated = float(table["duration_s"].sum())
            failed = int(table["error"].notna().sum())
            steady = f", {simulated / (wall - startup):6.0f} without the {startup:.1f} s start-up" \
                if workers > 1 else ""
            print(f"{arm:12s} {args.engine:9s} {workers} worker(s): {len(table)} runs, "
                  f"{simulated:.0f} simulated s in {wall:.2f} s wall -> "
                  f"{simulated / wall:6.0f} scenario-s per wall s{steady} ({failed} failed)")


if __name__ == "__main__":
    main()
