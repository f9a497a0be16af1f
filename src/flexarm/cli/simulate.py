"""``flexarm simulate``: one run, its record printed, its figure, log and time series written."""

from __future__ import annotations

import json
from pathlib import Path

from ..conventions import FINAL_WINDOW
from ..errors import FlexarmValueError
from ..names import ADAPTATIONS, EXCITATION_KIND, PAPER_CONTROLLER_KINDS
from ..outputs import check_destination
from .common import add_band_option, excitation_option, grams, human, json_ready, quantity, seed_number, warn
from .animate import add_animate_options
from .staging import LOG_FORMATS, check_outputs, commit, save_figure, stage

__all__ = ["add_simulate_command", "cmd_simulate", "MAX_DURATION", "NOISE_WARNING", "MAX_NOISE",
           "PAYLOAD_RATIO"]


MAX_DURATION = 600.0  # s of simulated time per run
NOISE_WARNING = 0.05  # rad: a sensor noise above this runs with a warning
MAX_NOISE = 1.0  # rad: a sensor noise above this is refused
PAYLOAD_RATIO = 20.0  # a payload outside [nominal / 20, nominal * 20] runs with a warning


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


def _controller(args, arm, build_controller):
    """The controller asked; ``--band`` is the excitation's (docs/identification.md)."""
    excitation = excitation_option(arm, args.controller, args.band)
    if excitation is not None:
        return excitation
    return build_controller(arm, args.controller, **_adaptation(args, arm))


def _animation_out(args, *others):
    """``(path, {"fps", "speed"})`` of ``--animate``, checked before the run (suffix,
    ffmpeg for MP4, folder, ``--fps``, ``--speed``, not another output's path), or
    ``None``."""
    from .animate import animate_options

    if not args.animate:
        if args.fps is not None or args.speed is not None:
            raise FlexarmValueError("--fps, --speed: options of the animation; expected them "
                                    "with --animate FILE")
        return None
    from ..report.animate import check_animation_out

    path = check_destination(check_animation_out(args.animate, "--animate"), "--animate")
    for other, name in others:
        if other is not None and path.resolve() == other.resolve():
            raise FlexarmValueError(f"--animate: {args.animate!r} is also the {name} file; "
                                    "expected different paths")
    return path, animate_options(args)


