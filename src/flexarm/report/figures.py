"""Figures of the paper's experiments (matplotlib, Agg backend; files only).

Every figure plots the tip angle against the tip reference actually commanded, in
mrad over seconds, with a second panel of the tracking error.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..sim.simulate import SimulationResult  # noqa: E402

__all__ = ["tip_response_figure", "run_title", "save_figure", "SINGLE_MASS_CAPTIONS", "TWO_MASS_CAPTIONS",
           "reference_figure", "feedforward_figure", "motor_tracking_figure"]

SINGLE_MASS_CAPTIONS = {
    11: "Tip position response with the nominal controller and a payload of 54 g (single-mass arm)",
    12: "Tip position response with the adaptive controller and a payload of 54 g (single-mass arm)",
    13: "Tip position response of nominal and adaptive controllers with a payload of 142 g (single-mass arm)",
    14: "Tip position response of nominal and adaptive controllers with a payload of 15.73 g (single-mass arm)",
}

# Numbered as in the paper's list of figures and its text (6.2.2); the captions printed at
# the end of the report swap 15 and 16.
TWO_MASS_CAPTIONS = {
    15: "Nominal trajectory Pp and optimum realizable reference trajectory θ2r (two-mass arm)",
    16: "The two components of the feedforward signal (two-mass arm)",
    17: "Tip position response of adaptive controller with a payload of 54 g (two-mass arm)",
    18: "Motor position reference and actual motor position with a payload of 54 g (two-mass arm)",
    19: "Tip position response of adaptive controller with a payload of 133 g (two-mass arm)",
    20: "Tip response with a payload of 133 g, and the nominal controller is used (two-mass arm)",
}

_PHASES = {1: ("1 identify", "#fde2c8"), 2: ("2 return", "#f3d0d0"), 3: ("3 move", "#d6eadb"),
           4: ("4 hold", "#dfe6f5")}

_STYLE = {"nominal": {"color": "tab:red", "label": "nominal controller"},
          "adaptive": {"color": "tab:blue", "label": "adaptive controller"}}


def _label(controller: str, result: SimulationResult) -> str:
    label = _STYLE[controller]["label"]
    if result.payload_estimate is not None:
        label += f" (tip-mass estimate {result.payload_estimate * 1e3:.1f} g)"
    return label


def run_title(result: SimulationResult, controller: str) -> str:
    """The title of a single run: arm, the actual *tip mass* (the tip lump, payload
    included — for a distributed beam more than the file's ``tip_mass``, which is the
    point mass alone) and the controller."""
    return (f"{result.arm.name} arm, tip mass {result.arm.tip_mass * 1e3:.4g} g (payload "
            f"included), {controller} controller")


_TITLE_BREAKS = (" with ", " of ", ", ", ": ", " (")


def _set_title(ax, title: str, *, fontsize: float = 10, pad: float = 6) -> None:
    """``title`` on ``ax``: one line if it fits the axes' width, else two lines broken
    at the phrase boundary nearest the middle (never a word cut by width alone)."""
    fig = ax.figure
    text = ax.set_title(title, fontsize=fontsize, pad=pad)
    renderer = fig.canvas.get_renderer()
    width = ax.get_window_extent(renderer).width
    if "\n" in title or text.get_window_extent(renderer).width <= width:
        return
    # a break at ", " or ": " keeps the punctuation on the first line
    cuts = [i + (1 if sep[0] in ",:" else 0) for sep in _TITLE_BREAKS
            for i in range(len(title)) if title.startswith(sep, i)]
    if not cuts:
        cuts = [i for i, ch in enumerate(title) if ch == " "]
    if not cuts:
        return
    cut = min(cuts, key=lambda i: abs(i - len(title) / 2))
    head, tail = title[:cut].rstrip(), title[cut:].strip()
    text.set_text(f"{head}\n{tail}")
    if text.get_window_extent(renderer).width > width:
        text.set_fontsize(fontsize * width / text.get_window_extent(renderer).width)


def _shade_phases(axes, result: SimulationResult) -> None:
    """Shade the four phases of 6.2.3 (if the controller reports them) on ``axes``."""
    phase = result.signals.get("phase")
    if phase is None:
        return
    t = result.t
    edges = np.nonzero(np.diff(phase) != 0)[0] + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [t.size - 1]])
    for first, last in zip(starts, ends):
        key = int(phase[first])
        if key not in _PHASES:
            continue
        label, color = _PHASES[key]
        for ax in axes:
            ax.axvspan(t[first], t[last], color=color, alpha=0.6, lw=0, zorder=0)
        axes[0].text(0.5 * (t[first] + t[last]), 1.0, label, transform=axes[0].get_xaxis_transform(),
                     ha="center", va="bottom", fontsize=8)


def tip_response_figure(runs: list[tuple[str, SimulationResult]], *, title: str | None = None):
    """Tip angle vs reference (top) and tracking error (bottom) for one or more runs.

    ``runs`` is a list of ``(controller_name, result)``; all share one reference.
    ``title`` defaults to :func:`run_title` of the first run; a title too wide for one
    line is set on two, broken between phrases.
    A run that leaves the reference's range is clipped in the top panel and its error
    shown on a symmetric-log scale, so a diverging run does not hide the others.
    """
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.4), sharex=True,
                                      gridspec_kw={"height_ratios": [3, 2]})
    reference = runs[0][1]
    t = reference.t
    ref = reference.tip_reference * 1e3
    top.plot(t, ref, "k--", lw=1.4, label=r"tip reference $\theta_{nr}$")
    span = float(ref.max() - ref.min())
    low, high = float(ref.min()) - 0.3 * span, float(ref.max()) + 0.3 * span
    diverged = False
    for controller, result in runs:
        style = _STYLE[controller]
        tip = result.tip_angle * 1e3
        top.plot(result.t, tip, color=style["color"], lw=1.3, label=_label(controller, result))
        error = result.tip_error * 1e3
        bottom.plot(result.t, error, color=style["color"], lw=1.1, label=style["label"])
        if tip.min() < low or tip.max() > high:
            diverged = True
            top.annotate(f"{style['label']} leaves the plot\n(|tip| reaches {np.max(np.abs(tip)) / 1e3:.3g} rad)",
                         xy=(0.98, 0.05), xycoords="axes fraction", ha="right", va="bottom",
                         color=style["color"], fontsize=9)
    top.set_ylim(low, high)
    _shade_phases((top, bottom), runs[0][1])
    top.set_ylabel("tip angle [mrad]")
    top.legend(loc="upper left", fontsize=9)
    top.grid(alpha=0.3)
    _set_title(top, run_title(runs[0][1], runs[0][0]) if title is None else title,
               pad=14 if "phase" in runs[0][1].signals else 6)
    if diverged:
        bottom.set_yscale("symlog", linthresh=1.0)
        bottom.set_ylabel("tip error [mrad]\n(symmetric log)")
    else:
        bottom.set_ylabel("tip error [mrad]")
    bottom.axhline(0.0, color="k", lw=0.6)
    bottom.set_xlabel("time [s]")
    bottom.grid(alpha=0.3)
    bottom.legend(loc="best", fontsize=9)
    fig.tight_layout()
    return fig


def _finish_single(fig, ax, *, title: str, ylabel: str, legend: str):
    """Common labelling of the one-panel feedforward figures (time from the move's start)."""
    ax.set_xlabel("time from the start of the move [s]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(loc=legend, fontsize=9)
    _set_title(ax, title)
    fig.tight_layout()
    return fig


def reference_figure(feedforward, *, title: str):
    """Fig. 15: the profile ``Pp`` and the realisable tip reference ``θnr = Bp Q Pp`` (9)."""
    t = feedforward.times
    fig, ax = plt.subplots(figsize=(8, 4.6))
    ax.plot(t, feedforward.profile.evaluate(t, 0) * 1e3, "k--", lw=1.4,
            label=r"quasi-parabolic profile $P_p$")
    ax.plot(t, feedforward.tip_reference * 1e3, color="tab:blue", lw=1.6,
            label=r"optimal realisable reference $\theta_{2r} = B_p Q\, P_p$")
    return _finish_single(fig, ax, title=title, ylabel="tip angle [mrad]", legend="upper left")


def feedforward_figure(feedforward, *, tip_mass: float, title: str):
    """Fig. 16: ``θ̂'mr``, ``m_n θ̂''mr`` and their sum (21) for ``tip_mass`` [kg]."""
    t = feedforward.times
    free = feedforward.payload_free * 1e3
    part = tip_mass * feedforward.payload_coefficient * 1e3
    fig, ax = plt.subplots(figsize=(8, 4.6))
    ax.plot(t, free, color="tab:green", lw=1.4, label=r"$\hat\theta\,'_{mr}$ (independent of the payload)")
    ax.plot(t, part, color="tab:purple", lw=1.4,
            label=rf"$m_n\,\hat\theta\,''_{{mr}}$, $m_n$ = {tip_mass * 1e3:g} g")
    ax.plot(t, free + part, "k", lw=1.0, alpha=0.7, label=r"$\hat\theta_{mr}$ (21)")
    ax.axhline(0.0, color="k", lw=0.5)
    return _finish_single(fig, ax, title=title, ylabel="motor angle [mrad]", legend="upper right")


#: Phases of 6.2.3 driven open loop (the tip loop's motor trajectory θ̂mr is the command).
_OPEN_LOOP_PHASES = (1, 3)


def motor_tracking_figure(result: SimulationResult, *, title: str,
                          literal: SimulationResult | None = None):
    """Fig. 18: the inner loop's tracking of its motor reference.

    Top: the command to the inner loop ``θmr`` (in every phase: the open-loop trajectory,
    preview-compensated, in phases 1 and 3; the feedback law's output in phases 2 and 4),
    the tip loop's motor trajectory ``θ̂mr`` where there is one (phases 1 and 3 only), and
    the motor angle ``θm``. Bottom: ``θmr − θm`` (the inner loop's tracking error) in every
    phase, and ``θ̂mr − θm`` in phases 1 and 3. ``literal``: the same experiment with the
    feedforward sent unchanged (the paper's scheme), whose motor angle over its phase 3 is
    drawn from the start of this run's phase 3.
    """
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.4), sharex=True,
                                      gridspec_kw={"height_ratios": [3, 2]})
    t = result.t
    open_loop = np.isin(result.signals["phase"], _OPEN_LOOP_PHASES)
    command = result.signals["motor_reference"] * 1e3
    wanted = np.where(open_loop, result.signals["motor_feedforward"] * 1e3, np.nan)
    motor = result.motor_angle * 1e3
    top.plot(t, command, color="tab:orange", lw=0.9, alpha=0.85,
             label=r"command to the inner loop $\theta_{mr}$ (phases 2, 4: feedback)")
    top.plot(t, wanted, "k--", lw=1.3, zorder=4, label=r"tip loop's motor trajectory $\hat\theta_{mr}$ (phases 1, 3)")
    top.plot(t, motor, color="tab:blue", lw=1.3, label=r"motor angle $\theta_m$")
    if literal is not None:
        # drawn from this run's phase-3 start (the literal run's phase 2 lasts differently)
        moving = literal.signals["phase"] == 3
        shift = t[result.signals["phase"] == 3][0] - literal.t[moving][0]
        top.plot(literal.t[moving] + shift, literal.motor_angle[moving] * 1e3, color="tab:gray",
                 lw=1.1, ls=":", label=r"$\theta_m$ of the literal scheme (no preview), its phase 3")
    bottom.plot(t, command - motor, color="tab:orange", lw=0.9, label=r"$\theta_{mr} - \theta_m$ (inner loop)")
    bottom.plot(t, wanted - motor, color="tab:blue", lw=1.0, label=r"$\hat\theta_{mr} - \theta_m$ (phases 1, 3)")
    _shade_phases((top, bottom), result)
    top.set_ylabel("motor angle [mrad]")
    top.legend(loc="lower right", fontsize=7.5)
    top.grid(alpha=0.3)
    _set_title(top, title, pad=14)
    bottom.set_ylabel("tracking error [mrad]")
    bottom.set_xlabel("time [s]")
    bottom.grid(alpha=0.3)
    bottom.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


def save_figure(fig, path: Path) -> Path:
    """Write ``fig`` as PNG at ``path`` and close it."""
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
