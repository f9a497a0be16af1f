"""The optimal inner motor loop (section 6.1.1): :func:`design_motor_loop`.

Chooses ``a0, a1, b0`` (``b1 = 1 − b0``) minimising the worst 1 % settling time of motor
steps over several amplitudes (:mod:`flexarm.control.motor_loop_response`), subject to
no overshoot and a stable linear loop: a global search (differential evolution) in
:data:`DEFAULT_BOUNDS`, refined locally; :class:`MotorLoopResult` holds the design and its
measures beside the paper's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import differential_evolution, minimize

from ..errors import DesignError, describe
from .motor_loop import PAPER_MOTOR_LOOP, MotorLoopDesign
from .motor_loop_response import (DEFAULT_AMPLITUDES, _amplitudes, _band, _char_poly_roots, _check_design,
                                  _closed_loop_radius, _integer, _limit, _metrics, _number, _samples, _zoh,
                                  loop_poles, step_metrics)

__all__ = ["DEFAULT_BOUNDS", "MotorLoopResult", "design_motor_loop"]


#: Search box for ``(a0 [A/rad], a1 [A/rad], b0)``. The paper's design (17.442, −2.442,
#: 6.667) and the optimum (≈ 21.2, −5.5, 6.9) lie well inside it. A box up to
#: ``a0 = 150`` has the same optimum, but it also holds an infeasible basin near
#: ``a0 ≈ 80`` (the linear step overshoots 7 %) that traps reduced budgets.
DEFAULT_BOUNDS = ((0.0, 60.0), (-60.0, 60.0), (0.0, 15.0))



_INFEASIBLE_PENALTY = 1e3    # s: base objective of a design violating a constraint
_UNSETTLED_VIOLATION = 1.0   # violation counted for a step not settled within ``duration``
_UNSTABLE_PENALTY = 1e4      # s, plus the largest pole radius



@dataclass(frozen=True)
class MotorLoopResult:
    """Outcome of :func:`design_motor_loop`, beside the paper's design (6.1.1).

    Attributes
    ----------
    design, paper_design
        The optimised compensators and the paper's (``PAPER_MOTOR_LOOP`` by default).
    amplitudes
        Design step amplitudes [rad].
    settling_times, overshoots
        Sample-based settling times [s] and relative overshoots of ``design`` per amplitude.
    paper_settling_times, paper_overshoots
        The same for ``paper_design``.
    poles, paper_poles
        Poles of the linear loop (:func:`loop_poles`, the poles of ``closed_loop()``), by
        decreasing modulus (read-only).
    check_amplitudes, check_settling_times, check_overshoots, paper_check_settling_times,
    paper_check_overshoots
        The same measures on a denser set of amplitudes that the optimiser did not see.
    band, max_overshoot, max_pole_radius
        The constraints used.
    objective
        Final value of the smoothed objective [s].
    evaluations
        Number of objective evaluations (global search plus refinement).
    """

    design: MotorLoopDesign
    amplitudes: tuple[float, ...]
    settling_times: tuple[float, ...]
    overshoots: tuple[float, ...]
    poles: np.ndarray
    paper_design: MotorLoopDesign
    paper_settling_times: tuple[float, ...]
    paper_overshoots: tuple[float, ...]
    paper_poles: np.ndarray
    check_amplitudes: tuple[float, ...]
    check_settling_times: tuple[float, ...]
    check_overshoots: tuple[float, ...]
    paper_check_settling_times: tuple[float, ...]
    paper_check_overshoots: tuple[float, ...]
    band: float
    max_overshoot: float
    max_pole_radius: float
    objective: float
    evaluations: int

    @property
    def worst_settling_time(self) -> float:
        """Largest settling time of ``design`` over ``amplitudes`` [s]."""
        return max(self.settling_times)

    @property
    def paper_worst_settling_time(self) -> float:
        """Largest settling time of ``paper_design`` over ``amplitudes`` [s]."""
        return max(self.paper_settling_times)

    @property
    def pole_radius(self) -> float:
        """Largest closed-loop pole modulus of ``design``."""
        return float(np.max(np.abs(self.poles)))

    def table(self) -> str:
        """Markdown table: ours beside the paper's, per design amplitude."""
        def coefficients(d: MotorLoopDesign) -> str:
            return (f"A(z) = {d.a0:.3f} {'-' if d.a1 < 0 else '+'} {abs(d.a1):.3f} z⁻¹, "
                    f"B(z) = {d.b0:.3f} {'-' if d.b1 < 0 else '+'} {abs(d.b1):.3f} z⁻¹")

        lines = [f"ours: {coefficients(self.design)} (pole radius {self.pole_radius:.3f})",
                 f"paper: {coefficients(self.paper_design)} "
                 f"(pole radius {float(np.max(np.abs(self.paper_poles))):.3f})",
                 "",
                 "| step [rad] | settling ours [ms] | settling paper [ms] "
                 "| overshoot ours [%] | overshoot paper [%] |",
                 "|---|---|---|---|---|"]
        for a, s, sp, o, op in zip(self.amplitudes, self.settling_times, self.paper_settling_times,
                                   self.overshoots, self.paper_overshoots):
            lines.append(f"| {a:g} | {s * 1e3:.0f} | {sp * 1e3:.0f} | {o * 100:.3f} | {op * 100:.3f} |")
        lines.append(f"| worst | {self.worst_settling_time * 1e3:.0f} "
                     f"| {self.paper_worst_settling_time * 1e3:.0f} "
                     f"| {max(self.overshoots) * 100:.3f} | {max(self.paper_overshoots) * 100:.3f} |")
        return "\n".join(lines)


