"""The run logs an identification reads, and what makes one unusable for it.

A log is read and checked by :func:`flexarm.analysis.run_log.read_run_log` (columns,
finite numbers, the mass count of the model, uniform sampling: ``docs/run-logs.md``),
then by :func:`experiment_from_log` for what the fit needs:

* **long enough**: at least :data:`MIN_DURATION` of samples;
* **starting at rest**: the model is simulated from rest at the first sample, so the
  motor may not move over the first :data:`REST_SAMPLES` samples;
* **no saturated current**: the logged command must be the current applied; a command at
  or beyond the amplifier's limit (or an ``applied_current_A`` column that differs from
  the command of the sample before) means the current applied is not known;
* **motion in every part of the band**: in each octave of the band the motor's angle
  must move by more than :data:`MOTION_FACTOR` times its sensor's noise there.

Every refusal is a :class:`~flexarm.analysis.run_log.RunLogError` naming the file, the
column and the row(s), what was found and what was expected (``flexarm identify`` prints
it on one line and exits with status 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..analysis.run_log import CURRENT, MOTOR, TIME, RunLog, RunLogError, read_run_log
from ..errors import FlexarmValueError
from .replay import applied_current

__all__ = ["Experiment", "experiment_from_log", "read_experiments", "octaves", "check_rest",
           "check_current",
           "MIN_DURATION", "REST_SAMPLES", "MOTION_FACTOR"]

#: Shortest log an identification accepts [s] (20 s of excitation are recommended).
MIN_DURATION = 5.0
#: Samples at the start over which the motor must rest (a controller may start its move
#: a few samples in: the general scheme's realisable reference starts before the profile).
REST_SAMPLES = 3
#: Largest motor motion over those samples [rad] (about 2 counts of a 10 000-count encoder).
REST_TOLERANCE = 1e-3
#: In every octave of the band, the motor angle's RMS there must exceed this multiple of
#: its sensor's noise there.
MOTION_FACTOR = 10.0
#: A command within this relative distance of the current limit counts as saturated.
SATURATION_RTOL = 1e-6


@dataclass(frozen=True, eq=False)
class Experiment:
    """One log, ready for the fit (SI units, arrays read-only).

    Attributes
    ----------
    path
        The file.
    period
        Sample period [s].
    t
        Sample instants [s], shape ``(N,)``.
    motor
        Measured motor angle [rad], ``(N,)``.
    masses
        Measured mass angles [rad], ``(N, n)``.
    current
        The current over each interval ``[t_k, t_{k+1})`` [A]
        (:func:`~flexarm.identify.replay.applied_current` of the commands).
    log
        The :class:`~flexarm.analysis.run_log.RunLog` it came from.
    """

    path: str
    period: float
    t: np.ndarray
    motor: np.ndarray
    masses: np.ndarray
    current: np.ndarray
    log: RunLog

    @property
    def n(self) -> int:
        return self.masses.shape[1]

    def __len__(self) -> int:
        return self.t.size

    def prefix(self, duration: float) -> "Experiment":
        """The log's first ``duration`` [s] (all of it if shorter)."""
        count = min(self.t.size, int(round(duration / self.period)) + 1)
        if count == self.t.size:
            return self
        return Experiment(path=self.path, period=self.period, t=self.t[:count],
                          motor=self.motor[:count], masses=self.masses[:count],
                          current=self.current[:count], log=self.log)


def octaves(band: tuple[float, float]) -> list[tuple[float, float]]:
    """``band`` [rad/s] cut into octaves (the last one shorter)."""
    low, high = band
    edges = [low]
    while edges[-1] * 2.0 < high * (1 - 1e-9):
        edges.append(edges[-1] * 2.0)
    edges.append(high)
    return list(zip(edges[:-1], edges[1:]))


def _resolution(motor: np.ndarray) -> float:
    """The motor sensor's step: the smallest non-zero change between samples (an encoder's
    count), at least 1e-7 rad (an analog sensor)."""
    steps = np.abs(np.diff(motor))
    steps = steps[steps > 1e-12]
    return max(float(steps.min()) if steps.size else 0.0, 1e-7)


