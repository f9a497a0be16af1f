"""Sections 6.1 (single-mass arm, Figs. 11–14) and 6.2 (two-mass arm, Figs. 15–20) as
runnable experiments.

Each run simulates the nonlinear plant carrying the *actual* payload with a controller
designed for the *nominal* arm (54 g). The paper's claims are re-checked on our
results and returned as a table of ``Claim`` rows (paper value beside ours).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import control
import numpy as np

from ..adapt.retune import pole_deviation, retune, retuned_poles
from ..analysis.metrics import phase_rms_tip_error, run_record
from ..control.design import build_controller
from ..control.feedback import closed_loop_poles
from ..control.feedforward import feedforward_filters
from ..control.minimum_phase import PAPER_TIP_PD
from ..control.motor_loop import PAPER_MOTOR_LOOP
from ..control.optimal_filter import optimal_filter_coefficients
from ..model.presets import load_arm
from ..sim.sensors import Sensors
from ..sim.simulate import SimulationResult, simulate

__all__ = ["Run", "Claim", "ExperimentOutput", "run_experiment", "EXPERIMENTS",
           "SINGLE_MASS_RUNS", "SINGLE_MASS_RANGE", "TWO_MASS_RUNS", "TWO_MASS_RANGE"]


@dataclass(frozen=True)
class Run:
    """One simulated run of an experiment."""

    figure: int | None
    payload_kg: float
    controller: str


@dataclass(frozen=True)
class Claim:
    """A quantitative or qualitative claim of the paper beside our result."""

    section: str
    claim: str
    paper: str
    ours: str
    holds: bool

    def as_dict(self) -> dict:
        return {"section": self.section, "claim": self.claim, "paper": self.paper,
                "ours": self.ours, "holds": self.holds}


@dataclass
class ExperimentOutput:
    """Results, run records and claims of one experiment."""

    experiment: str
    results: list[tuple[Run, SimulationResult]] = field(default_factory=list)
    records: list[dict] = field(default_factory=list)
    claims: list[Claim] = field(default_factory=list)

    def result(self, figure: int | None, controller: str,
               payload_kg: float | None = None) -> SimulationResult:
        for run, result in self.results:
            if run.figure == figure and run.controller == controller and (
                    payload_kg is None or abs(run.payload_kg - payload_kg) < 1e-9):
                return result
        raise KeyError((figure, controller, payload_kg))

    def record(self, figure: int | None, controller: str, payload_kg: float | None = None) -> dict:
        for rec in self.records:
            if rec["figure"] == figure and rec["controller"] == controller and (
                    payload_kg is None or abs(rec["payload_kg"] - payload_kg) < 1e-9):
                return rec
        raise KeyError((figure, controller, payload_kg))


SINGLE_MASS_RUNS = (
    Run(11, 0.054, "nominal"),
    Run(12, 0.054, "adaptive"),
    Run(13, 0.142, "nominal"),
    Run(13, 0.142, "adaptive"),
    Run(14, 0.01573, "nominal"),
    Run(14, 0.01573, "adaptive"),
)

#: The conclusions' payload range, 1/3 to 3 times the nominal 54 g (no figure).
SINGLE_MASS_RANGE = tuple(Run(None, m, "adaptive") for m in (0.018, 0.030, 0.090, 0.162))

Progress = Callable[[int, int, str], None]

#: The paper's estimation (section 6): (19) on the single-mass arm, (18) on the two-mass
#: arm, each relation solved for the mass and the estimate released at the end of the
#: identification (0.15 s) whatever its spread, the measured angles unfiltered and the
#: retuned gain unlimited, the two-mass feedback retuned by pole placement (our
#: departure from (35)–(36), which is unstable at several payloads) — not flexarm's
#: defaults (docs/estimation.md).
PAPER_ESTIMATION = {
    "single-mass": {"estimator": "double-integration", "regression": "mass", "max_uncertainty": 0.0,
                    "release_after": 0.15, "measurement_filter": None, "noise_budget": None},
    "two-mass": {"estimator": "acceleration", "regression": "mass", "max_uncertainty": 0.0,
                 "release_after": 0.15, "measurement_filter": None, "noise_budget": None,
                 "retune": "poles"},
}


def _simulate_runs(arm_name: str, runs, *, seed: int, sensors: Sensors | None,
                   progress: Progress | None, experiment: str, output: ExperimentOutput,
                   offset: int, total: int) -> None:
    """Simulate ``runs``; every run lasts as long as the longest controller horizon, so
    nominal and adaptive runs are judged over the same time."""
    nominal = load_arm(arm_name)
    duration = max(build_controller(nominal, kind, **PAPER_ESTIMATION[arm_name]).horizon
                   for kind in {r.controller for r in runs})
    for index, run in enumerate(runs):
        label = f"{arm_name}: {run.controller} controller, payload {run.payload_kg * 1e3:g} g"
        if progress is not None:
            progress(offset + index, total, label)
        controller = build_controller(nominal, run.controller, **PAPER_ESTIMATION[arm_name])
        result = simulate(nominal.with_tip_mass(run.payload_kg), controller, seed=seed,
                          sensors=sensors, duration=duration)
        output.results.append((run, result))
        output.records.append(run_record(result, experiment=experiment, figure=run.figure,
                                         controller=run.controller))


def _fmt(value: float, unit: str = "", digits: int = 4) -> str:
    return f"{value:.{digits}g}{(' ' + unit) if unit else ''}"


def _range_claim(output: ExperimentOutput) -> list[Claim]:
    """The conclusions' claim (7) on the adaptive runs without a figure, if any ran."""
    ranged = [r for r in output.records if r["figure"] is None and r["controller"] == "adaptive"]
    if not ranged:
        return []
    ok = all(r["stable"] for r in ranged)
    masses = ", ".join(f"{r['payload_kg'] * 1e3:g}" for r in ranged)
    return [Claim("7", "adaptive control works for payloads from 1/3 to 3 times nominal",
                  "18 g to 162 g", f"stable at {masses} g: {'all' if ok else 'not all'}", ok)]


