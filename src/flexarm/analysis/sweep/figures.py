"""Figures of a sweep table (they read the table only): heat maps of the tracking error
over payload × friction (:func:`sweep_map_figure`) and the scatter of a Monte Carlo
sweep (:func:`sweep_scatter_figure`).

Part of :mod:`flexarm.analysis.sweep` (docs/sweeps.md).
"""

from __future__ import annotations

from typing import Sequence

from ..batch import (CONTROLLERS, ScenarioError)

__all__ = ["sweep_map_figure", "sweep_scatter_figure"]

_VALUE_LABELS = {
    "rms_tip_error_rad": "RMS tip error",
    "max_tip_error_rad": "max tip error",
    "final_tip_error_rad": "final tip error",
    "max_current_A": "max current",
}


def _check_table(df, needed: set) -> None:
    """A :class:`~flexarm.analysis.batch.ScenarioError` unless ``df`` is a non-empty table
    with the ``needed`` columns."""
    missing = sorted(needed - set(getattr(df, "columns", ())))
    if missing:
        raise ScenarioError(f"df: expected a sweep table with columns {', '.join(sorted(needed))}; "
                            f"missing {', '.join(missing)}")
    if len(df) == 0:
        raise ScenarioError("df: the sweep table is empty; nothing to plot")


def _display(value: str) -> tuple[str, float, str]:
    """(label, scale, unit) for a value column."""
    label = _VALUE_LABELS.get(value, value.replace("_", " "))
    if value.endswith("_rad"):
        return label, 1e3, "mrad"
    if value.endswith("_A"):
        return label, 1.0, "A"
    if value.endswith("_kg"):
        return label, 1e3, "g"
    return label, 1.0, ""


def _ticks(values: Sequence[float], scale: float) -> list[str]:
    return [f"{v * scale:.4g}" for v in values]


