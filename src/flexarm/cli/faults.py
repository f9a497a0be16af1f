"""``flexarm faults``: the standard fault set run on an arm, tabulated."""

from __future__ import annotations

import math
from pathlib import Path

from ..errors import FlexarmValueError
from ..names import PAPER_CONTROLLER_KINDS
from ..outputs import check_destination
from .common import progress, seed_number
from .staging import write_text

__all__ = ["add_faults_command", "cmd_faults"]


def _format_fault_table(table) -> str:
    """The table ``flexarm faults`` prints: fault, stable, max tip error, action."""
    header = ("fault", "stable", "max tip error [mrad]", "what the controller did")
    rows = [(str(row.fault), "yes" if row.stable else "NO",
             f"{row.max_tip_error_rad * 1e3:.3g}" if math.isfinite(row.max_tip_error_rad) else "inf",
             str(row.controller_action)) for row in table.itertuples()]
    widths = [max(len(header[i]), *(len(r[i]) for r in rows)) for i in range(3)]
    lines = []
    for cells in [header] + rows:
        lines.append("  ".join([cells[0].ljust(widths[0]), cells[1].ljust(widths[1]),
                                cells[2].rjust(widths[2]), cells[3]]))
    return "\n".join(lines)


def cmd_faults(args) -> int:
    from ..analysis.faults import run_fault_set
    from ..model.presets import load_arm

    if args.out is not None and Path(args.out).suffix.lower() != ".csv":
        raise FlexarmValueError(f"--out: expected a .csv path, got {args.out!r}")
    out = None if args.out is None else check_destination(Path(args.out), "--out")
    arm = load_arm(args.arm)
    table = run_fault_set(arm, args.controller, seed=args.seed, progress=progress)
    print(f"{arm.name} arm, {args.controller} controller, seed {args.seed}: "
          f"{int(table['stable'].sum())} of {len(table)} runs stable")
    print(_format_fault_table(table))
    if out is not None:
        write_text(out, table.to_csv(index=False), "--out")
        print(f"wrote {args.out}")
    return 0


def add_faults_command(sub):
    """Add ``flexarm faults`` to the ``flexarm`` subparsers ``sub``; returns its parser."""
    flt = sub.add_parser("faults", help="run the standard fault set on an arm and tabulate it")
    flt.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    flt.add_argument("--controller", choices=PAPER_CONTROLLER_KINDS, default="adaptive",
                     help="controller (default: adaptive)")
    flt.add_argument("--seed", type=seed_number, default=0, help="sensor-noise seed (default 0)")
    flt.add_argument("--out", help="write the whole table to this .csv file")
    flt.set_defaults(func=cmd_faults)
    return flt
