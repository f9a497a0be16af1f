"""Benchmark: how long phase 2 (the return) of the four-phase experiment lasts on the
two-mass arm, per payload, sensor noise and seed (issue 23), with the hold's motor travel
over the last second and any observer abandoned.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/phase2.py [--payloads 18,54,90,133,162]
        [--noise 0.1,1,3] [--seeds 3] [--friction 1.0]

Payloads in g, noise in mrad (the mass sensors'), ``--friction`` the real Coulomb friction
as a multiple of the model's. Prints one line per run and the range of phase 2 per noise.
"""

import argparse

import numpy as np

import flexarm
from flexarm.adapt.supervisor import Phase


def run(arm, payload, noise, seed, friction):
    plant = arm.with_tip_mass(payload)
    if friction != 1.0:
        plant = plant.with_motor(plant.motor.with_friction_scale(friction))
    controller = flexarm.build_controller(arm, "adaptive")
    result = flexarm.simulate(plant, controller, seed=seed, sensors=flexarm.Sensors(mass_noise=noise))
    returning = np.flatnonzero(result.signals["phase"] == Phase.RETURN)
    phase2 = float(result.t[returning[-1]] - result.t[returning[0]]) + controller.period
    last = result.t >= result.t[-1] - 1.0
    return {"phase2_s": phase2, "motor_travel_mrad": 1e3 * float(np.ptp(result.motor_angle[last])),
            "abandoned": sum(e.kind == "observer-abandoned" for e in result.controller_events)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--payloads", default="18,54,90,133,162")
    parser.add_argument("--noise", default="0.1,1,3")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--friction", type=float, default=1.0)
    args = parser.parse_args()
    arm = flexarm.load_arm("two-mass")
    payloads = [float(x) * 1e-3 for x in args.payloads.split(",")]
    noises = [float(x) * 1e-3 for x in args.noise.split(",")]
    for noise in noises:
        rows = []
        for payload in payloads:
            for seed in range(args.seeds):
                row = run(arm, payload, noise, seed, args.friction)
                rows.append(row)
                print(f"{noise * 1e3:4g} mrad {payload * 1e3:5.0f} g seed {seed}: phase 2 "
                      f"{row['phase2_s']:.3f} s, hold motor travel {row['motor_travel_mrad']:.2f} mrad, "
                      f"observer abandoned {row['abandoned']}")
        phase2 = [r["phase2_s"] for r in rows]
        print(f"== {noise * 1e3:g} mrad: phase 2 {min(phase2):.2f}-{max(phase2):.2f} s over {len(rows)} runs, "
              f"{sum(r['abandoned'] for r in rows)} observers abandoned\n")


if __name__ == "__main__":
    main()
