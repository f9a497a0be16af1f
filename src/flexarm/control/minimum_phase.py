"""Tip control of minimum-phase arms, section 4.1 (Figs. 4 and 10).

The law (7) ``θmr = (EI·C_n B)⁻¹ [η − EI·C_n A Θ]`` turns the arm into the rigid body
``m_n θn'' = η`` (8). The tip loop of Fig. 4 then sets

    η = m̂_n · ( Pp'' + Gc(z)·(Pp − θn) )

feedforward of the profile's acceleration plus the PD ``Gc(z)``. The only
payload-dependent quantity is the gain ``m̂_n`` (with EI folded in, as in (24)); the
adaptive controller of Fig. 10 runs the first ``release_after`` seconds of the motion
with the nominal ``m̂_n`` while (19) estimates the tip mass, then retunes ``m̂_n`` to the
estimate (5.2.1). For the single-mass arm (24), (7) is ``θmr = η/2362.5 + θ1``
(docs/reading-the-paper.md §3: (26) is misprinted).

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

The whole step is the compiled block :func:`minimum_phase_step` (guard, estimator (19),
law (7), ``Gc``, motor loop), which ``step()`` and the simulator both call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from ..adapt.payload_estimator import (ESTIMATE, HAS_ESTIMATE, HAS_RUNNING, REJECTED,
                                       REJECTED_VALUE, UNCERTAINTY, RUNNING, S_SCALARS, PayloadEstimator,
                                       estimator_done, estimator_update)
from ..errors import DesignError, describe
from ..jit import inline, jit, part, view
from ..model.arm import Arm
from .controller import (D_ESTIMATOR, D_FILTER, D_GUARD, D_MOTOR, D_OWN, S_ESTIMATOR, S_FILTER,
                         S_GUARD, S_MOTOR, S_OWN, Controller)
from .discrete import DiscreteFilter, filter_step
from .guard import (HAS_REST_ANGLE, MODE, MODE_NOMINAL, MODE_REST, READY, REST_ANGLE,
                    MeasurementGuard, SafetySettings, guard_output_failed, guard_rest_current,
                    guard_screen, guard_screened, log_estimate, log_status)
from .measurement_filter import MeasurementFilter, filter_measurements
from .motor_loop import MotorLoop, motor_loop_step
from .profiles import ParabolicProfile, parabolic_at

__all__ = ["LeadPD", "PAPER_TIP_PD", "MinimumPhaseController", "minimum_phase_step"]

# own design scalars; parts after the common ones
ADAPTIVE, NOMINAL_MASS, ROW_B = range(3)
D_PROFILE, D_GC_B, D_GC_A, D_ROW_A = range(6, 10)
# own state scalars (the signals among them); parts after the common ones
GAIN, ESTIMATING, REVERTED, TIP_REFERENCE, MOTOR_REFERENCE, ETA, RUNNING_ESTIMATE = range(7)
S_GC_Z = 5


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


class MinimumPhaseController(Controller):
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
    measurement_filter
        Corner frequency [rad/s] of the low-pass filter of the measured angles used by the
        tip law and the estimator (:mod:`~flexarm.control.measurement_filter`; the
        paper's: 100), or ``None``.
    """

    kind = 0
    SIGNALS = ("tip_reference", "motor_reference", "eta", "gain_kg", "payload_estimate_kg")

    def __init__(self, arm: Arm, profile: ParabolicProfile, motor_loop: MotorLoop, *,
                 pd: LeadPD = PAPER_TIP_PD, adaptive: bool = False,
                 estimator: PayloadEstimator | None = None, settle_time: float = 1.0,
                 safety: SafetySettings | None = None,
                 measurement_filter: float | None = None) -> None:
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
        row_a = np.array(beam.stiffness[-1])
        row_b = float(beam.input[-1])
        if abs(row_b) < 1e-12 * np.max(np.abs(row_a)):
            raise DesignError("arm: EI*C_n*B is zero; the law (7) cannot be formed")
        self.gc = pd.discrete(self.period)
        gc = DiscreteFilter.from_tf(self.gc)
        self.safety = SafetySettings() if safety is None else safety
        self.guard = MeasurementGuard(self.safety, period=self.period, n=arm.n)
        self.measurement_filter = MeasurementFilter(measurement_filter, period=self.period, n=arm.n)
        own = np.zeros(3)
        own[ADAPTIVE], own[NOMINAL_MASS], own[ROW_B] = self.adaptive, self._nominal_mass, row_b
        self._assemble(own, np.zeros(7),
                       design_parts=(profile.parameters, gc.b, gc.a, row_a),
                       state_parts=(np.zeros(gc.b.size - 1),),
                       signal_indices=(TIP_REFERENCE, MOTOR_REFERENCE, ETA, GAIN, RUNNING_ESTIMATE))
        self.reset()

    def _bind_views(self) -> None:
        super()._bind_views()
        self._gc_state = view(self.state_array, S_GC_Z)

    def reset(self) -> None:
        self.motor_loop.reset()
        self.measurement_filter.reset()
        self._gc_state[:] = 0.0
        if self.estimator is not None:
            self.estimator.reset()
        self.guard.reset()
        own = self._own
        own[:] = 0.0
        own[GAIN] = self._nominal_mass  # m̂_n in Fig. 4
        own[ESTIMATING] = self.estimator is not None
        own[TIP_REFERENCE] = self.profile.initial
        own[RUNNING_ESTIMATE] = math.nan

    @property
    def gain(self) -> float:
        """``m̂_n`` of Fig. 4 in force [kg]."""
        return float(self._own[GAIN])

    @gain.setter
    def gain(self, value: float) -> None:
        self._own[GAIN] = value

    def estimate_event(self, estimate: float | None, rejected: str | None,
                       uncertainty: float = math.nan) -> tuple[str, str]:
        """``(kind, detail)`` of the event recorded when the estimate is released or
        rejected."""
        if estimate is not None:
            return ("estimate-released",
                    f"{self._estimate_text_of(estimate, uncertainty)}; gain m̂_n retuned")
        return "estimate-rejected", (f"{rejected}; nominal tuning kept "
                                     f"({self._nominal_mass * 1e3:.4g} g)")


