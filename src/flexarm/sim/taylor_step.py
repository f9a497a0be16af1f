"""One order-4 Taylor step of the stick–slip plant, its friction events located.

``x(t) = Σ_k t^k rows[k]`` with ``rows[k] = F^{k-1}(F x + g)/k!`` (the exact flow's
Taylor polynomial, eqs. (1)–(3) of the plant in :mod:`flexarm.sim.plant`); an event is the
first root of the velocity or drive-torque polynomial (:mod:`flexarm.sim.event_roots`),
where the regime changes and the step goes on in the new regime.
"""

from __future__ import annotations

from ..jit import inline, jit
from .event_roots import first_root

__all__ = ["_substep", "_product", "_dot"]


@inline
def _dot(a, b):
    total = 0.0
    for i in range(a.size):
        total += a[i] * b[i]
    return total


@jit
def _coefficients(pt, x, mode, direction, current, rows):
    """``rows[k] = F^{k-1}(F x + g)/k!`` (row 0 = x), so that ``x(t) = Σ_k t^k rows[k]``;
    each row is computed from the previous one."""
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


@inline
def _evaluate(rows, tau, out):
    """``out = Σ_k tau^k rows[k]`` by Horner."""
    size = out.size
    for i in range(size):
        total = rows[4, i]
        for order in range(3, -1, -1):
            total = total * tau + rows[order, i]
        out[i] = total


@inline
def _product(columns, x, out):
    """``out = M·x`` for the map ``M`` stored transposed (``columns[j]`` is ``M``'s column
    ``j``, as the tables hold every map): summed column by column, a loop the compiler
    vectorises, each entry still summed in the order ``j = 0, 1, …`` of a dot product of
    ``M``'s row with ``x`` (the same bits). ``out`` is not ``x``."""
    size = x.size
    for i in range(size):
        out[i] = 0.0
    for j in range(size):
        xj = x[j]
        column = columns[j]
        for i in range(size):
            out[i] += column[i] * xj


@inline
def _log(events, counts, t, mode, direction):
    n = counts[0]
    if n < events.shape[0]:
        events[n, 0] = t
        events[n, 1] = 0.0 if mode == 0 else (1.0 if direction > 0 else 2.0)
    counts[0] = n + 1


@jit
def _substep(pt, x, regime, current, h, t, events, counts, work, maps):
    """One integration step of length ``h`` from ``x`` with friction events located.

    ``regime = (mode, direction)`` is updated; ``maps``: ``pt.t_slip``/``pt.t_stick`` are
    the step maps for this ``h``. Returns False after more than 8 transitions in the
    step (the caller reports it)."""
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
        if maps and remaining == h:  # a whole step: the step's affine map (same polynomial)
            if regime[0] == 1:
                u = (pt.k * current - regime[1] * pt.cf) / pt.j
                _product(pt.t_slip, x, x1)
                for i in range(x.size):
                    x1[i] += pt.s_slip[i] * u
            else:
                _product(pt.t_stick, x, x1)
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
        t_event = first_root(poly, remaining)
        if t_event < 0.0:  # the velocity (torque) exactly reaches its limit at the end
            t_event = remaining
        _evaluate(rows, t_event, x)
        remaining -= t_event
        if regime[0] == 1:
            old_mode, old_direction = regime[0], regime[1]
            tau = pt.k * current + _dot(pt.drive, x)
            x[1] = 0.0
            if abs(tau) > pt.cs:  # at zero velocity: stick or slip from the drive torque
                regime[0], regime[1] = 1, (1 if tau > 0 else -1)
            else:
                regime[0], regime[1] = 0, 0
            if regime[0] != old_mode or regime[1] != old_direction:
                _log(events, counts, t + h - remaining, regime[0], regime[1])
            elif t_event <= 1e-9 * h:
                # at rest and pushed on the same way: no event after all, the velocity
                # only touched zero — integrate the rest of the step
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
