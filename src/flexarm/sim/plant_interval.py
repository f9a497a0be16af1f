"""The compiled integration of the plant over one sample interval (:func:`advance`).

With the friction regime unchanged over the interval its steps are one affine map,
checked exactly with precomputed rows (:func:`_holding`); otherwise the interval is
integrated step by step (:func:`_stepwise`: Taylor sub-steps of
:mod:`flexarm.sim.taylor_step`, jumps over quiet steps on stiff arms, exact steps
halved where an event lies, :func:`_exact_step`). The tables come from
:func:`flexarm.sim.plant.plant_tables`; the module docstring there explains the scheme.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ..conventions import COUNT_SLACK
from ..jit import inline, jit
from .taylor_step import _dot, _product, _substep

__all__ = ["advance", "advance_by", "work_arrays", "Work"]

#: Rows of an interval's check summed at once (:func:`_holding`).
_CHECK_BLOCK = 64

#: Scratch arrays of the plant kernels (allocated once per run).
Work = namedtuple("Work", ["rows", "x1", "poly", "y", "acc", "z"])


@inline
def _holding(cols, x, count, scale, offset, d, limit, acc):
    """How many of the first ``count`` rows ``r_i`` hold — ``d·(r_i·x + offset[i]·scale) >
    limit`` (``d = 0``: ``|r_i·x + scale| < limit`` instead) — before the first that does
    not. The rows are the columns of ``cols`` (shape ``(size, rows)``): blocks of
    :data:`_CHECK_BLOCK` rows are summed column by column, a loop the compiler
    vectorises, each row's sum still in the order ``j = 0, 1, …`` of a dot product (the
    same bits); a block with a failing row ends the check."""
    size = x.size
    start = 0
    while start < count:
        stop = min(start + _CHECK_BLOCK, count)
        width = stop - start
        for i in range(width):
            acc[i] = 0.0
        for j in range(size):
            xj = x[j]
            column = cols[j, start:stop]
            for i in range(width):
                acc[i] += column[i] * xj
        for i in range(width):
            if d == 0:
                if abs(acc[i] + scale) >= limit:
                    return start + i
            elif d * (acc[i] + offset[start + i] * scale) <= limit:
                return start + i
        start = stop
    return count


@inline
def _affine(columns, x, vector, scale, y):
    """``x ← M·x + vector·scale``, ``M`` stored transposed (:func:`_product`; ``y``
    scratch)."""
    size = x.size
    _product(columns, x, y)
    for i in range(size):
        x[i] = y[i] + vector[i] * scale


@inline
def _jump(pt, x, regime, torque, left, work, bound):
    """Steps (a power of two ≥ 2, at most ``left``, 0 if none) over which the regime holds
    at every step's end — checked with the interval's rows, which hold from any state
    because the plant is time-invariant — applied to ``x`` with their composed map: the
    longest such power (the rows are checked once, up to the longest power that fits).
    Exact tables (``pt.exact``) also need the regime to hold *between* the rows:
    a margin of ``bound·h²/8`` (:func:`_curvature`), the start included."""
    level = pt.pow_slip.shape[0] - 1
    while level >= 1 and (1 << level) > left:
        level -= 1
    if level < 1:
        return 0
    top = 1 << level
    if regime[0] == 1:
        d = regime[1]
        u = (torque - d * pt.cf) / pt.j
        big = abs(u)
        for i in range(x.size):
            big = max(big, abs(x[i]))
        margin = min(pt.margin_v, pt.jump_margin_v * big)
        if pt.exact:
            margin = max(margin, bound * pt.h * pt.h / 8.0)
            if d * x[1] <= margin:
                return 0
        quiet = _holding(pt.cols_v, x, top, u, pt.rv, d, margin, work.acc)
    else:  # the torque at the run's start too: rows 0 … span
        u = 0.0
        margin = pt.margin_tau
        if pt.exact:
            margin = max(margin, bound * pt.h * pt.h / 8.0)
        quiet = _holding(pt.cols_tau, x, top + 1, torque, pt.rv, 0, pt.cs - margin,
                         work.acc) - 1
    while level >= 1 and (1 << level) > quiet:
        level -= 1
    if level < 1:
        return 0
    if regime[0] == 1:
        _affine(pt.pow_slip[level], x, pt.pow_q[level], u, work.y)
    else:
        _affine(pt.pow_stick[level], x, pt.pow_q[level], 0.0, work.y)
    return 1 << level


@inline
def _curvature(pt, x, regime, current, work):
    """Exact tables: a bound on ``|f''|`` from now on while the regime and the current
    stay, ``f`` the checked quantity — the motor velocity (slip) or the drive torque
    (stick).

    ``z = x'`` obeys ``z' = F z`` (the input is constant), so ``f'' = r F e^{F s} z`` with
    ``r`` the quantity's row; in the eigenvectors ``F = V Λ V⁻¹``
    ``|f''(s)| ≤ Σ_j |(r V)_j λ_j| · |(V⁻¹ z)_j|`` for every ``s ≥ 0`` (no mode grows;
    the tables' ``bend_scale`` covers a slightly unstable one over an interval, and
    rounding). The rows ``(r V)_j λ_j (V⁻¹)_j`` are the tables' ``bend_*`` (real and
    imaginary parts, one row per conjugate pair)."""
    z = work.z
    if regime[0] == 1:
        f, g_re, g_im = pt.f_slip, pt.bend_slip_re, pt.bend_slip_im
    else:
        f, g_re, g_im = pt.f_stick, pt.bend_stick_re, pt.bend_stick_im
    for i in range(x.size):
        z[i] = _dot(f[i], x)
    if regime[0] == 1:
        z[1] += (pt.k * current - regime[1] * pt.cf) / pt.j
    total = 0.0
    for j in range(g_re.shape[0]):
        re = _dot(g_re[j], z)
        im = _dot(g_im[j], z)
        total += math.sqrt(re * re + im * im)
    return total * pt.bend_scale


@inline
def _held(pt, x, regime, torque, margin):
    """Whether the regime holds at ``x`` with ``margin``: ``d·ωm > margin`` (slip) or
    ``|τ| < cs − margin`` (stick)."""
    if regime[0] == 1:
        return regime[1] * x[1] > margin
    return abs(torque + _dot(pt.drive, x)) < pt.cs - margin


@jit
def _exact_step(pt, x, regime, current, t, events, counts, work, bound):
    """Exact tables: one step of ``pt.h`` whose end (or start) did not pass the check,
    with its friction events located.

    The step is halved down to sub-steps of ``pt.h/2^L`` (``L = pt.levels``,
    ``ρ·h/2^L ≤ 0.05``): a sub-step of length ``ℓ`` is taken with its exact map when
    the regime holds at both its ends with the margin ``bound·ℓ²/8`` (then it holds
    throughout: a function with ``|f''| ≤ M`` lies above the chord minus ``M ℓ²/8``),
    and halved otherwise; the finest sub-steps are :func:`_substep`'s (the order-4
    polynomial, valid there, and its :func:`first_root`). After each sub-step the next
    one is the longest that starts there on the binary grid. ``bound``
    (:func:`_curvature`) is recomputed after an event. Returns False after more than 8
    transitions in the step."""
    levels = pt.levels
    if levels == 0:
        return _substep(pt, x, regime, current, pt.h, t, events, counts, work, False)
    x1 = work.x1
    torque = pt.k * current
    units = 1 << levels
    fine = pt.h / units
    first = counts[0]
    pos = 0
    level = 1
    while pos < units:
        if level == levels:
            before = counts[0]
            if not _substep(pt, x, regime, current, fine, t + pos * fine, events, counts,
                            work, False):
                return False
            if counts[0] != before:
                bound = _curvature(pt, x, regime, current, work)
            pos += 1
        else:
            length = pt.h / (1 << level)
            margin = bound * length * length / 8.0
            quiet = _held(pt, x, regime, torque, margin)
            if quiet:
                if regime[0] == 1:
                    _product(pt.sub_slip[level - 1], x, x1)
                    u = (torque - regime[1] * pt.cf) / pt.j
                    for i in range(x.size):
                        x1[i] += pt.sub_q[level - 1, i] * u
                else:
                    _product(pt.sub_stick[level - 1], x, x1)
                quiet = _held(pt, x1, regime, torque, margin)
            if not quiet:
                level += 1
                continue
            for i in range(x.size):
                x[i] = x1[i]
            pos += 1 << (levels - level)
        while level > 1 and pos % (1 << (levels - level + 1)) == 0:
            level -= 1
        if counts[0] - first > 8:
            return False
    return True


@jit
def _stepwise(pt, x, regime, current, t0, events, counts, work, bound):
    """The interval's ``pt.steps`` steps: runs of quiet steps (no event at their ends)
    jumped over with composed maps of ``2^b`` steps, a step with an event integrated by
    :func:`_substep` (exact tables: :func:`_exact_step`, ``bound`` the
    :func:`_curvature` at ``x``), the others by the step's affine map."""
    t = t0
    size = x.size
    x1 = work.x1
    torque = pt.k * current
    k = 0
    while k < pt.steps:
        if pt.composed:
            span = _jump(pt, x, regime, torque, pt.steps - k, work, bound)
            if span:
                k += span
                t += span * pt.h
                continue
        k += 1
        quiet = False
        if pt.exact:
            margin = bound * pt.h * pt.h / 8.0
            if _held(pt, x, regime, torque, margin):
                if regime[0] == 1:
                    u = (torque - regime[1] * pt.cf) / pt.j
                    _product(pt.t_slip, x, x1)
                    for i in range(size):
                        x1[i] += pt.s_slip[i] * u
                else:
                    _product(pt.t_stick, x, x1)
                quiet = _held(pt, x1, regime, torque, margin)
        elif regime[0] == 1:
            u = (torque - regime[1] * pt.cf) / pt.j
            _product(pt.t_slip, x, x1)
            for i in range(size):
                x1[i] += pt.s_slip[i] * u
            quiet = x1[1] * regime[1] > 0.0
        elif abs(torque + _dot(pt.drive, x)) <= pt.cs:
            _product(pt.t_stick, x, x1)
            quiet = abs(torque + _dot(pt.drive, x1)) <= pt.cs
        if quiet:
            for i in range(size):
                x[i] = x1[i]
        elif pt.exact:
            if not _exact_step(pt, x, regime, current, t, events, counts, work, bound):
                return False
            bound = _curvature(pt, x, regime, current, work)
        elif not _substep(pt, x, regime, current, pt.h, t, events, counts, work, True):
            return False
        t += pt.h
    return True


