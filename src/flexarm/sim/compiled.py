"""The compiled simulation path: the whole sampled-data loop in numba.

:func:`simulate_compiled` computes what :func:`flexarm.sim.simulate` computes — same
plant, same sensor draws, same controller arithmetic, same result object — for the two
controllers flexarm builds (:class:`~flexarm.control.minimum_phase.MinimumPhaseController`
and :class:`~flexarm.control.general.GeneralController`, nominal or adaptive, every
estimator, release rule and retuning method). The Python modules stay the
specification; this module is a transcription of them into ``numba.njit`` kernels, and
``tests/test_compiled.py`` holds it to the reference path within 1e-9 rad on every scheme.

What is compiled, per sample ``t_k``:

- the sensors (the Gaussian draws are taken beforehand from the same seeded
  ``numpy.random.Generator`` in the same order, so the noise is identical);
- the controller: motor loop (Fig. 3, (4)), tip law (7) + ``Gc(z)`` or the outer loop
  (13)–(17) with the precomputed feedforward (21), the payload estimator ((18), (19) or
  the intermediate form, least squares), the four-phase supervisor;
- the plant over ``[t_k, t_{k+1})``: the same order-4 Taylor steps and exact stick–slip
  event location as :class:`~flexarm.sim.plant.Plant`.

Two things make it fast beyond compilation:

1. **Composed intervals.** With the friction regime unchanged, the ``m`` Taylor steps of
   one sample interval are one affine map ``x ← P x + q u`` (``P = T^m``). The regime is
   unchanged in the reference exactly when the motor velocity keeps its sign (slip) or
   the drive torque stays below break-away (stick) at the end of every step; those
   ``m`` values are linear in ``x`` and checked with precomputed rows, with a margin.
   Any interval that fails the check is integrated step by step by the transcription of
   ``Plant._step``, events and all. The composition changes rounding only (about 1e-15 rad).
2. **Design outside the loop.** Retuning at the release of the payload estimate needs
   :func:`control.place` (or the sampled-loop tuning): the kernel pauses there, Python
   computes the gains exactly as the controller would, and the kernel resumes.

Anything the kernel cannot reproduce exactly — a controller of another type or with
other signals, a non-finite measurement or current, a friction event storm — is reported
by :class:`CompiledPathUnsupported`, and :func:`simulate_compiled` with
``fallback=True`` (the default) then runs the reference path, so results never depend on
which path ran.

Compilation is cached on disk (``cache=True``, in ``__pycache__`` next to this file): the
first call in a fresh environment compiles for about 15–30 s (see docs/performance.md);
later processes load the cache in well under a second.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numba
import numpy as np

from ..errors import FlexarmError, describe
from ..model.arm import Arm
from .plant import Plant
from .sensors import Sensors

__all__ = ["simulate_compiled", "CompiledPathUnsupported", "supports"]

_EVENT_KINDS = ("stick", "slip+", "slip-")
_MAX_COMPOSED = 2_000_000  # rows × states of the composed-interval tables

# kernel status codes
_DONE = 0
_PAUSE_RETUNE = 1
_UNSUPPORTED = 2

# estimator methods / release rules / rejection reasons (codes shared with Python)
_DOUBLE_INTEGRATION = 0
_INTERMEDIATE = 1
_ACCELERATION = 2
_METHOD_CODES = {"double-integration": _DOUBLE_INTEGRATION, "intermediate": _INTERMEDIATE,
                 "acceleration": _ACCELERATION}
_REJECT_NONE = 0
_REJECT_INCONSISTENT = 1
_REJECT_NO_MOTION = 2
_REJECT_RANGE = 3
_REJECTION_NAMES = {_REJECT_INCONSISTENT: "inconsistent", _REJECT_NO_MOTION: "no-motion",
                    _REJECT_RANGE: "range"}

# supervisor phases (flexarm.adapt.supervisor.Phase)
_REST, _IDENTIFY, _RETURN, _MOVE, _HOLD = 0, 1, 2, 3, 4

_MINIMUM_PHASE_SIGNALS = ("tip_reference", "motor_reference", "eta", "gain_kg",
                          "payload_estimate_kg")
_GENERAL_SIGNALS = ("tip_reference", "motor_reference", "motor_feedforward", "phase",
                    "tip_mass_model_kg", "payload_estimate_kg")


class CompiledPathUnsupported(FlexarmError):
    """The compiled path cannot reproduce this run exactly (use the reference path)."""


#: Every kernel: compiled once, cached on disk; float division by zero gives inf/NaN as
#: in numpy (the reference arithmetic is numpy's).
_jit = numba.njit(cache=True, error_model="numpy")

# ---------------------------------------------------------------------------------------
# parameter bundles (immutable) and state bundles (arrays mutated in place by the kernels)
# ---------------------------------------------------------------------------------------
PlantTables = namedtuple("PlantTables", [
    "f_stick", "f_slip", "drive", "k", "j", "cf", "cs", "limit", "steps", "h",
    "composed", "p_slip", "q_slip", "rows_v", "rv", "p_stick", "rows_tau", "margin_v",
    "margin_tau", "t_slip", "s_slip", "t_stick"])
SensorParams = namedtuple("SensorParams", [
    "motor_resolution", "mass_resolution", "motor_noise", "mass_noise"])
MotorLoopParams = namedtuple("MotorLoopParams", [
    "a0", "a1", "b0", "b1", "k", "cf", "h", "h_motor", "limit", "use_demand"])
EstimatorParams = namedtuple("EstimatorParams", [
    "method", "period", "start", "release_after", "low", "high", "window",
    "subtract_rest_force", "time_release", "consistency_samples", "tolerance", "max_time",
    "row_a", "row_b", "alpha", "rest_size", "fit", "unknowns"])
EstimatorState = namedtuple("EstimatorState", [
    "scalars", "flags", "filtered", "rest", "tips", "terms", "normal", "rhs", "history",
    "counts"])
SupervisorParams = namedtuple("SupervisorParams", [
    "start", "motion_time", "adaptive", "rest_tolerance", "rest_time", "return_timeout",
    "move_tail"])

# EstimatorState.scalars
_E_ESTIMATE, _E_RUNNING, _E_RELEASED_AT, _E_OFFSET, _E_I1, _E_I2, _E_PREV_F = range(7)
# EstimatorState.flags
_E_HAS_ESTIMATE, _E_HAS_RUNNING, _E_REJECTED, _E_STARTED, _E_HAS_FILTERED = range(5)
# EstimatorState.counts: ring-buffer fill counts and heads
_E_REST_N, _E_REST_HEAD, _E_TIPS_N, _E_TIPS_HEAD, _E_HIST_N, _E_HIST_HEAD = range(6)


# ---------------------------------------------------------------------------------------
# the plant (transcription of flexarm.sim.plant.Plant)
# ---------------------------------------------------------------------------------------
@_jit
def _dot(a, b):
    total = 0.0
    for i in range(a.size):
        total += a[i] * b[i]
    return total


@_jit
def _coefficients(pt, x, mode, direction, current, rows):
    """``rows[k] = F^{k-1}(F x + g)/k!`` (row 0 = x): ``Plant._coefficients``.

    ``rows[k]·k!`` is ``F^{k-1} v``: each row is computed from the previous one."""
    f = pt.f_slip if mode == 1 else pt.f_stick
    size = x.size
    for i in range(size):
        rows[0, i] = x[i]
    for i in range(size):
        rows[1, i] = _dot(f[i], x)
    if mode == 1:
        rows[1, 1] += (pt.k * current - direction * pt.cf) / pt.j
    factorial = 1.0
    for order in range(2, 5):
        previous = factorial
        factorial *= order
        for i in range(size):
            total = 0.0
            for j in range(size):
                total += f[i, j] * rows[order - 1, j]
            rows[order, i] = total * previous / factorial


@_jit
def _evaluate(rows, tau, out):
    """``out = Σ_k tau^k rows[k]`` (``powers @ rows`` of the reference), by Horner."""
    size = out.size
    for i in range(size):
        total = rows[4, i]
        for order in range(3, -1, -1):
            total = total * tau + rows[order, i]
        out[i] = total


@_jit
def _horner(p, degree, t):
    total = 0.0
    for i in range(degree, -1, -1):
        total = total * t + p[i]
    return total


@_jit
def _bisect(p, dp, degree, a, b, fa):
    """The root of ``p`` on ``[a, b]`` where ``p`` is monotone and ``p(a)``, ``p(b)``
    have opposite signs: Newton steps (derivative ``dp``) kept inside the bracket,
    bisection when they leave it, to the last bit."""
    x = 0.5 * (a + b)
    for _ in range(100):
        fx = _horner(p, degree, x)
        if fx == 0.0:
            return x
        if (fx > 0.0) == (fa > 0.0):
            a, fa = x, fx
        else:
            b = x
        slope = _horner(dp, degree - 1, x) if degree > 0 else 0.0
        step = fx / slope if slope != 0.0 else np.inf
        candidate = x - step
        if not (a < candidate < b):
            candidate = 0.5 * (a + b)
        if candidate == x or b - a <= 4e-16 * max(abs(a), abs(b)):
            break
        x = candidate
    fa_ = _horner(p, degree, a)
    fb_ = _horner(p, degree, b)
    return a if abs(fa_) <= abs(fb_) else b


@_jit
def _real_roots(p, lo, hi, roots):
    """Real roots of ``Σ p_k t^k`` (degree ≤ 4) in ``[lo, hi]``, ascending, into ``roots``;
    returns their number (none for the zero polynomial, as ``numpy.roots`` gives none).

    Works up the derivative chain: the roots of ``p^(d+1)`` split ``[lo, hi]`` into
    pieces on which ``p^(d)`` is monotone, each holding at most one root (bisected to
    the last bit). Replaces ``numpy.roots`` (a 4×4 eigenproblem, 5 µs) in the event
    location; both find simple roots to rounding.
    """
    chain = np.zeros((5, 5))  # chain[d] = coefficients of the d-th derivative
    for k in range(5):
        chain[0, k] = p[k]
    for d in range(1, 5):
        for k in range(5 - d):
            chain[d, k] = chain[d - 1, k + 1] * (k + 1)
    breaks = np.empty(6)
    found = np.empty(5)
    count = 0  # roots of chain[d + 1] in (lo, hi), ascending
    for d in range(3, -1, -1):
        degree = 4 - d
        coefficients = chain[d]
        zero = True
        for k in range(degree + 1):
            if coefficients[k] != 0.0:
                zero = False
        if zero:  # p^(d) ≡ 0: p^(d-1) is constant, monotone everywhere
            count = 0
            continue
        nbreak = 0
        breaks[nbreak] = lo
        nbreak += 1
        for i in range(count):
            if lo < found[i] < hi:
                breaks[nbreak] = found[i]
                nbreak += 1
        breaks[nbreak] = hi
        nbreak += 1
        new = 0
        for i in range(nbreak - 1):
            a, b = breaks[i], breaks[i + 1]
            fa = _horner(coefficients, degree, a)
            fb = _horner(coefficients, degree, b)
            if fa == 0.0:
                root = a
            elif fb == 0.0:
                root = b
            elif (fa > 0.0) != (fb > 0.0):
                root = _bisect(coefficients, chain[d + 1], degree, a, b, fa)
            else:
                continue
            if new == 0 or root > roots[new - 1]:
                roots[new] = root
                new += 1
        for i in range(new):
            found[i] = roots[i]
        count = new
    return count


@_jit
def _first_root(poly, h):
    """Smallest ``t`` in ``[0, h]`` with ``Σ poly_k t^k = 0``, or ``-1`` for none
    (``Plant._first_root``: roots within ``1e-9·h`` before zero count as zero)."""
    roots = np.empty(5)
    count = _real_roots(poly, -1e-9 * h, h * (1 + 1e-12), roots)
    if count == 0:
        return -1.0
    return max(roots[0], 0.0)


@_jit
def _log(events, counts, t, mode, direction):
    n = counts[0]
    if n < events.shape[0]:
        events[n, 0] = t
        events[n, 1] = 0.0 if mode == 0 else (1.0 if direction > 0 else 2.0)
    counts[0] = n + 1


@_jit
def _substep(pt, x, regime, current, h, t, events, counts, work):
    """One integration step with event location: ``Plant._step``. Returns False if more
    than 8 transitions occurred (the reference raises)."""
    rows, x1, poly = work.rows, work.x1, work.poly
    remaining = h
    for _ in range(8):
        if regime[0] == 0:
            tau = pt.k * current + _dot(pt.drive, x)
            if abs(tau) > pt.cs:
                regime[0], regime[1] = 1, (1 if tau > 0 else -1)
                x[1] = 0.0
                _log(events, counts, t + h - remaining, regime[0], regime[1])
                continue
        if remaining == h:  # a whole step: the step's affine map (same polynomial)
            if regime[0] == 1:
                u = (pt.k * current - regime[1] * pt.cf) / pt.j
                for i in range(x.size):
                    x1[i] = _dot(pt.t_slip[i], x) + pt.s_slip[i] * u
            else:
                for i in range(x.size):
                    x1[i] = _dot(pt.t_stick[i], x)
        else:
            _coefficients(pt, x, regime[0], regime[1], current, rows)
            _evaluate(rows, remaining, x1)
        if regime[0] == 1:
            if x1[1] * regime[1] > 0.0:
                x[:] = x1
                return True
            _coefficients(pt, x, regime[0], regime[1], current, rows)
            for order in range(5):
                poly[order] = rows[order, 1]
        else:
            tau1 = pt.k * current + _dot(pt.drive, x1)
            if abs(tau1) <= pt.cs:
                x[:] = x1
                return True
            _coefficients(pt, x, regime[0], regime[1], current, rows)
            sign = 1.0 if tau1 > 0 else -1.0
            for order in range(5):
                poly[order] = _dot(rows[order], pt.drive)
            poly[0] += pt.k * current - sign * pt.cs
        t_event = _first_root(poly, remaining)
        if t_event < 0.0:
            t_event = remaining
        _evaluate(rows, t_event, x)
        remaining -= t_event
        if regime[0] == 1:
            old_mode, old_direction = regime[0], regime[1]
            tau = pt.k * current + _dot(pt.drive, x)
            x[1] = 0.0
            if abs(tau) > pt.cs:
                regime[0], regime[1] = 1, (1 if tau > 0 else -1)
            else:
                regime[0], regime[1] = 0, 0
            if regime[0] != old_mode or regime[1] != old_direction:
                _log(events, counts, t + h - remaining, regime[0], regime[1])
            elif t_event <= 1e-9 * h:
                _coefficients(pt, x, regime[0], regime[1], current, rows)
                _evaluate(rows, remaining, x1)
                x[:] = x1
                return True
        else:
            tau = pt.k * current + _dot(pt.drive, x)
            regime[0], regime[1] = 1, (1 if tau > 0 else -1)
            x[1] = 0.0
            _log(events, counts, t + h - remaining, regime[0], regime[1])
        if remaining <= 1e-15:
            return True
    return False


@_jit
def _rows_times(rows, x, count, scale, offset, d, limit):
    """True if ``d·(rows[i]·x + offset[i]·scale) > limit`` for the first ``count`` rows
    (``d = 0``: ``|rows[i]·x + scale| < limit`` instead)."""
    size = x.size
    for i in range(count):
        total = 0.0
        for j in range(size):
            total += rows[i, j] * x[j]
        if d == 0:
            if abs(total + scale) >= limit:
                return False
        elif d * (total + offset[i] * scale) <= limit:
            return False
    return True


@_jit
def _affine(matrix, x, vector, scale, y):
    """``x ← matrix·x + vector·scale`` (``y`` scratch)."""
    size = x.size
    for i in range(size):
        total = 0.0
        for j in range(size):
            total += matrix[i, j] * x[j]
        y[i] = total + vector[i] * scale
    for i in range(size):
        x[i] = y[i]


@_jit
def _advance(pt, x, regime, current, t0, events, counts, work):
    """``Plant.advance`` over one sample interval (``pt.steps`` steps of ``pt.h``)."""
    current = min(max(current, -pt.limit), pt.limit)
    if pt.composed:
        if regime[0] == 1:
            d = regime[1]
            u = (pt.k * current - d * pt.cf) / pt.j
            if _rows_times(pt.rows_v, x, pt.steps, u, pt.rv, d, pt.margin_v):
                _affine(pt.p_slip, x, pt.q_slip, u, work.y)
                return True
        elif _rows_times(pt.rows_tau, x, pt.steps + 1, pt.k * current, pt.rv, 0,
                         pt.cs - pt.margin_tau):
            _affine(pt.p_stick, x, pt.q_slip, 0.0, work.y)
            return True
    return _stepwise(pt, x, regime, current, t0, events, counts, work)


@_jit
def _stepwise(pt, x, regime, current, t0, events, counts, work):
    """The reference's ``pt.steps`` steps one by one, friction events located.

    A step whose regime holds throughout is taken here with the step's affine map (the
    first branch of ``Plant._step``); only a step with an event calls :func:`_substep`.
    """
    t = t0
    size = x.size
    x1 = work.x1
    t_slip, s_slip, t_stick, drive = pt.t_slip, pt.s_slip, pt.t_stick, pt.drive
    torque = pt.k * current
    for _ in range(pt.steps):
        quiet = False
        if regime[0] == 1:
            u = (torque - regime[1] * pt.cf) / pt.j
            for i in range(size):
                total = 0.0
                for j in range(size):
                    total += t_slip[i, j] * x[j]
                x1[i] = total + s_slip[i] * u
            quiet = x1[1] * regime[1] > 0.0
        elif abs(torque + _dot(drive, x)) <= pt.cs:
            for i in range(size):
                total = 0.0
                for j in range(size):
                    total += t_stick[i, j] * x[j]
                x1[i] = total
            quiet = abs(torque + _dot(drive, x1)) <= pt.cs
        if quiet:
            for i in range(size):
                x[i] = x1[i]
        elif not _substep(pt, x, regime, current, pt.h, t, events, counts, work):
            return False
        t += pt.h
    return True


Work = namedtuple("Work", ["rows", "x1", "poly", "y"])


@_jit
def _work(size):
    """Scratch arrays of the plant kernels (allocated once per run)."""
    return Work(np.empty((5, size)), np.empty(size), np.empty(5), np.empty(size))


def _taylor_maps(f: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """``T`` and ``S`` with one reference step ``x ← T x + S g`` (order-4 Taylor)."""
    size = f.shape[0]
    t = np.eye(size)
    s = np.zeros((size, size))
    power = np.eye(size)  # F^{k-1}
    factorial = 1.0
    for k in range(1, 5):
        factorial *= k
        s += h**k / factorial * power
        power = power @ f
        t += h**k / factorial * power
    return t, s


def plant_tables(plant: Plant, period: float) -> PlantTables:
    """The kernels' description of ``plant`` for sample intervals of ``period``."""
    steps = max(1, math.ceil(period / plant.max_step - 1e-9))
    h = period / steps
    size = 2 * plant.n + 2
    f_stick, f_slip = (np.ascontiguousarray(m) for m in plant._f)
    composed = steps * size <= _MAX_COMPOSED
    t_slip, s_slip = _taylor_maps(f_slip, h)
    t_stick, _ = _taylor_maps(f_stick, h)
    s = s_slip[:, 1]
    if composed:
        rows_v = np.empty((steps, size))
        rv = np.empty(steps)
        rows_tau = np.empty((steps + 1, size))
        p, q = np.eye(size), np.zeros(size)
        p_st = np.eye(size)
        rows_tau[0] = plant._drive
        for i in range(steps):
            p, q = t_slip @ p, t_slip @ q + s
            rows_v[i], rv[i] = p[1], q[1]
            p_st = t_stick @ p_st
            rows_tau[i + 1] = plant._drive @ p_st
    else:
        p = q = rows_v = rv = rows_tau = p_st = np.zeros((1, 1))
        q, rv = np.zeros(1), np.zeros(1)
    scale = max(1.0, float(np.max(np.abs(f_slip))))
    return PlantTables(
        f_stick=f_stick, f_slip=f_slip, drive=np.ascontiguousarray(plant._drive),
        k=float(plant._k), j=float(plant._j), cf=float(plant._cf), cs=float(plant._cs),
        limit=float(plant._limit), steps=int(steps), h=float(h), composed=bool(composed),
        p_slip=np.ascontiguousarray(p), q_slip=np.ascontiguousarray(q),
        rows_v=np.ascontiguousarray(rows_v), rv=np.ascontiguousarray(rv),
        p_stick=np.ascontiguousarray(p_st), rows_tau=np.ascontiguousarray(rows_tau),
        margin_v=1e-9 * scale * 1e-3, margin_tau=1e-9 * max(float(plant._cs), 1e-12),
        t_slip=np.ascontiguousarray(t_slip), s_slip=np.ascontiguousarray(s),
        t_stick=np.ascontiguousarray(t_stick))


