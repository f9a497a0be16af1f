"""Is the arm at rest? The beam's state fitted to the measured angles, the motor angle its
input, judged against the noise the sensors show.

Phase 2 of the four-phase experiment (6.2.3) ends "once the arm is approximately in the
initial state"; the move of phase 3 is open loop, so whatever the arm still does when it
starts is tracking error. A test of each sample against a tolerance cannot tell a
resting arm under noisy sensors from a ringing one: under 3 mrad of noise a resting tip
leaves a 5 mrad band every few samples, and a beam ringing by a few mrad passes between
two of its peaks.

**The fit.** The beam (1) is driven by the motor angle, which the encoder measures
precisely: ``x_{k+1} = Φ x_k + Γ0 θm_k + Γ1 θm_{k+1}``, ``x = (Θ, Θ')``, for the
estimated payload (:meth:`~flexarm.model.arm.Arm.beam_transition`). Whatever the motor
does — held by friction, swinging in the loop's modes — the beam's motion is that
response plus its own free vibration. From a restart on (the end of the planned return),
the beam's state and a calibration offset of each mass sensor, ``(x, c)``, are fitted to
the measured mass angles ``y = Θ + c + e`` by recursive least squares (a Kalman filter
with no process noise: the model is the beam's, known but for the payload's estimate),
the sensors' noise ``e`` that of the payload estimator's residuals. The fit's covariance
``P`` is then the honest uncertainty of the state the sensors show — it shrinks with the
samples, faster the quieter the sensors — and every sample's innovation checks the
model: a normalised innovation above 1 on average (the sensors noisier than assumed,
motion the model lacks) widens the uncertainty by as much.

**The decision.** At a sample, with ``z`` standard errors of the fit (``z = 2`` by
default; the fit's covariance widened by the mean normalised innovation when it is above
1, the encoder's rounding not), the arm is at rest when

- the motor is back: its mean angle over the last quarter period of the slowest clamped
  mode, ``θ̄m`` (the static position the beam rests on; what the motor does faster the
  beam follows only in part), is within the position tolerance of the rest position;
- the beam rings by less than the ring tolerance at the tip: its clamped modes'
  amplitudes ``A_j = √(q_j² + (q̇_j/ω_j)²)``, ``q = V⁻¹(Θ̂ − θ̄m·1)``,
  ``q̇ = V⁻¹Θ̂'`` (``V`` the clamped mode shapes, 1 at the tip), summed, plus ``z``
  times their standard errors (the fit's, and the encoder's :data:`MOTOR_NOISE` on
  ``θ̄m``);
- every mass is within the position tolerance: the motor's offset plus the mass's share
  ``|V_ij|`` of each mode's amplitude, plus ``z`` times its standard error;

and these have held at every sample for :data:`PERSISTENCE` of the slowest clamped
period (and for at least :data:`MIN_SAMPLES` samples since the restart).

Defaults (:class:`~flexarm.adapt.supervisor.SupervisorSettings`): position within 2 % of
the move, ring within 0.75 % of it (4 and 1.5 mrad for the paper's 200 mrad move) — a
2 mrad ring is not rest at any noise. How soon a resting arm is recognised is what the
sensors allow: the slowest clamped mode (6.0 rad/s on the two-mass arm at 54 g, 4.0 at
133 g) must be told from a sensor offset; on the two-mass arm at 54–162 g, resting with
±2 mrad sensor offsets, 0.19–0.34 s at 0.1 mrad, 0.39–0.75 s at 1 mrad and 0.65–1.05 s
at 3 mrad, later the heavier the payload (tests/test_rest_test.py). A sample with a
non-finite angle restarts the fit.

The block is compiled: :func:`rest_record` updates the fit with each sample (from
:func:`rest_restart` on), :func:`rest_check` decides. :meth:`RestTest.configure`
(Python, at the switch to phase 2) writes the beam's model for the estimated payload and
the sensors' noise into the design part of the state.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import DesignError, describe, positive_number
from ..jit import Block, Layout, interpreted, jit

__all__ = ["RestTest", "rest_record", "rest_check", "rest_reset", "rest_restart",
           "AT_REST", "MOVING", "NOT_YET", "NOISE_FLOOR", "MEMORY"]

#: Smallest sensor noise the fit assumes [rad].
NOISE_FLOOR = 1e-5
#: The encoder's noise on the motor angle [rad] (its rounding: a 10 000-count encoder's
#: 0.63 mrad step over √12).
MOTOR_NOISE = 2e-4
#: Time constant [s] over which the fit forgets old samples (the end of the return, where
#: the payload's estimate matters most, fades out).
MEMORY = 3.0
#: Prior standard deviations of the fitted state at a restart: the beam's angles about the
#: motor's [rad], its rates [rad/s], the sensors' offsets [rad].
PRIOR_ANGLE, PRIOR_RATE, PRIOR_OFFSET = 0.05, 1.0, 0.01
#: Time constant [s] of the running mean of the normalised innovation.
INNOVATION_MEMORY = 0.2
#: Longest motor history kept [samples] (the mean over a quarter of the slowest clamped
#: period).
MAX_SWING = 1024
#: Fewest samples after a restart before a verdict.
MIN_SAMPLES = 10
#: The criteria must hold at every sample for this fraction of the slowest clamped
#: period (a sixteenth): the fit's amplitudes, not single samples, carry the ring's
#: phase, so a short persistence only rejects a verdict that one sample's noise gave.
PERSISTENCE = 0.0625


# design array
DESIGN = Layout("N POSITION_TOLERANCE RING_TOLERANCE CONFIDENCE FORGET INNOVATION_WEIGHT PERIOD")
N, POSITION_TOLERANCE, RING_TOLERANCE, CONFIDENCE, FORGET, INNOVATION_WEIGHT, PERIOD = DESIGN
# state array: scalars, the model (configure: Φ (2n×2n), Γ0, Γ1 (2n), V⁻¹ (n×n), the clamped
# frequencies ω (n), the tip's share |V_tip,j| (n), 1/noise²), then the fit: x̂ (2n), ĉ (n),
# P ((3n)²)
STATE = Layout("CONFIGURED ACTIVE SAMPLES PREVIOUS_MOTOR INNOVATION NOISE HELD_SINCE "
               "SWING_SAMPLES", tail="SCALARS")
(CONFIGURED, ACTIVE, SAMPLES, PREVIOUS_MOTOR, INNOVATION, NOISE, HELD_SINCE,
 SWING_SAMPLES, SCALARS) = STATE
# rest_check's verdicts
NOT_YET, MOVING, AT_REST = -1, 0, 1


def _model_size(n: int) -> int:
    """The model's parts in the state (from SCALARS to the fit: :func:`_offsets`)."""
    return interpreted(_offsets)(n)[-1] - SCALARS