def sweep_map_figure(df, *, value: str = "rms_tip_error_rad"):
    """Heat maps of ``value`` over payload × friction scale, one panel per controller.

    The y axis is the friction scale; if the table has a single friction scale, the
    sensor noise; if that is single too, one row (payload alone). When both friction and
    noise vary, there is one row of panels per noise level. Cells average the seeds
    (finite values only). A cell where any run was unstable or failed is drawn grey
    and hatched, off the colour scale, with its mean value on a white label; one with
    no finite value carries a ×. The log colour scale, shared by all panels, spans the
    stable cells only (the colour bar says so); the legend counts the unstable cells.
    Returns a ``matplotlib.figure.Figure`` (Agg canvas; ``fig.savefig(path)``).
    """
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch, Rectangle
    from matplotlib.ticker import FuncFormatter, LogLocator
    import matplotlib

    needed = {"arm", "payload_kg", "controller", "friction_scale", "mass_noise_rad", "stable", value}
    _check_table(df, needed)
    arms = list(dict.fromkeys(df["arm"]))
    if len(arms) != 1:
        raise ScenarioError(f"df: expected runs of one arm, got {', '.join(map(str, arms))}; "
                            "filter the table first")
    label, scale, unit = _display(value)
    known = [c for c in CONTROLLERS if c in set(df["controller"])]
    controllers = known + sorted(set(df["controller"]) - set(known))
    payloads = sorted(set(df["payload_kg"]))
    frictions = sorted(set(df["friction_scale"]))
    noises = sorted(set(df["mass_noise_rad"]))
    if len(frictions) > 1:
        y_name, y_values, facets = "friction_scale", frictions, noises
        y_label, y_ticks = "Coulomb friction scale\n[× nominal CF]", _ticks(frictions, 1.0)
        over = "payload × friction scale"
    elif len(noises) > 1:
        y_name, y_values, facets = "mass_noise_rad", noises, [None]
        y_label, y_ticks = "mass-angle sensor\nnoise [mrad]", _ticks(noises, 1e3)
        over = "payload × sensor noise"
    else:
        y_name, y_values, facets = None, [None], [None]
        y_label, y_ticks = "", [""]
        over = "payload"
    n_seeds = int(df.groupby(["payload_kg", "controller", "friction_scale", "mass_noise_rad"])
                  .size().max())

    values = np.asarray(df[value], dtype=float) * scale
    finite = np.isfinite(values) & (values > 0)
    bad_run = ~np.asarray(df["stable"], dtype=bool)
    if "error" in df.columns:
        bad_run |= df["error"].notna().to_numpy()

    # Cell means first (finite values only), and which cells had a bad run: the colour
    # scale spans the stable cells only; an unstable cell is not coloured at all (its
    # error would otherwise take the top colour, like the worst stable cell's).
    payload_index = {p: i for i, p in enumerate(payloads)}
    y_index = {y: i for i, y in enumerate(y_values)}
    panels = {}
    for row, facet in enumerate(facets):
        for col, controller in enumerate(controllers):
            shape = (len(y_values), len(payloads))
            sums, counts = np.zeros(shape), np.zeros(shape)
            hatched = np.zeros(shape, dtype=bool)
            select = (df["controller"] == controller).to_numpy().copy()
            if facet is not None:
                select &= (df["mass_noise_rad"] == facet).to_numpy()
            for i in np.nonzero(select)[0]:
                y = df[y_name].iloc[i] if y_name else None
                cell = (y_index[y], payload_index[df["payload_kg"].iloc[i]])
                if bad_run[i]:
                    hatched[cell] = True
                if finite[i]:
                    sums[cell] += values[i]
                    counts[cell] += 1
            grid = np.full(shape, np.nan)
            grid[counts > 0] = sums[counts > 0] / counts[counts > 0]
            panels[row, col] = grid, hatched
    stable_cells = np.concatenate([grid[~hatched & np.isfinite(grid)]
                                   for grid, hatched in panels.values()])
    if stable_cells.size:
        vmin, vmax = float(stable_cells.min()), float(stable_cells.max())
        if vmin == vmax:
            vmin, vmax = vmin / 2, vmax * 2
    else:
        vmin, vmax = 1e-3, 1.0

    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="#d9d9d9")
    norm = LogNorm(vmin=vmin, vmax=vmax)
    ncols, nrows = len(controllers), len(facets)
    height = max(2.4, 0.38 * len(y_values) + 1.9)
    fig = Figure(figsize=(1.2 + 4.6 * ncols, 1.0 + height * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    annotate = len(payloads) * len(y_values) <= 80
    readable = {"boxstyle": "round,pad=0.15", "facecolor": "white", "edgecolor": "none",
                "alpha": 0.85}
    mesh = None
    for row, facet in enumerate(facets):
        for col, controller in enumerate(controllers):
            ax = axes[row][col]
            grid, hatched = panels[row, col]
            coloured = np.where(hatched, np.nan, grid)
            mesh = ax.pcolormesh(np.ma.masked_invalid(coloured), cmap=cmap, norm=norm,
                                 edgecolors="white", linewidth=0.5)
            for (r, c), bad in np.ndenumerate(hatched):
                if bad:
                    ax.add_patch(Rectangle((c, r), 1, 1, facecolor=_UNSTABLE_FACE, hatch="////",
                                           edgecolor=_UNSTABLE_EDGE, linewidth=0.8,
                                           label="_unstable"))
                if not np.isfinite(grid[r, c]):
                    ax.text(c + 0.5, r + 0.5, "×", ha="center", va="center", color="#b00000",
                            fontsize=12)
                elif bad and annotate:
                    ax.text(c + 0.5, r + 0.5, _cell_text(grid[r, c], unit), ha="center",
                            va="center", fontsize=7, color="black", bbox=readable)
                elif annotate:
                    shade = norm(grid[r, c])
                    ax.text(c + 0.5, r + 0.5, _cell_text(grid[r, c], unit), ha="center", va="center",
                            fontsize=7, color="black" if shade > 0.6 else "white")
            ax.set_xticks(np.arange(len(payloads)) + 0.5)
            ax.set_xticklabels(_ticks(payloads, 1e3), rotation=45 if len(payloads) > 8 else 0,
                               fontsize=8)
            ax.set_yticks(np.arange(len(y_values)) + 0.5)
            ax.set_yticklabels(y_ticks, fontsize=8)
            if y_name is None:
                ax.tick_params(axis="y", left=False)
            ax.set_xlabel("payload (tip mass) [g]")
            ax.set_ylabel(y_label if col == 0 else "")
            title = f"{controller} controller"
            if facet is not None and len(facets) > 1:
                title += f", noise {facet * 1e3:.4g} mrad"
            ax.set_title(title, fontsize=10)
    bar_label = f"{label} [{unit}]" if unit else label
    colorbar = fig.colorbar(mesh, ax=axes.ravel().tolist(),
                            label=f"{bar_label}, log scale\n(colours: stable cells only)")
    plain = FuncFormatter(lambda v, _: f"{v:g}")
    colorbar.ax.yaxis.set_major_formatter(plain)
    colorbar.ax.yaxis.set_minor_locator(LogLocator(base=10, subs=(2.0, 5.0)))
    colorbar.ax.yaxis.set_minor_formatter(plain)
    seeds = f", mean over {n_seeds} seeds" if n_seeds > 1 else ""
    fig.suptitle(f"{arms[0]} arm: {label} over {over}{seeds}", fontsize=11)
    n_unstable = int(sum(hatched.sum() for _, hatched in panels.values()))
    number = f"; number: mean {label} [{unit}]" if unit else f"; number: mean {label}"
    handles = []
    if n_unstable:
        handles.append(Patch(facecolor=_UNSTABLE_FACE, edgecolor=_UNSTABLE_EDGE, hatch="////",
                             label=f"unstable or failed, any seed ({n_unstable} cells): "
                                   f"off the colour scale{number}"))
    if any((~np.isfinite(grid)).any() for grid, _ in panels.values()):
        handles.append(Patch(facecolor="#d9d9d9", edgecolor="#b00000", label="× no finite result"))
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8,
                   frameon=False)
    return fig


def _cell_text(value: float, unit: str) -> str:
    """A cell's number: 3 significant digits; thousands of mrad (a diverged run) in rad."""
    if unit == "mrad" and abs(value) >= 1000:
        return f"{value / 1e3:.3g} rad"
    return f"{value:.3g}"


_UNSTABLE_FACE = "#cfcfcf"
_UNSTABLE_EDGE = "#8a0000"


def sweep_scatter_figure(df, *, value: str = "rms_tip_error_rad"):
    """``value`` against the payload for randomly sampled scenarios, one panel per
    controller; the colour is the friction scale, unstable or failed runs are crosses.
    Values above ten times the worst stable run (diverged runs, errors of rad) are
    clipped to that line, drawn as open triangles on it; each panel's legend counts
    them (with their median) and the title gives the total.
    Returns a ``matplotlib.figure.Figure`` (Agg canvas; ``fig.savefig(path)``).
    """
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    needed = {"payload_kg", "controller", "friction_scale", "stable", value}
    _check_table(df, needed)
    label, scale, unit = _display(value)
    known = [c for c in CONTROLLERS if c in set(df["controller"])]
    controllers = known + sorted(set(df["controller"]) - set(known))
    fig = Figure(figsize=(4.2 * len(controllers) + 1.0, 4.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(controllers), sharey=True, squeeze=False)[0]
    frictions = np.asarray(df["friction_scale"], dtype=float)
    low, high = float(frictions.min()), float(frictions.max())
    all_values = np.asarray(df[value], dtype=float) * scale
    good_all = np.asarray(df["stable"], dtype=bool) & np.isfinite(all_values) & (all_values > 0)
    if "error" in df.columns:
        good_all &= df["error"].isna().to_numpy()
    # A diverged run's error (rad) would squash the stable runs into the bottom of the
    # plot: such values are clipped, to one line shared by the panels, and marked.
    clip = 10 * (float(np.nanmax(all_values[good_all])) if good_all.any() else 1.0)
    mappable = None
    clipped_total = 0
    for ax, controller in zip(axes, controllers):
        select = (df["controller"] == controller).to_numpy()
        rows = df[select]
        payload = np.asarray(rows["payload_kg"], dtype=float) * 1e3
        values = all_values[select]
        good = good_all[select]
        mappable = ax.scatter(payload[good], values[good], c=np.asarray(rows["friction_scale"])[good],
                              s=14, cmap="viridis", vmin=low, vmax=max(high, low + 1e-12),
                              label=f"stable ({int(good.sum())})")
        shown = np.isfinite(values) & (values > 0) & (values <= clip)
        bad_shown = ~good & shown
        clipped = ~good & ~shown
        if bad_shown.any():
            ax.scatter(payload[bad_shown], values[bad_shown], marker="x", color="#b00000", s=18,
                       label=f"unstable or failed ({int(bad_shown.sum())})")
        if clipped.any():
            beyond = values[clipped]
            beyond = beyond[np.isfinite(beyond)]
            median = (f", median {_cell_text(float(np.median(beyond)), unit)} {unit}".replace(
                f" rad {unit}", " rad") if beyond.size else "")
            ax.scatter(payload[clipped], np.full(int(clipped.sum()), clip), marker="^",
                       facecolor="none", edgecolor="#b00000", s=30, linewidth=1.1,
                       label=f"unstable, off the scale: {int(clipped.sum())} clipped to "
                             f"{clip:.3g} {unit}{median}")
            ax.axhline(clip, color="#b00000", linestyle=":", linewidth=0.8)
        clipped_total += int(clipped.sum())
        ax.set_yscale("log")
        ax.set_xlabel("tip mass incl. payload [g]")
        title = f"{controller} ({len(rows)} runs"
        title += f", {int(clipped.sum())} clipped)" if clipped.any() else ")"
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), fontsize=8, frameon=False)
    axes[0].set_ylabel(f"{label} [{unit}]")
    if clipped_total:
        axes[0].set_ylim(top=clip * 2.5)
    if mappable is not None and high > low:
        fig.colorbar(mappable, ax=list(axes), label="Coulomb friction scale [× nominal CF]")
    arm = ", ".join(map(str, dict.fromkeys(df["arm"]))) if "arm" in df.columns else ""
    note = (f"; {clipped_total} unstable runs clipped to {clip:.3g} {unit} (▵)"
            if clipped_total else "")
    fig.suptitle(f"{arm}: {label} over {len(df)} random scenarios{note}", fontsize=11)
    return fig
