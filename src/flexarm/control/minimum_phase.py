"""Tip control of minimum-phase arms, section 4.1 (Figs. 4 and 10).

The law (7) ``θmr = (EI·C_n B)⁻¹ [η − EI·C_n A Θ]`` turns the arm into the rigid body
``m_n θn'' = η`` (8). The tip loop of Fig. 4 then sets

    η = m̂_n · ( Pp'' + Gc(z)·(Pp − θn) )

feedforward of the profile's acceleration plus the PD ``Gc(z)``. The only
payload-dependent quantity is the gain ``m̂_n`` (with EI folded in, as in (24)); the
adaptive controller of Fig. 10 runs the first ``release_after`` seconds of the motion
with the nominal ``m̂_n`` while (19) estimates the tip mass, then retunes ``m̂_n`` to the
estimate (5.2.1). For the single-mass arm (24), (7) is ``θmr = η/2362.5 + θ1``
(PAPER-NOTES: (26) is misprinted).

``Gc(z)`` is the Tustin image of the analog lead ``Kp (1 + Td s)/(1 + τ s)``; the
defaults are the analog values whose Tustin image at 3 ms is the paper's (27),
``3281.25 (1 − 0.987 z⁻¹)/(1 − 0.74 z⁻¹)``.

Fail-safe (issue 6): ``step()`` first screens the measurements with a
:class:`~flexarm.control.guard.MeasurementGuard` (the rule is in that module). A bad
value is replaced by the channel's last good one; after ``max_bad_samples`` bad samples
in a row the controller falls back — ``"rest"``: the inner loop holds the motor at its
last good angle (``tip_reference`` and ``motor_reference`` then report that angle);
``"nominal"``: the gain ``m̂_n`` returns to the nominal tip mass and the estimator
stops. The released or rejected estimate is recorded as an event; ``events`` and
``bad_samples`` report what happened since ``reset()``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from ..adapt.payload_estimator import PayloadEstimator
from ..errors import DesignError, describe
from ..model.arm import Arm
from .discrete import DiscreteFilter
from .guard import NOMINAL, REST, GuardReport, MeasurementGuard, SafetySettings
from .motor_loop import MotorLoop
from .profiles import ParabolicProfile

__all__ = ["LeadPD", "PAPER_TIP_PD", "MinimumPhaseController"]


@dataclass(frozen=True)
class LeadPD:
    """Analog PD with a roll-off pole, ``Gc(s) = Kp (1 + Td s)/(1 + τ s)``.

    ``Kp`` [s⁻²] and ``Td`` [s] act on the tip error of the double integrator (8);
    ``tau`` [s] filters the derivative.
    """

    kp: float
    td: float
    tau: float

    def __post_init__(self) -> None:
        for name in ("kp", "td", "tau"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise DesignError(f"tip PD.{name}: expected a positive number, got {describe(value)}")

    def analog(self) -> control.TransferFunction:
        return control.tf([self.kp * self.td, self.kp], [self.tau, 1.0])

    def discrete(self, period: float) -> control.TransferFunction:
        """Tustin discretisation with python-control (equation (27) at 3 ms)."""
        return control.c2d(self.analog(), period, method="tustin")


def _lead_from_tustin(gain: float, zero: float, pole: float, period: float) -> LeadPD:
    """The analog lead whose Tustin image is ``gain (1 − zero z⁻¹)/(1 − pole z⁻¹)``."""
    s_zero = 2.0 / period * (zero - 1.0) / (zero + 1.0)
    s_pole = 2.0 / period * (pole - 1.0) / (pole + 1.0)
    return LeadPD(kp=gain * (1.0 - zero) / (1.0 - pole), td=-1.0 / s_zero, tau=-1.0 / s_pole)


#: The analog design behind (27): Kp ≈ 164.06 s⁻², Td ≈ 0.2293 s, τ ≈ 0.01004 s.
PAPER_TIP_PD = _lead_from_tustin(3281.25, 0.987, 0.74, 0.003)


class MinimumPhaseController(GuardReport):
    """Nominal or adaptive controller of Figs. 4 and 10 (inner loop included).

    Implements the controller interface: ``period``, ``reset()``,
    ``step(t, motor_angle, mass_angles) -> current``, ``payload_estimate``; plus
    ``signals()`` for logging and ``horizon`` (suggested run length).

    Parameters
    ----------
    arm
        Nominal arm the controller is designed for (its tip mass is ``m̂_n``).
    profile
        Tip reference ``Pp``.
    motor_loop
        The inner loop (its period is the controller's period).
    pd
        Analog tip PD, discretised at the motor loop's period by Tustin.
    adaptive
        Estimate the tip mass and retune ``m̂_n`` (Fig. 10); otherwise nominal (Fig. 4).
    estimator
        A :class:`PayloadEstimator` (used when ``adaptive``).
    settle_time
        Added after the profile's end in ``horizon`` [s].
    safety
        Measurement screening and fallback (:class:`~flexarm.control.guard.SafetySettings`);
        ``None``: the defaults.
    """

    def __init__(self, arm: Arm, profile: ParabolicProfile, motor_loop: MotorLoop, *,
                 pd: LeadPD = PAPER_TIP_PD, adaptive: bool = False,
                 estimator: PayloadEstimator | None = None, settle_time: float = 1.0,
                 safety: SafetySettings | None = None) -> None:
        if not arm.is_minimum_phase():
            raise DesignError(
                f"arm {arm.name!r}: the tip transfer function has right half-plane zeros "
                f"{describe(arm.non_minimum_phase_zeros().round(4).tolist())}; the minimum-phase "
                "scheme (4.1) would make the motor unstable — use the general scheme (4.2)"
            )
        if adaptive and estimator is None:
            raise DesignError("adaptive controller: an estimator is required")
        self.arm = arm
        self.profile = profile
        self.motor_loop = motor_loop
        self.period = motor_loop.period
        self.pd = pd
        self.adaptive = adaptive
        self.estimator = estimator if adaptive else None
        self.horizon = profile.end + settle_time
        #: Shortest run whose final 0.3 s stability window follows the motion [s].
        self.minimum_duration = profile.end + 0.3
        beam = arm.beam
        self._nominal_mass = arm.tip_mass
        self._row_a = np.array(beam.stiffness[-1])
        self._row_b = float(beam.input[-1])
        if abs(self._row_b) < 1e-12 * np.max(np.abs(self._row_a)):
            raise DesignError("arm: EI*C_n*B is zero; the law (7) cannot be formed")
        self.gc = pd.discrete(self.period)
        self._gc = DiscreteFilter.from_tf(self.gc)
        self.safety = SafetySettings() if safety is None else safety
        self.guard = MeasurementGuard(self.safety, period=self.period, n=arm.n)
        self.reset()

    def reset(self) -> None:
        self.motor_loop.reset()
        self._gc.reset()
        if self.estimator is not None:
            self.estimator.reset()
        self.guard.reset()
        self._estimating = self.estimator  # None once the estimate is released or rejected
        self._reverted = False             # the "nominal" fallback has been applied
        self.gain = self._nominal_mass  # m̂_n in Fig. 4
        self._signals = {"tip_reference": self.profile.initial, "motor_reference": 0.0,
                         "eta": 0.0, "gain_kg": self.gain, "payload_estimate_kg": math.nan}

    @property
    def payload_estimate(self) -> float | None:
        """The released tip-mass estimate [kg], or ``None``."""
        return None if self.estimator is None else self.estimator.estimate

    def signals(self) -> dict[str, float]:
        """Internal signals of the last ``step`` (for logging)."""
        return dict(self._signals)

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
                return self._rest(guard.motor_angle, guard.mass_angles)
            if not guard.ready:
                return 0.0  # no value to hold yet: the arm rests before the motion
            if guard.mode == NOMINAL and not self._reverted:
                self._revert_to_nominal()
            motor_angle, masses = guard.motor_angle, guard.mass_angles
        estimator = self._estimating
        if estimator is not None:
            estimator.update(t, motor_angle, masses)
            if estimator.estimate is not None:
                self.gain = estimator.estimate  # 5.2.1: retune m̂_n
            if estimator.done:
                self._estimation_done(t)
        reference = self.profile.evaluate(t, 0)
        acceleration = self.profile.evaluate(t, 2)
        eta = self.gain * (acceleration + self._gc.step(reference - masses[-1]))
        motor_reference = (eta - float(self._row_a @ masses)) / self._row_b  # (7)
        if not math.isfinite(motor_reference):
            self.guard.output_failed(t, "motor reference", motor_reference, clean=clean)
            return self._rest(motor_angle, masses)
        current = self.motor_loop.step(motor_reference, motor_angle, masses)
        running = None if self.estimator is None else self.estimator.running
        self._signals = {"tip_reference": reference, "motor_reference": motor_reference,
                         "eta": eta, "gain_kg": self.gain,
                         "payload_estimate_kg": math.nan if running is None else running}
        if not math.isfinite(current):
            self.guard.output_failed(t, "current", current, clean=clean)
            return self._rest(motor_angle, masses)
        return current

    # -- fail-safe ----------------------------------------------------------------------
    def _estimation_done(self, t: float) -> None:
        """Report the released or rejected estimate; stop feeding the estimator."""
        estimator = self._estimating
        self._estimating = None
        self.guard.record(t, *self.estimate_event(estimator.estimate, estimator.rejected))

    def estimate_event(self, estimate: float | None, rejected: str | None) -> tuple[str, str]:
        """``(kind, detail)`` of the event recorded when the estimate is released or
        rejected."""
        if estimate is not None:
            return "estimate-released", f"{estimate * 1e3:.4g} g; gain m̂_n retuned"
        return "estimate-rejected", (f"{rejected}; nominal tuning kept "
                                     f"({self._nominal_mass * 1e3:.4g} g)")

    def _revert_to_nominal(self) -> None:
        """The ``"nominal"`` fallback: the nominal gain, no more estimation."""
        self._reverted = True
        self._estimating = None
        self.gain = self._nominal_mass

    def _rest(self, motor_angle: float, masses: np.ndarray) -> float:
        """The rest mode's current; the signals report the angle the motor is held at."""
        guard = self.guard
        current = guard.rest_current(self.motor_loop, motor_angle, masses)
        rest = guard.rest_angle
        hold = self._signals["tip_reference"] if rest is None else rest
        running = None if self.estimator is None else self.estimator.running
        self._signals = {"tip_reference": hold, "motor_reference": hold, "eta": 0.0,
                         "gain_kg": self.gain,
                         "payload_estimate_kg": math.nan if running is None else running}
        return current
