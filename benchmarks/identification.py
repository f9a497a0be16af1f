"""Issue 25's targets, measured: identification of flexarm's own plant and of a 40-lump
distributed beam the model does not contain. Prints the Markdown tables of
docs/identification.md (``--markdown``), writes its figures (``--figures DIR``).

1. **Own plant** (``--arms``, ``--seeds``; ``NAME@ZETA`` is that arm with modal damping
   ``ZETA``, the paper's arms being undamped): for each arm and seed, ``flexarm.simulate`` of
   ``build_controller(arm, "excite")`` (20 s of excitation) with 1 mrad of mass-angle
   noise, 2 mrad sensor offsets and the motor starting at a random fraction of an encoder
   count (so that the encoder's quantisation differs between runs, as between
   experiments), written as a run log, read back and identified with the radii
   (``radius_from_identified``) and ``K`` given. Per arm: the largest error over the seeds
   of the natural frequencies, the damping (percentage points), ``J``, ``V``, ``CF`` and
   the tip mass, and the coverage of the stated standard deviations: the share of the
   errors within 2 of them, and the RMS of error/std (1 if the stated deviations are
   right), and that RMS by quantity.
2. **Distributed beam** (``--beam``): examples/distributed-beam.toml with 40 lumps (0.5 %
   modal damping, sensors at 0.25 m and the tip), excited and logged at its hub and two
   sensors, identified as a two-mass model; the frequencies against the 40-lump arm's
   first two, the validation on another seed's log (fit per channel), and the adaptive
   controller designed from the identified model run on the 40-lump plant
   (:func:`flexarm.identify.measured_on`) at 1/3, 1 and 3 times the 54 g payload with the
   default sensors (0.1 mrad) and with 1 mrad: stable, the estimate against the
   identified tip mass plus the payload's change.
3. **Time** (``--cli``): the whole ``flexarm identify`` command (a new process: imports
   included) on one 20 s log per arm, wall clock.

    PYTHONPATH=src .venv/bin/python benchmarks/identification.py [--arms single-mass two-mass examples/three-mass.toml two-mass@0.005] [--seeds 8] [--beam] [--cli] [--markdown] [--figures docs/images]
"""

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import flexarm
from flexarm.analysis.metrics import run_record
from flexarm.analysis.run_log import read_run_log, write_run_log
from flexarm.identify import identify, measured_on, validate
from flexarm.identify.logs import experiment_from_log
from flexarm.model.geometry import radius_from_identified

ROOT = Path(__file__).resolve().parent.parent
BAND = (2.0, 100.0)
NOISE = 1e-3
OFFSET = 0.002
COUNT = 2 * np.pi / 10000
PAYLOADS = (0.018, 0.054, 0.162)
NOMINAL_PAYLOAD = 0.054


def arm_named(name: str):
    """The arm ``name`` (a preset or an arm file), or ``NAME@ZETA``: that arm with the
    modal damping ratio ``ZETA`` (the paper's arms are undamped: a damped variant shows the
    damping's identification)."""
    name, _, zeta = name.partition("@")
    arm = flexarm.load_arm(name)
    if zeta:
        arm = dataclasses.replace(arm, beam=dataclasses.replace(arm.beam, damping=float(zeta)))
    return arm


def excitation_log(arm, seed: int, path: Path, noise: float = NOISE):
    """Simulate the excitation of ``arm`` (seeded noise, offsets, a random sub-count start)
    and write its log at ``path``; the result."""
    controller = flexarm.build_controller(arm, "excite")
    start = float(np.random.default_rng(1000 + seed).uniform(0.0, COUNT))
    result = flexarm.simulate(arm, controller, seed=seed, initial_motor_angle=start,
                              sensors=flexarm.Sensors(mass_noise=noise, mass_offset=OFFSET))
    write_run_log(result, path)
    return result


TRUTH_NAMES = ("natural_frequencies", "damping", "inertia", "viscous_friction",
               "coulomb_friction", "tip_mass")


def truth(arm) -> dict:
    return {"natural_frequencies": arm.natural_frequencies(), "damping": np.array([arm.beam.damping]),
            "inertia": np.array([arm.motor.inertia]),
            "viscous_friction": np.array([arm.motor.viscous_friction]),
            "coulomb_friction": np.array([arm.motor.coulomb_friction]),
            "tip_mass": np.array([arm.tip_mass])}


