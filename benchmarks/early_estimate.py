"""Issue 13: how early can the payload estimate be trusted under sensor noise?

The two-mass arm's nominal controller (the single move's feedforward before its switch)
carries a payload; the tip relation (19), solved for the compliance as the controllers use
it, and the output-error fit (the single move's estimator) are fed every run's measured
angles, and their running estimates and stated relative standard deviations are read at
fixed times after the motion starts. Over ``--seeds``
seeds: the median of estimate / payload, its spread
and the median stated relative standard deviation (the ratio's 10th and 90th
percentiles: 1/ĉ is heavy-tailed while ĉ is uncertain), and beside it the Cramér–Rao
bound of the relative standard deviation of any estimate from the same sensors
(:func:`flexarm.experiments.single_move.estimate_bound`, mass angles alone / with the
motor encoder). docs/single-move.md quotes it.

    PYTHONPATH=src .venv/bin/python benchmarks/early_estimate.py [--noise 1e-3] [--payloads 0.018 0.054 0.133] [--seeds 40]
"""

import argparse
import sys

import numpy as np

import flexarm
from flexarm.adapt.payload_estimator import PayloadEstimator
from flexarm.experiments.single_move import estimate_bound

TIMES = (0.03, 0.045, 0.06, 0.075, 0.09, 0.12)
START = 0.1


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noise", type=float, default=1e-3, help="mass-angle noise [rad]")
    parser.add_argument("--payloads", type=float, nargs="+", default=[0.018, 0.054, 0.133, 0.162])
    parser.add_argument("--seeds", type=int, default=40)
    args = parser.parse_args(argv)
    arm = flexarm.load_arm("two-mass")
    controller = flexarm.build_controller(arm, "nominal")
    sensors = flexarm.Sensors(mass_noise=args.noise)
    print(f"mass-angle noise {args.noise * 1e3:g} mrad, {args.seeds} seeds; per time after "
          "the motion starts: median estimate/payload [10th, 90th percentile] (median "
          "stated relative standard deviation)")
    print("| payload | " + " | ".join(f"{t:g} s" for t in TIMES) + " |")
    print("|---|" + "---|" * len(TIMES))
    methods = (("(19)", "double-integration"), ("output-error", "output-error"))
    for payload in args.payloads:
        ratios = {(m, t): [] for m, _ in methods for t in TIMES}
        stated = {(m, t): [] for m, _ in methods for t in TIMES}
        for seed in range(args.seeds):
            result = flexarm.simulate(arm.with_tip_mass(payload), controller, seed=seed,
                                      sensors=sensors, duration=START + max(TIMES) + 0.01)
            for label, method in methods:
                estimator = PayloadEstimator(arm, period=controller.period, start=START,
                                             method=method, release_after=10.0,
                                             max_time=20.0, max_uncertainty=0.0)
                for t, motor, masses in zip(result.t, result.measured_motor_angle,
                                            result.measured_mass_angles):
                    estimator.update(t, motor, masses)
                    for when in TIMES:
                        if abs(t - START - when) < 0.5 * controller.period:
                            running = estimator.running
                            ratios[label, when].append(np.nan if running is None
                                                       else running / payload)
                            stated[label, when].append(np.nan if running is None
                                                       else estimator.uncertainty)
        for label, _ in methods:
            cells = [f"{np.nanmedian(ratios[label, t]):.2f} [{np.nanpercentile(ratios[label, t], 10):.2f}, "
                     f"{np.nanpercentile(ratios[label, t], 90):.2f}] ({np.nanmedian(stated[label, t]):.2f})"
                     for t in TIMES]
            print(f"| {payload * 1e3:g} g, {label} | " + " | ".join(cells) + " |", flush=True)
        bound = estimate_bound(payload, TIMES, sensors=sensors)
        print(f"| {payload * 1e3:g} g, bound | " + " | ".join(
            f"±{a:.1%} / ±{b:.1%}" for a, b in zip(bound["mass_angles"], bound["with_motor"]))
            + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