def single_mass_claims(output: ExperimentOutput) -> list[Claim]:
    """Check the claims of section 6.1 on ``output``."""
    arm = load_arm("single-mass")
    claims = []
    tf = arm.tip_transfer_function()
    num = float(tf.num[0][0][-1])
    den = [float(c) for c in tf.den[0][0]]
    claims.append(Claim("6.1 (25)", "tip transfer function g1(s)", "43.75/(s^2 + 43.75)",
                        f"{num:.6g}/({den[0]:.4g} s^2 + {den[2]:.6g})",
                        abs(num - 43.75) < 1e-9 and abs(den[2] - 43.75) < 1e-9))
    claims.append(Claim("6.1", "g1(s) is minimum phase (scheme 4.1 applies)", "yes",
                        "yes" if arm.is_minimum_phase() else "no", arm.is_minimum_phase()))
    gc = PAPER_TIP_PD.discrete(0.003)
    b = np.asarray(gc.num[0][0], float)
    a = np.asarray(gc.den[0][0], float)
    gain, zero, pole = b[0] / a[0], -b[1] / b[0], -a[1] / a[0]
    claims.append(Claim("6.1.2 (27)", "Gc(z), Tustin image of the analog PD at T = 3 ms",
                        "3281.25 (1 - 0.987 z^-1)/(1 - 0.74 z^-1)",
                        f"{gain:.6g} (1 - {zero:.5g} z^-1)/(1 - {pole:.5g} z^-1)",
                        bool(np.allclose([gain, zero, pole], [3281.25, 0.987, 0.74], rtol=1e-6))))
    loop = PAPER_MOTOR_LOOP.closed_loop(arm)
    step = np.asarray(control.step_response(loop, T=np.arange(0, 0.3, 0.003)).outputs).ravel()
    outside = np.nonzero(np.abs(step - 1.0) > 0.01)[0]
    settling = (outside[-1] + 1) * 0.003 if outside.size else 0.0
    claims.append(Claim("6.1.1", "inner loop A(z)=17.442-2.442/z, B(z)=6.667-5.667/z: fast, "
                        "no overshoot (linear step response, 1 % settling)",
                        "no overshoot; settling time not given",
                        f"overshoot {100 * (step.max() - 1):.1f} %, settles in {settling * 1e3:.0f} ms",
                        bool(step.max() - 1 < 0.005)))
    from ..control.motor_loop_design import design_motor_loop

    ours = design_motor_loop(arm.motor)
    d = ours.design
    claims.append(Claim(
        "6.1.1", "inner loop designed by minimising the 1 % settling time of motor steps "
        "(0.01-0.5 rad) under 3 A saturation, without overshoot",
        "A(z) = 17.442 - 2.442 z^-1, B(z) = 6.667 - 5.667 z^-1",
        f"A(z) = {d.a0:.4g} {d.a1:+.4g} z^-1, B(z) = {d.b0:.4g} {d.b1:+.4g} z^-1: worst settling "
        f"{1e3 * max(ours.settling_times):.0f} ms, overshoot {100 * max(ours.overshoots):.2g} %; "
        f"the paper's: {1e3 * max(ours.paper_settling_times):.0f} ms, "
        f"{100 * max(ours.paper_overshoots):.2g} %",
        max(ours.settling_times) <= max(ours.paper_settling_times) and max(ours.overshoots) <= 1e-3))
    nominal54 = output.record(11, "nominal")
    claims.append(Claim("6.1.3 Fig. 11", "nominal controller tracks at 54 g", "very good response",
                        f"RMS error {_fmt(nominal54['rms_tip_error_rad'] * 1e3, 'mrad', 3)}, "
                        f"stable={nominal54['stable']}", nominal54["stable"]))
    adaptive54 = output.record(12, "adaptive")
    estimate = adaptive54["payload_estimate_kg"]
    claims.append(Claim("6.1.3 Fig. 12 / 7", "payload estimate at 54 g (19), within 10 %",
                        "within 10 % (conclusions)",
                        f"{estimate * 1e3:.2f} g ({100 * (estimate / 0.054 - 1):+.1f} %)",
                        abs(estimate / 0.054 - 1) <= 0.10))
    n142, a142 = output.record(13, "nominal"), output.record(13, "adaptive")
    claims.append(Claim("6.1.3 Fig. 13", "at 142 g the adaptive controller tracks better",
                        "adaptive better than nominal",
                        f"RMS {_fmt(a142['rms_tip_error_rad'] * 1e3, 'mrad', 3)} vs "
                        f"{_fmt(n142['rms_tip_error_rad'] * 1e3, 'mrad', 3)} nominal; estimate "
                        f"{a142['payload_estimate_kg'] * 1e3:.1f} g",
                        a142["stable"] and a142["rms_tip_error_rad"] < n142["rms_tip_error_rad"]))
    n15, a15 = output.record(14, "nominal"), output.record(14, "adaptive")
    claims.append(Claim("6.1.3 Fig. 14", "at 15.73 g the nominal controller is unstable, the "
                        "adaptive one is not", "nominal unstable; adaptive tracks",
                        f"nominal stable={n15['stable']} (max error "
                        f"{_fmt(n15['max_tip_error_rad'], 'rad', 3)}); adaptive stable={a15['stable']} "
                        f"(RMS {_fmt(a15['rms_tip_error_rad'] * 1e3, 'mrad', 3)})",
                        (not n15["stable"]) and a15["stable"]))
    claims.extend(_range_claim(output))
    return claims


