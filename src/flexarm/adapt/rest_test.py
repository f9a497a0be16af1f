"""Is the arm at rest? The loop's own modes fitted over a short window of the measured
angles, judged against the noise the sensors show.

Phase 2 of the four-phase experiment (6.2.3) ends "once the arm is approximately in the
initial state"; the move of phase 3 is open loop, so whatever the arm still does when it
starts is tracking error. A test of each sample against a tolerance cannot tell a
resting arm under noisy sensors from a ringing one: under 3 mrad of noise a resting tip
leaves a 5 mrad band every few samples, and a beam ringing by a few mrad passes between
two of its peaks.

**The model of a window.** Near rest the arm moves in the modes of the loop that runs
(its slow closed-loop poles ``p_m = σ_m ± jω_m`` at the estimated payload and their
shapes ``φ_m`` on the measured angles, :meth:`RestTest.configure`). Over the last ``W``
samples (``t_j ≤ 0``, the window's end at 0) every measured angle — the motor's and the
masses' — is fitted at once, by weighted least squares, with

    y_c(t) = c_c + Σ_m Re(φ_cm · α_m · e^{p_m t}) + e_c(t)

``c_c`` an offset per channel (a sensor's calibration offset, a motor held off its
reference by friction), ``α_m`` the complex amplitude of mode ``m`` *at the tip*
(``φ_tip,m = 1``; the amplitude at the window's end), ``e_c`` the sensor's noise, of
standard deviation ``σ_c`` estimated from the window's second differences
(``Δ²y = y_j − 2y_{j−1} + y_{j−2}``, variance ``6σ²`` for white noise; a mode below
50 rad/s changes it by less than 0.1 % at 3 ms) and used as the weight ``1/σ_c²``. The
precise motor encoder pins the modes' amplitudes (the motor swings in every mode of the
loop), so the noisy mass sensors need not.

**The decision.** The arm is at rest when, with ``z`` standard errors of the fit
(``z`` = 2 by default),

- the tip's ring ``Σ_m |α_m|`` is within the ring tolerance,
- every mass's offset plus ring ``|c_i − rest| + Σ_m |φ_im α_m|`` within the position
  tolerance, and
- no mass moves in a way the modes do not explain: the residuals' variance exceeds the
  noise's by less than half the ring tolerance squared (beyond ``z`` of its own
  standard error) — a beam ringing in modes the model lacks (its motor stuck by
  friction, a mode beyond the design model) is not at rest.

Defaults (:class:`~flexarm.adapt.supervisor.SupervisorSettings`): position within 2 % of
the move, ring within 0.5 % of it (4 and 1 mrad for the paper's 200 mrad move) — a
2 mrad ring is not rest at any noise.

**The windows.** Several lengths are tried, each √2 times the last, from
:data:`MIN_WINDOW` to :data:`MAX_WINDOW`; the arm is at rest when one of them says so. A
short window sees only the last samples (a quick verdict at low noise, none of the
return's end in it), a long one averages more noise away: no fixed wait. Windows too
short to resolve the tolerances at the noise the mass sensors are expected to show
(``configure(noise=)``, the payload estimator's residuals at a switch) are not tried.

**Two models.** A resting arm has its motor stuck by friction, and a beam ringing about a
stuck motor rings in its *clamped* modes, which move no motor: only the mass sensors can
rule such a ring out. So the window is fitted twice — the measured angles with the loop's
modes (the motor moving with them), and the beam's deflections ``Θ_i − θm`` with the
clamped ones (whatever the motor does slowly, the beam follows it undeflected) — and the
arm is at rest when both fits say so: the first judges the position and the ring, the
second the beam's ring. (Fitted together, a loop mode and a clamped mode of nearby
frequencies trade off against each other over a short window: two large amplitudes that
cancel.) The slowest clamped mode then sets the window: on the two-mass arm (6.0 rad/s, a period of
1.05 s) a resting arm is recognised after about 0.2 s at 0.1 mrad of noise, 0.4–0.6 s at
1 mrad and 1.2 s at 3 mrad, and a 2 mrad ring in any of the four modes never is
(tests/test_rest_test.py).

The block is compiled: :func:`rest_record` takes each sample's angles into a ring
buffer, :func:`rest_check` fits the windows and decides. :meth:`RestTest.configure`
(Python, at the switch to phase 2) writes the modes' basis and each window's normal
matrices into the state.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import DesignError, describe, positive_number
from ..jit import Block, interpreted, jit

__all__ = ["RestTest", "rest_record", "rest_check", "rest_reset", "rest_restart",
           "MIN_WINDOW", "MAX_WINDOW", "loop_modes", "clamped_modes", "AT_REST", "MOVING", "NOT_YET"]

#: Shortest window of the fit [s].
MIN_WINDOW = 0.075
#: Longest window of the fit [s] (the buffer's length): the windows are
#: ``MIN_WINDOW·2^k`` up to this.
MAX_WINDOW = 1.2
#: Poles decaying faster than this [1/s] are gone before any window ends: not fitted.
FAST_DECAY = 30.0
#: Smallest noise a channel is weighted for [rad] (a motor at rest reads one encoder
#: count: no noise at all).
NOISE_FLOOR = 1e-5
#: Prior standard deviation of each mode's amplitude at the tip, in ring tolerances: keeps
#: two modes of nearby frequency from trading off as large amplitudes that cancel.
PRIOR = 10.0

# design array
(N, MAX_SAMPLES, MAX_MODES, WINDOWS, GROUPS, POSITION_TOLERANCE, RING_TOLERANCE,
 CONFIDENCE) = range(8)
DESIGN_SIZE = 8
#: The models a window is fitted with: the loop's modes, the clamped ones.
MODEL_GROUPS = 2
# state array: scalars, then the buffer (MAX_SAMPLES × (n+1): θm, Θ) and the window
# lengths (WINDOWS); then for each group its scalars (its modes' number, its shortest
# window tried), the basis (MAX_SAMPLES × (n+1) × 2·MAX_MODES: the modes' columns of
# each channel) and each window's Gram blocks per channel ((2·MAX_MODES)² plus the cross
# terms with the channel's offset, 2·MAX_MODES)
COUNT, HEAD = range(2)
SCALARS = 2
GROUP_MODES, GROUP_FIRST, GROUP_RELATIVE = range(3)
GROUP_SCALARS = 3
# rest_check's verdicts
NOT_YET, MOVING, AT_REST = -1, 0, 1


def loop_modes(poles, vectors, outputs, *, count: int, period: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """``(p, φ)``: the ``count`` slowest-decaying oscillatory poles [1/s] of a loop (one
    per complex pair, ``Im p > 0``; decaying slower than :data:`FAST_DECAY`, below a
    quarter of the Nyquist frequency ``π/(4T)``), by frequency, and their shapes on the
    measured angles (rows of ``outputs`` applied to the eigenvectors ``vectors``, columns
    as ``poles``), scaled to 1 at the tip (the last output): shape ``(channels, modes)``."""
    p = np.asarray(poles, dtype=complex).ravel()
    keep = np.nonzero((p.imag > 0.0) & (-p.real < FAST_DECAY)
                      & (p.imag < math.pi / (4.0 * period)))[0]
    keep = keep[np.argsort(-p[keep].real)][:count]
    keep = keep[np.argsort(p[keep].imag)]
    shapes = np.asarray(outputs) @ np.asarray(vectors)[:, keep]
    tip = shapes[-1]
    if np.any(np.abs(tip) < 1e-12 * np.max(np.abs(shapes), axis=0, initial=1.0)):
        raise DesignError("rest test: a mode of the loop does not move the tip; expected "
                          "every fitted mode to show at the tip")
    return p[keep].copy(), shapes / tip


def clamped_modes(arm) -> tuple[np.ndarray, np.ndarray]:
    """``(p, φ)``: the clamped poles [1/s] of ``arm``'s beam (motor held: ``−ζω + jω``
    with its modal damping ``ζ``) by frequency, and their shapes on the measured angles
    (the motor's row 0), 1 at the tip, shape ``(n + 1, n)`` — the modes a beam rings in
    about a motor stuck by friction."""
    a, _ = arm.beam_matrices()
    values, vectors = np.linalg.eig(-a)
    order = np.argsort(values.real)
    vectors = vectors[:, order].real
    shapes = np.vstack([np.zeros(arm.n), vectors / vectors[-1]])
    omega = np.sqrt(values.real[order])
    zeta = arm.beam.damping
    return omega * (-zeta + 1j * math.sqrt(max(1.0 - zeta * zeta, 0.0))), shapes.astype(complex)


class RestTest(Block):
    """The rest test of the general scheme's phase 2 (module notes).

    Parameters
    ----------
    n
        Number of measured mass angles (the motor angle is measured too).
    period
        Sample period [s].
    position_tolerance, ring_tolerance
        Largest offset-plus-ring of any mass, and ring of the tip, at rest [rad].
    confidence
        ``z``: standard errors kept within the tolerances.
    max_modes
        Most modes of one model (default ``n``).
    """

    def __init__(self, *, n: int, period: float, position_tolerance: float,
                 ring_tolerance: float, confidence: float = 2.0,
                 max_modes: int | None = None, groups: int = MODEL_GROUPS) -> None:
        if not (isinstance(n, int) and n >= 1):
            raise DesignError(f"rest test: n: expected an integer >= 1, got {describe(n)}")
        self.period = positive_number("rest test: period", period, error=DesignError, unit="s")
        self.n = n
        modes = n if max_modes is None else int(max_modes)
        samples = int(math.ceil(MAX_WINDOW / self.period))
        lengths = []
        length = MIN_WINDOW
        while length < MAX_WINDOW * (1.0 - 1e-9):
            lengths.append(int(math.ceil(length / self.period)))
            length *= math.sqrt(2.0)
        lengths.append(samples)
        self.lengths = tuple(lengths)
        d = np.zeros(DESIGN_SIZE)
        d[N], d[MAX_SAMPLES], d[MAX_MODES], d[WINDOWS] = n, samples, modes, len(lengths)
        d[GROUPS] = groups
        d[POSITION_TOLERANCE] = positive_number("rest test: position_tolerance",
                                                position_tolerance, error=DesignError,
                                                unit="rad")
        d[RING_TOLERANCE] = positive_number("rest test: ring_tolerance", ring_tolerance,
                                            error=DesignError, unit="rad")
        d[CONFIDENCE] = positive_number("rest test: confidence", confidence, error=DesignError,
                                        allow_zero=True)
        self.parameters = d
        self.state = np.zeros(_state_size(d))
        #: The fitted models' poles [1/s] and shapes (``configure``).
        self.models: tuple = ()

    def reset(self) -> None:
        interpreted(rest_reset)(self.state)

    def configure(self, models, *, noise: float = 0.0, motor_noise: float = NOISE_FLOOR) -> None:
        """Fit the windows with each of ``models`` — ``(poles, shapes)`` pairs, the poles
        [1/s] (``Im > 0``, one per mode) and their complex shapes ``(n + 1, modes)`` (the
        motor angle's, then each mass's, 1 at the tip): :func:`loop_modes`,
        :func:`clamped_modes`. For each model, windows whose standard errors would exceed
        ¾ of a tolerance with the mass sensors' ``noise`` and the encoder's
        ``motor_noise`` [rad] are not tried. The buffer starts afresh."""
        d, s = self.parameters, self.state
        n, samples, modes = self.n, int(d[MAX_SAMPLES]), int(d[MAX_MODES])
        channels = n + 1
        width = 2 * modes
        if len(models) != int(d[GROUPS]):
            raise DesignError(f"rest test: expected {int(d[GROUPS])} models, got {len(models)}")
        s[:] = 0.0
        windows = len(self.lengths)
        lengths = SCALARS + samples * channels
        s[lengths:lengths + windows] = self.lengths
        t = (np.arange(samples) - (samples - 1)) * self.period
        weights = np.array([1.0 / max(float(motor_noise), NOISE_FLOOR) ** 2]
                           + [1.0 / max(float(noise), NOISE_FLOOR) ** 2] * n)
        kept = []
        for g, (poles, shapes) in enumerate(models):
            relative = False
            p = np.asarray(poles, dtype=complex).ravel()[:modes]
            phi = np.asarray(shapes, dtype=complex).reshape(channels, -1)[:, :p.size]
            # columns of mode m on channel c: Re(φ e^{pt}) for Re α, −Im(φ e^{pt}) for Im α
            basis = np.zeros((samples, channels, width))
            for m, pole in enumerate(p):
                wave = phi[None, :, m] * np.exp(pole * t)[:, None]
                basis[:, :, 2 * m] = wave.real
                basis[:, :, 2 * m + 1] = -wave.imag
            start = _group_start(d, g)
            s[start + GROUP_MODES] = p.size
            s[start + GROUP_RELATIVE] = relative
            start += GROUP_SCALARS
            s[start:start + basis.size] = basis.ravel()
            start += basis.size
            first = windows - 1
            used = 2 * p.size
            for k, length in enumerate(self.lengths):
                recent = basis[-length:]                       # (W, channels, width)
                gram = np.einsum("jca,jcb->cab", recent, recent)
                cross = recent.sum(axis=0)                     # with the channel's offset
                for c in range(channels):
                    s[start:start + width * width] = gram[c].ravel()
                    start += width * width
                    s[start:start + width] = cross[c]
                    start += width
                if k < first and self._resolves(gram[:, :used, :used], cross[:, :used], length,
                                                weights, phi):
                    first = k
            s[_group_start(d, g) + GROUP_FIRST] = first
            kept.append((p.copy(), phi.copy()))
        self.models = tuple(kept)
    def _resolves(self, gram, cross, length, weights, phi) -> bool:
        """Whether a window's standard errors at the expected noise (``weights``) take at
        most ¾ of the ring and position tolerances."""
        channels = self.n + 1
        used = gram.shape[1]
        normal = np.zeros((channels + used, channels + used))
        for c in range(channels):
            normal[c, c] = weights[c] * length
            normal[c, channels:] = normal[channels:, c] = weights[c] * cross[c]
            normal[channels:, channels:] += weights[c] * gram[c]
        try:
            covariance = np.linalg.inv(normal)
        except np.linalg.LinAlgError:
            return False
        z = self.parameters[CONFIDENCE]
        spreads = np.array([math.sqrt(max(float(np.linalg.eigvalsh(
            covariance[channels + 2 * m:channels + 2 * m + 2,
                       channels + 2 * m:channels + 2 * m + 2])[-1]), 0.0))
            for m in range(used // 2)])
        if z * spreads.sum() > 0.75 * self.parameters[RING_TOLERANCE]:
            return False
        reach = [math.sqrt(max(covariance[c, c], 0.0)) + np.abs(phi[c]) @ spreads
                 for c in range(1, channels)]
        return z * max(reach) <= 0.75 * self.parameters[POSITION_TOLERANCE]

    def judge(self, motor_angles, mass_angles, rest: float) -> int:
        """Feed samples (oldest first) to the compiled test and return its verdict at
        the last one: :data:`AT_REST`, :data:`MOVING` or :data:`NOT_YET` (fewer samples
        than the shortest window). For offline use and tests; the controller calls the
        kernels itself."""
        motor = np.asarray(motor_angles, dtype=float).ravel()
        masses = np.atleast_2d(np.asarray(mass_angles, dtype=float))
        if masses.shape != (motor.size, self.n):
            raise DesignError(f"rest test: expected {motor.size} rows of {self.n} mass angles, "
                              f"got shape {masses.shape}")
        for k in range(motor.size):
            rest_record(self.parameters, self.state, float(motor[k]),
                        np.ascontiguousarray(masses[k]))
        return int(rest_check(self.parameters, self.state, float(rest)))


def _state_size(d) -> int:
    channels = int(d[N]) + 1
    samples, width, windows = int(d[MAX_SAMPLES]), 2 * int(d[MAX_MODES]), int(d[WINDOWS])
    group = GROUP_SCALARS + samples * channels * width + windows * channels * (width * width + width)
    return SCALARS + samples * channels + windows + int(d[GROUPS]) * group


@jit
def _group_start(d, g):
    """Where group ``g``'s part of the state begins."""
    channels = int(d[N]) + 1
    samples, width, windows = int(d[MAX_SAMPLES]), 2 * int(d[MAX_MODES]), int(d[WINDOWS])
    group = GROUP_SCALARS + samples * channels * width + windows * channels * (width * width + width)
    return SCALARS + samples * channels + windows + g * group


@jit
def rest_reset(s):
    """Empty buffer, no models."""
    s[:] = 0.0


@jit
def rest_restart(s):
    """The buffer starts afresh (the models are kept)."""
    s[COUNT] = 0.0


@jit
def rest_record(d, s, motor_angle, masses):
    """Take one sample's angles (motor, masses) into the ring buffer."""
    channels = int(d[N]) + 1
    samples = int(d[MAX_SAMPLES])
    head = int(s[HEAD])
    row = SCALARS + head * channels
    s[row] = motor_angle
    for i in range(channels - 1):
        s[row + 1 + i] = masses[i]
    s[HEAD] = (head + 1) % samples
    s[COUNT] = min(s[COUNT] + 1.0, float(samples))


@jit
def _sample(d, s, j, window, c):
    """Channel ``c`` of the ``j``-th sample (oldest first) of the last ``window``."""
    channels = int(d[N]) + 1
    samples = int(d[MAX_SAMPLES])
    k = (int(s[HEAD]) - window + j) % samples
    return s[SCALARS + k * channels + c]


@jit
def _value(d, s, j, window, c, relative, rest):
    """What a model fits of channel ``c``: the angle less ``rest``, or (``relative``) the
    mass's deflection from the motor angle (the motor's own channel then 0)."""
    if relative:
        if c == 0:
            return 0.0
        return _sample(d, s, j, window, c) - _sample(d, s, j, window, 0)
    return _sample(d, s, j, window, c) - rest


@jit
def _spread(covariance, i):
    """Larger axis of the 2×2 covariance block at ``i``: the standard error of a complex
    amplitude's modulus, at most."""
    p, q, r = covariance[i, i], covariance[i + 1, i + 1], covariance[i, i + 1]
    return math.sqrt(max(0.5 * (p + q) + math.sqrt(0.25 * (p - q) ** 2 + r * r), 0.0))


@jit
def _window_verdict(d, s, window, k, g, rest):
    """The verdict of model ``g`` on the last ``window`` samples (the ``k``-th length)."""
    n = int(d[N])
    channels = n + 1
    samples = int(d[MAX_SAMPLES])
    width = 2 * int(d[MAX_MODES])
    start = _group_start(d, g)
    modes = int(s[start + GROUP_MODES])
    relative = s[start + GROUP_RELATIVE] != 0.0
    used = 2 * modes
    z = d[CONFIDENCE]
    basis = start + GROUP_SCALARS
    grams = basis + samples * channels * width + k * channels * (width * width + width)
    size = channels + used                      # offsets, then the modes' coordinates
    normal = np.zeros((size, size))
    rhs = np.zeros(size)
    noise = np.empty(channels)
    for c in range(channels):
        # the channel's noise from its second differences
        total = 0.0
        for j in range(2, window):
            second = (_value(d, s, j, window, c, relative, rest)
                      - 2.0 * _value(d, s, j - 1, window, c, relative, rest)
                      + _value(d, s, j - 2, window, c, relative, rest))
            total += second * second
        sigma = math.sqrt(total / (6.0 * (window - 2)))
        noise[c] = sigma
        w = 1.0 / max(sigma, NOISE_FLOOR) ** 2
        block = grams + c * (width * width + width)
        normal[c, c] = w * window
        for a in range(used):
            normal[c, channels + a] = normal[channels + a, c] = w * s[block + width * width + a]
            for b in range(used):
                normal[channels + a, channels + b] += w * s[block + a * width + b]
        for j in range(window):
            y = _value(d, s, j, window, c, relative, rest)
            rhs[c] += w * y
            row = basis + (samples - window + j) * channels * width + c * width
            for a in range(used):
                rhs[channels + a] += w * s[row + a] * y
    prior = 1.0 / (PRIOR * d[RING_TOLERANCE]) ** 2
    for a in range(used):
        normal[channels + a, channels + a] += prior
    covariance = np.linalg.inv(normal)
    theta = covariance @ rhs
    # the tip's ring, with the standard error of each mode's amplitude
    ring = 0.0
    spread = 0.0
    for m in range(modes):
        a, b = theta[channels + 2 * m], theta[channels + 2 * m + 1]
        ring += math.sqrt(a * a + b * b)
        spread += _spread(covariance, channels + 2 * m)
    if ring + z * spread > d[RING_TOLERANCE]:
        return MOVING
    for c in range(1, channels):
        # this mass: offset plus its share of each mode's ring, and the unexplained motion
        reach = abs(theta[c])
        error = math.sqrt(max(covariance[c, c], 0.0))
        squares = 0.0
        for j in range(window):
            row = basis + (samples - window + j) * channels * width + c * width
            fitted = theta[c]
            for a in range(used):
                fitted += s[row + a] * theta[channels + a]
            residual = _value(d, s, j, window, c, relative, rest) - fitted
            squares += residual * residual
        end = basis + (samples - 1) * channels * width + c * width      # t = 0: the shape
        for m in range(modes):
            shape = math.sqrt(s[end + 2 * m] ** 2 + s[end + 2 * m + 1] ** 2)
            a, b = theta[channels + 2 * m], theta[channels + 2 * m + 1]
            reach += shape * math.sqrt(a * a + b * b)
            error += shape * _spread(covariance, channels + 2 * m)
        if not relative and reach + z * error > d[POSITION_TOLERANCE]:
            return MOVING
        variance = noise[c] * noise[c]
        excess = squares / max(window - 1, 1) - variance
        # (the two variances' standard errors: 1.97σ²/√W for the second differences'
        # mean square, √2 σ²/√W for the residuals')
        if excess - z * variance * math.sqrt(6.0 / window) > 0.5 * d[RING_TOLERANCE] ** 2:
            return MOVING
    return AT_REST


@jit
def rest_check(d, s, rest):
    """The verdict on the windows (module notes): ``AT_REST`` (1) if every model finds a
    window at rest, ``MOVING`` (0) if one finds none, ``NOT_YET`` (−1) while a model's
    shortest window tried is not full, or without models configured."""
    n = int(d[N])
    channels = n + 1
    samples = int(d[MAX_SAMPLES])
    windows = int(d[WINDOWS])
    lengths = SCALARS + samples * channels
    if s[lengths] == 0.0:                       # not configured
        return NOT_YET
    verdict = AT_REST
    for g in range(int(d[GROUPS])):
        first = int(s[_group_start(d, g) + GROUP_FIRST])
        found = NOT_YET
        for k in range(first, windows):
            window = int(s[lengths + k])
            if s[COUNT] < window:
                break
            if _window_verdict(d, s, window, k, g, rest) == AT_REST:
                found = AT_REST
                break
            found = MOVING
        if found == MOVING:
            return MOVING
        if found == NOT_YET:
            verdict = NOT_YET
    return verdict
