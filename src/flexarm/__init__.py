"""flexarm — model, simulate and adaptively control single-link flexible arms.

Built on Feliu, Rattan & Brown, *A New Approach to Control Single-Link Flexible Arms,
Part III* (CMU-RI-TR-89-15, 1989). SI units throughout.

>>> import flexarm
>>> nominal = flexarm.load_arm("single-mass")
>>> ctrl = flexarm.build_controller(nominal, controller="adaptive")
>>> result = flexarm.simulate(nominal.with_tip_mass(0.142), ctrl, seed=0)

The controllers and the simulator share one compiled implementation of every block of
the closed loop (numba, cached on disk): ``ctrl.step()`` on a real arm runs the kernel
every simulation runs.
"""

from .control.design import build_controller
from .control.guard import SafetySettings
from .errors import FlexarmError
from .model.arm import Arm, Beam, Maneuver, Motor
from .model.presets import load_arm
from .sim.sensors import Sensors
from .sim.simulate import SimulationResult, simulate

__version__ = "0.1.0"

__all__ = ["Arm", "Beam", "Maneuver", "Motor", "FlexarmError", "SafetySettings", "Sensors",
           "SimulationResult",
           "build_controller", "load_arm", "simulate", "__version__"]
