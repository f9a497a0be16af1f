"""Benchmark (h): the four-phase adaptive run beside the nominal one, measured in one
process (issue 23), and where the adaptive run's extra time goes.

For each paper arm (single-mass at 142 g, two-mass at 133 g, default sensors, seed 0):
the median wall time of ``flexarm.simulate`` over ``--repeat`` runs of a controller
built beforehand (not timed), × real time, and the adaptive run's cost relative to the
nominal one's. For the two-mass adaptive run, the time inside ``controller.service()``
(the switch: retuning, the observer, the plan) and inside ``replanning.plan_move``,
timed by wrapping them here, in the benchmark only.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/four_phase.py [--repeat N]
"""

import argparse
import time

import numpy as np

import flexarm
from flexarm.control import general, replanning

CASES = (("single-mass", 0.142), ("two-mass", 0.133))


class Timer:
    """Wraps ``owner.name`` and sums the wall time spent in it."""

    def __init__(self, owner, name):
        self.owner, self.name, self.total = owner, name, 0.0
        self.inner = getattr(owner, name)
        timer = self

        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return timer.inner(*args, **kwargs)
            finally:
                timer.total += time.perf_counter() - start

        setattr(owner, name, timed)

    def restore(self):
        setattr(self.owner, self.name, self.inner)


def median_run(arm, plant, kind, repeat):
    controllers = [flexarm.build_controller(arm, kind) for _ in range(repeat + 1)]
    flexarm.simulate(plant, controllers.pop(), seed=0)             # warm (compiled)
    walls = []
    for controller in controllers:
        start = time.perf_counter()
        result = flexarm.simulate(plant, controller, seed=0)
        walls.append(time.perf_counter() - start)
    return float(np.median(walls)), float(result.t[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=21)
    args = parser.parse_args()
    print(f"{'arm':12} {'controller':10} {'wall/run':>10} {'sim s':>6} {'x real time':>12} {'/ nominal':>10}")
    for name, payload in CASES:
        arm = flexarm.load_arm(name)
        plant = arm.with_tip_mass(payload)
        nominal, t_nominal = median_run(arm, plant, "nominal", args.repeat)
        adaptive, t_adaptive = median_run(arm, plant, "adaptive", args.repeat)
        for kind, wall, simulated in (("nominal", nominal, t_nominal), ("adaptive", adaptive, t_adaptive)):
            ratio = (wall / simulated) / (nominal / t_nominal)
            print(f"{name:12} {kind:10} {wall * 1e3:8.2f} ms {simulated:6.2f} {simulated / wall:12.0f} "
                  f"{ratio:10.2f}")
    arm = flexarm.load_arm("two-mass")
    plant = arm.with_tip_mass(0.133)
    controllers = [flexarm.build_controller(arm, "adaptive") for _ in range(args.repeat)]
    service = Timer(general.GeneralController, "service")
    plan = Timer(replanning, "plan_move")
    start = time.perf_counter()
    for controller in controllers:
        flexarm.simulate(plant, controller, seed=0)
    wall = time.perf_counter() - start
    service.restore()
    plan.restore()
    runs = len(controllers)
    print(f"two-mass adaptive, per run: {wall / runs * 1e3:.2f} ms, of it service() "
          f"{service.total / runs * 1e3:.2f} ms, of which plan_move {plan.total / runs * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