def _check_motion(path: str, log: RunLog, band: tuple[float, float]) -> None:
    """Motion in every octave of ``band``: the RMS of the motor angle's DFT lines there
    against the quantisation noise of its sensor (``q²/12`` spread evenly to Nyquist)."""
    motor = log.motor_angle
    period = float(log.period)
    spectrum = np.fft.rfft(motor - motor.mean())
    omega = 2.0 * np.pi * np.fft.rfftfreq(motor.size, period)
    nyquist = np.pi / period
    noise = _resolution(motor) / math.sqrt(12.0)
    for low, high in octaves(band):
        inside = (omega >= low) & (omega < high)
        # RMS of the part of the signal in the octave (Parseval)
        rms = math.sqrt(2.0 * float(np.sum(np.abs(spectrum[inside]) ** 2))) / motor.size
        floor = noise * math.sqrt((high - low) / nyquist)
        if rms < MOTION_FACTOR * floor:
            raise RunLogError(
                f"{path}: column {MOTOR!r}, rows 1-{motor.size}: no motion between {low:.4g} and "
                f"{high:.4g} rad/s (RMS {rms * 1e3:.3g} mrad there, {MOTION_FACTOR:g} times the "
                f"sensor's noise is {MOTION_FACTOR * floor * 1e3:.3g} mrad); expected an excitation "
                f"of the whole band {band[0]:g}-{band[1]:g} rad/s (flexarm simulate ARM "
                "--controller excite --log id.csv, or --band for the band to fit)")


def check_rest(log: RunLog) -> None:
    """The motor rests over the log's first :data:`REST_SAMPLES` samples (the model is
    simulated from rest there), else a :class:`RunLogError`."""
    drift = np.abs(log.motor_angle[:REST_SAMPLES] - log.motor_angle[0])
    if drift.max() > REST_TOLERANCE:
        row = int(np.argmax(drift > REST_TOLERANCE)) + 1
        raise RunLogError(f"{log.path}: column {MOTOR!r}, row {row}: the motor has moved "
                          f"{drift[row - 1] * 1e3:.3g} mrad since the first sample; expected the "
                          f"log to start at rest (the first {REST_SAMPLES} samples within "
                          f"{REST_TOLERANCE * 1e3:g} mrad): the model is simulated from rest")


def check_current(log: RunLog, limit: float, what: str, option: str = "") -> None:
    """Every command below ``limit`` [A] (``what`` names it in the message, ``option``
    after its value), else a :class:`RunLogError` naming the first row at it."""
    command = log.current_command
    saturated = np.flatnonzero(np.abs(command) >= limit * (1.0 - SATURATION_RTOL))
    if saturated.size:
        row = int(saturated[0]) + 1
        raise RunLogError(f"{log.path}: column {CURRENT!r}, row {row}: found "
                          f"{command[row - 1]:.6g} A, at {what} {limit:g} A{option}; expected a "
                          "log whose current stays below the amplifier's limit (where it "
                          "saturates, the current applied is not known)")


def experiment_from_log(log: RunLog, *, current_limit: float,
                        band: tuple[float, float]) -> Experiment:
    """Check ``log`` for an identification (module notes) and return its
    :class:`Experiment`.

    Raises
    ------
    RunLogError
        Too short, not at rest at the start, a saturated current, or no motion in an
        octave of ``band`` [rad/s].
    """
    path = log.path
    t = log.t
    if t.size < 2 or t[-1] - t[0] < MIN_DURATION:
        raise RunLogError(f"{path}: column {TIME!r}, row {t.size}: the log ends "
                          f"{t[-1] - t[0]:.4g} s after its first sample; expected at least "
                          f"{MIN_DURATION:g} s for an identification (20 s of excitation are "
                          "recommended)")
    check_rest(log)
    check_current(log, current_limit, "the current limit", " (--current-limit)")
    current = applied_current(log.current_command)
    applied = log.extra.get("applied_current_A")
    if applied is not None:
        differ = np.flatnonzero(np.isfinite(applied)
                                & (np.abs(applied - current) > 1e-9 * (1.0 + np.abs(current))))
        if differ.size:
            row = int(differ[0]) + 1
            raise RunLogError(f"{path}: column 'applied_current_A', row {row}: found "
                              f"{applied[row - 1]:.6g} A applied where the command of the row "
                              f"before was {current[row - 1]:.6g} A; expected the command to be "
                              "applied (the amplifier saturated: the log is not usable)")
    _check_motion(path, log, band)
    current.setflags(write=False)
    return Experiment(path=path, period=float(log.period), t=t, motor=log.motor_angle,
                      masses=log.mass_angles, current=current, log=log)


def read_experiments(paths, n: int, *, current_limit: float,
                     band: tuple[float, float]) -> list[Experiment]:
    """Read and check the logs ``paths`` for an ``n``-mass model: all sampled at the
    first one's period (:func:`~flexarm.analysis.run_log.read_run_log`, then
    :func:`experiment_from_log`)."""
    experiments: list[Experiment] = []
    period = None
    for path in paths:
        log = read_run_log(path, n, period=period)
        period = log.period
        if band[1] > 0.5 * math.pi / period:
            raise FlexarmValueError(f"--band: expected a top at most {0.5 * math.pi / period:.4g} "
                                    f"rad/s (half the Nyquist frequency of the logs' {period:g} s "
                                    f"sampling), got {band[1]:g} rad/s")
        experiments.append(experiment_from_log(log, current_limit=current_limit, band=band))
    return experiments
