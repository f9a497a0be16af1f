"""The ``flexarm`` command line.

    flexarm --version
    flexarm presets
    flexarm reproduce {single-mass,two-mass,all,single-move} [--out DIR] [--seed N] [--seeds N]
    flexarm simulate ARM [--payload Q] [--controller nominal|adaptive] [--seed N]
                         [--adaptation four-phase|single-move]
                         [--noise Q] [--duration Q] [--json FILE] [--plot FILE]
                         [--log FILE.csv|FILE.parquet]
    flexarm estimate ARM LOG [--estimator double-integration|acceleration|intermediate|output-error]
                         [--start Q] [--release-after Q] [--json FILE] [--plot FILE]
    flexarm design ARM [--json FILE] [--plot FIG]
    flexarm faults ARM [--controller nominal|adaptive] [--seed N] [--out FILE.csv]
    flexarm sweep ARM --payload 20g:200g:10 [--friction 1,2] [--noise 0.1mrad]
                      [--controller nominal,adaptive] [--seeds N | --samples N]
                      [--out FILE.parquet] [--plot FILE.png] [--scheduler tcp://host:port]
                      [--workers N] [--engine auto|local|dask]
    flexarm compare ARM [ARM ...] --payload 18g:162g:10
                      [--controller nominal,adaptive,zvd,ei,robust,oracle]
                      [--noise 0.1mrad] [--seeds N] [--hold 1s] [--out FILE.parquet]
                      [--summary FILE.csv] [--plot FILE.png] [--workers N]
                      [--engine auto|local|dask]

ARM is a preset name (single-mass, two-mass) or the path of an arm file (TOML).

Quantities take units (``133g``, ``0.5mrad``, ``2 s``). A bare number is refused
(``--payload: '133' has no unit; expected a mass such as '133 g' or '0.133 kg'``; a bare
``0`` is accepted), and so are the ambiguous symbols ``gr`` (pint's grain, not the gram),
``dr`` (dram) and ``ct`` (carat): :mod:`flexarm.units`. (Arm files keep bare numbers as
SI; ``flexarm sweep`` parses its own lists, see :mod:`flexarm.analysis.sweep`.)

Plausibility (``simulate``): a payload below 1/20 or above 20 times the arm's nominal
tip mass (the adaptive estimator's default range, outside which it rejects an estimate)
and a sensor noise above :data:`NOISE_WARNING` (50 mrad) run with a one-line warning; a
noise above :data:`MAX_NOISE` (1 rad) is refused. When the adaptive controller declines
to adapt (the estimate is rejected: out of range, too uncertain, ...), ``simulate``
prints why (``adaptation  declined at ... s: <reason>``). Human-readable output rounds
floats to 6 significant digits; JSON files keep them in full.

Errors print one line on stderr and exit with status 2; Python warnings (e.g. a
``ModelConsistencyWarning`` for an arm file) and the plausibility warnings print one
line each, ``flexarm: warning: ...``. Ctrl-C prints one line saying which files were
written before it (``flexarm: interrupted; nothing written``) and exits with status 130
(``sweep --out`` writes the finished runs, marked partial, and says so itself).

Output files are never left behind looking complete by a command that failed: their
destinations are checked before any work, naming the option (the folder must exist or
be creatable, and be writable: ``--json``, ``--plot``, ``--log``, ``faults --out``,
``reproduce --out``), each file is written to a temporary file beside its destination
and renamed into place with the permissions of a newly created file (the umask
applied), and ``simulate --json X --plot Y --log Z`` (``estimate --json X --plot Y``)
moves them only once all were written. ``reproduce`` into a folder holding outputs of
an earlier ``reproduce`` removes those of its own files it did not rewrite (exactly
:data:`REPRODUCE_OUTPUTS`: ``reproduce single-mass`` after ``reproduce all`` removes
``fig15.png`` … ``fig20.png``), and nothing else. ``flexarm sweep`` limits: see
:func:`flexarm.analysis.sweep.cmd_sweep`. Run logs (``simulate --log``, the LOG of
``flexarm estimate``): :mod:`flexarm.analysis.run_log` and ``docs/run-logs.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
import warnings
from pathlib import Path

from .adapt.methods import ESTIMATOR_METHODS
from .version import __version__
from .errors import FlexarmError, FlexarmValueError
from .outputs import check_destination, temporary_beside, write_atomic, write_error
from .units import parse_quantity

__all__ = ["main"]

REPRODUCIBLE = ("single-mass", "two-mass", "all", "single-move")
_PLOT_FORMATS = (".png", ".pdf", ".svg")
_LOG_FORMATS = (".csv", ".parquet")
MAX_DURATION = 600.0  # s of simulated time per run
NOISE_WARNING = 0.05  # rad: a sensor noise above this runs with a warning
MAX_NOISE = 1.0  # rad: a sensor noise above this is refused
PAYLOAD_RATIO = 20.0  # a payload outside [nominal / 20, nominal * 20] runs with a warning
#: every file ``reproduce`` writes; those it does not rewrite are removed from --out
REPRODUCE_OUTPUTS = tuple(f"fig{n}.png" for n in range(11, 21)) + ("summary.json", "index.html")

#: files written by the running command (for the Ctrl-C message)
_written: list[Path] = []


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump
        raise _UsageError(message)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """``warnings.showwarning`` for the CLI: one line, ``flexarm: warning: <message>``."""
    text = " ".join(str(message).splitlines()).strip() or category.__name__
    print(f"flexarm: warning: {text}", file=sys.stderr if file is None else file, flush=True)


def _warn(text: str) -> None:
    """One line on stderr, ``flexarm: warning: <text>`` (printed directly: Python's
    warning registry would show a repeated message only once per process)."""
    print(f"flexarm: warning: {text}", file=sys.stderr, flush=True)


def _quantity(text: str, unit: str, field: str) -> float:
    """A CLI quantity: units required (a bare number other than 0 is refused)."""
    return parse_quantity(text, unit, field=field, require_unit=True)


def _human(value) -> str:
    """A value as printed for people: floats to 6 significant digits."""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _grams(kg: float) -> str:
    return f"{kg * 1e3:.4g} g"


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
    from .experiments.paper import EXPERIMENTS, judge_outputs
    from .control.design import build_controller
    from .model.presets import load_arm
    from .report.figures import (SINGLE_MASS_CAPTIONS, TWO_MASS_CAPTIONS, feedforward_figure,
                                 motor_tracking_figure, reference_figure, save_figure,
                                 tip_response_figure)
    from .report.html import write_index

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise FlexarmValueError(f"--out: cannot write into {args.out!r}: it is not a folder; "
                                "expected a folder (created if missing)")
    check_destination(out / "summary.json", "--out")
    names = list(EXPERIMENTS) if args.experiment == "all" else [args.experiment]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_error("--out", out, exc) from None
    if args.experiment == "single-move":  # beyond the paper: its own entry and files
        from .report.single_move import reproduce_single_move

        written = reproduce_single_move(out, seed=args.seed, progress=_progress)
        _written.extend(written)
        print(f"beyond the paper: wrote {', '.join(p.name for p in written)} to {out}")
        return 0
    seeds = list(range(args.seed, args.seed + args.seeds))
    records, claims, figures = [], [], []
    for name in names:
        outputs = [EXPERIMENTS[name](seed=seed, progress=_progress) for seed in seeds]
        output = outputs[0]  # the figures show the first seed
        records.extend(r for o in outputs for r in o.records)
        claims.extend(c.as_dict() for c in (output.claims if len(outputs) == 1 else judge_outputs(outputs)))
        if name == "single-mass":
            for figure, caption in SINGLE_MASS_CAPTIONS.items():
                runs = [(run.controller, result) for run, result in output.results if run.figure == figure]
                fig = tip_response_figure(runs, title=f"Fig. {figure}: {caption}")
                save_figure(fig, out / f"fig{figure}.png")
                _written.append(out / f"fig{figure}.png")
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
                                          title=f"Fig. 18: {TWO_MASS_CAPTIONS[18]}",
                                          literal=_literal_run(output)),
                19: tip_response_figure([("adaptive", output.result(19, "adaptive"))],
                                        title=f"Fig. 19: {TWO_MASS_CAPTIONS[19]}"),
                20: tip_response_figure([("nominal", output.result(20, "nominal"))],
                                        title=f"Fig. 20: {TWO_MASS_CAPTIONS[20]}"),
            }
            for figure, fig in made.items():
                save_figure(fig, out / f"fig{figure}.png")
                _written.append(out / f"fig{figure}.png")
                figures.append((f"fig{figure}.png", f"Figure {figure}: {TWO_MASS_CAPTIONS[figure]}"))
    summary = json.dumps(_json_ready(records), indent=2)
    write_atomic(out / "summary.json", summary + "\n")
    _written.append(out / "summary.json")
    html_path = out / "index.html"
    write_index(html_path, title="flexarm — reproduction of Feliu, Rattan & Brown (1989), section 6",
                figures=figures, claims=claims, records=records,
                notes=[f"{_seeds_text(seeds)}; the figures show seed {seeds[0]}. Plant: nonlinear motor with stick-slip Coulomb friction, "
                       "3 A amplifier saturation, encoder quantisation and mass-angle sensor noise."],
                command=_command_line(args),
                data_files=[("summary.json", "one run record per simulated run")])
    _written.append(html_path)
    stale = _remove_stale(out, {name for name, _ in figures} | {"summary.json", "index.html"})
    for claim in claims:
        mark = "ok " if claim["holds"] else "NO "
        print(f"{mark} {claim['section']}: {claim['claim']} — paper: {claim['paper']}; ours: {claim['ours']}"
              + ("" if claim["kind"] == "paper" else " [our departure]"))
    print(f"wrote {len(figures)} figures, summary.json and index.html to {out}")
    if stale:
        print(f"removed {', '.join(stale)} from {out} (left by an earlier reproduce, not rewritten by this one)")
    return 0


def _literal_run(output):
    """The two-mass experiment's run of the literal scheme (no preview), if it ran."""
    from .experiments.paper import LITERAL

    try:
        return output.result(None, f"adaptive, {LITERAL}")
    except KeyError:
        return None


