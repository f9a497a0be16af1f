"""Tracking metrics and run records.

Windows (all on the simulator's sample instants, true plant angles). The *evaluation
window* is the whole run ``[0, duration]``, except for controllers that report a
``phase`` signal (the four-phase experiment of 6.2.3): there it starts with the real
motion, phase 3 (``MOVE``), so the identification and return phases — whose tip
reference is reset to the start by design — do not count.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SimulationError, describe
from ..sim.simulate import SimulationResult

__all__ = ["TipMetrics", "tip_metrics", "run_record", "RUN_RECORD_FIELDS",
           "evaluation_start", "phase_rms_tip_error"]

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
    "stable", "seed", "duration_s",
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


def evaluation_start(result: SimulationResult) -> float:
    """Start of the evaluation window [s]: 0, or the start of phase ``MOVE`` if reported."""
    phase = result.signals.get("phase")
    if phase is None:
        return 0.0
    moving = np.nonzero(phase == MOVE_PHASE)[0]
    if moving.size == 0:
        raise SimulationError("result: the run never reached the motion phase (MOVE); "
                              "simulate longer")
    return float(result.t[moving[0]])


def phase_rms_tip_error(result: SimulationResult, phase: int = MOVE_PHASE) -> float:
    """RMS tip error [rad] over the samples spent in ``phase``."""
    if "phase" not in result.signals:
        raise SimulationError("result: the controller reported no 'phase' signal")
    inside = result.signals["phase"] == phase
    if not inside.any():
        raise SimulationError(f"result: no sample in phase {phase}")
    return float(np.sqrt(np.mean(result.tip_error[inside] ** 2)))


def tip_metrics(result: SimulationResult, *, settle_tolerance: float | None = None,
                final_window: float = 0.3, decay_bound: float | None = None) -> TipMetrics:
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
    inside = result.t >= evaluation_start(result) - 1e-12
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


def run_record(result: SimulationResult, *, experiment: str, figure: int | None,
               controller: str, **metric_options) -> dict:
    """The run record of ``result`` (fields ``RUN_RECORD_FIELDS``), JSON-ready."""
    metrics = tip_metrics(result, **metric_options)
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
    }