# ---------------------------------------------------------------------------------------
# sensors, motor loop, estimator, supervisor (transcriptions of their Python classes)
# ---------------------------------------------------------------------------------------
@_jit
def _quantise(value, resolution):
    return value if resolution == 0.0 else resolution * np.rint(value / resolution)


@_jit
def _measure(sp, x, n, noise, k, masses):
    """``Sensors.measure`` with the draws of sample ``k`` (motor first, then masses)."""
    column = 0
    motor = x[0]
    if sp.motor_noise != 0.0:
        motor = motor + sp.motor_noise * noise[k, 0]
        column = 1
    for i in range(n):
        value = x[2 + i]
        if sp.mass_noise != 0.0:
            value = value + sp.mass_noise * noise[k, column + i]
        masses[i] = _quantise(value, sp.mass_resolution)
    return _quantise(motor, sp.motor_resolution)


@_jit
def _motor_loop(mp, state, motor_reference, motor_angle, masses):
    """``MotorLoop.step``; ``state = (previous θm, has previous, previous w)``."""
    previous = motor_angle if state[1] == 0.0 else state[0]
    w = motor_reference - (mp.b0 * motor_angle + mp.b1 * previous)
    demand = mp.a0 * w + mp.a1 * state[2]
    state[2] = w
    state[0] = motor_angle
    state[1] = 1.0
    velocity = motor_angle - previous
    if velocity != 0.0:
        sign = 1.0 if velocity > 0 else -1.0
    elif mp.use_demand and demand != 0.0:
        sign = 1.0 if demand > 0 else -1.0
    else:
        sign = 0.0
    coupling = _dot(mp.h, masses) + mp.h_motor * motor_angle
    current = demand + (coupling + sign * mp.cf) / mp.k
    return min(max(current, -mp.limit), mp.limit)


