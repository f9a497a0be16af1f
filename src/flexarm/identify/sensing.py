"""A controller designed on an identified model, run on a finer simulated plant measured
at the model's points.

On the real arm nothing is needed: the controller reads the sensors the model was
identified from. In simulation the plant may have more masses than the model (a
distributed beam lumped into 40 masses, identified as a two-mass model from its hub and
two sensors): :func:`measured_on` tells :func:`flexarm.simulate` which of the plant's
masses the controller's angles are, exactly as a reduced design does
(``controller.reduction``, a :class:`~flexarm.model.reduction.ReducedModel` whose
``arm`` is the identified model and ``full`` the plant; a payload adds to both tip
masses, so estimates are reported as tip masses of the plant).
"""

from __future__ import annotations

import numpy as np

from ..errors import ModelError
from ..model.arm import Arm
from ..model.reduction import ReducedModel, measurement_points

__all__ = ["measured_on"]


def measured_on(controller, plant: Arm, positions):
    """``controller`` (designed on its own arm of ``k`` masses, without a reduction) set to
    measure ``plant`` at the radii ``positions`` [m] (those of ``k`` of its masses, the tip
    last); returned for convenience.

    Raises
    ------
    ModelError
        If ``positions`` are not ``k`` of the plant's masses' radii, or the controller
        already measures through a reduction of its own.
    """
    if getattr(controller, "reduction", None) is not None:
        raise ModelError("controller: it already measures through a reduced design model; "
                         "expected one designed on the identified arm itself")
    model = controller.arm
    indices = measurement_points(plant, model.n, positions)
    measurement = np.zeros((model.n, plant.n))
    measurement[np.arange(model.n), indices] = 1.0
    measurement.setflags(write=False)
    points = np.asarray(positions, dtype=float).copy()
    points.setflags(write=False)
    controller.reduction = ReducedModel(full=plant, arm=model, positions=points,
                                        indices=indices, measurement=measurement,
                                        tip_offset=float(plant.tip_mass - model.tip_mass))
    return controller