class _Objective:
    """The smoothed objective of :func:`design_motor_loop` over ``(a0, a1, b0)``
    (``b1 = 1 − b0``), counting its evaluations (see that function's docstring)."""

    def __init__(self, zoh, amplitudes, samples, period, limit, band, max_overshoot,
                 max_pole_radius, tie_break) -> None:
        self.zoh, self.amplitudes, self.samples, self.period = zoh, amplitudes, samples, period
        self.limit, self.band, self.max_overshoot = limit, band, max_overshoot
        self.max_pole_radius, self.tie_break = max_pole_radius, tie_break
        self.evaluations = 0

    def __call__(self, x) -> float:
        self.evaluations += 1
        a0, a1, b0 = float(x[0]), float(x[1]), float(x[2])
        b1 = 1.0 - b0
        radius = float(np.max(np.abs(_char_poly_roots(self.zoh, a0, a1, b0, b1))))
        if not radius <= self.max_pole_radius:
            return _UNSTABLE_PENALTY + radius
        worst = 0.0
        violation = 0.0
        itae = 0.0
        for _, smooth, over, error in _metrics(self.zoh, (a0, a1, b0, b1), self.amplitudes,
                                               self.samples, self.period, self.limit, self.band):
            if not math.isfinite(smooth):
                violation += _UNSETTLED_VIOLATION
                continue
            worst = max(worst, smooth)
            itae += error
            if over > self.max_overshoot:
                violation += min(over - self.max_overshoot, 1.0)
        if violation > 0.0:
            # feasibility first: any infeasible point is worse than every feasible one, and
            # among infeasible points the search minimises the violation
            return _INFEASIBLE_PENALTY + violation
        return worst + self.tie_break * itae / len(self.amplitudes)


def _checked_result(design: MotorLoopDesign, motor, *, amplitudes, check_amplitudes, band,
                    duration, limit, max_overshoot, max_pole_radius, reference, value,
                    evaluations, name: str, advice: str) -> MotorLoopResult:
    """``design`` checked against the constraints (else ``DesignError`` naming ``name``
    and the ``advice``) and measured beside ``reference``."""
    settling, overshoots = step_metrics(design, motor, amplitudes, band=band, duration=duration,
                                        current_limit=limit)
    poles = loop_poles(design, motor)
    radius = max(float(np.max(np.abs(poles))), _closed_loop_radius(design, motor))
    if (max(overshoots) > max_overshoot or not radius <= max_pole_radius
            or not all(math.isfinite(s) for s in settling)):
        raise DesignError(
            f"{name}: expected a design with overshoot <= {max_overshoot:g}, pole radius "
            f"<= {max_pole_radius:g} and every step settled within {duration:g} s; the best found "
            f"({design.a0:g}, {design.a1:g}, {design.b0:g}) has overshoots {describe(overshoots)} — "
            f"{advice}"
        )
    paper_settling, paper_overshoots = step_metrics(reference, motor, amplitudes, band=band,
                                                    duration=duration, current_limit=limit)
    check_settling, check_overshoots = step_metrics(design, motor, check_amplitudes, band=band,
                                                    duration=duration, current_limit=limit)
    paper_check_settling, paper_check_overshoots = step_metrics(
        reference, motor, check_amplitudes, band=band, duration=duration, current_limit=limit)
    return MotorLoopResult(
        design=design, amplitudes=amplitudes, settling_times=settling, overshoots=overshoots,
        poles=poles, paper_design=reference, paper_settling_times=paper_settling,
        paper_overshoots=paper_overshoots, paper_poles=loop_poles(reference, motor),
        check_amplitudes=check_amplitudes, check_settling_times=check_settling,
        check_overshoots=check_overshoots, paper_check_settling_times=paper_check_settling,
        paper_check_overshoots=paper_check_overshoots, band=band, max_overshoot=max_overshoot,
        max_pole_radius=max_pole_radius, objective=value, evaluations=evaluations,
    )


