"""``flexarm plot``: a figure of a saved run."""

from __future__ import annotations

from pathlib import Path

from ..errors import FlexarmValueError
from ..outputs import check_destination
from .staging import PLOT_FORMATS, commit, stage

__all__ = ["add_plot_command", "cmd_plot"]


def cmd_plot(args) -> int:
    from ..analysis.run_log import read_run_log, run_log_figure
    from ..model.presets import load_arm

    out = Path(args.out)
    if out.suffix.lower() not in PLOT_FORMATS:
        raise FlexarmValueError(f"--out: {args.out!r} has no supported image suffix; expected one "
                                f"of {', '.join(PLOT_FORMATS)}")
    check_destination(out, "--out")
    arm = load_arm(args.arm)
    log = read_run_log(args.log, arm.n)
    fig = run_log_figure(log, title=f"{arm.name} arm: {Path(args.log).name} "
                                    f"({len(log)} samples, t = {log.t[0]:g} … {log.t[-1]:g} s)")
    staged = [(stage(out, "--out", lambda tmp: fig.savefig(tmp, dpi=110)), out, "--out")]
    commit(None, "", staged)
    print(f"wrote {out}")
    return 0


def add_plot_command(sub):
    """Add ``flexarm plot`` to the ``flexarm`` subparsers ``sub``; returns its parser."""
    plo = sub.add_parser("plot", help="draw a saved run (a log from simulate --log or a real arm)")
    plo.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    plo.add_argument("log", help="run log (.csv or .parquet)")
    plo.add_argument("--out", required=True, help="the figure to write (.png, .pdf or .svg)")
    plo.set_defaults(func=cmd_plot)
    return plo
