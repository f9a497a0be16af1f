"""The inner loop designed for any motor in its own scales (:class:`MotorScales`).

The optimum of :func:`~flexarm.control.motor_loop_optimum.design_motor_loop` for the
paper's motor, expressed in the motor's scales (loop gain ``A(1)·K T²/J``, derivative
time and lead in periods, :data:`OPTIMUM_SHAPE`), starts :func:`motor_loop_for`'s local
design for another motor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from ..errors import DesignError, describe
from .motor_loop import PAPER_MOTOR_LOOP, MotorLoopDesign
from .motor_loop_optimum import MotorLoopResult, _Objective, _UNSTABLE_PENALTY, _checked_result
from .motor_loop_response import (DEFAULT_AMPLITUDES, _amplitudes, _band, _check_design, _integer, _limit,
                                  _motor_constants, _number, _samples, _zoh)

__all__ = ["OPTIMUM_SHAPE", "PAPER_SATURATION_RATIO", "MotorScales", "motor_loop_for"]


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
