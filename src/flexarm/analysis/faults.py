"""The standard fault set of an arm, run and tabulated (``flexarm faults ARM``).

:func:`run_fault_set` designs the controller for the nominal arm
(:func:`~flexarm.control.design.build_controller`), runs it once without faults, then
once per fault of :func:`standard_faults` (:func:`~flexarm.sim.simulate` with
``faults=``), every run as long as the controller's ``horizon`` and with the same seed,
and returns one row per run.

Timing. The faults are placed relative to the motion of the fault-free run: ``t0`` is
the start of the real motion (the profile's start, or for the four-phase experiment the
start of phase 3, ``MOVE``), ``D`` the maneuver's duration, ``t1 = t0 + D`` its end.
The identification of the adaptive controllers starts at the controller's ``start``.

Columns of the table
    ``fault`` (a label with the values), ``kind`` (the fault class), ``stable``,
    ``max_tip_error_rad``, ``rms_tip_error_rad``, ``final_tip_error_rad``,
    ``max_current_A`` (the metrics of :func:`~flexarm.analysis.metrics.tip_metrics`, its
    stability rule and evaluation window; a run of the four-phase experiment that never
    reached phase 3 — brought to rest before — is evaluated over the whole run),
    ``bad_samples``, ``fallback`` (``"rest"``, ``"nominal"`` or ``""``),
    ``fallback_time_s``, ``payload_estimate_kg``, ``controller_action`` (what the
    controller's events say it did, in words).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from ..errors import FlexarmTypeError, FlexarmValueError, SimulationError, describe
from ..model.arm import Arm
from ..sim.faults import (AmplifierSaturation, EncoderQuantisation, Fault, FrictionScale,
                          NoiseBurst, PayloadChange, SampleJitter, SensorDropout,
                          SensorGlitch, StuckSensor)

__all__ = ["standard_faults", "run_fault_set", "summarise_events", "FAULT_COLUMNS",
           "ENCODER_WRAP_RAD"]

#: A 16-bit signed counter of a 10 000-count encoder wrapping: 2^15 counts [rad].
ENCODER_WRAP_RAD = 2**15 * 2 * math.pi / 10000

FAULT_COLUMNS = ("fault", "kind", "stable", "max_tip_error_rad", "rms_tip_error_rad",
                 "final_tip_error_rad", "max_current_A", "bad_samples", "fallback",
                 "fallback_time_s", "payload_estimate_kg", "controller_action")

Progress = Callable[[int, int, str], None]


def standard_faults(arm: Arm, *, motion_start: float, identification_start: float,
                    peak_current: float) -> list[Fault]:
    """The standard fault set for ``arm`` (one fault per run).

    Parameters
    ----------
    arm
        The nominal arm (its maneuver's duration ``D`` and tip mass scale the faults).
    motion_start
        ``t0``, start of the real motion [s].
    identification_start
        When the first motion (the adaptive controllers' identification) starts [s].
    peak_current
        Largest current of the fault-free run [A]; the saturation fault halves it.

    Returns
    -------
    list of Fault
        Dropouts of the tip sensor for 30 ms and 0.3 s during the hold (0.2 s after the
        motion), of the motor encoder for 15 ms mid-motion; an encoder glitch of
        2^15 counts for 9 ms mid-motion; a 1 mrad noise burst on the mass sensors over
        the first 0.3 s of motion; the tip sensor stuck for 0.2 s mid-motion; a
        500-count encoder; ±20 % sample-time jitter; 3 × Coulomb friction; the payload
        2.5 × heavier from mid-motion; 1/25 of the nominal tip mass from the start
        (below the estimator's physical range); the amplifier limited to half the
        fault-free peak current.
    """
    if arm.maneuver is None:
        raise SimulationError(f"arm {arm.name!r}: it has no maneuver to place the faults on")
    d = arm.maneuver.duration
    t0, t1, ti = float(motion_start), float(motion_start) + d, float(identification_start)
    middle = t0 + d / 2
    tip = arm.tip_mass
    return [
        SensorDropout("tip", t1 + 0.2, 0.03),
        SensorDropout("tip", t1 + 0.2, 0.3),
        SensorDropout("motor", middle, 0.015),
        SensorGlitch("motor", middle, 0.009, ENCODER_WRAP_RAD),
        NoiseBurst("masses", ti, 0.3, 1e-3),
        StuckSensor("tip", middle, 0.2),
        EncoderQuantisation(2 * math.pi / 500),
        SampleJitter(0.2),
        FrictionScale(3.0),
        PayloadChange(2.5 * tip, middle),
        PayloadChange(tip / 25, 0.0),
        AmplifierSaturation(round(0.5 * peak_current, 2)),
    ]


def summarise_events(events) -> str:
    """What the controller's events ``(time, kind, detail)`` say it did, in words."""
    parts = []
    bad = [e for e in events if e[1] == "bad-sample"]
    if bad:
        channels = sorted({part.split(" ", 1)[0] for e in bad for part in e[2].split("; ")})
        parts.append(f"held {len(bad)} bad sample{'s' if len(bad) != 1 else ''} "
                     f"({', '.join(channels)})")
    for t, kind, detail in events:
        if kind == "fallback":
            mode = detail.split(":", 1)[0]
            target = "rest" if mode == "rest" else "nominal tuning"
            parts.append(f"fell back to {target} at {t:.3f} s")
        elif kind == "estimate-released":
            parts.append(f"estimate {detail.split(';', 1)[0]} at {t:.3f} s")
        elif kind == "estimate-refined":
            parts.append(f"refined to {detail.split(';', 1)[0]} at {t:.3f} s")
        elif kind == "gain-limited":
            parts.append(f"gain limited by the sensor noise at {t:.3f} s")
        elif kind == "estimate-rejected":
            parts.append(f"estimate rejected at {t:.3f} s ({detail})")
    failures = sum(1 for e in events if e[1] == "non-finite-output")
    if failures:
        parts.append(f"{failures} non-finite output{'s' if failures != 1 else ''} not used")
    return "; ".join(parts) if parts else "nothing detected"


def _metrics(result):
    from .metrics import completion, tip_metrics

    if completion(result).completed:
        return tip_metrics(result), ""
    # a fault that keeps the arm from its motion: judged as a closed loop over the run
    signals = {k: v for k, v in result.signals.items() if k != "phase"}
    return tip_metrics(dataclasses.replace(result, signals=signals)), \
        "never reached the motion (phase 3): evaluated over the whole run"


def _row(label: str, kind: str, result) -> dict:
    metrics, note = _metrics(result)
    events = result.controller_events
    fallbacks = [e for e in events if e[1] == "fallback"]
    action = summarise_events(events)
    if note:
        action = f"{action}; {note}"
    estimate = result.payload_estimate
    return {
        "fault": label, "kind": kind, "stable": bool(metrics.stable),
        "max_tip_error_rad": metrics.max_tip_error_rad,
        "rms_tip_error_rad": metrics.rms_tip_error_rad,
        "final_tip_error_rad": metrics.final_tip_error_rad,
        "max_current_A": metrics.max_current_A,
        "bad_samples": int(result.bad_samples),
        "fallback": fallbacks[0][2].split(":", 1)[0] if fallbacks else "",
        "fallback_time_s": float(fallbacks[0][0]) if fallbacks else math.nan,
        "payload_estimate_kg": math.nan if estimate is None else float(estimate),
        "controller_action": action,
    }


def _motion_start(controller, result) -> float:
    phase = result.signals.get("phase")
    if phase is not None:
        moving = np.nonzero(phase == 3)[0]
        if moving.size == 0:
            raise SimulationError("fault set: the fault-free run never reached the motion phase")
        return float(result.t[moving[0]])
    return float(controller.profile.start)


def run_fault_set(arm: Arm, controller: str = "adaptive", *, seed: int = 0, safety=None,
                  progress: Progress | None = None):
    """Run the standard fault set on ``arm``; a ``pandas.DataFrame`` (``FAULT_COLUMNS``).

    Parameters
    ----------
    arm
        The nominal arm: the controller is designed for it and the plant carries its
        tip mass unless a fault changes it.
    controller
        ``"nominal"`` or ``"adaptive"``.
    seed
        The seed of every run (sensor noise and the faults' own draws).
    safety
        :class:`~flexarm.control.guard.SafetySettings` of the controller (``None``: the
        defaults).
    progress
        Called as ``progress(index, total, label)`` before each run.

    The first row is the fault-free run (``fault="none"``).
    """
    import pandas as pd

    from ..control.design import build_controller
    from ..names import PAPER_CONTROLLER_KINDS as CONTROLLER_KINDS
    from ..sim.simulate import simulate

    if not isinstance(arm, Arm):
        raise FlexarmTypeError(f"arm: expected an Arm (e.g. flexarm.load_arm('single-mass')), "
                               f"got {describe(arm)}")
    if not isinstance(controller, str):
        raise FlexarmTypeError(f"controller: expected one of {', '.join(CONTROLLER_KINDS)}, "
                               f"got {describe(controller)}")
    if controller not in CONTROLLER_KINDS:
        raise FlexarmValueError(f"controller: expected one of {', '.join(CONTROLLER_KINDS)}, "
                                f"got {describe(controller)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise FlexarmTypeError(f"seed: expected an integer >= 0, got {describe(seed)}")
    if seed < 0:
        raise FlexarmValueError(f"seed: expected an integer >= 0, got {describe(seed)}")
    design = build_controller(arm, controller, safety=safety)
    duration = design.horizon
    # the first motion: the profile's start, or the general scheme's ``start``
    first = getattr(design, "start", None)
    first = float(design.profile.start if first is None else first)
    total = 1 + len(standard_faults(arm, motion_start=first, identification_start=first,
                                    peak_current=1.0))
    if progress is not None:
        progress(0, total, f"{arm.name}: {controller} controller, no fault")
    baseline = simulate(arm, design, seed=seed, duration=duration)
    faults = standard_faults(arm, motion_start=_motion_start(design, baseline),
                             identification_start=first,
                             peak_current=float(np.max(np.abs(baseline.current))))
    rows = [_row("none", "", baseline)]
    for index, fault in enumerate(faults, start=1):
        if progress is not None:
            progress(index, total, f"{arm.name}: {controller} controller, {fault.label}")
        # simulate() resets the controller: one design serves every run
        result = simulate(arm, design, seed=seed, duration=duration, faults=[fault])
        rows.append(_row(fault.label, type(fault).__name__, result))
    frame = pd.DataFrame(rows, columns=list(FAULT_COLUMNS))
    frame.attrs.update(arm=arm.name, controller=controller, seed=int(seed))
    return frame