def run_single_mass(*, seed: int = 0, sensors: Sensors | None = None,
                    progress: Progress | None = None, include_range: bool = True) -> ExperimentOutput:
    """Figures 11–14 (and the payload-range check of the conclusions)."""
    output = ExperimentOutput("single-mass")
    runs = SINGLE_MASS_RUNS + (SINGLE_MASS_RANGE if include_range else ())
    _simulate_runs("single-mass", runs, seed=seed, sensors=sensors, progress=progress,
                   experiment="single-mass", output=output, offset=0, total=len(runs))
    output.claims = single_mass_claims(output)
    return output


TWO_MASS_RUNS = (
    Run(17, 0.054, "adaptive"),      # Fig. 18 shows the motor of the same run
    Run(None, 0.054, "nominal"),
    Run(19, 0.133, "adaptive"),
    Run(20, 0.133, "nominal"),
)

#: 1/3 to 3 times the nominal 54 g, both controllers (no figure).
TWO_MASS_RANGE = tuple(Run(None, m, c) for m in (0.018, 0.030, 0.090, 0.162)
                       for c in ("adaptive", "nominal"))


def _poles_text(poles) -> str:
    upper = sorted((p for p in poles if p.imag >= 0), key=abs)
    return ", ".join(f"{p.real:.3f} ± {p.imag:.3f}j" for p in upper)


