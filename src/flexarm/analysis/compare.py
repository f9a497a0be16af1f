"""Is adaptation worth it? The paper's controllers against the practitioner's baselines
over the payload range (issue 15, ``flexarm compare``; docs/comparison.md).

- :func:`compare_scenarios`: payload × controller × seed on an arm, each run with a
  hold after its controller's horizon (so that every controller is judged over the same
  quiet time after its own planned motion, and the residual vibration is measured);
- the runs go through the sweep machinery (:func:`~flexarm.analysis.sweep.run_sweep`:
  in this process or on Dask by the sweep's size, Parquet/CSV); ``flexarm compare``
  takes several arms in one call (one table of runs, one summary, one figure);
- :func:`compare_summary`: one row per arm, payload and controller — mean RMS and maximum
  tip error, settling time, peak current, residual vibration over the seeds, and the
  fraction of stable runs;
- :func:`compare_figure`: RMS tip error, residual vibration and settling time against
  the payload, one line per controller, unstable points marked; one row of panels per
  arm.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from pathlib import Path

from ..errors import FlexarmValueError
from ..extras import require_analysis
from ..outputs import check_destination, temporary_beside
from .batch import CONTROLLERS, ScenarioError
from .sweep.command import MAX_WORKERS_PER_CORE, add_engine_option
from .sweep.engine import run_sweep
from .sweep.grid import MAX_SWEEP_RUNS, scenario_grid
from .sweep.io import SWEEP_SUFFIXES, sweep_files
from .sweep.ranges import _bounded_range, _count

__all__ = ["compare_scenarios", "compare_summary", "compare_figure", "compare_markdown",
           "add_compare_command", "cmd_compare", "DEFAULT_CONTROLLERS", "SUMMARY_COLUMNS"]

DEFAULT_CONTROLLERS = ("nominal", "adaptive", "zvd", "ei", "robust", "oracle")
#: Quiet time simulated after each controller's horizon [s] (the residual window).
DEFAULT_HOLD = 1.0

SUMMARY_COLUMNS = ("arm", "payload_kg", "controller", "runs", "stable_fraction",
                   "rms_tip_error_rad", "max_tip_error_rad", "settling_time_s",
                   "max_current_A", "residual_vibration_rad")


def compare_scenarios(arm: str, payloads, controllers=DEFAULT_CONTROLLERS, *, noise: float = 1e-4,
                      seeds=(0,), hold: float = DEFAULT_HOLD):
    """The runs of a comparison: every payload [kg] × controller × seed, mass-sensor
    noise ``noise`` [rad], each simulated ``hold`` [s] past its controller's horizon."""
    grid = scenario_grid(arm, payloads, controllers, noises=(noise,), seeds=seeds)
    return [dataclasses.replace(scenario, hold_s=hold) for scenario in grid]


def compare_summary(table):
    """One row per (arm, payload, controller), in the table's order: the means over the
    seeds of the RMS and maximum tip error (evaluation window, docs/sweeps.md), the
    settling time (NaN if any run did not settle), the peak current and the residual
    vibration, with the number of runs and the fraction judged stable."""
    import numpy as np
    import pandas as pd

    rows = []
    for (arm, payload, controller), group in table.groupby(["arm", "payload_kg", "controller"],
                                                           sort=False):
        settling = group["settling_time_s"].astype(float)
        rows.append({
            "arm": arm, "payload_kg": payload, "controller": controller,
            "runs": len(group), "stable_fraction": float(group["stable"].mean()),
            "rms_tip_error_rad": float(group["rms_tip_error_rad"].mean()),
            "max_tip_error_rad": float(group["max_tip_error_rad"].mean()),
            "settling_time_s": float(settling.mean()) if settling.notna().all() else np.nan,
            "max_current_A": float(group["max_current_A"].max()),
            "residual_vibration_rad": float(group["residual_vibration_rad"].mean()),
        })
    return pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))


