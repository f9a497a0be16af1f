"""The least-squares fit of the tip relation, (18) or (19) of section 5.1.

Each sample adds the relation's terms to a Gram matrix (:func:`_accumulate`; with a
reduced design model the corrections for the beam between its points,
:func:`_corrections`), contracted to the normal equations of the unknowns for the
regression's side of the noise (:func:`_contract`) and solved, equilibrated, for the
first unknown and its variance (:func:`_solve`). Called by
:func:`flexarm.adapt.payload_estimator.estimator_update`.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import jit, part
from .estimator_layout import (DOUBLE_INTEGRATION, INTERMEDIATE, METHOD, PERIOD, WINDOW, UNKNOWNS,
                               COMPLIANCE, EXTRA, GRID, D_SCALARS, D_FIT, D_RELATION, I1, I2, PREVIOUS_F,
                               TIPS_N, TIPS_HEAD, SAMPLES, S_SCALARS, S_TIPS, S_TERMS, S_NORMAL, S_RHS,
                               S_SCRATCH, S_GRAM, S_Z, S_WEIGHTS, S_RELATION)

__all__ = ['_accumulate', '_contract', '_damping_weights', '_solve', '_push', '_get']


@jit
def _push(buffer, s, count_index, head_index, value):
    """Append to a ring buffer (its fill count and head in ``s``)."""
    size = buffer.size
    head = int(s[head_index])
    buffer[head] = value
    s[head_index] = (head + 1) % size
    if s[count_index] < size:
        s[count_index] += 1


@jit
def _get(buffer, s, count_index, head_index, i):
    """Element ``i`` (0 = oldest) of a ring buffer."""
    size = buffer.size
    start = (int(s[head_index]) - int(s[count_index])) % size
    return buffer[(start + i) % size]


@jit
def _condition(a, u):
    """2-norm condition number of the symmetric positive semi-definite ``a`` (u ≤ 3):
    the ratio of its extreme eigenvalues in closed form (what ``numpy.linalg.cond``
    computes by an SVD, to rounding). ``inf`` if singular."""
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


@jit
def _first_unknown(m, r, u, x):
    """First unknown of ``m x = r`` (u ≤ 3; ``m``, ``r`` overwritten) by Gaussian
    elimination with partial pivoting."""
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
    for row in range(u - 1, -1, -1):
        total = r[row]
        for j in range(row + 1, u):
            total -= m[row, j] * x[j]
        x[row] = total / m[row, row]
    return x[0]


@jit
def _solve(u, normal, rhs, target_squares, samples, scratch):
    """The first unknown of the normal equations (equilibrated, refused above a condition
    number of 1e12), its variance from the residuals and the residuals' standard deviation:
    ``(value, variance, residual_std, ok)``."""
    for i in range(u):
        if not math.isfinite(rhs[i]):
            return math.nan, math.nan, math.nan, False
        for j in range(u):
            if not math.isfinite(normal[i * u + j]):
                return math.nan, math.nan, math.nan, False
    scale = scratch[:u]
    scaled_rhs = scratch[u:2 * u]
    x = scratch[2 * u:3 * u]
    unit = scratch[3 * u:4 * u]
    y = scratch[4 * u:5 * u]
    scaled = scratch[5 * u:5 * u + u * u].reshape((u, u))
    copy = scratch[5 * u + u * u:5 * u + 2 * u * u].reshape((u, u))
    for i in range(u):
        scale[i] = math.sqrt(normal[i * u + i])
        if scale[i] == 0.0:
            return math.nan, math.nan, math.nan, False
    for i in range(u):
        scaled_rhs[i] = rhs[i] / scale[i]
        unit[i] = 1.0 if i == 0 else 0.0
        for j in range(u):
            scaled[i, j] = normal[i * u + j] / (scale[i] * scale[j])
            copy[i, j] = scaled[i, j]
    if _condition(scaled, u) > 1e12:
        return math.nan, math.nan, math.nan, False
    _first_unknown(scaled, scaled_rhs, u, x)
    # residual sum of squares at the optimum: Σy² − βᵀ Xᵀy (β = x / scale)
    residual = target_squares
    for i in range(u):
        residual -= x[i] / scale[i] * rhs[i]
    inverse00 = _first_unknown(copy, unit, u, y) / (scale[0] * scale[0])   # (XᵀX)⁻¹₀₀
    dof = samples - u
    mean_square = max(residual, 0.0) / dof if dof > 0 else math.inf
    return x[0] / scale[0], mean_square * inverse00, math.sqrt(mean_square), True


@jit
def _accumulate(d, state, force, tip, elapsed, angles):
    """Add one sample to the Gram matrix of the method's relation: ``z`` = the force
    side's terms (the relation's, then with ``relation=`` the ``EXTRA`` damping integrals),
    the tip side, the nuisance regressors."""
    p = part(d, D_SCALARS)
    s = part(state, S_SCALARS)
    u = int(p[UNKNOWNS])
    extra = int(p[EXTRA])
    period = p[PERIOD]
    previous_i1 = s[I1]
    s[I1] += 0.5 * period * (force + s[PREVIOUS_F])
    s[PREVIOUS_F] = force
    z = part(state, S_Z)
    tip_side = extra + 1
    method = int(p[METHOD])
    if method == DOUBLE_INTEGRATION:
        s[I2] += 0.5 * period * (s[I1] + previous_i1)
        # ∫∫f = m·θn(t) + (−m θ0)·1 + (−m v0)·(t − t0)           (19)
        z[0], z[tip_side], z[tip_side + 1], z[tip_side + 2] = s[I2], tip, 1.0, elapsed
        if extra > 0:
            _corrections(d, state, angles, z)
    else:
        window = int(p[WINDOW])
        tips = part(state, S_TIPS)
        terms = part(state, S_TERMS)
        _push(tips, s, TIPS_N, TIPS_HEAD, tip)
        # the terms share the tips' head and count (same size, pushed together)
        terms[(int(s[TIPS_HEAD]) - 1) % window] = s[I1] if method == INTERMEDIATE else force
        if s[TIPS_N] < window:
            return
        fit = part(d, D_FIT)
        c1 = 0.0
        c2 = 0.0
        for i in range(window):
            value = _get(tips, s, TIPS_N, TIPS_HEAD, i)
            c1 += fit[window + i] * value
            c2 += fit[2 * window + i] * value
        z[0] = _get(terms, s, TIPS_N, TIPS_HEAD, (window - 1) // 2)
        if method == INTERMEDIATE:  # ∫f = m·θn' + (−m v0)
            z[tip_side], z[tip_side + 1] = c1, 1.0
        else:  # f = m·θn''                                          (18)
            z[tip_side] = 2.0 * c2
    size = extra + u + 1
    gram = part(state, S_GRAM)
    for i in range(size):
        for j in range(size):
            gram[i * size + j] += z[i] * z[j]
    s[SAMPLES] += 1.0


@jit
def _corrections(d, state, angles, z):
    """The tip relation's corrections for the beam between the points (``relation=``):
    the inertia row on the angles' changes since the start, added to ``∬f`` (``z[0]``),
    and the integrals ``−∫(Δθ_j − Δθm)`` the damping forces multiply (``z[1 … n]``)."""
    n = angles.size - 1
    period = part(d, D_SCALARS)[PERIOD]
    inertia = part(d, D_RELATION)[:n + 1]
    r = part(state, S_RELATION)
    initial, last, integral = r[:n + 1], r[n + 1:2 * n + 1], r[2 * n + 1:3 * n + 1]
    if r[3 * n] == 0.0:       # the first sample: the start
        r[3 * n] = 1.0
        initial[:] = angles
    total = 0.0
    for i in range(n + 1):
        total += inertia[i] * (angles[i] - initial[i])
    z[0] += total
    motor = angles[0] - initial[0]
    for j in range(n):
        deflection = angles[1 + j] - initial[1 + j] - motor
        integral[j] -= 0.5 * period * (deflection + last[j])
        last[j] = deflection
        z[1 + j] = integral[j]


@jit
def _damping_weights(d, state, mass):
    """The force side's weights ``(1, d_1(m) … d_n(m))``: the damping table interpolated
    linearly in ``log m`` (the nearest entry outside it)."""
    p = part(d, D_SCALARS)
    extra = int(p[EXTRA])
    weights = part(state, S_WEIGHTS)
    weights[0] = 1.0
    if extra == 0:
        return weights
    grid = int(p[GRID])
    rel = part(d, D_RELATION)
    logs = rel[extra + 1:extra + 1 + grid]
    table = rel[extra + 1 + grid:]
    x = math.log(mass) if mass > 0 and math.isfinite(mass) else logs[0]
    k = 0
    while k < grid - 2 and x > logs[k + 1]:
        k += 1
    w = min(1.0, max(0.0, (x - logs[k]) / (logs[k + 1] - logs[k])))
    for j in range(extra):
        weights[1 + j] = (1.0 - w) * table[k * extra + j] + w * table[(k + 1) * extra + j]
    return weights


@jit
def _contract(d, state, weights):
    """The normal equations of the ``u`` unknowns from the Gram matrix, the force side
    weighted by ``weights``: ``(normal, rhs, Σ target²)``. Compliance: regressors (force
    side, nuisances), target the tip side; the paper's form: regressors (tip side,
    nuisances), target the force side."""
    p = part(d, D_SCALARS)
    u = int(p[UNKNOWNS])
    extra = int(p[EXTRA])
    size = extra + u + 1
    gram = part(state, S_GRAM)
    normal = part(state, S_NORMAL)
    rhs = part(state, S_RHS)
    tip_side = extra + 1
    # the force side's weighted products with itself and with each other term
    force_force = 0.0
    for a in range(extra + 1):
        for b in range(extra + 1):
            force_force += weights[a] * gram[a * size + b] * weights[b]
    force_with = part(state, S_SCRATCH)[:u]     # with the tip side, then the nuisances
    for c in range(u):
        total = 0.0
        for a in range(extra + 1):
            total += weights[a] * gram[a * size + tip_side + c]
        force_with[c] = total
    compliance = p[COMPLIANCE] != 0.0
    for i in range(u):
        for j in range(u):
            if i == 0 and j == 0:
                value = force_force if compliance else gram[tip_side * size + tip_side]
            elif i == 0 or j == 0:
                other = tip_side + max(i, j)
                value = force_with[max(i, j)] if compliance else gram[tip_side * size + other]
            else:
                value = gram[(tip_side + i) * size + tip_side + j]
            normal[i * u + j] = value
    if compliance:
        rhs[0] = force_with[0]
        for i in range(1, u):
            rhs[i] = gram[(tip_side + i) * size + tip_side]
        return gram[tip_side * size + tip_side]
    for i in range(u):
        rhs[i] = force_with[i]
    return force_force
