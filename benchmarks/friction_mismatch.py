"""Benchmark: the two-mass arm's adaptive four phases when the motor's real Coulomb
friction is not the model's (issue 23): the friction estimated at the switch, phase 2's
duration, observers abandoned, the RMS tip error over the move against the
matched-friction run, and the hold's motor travel over the last second.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/friction_mismatch.py
        [--payloads 18,54,90,133,162] [--noise 0.1,1] [--seeds 3] [--scales 0.8,1.5]
        [--no-estimate]

Payloads in g, noise in mrad (the mass sensors'), ``--scales`` the real friction as a
multiple of the model's. Prints one line per run and a summary per scale.
"""

import argparse

import numpy as np

import flexarm
from flexarm.adapt.supervisor import Phase
from flexarm.analysis.metrics import motion_metrics
from flexarm.control.replanning import PlanSettings


def run(arm, payload, noise, seed, scale, plan):
    plant = arm.with_tip_mass(payload)
    if scale != 1.0:
        plant = plant.with_motor(plant.motor.with_friction_scale(scale))
    controller = flexarm.build_controller(arm, "adaptive", plan=plan)
    result = flexarm.simulate(plant, controller, seed=seed,
                              sensors=flexarm.Sensors(mass_noise=noise))
    returning = np.flatnonzero(result.signals["phase"] == Phase.RETURN)
    last = result.t >= result.t[-1] - 1.0
    estimate = controller.friction_estimate
    return {"friction": (np.nan if estimate is None
                         else estimate.value / plant.motor.coulomb_friction),
            "phase2_s": float(result.t[returning[-1]] - result.t[returning[0]]) + controller.period,
            "abandoned": sum(e.kind == "observer-abandoned" for e in result.controller_events),
            "rms_mrad": 1e3 * motion_metrics(result).motion_rms_tip_error_rad,
            "travel_mrad": 1e3 * float(np.ptp(result.motor_angle[last]))}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--payloads", default="18,54,90,133,162")
    parser.add_argument("--noise", default="0.1,1")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--scales", default="0.8,1.5")
    parser.add_argument("--no-estimate", action="store_true",
                        help="PlanSettings(estimate_friction=False): the model's CF throughout")
    args = parser.parse_args()
    arm = flexarm.load_arm("two-mass")
    plan = PlanSettings(estimate_friction=not args.no_estimate)
    scales = [1.0] + [float(x) for x in args.scales.split(",") if float(x) != 1.0]
    rows = {scale: [] for scale in scales}
    for payload in (float(x) * 1e-3 for x in args.payloads.split(",")):
        for noise in (float(x) * 1e-3 for x in args.noise.split(",")):
            for seed in range(args.seeds):
                matched = None
                for scale in scales:
                    row = run(arm, payload, noise, seed, scale, plan)
                    matched = matched or row
                    row["rms_ratio"] = row["rms_mrad"] / matched["rms_mrad"]
                    rows[scale].append(row)
                    print(f"{payload * 1e3:4.0f} g {noise * 1e3:4g} mrad seed {seed} x{scale:g}: "
                          f"CF estimate {row['friction']:.3f} of the real, phase 2 "
                          f"{row['phase2_s']:.2f} s, abandoned {row['abandoned']}, RMS "
                          f"{row['rms_mrad']:.2f} mrad ({row['rms_ratio']:.2f}x matched), hold "
                          f"motor travel {row['travel_mrad']:.2f} mrad", flush=True)
    for scale, group in rows.items():
        def span(key):
            values = [r[key] for r in group]
            return f"{np.nanmin(values):.3g}-{np.nanmax(values):.3g}"
        print(f"== x{scale:g} ({len(group)} runs): estimate/real {span('friction')}, phase 2 "
              f"{span('phase2_s')} s, {sum(r['abandoned'] for r in group)} abandoned, RMS/matched "
              f"{span('rms_ratio')}, hold travel {span('travel_mrad')} mrad")


if __name__ == "__main__":
    main()
