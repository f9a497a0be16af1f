"""Payload estimates under mass-angle sensor noise: the paper's least-squares form
(``regression="mass"``) against flexarm's default (``regression="compliance"``, released
only when its standard deviation is within 5 %), on both paper arms, nominal design
54 g. Prints a table (mean and standard deviation of the error, worst error, median
release time, rejections, stable runs) and draws the estimate-vs-noise figure of
docs/estimation.md.

    .venv/bin/python benchmarks/estimation_noise.py [--seeds 20] [--plot docs/images/estimation_noise.png]
"""

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import flexarm  # noqa: E402
from flexarm.analysis.metrics import run_record  # noqa: E402

CASES = [("single-mass", 0.054), ("single-mass", 0.142), ("single-mass", 0.01573),
         ("two-mass", 0.054), ("two-mass", 0.133)]
NOISES = (1e-4, 3e-4, 1e-3, 3e-3)
FORMS = {"paper's form (mass)": {"regression": "mass", "max_uncertainty": 0.0},
         "compliance, ≤ 5 % (default)": {}}


def statistics(arm_name, payload, noise, seeds, options):
    nominal = flexarm.load_arm(arm_name)
    ctrl = flexarm.build_controller(nominal, "adaptive", **options)
    errors, released, stable, rejected = [], [], [], 0
    for seed in range(seeds):
        result = flexarm.simulate(nominal.with_tip_mass(payload), ctrl, seed=seed,
                                  sensors=flexarm.Sensors(mass_noise=noise))
        stable.append(run_record(result, experiment="", figure=None, controller="adaptive")["stable"])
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
            "rejected": rejected, "stable": sum(stable), "runs": seeds}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--plot", default=None)
    args = parser.parse_args()
    table = {}
    print(f"{'arm':12s} {'payload':>8s} {'noise':>6s} {'form':28s} {'mean':>7s} {'std':>6s} "
          f"{'worst':>6s} {'release':>8s} {'rejected':>8s} {'stable':>7s}")
    for arm_name, payload in CASES:
        for noise in NOISES:
            for form, options in FORMS.items():
                row = table[arm_name, payload, noise, form] = statistics(
                    arm_name, payload, noise, args.seeds, options)
                print(f"{arm_name:12s} {payload * 1e3:6.2f} g {noise * 1e3:4.1f} mrad {form:28s} "
                      f"{100 * row['mean']:+6.1f}% {100 * row['std']:5.1f}% {100 * row['worst']:5.1f}% "
                      f"{row['release']:7.3f}s {row['rejected']:4d}/{row['runs']:<3d} "
                      f"{row['stable']:3d}/{row['runs']}")
    if args.plot:
        fig, axes = plt.subplots(1, len(CASES), figsize=(15, 3.8), sharey=True)
        for ax, (arm_name, payload) in zip(axes, CASES):
            for (form, options), colour in zip(FORMS.items(), ("tab:red", "tab:blue")):
                mean = np.array([table[arm_name, payload, v, form]["mean"] for v in NOISES])
                std = np.array([table[arm_name, payload, v, form]["std"] for v in NOISES])
                ax.errorbar(np.array(NOISES) * 1e3, 100 * mean, yerr=100 * std, marker="o",
                            capsize=3, color=colour, label=form)
            ax.axhline(0.0, color="black", linewidth=0.8)
            ax.set_xscale("log")
            ax.set_title(f"{arm_name}, {payload * 1e3:.4g} g", fontsize=10)
            ax.set_xlabel("mass-angle noise [mrad]")
            ax.grid(alpha=0.3)
        axes[0].set_ylabel("estimate error [%] (mean ± std)")
        axes[0].legend(fontsize=8, loc="lower left")
        fig.suptitle(f"Payload estimate vs sensor noise, {args.seeds} seeds each "
                     "(nominal design 54 g; rejected estimates left out)", fontsize=11)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
