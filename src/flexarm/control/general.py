"""The general tip-position scheme, section 4.2 (Figs. 5 and 8), with the four-phase
adaptive experiment of section 6.2.3.

Two rates: the inner motor loop (Fig. 3) runs at ``period`` (3 ms); the outer tip loop
at ``outer_ratio × period`` (6 ms in the paper) and holds its output ``θmr`` between its
samples. The outer loop combines

- the feedforward (21) ``θ̂mr = θ̂'mr + m̂_n θ̂''mr``, the tip reference ``θnr`` (9) and
  the mass references (22), all precomputed exactly once on the outer grid
  (:class:`~flexarm.control.feedforward.Feedforward`);
- the feedback (13)–(14), ``θmr = θ̂mr + Λ1 (Θr − Θ) + Λ2 (Θr' − Θ')``, with the mass
  velocities by the backward difference (17) at the outer period.

As in the paper's experiment, the motion runs in open loop (feedforward only) and the
feedback works while the arm rests at a position. The adaptive controller runs the
phases of :class:`~flexarm.adapt.supervisor.FourPhaseSupervisor`: identify with the
nominal feedforward while (18) estimates the tip mass, return to the start under the
retuned feedback, move under the retuned feedforward, hold under the retuned feedback.
The nominal controller moves under the nominal feedforward and holds under the nominal
feedback (phases ``MOVE`` and ``HOLD`` only).

Fail-safe (issue 6): ``step()`` first screens the measurements with a
:class:`~flexarm.control.guard.MeasurementGuard` (the rule is in that module). A bad
value is replaced by the channel's last good one; after ``max_bad_samples`` bad samples
in a row the controller falls back — ``"rest"``: the inner loop holds the motor at its
last good angle, the supervisor stops (its phase stays where it was), and the tip and
motor references report that angle; ``"nominal"``: the nominal gains and tip-mass model
come back, the estimator stops (an identification in progress ends as if rejected, so
the experiment goes on with nominal tuning). The released or rejected estimate is
recorded as an event; ``events`` and ``bad_samples`` report what happened since
``reset()``.

The whole step is the compiled block :func:`general_step` (guard, estimator (18),
supervisor, outer loop (13)–(17) with the feedforward (21), motor loop), which
``step()`` and the simulator both call. The retuning at the switch to phase 2 needs
python-control: when the estimate is released the kernel stops and asks for the gains
(:meth:`GeneralController.service`), then resumes the same sample.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..adapt.payload_estimator import (ESTIMATE, HAS_ESTIMATE, HAS_RUNNING, REJECTED,
                                       RESIDUAL_STD,
                                       REJECTED_VALUE, UNCERTAINTY, RELEASED_AT, RUNNING, S_SCALARS,
                                       PayloadEstimator, estimator_conclude, estimator_done,
                                       estimator_refined,
                                       estimator_update)
from ..adapt.retune import RETUNE_METHODS, retune
from ..adapt.supervisor import (HOLD, IDENTIFY, MOVE, PHASE, PHASE_START, RETURN,
                                RETURN_TIMEOUT, REST_TOLERANCE, FourPhaseSupervisor, Phase,
                                SupervisorSettings, supervisor_restart_return,
                                supervisor_return_overdue, supervisor_update)
from . import replanning
from .motor_loop import (COMPENSATION, H, H_MOTOR, K as TORQUE_CONSTANT,
                         LIMIT as CURRENT_LIMIT, PREVIOUS_MOTOR, PREVIOUS_W)
from ..conventions import COUNT_SLACK, FINAL_WINDOW
from ..determinism import one_blas_thread
from ..errors import DesignError, describe
from ..jit import Layout, inline, jit, part, view
from ..model.arm import Arm
from .controller import (DESIGN_PREFIX, GUARD_NOMINAL, GUARD_REST, GUARD_WAIT, STATE_PREFIX,
                         STATUS_PYTHON, D_ESTIMATOR, D_FILTER, D_GUARD, D_MOTOR, D_OWN,
                         S_ESTIMATOR, S_FILTER, S_GUARD, S_MOTOR, S_OWN, Controller,
                         guard_entry, output_ok)
from .feedback import FeedbackDesign, closed_loop_poles, lqr_design
from .feedforward import Feedforward
from .guard import (ESTIMATE_REFINED, ESTIMATE_RELEASED, EVENT_ESTIMATE, EVENT_KEPT_WITHIN,
                    EVENT_UNCERTAINTY, HAS_REST_ANGLE, READY, REST_ANGLE, MeasurementGuard,
                    SafetySettings, guard_rest_current, guard_screened, log_estimate,
                    log_friction_estimated, log_observer_abandoned, log_refined, log_status)
from .measurement_filter import MeasurementFilter, filter_measurements
from .motor_inverse import preview_command
from .motor_loop import MotorLoop, MotorLoopDesign, motor_loop_step
from .profiles import QuasiParabolicProfile
from ..adapt.friction_estimate import coulomb_friction
from ..adapt.rest_test import AT_REST, RestTest, rest_check, rest_record, rest_restart
from .sampled_loop import (STABILITY_MARGIN, GeneralSchemeLoop, general_scheme_noise_gain,
                           tune_on_sampled_loop)

__all__ = ["GeneralController", "general_step"]

#: How the feedback is retuned for the estimate: (35)–(36) ``"law"``, pole placement
#: ``"poles"`` (5.2.2), a new LQR design (13) for the estimated arm ``"lqr"``, the one of
#: those two whose loop makes the least current noise ``"auto"``, or re-tuning on the
#: sampled loop ``"sampled"``.
GENERAL_RETUNE_METHODS = RETUNE_METHODS + ("lqr", "auto", "sampled")

# own design scalars; parts after the common ones

OWN_DESIGN = Layout("ADAPTIVE NOMINAL_MASS PERIOD OUTER_RATIO OUTER_PERIOD INITIAL TARGET "
                    "LAST_INDEX SINGLE PLANNING HISTORY_ROWS KEEP_NOMINAL REFINE_RETURN "
                    "NOISY_GATE REST_FIT")
(ADAPTIVE, NOMINAL_MASS, PERIOD, OUTER_RATIO, OUTER_PERIOD, INITIAL, TARGET, LAST_INDEX,
 SINGLE, PLANNING, HISTORY_ROWS, KEEP_NOMINAL, REFINE_RETURN, NOISY_GATE, REST_FIT) = OWN_DESIGN
DESIGN = Layout("D_SUPERVISOR D_TIP D_FREE D_COEFFICIENT D_COMMAND_FREE D_COMMAND_COEFFICIENT "
                "D_NOMINAL_GAINS D_REST", after=DESIGN_PREFIX)
(D_SUPERVISOR, D_TIP, D_FREE, D_COEFFICIENT, D_COMMAND_FREE, D_COMMAND_COEFFICIENT,
 D_NOMINAL_GAINS, D_REST) = DESIGN
# own state scalars (the signals among them); parts after the common ones
OWN_STATE = Layout("TIP_MASS_MODEL COUNT HAS_PREVIOUS MOTOR_REFERENCE FEEDFORWARD TIP_REFERENCE "
                   "PHASE_SIGNAL RUNNING_ESTIMATE ESTIMATING ABANDONED RESUME CLEAN RETUNED "
                   "PENDING_READY PLAN_ACTIVE PLAN_LENGTH PLAN_START FRICTION_PART "
                   "HISTORY_COUNT SWITCH_INDEX REFINING DEFERRED SWITCH_ESTIMATE "
                   "SWITCH_UNCERTAINTY OBSERVER_OFF PLAN_SETTLED COULOMB_LAST COULOMB_BEFORE "
                   "COULOMB_EXCESS")
(TIP_MASS_MODEL, COUNT, HAS_PREVIOUS, MOTOR_REFERENCE, FEEDFORWARD, TIP_REFERENCE,
 PHASE_SIGNAL, RUNNING_ESTIMATE, ESTIMATING, ABANDONED, RESUME, CLEAN, RETUNED,
 PENDING_READY, PLAN_ACTIVE, PLAN_LENGTH, PLAN_START, FRICTION_PART, HISTORY_COUNT,
 SWITCH_INDEX, REFINING, DEFERRED, SWITCH_ESTIMATE, SWITCH_UNCERTAINTY,
 OBSERVER_OFF, PLAN_SETTLED, COULOMB_LAST, COULOMB_BEFORE, COULOMB_EXCESS) = OWN_STATE
# own parts: the supervisor, the gains in force and pending, the previous angles and the
# velocities; the replanning's parts (issue 13): observer (x̂, the last two applied
# currents), its model (Φ, Γ, L), the history of the identification, the x̂ it started
# from, the plan; the plan's predicted states and the gain of the LQ feedback about them;
# the rest test
STATE = Layout("S_SUPERVISOR S_GAINS S_PENDING S_PREVIOUS S_VELOCITY "
               "S_OBSERVER S_OBSERVER_MODEL S_HISTORY S_HISTORY_START S_PLAN "
               "S_PLAN_STATES S_TRACKING_GAIN S_REST", after=STATE_PREFIX)
(S_SUPERVISOR, S_GAINS, S_PENDING, S_PREVIOUS, S_VELOCITY,
 S_OBSERVER, S_OBSERVER_MODEL, S_HISTORY, S_HISTORY_START, S_PLAN,
 S_PLAN_STATES, S_TRACKING_GAIN, S_REST) = STATE
# S_OBSERVER: the last two applied currents, then x̂ from OBSERVER_X
OBSERVER = Layout("CURRENT_LAST CURRENT_BEFORE", tail="OBSERVER_X")
CURRENT_LAST, CURRENT_BEFORE, OBSERVER_X = OBSERVER
#: A row of the identification's history: the applied current less its Coulomb part (the
#: observer's input), θm, Θ (n), then that Coulomb part (the friction estimate's).
HISTORY_WIDTH = 3
#: Single move with a refinement to come: an estimate released this many of its standard
#: deviations or fewer from the band ``keep_nominal_within`` about the nominal tip mass
#: waits for the refinement before anything is switched.
SIGNIFICANCE = 2.0
#: …and, with the tip relation (19) and the fit's residuals above this [rad] (a noisy
#: tip sensor, whose early estimates (19) are biased: 23 g ± 24 % for 54 g at 1 mrad),
#: until its relative standard deviation is within :data:`NOISY_UNCERTAINTY`. (Not with
#: the output-error estimator, whose early estimates and spread are its fit's own.)
EARLY_NOISE, NOISY_UNCERTAINTY = 5e-4, 0.12
#: The hedged plan (``PlanSettings.hedge_weight``) serves ``m̂(1 ∓ u)`` with ``u`` at most
#: this: the lighter arm keeps a tip mass of at least 0.4 m̂.
HEDGE_SPREAD_LIMIT = 0.6
#: Phase 2 abandons the observer at its timeout only if the sensor noise the estimator's
#: fit shows (its residuals' standard deviation) is within this fraction of the rest
#: tolerance: noisier, the rest test itself fails (5 mrad is 1.7 σ of 3 mrad of noise).
QUIET_REST = 0.25


class GeneralController(Controller):
    """Nominal or adaptive controller of Figs. 5 and 8 (inner loop included).

    Implements the controller interface (``period``, ``reset()``, ``step()``,
    ``payload_estimate``) plus ``signals()`` and ``horizon``.

    Parameters
    ----------
    arm
        Nominal arm the controller is designed for.
    profile
        Tip profile ``Pp`` (its ``start`` is ignored: each motion starts when its phase
        does; ``start`` below sets the first).
    motor_loop
        The inner loop; its period is the controller's period.
    feedback
        The nominal LQR design (13)–(14).
    start
        Time the first motion starts [s].
    outer_ratio
        Outer-loop period in inner periods (2 → 6 ms).
    adaptive
        Run the four-phase adaptive experiment; otherwise move and hold with nominal
        tuning.
    estimator
        Payload estimator (required when ``adaptive``).
    retune_method
        ``"law"`` ((35)–(36)), ``"poles"`` (pole placement in the design model (14),
        5.2.2), ``"lqr"`` (a new LQR design (13) for the arm carrying the estimate),
        ``"auto"`` (of ``"poles"`` and ``"lqr"`` the one whose sampled loop on that arm
        turns sensor noise into the least current noise,
        :func:`~flexarm.control.sampled_loop.general_scheme_noise_gain`; unstable loops
        count as infinite) or ``"sampled"`` (re-tune the gains on the sampled loop of the
        arm carrying the estimate, towards ``target_poles``; 0.2–1 s of computation at
        the switch).
    target_poles
        Closed-loop poles the ``"sampled"`` retuning aims at (default: those of
        ``feedback`` in the design model).
    supervisor
        Phase-switching settings.
    hold_time
        Time kept after the expected end of the last motion in ``horizon`` [s].
    motor_loop_preview
        Smoothing ``σ`` of the inner-loop preview compensation of the open-loop
        feedforward (:mod:`~flexarm.control.motor_inverse`), or ``None`` to send
        ``θ̂mr`` to the inner loop unchanged, as the paper does.
    safety
        Measurement screening and fallback (:class:`~flexarm.control.guard.SafetySettings`);
        ``None``: the defaults.
    measurement_filter
        Corner frequency [rad/s] of the low-pass filter of the measured angles used by the
        outer loop and the estimator (:mod:`~flexarm.control.measurement_filter`; the
        paper's: 100), or ``None``.
    plan
        Weights of the replanning at the switch (single-move adaptation, planned return;
        :class:`~flexarm.control.replanning.PlanSettings`); ``None``: the defaults.
    """

    def __init__(self, arm: Arm, profile: QuasiParabolicProfile, motor_loop: MotorLoop,
                 feedback: FeedbackDesign, *, start: float = 0.1, outer_ratio: int = 2,
                 adaptive: bool = False, estimator: PayloadEstimator | None = None,
                 retune_method: str = "poles", supervisor: SupervisorSettings | None = None,
                 hold_time: float = 1.0, motor_loop_preview: float | None = 0.1,
                 target_poles=None, safety: SafetySettings | None = None,
                 measurement_filter: float | None = None,
                 plan: replanning.PlanSettings | None = None) -> None:
        if not (isinstance(outer_ratio, int) and outer_ratio >= 1):
            raise DesignError(f"outer_ratio: expected an integer >= 1, got {describe(outer_ratio)}")
        if retune_method not in GENERAL_RETUNE_METHODS:
            raise DesignError(f"retune: expected one of {', '.join(GENERAL_RETUNE_METHODS)}, "
                              f"got {describe(retune_method)}")
        if adaptive and estimator is None:
            raise DesignError("adaptive controller: an estimator is required")
        if feedback.gains.size != 2 * arm.n:
            raise DesignError(f"feedback gains: expected {2 * arm.n} values, got {feedback.gains.size}")
        self.arm = arm
        self.motor_loop = motor_loop
        self.period = motor_loop.period
        self.outer_ratio = outer_ratio
        self.outer_period = outer_ratio * self.period
        self.feedback = feedback
        self.target_poles = np.asarray(feedback.poles if target_poles is None else target_poles)
        self._design_poles = closed_loop_poles(arm, feedback.gains)  # kept by retune="poles"
        self.adaptive = bool(adaptive)
        self.estimator = estimator if adaptive else None
        self.retune_method = retune_method
        #: The method ``"auto"`` chose at the last retuning (else ``None``).
        self.retune_used: str | None = None
        self.start = float(start)
        self.settings = supervisor or SupervisorSettings()
        #: ``"four-phase"``, ``"single-move"`` (adaptive controllers) or ``None``.
        self.adaptation = self.settings.adaptation if self.adaptive else None
        self.single_move = self.adaptation == "single-move"
        self.planning = self.single_move or (self.adaptive and self.settings.planned_return)
        #: What the four phases' observer-fed return and hold are checked on once retuned
        #: (:meth:`service`): ``(plant, measurement, tip-mass offset)`` — the tuning plant
        #: of :func:`~flexarm.control.design.check_plant`, set by ``build_controller``;
        #: ``None``: not checked.
        self.observer_check = None
        #: The slowest pole [1/s] of that loop at the last retuning, or ``None``.
        self.observer_slowest: float | None = None
        self.plan_settings = replanning.for_adaptation(
            replanning.PlanSettings() if plan is None else plan, self.adaptation)
        relative = QuasiParabolicProfile(distance=profile.distance, duration=profile.duration,
                                         transition=profile.transition, start=0.0,
                                         initial=profile.initial)
        self.profile = relative
        self.initial = relative.initial
        self.target = relative.final
        motion = relative.duration + self.settings.move_tail
        steps = outer_ratio * int(math.ceil(motion / self.outer_period - COUNT_SLACK))
        # designed on the inner grid: the open-loop phases update θmr every inner sample
        self.feedforward = Feedforward.design(arm, relative, np.arange(steps + 1) * self.period)
        self._last_index = steps
        free, coefficient = self.feedforward.payload_free, self.feedforward.payload_coefficient
        self.motor_loop_preview = motor_loop_preview
        if motor_loop_preview is not None:
            loop = MotorLoopDesign.closed_loop(motor_loop.design, arm)
            free, coefficient = preview_command(
                loop, np.column_stack([free, coefficient]), smoothing=motor_loop_preview).T
        self._command_free, self._command_coefficient = free, coefficient
        expected = self.start + motion + hold_time
        if self.adaptive and not self.single_move:
            # phase 2 may time out once on the observer and start again (service())
            returns = 2 if self.planning else 1
            expected += (self.estimator.max_time if self.estimator.release == "consistent"
                         else self.estimator.release_after) + returns * self.settings.return_timeout
        self.horizon = expected
        #: Lower bound of a run whose final window (FINAL_WINDOW) follows the motion [s] (the
        #: return phase of the adaptive experiment may take longer).
        self.minimum_duration = self.start + motion + FINAL_WINDOW + (
            self.estimator.release_after if self.adaptive and not self.single_move else 0.0)
        self.safety = SafetySettings() if safety is None else safety
        self.guard = MeasurementGuard(self.safety, period=self.period, n=arm.n)
        self.measurement_filter = MeasurementFilter(measurement_filter, period=self.period, n=arm.n)
        oscillating = np.abs(self.target_poles.imag)
        oscillating = oscillating[oscillating > 0.0]
        self.supervisor = FourPhaseSupervisor(self.settings, start=self.start,
                                              motion_time=self.profile.duration,
                                              adaptive=self.adaptive,
                                              oscillation=float(oscillating.min())
                                              if oscillating.size else None)
        #: Four phases with a refinement (the estimator's ``refine_to``): identification
        #: goes on through phase 2, and phase 3's feedforward (21) takes the estimate as it
        #: stands when phase 3 starts (the gains stay those of the release).
        self.refines_in_return = (self.adaptive and not self.single_move
                                  and self.estimator.refine_to > 0.0)
        #: Phase 2's rest test (:mod:`flexarm.adapt.rest_test`; four phases with
        #: ``rest_test="fit"``), configured at the switch; ``None`` otherwise.
        self.rest_test = None
        if self.adaptive and not self.single_move and self.settings.rest_test == "fit":
            distance = abs(self.profile.distance)
            self.rest_test = RestTest(n=arm.n, period=self.period,
                                      position_tolerance=self.settings.rest_tolerance * distance,
                                      ring_tolerance=self.settings.ring_tolerance * distance,
                                      confidence=self.settings.rest_confidence)
        own = OWN_DESIGN.zeros()
        own[REST_FIT] = self.rest_test is not None
        own[REFINE_RETURN] = self.refines_in_return
        own[NOISY_GATE] = (NOISY_UNCERTAINTY if self.adaptive
                           and self.estimator.properties.tip_relation else math.inf)
        own[ADAPTIVE], own[NOMINAL_MASS], own[PERIOD] = self.adaptive, arm.tip_mass, self.period
        own[OUTER_RATIO], own[OUTER_PERIOD] = outer_ratio, self.outer_period
        own[INITIAL], own[TARGET], own[LAST_INDEX] = self.initial, self.target, self._last_index
        own[SINGLE], own[PLANNING] = self.single_move, self.planning
        own[KEEP_NOMINAL] = self.settings.keep_nominal_within if self.single_move else -1.0
        ff = self.feedforward
        n = arm.n
        observer_model, self._history_rows, plan_size = self._replanning_parts()
        own[HISTORY_ROWS] = self._history_rows
        self._assemble(
            own, OWN_STATE.zeros(),
            design_parts=(self.supervisor.parameters, ff.tip_reference, ff.payload_free,
                          ff.payload_coefficient, self._command_free, self._command_coefficient,
                          feedback.gains,
                          np.zeros(0) if self.rest_test is None else self.rest_test.parameters),
            state_parts=(self.supervisor.state, np.zeros(2 * n), np.zeros(2 * n), np.zeros(n),
                         np.zeros(n), np.zeros(2 + 2 * n + 2), observer_model,
                         np.zeros(self._history_rows * (n + HISTORY_WIDTH)), np.zeros(2 * n + 2),
                         np.zeros(2 * plan_size),
                         np.zeros(plan_size * (2 * n + 5) if self.planning else 0),
                         np.zeros(2 * n + 5 if self.planning else 0),
                         np.zeros(0) if self.rest_test is None else self.rest_test.state),
            signal_indices=(TIP_REFERENCE, MOTOR_REFERENCE, FEEDFORWARD, PHASE_SIGNAL,
                            TIP_MASS_MODEL, RUNNING_ESTIMATE))
        self.reset()

    def _replanning_parts(self) -> tuple[np.ndarray, int, int]:
        """The observer's nominal model ``(Φ, Γ, L)`` flattened, the rows of the
        identification's history and the plan's length (all empty without planning)."""
        if not self.planning:
            return np.zeros(0), 0, 0
        model = replanning.loop_model(self.arm, self.motor_loop.design)
        self._observer_nominal = replanning.observer_map(model, self.plan_settings).ravel()
        identification = (self.estimator.max_time if self.estimator.release == "consistent"
                          else self.estimator.release_after)
        rows = int(math.ceil(identification / self.period)) + 8
        returning = int(math.ceil(self.plan_settings.return_time / self.period)) + 1
        return self._observer_nominal, rows, max(self._last_index + 1, returning)

    def _bind_views(self) -> None:
        super()._bind_views()
        d, s = self.design_array, self.state_array
        self.supervisor.bind(view(d, D_SUPERVISOR), view(s, S_SUPERVISOR))
        if self.rest_test is not None:
            self.rest_test.bind(view(d, D_REST), view(s, S_REST))
        self._gains, self._pending = view(s, S_GAINS), view(s, S_PENDING)

    # -- interface ----------------------------------------------------------------------
    SIGNALS = ("tip_reference", "motor_reference", "motor_feedforward", "phase",
               "tip_mass_model_kg", "payload_estimate_kg")

    def reset(self) -> None:
        #: The Coulomb friction fitted at the switch
        #: (:class:`~flexarm.adapt.friction_estimate.FrictionEstimate`), or ``None``.
        self.friction_estimate = None
        self.motor_loop.reset()
        self.measurement_filter.reset()
        if self.estimator is not None:
            self.estimator.reset()
        self.supervisor.reset()
        if self.rest_test is not None:
            self.rest_test.reset()
        self.guard.reset()
        own = self._own
        own[:] = 0.0
        self._gains[:] = self.feedback.gains
        self._pending[:] = 0.0
        own[TIP_MASS_MODEL] = self.arm.tip_mass  # m̂_n used by the feedforward
        own[MOTOR_REFERENCE] = own[FEEDFORWARD] = own[TIP_REFERENCE] = self.initial
        own[ESTIMATING] = self.estimator is not None
        own[RUNNING_ESTIMATE] = math.nan
        own[PHASE_SIGNAL] = float(Phase.REST)
        view(self.state_array, S_PREVIOUS)[:] = 0.0
        view(self.state_array, S_VELOCITY)[:] = 0.0
        if self.planning:
            n = self.arm.n
            observer = view(self.state_array, S_OBSERVER)
            observer[:] = 0.0                      # no current yet; x̂ at rest at the start:
            observer[OBSERVER_X] = self.initial                       # θm,
            observer[OBSERVER_X + 2:OBSERVER_X + 2 + n] = self.initial   # Θ (velocities 0)
            view(self.state_array, S_OBSERVER_MODEL)[:] = self._observer_nominal
            view(self.state_array, S_PLAN)[:] = 0.0
            view(self.state_array, S_PLAN_STATES)[:] = 0.0
            view(self.state_array, S_TRACKING_GAIN)[:] = 0.0

    @property
    def phase(self) -> Phase:
        return self.supervisor.phase

    @property
    def gains(self) -> np.ndarray:
        """The feedback gains ``Λ`` in force (a copy; assign to change them)."""
        return self._gains.copy()

    @gains.setter
    def gains(self, values) -> None:
        self._gains[:] = values

    @property
    def retuned_gains(self) -> np.ndarray | None:
        """The gains retuned to the estimate at the switch to phase 2, or ``None``."""
        return self._pending.copy() if self._own[RETUNED] else None

    @property
    def tip_mass_model(self) -> float:
        """``m̂_n`` used by the feedforward [kg]."""
        return float(self._own[TIP_MASS_MODEL])

    @one_blas_thread
    def service(self) -> None:
        """The gains for the just released estimate and, when planning, the plan from the
        state at the switch (the kernel then resumes)."""
        # the single move may switch to a running estimate (clearly off the nominal)
        estimate = (float(self._own[SWITCH_ESTIMATE]) if self.single_move
                    else self.estimator.estimate)
        gains, self.retune_used = self._retuned(estimate, self.retune_method)
        self._pending[:] = gains
        if self.rest_test is not None:
            self._configure_rest(estimate)
        if self.planning:
            observer = self._plan_at_switch(estimate)
            if not self.single_move and self.observer_check is not None:
                self._check_observer(estimate, gains, observer)
        self._own[PENDING_READY] = 1.0

    def _configure_rest(self, estimate: float) -> None:
        """Phase 2's rest test for the design model carrying ``estimate`` [kg], with the
        noise the estimator's fit showed; the fit starts where the return is played (or
        at once without a planned return)."""
        self.rest_test.configure(self.arm.with_tip_mass(estimate), noise=self._observer_noise())
        if not self.planning:
            rest_restart(self.rest_test.parameters, self.rest_test.state)

    def observer_loop_poles(self, estimate: float, *, gains=None, observer=None) -> np.ndarray:
        """Poles [1/s] of the loop the four phases' return and hold run once retuned for
        ``estimate`` [kg, the design model's tip mass], fed by the observer
        (:meth:`~flexarm.control.sampled_loop.GeneralSchemeLoop.observer_poles`), on
        :attr:`observer_check`'s plant carrying the estimate. ``gains``, ``observer``
        ``(Φ, Γ, L)``: those retuned and designed for it (default: computed here, as the
        switch does)."""
        if self.observer_check is None:
            raise DesignError("observer_loop_poles: this controller has no observer-fed "
                              "return (not adaptive, single move, or planned_return=False)")
        if gains is None:
            gains = self.retuned_gains_for(estimate)
        if observer is None:
            model = replanning.loop_model(self.arm.with_tip_mass(estimate),
                                          self.motor_loop.design, model=self.arm)
            observer = replanning.observer_map(model, self.plan_settings,
                                               mass_noise=self._observer_noise())
        plant, measurement, offset = self.observer_check
        loop = GeneralSchemeLoop(plant.with_tip_mass(estimate + offset),
                                 design=self.motor_loop.design, outer_ratio=self.outer_ratio,
                                 model=self.arm, measurement=measurement)
        return loop.observer_poles(gains, observer)

    def _check_observer(self, estimate: float, gains, observer) -> None:
        """At the retuning: if the observer-fed loop (:meth:`observer_loop_poles`) has its
        slowest pole not at ``Re ≤ −STABILITY_MARGIN``, the feedback takes the measured
        angles and (17) once the planned return is played (event ``observer-abandoned``).
        The design checks only the latter loop; an observer of a reduced model can
        destabilise the full arm (the slender example beam)."""
        poles = self.observer_loop_poles(estimate, gains=gains, observer=observer)
        slowest = float(poles.real.max()) if poles.size else math.inf
        self.observer_slowest = slowest
        if not slowest <= -STABILITY_MARGIN:
            self._own[OBSERVER_OFF] = 1.0
            log_observer_abandoned(self.guard.log.array, float(self.estimator.released_at),
                                   math.nan, slowest)

    @property
    def observer_state(self) -> np.ndarray | None:
        """The observer's plant state ``x̂ = (θm, ωm, Θ, Θ')`` (a copy), or ``None``."""
        return view(self.state_array, S_OBSERVER)[OBSERVER_X:].copy() if self.planning else None

    @property
    def plan(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(motor references, tip references)`` planned at the switch, or ``None``."""
        length = int(self._own[PLAN_LENGTH])
        if not self.planning or length == 0:
            return None
        plan = view(self.state_array, S_PLAN)
        half = plan.size // 2
        return plan[:length].copy(), plan[half:half + length].copy()

    def _estimate_friction(self, record: np.ndarray) -> None:
        """The Coulomb friction fitted to the identification's ``record`` (rows of the
        history: the applied current less its Coulomb part, θm, Θ, that Coulomb part):
        from this sample on the compensation (4) cancels it (``own[COULOMB_EXCESS]``, the
        estimate's excess over the model's ``CF``), event ``friction-estimated``."""
        n = self.arm.n
        estimate = coulomb_friction(self.arm, record[:, 0] + record[:, n + 2], record[:, 1],
                                    record[:, 2:2 + n], period=self.period)
        self.friction_estimate = estimate
        if estimate is None:
            return
        model = self.motor_loop.coulomb_friction
        self._own[COULOMB_EXCESS] = estimate.value / model - 1.0
        log_friction_estimated(self.guard.log.array, float(self._own[COUNT]) * self.period,
                               estimate.value, model, estimate.samples, estimate.standard_error)

    def _observer_noise(self) -> float:
        """The mass sensors' noise the observer is designed for at a switch [rad]: the
        standard deviation of the estimator's fit residuals (the tip sensor's noise,
        docs/estimation.md), or ``plan_settings.mass_noise`` when it has none."""
        residual = self.estimator.residual_std if self.estimator is not None else None
        if residual is None or not (math.isfinite(residual) and residual > 0.0):
            return self.plan_settings.mass_noise
        return float(residual)

    def _plan_at_switch(self, estimate: float):
        """Observer replayed with the estimated payload, then the plan of the rest of the
        move (single move) or of the return (four phases); see
        :mod:`~flexarm.control.replanning`."""
        own, n, s = self._own, self.arm.n, self.state_array
        count = int(own[HISTORY_COUNT])
        record = view(s, S_HISTORY)[:count * (n + HISTORY_WIDTH)].reshape(count, n + HISTORY_WIDTH)
        if self.plan_settings.estimate_friction and self.motor_loop.coulomb_friction > 0.0:
            self._estimate_friction(record)
        # the observer's input: the applied current less the Coulomb part the estimate gives
        excess = float(own[COULOMB_EXCESS])
        history = record[:, :n + 2].copy()
        history[:, 0] -= excess * record[:, n + 2]
        observer = view(s, S_OBSERVER)
        observer[CURRENT_LAST] -= excess * own[COULOMB_LAST]
        observer[CURRENT_BEFORE] -= excess * own[COULOMB_BEFORE]

        noise = self._observer_noise()

        def replayed(mass: float):
            """The loop model carrying ``mass``, its observer (designed for the noise the
            estimator's fit showed), and the observer's state replayed with it over the
            identification so far."""
            model = replanning.loop_model(self.arm.with_tip_mass(mass), self.motor_loop.design,
                                          model=self.arm)
            observer = replanning.observer_map(model, self.plan_settings, mass_noise=noise)
            return model, observer, replanning.observer_replay(
                observer, view(s, S_HISTORY_START), history)

        model, observer_model, x = replayed(estimate)
        observer[OBSERVER_X:] = x
        view(s, S_OBSERVER_MODEL)[:] = observer_model.ravel()
        z0 = np.zeros(model.a.shape[0])
        z0[:x.size] = x
        motor = self.motor_loop.state
        z0[model.pending] = observer[CURRENT_LAST]
        z0[model.previous_motor] = motor[PREVIOUS_MOTOR]
        z0[model.previous_w] = motor[PREVIOUS_W]
        period = self.period
        if self.single_move:
            k = int(own[SWITCH_INDEX])
            length = self._last_index - k
            if length < 1:
                return observer_model
            tip = self.feedforward.tip_reference
            desired, tips, final = tip[k + 1:k + 1 + length], tip[k:k + length], self.target
        else:
            # from where phase 1's reference θnr is, at its speed: a continuous reference
            length = int(math.ceil(self.plan_settings.return_time / period))
            times = np.arange(length + 1) * period
            tip = self.feedforward.tip_reference
            k = min(int(own[SWITCH_INDEX]), tip.size - 1)
            speed = (tip[k] - tip[k - 1]) / period if k >= 1 else 0.0
            path = replanning.return_trajectory(tip[k], speed, self.initial,
                                                self.plan_settings.return_time, times)
            desired, tips, final = path[1:], path[:-1], self.initial
        hedges = []
        if self.single_move and self.plan_settings.hedge_weight > 0:
            spread = min(float(own[SWITCH_UNCERTAINTY]), HEDGE_SPREAD_LIMIT)
            for mass in (estimate * (1 - spread), estimate * (1 + spread)):
                other, _, other_x = replayed(mass)
                other_z0 = z0.copy()
                other_z0[:other_x.size] = other_x
                hedges.append((other, other_z0))
        settings = (self.plan_settings if self.single_move else dataclasses.replace(
            self.plan_settings, rest_weight=self.plan_settings.return_rest_weight))
        references, _ = replanning.plan_move(model, z0, float(own[MOTOR_REFERENCE]), desired,
                                             final, self.motor_loop.current_limit,
                                             settings, hedges)
        plan = view(s, S_PLAN)
        half = plan.size // 2
        plan[:length] = references
        plan[half:half + length] = tips
        states = replanning.predicted_states(model, z0, references)
        view(s, S_PLAN_STATES)[:states.size] = states.ravel()
        weight = self.plan_settings.tracking_weight
        view(s, S_TRACKING_GAIN)[:] = (0.0 if weight is None
                                       else replanning.tracking_gain(model, weight))
        own[PLAN_LENGTH] = length
        own[PLAN_START] = own[COUNT]
        own[PLAN_ACTIVE] = 1.0
        own[PLAN_SETTLED] = 0.0
        return observer_model

    def open_loop_command(self, tip_mass: float) -> np.ndarray:
        """Motor references of the open-loop move on the inner grid for a tip-mass model
        [kg]: the feedforward (21) through the inner-loop preview (as ``MOVE`` plays it)."""
        return self._command_free + tip_mass * self._command_coefficient

    def retuned_gains_for(self, estimate: float) -> np.ndarray:
        """The feedback gains the ``retune_method`` gives for a tip-mass ``estimate`` [kg]."""
        return self._retuned(estimate, self.retune_method)[0]

    def _retuned(self, estimate: float, method: str) -> tuple[np.ndarray, str]:
        """``(gains, method used)``; ``"auto"`` chooses by the current noise."""
        if method == "auto":
            arm = self.arm.with_tip_mass(estimate)
            best = None
            for candidate in ("poles", "lqr"):
                gains = self._retuned(estimate, candidate)[0]
                noise = general_scheme_noise_gain(arm, gains, design=self.motor_loop.design,
                                                  outer_ratio=self.outer_ratio)
                if best is None or noise < best[0]:
                    best = (noise, gains, candidate)
            return best[1], best[2]
        if method == "lqr":
            design = self.feedback
            return lqr_design(self.arm.with_tip_mass(estimate), design.state_weight,
                              design.input_weight).gains, method
        if method == "sampled":
            return tune_on_sampled_loop(
                self.arm.with_tip_mass(estimate), self.feedback.gains,
                design=self.motor_loop.design, target_poles=self.target_poles,
                outer_ratio=self.outer_ratio), method
        return retune(self.arm, self.feedback.gains, estimate, method=method,
                      target_poles=self._design_poles), method

    def _retune_text(self) -> str:
        if self.retune_method == "auto" and self.retune_used is not None:
            return f"auto: {self.retune_used}, the least current noise"
        return self.retune_method

    def _estimate_text(self, kind: int, row: list) -> tuple[str, str]:
        if kind == ESTIMATE_REFINED and self.refines_in_return:
            return ("estimate-refined",
                    f"{self._estimate_text_of(row[EVENT_ESTIMATE], row[EVENT_UNCERTAINTY])}; "
                    "refined through phase 2: "
                    "phase 3's feedforward (21) for it (the gains stay those of the release)")
        if kind == ESTIMATE_RELEASED and math.isfinite(row[EVENT_KEPT_WITHIN]):   # kept nominal
            return ("estimate-released",
                    f"{self._estimate_text_of(row[EVENT_ESTIMATE], row[EVENT_UNCERTAINTY])}; "
                    f"within {100 * row[EVENT_KEPT_WITHIN]:.3g} % "
                    f"of the nominal {self.arm.tip_mass * 1e3:.4g} g (the estimate error the "
                    "paper's conclusion says the scheme tolerates): nominal tuning and "
                    "feedforward kept, the move not replanned")
        return super()._estimate_text(kind, row)

    def estimate_event(self, estimate: float | None, rejected: str | None,
                       uncertainty: float = math.nan) -> tuple[str, str]:
        """``(kind, detail)`` of the event recorded when the tuning switches."""
        if estimate is not None:
            return ("estimate-released", f"{self._estimate_text_of(estimate, uncertainty)}; "
                                         f"gains retuned ({self._retune_text()})")
        return "estimate-rejected", (f"{rejected}; nominal tuning kept "
                                     f"({self.arm.tip_mass * 1e3:.4g} g)")