def two_mass_claims(output: ExperimentOutput) -> list[Claim]:
    """Check the claims of section 6.2 on ``output``."""
    arm = load_arm("two-mass")
    claims = []
    freqs = arm.natural_frequencies()
    claims.append(Claim("6.2", "natural frequencies of the beam", "6.014, 40.0116 rad/s",
                        f"{freqs[0]:.4f}, {freqs[1]:.4f} rad/s",
                        bool(np.allclose(freqs, [6.014, 40.0116], rtol=1e-4))))
    zero = arm.non_minimum_phase_zeros()
    claims.append(Claim("6.2 (31)", "non-minimum-phase tip zero", "35.683",
                        ", ".join(f"{z:.4f}" for z in zero),
                        zero.size == 1 and abs(zero[0] - 35.683) < 1e-3))
    q0, q1, q2 = optimal_filter_coefficients(zero)
    claims.append(Claim("6.2.2 (32)-(33)", "optimal filter factor Q(s)",
                        "1 + 0.05605 s + 0.00157075 s^2",
                        f"{q0:.6g} + {q1:.6g} s + {q2:.6g} s^2",
                        bool(np.allclose([q0, q1, q2], [1, 0.05605, 0.00157075], rtol=1e-4))))
    filters = feedforward_filters(arm)
    lead = filters.mirrored[0]
    free = filters.d_free / lead
    payload = filters.d_payload / lead * (0.054 / 0.12136)  # per kg → per lb (paper units)
    paper_free = np.array([2.6791, 852.81575]) / 0.6697676
    paper_payload = np.array([0.12136, 176.6032]) / 0.6697676
    claims.append(Claim("6.2.2 (32)", "payload-free feedforward numerator over N̄'s gain",
                        f"{paper_free[0]:.5f} s^2 + {paper_free[1]:.5f}",
                        f"{free[0]:.5f} s^2 + {free[2]:.5f}",
                        bool(np.allclose([free[0], free[2]], paper_free, rtol=2e-5))))
    claims.append(Claim("6.2.2 (33)", "payload feedforward numerator (per lb) over N̄'s gain",
                        f"s^2 ({paper_payload[0]:.6f} s^2 + {paper_payload[1]:.4f})",
                        f"s^2 ({payload[0]:.6f} s^2 + {payload[2]:.4f})",
                        bool(np.allclose([payload[0], payload[2]], paper_payload, rtol=2e-5))))
    ctrl = build_controller(arm, "nominal")
    gains, poles = ctrl.feedback.gains, ctrl.feedback.poles
    claims.append(Claim("6.2.2 (34)", "LQR gains, R1 = diag(1, 2, 0, 0), R2 = 1",
                        "(0.4428, 0.5572, 0.0534, 0.1828)",
                        "(" + ", ".join(f"{g:.4f}" for g in gains) + ")",
                        bool(np.allclose(gains, [0.4428, 0.5572, 0.0534, 0.1828], atol=6e-5))))
    claims.append(Claim("6.2.2", "closed-loop poles of (14) under (34)",
                        "-3.79 ± 7.375j, -6.61 ± 40.506j", _poles_text(poles),
                        bool(np.allclose(np.sort_complex(poles), np.sort_complex(
                            [-3.79 + 7.375j, -3.79 - 7.375j, -6.61 + 40.506j, -6.61 - 40.506j]),
                            rtol=2e-3))))
    # retuning: (35)-(36) vs pole placement at the payload range 30-160 g
    worst_law, worst_poles, unstable_law = 0.0, 0.0, []
    for mass in (0.030, 0.054, 0.090, 0.133, 0.160):
        new_arm = arm.with_tip_mass(mass)
        law = closed_loop_poles(new_arm, retune(arm, gains, mass, method="law"))
        placed = closed_loop_poles(new_arm, retune(arm, gains, mass, method="poles"))
        worst_law = max(worst_law, float(pole_deviation(law, poles).max()))
        worst_poles = max(worst_poles, float(pole_deviation(placed, poles).max()))
        if np.any(law.real >= 0):
            unstable_law.append(mass)
    claims.append(Claim("6.2.3", "retuned feedback keeps all poles within 20 % for 30-160 g",
                        "< 20 % (independent PD tuning)",
                        f"pole placement: {100 * worst_poles:.1e} %; law (35)-(36): up to "
                        f"{100 * worst_law:.0f} %" + (f", unstable at {', '.join(f'{m * 1e3:g}' for m in unstable_law)} g"
                                                      if unstable_law else ""),
                        worst_poles < 0.2))
    for mass in (0.030, 0.133):
        report = retuned_poles(arm, gains, mass)
        claims.append(Claim(
            "5.2.2 / 6.2.3", f"closed-loop poles of (14) at {mass * 1e3:g} g for each retuning",
            "kept near the nominal ones",
            f"pole placement: {_poles_text(report['poles'])}; law (35)-(36): "
            f"{_poles_text(report['law'])}; no retuning: {_poles_text(report['unadapted'])}",
            bool(pole_deviation(report["poles"], poles).max() < 1e-6)))
    a54 = output.record(17, "adaptive")
    a133, n133 = output.record(19, "adaptive"), output.record(20, "nominal")
    claims.append(Claim("6.2.3 Fig. 17", "estimated tip mass, 54 g payload (18)", "58 g",
                        f"{a54['payload_estimate_kg'] * 1e3:.1f} g", abs(a54["payload_estimate_kg"] / 0.054 - 1) < 0.15))
    claims.append(Claim("6.2.3 Fig. 19", "estimated tip mass, 133 g payload (18)", "120 g",
                        f"{a133['payload_estimate_kg'] * 1e3:.1f} g", abs(a133["payload_estimate_kg"] / 0.133 - 1) < 0.15))
    move_a = phase_rms_tip_error(output.result(19, "adaptive"))
    move_n = phase_rms_tip_error(output.result(20, "nominal"))
    claims.append(Claim("6.2.3 Figs. 19-20", "at 133 g the tuned feedforward tracks the reference "
                        "(phase 3), the nominal one does not", "tuned: closely tracked; nominal: not",
                        f"RMS in the motion {move_a * 1e3:.2f} mrad tuned vs {move_n * 1e3:.1f} mrad nominal",
                        move_a <= 0.5 * move_n))
    run = output.result(17, "adaptive")
    moving = run.signals["phase"] == 3
    lag = run.signals["motor_feedforward"][moving] - run.motor_angle[moving]
    travel = float(np.ptp(run.signals["motor_feedforward"][moving]))
    claims.append(Claim("6.2.3 Fig. 18", "the motor follows the commanded motor trajectory",
                        "closely tracked", f"RMS {np.sqrt(np.mean(lag**2)) * 1e3:.2f} mrad "
                        f"over a {travel * 1e3:.0f} mrad swing (with preview compensation)",
                        float(np.sqrt(np.mean(lag**2))) < 0.05 * travel))
    claims.extend(_range_claim(output))
    return claims


def run_two_mass(*, seed: int = 0, sensors: Sensors | None = None,
                 progress: Progress | None = None, include_range: bool = True) -> ExperimentOutput:
    """Figures 17–20 (15–16 need no simulation) and the payload-range check."""
    output = ExperimentOutput("two-mass")
    runs = TWO_MASS_RUNS + (TWO_MASS_RANGE if include_range else ())
    _simulate_runs("two-mass", runs, seed=seed, sensors=sensors, progress=progress,
                   experiment="two-mass", output=output, offset=0, total=len(runs))
    output.claims = two_mass_claims(output)
    return output


EXPERIMENTS = {"single-mass": run_single_mass, "two-mass": run_two_mass}


def run_experiment(name: str, *, seed: int = 0, progress: Progress | None = None) -> ExperimentOutput:
    """Run the named experiment of section 6."""
    return EXPERIMENTS[name](seed=seed, progress=progress)
