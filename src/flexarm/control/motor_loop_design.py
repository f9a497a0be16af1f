"""Optimal design of the inner motor-position loop of Fig. 3 (section 6.1.1).

Section 6.1.1 of Feliu, Rattan & Brown (CMU-RI-TR-89-15) designs the forward and
feedback compensators of the motor loop, ``A(z)`` and ``B(z)``, by minimising "the
settling time (considering an error less than 1 %) of the response of the motor to step
commands in the motor angle reference input", taking "the saturation limit of the current
amplifier" into account; section 3 asks for a response "without any overshoot". This
module rebuilds that optimisation.

The loop at sample ``k`` (period ``T``)::

    w[k] = θmr[k] − (b0 θm[k] + b1 θm[k−1])           B(z) = b0 + b1 z⁻¹, B(1) = 1
    i[k] = a0 w[k] + a1 w[k−1]                         A(z) = a0 + a1 z⁻¹
    i[k] ← min(max(i[k], −i_max), i_max)               amplifier saturation
    applied on [(k+1)T, (k+2)T)                        one-sample computational delay

around the motor after the friction and coupling compensation (4), i.e. (5)::

    θm(s)/i(s) = (K/J) / (s (s + V/J)).

:func:`motor_step_response` simulates it exactly at the samples (the zero-order-hold
discretisation of (5) is exact for a piecewise-constant current), :func:`settling_time`
and :func:`overshoot` measure a step, and :func:`design_motor_loop` chooses ``a0, a1, b0``
(``b1 = 1 − b0``) that minimise the worst settling time over several step amplitudes,
subject to no overshoot and a stable linear loop. The paper's design is evaluated with
the same measures so the two can be compared (see ``docs/motor-loop.md``).

Modules: :mod:`~flexarm.control.motor_loop_response` (the loop's steps and measures),
:mod:`~flexarm.control.motor_loop_optimum` (the optimisation),
:mod:`~flexarm.control.motor_scales` (the loop for any motor in its own scales),
:mod:`~flexarm.control.motor_loop_choice` (which loop an arm gets) and
:mod:`~flexarm.control.motor_loop_checks` (the design report's checks); this module is
their public import path.
"""

from __future__ import annotations

from ..model.arm import MOTOR_LOOP_CHOICES
from .motor_loop_response import (DEFAULT_AMPLITUDES, loop_bandwidth, loop_poles, motor_step_response,
                                  overshoot, settling_time, step_metrics)
from .motor_loop_optimum import DEFAULT_BOUNDS, MotorLoopResult, design_motor_loop
from .motor_scales import OPTIMUM_SHAPE, MotorScales, motor_loop_for
from .motor_loop_choice import arm_motor_loop, designed_loop, is_paper_motor
from .motor_loop_checks import inner_loop_check, period_advice

__all__ = ["DEFAULT_AMPLITUDES", "DEFAULT_BOUNDS", "MotorLoopResult", "motor_step_response",
           "settling_time", "overshoot", "loop_poles", "step_metrics", "design_motor_loop",
           "loop_bandwidth", "MotorScales", "motor_loop_for", "OPTIMUM_SHAPE",
           "MOTOR_LOOP_CHOICES", "is_paper_motor", "designed_loop", "arm_motor_loop",
           "inner_loop_check", "period_advice"]
