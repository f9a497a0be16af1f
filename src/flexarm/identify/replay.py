"""The model driven by a logged current: the plant of :mod:`flexarm.sim.plant` (stick–slip
friction and all) integrated over the log's sample intervals with the current the
controller commanded.

A run log's ``current_command_A`` at row ``k`` is the current the controller returned at
``t_k``; it acts from ``t_{k+1}`` to ``t_{k+2}`` (the one-sample delay of Fig. 3, as
:func:`flexarm.simulate` applies it), so the interval ``[t_k, t_{k+1})`` is driven by the
command of row ``k − 1`` and the first interval by none (0 A). The arm starts at rest
(the motor stuck) at the state given. This is the one implementation of "the model on
the logged current" that the fit (:mod:`.fit`) and the validation (:mod:`.validation`)
use; it calls the simulator's own plant kernel (:func:`flexarm.sim.plant.advance`).
"""

from __future__ import annotations

import numpy as np

from ..errors import SimulationError
from ..jit import jit
from ..model.arm import Arm
from ..sim.plant import STICK, Plant, advance, work_arrays

__all__ = ["applied_current", "Replay"]


def applied_current(command: np.ndarray) -> np.ndarray:
    """The current over each sample interval: the command one sample earlier (0 first)."""
    command = np.asarray(command, dtype=float)
    return np.concatenate([[0.0], command[:-1]])


@jit
def _replay(pt, x, regime, current, out, events, counts, work):
    """Record ``x`` at every sample into ``out`` (θm, then the masses' angles) and
    integrate the interval after it with ``current``; the number of samples done (less
    than all after a friction storm)."""
    samples = current.size
    n = out.shape[1] - 1
    for k in range(samples):
        out[k, 0] = x[0]
        for i in range(n):
            out[k, 1 + i] = x[2 + i]
        if k + 1 < samples:
            counts[0] = 0
            if not advance(pt, x, regime, current[k], 0.0, events, counts, work):
                return k + 1
    return samples


class Replay:
    """The angles of ``arm`` driven by ``current`` over intervals of ``period``.

    Parameters
    ----------
    arm
        The model.
    current
        The current over each interval ``[t_k, t_{k+1})`` [A]
        (:func:`applied_current` of a log's commands), shape ``(N,)``.
    period
        The sample period [s].
    motor_angle
        The motor angle at the first sample [rad]; the arm is at rest and undeflected
        there unless ``mass_angles`` are given.
    mass_angles
        The masses' angles at the first sample [rad] (at rest).
    max_step
        The plant's largest integration step [s] (:class:`~flexarm.sim.plant.Plant`).

    Attributes
    ----------
    angles
        ``(N, n + 1)``: ``θm`` then ``θ_1 … θ_n`` at every sample [rad].
    """

    def __init__(self, arm: Arm, current, period: float, *, motor_angle: float = 0.0,
                 mass_angles=None, max_step: float = 2.5e-4) -> None:
        current = np.ascontiguousarray(current, dtype=float)
        plant = Plant(arm, max_step=max_step)
        tables = plant.tables(period)
        state = plant.initial_state(motor_angle, mass_angles)
        x = state.x.copy()
        regime = np.array([STICK, 0], dtype=np.int64)
        out = np.empty((current.size, arm.n + 1))
        events = np.empty((8 * tables.steps + 8, 2))
        done = _replay(tables, x, regime, current, out, events, np.zeros(1, dtype=np.int64),
                       work_arrays(x.size))
        if done < current.size:
            raise SimulationError(f"friction model: more than 8 stick/slip transitions in one "
                                  f"step near t={done * period:.6f} s; reduce max_step")
        self.angles = out