@_jit
def _ring_push(buffer, counts, n_index, head_index, value):
    size = buffer.shape[0]
    buffer[counts[head_index]] = value
    counts[head_index] = (counts[head_index] + 1) % size
    if counts[n_index] < size:
        counts[n_index] += 1


@_jit
def _ring_get(buffer, counts, n_index, head_index, i):
    """Element ``i`` (0 = oldest) of a ring buffer."""
    size = buffer.shape[0]
    start = (counts[head_index] - counts[n_index]) % size
    return buffer[(start + i) % size]


@_jit
def _estimator_done(es):
    return es.flags[_E_HAS_ESTIMATE] or es.flags[_E_REJECTED] != _REJECT_NONE


@_jit
def _solve(ep, es):
    """``PayloadEstimator._solve``: the mass from the normal equations, or NaN."""
    u = ep.unknowns
    for i in range(u):
        if not math.isfinite(es.rhs[i]):
            return math.nan, False
        for j in range(u):
            if not math.isfinite(es.normal[i, j]):
                return math.nan, False
    scale = np.empty(u)
    for i in range(u):
        scale[i] = math.sqrt(es.normal[i, i])
        if scale[i] == 0.0:
            return math.nan, False
    scaled = np.empty((u, u))
    rhs = np.empty(u)
    for i in range(u):
        rhs[i] = es.rhs[i] / scale[i]
        for j in range(u):
            scaled[i, j] = es.normal[i, j] / (scale[i] * scale[j])
    if _condition(scaled, u) > 1e12:
        return math.nan, False
    return _solve_small(scaled, rhs, u) / scale[0], True


