"""``flexarm design``: the controller designed for an arm, reported."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..outputs import check_destination
from .common import json_ready
from .staging import commit, stage

__all__ = ["add_design_command", "cmd_design"]


def cmd_design(args) -> int:
    from ..analysis.design_report import design_report, format_report
    from ..control.design import build_controller
    from ..model.presets import load_arm

    json_path = None if not args.json else check_destination(Path(args.json), "--json")
    plot = None if not args.plot else check_destination(Path(args.plot), "--plot")
    arm = load_arm(args.arm)
    controller = build_controller(arm, "adaptive")
    report = design_report(arm, controller)
    print(format_report(report))
    staged: list[tuple[Path, Path, str]] = []
    if plot is not None:
        from ..analysis.design_report import spillover_figure

        fig = spillover_figure(arm, controller, report)
        staged.append((stage(plot, "--plot", lambda tmp: fig.savefig(tmp, dpi=110)), plot,
                       "--plot"))
    commit(json_path, json.dumps(json_ready(report), indent=2) + "\n", staged)
    if not report["running_loop"]["stable"]:
        print("flexarm: error: the loop that runs is unstable on the nominal arm (slowest pole "
              f"Re = {report['running_loop']['slowest_real_part_per_s']:.3g} 1/s)", file=sys.stderr)
        return 1
    return 0


def add_design_command(sub):
    """Add ``flexarm design`` to the ``flexarm`` subparsers ``sub``; returns its parser."""
    des = sub.add_parser("design", help="design the controller for an arm and report it")
    des.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    des.add_argument("--json", help="write the design report to this JSON file")
    des.add_argument("--plot", help="draw the full arm's and the design model's frequency "
                                    "responses and closed-loop poles (.png, .pdf or .svg)")
    des.set_defaults(func=cmd_design)
    return des
