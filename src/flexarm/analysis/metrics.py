"""Tracking metrics and run records.

Windows (all on the simulator's sample instants, true plant angles). The *evaluation
window* is the whole run ``[0, duration]``, except for controllers that report a
``phase`` signal (the four-phase experiment of 6.2.3): there it starts with the real
motion, phase 3 (``MOVE``), so the identification and return phases — whose tip
reference is reset to the start by design — do not count. A run that never reached the
motion (the simulation ended in phase 1 or 2) is evaluated over the whole run, is not
``stable`` and is recorded as not ``completed``, with the phase it reached and why
(:func:`completion`): it still has its record.

- ``rms_tip_error_rad``, ``max_tip_error_rad``: over the evaluation window,
  error = commanded tip reference ``θnr`` − true tip angle ``θn``;
- ``final_tip_error_rad``: ``|θnr − θn|`` at the last sample;
- ``max_current_A``: largest ``|i|`` the amplifier applied over the whole run;
- ``phase_rms_tip_error`` (not a record field): RMS over one phase, e.g. the motion.
- ``stable``: the closed loop is judged stable when every signal is finite **and** over
  the *final window* (the last ``final_window`` seconds, which must follow the end of
  the motion) the tip error is either

  * *settled*: ``max |e| ≤ settle_tolerance`` over the window, or
  * *decaying and small*: the peak ``|e|`` over the window's second half is at most 0.8
    times the peak over its first half, **and** the peak over the whole window is at
    most ``decay_bound``.

  A run that diverges, that keeps oscillating (a saturation limit cycle: its peaks do
  not shrink), or whose error is still large at the end (a large slow oscillation, even
  a shrinking one, or one that saturates at a large error) is not stable; one still
  converging from a small error is. A run that is converging from far needs to be
  simulated long enough for its error to come within ``decay_bound``.

``settle_tolerance`` defaults to 2 % of the move's distance (at least 1 mrad);
``decay_bound`` to 10 % of the move's distance (at least ``settle_tolerance``).

Whole-motion metrics (:func:`motion_metrics`, issue 13; record fields after
``duration_s``), from the *motion start* — the first sample out of phase ``REST`` for
controllers that report a phase, else the first sample at which the tip reference leaves
its initial value — to the end of the run, identification and return included:

- ``settling_time_s``: time from the motion start after which the true tip angle stays
  within 2 % of the move (``|θnr(end) − θnr(0)|``) of its final reference for good;
  ``None`` if it is outside at the last sample;
- ``motion_rms_tip_error_rad``, ``motion_max_tip_error_rad``: over the whole motion;
- ``saturated_fraction``: fraction of the run's samples at which the amplifier applied
  its current limit.

:func:`residual_vibration` (issue 15, the ``residual_vibration_rad`` of a sweep run with a
hold): the largest ``|θnr(end) − θn|`` over the last ``hold`` seconds of the run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..conventions import FINAL_WINDOW, TIME_SLACK
from ..errors import SimulationError, describe
from ..sim.simulate import SimulationResult

__all__ = ["TipMetrics", "tip_metrics", "run_record", "RUN_RECORD_FIELDS", "Completion", "completion",
           "evaluation_start", "phase_rms_tip_error", "MotionMetrics", "motion_metrics",
           "motion_start", "residual_vibration"]

MOVE_PHASE = 3
#: Settled: the final window's ``|e|`` within this fraction of the move.
SETTLE_TOLERANCE = 0.02
#: Decaying: the peak over the final window's second half at most this times the first's…
DECAY_RATIO = 0.8
#: …and the whole window's peak within this fraction of the move.
DECAY_BOUND = 0.10

RUN_RECORD_FIELDS = (
    "experiment", "figure", "arm", "payload_kg", "controller", "payload_estimate_kg",
    "payload_estimate_std_kg", "rms_tip_error_rad", "max_tip_error_rad", "final_tip_error_rad", "max_current_A",
    "stable", "seed", "duration_s", "settling_time_s", "motion_rms_tip_error_rad",
    "motion_max_tip_error_rad", "saturated_fraction", "completed", "phase_reached",
    "incomplete_reason",
)


@dataclass(frozen=True)
class TipMetrics:
    rms_tip_error_rad: float
    max_tip_error_rad: float
    final_tip_error_rad: float
    max_current_A: float
    stable: bool
    settled: bool
    decaying: bool


def _finite_or_inf(value: float) -> float:
    return float(value) if math.isfinite(value) else math.inf


@dataclass(frozen=True)
class Completion:
    """Did the run finish its maneuver? ``phase_reached``: the last phase's name (``None``
    for a controller that reports none); ``reason``: why not, in one sentence (empty when
    completed)."""

    completed: bool
    phase_reached: str | None
    reason: str


def completion(result: SimulationResult) -> Completion:
    """Whether ``result`` reached its motion: always, for a controller reporting no
    ``phase``; for one that does, once phase 3 (``MOVE``) started."""
    phase = result.signals.get("phase")
    if phase is None or phase.size == 0:
        return Completion(True, None, "")
    from ..adapt.supervisor import Phase   # the phases' names, in one place

    last = int(phase[-1])
    try:
        name = Phase(last).name
    except ValueError:                     # a controller's own phase code
        name = str(last)
    if np.any(phase == MOVE_PHASE):
        return Completion(True, name, "")
    return Completion(False, name, f"the run ended at {float(result.t[-1]):.3g} s in phase {last} "
                                   f"({name}), before the motion (phase 3, MOVE) started; "
                                   "simulate longer")


def evaluation_start(result: SimulationResult) -> float:
    """Start of the evaluation window [s]: 0, or the start of phase ``MOVE`` if reported
    (0 for a run that never reached it: see :func:`completion`)."""
    phase = result.signals.get("phase")
    if phase is None:
        return 0.0
    moving = np.nonzero(phase == MOVE_PHASE)[0]
    return float(result.t[moving[0]]) if moving.size else 0.0


def phase_rms_tip_error(result: SimulationResult, phase: int = MOVE_PHASE) -> float:
    """RMS tip error [rad] over the samples spent in ``phase``."""
    if "phase" not in result.signals:
        raise SimulationError("result: the controller reported no 'phase' signal")
    inside = result.signals["phase"] == phase
    if not inside.any():
        raise SimulationError(f"result: no sample in phase {phase}")
    return float(np.sqrt(np.mean(result.tip_error[inside] ** 2)))


def tip_metrics(result: SimulationResult, *, settle_tolerance: float | None = None,
                final_window: float = FINAL_WINDOW, decay_bound: float | None = None) -> TipMetrics:
    """Tracking metrics of ``result`` (see the module docstring for the windows and the
    stability verdict).

    Parameters
    ----------
    settle_tolerance
        Largest ``|e|`` [rad] of a settled final window (default: 2 % of the move, at
        least 1 mrad).
    final_window
        Length [s] of the window the verdict looks at.
    decay_bound
        Largest ``|e|`` [rad] a decaying (not yet settled) final window may reach
        (default: :data:`DECAY_BOUND` of the move, at least ``settle_tolerance``).
    """
    if not (math.isfinite(final_window) and final_window > 0):
        raise SimulationError(f"final_window: expected a positive time in s, got {describe(final_window)}")
    inside = result.t >= evaluation_start(result) - TIME_SLACK
    error = result.tip_error[inside]
    reference = result.tip_reference[inside]
    span = float(np.max(reference) - np.min(reference))
    if settle_tolerance is None:
        settle_tolerance = max(SETTLE_TOLERANCE * span, 1e-3)
    if decay_bound is None:
        decay_bound = max(DECAY_BOUND * span, settle_tolerance)
    for name, value in (("settle_tolerance", settle_tolerance), ("decay_bound", decay_bound)):
        if not (math.isfinite(value) and value > 0):
            raise SimulationError(f"{name}: expected a positive angle in rad, got {describe(value)}")
    finite = bool(np.all(np.isfinite(error)) and np.all(np.isfinite(result.current)))
    abs_error = np.abs(error)
    window = abs_error[result.t[inside] >= result.t[-1] - final_window]
    if window.size < 4:
        raise SimulationError(f"final_window: {final_window} s holds fewer than 4 samples")
    half = window.size // 2
    finite = finite and completion(result).completed      # no motion: nothing is judged stable
    settled = finite and float(window.max()) <= settle_tolerance
    shrinking = float(window[half:].max()) <= DECAY_RATIO * float(window[:half].max())
    decaying = finite and shrinking and float(window.max()) <= decay_bound
    return TipMetrics(
        rms_tip_error_rad=_finite_or_inf(np.sqrt(np.mean(error**2))),
        max_tip_error_rad=_finite_or_inf(abs_error.max()),
        final_tip_error_rad=_finite_or_inf(abs_error[-1]),
        max_current_A=_finite_or_inf(np.max(np.abs(result.current))),
        stable=bool(finite and (settled or decaying)),
        settled=bool(settled),
        decaying=bool(decaying),
    )


@dataclass(frozen=True)
class MotionMetrics:
    """Metrics of the whole motion (module notes)."""

    motion_start_s: float
    settling_time_s: float | None
    motion_rms_tip_error_rad: float
    motion_max_tip_error_rad: float
    saturated_fraction: float


def motion_start(result: SimulationResult) -> float:
    """When the motion starts [s]: the first sample out of ``REST`` (phase signal) or at
    which the tip reference leaves its initial value (0 if it never does)."""
    phase = result.signals.get("phase")
    if phase is not None:
        moving = np.nonzero(phase != 0)[0]
    else:
        moving = np.nonzero(result.tip_reference != result.tip_reference[0])[0]
    return float(result.t[moving[0]]) if moving.size else 0.0


def motion_metrics(result: SimulationResult, *, band: float = 0.02,
                   window: float | None = None) -> MotionMetrics:
    """Settling time, error over the whole motion and saturation of ``result``.

    Parameters
    ----------
    result
        A simulation.
    band
        Settling band as a fraction of the move (2 %).
    window
        Length of the error window from the motion start [s] (``None``: to the end).
    """
    if not (math.isfinite(band) and band > 0):
        raise SimulationError(f"band: expected a fraction > 0, got {describe(band)}")
    if window is not None and not (math.isfinite(window) and window > 0):
        raise SimulationError(f"window: expected a time > 0 s or None, got {describe(window)}")
    start = motion_start(result)
    t = result.t
    inside = t >= start - TIME_SLACK
    if window is not None:
        inside &= t <= start + window + TIME_SLACK
    error = result.tip_error[inside]
    reference = result.tip_reference
    final = float(reference[-1])
    move = abs(final - float(reference[0]))
    tip = result.tip_angle
    outside = np.nonzero(~(np.abs(tip - final) <= band * move))[0]
    if move == 0.0 or (outside.size and outside[-1] == t.size - 1):
        settling = None
    else:
        settled_from = t[outside[-1] + 1] if outside.size else t[0]
        settling = max(0.0, float(settled_from) - start)
    limit = result.arm.motor.current_limit
    saturated = float(np.mean(np.abs(result.current) >= limit * (1.0 - 1e-9)))
    return MotionMetrics(
        motion_start_s=start, settling_time_s=settling,
        motion_rms_tip_error_rad=_finite_or_inf(np.sqrt(np.mean(error**2))),
        motion_max_tip_error_rad=_finite_or_inf(np.max(np.abs(error))),
        saturated_fraction=saturated)


def residual_vibration(result: SimulationResult, hold: float) -> float:
    """Largest ``|θnr(end) − θn|`` [rad] over the last ``hold`` seconds of ``result`` (the
    vibration left after the move, about the final reference)."""
    if not (math.isfinite(hold) and hold > 0):
        raise SimulationError(f"hold: expected a time > 0 s, got {describe(hold)}")
    inside = result.t >= result.t[-1] - hold - TIME_SLACK
    return _finite_or_inf(np.max(np.abs(result.tip_reference[-1] - result.tip_angle[inside])))


def run_record(result: SimulationResult, *, experiment: str, figure: int | None,
               controller: str, **metric_options) -> dict:
    """The run record of ``result`` (fields ``RUN_RECORD_FIELDS``), JSON-ready."""
    metrics = tip_metrics(result, **metric_options)
    motion = motion_metrics(result)
    done = completion(result)
    estimate = result.payload_estimate
    return {
        "experiment": experiment,
        "figure": figure,
        "arm": result.arm.name,
        "payload_kg": result.arm.tip_mass,
        "controller": controller,
        "payload_estimate_kg": None if estimate is None else float(estimate),
        "payload_estimate_std_kg": (None if result.payload_estimate_std is None
                                    else float(result.payload_estimate_std)),
        "rms_tip_error_rad": metrics.rms_tip_error_rad,
        "max_tip_error_rad": metrics.max_tip_error_rad,
        "final_tip_error_rad": metrics.final_tip_error_rad,
        "max_current_A": metrics.max_current_A,
        "stable": metrics.stable,
        "seed": result.seed,
        "duration_s": float(result.t[-1]),
        "settling_time_s": motion.settling_time_s,
        "motion_rms_tip_error_rad": motion.motion_rms_tip_error_rad,
        "motion_max_tip_error_rad": motion.motion_max_tip_error_rad,
        "saturated_fraction": motion.saturated_fraction,
        "completed": done.completed,
        "phase_reached": done.phase_reached,
        "incomplete_reason": done.reason or None,
    }
