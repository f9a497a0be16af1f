"""``flexarm run`` and ``flexarm virtual-arm`` (registered in :func:`flexarm.cli._parser` by
:func:`add_run_command` and :func:`add_virtual_arm_command`).

    flexarm virtual-arm ARM [--payload Q] [--noise Q] [--seed N] [--fault SPEC]...
                        [--port N | --pty] [--host ADDR] [--period Q] [--duration Q]
                        [--log FILE] [--json FILE] [--sessions N] [--no-realtime] [--cpu N]
    flexarm run ARM --arm udp://HOST:PORT|serial:///dev/ttyX[?baud=N]
                    [--controller KIND] [--band "lo,hi"] [--payload-range LOW:HIGH]
                    [--duration Q] [--log FILE] [--json FILE] [--no-realtime] [--cpu N]

Exit status of ``run``: 0 when it ran to its end, 3 when the arm fell silent (or never
sent a sample), 130 on Ctrl-C (SIGINT; 143 on SIGTERM), 1 when the run failed, 2 for a
bad argument — and in every case the amplifier was last commanded 0 A and the log holds
every sample stepped. docs/hardware.md describes both commands, the datagrams and frames.
"""

from __future__ import annotations

import dataclasses
import gc
import json
import math
import signal
import sys
import time
from pathlib import Path

from ..cli.common import add_band_option, excitation_option, quantity
from ..cli.staging import check_outputs, write_text
from ..errors import FlexarmValueError
from ..names import CONTROLLER_KINDS, EXCITATION_KIND

#: What ``flexarm run --controller`` accepts: the controllers, and the identification
#: experiment (docs/identification.md: its log goes to ``flexarm identify``).
RUN_CONTROLLERS = (*CONTROLLER_KINDS, EXCITATION_KIND)

__all__ = ["add_run_command", "add_virtual_arm_command", "cmd_run", "cmd_virtual_arm", "open_adapter", "EXIT_SILENT"]

#: Exit status of ``flexarm run`` when the arm fell silent.
EXIT_SILENT = 3
#: Longest run or session [s] (the run keeps its log in memory: ~100 bytes a sample).
MAX_DURATION = 3600.0
#: Events that repeat every sample in an outage: printed at most once per second.
_REPEATING = ("bad-sample", "missed-sample")


def add_virtual_arm_command(sub):
    """Add ``flexarm virtual-arm`` to the ``flexarm`` subparsers ``sub`` (every value read
    as text and checked by the command); returns its parser."""
    arm = sub.add_parser(
        "virtual-arm", help="serve the simulator's arm in real time over UDP (or a "
                            "pseudo-terminal), standing in for the hardware")
    arm.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    arm.add_argument("--payload", help="tip mass, payload included, with its unit (e.g. 133g); "
                     "default: the arm's nominal tip mass")
    arm.add_argument("--noise", help="std. dev. of the mass-angle sensor noise (e.g. 1mrad; "
                     "default 0.1 mrad)")
    arm.add_argument("--seed", default="0", help="sensor-noise seed (default 0); each session "
                     "starts from it")
    arm.add_argument("--fault", action="append", default=[], metavar="SPEC",
                     help="a fault of the simulator, NAME:FIELD=VALUE,... (e.g. "
                          "sensor-dropout:channel=tip,start=0.5s,duration=30ms); repeatable")
    arm.add_argument("--port", default="0", help="UDP port (default 0: a free one, printed)")
    arm.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    arm.add_argument("--pty", action="store_true", help="speak the serial frames on a new "
                     "pseudo-terminal instead of UDP (its device is printed)")
    arm.add_argument("--period", default="3ms", help="sample period (default 3 ms)")
    arm.add_argument("--duration", default=f"{MAX_DURATION:g}s",
                     help=f"longest session (default {MAX_DURATION:g} s)")
    arm.add_argument("--sessions", default=None, help="exit after this many sessions "
                     "(default: serve until Ctrl-C)")
    arm.add_argument("--log", help="write each session's samples (sent, applied current, true "
                     "angles) to this .csv or .parquet file (the last session's)")
    arm.add_argument("--json", help="write the sessions' counters to this JSON file")
    _realtime_options(arm)
    arm.set_defaults(func=cmd_virtual_arm)
    return arm