def compare_markdown(summary, arm: str, payloads) -> str:
    """The summary of ``arm`` as a Markdown table (docs/comparison.md): a row per
    controller, a column per payload of ``payloads`` [kg] (each the nearest in the
    summary) with ``RMS / residual vibration [mrad] / settling time``, "**unstable**" (and
    the fraction of seeds, if some were stable) where a run was judged unstable, and the
    number of payloads at which every run was stable."""
    import numpy as np

    of_arm = summary[summary["arm"] == arm]
    if len(of_arm) == 0:
        raise ScenarioError(f"arm: {arm!r} is not in the summary")
    available = np.unique(of_arm["payload_kg"].to_numpy(dtype=float))
    shown = [float(available[np.argmin(np.abs(available - p))]) for p in payloads]
    header = ("| controller | " + " | ".join(f"{p * 1e3:.3g} g" for p in shown)
              + " | stable payloads |")
    lines = [header, "|---" * (len(shown) + 2) + "|"]
    for controller in dict.fromkeys(of_arm["controller"]):
        rows = of_arm[of_arm["controller"] == controller]
        cells = []
        for payload in shown:
            row = rows[np.isclose(rows["payload_kg"].to_numpy(dtype=float), payload,
                                  rtol=0, atol=1e-12)].iloc[0]
            settling = float(row["settling_time_s"])
            cell = (f"{row['rms_tip_error_rad'] * 1e3:.3g} / "
                    f"{row['residual_vibration_rad'] * 1e3:.2g} / "
                    + (f"{settling:.2f} s" if math.isfinite(settling) else "—"))
            fraction = float(row["stable_fraction"])
            if fraction < 1.0:
                cell += (" **unstable**" if fraction == 0.0 else
                         f" **unstable** ({round((1 - fraction) * row['runs'])} of {row['runs']})")
            cells.append(cell)
        stable = int(np.count_nonzero(rows["stable_fraction"].to_numpy(dtype=float) == 1.0))
        lines.append(f"| {controller} | " + " | ".join(cells)
                     + f" | {stable} of {len(rows)} |")
    return "\n".join(lines) + "\n"


_PANELS = (("rms_tip_error_rad", "RMS tip error [mrad]", 1e3, True),
           ("residual_vibration_rad", "residual vibration after the move [mrad]", 1e3, True),
           ("settling_time_s", "settling time (2 % band) [s]", 1.0, False))


