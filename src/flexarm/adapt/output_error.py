"""The output-error estimator: a bank of beam models (1) over the tip mass, driven by the
measured motor angle, the estimate the mass whose angles fit the measured ones best
(module docstring of :mod:`flexarm.adapt.payload_estimator`).
"""

from __future__ import annotations

import math

import numpy as np

from ..conventions import TIME_SLACK
from ..jit import jit, part
from ..model.arm import Arm
from .estimator_layout import (BANK_STEP, BANK_BEYOND, START, D_SCALARS, D_BANK, S_SCRATCH, S_BANK, BANK,
                               BANK_SIZE, BANK_LOG_STEP, BANK_FIRST, BANK_MODELS, BANK_STARTED, BANK_SAMPLES,
                               BANK_PREVIOUS, BANK_STATES)

__all__ = ['_bank', '_bank_step', '_output_error']


def _bank(arm: Arm, mass_range: tuple[float, float], period: float) -> np.ndarray:
    """The output-error method's bank: tip masses every :data:`BANK_STEP` in ``ln m``
    over ``mass_range`` and :data:`BANK_BEYOND` steps beyond each end and, for each, the
    beam of :meth:`~flexarm.model.arm.Arm.plant_matrices` (modal damping included) driven
    by the motor angle, over one ``period`` with the motor angle interpolated linearly
    between samples (first-order hold; its rate, which the damping acts on, constant
    between them): ``x_{k+1} = Φ x_k + Γ0 θm_k + Γ1 θm_{k+1}``, ``x = (Θ, Θ')``."""
    low, high = math.log(mass_range[0]), math.log(mass_range[1])
    inner = max(int(math.ceil((high - low) / BANK_STEP)), 2)
    step = (high - low) / inner
    logs = low + step * np.arange(-BANK_BEYOND, inner + BANK_BEYOND + 1)
    head = BANK.zeros()
    head[BANK_SIZE], head[BANK_LOG_STEP], head[BANK_FIRST] = logs.size, step, logs[0]
    rows = [head]
    for log_mass in logs:
        phi, hold, ramp = arm.with_tip_mass(math.exp(log_mass)).beam_transition(period)
        rows += [phi.ravel(), hold, ramp]
    return np.concatenate(rows)


@jit
def _bank_cost(b, sums, n, count):
    """``Σ_i (Σe_i² − (Σe_i)²/N)`` of the model whose sums start at ``b[sums]``."""
    cost = 0.0
    for i in range(n):
        total = b[sums + i]
        cost += b[sums + n + i] - total * total / count
    return cost


@jit
def _bank_step(d, state, motor_angle, n):
    """Advance every model of the bank by one period to the motor angle ``motor_angle``
    (from the previous one, first-order hold)."""
    size = 2 * n
    bank = part(d, D_BANK)
    b = part(state, S_BANK)
    width = size * size + 2 * size           # per model: Φ, Γ0, Γ1
    stride = size + 2 * n
    previous = b[BANK_PREVIOUS]
    scratch = part(state, S_SCRATCH)
    for g in range(int(bank[BANK_SIZE])):
        model = bank[BANK_MODELS + g * width:BANK_MODELS + (g + 1) * width]
        x = b[BANK_STATES + g * stride:BANK_STATES + g * stride + size]
        for i in range(size):
            total = model[size * size + i] * previous + model[size * size + size + i] * motor_angle
            for j in range(size):
                total += model[i * size + j] * x[j]
            scratch[i] = total
        for i in range(size):
            x[i] = scratch[i]
    b[BANK_PREVIOUS] = motor_angle


@jit
def _output_error(d, state, t, motor_angle, masses):
    """Advance every model of the bank by one sample, driven by the measured motor angle,
    and add its residuals ``e_i = θi − x_i`` to its sums. From the motion's start, the
    estimate: the bank's least cost ``J(m) = Σ_i (Σe_i² − (Σe_i)²/N)`` (a constant
    offset of each mass sensor fitted away), refined by a parabola in ``ln m`` through
    its neighbours, its standard deviation ``√(2σ²/J'')`` with ``σ²`` the residuals'
    variance: ``(running, relative std, residual std, ok)``; nothing before the start."""
    n = masses.size
    size = 2 * n
    bank = part(d, D_BANK)
    b = part(state, S_BANK)
    models = int(bank[BANK_SIZE])
    step, first = bank[BANK_LOG_STEP], bank[BANK_FIRST]
    stride = size + 2 * n                    # per model: x, Σe, Σe²
    if b[BANK_STARTED] == 0.0:               # at rest: Θ = θm·1, no velocity
        b[BANK_STARTED] = 1.0
        for g in range(models):
            x = b[BANK_STATES + g * stride:BANK_STATES + g * stride + size]
            for i in range(n):
                x[i] = motor_angle
                x[n + i] = 0.0
        b[BANK_PREVIOUS] = motor_angle
    else:
        _bank_step(d, state, motor_angle, n)
    b[BANK_SAMPLES] += 1.0
    count = b[BANK_SAMPLES]
    best, best_cost = 0, math.inf
    for g in range(models):
        base = BANK_STATES + g * stride
        for i in range(n):
            e = masses[i] - b[base + i]
            b[base + size + i] += e
            b[base + size + n + i] += e * e
    if t < part(d, D_SCALARS)[START] - TIME_SLACK:
        return math.nan, math.inf, math.nan, False
    worst = -math.inf
    for g in range(models):
        cost = _bank_cost(b, BANK_STATES + g * stride + size, n, count)
        worst = max(worst, cost)
        if cost < best_cost:
            best, best_cost = g, cost
    dof = count * n - n - 1
    if not math.isfinite(best_cost) or dof <= 0:
        return math.nan, math.inf, math.nan, False
    if worst - best_cost <= 1e-9 * worst:    # every model fits alike: no motion seen yet
        return math.nan, math.inf, math.nan, False
    if best == 0 or best == models - 1:      # an end of the bank, beyond the range: uncertain
        return math.exp(first + best * step), math.inf, math.sqrt(max(best_cost, 0.0) / dof), True
    c0 = _bank_cost(b, 3 + (best - 1) * stride + size, n, count)
    c2 = _bank_cost(b, 3 + (best + 1) * stride + size, n, count)
    curvature = c0 - 2.0 * best_cost + c2
    if not curvature > 0.0:
        return math.nan, math.inf, math.nan, False
    shift = 0.5 * (c0 - c2) / curvature
    least = best_cost - 0.125 * (c0 - c2) ** 2 / curvature
    variance = max(least, 0.0) / dof
    log_std = math.sqrt(2.0 * variance / (curvature / (step * step)))
    return math.exp(first + (best + shift) * step), log_std, math.sqrt(variance), True
