"""How well an arm file predicts a log: the model on the logged current against the logged
angles.

The model is simulated on the log's current (saturated at the arm's current limit, as the
simulator's amplifier does) from the log's first sample, at rest there
(:class:`~flexarm.identify.replay.Replay`; the motor at its first logged angle, the beam
undeflected), and compared channel by channel — the motor, then the masses, the tip last —
each channel's constant offset removed (the mean of measured minus simulated: a sensor's
zero is no part of the arm's model). Per channel:

* **fit** ``100·(1 − ‖y − ŷ‖/‖y − ȳ‖)`` [%] (100: exact; 0: no better than the mean);
* **NRMSE** ``RMS(y − ŷ)/(max y − min y)``, the RMS error as a share of the channel's range;
* **whiteness** of the residual ``e = y − ŷ``: its normalised autocorrelation at lags
  1 … :data:`WHITENESS_LAGS` against the 99 % band ``±2.576/√N`` of white noise, and the
  Ljung–Box statistic's p-value (white if ``p >= 0.01``);
* **worst band**: of the octaves between :data:`LOWEST_BAND` and the Nyquist frequency
  that hold at least :data:`BAND_SHARE` of the channel's signal energy (the others hold
  mostly sensor noise), the one where the residual is largest relative to the measured
  signal (``‖E‖/‖Y‖`` over the octave's DFT lines), and that ratio.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.stats

from ..analysis.run_log import RunLog, RunLogError, read_run_log
from ..model.arm import Arm
from .logs import check_rest, octaves
from .replay import Replay, applied_current

__all__ = ["ChannelFit", "Validation", "validate", "channel_names", "WHITENESS_LAGS"]

WHITENESS_LAGS = 25
#: The lowest octave of the worst-band search starts here [rad/s].
LOWEST_BAND = 1.0
#: An octave takes part in the worst-band search if it holds this share of the signal.
BAND_SHARE = 0.01


def channel_names(n: int) -> list[str]:
    """``motor``, ``mass1`` … ``mass{n}`` (the last the tip)."""
    return ["motor"] + [f"mass{i}" for i in range(1, n + 1)]


@dataclass(frozen=True)
class ChannelFit:
    """One channel's figures (module notes)."""

    name: str
    fit_percent: float
    nrmse: float
    rms_error: float
    autocorrelation_outside: int
    ljung_box_p: float
    worst_band: tuple[float, float]
    worst_band_ratio: float

    @property
    def white(self) -> bool:
        return self.ljung_box_p >= 0.01

    def as_dict(self) -> dict:
        return {"fit_percent": self.fit_percent, "nrmse": self.nrmse,
                "rms_error_rad": self.rms_error,
                "autocorrelation_outside_99": self.autocorrelation_outside,
                "whiteness_lags": WHITENESS_LAGS, "ljung_box_p": self.ljung_box_p,
                "white": self.white, "worst_band_rad_per_s": list(self.worst_band),
                "worst_band_error_ratio": self.worst_band_ratio}


@dataclass(frozen=True, eq=False)
class Validation:
    """The model against a log.

    Attributes
    ----------
    arm, log
        The model and the log.
    measured, simulated
        ``(N, n + 1)``: ``θm`` then the masses [rad]; ``simulated`` with each channel's
        offset (``offsets``) added.
    channels
        One :class:`ChannelFit` per column.
    """

    arm: Arm
    log: RunLog
    measured: np.ndarray
    simulated: np.ndarray
    offsets: np.ndarray
    channels: tuple

    @property
    def fit_percent(self) -> dict[str, float]:
        return {c.name: c.fit_percent for c in self.channels}


def _ljung_box(e: np.ndarray, lags: int) -> tuple[np.ndarray, float]:
    """Normalised autocorrelation of ``e`` at lags 1 … ``lags`` and the Ljung–Box p-value."""
    e = e - e.mean()
    size = e.size
    denominator = float(e @ e)
    if denominator == 0.0:
        return np.zeros(lags), 1.0
    rho = np.array([float(e[:-k] @ e[k:]) / denominator for k in range(1, lags + 1)])
    q = size * (size + 2) * float(np.sum(rho**2 / (size - np.arange(1, lags + 1))))
    return rho, float(scipy.stats.chi2.sf(q, lags))


def _worst_band(y: np.ndarray, e: np.ndarray, period: float) -> tuple[tuple[float, float], float]:
    omega = 2.0 * np.pi * np.fft.rfftfreq(y.size, period)
    ys, es = np.fft.rfft(y - y.mean()), np.fft.rfft(e - e.mean())
    worst, ratio = (math.nan, math.nan), math.nan
    total = float(np.sum(np.abs(ys) ** 2))
    for low, high in octaves((LOWEST_BAND, math.pi / period)):
        inside = (omega >= low) & (omega < high)
        signal = float(np.sum(np.abs(ys[inside]) ** 2))
        if not inside.any() or signal == 0.0 or signal < BAND_SHARE * total:
            continue
        value = math.sqrt(float(np.sum(np.abs(es[inside]) ** 2)) / signal)
        if not value <= ratio:
            worst, ratio = (low, high), value
    return worst, ratio


def validate(arm: Arm, log: RunLog | str) -> Validation:
    """Simulate ``arm`` on ``log``'s current and compare (module notes).

    Parameters
    ----------
    arm
        The model (an identified arm file, or any arm of as many masses as the log has
        mass columns).
    log
        A :class:`~flexarm.analysis.run_log.RunLog` or the path of one.

    Raises
    ------
    RunLogError
        A log that cannot be read or is not one of this arm (mass count), or that does
        not start at rest. (A saturated command is fine here: the model's amplifier
        saturates it at the arm's current limit, as the simulator's does.)
    """
    if not isinstance(log, RunLog):
        log = read_run_log(log, arm.n)
    elif log.n != arm.n:
        raise RunLogError(f"{log.path}: found {log.n} mass-angle columns; expected {arm.n} for "
                          f"the arm {arm.name!r}")
    check_rest(log)
    measured = np.column_stack([log.motor_angle, log.mass_angles])
    replay = Replay(arm, applied_current(log.current_command), float(log.period),
                    motor_angle=float(log.motor_angle[0]))
    offsets = (measured - replay.angles).mean(axis=0)
    simulated = replay.angles + offsets
    channels = []
    for index, name in enumerate(channel_names(arm.n)):
        y, e = measured[:, index], measured[:, index] - simulated[:, index]
        spread = float(np.linalg.norm(y - y.mean()))
        fit = 100.0 * (1.0 - float(np.linalg.norm(e)) / spread) if spread > 0 else math.nan
        span = float(y.max() - y.min())
        rms = float(np.sqrt(np.mean(e**2)))
        rho, p = _ljung_box(e, WHITENESS_LAGS)
        band, ratio = _worst_band(y, e, float(log.period))
        channels.append(ChannelFit(
            name=name, fit_percent=fit, nrmse=rms / span if span > 0 else math.nan,
            rms_error=rms,
            autocorrelation_outside=int(np.sum(np.abs(rho) > 2.576 / math.sqrt(e.size))),
            ljung_box_p=p, worst_band=band, worst_band_ratio=ratio))
    for array in (measured, simulated, offsets):
        array.setflags(write=False)
    return Validation(arm=arm, log=log, measured=measured, simulated=simulated,
                      offsets=offsets, channels=tuple(channels))