def design_motor_loop(motor, *, period: float = 0.003, amplitudes=DEFAULT_AMPLITUDES,
                      band: float = 0.01, max_overshoot: float = 1e-4,
                      max_pole_radius: float = 0.95, duration: float = 0.6,
                      bounds=DEFAULT_BOUNDS, maxiter: int = 100, popsize: int = 15,
                      refine_maxiter: int = 600, seed: int = 0, tie_break: float = 1.0,
                      current_limit: float | None = None, check_amplitudes=None,
                      reference: MotorLoopDesign = PAPER_MOTOR_LOOP) -> MotorLoopResult:
    """Choose ``A(z)``, ``B(z)`` minimising the worst 1 % settling time of motor steps (6.1.1).

    The problem, over ``x = (a0, a1, b0)`` with ``b1 = 1 − b0`` (so ``B(1) = 1``)::

        minimise    max_j  S_j(x)                       S_j: settling time of step j
        subject to  overshoot_j(x) ≤ max_overshoot      for every amplitude j
                    |poles of the linear loop| ≤ max_pole_radius

    with each step simulated by :func:`motor_step_response` (saturation included). The
    sampled settling time is piecewise constant in ``x`` (it moves in steps of ``T``), so
    the search minimises a smoothed objective::

        f(x) = max_j S̃_j(x) + tie_break · mean_j ITAE_j(x) + penalties

    where ``S̃_j`` is the interpolated settling time (:func:`settling_time` with
    ``interpolate=True``), ``ITAE_j = Σ_k |θm[k]/r_j − 1| t_k T`` [s²] breaks ties in flat
    valleys. Constraints are handled "feasibility first": an infeasible point scores
    ``10³ s + its violation`` (the summed excess overshoot, 1 per unsettled step) and an
    unstable one ``10⁴ s + its pole radius``, so every feasible point beats every
    infeasible one and the search is led towards the feasible set. The global search is :func:`scipy.optimize.differential_evolution` with a fixed
    seed (deterministic), followed by a Nelder–Mead refinement from its best point.

    Parameters
    ----------
    motor
        The motor (5), e.g. :func:`flexarm.model.presets.paper_motor`.
    period
        Sampling period ``T`` [s] (the paper's 3 ms).
    amplitudes
        Design step amplitudes [rad]; see :data:`DEFAULT_AMPLITUDES`.
    band
        Relative settling band (0.01 = the paper's 1 %).
    max_overshoot
        Allowed relative overshoot of every step: ``1e-4`` = 0.01 %, 1 µrad on a 0.01 rad
        step, i.e. "without any overshoot" in practice (section 3). ``0`` exactly forbids
        even the last ripple of the linear response and costs ~80 % more settling time
        (81 ms instead of 45 ms, see ``docs/motor-loop.md``); ``1e-3`` gives the same 45 ms.
    max_pole_radius
        Stability margin: every pole of the linear loop must have modulus ≤ this.
    duration
        Length of each simulated step [s]; a step not settled by then is infeasible.
    bounds
        Search box ``((a0_lo, a0_hi), (a1_lo, a1_hi), (b0_lo, b0_hi))``.
    maxiter, popsize
        Iteration budget of the differential evolution (generations; population per
        parameter). The defaults take about 3 s on one core (about 4 800 evaluations).
    refine_maxiter
        Nelder–Mead iterations of the local refinement (0 skips it).
    seed
        Seed of the differential evolution.
    tie_break
        Weight of the ITAE term [1/s].
    current_limit
        Amplifier limit [A]; ``None`` uses ``motor.current_limit``.
    check_amplitudes
        Extra amplitudes for the report only (default: 16 log-spaced steps between the
        smallest and largest design amplitude).
    reference
        The design to compare with (the paper's ``PAPER_MOTOR_LOOP``), evaluated with the
        same measures at its own period.

    Returns
    -------
    MotorLoopResult

    Raises
    ------
    DesignError
        On invalid options, or if no feasible design was found in the budget.
    """
    period = _number("period", period, positive=True)
    amplitudes = _amplitudes("amplitudes", amplitudes)
    band = _band(band)
    max_overshoot = _number("max_overshoot", max_overshoot, nonnegative=True)
    max_pole_radius = _number("max_pole_radius", max_pole_radius, positive=True)
    if max_pole_radius > 1:
        raise DesignError(f"max_pole_radius: expected a pole modulus in (0, 1], got {describe(max_pole_radius)}")
    duration = _number("duration", duration, positive=True)
    if duration < 2 * period:
        raise DesignError(f"duration: expected at least two periods ({2 * period:g} s), got {describe(duration)}")
    maxiter = _integer("maxiter", maxiter, 1)
    popsize = _integer("popsize", popsize, 2)
    refine_maxiter = _integer("refine_maxiter", refine_maxiter, 0)
    seed = _integer("seed", seed, 0)
    tie_break = _number("tie_break", tie_break, nonnegative=True)
    limit = _limit(motor, current_limit)
    reference = _check_design(reference)
    bounds = _bounds(bounds)
    if check_amplitudes is None:
        low, high = min(abs(a) for a in amplitudes), max(abs(a) for a in amplitudes)
        check_amplitudes = tuple(float(a) for a in np.geomspace(low, high, 16)) if high > low else amplitudes
    check_amplitudes = _amplitudes("check_amplitudes", check_amplitudes)

    zoh = _zoh(motor, period)
    samples = _samples(duration, period)
    objective = _Objective(zoh, amplitudes, samples, period, limit, band, max_overshoot,
                           max_pole_radius, tie_break)

    search = differential_evolution(objective, bounds, seed=seed, maxiter=maxiter, popsize=popsize,
                                    tol=1e-10, atol=0.0, polish=False)
    best, value = np.asarray(search.x, dtype=float), float(search.fun)
    if refine_maxiter:
        scale = np.array([hi - lo for lo, hi in bounds])
        simplex = np.vstack([best] + [best + 0.02 * scale[i] * np.eye(3)[i] for i in range(3)])
        local = minimize(objective, best, method="Nelder-Mead",
                         options={"maxiter": refine_maxiter, "xatol": 1e-7, "fatol": 1e-10,
                                  "initial_simplex": simplex})
        if float(local.fun) < value:
            best, value = np.asarray(local.x, dtype=float), float(local.fun)

    design = MotorLoopDesign(a0=float(best[0]), a1=float(best[1]), b0=float(best[2]),
                             b1=1.0 - float(best[2]), period=period)
    return _checked_result(design, motor, amplitudes=amplitudes, check_amplitudes=check_amplitudes,
                           band=band, duration=duration, limit=limit, max_overshoot=max_overshoot,
                           max_pole_radius=max_pole_radius, reference=reference, value=value,
                           evaluations=objective.evaluations, name="design_motor_loop",
                           advice="increase maxiter/popsize, widen bounds or relax max_overshoot")


def _bounds(bounds) -> list[tuple[float, float]]:
    try:
        pairs = [tuple(pair) for pair in bounds]
    except TypeError:
        raise DesignError(f"bounds: expected three (low, high) pairs for a0, a1, b0, got {describe(bounds)}") from None
    if len(pairs) != 3 or any(len(p) != 2 for p in pairs):
        raise DesignError(f"bounds: expected three (low, high) pairs for a0, a1, b0, got {describe(bounds)}")
    result = []
    for name, (low, high) in zip(("a0", "a1", "b0"), pairs):
        low = _number(f"bounds[{name}] low", low)
        high = _number(f"bounds[{name}] high", high)
        if not low < high:
            raise DesignError(f"bounds[{name}]: expected low < high, got ({low:g}, {high:g})")
        result.append((low, high))
    return result
