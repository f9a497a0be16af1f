"""The ``flexarm`` command line.

    flexarm reproduce {single-mass,two-mass,all} [--out DIR] [--seed N]
    flexarm simulate ARM [--payload Q] [--controller nominal|adaptive] [--seed N]
                         [--noise Q] [--duration Q] [--json FILE] [--plot FILE]
                         [--log FILE.csv|FILE.parquet]
    flexarm estimate ARM LOG [--estimator double-integration|acceleration|intermediate]
                         [--start Q] [--release-after Q] [--json FILE] [--plot FILE]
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
renamed into place, and ``simulate --json X --plot Y --log Z`` (``estimate --json X
--plot Y``) moves them only once all were written. ``flexarm sweep`` limits: see
:func:`flexarm.analysis.sweep.cmd_sweep`. Run logs (``simulate --log``, the LOG of
``flexarm estimate``): :mod:`flexarm.analysis.run_log` and ``docs/run-logs.md``.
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
_LOG_FORMATS = (".csv", ".parquet")
_ESTIMATORS = ("double-integration", "acceleration", "intermediate")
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


def _stage(path: Path, field: str, write) -> Path:
    """Write an output to a temporary file beside ``path`` with ``write(tmp)``; the caller
    moves it into place (:func:`_commit`). Nothing is left behind if writing fails."""
    staged = temporary_beside(path, field)
    try:
        write(staged)
    except BaseException as exc:
        staged.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise write_error(field, path, exc) from None
        raise
    return staged


def _commit(json_path: Path | None, json_text: str, staged: list[tuple[Path, Path, str]]) -> None:
    """Write the JSON file, then move every ``(temporary, destination, field)`` of
    ``staged`` into place; if any step fails, the outputs already placed are removed and
    no temporary file is left."""
    placed: list[Path] = []
    try:
        if json_path is not None:
            write_atomic(json_path, json_text)
            placed.append(json_path)
        for tmp, destination, field in staged:
            try:
                os.replace(tmp, destination)
            except OSError as exc:
                raise write_error(field, destination, exc) from None
            placed.append(destination)
    except BaseException:
        for path in placed:
            path.unlink(missing_ok=True)
        raise
    finally:
        for tmp, _, _ in staged:
            tmp.unlink(missing_ok=True)  # gone already once moved into place


def _check_outputs(args, *, log: bool = False) -> tuple[Path | None, Path | None, Path | None]:
    """``(json, plot, log)`` destinations of a command, checked before any work: a plot
    has an image suffix, a log ``.csv`` or ``.parquet``; each can be written; no two are
    the same file."""
    plot = Path(args.plot) if args.plot else None
    json_path = Path(args.json) if args.json else None
    log_path = Path(args.log) if log and args.log else None
    if plot is not None and plot.suffix.lower() not in _PLOT_FORMATS:
        raise FlexarmValueError(f"--plot: {args.plot!r} has no supported image suffix; expected one of "
                                f"{', '.join(_PLOT_FORMATS)}")
    if log_path is not None and log_path.suffix.lower() not in _LOG_FORMATS:
        raise FlexarmValueError(f"--log: {args.log!r} has no supported suffix; expected one of "
                                f"{', '.join(_LOG_FORMATS)}")
    if json_path is not None:
        check_destination(json_path, "--json")
    if plot is not None:
        check_destination(plot, "--plot")
        if json_path is not None and plot.resolve() == json_path.resolve():
            raise FlexarmValueError(f"--plot: {args.plot!r} is also the --json file; expected two "
                                    "different paths")
    if log_path is not None:
        check_destination(log_path, "--log")
        for other, name in ((json_path, "--json"), (plot, "--plot")):
            if other is not None and log_path.resolve() == other.resolve():
                raise FlexarmValueError(f"--log: {args.log!r} is also the {name} file; expected "
                                        "different paths")
    return json_path, plot, log_path


def _cmd_simulate(args) -> int:
    from .analysis.metrics import run_record
    from .control.design import build_controller
    from .model.presets import load_arm
    from .report.figures import tip_response_figure
    from .sim.sensors import Sensors
    from .sim.simulate import simulate

    json_path, plot, log_path = _check_outputs(args, log=True)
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
    # The figure and the log go to temporary files first; the run record is written, then
    # they are moved into place: a failure leaves none of the outputs (nor a temporary file).
    staged: list[tuple[Path, Path, str]] = []
    try:
        if plot is not None:
            fig = tip_response_figure([(args.controller, result)],
                                      title=f"{nominal.name} arm, payload {payload * 1e3:.4g} g, "
                                            f"{args.controller} controller")
            staged.append((_stage(plot, "--plot", lambda tmp: _save_figure(fig, tmp)), plot, "--plot"))
        if log_path is not None:
            from .analysis.run_log import write_run_log

            staged.append((_stage(log_path, "--log", lambda tmp: write_run_log(result, tmp)),
                           log_path, "--log"))
    except BaseException:
        for tmp, _, _ in staged:
            tmp.unlink(missing_ok=True)
        raise
    _commit(json_path, json.dumps(_json_ready(record), indent=2) + "\n", staged)
    return 0


def _save_figure(fig, path: Path) -> None:
    """``flexarm.report.figures.save_figure`` (looked up at the call: tests replace it),
    closing the figure whatever happens."""
    import matplotlib.pyplot as plt

    from .report import figures

    try:
        figures.save_figure(fig, path)
    finally:
        plt.close(fig)


_EQUATIONS = {"double-integration": "(19)", "acceleration": "(18)", "intermediate": ""}


def _release_rule(settings: dict) -> str:
    """The release rule of an estimator (its :func:`~flexarm.analysis.run_log.estimator_settings`)
    in words."""
    method = settings.get("method", "?")
    words = f"{method} {_EQUATIONS.get(method, '')}".strip()
    if "start" in settings:
        words += f", motion starting at {settings['start']:g} s"
    after = settings.get("release_after")
    if settings.get("release") == "time" and after is not None:
        words += f", released {after:g} s after the start"
    elif settings.get("release") == "consistent" and after is not None:
        words += f", released once consistent, no earlier than {after:g} s after the start"
        if "max_time" in settings:
            words += f" and at the latest {settings['max_time']:g} s after it"
    uncertainty = settings.get("max_uncertainty")
    if isinstance(uncertainty, float) and uncertainty > 0:
        words += f", if its standard deviation is within {100 * uncertainty:g} %"
    return words


def _trace_lines(outcome, rows: int = 25) -> list[str]:
    """The running-estimate trace as a short table (every k-th sample and the last)."""
    count = outcome.t.size
    if count == 0:
        return ["running estimate: no sample at or after the motion's start"]
    every = max(1, math.ceil(count / rows))
    picked = list(range(0, count, every))
    if picked[-1] != count - 1:
        picked.append(count - 1)
    note = ("every sample" if every == 1 else
            f"one sample in {every}, and the last; --json has all {count}")
    lines = [f"running estimate ({note}):", f"  {'t [s]':>9s}  {'estimate [g]':>12s}"]
    for k in picked:
        value = outcome.running[k]
        text = f"{value * 1e3:12.4f}" if math.isfinite(value) else f"{'-':>12s}"
        lines.append(f"  {outcome.t[k]:9.4f}  {text}")
    return lines


def _cmd_estimate(args) -> int:
    from .analysis.run_log import (estimate_figure, estimate_from_log, estimator_settings,
                                   offline_estimator, read_run_log)
    from .model.presets import load_arm

    json_path, plot, _ = _check_outputs(args)
    arm = load_arm(args.arm)
    options = {}
    if args.start is not None:
        options["start"] = parse_quantity(args.start, "s", field="--start")
    if args.release_after is not None:
        options["release_after"] = parse_quantity(args.release_after, "s", field="--release-after")
        if options["release_after"] <= 0:
            raise FlexarmValueError(f"--release-after: expected a time > 0, got {args.release_after!r}")
    estimator, period = offline_estimator(arm, estimator=args.estimator, **options)
    settings = estimator_settings(estimator)
    start = settings.get("start")
    log = read_run_log(args.log, arm.n, period=period)
    logged_arm = log.metadata.get("arm")
    if isinstance(logged_arm, str) and logged_arm != arm.name:
        warnings.warn(f"{args.log}: the log's metadata names the arm {logged_arm!r}; "
                      f"estimating for {arm.name!r}", stacklevel=1)
    if start is not None and log.t[0] > start + 0.5 * period:
        warnings.warn(f"{args.log}: the log starts at {log.t[0]:g} s, after the motion's start "
                      f"{start:g} s (--start): the estimator misses the start of the motion",
                      stacklevel=1)
    outcome = estimate_from_log(estimator, log)
    print(f"{'arm':16s} {arm.name}")
    print(f"{'log':16s} {args.log} ({len(log)} samples every {period:g} s, "
          f"t = {log.t[0]:g} … {log.t[-1]:g} s)")
    print(f"{'estimator':16s} {_release_rule(settings)}")
    if outcome.status == "released":
        print(f"{'estimate':16s} {outcome.estimate * 1e3:.4f} g ({outcome.estimate!r} kg)")
        print(f"{'released at':16s} {outcome.released_at:g} s (after {outcome.samples} samples)")
    elif outcome.status == "rejected":
        print(f"{'estimate':16s} none: rejected at {outcome.rejected_at:g} s, {outcome.rejected}")
    else:
        print(f"{'estimate':16s} none: the log ends at {log.t[-1]:g} s, before the estimator "
              "released or rejected an estimate")
    logged = log.metadata.get("payload_estimate_kg")
    if isinstance(logged, float) and outcome.estimate is not None:
        print(f"{'run estimate':16s} {logged!r} kg (from the log's metadata; relative difference "
              f"{outcome.estimate / logged - 1:.3g})")
    print("\n".join(_trace_lines(outcome)))
    report = {
        "arm": arm.name, "log": str(args.log), "samples": len(log), "period_s": period,
        "estimator": settings, "status": outcome.status,
        "estimate_kg": outcome.estimate,
        "estimate_g": None if outcome.estimate is None else outcome.estimate * 1e3,
        "released_at_s": outcome.released_at, "rejected_at_s": outcome.rejected_at,
        "rejected": outcome.rejected, "samples_used": outcome.samples,
        "trace": {"t_s": outcome.t.tolist(), "running_estimate_kg": outcome.running.tolist()},
    }
    staged: list[tuple[Path, Path, str]] = []
    if plot is not None:
        true_mass = log.metadata.get("tip_mass_kg")
        mass_range = settings.get("mass_range")
        method = settings.get("method", "")
        fig = estimate_figure(outcome, start=start,
                              mass_range=None if mass_range is None else tuple(mass_range),
                              true_mass=true_mass if isinstance(true_mass, float) else None,
                              title=f"{arm.name} arm: {method} {_EQUATIONS.get(method, '')} "
                                    f"estimate from {Path(args.log).name}")
        staged.append((_stage(plot, "--plot", lambda tmp: fig.savefig(tmp, dpi=110)), plot, "--plot"))
    _commit(json_path, json.dumps(_json_ready(report), indent=2) + "\n", staged)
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
    sim.add_argument("--log", help="write the run's time series (what the controller read) to "
                     "this .csv or .parquet file")
    sim.set_defaults(func=_cmd_simulate)
    est = sub.add_parser("estimate", help="estimate the payload offline from a run log")
    est.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    est.add_argument("log", help="run log (.csv or .parquet), e.g. from simulate --log")
    est.add_argument("--estimator", choices=_ESTIMATORS,
                     help="estimator of 5.1 (default: the adaptive controller's for the arm)")
    est.add_argument("--start", help="time the motion starts (e.g. 0.1s); default: the "
                     "controller's (0.1 s)")
    est.add_argument("--release-after", help="identification time after the start (e.g. 150ms); "
                     "default: the controller's (0.15 s)")
    est.add_argument("--json", help="write the estimate and its trace to this JSON file")
    est.add_argument("--plot", help="write a figure of the running estimate to this PNG file")
    est.set_defaults(func=_cmd_estimate)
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
