"""The four-phase adaptive experiment of section 6.2.3 as an explicit state machine.

Phases (Fig. 17):

1. ``IDENTIFY`` — outer loop open, the arm driven by the *nominal* feedforward along
   ``θnr`` while the tip mass is estimated, until the estimate is released (consistent)
   or rejected;
2. ``RETURN`` — feedback retuned to the estimate, feedforward stopped, tip reference set
   back to the initial position: the tuned feedback brings the arm back to rest there;
3. ``MOVE`` — the real motion, open loop, under the feedforward tuned by (21);
4. ``HOLD`` — the tuned feedback holds the tip on the target.

The single-move adaptation (``SupervisorSettings(adaptation="single-move")``, beyond the
paper) has no phases 1 and 2: the motion starts in ``MOVE`` under the nominal tuning, the
estimate is made during it and the controller replans the rest of the move when it is
released (:mod:`flexarm.control.replanning`); ``MOVE`` then ``HOLD`` as for the nominal
controller. With ``planned_return`` (the default) phase 2 of the four-phase experiment
is a planned, smooth return from the state at the end of phase 1 instead of a step of
the tip reference back to the start (the paper's).

``FourPhaseSupervisor`` only decides *when* to switch; the controller decides what each
phase does. Transitions are pure functions of the supervisor's inputs, recorded in
``transitions`` as ``(time, from_phase, to_phase, reason)``.

The machine is the compiled block :func:`supervisor_update` over a design array
(``START … MOVE_TAIL``) and a state array (``PHASE``, ``PHASE_START``, ``REST_SINCE``,
the number of transitions, then up to ``MAX_TRANSITIONS`` rows ``(t, from, to, reason)``);
the general controller calls it from its compiled step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from ..errors import DesignError, describe, positive_number
from ..conventions import TIME_SLACK
from ..jit import Block, Layout, interpreted, jit
from ..names import ADAPTATIONS, REST_TESTS, estimator_method

__all__ = ["Phase", "SupervisorSettings", "FourPhaseSupervisor", "supervisor_update",
           "supervisor_reset", "supervisor_return_overdue", "supervisor_restart_return", "ADAPTATIONS", "REST_TESTS", "adaptation_options", "SINGLE_MOVE_RELEASE_AFTER",
           "SINGLE_MOVE_MAX_UNCERTAINTY", "SINGLE_MOVE_REFINE_TO", "SINGLE_MOVE_CONSISTENCY",
           "SINGLE_MOVE_ESTIMATOR", "SINGLE_MOVE_MAX_UNCERTAINTY_TIP_RELATION"]

#: Earliest release of the estimate in the single move [s after the motion starts]: the
#: sooner the switch, the less the nominal feedforward has drifted from ``θnr`` (the
#: estimate must still be consistent and certain to be released).
SINGLE_MOVE_RELEASE_AFTER = 0.03
#: The single move's estimator: the output-error fit of the beam's response to the motor
#: angle (:class:`~flexarm.adapt.payload_estimator.PayloadEstimator`), near the Cramér–Rao
#: bound of the sensors from the first samples of the move, where the tip relation (19) is
#: 3–4 times as uncertain (docs/single-move.md).
SINGLE_MOVE_ESTIMATOR = "output-error"
#: The single move's first release is early and rough (relative standard deviation up to
#: 40 % — 25 % with the tip relation (19), ``SINGLE_MOVE_MAX_UNCERTAINTY_TIP_RELATION`` —
#: the last 3 running estimates within ±15 %: ``(samples, tolerance)``); the
#: identification goes on, and the move is retuned and replanned again once the estimate
#: is certain to 3 % (docs/single-move.md).
SINGLE_MOVE_MAX_UNCERTAINTY = 0.4
SINGLE_MOVE_MAX_UNCERTAINTY_TIP_RELATION = 0.25
SINGLE_MOVE_CONSISTENCY = (3, 0.15)
SINGLE_MOVE_REFINE_TO = 0.03


def adaptation_options(adaptation: str, *, estimator: str = SINGLE_MOVE_ESTIMATOR) -> dict:
    """Keyword arguments of :func:`~flexarm.control.design.build_controller` for an
    adaptive general-scheme controller running ``adaptation`` (one of
    :data:`ADAPTATIONS`): ``{}`` for the paper's four phases; for the single move its
    ``estimator`` (default :data:`SINGLE_MOVE_ESTIMATOR`), the supervisor settings, the
    early, rough release for that estimator and its refinement (the consistency rule,
    :data:`SINGLE_MOVE_CONSISTENCY`, ``build_controller`` sets itself)."""
    if adaptation not in ADAPTATIONS:
        raise DesignError(f"adaptation: expected one of {', '.join(ADAPTATIONS)}, "
                          f"got {describe(adaptation)}")
    if adaptation == "four-phase":
        return {}
    rough = (SINGLE_MOVE_MAX_UNCERTAINTY_TIP_RELATION if estimator_method(estimator).tip_relation
             else SINGLE_MOVE_MAX_UNCERTAINTY)
    return {"supervisor": SupervisorSettings(adaptation="single-move"), "estimator": estimator,
            "release_after": SINGLE_MOVE_RELEASE_AFTER, "max_uncertainty": rough,
            "refine_to": SINGLE_MOVE_REFINE_TO}

REST, IDENTIFY, RETURN, MOVE, HOLD = range(5)
# design array
DESIGN = Layout("START MOTION_TIME ADAPTIVE REST_TOLERANCE REST_TIME RETURN_TIMEOUT MOVE_TAIL "
                "SINGLE_MOVE")
START, MOTION_TIME, ADAPTIVE, REST_TOLERANCE, REST_TIME, RETURN_TIMEOUT, MOVE_TAIL, SINGLE_MOVE = DESIGN
# state array: scalars, then from FIRST_ROW the transitions, MAX_TRANSITIONS rows of
# TRANSITION_ROW (time, the phase left, the phase entered, the reason)
STATE = Layout("PHASE PHASE_START REST_SINCE TRANSITIONS", tail="FIRST_ROW")
PHASE, PHASE_START, REST_SINCE, TRANSITIONS, FIRST_ROW = STATE
TRANSITION_ROW = Layout("ROW_TIME ROW_FROM ROW_TO ROW_REASON")
ROW_TIME, ROW_FROM, ROW_TO, ROW_REASON = TRANSITION_ROW
ROW_WIDTH = TRANSITION_ROW.stop   # a plain int: the kernels read it
MAX_TRANSITIONS = 16
STATE_SIZE = FIRST_ROW + TRANSITION_ROW.stop * MAX_TRANSITIONS
# reasons, by code
STARTS_IDENTIFY, STARTS_MOVE, ESTIMATE_DONE, BACK_AT_REST, RETURN_TIMED_OUT, MOTION_DONE = range(6)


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
    rest_test
        How phase 2 decides the arm is back at rest: ``"fit"`` (default) fits the beam's
        state and the sensors' offsets to the measured angles from the end of the planned
        return on, the motor angle as the beam's input, and judges the fit against the
        noise it shows (:mod:`flexarm.adapt.rest_test`; ``rest_tolerance``,
        ``ring_tolerance``, ``rest_confidence``; its verdict covers its own samples, so
        ``rest_time`` does not apply); ``"window"`` asks every mass to stay
        within ``rest_position_tolerance`` for ``rest_time`` and ``rest_periods`` (the
        paper's test with ``rest_periods=0``; a noisy sensor fails it on its noise, a
        ringing beam can pass it between two peaks).
    rest_tolerance, ring_tolerance
        ``"fit"``: at rest, every mass within ``rest_tolerance`` of the initial position
        (offset plus ring) and the tip's ring within ``ring_tolerance``, both fractions of
        the move's distance (0.02 and 0.0075: 4 and 1.5 mrad for a 200 mrad move).
    rest_confidence
        ``"fit"``: standard errors of the fit kept within the tolerances.
    rest_position_tolerance
        ``"window"``: phase 2 ends when every mass has stayed within this angle [rad] of
        the initial position…
    rest_time
        …for this long [s] (which bounds the mean velocity by
        ``2·rest_position_tolerance/rest_time``; velocities from (17) are too noisy to
        test sample by sample)…
    rest_periods
        …and for at least this many periods ``2π/ω`` of the design's slowest closed-loop
        oscillation (the controller's design poles; ``FourPhaseSupervisor(oscillation=)``),
        so that the arm still ringing in that mode with an amplitude above the tolerance
        cannot pass the test between two of its peaks. 0: ``rest_time`` alone (the
        paper's test).
    return_timeout
        Phase 2 ends after this long [s] in any case (reported as a timeout).
    move_tail
        Phase 3 lasts the profile's duration plus this [s], which lets the optimal
        feedforward's stable tail (poles at ``−b_j``) die out before feedback takes over.
    adaptation
        ``"four-phase"`` (the paper's experiment, 6.2.3) or ``"single-move"`` (adapt in
        the middle of the move and replan its rest; beyond the paper).
    planned_return
        Four phases: phase 2 follows a planned smooth return from the state at the end of
        phase 1 (default) instead of the paper's step of the reference to the start.
    keep_nominal_within
        Single move: when the released estimate is within this fraction of the nominal tip
        mass, the nominal tuning and feedforward are kept and the move is not replanned
        (the controller's events say so). The default 0.10 is the error of the estimate
        the paper's conclusion says its scheme tolerates ("the tip follow[s] the
        reference accurately even with a 10% error in the estimates of the tip mass");
        0 retunes and replans for every estimate. The four phases always retune.
    """

    rest_test: str = "fit"
    rest_tolerance: float = 0.02
    ring_tolerance: float = 0.0075
    rest_confidence: float = 2.0
    rest_position_tolerance: float = 5e-3
    rest_time: float = 0.1
    rest_periods: float = 1.0
    return_timeout: float = 2.5
    move_tail: float = 0.1
    adaptation: str = "four-phase"
    planned_return: bool = True
    keep_nominal_within: float = 0.10

    def __post_init__(self) -> None:
        if self.adaptation not in ADAPTATIONS:
            raise DesignError(f"adaptation: expected one of {', '.join(ADAPTATIONS)}, "
                              f"got {describe(self.adaptation)}")
        if self.rest_test not in REST_TESTS:
            raise DesignError(f"supervisor.rest_test: expected one of {', '.join(REST_TESTS)}, "
                              f"got {describe(self.rest_test)}")
        if not isinstance(self.planned_return, bool):
            raise DesignError(f"supervisor.planned_return: expected True or False, "
                              f"got {describe(self.planned_return)}")
        for name in ("rest_position_tolerance", "rest_time", "rest_periods", "return_timeout",
                     "move_tail", "keep_nominal_within", "rest_tolerance", "ring_tolerance",
                     "rest_confidence"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)):  # no strings, None or arrays
                raise DesignError(f"supervisor.{name}: expected a finite number >= 0, got {describe(value)}")
            object.__setattr__(self, name, positive_number(f"supervisor.{name}", value,
                                                           error=DesignError, allow_zero=True))


