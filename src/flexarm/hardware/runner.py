"""The runner: a controller's ``step()`` at its period on an arm, on absolute deadlines.

:func:`run` is the loop around ``controller.step(t, θm, Θ)`` that a real arm needs —
nothing of the control law lives here. At sample ``k`` (``t_k = k·T``, the instant the
controller is given, as in the simulator):

- **a device that streams** (``adapter.clock == "device"``: the virtual arm, a
  microcontroller): the deadline ``D_k = D_0 + k·T`` is when sample ``k`` is due, ``D_0``
  the arrival of the first one; the runner sleeps to just before ``D_k``, then waits for
  the sample whose sequence is the first's plus ``k`` — spinning a little, then blocked in
  ``select`` — until it comes or ``D_k + T/2``. It steps the controller and writes the
  command at once: the device applies it from its next sample, ``t_{k+1}``. The
  deadlines follow the device's clock (each observed arrival moves ``D_0`` by 1/32 of its
  offset), so a device whose crystal drifts from the PC's stays in phase.
- **a board the runner samples** (``"host"``, a DAQ card): at ``D_k`` the runner writes
  the current computed at ``k − 1`` and reads sample ``k``, so that the current computed
  at ``t_k`` acts from ``t_{k+1}`` here too.

A sample that does not come (lost, or later than ``D_k + T/2``) is **missed**: the
controller is stepped with NaN angles, which its guard holds like any bad sample (and
after ``max_bad_samples`` in a row, falls back); the sample, if it comes later, is
dropped and counted (``late_datagrams``). A reordered sample shows as one missed and one
dropped (``sequence``). Samples that queued while the runner was busy (a retuning
``service()`` of the general scheme takes tens of milliseconds) are processed in order as
soon as it is free, each counted **late** if it started more than ``T/2`` after its
deadline; meanwhile the amplifier's watchdog holds 0 A.

The run ends at ``steps`` (the controller's horizon or ``duration``), when ``stop()``
says so (Ctrl-C), when the arm is **silent** for two periods (two samples in a row not in
by ``T/2`` after their deadlines: 2.5 ``T`` after the last one heard; a sample delayed by a
period, as a reordering does, is not silence), or on any error; in every
case the adapter is closed, which commands 0 A. :class:`RunResult` holds the run log
(the columns of docs/run-logs.md plus ``wall_time_s``, ``latency_s``, ``arm_time_s``) and
the timing: per sample, ``jitter`` = start − deadline (start: when the runner had the
sample in hand), ``compute`` = the time of ``step()``, ``latency`` = start to command
written.
"""

from __future__ import annotations

import math
import select
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import SimulationError, describe
from ..sim.simulate import run_length
from .protocol import ArmAdapter, Sample
from .timing import DEFAULT_SPIN, sleep_to, sleep_until, timing_summary

__all__ = ["run", "RunResult", "RunnerSettings", "warm_up", "COMPLETED", "ARM_SILENT",
           "INTERRUPTED", "NO_SAMPLE", "ERROR"]

COMPLETED, ARM_SILENT, INTERRUPTED, NO_SAMPLE, ERROR = (
    "completed", "arm-silent", "interrupted", "no-sample", "error")


@dataclass(frozen=True)
class RunnerSettings:
    """How the runner keeps time (all times in s).

    Attributes
    ----------
    spin
        Spun before each deadline (and, for a device, waited for its sample by polling
        before blocking in ``select``).
    start_timeout
        The first sample must come within this of the hello (sent again every 0.1 s).
    silence_periods
        The arm silent this many periods (this many samples in a row missed, each
        ``late_fraction`` × ``T`` after its deadline): the run stops.
    late_fraction
        A sample is late if it starts more than this × ``T`` after its deadline, and a
        device's sample not in by then is missed.
    tracking
        Fraction of each observed arrival's offset by which the deadlines move.
    """

    spin: float = DEFAULT_SPIN
    start_timeout: float = 2.0
    silence_periods: float = 2.0
    late_fraction: float = 0.5
    tracking: float = 1.0 / 32.0


