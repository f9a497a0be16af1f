"""Controllers: the inner motor loop, tip loops, profiles and automatic design.

Names are imported on first use (``flexarm.adapt`` and ``flexarm.control`` use each
other's modules, so neither package imports the other's eagerly).
"""

from ..lazy import lazy_exports

_EXPORTS = {
    "CONTROLLER_KINDS": "design", "build_controller": "design", "DiscreteFilter": "discrete",
    "EstimatorSettings": "estimator_settings",
    "PAPER_TIP_PD": "minimum_phase", "LeadPD": "minimum_phase",
    "MinimumPhaseController": "minimum_phase", "PAPER_MOTOR_LOOP": "motor_loop",
    "MotorLoop": "motor_loop", "MotorLoopDesign": "motor_loop",
    "MotorLoopResult": "motor_loop_design", "design_motor_loop": "motor_loop_design",
    "motor_loop_for": "motor_loop_design", "MotorScales": "motor_loop_design",
    "ParabolicProfile": "profiles",
}

__all__ = list(_EXPORTS)


__getattr__ = lazy_exports(__name__, globals(), _EXPORTS)
