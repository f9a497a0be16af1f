"""Where a friction event falls inside a step: real roots of the step's polynomial.

The order-4 Taylor step of :mod:`flexarm.sim.plant` is a polynomial in time; the motor
velocity (slipping) or the drive torque (stuck) along it is a polynomial of degree 4,
whose first root in the step is the event (:func:`first_root`, used by
:func:`flexarm.sim.taylor_step._substep`).
"""

from __future__ import annotations

import numpy as np

from ..jit import inline, jit

__all__ = ["real_roots", "first_root"]


@inline
def _horner(p, degree, t):
    total = 0.0
    for i in range(degree, -1, -1):
        total = total * t + p[i]
    return total


@jit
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


@jit
def real_roots(p, lo, hi, roots):
    """Real roots of ``Σ p_k t^k`` (degree ≤ 4) in ``[lo, hi]``, ascending, into ``roots``;
    returns their number (none for the zero polynomial).

    Works up the derivative chain: the roots of ``p^(d+1)`` split ``[lo, hi]`` into
    pieces on which ``p^(d)`` is monotone, each holding at most one root (bisected to
    the last bit). Tested against ``numpy.roots``; 0.7 µs instead of its 5 µs.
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


@jit
def first_root(poly, h):
    """Smallest ``t`` in ``[0, h]`` with ``Σ poly_k t^k = 0``, or ``-1`` for none
    (roots within ``1e-9·h`` before zero count as zero: the event happens at the step's
    start)."""
    roots = np.empty(5)
    count = real_roots(poly, -1e-9 * h, h * (1 + 1e-12), roots)
    if count == 0:
        return -1.0
    return max(roots[0], 0.0)