def _fit_size(n: int) -> int:
    return 3 * n + (3 * n) ** 2 + MAX_SWING


class RestTest(Block):
    """The rest test of the general scheme's phase 2 (module notes).

    Parameters
    ----------
    n
        Number of measured mass angles (the motor angle is measured too).
    period
        Sample period [s].
    position_tolerance, ring_tolerance
        Largest offset (or swing) of the motor and any mass, and ring of the tip, at
        rest [rad].
    confidence
        ``z``: standard errors kept within the tolerances.
    """

    def __init__(self, *, n: int, period: float, position_tolerance: float,
                 ring_tolerance: float, confidence: float = 2.0) -> None:
        if not (isinstance(n, int) and n >= 1):
            raise DesignError(f"rest test: n: expected an integer >= 1, got {describe(n)}")
        self.period = positive_number("rest test: period", period, error=DesignError, unit="s")
        self.n = n
        d = DESIGN.zeros()
        d[N] = n
        d[POSITION_TOLERANCE] = positive_number("rest test: position_tolerance",
                                                position_tolerance, error=DesignError,
                                                unit="rad")
        d[RING_TOLERANCE] = positive_number("rest test: ring_tolerance", ring_tolerance,
                                            error=DesignError, unit="rad")
        d[CONFIDENCE] = positive_number("rest test: confidence", confidence, error=DesignError,
                                        allow_zero=True)
        d[FORGET] = math.exp(-self.period / MEMORY)
        d[INNOVATION_WEIGHT] = 1.0 - math.exp(-self.period / INNOVATION_MEMORY)
        d[PERIOD] = self.period
        self.parameters = d
        self.state = STATE.zeros(_model_size(n) + _fit_size(n))

    def reset(self) -> None:
        interpreted(rest_reset)(self.state)

    def configure(self, arm, *, noise: float) -> None:
        """The model for ``arm`` (the design model carrying the estimated payload; its
        beam's transition over the period and its clamped modes) and the mass sensors'
        ``noise`` [rad] (floored at :data:`NOISE_FLOOR`). The fit waits for
        :func:`rest_restart`."""
        n = self.n
        if arm.n != n:
            raise DesignError(f"rest test: arm: expected an arm of {n} masses, got {arm.n}")
        phi, hold, ramp = arm.beam_transition(self.period)
        a, _ = arm.beam_matrices()
        values, vectors = np.linalg.eig(-a)
        order = np.argsort(values.real)
        omega = np.sqrt(np.maximum(values.real[order], 0.0))
        shapes = vectors[:, order].real
        shapes = shapes / shapes[-1]                    # 1 at the tip
        s = self.state
        s[:] = 0.0
        start = SCALARS
        for block in (phi.ravel(), hold, ramp, np.linalg.inv(shapes).ravel(), omega,
                      shapes.ravel()):
            s[start:start + block.size] = block
            start += block.size
        sigma = max(float(noise), NOISE_FLOOR) if noise is not None and math.isfinite(noise) \
            else NOISE_FLOOR
        s[NOISE] = sigma
        quarter = 0.5 * math.pi / max(omega[0], 1e-9)
        s[SWING_SAMPLES] = min(MAX_SWING, max(1, int(round(quarter / self.period))))
        s[CONFIGURED] = 1.0

    def judge(self, motor_angles, mass_angles, rest: float) -> int:
        """Restart the fit, feed it samples (oldest first) and return the verdict at the
        last one: :data:`AT_REST`, :data:`MOVING` or :data:`NOT_YET`. For offline use and
        tests; the controller calls the kernels itself."""
        motor = np.asarray(motor_angles, dtype=float).ravel()
        masses = np.atleast_2d(np.asarray(mass_angles, dtype=float))
        if masses.shape != (motor.size, self.n):
            raise DesignError(f"rest test: expected {motor.size} rows of {self.n} mass angles, "
                              f"got shape {masses.shape}")
        for name, values in (("motor_angles", motor), ("mass_angles", masses),
                             ("rest", np.asarray(rest, dtype=float))):
            bad = np.argwhere(~np.isfinite(np.atleast_1d(values)))
            if bad.size:
                raise DesignError(f"rest test: {name}: expected finite angles in rad, got "
                                  f"{describe(float(np.atleast_1d(values)[tuple(bad[0])]))} at "
                                  f"index {tuple(int(i) for i in bad[0])}")
        rest_restart(self.parameters, self.state)
        verdict = NOT_YET
        for k in range(motor.size):       # checked at every sample: the verdict persists
            rest_record(self.parameters, self.state, float(motor[k]),
                        np.ascontiguousarray(masses[k]))
            verdict = int(rest_check(self.parameters, self.state, float(rest)))
        return verdict


