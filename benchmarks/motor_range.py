"""Issue 31's targets over motors and beams: the inner loop designed for each arm's own
motor (``motor_loop="auto"``, :func:`~flexarm.control.motor_loop_design.motor_loop_for`)
and the adaptive controller on it. Prints the Markdown tables of docs/motor-loop.md
("Any motor").

Table 1 (``--loops``): the loop alone over motors ``J`` × ``K/J`` × current limit — the
design's wall time (one core, cold cache), its worst 1 % settling time and overshoot over
the design steps (``σ/10`` and 0.01–0.5 rad), and the period the motor asks for
(:func:`~flexarm.control.motor_loop_design.period_advice`).

Table 2 (``--arms``): for each motor ``J`` × ``K/J`` (3 A) and beam (length ``L``, modal
damping ``ζ``, its inertia about the hub ``ratio`` times the motor's, first clamped mode
6 rad/s as the paper's arms; :func:`scaled_arm`), ``build_controller(arm, "adaptive")`` (default
options), then the arm simulated with 1/3, 1 and 3 times the nominal tip mass, 1 mrad of
mass-angle noise (``Sensors(mass_noise=1e-3)``), seed 0, for the controller's horizon
plus 2 s: stable (:func:`~flexarm.analysis.metrics.tip_metrics`), and the payload
estimate's error.

    PYTHONPATH=src .venv/bin/python benchmarks/motor_range.py --loops
    PYTHONPATH=src .venv/bin/python benchmarks/motor_range.py --arms [--seeds 0 1]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import sys
import time

import flexarm
from flexarm.analysis.metrics import tip_metrics
from flexarm.control.motor_loop_choice import _designed_loop
from flexarm.control.motor_loop_design import MotorScales, motor_loop_for, period_advice
from flexarm.model.arm import Arm, Maneuver, Motor
from flexarm.model.geometry import lumped_distributed_beam

INERTIAS = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 0.1, 1.0)
SPECIFIC_TORQUES = (30.0, 100.0, 300.0, 1000.0, 5000.0)     # K/J [rad/(A s^2)]
LIMITS = (1.0, 3.0, 10.0)
ARM_INERTIAS = (1e-5, 0.1)
ARM_TORQUES = (30.0, 300.0, 5000.0)
BEAMS = ((0.3, 0.005), (1.0, 0.01))
#: the beam and its tip mass together are this many times the motor's inertia about the hub
INERTIA_RATIOS = (3.0, 10.0, 30.0)
#: first clamped mode [rad/s] of every beam of table 2
FIRST_MODE = 6.0
PAYLOAD_FACTORS = (1 / 3, 1.0, 3.0)


def scaled_motor(inertia: float, specific_torque: float, limit: float = 3.0) -> Motor:
    """A motor of inertia ``J``, ``K = (K/J) J``, viscous friction ``V = 2.2 J`` (the paper
    motor's ``V/J``), Coulomb friction 2 % of full torque."""
    torque = specific_torque * inertia
    return Motor(inertia=inertia, viscous_friction=2.2 * inertia, torque_constant=torque,
                 coulomb_friction=0.02 * torque * limit, current_limit=limit)


def scaled_arm(motor: Motor, length: float, damping: float, ratio: float = 10.0,
               lumps: int = 10) -> Arm:
    """``motor`` driving a uniform beam of ``length`` whose mass equals its tip mass ``M``,
    with ``M L² + ρ L³/3 = ratio · J`` (so ``M = 0.75 · ratio · J / L²``)
    and the flexural rigidity that puts the first clamped mode at :data:`FIRST_MODE`
    (``ω₁² ≈ 3 EI/(L³ (M + 0.24 ρL))``, then rescaled exactly); 0.3 rad in 1 s."""
    tip = 0.75 * ratio * motor.inertia / length**2
    density = tip / length
    ei = FIRST_MODE**2 * length**3 * (tip + 0.24 * tip) / 3.0
    beam, _ = lumped_distributed_beam(length, ei, density, tip, lumps)
    probe = Arm("probe", beam, motor)
    ei *= (FIRST_MODE / float(probe.natural_frequencies()[0])) ** 2
    beam, _ = lumped_distributed_beam(length, ei, density, tip, lumps)
    return Arm(f"J={motor.inertia:g} K/J={motor.torque_constant / motor.inertia:g} "
               f"L={length:g} zeta={damping:g} ratio={ratio:g}",
               dataclasses.replace(beam, damping=damping), motor,
               Maneuver(distance=0.3, duration=1.0))


def loops_table() -> None:
    print("| J [kg m²] | K/J [rad/(A s²)] | i_max [A] | design [s] | worst settling [ms] "
          "| overshoot [%] | A(z) | B(z) | motor period T_m [ms] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for inertia, specific, limit in itertools.product(INERTIAS, SPECIFIC_TORQUES, LIMITS):
        motor = scaled_motor(inertia, specific, limit)
        start = time.perf_counter()
        result = motor_loop_for(motor)
        took = time.perf_counter() - start
        d = result.design
        advice = period_advice(motor, 0.003, beam_frequency=FIRST_MODE, outer_ratio=2)
        print(f"| {inertia:g} | {specific:g} | {limit:g} | {took:.2f} "
              f"| {result.worst_settling_time * 1e3:.0f} | {max(result.overshoots) * 100:.3f} "
              f"| {d.a0:.4g} {d.a1:+.4g} z⁻¹ | {d.b0:.4g} {d.b1:+.4g} z⁻¹ "
              f"| {advice['motor_period_s'] * 1e3:.3g} |", flush=True)


def arms_table(seeds) -> None:
    print("| J [kg m²] | K/J | L [m] | ζ | beam/hub | design [s] | loop settling [ms] "
          "| loop overshoot [%] | 1/3× | 1× | 3× |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    sensors = flexarm.Sensors(mass_noise=1e-3)
    for inertia, specific in itertools.product(ARM_INERTIAS, ARM_TORQUES):
        motor = scaled_motor(inertia, specific)
        for (length, damping), ratio in itertools.product(BEAMS, INERTIA_RATIOS):
            arm = scaled_arm(motor, length, damping, ratio)
            _designed_loop.cache_clear()
            start = time.perf_counter()
            try:
                ctrl = flexarm.build_controller(arm, "adaptive")
            except flexarm.FlexarmError as exc:
                print(f"| {inertia:g} | {specific:g} | {length:g} | {damping:g} | {ratio:g} | — | — | — "
                      f"| design failed: {str(exc)[:80]} | | |", flush=True)
                continue
            took = time.perf_counter() - start
            loop = motor_loop_for(motor)
            cells = []
            for factor in PAYLOAD_FACTORS:
                mass = arm.tip_mass * factor
                for seed in seeds:
                    result = flexarm.simulate(arm.with_tip_mass(mass), ctrl, seed=seed,
                                              duration=ctrl.horizon + 2.0, sensors=sensors)
                    stable = tip_metrics(result).stable
                    estimate = result.payload_estimate
                    error = float("nan") if estimate is None else 100 * (estimate / mass - 1)
                    cells.append(f"{'stable' if stable else 'UNSTABLE'}, {error:+.1f} %")
            per_factor = [", ".join(cells[i * len(seeds):(i + 1) * len(seeds)])
                          for i in range(len(PAYLOAD_FACTORS))]
            print(f"| {inertia:g} | {specific:g} | {length:g} | {damping:g} | {ratio:g} | {took:.1f} "
                  f"| {loop.worst_settling_time * 1e3:.0f} | {max(loop.overshoots) * 100:.3f} | "
                  + " | ".join(per_factor) + " |", flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--loops", action="store_true", help="table 1: the loop alone")
    parser.add_argument("--arms", action="store_true", help="table 2: adaptive runs")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    args = parser.parse_args(argv)
    MotorScales.of(scaled_motor(1e-3, 300.0), 0.003)      # imports before the first timing
    motor_loop_for(scaled_motor(1e-3, 300.0))             # compiles the step kernel
    if args.loops or not args.arms:
        loops_table()
    if args.arms:
        arms_table(args.seeds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
