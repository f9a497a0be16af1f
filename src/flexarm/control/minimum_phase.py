"""Tip control of minimum-phase arms, section 4.1 (Figs. 4 and 10).

The law (7) ``θmr = (EI·C_n B)⁻¹ [η − EI·C_n A Θ]`` turns the arm into the rigid body
``m_n θn'' = η`` (8). The tip loop of Fig. 4 then sets

    η = m̂_n · ( Pp'' + Gc(z)·(Pp − θn) )

feedforward of the profile's acceleration plus the PD ``Gc(z)``. The only
payload-dependent quantity is the gain ``m̂_n`` (with EI folded in, as in (24)); the
adaptive controller of Fig. 10 runs the first ``release_after`` seconds of the motion
with the nominal ``m̂_n`` while (19) estimates the tip mass, then retunes ``m̂_n`` to the
estimate (5.2.1). For the single-mass arm (24), (7) is ``θmr = η/2362.5 + θ1``
(docs/paper-notes.md §3: (26) is misprinted).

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
                                       REJECTED_VALUE, RESIDUAL_STD, UNCERTAINTY, RUNNING,
                                       S_SCALARS, PayloadEstimator, estimator_done,
                                       estimator_refined, estimator_update)
from ..conventions import FINAL_WINDOW
from ..errors import DesignError, describe, positive_number
from ..jit import Layout, inline, jit, part, view
from ..model.arm import Arm
from .controller import (D_ESTIMATOR, D_FILTER, D_MOTOR, D_OWN, DESIGN_PREFIX, GUARD_NOMINAL,
                         GUARD_REST, GUARD_WAIT, S_ESTIMATOR, S_FILTER, S_MOTOR, S_OWN,
                         STATE_PREFIX, Controller, guard_entry, output_ok, rest_current)
from .discrete import DiscreteFilter, filter_step
from .guard import (MeasurementGuard, SafetySettings, log_estimate, log_gain_limited,
                    log_refined, log_status)
from .measurement_filter import MeasurementFilter, filter_measurements
from .motor_loop import MotorLoop, motor_loop_step
from .profiles import ParabolicProfile, parabolic_at
from .sampled_loop import current_noise_gain

__all__ = ["LeadPD", "PAPER_TIP_PD", "MinimumPhaseController", "minimum_phase_step",
           "noise_limited_gain", "tip_pd_for_filter"]

# own design scalars; parts after the common ones
OWN_DESIGN = Layout("ADAPTIVE NOMINAL_MASS ROW_B NOISE_BUDGET")
ADAPTIVE, NOMINAL_MASS, ROW_B, NOISE_BUDGET = OWN_DESIGN
DESIGN = Layout("D_PROFILE D_GC_B D_GC_A D_ROW_A D_NOISE_MASS D_NOISE_GAIN", after=DESIGN_PREFIX)
D_PROFILE, D_GC_B, D_GC_A, D_ROW_A, D_NOISE_MASS, D_NOISE_GAIN = DESIGN
# own state scalars (the signals among them); parts after the common ones
OWN_STATE = Layout("GAIN ESTIMATING REVERTED TIP_REFERENCE MOTOR_REFERENCE ETA RUNNING_ESTIMATE "
                   "RETUNED")
(GAIN, ESTIMATING, REVERTED, TIP_REFERENCE, MOTOR_REFERENCE, ETA, RUNNING_ESTIMATE,
 RETUNED) = OWN_STATE
STATE = Layout("S_GC_Z", after=STATE_PREFIX)
S_GC_Z, = STATE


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


def _dominant_damping(poles: np.ndarray) -> float:
    """Damping ratio of the slowest complex pair (1 if there is none)."""
    pairs = poles[poles.imag > 1e-9]
    if pairs.size == 0:
        return 1.0
    slowest = pairs[np.argmax(pairs.real)]
    return float(-slowest.real / abs(slowest))


def tip_pd_for_filter(arm: Arm, pd: LeadPD, *, design, filter_alpha: float,
                      period: float) -> LeadPD:
    """The tip PD re-tuned for a measurement filter: ``Kp`` scaled so that the sampled loop
    that runs (law (7), ``Gc``, the inner loop, the filter; :func:`~flexarm.control.
    sampled_loop.minimum_phase_scheme_poles`) has the damping of its slowest complex pair
    that ``pd`` has without the filter (the paper's (27): ζ ≈ 0.25).

    The filter's lag takes damping away (ζ 0.25 → 0.11 at 100 rad/s with the paper's
    ``Gc``); a lower ``Kp`` gives it back, at a lower bandwidth and with less current noise
    (0.39 instead of 0.57 A per mrad of noise at 54 g). The scale is found by bisection
    on ``(0, 1]``; ``pd`` itself if the filtered loop is already as damped.
    """
    from .sampled_loop import minimum_phase_scheme_poles

    def damping(scale: float, alpha: float | None) -> float:
        scaled = LeadPD(kp=pd.kp * scale, td=pd.td, tau=pd.tau)
        gc = DiscreteFilter.from_tf(scaled.discrete(period))
        poles = minimum_phase_scheme_poles(arm, design=design, gc_filter=gc, gain=arm.tip_mass,
                                           filter_alpha=alpha)
        return _dominant_damping(poles) if np.all(poles.real < 0) else -1.0

    target = damping(1.0, None)
    if damping(1.0, filter_alpha) >= target:
        return pd
    low, high = 0.05, 1.0
    if damping(low, filter_alpha) < target:
        raise DesignError(f"measurement filter: no tip PD gain gives the loop the damping "
                          f"{target:.3g} of the unfiltered design; use a higher corner frequency")
    for _ in range(40):
        middle = 0.5 * (low + high)
        if damping(middle, filter_alpha) >= target:
            low = middle
        else:
            high = middle
    return LeadPD(kp=pd.kp * low, td=pd.td, tau=pd.tau)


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
        tip law (:mod:`~flexarm.control.measurement_filter`; the paper's: 100), or
        ``None``. The estimator takes the raw angles.
    noise_budget
        Adaptive, with (19) solved for the compliance: the largest standard deviation of
        the current noise [A] the retuned loop may make from the sensor noise the
        estimator's residuals show (:func:`noise_limited_gain`); the retuned gain ``m̂_n``
        is limited to stay within it (a ``"gain-limited"`` event says so). ``None``: no
        limit.
    """

    SIGNALS = ("tip_reference", "motor_reference", "eta", "gain_kg", "payload_estimate_kg")

    def __init__(self, arm: Arm, profile: ParabolicProfile, motor_loop: MotorLoop, *,
                 pd: LeadPD = PAPER_TIP_PD, adaptive: bool = False,
                 estimator: PayloadEstimator | None = None, settle_time: float = 1.0,
                 safety: SafetySettings | None = None,
                 measurement_filter: float | None = None,
                 noise_budget: float | None = None) -> None:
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
        #: Shortest run whose final stability window (FINAL_WINDOW) follows the motion [s].
        self.minimum_duration = profile.end + FINAL_WINDOW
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
        noise_masses, noise_gains = self._noise_table(noise_budget, gc)
        own = OWN_DESIGN.zeros()
        own[ADAPTIVE], own[NOMINAL_MASS], own[ROW_B] = self.adaptive, self._nominal_mass, row_b
        own[NOISE_BUDGET] = 0.0 if noise_masses.size == 0 else noise_budget
        self._assemble(own, OWN_STATE.zeros(),
                       design_parts={D_PROFILE: profile.parameters, D_GC_B: gc.b, D_GC_A: gc.a,
                                     D_ROW_A: row_a, D_NOISE_MASS: noise_masses,
                                     D_NOISE_GAIN: noise_gains},
                       state_parts={S_GC_Z: np.zeros(gc.b.size - 1)},
                       signal_indices=(TIP_REFERENCE, MOTOR_REFERENCE, ETA, GAIN, RUNNING_ESTIMATE))
        self.reset()

    def _noise_table(self, budget: float | None, gc: DiscreteFilter
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Tip masses ``m`` (log grid over the estimator's range) and the current-noise
        gain [A per rad of mass-angle noise] of the loop retuned for each (``m̂_n = m`` on
        the arm with tip mass ``m``), for :func:`noise_limited_gain`; empty without a
        budget or an estimator whose residuals measure the noise."""
        self.noise_budget = None if budget is None else positive_number(
            "noise_budget", budget, error=DesignError, unit="A")
        estimator = self.estimator
        if (budget is None or estimator is None
                or not estimator.properties.white_tip_residuals(estimator.regression)):
            return np.zeros(0), np.zeros(0)
        low, high = estimator.mass_range
        masses = np.geomspace(low, high, 49)
        alpha = self.measurement_filter.alpha
        gains = np.array([current_noise_gain(self.arm.with_tip_mass(m), design=self.motor_loop.design,
                                             gc_filter=gc, gain=m, filter_alpha=alpha)
                          for m in masses])
        return masses, gains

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
def noise_limited_gain(masses, gains, estimate, noise, budget):
    """The retuned ``m̂_n`` [kg]: the ``estimate``, or less if the loop retuned for it
    would turn the sensor ``noise`` [rad] into more than ``budget`` [A] of current noise
    (standard deviation): then the largest tip mass of the table ``(masses, gains)``
    (current-noise gain [A/rad] of the loop retuned for each mass, increasing masses)
    whose loop stays within the budget, interpolated; the table's smallest mass if none.
    A lower ``m̂_n`` than the tip mass slows the tip loop but keeps it stable (Fig. 13,
    nominal), while saturating noise does not. Returns ``(gain, predicted)``:
    ``predicted`` [A] is the current noise at the full estimate."""
    count = masses.size
    if count == 0 or not (noise > 0.0) or not math.isfinite(noise):
        return estimate, math.nan
    predicted = noise * np.interp(estimate, masses, gains)
    if predicted <= budget:
        return estimate, predicted
    allowed = masses[0]
    for i in range(1, count):
        if noise * gains[i] > budget:
            below, above = noise * gains[i - 1], noise * gains[i]
            if below <= budget:
                fraction = (budget - below) / (above - below)
                allowed = masses[i - 1] + fraction * (masses[i] - masses[i - 1])
            break
        allowed = masses[i]
    return min(estimate, allowed), predicted


@jit
def _rest(d, s, own, motor_angle, masses):
    """The rest mode's current; the signals report the angle the motor is held at."""
    own[ETA] = 0.0
    return rest_current(d, s, own, motor_angle, masses, TIP_REFERENCE, MOTOR_REFERENCE)


@inline
def _running(d, s, own):
    if part(d, D_OWN)[ADAPTIVE] != 0.0:
        e = part(part(s, S_ESTIMATOR), S_SCALARS)
        own[RUNNING_ESTIMATE] = e[RUNNING] if e[HAS_RUNNING] != 0.0 else math.nan


@jit
def _retune(d, own, own_d, e, log, t):
    """``m̂_n`` = the estimate, within the noise budget (:func:`noise_limited_gain`)."""
    budget = own_d[NOISE_BUDGET]
    gain, predicted = noise_limited_gain(part(d, D_NOISE_MASS), part(d, D_NOISE_GAIN),
                                         e[ESTIMATE], e[RESIDUAL_STD], budget)
    own[GAIN] = gain
    if gain < e[ESTIMATE]:
        log_gain_limited(log, t, e[ESTIMATE], gain, e[RESIDUAL_STD], predicted, budget)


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
    action, clean, motor_angle, masses = guard_entry(d, s, log, t, motor_angle, masses)
    if action == GUARD_REST:
        current = _rest(d, s, own, motor_angle, masses)
        _running(d, s, own)
        return current, log_status(log)
    if action == GUARD_WAIT:
        return 0.0, log_status(log)  # no value to hold yet: the arm rests before the motion
    if action == GUARD_NOMINAL and own[REVERTED] == 0.0:
        own[REVERTED] = 1.0  # the "nominal" fallback: the nominal gain, no more estimation
        own[ESTIMATING] = 0.0
        own[GAIN] = own_d[NOMINAL_MASS]
    if own[ESTIMATING] != 0.0:  # the estimator takes the raw angles (white residuals)
        es = part(s, S_ESTIMATOR)
        estimator_update(part(d, D_ESTIMATOR), es, t, motor_angle, masses)
        e = part(es, S_SCALARS)
        released = e[HAS_ESTIMATE] != 0.0 and own[RETUNED] == 0.0
        if released:
            log_estimate(log, t, True, e[ESTIMATE], 0, e[UNCERTAINTY])
        done = estimator_done(es)
        if done:
            own[ESTIMATING] = 0.0
            if e[HAS_ESTIMATE] == 0.0:
                log_estimate(log, t, False, e[ESTIMATE], e[REJECTED], e[REJECTED_VALUE])
            elif estimator_refined(es):
                log_refined(log, t, e[ESTIMATE], e[UNCERTAINTY])
        if released or (done and estimator_refined(es)):  # 5.2.1: retune m̂_n (noise budget)
            own[RETUNED] = 1.0
            _retune(d, own, own_d, e, log, t)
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
    if not output_ok(d, s, log, t, 0, motor_reference, clean):
        current = _rest(d, s, own, motor_angle, masses)
        _running(d, s, own)
        return current, log_status(log)
    current = motor_loop_step(part(d, D_MOTOR), part(s, S_MOTOR), motor_reference, motor_angle,
                              masses)
    own[TIP_REFERENCE], own[MOTOR_REFERENCE], own[ETA] = reference, motor_reference, eta
    _running(d, s, own)
    if not output_ok(d, s, log, t, 1, current, clean):
        current = _rest(d, s, own, motor_angle, masses)
    return current, log_status(log)


MinimumPhaseController.kernel = staticmethod(minimum_phase_step)
