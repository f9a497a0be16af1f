"""Latency of ``ctrl.step()`` called from Python — what a user driving a real arm at
1–10 kHz needs to know. ``step()`` is a thin wrapper over the controller's compiled
kernel (the one ``flexarm.simulate`` calls). For each of the four controllers
(single-mass / two-mass × nominal / adaptive), and the two-mass single move
(``adaptation="single-move"``: its output-error estimator runs a bank of 160 beam models
every sample, and the replanning pauses for Python):

- **synthetic**: ``--calls`` steps with small random measurements around rest (the
  controller mostly holds; the adaptive estimator sees no motion);
- **along a run**: ``flexarm.simulate`` once (a payload off the nominal one), then
  ``ctrl.reset()`` and ``ctrl.step(t_k, measured_motor[k], measured_masses[k])`` over
  the run's own measurements, ``--passes`` times — the manoeuvre, the estimator, its
  release and the retuning, the supervisor's phases are exercised. The currents are
  checked to equal the run's commands.

Each call is timed alone with ``time.perf_counter`` (median, p99, max; the timer's own
cost is printed) and, as a cross-check, in a tight loop (mean per call, no timer).
Last, the **first call** in a fresh process (the kernel loaded from numba's on-disk
cache, or compiled if there is none), one subprocess per controller.

    .venv/bin/python benchmarks/step_latency.py [--calls N] [--passes N] [--no-fresh]
"""

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

import flexarm

ARMS = ("single-mass", "two-mass")
KINDS = ("nominal", "adaptive")
#: and on the two-mass arm the single move (its output-error estimator, the replanning)
SINGLE_MOVE = "single-move"
PAYLOAD = {"single-mass": 0.100, "two-mass": 0.133}  # kg, actual tip mass of the run


def timer_cost(calls: int = 100000) -> float:
    """Median of an empty timed interval [s]."""
    times = np.empty(calls)
    for k in range(calls):
        start = time.perf_counter()
        times[k] = time.perf_counter() - start
    return float(np.median(times))


def stats(times: np.ndarray) -> dict:
    return {"median": float(np.median(times)) * 1e6, "p99": float(np.percentile(times, 99)) * 1e6,
            "max": float(times.max()) * 1e6}


def synthetic(ctrl, n: int, calls: int) -> tuple[dict, float]:
    rng = np.random.default_rng(0)
    motors = 1e-4 * rng.standard_normal(calls)
    masses = 1e-4 * rng.standard_normal((calls, n))
    period = ctrl.period
    ctrl.reset()
    times = np.empty(calls)
    step = ctrl.step
    perf = time.perf_counter
    for k in range(calls):
        t = k * period
        m, th = motors[k], masses[k]
        start = perf()
        step(t, m, th)
        times[k] = perf() - start
    ctrl.reset()
    start = perf()
    for k in range(calls):
        step(k * period, motors[k], masses[k])
    mean = (perf() - start) / calls * 1e6
    return stats(times), mean


def along_run(ctrl, arm, payload: float, passes: int) -> tuple[dict, float, dict]:
    result = flexarm.simulate(arm.with_tip_mass(payload), ctrl, seed=0)
    motors = result.measured_motor_angle
    masses = result.measured_mass_angles
    clock = np.arange(motors.size) * ctrl.period
    steps = motors.size
    step = ctrl.step
    perf = time.perf_counter
    times = np.empty((passes, steps))
    currents = np.empty(steps)
    for p in range(passes):
        ctrl.reset()
        for k in range(steps):
            t, m, th = clock[k], motors[k], masses[k]
            start = perf()
            currents[k] = step(t, m, th)
            times[p, k] = perf() - start
    agree = float(np.max(np.abs(currents - result.current_command)))
    ctrl.reset()
    start = perf()
    for k in range(steps):
        step(clock[k], motors[k], masses[k])
    mean = (perf() - start) / steps * 1e6
    per_sample = np.median(times, axis=0)
    slowest = int(np.argmax(per_sample))
    info = {"samples": steps, "max_current_difference": agree,
            "estimate": result.payload_estimate, "events": [e[1] for e in result.controller_events],
            "slowest_sample": slowest, "slowest_t": float(clock[slowest]),
            "slowest_us": float(per_sample[slowest]) * 1e6}
    return stats(times.ravel()), mean, info


