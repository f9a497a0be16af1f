"""Sections 6.1 (single-mass arm, Figs. 11–14) and 6.2 (two-mass arm, Figs. 15–20) as
runnable experiments, and the measurements behind the claims table.

Each run simulates the nonlinear plant carrying the *actual* payload with a controller
designed for the *nominal* arm (54 g). The paper's claims are data (``claims.toml``,
:mod:`flexarm.experiments.claims`): each row names a function of :data:`MEASUREMENTS`,
which measures named values on an :class:`ExperimentOutput`, and the checks judging
them against the paper's numbers. :func:`run_claims` runs the experiments over several
seeds and judges every row on all of them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable, Iterable

import control
import numpy as np

from ..adapt.retune import pole_deviation, retune
from ..adapt.supervisor import (BACK_AT_REST, FIRST_ROW, RETURN_TIMED_OUT, Phase,
                                SupervisorSettings)
from ..analysis.metrics import phase_rms_tip_error, run_record
from ..control.design import build_controller
from ..control.feedback import closed_loop_poles
from ..control.feedforward import feedforward_filters
from ..control.general import GeneralController
from ..control.minimum_phase import PAPER_TIP_PD
from ..control.motor_loop import PAPER_MOTOR_LOOP
from ..control.optimal_filter import optimal_filter_coefficients
from ..errors import FlexarmValueError
from ..model.presets import LBF_IN, load_arm
from ..sim.sensors import Sensors
from ..sim.simulate import SimulationResult, simulate
from .claims import Claim, evaluate, load_claims

__all__ = ["Run", "Claim", "ExperimentOutput", "run_experiment", "run_claims", "EXPERIMENTS",
           "MEASUREMENTS", "measure", "judge_outputs", "SINGLE_MASS_RUNS", "SINGLE_MASS_RANGE", "TWO_MASS_RUNS",
           "TWO_MASS_RANGE", "LITERAL", "LAW", "FIXED", "AMPLIFIER_100A", "NO_FRICTION", "phase2_end", "supervisor_switches"]

#: Variants of a run (``Run.variant``): the paper's four-phase scheme with the feedforward
#: sent to the inner loop unchanged, and with the retuning law (35)–(36).
LITERAL = "literal, no preview"
LAW = "law (35)-(36)"
#: Variant: flexarm's own four phases (its defaults: the planned return, the fitted rest
#: test, its estimator), not the paper's (:data:`PAPER_ESTIMATION`).
FIXED = "flexarm's four phases"
#: Changes of the simulated arm (``Run.plant``), to find what causes phase 2's swings:
#: a 100 A amplifier (the design's and the arm's: nothing saturates), and an arm without
#: Coulomb friction (the controller as designed, its friction compensation included).
AMPLIFIER_100A = "100 A amplifier"
NO_FRICTION = "no Coulomb friction"
NOMINAL_KG = 0.054
#: Payloads within this of each other are the same run's [kg].
SAME_PAYLOAD = 1e-9
#: The conclusions' payload range, 1/3 to 3 times the nominal 54 g (no figure).
RANGE_KG = (0.018, 0.030, 0.090, 0.162)
#: 6.2.3: "variations of the payload between 30 grams and 160 grams" (plus the nominal).
RETUNE_RANGE_KG = (0.030, 0.054, 0.090, 0.133, 0.160)
#: The conclusions' estimate error the tip still follows through.
ESTIMATE_ERROR = 0.10


@dataclass(frozen=True)
class Run:
    """One simulated run of an experiment.

    ``variant``: ``""`` (the experiment's controller), :data:`LITERAL`, :data:`LAW`, or
    ``"tuned for … g"`` (a nominal controller designed for ``design_kg`` instead of the
    nominal tip mass: the state an estimate ``design_kg`` leaves the loop in), or
    :data:`FIXED`. ``plant``: ``""`` (the arm of the experiment), :data:`AMPLIFIER_100A`
    or :data:`NO_FRICTION`.
    """

    figure: int | None
    payload_kg: float
    controller: str
    variant: str = ""
    design_kg: float | None = None
    plant: str = ""

    @property
    def label(self) -> str:
        """The run record's ``controller`` field."""
        return ", ".join(part for part in (self.controller, self.variant, self.plant) if part)


@dataclass
class ExperimentOutput:
    """Results, run records and claims of one experiment (one seed)."""

    experiment: str
    seed: int = 0
    results: list[tuple[Run, SimulationResult]] = field(default_factory=list)
    records: list[dict] = field(default_factory=list)
    claims: list[Claim] = field(default_factory=list)
    #: The supervisor's switches of every run, ``(time, from, to, reason, reason code)``
    #: (codes of :mod:`flexarm.adapt.supervisor`: ``BACK_AT_REST``, ``RETURN_TIMED_OUT``,
    #: …), in the order of ``results`` (empty for a controller without phases).
    transitions: list[tuple] = field(default_factory=list)

    def result(self, figure: int | None, controller: str,
               payload_kg: float | None = None) -> SimulationResult:
        for run, result in self.results:
            if run.figure == figure and run.label == controller and (
                    payload_kg is None or abs(run.payload_kg - payload_kg) < SAME_PAYLOAD):
                return result
        raise KeyError((figure, controller, payload_kg))

    def switches(self, figure: int | None, controller: str, payload_kg: float | None = None) -> tuple:
        """The supervisor's transitions of the run :meth:`result` finds."""
        wanted = self.result(figure, controller, payload_kg)
        for (_, result), transitions in zip(self.results, self.transitions, strict=True):
            if result is wanted:
                return transitions
        raise KeyError((figure, controller, payload_kg))

    def record(self, figure: int | None, controller: str, payload_kg: float | None = None) -> dict:
        for rec in self.records:
            if rec["figure"] == figure and rec["controller"] == controller and (
                    payload_kg is None or abs(rec["payload_kg"] - payload_kg) < SAME_PAYLOAD):
                return rec
        raise KeyError((figure, controller, payload_kg))

    def extra_records(self, controller: str) -> list[dict]:
        """Records of the runs without a figure with this ``controller`` label, the
        nominal payload excluded."""
        return [r for r in self.records if r["figure"] is None and r["controller"] == controller
                and abs(r["payload_kg"] - NOMINAL_KG) > SAME_PAYLOAD]


def _estimate_error_runs(payload: float) -> tuple[Run, ...]:
    return tuple(Run(None, payload, "nominal", f"tuned for {payload * f * 1e3:.4g} g", payload * f)
                 for f in (1 - ESTIMATE_ERROR, 1 + ESTIMATE_ERROR))


SINGLE_MASS_RUNS = (
    Run(11, 0.054, "nominal"),
    Run(12, 0.054, "adaptive"),
    Run(13, 0.142, "nominal"),
    Run(13, 0.142, "adaptive"),
    Run(14, 0.01573, "nominal"),
    Run(14, 0.01573, "adaptive"),
)

#: The payload range (no figure), both controllers, and a 10 % estimate error.
SINGLE_MASS_RANGE = (tuple(Run(None, m, c) for m in RANGE_KG for c in ("adaptive", "nominal"))
                     + _estimate_error_runs(0.054))

TWO_MASS_RUNS = (
    Run(17, 0.054, "adaptive"),      # Fig. 18 shows the motor of the same run
    Run(None, 0.054, "nominal"),
    Run(19, 0.133, "adaptive"),
    Run(20, 0.133, "nominal"),
    # phase 2 of flexarm's own four phases, and what makes the paper's swing at 133 g
    Run(None, 0.054, "adaptive", FIXED),
    Run(None, 0.133, "adaptive", FIXED),
    Run(None, 0.133, "adaptive", plant=AMPLIFIER_100A),
    Run(None, 0.133, "adaptive", plant=NO_FRICTION),
)

#: The payload range (no figure), both controllers; the literal scheme and the law
#: (35)–(36); a 10 % estimate error.
TWO_MASS_RANGE = (tuple(Run(None, m, c) for m in RANGE_KG for c in ("adaptive", "nominal"))
                  + (Run(None, 0.054, "adaptive", LITERAL),)
                  + tuple(Run(None, m, "adaptive", LAW) for m in (0.030, 0.090, 0.133, 0.162))
                  + _estimate_error_runs(0.133))

Progress = Callable[[int, int, str], None]

#: The paper's estimation (section 6): (19) on the single-mass arm, (18) on the two-mass
#: arm, each relation solved for the mass and the estimate released at the end of the
#: identification (0.15 s) whatever its spread, the measured angles unfiltered and the
#: retuned gain unlimited, the two-mass feedback retuned by pole placement (our
#: departure from (35)–(36), which is unstable at several payloads), phase 2 the paper's
#: step of the reference with the feedback on backward differences (17), not the planned
#: return, and its rest test (every mass within 5 mrad for 0.1 s, or 3 s), not the fitted
#: one — not flexarm's defaults (docs/estimation.md, docs/single-move.md).
PAPER_ESTIMATION = {
    "single-mass": {"estimator": "double-integration", "regression": "mass", "max_uncertainty": 0.0,
                    "release_after": 0.15, "measurement_filter": None, "noise_budget": None},
    "two-mass": {"estimator": "acceleration", "regression": "mass", "max_uncertainty": 0.0,
                 "release_after": 0.15, "measurement_filter": None, "noise_budget": None,
                 "retune": "poles",
                 "supervisor": SupervisorSettings(planned_return=False, rest_test="window",
                                                  rest_periods=0.0, return_timeout=3.0)},
}


def _literal(controller: GeneralController) -> GeneralController:
    """``controller`` with the feedforward sent to the inner loop unchanged (the paper's
    scheme: ``motor_loop_preview=None``), everything else as built."""
    literal = GeneralController(
        controller.arm, controller.profile, controller.motor_loop, controller.feedback,
        start=controller.start, outer_ratio=controller.outer_ratio, adaptive=controller.adaptive,
        estimator=controller.estimator, retune_method=controller.retune_method,
        supervisor=controller.settings, target_poles=controller.target_poles,
        safety=controller.safety, measurement_filter=controller.measurement_filter.cutoff,
        motor_loop_preview=None)
    if not math.isclose(literal.horizon, controller.horizon):
        raise RuntimeError("literal controller: its horizon differs from the built one's")
    return literal


def _plant(arm, plant: str):
    """``arm`` changed as ``Run.plant`` says."""
    if plant == AMPLIFIER_100A:
        return arm.with_motor(dataclasses.replace(arm.motor, current_limit=100.0))
    if plant == NO_FRICTION:
        return arm.with_motor(arm.motor.with_friction_scale(0.0))
    if plant:
        raise FlexarmValueError(f"Run.plant: expected '', {AMPLIFIER_100A!r} or {NO_FRICTION!r}, "
                                f"got {plant!r}")
    return arm


def _controller(arm_name: str, run: Run):
    nominal = load_arm(arm_name)
    options = {} if run.variant == FIXED else dict(PAPER_ESTIMATION[arm_name])
    if run.variant == LAW:
        options["retune"] = "law"
    design = nominal if run.design_kg is None else nominal.with_tip_mass(run.design_kg)
    if run.plant == AMPLIFIER_100A:       # the controller's own limit too
        design = _plant(design, run.plant)
    controller = build_controller(design, run.controller, **options)
    return _literal(controller) if run.variant == LITERAL else controller


def _simulate_runs(arm_name: str, runs, *, seed: int, sensors: Sensors | None,
                   progress: Progress | None, output: ExperimentOutput) -> None:
    """Simulate ``runs``; every run lasts as long as the longest horizon of the paper's
    controllers, so all runs are judged over the same time (flexarm's own four phases,
    :data:`FIXED`, too: its horizon covers its worst case, its phase 2 ends long before)."""
    nominal = load_arm(arm_name)
    controllers = [_controller(arm_name, run) for run in runs]
    duration = max(c.horizon for c, run in zip(controllers, runs) if run.variant != FIXED)
    for index, (run, controller) in enumerate(zip(runs, controllers)):
        if progress is not None:
            progress(index, len(runs), f"{arm_name}: {run.label} controller, payload "
                                       f"{run.payload_kg * 1e3:g} g, seed {seed}")
        result = simulate(_plant(nominal.with_tip_mass(run.payload_kg), run.plant), controller,
                          seed=seed, sensors=sensors, duration=duration)
        output.results.append((run, result))
        output.transitions.append(supervisor_switches(controller))
        output.records.append(run_record(result, experiment=arm_name, figure=run.figure,
                                         controller=run.label))


def supervisor_switches(controller) -> tuple:
    """The supervisor's transitions of ``controller``'s last run, each
    ``(time, from, to, reason, reason code)`` (``()`` without a supervisor)."""
    supervisor = getattr(controller, "supervisor", None)
    if supervisor is None:
        return ()
    rows = supervisor.transitions
    codes = supervisor.state[FIRST_ROW + 3:FIRST_ROW + 4 * len(rows):4]
    return tuple((*row, int(code)) for row, code in zip(rows, codes, strict=True))


def phase2_end(transitions) -> int | None:
    """How phase 2 (``RETURN``) ended in ``transitions`` (:attr:`ExperimentOutput.transitions`
    of one run): ``BACK_AT_REST``, ``RETURN_TIMED_OUT``, or ``None`` (it never ended)."""
    ends = [row[4] for row in transitions if row[1] == Phase.RETURN]
    return ends[-1] if ends else None


# -- measurements (each returns the named values the claims table judges) -----------------
class NoRuns(LookupError):
    """The output lacks the runs a measurement needs (an experiment run without its
    range runs): the rows using it are left out."""


def _move(result: SimulationResult) -> float:
    """The tip reference's travel [rad]."""
    return float(np.ptp(result.tip_reference))


def _pct(value: float, move: float) -> float:
    return 100.0 * value / move


def _grams(masses: Iterable[float]) -> str:
    masses = list(masses)
    return ", ".join(f"{m * 1e3:.4g}" for m in masses) + " g" if masses else "none"


def tip_transfer_function(output: ExperimentOutput) -> dict:
    """(25): coefficients of the single-mass tip transfer function, its RHP zeros."""
    arm = load_arm("single-mass")
    tf = arm.tip_transfer_function()
    num = np.trim_zeros(np.asarray(tf.num[0][0], float), "f")
    den = np.asarray(tf.den[0][0], float)
    if num.size != 1 or den.size != 3 or den[1] != 0.0:
        raise RuntimeError(f"(25): expected k/(a s^2 + c), got {tf}")
    zeros = np.roots(num) if num.size > 1 else np.array([])
    return {"num": float(num[0]), "den2": float(den[0]), "den0": float(den[2]),
            "rhp_zeros": float(np.sum(zeros.real >= 0))}


def friction(output: ExperimentOutput) -> dict:
    """6.1: Coulomb friction as motor current and as beam deflection (via C of (23))."""
    arm = load_arm("single-mass")
    motor = arm.motor
    return {"current_A": motor.coulomb_friction / motor.torque_constant,
            "torque_lbin": motor.coulomb_friction / LBF_IN,
            "deflection_deg": math.degrees(motor.coulomb_friction / arm.beam.coupling_motor)}


@lru_cache(maxsize=1)
def _motor_loop_design():
    from ..control.motor_loop_design import design_motor_loop

    return design_motor_loop(load_arm("single-mass").motor)


def _step_metrics(loop, period: float) -> tuple[float, float]:
    """Overshoot [%] and 1 % settling time [ms] of the linear step response of ``loop``."""
    t = np.arange(0, 0.3, period)
    step = np.asarray(control.step_response(loop, T=t).outputs).ravel()
    outside = np.nonzero(np.abs(step - 1.0) > 0.01)[0]
    settling = (outside[-1] + 1) * period if outside.size else 0.0
    return 100.0 * (step.max() - 1.0), 1e3 * settling


def inner_loop(output: ExperimentOutput) -> dict:
    """6.1.1: the paper's A(z), B(z) (linear step; the settling-time criterion under
    saturation) and the best our optimiser finds on the same criterion."""
    arm = load_arm("single-mass")
    overshoot, settling = _step_metrics(PAPER_MOTOR_LOOP.closed_loop(arm), PAPER_MOTOR_LOOP.period)
    ours = _motor_loop_design()
    d = ours.design
    return {"paper_linear_overshoot_pct": overshoot, "paper_linear_settling_ms": settling,
            "paper_settling_ms": 1e3 * max(ours.paper_settling_times),
            "paper_overshoot_pct": 100.0 * max(ours.paper_overshoots),
            "best_settling_ms": 1e3 * max(ours.settling_times),
            "best_overshoot_pct": 100.0 * max(ours.overshoots),
            "best_a0": d.a0, "best_a1": d.a1, "best_b0": d.b0, "best_b1": d.b1}


def tip_pd(output: ExperimentOutput, *, gc: control.TransferFunction | None = None,
           period: float = 0.003) -> dict:
    """6.1.2, (27): the controller's ``Gc(z)`` (default: the one the experiments run)
    mapped back by the inverse Tustin map ``s = (2/T)(z − 1)/(z + 1)`` to an analog lead
    ``Kp (1 + Td s)/(1 + τ s)``; the poles of that analog PD on the rigid body (8),
    ``τ s³ + s² + Kp Td s + Kp``, beside those of the sampled loop — (8) discretised
    exactly with a zero-order hold, ``T² (z + 1)/(2 (z − 1)²)``, closed by ``Gc(z)`` —
    mapped by ``s = ln z / T``."""
    gc = PAPER_TIP_PD.discrete(period) if gc is None else gc
    b = np.asarray(gc.num[0][0], float)
    a = np.asarray(gc.den[0][0], float)
    gain, zero, pole = b[0] / a[0], -b[1] / b[0], -a[1] / a[0]
    s_zero = 2.0 / period * (zero - 1.0) / (zero + 1.0)
    s_pole = 2.0 / period * (pole - 1.0) / (pole + 1.0)
    kp = gain * (1.0 - zero) / (1.0 - pole)
    td, tau = -1.0 / s_zero, -1.0 / s_pole
    analog = np.roots([tau, 1.0, kp * td, kp])
    # 1 + Gc G = 0: 2 (z − 1)² (z − pole) + T² gain (z + 1)(z − zero) = 0
    sampled = np.polyadd(2.0 * np.polymul(np.polymul([1, -1], [1, -1]), [1, -pole]),
                         period**2 * gain * np.polymul([1, 1], [1, -zero]))
    z = np.roots(sampled)
    deviation = pole_deviation(np.log(z.astype(complex)) / period, analog)
    return {"gain": gain, "zero": zero, "pole": pole, "kp": kp, "td": td, "tau": tau,
            "lead": bool(gain > 0 and 0.0 < pole < zero < 1.0),
            "max_abs_z": float(np.abs(z).max()), "pole_deviation_pct": 100.0 * float(deviation.max())}


def _tracking(record: dict, move: float) -> dict:
    return {"rms_mrad": 1e3 * record["rms_tip_error_rad"], "max_mrad": 1e3 * record["max_tip_error_rad"],
            "max_pct": _pct(record["max_tip_error_rad"], move), "stable": record["stable"]}


def fig11(output: ExperimentOutput) -> dict:
    return _tracking(output.record(11, "nominal"), _move(output.result(11, "nominal")))


def fig12(output: ExperimentOutput) -> dict:
    adaptive, nominal = output.record(12, "adaptive"), output.record(11, "nominal")
    values = _tracking(adaptive, _move(output.result(12, "adaptive")))
    values["rms_ratio"] = adaptive["rms_tip_error_rad"] / nominal["rms_tip_error_rad"]
    values["estimate_g"] = 1e3 * adaptive["payload_estimate_kg"]
    return values


def fig13(output: ExperimentOutput) -> dict:
    n, a = output.record(13, "nominal"), output.record(13, "adaptive")
    return {"adaptive_rms_mrad": 1e3 * a["rms_tip_error_rad"], "nominal_rms_mrad": 1e3 * n["rms_tip_error_rad"],
            "rms_ratio": a["rms_tip_error_rad"] / n["rms_tip_error_rad"], "adaptive_stable": a["stable"],
            "estimate_g": 1e3 * a["payload_estimate_kg"]}


def fig14(output: ExperimentOutput) -> dict:
    n, a = output.record(14, "nominal"), output.record(14, "adaptive")
    return {"nominal_stable": n["stable"], "nominal_max_rad": n["max_tip_error_rad"],
            "adaptive_stable": a["stable"],
            "adaptive_max_pct": _pct(a["max_tip_error_rad"], _move(output.result(14, "adaptive"))),
            "estimate_g": 1e3 * a["payload_estimate_kg"]}


def range_adaptive(output: ExperimentOutput) -> dict:
    records = output.extra_records("adaptive")
    if not records:
        raise NoRuns("no range runs")
    move = _move(output.results[0][1])
    worst = max(records, key=lambda r: r["max_tip_error_rad"])
    return {"all_stable": all(r["stable"] for r in records),
            "worst_max_pct": _pct(worst["max_tip_error_rad"], move), "worst_mass_g": 1e3 * worst["payload_kg"]}


def range_nominal(output: ExperimentOutput) -> dict:
    records = output.extra_records("nominal")
    if not records:
        raise NoRuns("no range runs")
    unstable = [r["payload_kg"] for r in records if not r["stable"]]
    return {"n_unstable": len(unstable), "unstable_g": _grams(unstable),
            "stable_g": _grams(r["payload_kg"] for r in records if r["stable"])}


def _estimate_errors(output: ExperimentOutput) -> dict:
    records = [r for r in output.records if r["controller"] == "adaptive"]
    errors = [(100.0 * (r["payload_estimate_kg"] / r["payload_kg"] - 1.0), r["payload_kg"]) for r in records]
    worst, mass = max(errors, key=lambda e: abs(e[0]))
    return {"worst_error_pct": worst, "worst_abs_error_pct": abs(worst), "worst_mass_g": 1e3 * mass}


def estimates(output: ExperimentOutput) -> dict:
    return _estimate_errors(output)


def _move_rms(result: SimulationResult) -> float:
    """RMS tip error [rad] over the move: phase 3 of a four-phase controller (as Figs.
    19–20 are judged), else the whole run."""
    if "phase" in result.signals:
        return phase_rms_tip_error(result)
    return float(np.sqrt(np.mean(result.tip_error**2)))


def estimate_error(output: ExperimentOutput) -> dict:
    """Nominal controllers tuned for the nominal tip mass ×(1 ∓ 10 %), on the nominal
    (single-mass) or 133 g (two-mass) arm: peak tip error over the evaluation window, RMS
    over the move."""
    runs = [(run, result, rec) for (run, result), rec in zip(output.results, output.records)
            if run.design_kg is not None]
    if not runs:
        raise NoRuns("no estimate-error runs")
    (low_run, low_result, low), (high_run, high_result, high) = sorted(runs, key=lambda x: x[0].design_kg)
    move = _move(output.results[0][1])
    values = {"low_g": 1e3 * low_run.design_kg, "high_g": 1e3 * high_run.design_kg,
              "all_stable": low["stable"] and high["stable"]}
    for name, result, rec in (("low", low_result, low), ("high", high_result, high)):
        values[f"{name}_max_pct"] = _pct(rec["max_tip_error_rad"], move)
        values[f"{name}_rms_pct"] = _pct(_move_rms(result), move)
    values["worst_max_pct"] = max(values["low_max_pct"], values["high_max_pct"])
    values["worst_rms_pct"] = max(values["low_rms_pct"], values["high_rms_pct"])
    return values


def two_mass_model(output: ExperimentOutput) -> dict:
    arm = load_arm("two-mass")
    w = arm.natural_frequencies()
    zeros = arm.non_minimum_phase_zeros()
    return {"w1": float(w[0]), "w2": float(w[1]), "n_rhp_zeros": float(zeros.size),
            "zero": float(zeros[0]) if zeros.size else math.nan}


def two_mass_feedforward(output: ExperimentOutput) -> dict:
    """(32)–(33): Q(s) and the numerators over N̄'s leading coefficient, scaled by the
    paper's gain 0.6697676; (33) per lb (the paper's unit: 0.12136 lb = 54 g)."""
    arm = load_arm("two-mass")
    q0, q1, q2 = optimal_filter_coefficients(arm.non_minimum_phase_zeros())
    filters = feedforward_filters(arm)
    lead = filters.mirrored[0]
    free = filters.d_free / lead * 0.6697676
    payload = filters.d_payload / lead * (0.054 / 0.12136) * 0.6697676
    return {"q0": q0, "q1": q1, "q2": q2, "free2": free[0], "free0": free[2],
            "pay2": payload[0], "pay0": payload[2]}


def two_mass_feedback(output: ExperimentOutput) -> dict:
    ctrl = build_controller(load_arm("two-mass"), "nominal")
    gains = ctrl.feedback.gains
    upper = sorted((p for p in ctrl.feedback.poles if p.imag > 0), key=abs)
    values = {f"g{i + 1}": float(g) for i, g in enumerate(gains)}
    for i, p in enumerate(upper):
        values[f"p{i + 1}_re"], values[f"p{i + 1}_im"] = float(p.real), float(p.imag)
    return values


def fig15(output: ExperimentOutput) -> dict:
    ff = build_controller(load_arm("two-mass"), "nominal").feedforward
    ref = ff.tip_reference
    move = ff.profile.distance
    reached = np.nonzero(ref - ref[0] >= 0.99 * move)[0]
    return {"dip_mrad": 1e3 * float(ref.min() - ref[0]), "move_mrad": 1e3 * move,
            "t99_s": float(ff.times[reached[0]] - ff.times[0]) if reached.size else math.inf}


def _swings(signal: np.ndarray, threshold: float) -> int:
    """Reversals of ``signal``: times it turns back by more than ``threshold`` from its
    running extreme (a hysteresis count: noise below ``threshold`` is no swing)."""
    if signal.size == 0:
        return 0
    count, direction, extreme = 0, 0, float(signal[0])
    for x in map(float, signal[1:]):
        if direction == 0:
            if abs(x - extreme) > threshold:
                direction, extreme = (1 if x > extreme else -1), x
        elif direction * (x - extreme) > 0:
            extreme = x
        elif abs(x - extreme) > threshold:
            count, direction, extreme = count + 1, -direction, x
    return count


def _phase_stats(result: SimulationResult, phase: int) -> dict:
    inside = result.signals["phase"] == phase
    saturated = np.abs(result.current[inside]) >= result.arm.motor.current_limit - 1e-9
    return {"s": float(inside.sum() * result.period), "saturated_ms": 1e3 * float(saturated.sum()) * result.period,
            "swings": float(_swings(result.tip_angle[inside], 2e-3)),
            "peak_A": float(np.abs(result.current[inside]).max()) if inside.any() else 0.0}


def _four_phases(output: ExperimentOutput, figure: int | None, controller: str, payload_kg: float) -> dict:
    """Every phase's statistics of one four-phase run, and how its phase 2 ended:
    ``at_rest`` only if the supervisor found the arm back at rest (a phase 2 ended by the
    return timeout is not the paper's phase 2: its length and swings are the timeout's);
    ``end``, that said in words."""
    result = output.result(figure, controller, payload_kg)
    stats = {k: _phase_stats(result, k) for k in (1, 2, 3, 4)}
    end = phase2_end(output.switches(figure, controller, payload_kg))
    stats["at_rest"] = end == BACK_AT_REST
    stats["end"] = ("at rest" if end == BACK_AT_REST
                    else "timed out: not measurable" if end == RETURN_TIMED_OUT
                    else "never ended: not measurable")
    return stats


def _longest(s54: dict, s133: dict) -> tuple[float, float]:
    """Phases 1 and 3 at most [s], and the shorter phase 2 over that."""
    other = max(s[k]["s"] for s in (s54, s133) for k in (1, 3))
    return other, min(s54[2]["s"], s133[2]["s"]) / other


def phases(output: ExperimentOutput) -> dict:
    """6.2.3: the four phases of the 54 g (Fig. 17) and 133 g (Fig. 19) adaptive runs of
    the paper's scheme; the same two runs of flexarm's four phases (:data:`FIXED`); and
    the 133 g run of the paper's scheme with a 100 A amplifier and without Coulomb
    friction (what makes phase 2 swing)."""
    r54 = output.result(17, "adaptive")
    s54 = _four_phases(output, 17, "adaptive", 0.054)
    s133 = _four_phases(output, 19, "adaptive", 0.133)
    f54 = _four_phases(output, None, f"adaptive, {FIXED}", 0.054)
    f133 = _four_phases(output, None, f"adaptive, {FIXED}", 0.133)
    amp = _four_phases(output, None, f"adaptive, {AMPLIFIER_100A}", 0.133)
    free = _four_phases(output, None, f"adaptive, {NO_FRICTION}", 0.133)
    other, ratio = _longest(s54, s133)
    fixed_other, fixed_ratio = _longest(f54, f133)
    in_phase1 = r54.signals["phase"] == 1
    return {"phase1_dip_mrad": 1e3 * float(r54.tip_angle[in_phase1].min() - r54.tip_angle[0]),
            "phase2_s": s54[2]["s"], "phase2_133_s": s133[2]["s"], "other_s": other,
            "phase2_ratio": ratio, "phase2_at_rest": s54["at_rest"] and s133["at_rest"],
            "phase2_54_end": s54["end"], "phase2_133_end": s133["end"],
            "phase2_133_at_rest": s133["at_rest"],
            "phase2_saturated_ms": s133[2]["saturated_ms"], "phase2_swings": s133[2]["swings"],
            "phase4_saturated_ms": s133[4]["saturated_ms"], "phase4_swings": s133[4]["swings"],
            "fixed_54_end": f54["end"], "fixed_133_end": f133["end"], "fixed_other_s": fixed_other,
            "fixed_phase2_s": f54[2]["s"], "fixed_phase2_133_s": f133[2]["s"],
            "fixed_ratio": fixed_ratio, "fixed_at_rest": f54["at_rest"] and f133["at_rest"],
            "fixed_saturated_ms": f133[2]["saturated_ms"], "fixed_swings": f133[2]["swings"],
            "amp100_saturated_ms": amp[2]["saturated_ms"], "amp100_swings": amp[2]["swings"],
            "amp100_peak_A": max(amp[k]["peak_A"] for k in (1, 2, 3, 4)), "amp100_end": amp["end"],
            "nofriction_swings": free[2]["swings"], "nofriction_end": free["end"],
            "nofriction_phase2_s": free[2]["s"], "amp100_phase2_s": amp[2]["s"],
            "nofriction_at_rest": free["at_rest"],
            "final_mrad": 1e3 * max(output.record(17, "adaptive")["final_tip_error_rad"],
                                     output.record(19, "adaptive")["final_tip_error_rad"])}


def _retuned_deviation(method: str) -> tuple[float, list[float]]:
    """Worst pole deviation [%] over :data:`RETUNE_RANGE_KG`, and the masses where the
    retuned loop (14) is unstable."""
    arm = load_arm("two-mass")
    feedback = build_controller(arm, "nominal").feedback
    worst, unstable = 0.0, []
    for mass in RETUNE_RANGE_KG:
        poles = closed_loop_poles(arm.with_tip_mass(mass), retune(arm, feedback.gains, mass, method=method))
        worst = max(worst, 100.0 * float(pole_deviation(poles, feedback.poles).max()))
        if np.any(poles.real >= 0):
            unstable.append(mass)
    return worst, unstable


def retune_law(output: ExperimentOutput) -> dict:
    worst, unstable = _retuned_deviation("law")
    records = output.extra_records(f"adaptive, {LAW}")
    if not records:
        raise NoRuns("no runs with the law")
    sim_unstable = [r["payload_kg"] for r in records if not r["stable"]]
    return {"worst_pct": worst, "linear_unstable_g": _grams(unstable), "n_sim_unstable": len(sim_unstable),
            "sim_unstable_g": _grams(sim_unstable),
            "sim_worst_max_rad": max(r["max_tip_error_rad"] for r in records)}


def retune_poles(output: ExperimentOutput) -> dict:
    worst, unstable = _retuned_deviation("poles")
    return {"worst_pct": worst, "n_unstable": len(unstable)}


def two_mass_estimates(output: ExperimentOutput) -> dict:
    e54 = output.record(17, "adaptive")["payload_estimate_kg"]
    e133 = output.record(19, "adaptive")["payload_estimate_kg"]
    return {"estimate54_g": 1e3 * e54, "estimate133_g": 1e3 * e133,
            "paper54_pct": 100.0 * (e54 / 0.058 - 1.0), "paper133_pct": 100.0 * (e133 / 0.120 - 1.0),
            **_estimate_errors(output)}


def fig19_20(output: ExperimentOutput) -> dict:
    tuned = phase_rms_tip_error(output.result(19, "adaptive"))
    nominal = phase_rms_tip_error(output.result(20, "nominal"))
    move = _move(output.result(19, "adaptive"))
    return {"tuned_rms_mrad": 1e3 * tuned, "tuned_rms_pct": _pct(tuned, move),
            "nominal_rms_mrad": 1e3 * nominal, "nominal_over_tuned": nominal / tuned}


def motor_tracking(result: SimulationResult, phase: int = 3) -> dict:
    """The tip loop's motor trajectory ``θ̂mr`` minus the motor angle over ``phase``:
    RMS, peak and the trajectory's travel [rad]."""
    inside = result.signals["phase"] == phase
    wanted = result.signals["motor_feedforward"][inside]
    lag = wanted - result.motor_angle[inside]
    return {"rms": float(np.sqrt(np.mean(lag**2))), "max": float(np.abs(lag).max()),
            "travel": float(np.ptp(wanted))}


def fig18(output: ExperimentOutput) -> dict:
    try:
        literal = output.result(None, f"adaptive, {LITERAL}")
    except KeyError:
        raise NoRuns("no run of the literal scheme") from None
    values = {}
    for name, result in (("preview", output.result(17, "adaptive")), ("literal", literal)):
        m = motor_tracking(result)
        values.update({f"{name}_rms_mrad": 1e3 * m["rms"], f"{name}_max_mrad": 1e3 * m["max"],
                       f"{name}_travel_mrad": 1e3 * m["travel"], f"{name}_pct": _pct(m["rms"], m["travel"])})
    return values


#: The measurement functions the claims table names (``measure``).
MEASUREMENTS: dict[str, Callable[[ExperimentOutput], dict]] = {
    f.__name__: f for f in (
        tip_transfer_function, friction, inner_loop, tip_pd, fig11, fig12, fig13, fig14,
        range_adaptive, range_nominal, estimates, estimate_error, two_mass_model,
        two_mass_feedforward, two_mass_feedback, fig15, phases, retune_law, retune_poles,
        two_mass_estimates, fig19_20, fig18)}


def measure(output: ExperimentOutput) -> dict[str, dict]:
    """The values of every claim row of ``output``'s experiment, ``{claim id: values}``.
    Rows whose runs ``output`` lacks (an experiment run without its range runs) are left
    out."""
    values, cache = {}, {}
    for spec in load_claims():
        if spec.experiment != output.experiment:
            continue
        if spec.measure not in cache:
            try:
                cache[spec.measure] = MEASUREMENTS[spec.measure](output)
            except NoRuns:
                cache[spec.measure] = None
        if cache[spec.measure] is not None:
            values[spec.id] = cache[spec.measure]
    return values


def judge_outputs(outputs: list[ExperimentOutput]) -> list[Claim]:
    """The claims of one experiment judged on its outputs for several seeds."""
    measured = {o.seed: measure(o) for o in outputs}
    claims = []
    for spec in load_claims():
        runs = {seed: values[spec.id] for seed, values in measured.items() if spec.id in values}
        if spec.experiment == outputs[0].experiment and runs:
            claims.append(evaluate(spec, runs))
    return claims


def _run(arm_name: str, runs, *, seed: int, sensors: Sensors | None, progress: Progress | None,
         include_range: bool, extra) -> ExperimentOutput:
    output = ExperimentOutput(arm_name, seed=seed)
    _simulate_runs(arm_name, runs + (extra if include_range else ()), seed=seed, sensors=sensors,
                   progress=progress, output=output)
    output.claims = judge_outputs([output])
    return output


def run_single_mass(*, seed: int = 0, sensors: Sensors | None = None,
                    progress: Progress | None = None, include_range: bool = True) -> ExperimentOutput:
    """Figures 11–14, and (``include_range``) the payload range of the conclusions and a
    10 % estimate error."""
    return _run("single-mass", SINGLE_MASS_RUNS, seed=seed, sensors=sensors, progress=progress,
                include_range=include_range, extra=SINGLE_MASS_RANGE)


def run_two_mass(*, seed: int = 0, sensors: Sensors | None = None,
                 progress: Progress | None = None, include_range: bool = True) -> ExperimentOutput:
    """Figures 17–20 (15–16 need no simulation), and (``include_range``) the payload range,
    the literal scheme, the law (35)–(36) and a 10 % estimate error."""
    return _run("two-mass", TWO_MASS_RUNS, seed=seed, sensors=sensors, progress=progress,
                include_range=include_range, extra=TWO_MASS_RANGE)


EXPERIMENTS = {"single-mass": run_single_mass, "two-mass": run_two_mass}


def run_experiment(name: str, *, seed: int = 0, progress: Progress | None = None) -> ExperimentOutput:
    """Run the named experiment of section 6."""
    return EXPERIMENTS[name](seed=seed, progress=progress)


def run_claims(names: Iterable[str], seeds: Iterable[int], *,
               progress: Progress | None = None) -> tuple[dict[str, list[ExperimentOutput]], list[Claim]]:
    """Run the named experiments for every seed; return their outputs
    (``{name: [output per seed]}``) and the claims judged on all seeds (numbers shown as
    ranges; a verdict holds only if it holds for every seed)."""
    seeds = list(seeds)
    outputs, claims = {}, []
    for name in names:
        outputs[name] = [EXPERIMENTS[name](seed=seed, progress=progress) for seed in seeds]
        claims += judge_outputs(outputs[name])
    return outputs, claims