def _seeds_text(seeds: list[int]) -> str:
    """``Seed 0`` or ``Seeds 0-2 (claims judged on all: a verdict holds only if it holds for every seed)``."""
    if len(seeds) == 1:
        return f"Seed {seeds[0]}"
    return (f"Seeds {seeds[0]}-{seeds[-1]} (numbers shown as their range over the seeds; a "
            "verdict holds only if it holds for every seed)")


def _command_line(args) -> str:
    """The command as typed (``flexarm reproduce all --out results``), for the report."""
    argv = getattr(args, "argv", None)
    return "flexarm " + shlex.join(argv) if argv is not None else "flexarm"


def _remove_stale(out: Path, rewritten: set[str]) -> list[str]:
    """Remove the files of :data:`REPRODUCE_OUTPUTS` in ``out`` not in ``rewritten``
    (regular files with exactly those names; nothing else is touched). Returns their names."""
    removed = []
    for name in REPRODUCE_OUTPUTS:
        path = out / name
        if name in rewritten or path.is_symlink() or not path.is_file():
            continue
        try:
            path.unlink()
        except OSError as exc:
            _warn(f"--out: could not remove the stale {path} ({exc.strerror or exc})")
            continue
        removed.append(name)
    return removed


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
        _written.extend(placed)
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


