"""The four-phase adaptive experiment of section 6.2.3 as an explicit state machine.

Phases (Fig. 17):

1. ``IDENTIFY`` — outer loop open, the arm driven by the *nominal* feedforward along
   ``θnr`` while the tip mass is estimated, until the estimate is released (consistent)
   or rejected;
2. ``RETURN`` — feedback retuned to the estimate, feedforward stopped, tip reference set
   back to the initial position: the tuned feedback brings the arm back to rest there;
3. ``MOVE`` — the real motion, open loop, under the feedforward tuned by (21);
4. ``HOLD`` — the tuned feedback holds the tip on the target.

``FourPhaseSupervisor`` only decides *when* to switch; the controller decides what each
phase does. Transitions are pure functions of the supervisor's inputs, recorded in
``transitions`` as ``(time, from_phase, to_phase, reason)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from ..errors import DesignError, describe, positive_number

__all__ = ["Phase", "SupervisorSettings", "FourPhaseSupervisor"]


class Phase(IntEnum):
    """Phases of the section 6.2.3 experiment (``REST`` before the motion starts)."""

    REST = 0
    IDENTIFY = 1
    RETURN = 2
    MOVE = 3
    HOLD = 4


@dataclass(frozen=True)
class SupervisorSettings:
    """When the supervisor switches.

    Parameters
    ----------
    rest_position_tolerance
        Phase 2 ends when every mass has stayed within this angle [rad] of the initial
        position…
    rest_time
        …for this long [s] (which bounds the mean velocity by
        ``2·rest_position_tolerance/rest_time``; velocities from (17) are too noisy to
        test sample by sample).
    return_timeout
        Phase 2 ends after this long [s] in any case (reported as a timeout).
    move_tail
        Phase 3 lasts the profile's duration plus this [s], which lets the optimal
        feedforward's stable tail (poles at ``−b_j``) die out before feedback takes over.
    """

    rest_position_tolerance: float = 5e-3
    rest_time: float = 0.1
    return_timeout: float = 3.0
    move_tail: float = 0.1

    def __post_init__(self) -> None:
        for name in ("rest_position_tolerance", "rest_time", "return_timeout", "move_tail"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)):  # no strings, None or arrays
                raise DesignError(f"supervisor.{name}: expected a finite number >= 0, got {describe(value)}")
            object.__setattr__(self, name, positive_number(f"supervisor.{name}", value,
                                                           error=DesignError, allow_zero=True))


class FourPhaseSupervisor:
    """State machine of the four-phase experiment.

    Parameters
    ----------
    settings
        Switching thresholds.
    start
        Time phase 1 begins [s].
    motion_time
        Duration of the profile [s] (phase 3 lasts ``motion_time + settings.move_tail``).
    adaptive
        ``False`` for the nominal controller, which runs only ``MOVE`` and ``HOLD``
        with its nominal tuning, starting at ``start``.
    """

    def __init__(self, settings: SupervisorSettings, *, start: float, motion_time: float,
                 adaptive: bool = True) -> None:
        self.settings = settings
        self.start = float(start)
        self.motion_time = float(motion_time)
        self.adaptive = bool(adaptive)
        self.reset()

    def reset(self) -> None:
        self.phase = Phase.REST
        self.phase_start = -math.inf
        self.transitions: list[tuple[float, Phase, Phase, str]] = []
        self._rest_since: float | None = None

    def _switch(self, t: float, phase: Phase, reason: str) -> None:
        self.transitions.append((t, self.phase, phase, reason))
        self.phase, self.phase_start = phase, t
        self._rest_since = None

    def update(self, t: float, *, estimator_done: bool = False, at_initial_rest: bool = False) -> Phase:
        """Advance the machine at time ``t``; return the phase in force from ``t`` on.

        ``estimator_done``: the payload estimate was released or rejected.
        ``at_initial_rest``: the arm is within the rest tolerances of its initial state.
        """
        if self.phase == Phase.REST and t >= self.start - 1e-12:
            if self.adaptive:
                self._switch(t, Phase.IDENTIFY, "motion starts: identification in open loop")
            else:
                self._switch(t, Phase.MOVE, "motion starts under the nominal feedforward")
        if self.phase == Phase.IDENTIFY and estimator_done:
            self._switch(t, Phase.RETURN, "payload estimate released or rejected")
        if self.phase == Phase.RETURN:
            s = self.settings
            if at_initial_rest:
                if self._rest_since is None:
                    self._rest_since = t
            else:
                self._rest_since = None
            if self._rest_since is not None and t - self._rest_since >= s.rest_time - 1e-12:
                self._switch(t, Phase.MOVE, "back at rest at the initial position")
            elif t - self.phase_start >= s.return_timeout - 1e-12:
                self._switch(t, Phase.MOVE, f"return timed out after {s.return_timeout:g} s")
        if self.phase == Phase.MOVE and t - self.phase_start >= self.motion_time + self.settings.move_tail - 1e-12:
            self._switch(t, Phase.HOLD, "motion done: tuned feedback holds the target")
        return self.phase