class FourPhaseSupervisor(Block):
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
        with its nominal tuning, starting at ``start`` (as does the single-move
        adaptation, whose controller retunes during ``MOVE``).
    oscillation
        Angular frequency [rad/s] of the design's slowest closed-loop oscillation, or
        ``None`` (no oscillatory pole): phase 2's rest test then lasts
        ``max(rest_time, rest_periods·2π/oscillation)`` (:attr:`rest_window`).
    """

    def __init__(self, settings: SupervisorSettings, *, start: float, motion_time: float,
                 adaptive: bool = True, oscillation: float | None = None) -> None:
        self.settings = settings
        self.start = float(start)
        self.motion_time = float(motion_time)
        self.adaptive = bool(adaptive)
        window = settings.rest_time
        if oscillation is not None:
            frequency = positive_number("oscillation", oscillation, error=DesignError,
                                        unit="rad/s")
            window = max(window, settings.rest_periods * 2.0 * math.pi / frequency)
        if settings.rest_test == "fit":
            window = 0.0                     # the fit's verdict covers its own samples
        #: How long phase 2's rest test lasts [s].
        self.rest_window = float(window)
        d = DESIGN.zeros()
        d[START], d[MOTION_TIME], d[ADAPTIVE] = self.start, self.motion_time, self.adaptive
        d[REST_TOLERANCE] = settings.rest_position_tolerance
        d[REST_TIME], d[RETURN_TIMEOUT] = self.rest_window, settings.return_timeout
        d[MOVE_TAIL] = settings.move_tail
        d[SINGLE_MOVE] = settings.adaptation == "single-move"
        self.parameters = d
        self.state = np.zeros(STATE_SIZE)
        self.reset()

    def reset(self) -> None:
        interpreted(supervisor_reset)(self.state)

    @property
    def phase(self) -> Phase:
        return Phase(int(self.state[PHASE]))

    @property
    def phase_start(self) -> float:
        """When the current phase began [s] (``-inf`` before the first)."""
        return float(self.state[PHASE_START])

    def _reason(self, code: int) -> str:
        return ("motion starts: identification in open loop",
                "motion starts under the nominal feedforward",
                "payload estimate released or rejected",
                "back at rest at the initial position",
                f"return timed out after {self.settings.return_timeout:g} s",
                "motion done: tuned feedback holds the target")[code]

    @property
    def transitions(self) -> list[tuple[float, Phase, Phase, str]]:
        """``(time, from_phase, to_phase, reason)`` of every switch since ``reset()``."""
        count = min(int(self.state[TRANSITIONS]), MAX_TRANSITIONS)
        rows = self.state[FIRST_ROW:FIRST_ROW + ROW_WIDTH * count].reshape(count, ROW_WIDTH)
        return [(float(t), Phase(int(a)), Phase(int(b)), self._reason(int(r)))
                for t, a, b, r in rows.tolist()]

    def update(self, t: float, *, estimator_done: bool = False, at_initial_rest: bool = False) -> Phase:
        """Advance the machine at time ``t``; return the phase in force from ``t`` on.

        ``estimator_done``: the payload estimate was released or rejected.
        ``at_initial_rest``: the arm is within the rest tolerances of its initial state.
        """
        return Phase(supervisor_update(self.parameters, self.state, float(t),
                                       bool(estimator_done), bool(at_initial_rest)))


@jit
def supervisor_reset(s):
    """Back to ``REST``, no transitions."""
    s[:] = 0.0
    s[PHASE] = REST
    s[PHASE_START] = -np.inf
    s[REST_SINCE] = np.nan


@jit
def supervisor_return_overdue(d, s, t):
    """In phase 2 for ``return_timeout`` already at ``t``: the arm has not come to rest
    (the machine moves on to phase 3 at this update)."""
    return s[PHASE] == RETURN and t - s[PHASE_START] >= d[RETURN_TIMEOUT] - TIME_SLACK


@jit
def supervisor_restart_return(s, t):
    """Phase 2 starts again at ``t``: its timer and its rest test (the recorded
    transitions are kept)."""
    s[PHASE_START], s[REST_SINCE] = t, np.nan


@jit
def _switch(s, t, phase, reason):
    count = int(s[TRANSITIONS])
    if count < MAX_TRANSITIONS:
        row = FIRST_ROW + ROW_WIDTH * count
        s[row + ROW_TIME], s[row + ROW_FROM], s[row + ROW_TO], s[row + ROW_REASON] = (
            t, s[PHASE], phase, reason)
    s[TRANSITIONS] = count + 1
    s[PHASE], s[PHASE_START], s[REST_SINCE] = phase, t, np.nan


@jit
def supervisor_update(d, s, t, estimator_done, at_initial_rest):
    """Advance the four-phase machine of 6.2.3 at ``t``; returns the phase in force
    from ``t`` on (``REST`` … ``HOLD``)."""
    if s[PHASE] == REST and t >= d[START] - TIME_SLACK:
        if d[ADAPTIVE] != 0.0 and d[SINGLE_MOVE] == 0.0:
            _switch(s, t, IDENTIFY, STARTS_IDENTIFY)
        else:
            _switch(s, t, MOVE, STARTS_MOVE)
    if s[PHASE] == IDENTIFY and estimator_done:
        _switch(s, t, RETURN, ESTIMATE_DONE)
    if s[PHASE] == RETURN:
        if at_initial_rest:
            if math.isnan(s[REST_SINCE]):
                s[REST_SINCE] = t
        else:
            s[REST_SINCE] = np.nan
        if not math.isnan(s[REST_SINCE]) and t - s[REST_SINCE] >= d[REST_TIME] - TIME_SLACK:
            _switch(s, t, MOVE, BACK_AT_REST)
        elif supervisor_return_overdue(d, s, t):
            _switch(s, t, MOVE, RETURN_TIMED_OUT)
    if s[PHASE] == MOVE and t - s[PHASE_START] >= d[MOTION_TIME] + d[MOVE_TAIL] - TIME_SLACK:
        _switch(s, t, HOLD, MOTION_DONE)
    return int(s[PHASE])