@jit
def _rest(d, s, own, motor_angle, masses):
    """The rest mode's current; the references report the angle the motor is held at."""
    gd, gs = part(d, D_GUARD), part(s, S_GUARD)
    current = guard_rest_current(gd, gs, part(d, D_MOTOR), part(s, S_MOTOR), motor_angle, masses)
    if gs[HAS_REST_ANGLE] != 0.0:
        own[MOTOR_REFERENCE] = own[FEEDFORWARD] = own[TIP_REFERENCE] = gs[REST_ANGLE]
    return current


@inline
def _finish(d, s, own, current, log):
    """Signals of the sample (phase, running estimate) and the kernel's result."""
    if part(d, D_OWN)[PLANNING] != 0.0:   # the observer's inputs: the currents applied next
        observer = part(s, S_OBSERVER)
        observer[CURRENT_BEFORE] = observer[CURRENT_LAST]
        observer[CURRENT_LAST] = current - own[FRICTION_PART]
        own[COULOMB_BEFORE] = own[COULOMB_LAST]
        own[COULOMB_LAST] = own[FRICTION_PART]
        own[FRICTION_PART] = 0.0
    own[PHASE_SIGNAL] = part(s, S_SUPERVISOR)[PHASE]
    if part(d, D_OWN)[ADAPTIVE] != 0.0:
        e = part(part(s, S_ESTIMATOR), S_SCALARS)
        own[RUNNING_ESTIMATE] = e[RUNNING] if e[HAS_RUNNING] != 0.0 else math.nan
    return current, log_status(log)


