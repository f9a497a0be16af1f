"""flexarm — model, simulate and adaptively control single-link flexible arms.

Built on Feliu, Rattan & Brown, *A New Approach to Control Single-Link Flexible Arms,
Part III* (CMU-RI-TR-89-15, 1989). SI units throughout.

>>> import flexarm
>>> nominal = flexarm.load_arm("single-mass")
>>> ctrl = flexarm.build_controller(nominal, controller="adaptive")
>>> result = flexarm.simulate(nominal.with_tip_mass(0.142), ctrl, seed=0)
>>> fast = flexarm.simulate_compiled(nominal.with_tip_mass(0.142), ctrl, seed=0)  # numba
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
           "build_controller", "load_arm", "simulate", "simulate_compiled", "__version__"]


def __getattr__(name: str):
    # the compiled path imports numba (about half a second): only when asked for
    if name == "simulate_compiled":
        from .sim.compiled import simulate_compiled

        return simulate_compiled
    raise AttributeError(f"module 'flexarm' has no attribute {name!r}")