def add_run_command(sub):
    """Add ``flexarm run`` to the ``flexarm`` subparsers ``sub`` (every value read as text
    and checked by the command); returns its parser."""
    run = sub.add_parser("run", help="run a controller on an arm in real time "
                                            "(the virtual arm or hardware)")
    run.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    run.add_argument("--arm", dest="url", required=True,
                     help="the arm's I/O: udp://HOST:PORT[?bind=ADDR] or "
                          "serial:///dev/ttyX[?baud=N]")
    run.add_argument("--controller", default="adaptive",
                     help=f"{', '.join(RUN_CONTROLLERS)} (default adaptive; excite: the "
                          "identification experiment, docs/identification.md)")
    add_band_option(run)
    run.add_argument("--payload-range", help="physical range of the tip mass, LOW:HIGH with "
                     "units (e.g. 20g:200g): an estimate outside it is rejected")
    run.add_argument("--duration", help="run length (e.g. 2s); default: the controller's horizon")
    run.add_argument("--silent-after", help="stop the run (exit 3) when no sample has come for "
                     "this long (e.g. 20ms); default 2.5 periods, and at least 1.5 periods")
    run.add_argument("--log", help="write the run log to this .csv or .parquet file")
    run.add_argument("--json", help="write the run record (timing included) to this JSON file")
    _realtime_options(run)
    run.set_defaults(func=cmd_run)
    return run


def _realtime_options(parser) -> None:
    parser.add_argument("--no-realtime", action="store_true",
                        help="do not ask for real-time priority nor pin a core")
    parser.add_argument("--cpu", default=None, help="the core to pin to (default: the last one "
                        "for run, the first for virtual-arm)")


# ---------------------------------------------------------------------------------------
# parsing
# ---------------------------------------------------------------------------------------
def _whole(text, field: str, *, low: int = 0) -> int:
    try:
        value = int(text)
    except (TypeError, ValueError):
        raise FlexarmValueError(f"{field}: expected a whole number >= {low}, got {text!r}") from None
    if value < low:
        raise FlexarmValueError(f"{field}: expected a whole number >= {low}, got {text!r}")
    return value


def _duration(text: str | None, field: str = "--duration") -> float | None:
    if text is None:
        return None
    value = quantity(text, "s", field)
    if not 0 < value <= MAX_DURATION:
        raise FlexarmValueError(f"{field}: expected a time > 0 s and at most {MAX_DURATION:g} s, "
                                f"got {text!r}")
    return value


def _destinations(args) -> tuple[Path | None, Path | None]:
    """``(log, json)``, checked before any work (:func:`flexarm.cli.staging.check_outputs`),
    and the log's writer loaded: a Parquet log without pyarrow is refused in one line, and
    nothing is imported once the arm runs."""
    from ..analysis.run_log import load_log_writer

    json_path, _, log = check_outputs(args, log=True)
    if log is not None:
        load_log_writer(log, "--log")
    return log, json_path


def _payload_range(text: str | None):
    if text is None:
        return None
    low, colon, high = text.partition(":")
    if not colon:
        raise FlexarmValueError(f"--payload-range: expected LOW:HIGH with units (e.g. 20g:200g), "
                                f"got {text!r}")
    low = quantity(low.strip(), "kg", "--payload-range")
    high = quantity(high.strip(), "kg", "--payload-range")
    if not 0 < low < high:
        raise FlexarmValueError(f"--payload-range: expected 0 < LOW < HIGH, got {text!r}")
    return (low, high)


def _runner_settings(silent_after: float | None, period: float):
    """The runner's settings for ``--silent-after`` (the default ones without it)."""
    from .runner import RunnerSettings

    settings = RunnerSettings()
    if silent_after is None:
        return settings
    periods = silent_after / period - settings.late_fraction
    if periods < 1.0:
        raise FlexarmValueError(f"--silent-after: expected at least "
                                f"{(1.0 + settings.late_fraction) * period * 1e3:g} ms "
                                f"(1.5 periods of {period * 1e3:g} ms), got {silent_after * 1e3:g} ms")
    return dataclasses.replace(settings, silence_periods=periods)


