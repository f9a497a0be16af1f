"""The ``flexarm`` command line.

    flexarm reproduce {single-mass,two-mass,all} [--out DIR] [--seed N]
    flexarm simulate ARM [--payload Q] [--controller nominal|adaptive] [--seed N]
                         [--noise Q] [--duration Q] [--json FILE] [--plot FILE]
    flexarm design ARM [--json FILE]
    flexarm faults ARM [--controller nominal|adaptive] [--seed N] [--out FILE.csv]
    flexarm sweep ARM --payload 20g:200g:10 [--friction 1,2] [--noise 0.1mrad]
                      [--controller nominal,adaptive] [--seeds N | --samples N]
                      [--out FILE.parquet] [--plot FILE.png] [--scheduler tcp://host:port]
                      [--workers N]

ARM is a preset name (single-mass, two-mass) or the path of an arm file (TOML).

Quantities take units (``133g``, ``0.5mrad``, ``2 s``); a bare number is SI. Errors
print one line on stderr and exit with status 2; Python warnings (e.g. a
``ModelConsistencyWarning`` for an arm file) print one line each, ``flexarm: warning: ...``.

Output files are never left behind looking complete by a command that failed: their
destinations are checked before any simulation (the folder must exist or be creatable,
and be writable), each file is written to a temporary file beside its destination and
renamed into place, and ``simulate --json X --plot Y`` moves both only once both were
written. ``flexarm sweep`` limits: see :func:`flexarm.analysis.sweep.cmd_sweep`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings
from pathlib import Path

from .errors import FlexarmError, FlexarmValueError
from .outputs import check_destination, temporary_beside, write_atomic, write_error
from .units import parse_quantity

__all__ = ["main"]

REPRODUCIBLE = ("single-mass", "two-mass", "all")
_PLOT_FORMATS = (".png", ".pdf", ".svg")
MAX_DURATION = 600.0  # s of simulated time per run


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump
        raise _UsageError(message)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """``warnings.showwarning`` for the CLI: one line, ``flexarm: warning: <message>``."""
    text = " ".join(str(message).splitlines()).strip() or category.__name__
    print(f"flexarm: warning: {text}", file=sys.stderr if file is None else file, flush=True)


def _progress(index: int, total: int, label: str) -> None:
    print(f"[{index + 1}/{total}] {label}", file=sys.stderr, flush=True)


def _json_ready(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_ready(v) for v in value]
    return value


def _cmd_reproduce(args) -> int:
    from .experiments.paper import EXPERIMENTS
    from .control.design import build_controller
    from .model.presets import load_arm
    from .report.figures import (SINGLE_MASS_CAPTIONS, TWO_MASS_CAPTIONS, feedforward_figure,
                                 motor_tracking_figure, reference_figure, save_figure,
                                 tip_response_figure)
    from .report.html import write_index

    out = Path(args.out)
    names = list(EXPERIMENTS) if args.experiment == "all" else [args.experiment]
    out.mkdir(parents=True, exist_ok=True)
    records, claims, figures = [], [], []
    for name in names:
        output = EXPERIMENTS[name](seed=args.seed, progress=_progress)
        records.extend(output.records)
        claims.extend(c.as_dict() for c in output.claims)
        if name == "single-mass":
            for figure, caption in SINGLE_MASS_CAPTIONS.items():
                runs = [(run.controller, result) for run, result in output.results if run.figure == figure]
                fig = tip_response_figure(runs, title=f"Fig. {figure}: {caption}")
                save_figure(fig, out / f"fig{figure}.png")
                figures.append((f"fig{figure}.png", f"Figure {figure}: {caption}"))
        if name == "two-mass":
            nominal = load_arm("two-mass")
            feedforward = build_controller(nominal, "nominal").feedforward
            made = {
                15: reference_figure(feedforward, title=f"Fig. 15: {TWO_MASS_CAPTIONS[15]}"),
                16: feedforward_figure(feedforward, tip_mass=nominal.tip_mass,
                                       title=f"Fig. 16: {TWO_MASS_CAPTIONS[16]}"),
                17: tip_response_figure([("adaptive", output.result(17, "adaptive"))],
                                        title=f"Fig. 17: {TWO_MASS_CAPTIONS[17]}"),
                18: motor_tracking_figure(output.result(17, "adaptive"),
                                          title=f"Fig. 18: {TWO_MASS_CAPTIONS[18]}"),
                19: tip_response_figure([("adaptive", output.result(19, "adaptive"))],
                                        title=f"Fig. 19: {TWO_MASS_CAPTIONS[19]}"),
                20: tip_response_figure([("nominal", output.result(20, "nominal"))],
                                        title=f"Fig. 20: {TWO_MASS_CAPTIONS[20]}"),
            }
            for figure, fig in made.items():
                save_figure(fig, out / f"fig{figure}.png")
                figures.append((f"fig{figure}.png", f"Figure {figure}: {TWO_MASS_CAPTIONS[figure]}"))
    summary = json.dumps(_json_ready(records), indent=2)
    write_atomic(out / "summary.json", summary + "\n")
    html_path = out / "index.html"
    write_index(html_path, title="flexarm — reproduction of Feliu, Rattan & Brown (1989), section 6",
                figures=figures, claims=claims, records=records,
                notes=[f"Seed {args.seed}. Plant: nonlinear motor with stick-slip Coulomb friction, "
                       "3 A amplifier saturation, encoder quantisation and mass-angle sensor noise."])
    for claim in claims:
        mark = "ok " if claim["holds"] else "NO "
        print(f"{mark} {claim['section']}: {claim['claim']} — paper: {claim['paper']}; ours: {claim['ours']}")
    print(f"wrote {len(figures)} figures, summary.json and index.html to {out}")
    return 0


def _cmd_simulate(args) -> int:
    from .analysis.metrics import run_record
    from .control.design import build_controller
    from .model.presets import load_arm
    from .report.figures import save_figure, tip_response_figure
    from .sim.sensors import Sensors
    from .sim.simulate import simulate

    plot = Path(args.plot) if args.plot else None
    json_path = Path(args.json) if args.json else None
    if plot is not None and plot.suffix.lower() not in _PLOT_FORMATS:
        raise FlexarmValueError(f"--plot: {args.plot!r} has no supported image suffix; expected one of "
                           f"{', '.join(_PLOT_FORMATS)}")
    if json_path is not None:
        check_destination(json_path, "--json")
    if plot is not None:
        check_destination(plot, "--plot")
        if json_path is not None and plot.resolve() == json_path.resolve():
            raise FlexarmValueError(f"--plot: {args.plot!r} is also the --json file; expected two "
                               "different paths")
    nominal = load_arm(args.arm)
    payload = nominal.tip_mass if args.payload is None else parse_quantity(args.payload, "kg", field="--payload")
    if payload <= 0:
        raise FlexarmValueError(f"--payload: expected a mass > 0, got {args.payload!r}")
    sensors = Sensors()
    if args.noise is not None:
        noise = parse_quantity(args.noise, "rad", field="--noise")
        if noise < 0:
            raise FlexarmValueError(f"--noise: expected an angle >= 0, got {args.noise!r}")
        sensors = Sensors(motor_resolution=sensors.motor_resolution, mass_noise=noise)
    controller = build_controller(nominal, args.controller)
    duration = None
    if args.duration is not None:
        duration = parse_quantity(args.duration, "s", field="--duration")
        shortest = controller.minimum_duration
        if duration > MAX_DURATION:
            raise FlexarmValueError(f"--duration: expected at most {MAX_DURATION:g} s, got {args.duration!r}")
        if duration < shortest:
            raise FlexarmValueError(f"--duration: expected at least {shortest:.2f} s for this "
                               f"arm and controller (the motion and 0.3 s after it), got {args.duration!r}")
    result = simulate(nominal.with_tip_mass(payload), controller, seed=args.seed,
                      sensors=sensors, duration=duration)
    record = run_record(result, experiment="simulate", figure=None, controller=args.controller)
    for key, value in record.items():
        print(f"{key:22s} {value}")
    # The figure goes to a temporary file first; the run record is written, then the
    # figure moved into place: a failure leaves neither output (nor a temporary file).
    drawn = None
    if plot is not None:
        fig = tip_response_figure([(args.controller, result)],
                                  title=f"{nominal.name} arm, payload {payload * 1e3:.4g} g, "
                                        f"{args.controller} controller")
        try:
            drawn = temporary_beside(plot, "--plot")
            save_figure(fig, drawn)
        except BaseException as exc:
            import matplotlib.pyplot as plt

            plt.close(fig)
            if drawn is not None:
                drawn.unlink(missing_ok=True)
            if isinstance(exc, OSError):
                raise write_error("--plot", plot, exc) from None
            raise
    try:
        if json_path is not None:
            write_atomic(json_path, json.dumps(_json_ready(record), indent=2) + "\n")
        if drawn is not None:
            try:
                os.replace(drawn, plot)
            except BaseException as exc:
                if json_path is not None:
                    json_path.unlink(missing_ok=True)
                if isinstance(exc, OSError):
                    raise write_error("--plot", plot, exc) from None
                raise
    finally:
        if drawn is not None:
            drawn.unlink(missing_ok=True)  # gone already once moved into place
    return 0


def _cmd_design(args) -> int:
    from .analysis.design_report import design_report, format_report
    from .control.design import build_controller
    from .model.presets import load_arm

    arm = load_arm(args.arm)
    report = design_report(arm, build_controller(arm, "adaptive"))
    print(format_report(report))
    if args.json:
        write_atomic(Path(args.json), json.dumps(_json_ready(report), indent=2) + "\n")
    return 0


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


def _cmd_faults(args) -> int:
    from .analysis.faults import run_fault_set
    from .model.presets import load_arm

    if args.out is not None and Path(args.out).suffix.lower() != ".csv":
        raise FlexarmValueError(f"--out: expected a .csv path, got {args.out!r}")
    arm = load_arm(args.arm)
    table = run_fault_set(arm, args.controller, seed=args.seed, progress=_progress)
    print(f"{arm.name} arm, {args.controller} controller, seed {args.seed}: "
          f"{int(table['stable'].sum())} of {len(table)} runs stable")
    print(_format_fault_table(table))
    if args.out is not None:
        write_atomic(Path(args.out), table.to_csv(index=False))
        print(f"wrote {args.out}")
    return 0


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="flexarm", description="Adaptive control of single-link flexible arms "
                     "(Feliu, Rattan & Brown, CMU-RI-TR-89-15).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    rep = sub.add_parser("reproduce", help="reproduce the paper's experiments (figures, summary, report)")
    rep.add_argument("experiment", choices=REPRODUCIBLE)
    rep.add_argument("--out", default="results", help="output folder (default: results)")
    rep.add_argument("--seed", type=_seed, default=0, help="sensor-noise seed (default 0)")
    rep.set_defaults(func=_cmd_reproduce)
    sim = sub.add_parser("simulate", help="simulate one run and print its run record")
    sim.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    sim.add_argument("--payload", help="tip mass, payload included (e.g. 142g); default nominal")
    sim.add_argument("--controller", choices=("nominal", "adaptive"), default="adaptive")
    sim.add_argument("--seed", type=_seed, default=0)
    sim.add_argument("--noise", help="std. dev. of the mass-angle sensor noise (e.g. 0.1mrad)")
    sim.add_argument("--duration", help="simulated time (e.g. 2s); default: motion + 1 s")
    sim.add_argument("--json", help="write the run record to this JSON file")
    sim.add_argument("--plot", help="write a figure of the run to this PNG file")
    sim.set_defaults(func=_cmd_simulate)
    des = sub.add_parser("design", help="design the controller for an arm and report it")
    des.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    des.add_argument("--json", help="write the design report to this JSON file")
    des.set_defaults(func=_cmd_design)
    flt = sub.add_parser("faults", help="run the standard fault set on an arm and tabulate it")
    flt.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    flt.add_argument("--controller", choices=("nominal", "adaptive"), default="adaptive")
    flt.add_argument("--seed", type=_seed, default=0)
    flt.add_argument("--out", help="write the whole table to this .csv file")
    flt.set_defaults(func=_cmd_faults)
    from .analysis.sweep import add_sweep_command
    add_sweep_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``flexarm`` command; returns the exit status.

    While the command runs, Python warnings are shown as one line each on stderr
    (``flexarm: warning: <message>``); the warning filters and ``warnings.showwarning``
    are restored when it returns.
    """
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        return _run(argv)


def _run(argv: list[str] | None) -> int:
    """Parse ``argv``, run the command and turn its errors into one line on stderr."""
    try:
        args = _parser().parse_args(argv)
        return args.func(args)
    except _UsageError as exc:
        print(f"flexarm: error: {exc}", file=sys.stderr)
        return 2
    except FlexarmError as exc:
        print(f"flexarm: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"flexarm: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except (ValueError, ArithmeticError, MemoryError) as exc:  # numerical failure, e.g. a
        # model so stiff or a payload so small that the numbers break down
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"flexarm: error: the computation failed ({type(exc).__name__}: {message})",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flexarm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