@jit
def rest_reset(s):
    """Nothing configured, no fit."""
    s[:] = 0.0


@jit
def _offsets(n):
    """Where the model's parts and the fit begin in the state."""
    m = 2 * n
    phi = SCALARS
    hold = phi + m * m
    ramp = hold + m
    inverse = ramp + m
    omega = inverse + n * n
    shapes = omega + n
    fit = shapes + n * n
    return phi, hold, ramp, inverse, omega, shapes, fit


@jit
def rest_restart(d, s):
    """The fit starts afresh at the next sample (its prior: the beam at rest on the motor,
    wide; the sensors' offsets 0, wide)."""
    n = int(d[N])
    fit = _offsets(n)[6]
    size = 3 * n
    s[ACTIVE] = s[CONFIGURED]
    s[SAMPLES] = 0.0
    s[HELD_SINCE] = -1.0
    s[INNOVATION] = 1.0
    for i in range(size + size * size):
        s[fit + i] = 0.0
    p = fit + size
    for i in range(size):
        if i < n:
            prior = PRIOR_ANGLE
        elif i < 2 * n:
            prior = PRIOR_RATE
        else:
            prior = PRIOR_OFFSET
        s[p + i * size + i] = prior * prior


@jit
def rest_record(d, s, motor_angle, masses):
    """Update the fit with one sample: the beam's model from the last motor angle to this
    one, then the mass angles measured (no-op until a :func:`rest_restart` after
    :meth:`RestTest.configure`)."""
    if s[ACTIVE] == 0.0:
        return
    n = int(d[N])
    finite = math.isfinite(motor_angle)
    for i in range(n):
        finite = finite and math.isfinite(masses[i])
    if not finite:                      # a bad sample: the fit starts again after it
        rest_restart(d, s)
        return
    m = 2 * n
    size = 3 * n
    phi, hold, ramp, _, _, _, fit = _offsets(n)
    x = fit
    p = fit + size
    swing = p + size * size
    if s[SAMPLES] == 0.0:                        # first sample: the beam on the motor
        for i in range(n):
            s[x + i] = motor_angle
    else:
        previous = s[PREVIOUS_MOTOR]
        new = np.empty(m)
        for i in range(m):
            total = s[hold + i] * previous + s[ramp + i] * motor_angle
            for j in range(m):
                total += s[phi + i * m + j] * s[x + j]
            new[i] = total
        for i in range(m):
            s[x + i] = new[i]
        # P ← A P Aᵀ / λ, A = blockdiag(Φ, I)
        a = np.eye(size)
        for i in range(m):
            for j in range(m):
                a[i, j] = s[phi + i * m + j]
        cov = np.empty((size, size))
        for i in range(size):
            for j in range(size):
                cov[i, j] = s[p + i * size + j]
        cov = a @ cov @ a.T / d[FORGET]
        for i in range(size):
            for j in range(size):
                s[p + i * size + j] = cov[i, j]
    s[PREVIOUS_MOTOR] = motor_angle
    s[swing + int(s[SAMPLES]) % MAX_SWING] = motor_angle
    # the measurement y = Θ + c: one mass at a time (uncorrelated noise)
    variance = s[NOISE] * s[NOISE]
    normalised = 0.0
    for i in range(n):
        innovation = masses[i] - s[x + i] - s[x + 2 * n + i]
        # h = e_i + e_{2n+i}: P h, h P h
        ph = np.empty(size)
        for r in range(size):
            ph[r] = s[p + r * size + i] + s[p + r * size + 2 * n + i]
        total = ph[i] + ph[2 * n + i] + variance
        normalised += innovation * innovation / total
        for r in range(size):
            s[x + r] += ph[r] * innovation / total
        for r in range(size):
            for c in range(size):
                s[p + r * size + c] -= ph[r] * ph[c] / total
    s[INNOVATION] += d[INNOVATION_WEIGHT] * (normalised / n - s[INNOVATION])
    s[SAMPLES] += 1.0


