"""What ``flexarm identify`` and ``flexarm validate`` print and write: the tables, the
JSON reports and the identified arm file with its standard deviations as comments."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..model.arm_file import format_arm_file
from .fit import Identification
from .logs import Experiment
from .validation import Validation, channel_names

__all__ = ["excitation_record", "identification_report", "identification_lines", "arm_file_text",
           "validation_report", "validation_lines", "IDENTIFIABLE", "QUANTITIES"]

#: The derived quantities reported: key of :meth:`Identification.derived` → (unit, text).
QUANTITIES = {
    "inertia": ("kg*m^2", "motor inertia J"),
    "viscous_friction": ("N*m*s/rad", "viscous friction V"),
    "coulomb_friction": ("N*m", "Coulomb friction CF"),
    "static_friction": ("N*m", "break-away torque"),
    "masses": ("kg", "masses m_i"),
    "tip_mass": ("kg", "tip mass"),
    "natural_frequencies": ("rad/s", "clamped natural frequencies"),
    "damping": ("", "modal damping ratio"),
    "stiffness": ("N/m", "EI*A"),
    "input": ("N/m", "EI*B"),
    "coupling": ("N*m/rad", "H"),
    "coupling_motor": ("N*m/rad", "h_(n+1)"),
}
#: What a hub-driven experiment does and does not determine (docs/identification.md).
IDENTIFIABLE = (
    "identified: J, V, CF (and the break-away torque, from the hub's sticks), each lump's "
    "inertia about the hub m_i*x_i^2, the beam's stiffness K_g = X Kc X, the modal damping "
    "and the sensors' offsets, all torques and inertias as ratios to the torque constant K",
    "given, not identified: K (--torque-constant: every torque, inertia and mass scales "
    "with it) and the radii (--radii: the masses are m_i*x_i^2 / x_i^2)",
    "a beam with more modes than masses: the model's modes fit the lowest ones; the rest "
    "act as rigid inertia at these frequencies and are lumped into the hub's J and the "
    "masses (the stated deviations then do not include that bias)",
)


def _number(value: float):
    value = float(value)
    return value if math.isfinite(value) else None


def _listed(array) -> object:
    array = np.asarray(array, dtype=float)
    if array.ndim == 0:
        return _number(array)
    return [_listed(a) for a in array]


def _quantity(value: np.ndarray, std: np.ndarray, unit: str) -> dict:
    scalar = value.size == 1 and value.ndim == 1
    return {"value": _listed(value[0] if scalar else value),
            "std": _listed(std[0] if scalar else std), "unit": unit}


def identification_report(result: Identification, experiments: list[Experiment]) -> dict:
    """The JSON report of ``flexarm identify --json``."""
    derived = result.derived()
    names = channel_names(result.parameters.n)
    return {
        "logs": [{"path": e.path, "samples": len(e), "duration_s": _number(e.t[-1] - e.t[0]),
                  "offsets_rad": dict(zip(names, _listed(o)))}
                 for e, o in zip(experiments, result.offsets)],
        "period_s": experiments[0].period,
        "given": {"torque_constant_N_m_per_A": result.torque_constant,
                  "radii_m": _listed(result.radii), "current_limit_A": result.current_limit},
        "parameters": {key: _quantity(*derived[key], unit) for key, (unit, _) in QUANTITIES.items()},
        "residual_rms_rad": dict(zip(names, _listed(result.noise))),
        "start": {"natural_frequencies_rad_per_s": _listed(result.modal.omega),
                  "damping": _number(result.modal.damping),
                  "inertia": _number(result.start.inertia),
                  "viscous_friction": _number(result.start.viscous_friction),
                  "coulomb_friction": _number(result.start.coulomb_friction)},
        "fitted_vector": {"names": list(result.names),
                          "values": _listed(result.parameters.vector()),
                          "at_bound": [bool(b) for b in result.at_bound],
                          "covariance": _listed(result.covariance)},
        "replays_per_log": result.evaluations,
        "identifiable": list(IDENTIFIABLE),
    }


def _pm(value: float, std: float) -> str:
    return f"{value:.6g} ± {std:.2g}"


def identification_lines(result: Identification, experiments: list[Experiment]) -> list[str]:
    """The table ``flexarm identify`` prints."""
    derived = result.derived()
    samples = sum(len(e) for e in experiments)
    lines = [f"logs             {', '.join(e.path for e in experiments)} ({samples} samples "
             f"every {experiments[0].period:g} s)",
             f"given            K = {result.torque_constant:g} N*m/A, radii "
             + ", ".join(f"{r:g}" for r in result.radii) + f" m, current limit "
             f"{result.current_limit:g} A",
             "starting modes   " + ", ".join(f"{w:.5g}" for w in result.modal.omega) + " rad/s",
             f"{'quantity':32s} {'value ± standard deviation':32s} unit"]
    for key, (unit, text) in QUANTITIES.items():
        value, std = derived[key]
        if key in ("stiffness", "input", "coupling_motor", "tip_mass"):
            continue
        shown = ", ".join(_pm(v, s) for v, s in zip(np.ravel(value), np.ravel(std)))
        if key == "damping":
            shown = (f"{100 * value[0]:.4g} % (at its bound)" if std[0] == 0.0 else
                     f"{100 * value[0]:.4g} ± {100 * std[0]:.2g} %")
        lines.append(f"{text:32s} {shown:32s} {unit if key != 'damping' else ''}")
    names = channel_names(result.parameters.n)
    lines.append("residual RMS     " + ", ".join(
        f"{name} {rms * 1e3:.3g} mrad" for name, rms in zip(names, result.noise)))
    return lines


def arm_file_text(result: Identification, experiments: list[Experiment]) -> str:
    """The identified arm file: the arm in the identified form of (28)–(29), each
    quantity's standard deviation as a comment, what was given and how it was fitted in
    the header."""
    derived = result.derived()
    comments = {}
    keys = {"motor.inertia": "inertia", "motor.viscous_friction": "viscous_friction",
            "motor.coulomb_friction": "coulomb_friction",
            "motor.static_friction": "static_friction", "beam.masses": "masses",
            "beam.input": "input", "beam.coupling": "coupling",
            "beam.coupling_motor": "coupling_motor", "beam.damping": "damping"}
    for where, key in keys.items():
        std = np.ravel(derived[key][1])
        unit = QUANTITIES[key][0]
        if np.all(std == 0.0):
            comments[where] = "at its bound: not estimated (docs/identification.md)"
            continue
        text = ", ".join(f"{s:.3g}" for s in std)
        comments[where] = f"± {text if std.size == 1 else '[' + text + ']'} {unit}".rstrip() \
            + " (1 s.d.)"
    std = derived["stiffness"][1]
    comments["beam.stiffness"] = "± [" + ", ".join(
        "[" + ", ".join(f"{s:.3g}" for s in row) + "]" for row in std) + "] N/m (1 s.d.)"
    comments["motor.torque_constant"] = "given (--torque-constant), not identified"
    comments["motor.current_limit"] = "given (--current-limit or the default), not identified"
    omega, omega_std = derived["natural_frequencies"]
    zeta, zeta_std = derived["damping"]
    sources = ", ".join(f"{Path(e.path).name} ({len(e)} samples)" for e in experiments)
    header = "\n".join([
        f"Identified by flexarm identify from {sources}: the grey-box model (1)-(3) fitted by",
        "output error on the logged current (docs/identification.md). '±' comments: one",
        "standard deviation, if the model's structure is right.",
        f"Given, not identified: K = {result.torque_constant!r} N*m/A; the masses' radii "
        + ", ".join(f"{float(r)!r}" for r in result.radii) + " m (the data give m*r^2).",
        "Clamped natural frequencies: " + ", ".join(
            f"{w:.6g} ± {s:.2g}" for w, s in zip(omega, omega_std)) + " rad/s; modal damping "
        f"{100 * zeta[0]:.4g} ± {100 * zeta_std[0]:.2g} %.",
        "Residual RMS: " + ", ".join(f"{name} {rms * 1e3:.3g} mrad" for name, rms in zip(
            channel_names(result.parameters.n), result.noise)) + ".",
        "The maneuver is the one asked (--distance, --duration) or the default; edit it."])
    return format_arm_file(result.arm, header=header, comments=comments)


def validation_report(result: Validation) -> dict:
    """The JSON report of ``flexarm validate --json``."""
    names = [c.name for c in result.channels]
    return {"arm": result.arm.name, "log": result.log.path, "samples": len(result.log),
            "period_s": result.log.period,
            "fit_percent": {c.name: _number(c.fit_percent) for c in result.channels},
            "tip_fit_percent": _number(result.channels[-1].fit_percent),
            "channels": {c.name: {k: (_listed(v) if isinstance(v, (list, tuple)) else
                                      _number(v) if isinstance(v, float) else v)
                                  for k, v in c.as_dict().items()} for c in result.channels},
            "offsets_rad": dict(zip(names, _listed(result.offsets)))}


def validation_lines(result: Validation) -> list[str]:
    """The table ``flexarm validate`` prints."""
    log = result.log
    labels = [c.name + (" (tip)" if c is result.channels[-1] else "") for c in result.channels]
    width = max(len("channel"), *(len(label) for label in labels))
    lines = [f"arm    {result.arm.name}",
             f"log    {log.path} ({len(log)} samples every {log.period:g} s), simulated from rest "
             "on its current",
             f"{'channel':{width}s} {'fit [%]':>8s} {'NRMSE':>8s} {'RMS [mrad]':>10s} "
             f"{'white':>6s} {'worst band [rad/s]':>20s} {'error/signal':>12s}"]
    for c, label in zip(result.channels, labels):
        band = f"{c.worst_band[0]:.3g}-{c.worst_band[1]:.3g}"
        lines.append(f"{label:{width}s} {c.fit_percent:8.2f} {c.nrmse:8.4f} {c.rms_error * 1e3:10.3g} "
                     f"{('yes' if c.white else 'no'):>6s} {band:>20s} "
                     f"{c.worst_band_ratio:12.3g}")
    lines.append("(white: Ljung-Box p >= 0.01 over 25 lags; each channel's offset removed)")
    return lines


def excitation_record(result) -> dict:
    """The run record of an excitation run (``flexarm simulate --controller excite``):
    what the experiment was and how hard it drove the arm (no tip reference: the
    excitation tracks the motor angle only)."""
    deflection = result.mass_angles - result.motor_angle[:, None]
    return {
        "experiment": "simulate", "arm": result.arm.name, "controller": "excite",
        "payload_kg": result.arm.tip_mass, "seed": result.seed,
        "duration_s": float(result.t[-1] - result.t[0]),
        "max_current_A": float(np.max(np.abs(result.current))),
        "rms_current_A": float(np.sqrt(np.mean(result.current**2))),
        "current_limit_A": result.arm.motor.current_limit,
        "max_motor_excursion_rad": float(np.max(np.abs(result.motor_angle
                                                       - result.motor_angle[0]))),
        "max_deflection_rad": float(np.max(np.abs(deflection))),
        "stuck_fraction": float(np.mean(result.stuck)),
        "stopped": bool(any(event[1] == "excitation-stopped"
                            for event in result.controller_events)),
    }