def _adaptation(args, nominal) -> dict:
    """``build_controller`` options of ``--adaptation`` (general scheme, adaptive only)."""
    if args.adaptation == "four-phase":
        return {}
    if args.controller != "adaptive":
        raise FlexarmValueError(f"--adaptation: {args.adaptation} needs --controller adaptive, "
                                f"got --controller {args.controller}")
    if nominal.is_minimum_phase():
        raise FlexarmValueError(f"--adaptation: {args.adaptation} is for the general "
                                f"(non-minimum-phase) scheme; the {nominal.name} arm is "
                                "minimum-phase and its adaptive controller already adapts "
                                "within one move")
    return {"adaptation": args.adaptation}


def _cmd_simulate(args) -> int:
    from .analysis.metrics import run_record
    from .control.design import build_controller
    from .model.presets import load_arm
    from .report.figures import tip_response_figure
    from .sim.sensors import Sensors
    from .sim.simulate import simulate

    json_path, plot, log_path = _check_outputs(args, log=True)
    series = Path(args.timeseries) if args.timeseries else None
    if series is not None:
        if series.suffix.lower() not in _LOG_FORMATS:
            raise FlexarmValueError(f"--timeseries: {args.timeseries!r} has no supported suffix; "
                                    f"expected one of {', '.join(_LOG_FORMATS)}")
        check_destination(series, "--timeseries")
        for other, name in ((json_path, "--json"), (plot, "--plot"), (log_path, "--log")):
            if other is not None and series.resolve() == other.resolve():
                raise FlexarmValueError(f"--timeseries: {args.timeseries!r} is also the {name} "
                                        "file; expected different paths")
    nominal = load_arm(args.arm)
    payload = nominal.tip_mass if args.payload is None else _quantity(args.payload, "kg", "--payload")
    if payload <= 0:
        raise FlexarmValueError(f"--payload: expected a mass > 0, got {args.payload!r}")
    cautions = []  # printed once the run succeeded: an error stays one line
    low, high = nominal.tip_mass / PAYLOAD_RATIO, nominal.tip_mass * PAYLOAD_RATIO
    if not low <= payload <= high:
        ratio = payload / nominal.tip_mass
        times = f"{ratio:.3g} times" if ratio >= 1 else f"1/{1 / ratio:.3g} of"
        cautions.append(
            f"--payload: {_grams(payload)} is {times} the {nominal.name} arm's nominal tip mass "
            f"({_grams(nominal.tip_mass)}), outside {_grams(low)} to {_grams(high)} (1/20 to 20 "
            "times it, the adaptive estimator's range: an estimate outside it is rejected); "
            "check the unit")
    sensors = Sensors()
    if args.noise is not None:
        noise = _quantity(args.noise, "rad", "--noise")
        if noise < 0:
            raise FlexarmValueError(f"--noise: expected an angle >= 0, got {args.noise!r}")
        if noise > MAX_NOISE:
            raise FlexarmValueError(f"--noise: expected a sensor noise of at most {MAX_NOISE:g} rad "
                                    f"(e.g. '0.1 mrad'), got {args.noise!r}")
        if noise > NOISE_WARNING:
            cautions.append(f"--noise: {noise * 1e3:.4g} mrad is a very noisy sensor (the default "
                            f"is {sensors.mass_noise * 1e3:g} mrad; above {NOISE_WARNING * 1e3:g} "
                            "mrad the tip loop mostly feeds back noise); check the unit")
        sensors = Sensors(motor_resolution=sensors.motor_resolution, mass_noise=noise)
    controller = build_controller(nominal, args.controller, **_adaptation(args, nominal))
    duration = None
    if args.duration is not None:
        duration = _quantity(args.duration, "s", "--duration")
        shortest = controller.minimum_duration
        if duration > MAX_DURATION:
            raise FlexarmValueError(f"--duration: expected at most {MAX_DURATION:g} s, got {args.duration!r}")
        if duration < shortest:
            raise FlexarmValueError(f"--duration: expected at least {shortest:.2f} s for this "
                               f"arm and controller (the motion and 0.3 s after it), got {args.duration!r}")
    result = simulate(nominal.with_tip_mass(payload), controller, seed=args.seed,
                      sensors=sensors, duration=duration)
    record = run_record(result, experiment="simulate", figure=None, controller=args.controller)
    for caution in cautions:
        _warn(caution)
    width = max(22, *(len(key) + 1 for key in record))
    for key, value in record.items():
        print(f"{key:{width}s} {_human(value)}")
    for t, kind, detail in result.controller_events:
        if kind == "estimate-rejected":
            print(f"{'adaptation':{width}s} declined at {t:.3f} s: {detail}")
        elif kind in ("estimate-released", "estimate-refined", "gain-limited"):
            what = {"estimate-released": "released", "estimate-refined": "refined",
                    "gain-limited": "gain limited"}[kind]
            print(f"{'adaptation':{width}s} {what} at {t:.3f} s: {detail}")
    # The figure and the log go to temporary files first; the run record is written, then
    # they are moved into place: a failure leaves none of the outputs (nor a temporary file).
    staged: list[tuple[Path, Path, str]] = []
    try:
        if plot is not None:
            fig = tip_response_figure([(args.controller, result)])  # says "tip mass"
            staged.append((_stage(plot, "--plot", lambda tmp: _save_figure(fig, tmp)), plot, "--plot"))
        if log_path is not None:
            from .analysis.run_log import write_run_log

            staged.append((_stage(log_path, "--log", lambda tmp: write_run_log(result, tmp)),
                           log_path, "--log"))
        if series is not None:
            frame = result.to_dataframe()

            def write_series(tmp):
                if series.suffix.lower() == ".csv":
                    frame.to_csv(tmp, index=False, float_format="%.17g")
                else:
                    frame.to_parquet(tmp, index=False)

            staged.append((_stage(series, "--timeseries", write_series), series, "--timeseries"))
    except BaseException:
        for tmp, _, _ in staged:
            tmp.unlink(missing_ok=True)
        raise
    _commit(json_path, json.dumps(_json_ready(record), indent=2) + "\n", staged)
    return 0


