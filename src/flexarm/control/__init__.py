"""Controllers: the inner motor loop, tip loops, profiles and automatic design."""

from .design import CONTROLLER_KINDS, build_controller
from .discrete import DiscreteFilter
from .minimum_phase import PAPER_TIP_PD, LeadPD, MinimumPhaseController
from .motor_loop import PAPER_MOTOR_LOOP, MotorLoop, MotorLoopDesign
from .motor_loop_design import MotorLoopResult, design_motor_loop
from .profiles import ParabolicProfile

__all__ = ["CONTROLLER_KINDS", "build_controller", "DiscreteFilter", "PAPER_TIP_PD", "LeadPD",
           "MinimumPhaseController", "PAPER_MOTOR_LOOP", "MotorLoop", "MotorLoopDesign",
           "ParabolicProfile", "MotorLoopResult", "design_motor_loop"]
