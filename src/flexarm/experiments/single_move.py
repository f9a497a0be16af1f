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

import functools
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
           "comparison_row", "markdown_table", "TABLE_COLUMNS", "switch_bound",
           "estimate_bound"]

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


@functools.lru_cache(maxsize=1)
def _nominal():
    """The arm and its nominal controller, whose design the bounds read (never stepped)."""
    nominal = load_arm(ARM)
    return nominal, build_controller(nominal, "nominal")


def _nominal_move(model, samples: int) -> np.ndarray:
    """States ``z_1 … z_samples`` (rows) of the loop ``model`` from rest under the nominal
    controller's open-loop references: the move before a switch."""
    nominal, ctrl = _nominal()
    z = np.zeros(model.a.shape[0])
    states = np.empty((samples, z.size))
    for j, r in enumerate(ctrl.open_loop_command(nominal.tip_mass)[:samples]):
        z = model.a @ z + model.b * r
        states[j] = z
    return states


def switch_bound(payload_kg: float, switch_time: float, *, horizon: float = 0.7,
                 window: float = RMS_WINDOW, spread: float = 0.0) -> dict:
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

    ``spread`` > 0: the mass is known at the switch only to within ``±spread`` (relative),
    as an estimate with that standard deviation. The references must then serve the three
    arms carrying ``payload_kg·(1 − spread)``, ``payload_kg`` and ``payload_kg·(1 +
    spread)``, each in the state the same nominal move left it in: ``max_error_rad`` is
    the least possible largest error over the three (a linear program, the currents of
    each within the limit), ``rms_error_rad`` the least possible root mean square over
    the three of their RMS errors, with the currents left free (a relaxation: still a
    lower bound of the worst one's RMS), or the true mass's own bound if larger. A bound for references fixed at the switch; a
    controller that goes on learning after it can do better than this (not than the
    ``spread = 0`` bound).
    """
    for name, value in (("switch_time", switch_time), ("horizon", horizon), ("window", window)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise DesignError(f"{name}: expected a time >= 0 s, got {describe(value)}")
    if not (isinstance(spread, (int, float)) and math.isfinite(spread) and 0 <= spread < 1):
        raise DesignError(f"spread: expected a relative uncertainty 0 <= spread < 1, got "
                          f"{describe(spread)}")
    nominal, ctrl = _nominal()
    period = ctrl.period
    k, free_end, total = (int(round(v / period)) for v in (switch_time, horizon, window))
    if not k < free_end <= total:
        raise DesignError(f"switch_time, horizon, window: expected switch < horizon <= window, "
                          f"got {switch_time:g}, {horizon:g}, {window:g} s")
    final, limit = ctrl.target, nominal.motor.current_limit
    desired = np.concatenate([ctrl.feedforward.tip_reference, np.full(total + 1, final)])
    count, steps = free_end - k, total - k
    masses = [payload_kg] if spread == 0 else [payload_kg * (1 - spread), payload_kg,
                                               payload_kg * (1 + spread)]
    tips, targets, currents, currents_free, before = [], [], [], [], []
    for mass in masses:
        model = loop_model(nominal.with_tip_mass(mass), ctrl.motor_loop.design, model=nominal)
        tip = model.n + 1
        states = _nominal_move(model, k)
        z = states[-1] if k else np.zeros(model.a.shape[0])
        errors = np.concatenate([[0.0], desired[1:k + 1] - states[:, tip]])   # samples 0 … k
        free, response = responses(model, z, count, steps, final)
        tips.append(response[1:, :, tip])
        targets.append(desired[k + 1:total + 1] - free[1:, tip])
        c_row, c_ref = model.current[:-1], model.current[-1]
        currents.append(response[:count, :, :] @ c_row + c_ref * np.eye(count))  # samples k … free_end−1
        currents_free.append(free[:count] @ c_row)
        before.append(errors)
    worst_before = max(float(np.max(np.abs(b))) for b in before)
    # min t: |target − tips·r| <= t, |currents·r + current_free| <= limit, for every arm
    ones, zeros = np.ones((steps, 1)), np.zeros((count, 1))
    rows, bounds_ub = [], []
    for tip_rows, target, current, current_free in zip(tips, targets, currents, currents_free):
        rows += [np.hstack([-tip_rows, -ones]), np.hstack([tip_rows, -ones]),
                 np.hstack([current, zeros]), np.hstack([-current, zeros])]
        bounds_ub += [-target, target, limit - current_free, limit + current_free]
    program = scipy.optimize.linprog(
        np.r_[np.zeros(count), 1.0], A_ub=np.vstack(rows), b_ub=np.concatenate(bounds_ub),
        bounds=[(None, None)] * (count + 1), method="highs")
    if not program.success:
        raise DesignError(f"switch_bound: the linear program failed ({program.message})")
    # the true mass alone: least squares in the currents u = currents·r + current_free,
    # bounded by the limit
    true = masses.index(payload_kg)
    to_tip = tips[true] @ np.linalg.inv(currents[true])
    fit = scipy.optimize.lsq_linear(to_tip, targets[true] + to_tip @ currents_free[true],
                                    bounds=(-limit, limit), method="bvls")
    after = targets[true] + to_tip @ currents_free[true] - to_tip @ fit.x
    squares = np.sum(before[true]**2) + np.sum(after**2)
    if spread > 0:
        # the three arms, one set of references, the currents free (a relaxation)
        references = np.linalg.lstsq(np.vstack(tips), np.concatenate(targets), rcond=None)[0]
        squares = max(squares, float(np.mean([
            np.sum(b**2) + np.sum((target - tip_rows @ references)**2)
            for b, tip_rows, target in zip(before, tips, targets)])))
    return {"max_error_rad": max(worst_before, float(program.x[-1])),
            "rms_error_rad": float(np.sqrt(squares / (total + 1)))}


def estimate_bound(payload_kg: float, times, *, sensors: Sensors | None = None,
                   step: float = 1e-4) -> dict:
    """Cramér–Rao lower bound of the relative standard deviation of any unbiased estimate
    of the tip mass ``payload_kg`` from the measurements of the first ``times`` seconds of
    the nominal move.

    The data are those of the single move before its switch: the nominal controller's
    open-loop move (the references of :func:`switch_bound`), driving the linear loop
    model of :mod:`flexarm.control.replanning` for the true mass (inner loop and coupling
    compensation (4) included; friction compensated). Its outputs are measured with
    white noise: the mass angles with ``sensors.mass_noise``, the motor angle with
    ``sensors.motor_noise``, each with its quantisation taken as white noise of variance
    ``resolution²/12``; the sensors' offsets known (an estimator that fits them away, as
    the output-error one does, has a somewhat higher bound, most so early in the move). The reference is known, and the current is computed by the
    controller from these measurements, so it adds nothing. The Fisher information of
    ``ln m`` is ``Σ_k |∂y_k/∂ln m|² / σ²`` (sensitivity by central differences of
    ``step`` in ``ln m``); its inverse square root bounds the standard deviation of
    ``m̂/m``, to first order, for any estimator using these measurements (docs/single-move.md).
    Noise fed back through the loop and friction would add disturbances, which only
    lowers the information: the true bound lies above this one.

    Returns
    -------
    dict
        ``times_s`` (as given), ``mass_angles`` (the bound from the mass angles only,
        the information the tip relation (19) uses) and ``with_motor`` (mass angles and
        motor encoder together: what a prediction-error fit of the whole loop could
        use), each an array over ``times`` (``inf`` before the motion carries
        information, 0 with noise-free sensors).
    """
    sensors = Sensors() if sensors is None else sensors
    times = np.atleast_1d(np.asarray(times, dtype=float))
    if times.size == 0 or not np.all(np.isfinite(times)) or np.any(times < 0):
        raise DesignError(f"times: expected times >= 0 s after the motion start, got "
                          f"{describe(times.tolist())}")
    if not (isinstance(step, (int, float)) and 0 < step < 0.1):
        raise DesignError(f"step: expected a step in ln(m) in (0, 0.1), got {describe(step)}")
    payload_kg = float(payload_kg)
    if not (math.isfinite(payload_kg) and payload_kg > 0):
        raise DesignError(f"payload_kg: expected a tip mass > 0 kg, got {describe(payload_kg)}")
    nominal, ctrl = _nominal()
    period = ctrl.period
    samples = np.rint(times / period).astype(int)
    command = ctrl.open_loop_command(nominal.tip_mass)
    if samples.max() > command.size:
        raise DesignError(f"times: expected times within the move's {command.size * period:g} s "
                          f"of references, got {times.max():g} s")
    n = nominal.n

    def outputs(mass: float) -> np.ndarray:
        """(θm, Θ) at the samples 1 … max(samples) of the move (rows)."""
        model = loop_model(nominal.with_tip_mass(mass), ctrl.motor_loop.design, model=nominal)
        return _nominal_move(model, int(samples.max()))[:, np.r_[0, 2:2 + n]]

    sensitivity = (outputs(payload_kg * math.exp(step))
                   - outputs(payload_kg * math.exp(-step))) / (2.0 * step)
    motor_sigma = math.sqrt(sensors.motor_noise**2 + sensors.motor_resolution**2 / 12.0)

    def information(square_sum: np.ndarray, sigma: float) -> np.ndarray:
        cumulative = np.concatenate([[0.0], np.cumsum(square_sum)])[samples]
        with np.errstate(divide="ignore"):
            return cumulative / sigma**2 if sigma > 0 else np.where(cumulative > 0, np.inf, 0.0)

    mass_sigma = math.sqrt(sensors.mass_noise**2 + sensors.mass_resolution**2 / 12.0)
    masses = information(np.sum(sensitivity[:, 1:]**2, axis=1), mass_sigma)
    motor = information(sensitivity[:, 0]**2, motor_sigma)
    with np.errstate(divide="ignore"):
        return {"times_s": times, "mass_angles": 1.0 / np.sqrt(masses),
                "with_motor": 1.0 / np.sqrt(masses + motor)}