def _cmd_plot(args) -> int:
    from .analysis.run_log import read_run_log, run_log_figure
    from .model.presets import load_arm

    out = Path(args.out)
    if out.suffix.lower() not in _PLOT_FORMATS:
        raise FlexarmValueError(f"--out: {args.out!r} has no supported image suffix; expected one "
                                f"of {', '.join(_PLOT_FORMATS)}")
    check_destination(out, "--out")
    arm = load_arm(args.arm)
    log = read_run_log(args.log, arm.n)
    fig = run_log_figure(log, title=f"{arm.name} arm: {Path(args.log).name} "
                                    f"({len(log)} samples, t = {log.t[0]:g} … {log.t[-1]:g} s)")
    staged = [(_stage(out, "--out", lambda tmp: fig.savefig(tmp, dpi=110)), out, "--out")]
    _commit(None, "", staged)
    print(f"wrote {out}")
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
    uncertainty = settings.get("max_uncertainty")
    gated = isinstance(uncertainty, float) and uncertainty > 0
    if settings.get("release") == "time" and after is not None and gated:
        words += (f", released once its standard deviation is within {100 * uncertainty:g} %, "
                  f"no earlier than {after:g} s after the start")
        gated = False
    elif settings.get("release") == "time" and after is not None:
        words += f", released {after:g} s after the start"
    elif settings.get("release") == "consistent" and after is not None:
        words += f", released once consistent, no earlier than {after:g} s after the start"
        if "max_time" in settings:
            words += f" and at the latest {settings['max_time']:g} s after it"
    if gated:
        words += f", if its standard deviation is within {100 * uncertainty:g} %"
    refine = settings.get("refine_to")
    if isinstance(refine, float) and refine > 0:
        words += (f"; then refined once within {100 * refine:g} % (or "
                  f"{settings.get('max_time', math.nan):g} s after the start)")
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
        options["start"] = _quantity(args.start, "s", "--start")
    if args.release_after is not None:
        options["release_after"] = _quantity(args.release_after, "s", "--release-after")
        if options["release_after"] <= 0:
            raise FlexarmValueError(f"--release-after: expected a time > 0, got {args.release_after!r}")
    estimator, period = offline_estimator(arm, estimator=args.estimator, **options)
    settings = estimator_settings(estimator)
    start = settings.get("start")
    log = read_run_log(args.log, estimator.n, period=period)   # the angles it measures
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
        if outcome.refined_at is None:
            print(f"{'released at':16s} {outcome.released_at:g} s (after {outcome.samples} samples)")
        else:
            print(f"{'released at':16s} {outcome.released_at:g} s")
            print(f"{'refined at':16s} {outcome.refined_at:g} s (after {outcome.samples} samples)")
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
        "released_at_s": outcome.released_at, "refined_at_s": outcome.refined_at,
        "rejected_at_s": outcome.rejected_at,
        "rejected": outcome.rejected, "samples_used": outcome.samples,
        "trace": {"t_s": outcome.t.tolist(), "running_estimate_kg": outcome.running.tolist()},
    }
    staged: list[tuple[Path, Path, str]] = []
    if plot is not None:
        true_mass = log.metadata.get("tip_mass_kg")
        mass_range = settings.get("mass_range")
        if mass_range is not None:   # as the trace: tip masses of the logged arm
            offset = estimator.tip_offset
            mass_range = (max(mass_range[0] + offset, 0.0), mass_range[1] + offset)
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

    json_path = None if not args.json else check_destination(Path(args.json), "--json")
    plot = None if not args.plot else check_destination(Path(args.plot), "--plot")
    arm = load_arm(args.arm)
    controller = build_controller(arm, "adaptive")
    report = design_report(arm, controller)
    print(format_report(report))
    staged: list[tuple[Path, Path, str]] = []
    if plot is not None:
        from .analysis.design_report import spillover_figure

        fig = spillover_figure(arm, controller, report)
        staged.append((_stage(plot, "--plot", lambda tmp: fig.savefig(tmp, dpi=110)), plot,
                       "--plot"))
    _commit(json_path, json.dumps(_json_ready(report), indent=2) + "\n", staged)
    if not report["running_loop"]["stable"]:
        print("flexarm: error: the loop that runs is unstable on the nominal arm (slowest pole "
              f"Re = {report['running_loop']['slowest_real_part_per_s']:.3g} 1/s)", file=sys.stderr)
        return 1
    return 0


