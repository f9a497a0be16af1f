"""Benchmark: the cost of getting a controller, and of the first compile.

- **warm** ``flexarm.build_controller(flexarm.load_arm(preset), kind)`` for both presets
  and both kinds: median (and min, max) of ``--repeat`` builds in a process that has
  already built one (imports done, kernels loaded);
- **warm, the example beam** (examples/distributed-beam.toml) lumped into each of
  ``--lumps`` masses (default 10 40 100; issue 12's target: ≤ 0.2 s at 100), adaptive,
  the same statistics; the load average is printed beside (the machine is shared);
- **cold compile**: a subprocess with ``NUMBA_CACHE_DIR`` set to a fresh temporary
  directory (nothing cached: every kernel is compiled) that imports flexarm, builds the
  two-mass adaptive controller and simulates once — its wall time is the first-ever
  compile in a fresh environment; then a second subprocess with the same cache
  directory (the kernels loaded from the cache), and a third that builds and runs the
  other three controllers there (what they compile on top of the first one). Each
  child reports its parts: ``import flexarm`` (lazy), the first ``load_arm`` (which
  imports python-control, scipy, matplotlib: about 1.5–2.5 s), ``build_controller``
  and ``simulate``.

With ``--compile-profile``, one more cold subprocess records numba's compile events
(``numba.core.event``) and prints the 15 kernels with the most compile time of their own
(exclusive: minus the kernels compiled inside theirs) and inclusive.

    .venv/bin/python benchmarks/build_controller.py [--repeat N] [--lumps N ...] [--no-cold]
        [--compile-profile]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import tomllib

import numpy as np

import flexarm
from flexarm.model.arm_file import parse_arm

ARMS = ("single-mass", "two-mass")
EXAMPLE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "examples",
                       "distributed-beam.toml")


def example_beam(lumps: int):
    """The arm of examples/distributed-beam.toml lumped into ``lumps`` masses."""
    with open(EXAMPLE, "rb") as f:
        data = tomllib.load(f)
    data["beam"]["lumps"] = lumps
    return parse_arm(data)


def load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def warm_times(build, repeat: int) -> np.ndarray:
    build()  # imports, kernels
    times = np.empty(repeat)
    for i in range(repeat):
        start = time.perf_counter()
        build()
        times[i] = time.perf_counter() - start
    return times
KINDS = ("nominal", "adaptive")

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import flexarm
t1 = time.perf_counter()
out = {"import": t1 - t0, "runs": []}
for item in sys.argv[1:]:
    arm_name, kind = item.split(":")
    s = time.perf_counter()
    arm = flexarm.load_arm(arm_name)
    a = time.perf_counter()
    ctrl = flexarm.build_controller(arm, kind)
    b = time.perf_counter()
    flexarm.simulate(arm, ctrl, seed=0)
    r = time.perf_counter()
    out["runs"].append({"controller": item, "load_arm": a - s, "build": b - a, "simulate": r - b})
out["total"] = time.perf_counter() - t0
print(json.dumps(out))
"""


PROFILE_CHILD = r"""
import json, sys, time
from collections import defaultdict
from numba.core import event
t0 = time.perf_counter()
import flexarm
with event.install_recorder("numba:compile") as recorder:
    arm = flexarm.load_arm("two-mass")
    ctrl = flexarm.build_controller(arm, "adaptive")
    flexarm.simulate(arm, ctrl, seed=0)
total = time.perf_counter() - t0
exclusive, inclusive, count, stack = defaultdict(float), defaultdict(float), defaultdict(int), []
for stamp, ev in recorder.buffer:
    f = ev.data["dispatcher"].py_func
    name = f"{f.__module__}.{f.__qualname__}"
    if ev.is_start:
        stack.append([name, stamp, 0.0])
        continue
    name, start, inner = stack.pop()
    span = stamp - start
    if not any(frame[0] == name for frame in stack):
        inclusive[name] += span
    exclusive[name] += span - inner
    count[name] += 1
    if stack:
        stack[-1][2] += span
top = sorted(((v, inclusive[k], count[k], k) for k, v in exclusive.items()), reverse=True)
print(json.dumps({"total": total, "compile": sum(exclusive.values()), "top": top[:15]}))
"""


