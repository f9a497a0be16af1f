"""Payload estimates and stability under mass-angle sensor noise: the paper's conditions
(least squares solved for the mass, released at 0.15 s whatever its spread, angles
unfiltered, retuned gain unlimited, two-mass feedback by pole placement and phase 2 a step
of the reference with the feedback on backward differences) against
flexarm's defaults (solved for 1/m, released once within 5 % and refined within 2 %,
100 rad/s filter and the current-noise limit on the minimum-phase scheme, retune="auto"
and the planned phase 2 with the observer-fed feedback on the general one), on both paper arms, nominal design 54 g. Prints a table (mean and
standard deviation of the error, worst error, median release time, rejections, stable
runs, median RMS tip error, and the nominal controller's median RMS error for
comparison) and draws the estimate-vs-noise figure of docs/estimation.md.

    .venv/bin/python benchmarks/estimation_noise.py [--seeds 20] [--plot docs/images/estimation_noise.png]
"""

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import flexarm  # noqa: E402
import flexarm.adapt.supervisor  # noqa: E402
from flexarm.analysis.metrics import run_record  # noqa: E402

CASES = [("single-mass", 0.054), ("single-mass", 0.142), ("single-mass", 0.01573),
         ("two-mass", 0.054), ("two-mass", 0.133)]
NOISES = (1e-4, 3e-4, 1e-3, 3e-3)
PAPER = {"regression": "mass", "max_uncertainty": 0.0, "release_after": 0.15,
         "measurement_filter": None, "noise_budget": None, "retune": "poles"}
#: the paper's phase 2 on the two-mass arm: a step of the reference, feedback on (17), the
#: paper's rest test (0.1 s, no wait for a period of the slowest oscillation)
PAPER_TWO_MASS = {**PAPER, "supervisor": flexarm.adapt.supervisor.SupervisorSettings(
    planned_return=False, rest_periods=0.0)}
FORMS = {"paper's conditions": PAPER, "defaults": {}}


def conditions(form, arm_name):
    """The options of ``form`` for ``arm_name``."""
    options = FORMS[form]
    return PAPER_TWO_MASS if options is PAPER and arm_name == "two-mass" else options


#: 1 mrad of noise with a 2 mrad calibration offset on the tip angle (table only)
OFFSET = (1e-3, 2e-3)


def _sensors(arm_name, noise):
    if noise == OFFSET:
        offset = OFFSET[1] if arm_name == "single-mass" else (0.0, OFFSET[1])
        return flexarm.Sensors(mass_noise=OFFSET[0], mass_offset=offset)
    return flexarm.Sensors(mass_noise=noise)


def statistics(arm_name, payload, noise, seeds, options, kind="adaptive"):
    nominal = flexarm.load_arm(arm_name)
    ctrl = flexarm.build_controller(nominal, kind, **options)
    errors, released, stable, rms, rejected = [], [], [], [], 0
    for seed in range(seeds):
        result = flexarm.simulate(nominal.with_tip_mass(payload), ctrl, seed=seed,
                                  sensors=_sensors(arm_name, noise))
        record = run_record(result, experiment="", figure=None, controller=kind)
        stable.append(record["stable"])
        rms.append(record["rms_tip_error_rad"])
        if kind != "adaptive":
            continue
        if result.payload_estimate is None:
            rejected += 1
        else:
            errors.append(result.payload_estimate / payload - 1)
            released.append(ctrl.estimator.released_at - ctrl.estimator.start)
    errors = np.array(errors)
    return {"mean": errors.mean() if errors.size else np.nan,
            "std": errors.std() if errors.size else np.nan,
            "worst": np.abs(errors).max() if errors.size else np.nan,
            "release": np.median(released) if released else np.nan,
            "rejected": rejected, "stable": sum(stable), "runs": seeds,
            "rms": float(np.median(rms)), "rms_runs": np.array(rms)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--plot", default=None)
    args = parser.parse_args()
    table = {}
    print("| arm | payload | noise | conditions | mean error | std | worst | median release "
          "| rejected | stable runs | median RMS tip error | nominal's RMS (stable) "
          "| runs > 1.1 × nominal's RMS |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for arm_name, payload in CASES:
        for noise in (*NOISES, OFFSET):
            for form in FORMS:
                options = conditions(form, arm_name)
                row = table[arm_name, payload, noise, form] = statistics(
                    arm_name, payload, noise, args.seeds, options)
                fixed = statistics(arm_name, payload, noise, args.seeds, options, kind="nominal")
                worse = int(np.sum(row["rms_runs"] > 1.1 * fixed["rms_runs"]))
                label = (f"{noise * 1e3:.1f} mrad" if noise != OFFSET else
                         f"{OFFSET[0] * 1e3:.0f} mrad + {OFFSET[1] * 1e3:.0f} mrad tip offset")
                print(f"| {arm_name} | {payload * 1e3:.2f} g | {label} | {form} "
                      f"| {100 * row['mean']:+.1f}% | {100 * row['std']:.1f}% "
                      f"| {100 * row['worst']:.1f}% | {row['release']:.3f} s "
                      f"| {row['rejected']}/{row['runs']} | {row['stable']}/{row['runs']} "
                      f"| {1e3 * row['rms']:.2f} mrad "
                      f"| {1e3 * fixed['rms']:.2f} mrad ({fixed['stable']}/{fixed['runs']}) "
                      f"| {worse}/{row['runs']} |",
                      flush=True)
    if args.plot:
        fig, grid = plt.subplots(2, len(CASES), figsize=(15, 6.4), sharey="row", sharex=True)
        for column, (arm_name, payload) in enumerate(CASES):
            top, bottom = grid[0, column], grid[1, column]
            for form, colour in zip(FORMS, ("tab:red", "tab:blue")):
                rows = [table[arm_name, payload, v, form] for v in NOISES]
                mean = np.array([row["mean"] for row in rows])
                std = np.array([row["std"] for row in rows])
                top.errorbar(np.array(NOISES) * 1e3, 100 * mean, yerr=100 * std, marker="o",
                             capsize=3, color=colour, label=form)
                bottom.plot(np.array(NOISES) * 1e3,
                            [100 * row["stable"] / row["runs"] for row in rows],
                            marker="s", color=colour, label=form)
            top.axhline(0.0, color="black", linewidth=0.8)
            top.set_title(f"{arm_name}, {payload * 1e3:.4g} g", fontsize=10)
            bottom.set_xscale("log")
            bottom.set_xticks(np.array(NOISES) * 1e3, [f"{v * 1e3:g}" for v in NOISES])
            bottom.minorticks_off()
            bottom.set_xlabel("mass-angle noise [mrad]")
            bottom.set_ylim(-5, 105)
            for ax in (top, bottom):
                ax.grid(alpha=0.3)
        grid[0, 0].set_ylabel("estimate error [%] (mean ± std)")
        grid[1, 0].set_ylabel("stable adaptive runs [%]")
        grid[0, 0].legend(fontsize=8, loc="lower left")
        fig.suptitle(f"Payload estimate and stability vs sensor noise, {args.seeds} seeds each "
                     "(nominal design 54 g; rejected estimates left out)", fontsize=11)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