@jit
def _outer(d, s, own, log, t, masses):
    """The outer loop at its sample: velocities (17), the supervisor, and in the phases
    with feedback ``θmr = θr + Λ1 (θr − Θ) − Λ2 Θ'`` (13) about the rest position."""
    own_d = part(d, D_OWN)
    n = masses.size
    previous, velocity = part(s, S_PREVIOUS), part(s, S_VELOCITY)
    if own[HAS_PREVIOUS] != 0.0:
        for i in range(n):
            velocity[i] = (masses[i] - previous[i]) / own_d[OUTER_PERIOD]          # (17)
    previous[:] = masses
    own[HAS_PREVIOUS] = 1.0
    sd, ss = part(d, D_SUPERVISOR), part(s, S_SUPERVISOR)
    deviation = 0.0
    for i in range(n):
        deviation = max(deviation, abs(masses[i] - own_d[INITIAL]))
    es = part(s, S_ESTIMATOR)
    # (refining through phase 2: phase 1 ends with the release)
    done = own[ABANDONED] != 0.0 or (own_d[ADAPTIVE] != 0.0 and (estimator_done(es) or (
        own_d[REFINE_RETURN] != 0.0 and part(es, S_SCALARS)[HAS_ESTIMATE] != 0.0)))
    before = int(ss[PHASE])
    if (own_d[PLANNING] != 0.0 and own[RETUNED] != 0.0 and own[OBSERVER_OFF] == 0.0
            and supervisor_return_overdue(sd, ss, t)
            and part(es, S_SCALARS)[RESIDUAL_STD] <= QUIET_REST * sd[REST_TOLERANCE]):
        # the observer-fed return has not brought the arm to rest, and the sensor noise
        # does not explain it: the observer's model is not the arm's (unchecked on the
        # full arm); back to the measured angles, return again
        own[OBSERVER_OFF] = 1.0
        own[PLAN_ACTIVE] = 0.0
        supervisor_restart_return(ss, t)
        if own_d[REST_FIT] != 0.0:
            rest_restart(part(d, D_REST), part(s, S_REST))
        log_observer_abandoned(log, t, sd[RETURN_TIMEOUT], np.nan)
    if own_d[REST_FIT] != 0.0:
        resting = (before == RETURN and (own[PLAN_ACTIVE] == 0.0 or own[PLAN_SETTLED] != 0.0)
                   and rest_check(part(d, D_REST), part(s, S_REST), own_d[INITIAL]) == AT_REST)
    else:
        resting = deviation <= sd[REST_TOLERANCE] and own[PLAN_ACTIVE] == 0.0
    phase = supervisor_update(sd, ss, t, done, resting)
    if phase != before and phase == RETURN and own[ABANDONED] == 0.0 and own_d[ADAPTIVE] != 0.0:
        e = part(es, S_SCALARS)
        if e[HAS_ESTIMATE] != 0.0:                                    # retune (5.2.2)
            part(s, S_GAINS)[:] = part(s, S_PENDING)
            own[RETUNED] = 1.0
            own[TIP_MASS_MODEL] = e[ESTIMATE]
        # rejected: the nominal tuning is kept, and said so
        log_estimate(log, t, e[HAS_ESTIMATE] != 0.0, e[ESTIMATE], e[REJECTED],
                     e[UNCERTAINTY] if e[HAS_ESTIMATE] != 0.0 else e[REJECTED_VALUE])
    if (phase != before and phase == MOVE and own_d[REFINE_RETURN] != 0.0
            and own[RETUNED] != 0.0 and own[ABANDONED] == 0.0):
        # the refinement ends: the move's feedforward for the estimate as it now stands
        estimator_conclude(part(d, D_ESTIMATOR), es, t)
        e = part(es, S_SCALARS)
        own[ESTIMATING] = 0.0
        if e[ESTIMATE] != own[TIP_MASS_MODEL]:
            own[TIP_MASS_MODEL] = e[ESTIMATE]
            log_refined(log, t, e[ESTIMATE], e[UNCERTAINTY])
    if phase != IDENTIFY and phase != MOVE:
        rest = own_d[TARGET] if phase == HOLD else own_d[INITIAL]
        gains = part(s, S_GAINS)
        position, rate = masses, velocity
        if own_d[PLANNING] != 0.0 and own[RETUNED] != 0.0 and own[OBSERVER_OFF] == 0.0:
            # the observer's state (its model carries the estimate) instead of (17)
            x = part(s, S_OBSERVER)[OBSERVER_X:]
            position, rate = x[2:2 + n], x[2 + n:2 + 2 * n]
        total = 0.0
        for i in range(n):
            total += gains[i] * (rest - position[i])
        for i in range(n):
            total += gains[n + i] * (-rate[i])
        own[TIP_REFERENCE] = rest
        own[FEEDFORWARD] = rest
        own[MOTOR_REFERENCE] = rest + total