@dataclass(frozen=True, eq=False)
class RunResult:
    """What :func:`run` did.

    Attributes
    ----------
    status
        :data:`COMPLETED`, :data:`ARM_SILENT`, :data:`INTERRUPTED`, :data:`NO_SAMPLE`
        (the arm never sent a sample) or :data:`ERROR` (an exception, named in
        ``message``: the log up to it is kept).
    message
        One line saying how the run ended, naming the arm (and, when it fell silent, the
        last sample).
    columns
        The run log, one row per sample stepped (docs/run-logs.md).
    samples, late, missed, late_datagrams
        Samples stepped; of them started late, stepped as missed; samples that came after
        they were stepped as missed (dropped).
    jitter, compute, latency
        Per sample [s] (jitter signed: start − deadline).
    last_sample
        The last sample received, or None.
    link
        The adapter's counters (:meth:`~flexarm.hardware.protocol.LinkCounters.as_dict`).
    wall_duration
        From the first deadline to the end [s].
    """

    status: str
    message: str
    columns: dict
    samples: int
    late: int
    missed: int
    late_datagrams: int
    jitter: np.ndarray
    compute: np.ndarray
    latency: np.ndarray
    last_sample: Sample | None
    link: dict
    period: float
    planned_samples: int
    wall_duration: float

    def timing(self) -> dict:
        """The timing part of a run record: counts and ``{p50, p99, max}`` summaries [s]
        (the jitter's of its magnitude)."""
        return {"samples": self.samples, "planned_samples": self.planned_samples,
                "late_samples": self.late, "missed_samples": self.missed,
                "late_datagrams": self.late_datagrams,
                "jitter_s": timing_summary(np.abs(self.jitter)),
                "compute_s": timing_summary(self.compute),
                "latency_s": timing_summary(self.latency),
                "wall_duration_s": self.wall_duration}


def warm_up(controller, n: int) -> None:
    """Load the controller's compiled kernels (one step at rest, ``n`` mass angles), then
    ``reset()`` it: the run's first sample then costs what every other does."""
    controller.step(0.0, 0.0, np.zeros(n))
    controller.reset()


def _measured(controller, n: int) -> np.ndarray:
    """Indices of the sample's mass angles the controller takes: those of its reduced
    design model's points on an arm of ``n`` masses, else all."""
    reduction = getattr(controller, "reduction", None)
    if reduction is None:
        return np.arange(n)
    if reduction.full.n != n:
        raise SimulationError(f"arm: the controller measures masses {reduction.indices.tolist()} "
                              f"of a {reduction.full.n}-mass arm; the adapter delivers {n}")
    return np.asarray(reduction.indices, dtype=np.int64)


def _describe_sample(sample: Sample | None, first: Sample | None, period: float) -> str:
    if sample is None:
        return "no sample received"
    k = sample.sequence - first.sequence
    return f"the last sample was sequence {sample.sequence} (k = {k}, t = {k * period:.3f} s)"


