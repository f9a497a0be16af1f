"""What ``flexarm design`` reports about an arm and the controller flexarm designs for it.

Modes, tip zeros, the scheme the minimum-phase test picks (4.1 or 4.2), the feedback
gains and closed-loop poles, the inner loop, and the *payload range*: the tip masses over
which the dominant closed-loop poles stay within ``tolerance`` (20 %) of the nominal
design's, with the controller retuned to the (exactly known) payload — the analysis of
6.2.3 — and, for comparison, without retuning.

Closed-loop poles are those of the continuous *design model* (ideal inner loop, no
sampling — the model the paper designs with; the sampled-data loop is less robust, e.g.
the nominal single-mass controller is unstable at 15.73 g in simulation although the
design model stays stable for any payload): for the general scheme (14)
under ``θm = −Λx``; for the minimum-phase scheme the tip error dynamics of (8) closed by
the analog PD, ``τ s³ + s² + ρ Kp Td s + ρ Kp`` with ``ρ = m̂_n/m_n``. Both assume an
ideal inner loop (as the paper's designs do).

The report therefore also gives the poles of the loop that actually runs
(:mod:`flexarm.control.sampled_loop`: inner loop with its delay, outer sampling,
backward-difference velocities) and the payload range over which that loop is *stable*,
retuned and not.
"""

from __future__ import annotations

import functools

import control
import numpy as np

from ..adapt.retune import pole_deviation, retune
from ..control.discrete import DiscreteFilter
from ..control.feedback import TUNING_TEXT, closed_loop_poles
from ..control.general import GeneralController
from ..model.arm import Arm
from ..control.design import check_plant, tuning_loop
from ..control.motor_loop import PAPER_MOTOR_LOOP
from ..control.motor_loop_design import designed_loop, inner_loop_check, is_paper_motor, period_advice
from ..control.sampled_loop import STABILITY_MARGIN, GeneralSchemeLoop, minimum_phase_scheme_poles

__all__ = ["design_report", "format_report", "payload_range", "stable_range",
           "tip_frequency_response", "spillover_figure"]


def _pairs(values) -> list[list[float]]:
    return [[float(np.real(v)), float(np.imag(v))] for v in values]


def _dominant(poles: np.ndarray) -> np.ndarray:
    """Indices of the dominant poles: the smallest modulus (a conjugate pair or a real pole)."""
    order = np.argsort(np.abs(poles))
    first = poles[order[0]]
    if abs(first.imag) > 1e-9 * max(1.0, abs(first)):
        return order[:2]
    return order[:1]


def _minimum_phase_poles(pd, rho: float) -> np.ndarray:
    return np.roots([pd.tau, 1.0, rho * pd.kp * pd.td, rho * pd.kp])


