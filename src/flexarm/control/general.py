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
"""

from __future__ import annotations

import math

import numpy as np

from ..adapt.payload_estimator import PayloadEstimator
from ..adapt.retune import RETUNE_METHODS, retune
from ..adapt.supervisor import FourPhaseSupervisor, Phase, SupervisorSettings
from ..errors import DesignError, describe
from ..model.arm import Arm
from .feedback import FeedbackDesign
from .feedforward import Feedforward
from .guard import NOMINAL, REST, GuardReport, MeasurementGuard, SafetySettings
from .motor_inverse import preview_command
from .sampled_loop import tune_on_sampled_loop
from .motor_loop import MotorLoop, MotorLoopDesign
from .profiles import QuasiParabolicProfile

__all__ = ["GeneralController"]


class GeneralController(GuardReport):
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
        5.2.2) or ``"sampled"`` (re-tune the gains on the sampled loop of the arm carrying
        the estimate, towards ``target_poles``; 0.2–1 s of computation at the switch).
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
    """

    def __init__(self, arm: Arm, profile: QuasiParabolicProfile, motor_loop: MotorLoop,
                 feedback: FeedbackDesign, *, start: float = 0.1, outer_ratio: int = 2,
                 adaptive: bool = False, estimator: PayloadEstimator | None = None,
                 retune_method: str = "poles", supervisor: SupervisorSettings | None = None,
                 hold_time: float = 1.0, motor_loop_preview: float | None = 0.1,
                 target_poles=None, safety: SafetySettings | None = None) -> None:
        if not (isinstance(outer_ratio, int) and outer_ratio >= 1):
            raise DesignError(f"outer_ratio: expected an integer >= 1, got {describe(outer_ratio)}")
        if retune_method not in RETUNE_METHODS + ("sampled",):
            raise DesignError(f"retune: expected one of {', '.join(RETUNE_METHODS + ('sampled',))}, "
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
        self.adaptive = bool(adaptive)
        self.estimator = estimator if adaptive else None
        self.retune_method = retune_method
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
        self.reset()

    # -- interface ----------------------------------------------------------------------
    def reset(self) -> None:
        self.motor_loop.reset()
        if self.estimator is not None:
            self.estimator.reset()
        self.supervisor = FourPhaseSupervisor(self.settings, start=self.start,
                                              motion_time=self.profile.duration,
                                              adaptive=self.adaptive)
        self.gains = np.array(self.feedback.gains)
        self.tip_mass_model = self.arm.tip_mass  # m̂_n used by the feedforward
        self._count = 0
        self._previous_masses: np.ndarray | None = None
        self._motor_reference = self.initial
        self._feedforward = self.initial
        self._tip_reference = self.initial
        self._velocity = np.zeros(self.arm.n)
        self.retuned_gains: np.ndarray | None = None
        self.guard.reset()
        self._estimating = self.estimator  # None after the "nominal" fallback
        self._abandoned = False            # the "nominal" fallback ended the estimation

    @property
    def payload_estimate(self) -> float | None:
        """The released tip-mass estimate [kg], or ``None``."""
        return None if self.estimator is None else self.estimator.estimate

    @property
    def phase(self) -> Phase:
        return self.supervisor.phase

    def signals(self) -> dict[str, float]:
        running = None if self.estimator is None else self.estimator.running
        return {"tip_reference": self._tip_reference, "motor_reference": self._motor_reference,
                "motor_feedforward": self._feedforward,
                "phase": float(self.supervisor.phase), "tip_mass_model_kg": self.tip_mass_model,
                "payload_estimate_kg": math.nan if running is None else running}

    def step(self, t: float, motor_angle: float, mass_angles) -> float:
        """Current [A] to apply at the next sample.

        Never raises on bad measurements (see the module docstring); the current is
        always finite and within the inner loop's current limit.
        """
        masses = np.asarray(mass_angles, dtype=float)
        clean = self.guard.screen(t, motor_angle, masses)
        if not clean:
            guard = self.guard
            if guard.mode == REST:
                self._count += 1
                return self._rest(guard.motor_angle, guard.mass_angles)
            if not guard.ready:
                self._count += 1
                return 0.0  # no value to hold yet: the arm rests before the motion
            if guard.mode == NOMINAL and not self._abandoned:
                self._revert_to_nominal()
            motor_angle, masses = guard.motor_angle, guard.mass_angles
        if self._estimating is not None and self.supervisor.phase <= Phase.IDENTIFY:
            self._estimating.update(t, motor_angle, masses)
        if self._count % self.outer_ratio == 0:
            self._outer(t, masses)
        if self.supervisor.phase in (Phase.IDENTIFY, Phase.MOVE):  # open loop, inner rate
            k = min(int(round((t - self.supervisor.phase_start) / self.period)), self._last_index)
            self._tip_reference = self.feedforward.tip_reference[k]
            self._feedforward = self.feedforward.motor_reference(self.feedforward.times[k], self.tip_mass_model)
            self._motor_reference = self._command_free[k] + self.tip_mass_model * self._command_coefficient[k]
        self._count += 1
        if not math.isfinite(self._motor_reference):
            self.guard.output_failed(t, "motor reference", self._motor_reference, clean=clean)
            return self._rest(motor_angle, masses)
        current = self.motor_loop.step(self._motor_reference, motor_angle, masses)
        if not math.isfinite(current):
            self.guard.output_failed(t, "current", current, clean=clean)
            return self._rest(motor_angle, masses)
        return current

    # -- fail-safe ----------------------------------------------------------------------
    def _revert_to_nominal(self) -> None:
        """The ``"nominal"`` fallback: nominal gains and feedforward, no more estimation."""
        self._abandoned = True
        self._estimating = None
        self.gains = np.array(self.feedback.gains)
        self.tip_mass_model = self.arm.tip_mass

    def _rest(self, motor_angle: float, masses: np.ndarray) -> float:
        """The rest mode's current; the references report the angle the motor is held at."""
        current = self.guard.rest_current(self.motor_loop, motor_angle, masses)
        rest = self.guard.rest_angle
        if rest is not None:
            self._motor_reference = self._feedforward = self._tip_reference = rest
        return current

    # -- the outer loop -----------------------------------------------------------------
    def _outer(self, t: float, masses: np.ndarray) -> None:
        if self._previous_masses is not None:
            self._velocity = (masses - self._previous_masses) / self.outer_period  # (17)
        self._previous_masses = masses.copy()
        s = self.settings
        at_rest = bool(np.max(np.abs(masses - self.initial)) <= s.rest_position_tolerance)
        before = self.supervisor.phase
        phase = self.supervisor.update(
            t, estimator_done=self._abandoned or (self.estimator is not None and self.estimator.done),
            at_initial_rest=at_rest)
        if phase != before and phase == Phase.RETURN:
            self._retune(t)
        if phase not in (Phase.IDENTIFY, Phase.MOVE):
            rest = self.target if phase == Phase.HOLD else self.initial
            self._tip_reference = rest
            n = self.arm.n
            error = np.concatenate([rest - masses, -self._velocity])
            self._feedforward = rest
            self._motor_reference = rest + float(self.gains[:2 * n] @ error)

    def _retune(self, t: float) -> None:
        if self._abandoned or self.estimator is None:
            return  # the "nominal" fallback: nothing to retune to
        estimate = self.estimator.estimate
        if estimate is not None:
            self.gains = self.retuned_gains_for(estimate)
            self.retuned_gains = self.gains.copy()
            self.tip_mass_model = estimate
        # rejected: keep the nominal tuning, and say so
        self.guard.record(t, *self.estimate_event(estimate, self.estimator.rejected))

    def retuned_gains_for(self, estimate: float) -> np.ndarray:
        """The feedback gains the ``retune_method`` gives for a tip-mass ``estimate`` [kg]."""
        if self.retune_method == "sampled":
            return tune_on_sampled_loop(
                self.arm.with_tip_mass(estimate), self.feedback.gains,
                design=self.motor_loop.design, target_poles=self.target_poles,
                outer_ratio=self.outer_ratio)
        return retune(self.arm, self.feedback.gains, estimate, method=self.retune_method)

    def estimate_event(self, estimate: float | None, rejected: str | None) -> tuple[str, str]:
        """``(kind, detail)`` of the event recorded when the tuning switches."""
        if estimate is not None:
            return "estimate-released", f"{estimate * 1e3:.4g} g; gains retuned ({self.retune_method})"
        return "estimate-rejected", (f"{rejected}; nominal tuning kept "
                                     f"({self.arm.tip_mass * 1e3:.4g} g)")