@jit
def _observe(d, s, own, motor_angle, masses):
    """The observer's sample (:func:`~flexarm.control.replanning.observer_update`) and,
    while the payload is being identified, the history it is replayed over at the switch."""
    own_d = part(d, D_OWN)
    observer = part(s, S_OBSERVER)
    x = observer[OBSERVER_X:]
    nx = x.size
    n = masses.size
    model = part(s, S_OBSERVER_MODEL).reshape((nx, nx + n + 2))
    applied = observer[CURRENT_BEFORE]     # computed two samples ago, applied since the last
    phase = part(s, S_SUPERVISOR)[PHASE]
    count = int(own[HISTORY_COUNT])
    identifying = phase == IDENTIFY or (own_d[SINGLE] != 0.0 and phase == MOVE)
    # single move: recorded while the estimator runs (up to its refinement, if any)
    recording = (own[ESTIMATING] != 0.0 if own_d[SINGLE] != 0.0
                 else own[RETUNED] == 0.0 and own[PLAN_ACTIVE] == 0.0)
    if identifying and recording and count < int(own_d[HISTORY_ROWS]):
        if count == 0:
            part(s, S_HISTORY_START)[:] = x
        row = part(s, S_HISTORY)[count * (n + HISTORY_WIDTH):(count + 1) * (n + HISTORY_WIDTH)]
        row[0], row[1] = applied, motor_angle
        row[2:2 + n] = masses
        row[2 + n] = own[COULOMB_BEFORE]
        own[HISTORY_COUNT] = count + 1
    replanning.observer_update(model, x, applied, motor_angle, masses)


