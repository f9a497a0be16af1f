"""One two-mass adaptive experiment: flexarm's reference path vs the loop a
python-control user writes today (a Python controller every 3 ms, ``solve_ivp`` over
each interval with ``CF·sign(ω)`` friction), in the same process. Prints wall times and
simulated seconds per wall second.

    .venv/bin/python benchmarks/single_run.py
"""

import time

import numpy as np
from scipy.integrate import solve_ivp

import flexarm
from flexarm.sim.plant import Plant


def reference(duration: float) -> float:
    arm = flexarm.load_arm("two-mass")
    ctrl = flexarm.build_controller(arm, "adaptive")
    start = time.perf_counter()
    flexarm.simulate(arm.with_tip_mass(0.133), ctrl, seed=0, duration=duration)
    return time.perf_counter() - start


def naive(duration: float) -> float:
    """The straightforward loop: solve_ivp per sample, friction as a sign function."""
    arm = flexarm.load_arm("two-mass").with_tip_mass(0.133)
    ctrl = flexarm.build_controller(flexarm.load_arm("two-mass"), "adaptive")
    f, g = Plant(arm).linear_matrices()
    cf, j, limit = arm.motor.coulomb_friction, arm.motor.inertia, arm.motor.current_limit
    n = arm.n

    def rhs(t, x, current):
        dx = f @ x + g * current
        dx[1] -= cf * np.sign(x[1]) / j
        return dx

    x = np.zeros(2 * n + 2)
    ctrl.reset()
    held = 0.0
    start = time.perf_counter()
    for k in range(int(round(duration / ctrl.period))):
        t = k * ctrl.period
        current = ctrl.step(t, x[0], x[2:2 + n].copy())
        sol = solve_ivp(rhs, (t, t + ctrl.period), x, args=(min(max(held, -limit), limit),),
                        rtol=1e-8, atol=1e-10)
        x = sol.y[:, -1]
        held = current
    return time.perf_counter() - start


if __name__ == "__main__":
    duration = 4.9
    ours = reference(duration)
    theirs = naive(1.0)  # 1 s is enough to measure it; scaled below
    print(f"reference path: {ours:.2f} s wall for {duration} s simulated "
          f"({duration / ours:.1f} simulated s per wall s)")
    print(f"solve_ivp loop: {theirs:.2f} s wall for 1.0 s simulated "
          f"({1.0 / theirs:.2f} simulated s per wall s)")
    print(f"ratio (per simulated second): {theirs / (ours / duration):.1f}x")