@jit
def _rest(d, s, own, motor_angle, masses):
    """The rest mode's current; the signals report the angle the motor is held at."""
    gd, gs = part(d, D_GUARD), part(s, S_GUARD)
    current = guard_rest_current(gd, gs, part(d, D_MOTOR), part(s, S_MOTOR), motor_angle, masses)
    if gs[HAS_REST_ANGLE] != 0.0:
        own[TIP_REFERENCE] = gs[REST_ANGLE]
    own[MOTOR_REFERENCE] = own[TIP_REFERENCE]
    own[ETA] = 0.0
    return current


@inline
def _running(d, s, own):
    if part(d, D_OWN)[ADAPTIVE] != 0.0:
        e = part(part(s, S_ESTIMATOR), S_SCALARS)
        own[RUNNING_ESTIMATE] = e[RUNNING] if e[HAS_RUNNING] != 0.0 else math.nan


@jit
def minimum_phase_step(d, s, log, t, motor_angle, masses):
    """One sample of Figs. 4 / 10: ``(current [A], status)``.

    1. the guard screens ``(θm, Θ)`` (held values, or the fallback, on bad samples);
    2. adaptive: (19) is fed; once released, ``m̂_n`` is the estimate (5.2.1);
    3. ``η = m̂_n (Pp'' + Gc(z)(Pp − θn))`` and the law (7)
       ``θmr = (η − EI·C_n A Θ)/(EI·C_n B)``;
    4. the motor loop (4) turns ``θmr`` into the current.
    A non-finite internal value is never used: the guard brings the motor to rest."""
    own_d = part(d, D_OWN)
    own = part(s, S_OWN)
    gd, gs = part(d, D_GUARD), part(s, S_GUARD)
    clean = guard_screen(gd, gs, log, t, motor_angle, masses)
    if not clean:
        screened = guard_screened(gd, gs)
        motor_angle, masses = screened[0], screened[1:]
        if gs[MODE] == MODE_REST:
            current = _rest(d, s, own, motor_angle, masses)
            _running(d, s, own)
            return current, log_status(log)
        if gs[READY] == 0.0:
            return 0.0, log_status(log)  # no value to hold yet: the arm rests before the motion
        if gs[MODE] == MODE_NOMINAL and own[REVERTED] == 0.0:
            own[REVERTED] = 1.0  # the "nominal" fallback: the nominal gain, no more estimation
            own[ESTIMATING] = 0.0
            own[GAIN] = own_d[NOMINAL_MASS]
    if own[ESTIMATING] != 0.0:  # the estimator takes the raw angles (white residuals)
        es = part(s, S_ESTIMATOR)
        estimator_update(part(d, D_ESTIMATOR), es, t, motor_angle, masses)
        e = part(es, S_SCALARS)
        if e[HAS_ESTIMATE] != 0.0:
            own[GAIN] = e[ESTIMATE]  # 5.2.1: retune m̂_n
        if estimator_done(es):
            own[ESTIMATING] = 0.0
            log_estimate(log, t, e[HAS_ESTIMATE] != 0.0, e[ESTIMATE], e[REJECTED],
                     e[UNCERTAINTY] if e[HAS_ESTIMATE] != 0.0 else e[REJECTED_VALUE])
    # the tip law and the compensation use the filtered angles
    masses = filter_measurements(part(d, D_FILTER), part(s, S_FILTER), motor_angle, masses)[1:]
    profile = part(d, D_PROFILE)
    reference = parabolic_at(profile, t, 0)
    acceleration = parabolic_at(profile, t, 2)
    n = masses.size
    y = filter_step(part(d, D_GC_B), part(d, D_GC_A), part(s, S_GC_Z), reference - masses[n - 1])
    eta = own[GAIN] * (acceleration + y)
    row_a = part(d, D_ROW_A)
    total = 0.0
    for i in range(n):
        total += row_a[i] * masses[i]
    motor_reference = (eta - total) / own_d[ROW_B]                            # (7)
    if not math.isfinite(motor_reference):
        guard_output_failed(gd, gs, log, t, 0, motor_reference, clean)
        current = _rest(d, s, own, motor_angle, masses)
        _running(d, s, own)
        return current, log_status(log)
    current = motor_loop_step(part(d, D_MOTOR), part(s, S_MOTOR), motor_reference, motor_angle,
                              masses)
    own[TIP_REFERENCE], own[MOTOR_REFERENCE], own[ETA] = reference, motor_reference, eta
    _running(d, s, own)
    if not math.isfinite(current):
        guard_output_failed(gd, gs, log, t, 1, current, clean)
        current = _rest(d, s, own, motor_angle, masses)
    return current, log_status(log)


MinimumPhaseController.kernel = staticmethod(minimum_phase_step)
