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
    from ..errors import FlexarmValueError
    from ..model.arm_file import arm_file_text, with_motor_loop
    from ..model.presets import PRESETS, load_arm

    json_path = None if not args.json else check_destination(Path(args.json), "--json")
    plot = None if not args.plot else check_destination(Path(args.plot), "--plot")
    if args.write_loop and args.arm in PRESETS:
        raise FlexarmValueError(f"--write-loop: {args.arm!r} is a preset; expected an arm file "
                                "(.toml) to write the inner loop into")
    arm = load_arm(args.arm)
    controller = build_controller(arm, "adaptive")
    loop_text = None
    if args.write_loop:
        source = Path(args.arm)
        loop_text = with_motor_loop(arm_file_text(source), controller.motor_loop.design,
                                    where=f"arm file {str(source)!r}")
    report = design_report(arm, controller)
    print(format_report(report))
    staged: list[tuple[Path, Path, str]] = []
    if plot is not None:
        from ..analysis.design_report import spillover_figure

        fig = spillover_figure(arm, controller, report)
        staged.append((stage(plot, "--plot", lambda tmp: fig.savefig(tmp, dpi=110)), plot,
                       "--plot"))
    if loop_text is not None:
        staged.append((stage(Path(args.arm), "--write-loop",
                             lambda tmp: tmp.write_text(loop_text, encoding="utf-8")),
                       Path(args.arm), "--write-loop"))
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
    des.add_argument("--write-loop", action="store_true",
                     help="write the inner loop the design uses into the arm file "
                          "([controller] motor_loop), so that it is designed once")
    des.set_defaults(func=cmd_design)
    return des
