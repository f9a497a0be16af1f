"""Arm files: TOML descriptions of an arm, every quantity a string with units.

    name = "my arm"

    [motor]
    inertia = "6.247e-4 kg*m^2"
    viscous_friction = "1.374e-3 N*m*s/rad"
    torque_constant = "0.2468 N*m/A"
    coulomb_friction = "0.0326 N*m"
    current_limit = "3 A"
    static_friction = "0.04 N*m"                 # optional, break-away torque

    [beam]                                       # one of three forms
    # (a) lumped masses on a massless beam, from geometry
    flexural_rigidity = "0.05 N*m^2"
    positions = ["0.10 m", "0.25 m", "0.40 m"]   # radii from the motor axis, increasing
    masses = ["20 g", "15 g", "60 g"]            # the last one is the tip, payload included
    # (b) identified matrices, as in the paper's (28)-(29)
    # masses = [...]; stiffness = [[...]] (EI*A); input = [...] (EI*B);
    # coupling = [...] (H); coupling_motor = "..." (h_{n+1})
    # (c) a distributed beam lumped into n masses
    # length = "0.5 m"; flexural_rigidity = "..."; linear_density = "0.12 kg/m";
    # tip_mass = "54 g"; lumps = 10

    [maneuver]                                   # optional; the arm's default motion
    distance = "200 mrad"
    duration = "0.4 s"

    [controller]                                 # optional; build_controller defaults
    feedback = "sampled"                         # "lqr" (paper) | "sampled"
    retune = "poles"                             # "poles" | "law" | "sampled"
    estimator = "double-integration"             # | "acceleration" | "intermediate"
    transition = "0.2 s"                         # quasi-parabolic blend length
    state_weight = [1, 1, 2, 0, 0, 0]            # LQR R1 (diagonal), R2:
    input_weight = 1.0

Files are read with the standard library's ``tomllib`` (no code is executed); units are
parsed by pint (:func:`flexarm.units.parse_quantity`); a bare number is SI. Unknown
keys are errors, so a typo cannot silently fall back to a default.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..errors import ModelError, describe
from ..units import parse_quantity
from .arm import Arm, Beam, Maneuver, Motor

__all__ = ["read_arm_file", "parse_arm", "MAX_FILE_BYTES"]

MAX_FILE_BYTES = 1_000_000  # an arm description is a few hundred bytes
MAX_MASSES = 500

_MOTOR_UNITS = {
    "inertia": "kg*m^2", "viscous_friction": "N*m*s/rad", "torque_constant": "N*m/A",
    "coulomb_friction": "N*m", "current_limit": "A", "static_friction": "N*m",
}
_MOTOR_REQUIRED = ("inertia", "viscous_friction", "torque_constant", "coulomb_friction")
_FORMS = {
    "geometry": ({"flexural_rigidity": "N*m^2", "positions": "m", "masses": "kg"}, ()),
    "identified": ({"masses": "kg", "stiffness": "N/m", "input": "N/m", "coupling": "N*m/rad",
                    "coupling_motor": "N*m/rad"}, ()),
    "distributed": ({"length": "m", "flexural_rigidity": "N*m^2", "linear_density": "kg/m",
                     "tip_mass": "kg", "lumps": None}, ("tip_mass",)),
}
_MANEUVER_UNITS = {"distance": "rad", "duration": "s"}
_CONTROLLER_CHOICES = {"feedback": ("lqr", "sampled"), "retune": ("poles", "law", "sampled"),
                       "estimator": ("double-integration", "acceleration", "intermediate")}
_CONTROLLER_KEYS = tuple(_CONTROLLER_CHOICES) + ("transition", "state_weight", "input_weight")


def _parse_controller(table: dict, n: int) -> dict:
    _check_keys(table, _CONTROLLER_KEYS, "controller")
    options: dict = {}
    for key, choices in _CONTROLLER_CHOICES.items():
        if key in table:
            if table[key] not in choices:
                raise ModelError(f"[controller] {key}: expected one of {', '.join(choices)}, "
                                 f"got {describe(table[key])}")
            options[key] = table[key]
    if "transition" in table:
        options["transition"] = _scalar(table, "transition", "s", "controller")
    if "input_weight" in table:
        value = table["input_weight"]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise ModelError(f"[controller] input_weight: expected a number > 0, got {describe(value)}")
        options["input_weight"] = float(value)
    if "state_weight" in table:
        weights = table["state_weight"]
        if (not isinstance(weights, list) or len(weights) != 2 * n
                or not all(isinstance(w, (int, float)) and not isinstance(w, bool) and w >= 0
                           for w in weights)):
            raise ModelError(f"[controller] state_weight: expected {2 * n} numbers >= 0 (the "
                             f"diagonal of R1), got {describe(weights)}")
        options["state_weight"] = [float(w) for w in weights]
    return options


def _table(data: dict, key: str, where: str, *, required: bool = True) -> dict | None:
    value = data.get(key)
    if value is None:
        if required:
            raise ModelError(f"{where}: missing section [{key}]")
        return None
    if not isinstance(value, dict):
        raise ModelError(f"{where}: [{key}] must be a table, got {describe(value)}")
    return value


def _check_keys(table: dict, allowed, section: str) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ModelError(f"[{section}] {unknown[0]}: unknown key; expected one of {', '.join(sorted(allowed))}")


def _scalar(table: dict, key: str, unit: str, section: str):
    if key not in table:
        raise ModelError(f"[{section}] {key}: missing (expected a quantity in {unit})")
    value = table[key]
    if isinstance(value, (list, dict)):
        raise ModelError(f"[{section}] {key}: expected one quantity in {unit}, got {describe(value)}")
    return parse_quantity(value, unit, field=f"[{section}] {key}")


def _vector(table: dict, key: str, unit: str, section: str) -> list[float]:
    if key not in table:
        raise ModelError(f"[{section}] {key}: missing (expected a list of quantities in {unit})")
    value = table[key]
    if not isinstance(value, list) or not value:
        raise ModelError(f"[{section}] {key}: expected a non-empty list of quantities in {unit}, "
                         f"got {describe(value)}")
    if len(value) > MAX_MASSES:
        raise ModelError(f"[{section}] {key}: {len(value)} entries; at most {MAX_MASSES} are supported")
    return [parse_quantity(v, unit, field=f"[{section}] {key}[{i}]") if not isinstance(v, list)
            else _nested_error(section, key, i, unit) for i, v in enumerate(value)]


def _nested_error(section: str, key: str, index: int, unit: str):
    raise ModelError(f"[{section}] {key}[{index}]: expected a quantity in {unit}, got a list")


def _matrix(table: dict, key: str, unit: str, section: str) -> list[list[float]]:
    if key not in table:
        raise ModelError(f"[{section}] {key}: missing (expected a list of rows of quantities in {unit})")
    rows = table[key]
    if not isinstance(rows, list) or not rows or not all(isinstance(r, list) for r in rows):
        raise ModelError(f"[{section}] {key}: expected a list of rows (e.g. [[\"-2 N/m\"]]), got {describe(rows)}")
    if len(rows) > MAX_MASSES:
        raise ModelError(f"[{section}] {key}: {len(rows)} rows; at most {MAX_MASSES} are supported")
    return [[parse_quantity(v, unit, field=f"[{section}] {key}[{i}][{j}]") for j, v in enumerate(row)]
            for i, row in enumerate(rows)]


def _beam_form(beam: dict) -> str:
    if "stiffness" in beam or "input" in beam or "coupling" in beam:
        return "identified"
    if "length" in beam or "linear_density" in beam or "lumps" in beam:
        return "distributed"
    if "positions" in beam:
        return "geometry"
    raise ModelError("[beam]: cannot tell the form: give positions (geometry), stiffness/input/"
                     "coupling (identified matrices) or length/linear_density/lumps (distributed beam)")


def _parse_beam(beam: dict) -> Beam:
    form = _beam_form(beam)
    units, optional = _FORMS[form]
    _check_keys(beam, units, f"beam] ({form} form")
    if form == "identified":
        return Beam(masses=_vector(beam, "masses", "kg", "beam"),
                    stiffness=_matrix(beam, "stiffness", "N/m", "beam"),
                    input=_vector(beam, "input", "N/m", "beam"),
                    coupling=_vector(beam, "coupling", "N*m/rad", "beam"),
                    coupling_motor=_scalar(beam, "coupling_motor", "N*m/rad", "beam"))
    from .geometry import beam_from_geometry, lumped_distributed_beam

    if form == "geometry":
        positions = _vector(beam, "positions", "m", "beam")
        masses = _vector(beam, "masses", "kg", "beam")
        if len(positions) != len(masses):
            raise ModelError(f"[beam] positions: {len(positions)} entries but masses has "
                             f"{len(masses)}; expected one position per mass")
        return beam_from_geometry(_scalar(beam, "flexural_rigidity", "N*m^2", "beam"),
                                  positions, masses)
    lumps = beam.get("lumps")
    if isinstance(lumps, bool) or not isinstance(lumps, int) or not 1 <= lumps <= MAX_MASSES:
        raise ModelError(f"[beam] lumps: expected an integer from 1 to {MAX_MASSES}, got {describe(lumps)}")
    tip = _scalar(beam, "tip_mass", "kg", "beam") if "tip_mass" in beam else 0.0
    built, _ = lumped_distributed_beam(_scalar(beam, "length", "m", "beam"),
                                       _scalar(beam, "flexural_rigidity", "N*m^2", "beam"),
                                       _scalar(beam, "linear_density", "kg/m", "beam"), tip, lumps)
    return built


def parse_arm(data: dict, *, where: str = "arm file") -> Arm:
    """Build an :class:`Arm` from the parsed TOML ``data`` (see the module docstring)."""
    if not isinstance(data, dict):
        raise ModelError(f"{where}: expected a TOML table, got {describe(data)}")
    _check_keys(data, ("name", "motor", "beam", "maneuver", "controller"), "top level")
    name = data.get("name", "arm")
    if not isinstance(name, str) or not name.strip() or len(name) > 200:
        raise ModelError(f"name: expected a non-empty string of at most 200 characters, got {describe(name)}")
    motor_table = _table(data, "motor", where)
    _check_keys(motor_table, _MOTOR_UNITS, "motor")
    for key in _MOTOR_REQUIRED:
        if key not in motor_table:
            raise ModelError(f"[motor] {key}: missing (expected a quantity in {_MOTOR_UNITS[key]})")
    motor = Motor(**{key: _scalar(motor_table, key, unit, "motor")
                     for key, unit in _MOTOR_UNITS.items() if key in motor_table})
    beam = _parse_beam(_table(data, "beam", where))
    maneuver = None
    maneuver_table = _table(data, "maneuver", where, required=False)
    if maneuver_table is not None:
        _check_keys(maneuver_table, _MANEUVER_UNITS, "maneuver")
        maneuver = Maneuver(**{key: _scalar(maneuver_table, key, unit, "maneuver")
                               for key, unit in _MANEUVER_UNITS.items()})
    controller_table = _table(data, "controller", where, required=False)
    options = {} if controller_table is None else _parse_controller(controller_table, beam.n)
    return Arm(name.strip(), beam, motor, maneuver, controller_options=options)


def read_arm_file(path: str | Path) -> Arm:
    """Read an arm file (TOML) into an :class:`Arm`."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ModelError(f"arm file {str(path)!r}: cannot read it ({exc.strerror or exc})") from None
    if size > MAX_FILE_BYTES:
        raise ModelError(f"arm file {str(path)!r}: {size} bytes; at most {MAX_FILE_BYTES} are accepted")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise ModelError(f"arm file {str(path)!r}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"arm file {str(path)!r}: not valid TOML ({exc})") from None
    return parse_arm(data, where=f"arm file {str(path)!r}")