def _write_text(path: Path, text: str, field: str) -> None:
    """:func:`~flexarm.outputs.write_atomic`, an ``OSError`` naming ``field``."""
    try:
        write_atomic(path, text)
    except OSError as exc:
        raise write_error(field, path, exc) from None
    _written.append(path)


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
    out = None if args.out is None else check_destination(Path(args.out), "--out")
    arm = load_arm(args.arm)
    table = run_fault_set(arm, args.controller, seed=args.seed, progress=_progress)
    print(f"{arm.name} arm, {args.controller} controller, seed {args.seed}: "
          f"{int(table['stable'].sum())} of {len(table)} runs stable")
    print(_format_fault_table(table))
    if out is not None:
        _write_text(out, table.to_csv(index=False), "--out")
        print(f"wrote {args.out}")
    return 0


def _preset_description(name: str) -> str:
    """The first sentence of a preset's arm file's opening comment, up to a parenthesis
    (``The single-mass arm of section 6.1``); empty if there is none."""
    from importlib import resources

    from .model.presets import PRESETS

    try:
        text = (resources.files("flexarm.model.presets") / PRESETS[name]).read_text(encoding="utf-8")
    except (OSError, KeyError):
        return ""
    first = next((line for line in text.splitlines() if line.strip()), "")
    if not first.startswith("#"):
        return ""
    sentence = first.lstrip("# ").split(" (", 1)[0].split(". ", 1)[0].strip().rstrip(".,;")
    return sentence[:1].lower() + sentence[1:]