def own_plant(arms, seeds, folder: Path):
    rows = []
    for name in arms:
        arm = arm_named(name)
        radii = radius_from_identified(arm.beam)
        errors = {key: [] for key in truth(arm)}
        z = []
        by_key = {key: [] for key in truth(arm)}
        times = []
        for seed in range(seeds):
            path = folder / f"{Path(name).stem.replace('@', '-')}-{seed}.csv"
            excitation_log(arm, seed, path)
            experiment = experiment_from_log(read_run_log(path, arm.n), current_limit=3.0,
                                             band=BAND)
            started = time.perf_counter()
            result = identify([experiment], radii=radii,
                              torque_constant=arm.motor.torque_constant, current_limit=3.0,
                              band=BAND)
            times.append(time.perf_counter() - started)
            derived = result.derived()
            for key, value in truth(arm).items():
                estimate, std = derived[key]
                error = np.ravel(estimate) - value
                errors[key].append(error)
                estimated = np.ravel(std) > 0
                ratio = np.ravel(error)[estimated] / np.ravel(std)[estimated]
                by_key[key].extend(ratio)
                z.extend(ratio)
            print(f"{name} seed {seed}: {times[-1]:.1f} s", file=sys.stderr, flush=True)
        z = np.array(z)
        true = truth(arm)
        rows.append({
            "arm": name, "seeds": seeds,
            "frequencies": float(np.max(np.abs(np.array(errors["natural_frequencies"])
                                               / true["natural_frequencies"]))),
            "damping_pp": float(100 * np.max(np.abs(errors["damping"]))),
            "inertia": float(np.max(np.abs(errors["inertia"])) / arm.motor.inertia),
            "viscous": float(np.max(np.abs(errors["viscous_friction"])) / arm.motor.viscous_friction),
            "coulomb": float(np.max(np.abs(errors["coulomb_friction"])) / arm.motor.coulomb_friction),
            "tip": float(np.max(np.abs(errors["tip_mass"])) / arm.tip_mass),
            "within_2": float(np.mean(np.abs(z) <= 2.0)), "rms_z": float(np.sqrt(np.mean(z**2))),
            "max_z": float(np.max(np.abs(z))), "count": int(z.size),
            "rms_z_by": {key: float(np.sqrt(np.mean(np.square(v)))) if v else None
                         for key, v in by_key.items()},
            "time": (float(np.median(times)), float(np.max(times)))})
    return rows


def beam_arm(lumps: int = 40):
    text = (ROOT / "examples" / "distributed-beam.toml").read_text().replace(
        "lumps = 10", f"lumps = {lumps}")
    folder = Path(tempfile.mkdtemp())
    path = folder / f"beam{lumps}.toml"
    path.write_text(text)
    return flexarm.load_arm(path)


def beam_study(folder: Path, figures: Path | None):
    arm = beam_arm(40)
    positions = [0.25, 0.5]
    log, other = folder / "beam-id.csv", folder / "beam-validation.csv"
    excitation_log(arm, 0, log)
    excitation_log(arm, 1, other)
    experiment = experiment_from_log(read_run_log(log, 2), current_limit=3.0, band=BAND)
    started = time.perf_counter()
    result = identify([experiment], radii=positions, torque_constant=arm.motor.torque_constant,
                      current_limit=3.0, band=BAND, name="40-lump beam, identified",
                      maneuver=arm.maneuver)
    elapsed = time.perf_counter() - started
    derived = result.derived()
    model = result.arm
    validation = validate(model, str(other))
    runs = []
    share = arm.tip_mass - NOMINAL_PAYLOAD
    for noise in (1e-4, 1e-3):
        for payload in PAYLOADS:
            controller = measured_on(flexarm.build_controller(model, "adaptive"), arm, positions)
            run = flexarm.simulate(arm.with_tip_mass(share + payload), controller, seed=0,
                                   sensors=flexarm.Sensors(mass_noise=noise),
                                   duration=controller.horizon + 4.0)
            record = run_record(run, experiment="identified", figure=None, controller="adaptive")
            wanted = model.tip_mass + payload - NOMINAL_PAYLOAD
            estimate = (None if run.payload_estimate is None
                        else run.payload_estimate - controller.reduction.tip_offset)
            runs.append({"noise": noise, "payload": payload, "stable": record["stable"],
                         "rms": record["rms_tip_error_rad"], "estimate": estimate,
                         "wanted": wanted,
                         "error": None if estimate is None else estimate / wanted - 1})
    if figures is not None:
        from flexarm.identify.figures import identification_figure, validation_figure

        identification_figure(result, [experiment]).savefig(figures / "identification_beam.png",
                                                            dpi=100)
        validation_figure(validation).savefig(figures / "validation_beam.png", dpi=100)
    return {"arm": arm, "result": result, "derived": derived, "validation": validation,
            "runs": runs, "time": elapsed}