def cmd_simulate(args) -> int:
    from ..analysis.metrics import run_record
    from ..control.design import build_controller
    from ..model.presets import load_arm
    from ..report.figures import tip_response_figure
    from ..sim.sensors import Sensors
    from ..sim.simulate import simulate

    json_path, plot, log_path = check_outputs(args, log=True)
    series = Path(args.timeseries) if args.timeseries else None
    if series is not None:
        if series.suffix.lower() not in LOG_FORMATS:
            raise FlexarmValueError(f"--timeseries: {args.timeseries!r} has no supported suffix; "
                                    f"expected one of {', '.join(LOG_FORMATS)}")
        check_destination(series, "--timeseries")
        for other, name in ((json_path, "--json"), (plot, "--plot"), (log_path, "--log")):
            if other is not None and series.resolve() == other.resolve():
                raise FlexarmValueError(f"--timeseries: {args.timeseries!r} is also the {name} "
                                        "file; expected different paths")
    animation = _animation_out(args, (json_path, "--json"), (plot, "--plot"),
                               (log_path, "--log"), (series, "--timeseries"))
    nominal = load_arm(args.arm)
    payload = nominal.tip_mass if args.payload is None else quantity(args.payload, "kg", "--payload")
    if payload <= 0:
        raise FlexarmValueError(f"--payload: expected a mass > 0, got {args.payload!r}")
    cautions = []  # printed once the run succeeded: an error stays one line
    low, high = nominal.tip_mass / PAYLOAD_RATIO, nominal.tip_mass * PAYLOAD_RATIO
    if not low <= payload <= high:
        ratio = payload / nominal.tip_mass
        times = f"{ratio:.3g} times" if ratio >= 1 else f"1/{1 / ratio:.3g} of"
        cautions.append(
            f"--payload: {grams(payload)} is {times} the {nominal.name} arm's nominal tip mass "
            f"({grams(nominal.tip_mass)}), outside {grams(low)} to {grams(high)} (1/20 to 20 "
            "times it, the adaptive estimator's range: an estimate outside it is rejected); "
            "check the unit")
    sensors = Sensors()
    if args.noise is not None:
        noise = quantity(args.noise, "rad", "--noise")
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
    controller = _controller(args, nominal, build_controller)
    duration = None
    if args.duration is not None:
        duration = quantity(args.duration, "s", "--duration")
        shortest = controller.minimum_duration
        if duration > MAX_DURATION:
            raise FlexarmValueError(f"--duration: expected at most {MAX_DURATION:g} s, got {args.duration!r}")
        if duration < shortest:
            raise FlexarmValueError(f"--duration: expected at least {shortest:.2f} s for this "
                               f"arm and controller (the motion and {FINAL_WINDOW:g} s after it), got {args.duration!r}")
    result = simulate(nominal.with_tip_mass(payload), controller, seed=args.seed,
                      sensors=sensors, duration=duration)
    if args.controller == EXCITATION_KIND:   # no tip reference: its own record and figure
        from ..identify.report import excitation_record
        from ..identify.figures import excitation_figure
        record = excitation_record(result)
    else:
        record = run_record(result, experiment="simulate", figure=None, controller=args.controller)
    for caution in cautions:
        warn(caution)
    width = max(22, *(len(key) + 1 for key in record))
    for key, value in record.items():
        print(f"{key:{width}s} {human(value)}")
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
            fig = (excitation_figure(result) if args.controller == EXCITATION_KIND
                   else tip_response_figure([(args.controller, result)]))  # says "tip mass"
            staged.append((stage(plot, "--plot", lambda tmp: save_figure(fig, tmp)), plot, "--plot"))
        if log_path is not None:
            from ..analysis.run_log import write_run_log

            staged.append((stage(log_path, "--log", lambda tmp: write_run_log(result, tmp)),
                           log_path, "--log"))
        if series is not None:
            frame = result.to_dataframe()

            def write_series(tmp):
                if series.suffix.lower() == ".csv":
                    frame.to_csv(tmp, index=False, float_format="%.17g")
                else:
                    frame.to_parquet(tmp, index=False)

            staged.append((stage(series, "--timeseries", write_series), series, "--timeseries"))
        if animation is not None:
            from ..report.animate import ArmMotion
            from .animate import write_staged

            path, options = animation
            staged.append(write_staged(ArmMotion.from_result(result), path, "--animate", options))
    except BaseException:
        for tmp, _, _ in staged:
            tmp.unlink(missing_ok=True)
        raise
    commit(json_path, json.dumps(json_ready(record), indent=2) + "\n", staged)
    if not record.get("completed", True):     # every output written; the record says so
        warn(f"the maneuver did not finish: {record['incomplete_reason']} (record: "
             "completed = false, stable = false)")
    return 0


def add_simulate_command(sub):
    """Add ``flexarm simulate`` to the ``flexarm`` subparsers ``sub``; returns its parser."""
    sim = sub.add_parser("simulate", help="simulate one run and print its run record")
    sim.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    sim.add_argument("--payload", help="tip mass, payload included, with its unit (e.g. 142g, "
                     "0.2lb; a bare number is refused); default: the arm's nominal tip mass")
    sim.add_argument("--controller", choices=(*PAPER_CONTROLLER_KINDS, EXCITATION_KIND),
                     default="adaptive", help="controller (default: adaptive); excite: the "
                     "identification experiment (docs/identification.md)")
    add_band_option(sim)
    sim.add_argument("--seed", type=seed_number, default=0, help="sensor-noise seed (default 0)")
    sim.add_argument("--adaptation", choices=ADAPTATIONS, default="four-phase",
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
    sim.add_argument("--animate", help="write an animation of the arm seen from above (beam, "
                     "tip reference, payload, current) to this .gif or .mp4 file (MP4: needs "
                     "ffmpeg)")
    add_animate_options(sim, out="--animate")
    sim.set_defaults(func=cmd_simulate)
    return sim
