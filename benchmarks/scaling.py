"""Benchmark (e): how the cost of a run (``flexarm.simulate``, the compiled loop) grows
with the number of masses (n = 1…20, a uniform beam lumped into n masses with 0.5 %
modal damping, nominal controller) and with the simulated time (two-mass arm, nominal
controller held at rest after the move).

The chain carries the example beam's damping (``examples/distributed-beam.toml``:
``damping = 0.005``, the modal damping ratio of every clamped mode, set here with
``dataclasses.replace(beam, damping=DAMPING)``): the designs refuse an undamped lumped
beam of more than a few masses with a ``DesignError`` (no sampled hub loop stabilises
it; docs/distributed-beams.md), so an undamped chain would measure only the refusals.
At 0.5 % the designs of this (stiffer) chain are still refused from 6 masses on
(docs/performance.md (e)); the plant's columns are printed for them all the same.

For each n (1…12 by default; ``--masses 15,20`` for more): the design time
(``build_controller``: feedforward polynomials, LQR, inner-loop preview), the plant's
fastest rate ``ρ(F)``, the integration path the plant takes (``Plant(arm)``,
``exact=None`` as in ``flexarm.simulate``: ``Taylor`` order-4 steps of at most 0.25 ms
and ``0.05/ρ``, or ``exact`` matrix-exponential steps on a stiff arm), its steps per
3 ms sample (``Plant(arm).tables(period).steps``: Taylor steps on the Taylor path,
exact steps on the exact one), the Taylor steps the ``0.05/ρ`` bound would need
(``Plant.steps_per``; the same number on the Taylor path), and the run's wall time per
simulated second (best of 5). A design or run that fails is printed as such, with the
plant's columns for the 3 ms sample (the plant does not depend on the design).

    PYTHONPATH=src OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/scaling.py
"""

import dataclasses
import time
import timeit

import flexarm
from flexarm.errors import FlexarmError
from flexarm.model.arm import Arm, Maneuver
from flexarm.model.geometry import lumped_distributed_beam
from flexarm.model.presets import paper_motor
from flexarm.sim.plant import Plant

REPEAT = 5
#: Modal damping ratio of the chain's beam: the example beam's (examples/distributed-beam.toml).
DAMPING = 0.005
#: Sample period [s] for the plant's columns when the design fails (the designs' 3 ms).
PERIOD = 0.003


def best(function, repeat=REPEAT) -> float:
    """Shortest wall time of ``repeat`` calls [s]."""
    return min(timeit.repeat(function, number=1, repeat=repeat))


def chain(n: int) -> Arm:
    # the paper's single-mass arm's beam (1 m, EI from its clamped frequency) made
    # distributed, with the example beam's 0.5 % modal damping (undamped is refused)
    beam, _ = lumped_distributed_beam(length=1.0, flexural_rigidity=2.3625, linear_density=0.1,
                                      tip_mass=0.054, lumps=n)
    return Arm(name=f"{n}-lump beam", motor=paper_motor(),
               beam=dataclasses.replace(beam, damping=DAMPING),
               maneuver=Maneuver(distance=0.3, duration=1.0))


def plant_columns(arm: Arm, period: float) -> str:
    """``ρ(F)``, the integration path, its steps per sample and the Taylor steps."""
    plant = Plant(arm)
    tables = plant.tables(period)
    path = "exact" if tables.exact else "Taylor"
    return (f"{plant.spectral_radius:10.4g} {path:>7s} {tables.steps:13d} "
            f"{plant.steps_per(period):13d}")


def masses_table(masses) -> None:
    flexarm.simulate(chain(1), flexarm.build_controller(chain(1), "nominal"))  # imports, kernels
    print(f"{'n':>3s} {'design s':>9s} {'rho rad/s':>10s} {'path':>7s} {'steps/sample':>13s} "
          f"{'Taylor would':>13s} {'run ms':>9s} {'wall ms per sim s':>18s}")
    for n in masses:
        arm = chain(n)
        try:
            start = time.perf_counter()
            ctrl = flexarm.build_controller(arm, "nominal")
            design = time.perf_counter() - start
        except FlexarmError as exc:
            failed = time.perf_counter() - start
            print(f"{n:3d} {'failed':>9s} {plant_columns(arm, PERIOD)} design failed after "
                  f"{failed:.3f} s: {type(exc).__name__}: {exc}")
            continue
        columns = plant_columns(arm, ctrl.period)
        duration = 2.0
        try:
            flexarm.simulate(arm, ctrl, duration=duration)
            wall = best(lambda: flexarm.simulate(arm, ctrl, duration=duration))
        except FlexarmError as exc:
            print(f"{n:3d} {design:9.3f} {columns} run failed: {type(exc).__name__}: {exc}")
            continue
        print(f"{n:3d} {design:9.3f} {columns} {wall * 1e3:9.2f} {wall / duration * 1e3:18.3f}")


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
