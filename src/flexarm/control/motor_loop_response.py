"""The inner motor loop's response (section 6.1.1): its steps, their measures, its poles.

:func:`motor_step_response` simulates the loop of :mod:`flexarm.control.motor_loop_design`
exactly at the samples (the zero-order hold of the motor (5) is exact for a
piecewise-constant current), saturation and the one-sample delay included;
:func:`settling_time` and :func:`overshoot` measure a step, :func:`step_metrics` a set of
them (compiled), :func:`loop_poles` and :func:`loop_bandwidth` the linear loop. The
argument checks of the motor-loop modules are here too.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import scipy.linalg

from ..conventions import COUNT_SLACK
from ..errors import DesignError, describe
from ..jit import interpreted, jit
from .motor_loop import MotorLoopDesign

__all__ = ["DEFAULT_AMPLITUDES", "motor_step_response", "settling_time", "overshoot", "loop_poles",
           "step_metrics", "loop_bandwidth"]


#: Step amplitudes [rad] of the design: 0.01 rad for the linear regime (the linear
#: settling time does not depend on the amplitude, and the first current ``a0·0.01`` is at
#: most 0.6 A in :data:`DEFAULT_BOUNDS`), then the saturated regime every 0.05 rad up to
#: 0.5 rad, which is more than the whole single-mass (0.3 rad) and two-mass (0.2 rad)
#: motions of the paper. Under saturation, settling time and overshoot are not monotonic
#: in the amplitude, so the saturated range is sampled densely: with only
#: (0.01, 0.05, 0.1, 0.2, 0.3, 0.5) the optimum settled in 45 ms on those amplitudes but
#: took 48 ms at 0.39 rad.
DEFAULT_AMPLITUDES = (0.01, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5)



#: :func:`step_metrics` runs its kernel interpreted up to this many samples in all (a few
#: steps: the design report's, 5-10 ms), compiled beyond (a design's measures)
_INTERPRETED_SAMPLES = 2000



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


def _record_samples(duration, period: float) -> int:
    """The samples of a step record ``duration`` [s] long (checked: at least one period)."""
    duration = _number("duration", duration, positive=True)
    if duration < period:
        raise DesignError(f"duration: expected at least one period ({period:g} s), "
                          f"got {describe(duration)}")
    return _samples(duration, period)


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
    samples = _record_samples(duration, design.period)
    limit = _limit(motor, current_limit)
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
    samples = _record_samples(duration, design.period)
    limit = _limit(motor, current_limit)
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
