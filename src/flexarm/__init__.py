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

The names below are imported when first used, so that ``import flexarm.control`` on an
arm's computer loads the model and the controllers, not the simulator.
"""

from .errors import FlexarmError
from .lazy import lazy_exports
from .version import __version__

_EXPORTS = {
    "Arm": "model.arm", "Beam": "model.arm", "Maneuver": "model.arm", "Motor": "model.arm",
    "load_arm": "model.presets", "build_controller": "control.design",
    "SafetySettings": "control.guard", "EstimatorSettings": "control.estimator_settings", "Sensors": "sim.sensors",
    "SimulationResult": "sim.simulate", "simulate": "sim.simulate",
}

__all__ = ["Arm", "Beam", "Maneuver", "Motor", "FlexarmError", "EstimatorSettings", "SafetySettings", "Sensors",
           "SimulationResult", "build_controller", "load_arm", "simulate", "__version__"]


__getattr__ = lazy_exports(__name__, globals(), _EXPORTS)


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
