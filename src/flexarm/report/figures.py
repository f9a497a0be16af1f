"""Figures of the paper's experiments (matplotlib, Agg backend; files only).

Every figure plots the tip angle against the tip reference actually commanded, in
mrad over seconds, with a second panel of the tracking error.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..sim.simulate import SimulationResult  # noqa: E402

__all__ = ["tip_response_figure", "save_figure", "SINGLE_MASS_CAPTIONS"]

SINGLE_MASS_CAPTIONS = {
    11: "Tip position response with the nominal controller and a payload of 54 g (single-mass arm)",
    12: "Tip position response with the adaptive controller and a payload of 54 g (single-mass arm)",
    13: "Tip position response of nominal and adaptive controllers with a payload of 142 g (single-mass arm)",
    14: "Tip position response of nominal and adaptive controllers with a payload of 15.73 g (single-mass arm)",
}

_STYLE = {"nominal": {"color": "tab:red", "label": "nominal controller"},
          "adaptive": {"color": "tab:blue", "label": "adaptive controller"}}


def _label(controller: str, result: SimulationResult) -> str:
    label = _STYLE[controller]["label"]
    if result.payload_estimate is not None:
        label += f" (estimate {result.payload_estimate * 1e3:.1f} g)"
    return label


def tip_response_figure(runs: list[tuple[str, SimulationResult]], *, title: str):
    """Tip angle vs reference (top) and tracking error (bottom) for one or more runs.

    ``runs`` is a list of ``(controller_name, result)``; all share one reference.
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
    low, high = float(ref.min()) - 0.25 * span, float(ref.max()) + 0.25 * span
    diverged = False
    for controller, result in runs:
        style = _STYLE[controller]
        tip = result.tip_angle * 1e3
        top.plot(result.t, tip, color=style["color"], lw=1.3, label=_label(controller, result))
        error = result.tip_error * 1e3
        bottom.plot(result.t, error, color=style["color"], lw=1.1, label=style["label"])
        if np.max(np.abs(tip - ref)) > 0.25 * span:
            diverged = True
            top.annotate(f"{style['label']} leaves the plot\n(|tip| reaches {np.max(np.abs(tip)) / 1e3:.3g} rad)",
                         xy=(0.98, 0.05), xycoords="axes fraction", ha="right", va="bottom",
                         color=style["color"], fontsize=9)
    top.set_ylim(low, high)
    top.set_ylabel("tip angle [mrad]")
    top.legend(loc="upper left", fontsize=9)
    top.grid(alpha=0.3)
    top.set_title("\n".join(textwrap.wrap(title, 90)), fontsize=10)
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


def save_figure(fig, path: Path) -> Path:
    """Write ``fig`` as PNG at ``path`` and close it."""
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
