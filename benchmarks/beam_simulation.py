"""Benchmark (issue 12): simulation of the full-order distributed beam.

The beam of examples/distributed-beam.toml (0.5 m, EI 0.1 N·m², 0.12 kg/m, 54 g tip,
0.5 % damping) in ``--lumps`` lumps, the nominal controller designed on its reduced
model, ``flexarm.simulate(arm, ctrl, duration=5.9)`` (the 0.9 s move and a 5 s hold), in
a warm process (imports, kernels and the design not counted). Printed per lump count and
sensor model (the default sensors: encoder quantisation and noise; ideal sensors, where
the motor creeps to its stops slowly): the integrator (exact step maps or order-4
Taylor steps, :class:`flexarm.sim.plant.Plant`), the steps per 3 ms sample, the friction
events, and the wall and CPU time of each of ``--repeat`` runs. The issue's target: 40
lumps, ≤ 0.5 s wall.

    PYTHONPATH=src .venv/bin/python benchmarks/beam_simulation.py [--lumps 10 40 100] [--repeat 3]
"""

import argparse
import os
import time

import flexarm
from flexarm.model.arm_file import parse_arm
from flexarm.sim import Sensors
from flexarm.sim.plant import Plant

EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "examples", "distributed-beam.toml")


def beam(lumps: int):
    """The example beam in ``lumps`` lumps."""
    import tomllib

    with open(EXAMPLE, encoding="utf-8") as handle:
        text = handle.read().replace("lumps = 10", f"lumps = {lumps}")
    return parse_arm(tomllib.loads(text))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lumps", type=int, nargs="+", default=[10, 40, 100])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print(f"flexarm from {os.path.dirname(flexarm.__file__)}; load {os.getloadavg()[0]:.2f}")
    for lumps in args.lumps:
        arm = beam(lumps)
        ctrl = flexarm.build_controller(arm, "nominal")
        plant = Plant(arm)
        steps = plant.tables(ctrl.period).steps
        integrator = "exact" if getattr(plant, "exact", False) else "Taylor"   # older trees: Taylor
        for name, sensors in (("default", Sensors()), ("ideal", Sensors.ideal())):
            flexarm.simulate(arm, ctrl, duration=0.05, sensors=sensors)   # kernels loaded
            times = []
            for _ in range(args.repeat):
                wall, cpu = time.perf_counter(), time.process_time()
                result = flexarm.simulate(arm, ctrl, duration=5.9, sensors=sensors)
                times.append((time.perf_counter() - wall, time.process_time() - cpu))
            walls = ", ".join(f"{w:.3f}" for w, _ in times)
            cpus = ", ".join(f"{c:.3f}" for _, c in times)
            print(f"{lumps} lumps, {name} sensors: {integrator}, {steps} steps/sample, "
                  f"{len(result.events)} friction events; wall {walls} s; CPU {cpus} s")
    print(f"load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
