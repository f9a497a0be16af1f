"""Optimal design of the inner motor-position loop of Fig. 3 (section 6.1.1).

Section 6.1.1 of Feliu, Rattan & Brown (CMU-RI-TR-89-15) designs the forward and
feedback compensators of the motor loop, ``A(z)`` and ``B(z)``, by minimising "the
settling time (considering an error less than 1 %) of the response of the motor to step
commands in the motor angle reference input", taking "the saturation limit of the current
amplifier" into account; section 3 asks for a response "without any overshoot". This
module rebuilds that optimisation.

The loop at sample ``k`` (period ``T``)::

    w[k] = θmr[k] − (b0 θm[k] + b1 θm[k−1])           B(z) = b0 + b1 z⁻¹, B(1) = 1
    i[k] = a0 w[k] + a1 w[k−1]                         A(z) = a0 + a1 z⁻¹
    i[k] ← min(max(i[k], −i_max), i_max)               amplifier saturation
    applied on [(k+1)T, (k+2)T)                        one-sample computational delay

around the motor after the friction and coupling compensation (4), i.e. (5)::

    θm(s)/i(s) = (K/J) / (s (s + V/J)).

:func:`motor_step_response` simulates it exactly at the samples (the zero-order-hold
discretisation of (5) is exact for a piecewise-constant current), :func:`settling_time`
and :func:`overshoot` measure a step, and :func:`design_motor_loop` chooses ``a0, a1, b0``
(``b1 = 1 − b0``) that minimise the worst settling time over several step amplitudes,
subject to no overshoot and a stable linear loop. The paper's design is evaluated with
the same measures so the two can be compared (see ``docs/motor-loop.md``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import scipy.linalg
from scipy.optimize import differential_evolution, minimize

from ..conventions import COUNT_SLACK
from ..errors import DesignError, describe
from ..jit import interpreted, jit
from ..model.arm import MOTOR_LOOP_CHOICES, MOTOR_LOOP_KEYS, LoopCoefficients
from .motor_loop import PAPER_MOTOR_LOOP, MotorLoopDesign

__all__ = ["DEFAULT_AMPLITUDES", "DEFAULT_BOUNDS", "MotorLoopResult", "motor_step_response",
           "settling_time", "overshoot", "loop_poles", "step_metrics", "design_motor_loop",
           "loop_bandwidth", "MotorScales", "motor_loop_for", "OPTIMUM_SHAPE",
           "MOTOR_LOOP_CHOICES", "is_paper_motor", "designed_loop", "arm_motor_loop",
           "inner_loop_check", "period_advice"]

#: Step amplitudes [rad] of the design: 0.01 rad for the linear regime (the linear
#: settling time does not depend on the amplitude, and the first current ``a0·0.01`` is at
#: most 0.6 A in :data:`DEFAULT_BOUNDS`), then the saturated regime every 0.05 rad up to
#: 0.5 rad, which is more than the whole single-mass (0.3 rad) and two-mass (0.2 rad)
#: motions of the paper. Under saturation, settling time and overshoot are not monotonic
#: in the amplitude, so the saturated range is sampled densely: with only
#: (0.01, 0.05, 0.1, 0.2, 0.3, 0.5) the optimum settled in 45 ms on those amplitudes but
#: took 48 ms at 0.39 rad.
DEFAULT_AMPLITUDES = (0.01, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5)

#: Search box for ``(a0 [A/rad], a1 [A/rad], b0)``. The paper's design (17.442, −2.442,
#: 6.667) and the optimum (≈ 21.2, −5.5, 6.9) lie well inside it. A box up to
#: ``a0 = 150`` has the same optimum, but it also holds an infeasible basin near
#: ``a0 ≈ 80`` (the linear step overshoots 7 %) that traps reduced budgets.
DEFAULT_BOUNDS = ((0.0, 60.0), (-60.0, 60.0), (0.0, 15.0))

_INFEASIBLE_PENALTY = 1e3    # s: base objective of a design violating a constraint
_UNSETTLED_VIOLATION = 1.0   # violation counted for a step not settled within ``duration``
_UNSTABLE_PENALTY = 1e4      # s, plus the largest pole radius
#: :func:`step_metrics` runs its kernel interpreted up to this many samples in all (a few
#: steps: the design report's, 5-10 ms), compiled beyond (a design's measures)
_INTERPRETED_SAMPLES = 2000


# --------------------------------------------------------------------------- helpers


def _number(name: str, value, *, positive: bool = False, nonzero: bool = False,
            nonnegative: bool = False) -> float:
    """``value`` as a finite float meeting the requested sign, else ``DesignError``."""
    if positive:
        expected = "a finite number > 0"
    elif nonnegative:
        expected = "a finite number >= 0"
    elif nonzero:
        expected = "a finite nonzero number"
    else:
        expected = "a finite number"
    if isinstance(value, bool):
        raise DesignError(f"{name}: expected {expected}, got {describe(value)}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise DesignError(f"{name}: expected {expected}, got {describe(value)}") from None
    if (not math.isfinite(number) or (positive and number <= 0) or (nonzero and number == 0)
            or (nonnegative and number < 0)):
        raise DesignError(f"{name}: expected {expected}, got {describe(value)}")
    return number


def _integer(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise DesignError(f"{name}: expected an integer >= {minimum}, got {describe(value)}")
    return int(value)


def _check_design(design) -> MotorLoopDesign:
    if not isinstance(design, MotorLoopDesign):
        raise DesignError(f"design: expected a MotorLoopDesign, got {describe(design)}")
    return design


def _motor_constants(motor) -> tuple[float, float, float, float]:
    """``(J, V, K, current_limit)`` of a :class:`flexarm.model.arm.Motor`-like object."""
    values = []
    for field in ("inertia", "viscous_friction", "torque_constant", "current_limit"):
        if not hasattr(motor, field):
            raise DesignError(f"motor: expected a Motor with a '{field}' attribute, got {describe(motor)}")
        values.append(_number(f"motor.{field}", getattr(motor, field),
                              positive=field != "viscous_friction",
                              nonnegative=field == "viscous_friction"))
    return tuple(values)  # type: ignore[return-value]


def _limit(motor, current_limit) -> float:
    if current_limit is None:
        return _motor_constants(motor)[3]
    return _number("current_limit", current_limit, positive=True)


def _zoh(motor, period: float) -> tuple[float, float, float, float, float]:
    """Exact ZOH image of (5): ``x[k+1] = Φ x[k] + Γ i[k]`` with ``x = (θm, θm')``.

    Returns ``(Φ00, Φ01, Φ11, Γ0, Γ1)`` (``Φ10 = 0``) from the matrix exponential of the
    augmented matrix ``[[F, G], [0, 0]]·T``.
    """
    inertia, viscous, torque, _ = _motor_constants(motor)
    augmented = np.zeros((3, 3))
    augmented[0, 1] = 1.0
    augmented[1, 1] = -viscous / inertia
    augmented[1, 2] = torque / inertia
    e = scipy.linalg.expm(augmented * period)
    return float(e[0, 0]), float(e[0, 1]), float(e[1, 1]), float(e[0, 2]), float(e[1, 2])


def _samples(duration: float, period: float) -> int:
    return int(math.floor(duration / period + COUNT_SLACK)) + 1


@jit
def _simulate_into(zoh, a0, a1, b0, b1, amplitude, limit, angles, currents):
    """The loop of the module docstring from rest, ``len(angles)`` samples (compiled)."""
    p00, p01, p11, g0, g1 = zoh[0], zoh[1], zoh[2], zoh[3], zoh[4]
    theta = omega = theta_prev = w_prev = applied = 0.0
    for k in range(angles.size):
        angles[k] = theta
        currents[k] = applied
        w = amplitude - (b0 * theta + b1 * theta_prev)
        demand = a0 * w + a1 * w_prev
        if demand > limit:
            demand = limit
        elif demand < -limit:
            demand = -limit
        w_prev = w
        theta_prev = theta
        theta, omega = p00 * theta + p01 * omega + g0 * applied, p11 * omega + g1 * applied
        applied = demand  # computed at k, applied from k + 1 on


def _simulate(zoh, a0: float, a1: float, b0: float, b1: float, amplitude: float,
              samples: int, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """The loop of the module docstring from rest: ``(angles, currents)``."""
    angles, currents = np.empty(samples), np.empty(samples)
    _simulate_into(np.asarray(zoh, dtype=float), a0, a1, b0, b1, amplitude, limit, angles,
                   currents)
    return angles, currents


@jit
def _measure_steps(zoh, a0, a1, b0, b1, amplitudes, samples, period, limit, band, out):
    """Per amplitude ``j``: ``out[j] = (settling, interpolated settling, overshoot, ITAE)``
    of the step, as :func:`settling_time` (both ways) and :func:`overshoot` measure it
    (checked against them in the tests); a step with a non-finite sample gets ``inf``."""
    angles = np.empty(samples)
    currents = np.empty(samples)
    for j in range(amplitudes.size):
        amplitude = amplitudes[j]
        _simulate_into(zoh, a0, a1, b0, b1, amplitude, limit, angles, currents)
        finite = True
        for k in range(samples):
            if not np.isfinite(angles[k]):
                finite = False
        if not finite:
            out[j, :] = np.inf
            continue
        sign = 1.0 if amplitude > 0 else -1.0
        tolerance = band * abs(amplitude)
        itae = 0.0
        last = -1
        excess = -np.inf
        for k in range(samples):
            itae += abs(angles[k] / amplitude - 1.0) * (k * period)
            if not abs(angles[k] - amplitude) <= tolerance:
                last = k
            excess = max(excess, (angles[k] - amplitude) * sign)
        out[j, 2] = max(0.0, excess / abs(amplitude))
        out[j, 3] = itae * period
        if last == -1:
            out[j, 0] = out[j, 1] = 0.0
        elif last == samples - 1:
            out[j, 0] = out[j, 1] = np.inf
        else:
            e0, e1 = abs(angles[last] - amplitude), abs(angles[last + 1] - amplitude)
            start, end = last * period, (last + 1) * period
            out[j, 0] = end
            out[j, 1] = start + (e0 - tolerance) / (e0 - e1) * (end - start)


def _char_poly_roots(zoh, a0: float, a1: float, b0: float, b1: float) -> np.ndarray:
    """Roots of ``z³ (z − Φ00)(z − Φ11) + (a0 z + a1)(b0 z + b1)(n1 z + n0)``.

    That is ``1 + A(z) B(z) z⁻¹ G(z) = 0`` with ``G(z) = (n1 z + n0)/((z − Φ00)(z − Φ11))``
    the ZOH image of (5): the poles of the linear loop, without any cancellation.
    """
    p00, p01, p11, g0, g1 = zoh
    n1, n0 = g0, p01 * g1 - p11 * g0
    num = np.convolve(np.convolve([a0, a1], [b0, b1]), [n1, n0])
    # monic of degree 5: z³ (z² − (Φ00 + Φ11) z + Φ00 Φ11) + num (degree 3); its roots are
    # the eigenvalues of the companion matrix (as numpy.roots computes them, without its
    # polynomial bookkeeping, which took most of an objective evaluation)
    companion = np.diag(np.ones(4), -1)
    companion[0, :] = -np.array([-(p00 + p11), p00 * p11, 0.0, 0.0, 0.0]) - np.concatenate(
        ([0.0], num))
    return np.linalg.eigvals(companion)


# --------------------------------------------------------------------------- public API


def motor_step_response(design: MotorLoopDesign, motor, amplitude: float, duration: float, *,
                        current_limit: float | None = None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact sampled step response of the motor loop of Fig. 3 with saturation (6.1.1).

    The compensated motor (5) is discretised exactly (zero-order hold, matrix
    exponential), so the samples are exact for the piecewise-constant current. The loop
    starts at rest (``θm = θm' = 0``, zero past samples) and the reference jumps to
    ``amplitude`` at ``t = 0``. Friction and coupling are assumed compensated by (4).

    Parameters
    ----------
    design
        The compensators ``A(z)``, ``B(z)`` and the period ``T``.
    motor
        A :class:`flexarm.model.arm.Motor` (``J``, ``V``, ``K``, ``current_limit``), e.g.
        :func:`flexarm.model.presets.paper_motor`.
    amplitude
        Step in the motor reference ``θmr`` [rad] (nonzero).
    duration
        Length of the record [s]; samples are at ``t = kT``, ``0 ≤ t ≤ duration``.
    current_limit
        Amplifier limit [A]; ``None`` uses ``motor.current_limit``. (With friction
        compensation active on a real motor the loop has ``CF/K`` less headroom.)

    Returns
    -------
    t : ndarray
        Sample times ``kT`` [s].
    theta_m : ndarray
        Motor angle at the samples [rad].
    current : ndarray
        Current applied by the amplifier on ``[kT, (k+1)T)`` [A]: the saturated demand
        computed at sample ``k − 1`` (the one-sample delay), so ``current[0] = 0``.

    Raises
    ------
    DesignError
        On a non-finite or zero amplitude, a duration shorter than one period, or a bad
        motor / current limit.
    """
    design = _check_design(design)
    amplitude = _number("amplitude", amplitude, nonzero=True)
    duration = _number("duration", duration, positive=True)
    if duration < design.period:
        raise DesignError(f"duration: expected at least one period ({design.period:g} s), "
                          f"got {describe(duration)}")
    limit = _limit(motor, current_limit)
    samples = _samples(duration, design.period)
    angles, currents = _simulate(_zoh(motor, design.period), design.a0, design.a1, design.b0,
                                 design.b1, amplitude, samples, limit)
    t = np.arange(samples) * design.period
    return t, np.asarray(angles), np.asarray(currents)


def settling_time(t, y, target: float, band: float = 0.01, *, interpolate: bool = False) -> float:
    """Time after which ``|y − target| ≤ band·|target|`` holds to the end of the record.

    Parameters
    ----------
    t, y
        Sample times (increasing) and values, same length.
    target
        Final value (nonzero: the band is relative to it).
    band
        Relative half-width of the band (0.01 for the paper's 1 %).
    interpolate
        ``False`` (default): the first sample time from which every sample is inside the
        band. ``True``: the time at which the error, interpolated linearly between the
        last sample outside the band and the next one, crosses the band edge (continuous
        in the parameters; used as the smoothed objective of :func:`design_motor_loop`).

    Returns
    -------
    float
        The settling time; ``t[0]`` if ``y`` never leaves the band, ``inf`` if the last
        sample is still outside it.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.shape != t.shape or t.size == 0:
        raise DesignError(f"t, y: expected two 1-D arrays of equal nonzero length, got shapes "
                          f"{t.shape} and {y.shape}")
    target = _number("target", target, nonzero=True)
    band = _number("band", band, positive=True)
    tolerance = band * abs(target)
    error = np.abs(y - target)
    outside = np.flatnonzero(~(error <= tolerance))  # NaN counts as outside
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    if last == t.size - 1:
        return math.inf
    if not interpolate:
        return float(t[last + 1])
    e0, e1 = error[last], error[last + 1]
    if not math.isfinite(e0):
        return float(t[last + 1])
    fraction = (e0 - tolerance) / (e0 - e1)
    return float(t[last] + fraction * (t[last + 1] - t[last]))


def overshoot(y, target: float) -> float:
    """Relative overshoot ``max(0, max((y − target)·sign(target)) / |target|)``.

    ``0.067`` means 6.7 %. Undershoot (motion away from the target) is not counted.
    """
    y = np.asarray(y, dtype=float)
    if y.size == 0:
        raise DesignError("y: expected a non-empty array, got an empty one")
    target = _number("target", target, nonzero=True)
    excess = np.max((y - target) * math.copysign(1.0, target)) / abs(target)
    return float(max(0.0, excess))


def loop_poles(design: MotorLoopDesign, motor) -> np.ndarray:
    """Poles of the linear loop, sorted by decreasing modulus (read-only array).

    The roots of ``z³ (z − 1)(z − e^{−VT/J}) + (a0 z + a1)(b0 z + b1) n(z)``, i.e. of
    ``1 + A(z) B(z) z⁻¹ G(z)`` with ``G(z) = n(z)/((z − 1)(z − e^{−VT/J}))`` the exact ZOH
    image of (5). They are the poles of :meth:`MotorLoopDesign.closed_loop` (checked in
    the tests), except that no mode is lost to a pole-zero cancellation there (e.g. with
    ``A(z) = 0`` the motor's integrator stays a pole at 1 here).
    """
    design = _check_design(design)
    roots = _char_poly_roots(_zoh(motor, design.period), design.a0, design.a1, design.b0, design.b1)
    return _readonly(roots[np.argsort(-np.abs(roots), kind="stable")].astype(complex))


def _closed_loop_radius(design: MotorLoopDesign, motor) -> float:
    """Largest pole modulus of ``design.closed_loop(arm)`` (python-control)."""
    poles = np.asarray(design.closed_loop(SimpleNamespace(motor=motor)).poles())
    return float(np.max(np.abs(poles))) if poles.size else 0.0


def _metrics(zoh, coefficients, amplitudes, samples, period, limit, band, *,
             compiled: bool = True):
    """Per amplitude: (settling, interpolated settling, overshoot, normalised ITAE), by the
    compiled kernel (the optimisers) or the same function interpreted (a few measures, e.g.
    the design report's: ``flexarm design`` on the paper's arms loads no machine code)."""
    out = np.empty((len(amplitudes), 4))
    kernel = _measure_steps if compiled else interpreted(_measure_steps)
    kernel(np.asarray(zoh, dtype=float), *(float(c) for c in coefficients),
                   np.asarray(amplitudes, dtype=float), int(samples), float(period),
                   float(limit), float(band), out)
    return [tuple(float(v) for v in row) for row in out]


def step_metrics(design: MotorLoopDesign, motor, amplitudes=DEFAULT_AMPLITUDES, *,
                 band: float = 0.01, duration: float = 0.6,
                 current_limit: float | None = None) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Settling times [s] and relative overshoots of steps of each amplitude (6.1.1).

    Parameters
    ----------
    design, motor
        As for :func:`motor_step_response`.
    amplitudes
        Step amplitudes [rad] (nonzero); :data:`DEFAULT_AMPLITUDES` by default.
    band
        Relative settling band (0.01 = 1 %).
    duration
        Length of each step record [s]; a step not settled by then has ``inf``.
    current_limit
        Amplifier limit [A]; ``None`` uses ``motor.current_limit``.

    Returns
    -------
    settling_times, overshoots : tuple of float
        One entry per amplitude, from :func:`motor_step_response`, :func:`settling_time`
        (sample-based) and :func:`overshoot`.
    """
    design = _check_design(design)
    amplitudes = _amplitudes("amplitudes", amplitudes)
    band = _band(band)
    duration = _number("duration", duration, positive=True)
    if duration < design.period:
        raise DesignError(f"duration: expected at least one period ({design.period:g} s), "
                          f"got {describe(duration)}")
    limit = _limit(motor, current_limit)
    samples = _samples(duration, design.period)
    rows = _metrics(_zoh(motor, design.period), (design.a0, design.a1, design.b0, design.b1),
                    amplitudes, samples, design.period, limit, band,
                    compiled=len(amplitudes) * samples > _INTERPRETED_SAMPLES)
    return tuple(r[0] for r in rows), tuple(r[2] for r in rows)


def _amplitudes(name: str, amplitudes) -> tuple[float, ...]:
    try:
        values = tuple(amplitudes)
    except TypeError:
        raise DesignError(f"{name}: expected a non-empty sequence of nonzero step sizes [rad], "
                          f"got {describe(amplitudes)}") from None
    if not values:
        raise DesignError(f"{name}: expected a non-empty sequence of nonzero step sizes [rad], got ()")
    return tuple(_number(f"{name}[{i}]", v, nonzero=True) for i, v in enumerate(values))


def _band(band) -> float:
    band = _number("band", band, positive=True)
    if band >= 1:
        raise DesignError(f"band: expected a relative band in (0, 1), got {describe(band)}")
    return band


@dataclass(frozen=True)
class MotorLoopResult:
    """Outcome of :func:`design_motor_loop`, beside the paper's design (6.1.1).

    Attributes
    ----------
    design, paper_design
        The optimised compensators and the paper's (``PAPER_MOTOR_LOOP`` by default).
    amplitudes
        Design step amplitudes [rad].
    settling_times, overshoots
        Sample-based settling times [s] and relative overshoots of ``design`` per amplitude.
    paper_settling_times, paper_overshoots
        The same for ``paper_design``.
    poles, paper_poles
        Poles of the linear loop (:func:`loop_poles`, the poles of ``closed_loop()``), by
        decreasing modulus (read-only).
    check_amplitudes, check_settling_times, check_overshoots, paper_check_settling_times,
    paper_check_overshoots
        The same measures on a denser set of amplitudes that the optimiser did not see.
    band, max_overshoot, max_pole_radius
        The constraints used.
    objective
        Final value of the smoothed objective [s].
    evaluations
        Number of objective evaluations (global search plus refinement).
    """

    design: MotorLoopDesign
    amplitudes: tuple[float, ...]
    settling_times: tuple[float, ...]
    overshoots: tuple[float, ...]
    poles: np.ndarray
    paper_design: MotorLoopDesign
    paper_settling_times: tuple[float, ...]
    paper_overshoots: tuple[float, ...]
    paper_poles: np.ndarray
    check_amplitudes: tuple[float, ...]
    check_settling_times: tuple[float, ...]
    check_overshoots: tuple[float, ...]
    paper_check_settling_times: tuple[float, ...]
    paper_check_overshoots: tuple[float, ...]
    band: float
    max_overshoot: float
    max_pole_radius: float
    objective: float
    evaluations: int

    @property
    def worst_settling_time(self) -> float:
        """Largest settling time of ``design`` over ``amplitudes`` [s]."""
        return max(self.settling_times)

    @property
    def paper_worst_settling_time(self) -> float:
        """Largest settling time of ``paper_design`` over ``amplitudes`` [s]."""
        return max(self.paper_settling_times)

    @property
    def pole_radius(self) -> float:
        """Largest closed-loop pole modulus of ``design``."""
        return float(np.max(np.abs(self.poles)))

    def table(self) -> str:
        """Markdown table: ours beside the paper's, per design amplitude."""
        def coefficients(d: MotorLoopDesign) -> str:
            return (f"A(z) = {d.a0:.3f} {'-' if d.a1 < 0 else '+'} {abs(d.a1):.3f} z⁻¹, "
                    f"B(z) = {d.b0:.3f} {'-' if d.b1 < 0 else '+'} {abs(d.b1):.3f} z⁻¹")

        lines = [f"ours: {coefficients(self.design)} (pole radius {self.pole_radius:.3f})",
                 f"paper: {coefficients(self.paper_design)} "
                 f"(pole radius {float(np.max(np.abs(self.paper_poles))):.3f})",
                 "",
                 "| step [rad] | settling ours [ms] | settling paper [ms] "
                 "| overshoot ours [%] | overshoot paper [%] |",
                 "|---|---|---|---|---|"]
        for a, s, sp, o, op in zip(self.amplitudes, self.settling_times, self.paper_settling_times,
                                   self.overshoots, self.paper_overshoots):
            lines.append(f"| {a:g} | {s * 1e3:.0f} | {sp * 1e3:.0f} | {o * 100:.3f} | {op * 100:.3f} |")
        lines.append(f"| worst | {self.worst_settling_time * 1e3:.0f} "
                     f"| {self.paper_worst_settling_time * 1e3:.0f} "
                     f"| {max(self.overshoots) * 100:.3f} | {max(self.paper_overshoots) * 100:.3f} |")
        return "\n".join(lines)


class _Objective:
    """The smoothed objective of :func:`design_motor_loop` over ``(a0, a1, b0)``
    (``b1 = 1 − b0``), counting its evaluations (see that function's docstring)."""

    def __init__(self, zoh, amplitudes, samples, period, limit, band, max_overshoot,
                 max_pole_radius, tie_break) -> None:
        self.zoh, self.amplitudes, self.samples, self.period = zoh, amplitudes, samples, period
        self.limit, self.band, self.max_overshoot = limit, band, max_overshoot
        self.max_pole_radius, self.tie_break = max_pole_radius, tie_break
        self.evaluations = 0

    def __call__(self, x) -> float:
        self.evaluations += 1
        a0, a1, b0 = float(x[0]), float(x[1]), float(x[2])
        b1 = 1.0 - b0
        radius = float(np.max(np.abs(_char_poly_roots(self.zoh, a0, a1, b0, b1))))
        if not radius <= self.max_pole_radius:
            return _UNSTABLE_PENALTY + radius
        worst = 0.0
        violation = 0.0
        itae = 0.0
        for _, smooth, over, error in _metrics(self.zoh, (a0, a1, b0, b1), self.amplitudes,
                                               self.samples, self.period, self.limit, self.band):
            if not math.isfinite(smooth):
                violation += _UNSETTLED_VIOLATION
                continue
            worst = max(worst, smooth)
            itae += error
            if over > self.max_overshoot:
                violation += min(over - self.max_overshoot, 1.0)
        if violation > 0.0:
            # feasibility first: any infeasible point is worse than every feasible one, and
            # among infeasible points the search minimises the violation
            return _INFEASIBLE_PENALTY + violation
        return worst + self.tie_break * itae / len(self.amplitudes)


def _checked_result(design: MotorLoopDesign, motor, *, amplitudes, check_amplitudes, band,
                    duration, limit, max_overshoot, max_pole_radius, reference, value,
                    evaluations, name: str, advice: str) -> MotorLoopResult:
    """``design`` checked against the constraints (else ``DesignError`` naming ``name``
    and the ``advice``) and measured beside ``reference``."""
    settling, overshoots = step_metrics(design, motor, amplitudes, band=band, duration=duration,
                                        current_limit=limit)
    poles = loop_poles(design, motor)
    radius = max(float(np.max(np.abs(poles))), _closed_loop_radius(design, motor))
    if (max(overshoots) > max_overshoot or not radius <= max_pole_radius
            or not all(math.isfinite(s) for s in settling)):
        raise DesignError(
            f"{name}: expected a design with overshoot <= {max_overshoot:g}, pole radius "
            f"<= {max_pole_radius:g} and every step settled within {duration:g} s; the best found "
            f"({design.a0:g}, {design.a1:g}, {design.b0:g}) has overshoots {describe(overshoots)} — "
            f"{advice}"
        )
    paper_settling, paper_overshoots = step_metrics(reference, motor, amplitudes, band=band,
                                                    duration=duration, current_limit=limit)
    check_settling, check_overshoots = step_metrics(design, motor, check_amplitudes, band=band,
                                                    duration=duration, current_limit=limit)
    paper_check_settling, paper_check_overshoots = step_metrics(
        reference, motor, check_amplitudes, band=band, duration=duration, current_limit=limit)
    return MotorLoopResult(
        design=design, amplitudes=amplitudes, settling_times=settling, overshoots=overshoots,
        poles=poles, paper_design=reference, paper_settling_times=paper_settling,
        paper_overshoots=paper_overshoots, paper_poles=loop_poles(reference, motor),
        check_amplitudes=check_amplitudes, check_settling_times=check_settling,
        check_overshoots=check_overshoots, paper_check_settling_times=paper_check_settling,
        paper_check_overshoots=paper_check_overshoots, band=band, max_overshoot=max_overshoot,
        max_pole_radius=max_pole_radius, objective=value, evaluations=evaluations,
    )


def design_motor_loop(motor, *, period: float = 0.003, amplitudes=DEFAULT_AMPLITUDES,
                      band: float = 0.01, max_overshoot: float = 1e-4,
                      max_pole_radius: float = 0.95, duration: float = 0.6,
                      bounds=DEFAULT_BOUNDS, maxiter: int = 100, popsize: int = 15,
                      refine_maxiter: int = 600, seed: int = 0, tie_break: float = 1.0,
                      current_limit: float | None = None, check_amplitudes=None,
                      reference: MotorLoopDesign = PAPER_MOTOR_LOOP) -> MotorLoopResult:
    """Choose ``A(z)``, ``B(z)`` minimising the worst 1 % settling time of motor steps (6.1.1).

    The problem, over ``x = (a0, a1, b0)`` with ``b1 = 1 − b0`` (so ``B(1) = 1``)::

        minimise    max_j  S_j(x)                       S_j: settling time of step j
        subject to  overshoot_j(x) ≤ max_overshoot      for every amplitude j
                    |poles of the linear loop| ≤ max_pole_radius

    with each step simulated by :func:`motor_step_response` (saturation included). The
    sampled settling time is piecewise constant in ``x`` (it moves in steps of ``T``), so
    the search minimises a smoothed objective::

        f(x) = max_j S̃_j(x) + tie_break · mean_j ITAE_j(x) + penalties

    where ``S̃_j`` is the interpolated settling time (:func:`settling_time` with
    ``interpolate=True``), ``ITAE_j = Σ_k |θm[k]/r_j − 1| t_k T`` [s²] breaks ties in flat
    valleys. Constraints are handled "feasibility first": an infeasible point scores
    ``10³ s + its violation`` (the summed excess overshoot, 1 per unsettled step) and an
    unstable one ``10⁴ s + its pole radius``, so every feasible point beats every
    infeasible one and the search is led towards the feasible set. The global search is :func:`scipy.optimize.differential_evolution` with a fixed
    seed (deterministic), followed by a Nelder–Mead refinement from its best point.

    Parameters
    ----------
    motor
        The motor (5), e.g. :func:`flexarm.model.presets.paper_motor`.
    period
        Sampling period ``T`` [s] (the paper's 3 ms).
    amplitudes
        Design step amplitudes [rad]; see :data:`DEFAULT_AMPLITUDES`.
    band
        Relative settling band (0.01 = the paper's 1 %).
    max_overshoot
        Allowed relative overshoot of every step: ``1e-4`` = 0.01 %, 1 µrad on a 0.01 rad
        step, i.e. "without any overshoot" in practice (section 3). ``0`` exactly forbids
        even the last ripple of the linear response and costs ~80 % more settling time
        (81 ms instead of 45 ms, see ``docs/motor-loop.md``); ``1e-3`` gives the same 45 ms.
    max_pole_radius
        Stability margin: every pole of the linear loop must have modulus ≤ this.
    duration
        Length of each simulated step [s]; a step not settled by then is infeasible.
    bounds
        Search box ``((a0_lo, a0_hi), (a1_lo, a1_hi), (b0_lo, b0_hi))``.
    maxiter, popsize
        Iteration budget of the differential evolution (generations; population per
        parameter). The defaults take about 3 s on one core (about 4 800 evaluations).
    refine_maxiter
        Nelder–Mead iterations of the local refinement (0 skips it).
    seed
        Seed of the differential evolution.
    tie_break
        Weight of the ITAE term [1/s].
    current_limit
        Amplifier limit [A]; ``None`` uses ``motor.current_limit``.
    check_amplitudes
        Extra amplitudes for the report only (default: 16 log-spaced steps between the
        smallest and largest design amplitude).
    reference
        The design to compare with (the paper's ``PAPER_MOTOR_LOOP``), evaluated with the
        same measures at its own period.

    Returns
    -------
    MotorLoopResult

    Raises
    ------
    DesignError
        On invalid options, or if no feasible design was found in the budget.
    """
    period = _number("period", period, positive=True)
    amplitudes = _amplitudes("amplitudes", amplitudes)
    band = _band(band)
    max_overshoot = _number("max_overshoot", max_overshoot, nonnegative=True)
    max_pole_radius = _number("max_pole_radius", max_pole_radius, positive=True)
    if max_pole_radius > 1:
        raise DesignError(f"max_pole_radius: expected a pole modulus in (0, 1], got {describe(max_pole_radius)}")
    duration = _number("duration", duration, positive=True)
    if duration < 2 * period:
        raise DesignError(f"duration: expected at least two periods ({2 * period:g} s), got {describe(duration)}")
    maxiter = _integer("maxiter", maxiter, 1)
    popsize = _integer("popsize", popsize, 2)
    refine_maxiter = _integer("refine_maxiter", refine_maxiter, 0)
    seed = _integer("seed", seed, 0)
    tie_break = _number("tie_break", tie_break, nonnegative=True)
    limit = _limit(motor, current_limit)
    reference = _check_design(reference)
    bounds = _bounds(bounds)
    if check_amplitudes is None:
        low, high = min(abs(a) for a in amplitudes), max(abs(a) for a in amplitudes)
        check_amplitudes = tuple(float(a) for a in np.geomspace(low, high, 16)) if high > low else amplitudes
    check_amplitudes = _amplitudes("check_amplitudes", check_amplitudes)

    zoh = _zoh(motor, period)
    samples = _samples(duration, period)
    objective = _Objective(zoh, amplitudes, samples, period, limit, band, max_overshoot,
                           max_pole_radius, tie_break)

    search = differential_evolution(objective, bounds, seed=seed, maxiter=maxiter, popsize=popsize,
                                    tol=1e-10, atol=0.0, polish=False)
    best, value = np.asarray(search.x, dtype=float), float(search.fun)
    if refine_maxiter:
        scale = np.array([hi - lo for lo, hi in bounds])
        simplex = np.vstack([best] + [best + 0.02 * scale[i] * np.eye(3)[i] for i in range(3)])
        local = minimize(objective, best, method="Nelder-Mead",
                         options={"maxiter": refine_maxiter, "xatol": 1e-7, "fatol": 1e-10,
                                  "initial_simplex": simplex})
        if float(local.fun) < value:
            best, value = np.asarray(local.x, dtype=float), float(local.fun)

    design = MotorLoopDesign(a0=float(best[0]), a1=float(best[1]), b0=float(best[2]),
                             b1=1.0 - float(best[2]), period=period)
    return _checked_result(design, motor, amplitudes=amplitudes, check_amplitudes=check_amplitudes,
                           band=band, duration=duration, limit=limit, max_overshoot=max_overshoot,
                           max_pole_radius=max_pole_radius, reference=reference, value=value,
                           evaluations=objective.evaluations, name="design_motor_loop",
                           advice="increase maxiter/popsize, widen bounds or relax max_overshoot")


def _bounds(bounds) -> list[tuple[float, float]]:
    try:
        pairs = [tuple(pair) for pair in bounds]
    except TypeError:
        raise DesignError(f"bounds: expected three (low, high) pairs for a0, a1, b0, got {describe(bounds)}") from None
    if len(pairs) != 3 or any(len(p) != 2 for p in pairs):
        raise DesignError(f"bounds: expected three (low, high) pairs for a0, a1, b0, got {describe(bounds)}")
    result = []
    for name, (low, high) in zip(("a0", "a1", "b0"), pairs):
        low = _number(f"bounds[{name}] low", low)
        high = _number(f"bounds[{name}] high", high)
        if not low < high:
            raise DesignError(f"bounds[{name}]: expected low < high, got ({low:g}, {high:g})")
        result.append((low, high))
    return result


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array)
    array.setflags(write=False)
    return array


def loop_bandwidth(design: MotorLoopDesign, arm) -> float:
    """-3 dB bandwidth [rad/s] of the inner loop's ``θm/θmr`` for ``arm``'s motor (the
    linear loop of :meth:`~flexarm.control.motor_loop.MotorLoopDesign.closed_loop`:
    motor (5) with ZOH and the one-sample delay), searched on a log grid of 2000
    frequencies up to the Nyquist frequency ``π/T`` (returned when the gain stays above
    ``1/√2`` up to there)."""
    loop = design.closed_loop(arm)
    num, den = np.asarray(loop.num[0][0], dtype=float), np.asarray(loop.den[0][0], dtype=float)
    nyquist = np.pi / design.period
    w = np.geomspace(1e-2, nyquist, 2000)
    z = np.exp(1j * w * design.period)
    gain = np.abs(np.polyval(num, z) / np.polyval(den, z))
    below = np.nonzero(gain < 1.0 / np.sqrt(2.0))[0]
    return float(w[below[0]]) if below.size else float(nyquist)


# --------------------------------------------------------------------------- scaled design

#: The shape of the optimum of :func:`design_motor_loop` for the paper's motor (6.1.1;
#: ``A(z) = 21.213 − 5.484 z⁻¹``, ``B(z) = 6.887 − 5.887 z⁻¹``, docs/motor-loop.md) in the
#: motor's own scales: the loop gain ``A(1)·K T²/J``, the derivative time ``(b0 − 1)`` in
#: periods and the lead ``q/(1 − q)`` of ``A(z) = a0 (1 − q z⁻¹)`` in periods.
OPTIMUM_SHAPE = (15.729 * 0.246759 * 0.003**2 / 6.24693e-4, 5.887, 5.484 / (21.213 - 5.484))
#: The paper's motor's largest design step in units of ``σ = K i_max T²/J`` (0.5 rad over
#: 0.01067 rad): where its linear and saturated regimes settle alike (33 and 45 ms).
PAPER_SATURATION_RATIO = 0.5 / (0.246759 * 3.0 * 0.003**2 / 6.24693e-4)


@dataclass(frozen=True)
class MotorScales:
    """A motor's loop (5) made dimensionless by its period ``T`` (section 6.1.1).

    With ``τ = t/T`` the compensated motor ``J θm'' + V θm' = K i`` is
    ``d²θm/dτ² + β dθm/dτ = g i``; a loop's currents scale with ``1/g`` and the amplifier
    saturates at angles ``σ``, so two motors with equal ``β`` and equal steps in units of
    ``σ`` have the same optimal loop up to the gains' factor ``1/g``.

    Attributes
    ----------
    gain
        ``g = K T²/J`` [rad/A]: the angle one ampere adds over one period squared.
    damping
        ``β = V T/J``: the viscous friction over one period.
    saturation
        ``σ = g i_max`` [rad]: the angle full current adds over one period squared.
    acceleration
        ``K i_max/J`` [rad/s²] at full current.
    """

    gain: float
    damping: float
    saturation: float
    acceleration: float

    @classmethod
    def of(cls, motor, period: float, current_limit: float | None = None) -> MotorScales:
        inertia, viscous, torque, limit = _motor_constants(motor)
        if current_limit is not None:
            limit = _number("current_limit", current_limit, positive=True)
        period = _number("period", period, positive=True)
        gain = torque * period**2 / inertia
        return cls(gain=gain, damping=viscous * period / inertia, saturation=gain * limit,
                   acceleration=torque * limit / inertia)

    def design(self, shape, period: float) -> MotorLoopDesign:
        """The compensators of the dimensionless ``shape = (A(1) g, (b0 − 1), q/(1 − q))``
        (gain, derivative time and lead in periods) at ``period``."""
        gain, derivative, lead = (float(v) for v in shape)
        q = lead / (1.0 + lead)
        a0 = gain / self.gain / (1.0 - q)
        return MotorLoopDesign(a0=a0, a1=-q * a0, b0=1.0 + derivative, b1=-derivative,
                               period=period)


def motor_loop_for(motor, *, period: float = 0.003, amplitudes=None, band: float = 0.01,
                   max_overshoot: float = 1e-4, max_pole_radius: float = 0.95,
                   duration: float | None = None, scan: int = 12, refine_maxiter: int = 150,
                   tie_break: float = 1.0, current_limit: float | None = None,
                   check_amplitudes=None,
                   reference: MotorLoopDesign = PAPER_MOTOR_LOOP) -> MotorLoopResult:
    """The optimisation of 6.1.1 posed in the motor's own scales: fast, for any motor.

    The problem is :func:`design_motor_loop`'s (the worst 1 % settling time of motor
    steps, saturation included, subject to no overshoot and a stable linear loop), but
    the search is posed in :class:`MotorScales`: the loop gain ``A(1)`` in units of
    ``1/g = J/(K T²)``, the derivative time ``(b0 − 1) T`` and the lead of
    ``A(z) = a0 (1 − q z⁻¹)`` in periods. It starts from :data:`OPTIMUM_SHAPE` (the optimum
    for the paper's motor) slowed by a time factor ``s`` (gain ``/s²``, derivative and
    lead times ``×s``: the same loop on a motor ``s²`` times weaker), scanned on ``scan``
    log-spaced values from 0.6 to ``2 max(1, √(ρ/ρ₀))``, where ``ρ = r_max/σ`` is the
    largest step in units of the saturation angle and ``ρ₀`` the paper motor's
    (:data:`PAPER_SATURATION_RATIO`): a saturated loop must brake over ``≈ √ρ`` periods.
    The best of the scan is refined by Nelder–Mead in ``(ln gain, ln derivative, lead)``.

    Parameters
    ----------
    motor
        The motor (5) (:class:`flexarm.model.arm.Motor`, or anything with its fields).
    period
        ``T`` [s].
    amplitudes
        Design steps [rad]; default ``(σ/10,) + DEFAULT_AMPLITUDES``: a step that cannot
        saturate the amplifier (the linear regime, for any loop gain below ``10/g``),
        then the paper's 0.01–0.5 rad.
    band, max_overshoot, max_pole_radius, tie_break, current_limit, check_amplitudes, reference
        As for :func:`design_motor_loop`.
    duration
        Length of each step record [s]; default ``max(0.6 s, 12 √(r_max J/(K i_max)))``
        (six bang-bang times of the largest step).
    scan
        Number of time factors scanned (at least 2).
    refine_maxiter
        Nelder–Mead iterations (0 keeps the best of the scan).

    Returns
    -------
    MotorLoopResult

    Raises
    ------
    DesignError
        On invalid options, or if no design meets the constraints.
    """
    period = _number("period", period, positive=True)
    scales = MotorScales.of(motor, period, current_limit)
    limit = _limit(motor, current_limit)
    if amplitudes is None:
        amplitudes = (0.1 * scales.saturation,) + DEFAULT_AMPLITUDES
    amplitudes = _amplitudes("amplitudes", amplitudes)
    band = _band(band)
    max_overshoot = _number("max_overshoot", max_overshoot, nonnegative=True)
    max_pole_radius = _number("max_pole_radius", max_pole_radius, positive=True)
    if max_pole_radius > 1:
        raise DesignError(f"max_pole_radius: expected a pole modulus in (0, 1], got {describe(max_pole_radius)}")
    largest = max(abs(a) for a in amplitudes)
    if duration is None:
        duration = max(0.6, 12.0 * math.sqrt(largest / scales.acceleration))
    duration = _number("duration", duration, positive=True)
    if duration < 2 * period:
        raise DesignError(f"duration: expected at least two periods ({2 * period:g} s), got {describe(duration)}")
    scan = _integer("scan", scan, 2)
    refine_maxiter = _integer("refine_maxiter", refine_maxiter, 0)
    tie_break = _number("tie_break", tie_break, nonnegative=True)
    reference = _check_design(reference)
    if check_amplitudes is None:
        low = min(abs(a) for a in amplitudes)
        check_amplitudes = tuple(float(a) for a in np.geomspace(low, largest, 16)) if largest > low else amplitudes
    check_amplitudes = _amplitudes("check_amplitudes", check_amplitudes)

    objective = _Objective(_zoh(motor, period), amplitudes, _samples(duration, period), period,
                           limit, band, max_overshoot, max_pole_radius, tie_break)

    def shaped(u) -> float:      # u = (ln gain, ln derivative, lead), dimensionless
        if not (u[2] > -0.5 and math.isfinite(u[0]) and math.isfinite(u[1])):
            return _UNSTABLE_PENALTY * 2
        d = scales.design((math.exp(u[0]), math.exp(u[1]), u[2]), period)
        return objective((d.a0, d.a1, d.b0))

    gain0, derivative0, lead0 = OPTIMUM_SHAPE
    ratio = largest / scales.saturation
    factors = np.geomspace(0.6, 2.0 * max(1.0, math.sqrt(ratio / PAPER_SATURATION_RATIO)), scan)
    starts = [np.array([math.log(gain0 / f**2), math.log(derivative0 * f), lead0 * f])
              for f in factors]
    values = [shaped(u) for u in starts]
    best = starts[int(np.argmin(values))]
    value = float(min(values))
    if refine_maxiter:
        simplex = np.vstack([best, best + [0.15, 0.0, 0.0], best + [0.0, 0.15, 0.0],
                             best + [0.0, 0.0, 0.1 * max(1.0, abs(best[2]))]])
        local = minimize(shaped, best, method="Nelder-Mead",
                         options={"maxiter": refine_maxiter, "xatol": 1e-6, "fatol": 1e-9,
                                  "initial_simplex": simplex})
        if float(local.fun) < value:
            best, value = np.asarray(local.x, dtype=float), float(local.fun)
    design = scales.design((math.exp(best[0]), math.exp(best[1]), best[2]), period)
    return _checked_result(design, motor, amplitudes=amplitudes, check_amplitudes=check_amplitudes,
                           band=band, duration=duration, limit=limit, max_overshoot=max_overshoot,
                           max_pole_radius=max_pole_radius, reference=reference, value=value,
                           evaluations=objective.evaluations, name="motor_loop_for",
                           advice="relax max_overshoot, give a longer duration or fewer "
                                  "or smaller amplitudes, or design_motor_loop's global search")


# --------------------------------------------------------------------------- an arm's loop

#: What an arm's inner loop is (``[controller] motor_loop``, ``build_controller(...,
#: motor_loop=...)``): ``"auto"`` (default) the paper's on the paper's motor, else the loop
#: designed for the arm's motor; ``"paper"`` the paper's ``PAPER_MOTOR_LOOP``; ``"designed"``
#: :func:`motor_loop_for` the arm's motor. Or the compensators themselves.
#: ``"auto"`` keeps the paper's loop for a motor whose :class:`MotorScales` at the period
#: are the paper motor's at 3 ms within this (relative ``g`` and ``σ``; ``β`` within
#: :data:`PAPER_MATCH_DAMPING`): the motor 6.1.1 designed it for, as the presets and the
#: examples give it and as ``flexarm identify`` finds it — from the 40-lump example
#: beam's log it finds ``J`` 8.7 % high and ``V`` 3.5× the true one (``β`` 0.0215 for
#: 0.0066), and the loop designed for that motor made the adaptive estimate at 162 g
#: inconsistent (rejected), where the paper's loop, and the loop designed for the true
#: motor, give 162 g.
PAPER_MATCH_RTOL = 0.10
#: ``β = V T/J`` within this of the paper motor's (0.0066; ``β ≪ 1`` barely acts on the loop).
PAPER_MATCH_DAMPING = 0.02


def _paper_scales() -> MotorScales:
    from ..model.presets import paper_motor

    return MotorScales.of(paper_motor(), PAPER_MOTOR_LOOP.period)


def is_paper_motor(motor, period: float = PAPER_MOTOR_LOOP.period) -> bool:
    """Whether ``motor`` sampled at ``period`` is, for the inner loop, the paper's motor at
    3 ms (:data:`PAPER_MATCH_RTOL`)."""
    own, paper = MotorScales.of(motor, period), _paper_scales()
    return (abs(own.gain / paper.gain - 1.0) <= PAPER_MATCH_RTOL
            and abs(own.saturation / paper.saturation - 1.0) <= PAPER_MATCH_RTOL
            and abs(own.damping - paper.damping) <= PAPER_MATCH_DAMPING)


@functools.lru_cache(maxsize=32)
def _designed_loop(inertia: float, viscous: float, torque: float, limit: float,
                   period: float) -> MotorLoopDesign:
    motor = SimpleNamespace(inertia=inertia, viscous_friction=viscous, torque_constant=torque,
                            current_limit=limit)
    return motor_loop_for(motor, period=period).design


def designed_loop(motor, period: float = PAPER_MOTOR_LOOP.period) -> MotorLoopDesign:
    """:func:`motor_loop_for`'s design for ``motor`` at ``period`` (its compensators only;
    the last few are kept, so that the repeated builds of a study design it once)."""
    inertia, viscous, torque, limit = _motor_constants(motor)
    return _designed_loop(inertia, viscous, torque, limit,
                          _number("period", period, positive=True))


def arm_motor_loop(motor, choice="auto", period: float | None = None) -> MotorLoopDesign:
    """The inner loop of an arm with ``motor``: ``choice`` (:data:`MOTOR_LOOP_CHOICES`, a
    :class:`MotorLoopDesign`, or :class:`~flexarm.model.arm.LoopCoefficients`) at ``period`` [s]
    (default: the given design's, else 3 ms).

    Raises
    ------
    DesignError
        On an unknown choice, the paper's loop asked at another period than its 3 ms, or
        a given design at another period than ``period``.
    """
    if isinstance(choice, LoopCoefficients):     # an arm file's, run at ``period``
        choice = MotorLoopDesign(**{key: getattr(choice, key) for key in MOTOR_LOOP_KEYS},
                                 period=PAPER_MOTOR_LOOP.period if period is None else period)
    if isinstance(choice, MotorLoopDesign):
        if period is not None and abs(choice.period - period) > 1e-12 * period:
            raise DesignError(f"period: the given motor_loop runs at {choice.period:g} s; "
                              f"expected the same period, got {describe(period)} s")
        return choice
    if choice not in MOTOR_LOOP_CHOICES:
        raise DesignError(f"motor_loop: expected one of {', '.join(MOTOR_LOOP_CHOICES)} or a "
                          f"MotorLoopDesign, got {describe(choice)}")
    paper_period = PAPER_MOTOR_LOOP.period
    period = paper_period if period is None else _number("period", period, positive=True)
    at_paper_period = abs(period - paper_period) <= 1e-12 * paper_period
    if choice == "paper" or (choice == "auto" and at_paper_period and is_paper_motor(motor)):
        if not at_paper_period:
            raise DesignError(f"period: the paper's motor_loop runs at {paper_period:g} s; "
                              f"expected that period, or motor_loop = \"designed\" for "
                              f"{period:g} s, got {describe(period)} s")
        return PAPER_MOTOR_LOOP
    return designed_loop(motor, period)


# --------------------------------------------------------------------------- checks

#: The design report warns when the inner loop's steps overshoot more than this …
LOOP_OVERSHOOT_WARNING = 0.05
#: … or settle (1 %) slower than this fraction of the move's duration.
LOOP_SETTLING_FRACTION = 0.25
#: Largest phase [rad] the beam's fastest design mode may turn through in one outer-loop
#: period (8 samples per cycle; the paper's two-mass arm: 40 rad/s × 6 ms = 0.24 rad).
BEAM_PHASE_PER_SAMPLE = math.pi / 4.0
#: A slower period is suggested once it is at least this many times the one in use, a
#: faster one for the motor once the one in use is this many times too long.
PERIOD_ADVICE_FACTOR = 2.0
#: Relative slack of those comparisons (the paper's motor as the presets give it, in
#: lbf·in, has ``T_m`` = 3 ms to 4e-7: 6 ms is twice it)
_ADVICE_SLACK = 1e-3


def inner_loop_check(design: MotorLoopDesign, motor, *, distance: float, duration: float) -> dict:
    """The inner loop's steps against the move: a step in the linear regime (``σ/10``,
    :class:`MotorScales`) and one of the whole move ``distance`` [rad] (saturated), each
    recorded over ``max(0.6 s, 2·duration)``.

    Returns
    -------
    dict
        ``overshoot`` (largest, relative), ``settling_time_s`` (largest 1 % settling time,
        ``inf`` if a step does not settle), ``move_duration_s`` and ``warnings``: a text
        for an overshoot above :data:`LOOP_OVERSHOOT_WARNING` or a settling time above
        :data:`LOOP_SETTLING_FRACTION` of the move, each with what to do (empty when
        neither).
    """
    design = _check_design(design)
    distance = abs(_number("distance", distance, nonzero=True))
    duration = _number("duration", duration, positive=True)
    scales = MotorScales.of(motor, design.period)
    steps = (0.1 * scales.saturation, distance)
    settling, overshoots = step_metrics(design, motor, steps, duration=max(0.6, 2.0 * duration))
    worst_overshoot, worst_settling = max(overshoots), max(settling)
    designed = design != PAPER_MOTOR_LOOP
    remedy = ("a longer move (maneuver duration), more current (current_limit) or torque "
              "(a gear_ratio), or a shorter [controller] period" if designed else
              "the loop designed for this motor: [controller] motor_loop = \"designed\" "
              "(flexarm design ARM --write-loop writes it into the arm file)")
    warnings = []
    if worst_overshoot > LOOP_OVERSHOOT_WARNING:
        warnings.append(f"the inner loop overshoots {100 * worst_overshoot:.3g} % on motor steps "
                        f"(above {100 * LOOP_OVERSHOOT_WARNING:g} %); use {remedy}")
    if not worst_settling <= LOOP_SETTLING_FRACTION * duration:
        took = ("does not settle" if not math.isfinite(worst_settling)
                else f"settles in {worst_settling * 1e3:.0f} ms")
        warnings.append(f"the inner loop {took} on a {distance:g} rad step, slower than "
                        f"{LOOP_SETTLING_FRACTION:g} of the {duration:g} s move; use {remedy}")
    return {"overshoot": worst_overshoot, "settling_time_s": worst_settling,
            "move_duration_s": duration, "warnings": warnings}


def period_advice(motor, period: float, *, beam_frequency: float, outer_ratio: int = 1,
                  largest_step: float = DEFAULT_AMPLITUDES[-1]) -> dict:
    """Which period the motor and the beam's modes ask for (section 6.1.1, 6.2).

    * The motor: at the period ``T_m = √(r J/(K i_max ρ₀))`` the largest design step ``r``
      is ``ρ₀`` (:data:`PAPER_SATURATION_RATIO`) saturation angles, where the paper's
      motor is at 3 ms: the loop's linear and saturated regimes settle alike. A period
      much shorter leaves the settling to the amplifier (no faster); one much longer
      leaves it to the sampling (slower than the motor could).
    * The beam: its fastest mode of the design ``ω`` must turn through at most
      :data:`BEAM_PHASE_PER_SAMPLE` per outer-loop period, ``T_b = π/(4 ω outer_ratio)``.

    Returns
    -------
    dict
        ``period_s``, ``motor_period_s`` (``T_m``), ``beam_period_s`` (``T_b``) and
        ``advice``: ``None`` if the period fits, else a text saying that the beam's modes
        need a faster period (``T > T_b``), that the motor would settle faster at one
        (``T ≥ 2 T_m``), or that a slower one is allowed (``min(T_m, T_b) ≥ 2 T``).
    """
    period = _number("period", period, positive=True)
    beam_frequency = _number("beam_frequency", beam_frequency, positive=True)
    inertia, _, torque, limit = _motor_constants(motor)
    motor_period = math.sqrt(abs(largest_step) * inertia / (torque * limit * PAPER_SATURATION_RATIO))
    beam_period = BEAM_PHASE_PER_SAMPLE / (beam_frequency * outer_ratio)
    advice = None
    if period > beam_period * (1 + 1e-9):
        advice = (f"the beam's design modes (up to {beam_frequency:.4g} rad/s) need a faster "
                  f"period: at most {beam_period * 1e3:.3g} ms ([controller] period)")
    elif period >= PERIOD_ADVICE_FACTOR * motor_period * (1 - _ADVICE_SLACK):
        advice = (f"the motor would settle faster at a shorter period, about "
                  f"{motor_period * 1e3:.3g} ms ([controller] period)")
    elif min(motor_period, beam_period) >= PERIOD_ADVICE_FACTOR * period * (1 - _ADVICE_SLACK):
        advice = (f"the motor and the beam allow a slower period, up to about "
                  f"{min(motor_period, beam_period) * 1e3:.3g} ms ([controller] period)")
    return {"period_s": period, "motor_period_s": motor_period, "beam_period_s": beam_period,
            "advice": advice}
