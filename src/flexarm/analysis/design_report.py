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

import control
import numpy as np

from ..adapt.retune import pole_deviation, retune
from ..control.discrete import DiscreteFilter
from ..control.feedback import closed_loop_poles
from ..control.general import GeneralController
from ..model.arm import Arm
from ..control.sampled_loop import general_scheme_poles, minimum_phase_scheme_poles

__all__ = ["design_report", "format_report", "payload_range", "stable_range"]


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


def stable_range(arm: Arm, poles_for, *, span: float = 10.0, points: int = 41,
                 rtol: float = 2e-3) -> tuple[float, float] | None:
    """Contiguous tip-mass interval around nominal over which ``poles_for(mass)`` are all
    in the open left half-plane, within ``[m/span, m·span]`` (``m`` the nominal tip mass).

    Each side is walked out on a log grid of ``points`` masses over the whole span until
    the first unstable mass, then the boundary is bisected (in ``log m``) to ``rtol``
    relative; a side stable over its whole half of the grid ends at the end of the scan.
    ``None`` when the loop is not stable at the nominal tip mass itself.
    """
    nominal = arm.tip_mass

    def stable(mass: float) -> bool:
        poles = poles_for(mass)
        return bool(np.all(np.isfinite(poles)) and poles.real.max() < 0)

    if not stable(nominal):
        return None
    half = (points - 1) // 2
    edges = []
    for sign in (-1.0, 1.0):
        inside = 0.0                                   # log(mass/nominal) known stable
        outside = None
        for k in range(1, half + 1):
            trial = sign * np.log(span) * k / half
            if stable(nominal * np.exp(trial)):
                inside = trial
            else:
                outside = trial
                break
        if outside is not None:
            while abs(outside - inside) > rtol:
                middle = 0.5 * (inside + outside)
                if stable(nominal * np.exp(middle)):
                    inside = middle
                else:
                    outside = middle
        edges.append(float(nominal * np.exp(inside)))
    return edges[0], edges[1]


def _slowest(poles: np.ndarray, count: int) -> np.ndarray:
    return poles[np.argsort(-poles.real)][:count]


def payload_range(arm: Arm, poles_for, *, tolerance: float = 0.2, span: float = 10.0,
                  points: int = 401) -> tuple[float, float, bool]:
    """Contiguous tip-mass interval around nominal keeping the dominant poles within
    ``tolerance``; scanned on a log grid from ``m/span`` to ``m·span``.

    ``poles_for(mass)`` returns the closed-loop poles with the arm carrying ``mass``.
    Returns ``(low, high, whole_grid)``.
    """
    nominal = arm.tip_mass
    reference = poles_for(nominal)
    dominant = _dominant(reference)
    grid = nominal * np.logspace(-np.log10(span), np.log10(span), points)
    centre = int(np.argmin(np.abs(grid - nominal)))
    grid[centre] = nominal

    def ok(mass: float) -> bool:
        poles = poles_for(mass)
        if np.any(poles.real >= 0):
            return False
        return bool(pole_deviation(poles, reference)[dominant].max() <= tolerance)

    low = high = centre
    while low > 0 and ok(grid[low - 1]):
        low -= 1
    while high < points - 1 and ok(grid[high + 1]):
        high += 1
    return float(grid[low]), float(grid[high]), bool(low == 0 and high == points - 1)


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
    retune_note = ""
    if general:
        gains = controller.feedback.gains
        poles = controller.feedback.poles
        method = controller.retune_method
        report.update({
            "outer_period_s": controller.outer_period,
            "feedback_form": ("LQR (13)-(14)" if controller.feedback.tuning == "lqr" else
                              "LQR (13)-(14) re-tuned on the sampled loop (feedback=\"sampled\")")
                             + ": theta_mr = ff + Lambda1 (Theta_r - Theta) + Lambda2 (Theta_r' - Theta')",
            "feedback_gains": [float(g) for g in gains],
            "lqr_state_weight": np.diag(controller.feedback.state_weight).tolist(),
            "lqr_input_weight": float(controller.feedback.input_weight),
            "closed_loop_poles": _pairs(poles),
            "non_minimum_phase_zeros": [float(b) for b in arm.non_minimum_phase_zeros()],
            "retune": method,
        })

        def retuned(mass):
            return closed_loop_poles(arm.with_tip_mass(mass), retune(arm, gains, mass, method=method))

        def unadapted(mass):
            return closed_loop_poles(arm.with_tip_mass(mass), gains)

        def law(mass):
            return closed_loop_poles(arm.with_tip_mass(mass), retune(arm, gains, mass, method="law"))

        if method == "poles":
            retune_note = "pole placement keeps every pole exactly in the design model"
        design, ratio = loop, controller.outer_ratio

        def sampled(mass, gains_for):
            return general_scheme_poles(arm.with_tip_mass(mass), gains_for(mass), design=design,
                                        outer_ratio=ratio)

        def sampled_retuned(mass):
            return sampled(mass, lambda m: retune(arm, gains, m, method=method))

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

        def sampled_retuned(mass):
            return minimum_phase_scheme_poles(arm.with_tip_mass(mass), design=loop,
                                              gc_filter=gc_filter, gain=mass)

        def sampled_unadapted(mass):
            return minimum_phase_scheme_poles(arm.with_tip_mass(mass), design=loop,
                                              gc_filter=gc_filter, gain=arm.tip_mass)
    model = "design model (ideal inner loop, continuous time)"
    if general and controller.feedback.tuning == "sampled":
        # gains tuned on the loop that runs: their design-model poles mean nothing (they
        # may even be unstable there), so the poles compared are those of the loop that runs
        model = "loop that runs (the gains were tuned on it)"
        retuned, unadapted = sampled_retuned, sampled_unadapted

        def law(mass):
            return sampled(mass, lambda m: retune(arm, gains, m, method="law"))

    low, high, whole = payload_range(arm, retuned)
    ulow, uhigh, uwhole = payload_range(arm, unadapted)
    report["payload_range_kg"] = {
        "model": model,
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
    nominal_sampled = sampled_retuned(arm.tip_mass)
    report["sampled_data_poles"] = _pairs(_slowest(nominal_sampled, 2 * arm.n if general else 3))
    slowest = float(nominal_sampled.real.max())
    report["running_loop"] = {
        "stable": bool(np.all(np.isfinite(nominal_sampled)) and slowest < 0),
        "slowest_real_part_per_s": slowest,
    }
    ranges = {name: stable_range(arm, poles_for)
              for name, poles_for in (("retuned", sampled_retuned), ("unadapted", sampled_unadapted))}
    report["stable_payload_range_kg"] = {
        "model": "sampled-data loop with the inner loop, exact compensation, no friction",
        "scanned_kg": [arm.tip_mass / 10, arm.tip_mass * 10],
        **{name: None if value is None else list(value) for name, value in ranges.items()},
    }
    return report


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
        f"inner loop ({loop['period_s'] * 1e3:g} ms): A(z) = {loop['forward_A_z'][0]:.5g} "
        f"{loop['forward_A_z'][1]:+.5g} z^-1, B(z) = {loop['feedback_B_z'][0]:.5g} "
        f"{loop['feedback_B_z'][1]:+.5g} z^-1; step overshoot {100 * loop['step_overshoot']:.1f} %, "
        f"1 % settling {loop['step_settling_time_s'] * 1e3:.0f} ms",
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
    return "\n".join(lines)
