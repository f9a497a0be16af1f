"""Which inner loop an arm gets (``[controller] motor_loop``): the paper's on the paper's
motor, else the loop designed for the arm's motor (:func:`arm_motor_loop`).
"""

from __future__ import annotations

import functools
from types import SimpleNamespace

from ..errors import DesignError, describe
from ..model.arm import MOTOR_LOOP_CHOICES, MOTOR_LOOP_KEYS, LoopCoefficients
from .motor_loop import PAPER_MOTOR_LOOP, MotorLoopDesign
from .motor_loop_response import _motor_constants, _number
from .motor_scales import MotorScales, motor_loop_for

__all__ = ["PAPER_MATCH_RTOL", "PAPER_MATCH_DAMPING", "is_paper_motor", "designed_loop", "arm_motor_loop"]


#: What an arm's inner loop is (``[controller] motor_loop``, ``build_controller(...,
#: motor_loop=...)``): ``"auto"`` (default) the paper's on the paper's motor, else the loop
#: designed for the arm's motor; ``"paper"`` the paper's ``PAPER_MOTOR_LOOP``; ``"designed"``
#: :func:`motor_loop_for` the arm's motor. Or the compensators themselves.
#: ``"auto"`` keeps the paper's loop for a motor whose :class:`MotorScales` at the period
#: are the paper motor's at 3 ms within this (relative ``g`` and ``σ``; ``β`` within
#: :data:`PAPER_MATCH_DAMPING`): the motor 6.1.1 designed it for, as the presets and the
#: examples give it and as ``flexarm identify`` finds it — from the 40-lump example
#: beam's log it finds ``J`` 8.7 % high and ``V`` 3.5× the true one (``β`` 0.0215 for
#: 0.0066), and the loop designed for that motor made the adaptive estimate at 162 g
#: inconsistent (rejected), where the paper's loop, and the loop designed for the true
#: motor, give 162 g.
PAPER_MATCH_RTOL = 0.10
#: ``β = V T/J`` within this of the paper motor's (0.0066; ``β ≪ 1`` barely acts on the loop).
PAPER_MATCH_DAMPING = 0.02


def _paper_scales() -> MotorScales:
    from ..model.presets import paper_motor

    return MotorScales.of(paper_motor(), PAPER_MOTOR_LOOP.period)


def is_paper_motor(motor, period: float = PAPER_MOTOR_LOOP.period) -> bool:
    """Whether ``motor`` sampled at ``period`` is, for the inner loop, the paper's motor at
    3 ms (:data:`PAPER_MATCH_RTOL`)."""
    own, paper = MotorScales.of(motor, period), _paper_scales()
    return (abs(own.gain / paper.gain - 1.0) <= PAPER_MATCH_RTOL
            and abs(own.saturation / paper.saturation - 1.0) <= PAPER_MATCH_RTOL
            and abs(own.damping - paper.damping) <= PAPER_MATCH_DAMPING)


@functools.lru_cache(maxsize=32)
def _designed_loop(inertia: float, viscous: float, torque: float, limit: float,
                   period: float) -> MotorLoopDesign:
    motor = SimpleNamespace(inertia=inertia, viscous_friction=viscous, torque_constant=torque,
                            current_limit=limit)
    return motor_loop_for(motor, period=period).design


def designed_loop(motor, period: float = PAPER_MOTOR_LOOP.period) -> MotorLoopDesign:
    """:func:`motor_loop_for`'s design for ``motor`` at ``period`` (its compensators only;
    the last few are kept, so that the repeated builds of a study design it once)."""
    inertia, viscous, torque, limit = _motor_constants(motor)
    return _designed_loop(inertia, viscous, torque, limit,
                          _number("period", period, positive=True))


def arm_motor_loop(motor, choice="auto", period: float | None = None) -> MotorLoopDesign:
    """The inner loop of an arm with ``motor``: ``choice`` (:data:`MOTOR_LOOP_CHOICES`, a
    :class:`MotorLoopDesign`, or :class:`~flexarm.model.arm.LoopCoefficients`) at ``period`` [s]
    (default: the given design's, else 3 ms).

    Raises
    ------
    DesignError
        On an unknown choice, the paper's loop asked at another period than its 3 ms, or
        a given design at another period than ``period``.
    """
    if isinstance(choice, LoopCoefficients):     # an arm file's, run at ``period``
        choice = MotorLoopDesign(**{key: getattr(choice, key) for key in MOTOR_LOOP_KEYS},
                                 period=PAPER_MOTOR_LOOP.period if period is None else period)
    if isinstance(choice, MotorLoopDesign):
        if period is not None and abs(choice.period - period) > 1e-12 * period:
            raise DesignError(f"period: the given motor_loop runs at {choice.period:g} s; "
                              f"expected the same period, got {describe(period)} s")
        return choice
    if choice not in MOTOR_LOOP_CHOICES:
        raise DesignError(f"motor_loop: expected one of {', '.join(MOTOR_LOOP_CHOICES)} or a "
                          f"MotorLoopDesign, got {describe(choice)}")
    paper_period = PAPER_MOTOR_LOOP.period
    period = paper_period if period is None else _number("period", period, positive=True)
    at_paper_period = abs(period - paper_period) <= 1e-12 * paper_period
    if choice == "paper" or (choice == "auto" and at_paper_period and is_paper_motor(motor)):
        if not at_paper_period:
            raise DesignError(f"period: the paper's motor_loop runs at {paper_period:g} s; "
                              f"expected that period, or motor_loop = \"designed\" for "
                              f"{period:g} s, got {describe(period)} s")
        return PAPER_MOTOR_LOOP
    return designed_loop(motor, period)