@_jit
def _condition(a, u):
    """2-norm condition number of the symmetric positive semi-definite ``a`` (u ≤ 3):
    the ratio of its extreme eigenvalues, in closed form (``numpy.linalg.cond`` takes
    an SVD: the same number to rounding, 20× the time). ``inf`` if singular."""
    if u == 1:
        return 1.0 if a[0, 0] > 0 else np.inf
    if u == 2:
        mean = 0.5 * (a[0, 0] + a[1, 1])
        radius = math.hypot(0.5 * (a[0, 0] - a[1, 1]), a[0, 1])
        low, high = mean - radius, mean + radius
    else:  # symmetric 3×3: the trigonometric solution of the characteristic cubic
        off = a[0, 1] ** 2 + a[0, 2] ** 2 + a[1, 2] ** 2
        q = (a[0, 0] + a[1, 1] + a[2, 2]) / 3.0
        p = math.sqrt(((a[0, 0] - q) ** 2 + (a[1, 1] - q) ** 2 + (a[2, 2] - q) ** 2 + 2.0 * off) / 6.0)
        if p == 0.0:
            return 1.0 if q > 0 else np.inf
        b00, b11, b22 = (a[0, 0] - q) / p, (a[1, 1] - q) / p, (a[2, 2] - q) / p
        b01, b02, b12 = a[0, 1] / p, a[0, 2] / p, a[1, 2] / p
        det = (b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02)
               + b02 * (b01 * b12 - b11 * b02))
        phi = math.acos(min(1.0, max(-1.0, 0.5 * det))) / 3.0
        high = q + 2.0 * p * math.cos(phi)
        low = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    if not low > 0.0:
        return np.inf
    return high / low


@_jit
def _solve_small(a, b, u):
    """First unknown of ``a x = b`` (u ≤ 3) by Gaussian elimination with partial
    pivoting, as LAPACK's ``gesv`` behind ``numpy.linalg.solve``."""
    m = a.copy()
    r = b.copy()
    for col in range(u):
        pivot = col
        for row in range(col + 1, u):
            if abs(m[row, col]) > abs(m[pivot, col]):
                pivot = row
        if pivot != col:
            for j in range(u):
                m[col, j], m[pivot, j] = m[pivot, j], m[col, j]
            r[col], r[pivot] = r[pivot], r[col]
        for row in range(col + 1, u):
            factor = m[row, col] / m[col, col]
            for j in range(col, u):
                m[row, j] -= factor * m[col, j]
            r[row] -= factor * r[col]
    x = np.empty(u)
    for row in range(u - 1, -1, -1):
        total = r[row]
        for j in range(row + 1, u):
            total -= m[row, j] * x[j]
        x[row] = total / m[row, row]
    return x[0]