FRESH = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
import flexarm
t1 = time.perf_counter()
arm = flexarm.load_arm(sys.argv[1])
ctrl = flexarm.build_controller(arm, sys.argv[2])
t2 = time.perf_counter()
masses = np.zeros(arm.n)
start = time.perf_counter(); ctrl.step(0.0, 0.0, masses); first = time.perf_counter() - start
start = time.perf_counter(); ctrl.step(ctrl.period, 0.0, masses); second = time.perf_counter() - start
print(json.dumps({"import": t1 - t0, "build": t2 - t1, "first": first, "second": second}))
"""


def fresh(arm_name: str, kind: str) -> dict:
    env = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    out = subprocess.run([sys.executable, "-c", FRESH, arm_name, kind], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def estimator_cost(calls: int = 20000) -> dict:
    """Mean time per sample [s] of the payload estimator's kernel fed from Python while it
    estimates (two-mass arm, a slow motor oscillation, 1 mrad of noise), per method."""
    from flexarm.adapt.payload_estimator import (ESTIMATOR_METHODS, PayloadEstimator,
                                                 estimator_update)
    arm = flexarm.load_arm("two-mass")
    noise = np.random.default_rng(0).normal(0.0, 1e-3, (calls, arm.n))
    out = {}
    for method in ESTIMATOR_METHODS:
        estimator = PayloadEstimator(arm, period=0.003, start=0.1, method=method,
                                     release_after=1e3, max_time=1e4, max_uncertainty=0.0)
        estimator.update(0.0, 0.0, noise[0])   # compiled
        start = time.perf_counter()
        for k in range(1, calls):
            estimator_update(estimator.parameters, estimator.state, 0.003 * k,
                             1e-3 * np.sin(k / 50), noise[k])
        out[method] = (time.perf_counter() - start) / (calls - 1)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20000, help="synthetic calls (default 20000)")
    parser.add_argument("--passes", type=int, default=20, help="passes over the run (default 20)")
    parser.add_argument("--no-fresh", action="store_true", help="skip the fresh-process first calls")
    args = parser.parse_args()
    print(f"timer (two perf_counter calls) costs {timer_cost() * 1e6:.3f} us, included below")
    print(f"{'arm':12s} {'controller':10s} {'drive':9s} {'median us':>10s} {'p99 us':>8s} "
          f"{'max us':>9s} {'loop mean us':>13s}")
    notes = []
    for arm_name in ARMS:
        arm = flexarm.load_arm(arm_name)
        for kind in KINDS + ((SINGLE_MOVE,) if arm_name == "two-mass" else ()):
            ctrl = (flexarm.build_controller(arm, "adaptive", adaptation=SINGLE_MOVE)
                    if kind == SINGLE_MOVE else flexarm.build_controller(arm, kind))
            ctrl.step(0.0, 0.0, np.zeros(arm.n))  # kernel loaded
            s, mean = synthetic(ctrl, arm.n, args.calls)
            print(f"{arm_name:12s} {kind:10s} {'synthetic':9s} {s['median']:10.2f} {s['p99']:8.2f} "
                  f"{s['max']:9.1f} {mean:13.2f}")
            s, mean, info = along_run(ctrl, arm, PAYLOAD[arm_name], args.passes)
            print(f"{arm_name:12s} {kind:10s} {'run':9s} {s['median']:10.2f} {s['p99']:8.2f} "
                  f"{s['max']:9.1f} {mean:13.2f}")
            estimate = info["estimate"]
            notes.append(f"{arm_name} {kind}: run of {info['samples']} samples at "
                         f"{PAYLOAD[arm_name] * 1e3:.0f} g, estimate "
                         f"{'-' if estimate is None else f'{estimate * 1e3:.1f} g'}, controller "
                         f"events {info['events'] or '-'}; currents equal the run's to "
                         f"{info['max_current_difference']:.1e} A; slowest sample (median over "
                         f"passes) k={info['slowest_sample']} (t={info['slowest_t']:.3f} s): "
                         f"{info['slowest_us']:.1f} us")
    for note in notes:
        print("  " + note)
    print("payload estimator kernel fed from Python while it estimates (two-mass arm), mean "
          "per sample: " + ", ".join(f"{method} {cost * 1e6:.2f} us"
                                     for method, cost in estimator_cost().items()))
    if not args.no_fresh:
        print("first step() in a fresh process (numba cache in place: a cache load):")
        for arm_name in ARMS:
            for kind in KINDS:
                r = fresh(arm_name, kind)
                print(f"  {arm_name:12s} {kind:9s} import flexarm {r['import']:.2f} s, "
                      f"build {r['build'] * 1e3:.0f} ms, first step {r['first'] * 1e3:.1f} ms, "
                      f"second {r['second'] * 1e6:.1f} us")


if __name__ == "__main__":
    main()
