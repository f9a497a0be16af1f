"""Figure and files of ``flexarm reproduce single-move`` (beyond the paper; the runs and
the table: :mod:`flexarm.experiments.single_move`)."""

from __future__ import annotations

import csv
import json

import numpy as np
from pathlib import Path

from ..analysis.metrics import motion_metrics
from ..experiments.single_move import (TABLE_COLUMNS, Progress, comparison_row, markdown_table,
                                       run_comparison)
from ..outputs import write_atomic
from ..sim.simulate import SimulationResult
from .figures import _set_title, save_figure

import matplotlib.pyplot as plt  # noqa: E402 - after .figures has chosen the backend

__all__ = ["comparison_figure", "reproduce_single_move", "FIGURE_PAYLOAD"]

#: Payload of the figure [kg].
FIGURE_PAYLOAD = 0.133
#: The time axis runs to the last settling (rounded up to this step, plus one) [s].
XLIM_STEP = 0.5

_STYLES = {"four-phase": ("tab:red", "four phases (paper, planned return)"),
           "single-move": ("tab:blue", "single move (replanned at the release and refinement)"),
           "oracle": ("tab:green", "oracle (designed for the true mass)")}


def comparison_figure(runs: list[tuple[str, SimulationResult]], *, title: str):
    """Tip angle and references, tip error and current of ``runs`` on one time axis."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True,
                             gridspec_kw={"height_ratios": [3, 2, 2]})
    top, middle, bottom = axes
    settled_by = 0.0     # when the last run settled [s], inf if one did not
    for kind, result in runs:
        color, label = _STYLES[kind]
        start = motion_metrics(result).motion_start_s
        top.plot(result.t, result.tip_angle * 1e3, color=color, lw=1.3, label=label)
        top.plot(result.t, result.tip_reference * 1e3, color=color, lw=0.9, ls="--")
        middle.plot(result.t, result.tip_error * 1e3, color=color, lw=1.1, label=label)
        bottom.plot(result.t, result.current, color=color, lw=0.8, label=label)
        settling = motion_metrics(result).settling_time_s
        if settling is not None:
            top.axvline(start + settling, color=color, lw=0.8, ls=":")
            settled_by = max(settled_by, start + settling)
        else:
            settled_by = float("inf")
        if kind == "single-move":      # its switches: the rough release, the refinement
            for event in result.controller_events:
                if event.kind in ("estimate-released", "estimate-refined"):
                    middle.axvline(event.time, color=color, lw=0.8, ls="-.")
    top.plot([], [], color="k", lw=0.9, ls="--", label=r"tip reference $\theta_{nr}$ (dashed)")
    top.plot([], [], color="k", lw=0.8, ls=":", label="settled within 2 % (dotted)")
    top.set_ylabel("tip angle [mrad]")
    top.legend(loc="lower right", fontsize=8)
    (switches,) = middle.plot([], [], color="tab:blue", lw=0.8, ls="-.",
                              label="single move retuned and replanned (dash-dot)")
    middle.legend(handles=[switches], loc="upper right", fontsize=8)
    middle.set_ylabel("tip error [mrad]")
    bottom.set_ylabel("current [A]")
    end = float(runs[0][1].t[-1])
    shown = min(end, XLIM_STEP * (np.floor(settled_by / XLIM_STEP) + 2)) if np.isfinite(settled_by) else end
    bottom.set_xlabel(f"time [s] (the runs last {end:.3g} s; all settled by {settled_by:.2f} s)"
                      if shown < end else "time [s]")
    bottom.set_xlim(0.0, shown)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    _set_title(top, title)
    fig.tight_layout()
    return fig


def reproduce_single_move(out: Path, *, seed: int = 0, progress: Progress | None = None) -> list[Path]:
    """Run the comparison and write ``single-move.png`` (133 g), ``single-move.csv``,
    ``single-move.md`` and ``single-move.json`` into ``out``; returns the paths."""
    out = Path(out)
    runs = run_comparison(seed=seed, progress=progress)
    rows = [comparison_row(kind, payload, result) for kind, payload, result in runs]
    at = [(kind, result) for kind, payload, result in runs if payload == FIGURE_PAYLOAD]
    figure = comparison_figure(
        at, title=f"Beyond the paper: one move, no return, {FIGURE_PAYLOAD * 1e3:g} g on the "
                  f"two-mass arm designed for 54 g (seed {seed})")
    paths = [save_figure(figure, out / "single-move.png")]
    table = out / "single-move.csv"
    with open(table, "w", newline="", encoding="utf-8") as stream:
        writer = csv.DictWriter(stream, fieldnames=TABLE_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    paths.append(table)
    write_atomic(out / "single-move.md", markdown_table(rows))
    write_atomic(out / "single-move.json", json.dumps(rows, indent=2) + "\n")
    paths += [out / "single-move.md", out / "single-move.json"]
    return paths

