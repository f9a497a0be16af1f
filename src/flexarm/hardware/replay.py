"""A run replayed: ``step()`` over a run log gives the commands the run logged, bit for bit.

The controller's computation depends only on what it was given — ``(t_k, θm, Θ)`` at each
sample, NaN for a sample that did not come — never on when: so a freshly built
controller of the same kind and options, reset and stepped over the logged rows, returns
the logged ``current_command_A`` exactly (the CSV log keeps every float at full
precision). A difference means the log was not written by this controller, or that the
controller's result depends on something outside its inputs.
"""

from __future__ import annotations

import numpy as np

from ..analysis.run_log import RunLog, read_run_log

__all__ = ["replay"]


def replay(controller, log: RunLog | str) -> np.ndarray:
    """The currents ``controller`` returns over ``log``'s samples (after ``reset()``).

    Parameters
    ----------
    controller
        Built as for the run (same arm, kind and options).
    log
        A :class:`~flexarm.analysis.run_log.RunLog` or the path of one (read with
        missing samples allowed).
    """
    if not isinstance(log, RunLog):
        log = read_run_log(log, controller.arm.n if getattr(controller, "reduction", None) is None
                           else controller.reduction.indices.size, period=controller.period,
                           missing=True)
    controller.reset()
    currents = np.empty(len(log))
    for k in range(len(log)):
        currents[k] = controller.step(float(log.t[k]), float(log.motor_angle[k]),
                                      log.mass_angles[k])
    return currents
