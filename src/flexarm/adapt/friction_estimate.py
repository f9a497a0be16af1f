"""The motor's Coulomb friction estimated from the identification's record.

The compensation (4) cancels ``CF·sgn(θm')`` with the model's ``CF``, and no arm's
friction is known better than a few tens of per cent: with the real friction 1.5× the
model's the motor sticks short of its reference and the beam rings about it, and the
feedback about rest hunts (a stick–slip limit cycle of 30 mrad on the two-mass arm);
with 0.8× the over-compensation kicks the motor at rest. The motor's own equation (3)
does not involve the payload,

    J θm'' + V θm' + CF sgn(θm') = K i − Ct,      Ct = H Θ + h_{n+1} θm,

so the record of the identification (phase 1, or the single move up to its switch),
kept for the observer's replay, also gives ``CF``: :func:`coulomb_friction` fits it to
that equation where the motor moves, with ``J``, ``V``, ``K``, ``H`` and ``h_{n+1}``
the model's.

Where the motor slides one way, the equation integrated twice over the samples
``m = 0 … M`` of such a run, with the current held over each period (ZOH, applied one
period late, as the record keeps it), is

    J (θm[m] − θm[0]) − T² Σ_{l<m} (m − l − ½) g_l = J ω0 m T − CF sgn · m² T² / 2,
    g_l = K i_l − Ct_l − V (θm[l+1] − θm[l]) / T,

exact for accelerations constant over each period; ``Ct_l`` is the mean of its values at
the period's two samples. :func:`coulomb_friction` fits ``CF`` by least squares to all
runs at once, each run with its own offset and initial velocity ``ω0`` (nuisance
parameters), so the encoder's quantisation enters as an error on each angle (0.63 mrad on
the two-mass arm), not through differentiated velocities and accelerations; the mass
sensors' noise enters through ``H Θ``, integrated twice. A run is where consecutive
encoder differences keep one sign; its first and last period (where the motor may
have started or stopped within the period) are left out, and runs of fewer than
:data:`MIN_RUN` periods are not used. The beam's structural damping, which the designs
do not use, is left out of ``Ct``.

Not :func:`flexarm.identify.start.motor_regression`: that one fits ``J``, ``V``, ``H`` and
``CF`` together from a long excitation log through Savitzky–Golay derivatives (a rough
start for the identification's fit, ``J`` 5–20 % high); here the model's ``J``, ``V``,
``H`` stand and ``CF`` alone comes from the 0.15 s of phase 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import DesignError, describe
from ..model.arm import Arm

__all__ = ["FrictionEstimate", "coulomb_friction", "MIN_MOVING_SAMPLES", "MIN_RUN"]

#: Fewer moving samples than this and no estimate is made (the model's ``CF`` stays).
MIN_MOVING_SAMPLES = 20
#: The fewest periods of a run of sliding the fit uses.
MIN_RUN = 5


@dataclass(frozen=True)
class FrictionEstimate:
    """The Coulomb friction fitted to a record.

    Attributes
    ----------
    value
        ``CF`` [N·m] (≥ 0).
    samples
        Moving samples the fit used.
    standard_error
        Its standard error [N·m] from the fit's residuals taken as independent (``nan``
        with no degree of freedom left). The quantisation's errors along a smooth
        trajectory are not independent: on the two-mass arm the estimates' errors are
        up to 8 of these; a lower bound, not a confidence interval.
    """

    value: float
    samples: int
    standard_error: float


def coulomb_friction(arm: Arm, currents: np.ndarray, motor_angles: np.ndarray,
                     mass_angles: np.ndarray, *, period: float,
                     min_samples: int = MIN_MOVING_SAMPLES) -> FrictionEstimate | None:
    """``CF`` of the motor equation (3) fitted to a record; ``None`` if the motor did not
    move over ``min_samples`` samples.

    Parameters
    ----------
    arm
        The model: its motor's ``J``, ``V``, ``K`` and the beam's coupling ``H``,
        ``h_{n+1}`` (none of which depends on the payload).
    currents
        ``currents[k]``: the current [A] acting on the motor over the period that ends at
        sample ``k`` (the amplifier's output, Coulomb compensation included).
    motor_angles, mass_angles
        ``θm[k]`` [rad] and ``Θ[k]`` (shape ``(samples, n)``) [rad] measured at sample ``k``.
    period
        The sampling period ``T`` [s].
    min_samples
        The fewest moving samples an estimate is made from.
    """
    currents = np.asarray(currents, dtype=float)
    theta = np.asarray(motor_angles, dtype=float)
    masses = np.asarray(mass_angles, dtype=float)
    count = theta.shape[0]
    if currents.shape != (count,) or masses.shape != (count, arm.n):
        raise DesignError(f"coulomb_friction: expected {count} currents and a ({count}, {arm.n}) "
                          f"array of mass angles, got {currents.shape} and {masses.shape}")
    if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
        raise DesignError(f"coulomb_friction: period: expected a time > 0 s, got {describe(period)}")
    if count < MIN_RUN + 3:
        return None
    motor, beam = arm.motor, arm.beam
    coupling = masses @ np.asarray(beam.coupling) + beam.coupling_motor * theta   # Ct[k]
    sign = np.sign(np.diff(theta))        # sign[l]: of θ[l+1] − θ[l]
    edges = np.flatnonzero(np.diff(sign) != 0) + 1
    columns, targets, runs = [], [], []
    for first, stop in zip(np.r_[0, edges], np.r_[edges, sign.size]):
        direction = sign[first]
        first, stop = first + 1, stop - 1             # periods [first, stop) kept
        if direction == 0 or stop - first < MIN_RUN:
            continue
        periods = np.arange(first, stop)
        drive = (motor.torque_constant * currents[periods + 1]
                 - 0.5 * (coupling[periods] + coupling[periods + 1])
                 - motor.viscous_friction * (theta[periods + 1] - theta[periods]) / period)
        m = np.arange(stop - first + 1, dtype=float)
        sums = np.r_[0.0, np.cumsum(drive)]           # Σ_{l<m} g_l
        moments = np.r_[0.0, np.cumsum(np.arange(drive.size) * drive)]  # Σ_{l<m} l g_l
        y = (motor.inertia * (theta[first:stop + 1] - theta[first])
             - period**2 * ((m - 0.5) * sums - moments))
        y[0] = 0.0
        targets.append(y)
        columns.append(-direction * 0.5 * (m * period) ** 2)
        runs.append(m)
    samples = sum(y.size for y in targets)
    if samples < min_samples:
        return None
    # unknowns: CF, then (offset, J ω0 T) of each run
    design = np.zeros((samples, 1 + 2 * len(runs)))
    row = 0
    for r, (column, m) in enumerate(zip(columns, runs)):
        rows = slice(row, row + m.size)
        design[rows, 0] = column
        design[rows, 1 + 2 * r] = 1.0
        design[rows, 2 + 2 * r] = m
        row += m.size
    y = np.concatenate(targets)
    solution, _, rank, _ = np.linalg.lstsq(design, y, rcond=None)
    if rank < design.shape[1]:
        return None
    residual = y - design @ solution
    dof = samples - design.shape[1]
    error = math.nan
    if dof > 0:
        covariance = np.linalg.inv(design.T @ design) * float(residual @ residual) / dof
        error = float(math.sqrt(covariance[0, 0]))
    return FrictionEstimate(value=max(float(solution[0]), 0.0), samples=int(samples),
                            standard_error=error)