@jit
def _axis(p, q, r):
    """Larger axis of the 2×2 covariance ``[[p, r], [r, q]]``."""
    return math.sqrt(max(0.5 * (p + q) + math.sqrt(0.25 * (p - q) ** 2 + r * r), 0.0))


@jit
def rest_check(d, s, rest):
    """The verdict at the last sample recorded (module notes): ``AT_REST`` (1) once the
    criteria have held at every check for :data:`PERSISTENCE` of the slowest clamped
    period, ``MOVING`` (0), or ``NOT_YET`` (−1: no fit running, or fewer than
    :data:`MIN_SAMPLES` samples)."""
    if s[ACTIVE] == 0.0 or s[SAMPLES] < MIN_SAMPLES:
        return NOT_YET
    if not math.isfinite(rest):
        s[HELD_SINCE] = -1.0
        return MOVING
    if _criteria(d, s, rest) != AT_REST:
        s[HELD_SINCE] = -1.0
        return MOVING
    if s[HELD_SINCE] < 0.0:
        s[HELD_SINCE] = s[SAMPLES]

    slowest = s[_offsets(int(d[N]))[4]]
    needed = PERSISTENCE * 2.0 * math.pi / max(slowest, 1e-9) / d[PERIOD]
    return AT_REST if s[SAMPLES] - s[HELD_SINCE] >= needed else MOVING