def _cpu(text):
    return None if text is None else _whole(text, "--cpu")


def open_adapter(url: str, n: int, *, period: float):
    """The adapter for ``--arm URL`` (not yet open): :class:`~flexarm.hardware.udp.UdpArm`
    for ``udp://``, :class:`~flexarm.hardware.serial.SerialArm` for ``serial://``."""
    if url.startswith("udp://"):
        from .udp import UdpArm

        return UdpArm.from_url(url, n)
    if url.startswith("serial://"):
        from .serial import SerialArm

        return SerialArm.from_url(url, n, period=period)
    raise FlexarmValueError(f"--arm: expected udp://HOST:PORT or serial:///dev/ttyX[?baud=N], "
                            f"got {url!r}")


def _finite(value):
    return value if isinstance(value, float) and math.isfinite(value) else None


def _write_json(path: Path, record: dict) -> None:
    write_text(path, json.dumps(record, indent=2, allow_nan=False) + "\n", "--json")


class _Stop:
    """SIGINT / SIGTERM set a flag the loops poll (the handlers are restored after)."""

    def __init__(self) -> None:
        self.signal = None
        self._previous = {}

    def __enter__(self):
        for number in (signal.SIGINT, signal.SIGTERM):
            self._previous[number] = signal.signal(number, self._handle)
        return self

    def _handle(self, number, frame) -> None:
        self.signal = number

    def __call__(self) -> bool:
        return self.signal is not None

    def __exit__(self, *exc) -> None:
        for number, handler in self._previous.items():
            signal.signal(number, handler)

    @property
    def status(self) -> int:
        return 128 + int(self.signal)


def _say(text: str) -> None:
    print(text, flush=True)


# ---------------------------------------------------------------------------------------
# flexarm virtual-arm
# ---------------------------------------------------------------------------------------
def cmd_virtual_arm(args) -> int:
    """``flexarm virtual-arm``: see the module docstring and docs/hardware.md."""
    from ..model.presets import load_arm
    from ..sim.sensors import Sensors
    from .arm_server import ArmServer
    from .fault_spec import parse_fault
    from .timing import normal, realtime
    from .virtual_arm import VirtualArm

    log, json_path = _destinations(args)
    nominal = load_arm(args.arm)
    payload = nominal.tip_mass if args.payload is None else quantity(args.payload, "kg", "--payload")
    if payload <= 0:
        raise FlexarmValueError(f"--payload: expected a mass > 0, got {args.payload!r}")
    sensors = Sensors()
    if args.noise is not None:
        noise = quantity(args.noise, "rad", "--noise")
        if noise < 0:
            raise FlexarmValueError(f"--noise: expected an angle >= 0, got {args.noise!r}")
        sensors = Sensors(motor_resolution=sensors.motor_resolution, mass_noise=noise)
    seed = _whole(args.seed, "--seed")
    period = quantity(args.period, "s", "--period")
    if not 1e-4 <= period <= 1.0:
        raise FlexarmValueError(f"--period: expected 0.1 ms to 1 s, got {args.period!r}")
    duration = _duration(args.duration)
    sessions = None if args.sessions is None else _whole(args.sessions, "--sessions", low=1)
    port = _whole(args.port, "--port")
    if port > 65535:
        raise FlexarmValueError(f"--port: expected 0 to 65535, got {args.port!r}")
    faults = [parse_fault(text) for text in args.fault]
    arm = nominal.with_tip_mass(payload)
    steps = int(round(duration / period))

    def make_arm():
        return VirtualArm(arm, period=period, sensors=sensors, faults=faults, seed=seed,
                          steps=steps)

    probe = make_arm()   # the faults and the plant checked, the kernels loaded, before listening
    probe.sample()
    probe.advance(0.0)
    if args.pty:
        from .serial import PtyEndpoint

        endpoint = PtyEndpoint(n=arm.n)
    else:
        from .udp import UdpEndpoint

        endpoint = UdpEndpoint(args.host, port, n=arm.n)
    server = ArmServer(endpoint, make_arm, period=period, limit=arm.motor.current_limit)
    records = []
    _say(f"listening on {endpoint.url}")
    _say(f"virtual arm {arm.name}: tip mass {payload * 1e3:.4g} g, mass-angle noise "
         f"{sensors.mass_noise * 1e3:g} mrad, seed {seed}, period {period * 1e3:g} ms"
         + "".join(f"; {fault.label}" for fault in faults))

    def started(session):
        _say(f"session {session.client} started")

    def ended(session):
        _say(session.summary())
        records.append(session.as_dict())
        if log is not None:
            from ..analysis.run_log import write_log_table

            write_log_table(session.columns(endpoint.n, arm.n), log)
        if json_path is not None:
            _write_json(json_path, {"arm": arm.name, "tip_mass_kg": payload,
                                    "mass_noise_rad": sensors.mass_noise, "seed": seed,
                                    "period_s": period, "faults": [f.label for f in faults],
                                    "url": endpoint.url, "sessions": records,
                                    "idle_link": server.idle.as_dict()})

    with _Stop() as stop:
        scheduling = realtime(enabled=not args.no_realtime, cpu=_cpu(args.cpu), prefer="first")
        _say(f"real time: {scheduling.description}")
        try:
            server.serve(stop, on_start=started, on_end=ended, sessions=sessions)
        finally:
            normal(scheduling)
            endpoint.close()
    _ending()
    if stop():
        _say("virtual arm stopped")
        return stop.status
    return 0


