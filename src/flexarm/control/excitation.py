"""An identification experiment that needs no beam model: the motor loop of Fig. 3 on
the motor alone, tracking a band-limited multisine (or chirp) motor angle.

The reference ``θmr(t)`` is

    θmr(t) = θ0 + w(t) · Σ_k A_k sin(ω_k (t − t0) + φ_k)          (multisine)
    θmr(t) = θ0 + w(t) · A(t) sin(φ(t)),  φ' = ω(t) log-swept     (chirp)

over the band ``[ω_lo, ω_hi]`` asked: the lines ``ω_k = 2πk/T`` (``T`` the excitation's
duration) inside it, each of amplitude ``A_k ∝ 1/ω_k`` (a flat *velocity* spectrum: every
line moves the motor as fast, so low lines do not need a large travel nor high lines a
large current), ``w(t)`` a raised-cosine ramp in and out (``ramp`` [s] each, so the
motor starts and ends at rest and the current has no step), after ``rest`` [s] at rest
(where the sensors' offsets are seen) and followed by ``settle`` [s] at rest.

The multisine's phases start at Schroeder's (a low crest factor for any amplitude
spectrum) and are improved by the clipping iteration of Van der Ouderaa, Schoukens &
Renneboog (1988): clip the predicted current at a fraction of its peak, keep the phases
of the clipped signal's lines, restore their amplitudes. The crest factor (peak / RMS)
of the predicted current is reported (:attr:`ExcitationSignal.crest_factor`).

The amplitude is the largest for which, on the motor model (2) without the beam,

* the predicted current ``(J θmr'' + V θmr' + CF)/K`` stays within ``current_fraction``
  of the amplifier's limit (half by default: the beam's coupling torque (3), which the
  loop does not compensate, the loop's tracking error and the friction's sign changes
  take the rest), and
* the motor angle stays within ``max_angle`` of where it starts.

The loop is the paper's inner loop (:class:`~flexarm.control.motor_loop.MotorLoop`)
with the Coulomb-friction part of (4) only: the coupling part needs the beam's ``H``,
which is what the experiment is to measure. Its command is further limited to
``current_margin`` of the amplifier's limit, so that the amplifier never saturates and
the logged command is the current applied (the identification refuses logs with
saturated currents). The mass angles are only logged.

On a real arm the controller is stepped like any flexarm controller (``period``,
``reset()``, ``step(t, θm, Θ) -> current``); a non-finite motor reading or a motor more
than ``abort_error`` [rad] away from its reference stops the excitation (zero current
from then on, an ``"excitation-stopped"`` event).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from ..conventions import COUNT_SLACK
from ..errors import DesignError, describe, positive_number
from ..model.arm import Arm, Motor
from .motor_loop import PAPER_MOTOR_LOOP, MotorLoop, MotorLoopDesign

__all__ = ["ExcitationSignal", "ExcitationController", "design_excitation",
           "build_excitation", "EXCITATION_KINDS", "DEFAULT_BAND", "DEFAULT_DURATION"]

EXCITATION_KINDS = ("multisine", "chirp")
#: Default band [rad/s]: the first two clamped modes of the paper's arms (6.0-6.6 and
#: 40 rad/s), of the three-mass example (3.0, 18.8 rad/s) and of the distributed example
#: beam (5.9, 59.5 rad/s) lie inside it.
DEFAULT_BAND = (2.0, 100.0)
#: Default excitation length [s] (ramps included).
DEFAULT_DURATION = 20.0
DEFAULT_RAMP = 1.0
DEFAULT_REST = 0.5
DEFAULT_SETTLE = 1.0
#: Share of the current limit the predicted current may use (the design budget).
DEFAULT_CURRENT_FRACTION = 0.5
#: Share of the current limit the command is clipped to (never the amplifier's limit).
DEFAULT_CURRENT_MARGIN = 0.9
DEFAULT_MAX_ANGLE = 0.1
DEFAULT_ABORT_ERROR = 0.3
#: Clipping iterations of the crest-factor reduction, and the clip level (fraction of
#: the current peak) they start from.
_CLIP_ITERATIONS = 60
_CLIP_LEVEL = 0.85


def _time(name: str, value, *, allow_zero: bool = False) -> float:
    return positive_number(name, value, error=DesignError, allow_zero=allow_zero, unit="s")


@dataclass(frozen=True, eq=False)
class ExcitationSignal:
    """A designed excitation: the motor reference at the controller's samples.

    Attributes
    ----------
    kind
        ``"multisine"`` or ``"chirp"``.
    band
        ``(ω_lo, ω_hi)`` [rad/s].
    period
        Sample period [s].
    start, duration, ramp, settle
        When the excitation starts (after the rest) [s], how long it lasts (ramps
        included) [s], each ramp's length [s], the rest after it [s].
    frequencies, amplitudes, phases
        The multisine's lines [rad/s], amplitudes [rad] and phases [rad] (a chirp: its
        start and end frequencies, its amplitude at the start, and 0).
    reference
        ``θmr − θ0`` at the samples ``k·period``, ``k = 0 … len − 1`` [rad] (0 at rest).
    predicted_current
        ``(J θmr'' + V θmr' + CF·sign θmr')/K`` at the samples [A] (the motor model (2)
        without the beam).
    crest_factor
        Peak over RMS of the predicted current over the excitation (ramps excluded).
    """

    kind: str
    band: tuple[float, float]
    period: float
    start: float
    duration: float
    ramp: float
    settle: float
    frequencies: np.ndarray
    amplitudes: np.ndarray
    phases: np.ndarray
    reference: np.ndarray
    predicted_current: np.ndarray
    crest_factor: float

    @property
    def horizon(self) -> float:
        """Length of the whole experiment [s]: rest, excitation, settle."""
        return self.start + self.duration + self.settle

    @property
    def peak_angle(self) -> float:
        """Largest ``|θmr − θ0|`` [rad]."""
        return float(np.max(np.abs(self.reference)))

    @property
    def peak_current(self) -> float:
        """Largest ``|predicted current|`` [A]."""
        return float(np.max(np.abs(self.predicted_current)))

    def at(self, t: float) -> float:
        """``θmr − θ0`` at time ``t`` [s]: the sample's value, linear between samples,
        0 before the start and after the table."""
        x = t / self.period
        if not x > 0.0:
            return float(self.reference[0])
        last = self.reference.size - 1
        if x >= last:
            return float(self.reference[last])
        k = int(math.floor(x))
        fraction = x - k
        return float(self.reference[k] + fraction * (self.reference[k + 1] - self.reference[k]))


def _window(t: np.ndarray, duration: float, ramp: float) -> np.ndarray:
    """Raised-cosine ramps of ``ramp`` [s] at both ends of ``[0, duration]`` (0 outside)."""
    w = np.ones_like(t)
    rising = t < ramp
    w[rising] = 0.5 - 0.5 * np.cos(np.pi * t[rising] / ramp)
    falling = t > duration - ramp
    w[falling] = 0.5 - 0.5 * np.cos(np.pi * (duration - t[falling]) / ramp)
    w[(t < 0.0) | (t > duration)] = 0.0
    return w


def _motor_current(motor: Motor, angle: np.ndarray, period: float) -> np.ndarray:
    """``(J θ'' + V θ' + CF·sign θ')/K`` of a sampled angle (central differences)."""
    velocity = np.gradient(angle, period)
    acceleration = np.gradient(velocity, period)
    sign = np.sign(velocity)
    return (motor.inertia * acceleration + motor.viscous_friction * velocity
            + motor.coulomb_friction * sign) / motor.torque_constant


def _schroeder(power: np.ndarray) -> np.ndarray:
    """Schroeder's phases ``φ_k = −2π Σ_{l<k} (k − l) p_l`` for relative powers ``p``."""
    k = np.arange(power.size)
    cumulative = np.concatenate([[0.0], np.cumsum(power)[:-1]])
    weighted = np.concatenate([[0.0], np.cumsum(power * k)[:-1]])
    return -2.0 * np.pi * (k * cumulative - weighted)


