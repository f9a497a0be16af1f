"""Choose and build a tip-position controller for an arm (``build_controller``)."""

from __future__ import annotations

from ..adapt.payload_estimator import ESTIMATOR_METHODS, PayloadEstimator
from ..errors import DesignError, describe
from ..model.arm import Arm, Maneuver
from .minimum_phase import PAPER_TIP_PD, LeadPD, MinimumPhaseController
from .motor_loop import PAPER_MOTOR_LOOP, MotorLoop, MotorLoopDesign
from .profiles import ParabolicProfile

__all__ = ["build_controller", "CONTROLLER_KINDS"]

CONTROLLER_KINDS = ("nominal", "adaptive")


def build_controller(arm: Arm, controller: str = "adaptive", *, maneuver: Maneuver | None = None,
                     start: float = 0.1, initial_angle: float = 0.0, settle_time: float = 1.0,
                     estimator: str = "double-integration", release_after: float = 0.15,
                     motor_loop: MotorLoopDesign = PAPER_MOTOR_LOOP, pd: LeadPD = PAPER_TIP_PD,
                     friction_sign: str = "velocity-or-demand"):
    """Design a controller for the *nominal* ``arm``.

    Parameters
    ----------
    arm
        The nominal arm (its tip mass is what the nominal controller assumes).
    controller
        ``"nominal"`` (fixed tuning) or ``"adaptive"`` (estimate the payload, retune).
    maneuver
        The tip motion; defaults to ``arm.maneuver``.
    start
        Time the motion starts [s] (the arm rests before).
    initial_angle
        Tip angle at rest before the motion [rad]; the move goes to
        ``initial_angle + maneuver.distance``.
    settle_time
        Time after the motion included in the controller's ``horizon`` [s].
    estimator
        Payload estimator of 5.1: ``"double-integration"`` (19, the paper's choice for
        the single-mass arm), ``"acceleration"`` (18) or ``"intermediate"``.
    release_after
        Identification time after the motion starts [s] (0.15 in the paper).
    motor_loop, pd
        Inner-loop compensators (Fig. 3) and tip PD (27).
    friction_sign
        Friction compensation at rest, see :mod:`flexarm.control.motor_loop`.

    Returns
    -------
    MinimumPhaseController
        For minimum-phase arms (section 4.1).
    """
    if controller not in CONTROLLER_KINDS:
        raise DesignError(f"controller: expected one of {', '.join(CONTROLLER_KINDS)}, got {describe(controller)}")
    if estimator not in ESTIMATOR_METHODS:
        raise DesignError(f"estimator: expected one of {', '.join(ESTIMATOR_METHODS)}, got {describe(estimator)}")
    maneuver = maneuver if maneuver is not None else arm.maneuver
    if maneuver is None:
        raise DesignError(f"arm {arm.name!r}: no maneuver given and the arm has no default maneuver")
    if not arm.is_minimum_phase():
        raise DesignError(
            f"arm {arm.name!r} is non-minimum phase (tip zeros "
            f"{describe(arm.non_minimum_phase_zeros().round(4).tolist())}); the general scheme "
            "of section 4.2 is not available yet"
        )
    profile = ParabolicProfile(distance=maneuver.distance, duration=maneuver.duration, start=start,
                               initial=initial_angle)
    loop = MotorLoop(arm, motor_loop, friction_sign=friction_sign)
    payload = None
    if controller == "adaptive":
        payload = PayloadEstimator(arm, period=loop.period, start=start, method=estimator,
                                   release_after=release_after)
    return MinimumPhaseController(arm, profile, loop, pd=pd, adaptive=controller == "adaptive",
                                  estimator=payload, settle_time=settle_time)