# ---------------------------------------------------------------------------------------
# flexarm run
# ---------------------------------------------------------------------------------------
class _EventPrinter:
    """Prints controller events as they happen; a repeating kind at most once a second,
    with the count of those not printed."""

    def __init__(self) -> None:
        self._quiet_until: dict[str, float] = {}
        self._held: dict[str, int] = {}
        self.events: list = []

    def __call__(self, t: float, kind: str, detail: str) -> None:
        if kind not in _REPEATING:
            self.events.append([t, kind, detail])
            _say(f"event  t = {t:.3f} s  {kind}: {detail}")
            return
        now = time.perf_counter()
        if now < self._quiet_until.get(kind, -math.inf):
            self._held[kind] = self._held.get(kind, 0) + 1
            return
        held = self._held.pop(kind, 0)
        more = f" (and {held} more in the last second)" if held else ""
        _say(f"event  t = {t:.3f} s  {kind}: {detail}{more}")
        self._quiet_until[kind] = now + 1.0

    def flush(self) -> None:
        for kind, held in self._held.items():
            _say(f"event  {held} more {kind} event(s) not printed")
        self._held.clear()


def cmd_run(args) -> int:
    """``flexarm run``: see the module docstring and docs/hardware.md."""
    from ..control.design import build_controller
    from ..control.guard import SafetySettings
    from ..model.presets import load_arm
    from .runner import run, warm_up
    from .timing import normal, realtime

    log, json_path = _destinations(args)
    if args.controller not in RUN_CONTROLLERS:
        raise FlexarmValueError(f"--controller: expected one of {', '.join(RUN_CONTROLLERS)}, "
                                f"got {args.controller!r}")
    duration = _duration(args.duration)
    mass_range = _payload_range(args.payload_range)
    cpu = _cpu(args.cpu)
    silent_after = _duration(args.silent_after, "--silent-after")
    arm = load_arm(args.arm)
    options = {} if mass_range is None else {"safety": SafetySettings(mass_range=mass_range)}
    controller = (excitation_option(arm, args.controller, args.band)
                  or build_controller(arm, args.controller, **options))
    adapter = open_adapter(args.url, arm.n, period=controller.period)
    measured = arm.n if getattr(controller, "reduction", None) is None \
        else controller.reduction.indices.size
    warm_up(controller, measured)
    planned = controller.horizon if duration is None else duration
    settings = _runner_settings(silent_after, controller.period)
    printer = _EventPrinter()
    with _Stop() as stop:
        scheduling = realtime(enabled=not args.no_realtime, cpu=cpu, prefer="last")
        _say(f"real time: {scheduling.description}")
        _say(f"run {arm.name}, {args.controller} controller, every {controller.period * 1e3:g} ms "
             f"for {planned:g} s, on {adapter.url}")
        try:
            result = run(controller, adapter, duration=duration, stop=stop, on_event=printer,
                         settings=settings,
                         on_open=lambda a: _say(f"connected to {a.url} from {a.local_url}"))
        finally:
            normal(scheduling)
        status = _report(args, arm, controller, adapter, result, printer, stop, scheduling,
                         log, json_path, planned, measured, mass_range)
    _ending()
    return status


