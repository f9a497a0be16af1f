"""Benchmark (issue 12): the wall time of the whole ``flexarm design`` command, and where it
goes, for the example beam (examples/distributed-beam.toml: 10 lumps), the same beam in
100 lumps, and the two-mass preset. Target: ≤ 2 s for any arm on this machine.

- **command**: ``python -m flexarm.cli design ARM`` in a fresh interpreter, ``--repeat``
  times (after one untimed run that fills the caches: numba's, pint's), min / median /
  max of the wall time, the load average before each (the 2 cores are shared), and the
  child's CPU time (user + system: less sensitive to the other jobs than the wall time);
- **split**: one fresh interpreter timing its own parts: ``import flexarm.cli``, the
  modules the design imports (python-control, scipy, numba, flexarm's), ``load_arm``
  (pint and its registry for an arm file), ``build_controller`` (its first call loads
  the estimator's kernels from numba's cache), ``design_report`` and its formatting.

    PYTHONPATH=src .venv/bin/python benchmarks/design_startup.py [--repeat N] [--lumps N]
"""

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

EXAMPLE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "examples",
                       "distributed-beam.toml")

SPLIT = r"""
import contextlib, io, json, sys, time
t0 = time.perf_counter()
import flexarm.cli
t1 = time.perf_counter()
from flexarm.analysis.design_report import design_report, format_report
from flexarm.control.design import build_controller
from flexarm.model.presets import load_arm
t2 = time.perf_counter()
arm = load_arm(sys.argv[1])
t3 = time.perf_counter()
controller = build_controller(arm, "adaptive")
t4 = time.perf_counter()
format_report(design_report(arm, controller))
t5 = time.perf_counter()
print(json.dumps({"import flexarm.cli": t1 - t0, "design's imports": t2 - t1,
                  "load_arm": t3 - t2, "build_controller": t4 - t3, "design_report": t5 - t4}))
"""


def load() -> float:
    return os.getloadavg()[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per arm (default 5)")
    parser.add_argument("--lumps", type=int, default=100,
                        help="lumps of the second copy of the example beam (default 100)")
    args = parser.parse_args()
    env = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    with open(EXAMPLE) as f:
        text = f.read()
    if "\nlumps = 10 " not in text:
        raise SystemExit(f"{EXAMPLE}: expected a line 'lumps = 10 ...'")
    with tempfile.TemporaryDirectory(prefix="flexarm-design-") as tmp:
        many = os.path.join(tmp, f"beam-{args.lumps}.toml")
        with open(many, "w") as f:
            f.write(text.replace("\nlumps = 10 ", f"\nlumps = {args.lumps} "))
        arms = {"example beam (10 lumps)": EXAMPLE, f"example beam ({args.lumps} lumps)": many,
                "two-mass preset": "two-mass"}
        print(f"`flexarm design ARM`, fresh interpreter, {args.repeat} runs after one untimed:")
        print("| arm | min s | median s | max s | CPU s, min | load average (1 min) |")
        print("|---|---|---|---|---|---|")
        for name, arm in arms.items():
            command = [sys.executable, "-m", "flexarm.cli", "design", arm]
            subprocess.run(command, env=env, capture_output=True, check=True)
            times, cpus, loads = [], [], []
            for _ in range(args.repeat):
                loads.append(load())
                before = resource.getrusage(resource.RUSAGE_CHILDREN)
                start = time.perf_counter()
                subprocess.run(command, env=env, capture_output=True, check=True)
                times.append(time.perf_counter() - start)
                after = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
            print(f"| {name} | {min(times):.2f} | {statistics.median(times):.2f} | "
                  f"{max(times):.2f} | {min(cpus):.2f} | {min(loads):.2f}–{max(loads):.2f} |")
        print()
        print("split, one fresh interpreter each (s):")
        for name, arm in arms.items():
            before = load()
            out = subprocess.run([sys.executable, "-c", SPLIT, arm], env=env, check=True,
                                 capture_output=True, text=True).stdout
            parts = json.loads(out.strip().splitlines()[-1])
            print(f"  {name}: " + ", ".join(f"{k} {v:.3f}" for k, v in parts.items())
                  + f" (load {before:.2f})")


if __name__ == "__main__":
    main()