def _lines(band: tuple[float, float], duration: float) -> np.ndarray:
    base = 2.0 * np.pi / duration
    k = np.arange(math.ceil(band[0] / base - COUNT_SLACK),
                  math.floor(band[1] / base + COUNT_SLACK) + 1)
    return k[k >= 1] * base


def _multisine_phases(omega: np.ndarray, gain: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Phases of the lines (angle amplitudes ``1/ω``) lowering the crest factor of the
    linear predicted current, whose lines have amplitudes ``|gain|/ω`` and phases
    ``φ + arg gain`` (:func:`_schroeder`, then the clipping iteration)."""
    current_amplitude = np.abs(gain) / omega
    power = current_amplitude**2 / np.sum(current_amplitude**2)
    phases = _schroeder(power)
    shift = np.angle(gain)
    basis = np.exp(1j * np.outer(t, omega))                     # samples × lines
    for _ in range(_CLIP_ITERATIONS):
        signal = np.real(basis @ (current_amplitude * np.exp(1j * phases)))
        level = _CLIP_LEVEL * np.max(np.abs(signal))
        clipped = np.clip(signal, -level, level)
        # the clipped signal's lines (least squares on the sampled basis: exact for
        # lines on the period's grid sampled over whole periods)
        coefficients = 2.0 * (basis.conj().T @ clipped) / t.size
        phases = np.angle(coefficients)
    return phases - shift


def design_excitation(motor: Motor, *, band=DEFAULT_BAND, duration: float = DEFAULT_DURATION,
                      kind: str = "multisine", ramp: float = DEFAULT_RAMP,
                      rest: float = DEFAULT_REST, settle: float = DEFAULT_SETTLE,
                      period: float = PAPER_MOTOR_LOOP.period,
                      current_fraction: float = DEFAULT_CURRENT_FRACTION,
                      max_angle: float = DEFAULT_MAX_ANGLE,
                      amplitude: float | None = None) -> ExcitationSignal:
    """Design the excitation of :mod:`flexarm.control.excitation` for ``motor``.

    Parameters
    ----------
    motor
        The motor (``J``, ``V``, ``K``, ``CF``, current limit): the amplitude is set on
        its model (2) without the beam.
    band
        ``(ω_lo, ω_hi)`` [rad/s], ``0 < ω_lo < ω_hi`` below the Nyquist frequency.
    duration
        Length of the excitation, ramps included [s]; the multisine's lines are the
        multiples of ``2π/duration`` in the band.
    kind
        ``"multisine"`` (default) or ``"chirp"`` (a logarithmic sweep from ``ω_lo`` to
        ``ω_hi``, amplitude ``∝ 1/ω``).
    ramp, rest, settle
        Raised-cosine ramp in and out [s]; rest before [s]; rest after [s].
    period
        The controller's sample period [s].
    current_fraction
        Share of ``motor.current_limit`` the predicted current may reach.
    max_angle
        Largest motor excursion from the start [rad].
    amplitude
        The peak excursion [rad] instead of the largest both limits allow (it must
        respect them).

    Raises
    ------
    DesignError
        On a band outside ``(0, π/period)`` or empty of lines, a duration too short for
        its ramps, an unknown kind, or an amplitude beyond the limits.
    """
    if not isinstance(motor, Motor):
        raise DesignError(f"motor: expected a flexarm Motor, got {describe(motor)}")
    if kind not in EXCITATION_KINDS:
        raise DesignError(f"kind: expected one of {', '.join(EXCITATION_KINDS)}, got {describe(kind)}")
    period = _time("period", period)
    duration, ramp = _time("duration", duration), _time("ramp", ramp)
    rest, settle = _time("rest", rest, allow_zero=True), _time("settle", settle, allow_zero=True)
    if 2.0 * ramp >= duration:
        raise DesignError(f"duration: expected more than the two ramps ({2 * ramp:g} s), got "
                          f"{duration:g} s")
    try:
        low, high = (float(b) for b in band)
    except (TypeError, ValueError):
        raise DesignError(f"band: expected (low, high) in rad/s, got {describe(band)}") from None
    nyquist = math.pi / period
    if not (0.0 < low < high <= 0.5 * nyquist and math.isfinite(high)):
        raise DesignError(f"band: expected 0 < low < high <= {0.5 * nyquist:.4g} rad/s (half the "
                          f"Nyquist frequency of the {period * 1e3:g} ms sampling), got "
                          f"{describe(band)}")
    current_fraction = positive_number("current_fraction", current_fraction, error=DesignError)
    if current_fraction >= 1.0:
        raise DesignError(f"current_fraction: expected a share of the current limit below 1, "
                          f"got {current_fraction:g}")
    max_angle = positive_number("max_angle", max_angle, error=DesignError, unit="rad")
    samples = int(round((rest + duration + settle) / period)) + 1
    t = np.arange(samples) * period - rest
    inside = (t >= 0.0) & (t <= duration)
    window = _window(t, duration, ramp)
    if kind == "multisine":
        omega = _lines((low, high), duration)
        if omega.size < 2:
            raise DesignError(f"band: {low:g}-{high:g} rad/s holds {omega.size} line(s) of a "
                              f"{duration:g} s multisine (spacing {2 * np.pi / duration:.4g} "
                              "rad/s); expected a wider band or a longer duration")
        gain = (-motor.inertia * omega**2 + 1j * motor.viscous_friction * omega) / motor.torque_constant
        grid = np.arange(int(round(duration / period))) * period
        phases = _multisine_phases(omega, gain, grid)
        unit = np.sin(np.outer(np.where(inside, t, 0.0), omega) + phases) @ (1.0 / omega)
        frequencies, relative = omega, 1.0 / omega
    else:
        # log sweep: ω(t) = ω_lo (ω_hi/ω_lo)^(t/duration), amplitude ∝ 1/ω(t)
        rate = math.log(high / low) / duration
        tau = np.clip(t, 0.0, duration)
        phase = low / rate * np.expm1(rate * tau)
        unit = np.sin(phase) * np.exp(-rate * tau) / low
        frequencies, relative, phases = np.array([low, high]), np.array([1.0 / low, 1.0 / high]), \
            np.zeros(2)
    unit = unit * window
    peak = float(np.max(np.abs(unit)))
    unit /= peak
    linear = _motor_current(dataclasses.replace(motor, coulomb_friction=0.0,
                                                static_friction=None), unit, period)
    limit = current_fraction * motor.current_limit - motor.coulomb_friction / motor.torque_constant
    if limit <= 0.0:
        raise DesignError(f"current_fraction: {current_fraction:g} of the {motor.current_limit:g} A "
                          "limit does not exceed the current of the Coulomb friction "
                          f"({motor.coulomb_friction / motor.torque_constant:.3g} A); expected more")
    largest = min(max_angle, limit / float(np.max(np.abs(linear))))
    if amplitude is None:
        amplitude = largest
    else:
        amplitude = positive_number("amplitude", amplitude, error=DesignError, unit="rad")
        if amplitude > largest * (1 + 1e-12):
            raise DesignError(f"amplitude: expected at most {largest:.4g} rad (max_angle "
                              f"{max_angle:g} rad, and the predicted current within "
                              f"{current_fraction:g} of the {motor.current_limit:g} A limit), got "
                              f"{amplitude:g} rad")
    reference = amplitude * unit
    reference.setflags(write=False)
    current = _motor_current(motor, reference, period)
    current.setflags(write=False)
    core = (t >= ramp) & (t <= duration - ramp)
    crest = float(np.max(np.abs(linear[core])) / np.sqrt(np.mean(linear[core] ** 2)))
    amplitudes = amplitude / peak * relative
    for array in (frequencies, amplitudes, phases):
        array.setflags(write=False)
    return ExcitationSignal(kind=kind, band=(low, high), period=period, start=rest,
                            duration=duration, ramp=ramp, settle=settle, frequencies=frequencies,
                            amplitudes=amplitudes, phases=np.asarray(phases, dtype=float),
                            reference=reference, predicted_current=current, crest_factor=crest)



class ExcitationController:
    """The motor loop of Fig. 3 tracking an :class:`ExcitationSignal` (module notes).

    The controller interface: ``period``, ``reset()``, ``step(t, motor_angle,
    mass_angles) -> current``, ``signals()`` (``motor_reference``), ``horizon``,
    ``events``; ``payload_estimate`` is ``None``.

    Parameters
    ----------
    motor
        The motor: ``K``, ``CF`` and the current limit of the loop.
    signal
        The excitation.
    masses
        Mass angles ``step()`` is given (they are not used), or ``None`` for any number.
    motor_loop
        The compensators ``A(z)``, ``B(z)`` (their period must be the signal's).
    current_margin
        The command is limited to this share of the current limit.
    abort_error
        Stop when the motor is further than this from its reference [rad].
    """

    SIGNALS = ("motor_reference",)
    adaptive = False
    estimator = None
    payload_estimate = None
    payload_estimate_std = None

    def __init__(self, motor: Motor, signal: ExcitationSignal, *, masses: int | None = None,
                 motor_loop: MotorLoopDesign = PAPER_MOTOR_LOOP,
                 current_margin: float = DEFAULT_CURRENT_MARGIN,
                 abort_error: float = DEFAULT_ABORT_ERROR) -> None:
        if not isinstance(signal, ExcitationSignal):
            raise DesignError(f"signal: expected an ExcitationSignal, got {describe(signal)}")
        if abs(motor_loop.period - signal.period) > 1e-12 * signal.period:
            raise DesignError(f"motor_loop.period: expected the excitation's period "
                              f"{signal.period:g} s, got {motor_loop.period:g} s")
        current_margin = positive_number("current_margin", current_margin, error=DesignError)
        if current_margin >= 1.0:
            raise DesignError(f"current_margin: expected a share of the current limit below 1 "
                              f"(the amplifier must not saturate), got {current_margin:g}")
        self.motor = motor
        self.signal = signal
        self.period = signal.period
        self.horizon = signal.horizon
        self.minimum_duration = signal.horizon
        self.masses = masses
        self.current_margin = current_margin
        self.abort_error = positive_number("abort_error", abort_error, error=DesignError,
                                           unit="rad")
        # the loop on the motor alone: (4) without its coupling part (no beam model)
        alone = SimpleNamespace(n=0, motor=motor,
                                beam=SimpleNamespace(coupling=np.zeros(0), coupling_motor=0.0))
        self.motor_loop = MotorLoop(alone, motor_loop, compensate_coupling=False)
        self._no_masses = np.zeros(0)
        self.reset()

    def reset(self) -> None:
        """Start afresh: the reference is taken about the first motor angle read."""
        self.motor_loop.reset()
        self._origin = None
        self._reference = 0.0
        self._stopped = False
        self.events: list[tuple[float, str, str]] = []

    def step(self, t: float, motor_angle: float, mass_angles) -> float:
        """Current [A] to apply at the next sample (limited to ``current_margin`` of the
        limit; 0 once stopped)."""
        if self.masses is not None and np.shape(mass_angles) != (self.masses,):
            raise DesignError(f"mass_angles: expected {self.masses} angles, got shape "
                              f"{np.shape(mass_angles)}")
        t, motor_angle = float(t), float(motor_angle)
        if self._stopped:
            return 0.0
        if not math.isfinite(motor_angle):
            return self._stop(t, f"motor angle {motor_angle!r}")
        if self._origin is None:
            self._origin = motor_angle
        self._reference = self._origin + self.signal.at(t)
        if abs(motor_angle - self._reference) > self.abort_error:
            return self._stop(t, f"the motor is {motor_angle - self._reference:+.3g} rad from "
                                 f"its reference (abort_error {self.abort_error:g} rad)")
        current = self.motor_loop.step(self._reference, motor_angle, self._no_masses)
        limit = self.current_margin * self.motor.current_limit
        return min(max(current, -limit), limit)

    def _stop(self, t: float, why: str) -> float:
        self._stopped = True
        self.events.append((t, "excitation-stopped", why))
        return 0.0

    def signals(self) -> dict[str, float]:
        """``motor_reference`` [rad] of the last step."""
        return {"motor_reference": self._reference}


def build_excitation(arm_or_motor: Arm | Motor, *, band=DEFAULT_BAND,
                     duration: float = DEFAULT_DURATION, kind: str = "multisine",
                     ramp: float = DEFAULT_RAMP, rest: float = DEFAULT_REST,
                     settle: float = DEFAULT_SETTLE,
                     current_fraction: float = DEFAULT_CURRENT_FRACTION,
                     max_angle: float = DEFAULT_MAX_ANGLE, amplitude: float | None = None,
                     motor_loop: MotorLoopDesign = PAPER_MOTOR_LOOP,
                     current_margin: float = DEFAULT_CURRENT_MARGIN,
                     abort_error: float = DEFAULT_ABORT_ERROR) -> ExcitationController:
    """The excitation controller for an arm (only its motor, and the number and place of
    its mass sensors, are used) or a motor (any number of mass angles).

    ``build_controller(arm_or_motor, "excite", ...)`` calls this. For an arm whose
    ``controller_options`` name sensor positions (an arm file's ``[sensors]``, e.g. a
    distributed beam) the controller takes the angles at those points
    (``controller.reduction``, as a reduced design does), so that
    :func:`flexarm.simulate` measures and logs them. Parameters: :func:`design_excitation`
    and :class:`ExcitationController`.
    """
    if isinstance(arm_or_motor, Arm):
        motor, masses = arm_or_motor.motor, arm_or_motor.n
    elif isinstance(arm_or_motor, Motor):
        motor, masses = arm_or_motor, None
    else:
        raise DesignError(f"arm: expected a flexarm Arm or Motor, got {describe(arm_or_motor)}")
    signal = design_excitation(motor, band=band, duration=duration, kind=kind, ramp=ramp,
                               rest=rest, settle=settle, period=motor_loop.period,
                               current_fraction=current_fraction, max_angle=max_angle,
                               amplitude=amplitude)
    reduction = None
    if isinstance(arm_or_motor, Arm) and arm_or_motor.controller_options.get("sensor_positions"):
        from ..model.reduction import reduce_arm

        positions = arm_or_motor.controller_options["sensor_positions"]
        reduction = reduce_arm(arm_or_motor, len(positions), positions)
        masses = reduction.modes
    controller = ExcitationController(motor, signal, masses=masses, motor_loop=motor_loop,
                                      current_margin=current_margin, abort_error=abort_error)
    if reduction is not None and reduction.arm is not arm_or_motor:
        controller.reduction = reduction
    return controller