def _ending() -> None:
    """The command is done and its process about to end: spare the interpreter's final
    collection of every object (1 s on a loaded machine, which would delay the exit that
    tells a supervisor the run has stopped)."""
    gc.freeze()


def _report(args, arm, controller, adapter, result, printer, stop, scheduling, log, json_path,
            planned, measured, mass_range) -> int:
    """Write the log and the record of a run, print its summary; the exit status."""
    from ..analysis.run_log import FORMAT_VERSION, write_log_table
    from .runner import ARM_SILENT, COMPLETED, INTERRUPTED, NO_SAMPLE

    printer.flush()
    estimate = getattr(controller, "payload_estimate", None)
    std = getattr(controller, "payload_estimate_std", None)
    status = {COMPLETED: 0, ARM_SILENT: EXIT_SILENT, NO_SAMPLE: EXIT_SILENT,
              INTERRUPTED: stop.status if stop() else 130}.get(result.status, 1)
    written = []
    if log is not None and result.samples:
        metadata = {"format": "flexarm run log", "version": FORMAT_VERSION, "arm": arm.name,
                    "period_s": result.period, "masses": measured, "seed": None,
                    "tip_mass_kg": None, "payload_estimate_kg": _finite(estimate),
                    "recorded_by": "flexarm run", "arm_url": adapter.url,
                    "controller": args.controller}
        write_log_table(result.columns, log, metadata=metadata)
        written.append(str(log))
    timing = result.timing()
    record = {"command": "run", "arm": arm.name, "arm_url": adapter.url,
              "controller": args.controller,
              "payload_range_kg": None if mass_range is None else list(mass_range),
              "status": result.status, "exit_status": status, "message": result.message,
              "period_s": result.period, "duration_s": planned, **timing,
              "link": result.link, "real_time": scheduling.description,
              "payload_estimate_kg": _finite(estimate), "payload_estimate_std_kg": _finite(std),
              "bad_samples": int(getattr(controller, "bad_samples", 0)),
              "events": printer.events,
              "last_sample": None if result.last_sample is None else {
                  "sequence": result.last_sample.sequence, "arm_time_s": result.last_sample.time},
              "log": None if log is None else str(log)}
    if json_path is not None:
        _write_json(json_path, record)
        written.append(str(json_path))
    jitter, compute = timing["jitter_s"], timing["compute_s"]

    def ms(value):
        return "-" if value is None else f"{value * 1e3:.3g} ms"

    _say(f"samples {result.samples} of {result.planned_samples}: late {result.late}, missed "
         f"{result.missed}, late datagrams {result.late_datagrams}; jitter p50 "
         f"{ms(jitter['p50'])}, p99 {ms(jitter['p99'])}, max {ms(jitter['max'])}; compute p99 "
         f"{ms(compute['p99'])}, max {ms(compute['max'])}")
    dropped = result.link["dropped"]
    _say(f"link: {result.link['received']} samples received, {result.link['sent']} frames sent, "
         f"dropped {result.link['dropped_total']} ("
         + ", ".join(f"{k} {v}" for k, v in dropped.items()) + ")")
    if estimate is not None:
        _say(f"payload estimate {estimate * 1e3:.4f} g ({estimate!r} kg)")
    if written:
        _say(f"wrote {', '.join(written)}")
    if result.status in (ARM_SILENT, NO_SAMPLE):
        print(f"flexarm: error: {result.message}", file=sys.stderr, flush=True)
    elif result.status == INTERRUPTED:
        print("flexarm: interrupted; command set to 0 A"
              + (f", wrote {', '.join(written)}" if written else ", nothing written"),
              file=sys.stderr, flush=True)
    elif result.status != COMPLETED:
        print(f"flexarm: error: {result.message}", file=sys.stderr, flush=True)
    return status
