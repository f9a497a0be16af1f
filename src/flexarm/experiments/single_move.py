"""Beyond the paper: one move, no return (issue 13).

The paper's adaptive experiment on the two-mass arm (6.2.3) identifies the payload in a
short open-loop motion, *returns to the start*, then makes the real move. Its conclusion
names removing the return as future work. ``adaptation="single-move"``
(:mod:`flexarm.control.replanning`) adapts in the middle of the move instead. This module
compares, on the two-mass arm designed for its nominal 54 g and moving 200 mrad in 0.4 s,

- ``four-phase``: the paper's experiment (with the planned, smooth return of phase 2);
- ``single-move``: retune and replan at the release of the estimate;
- ``oracle``: the nominal controller designed for the *true* tip mass from the start;

over 18–162 g, and draws the three at 133 g on one time axis
(``flexarm reproduce single-move``). Every run lasts :data:`DURATION` (the four-phase
experiment's length in ``reproduce two-mass``) and is judged from the motion start
(:func:`~flexarm.analysis.metrics.motion_metrics`).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Callable

from ..adapt.supervisor import adaptation_options
from ..analysis.metrics import motion_metrics, tip_metrics
from ..control.design import build_controller
from ..model.presets import load_arm
from ..sim.sensors import Sensors
from ..sim.simulate import SimulationResult, simulate

__all__ = ["PAYLOADS", "CONTROLLERS", "DURATION", "comparison_controller", "run_comparison",
           "comparison_row", "comparison_figure", "reproduce_single_move", "TABLE_COLUMNS"]

ARM = "two-mass"
#: True tip masses of the table [kg] (nominal 54 g).
PAYLOADS = (0.018, 0.030, 0.054, 0.090, 0.133, 0.162)
CONTROLLERS = ("four-phase", "single-move", "oracle")
#: Length of every run [s].
DURATION = 4.9
#: Window of the RMS error from the motion start [s].
RMS_WINDOW = 1.0
#: Payload of the figure [kg].
FIGURE_PAYLOAD = 0.133
#: Time axis of the figure [s].
XLIM = 2.0

TABLE_COLUMNS = ("controller", "payload_g", "estimate_g", "settling_time_s",
                 "rms_tip_error_first_1s_mrad", "max_tip_error_mrad", "saturated_percent",
                 "stable")

Progress = Callable[[int, int, str], None]


def comparison_controller(kind: str, payload_kg: float):
    """The controller ``kind`` (one of :data:`CONTROLLERS`) for a run carrying
    ``payload_kg``: designed for the nominal arm, except the oracle (for the true mass)."""
    nominal = load_arm(ARM)
    if kind == "oracle":
        return build_controller(nominal.with_tip_mass(payload_kg), "nominal")
    return build_controller(nominal, "adaptive", **adaptation_options(kind))


def run_comparison(payloads=PAYLOADS, *, controllers=CONTROLLERS, seed: int = 0,
                   mass_noise: float | None = None, duration: float = DURATION,
                   progress: Progress | None = None) -> list[tuple[str, float, SimulationResult]]:
    """``(controller, payload, result)`` of every run (default sensors, or mass-angle
    noise ``mass_noise`` [rad])."""
    nominal = load_arm(ARM)
    sensors = None if mass_noise is None else Sensors(mass_noise=mass_noise)
    adaptive = {kind: comparison_controller(kind, nominal.tip_mass)
                for kind in controllers if kind != "oracle"}
    runs = []
    total = len(payloads) * len(controllers)
    for i, payload in enumerate(payloads):
        for j, kind in enumerate(controllers):
            if progress is not None:
                progress(i * len(controllers) + j, total,
                         f"single move: {kind}, payload {payload * 1e3:g} g")
            controller = adaptive.get(kind) or comparison_controller(kind, payload)
            result = simulate(nominal.with_tip_mass(payload), controller, seed=seed,
                              sensors=sensors, duration=duration)
            runs.append((kind, payload, result))
    return runs


def comparison_row(kind: str, payload: float, result: SimulationResult) -> dict:
    """One row of the table (:data:`TABLE_COLUMNS`)."""
    whole = motion_metrics(result)
    first = motion_metrics(result, window=RMS_WINDOW)
    estimate = result.payload_estimate
    return {
        "controller": kind,
        "payload_g": payload * 1e3,
        "estimate_g": None if estimate is None else float(estimate) * 1e3,
        "settling_time_s": whole.settling_time_s,
        "rms_tip_error_first_1s_mrad": first.motion_rms_tip_error_rad * 1e3,
        "max_tip_error_mrad": whole.motion_max_tip_error_rad * 1e3,
        "saturated_percent": whole.saturated_fraction * 100,
        "stable": tip_metrics(result).stable,
    }


_STYLES = {"four-phase": ("tab:red", "four phases (paper, planned return)"),
           "single-move": ("tab:blue", "single move (replanned at the release)"),
           "oracle": ("tab:green", "oracle (designed for the true mass)")}


def comparison_figure(runs: list[tuple[str, SimulationResult]], *, title: str):
    """Tip angle and references, tip error and current of ``runs`` on one time axis."""
    from ..report.figures import _set_title, plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True,
                             gridspec_kw={"height_ratios": [3, 2, 2]})
    top, middle, bottom = axes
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
    top.plot([], [], color="k", lw=0.9, ls="--", label=r"tip reference $\theta_{nr}$ (dashed)")
    top.plot([], [], color="k", lw=0.8, ls=":", label="settled within 2 % (dotted)")
    top.set_ylabel("tip angle [mrad]")
    top.legend(loc="lower right", fontsize=8)
    middle.set_ylabel("tip error [mrad]")
    bottom.set_ylabel("current [A]")
    bottom.set_xlabel(f"time [s] (the runs last {runs[0][1].t[-1]:.3g} s; all settled by "
                      f"{XLIM:g} s)" if runs[0][1].t[-1] > XLIM else "time [s]")
    bottom.set_xlim(0.0, min(XLIM, float(runs[0][1].t[-1])))
    for ax in axes:
        ax.grid(True, alpha=0.3)
    _set_title(top, title)
    fig.tight_layout()
    return fig


def _format(column: str, value) -> str:
    if value is None:
        return "not settled" if column == "settling_time_s" else "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def markdown_table(rows: list[dict]) -> str:
    """The table as Markdown (the docs' table)."""
    header = ("| controller | payload [g] | estimate [g] | settled [s] | RMS error, first 1 s "
              "[mrad] | max error [mrad] | saturated [%] | stable |")
    lines = [header, "|" + "---|" * 8]
    for row in rows:
        lines.append("| " + " | ".join(_format(c, row[c]) for c in TABLE_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def reproduce_single_move(out: Path, *, seed: int = 0, progress: Progress | None = None) -> list[Path]:
    """Run the comparison and write ``single-move.png`` (133 g), ``single-move.csv``,
    ``single-move.md`` and ``single-move.json`` into ``out``; returns the paths."""
    from ..outputs import write_atomic
    from ..report.figures import save_figure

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