@inline
def advance(pt, x, regime, current, t0, events, counts, work):
    """Integrate ``x`` in place over one sample interval of the tables' period with the
    commanded ``current`` (saturated by the amplifier first).

    ``regime = (mode, direction)``; friction events are appended to ``events`` (rows
    ``(time, code)``, codes of :data:`EVENT_KINDS`; ``counts[0]`` their number, which may
    exceed the buffer). Returns False after more than 8 transitions in one step."""
    current = min(max(current, -pt.limit), pt.limit)
    bound = _curvature(pt, x, regime, current, work) if pt.exact else 0.0
    if pt.composed:
        if regime[0] == 1:
            d = regime[1]
            u = (pt.k * current - d * pt.cf) / pt.j
            margin = pt.margin_v
            if pt.exact:
                margin = max(margin, bound * pt.h * pt.h / 8.0)
            if ((not pt.exact or d * x[1] > margin)
                    and _holding(pt.cols_v, x, pt.steps, u, pt.rv, d, margin,
                                 work.acc) == pt.steps):
                _affine(pt.p_slip, x, pt.q_slip, u, work.y)
                return True
        else:
            margin = pt.margin_tau
            if pt.exact:
                margin = max(margin, bound * pt.h * pt.h / 8.0)
            if _holding(pt.cols_tau, x, pt.steps + 1, pt.k * current, pt.rv, 0,
                        pt.cs - margin, work.acc) == pt.steps + 1:
                _affine(pt.p_stick, x, pt.q_slip, 0.0, work.y)
                return True
    return _stepwise(pt, x, regime, current, t0, events, counts, work, bound)


@jit
def advance_by(pt, x, regime, current, duration, t0, events, counts, work):
    """:func:`advance` over an interval of any ``duration`` [s] (e.g. a jittered sample):
    equal steps no longer than ``pt.max_step``, each integrated from its polynomial."""
    current = min(max(current, -pt.limit), pt.limit)
    steps = max(1, int(math.ceil(duration / pt.max_step - COUNT_SLACK)))
    h = duration / steps
    t = t0
    for _ in range(steps):
        if not _substep(pt, x, regime, current, h, t, events, counts, work, False):
            return False
        t += h
    return True


@jit
def work_arrays(size):
    """Scratch arrays of the plant kernels for a state of ``size``."""
    return Work(np.empty((5, size)), np.empty(size), np.empty(5), np.empty(size),
                np.empty(_CHECK_BLOCK), np.empty(size))