def run(controller, adapter: ArmAdapter, *, duration: float | None = None,
        stop: Callable[[], bool] | None = None,
        on_event: Callable[[float, str, str], None] | None = None,
        on_open: Callable[[ArmAdapter], None] | None = None,
        settings: RunnerSettings = RunnerSettings()) -> RunResult:
    """Run ``controller`` on the arm behind ``adapter`` (module docstring).

    Parameters
    ----------
    controller
        A flexarm controller (:func:`flexarm.build_controller`), or any object with
        ``period``, ``reset()`` and ``step()``; reset here (warm it up first with
        :func:`warm_up`).
    adapter
        An :class:`~flexarm.hardware.protocol.ArmAdapter`, not yet open.
    duration
        Run length [s]; default ``controller.horizon``. Samples ``k = 0 … duration/T``.
    stop
        Polled every sample (and while waiting): True ends the run (Ctrl-C).
    on_event
        Called with ``(t, kind, detail)`` for each controller event as it is recorded
        (``controller.events``) and for each missed sample (kind ``"missed-sample"``).
    on_open
        Called with the adapter once it is open (before the first sample).
    """
    period, duration = run_length(controller, duration)
    steps = int(round(duration / period))
    stop = stop if stop is not None else (lambda: False)
    indices = _measured(controller, adapter.n)
    m = indices.size
    rows = steps + 1
    motor = np.full(rows, np.nan)
    masses = np.full((rows, m), np.nan)
    command = np.zeros(rows)
    wall, latency, compute = np.zeros(rows), np.zeros(rows), np.zeros(rows)
    jitter, arm_time = np.zeros(rows), np.full(rows, np.nan)
    reference, estimate = np.full(rows, np.nan), np.full(rows, np.nan)
    has_signals = hasattr(controller, "signals")
    guard = getattr(controller, "guard", None)
    seen_events = 0
    device = adapter.clock == "device"
    if adapter.clock not in ("device", "host"):
        raise SimulationError(f"adapter.clock: expected 'device' or 'host', got {describe(adapter.clock)}")
    half = settings.late_fraction * period
    # silent: the samples of ``silence_periods`` deadlines in a row missed (each T/2 late)
    silence = (settings.silence_periods + settings.late_fraction) * period
    nan_masses = np.full(m, np.nan)
    controller.reset()
    status, message = COMPLETED, ""
    k = late = missed = late_datagrams = 0
    first = last = None
    anchor = origin = time.perf_counter()
    adapter.open()      # a HardwareError (no such device, port in use) propagates
    try:
        if on_open is not None:
            on_open(adapter)
        if device:
            first = _first_sample(adapter, settings, stop)
            if first is None:
                status = INTERRUPTED if stop() else NO_SAMPLE
                message = (f"arm {adapter.url}: interrupted before its first sample" if stop() else
                           f"arm {adapter.url}: no sample within {settings.start_timeout:g} s of "
                           "the hello; expected the arm to stream (is it running?)")
                raise _Ended
            anchor = origin = first.received
            last = pending = first
            heard = first.received
            base = first.sequence
        else:
            anchor = origin = time.perf_counter() + period
            pending = None
        held = 0.0
        while k <= steps:
            if stop():
                status, message = INTERRUPTED, f"arm {adapter.url}: interrupted at k = {k}"
                break
            deadline = anchor + k * period
            sample = None
            if device:
                wanted = base + k
                if pending is not None and pending.sequence == wanted:
                    sample, pending = pending, None
                elif pending is None:
                    polled = sleep_to(deadline - settings.spin)
                    while True:
                        got = adapter.read()
                        if got is not None:
                            last, heard = got, got.received
                            if got.sequence < wanted:   # stepped as missed already
                                late_datagrams += 1
                                continue
                            if got.sequence == wanted:
                                sample = got
                            else:
                                pending = got
                            break
                        now = time.perf_counter()
                        if now - heard > silence:
                            status = ARM_SILENT
                            message = (f"arm {adapter.url} silent for {(now - heard) * 1e3:.3g} ms "
                                       f"(expected a sample every {period * 1e3:g} ms); "
                                       f"{_describe_sample(last, first, period)}; command set "
                                       "to 0 A, run stopped")
                            raise _Ended
                        if stop() or now > deadline + half:
                            break
                        if now > deadline + settings.spin:
                            _wait(adapter, min(deadline + half, heard + silence) - now)
                    if stop():
                        continue
                    if sample is not None and polled <= deadline:   # on time: follow the clock
                        arrival = sample.received if sample.received > polled else polled
                        anchor += settings.tracking * (arrival - deadline)
                start = time.perf_counter()
            else:
                start = sleep_until(deadline, settings.spin)
                skipped = int((start - deadline) // period)
                if skipped >= 1:        # a board is not sampled in the past: skip deadlines
                    anchor += skipped * period
                    deadline += skipped * period
                    missed += skipped
                if k > 0:
                    adapter.write(held, k - 1)
                sample = adapter.read()
                if sample is not None:
                    last = sample
            if sample is None:
                angle, angles = math.nan, nan_masses
                missed += 1
                if on_event is not None:
                    on_event(k * period, "missed-sample",
                             f"sample k = {k} did not come by {half * 1e3:g} ms after its deadline")
            else:
                angle = sample.motor_angle
                angles = np.asarray(sample.mass_angles, dtype=float)[indices]
                arm_time[k] = sample.time
            before = time.perf_counter()
            current = controller.step(k * period, angle, angles)
            after = time.perf_counter()
            if device:
                adapter.write(current, base + k)
            else:
                held = current
            done = time.perf_counter()
            motor[k], masses[k], command[k] = angle, angles, current
            wall[k], latency[k], compute[k] = start - origin, done - start, after - before
            jitter[k] = start - deadline
            if start - deadline > half:
                late += 1
            if has_signals:
                signals = controller.signals()
                reference[k] = signals.get("tip_reference", math.nan)
                estimate[k] = signals.get("payload_estimate_kg", math.nan)
            if on_event is not None:
                events = guard.events if guard is not None else getattr(controller, "events", ())
                for event in events[seen_events:]:
                    on_event(*event)
                seen_events = len(events)
            k += 1
        else:
            message = f"arm {adapter.url}: {k} samples, {duration:g} s"
    except _Ended:
        pass
    except Exception as exc:  # noqa: BLE001 - the log of what ran is kept, 0 A commanded
        status = ERROR
        message = f"arm {adapter.url}: the run failed at k = {k} ({type(exc).__name__}: {exc})"
    finally:
        end = time.perf_counter()
        adapter.close()
    columns = _log_columns(k, period, motor, masses, command, reference, estimate, wall, latency,
                           arm_time)
    return RunResult(status=status, message=message, columns=columns, samples=k, late=late,
                     missed=missed, late_datagrams=late_datagrams, jitter=jitter[:k].copy(),
                     compute=compute[:k].copy(), latency=latency[:k].copy(), last_sample=last,
                     link=adapter.counters.as_dict(), period=period, planned_samples=rows,
                     wall_duration=end - origin)


class _Ended(Exception):
    """The run stops early (its status and message are set)."""


def _first_sample(adapter, settings: RunnerSettings, stop) -> Sample | None:
    """The arm's first sample, saying hello again every 0.1 s; None on a timeout or stop."""
    begin = time.perf_counter()
    hello_at = begin
    while not stop():
        sample = adapter.read()
        if sample is not None:
            return sample
        now = time.perf_counter()
        if now - begin > settings.start_timeout:
            return None
        if now - hello_at > 0.1:
            adapter.hello()
            hello_at = now
        _wait(adapter, 0.01)
    return None


def _wait(adapter, timeout: float) -> None:
    """Block until the adapter has data or ``timeout`` [s] passed (a short sleep for an
    adapter without a file descriptor)."""
    if hasattr(adapter, "fileno"):
        select.select([adapter], [], [], max(timeout, 0.0))
    else:
        time.sleep(min(max(timeout, 0.0), 1e-4))


def _log_columns(k, period, motor, masses, command, reference, estimate, wall, latency,
                 arm_time) -> dict[str, np.ndarray]:
    """The run log's columns (docs/run-logs.md) of the first ``k`` samples."""
    columns = {"t_s": np.arange(k) * period, "motor_angle_rad": motor[:k].copy()}
    for i in range(masses.shape[1]):
        columns[f"mass{i + 1}_angle_rad"] = masses[:k, i].copy()
    columns["current_command_A"] = command[:k].copy()
    if np.isfinite(reference[:k]).any():
        columns["tip_reference_rad"] = reference[:k].copy()
    if np.isfinite(estimate[:k]).any() or k == 0:
        columns["running_estimate_kg"] = estimate[:k].copy()
    columns["wall_time_s"] = wall[:k].copy()
    columns["latency_s"] = latency[:k].copy()
    columns["arm_time_s"] = arm_time[:k].copy()
    return columns
