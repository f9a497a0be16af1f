"""A robust fixed controller: the paper's design for one tip mass, chosen once for the
best worst case over the payload range (issue 15).

No estimation. The design mass ``m̂`` is the one free parameter: the minimum-phase
scheme's gain ``m̂_n`` of (7)–(8) (the tip PD kept), or the tip mass the general
scheme's LQR (13)–(14) is designed for. It is chosen to make the slowest pole of the
loop that runs (:func:`~flexarm.control.design.running_loop_poles`: the exact sampled
loop, inner loop and delay included) as fast as possible in the worst case over
``payloads`` — a min-max decay rate, a proxy for the worst-case tracking, not the
tracking error itself:

    m̂ = argmin_m  max_{p ∈ payloads}  max Re λ(loop designed for m, plant with p).

Candidates: a log grid over the range, then a bounded scalar search
(``scipy.optimize.minimize_scalar``) in log ``m`` between the best grid point's
neighbours. A candidate whose design fails (:class:`~flexarm.errors.DesignError`) is
skipped.

General scheme: the feedback gains ``Λ`` of (14) are then tuned for the range itself
(:func:`multi_model_gains`, ``build_controller(..., feedback="multi-model")``): the same
min-max over the payloads, but over all ``2n`` gains of the loop that runs, from the LQR
design for ``m̂``, instead of over the one parameter ``m̂`` of the LQR family. On the
two-mass arm this moves the worst slowest pole over 18–162 g from −0.85 to −2.86 1/s
and lowers the RMS tip error at every payload (docs/comparison.md). The feedforward
(21)/(22) stays the one for ``m̂``: a fixed controller cannot follow the payload there.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import DesignError

__all__ = ["robust_design_mass", "multi_model_gains", "payload_grid", "worst_abscissa",
           "PAYLOAD_RANGE", "PAYLOAD_COUNT"]

#: Payload range of the robust design, as factors on the nominal tip mass (1/3 … 3).
PAYLOAD_RANGE = (1.0 / 3.0, 3.0)
#: Payloads of the range checked (a log grid, its ends included).
PAYLOAD_COUNT = 9


def payload_grid(nominal_mass: float, *, factors=PAYLOAD_RANGE,
                 count: int = PAYLOAD_COUNT) -> np.ndarray:
    """The payloads [kg] a robust design is checked on: ``count`` on a log grid over
    ``factors`` times ``nominal_mass``, the ends included."""
    return np.geomspace(factors[0] * nominal_mass, factors[1] * nominal_mass, count)


def worst_abscissa(controller, payloads, poles_of) -> float:
    """``max_p max Re λ`` [1/s] of ``controller`` over ``payloads`` [kg]; ``poles_of(c, p)``
    gives the poles of the loop that runs with ``c`` on the plant of tip mass ``p``."""
    worst = -math.inf
    for payload in payloads:
        poles = np.asarray(poles_of(controller, float(payload)))
        if not np.all(np.isfinite(poles)):
            return math.inf
        worst = max(worst, float(poles.real.max()))
    return worst


def robust_design_mass(design, poles_of, nominal_mass: float, *, factors=PAYLOAD_RANGE,
                       payload_count: int = PAYLOAD_COUNT, grid: int = 9) -> tuple[float, float]:
    """``(m̂, worst)``: the design mass [kg] of the best worst case and its worst slowest
    pole [1/s] (module notes).

    Parameters
    ----------
    design
        ``design(m)``: the fixed controller designed for tip mass ``m`` [kg].
    poles_of
        ``poles_of(controller, p)``: poles [1/s] of the loop that runs on tip mass ``p``.
    nominal_mass
        The nominal tip mass [kg]; payloads and candidates span ``factors`` times it.
    payload_count, grid
        Payloads checked (log grid, ends included) and grid candidates.

    Raises
    ------
    DesignError
        If no candidate can be designed.
    """
    from scipy.optimize import minimize_scalar

    low, high = factors[0] * nominal_mass, factors[1] * nominal_mass
    payloads = payload_grid(nominal_mass, factors=factors, count=payload_count)

    def cost(log_mass: float) -> float:
        try:
            controller = design(math.exp(log_mass))
        except DesignError:
            return math.inf
        return worst_abscissa(controller, payloads, poles_of)

    logs = np.linspace(math.log(low), math.log(high), grid)
    costs = np.array([cost(x) for x in logs])
    if not np.any(np.isfinite(costs)):
        raise DesignError(f"robust design: no design mass in {low * 1e3:.4g}-{high * 1e3:.4g} g "
                          "gives a stable loop on its own arm")
    best = int(np.argmin(costs))
    bounds = (logs[max(best - 1, 0)], logs[min(best + 1, grid - 1)])
    found = minimize_scalar(cost, bounds=bounds, method="bounded", options={"xatol": 1e-3})
    if found.fun < costs[best]:
        return float(math.exp(found.x)), float(found.fun)
    return float(math.exp(logs[best])), float(costs[best])


def multi_model_gains(poles_of_payloads, start, *, max_evaluations: int = 4000) -> np.ndarray:
    """Feedback gains ``Λ`` of (14) with the fastest worst case over several plants:
    ``argmin_Λ max_p max Re λ(p, Λ)`` (module notes).

    Parameters
    ----------
    poles_of_payloads
        One ``poles(Λ)`` per plant (payload): the poles [1/s] of the loop that runs
        with gains ``Λ`` (e.g. :meth:`~flexarm.control.sampled_loop.GeneralSchemeLoop.poles`).
    start
        The gains to start from (the LQR design for the design mass).
    max_evaluations
        Budget of the adaptive Nelder-Mead search (deterministic).

    Returns
    -------
    numpy.ndarray
        The gains found, or ``start`` if nothing better was found.
    """
    from scipy.optimize import minimize

    start = np.asarray(start, dtype=float).ravel()

    def worst(values: np.ndarray) -> float:
        value = -math.inf
        for poles_of in poles_of_payloads:
            poles = np.asarray(poles_of(values))
            if not np.all(np.isfinite(poles)):
                return math.inf
            value = max(value, float(poles.real.max()))
        return value

    found = minimize(worst, start, method="Nelder-Mead",
                     options={"maxfev": max_evaluations, "adaptive": True, "xatol": 1e-6,
                              "fatol": 1e-9})
    return np.asarray(found.x if found.fun < worst(start) else start, dtype=float)