@jit
def _play_plan(d, s, own, phase):
    """The planned references of this sample; ``False`` once the plan is over."""
    own_d = part(d, D_OWN)
    j = int(own[COUNT] - own[PLAN_START])
    four_phase = own_d[SINGLE] == 0.0
    if (j >= int(own[PLAN_LENGTH]) and not four_phase) or (four_phase and phase >= MOVE):
        own[PLAN_ACTIVE] = 0.0
        return False
    # r = r_plan − K (ẑ − z_plan): ẑ = (x̂, pending current, θm[k−1], w[k−1])
    gain = part(s, S_TRACKING_GAIN)
    size = gain.size
    nx = size - 3
    observer, motor = part(s, S_OBSERVER), part(s, S_MOTOR)
    correction = 0.0
    if (own_d[REST_FIT] != 0.0 and four_phase and own[PLAN_SETTLED] == 0.0
            and j == int(own[PLAN_LENGTH])):
        rest_restart(part(d, D_REST), part(s, S_REST))   # the return played: the fit starts
    if j < int(own[PLAN_LENGTH]):
        plan = part(s, S_PLAN)
        predicted = part(s, S_PLAN_STATES)[j * size:(j + 1) * size]
        for i in range(nx):
            correction += gain[i] * (observer[OBSERVER_X + i] - predicted[i])
        correction += gain[nx] * (observer[CURRENT_LAST] - predicted[nx])
        correction += gain[nx + 1] * (motor[PREVIOUS_MOTOR] - predicted[nx + 1])
        correction += gain[nx + 2] * (motor[PREVIOUS_W] - predicted[nx + 2])
        reference = plan[j]
        tip = plan[plan.size // 2 + j]
    else:
        # the return is played: the same regulator holds the rest state (motor and
        # masses on it, no velocity, no current, w = 0) until phase 3
        own[PLAN_SETTLED] = 1.0
        rest = own_d[INITIAL]
        n = (nx - 2) // 2
        x = observer[OBSERVER_X:]
        correction = gain[0] * (x[0] - rest) + gain[1] * x[1]
        for i in range(n):
            correction += gain[2 + i] * (x[2 + i] - rest) + gain[2 + n + i] * x[2 + n + i]
        correction += gain[nx] * observer[CURRENT_LAST]
        correction += gain[nx + 1] * (motor[PREVIOUS_MOTOR] - rest)
        correction += gain[nx + 2] * motor[PREVIOUS_W]
        reference = rest
        tip = rest
    own[FEEDFORWARD] = reference
    own[MOTOR_REFERENCE] = reference - correction
    own[TIP_REFERENCE] = tip
    return True


@jit
def _switch_single_move(s, own, log, t):
    """Single move: the retuned gains and tip-mass model take over at the release, and
    again at its refinement (the plan, made by ``service()``, starts at this sample); the
    estimator goes on after the release while a refinement is to come."""
    es = part(s, S_ESTIMATOR)
    e = part(es, S_SCALARS)
    part(s, S_GAINS)[:] = part(s, S_PENDING)
    estimate, uncertainty = own[SWITCH_ESTIMATE], own[SWITCH_UNCERTAINTY]
    own[TIP_MASS_MODEL] = estimate
    if own[REFINING] != 0.0:
        own[REFINING] = 0.0
        own[ESTIMATING] = 0.0
        log_refined(log, t, estimate, uncertainty)
        return
    own[RETUNED] = 1.0
    own[ESTIMATING] = 0.0 if estimator_done(es) else 1.0
    log_estimate(log, t, True, estimate, e[REJECTED], uncertainty)


@jit
def _keeps_nominal(own_d, e):
    """Single move: is the released estimate within ``keep_nominal_within`` of the nominal
    tip mass (then the nominal tuning and feedforward stay and nothing is replanned)?"""
    return (own_d[SINGLE] != 0.0 and own_d[KEEP_NOMINAL] >= 0.0
            and abs(e[ESTIMATE] - own_d[NOMINAL_MASS]) <= own_d[KEEP_NOMINAL] * own_d[NOMINAL_MASS])


@jit
def _undecided(own_d, estimate, uncertainty, residual):
    """Single move, a refinement to come: is ``estimate`` (relative standard deviation
    ``uncertainty``), give or take :data:`SIGNIFICANCE` standard deviations, possibly
    within ``keep_nominal_within`` of the nominal tip mass? (Then nothing is switched until
    the running estimate is clearly off the nominal, or refined.)"""
    if own_d[SINGLE] == 0.0 or own_d[KEEP_NOMINAL] < 0.0:
        return False
    if residual > EARLY_NOISE and uncertainty > own_d[NOISY_GATE]:
        return True
    spread = SIGNIFICANCE * uncertainty * abs(estimate)
    return (abs(estimate - own_d[NOMINAL_MASS]) - spread
            <= own_d[KEEP_NOMINAL] * own_d[NOMINAL_MASS])


@inline
def _pause(own, own_d, ss, t, clean, log):
    """Stop the kernel for ``service()`` (retuning, replanning) and resume this sample."""
    own[RESUME] = 1.0
    own[CLEAN] = 1.0 if clean else 0.0
    own[SWITCH_INDEX] = np.rint((t - ss[PHASE_START]) / own_d[PERIOD])
    return 0.0, STATUS_PYTHON | log_status(log)


@jit
def _keep_nominal(own, own_d, log, t, e):
    """The estimate is released but the nominal tuning kept: recorded as a release whose
    fifth column is the tolerance (the event's text says the tuning was kept)."""
    own[ESTIMATING] = 0.0
    row = int(log[0, 0]) + 1
    log_estimate(log, t, True, e[ESTIMATE], e[REJECTED], e[UNCERTAINTY])
    if int(log[0, 0]) == row:
        log[row, EVENT_KEPT_WITHIN] = own_d[KEEP_NOMINAL]


@jit
def _friction_part(d, s, motor_angle, masses):
    """The Coulomb part ``±CF/K`` of the compensation (4) the motor loop just applied."""
    md, ms = part(d, D_MOTOR), part(s, S_MOTOR)
    coupling = md[H_MOTOR] * motor_angle
    for i in range(masses.size):
        coupling += md[H + i] * masses[i]
    return ms[COMPENSATION] - coupling / md[TORQUE_CONSTANT]


@jit
def general_step(d, s, log, t, motor_angle, masses):
    """One inner sample of Figs. 5 / 8: ``(current [A], status)``.

    1. the guard screens ``(θm, Θ)``;
    2. adaptive, up to phase 1: (18) is fed; when it releases an estimate the kernel
       returns :data:`~flexarm.control.controller.STATUS_PYTHON` for the retuned gains
       and, called again, resumes here (single move: unless the estimate is within
       ``keep_nominal_within`` of the nominal mass, when the nominal tuning stays);
    3. every ``outer_ratio`` samples the outer loop (supervisor, feedback (13));
    4. in the open-loop phases the feedforward (21) with the tip-mass model, at the
       inner rate;
    5. the motor loop (4)."""
    own_d = part(d, D_OWN)
    own = part(s, S_OWN)
    gd, gs = part(d, D_GUARD), part(s, S_GUARD)
    ss = part(s, S_SUPERVISOR)
    if own[RESUME] != 0.0:  # the second call for the sample after the retuning
        own[RESUME] = 0.0
        clean = own[CLEAN] != 0.0
        if not clean:
            screened = guard_screened(gd, gs)
            motor_angle, masses = screened[0], screened[1:]
        if own_d[SINGLE] != 0.0 and own[PENDING_READY] != 0.0 and (
                own[RETUNED] == 0.0 or own[REFINING] != 0.0):
            _switch_single_move(s, own, log, t)
    else:
        action, clean, motor_angle, masses = guard_entry(d, s, log, t, motor_angle, masses)
        if own_d[PLANNING] != 0.0 and (clean or gs[READY] != 0.0):
            _observe(d, s, own, motor_angle, masses)
        if action == GUARD_REST:
            own[COUNT] += 1.0
            return _finish(d, s, own, _rest(d, s, own, motor_angle, masses), log)
        if action == GUARD_WAIT:
            own[COUNT] += 1.0
            return _finish(d, s, own, 0.0, log)  # no value to hold yet: at rest before the motion
        if action == GUARD_NOMINAL and own[ABANDONED] == 0.0:
            # the "nominal" fallback: nominal gains and feedforward, no more estimation
            own[ABANDONED] = 1.0
            own[ESTIMATING] = 0.0
            part(s, S_GAINS)[:] = part(d, D_NOMINAL_GAINS)
            own[TIP_MASS_MODEL] = own_d[NOMINAL_MASS]
            own[PLAN_ACTIVE] = 0.0
        identifying = ss[PHASE] <= IDENTIFY or (own_d[SINGLE] != 0.0 and ss[PHASE] == MOVE) or (
            own_d[REFINE_RETURN] != 0.0 and ss[PHASE] == RETURN)
        if own[ESTIMATING] != 0.0 and identifying:  # raw angles: white residuals
            es = part(s, S_ESTIMATOR)
            estimator_update(part(d, D_ESTIMATOR), es, t, motor_angle, masses)
            e = part(es, S_SCALARS)
            done = estimator_done(es)
            released = e[HAS_ESTIMATE] != 0.0 and own[PENDING_READY] == 0.0 and (
                e[RELEASED_AT] == t or (own[DEFERRED] != 0.0 and done))
            own[SWITCH_ESTIMATE], own[SWITCH_UNCERTAINTY] = e[ESTIMATE], e[UNCERTAINTY]
            if released and not done and _undecided(own_d, e[ESTIMATE], e[UNCERTAINTY], e[RESIDUAL_STD]):
                own[DEFERRED] = 1.0       # single move: decided later
            elif released:
                if _keeps_nominal(own_d, e):
                    _keep_nominal(own, own_d, log, t, e)
                else:
                    return _pause(own, own_d, ss, t, clean, log)
            elif own[DEFERRED] != 0.0 and own[RETUNED] == 0.0 and e[HAS_RUNNING] != 0.0 \
                    and not _undecided(own_d, e[RUNNING], e[UNCERTAINTY], e[RESIDUAL_STD]):
                # the running estimate is now clearly off the nominal: switch to it
                own[SWITCH_ESTIMATE], own[SWITCH_UNCERTAINTY] = e[RUNNING], e[UNCERTAINTY]
                return _pause(own, own_d, ss, t, clean, log)
            elif own_d[SINGLE] != 0.0 and own[RETUNED] != 0.0 and done:
                if estimator_refined(es) and own[TIP_MASS_MODEL] != e[ESTIMATE]:
                    own[REFINING] = 1.0   # refined: retuned and replanned again from here
                    own[PENDING_READY] = 0.0
                    return _pause(own, own_d, ss, t, clean, log)
                own[ESTIMATING] = 0.0
            elif own_d[SINGLE] != 0.0 and e[HAS_ESTIMATE] == 0.0 and estimator_done(es):
                # rejected: the move goes on with the nominal tuning, and says so
                own[ESTIMATING] = 0.0
                log_estimate(log, t, False, e[ESTIMATE], e[REJECTED], e[REJECTED_VALUE])
    if own_d[REST_FIT] != 0.0 and ss[PHASE] == RETURN:   # the rest test's raw angles
        rest_record(part(d, D_REST), part(s, S_REST), motor_angle, masses)
    # the outer loop and the compensation use the filtered angles
    masses = filter_measurements(part(d, D_FILTER), part(s, S_FILTER), motor_angle, masses)[1:]
    if int(own[COUNT]) % int(own_d[OUTER_RATIO]) == 0:
        _outer(d, s, own, log, t, masses)
    phase = ss[PHASE]
    planned = own[PLAN_ACTIVE] != 0.0 and _play_plan(d, s, own, phase)
    if not planned and (phase == IDENTIFY or phase == MOVE):  # open loop at the inner rate
        k = min(int(np.rint((t - ss[PHASE_START]) / own_d[PERIOD])), int(own_d[LAST_INDEX]))
        m = own[TIP_MASS_MODEL]
        own[TIP_REFERENCE] = part(d, D_TIP)[k]
        own[FEEDFORWARD] = part(d, D_FREE)[k] + m * part(d, D_COEFFICIENT)[k]            # (21)
        own[MOTOR_REFERENCE] = part(d, D_COMMAND_FREE)[k] + m * part(d, D_COMMAND_COEFFICIENT)[k]
    own[COUNT] += 1.0
    motor_reference = own[MOTOR_REFERENCE]
    if not output_ok(d, s, log, t, 0, motor_reference, clean):
        return _finish(d, s, own, _rest(d, s, own, motor_angle, masses), log)
    current = motor_loop_step(part(d, D_MOTOR), part(s, S_MOTOR), motor_reference, motor_angle,
                              masses)
    if own_d[PLANNING] != 0.0:
        coulomb = _friction_part(d, s, motor_angle, masses)
        if own[COULOMB_EXCESS] != 0.0:   # the compensation (4) for the estimated friction
            limit = part(d, D_MOTOR)[CURRENT_LIMIT]
            current = min(max(current + own[COULOMB_EXCESS] * coulomb, -limit), limit)
            coulomb *= 1.0 + own[COULOMB_EXCESS]
        own[FRICTION_PART] = coulomb
    if not output_ok(d, s, log, t, 1, current, clean):
        current = _rest(d, s, own, motor_angle, masses)
    return _finish(d, s, own, current, log)


GeneralController.kernel = staticmethod(general_step)
