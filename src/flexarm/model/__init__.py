"""Arm models: the beam submodel (1), the motor submodel (2)–(3) and presets."""

from .arm import Arm, Beam, Maneuver, Motor
from .presets import PRESETS, load_arm

__all__ = ["Arm", "Beam", "Maneuver", "Motor", "PRESETS", "load_arm"]