@_jit
def _accumulate(ep, es, force, tip, elapsed):
    """``PayloadEstimator._accumulate``; False while the derivative window fills."""
    s = es.scalars
    previous_i1 = s[_E_I1]
    s[_E_I1] += 0.5 * ep.period * (force + s[_E_PREV_F])
    s[_E_PREV_F] = force
    regressors = np.empty(ep.unknowns)
    if ep.method == _DOUBLE_INTEGRATION:
        s[_E_I2] += 0.5 * ep.period * (s[_E_I1] + previous_i1)
        regressors[0], regressors[1], regressors[2] = tip, 1.0, elapsed
        target = s[_E_I2]
    else:
        c = es.counts
        _ring_push(es.tips, c, _E_TIPS_N, _E_TIPS_HEAD, tip)
        # terms share the tips' head and count (same maxlen, pushed together)
        es.terms[(c[_E_TIPS_HEAD] - 1) % ep.window] = s[_E_I1] if ep.method == _INTERMEDIATE else force
        if c[_E_TIPS_N] < ep.window:
            return
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        for i in range(ep.window):
            value = _ring_get(es.tips, c, _E_TIPS_N, _E_TIPS_HEAD, i)
            c0 += ep.fit[0, i] * value
            c1 += ep.fit[1, i] * value
            c2 += ep.fit[2, i] * value
        target = _ring_get(es.terms, c, _E_TIPS_N, _E_TIPS_HEAD, (ep.window - 1) // 2)
        if ep.method == _INTERMEDIATE:
            regressors[0], regressors[1] = c1, 1.0
        else:
            regressors[0] = 2.0 * c2
    for i in range(ep.unknowns):
        for j in range(ep.unknowns):
            es.normal[i, j] += regressors[i] * regressors[j]
        es.rhs[i] += regressors[i] * target


@_jit
def _consistent(ep, es):
    c = es.counts
    if c[_E_HIST_N] < ep.consistency_samples or not es.flags[_E_HAS_RUNNING]:
        return False
    running = es.scalars[_E_RUNNING]
    if running <= 0:
        return False
    worst = 0.0
    for i in range(ep.consistency_samples):
        value = es.history[i]
        if not math.isfinite(value):
            return False
        worst = max(worst, abs(value / running - 1.0))
    return worst <= ep.tolerance


@_jit
def _release(ep, es, t):
    value = es.scalars[_E_RUNNING]
    if not es.flags[_E_HAS_RUNNING] or not math.isfinite(value):
        es.flags[_E_REJECTED] = _REJECT_NO_MOTION
    elif not (ep.low <= value <= ep.high):
        es.flags[_E_REJECTED] = _REJECT_RANGE
    else:
        es.scalars[_E_ESTIMATE] = value
        es.flags[_E_HAS_ESTIMATE] = 1
    es.scalars[_E_RELEASED_AT] = t


@_jit
def _estimator_update(ep, es, t, motor_angle, masses):
    """``PayloadEstimator.update``."""
    if _estimator_done(es):
        return
    n = masses.size
    if not math.isfinite(motor_angle):
        return
    for i in range(n):
        if not math.isfinite(masses[i]):
            return
    f = es.filtered
    if ep.method != _DOUBLE_INTEGRATION:
        if not es.flags[_E_HAS_FILTERED]:
            f[0] = motor_angle
            for i in range(n):
                f[1 + i] = masses[i]
            es.flags[_E_HAS_FILTERED] = 1
        else:
            f[0] = ep.alpha * f[0] + (1 - ep.alpha) * motor_angle
            for i in range(n):
                f[1 + i] = ep.alpha * f[1 + i] + (1 - ep.alpha) * masses[i]
    else:
        f[0] = motor_angle
        for i in range(n):
            f[1 + i] = masses[i]
    force = _dot(ep.row_a, f[1:]) + ep.row_b * f[0]
    tip = f[n]
    s = es.scalars
    if t < ep.start - 1e-12:
        _ring_push(es.rest, es.counts, _E_REST_N, _E_REST_HEAD, force)
        return
    if not es.flags[_E_STARTED]:
        es.flags[_E_STARTED] = 1
        if ep.subtract_rest_force:
            count = es.counts[_E_REST_N]
            if count > 0:
                total = 0.0
                for i in range(count):
                    total += _ring_get(es.rest, es.counts, _E_REST_N, _E_REST_HEAD, i)
                s[_E_OFFSET] = total / count
            else:
                s[_E_OFFSET] = force
        s[_E_PREV_F] = force - s[_E_OFFSET]
    _accumulate(ep, es, force - s[_E_OFFSET], tip, t - ep.start)
    running, ok = _solve(ep, es)
    s[_E_RUNNING] = running
    es.flags[_E_HAS_RUNNING] = 1 if ok else 0
    history = es.history
    c = es.counts
    # keep the history in order (oldest first) by shifting: it is short
    if c[_E_HIST_N] < ep.consistency_samples:
        history[c[_E_HIST_N]] = running if ok else math.nan
        c[_E_HIST_N] += 1
    else:
        for i in range(ep.consistency_samples - 1):
            history[i] = history[i + 1]
        history[ep.consistency_samples - 1] = running if ok else math.nan
    elapsed = t - ep.start
    if ep.time_release:
        if elapsed >= ep.release_after - 1e-12:
            _release(ep, es, t)
    elif elapsed >= ep.release_after - 1e-12 and _consistent(ep, es):
        _release(ep, es, t)
    elif elapsed >= ep.max_time - 1e-12:
        es.flags[_E_REJECTED] = _REJECT_INCONSISTENT
        s[_E_RELEASED_AT] = t


@_jit
def _supervisor_switch(state, transitions, t, phase, reason):
    """``FourPhaseSupervisor._switch``; ``state = (phase, phase start, rest since)``."""
    count = int(transitions[0, 0])
    if count + 1 < transitions.shape[0]:
        row = transitions[count + 1]
        row[0], row[1], row[2], row[3] = t, state[0], phase, reason
    transitions[0, 0] = count + 1
    state[0], state[1], state[2] = phase, t, math.nan


@_jit
def _supervisor_update(sp, state, transitions, t, estimator_done, at_rest):
    """``FourPhaseSupervisor.update``; returns the phase in force from ``t``."""
    if state[0] == _REST and t >= sp.start - 1e-12:
        _supervisor_switch(state, transitions, t, _IDENTIFY if sp.adaptive else _MOVE, 0)
    if state[0] == _IDENTIFY and estimator_done:
        _supervisor_switch(state, transitions, t, _RETURN, 1)
    if state[0] == _RETURN:
        if at_rest:
            if math.isnan(state[2]):
                state[2] = t
        else:
            state[2] = math.nan
        if not math.isnan(state[2]) and t - state[2] >= sp.rest_time - 1e-12:
            _supervisor_switch(state, transitions, t, _MOVE, 2)
        elif t - state[1] >= sp.return_timeout - 1e-12:
            _supervisor_switch(state, transitions, t, _MOVE, 3)
    if state[0] == _MOVE and t - state[1] >= sp.motion_time + sp.move_tail - 1e-12:
        _supervisor_switch(state, transitions, t, _HOLD, 4)
    return int(state[0])


# ---------------------------------------------------------------------------------------
# the loops: simulate() with each controller's step() inlined
# ---------------------------------------------------------------------------------------
Outputs = namedtuple("Outputs", [
    "motor", "velocity", "masses", "measured_motor", "measured_masses", "applied", "command",
    "stuck", "signals", "events", "event_count"])


@_jit
def _record_plant(out, k, x, regime, n):
    out.motor[k] = x[0]
    out.velocity[k] = x[1]
    for i in range(n):
        out.masses[k, i] = x[2 + i]
    out.stuck[k] = regime[0] == 0


@_jit
def _sample(out, k, x, regime, sens, noise, masses, guard_previous, guard_limit):
    """Steps 1 of ``simulate`` at sample ``k``: record the plant, measure (into
    ``masses``), apply the guard's test. Returns ``(measured θm, plausible)``."""
    n = masses.size
    _record_plant(out, k, x, regime, n)
    motor = _measure(sens, x, n, noise, k, masses)
    out.measured_motor[k] = motor
    out.measured_masses[k, :] = masses
    return motor, _plausible(motor, masses, guard_previous, k == 0, guard_limit)


@_jit
def _apply(pt, out, k, steps, x, regime, held, current, t, work):
    """Steps 2–3 of ``simulate``: record the command, apply the held current over the
    interval (saturated). False if the interval left the exact domain."""
    out.command[k] = current
    out.applied[k] = min(max(held, -pt.limit), pt.limit)
    if k < steps:
        if not _advance(pt, x, regime, held, t, out.events, out.event_count, work):
            return False
        if out.event_count[0] > out.events.shape[0]:
            return False
    return True


@_jit
def _plausible(motor_angle, masses, previous, first, limit):
    """The guard's test (:mod:`flexarm.control.guard`) on a sample following good ones:
    every channel finite and, after the first sample, within ``limit`` of its previous
    value. Updates ``previous``. A sample that fails would make the Python controller
    hold values: the kernels leave it to the reference path."""
    if first:
        if not math.isfinite(motor_angle):
            return False
        for i in range(masses.size):
            if not math.isfinite(masses[i]):
                return False
    else:
        if not abs(motor_angle - previous[0]) <= limit:
            return False
        for i in range(masses.size):
            if not abs(masses[i] - previous[1 + i]) <= limit:
                return False
    previous[0] = motor_angle
    for i in range(masses.size):
        previous[1 + i] = masses[i]
    return True


@_jit
def _finite_inputs(motor_reference, motor_angle, masses):
    if not (math.isfinite(motor_reference) and math.isfinite(motor_angle)):
        return False
    for i in range(masses.size):
        if not math.isfinite(masses[i]):
            return False
    return True


@_jit
def _run_minimum_phase(pt, sens, mp, ep, es, adaptive, gc_b, gc_a, gc_z, row_a, row_b,
                       reference, acceleration, times, noise, loop_state, scalars, x, regime,
                       guard_limit, guard_previous, out):
    """``simulate`` with ``MinimumPhaseController.step``; ``scalars = (gain, held)``."""
    n = out.masses.shape[1]
    steps = times.size - 1
    masses = np.empty(n)
    work = _work(x.size)
    order = gc_z.size
    for k in range(steps + 1):
        motor, plausible = _sample(out, k, x, regime, sens, noise, masses, guard_previous,
                                   guard_limit)
        if not plausible:
            return _UNSUPPORTED, k
        t = times[k]
        if adaptive:
            _estimator_update(ep, es, t, motor, masses)
            if es.flags[_E_HAS_ESTIMATE]:
                scalars[0] = es.scalars[_E_ESTIMATE]
        error = reference[k] - masses[n - 1]
        y = gc_b[0] * error + (gc_z[0] if order else 0.0)       # DiscreteFilter.step
        for i in range(order - 1):
            gc_z[i] = gc_z[i + 1] + gc_b[i + 1] * error - gc_a[i + 1] * y
        if order:
            gc_z[order - 1] = gc_b[order] * error - gc_a[order] * y
        eta = scalars[0] * (acceleration[k] + y)
        motor_reference = (eta - _dot(row_a, masses)) / row_b   # (7)
        if not _finite_inputs(motor_reference, motor, masses):
            return _UNSUPPORTED, k
        current = _motor_loop(mp, loop_state, motor_reference, motor, masses)
        row = out.signals[k]
        row[0], row[1], row[2], row[3] = reference[k], motor_reference, eta, scalars[0]
        row[4] = es.scalars[_E_RUNNING] if (adaptive and es.flags[_E_HAS_RUNNING]) else math.nan
        if not _apply(pt, out, k, steps, x, regime, scalars[1], current, t, work):
            return _UNSUPPORTED, k
        scalars[1] = current
    return _DONE, steps


# GeneralParams / GeneralState: the outer loop of Figs. 5 and 8
GeneralParams = namedtuple("GeneralParams", [
    "adaptive", "tip", "free", "coefficient", "command_free", "command_coefficient",
    "last_index", "period", "outer_ratio", "outer_period", "initial", "target"])
# GeneralState.scalars
(_G_TIP_MASS, _G_COUNT, _G_HAS_PREVIOUS, _G_MOTOR_REFERENCE, _G_FEEDFORWARD,
 _G_TIP_REFERENCE, _G_HELD, _G_K0, _G_SKIP_ESTIMATOR) = range(9)
GeneralState = namedtuple("GeneralState", [
    "scalars", "gains", "pending_gains", "previous", "velocity", "phase", "transitions"])


@_jit
def _outer(gp, sup, es, gs, t, masses):
    """``GeneralController._outer``."""
    s = gs.scalars
    n = masses.size
    if s[_G_HAS_PREVIOUS]:
        for i in range(n):
            gs.velocity[i] = (masses[i] - gs.previous[i]) / gp.outer_period   # (17)
    gs.previous[:] = masses
    s[_G_HAS_PREVIOUS] = 1.0
    deviation = 0.0
    for i in range(n):
        deviation = max(deviation, abs(masses[i] - gp.initial))
    before = int(gs.phase[0])
    done = gp.adaptive and _estimator_done(es)
    phase = _supervisor_update(sup, gs.phase, gs.transitions, t, done,
                               deviation <= sup.rest_tolerance)
    if phase != before and phase == _RETURN and es.flags[_E_HAS_ESTIMATE]:
        gs.gains[:] = gs.pending_gains                                       # _retune
        s[_G_TIP_MASS] = es.scalars[_E_ESTIMATE]
    if phase != _IDENTIFY and phase != _MOVE:
        rest = gp.target if phase == _HOLD else gp.initial
        s[_G_TIP_REFERENCE] = rest
        total = 0.0
        for i in range(n):
            total += gs.gains[i] * (rest - masses[i])
        for i in range(n):
            total += gs.gains[n + i] * (-gs.velocity[i])
        s[_G_FEEDFORWARD] = rest
        s[_G_MOTOR_REFERENCE] = rest + total


@_jit
def _run_general(pt, sens, mp, ep, es, sup, gp, gs, times, noise, loop_state, x, regime,
                 guard_limit, guard_previous, out):
    """``simulate`` with ``GeneralController.step``, from sample ``gs.scalars[_G_K0]``.

    Returns ``(_PAUSE_RETUNE, k)`` when the estimate is released at sample ``k`` (the
    caller stores the retuned gains in ``gs.pending_gains`` and calls again: sample ``k``
    is then redone without its estimator update).
    """
    n = out.masses.shape[1]
    steps = times.size - 1
    masses = np.empty(n)
    work = _work(x.size)
    s = gs.scalars
    k0 = int(s[_G_K0])
    for k in range(k0, steps + 1):
        motor, plausible = _sample(out, k, x, regime, sens, noise, masses, guard_previous,
                                   guard_limit)
        if not plausible:
            return _UNSUPPORTED, k
        t = times[k]
        if gp.adaptive and gs.phase[0] <= _IDENTIFY:
            if k == k0 and s[_G_SKIP_ESTIMATOR]:
                s[_G_SKIP_ESTIMATOR] = 0.0
            else:
                _estimator_update(ep, es, t, motor, masses)
                if es.flags[_E_HAS_ESTIMATE] and es.scalars[_E_RELEASED_AT] == t:
                    s[_G_K0] = k
                    s[_G_SKIP_ESTIMATOR] = 1.0
                    return _PAUSE_RETUNE, k
        if int(s[_G_COUNT]) % gp.outer_ratio == 0:
            _outer(gp, sup, es, gs, t, masses)
        phase = int(gs.phase[0])
        if phase == _IDENTIFY or phase == _MOVE:      # open loop at the inner rate
            index = min(int(np.rint((t - gs.phase[1]) / gp.period)), gp.last_index)
            m = s[_G_TIP_MASS]
            s[_G_TIP_REFERENCE] = gp.tip[index]
            s[_G_FEEDFORWARD] = gp.free[index] + m * gp.coefficient[index]
            s[_G_MOTOR_REFERENCE] = gp.command_free[index] + m * gp.command_coefficient[index]
        s[_G_COUNT] += 1.0
        if not _finite_inputs(s[_G_MOTOR_REFERENCE], motor, masses):
            return _UNSUPPORTED, k
        current = _motor_loop(mp, loop_state, s[_G_MOTOR_REFERENCE], motor, masses)
        row = out.signals[k]
        row[0], row[1], row[2] = s[_G_TIP_REFERENCE], s[_G_MOTOR_REFERENCE], s[_G_FEEDFORWARD]
        row[3], row[4] = gs.phase[0], s[_G_TIP_MASS]
        row[5] = es.scalars[_E_RUNNING] if (gp.adaptive and es.flags[_E_HAS_RUNNING]) else math.nan
        if not _apply(pt, out, k, steps, x, regime, s[_G_HELD], current, t, work):
            return _UNSUPPORTED, k
        s[_G_HELD] = current
    return _DONE, steps


# ---------------------------------------------------------------------------------------
# Python side: read the controller's design, run the kernel, build the result
# ---------------------------------------------------------------------------------------
def _motor_loop_params(loop) -> MotorLoopParams:
    from ..control.motor_loop import MotorLoop

    if type(loop) is not MotorLoop:
        raise CompiledPathUnsupported(f"motor loop: expected a MotorLoop, got {describe(loop)}")
    d = loop.design
    return MotorLoopParams(a0=float(d.a0), a1=float(d.a1), b0=float(d.b0), b1=float(d.b1),
                           k=float(loop._k), cf=float(loop._cf),
                           h=np.ascontiguousarray(loop._h, dtype=float),
                           h_motor=float(loop._h_motor), limit=float(loop._limit),
                           use_demand=bool(loop._use_demand))


def _estimator(estimator, n: int) -> tuple[EstimatorParams, EstimatorState]:
    from ..adapt.payload_estimator import PayloadEstimator

    if estimator is None:  # a placeholder the kernels never update
        params = EstimatorParams(
            method=_DOUBLE_INTEGRATION, period=1.0, start=0.0, release_after=1.0, low=0.0,
            high=1.0, window=5, subtract_rest_force=False, time_release=True,
            consistency_samples=2, tolerance=1.0, max_time=1.0, row_a=np.zeros(n),
            row_b=0.0, alpha=0.0, rest_size=1, fit=np.zeros((3, 5)), unknowns=3)
    else:
        if type(estimator) is not PayloadEstimator:
            raise CompiledPathUnsupported(f"estimator: expected a PayloadEstimator, got {describe(estimator)}")
        e = estimator
        params = EstimatorParams(
            method=_METHOD_CODES[e.method], period=float(e.period), start=float(e.start),
            release_after=float(e.release_after), low=float(e.mass_range[0]),
            high=float(e.mass_range[1]), window=int(e.window),
            subtract_rest_force=bool(e.subtract_rest_force), time_release=e.release == "time",
            consistency_samples=int(e.consistency_samples),
            tolerance=float(e.consistency_tolerance), max_time=float(e.max_time),
            row_a=np.ascontiguousarray(e._row_a, dtype=float), row_b=float(e._row_b),
            alpha=float(e._alpha), rest_size=max(int(e._rest_samples), 1),
            fit=np.ascontiguousarray(e._fit, dtype=float), unknowns=int(e._unknowns))
    u = params.unknowns
    scalars = np.zeros(7)
    scalars[_E_RUNNING] = math.nan
    state = EstimatorState(
        scalars=scalars, flags=np.zeros(5, dtype=np.int64), filtered=np.zeros(n + 1),
        rest=np.zeros(params.rest_size), tips=np.zeros(params.window),
        terms=np.zeros(params.window), normal=np.zeros((u, u)), rhs=np.zeros(u),
        history=np.zeros(params.consistency_samples), counts=np.zeros(6, dtype=np.int64))
    return params, state


def _estimate(state: EstimatorState) -> float | None:
    return float(state.scalars[_E_ESTIMATE]) if state.flags[_E_HAS_ESTIMATE] else None


def _noise(rng: np.random.Generator, sensors: Sensors, steps: int, n: int) -> np.ndarray:
    """The sensor draws of every sample, in ``Sensors.measure``'s order."""
    columns = (1 if sensors.motor_noise else 0) + (n if sensors.mass_noise else 0)
    if columns == 0:
        return np.zeros((steps + 1, 1))
    return rng.standard_normal((steps + 1, columns))


def supports(controller) -> bool:
    """True if :func:`simulate_compiled` runs ``controller`` in the compiled kernels."""
    from ..control.general import GeneralController
    from ..control.minimum_phase import MinimumPhaseController

    if type(controller) is MinimumPhaseController:
        expected = _MINIMUM_PHASE_SIGNALS
    elif type(controller) is GeneralController:
        expected = _GENERAL_SIGNALS
    else:
        return False
    return tuple(controller.signals()) == expected


def _run(arm: Arm, controller, *, duration, seed, sensors, max_step, initial_motor_angle):
    from ..control.general import GeneralController
    from ..control.minimum_phase import MinimumPhaseController
    from .simulate import SimulationResult, run_length

    if not supports(controller):
        raise CompiledPathUnsupported(
            f"controller: expected a MinimumPhaseController or GeneralController with the "
            f"standard signals, got {describe(controller)}")
    period, duration = run_length(controller, duration)
    sensors = Sensors() if sensors is None else sensors
    rng = np.random.default_rng(seed)
    plant = Plant(arm, max_step=max_step)
    state = plant.initial_state(initial_motor_angle)
    steps = int(round(duration / period))
    n = arm.n
    if controller.motor_loop._h.size != n:
        raise CompiledPathUnsupported(f"arm: {n} masses, the controller expects {controller.motor_loop._h.size}")
    times = np.arange(steps + 1) * period
    noise = _noise(rng, sensors, steps, n)
    pt = plant_tables(plant, period)
    sens = SensorParams(motor_resolution=float(sensors.motor_resolution),
                        mass_resolution=float(sensors.mass_resolution),
                        motor_noise=float(sensors.motor_noise), mass_noise=float(sensors.mass_noise))
    mp = _motor_loop_params(controller.motor_loop)
    estimator = controller.estimator
    ep, es = _estimator(estimator, n)
    names = _GENERAL_SIGNALS if type(controller) is GeneralController else _MINIMUM_PHASE_SIGNALS
    out = Outputs(
        motor=np.empty(steps + 1), velocity=np.empty(steps + 1), masses=np.empty((steps + 1, n)),
        measured_motor=np.empty(steps + 1), measured_masses=np.empty((steps + 1, n)),
        applied=np.empty(steps + 1), command=np.empty(steps + 1),
        stuck=np.empty(steps + 1, dtype=np.bool_), signals=np.empty((steps + 1, len(names))),
        events=np.empty((16 * steps + 64, 2)), event_count=np.zeros(1, dtype=np.int64))
    x = state.x.copy()
    regime = np.array([state.mode, state.direction], dtype=np.int64)
    loop_state = np.zeros(3)
    guard_limit = float(controller.guard._limit)
    guard_previous = np.zeros(n + 1)
    if type(controller) is MinimumPhaseController:
        gc = controller._gc
        status, _ = _run_minimum_phase(
            pt, sens, mp, ep, es, estimator is not None,
            np.ascontiguousarray(gc.b), np.ascontiguousarray(gc.a), np.zeros(gc.b.size - 1),
            np.ascontiguousarray(controller._row_a, dtype=float), float(controller._row_b),
            np.asarray(controller.profile.evaluate(times, 0), dtype=float),
            np.asarray(controller.profile.evaluate(times, 2), dtype=float),
            times, noise, loop_state, np.array([float(controller._nominal_mass), 0.0]), x,
            regime, guard_limit, guard_previous, out)
    else:
        c = controller
        s = c.settings
        sup = SupervisorParams(start=float(c.start), motion_time=float(c.profile.duration),
                               adaptive=bool(c.adaptive), rest_tolerance=float(s.rest_position_tolerance),
                               rest_time=float(s.rest_time), return_timeout=float(s.return_timeout),
                               move_tail=float(s.move_tail))
        ff = c.feedforward
        gp = GeneralParams(
            adaptive=bool(c.adaptive), tip=np.ascontiguousarray(ff.tip_reference),
            free=np.ascontiguousarray(ff.payload_free),
            coefficient=np.ascontiguousarray(ff.payload_coefficient),
            command_free=np.ascontiguousarray(c._command_free, dtype=float),
            command_coefficient=np.ascontiguousarray(c._command_coefficient, dtype=float),
            last_index=int(c._last_index), period=float(c.period), outer_ratio=int(c.outer_ratio),
            outer_period=float(c.outer_period), initial=float(c.initial), target=float(c.target))
        scalars = np.zeros(9)
        scalars[_G_TIP_MASS] = c.arm.tip_mass
        for index in (_G_MOTOR_REFERENCE, _G_FEEDFORWARD, _G_TIP_REFERENCE):
            scalars[index] = c.initial
        gs = GeneralState(scalars=scalars, gains=np.array(c.feedback.gains, dtype=float),
                          pending_gains=np.array(c.feedback.gains, dtype=float),
                          previous=np.zeros(n), velocity=np.zeros(n),
                          phase=np.array([float(_REST), -math.inf, math.nan]),
                          transitions=np.zeros((16, 4)))
        while True:
            status, k = _run_general(pt, sens, mp, ep, es, sup, gp, gs, times, noise,
                                     loop_state, x, regime, guard_limit, guard_previous, out)
            if status != _PAUSE_RETUNE:
                break
            gs.pending_gains[:] = np.asarray(c.retuned_gains_for(_estimate(es)), dtype=float)
    if status != _DONE:
        raise CompiledPathUnsupported("the run left the compiled path's exact domain "
                                      "(non-finite value or a friction-event storm)")
    count = int(out.event_count[0])
    events = tuple(zip(out.events[:count, 0].tolist(),
                       [_EVENT_KINDS[kind] for kind in out.events[:count, 1].astype(int).tolist()]))
    controller_events = ()
    if estimator is not None and _estimator_done(es):
        estimate = _estimate(es)
        rejected = None if estimate is not None else estimator.rejection(
            _REJECTION_NAMES[int(es.flags[_E_REJECTED])], float(es.scalars[_E_RUNNING]))
        if type(controller) is MinimumPhaseController:  # recorded when the estimator is done
            when = float(es.scalars[_E_RELEASED_AT])
        else:  # recorded at the switch to RETURN, if the run got there
            switches = [row for row in gs.transitions[1:1 + int(gs.transitions[0, 0])]
                        if row[2] == _RETURN]
            when = float(switches[0][0]) if switches else None
        if when is not None:
            controller_events = ((when, *controller.estimate_event(estimate, rejected)),)
    return SimulationResult(
        arm=arm, period=period, seed=seed, t=times, motor_angle=out.motor,
        motor_velocity=out.velocity, mass_angles=out.masses,
        measured_motor_angle=out.measured_motor, measured_mass_angles=out.measured_masses,
        current=out.applied, current_command=out.command, stuck=out.stuck,
        signals={name: out.signals[:, i].copy() for i, name in enumerate(names)},
        events=events, payload_estimate=_estimate(es) if estimator is not None else None,
        controller_events=controller_events)


def simulate_compiled(arm: Arm, controller, *, duration: float | None = None,
                      seed: int | None = 0, sensors: Sensors | None = None,
                      max_step: float = 2.5e-4, initial_motor_angle: float = 0.0,
                      fallback: bool = True):
    """:func:`flexarm.sim.simulate` on the compiled kernels; same arguments, same result.

    Parameters
    ----------
    arm, controller, duration, seed, sensors, max_step, initial_motor_angle
        As for :func:`flexarm.sim.simulate`. The controller's design is read, its Python
        ``step()`` is not called and its state is left as it was.
    fallback
        If the compiled path cannot reproduce the run exactly
        (:class:`CompiledPathUnsupported`), run the reference path instead (default), or
        raise.

    Returns
    -------
    SimulationResult
        Equal to the reference path's to about 1e-12 rad (tested to 1e-9).
    """
    try:
        return _run(arm, controller, duration=duration, seed=seed, sensors=sensors,
                    max_step=max_step, initial_motor_angle=initial_motor_angle)
    except CompiledPathUnsupported:
        if not fallback:
            raise
    from .simulate import simulate

    return simulate(arm, controller, duration=duration, seed=seed, sensors=sensors,
                    max_step=max_step, initial_motor_angle=initial_motor_angle)
