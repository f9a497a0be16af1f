"""The commands ``flexarm identify`` and ``flexarm validate`` (the command-line layer of
:mod:`flexarm.identify`, registered by :func:`flexarm.cli._parser` like ``flexarm run``).

    flexarm identify LOG [LOG ...] --torque-constant Q --radii "r1,r2,..." --out ARM.toml
                     [--current-limit Q] [--masses N] [--distance Q --duration Q]
                     [--band "lo,hi"] [--name TEXT] [--json FILE] [--plot FILE]
    flexarm validate ARM LOG [--json FILE] [--plot FILE]

Errors are :class:`~flexarm.errors.FlexarmError` (one line, status 2): bad options name
the option, bad logs the file, column and row (:mod:`flexarm.identify.logs`). Every
output's destination is checked before any work, and they are written beside their
destinations and moved into place together (:mod:`flexarm.cli.staging`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..cli.common import band_option, json_ready, progress, quantity
from ..cli.staging import check_outputs, commit, save_figure, stage
from ..errors import FlexarmValueError, ModelError
from ..outputs import check_destination

__all__ = ["add_identify_command", "add_validate_command", "cmd_identify", "cmd_validate",
           "DEFAULT_MANEUVER"]

#: The maneuver an identified arm file gets without --distance/--duration (the examples').
DEFAULT_MANEUVER = (0.2, 0.8)


def add_identify_command(sub):
    """Add ``flexarm identify`` to the ``flexarm`` subparsers ``sub``; returns its parser."""
    ide = sub.add_parser("identify", help="fit the arm model (1)-(3) to run logs and write an "
                                          "arm file")
    ide.add_argument("logs", nargs="+", metavar="LOG",
                     help="run logs (.csv or .parquet) of the arm, e.g. from flexarm simulate ARM "
                          "--controller excite --log id.csv or a real arm")
    ide.add_argument("--torque-constant", required=True,
                     help="the motor's torque constant K, with its unit (e.g. '0.2468 N*m/A'); "
                          "the data give torques and inertias only in units of K")
    ide.add_argument("--radii", required=True,
                     help="the radii of the logged masses, base to tip, with units (e.g. "
                          "'0.25 m,0.5 m'); the data give m*r^2, the radii turn it into masses")
    ide.add_argument("--current-limit", help="the amplifier's limit (e.g. 3A; default 3 A): logs "
                     "reaching it are refused, and the arm file gets it")
    ide.add_argument("--masses", help="the model's number of masses (default: one per radius); "
                     "each log must have as many mass columns")
    ide.add_argument("--distance", help="the arm file's maneuver distance (e.g. 200mrad; default "
                     f"{DEFAULT_MANEUVER[0] * 1e3:g} mrad)")
    ide.add_argument("--duration", help="the arm file's maneuver duration (e.g. 0.8s; default "
                     f"{DEFAULT_MANEUVER[1]:g} s)")
    ide.add_argument("--band", help="the band the logs excite, where the modes are looked for "
                     "(e.g. '2 rad/s,100 rad/s'; default that of the excitation)")
    ide.add_argument("--name", default="identified arm", help="the arm's name in the file")
    ide.add_argument("--out", required=True, help="the arm file to write (.toml)")
    ide.add_argument("--json", help="write the parameters, their standard deviations and the "
                     "fit's figures to this JSON file")
    ide.add_argument("--plot", help="draw measured over simulated angles and the frequency "
                     "responses (.png, .pdf or .svg)")
    ide.set_defaults(func=cmd_identify)
    return ide


def add_validate_command(sub):
    """Add ``flexarm validate`` to the ``flexarm`` subparsers ``sub``; returns its parser."""
    val = sub.add_parser("validate", help="simulate an arm file on a log's current and compare "
                                          "with its angles")
    val.add_argument("arm", help="preset name or arm file (.toml), e.g. from flexarm identify")
    val.add_argument("log", help="run log (.csv or .parquet) of the arm, not the one it was "
                                 "identified from")
    val.add_argument("--json", help="write the fit per channel to this JSON file")
    val.add_argument("--plot", help="draw measured over simulated angles (.png, .pdf or .svg)")
    val.set_defaults(func=cmd_validate)
    return val


def _radii(text: str) -> list[float]:
    parts = str(text).split(",")
    if any(not part.strip() for part in parts):
        raise FlexarmValueError(f"--radii: expected radii separated by commas, e.g. '0.25 m,0.5 m', "
                                f"got {text!r}")
    radii = [quantity(part.strip(), "m", f"--radii[{i}]") for i, part in enumerate(parts)]
    if any(not (math.isfinite(r) and r > 0) for r in radii) or any(
            b <= a for a, b in zip(radii, radii[1:])):
        raise FlexarmValueError(f"--radii: expected increasing radii > 0 m, base to tip, got "
                                f"{text!r}")
    return radii


def _positive(text: str, unit: str, option: str) -> float:
    value = quantity(text, unit, option)
    if not (math.isfinite(value) and value > 0):
        raise FlexarmValueError(f"{option}: expected a value > 0, got {text!r}")
    return float(value)


def _masses(text: str | None, radii: list[float]) -> None:
    if text is None:
        return
    try:
        masses = int(text)
    except ValueError:
        masses = 0
    if masses < 1 or str(masses) != str(text).strip():
        raise FlexarmValueError(f"--masses: expected a whole number >= 1, got {text!r}")
    if masses != len(radii):
        raise FlexarmValueError(f"--masses: {masses}, but --radii gives {len(radii)} radii; "
                                "expected one radius per mass")


def _arm_path(args, json_path: Path | None, plot: Path | None) -> Path:
    out = Path(args.out)
    if out.suffix.lower() != ".toml":
        raise FlexarmValueError(f"--out: expected an arm file path ending in .toml, got "
                                f"{args.out!r}")
    check_destination(out, "--out")
    for other, name in ((json_path, "--json"), (plot, "--plot")):
        if other is not None and out.resolve() == other.resolve():
            raise FlexarmValueError(f"--out: {args.out!r} is also the {name} file; expected "
                                    "different paths")
    return out


def _text_writer(text: str):
    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8") as handle:
            handle.write(text)
    return write


def cmd_identify(args) -> int:
    """``flexarm identify``: read and check the logs, fit, print, write the arm file."""
    from ..model.arm import Maneuver, Motor
    from .fit import identify
    from .logs import read_experiments
    from .report import arm_file_text, identification_lines, identification_report

    json_path, plot, _ = check_outputs(args)
    out = _arm_path(args, json_path, plot)
    torque_constant = _positive(args.torque_constant, "N*m/A", "--torque-constant")
    radii = _radii(args.radii)
    limit = (Motor.__dataclass_fields__["current_limit"].default if args.current_limit is None
             else _positive(args.current_limit, "A", "--current-limit"))
    _masses(args.masses, radii)
    distance = (DEFAULT_MANEUVER[0] if args.distance is None
                else quantity(args.distance, "rad", "--distance"))
    duration = (DEFAULT_MANEUVER[1] if args.duration is None
                else _positive(args.duration, "s", "--duration"))
    try:
        maneuver = Maneuver(distance=distance, duration=duration)
    except ModelError as exc:
        raise FlexarmValueError(f"--distance/--duration: {exc}") from None
    band = band_option(args.band)
    experiments = read_experiments(args.logs, len(radii), current_limit=limit, band=band)
    result = identify(experiments, radii=radii, torque_constant=torque_constant,
                      current_limit=limit, band=band, name=args.name, maneuver=maneuver,
                      progress=progress)
    print("\n".join(identification_lines(result, experiments)))
    staged = [(stage(out, "--out", _text_writer(arm_file_text(result, experiments))), out,
               "--out")]
    if plot is not None:
        from .figures import identification_figure

        figure = identification_figure(result, experiments)
        staged.append((stage(plot, "--plot", lambda tmp: save_figure(figure, tmp)), plot,
                       "--plot"))
    report = identification_report(result, experiments)
    commit(json_path, json.dumps(json_ready(report), indent=2) + "\n", staged)
    print(f"wrote {', '.join(str(p) for p in (out, json_path, plot) if p is not None)}")
    return 0


def cmd_validate(args) -> int:
    """``flexarm validate``: the arm on the log's current against its angles."""
    from ..model.presets import load_arm
    from .report import validation_lines, validation_report
    from .validation import validate

    json_path, plot, _ = check_outputs(args)
    arm = load_arm(args.arm)
    result = validate(arm, args.log)
    print("\n".join(validation_lines(result)))
    staged = []
    if plot is not None:
        from .figures import validation_figure

        figure = validation_figure(result)
        staged.append((stage(plot, "--plot", lambda tmp: save_figure(figure, tmp)), plot,
                       "--plot"))
    commit(json_path, json.dumps(json_ready(validation_report(result)), indent=2) + "\n", staged)
    written = [str(p) for p in (json_path, plot) if p is not None]
    if written:
        print(f"wrote {', '.join(written)}")
    return 0
