"""Latency of ``ctrl.step()`` called from Python — what a user driving a real arm at
1–10 kHz needs to know. Prints median and 99th percentile per controller.

    .venv/bin/python benchmarks/step_latency.py
"""

import time

import numpy as np

import flexarm


def measure(arm_name: str, kind: str, calls: int = 20000) -> tuple[float, float]:
    arm = flexarm.load_arm(arm_name)
    ctrl = flexarm.build_controller(arm, kind)
    ctrl.reset()
    rng = np.random.default_rng(0)
    masses = np.zeros(arm.n)
    times = np.empty(calls)
    for k in range(calls):
        t = k * ctrl.period
        motor = 1e-4 * rng.standard_normal()
        masses[:] = 1e-4 * rng.standard_normal(arm.n)
        start = time.perf_counter()
        ctrl.step(t, motor, masses)
        times[k] = time.perf_counter() - start
    return float(np.median(times)) * 1e6, float(np.percentile(times, 99)) * 1e6


if __name__ == "__main__":
    for arm_name in ("single-mass", "two-mass"):
        for kind in ("nominal", "adaptive"):
            median, p99 = measure(arm_name, kind)
            print(f"{arm_name:12s} {kind:9s} step(): median {median:6.1f} us, p99 {p99:6.1f} us")
