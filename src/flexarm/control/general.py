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

import math

import numpy as np

from ..adapt.payload_estimator import (ESTIMATE, HAS_ESTIMATE, HAS_RUNNING, REJECTED,
                                       REJECTED_VALUE, UNCERTAINTY, RELEASED_AT, RUNNING, S_SCALARS,
                                       PayloadEstimator, estimator_done, estimator_update)
from ..adapt.retune import RETUNE_METHODS, retune
from ..adapt.supervisor import (HOLD, IDENTIFY, MOVE, PHASE, PHASE_START, RETURN,
                                REST_TOLERANCE, FourPhaseSupervisor, Phase, SupervisorSettings,
                                supervisor_update)
from ..determinism import one_blas_thread
from ..errors import DesignError, describe
from ..jit import inline, jit, part, view
from ..model.arm import Arm
from .controller import (STATUS_PYTHON, D_ESTIMATOR, D_FILTER, D_GUARD, D_MOTOR, D_OWN,
                         S_ESTIMATOR, S_FILTER, S_GUARD, S_MOTOR, S_OWN, Controller)
from .feedback import FeedbackDesign, closed_loop_poles, lqr_design
from .feedforward import Feedforward
from .guard import (HAS_REST_ANGLE, MODE, MODE_NOMINAL, MODE_REST, READY, REST_ANGLE,
                    MeasurementGuard, SafetySettings, guard_output_failed, guard_rest_current,
                    guard_screen, guard_screened, log_estimate, log_status)
from .measurement_filter import MeasurementFilter, filter_measurements
from .motor_inverse import preview_command
from .motor_loop import MotorLoop, MotorLoopDesign, motor_loop_step
from .profiles import QuasiParabolicProfile
from .sampled_loop import general_scheme_noise_gain, tune_on_sampled_loop

__all__ = ["GeneralController", "general_step"]

#: How the feedback is retuned for the estimate: (35)–(36) ``"law"``, pole placement
#: ``"poles"`` (5.2.2), a new LQR design (13) for the estimated arm ``"lqr"``, the one of
#: those two whose loop makes the least current noise ``"auto"``, or re-tuning on the
#: sampled loop ``"sampled"``.
GENERAL_RETUNE_METHODS = RETUNE_METHODS + ("lqr", "auto", "sampled")

# own design scalars; parts after the common ones
ADAPTIVE, NOMINAL_MASS, PERIOD, OUTER_RATIO, OUTER_PERIOD, INITIAL, TARGET, LAST_INDEX = range(8)
(D_SUPERVISOR, D_TIP, D_FREE, D_COEFFICIENT, D_COMMAND_FREE, D_COMMAND_COEFFICIENT,
 D_NOMINAL_GAINS) = range(6, 13)
# own state scalars (the signals among them); parts after the common ones
(TIP_MASS_MODEL, COUNT, HAS_PREVIOUS, MOTOR_REFERENCE, FEEDFORWARD, TIP_REFERENCE,
 PHASE_SIGNAL, RUNNING_ESTIMATE, ESTIMATING, ABANDONED, RESUME, CLEAN, RETUNED,
 PENDING_READY) = range(14)