@jit
def _criteria(d, s, rest):
    """The criteria at the last sample: ``AT_REST`` or ``MOVING``."""
    n = int(d[N])
    size = 3 * n
    _, _, _, inverse, omega, shapes, fit = _offsets(n)
    x = fit
    p = fit + size
    z = d[CONFIDENCE]
    # the fit's covariance widened by the mean normalised innovation (sensors noisier than
    # assumed, motion the model lacks); the encoder's rounding is what it is
    widen = max(s[INNOVATION], 1.0)
    # the motor's mean angle over the last quarter period of the slowest clamped mode: the
    # static position the beam rests on (what the motor does quicker, the beam answers
    # only in part; a swing of the whole arm shows as the beam's excursion from it)
    swing = p + size * size
    count = int(min(s[SAMPLES], s[SWING_SAMPLES]))
    mean = 0.0
    for k in range(count):
        mean += s[swing + (int(s[SAMPLES]) - 1 - k) % MAX_SWING]
    mean /= max(count, 1)
    motor_angle = mean
    if abs(mean - rest) > d[POSITION_TOLERANCE]:
        return MOVING
    # the beam's excursion from that position in clamped modal coordinates,
    # q = V⁻¹(Θ − θ̄m·1) (rows u of V⁻¹), and its standard error (the fit's, and the
    # encoder's, ``MOTOR_NOISE``, on θ̄m·1)
    amplitude = np.empty(n)
    error = np.empty(n)
    for j in range(n):
        w = s[omega + j]
        q = 0.0
        rate = 0.0
        rigid = 0.0
        for i in range(n):
            q += s[inverse + j * n + i] * (s[x + i] - mean)
            rate += s[inverse + j * n + i] * s[x + n + i] / w
            rigid += s[inverse + j * n + i]
        amplitude[j] = math.sqrt(q * q + rate * rate)
        pu = 0.0
        pv = 0.0
        puv = 0.0
        for a in range(n):
            for b in range(n):
                ua, ub = s[inverse + j * n + a], s[inverse + j * n + b]
                pu += ua * ub * s[p + a * size + b]
                pv += ua * ub * s[p + (n + a) * size + n + b] / (w * w)
                puv += ua * ub * s[p + a * size + n + b] / w
        error[j] = _axis(widen * pu + (rigid * MOTOR_NOISE) ** 2, widen * pv, widen * puv)
    # the tip rings by the modes' amplitudes (V = 1 at the tip); mass i by its share of
    # each, about the motor's angle
    ring = 0.0
    spread = 0.0
    for j in range(n):
        ring += amplitude[j]
        spread += error[j]
    if ring + z * spread > d[RING_TOLERANCE]:
        return MOVING
    for i in range(n):
        # this mass: the motor's offset plus its share of each mode's deflection
        reach = abs(motor_angle - rest)
        margin = 0.0
        for j in range(n):
            share = abs(s[shapes + i * n + j])
            reach += share * amplitude[j]
            margin += share * error[j]
        if reach + z * margin > d[POSITION_TOLERANCE]:
            return MOVING
    return AT_REST
