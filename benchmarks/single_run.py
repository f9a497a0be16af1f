"""Benchmark (a): one two-mass adaptive experiment (133 g tip, 4.9 s simulated) run by

- the compiled path (``flexarm.sim.compiled.simulate_compiled``),
- the reference path (``flexarm.simulate``),
- the loop a python-control user writes today: a Python controller every 3 ms and
  ``scipy.integrate.solve_ivp`` over each interval with ``CF·sign(ω)`` friction
  (python-control cannot interconnect a continuous plant with a sampled controller),

in the same process, as wall times and ratios. The controller design (``build_controller``,
the same object for all three) is not timed; it is printed separately.

    .venv/bin/python benchmarks/single_run.py [--repeat N]
"""

import argparse
import time
import timeit

import numpy as np
from scipy.integrate import solve_ivp

import flexarm
from flexarm.sim.compiled import simulate_compiled
from flexarm.sim.plant import Plant

DURATION = 4.9  # s: the adaptive experiment's horizon


def best_of(function, repeat: int) -> float:
    """Shortest wall time of ``repeat`` calls [s]."""
    return min(timeit.repeat(function, number=1, repeat=repeat))


def solve_ivp_loop(actual, ctrl, duration: float) -> None:
    """The straightforward loop: solve_ivp (RK45, rtol 1e-8) per sample interval."""
    f, g = Plant(actual).linear_matrices()
    cf, j, limit = actual.motor.coulomb_friction, actual.motor.inertia, actual.motor.current_limit
    n = actual.n

    def rhs(t, x, current):
        dx = f @ x + g * current
        dx[1] -= cf * np.sign(x[1]) / j
        return dx

    x = np.zeros(2 * n + 2)
    ctrl.reset()
    held = 0.0
    for k in range(int(round(duration / ctrl.period))):
        t = k * ctrl.period
        current = ctrl.step(t, x[0], x[2:2 + n].copy())
        sol = solve_ivp(rhs, (t, t + ctrl.period), x, args=(min(max(held, -limit), limit),),
                        rtol=1e-8, atol=1e-10)
        x = sol.y[:, -1]
        held = current


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args()
    nominal = flexarm.load_arm("two-mass")
    start = time.perf_counter()
    ctrl = flexarm.build_controller(nominal, "adaptive")
    design = time.perf_counter() - start
    actual = nominal.with_tip_mass(0.133)
    start = time.perf_counter()
    simulate_compiled(actual, ctrl, seed=0, fallback=False)  # loads (or compiles) the kernels
    first = time.perf_counter() - start
    compiled = best_of(lambda: simulate_compiled(actual, ctrl, seed=0, fallback=False), args.repeat)
    reference = best_of(lambda: flexarm.simulate(actual, ctrl, seed=0), max(1, args.repeat // 10))
    naive_duration = 1.0  # enough to measure it; per simulated second below
    naive = best_of(lambda: solve_ivp_loop(actual, ctrl, naive_duration), 1)
    per_s = {"compiled": compiled / DURATION, "reference": reference / DURATION,
             "solve_ivp loop": naive / naive_duration}
    print(f"design (build_controller, not timed below): {design:.3f} s; "
          f"first compiled call (kernels loaded or compiled): {first:.2f} s")
    print(f"{'implementation':16s} {'wall s per sim s':>18s} {'x real time':>12s} {'vs compiled':>12s}")
    for name, cost in per_s.items():
        print(f"{name:16s} {cost:18.6f} {1 / cost:12.0f} {cost / per_s['compiled']:12.0f}")
    print(f"compiled: one {DURATION} s run in {compiled * 1e3:.2f} ms (best of {args.repeat}); "
          f"{per_s['solve_ivp loop'] / per_s['compiled']:.0f}x the solve_ivp loop, "
          f"{per_s['reference'] / per_s['compiled']:.0f}x the reference path")


if __name__ == "__main__":
    main()