def _cmd_presets(args) -> int:
    from .model.presets import PRESETS, load_arm

    for name in PRESETS:
        arm = load_arm(name)
        phase = ("minimum phase (scheme 4.1)" if arm.is_minimum_phase()
                 else "non-minimum phase (scheme 4.2)")
        masses = f"{arm.n} mass" + ("" if arm.n == 1 else "es")
        description = _preset_description(name)
        print(f"{name:12s} {masses}, nominal tip mass {_grams(arm.tip_mass)}, {phase}"
              + (f": {description}" if description else ""))
    return 0


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value


#: ``reproduce --seeds``: at most this many seeds (each is a full set of runs)
MAX_SEEDS = 20


def _count_of_seeds(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of seeds from 1 to {MAX_SEEDS}, got {text!r}") from None
    if not 1 <= value <= MAX_SEEDS:
        raise argparse.ArgumentTypeError(f"expected a whole number of seeds from 1 to {MAX_SEEDS}, got {text!r}")
    return value


#: The commands defined in this module. ``flexarm sweep`` and ``flexarm compare`` are
#: defined with their modules (flexarm.analysis.sweep, .compare), whose imports (the batch
#: runner: multiprocessing, concurrent.futures, logging) cost ~50 ms: a command line whose
#: command is one of these gets a parser without those two (:func:`_parser`).
_OWN_COMMANDS = frozenset({"presets", "reproduce", "simulate", "plot", "estimate", "design",
                           "faults"})


def _parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``flexarm`` parser; without the sweep and compare commands when ``command`` (the
    command line's first word) is one of :data:`_OWN_COMMANDS` — so that ``flexarm
    design`` does not import the batch machinery — and with every command otherwise
    (``--help``, ``--version``, no command, an unknown one: the choices are all listed)."""
    parser = _Parser(prog="flexarm", description="Adaptive control of single-link flexible arms "
                     "(Feliu, Rattan & Brown, CMU-RI-TR-89-15).",
                     epilog="Quantities take their unit (133g, '0.2 lb', 0.5mrad, 1500ms): a bare "
                     "number is refused (except 0), and so are the ambiguous symbols gr (the grain, "
                     "not the gram), dr (dram) and ct (carat); write grain, dram, carat if meant. "
                     "Errors: one line, status 2; Ctrl-C: one line, status 130.")
    parser.add_argument("--version", action="version", version=f"flexarm {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    pre = sub.add_parser("presets", help="list the preset arms (masses, nominal tip mass, phase)")
    pre.set_defaults(func=_cmd_presets)
    rep = sub.add_parser("reproduce", help="reproduce the paper's experiments (figures, summary, report)")
    rep.add_argument("experiment", choices=REPRODUCIBLE,
                     help="which experiments: single-mass (section 6.1, Figs. 11-14), two-mass "
                          "(section 6.2, Figs. 15-20) or all; single-move: beyond the paper, "
                          "adapting in the middle of the two-mass move (no return) beside the "
                          "four phases and an oracle, 18-162 g")
    rep.add_argument("--out", default="results", help="output folder (default: results); "
                     "reproduce's own files there that this run does not rewrite are removed")
    rep.add_argument("--seed", type=_seed, default=0, help="sensor-noise seed (default 0)")
    rep.add_argument("--seeds", type=_count_of_seeds, default=1, metavar="N",
                     help="run the experiments for N seeds from --seed on and judge every claim "
                          "on all of them (default 1); the figures show the first")
    rep.set_defaults(func=_cmd_reproduce)
    sim = sub.add_parser("simulate", help="simulate one run and print its run record")
    sim.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    sim.add_argument("--payload", help="tip mass, payload included, with its unit (e.g. 142g, "
                     "0.2lb; a bare number is refused); default: the arm's nominal tip mass")
    sim.add_argument("--controller", choices=("nominal", "adaptive"), default="adaptive",
                     help="controller (default: adaptive)")
    sim.add_argument("--seed", type=_seed, default=0, help="sensor-noise seed (default 0)")
    sim.add_argument("--adaptation", choices=("four-phase", "single-move"), default="four-phase",
                     help="general scheme, adaptive: the paper's four phases (identify, "
                          "return, move, hold; default) or one move retuned and replanned "
                          "when the estimate is released (beyond the paper)")
    sim.add_argument("--noise", help="std. dev. of the mass-angle sensor noise, with its unit "
                     "(e.g. 0.1mrad; default 0.1 mrad; a warning above 50 mrad, at most 1 rad)")
    sim.add_argument("--duration", help="simulated time, with its unit (e.g. 2s); default: "
                     "motion + 1 s")
    sim.add_argument("--json", help="write the run record to this JSON file")
    sim.add_argument("--plot", help="write a figure of the run to this PNG file")
    sim.add_argument("--log", help="write the run's time series (what the controller read) to "
                     "this .csv or .parquet file")
    sim.add_argument("--timeseries", help="write every sampled signal of the run (true and "
                     "measured angles, currents, the controller's signals; units in the column "
                     "names) to this .csv or .parquet file")
    sim.set_defaults(func=_cmd_simulate)
    est = sub.add_parser("estimate", help="estimate the payload offline from a run log")
    est.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    est.add_argument("log", help="run log (.csv or .parquet), e.g. from simulate --log")
    est.add_argument("--estimator", choices=ESTIMATOR_METHODS,
                     help="estimator of 5.1 (default: the adaptive controller's for the arm)")
    est.add_argument("--start", help="time the motion starts, with its unit (e.g. 0.1s); default: the "
                     "controller's (0.1 s)")
    est.add_argument("--release-after", help="earliest release after the start (e.g. 150ms); "
                     "default: the controller's (0.05 s on the minimum-phase scheme, 0.15 s on "
                     "the general one)")
    est.add_argument("--json", help="write the estimate and its trace to this JSON file")
    est.add_argument("--plot", help="write a figure of the running estimate to this PNG file")
    est.set_defaults(func=_cmd_estimate)
    plo = sub.add_parser("plot", help="draw a saved run (a log from simulate --log or a real arm)")
    plo.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    plo.add_argument("log", help="run log (.csv or .parquet)")
    plo.add_argument("--out", required=True, help="the figure to write (.png, .pdf or .svg)")
    plo.set_defaults(func=_cmd_plot)
    des = sub.add_parser("design", help="design the controller for an arm and report it")
    des.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    des.add_argument("--json", help="write the design report to this JSON file")
    des.add_argument("--plot", help="draw the full arm's and the design model's frequency "
                                    "responses and closed-loop poles (.png, .pdf or .svg)")
    des.set_defaults(func=_cmd_design)
    flt = sub.add_parser("faults", help="run the standard fault set on an arm and tabulate it")
    flt.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    flt.add_argument("--controller", choices=("nominal", "adaptive"), default="adaptive",
                     help="controller (default: adaptive)")
    flt.add_argument("--seed", type=_seed, default=0, help="sensor-noise seed (default 0)")
    flt.add_argument("--out", help="write the whole table to this .csv file")
    flt.set_defaults(func=_cmd_faults)
    if command not in _OWN_COMMANDS:
        from .analysis.sweep import add_sweep_command
        add_sweep_command(sub)
        from .analysis.compare import add_compare_command
        add_compare_command(sub)
        from .hardware.cli import add_hardware_commands
        add_hardware_commands(sub)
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
    _written.clear()
    args = None
    sweep_out = None
    try:
        argv = list(sys.argv[1:] if argv is None else argv)
        args = _parser(argv[0] if argv else None).parse_args(argv)
        args.argv = argv
        if args.command == "sweep" and getattr(args, "out", None):
            sweep_out = (Path(args.out), _signature(Path(args.out)))
        return args.func(args)
    except SystemExit as exc:  # --version, --help
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except _UsageError as exc:
        print(f"flexarm: error: {exc}", file=sys.stderr)
        return 2
    except FlexarmError as exc:
        print(f"flexarm: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (`flexarm … | head`): stop quietly
        try:  # point stdout at nothing, so that the interpreter's final flush cannot fail
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 141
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
        line = _interrupted(args, sweep_out)
        if line:
            print(line, file=sys.stderr, flush=True)
        return 130


def _signature(path: Path):
    """What identifies the file at ``path`` now (None if there is none)."""
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


def _interrupted(args, sweep_out) -> str | None:
    """The one line for Ctrl-C: which files were written before it (None when
    ``flexarm sweep`` already said it wrote its partial table)."""
    written = [p for p in _written if p.exists()]
    if sweep_out is not None:
        path, before = sweep_out
        if _signature(path) not in (None, before):  # the sweep wrote its finished runs
            if not getattr(args, "no_progress", False):
                return None  # it said so itself, in one line
            written.append(path)
    if not written:
        return "flexarm: interrupted; nothing written"
    return f"flexarm: interrupted; wrote only {', '.join(str(p) for p in written)}"


if __name__ == "__main__":
    sys.exit(main())