def _contiguous(nominal: float, ok, *, span: float, points: int,
                rtol: float) -> tuple[float, float, bool]:
    """The interval around ``nominal`` where ``ok(mass)`` holds, within
    ``[nominal/span, nominal·span]``: each side walked out on a log grid of ``points``
    masses over the span until the first failing mass, then the boundary bisected in
    ``log m`` to ``rtol`` relative. Returns ``(low, high, whole_span)``."""
    half = max(1, (points - 1) // 2)
    edges, whole = [], True
    for sign in (-1.0, 1.0):
        inside, outside = 0.0, None                    # log(mass/nominal)
        for k in range(1, half + 1):
            trial = sign * np.log(span) * k / half
            if ok(nominal * np.exp(trial)):
                inside = trial
            else:
                outside = trial
                break
        if outside is not None:
            whole = False
            while abs(outside - inside) > rtol:
                middle = 0.5 * (inside + outside)
                if ok(nominal * np.exp(middle)):
                    inside = middle
                else:
                    outside = middle
        edges.append(float(nominal * np.exp(inside)))
    return edges[0], edges[1], whole


def stable_range(arm: Arm, poles_for, *, span: float = 10.0, points: int = 41,
                 rtol: float = 2e-3) -> tuple[float, float] | None:
    """Contiguous tip-mass interval around nominal over which ``poles_for(mass)`` are all
    in the open left half-plane, within ``[m/span, m·span]`` (``m`` the nominal tip mass),
    located by :func:`_contiguous` (walk out on a grid of ``points``, bisect to ``rtol``).
    ``None`` when the loop is not stable at the nominal tip mass itself.
    """
    def stable(mass: float) -> bool:
        poles = poles_for(mass)
        return bool(np.all(np.isfinite(poles)) and poles.real.max() < 0)

    if not stable(arm.tip_mass):
        return None
    low, high, _ = _contiguous(arm.tip_mass, stable, span=span, points=points, rtol=rtol)
    return low, high


def _slowest(poles: np.ndarray, count: int) -> np.ndarray:
    return poles[np.argsort(-poles.real)][:count]


def payload_range(arm: Arm, poles_for, *, tolerance: float = 0.2, span: float = 10.0,
                  points: int = 41, rtol: float = 2e-3) -> tuple[float, float, bool]:
    """Contiguous tip-mass interval around nominal keeping the dominant poles within
    ``tolerance``, within ``[m/span, m·span]``, located by :func:`_contiguous` (walk out
    on a grid of ``points``, bisect to ``rtol``).

    ``poles_for(mass)`` returns the closed-loop poles with the arm carrying ``mass``.
    Returns ``(low, high, whole_grid)``.
    """
    nominal = arm.tip_mass
    reference = poles_for(nominal)
    dominant = _dominant(reference)

    def ok(mass: float) -> bool:
        poles = poles_for(mass)
        if poles.size != reference.size or not np.all(np.isfinite(poles)) or np.any(poles.real >= 0):
            return False
        return bool(pole_deviation(poles, reference)[dominant].max() <= tolerance)

    return _contiguous(nominal, ok, span=span, points=points, rtol=rtol)


def design_report(arm: Arm, controller) -> dict:
    """JSON-ready description of ``arm`` and of ``controller`` (from ``build_controller``)."""
    zeros = arm.tip_zeros()
    general = isinstance(controller, GeneralController)
    loop = controller.motor_loop.design
    inner = loop.closed_loop(arm)
    step = np.asarray(control.step_response(inner, T=np.arange(0.0, 0.6, loop.period)).outputs).ravel()
    outside = np.nonzero(np.abs(step - 1.0) > 0.01)[0]
    report = {
        "arm": arm.name,
        "masses_kg": [float(m) for m in arm.beam.masses],
        "natural_frequencies_rad_s": [float(w) for w in arm.natural_frequencies()],
        "tip_zeros": _pairs(zeros),
        "minimum_phase": bool(arm.is_minimum_phase()),
        "scheme": "general" if general else "minimum-phase",
        "motor_loop": {
            "period_s": loop.period,
            "forward_A_z": [loop.a0, loop.a1],
            "feedback_B_z": [loop.b0, loop.b1],
            "closed_loop_poles_z": _pairs(control.poles(inner)),
            "step_overshoot": float(step.max() - 1.0),
            "step_settling_time_s": float((outside[-1] + 1) * loop.period) if outside.size else 0.0,
        },
    }
    report["motor_loop"].update(_inner_loop_checks(arm, controller))
    reduction = getattr(controller, "reduction", None)
    report["design_modes"] = arm.n if reduction is None else reduction.modes
    report["design_model"] = {
        "reduced": reduction is not None,
        "sensor_positions_m": None if reduction is None else [float(x) for x in reduction.positions],
        "measured_masses": (list(range(arm.n)) if reduction is None
                            else [int(i) for i in reduction.indices]),
        "masses_kg": [float(m) for m in controller.arm.beam.masses],
        "natural_frequencies_rad_s": [float(w) for w in controller.arm.natural_frequencies()],
        "tip_mass_offset_kg": 0.0 if reduction is None else float(reduction.tip_offset),
    }
    retune_note = ""
    if general:
        gains = controller.feedback.gains
        poles = controller.feedback.poles
        method = controller.retune_method
        report.update({
            "outer_period_s": controller.outer_period,
            "feedback_form": TUNING_TEXT[controller.feedback.tuning]
                             + ": theta_mr = ff + Lambda1 (Theta_r - Theta) + Lambda2 (Theta_r' - Theta')",
            "feedback_gains": [float(g) for g in gains],
            "lqr_state_weight": np.diag(controller.feedback.state_weight).tolist(),
            "lqr_input_weight": float(controller.feedback.input_weight),
            "closed_loop_poles": _pairs(poles),
            "non_minimum_phase_zeros": [float(b) for b in arm.non_minimum_phase_zeros()],
            "retune": method,
        })

        # a reduced design: the model's tip mass is the full arm's minus the offset; the
        # loop that runs is the full arm measured at the model's points
        model = controller.arm
        offset = 0.0 if reduction is None else reduction.tip_offset
        measurement = None if reduction is None else reduction.measurement

        def on_model(mass, gains_for):
            reduced = mass - offset
            if reduced <= 0:   # no model of this arm: counted as outside every range
                return np.array([np.inf + 0j])
            return closed_loop_poles(model.with_tip_mass(reduced), gains_for(reduced))

        # the scans revisit tip masses (every range walks out on the same grid), and the
        # retuned gains of one mass serve the design model, the scan plant and the full arm
        retuned_gains = functools.cache(controller.retuned_gains_for)

        def retuned(mass):
            return on_model(mass, retuned_gains)

        def unadapted(mass):
            return on_model(mass, lambda m: gains)

        def law(mass):
            return on_model(mass, lambda m: retune(model, gains, m, method="law"))

        if method == "poles":
            retune_note = "pole placement keeps every pole exactly in the design model"
        elif method in ("auto", "lqr"):
            retune_note = ("the LQR redesigned for a heavy estimate (retune=auto/lqr) moves the "
                           "poles away from the nominal design's, on purpose: less current noise")

        # the scans run on the plant the feedback was tuned on (for a reduced design of a
        # many-mass arm its modal truncation, modes to ~3000 rad/s); the verdict at
        # the nominal tip mass and the ends of the stable ranges on the full arm
        scan, scan_measurement, scan_offset = ((arm, None, 0.0) if reduction is None
                                               else check_plant(reduction, loop.period))
        loops: dict = {}

        def loop_at(plant, mass: float, plant_measurement) -> GeneralSchemeLoop:
            key = (id(plant), mass)
            if key not in loops:
                loops[key] = tuning_loop(controller, mass, plant=plant,
                                         measurement=plant_measurement)
            return loops[key]

        def sampled(mass, gains_for, *, full=False):
            reduced = mass - offset
            if reduced <= 0 or mass - scan_offset <= 0:
                return np.array([np.inf + 0j])
            if full:
                return loop_at(arm, mass, measurement).poles(gains_for(reduced))
            return loop_at(scan, mass - scan_offset, scan_measurement).poles(gains_for(reduced))

        def full_retuned(mass):
            return sampled(mass, retuned_gains, full=True)

        def full_unadapted(mass):
            return sampled(mass, lambda m: gains, full=True)

        @functools.cache
        def sampled_retuned(mass):
            return sampled(mass, retuned_gains)

        @functools.cache
        def sampled_unadapted(mass):
            return sampled(mass, lambda m: gains)
    else:
        pd = controller.pd
        gc = controller.gc
        report.update({
            "feedback_form": "PD with roll-off Gc(s) = Kp (1 + Td s)/(1 + tau s) on the tip, law (7)",
            "feedback_gains": [pd.kp, pd.td, pd.tau],
            "gc_z": {"numerator": [float(c) for c in gc.num[0][0]],
                     "denominator": [float(c) for c in gc.den[0][0]]},
            "closed_loop_poles": _pairs(_minimum_phase_poles(pd, 1.0)),
            "retune": "gain m_n/EI (5.2.1)",
        })

        def retuned(mass):
            return _minimum_phase_poles(pd, 1.0)

        def unadapted(mass):
            return _minimum_phase_poles(pd, arm.tip_mass / mass)

        retune_note = "retuning m_n keeps the tip dynamics (8) exactly"
        gc_filter = DiscreteFilter.from_tf(gc)
        alpha = controller.measurement_filter.alpha  # the loop that runs filters the angles

        def sampled_retuned(mass):
            return minimum_phase_scheme_poles(arm.with_tip_mass(mass), design=loop,
                                              gc_filter=gc_filter, gain=mass, filter_alpha=alpha)

        def sampled_unadapted(mass):
            return minimum_phase_scheme_poles(arm.with_tip_mass(mass), design=loop,
                                              gc_filter=gc_filter, gain=arm.tip_mass,
                                              filter_alpha=alpha)

        scan, full_retuned, full_unadapted = arm, sampled_retuned, sampled_unadapted
    range_model = "design model (ideal inner loop, continuous time)"
    if general and controller.feedback.tuning == "sampled":
        # gains tuned on the loop that runs: their design-model poles mean nothing (they
        # may even be unstable there), so the poles compared are those of the loop that runs
        range_model = "loop that runs (the gains were tuned on it)"
        retuned, unadapted = sampled_retuned, sampled_unadapted

        def law(mass):
            return sampled(mass, lambda m: retune(model, gains, m, method="law"))

    low, high, whole = payload_range(arm, retuned)
    ulow, uhigh, uwhole = payload_range(arm, unadapted)
    report["payload_range_kg"] = {
        "model": range_model,
        "tolerance": 0.2,
        "scanned_kg": [arm.tip_mass / 10, arm.tip_mass * 10],
        "retuned": [low, high],
        "retuned_whole_scan": whole,
        "unadapted": [ulow, uhigh],
        "note": retune_note,
    }
    if general:
        llow, lhigh, _ = payload_range(arm, law)
        report["payload_range_kg"]["law_35_36"] = [llow, lhigh]
    nominal_sampled = full_retuned(arm.tip_mass)
    shown = (2 * arm.n if reduction is None else 2 * reduction.modes + 4) if general else 3
    report["sampled_data_poles"] = _pairs(_slowest(nominal_sampled, shown))
    slowest = float(nominal_sampled.real.max())
    report["running_loop"] = {
        "stable": bool(np.all(np.isfinite(nominal_sampled)) and slowest < 0),
        "slowest_real_part_per_s": slowest,
    }
    ranges = {name: stable_range(arm, poles_for)
              for name, poles_for in (("retuned", sampled_retuned), ("unadapted", sampled_unadapted))}
    ends = {name: None if ranges[name] is None else
            [bool(full_for(m).real.max() < 0) for m in ranges[name]]
            for name, full_for in (("retuned", full_retuned), ("unadapted", full_unadapted))}
    if getattr(controller, "observer_check", None) is not None and not controller.single_move:
        # the four phases' observer-fed return and hold, once retuned (checked at the switch)
        masses = [m for m in (arm.tip_mass / 3, arm.tip_mass, 3 * arm.tip_mass) if m > offset]
        slowest = [float(controller.observer_loop_poles(m - offset).real.max()) for m in masses]
        report["observer_loop"] = {
            "tip_masses_kg": masses,
            "slowest_real_part_per_s": slowest,
            "used": [bool(value <= -STABILITY_MARGIN) for value in slowest],
        }
    report["stable_payload_range_kg"] = {
        "model": "sampled-data loop with the inner loop, exact compensation, no friction",
        "scan_plant_modes": scan.n,
        "ends_stable_on_full_arm": ends,
        "scanned_kg": [arm.tip_mass / 10, arm.tip_mass * 10],
        **{name: None if value is None else list(value) for name, value in ranges.items()},
    }
    return report


def _design_model_line(report: dict) -> str:
    model = report["design_model"]
    if not model["reduced"]:
        return f"design model: the full arm ({report['design_modes']} modes)"
    return (f"design model: the first {report['design_modes']} of {len(report['masses_kg'])} modes "
            f"({', '.join(f'{w:.5g}' for w in model['natural_frequencies_rad_s'])} rad/s), masses "
            f"{', '.join(f'{m * 1e3:.4g} g' for m in model['masses_kg'])} at the sensors "
            f"{', '.join(f'{x:.4g} m' for x in model['sensor_positions_m'])}; checked on the full "
            "arm")


def _inner_loop_checks(arm: Arm, controller) -> dict:
    """The inner loop's ``source`` (``"paper"``, ``"designed"`` for this motor, ``"given"``),
    its steps against the move (:func:`~flexarm.control.motor_loop_design.inner_loop_check`)
    and the period the motor and the design model's modes ask for
    (:func:`~flexarm.control.motor_loop_design.period_advice`). The paper's loop on the
    paper's motor is the reproduction of 6.1.1: its 6.7 % overshoot is the paper's result
    (README), printed on the inner loop's line, and not warned about."""
    loop, motor, profile = controller.motor_loop.design, arm.motor, controller.profile
    if loop == PAPER_MOTOR_LOOP:
        source = "paper"
    else:
        source = "designed" if loop == designed_loop(motor, loop.period) else "given"
    check = inner_loop_check(loop, motor, distance=profile.distance, duration=profile.duration)
    if source == "paper" and is_paper_motor(motor, loop.period):
        check["warnings"] = []
    period = period_advice(motor, loop.period,
                           beam_frequency=float(controller.arm.natural_frequencies()[-1]),
                           outer_ratio=getattr(controller, "outer_ratio", 1))
    return {"source": source, "move_check": check, "period_check": period}


def format_report(report: dict) -> str:
    """Human-readable text of :func:`design_report`."""
    def poles(values):
        return ", ".join(f"{re:.4g}{im:+.4g}j" if im else f"{re:.4g}" for re, im in values) or "none"

    loop = report["motor_loop"]
    lines = [
        f"arm {report['arm']}: {len(report['masses_kg'])} mass(es) "
        f"{', '.join(f'{m * 1e3:.4g} g' for m in report['masses_kg'])}",
        "clamped natural frequencies [rad/s]: "
        + ", ".join(f"{w:.5g}" for w in report["natural_frequencies_rad_s"]),
        f"tip zeros: {poles(report['tip_zeros'])}",
        f"minimum phase: {'yes' if report['minimum_phase'] else 'no'} -> scheme: {report['scheme']}",
        _design_model_line(report),
        f"inner loop ({loop['period_s'] * 1e3:g} ms): A(z) = {loop['forward_A_z'][0]:.5g} "
        f"{loop['forward_A_z'][1]:+.5g} z^-1, B(z) = {loop['feedback_B_z'][0]:.5g} "
        f"{loop['feedback_B_z'][1]:+.5g} z^-1; step overshoot {100 * loop['step_overshoot']:.1f} %, "
        f"1 % settling {loop['step_settling_time_s'] * 1e3:.0f} ms"
        + ("; designed for this motor" if loop.get("source") == "designed" else ""),
        *(f"WARNING: {text}" for text in loop.get("move_check", {}).get("warnings", ())),
        *([f"period: {loop['period_check']['advice']}"]
          if loop.get("period_check", {}).get("advice") else []),
        f"feedback: {report['feedback_form']}",
        "gains: " + ", ".join(f"{g:.5g}" for g in report["feedback_gains"]),
        f"closed-loop poles (design model): {poles(report['closed_loop_poles'])}",
    ]
    rng = report["payload_range_kg"]
    lines.append(
        f"payload range keeping the dominant poles within {100 * rng['tolerance']:.0f} % "
        f"in the {rng['model'].split(' (')[0]} (scanned {rng['scanned_kg'][0] * 1e3:.4g}-{rng['scanned_kg'][1] * 1e3:.4g} g): "
        f"retuned ({report['retune']}) {rng['retuned'][0] * 1e3:.4g}-{rng['retuned'][1] * 1e3:.4g} g"
        + (" (whole scan)" if rng["retuned_whole_scan"] else "")
        + (f"; law (35)-(36) {rng['law_35_36'][0] * 1e3:.4g}-{rng['law_35_36'][1] * 1e3:.4g} g"
           if "law_35_36" in rng else "")
        + f"; not retuned {rng['unadapted'][0] * 1e3:.4g}-{rng['unadapted'][1] * 1e3:.4g} g")
    running = report["running_loop"]
    lines.append("slowest poles of the loop that runs (sampled, inner loop included): "
                 + poles(report["sampled_data_poles"])
                 + ("" if running["stable"] else " -- UNSTABLE"))
    stable = report["stable_payload_range_kg"]

    def grams(values) -> str:
        if values is None:
            return "none (unstable at the nominal tip mass)"
        return f"{values[0] * 1e3:.4g}-{values[1] * 1e3:.4g} g"

    lines.append(f"payload range over which that loop is stable (scanned "
                 f"{stable['scanned_kg'][0] * 1e3:.4g}-{stable['scanned_kg'][1] * 1e3:.4g} g): "
                 f"retuned {grams(stable['retuned'])}; not retuned {grams(stable['unadapted'])}")
    observer = report.get("observer_loop")
    if observer is not None:
        cells = ", ".join(f"{value:.3g} 1/s at {mass * 1e3:.4g} g" + ("" if used else " (not used)")
                          for mass, value, used in zip(observer["tip_masses_kg"],
                                                       observer["slowest_real_part_per_s"],
                                                       observer["used"]))
        lines.append("adaptive return and hold on the observer's state, once retuned "
                     f"(slowest pole; used at Re <= -{STABILITY_MARGIN:g}, else the measured "
                     f"angles and (17) after the planned return): {cells}")
    return "\n".join(lines)


def tip_frequency_response(arm: Arm, frequencies) -> np.ndarray:
    """``g_n(jω) = C_n (−ω² I − M⁻¹EI·A)⁻¹ M⁻¹EI·B`` of (6) at ``frequencies`` [rad/s]
    (complex), by one linear solve per frequency on the state-space model (no
    polynomial, so it stays exact for 100 lumps)."""
    a, b = arm.beam_matrices()
    w = np.asarray(frequencies, dtype=float)
    eye = np.eye(arm.n)
    return np.array([np.linalg.solve(-(x**2) * eye - a, b)[-1] for x in w])


def spillover_figure(arm: Arm, controller, report: dict):
    """The full arm's and the design model's tip frequency responses ``|g_n(jω)|``, and
    the closed-loop poles: the design model's (ideal inner loop) and those of the loop
    that runs on the full arm (``report["sampled_data_poles"]`` and all of them)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..control.design import running_loop_poles

    model = controller.arm
    top = 1.5 * max(float(arm.natural_frequencies()[min(arm.n, model.n + 3) - 1]),
                    np.pi / controller.motor_loop.design.period)
    w = np.geomspace(0.3 * float(arm.natural_frequencies()[0]), top, 1500)
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    left.loglog(w, np.abs(tip_frequency_response(arm, w)), label=f"full arm ({arm.n} modes)")
    left.loglog(w, np.abs(tip_frequency_response(model, w)), "--",
                label=f"design model ({model.n} modes)")
    left.axvline(np.pi / controller.motor_loop.design.period, color="grey", lw=0.8, ls=":",
                 label="inner-loop Nyquist")
    left.set_xlabel("frequency ω [rad/s]")
    left.set_ylabel("|θn/θm (jω)|")
    left.set_title("tip frequency response (motor angle to tip angle)")
    left.legend(loc="lower left")
    full = running_loop_poles(controller)
    full = full[np.abs(full) < 1.2 * top]
    design = np.asarray(getattr(getattr(controller, "feedback", None), "poles",
                                np.array([complex(*p) for p in report["closed_loop_poles"]])))
    right.plot(full.real, full.imag, "x", label="loop that runs, full arm")
    if isinstance(controller, GeneralController):
        own = GeneralSchemeLoop(model, design=controller.motor_loop.design,
                                outer_ratio=controller.outer_ratio).poles(controller.feedback.gains)
        own = own[np.abs(own) < 1.2 * top]
        right.plot(own.real, own.imag, "+", label="loop that runs, design model")
    right.plot(design.real, design.imag, "o", mfc="none", label="design model, ideal inner loop")
    right.axvline(0.0, color="black", lw=0.8)
    left_edge = -40.0
    right.set_xlim(left_edge, max(10.0, 1.2 * float(np.max(design.real)), 1.2 * float(full.real.max())))
    hidden = int(np.count_nonzero(full.real < left_edge))
    if hidden:
        right.text(0.02, 0.02, f"{hidden} faster poles of the loop that runs off the left edge",
                   transform=right.transAxes, fontsize=8)
    right.set_xlabel("real part [1/s]")
    right.set_ylabel("imaginary part [rad/s]")
    right.set_title("closed-loop poles")
    right.legend(loc="upper left")
    fig.suptitle(f"{arm.name}: design on {model.n} of {arm.n} modes, checked on all")
    fig.tight_layout()
    return fig