def compile_profile() -> None:
    with tempfile.TemporaryDirectory(prefix="flexarm-numba-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache,
                   OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
        out = subprocess.run([sys.executable, "-c", PROFILE_CHILD], env=env, check=True,
                             capture_output=True, text=True).stdout
    r = json.loads(out.strip().splitlines()[-1])
    print(f"compile profile (cold, two-mass adaptive): {r['total']:.1f} s in the process, "
          f"{r['compile']:.1f} s in numba compiles")
    print(f"  {'own s':>7s} {'incl. s':>8s} {'sigs':>4s}  kernel")
    for own, inclusive, count, name in r["top"]:
        print(f"  {own:7.2f} {inclusive:8.2f} {count:4d}  {name}")


def child(cache: str, items: list[str]) -> tuple[float, dict]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache,
               OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", CHILD, *items], env=env, check=True,
                         capture_output=True, text=True).stdout
    wall = time.perf_counter() - start
    return wall, json.loads(out.strip().splitlines()[-1])


def describe(wall: float, r: dict) -> str:
    runs = "; ".join(f"{x['controller']}: load_arm {x['load_arm']:.2f} s, build "
                     f"{x['build']:.2f} s, simulate {x['simulate']:.2f} s" for x in r["runs"])
    return f"{wall:6.2f} s wall (import flexarm {r['import']:.2f} s; {runs})"


def cache_files(cache: str) -> tuple[int, float]:
    count, size = 0, 0
    for root, _, files in os.walk(cache):
        for name in files:
            count += 1
            size += os.path.getsize(os.path.join(root, name))
    return count, size / 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20, help="warm builds per controller (default 20)")
    parser.add_argument("--lumps", type=int, nargs="*", default=[10, 40, 100],
                        help="lumps of the example beam to build (default 10 40 100; none: skip)")
    parser.add_argument("--no-cold", action="store_true", help="skip the cold-compile subprocesses")
    parser.add_argument("--compile-profile", action="store_true",
                        help="also profile a cold compile by kernel")
    args = parser.parse_args()

    print(f"warm build_controller(load_arm(preset), kind), {args.repeat} builds each ({load()}):")
    print(f"  {'arm':12s} {'kind':9s} {'median ms':>10s} {'min ms':>8s} {'max ms':>8s}")
    for arm_name in ARMS:
        for kind in KINDS:
            times = warm_times(lambda: flexarm.build_controller(flexarm.load_arm(arm_name), kind),
                               args.repeat)
            print(f"  {arm_name:12s} {kind:9s} {np.median(times) * 1e3:10.1f} "
                  f"{times.min() * 1e3:8.1f} {times.max() * 1e3:8.1f}")
    if args.lumps:
        print(f"warm build_controller(example beam, 'adaptive'), {args.repeat} builds each:")
        print(f"  {'lumps':>5s} {'median ms':>10s} {'min ms':>8s} {'max ms':>8s}")
        for lumps in args.lumps:
            arm = example_beam(lumps)
            times = warm_times(lambda: flexarm.build_controller(arm, "adaptive"), args.repeat)
            print(f"  {lumps:5d} {np.median(times) * 1e3:10.1f} {times.min() * 1e3:8.1f} "
                  f"{times.max() * 1e3:8.1f}   ({load()})")

    if not args.no_cold:
        others = ["single-mass:nominal", "single-mass:adaptive", "two-mass:nominal"]
        with tempfile.TemporaryDirectory(prefix="flexarm-numba-") as cache:
            wall, r = child(cache, ["two-mass:adaptive"])
            count, size = cache_files(cache)
            print(f"cold: fresh NUMBA_CACHE_DIR, import + build two-mass adaptive + simulate once: "
                  f"{describe(wall, r)}; {count} cache files, {size:.1f} MB written")
            wall, r = child(cache, ["two-mass:adaptive"])
            print(f"cached: same NUMBA_CACHE_DIR, same work: {describe(wall, r)}")
            wall, r = child(cache, others)
            print(f"then the other three controllers in that cache dir (what they add): "
                  f"{describe(wall, r)}")
            wall, r = child(cache, others)
            print(f"and again, all cached: {describe(wall, r)}")
    if args.compile_profile:
        compile_profile()


if __name__ == "__main__":
    main()