S_SUPERVISOR, S_GAINS, S_PENDING, S_PREVIOUS, S_VELOCITY = range(5, 10)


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
    """

    def __init__(self, arm: Arm, profile: QuasiParabolicProfile, motor_loop: MotorLoop,
                 feedback: FeedbackDesign, *, start: float = 0.1, outer_ratio: int = 2,
                 adaptive: bool = False, estimator: PayloadEstimator | None = None,
                 retune_method: str = "poles", supervisor: SupervisorSettings | None = None,
                 hold_time: float = 1.0, motor_loop_preview: float | None = 0.1,
                 target_poles=None, safety: SafetySettings | None = None,
                 measurement_filter: float | None = None) -> None:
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
        relative = QuasiParabolicProfile(distance=profile.distance, duration=profile.duration,
                                         transition=profile.transition, start=0.0,
                                         initial=profile.initial)
        self.profile = relative
        self.initial = relative.initial
        self.target = relative.final
        motion = relative.duration + self.settings.move_tail
        steps = outer_ratio * int(math.ceil(motion / self.outer_period - 1e-9))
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
        if self.adaptive:
            expected += (self.estimator.max_time if self.estimator.release == "consistent"
                         else self.estimator.release_after) + self.settings.return_timeout
        self.horizon = expected
        #: Lower bound of a run whose final 0.3 s window follows the motion [s] (the
        #: return phase of the adaptive experiment may take longer).
        self.minimum_duration = self.start + motion + 0.3 + (
            self.estimator.release_after if self.adaptive else 0.0)
        self.safety = SafetySettings() if safety is None else safety
        self.guard = MeasurementGuard(self.safety, period=self.period, n=arm.n)
        self.measurement_filter = MeasurementFilter(measurement_filter, period=self.period, n=arm.n)
        self.supervisor = FourPhaseSupervisor(self.settings, start=self.start,
                                              motion_time=self.profile.duration,
                                              adaptive=self.adaptive)
        own = np.zeros(8)
        own[ADAPTIVE], own[NOMINAL_MASS], own[PERIOD] = self.adaptive, arm.tip_mass, self.period
        own[OUTER_RATIO], own[OUTER_PERIOD] = outer_ratio, self.outer_period
        own[INITIAL], own[TARGET], own[LAST_INDEX] = self.initial, self.target, self._last_index
        ff = self.feedforward
        n = arm.n
        self._assemble(
            own, np.zeros(16),
            design_parts=(self.supervisor.parameters, ff.tip_reference, ff.payload_free,
                          ff.payload_coefficient, self._command_free, self._command_coefficient,
                          feedback.gains),
            state_parts=(self.supervisor.state, np.zeros(2 * n), np.zeros(2 * n), np.zeros(n),
                         np.zeros(n)),
            signal_indices=(TIP_REFERENCE, MOTOR_REFERENCE, FEEDFORWARD, PHASE_SIGNAL,
                            TIP_MASS_MODEL, RUNNING_ESTIMATE))
        self.reset()

    def _bind_views(self) -> None:
        super()._bind_views()
        d, s = self.design_array, self.state_array
        self.supervisor.bind(view(d, D_SUPERVISOR), view(s, S_SUPERVISOR))
        self._gains, self._pending = view(s, S_GAINS), view(s, S_PENDING)

    # -- interface ----------------------------------------------------------------------
    kind = 1
    SIGNALS = ("tip_reference", "motor_reference", "motor_feedforward", "phase",
               "tip_mass_model_kg", "payload_estimate_kg")

    def reset(self) -> None:
        self.motor_loop.reset()
        self.measurement_filter.reset()
        if self.estimator is not None:
            self.estimator.reset()
        self.supervisor.reset()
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
        """The gains for the just released estimate (the kernel then resumes)."""
        gains, self.retune_used = self._retuned(self.estimator.estimate, self.retune_method)
        self._pending[:] = gains
        self._own[PENDING_READY] = 1.0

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
    done = own[ABANDONED] != 0.0 or (own_d[ADAPTIVE] != 0.0 and estimator_done(es))
    before = int(ss[PHASE])
    phase = supervisor_update(sd, ss, t, done, deviation <= sd[REST_TOLERANCE])
    if phase != before and phase == RETURN and own[ABANDONED] == 0.0 and own_d[ADAPTIVE] != 0.0:
        e = part(es, S_SCALARS)
        if e[HAS_ESTIMATE] != 0.0:                                    # retune (5.2.2)
            part(s, S_GAINS)[:] = part(s, S_PENDING)
            own[RETUNED] = 1.0
            own[TIP_MASS_MODEL] = e[ESTIMATE]
        # rejected: the nominal tuning is kept, and said so
        log_estimate(log, t, e[HAS_ESTIMATE] != 0.0, e[ESTIMATE], e[REJECTED],
                     e[UNCERTAINTY] if e[HAS_ESTIMATE] != 0.0 else e[REJECTED_VALUE])
    if phase != IDENTIFY and phase != MOVE:
        rest = own_d[TARGET] if phase == HOLD else own_d[INITIAL]
        gains = part(s, S_GAINS)
        total = 0.0
        for i in range(n):
            total += gains[i] * (rest - masses[i])
        for i in range(n):
            total += gains[n + i] * (-velocity[i])
        own[TIP_REFERENCE] = rest
        own[FEEDFORWARD] = rest
        own[MOTOR_REFERENCE] = rest + total


@jit
def general_step(d, s, log, t, motor_angle, masses):
    """One inner sample of Figs. 5 / 8: ``(current [A], status)``.

    1. the guard screens ``(θm, Θ)``;
    2. adaptive, up to phase 1: (18) is fed; when it releases an estimate the kernel
       returns :data:`~flexarm.control.controller.STATUS_PYTHON` for the retuned gains
       and, called again, resumes here;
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
    else:
        clean = guard_screen(gd, gs, log, t, motor_angle, masses)
        if not clean:
            screened = guard_screened(gd, gs)
            motor_angle, masses = screened[0], screened[1:]
            if gs[MODE] == MODE_REST:
                own[COUNT] += 1.0
                return _finish(d, s, own, _rest(d, s, own, motor_angle, masses), log)
            if gs[READY] == 0.0:
                own[COUNT] += 1.0
                return _finish(d, s, own, 0.0, log)  # no value to hold yet: at rest before the motion
            if gs[MODE] == MODE_NOMINAL and own[ABANDONED] == 0.0:
                # the "nominal" fallback: nominal gains and feedforward, no more estimation
                own[ABANDONED] = 1.0
                own[ESTIMATING] = 0.0
                part(s, S_GAINS)[:] = part(d, D_NOMINAL_GAINS)
                own[TIP_MASS_MODEL] = own_d[NOMINAL_MASS]
        if own[ESTIMATING] != 0.0 and ss[PHASE] <= IDENTIFY:  # raw angles: white residuals
            es = part(s, S_ESTIMATOR)
            estimator_update(part(d, D_ESTIMATOR), es, t, motor_angle, masses)
            e = part(es, S_SCALARS)
            if e[HAS_ESTIMATE] != 0.0 and e[RELEASED_AT] == t and own[PENDING_READY] == 0.0:
                own[RESUME] = 1.0
                own[CLEAN] = 1.0 if clean else 0.0
                return 0.0, STATUS_PYTHON | log_status(log)
    # the outer loop and the compensation use the filtered angles
    masses = filter_measurements(part(d, D_FILTER), part(s, S_FILTER), motor_angle, masses)[1:]
    if int(own[COUNT]) % int(own_d[OUTER_RATIO]) == 0:
        _outer(d, s, own, log, t, masses)
    phase = ss[PHASE]
    if phase == IDENTIFY or phase == MOVE:  # open loop at the inner rate
        k = min(int(np.rint((t - ss[PHASE_START]) / own_d[PERIOD])), int(own_d[LAST_INDEX]))
        m = own[TIP_MASS_MODEL]
        own[TIP_REFERENCE] = part(d, D_TIP)[k]
        own[FEEDFORWARD] = part(d, D_FREE)[k] + m * part(d, D_COEFFICIENT)[k]            # (21)
        own[MOTOR_REFERENCE] = part(d, D_COMMAND_FREE)[k] + m * part(d, D_COMMAND_COEFFICIENT)[k]
    own[COUNT] += 1.0
    motor_reference = own[MOTOR_REFERENCE]
    if not math.isfinite(motor_reference):
        guard_output_failed(gd, gs, log, t, 0, motor_reference, clean)
        return _finish(d, s, own, _rest(d, s, own, motor_angle, masses), log)
    current = motor_loop_step(part(d, D_MOTOR), part(s, S_MOTOR), motor_reference, motor_angle,
                              masses)
    if not math.isfinite(current):
        guard_output_failed(gd, gs, log, t, 1, current, clean)
        current = _rest(d, s, own, motor_angle, masses)
    return _finish(d, s, own, current, log)


GeneralController.kernel = staticmethod(general_step)
