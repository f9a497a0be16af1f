"""Checks of an inner loop against a move and the sample period (the design report):
:func:`inner_loop_check` (its steps' overshoot and settling time) and
:func:`period_advice` (the period the beam and the motor ask for).
"""

from __future__ import annotations

import math

from .motor_loop import PAPER_MOTOR_LOOP, MotorLoopDesign
from .motor_loop_response import DEFAULT_AMPLITUDES, _check_design, _motor_constants, _number, step_metrics
from .motor_scales import PAPER_SATURATION_RATIO, MotorScales

__all__ = ["LOOP_OVERSHOOT_WARNING", "LOOP_SETTLING_FRACTION", "BEAM_PHASE_PER_SAMPLE",
           "PERIOD_ADVICE_FACTOR", "inner_loop_check", "period_advice"]


#: The design report warns when the inner loop's steps overshoot more than this …
LOOP_OVERSHOOT_WARNING = 0.05
#: … or settle (1 %) slower than this fraction of the move's duration.
LOOP_SETTLING_FRACTION = 0.25
#: Largest phase [rad] the beam's fastest design mode may turn through in one outer-loop
#: period (8 samples per cycle; the paper's two-mass arm: 40 rad/s × 6 ms = 0.24 rad).
BEAM_PHASE_PER_SAMPLE = math.pi / 4.0
#: A slower period is suggested once it is at least this many times the one in use, a
#: faster one for the motor once the one in use is this many times too long.
PERIOD_ADVICE_FACTOR = 2.0
#: Relative slack of those comparisons (the paper's motor as the presets give it, in
#: lbf·in, has ``T_m`` = 3 ms to 4e-7: 6 ms is twice it)
_ADVICE_SLACK = 1e-3


def inner_loop_check(design: MotorLoopDesign, motor, *, distance: float, duration: float) -> dict:
    """The inner loop's steps against the move: a step in the linear regime (``σ/10``,
    :class:`MotorScales`) and one of the whole move ``distance`` [rad] (saturated), each
    recorded over ``max(0.6 s, 2·duration)``.

    Returns
    -------
    dict
        ``overshoot`` (largest, relative), ``settling_time_s`` (largest 1 % settling time,
        ``inf`` if a step does not settle), ``move_duration_s`` and ``warnings``: a text
        for an overshoot above :data:`LOOP_OVERSHOOT_WARNING` or a settling time above
        :data:`LOOP_SETTLING_FRACTION` of the move, each with what to do (empty when
        neither).
    """
    design = _check_design(design)
    distance = abs(_number("distance", distance, nonzero=True))
    duration = _number("duration", duration, positive=True)
    scales = MotorScales.of(motor, design.period)
    steps = (0.1 * scales.saturation, distance)
    settling, overshoots = step_metrics(design, motor, steps, duration=max(0.6, 2.0 * duration))
    worst_overshoot, worst_settling = max(overshoots), max(settling)
    designed = design != PAPER_MOTOR_LOOP
    remedy = ("a longer move (maneuver duration), more current (current_limit) or torque "
              "(a gear_ratio), or a shorter [controller] period" if designed else
              "the loop designed for this motor: [controller] motor_loop = \"designed\" "
              "(flexarm design ARM --write-loop writes it into the arm file)")
    warnings = []
    if worst_overshoot > LOOP_OVERSHOOT_WARNING:
        warnings.append(f"the inner loop overshoots {100 * worst_overshoot:.3g} % on motor steps "
                        f"(above {100 * LOOP_OVERSHOOT_WARNING:g} %); use {remedy}")
    if not worst_settling <= LOOP_SETTLING_FRACTION * duration:
        took = ("does not settle" if not math.isfinite(worst_settling)
                else f"settles in {worst_settling * 1e3:.0f} ms")
        warnings.append(f"the inner loop {took} on a {distance:g} rad step, slower than "
                        f"{LOOP_SETTLING_FRACTION:g} of the {duration:g} s move; use {remedy}")
    return {"overshoot": worst_overshoot, "settling_time_s": worst_settling,
            "move_duration_s": duration, "warnings": warnings}


def period_advice(motor, period: float, *, beam_frequency: float, outer_ratio: int = 1,
                  largest_step: float = DEFAULT_AMPLITUDES[-1]) -> dict:
    """Which period the motor and the beam's modes ask for (section 6.1.1, 6.2).

    * The motor: at the period ``T_m = √(r J/(K i_max ρ₀))`` the largest design step ``r``
      is ``ρ₀`` (:data:`PAPER_SATURATION_RATIO`) saturation angles, where the paper's
      motor is at 3 ms: the loop's linear and saturated regimes settle alike. A period
      much shorter leaves the settling to the amplifier (no faster); one much longer
      leaves it to the sampling (slower than the motor could).
    * The beam: its fastest mode of the design ``ω`` must turn through at most
      :data:`BEAM_PHASE_PER_SAMPLE` per outer-loop period, ``T_b = π/(4 ω outer_ratio)``.

    Returns
    -------
    dict
        ``period_s``, ``motor_period_s`` (``T_m``), ``beam_period_s`` (``T_b``) and
        ``advice``: ``None`` if the period fits, else a text saying that the beam's modes
        need a faster period (``T > T_b``), that the motor would settle faster at one
        (``T ≥ 2 T_m``), or that a slower one is allowed (``min(T_m, T_b) ≥ 2 T``).
    """
    period = _number("period", period, positive=True)
    beam_frequency = _number("beam_frequency", beam_frequency, positive=True)
    inertia, _, torque, limit = _motor_constants(motor)
    motor_period = math.sqrt(abs(largest_step) * inertia / (torque * limit * PAPER_SATURATION_RATIO))
    beam_period = BEAM_PHASE_PER_SAMPLE / (beam_frequency * outer_ratio)
    advice = None
    if period > beam_period * (1 + 1e-9):
        advice = (f"the beam's design modes (up to {beam_frequency:.4g} rad/s) need a faster "
                  f"period: at most {beam_period * 1e3:.3g} ms ([controller] period)")
    elif period >= PERIOD_ADVICE_FACTOR * motor_period * (1 - _ADVICE_SLACK):
        advice = (f"the motor would settle faster at a shorter period, about "
                  f"{motor_period * 1e3:.3g} ms ([controller] period)")
    elif min(motor_period, beam_period) >= PERIOD_ADVICE_FACTOR * period * (1 - _ADVICE_SLACK):
        advice = (f"the motor and the beam allow a slower period, up to about "
                  f"{min(motor_period, beam_period) * 1e3:.3g} ms ([controller] period)")
    return {"period_s": period, "motor_period_s": motor_period, "beam_period_s": beam_period,
            "advice": advice}
