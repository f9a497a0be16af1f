"""Beyond the paper: one move, no return (issue 13).

The paper's adaptive experiment on the two-mass arm (6.2.3) identifies the payload in a
short open-loop motion, *returns to the start*, then makes the real move. Its conclusion
names removing the return as future work. ``adaptation="single-move"``
(:mod:`flexarm.control.replanning`) adapts in the middle of the move instead. This module
compares, on the two-mass arm designed for its nominal 54 g and moving 200 mrad in 0.4 s,

- ``four-phase``: the paper's experiment (with the planned, smooth return of phase 2);
- ``single-move``: retune and replan at the release of the estimate;
- ``oracle``: the nominal controller designed for the *true* tip mass from the start;

over 18–162 g (the figure and files of ``flexarm reproduce single-move``:
:mod:`flexarm.report.single_move`). Every run lasts :data:`DURATION` (the four-phase
experiment's length in ``reproduce two-mass``) and is judged from the motion start
(:func:`~flexarm.analysis.metrics.motion_metrics`).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import scipy.optimize

from ..analysis.metrics import motion_metrics, tip_metrics
from ..control.replanning import loop_model, responses
from ..errors import DesignError, describe
from ..control.design import build_controller
from ..model.presets import load_arm
from ..sim.sensors import Sensors
from ..sim.simulate import SimulationResult, simulate

__all__ = ["PAYLOADS", "CONTROLLERS", "DURATION", "comparison_controller", "run_comparison",
           "comparison_row", "markdown_table", "TABLE_COLUMNS", "switch_bound"]

ARM = "two-mass"
#: True tip masses of the table [kg] (nominal 54 g).
PAYLOADS = (0.018, 0.030, 0.054, 0.090, 0.133, 0.162)
CONTROLLERS = ("four-phase", "single-move", "oracle")
#: Length of every run [s].
DURATION = 4.9
#: Window of the RMS error from the motion start [s].
RMS_WINDOW = 1.0

TABLE_COLUMNS = ("controller", "payload_g", "estimate_g", "settling_time_s",
                 "rms_tip_error_first_1s_mrad", "max_tip_error_mrad", "saturated_percent",
                 "stable")

Progress = Callable[[int, int, str], None]


def comparison_controller(kind: str, payload_kg: float):
    """The controller ``kind`` (one of :data:`CONTROLLERS`) for a run carrying
    ``payload_kg``: designed for the nominal arm, except the oracle (for the true mass)."""
    nominal = load_arm(ARM)
    if kind == "oracle":
        return build_controller(nominal.with_tip_mass(payload_kg), "nominal")
    return build_controller(nominal, "adaptive", adaptation=kind)


def run_comparison(payloads=PAYLOADS, *, controllers=CONTROLLERS, seed: int = 0,
                   mass_noise: float | None = None, duration: float = DURATION,
                   progress: Progress | None = None) -> list[tuple[str, float, SimulationResult]]:
    """``(controller, payload, result)`` of every run (default sensors, or mass-angle
    noise ``mass_noise`` [rad])."""
    nominal = load_arm(ARM)
    sensors = None if mass_noise is None else Sensors(mass_noise=mass_noise)
    adaptive = {kind: comparison_controller(kind, nominal.tip_mass)
                for kind in controllers if kind != "oracle"}
    runs = []
    total = len(payloads) * len(controllers)
    for i, payload in enumerate(payloads):
        for j, kind in enumerate(controllers):
            if progress is not None:
                progress(i * len(controllers) + j, total,
                         f"single move: {kind}, payload {payload * 1e3:g} g")
            controller = adaptive.get(kind) or comparison_controller(kind, payload)
            result = simulate(nominal.with_tip_mass(payload), controller, seed=seed,
                              sensors=sensors, duration=duration)
            runs.append((kind, payload, result))
    return runs


def comparison_row(kind: str, payload: float, result: SimulationResult) -> dict:
    """One row of the table (:data:`TABLE_COLUMNS`)."""
    whole = motion_metrics(result)
    first = motion_metrics(result, window=RMS_WINDOW)
    estimate = result.payload_estimate
    return {
        "controller": kind,
        "payload_g": payload * 1e3,
        "estimate_g": None if estimate is None else float(estimate) * 1e3,
        "settling_time_s": whole.settling_time_s,
        "rms_tip_error_first_1s_mrad": first.motion_rms_tip_error_rad * 1e3,
        "max_tip_error_mrad": whole.motion_max_tip_error_rad * 1e3,
        "saturated_percent": whole.saturated_fraction * 100,
        "stable": tip_metrics(result).stable,
    }


def _format(column: str, value) -> str:
    if value is None:
        return "not settled" if column == "settling_time_s" else "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def markdown_table(rows: list[dict]) -> str:
    """The table as Markdown (the docs' table)."""
    header = ("| controller | payload [g] | estimate [g] | settled [s] | RMS error, first 1 s "
              "[mrad] | max error [mrad] | saturated [%] | stable |")
    lines = [header, "|" + "---|" * 8]
    for row in rows:
        lines.append("| " + " | ".join(_format(c, row[c]) for c in TABLE_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def switch_bound(payload_kg: float, switch_time: float, *, horizon: float = 0.7,
                 window: float = RMS_WINDOW) -> dict:
    """Lower bounds of the tip error of any move that runs the nominal feedforward until
    ``switch_time`` after the motion start and then the best motor references there are,
    knowing the true tip mass ``payload_kg`` and the state exactly.

    On the linear loop model of :mod:`flexarm.control.replanning` (the open-loop phases'
    loop for the true mass; no noise, friction compensated), the references are free
    from the switch to ``horizon`` after the start, then the target held; the currents
    stay within the amplifier limit. ``max_error_rad``: the least possible largest
    ``|θnr − θn|`` over the first ``window`` seconds (a linear program);
    ``rms_error_rad``: the least possible RMS error over them (a least-squares problem
    with the currents bounded). No controller of that structure, however good its
    estimate, its observer and its plan, can do better (docs/single-move.md).
    """
    for name, value in (("switch_time", switch_time), ("horizon", horizon), ("window", window)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise DesignError(f"{name}: expected a time >= 0 s, got {describe(value)}")
    nominal = load_arm(ARM)
    ctrl = build_controller(nominal, "nominal")
    model = loop_model(nominal.with_tip_mass(payload_kg), ctrl.motor_loop.design, model=nominal)
    period = ctrl.period
    k, free_end, total = (int(round(v / period)) for v in (switch_time, horizon, window))
    if not k < free_end <= total:
        raise DesignError(f"switch_time, horizon, window: expected switch < horizon <= window, "
                          f"got {switch_time:g}, {horizon:g}, {window:g} s")
    tip, final, limit = model.n + 1, ctrl.target, nominal.motor.current_limit
    desired = np.concatenate([ctrl.feedforward.tip_reference, np.full(total + 1, final)])
    z = np.zeros(model.a.shape[0])
    before = [0.0]                                   # θnr − θn at samples 0 … k
    for r in ctrl.open_loop_command(nominal.tip_mass)[:k]:
        z = model.a @ z + model.b * r
        before.append(desired[len(before)] - z[tip])
    count, steps = free_end - k, total - k
    free, response = responses(model, z, count, steps, final)
    tips, target = response[1:, :, tip], desired[k + 1:total + 1] - free[1:, tip]
    c_row, c_ref = model.current[:-1], model.current[-1]
    currents = response[:count, :, :] @ c_row + c_ref * np.eye(count)   # at samples k … free_end−1
    current_free = free[:count] @ c_row
    worst_before = float(np.max(np.abs(before)))
    # min t: |target − tips·r| <= t, |currents·r + current_free| <= limit
    ones, zeros = np.ones((steps, 1)), np.zeros((count, 1))
    program = scipy.optimize.linprog(
        np.r_[np.zeros(count), 1.0],
        A_ub=np.vstack([np.hstack([-tips, -ones]), np.hstack([tips, -ones]),
                        np.hstack([currents, zeros]), np.hstack([-currents, zeros])]),
        b_ub=np.concatenate([-target, target, limit - current_free, limit + current_free]),
        bounds=[(None, None)] * (count + 1), method="highs")
    if not program.success:
        raise DesignError(f"switch_bound: the linear program failed ({program.message})")
    # least squares in the currents u = currents·r + current_free, bounded by the limit
    to_tip = tips @ np.linalg.inv(currents)
    fit = scipy.optimize.lsq_linear(to_tip, target + to_tip @ current_free,
                                    bounds=(-limit, limit), method="bvls")
    after = target + to_tip @ current_free - to_tip @ fit.x
    squares = np.sum(np.square(before)) + np.sum(after**2)
    return {"max_error_rad": max(worst_before, float(program.x[-1])),
            "rms_error_rad": float(np.sqrt(squares / (total + 1)))}