def compare_figure(summary):
    """Three panels against the payload [g] — RMS tip error, residual vibration, settling
    time — one line per controller, one row of panels per arm of the summary; a point
    where any run was unstable (or did not settle, for the settling time) is marked with
    a red ×. Returns a ``matplotlib.figure.Figure`` (Agg canvas)."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    if len(summary) == 0:
        raise ScenarioError("summary: the comparison is empty; nothing to plot")
    arms = list(dict.fromkeys(summary["arm"]))
    height = 0.75 + 3.5 * len(arms)      # inches: the title and legend, then a row per arm
    figure = Figure(figsize=(13, height))
    FigureCanvasAgg(figure)
    grid = np.asarray(figure.subplots(len(arms), len(_PANELS), squeeze=False))
    controllers = list(dict.fromkeys(summary["controller"]))
    # one style per controller whatever the selection (red is the unstable marker's)
    known = list(dict.fromkeys([*CONTROLLERS, *controllers]))
    colours = [f"C{i}" for i in range(10) if i != 3]
    styles = {c: (colours[i % len(colours)], "os^vDP*X"[i % 8], "-" if i % 2 == 0 else "--")
              for i, c in enumerate(known) if c in controllers}
    for arm, axes in zip(arms, grid):
        of_arm = summary[summary["arm"] == arm]
        for ax, (column, label, scale, log) in zip(axes, _PANELS):
            values = of_arm[column].to_numpy(dtype=float) * scale
            top = float(np.nanmax(values)) * 1.08 if np.isfinite(values).any() else 1.0
            for controller in controllers:
                rows = of_arm[of_arm["controller"] == controller].sort_values("payload_kg")
                x = rows["payload_kg"].to_numpy() * 1e3
                y = rows[column].to_numpy(dtype=float) * scale
                unstable = rows["stable_fraction"].to_numpy() < 1.0
                if column == "settling_time_s":  # an unsettled run has no settling time: top
                    unstable = unstable | ~np.isfinite(y)
                    y = np.where(np.isfinite(y), y, top)
                colour, marker, line = styles[controller]
                ax.plot(x, y, marker=marker, linestyle=line, color=colour, label=controller,
                        markersize=4)
                ax.plot(x[unstable], y[unstable], "x", color="red", markersize=9, mew=2)
            if log:
                ax.set_yscale("log")
            ax.set_xlabel("tip mass (payload included) [g]")
            ax.set_ylabel(label)
            ax.grid(True, which="both", alpha=0.3)
        if len(arms) > 1:
            axes[1].set_title(arm, fontsize=11)
    handles, labels = [], []
    for controller in controllers:
        colour, marker, line = styles[controller]
        handles.append(Line2D([], [], marker=marker, linestyle=line, color=colour, markersize=4))
        labels.append(controller)
    handles.append(Line2D([], [], marker="x", color="red", linestyle="none", mew=2))
    labels.append("unstable or not settled (settling time: drawn at the top)")
    figure.legend(handles, labels, loc="upper center", ncol=len(labels), frameon=False,
                  bbox_to_anchor=(0.5, 1 - 0.3 / height), fontsize=9)
    figure.suptitle(f"{', '.join(arms)}: controllers over the payload range (means over the "
                    f"seeds)", fontsize=11)
    # fixed margins in inches (tight_layout would draw the figure once more: ~0.5 s):
    # 1.05 in above the panels (title, legend, row title), 0.55 in below, 0.85 in between
    # rows (axis label, next row's title), axes 2.65 in high
    figure.subplots_adjust(left=0.06, right=0.99, bottom=0.55 / height, top=1 - 1.05 / height,
                           wspace=0.28, hspace=0.85 / 2.65)
    return figure


# --------------------------------------------------------------------------------- CLI

def add_compare_command(subparsers):
    """Add ``flexarm compare`` to an ``argparse`` subparsers object; returns its parser."""
    cmp = subparsers.add_parser(
        "compare", help="the paper's controllers against input shaping, a robust fixed "
                        "controller and the oracle over the payload range, on one or "
                        "more arms")
    cmp.add_argument("arm", nargs="+",
                     help="preset names (single-mass, two-mass) or arm files (.toml); several "
                          "arms are compared in one call (one table, summary and figure)")
    cmp.add_argument("--payload", required=True,
                     help="tip masses: start:stop:count (18g:162g:10), a list or one value")
    cmp.add_argument("--controller", default=",".join(DEFAULT_CONTROLLERS),
                     help=f"comma list of {', '.join(CONTROLLERS)} (default "
                          f"{','.join(DEFAULT_CONTROLLERS)})")
    cmp.add_argument("--noise", default="0.1mrad",
                     help="mass-angle sensor noise std. dev. (default 0.1mrad)")
    cmp.add_argument("--seeds", default="1", help="number of noise seeds 0..N-1 (default 1)")
    cmp.add_argument("--hold", default=f"{DEFAULT_HOLD:g}s",
                     help=f"time simulated after each controller's own horizon, over which "
                          f"the residual vibration is measured (default {DEFAULT_HOLD:g}s)")
    cmp.add_argument("--out", help="write the table of every run to this .parquet or .csv file")
    cmp.add_argument("--summary", help="write the summary (one row per arm, payload and "
                                       "controller) to this .csv file")
    cmp.add_argument("--plot", help="write the figure to this .png, .pdf or .svg file")
    cmp.add_argument("--scheduler", help="existing Dask scheduler (tcp://host:port)")
    cmp.add_argument("--workers", default="2", help="worker processes of the local cluster (default 2)")
    cmp.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_engine_option(cmp)
    cmp.set_defaults(func=cmd_compare)
    return cmp


def cmd_compare(args) -> int:
    """Handler of ``flexarm compare``: every argument checked before any run; prints the
    summary and writes ``--out``, ``--summary``, ``--plot`` (without the analysis extra:
    one line saying what to install)."""
    from ..model.presets import load_arm
    from ..units import parse_quantity
    from .batch import available_cores

    require_analysis("flexarm compare")
    arms = list(dict.fromkeys(args.arm))
    names = [load_arm(arm).name for arm in arms]
    for arm, name in zip(arms, names):
        if names.count(name) > 1:
            raise FlexarmValueError(f"ARM: {arm!r} is another arm named {name!r}; expected arms "
                                    f"with distinct names (the tables tell them apart by name)")
    payloads = _bounded_range(args.payload, "kg", "--payload", positive=True)
    noises = _bounded_range(args.noise, "rad", "--noise", non_negative=True)
    if len(noises) != 1:
        raise FlexarmValueError(f"--noise: expected one noise level, got {args.noise!r}")
    controllers = [c.strip() for c in str(args.controller).split(",")]
    for controller in controllers:
        if controller not in CONTROLLERS:
            raise FlexarmValueError(f"--controller: expected a comma list of "
                                    f"{', '.join(CONTROLLERS)}, got {args.controller!r}")
    seeds = range(_count(args.seeds, "--seeds", maximum=MAX_SWEEP_RUNS))
    hold = float(parse_quantity(str(args.hold), "s", field="--hold"))
    if not (math.isfinite(hold) and hold > 0):
        raise FlexarmValueError(f"--hold: expected a time > 0 s, got {args.hold!r}")
    cores = available_cores()
    workers = _count(args.workers, "--workers", maximum=MAX_WORKERS_PER_CORE * cores,
                     limit=f" ({MAX_WORKERS_PER_CORE} × the {cores} usable cores)")
    if args.out is not None and Path(args.out).suffix.lower() not in SWEEP_SUFFIXES:
        raise FlexarmValueError(f"--out: expected a .parquet or .csv path, got {args.out!r}")
    if args.summary is not None and Path(args.summary).suffix.lower() != ".csv":
        raise FlexarmValueError(f"--summary: expected a .csv path, got {args.summary!r}")
    if args.plot is not None and Path(args.plot).suffix.lower() not in (".png", ".pdf", ".svg"):
        raise FlexarmValueError(f"--plot: expected a .png, .pdf or .svg path, got {args.plot!r}")
    for option in ("out", "summary", "plot"):
        if getattr(args, option) is not None:
            check_destination(Path(getattr(args, option)), f"--{option}")
    for sidecar in [] if args.out is None else sweep_files(args.out)[1:]:
        check_destination(sidecar, "--out")  # the CSV's metadata, NAME.csv.json
    total = len(arms) * len(payloads) * len(controllers) * len(seeds)
    if total > MAX_SWEEP_RUNS:
        raise FlexarmValueError(f"ARM × --payload × --controller × --seeds: {total} runs; "
                                f"expected at most {MAX_SWEEP_RUNS}")
    scenarios = [scenario for arm in arms
                 for scenario in compare_scenarios(arm, payloads, controllers, noise=noises[0],
                                                   seeds=seeds, hold=hold)]
    started = time.perf_counter()
    table = run_sweep(scenarios, scheduler=args.scheduler, workers=workers,
                      progress=not args.no_progress, out=args.out, engine=args.engine)
    wall = time.perf_counter() - started
    summary = compare_summary(table)
    failed = int(table["error"].notna().sum())
    print(f"{len(table)} runs in {wall:.1f} s (any cluster's start-up included); {failed} failed")
    shown = summary.assign(payload_g=summary["payload_kg"] * 1e3,
                           rms_mrad=summary["rms_tip_error_rad"] * 1e3,
                           max_mrad=summary["max_tip_error_rad"] * 1e3,
                           residual_mrad=summary["residual_vibration_rad"] * 1e3)
    for arm, rows in shown.groupby("arm", sort=False):
        print(f"\n{arm}:")
        print(rows[["payload_g", "controller", "stable_fraction", "rms_mrad", "max_mrad",
                    "settling_time_s", "max_current_A", "residual_mrad"]]
              .to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    if args.summary is not None:
        path = Path(args.summary)
        drawn = temporary_beside(path, "--summary")
        summary.to_csv(drawn, index=False, float_format="%.17g")
        os.replace(drawn, path)
        print(f"wrote {args.summary}")
    if args.out is not None:
        print(f"wrote {args.out}")
    if args.plot is not None:
        path = Path(args.plot)
        drawn = temporary_beside(path, "--plot")
        try:
            compare_figure(summary).savefig(drawn, dpi=110)
            os.replace(drawn, path)
        finally:
            drawn.unlink(missing_ok=True)
        print(f"wrote {args.plot}")
    return 0
