"""Issue 12's adaptive targets on the example beam (examples/distributed-beam.toml):
payload estimate and the move's RMS tip error against a controller designed for the true
tip mass, as the lumps grow. Prints the Markdown table of docs/distributed-beams.md
("Adaptive runs on the full arm").

For each number of lumps and payload (the point mass at the tip; the full arm's tip lump
is that plus its share of the beam): ``build_controller(arm, "adaptive")`` on the arm
file's design (0.5 % damping, sensors at 0.25 m and the tip), simulated on the full arm
with the default sensors (0.1 mrad of mass-angle noise) for the controller's horizon plus
a 4 s hold; the payload estimate (``result.payload_estimate`` less the beam's share),
its error, the RMS tip error over the move (phase 3,
:func:`~flexarm.analysis.metrics.phase_rms_tip_error`), the same for a nominal controller
designed for the true tip mass, their ratio, and the largest |tip error| over the last
second (stability over the hold).

    PYTHONPATH=src .venv/bin/python benchmarks/beam_adaptive.py [--lumps 10 40] [--seeds 0 1 2 3] [--noise 1e-3] [--damping 0.002]
"""

import argparse
import dataclasses
import os
import sys

import numpy as np

import flexarm
from flexarm.analysis.metrics import phase_rms_tip_error
from flexarm.model.geometry import lumped_distributed_beam

EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "examples", "distributed-beam.toml")
L, EI, RHO, TIP = 0.5, 0.1, 0.12, 0.054
PAYLOADS = (0.018, 0.054, 0.162)


def example_beam(lumps: int, damping: float | None = None) -> flexarm.Arm:
    """The example arm with ``lumps`` lumps (its sensors and maneuver; its damping unless
    ``damping`` is given)."""
    arm = flexarm.load_arm(EXAMPLE)
    beam, _ = lumped_distributed_beam(L, EI, RHO, TIP, lumps)
    damping = arm.beam.damping if damping is None else damping
    return dataclasses.replace(arm, beam=dataclasses.replace(beam, damping=damping))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lumps", type=int, nargs="+", default=[10, 40])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--damping", type=float, default=None,
                        help="modal damping ratio (default: the example's 0.005)")
    parser.add_argument("--noise", type=float, default=None,
                        help="mass-angle noise [rad] (default: the default sensors' 1e-4)")
    args = parser.parse_args(argv)
    sensors = None if args.noise is None else flexarm.Sensors(mass_noise=args.noise)
    print("| lumps | payload | seed | estimate | error | RMS, adaptive | for the true mass "
          "| adaptive / true | last second, max abs |")
    print("|---|---|---|---|---|---|---|---|---|")
    for lumps in args.lumps:
        arm = example_beam(lumps, args.damping)
        share = arm.tip_mass - TIP
        ctrl = flexarm.build_controller(arm, "adaptive")
        for payload in PAYLOADS:
            plant = arm.with_tip_mass(share + payload)
            truth = flexarm.build_controller(plant, "nominal")
            for seed in args.seeds:
                result = flexarm.simulate(plant, ctrl, seed=seed, duration=ctrl.horizon + 4.0,
                                          sensors=sensors)
                reference = flexarm.simulate(plant, truth, seed=seed, duration=truth.horizon,
                                             sensors=sensors)
                estimate = (result.payload_estimate or float("nan")) - share
                adaptive, true = phase_rms_tip_error(result), phase_rms_tip_error(reference)
                late = result.t > result.t[-1] - 1.0
                print(f"| {lumps} | {payload * 1e3:.0f} g | {seed} | {estimate * 1e3:.2f} g "
                      f"| {100 * (estimate / payload - 1):+.2f} % | {adaptive * 1e3:.2f} mrad "
                      f"| {true * 1e3:.2f} mrad | {adaptive / true:.2f} "
                      f"| {np.abs(result.tip_error[late]).max() * 1e3:.2f} mrad |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