def cli_times(arms, folder: Path):
    out = []
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), OPENBLAS_NUM_THREADS="1")
    for name in arms:
        arm = arm_named(name)
        radii = radius_from_identified(arm.beam)
        path = folder / f"cli-{Path(name).stem.replace('@', '-')}.csv"
        excitation_log(arm, 0, path)
        command = [sys.executable, "-m", "flexarm", "identify", str(path), "--torque-constant",
                   f"{float(arm.motor.torque_constant)!r} N*m/A", "--radii",
                   ",".join(f"{float(r)!r} m" for r in radii), "--out", str(folder / "arm.toml")]
        started = time.perf_counter()
        subprocess.run(command, check=True, env=env, capture_output=True)
        out.append((name, time.perf_counter() - started))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arms", nargs="*",
                        default=["single-mass", "two-mass", "examples/three-mass.toml",
                                 "two-mass@0.005"])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--beam", action="store_true")
    parser.add_argument("--cli", action="store_true")
    parser.add_argument("--markdown", action="store_true")
    parser.add_argument("--figures", type=Path, default=None)
    args = parser.parse_args(argv)
    folder = Path(tempfile.mkdtemp())
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    if args.arms and args.seeds:
        rows = own_plant(args.arms, args.seeds, folder)
        print("\n| arm | seeds | frequencies | damping | J | V | CF | tip mass | errors within 2 s.d. "
              "| RMS error/s.d. | largest | fit [s], median (max) |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['arm']} | {r['seeds']} | {100 * r['frequencies']:.3g} % | "
                  f"{r['damping_pp']:.2g} pp | {100 * r['inertia']:.3g} % | "
                  f"{100 * r['viscous']:.3g} % | {100 * r['coulomb']:.3g} % | "
                  f"{100 * r['tip']:.3g} % | {100 * r['within_2']:.0f} % of {r['count']} | "
                  f"{r['rms_z']:.2f} | {r['max_z']:.2f} | {r['time'][0]:.1f} ({r['time'][1]:.1f}) |")
        print("\nRMS of error / stated s.d. by quantity:")
        print("| arm | " + " | ".join(TRUTH_NAMES) + " |")
        print("|---|" + "---|" * len(TRUTH_NAMES))
        for r in rows:
            print(f"| {r['arm']} | " + " | ".join(
                "—" if r["rms_z_by"][k] is None else f"{r['rms_z_by'][k]:.2f}"
                for k in TRUTH_NAMES) + " |")
    if args.figures is not None:
        from flexarm.identify.figures import excitation_figure, identification_figure

        arm = flexarm.load_arm("two-mass")
        path = folder / "figure.csv"
        run = excitation_log(arm, 0, path)
        excitation_figure(run).savefig(args.figures / "identification_excitation.png", dpi=100)
        experiment = experiment_from_log(read_run_log(path, 2), current_limit=3.0, band=BAND)
        result = identify([experiment], radii=radius_from_identified(arm.beam),
                          torque_constant=arm.motor.torque_constant, current_limit=3.0,
                          band=BAND, name="two-mass, identified")
        identification_figure(result, [experiment]).savefig(
            args.figures / "identification_two_mass.png", dpi=100)
    if args.beam:
        beam = beam_study(folder, args.figures)
        arm, derived = beam["arm"], beam["derived"]
        omega, std = derived["natural_frequencies"]
        true = arm.natural_frequencies()[:2]
        print(f"\n40-lump beam, identified in {beam['time']:.1f} s: a two-mass model from the hub "
              "and the sensors at 0.25 m and 0.5 m")
        print("\n| quantity | 40-lump arm | identified | ± stated s.d. |")
        print("|---|---|---|---|")
        for k in range(2):
            print(f"| mode {k + 1} [rad/s] | {true[k]:.4g} | {omega[k]:.4g} "
                  f"({100 * (omega[k] / true[k] - 1):+.2f} %) | {std[k]:.2g} |")
        zeta, zeta_std = derived["damping"]
        print(f"| modal damping | {100 * arm.beam.damping:.2g} % | {100 * zeta[0]:.3g} % | "
              f"{100 * zeta_std[0]:.2g} % |")
        for key, label, value in (("inertia", "J [kg·m²]", arm.motor.inertia),
                                  ("viscous_friction", "V [N·m·s/rad]", arm.motor.viscous_friction),
                                  ("coulomb_friction", "CF [N·m]", arm.motor.coulomb_friction)):
            v, s = derived[key]
            print(f"| {label} | {value:.4g} | {v[0]:.4g} ({100 * (v[0] / value - 1):+.1f} %) | "
                  f"{s[0]:.2g} |")
        masses, mass_std = derived["masses"]
        print(f"| masses [g] | (40 lumps; tip lump {arm.tip_mass * 1e3:.4g}) | "
              + ", ".join(f"{m * 1e3:.4g}" for m in masses) + " | "
              + ", ".join(f"{s * 1e3:.2g}" for s in mass_std) + " |")
        print("\nvalidation on another log (seed 1): " + ", ".join(
            f"{c.name} {c.fit_percent:.1f} %" for c in beam["validation"].channels))
        print("\n| sensors | payload | stable | RMS tip error | estimate (model) | expected | error |")
        print("|---|---|---|---|---|---|---|")
        for r in beam["runs"]:
            estimate = ("rejected" if r["estimate"] is None else f"{r['estimate'] * 1e3:.4g} g")
            error = "—" if r["error"] is None else f"{100 * r['error']:+.1f} %"
            print(f"| {r['noise'] * 1e3:g} mrad | {r['payload'] * 1e3:g} g | {r['stable']} | "
                  f"{r['rms'] * 1e3:.3g} mrad | {estimate} | {r['wanted'] * 1e3:.4g} g | {error} |")
    if args.cli:
        print("\n| arm | flexarm identify, wall clock [s] |")
        print("|---|---|")
        for name, seconds in cli_times(args.arms, folder):
            print(f"| {name} | {seconds:.1f} |")
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
