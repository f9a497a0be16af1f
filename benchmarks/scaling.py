"""Benchmark (d): how the cost of a run (``flexarm.simulate``, the compiled loop) grows
with the number of masses (n = 1…20, a uniform beam lumped into n masses, nominal
controller) and with the simulated time (two-mass arm, nominal controller held at rest
after the move).

For each n (1…12 by default; ``--masses 15,20`` for more — the design alone then takes
minutes: the feedforward's exact polynomials and the inner-loop preview solve grow
fast with n): the design time (``build_controller``: feedforward polynomials, LQR, inner-
loop preview), the plant's integration steps per 3 ms sample (``0.05/ρ(F)`` rules for
stiff chains; ``Plant(arm).tables(period).steps``), and the run's wall time per
simulated second (best of 5).

    .venv/bin/python benchmarks/scaling.py
"""

import time
import timeit

import flexarm
from flexarm.errors import FlexarmError
from flexarm.model.arm import Arm, Maneuver
from flexarm.model.geometry import lumped_distributed_beam
from flexarm.model.presets import paper_motor
from flexarm.sim.plant import Plant

REPEAT = 5


def best(function, repeat=REPEAT) -> float:
    """Shortest wall time of ``repeat`` calls [s]."""
    return min(timeit.repeat(function, number=1, repeat=repeat))


def chain(n: int) -> Arm:
    # the paper's single-mass arm's beam (1 m, EI from its clamped frequency) made distributed
    beam, _ = lumped_distributed_beam(length=1.0, flexural_rigidity=2.3625, linear_density=0.1,
                                      tip_mass=0.054, lumps=n)
    return Arm(name=f"{n}-lump beam", motor=paper_motor(), beam=beam,
               maneuver=Maneuver(distance=0.3, duration=1.0))


def masses_table(masses) -> None:
    flexarm.simulate(chain(1), flexarm.build_controller(chain(1), "nominal"))  # imports, kernels
    print(f"{'n':>3s} {'design s':>9s} {'steps/sample':>13s} {'run ms':>9s} {'wall ms per sim s':>18s}")
    for n in masses:
        arm = chain(n)
        try:
            start = time.perf_counter()
            ctrl = flexarm.build_controller(arm, "nominal")
            design = time.perf_counter() - start
        except FlexarmError as exc:
            print(f"{n:3d} design failed: {exc}")
            continue
        steps = Plant(arm).tables(ctrl.period).steps
        duration = 2.0
        flexarm.simulate(arm, ctrl, duration=duration)
        wall = best(lambda: flexarm.simulate(arm, ctrl, duration=duration))
        print(f"{n:3d} {design:9.3f} {steps:13d} {wall * 1e3:9.2f} {wall / duration * 1e3:18.3f}")


def time_table() -> None:
    nominal = flexarm.load_arm("two-mass")
    ctrl = flexarm.build_controller(nominal, "nominal")
    print(f"{'sim s':>7s} {'run ms':>9s} {'wall ms per sim s':>18s}")
    for duration in (1.0, 2.0, 5.0, 10.0, 30.0, 100.0):
        flexarm.simulate(nominal, ctrl, duration=duration)
        wall = best(lambda: flexarm.simulate(nominal, ctrl, duration=duration))
        print(f"{duration:7.0f} {wall * 1e3:9.2f} {wall / duration * 1e3:18.3f}")


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--masses", default="1,2,3,4,6,8,10,12",
                        help="comma list of lump counts (default 1,2,3,4,6,8,10,12)")
    args = parser.parse_args()
    masses_table([int(v) for v in args.masses.split(",")])
    time_table()
