"""Arm files: TOML descriptions of an arm, every quantity a string with units.

    name = "my arm"

    [motor]
    inertia = "6.247e-4 kg*m^2"
    viscous_friction = "1.374e-3 N*m*s/rad"
    torque_constant = "0.2468 N*m/A"
    coulomb_friction = "0.0326 N*m"
    current_limit = "3 A"
    static_friction = "0.04 N*m"                 # optional, break-away torque
    # or, instead of inertia, the motor's datasheet and gearbox, reflected to the joint
    # (Motor.from_gearbox: J = hub_inertia + gear_ratio^2 rotor_inertia,
    # K = gear_ratio gear_efficiency torque_constant, torque_constant being the motor's):
    # rotor_inertia = "1.2e-5 kg*m^2"; gear_ratio = 20; gear_efficiency = 0.8
    # hub_inertia = "2e-3 kg*m^2"

    [beam]                                       # one of three forms
    # (a) lumped masses on a massless beam, from geometry
    flexural_rigidity = "0.05 N*m^2"
    positions = ["0.10 m", "0.25 m", "0.40 m"]   # radii from the motor axis, increasing
    masses = ["20 g", "15 g", "60 g"]            # the last one is the tip, payload included
    # (b) identified matrices, as in the paper's (28)-(29)
    # masses = [...]; stiffness = [[...]] (EI*A); input = [...] (EI*B);
    # coupling = [...] (H); coupling_motor = "..." (h_{n+1})
    # with input = -(row sums of stiffness) and coupling_motor = -sum(coupling), to the
    # rounding of printed data (flexarm.model.arm.Beam states the rule)
    # (c) a distributed beam lumped into n masses
    # length = "0.5 m"; flexural_rigidity = "..."; linear_density = "0.12 kg/m";
    # tip_mass = "54 g"; lumps = 10
    damping = 0.005                              # optional, any form: modal damping ratio

    [maneuver]                                   # optional; the arm's default motion
    distance = "200 mrad"
    duration = "0.4 s"

    [sensors]                                    # optional; where the beam angles are
    positions = ["0.25 m", "0.5 m"]              # measured (radii, tip last): the points
                                                 # of the reduced design model; masses'
                                                 # radii, or anywhere on a distributed
                                                 # beam (a node is added there)

    [controller]                                 # optional; build_controller defaults
    feedback = "sampled"                         # "auto" (default) | "lqr" (paper) | "sampled"
    retune = "poles"                             # "auto" (default) | "poles" | "lqr" | "law" | "sampled"
    estimator = "double-integration"             # | "acceleration" | "intermediate" | "output-error"
    transition = "0.2 s"                         # quasi-parabolic blend length
    state_weight = [1, 1, 2, 0, 0, 0]            # LQR R1 (diagonal), R2:
    input_weight = 1.0
    design_modes = 2                             # modes of the reduced design model
    period = "3 ms"                              # the inner loop's (outer: twice it)
    motor_loop = "auto"                          # "auto" (default: the paper's on its motor,
                                                 # else designed for this motor) | "paper" |
                                                 # "designed" | {a0 = ..., a1 = ..., b0 = ...,
                                                 # b1 = ...} (flexarm design --write-loop)

Files are read with the standard library's ``tomllib`` (no code is executed, nothing is
unpickled); units are parsed by pint (:func:`flexarm.units.parse_quantity`); a bare
number is SI. Unknown keys are errors naming the key and the allowed ones, so a typo
cannot silently fall back to a default.

Limits (a file beyond them is refused with a :class:`~flexarm.errors.ModelError` before
or instead of being processed):

* :data:`MAX_FILE_BYTES` bytes (only regular files are read, and never more than that);
* :data:`MAX_DEPTH` levels of nesting of arrays and tables, and of parts of a dotted
  key — checked by a linear scan of the text *before* ``tomllib`` sees it (``tomllib``
  takes time quadratic in the length of a dotted key and recurses on nested arrays);
* :data:`MAX_MASSES` masses, entries of a list or rows (and entries per row) of a matrix.

Errors name the section and key (``[beam] masses[0]``), the value and what was
expected: a :class:`~flexarm.errors.UnitError` for a quantity that cannot be read or
has the wrong dimension (``"20 m"`` for a mass), a
:class:`~flexarm.errors.ModelError` for anything else. Wrong types (a bool or a table
where a quantity is expected) raise their ``TypeError`` flavours
(:class:`~flexarm.errors.UnitTypeError`, :class:`~flexarm.errors.ModelTypeError`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import stat
import tomllib
import warnings
from pathlib import Path

from ..errors import ModelConsistencyWarning, ModelError, ModelTypeError, describe, positive_number
from ..names import ESTIMATOR_METHODS, FEEDBACK_KINDS, RETUNE_METHODS
from ..units import parse_quantity
from .arm import (CONTROLLER_OPTION_KEYS, MOTOR_LOOP_CHOICES, MOTOR_LOOP_KEYS, Arm, Beam,
                  LoopCoefficients, Maneuver, Motor)
from .geometry import RADIUS_RTOL

__all__ = ["read_arm_file", "parse_arm", "format_arm_file", "motor_loop_toml", "with_motor_loop", "arm_file_text",
           "MAX_FILE_BYTES",
           "MAX_MASSES", "MAX_DEPTH"]

MAX_FILE_BYTES = 1_000_000  # an arm description is a few hundred bytes
MAX_MASSES = 500
#: Deepest nesting of arrays/tables, and most parts of a dotted key, in an arm file
#: (an arm file needs 2: ``stiffness = [["…"]]``; its keys are plain names).
MAX_DEPTH = 8

_TOP_KEYS = ("name", "motor", "beam", "maneuver", "controller", "sensors")
_MOTOR_UNITS = {
    "inertia": "kg*m^2", "viscous_friction": "N*m*s/rad", "torque_constant": "N*m/A",
    "coulomb_friction": "N*m", "current_limit": "A", "static_friction": "N*m",
}
_MOTOR_REQUIRED = ("inertia", "viscous_friction", "torque_constant", "coulomb_friction")
#: A motor given by its datasheet and gearbox (:meth:`Motor.from_gearbox`): ``rotor_inertia``
#: replaces ``inertia``, ``torque_constant`` is then the motor's own; ratios are numbers.
_GEAR_UNITS = {"rotor_inertia": "kg*m^2", "hub_inertia": "kg*m^2"}
_GEAR_NUMBERS = ("gear_ratio", "gear_efficiency")
_FORMS = {
    "geometry": ({"flexural_rigidity": "N*m^2", "positions": "m", "masses": "kg"}, ()),
    "identified": ({"masses": "kg", "stiffness": "N/m", "input": "N/m", "coupling": "N*m/rad",
                    "coupling_motor": "N*m/rad"}, ()),
    "distributed": ({"length": "m", "flexural_rigidity": "N*m^2", "linear_density": "kg/m",
                     "tip_mass": "kg", "lumps": None}, ("tip_mass",)),
}
_MANEUVER_UNITS = {"distance": "rad", "duration": "s"}
_CONTROLLER_CHOICES = {"feedback": FEEDBACK_KINDS, "retune": RETUNE_METHODS,
                       "estimator": ESTIMATOR_METHODS}
# those of Arm.controller_options; sensor_positions comes from the [sensors] section
_CONTROLLER_KEYS = tuple(k for k in CONTROLLER_OPTION_KEYS if k != "sensor_positions")

# -- safe reading -------------------------------------------------------------------------
# TOML tokens, as far as nesting is concerned: strings (whose content is opaque),
# comments, brackets, separators, newlines, dots, and runs of anything else. Every
# string pattern succeeds once its opening quote matches (an unterminated string runs
# to the end of its line or of the text; tomllib then reports it), so the scan never
# backtracks: it is linear in the length of the text.
_TOKEN = re.compile(r'''
      (?P<string>"""(?:[^"\\]|\\(?:.|\Z)|"(?!""))*(?:"{3,5}|\Z)
               | '\'\'(?:[^']|'(?!''))*(?:'{3,5}|\Z)
               | "(?:[^"\\\n]|\\(?:.|\Z))*(?:"|(?=\n)|\Z)
               | '[^'\n]*(?:'|(?=\n)|\Z))
    | (?P<comment>\#[^\n]*)
    | (?P<open>[\[{])
    | (?P<close>[\]}])
    | (?P<separator>[=,])
    | (?P<newline>\n)
    | (?P<dot>\.)
    | (?P<other>[^"'\#\[\]{}=,.\n]+)
''', re.VERBOSE | re.DOTALL)


def _prescan(text: str, where: str) -> None:
    """Refuse nesting or dotted keys deeper than :data:`MAX_DEPTH`, in one linear pass.

    Brackets and dots inside strings and comments do not count. Dots are counted per
    run of the text between separators (``=``, ``,``, brackets, newlines), so a dotted
    key ``a.b.c`` counts 2 and a number ``1.5`` counts 1; a valid arm file has at most 1.
    """
    depth = dots = 0
    line = 1
    for match in _TOKEN.finditer(text):
        kind = match.lastgroup
        if kind == "open":
            depth += 1
            dots = 0
            if depth > MAX_DEPTH:
                raise ModelError(f"{where}: line {line}: arrays or tables nested deeper than "
                                 f"{MAX_DEPTH} levels; an arm file needs at most 2 "
                                 "(stiffness = [[...]])")
        elif kind == "close":
            depth = max(0, depth - 1)
            dots = 0
        elif kind in ("separator", "newline"):
            dots = 0
            line += kind == "newline"
        elif kind == "dot":
            dots += 1
            if dots > MAX_DEPTH:
                raise ModelError(f"{where}: line {line}: a dotted key of more than {MAX_DEPTH} "
                                 "parts; an arm file's keys are plain names (e.g. inertia)")
        elif kind == "string":
            line += match.group().count("\n")


def _read_text(path: Path, where: str) -> str:
    """The file's text: a regular file of at most :data:`MAX_FILE_BYTES` bytes, UTF-8."""
    try:
        info = path.stat()
    except OSError as exc:
        raise ModelError(f"{where}: cannot read it ({exc.strerror or exc})") from None
    if not stat.S_ISREG(info.st_mode):
        raise ModelError(f"{where}: not a regular file; expected an arm file (TOML)")
    if info.st_size > MAX_FILE_BYTES:
        raise ModelError(f"{where}: {info.st_size} bytes; at most {MAX_FILE_BYTES} are accepted")
    try:
        with path.open("rb") as handle:
            raw = handle.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ModelError(f"{where}: cannot read it ({exc.strerror or exc})") from None
    if len(raw) > MAX_FILE_BYTES:  # it grew since stat()
        raise ModelError(f"{where}: more than {MAX_FILE_BYTES} bytes; at most "
                         f"{MAX_FILE_BYTES} are accepted")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ModelError(f"{where}: not UTF-8 text") from None
    return text.replace("\r\n", "\n").replace("\r", "\n")  # as text mode reads it


# -- sections -----------------------------------------------------------------------------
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
        options["transition"] = positive_number(
            "[controller] transition", _scalar(table, "transition", "s", "controller"),
            error=ModelError, unit="s")
    if "period" in table:
        options["period"] = positive_number(
            "[controller] period", _scalar(table, "period", "s", "controller"),
            error=ModelError, unit="s")
    if "motor_loop" in table:
        options["motor_loop"] = _parse_motor_loop(table["motor_loop"])
    if "design_modes" in table:
        modes = table["design_modes"]
        if isinstance(modes, bool) or not isinstance(modes, int):
            raise ModelTypeError(f"[controller] design_modes: expected an integer from 1 to {n} "
                                 f"(modes of the reduced design model), got {describe(modes)}")
        if not 1 <= modes <= n:
            raise ModelError(f"[controller] design_modes: expected an integer from 1 to {n} "
                             f"(modes of the reduced design model), got {modes}")
        options["design_modes"] = modes
    if "input_weight" in table:
        options["input_weight"] = positive_number("[controller] input_weight",
                                                  table["input_weight"], error=ModelError)
    if "state_weight" in table:
        weights = table["state_weight"]
        expected = f"{2 * n} numbers >= 0 (the diagonal of R1)"
        if not isinstance(weights, list):
            raise ModelTypeError(f"[controller] state_weight: expected {expected}, got {describe(weights)}")
        if len(weights) != 2 * n:
            raise ModelError(f"[controller] state_weight: expected {expected}, got "
                             f"{len(weights)} entries {describe(weights)}")
        options["state_weight"] = [
            positive_number(f"[controller] state_weight[{i}]", w, error=ModelError, allow_zero=True)
            for i, w in enumerate(weights)]
    return options


def _parse_motor_loop(value):
    """``[controller] motor_loop``: a choice (``"auto"``, ``"paper"``, ``"designed"``) or the
    compensators as an inline table ``{a0, a1, b0, b1}`` (``A(z) = a0 + a1 z⁻¹`` in A/rad,
    ``B(z) = b0 + b1 z⁻¹`` with ``B(1) = 1``), run at ``[controller] period`` (3 ms by
    default; ``flexarm design --write-loop`` writes it)."""
    expected = (f"one of {', '.join(MOTOR_LOOP_CHOICES)} or a table "
                "{a0 = ..., a1 = ..., b0 = ..., b1 = ...} (A(z) in A/rad, B(z) with b0 + b1 = 1)")
    if isinstance(value, str):
        if value not in MOTOR_LOOP_CHOICES:
            raise ModelError(f"[controller] motor_loop: expected {expected}, got {describe(value)}")
        return value
    if not isinstance(value, dict):
        raise ModelTypeError(f"[controller] motor_loop: expected {expected}, got {describe(value)}")
    _check_keys(value, MOTOR_LOOP_KEYS, "controller", form="motor_loop")
    numbers = {}
    for key in MOTOR_LOOP_KEYS:
        if key not in value:
            raise ModelError(f"[controller] motor_loop.{key}: missing (expected {expected})")
        number = value[key]
        if isinstance(number, bool) or not isinstance(number, (int, float)) or not math.isfinite(number):
            raise ModelTypeError(f"[controller] motor_loop.{key}: expected a finite number, got "
                                 f"{describe(number)}")
        numbers[key] = float(number)
    if abs(numbers["b0"] + numbers["b1"] - 1.0) > 1e-3:
        raise ModelError(f"[controller] motor_loop: expected B(1) = b0 + b1 = 1 so the motor "
                         f"settles on its reference, got {numbers['b0'] + numbers['b1']:g}")
    return LoopCoefficients(**numbers)


def _table(data: dict, key: str, where: str, *, required: bool = True) -> dict | None:
    value = data.get(key)
    if value is None:
        if required:
            raise ModelError(f"{where}: missing section [{key}]")
        return None
    if not isinstance(value, dict):
        raise ModelTypeError(f"[{key}]: expected a table (a [{key}] section), got {describe(value)}")
    return value


def _check_keys(table: dict, allowed, section: str, *, form: str | None = None) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        what = "unknown key" if form is None else f"unknown key for the {form} form"
        raise ModelError(f"[{section}] {unknown[0]}: {what}; expected one of "
                         f"{', '.join(sorted(allowed))}")


def _scalar(table: dict, key: str, unit: str, section: str):
    if key not in table:
        raise ModelError(f"[{section}] {key}: missing (expected a quantity in {unit})")
    value = table[key]
    if isinstance(value, (list, dict)):
        raise ModelTypeError(f"[{section}] {key}: expected one quantity in {unit}, got {describe(value)}")
    return parse_quantity(value, unit, field=f"[{section}] {key}")


def _vector(table: dict, key: str, unit: str, section: str) -> list[float]:
    if key not in table:
        raise ModelError(f"[{section}] {key}: missing (expected a list of quantities in {unit})")
    value = table[key]
    if not isinstance(value, list):
        raise ModelTypeError(f"[{section}] {key}: expected a non-empty list of quantities in "
                             f"{unit}, got {describe(value)}")
    if not value:
        raise ModelError(f"[{section}] {key}: expected a non-empty list of quantities in {unit}, "
                         f"got {describe(value)}")
    if len(value) > MAX_MASSES:
        raise ModelError(f"[{section}] {key}: {len(value)} entries; at most {MAX_MASSES} are supported")
    return [parse_quantity(v, unit, field=f"[{section}] {key}[{i}]") if not isinstance(v, list)
            else _nested_error(section, key, i, unit) for i, v in enumerate(value)]


def _nested_error(section: str, key: str, index: int, unit: str):
    raise ModelTypeError(f"[{section}] {key}[{index}]: expected a quantity in {unit}, got a list")


def _matrix(table: dict, key: str, unit: str, section: str) -> list[list[float]]:
    if key not in table:
        raise ModelError(f"[{section}] {key}: missing (expected a list of rows of quantities in {unit})")
    rows = table[key]
    if not isinstance(rows, list) or not rows or not all(isinstance(r, list) for r in rows):
        raise ModelError(f"[{section}] {key}: expected a list of rows (e.g. [[\"-2 N/m\"]]), got {describe(rows)}")
    if len(rows) > MAX_MASSES:
        raise ModelError(f"[{section}] {key}: {len(rows)} rows; at most {MAX_MASSES} are supported")
    for i, row in enumerate(rows):
        if len(row) != len(rows):
            raise ModelError(f"[{section}] {key}[{i}]: {len(row)} entries; expected {len(rows)} "
                             f"(a square matrix, one row and one column per mass)")
    return [[parse_quantity(v, unit, field=f"[{section}] {key}[{i}][{j}]") for j, v in enumerate(row)]
            for i, row in enumerate(rows)]


def _beam_form(beam: dict) -> str:
    if "stiffness" in beam or "input" in beam or "coupling" in beam:
        return "identified"
    if "length" in beam or "linear_density" in beam or "lumps" in beam:
        return "distributed"
    if "positions" in beam:
        return "geometry"
    every = set().union(*(units for units, _ in _FORMS.values()))
    _check_keys(beam, every, "beam")
    raise ModelError("[beam]: cannot tell the form: give positions (geometry), stiffness/input/"
                     "coupling (identified matrices) or length/linear_density/lumps (distributed beam)")


def _parse_beam(beam: dict, sensors=None) -> Beam:
    form = _beam_form(beam)
    units, optional = _FORMS[form]
    beam = dict(beam)
    damping = beam.pop("damping", 0.0)
    if isinstance(damping, bool) or not isinstance(damping, (int, float)):
        raise ModelTypeError(f"[beam] damping: expected a modal damping ratio (a number "
                             f"0 <= zeta < 1, e.g. 0.005), got {describe(damping)}")
    if not 0.0 <= damping < 1.0:
        raise ModelError(f"[beam] damping: expected a modal damping ratio 0 <= zeta < 1, got "
                         f"{describe(damping)}")
    return dataclasses.replace(_parse_undamped_beam(beam, form, units, sensors),
                               damping=float(damping))


def _parse_undamped_beam(beam: dict, form: str, units: dict, sensors=None) -> Beam:
    """The beam of ``[beam]`` in its ``form``; a distributed beam gets a node at each of
    the ``sensors`` radii [m] (``[sensors] positions``), so that they are measured there."""
    _check_keys(beam, [*units, "damping"], "beam", form=form)   # (damping taken out above)
    if form == "identified":
        masses = _vector(beam, "masses", "kg", "beam")
        stiffness = _matrix(beam, "stiffness", "N/m", "beam")
        if len(stiffness) != len(masses):
            raise ModelError(f"[beam] stiffness: {len(stiffness)} rows but masses has "
                             f"{len(masses)}; expected one row and one column per mass")
        return Beam(masses=masses, stiffness=stiffness,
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
    if isinstance(lumps, bool) or not isinstance(lumps, int):
        raise ModelTypeError(f"[beam] lumps: expected an integer from 1 to {MAX_MASSES}, got {describe(lumps)}")
    if not 1 <= lumps <= MAX_MASSES:
        raise ModelError(f"[beam] lumps: expected an integer from 1 to {MAX_MASSES}, got {describe(lumps)}")
    tip = _scalar(beam, "tip_mass", "kg", "beam") if "tip_mass" in beam else 0.0
    length = _scalar(beam, "length", "m", "beam")
    if sensors is not None:
        outside = [float(r) for r in sensors if not 0.0 < r <= length * (1 + RADIUS_RTOL)]
        if outside:
            raise ModelError(f"[sensors] positions: {describe(outside)} m is not on the beam; "
                             f"expected radii in (0, {length:g}] m (the length)")
    ei, rho = (_scalar(beam, "flexural_rigidity", "N*m^2", "beam"),
               _scalar(beam, "linear_density", "kg/m", "beam"))
    built, x = lumped_distributed_beam(length, ei, rho, tip, lumps, nodes=sensors)
    if x.size == 1:
        _warn_one_lump(length, ei, rho, tip)
    return built


#: Lumps of the finer model :func:`_warn_one_lump` looks at a one-lump beam with.
_CHECK_LUMPS = 10


def _warn_one_lump(length: float, ei: float, rho: float, tip: float) -> None:
    """A distributed beam lumped into one mass has a minimum-phase tip, so that
    :func:`~flexarm.control.design.build_controller` picks the minimum-phase scheme;
    every finer lumping of the beam (and the beam itself) has non-minimum-phase tip
    zeros. Say where they are (issue 12)."""
    from .geometry import lumped_distributed_beam

    fine, _ = lumped_distributed_beam(length, ei, rho, tip, _CHECK_LUMPS)
    # the tip zeros and clamped modes are the beam's alone (any motor)
    probe = Arm("probe", fine, Motor(inertia=1.0, viscous_friction=0.0, torque_constant=1.0,
                                     coulomb_friction=0.0))
    zeros = probe.non_minimum_phase_zeros()
    warnings.warn(f"[beam] lumps = 1: one lump has a minimum-phase tip, but this beam's is not "
                  f"(lumped into {_CHECK_LUMPS}, its slowest right half-plane tip zero is at "
                  f"{zeros.min():.4g} rad/s, its first clamped mode at "
                  f"{probe.natural_frequencies()[0]:.4g} rad/s); the design will use the "
                  "minimum-phase scheme of the one-lump model: expected lumps >= 2 unless "
                  "that zero is far above the loops' bandwidth",
                  ModelConsistencyWarning, stacklevel=2)


def _parse_motor(table: dict) -> Motor:
    """``[motor]``: the joint's motor (2), or a motor's datasheet and gearbox reflected to
    the joint (``rotor_inertia``, ``gear_ratio``, ``gear_efficiency``, ``hub_inertia``:
    :meth:`Motor.from_gearbox`, ``J = J_hub + N² J_rotor``, ``K = N η K_t``)."""
    _check_keys(table, [*_MOTOR_UNITS, *_GEAR_UNITS, *_GEAR_NUMBERS], "motor")
    geared = sorted(key for key in (*_GEAR_UNITS, *_GEAR_NUMBERS) if key in table)
    if geared and "inertia" in table:
        raise ModelError(f"[motor] inertia: given with {geared[0]}; expected either inertia (the "
                         "joint's) or rotor_inertia with gear_ratio, gear_efficiency and "
                         "hub_inertia (the motor's datasheet, reflected to the joint)")
    if geared and "rotor_inertia" not in table:
        raise ModelError(f"[motor] rotor_inertia: missing (expected a quantity in kg*m^2 with "
                         f"{geared[0]})")
    required = [k for k in _MOTOR_REQUIRED if not (geared and k == "inertia")]
    for key in required:
        if key not in table:
            raise ModelError(f"[motor] {key}: missing (expected a quantity in {_MOTOR_UNITS[key]})")
    values = {key: _scalar(table, key, unit, "motor")
              for key, unit in _MOTOR_UNITS.items() if key in table}
    if not geared:
        return Motor(**values)
    values.update({key: _scalar(table, key, unit, "motor")
                   for key, unit in _GEAR_UNITS.items() if key in table})
    for key in _GEAR_NUMBERS:
        if key in table:
            values[key] = positive_number(f"[motor] {key}", table[key], error=ModelError)
    try:
        return Motor.from_gearbox(**values)
    except ModelError as exc:
        raise ModelError(f"[motor] {str(exc).removeprefix('motor.')}") from None


def parse_arm(data: dict, *, where: str = "arm file") -> Arm:
    """Build an :class:`Arm` from the parsed TOML ``data`` (see the module docstring).

    Parameters
    ----------
    data
        The document as ``tomllib`` returns it (nested dicts and lists).
    where
        How to name the document in messages about missing sections.

    Raises
    ------
    ModelError
        On a missing or unknown section or key, a wrong value, or a model the
        constructors of :mod:`flexarm.model.arm` refuse.
    UnitError
        On a quantity that cannot be read or has the wrong dimension.
    """
    if not isinstance(data, dict):
        raise ModelTypeError(f"{where}: expected a TOML table, got {describe(data)}")
    _check_keys(data, _TOP_KEYS, "top level")
    name = data.get("name", "arm")
    if not isinstance(name, str):
        raise ModelTypeError(f"name: expected a non-empty string of at most 200 characters, got {describe(name)}")
    if not name.strip() or len(name) > 200:
        raise ModelError(f"name: expected a non-empty string of at most 200 characters, got {describe(name)}")
    motor = _parse_motor(_table(data, "motor", where))
    sensors = None
    sensors_table = _table(data, "sensors", where, required=False)
    if sensors_table is not None:
        _check_keys(sensors_table, ("positions",), "sensors")
        if "positions" in sensors_table:
            sensors = _vector(sensors_table, "positions", "m", "sensors")
    beam = _parse_beam(_table(data, "beam", where), sensors)
    maneuver = None
    maneuver_table = _table(data, "maneuver", where, required=False)
    if maneuver_table is not None:
        _check_keys(maneuver_table, _MANEUVER_UNITS, "maneuver")
        maneuver = Maneuver(**{key: _scalar(maneuver_table, key, unit, "maneuver")
                               for key, unit in _MANEUVER_UNITS.items()})
    controller_table = _table(data, "controller", where, required=False)
    options = {} if controller_table is None else _parse_controller(controller_table, beam.n)
    if sensors is not None:
        options["sensor_positions"] = sensors
    return Arm(name.strip(), beam, motor, maneuver, controller_options=options)


def arm_file_text(path: str | os.PathLike) -> str:
    """An arm file's text, read with :func:`read_arm_file`'s limits (newlines as ``\\n``)."""
    path = Path(path)
    return _read_text(path, f"arm file {str(path)!r}")


def read_arm_file(path: str | os.PathLike) -> Arm:
    """Read an arm file (TOML) into an :class:`Arm`.

    Parameters
    ----------
    path
        The file: a regular file of at most :data:`MAX_FILE_BYTES` bytes of UTF-8 TOML.

    Raises
    ------
    ModelError
        If the file cannot be read, is too large, not a regular file, not UTF-8, not
        valid TOML, nested deeper than :data:`MAX_DEPTH`, or describes an invalid arm
        (see :func:`parse_arm`; :class:`~flexarm.errors.UnitError` for quantities).
    """
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise ModelTypeError(f"arm file: expected a path, got {describe(path)}")
    path = Path(path)
    where = f"arm file {str(path)!r}"
    text = _read_text(path, where)
    _prescan(text, where)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"{where}: not valid TOML ({exc})") from None
    except RecursionError:  # not reached after _prescan; kept as a last line of defence
        raise ModelError(f"{where}: nested too deeply (at most {MAX_DEPTH} levels)") from None
    return parse_arm(data, where=where)


# -- writing ------------------------------------------------------------------------------
def _quantity_text(value: float, unit: str) -> str:
    """``"<repr> <unit>"``: the shortest text that reads back bit for bit (the units are
    the SI ones the reader converts to, factor 1)."""
    return f'"{float(value)!r} {unit}"'


def _line(key: str, value: str, comment: str | None) -> str:
    return f"{key} = {value}" + (f"  # {comment}" if comment else "")


def format_arm_file(arm: Arm, *, header: str = "", comments=None) -> str:
    """The arm file (TOML) of ``arm``, the beam in the identified form of (28)–(29), that
    :func:`read_arm_file` reads back to the same arm (every number written as the
    shortest text that reads back bit for bit, in SI units).

    Parameters
    ----------
    arm
        The arm. Its ``[controller]`` options are written, except sensor positions
        (meaningful for the geometry and distributed forms only).
    header
        Comment lines put first (each line gets ``# ``).
    comments
        ``{"motor.inertia": "...", "beam.masses": "...", ...}``: a comment after the
        key's line (for a matrix, a comment line above it).

    Returns
    -------
    str
    """
    comments = {} if comments is None else dict(comments)
    lines = [f"# {line}".rstrip() for line in header.splitlines()] if header else []
    lines.append(f"name = {_toml_string(arm.name)}")
    motor = arm.motor
    lines += ["", "[motor]"]
    for key, unit in _MOTOR_UNITS.items():
        value = getattr(motor, key)
        if value is None:
            continue
        lines.append(_line(key, _quantity_text(value, unit), comments.get(f"motor.{key}")))
    beam = arm.beam
    lines += ["", "[beam]                                    # identified matrices, (28)-(29)"]

    def vector(values, unit):
        return "[" + ", ".join(_quantity_text(v, unit) for v in values) + "]"

    lines.append(_line("masses", vector(beam.masses, "kg"), comments.get("beam.masses")))
    if comments.get("beam.stiffness"):
        lines.append(f"# stiffness: {comments['beam.stiffness']}")
    rows = [vector(row, "N/m") for row in beam.stiffness]
    lines.append("stiffness = [" + (",\n             ".join(rows)) + "]")
    lines.append(_line("input", vector(beam.input, "N/m"), comments.get("beam.input")))
    lines.append(_line("coupling", vector(beam.coupling, "N*m/rad"), comments.get("beam.coupling")))
    lines.append(_line("coupling_motor", _quantity_text(beam.coupling_motor, "N*m/rad"),
                       comments.get("beam.coupling_motor")))
    lines.append(_line("damping", repr(float(beam.damping)), comments.get("beam.damping")))
    if arm.maneuver is not None:
        lines += ["", "[maneuver]",
                  _line("distance", _quantity_text(arm.maneuver.distance, "rad"),
                        comments.get("maneuver.distance")),
                  _line("duration", _quantity_text(arm.maneuver.duration, "s"),
                        comments.get("maneuver.duration"))]
    options = {k: v for k, v in arm.controller_options.items() if k != "sensor_positions"}
    if hasattr(options.get("motor_loop"), "period"):   # compensators: their period with them
        options["period"] = options.get("period", options["motor_loop"].period)
    if options:
        lines += ["", "[controller]"]
        for key, value in options.items():
            if isinstance(value, str):
                text = _toml_string(value)
            elif key == "motor_loop":
                text = motor_loop_toml(value)
            elif key in ("transition", "period"):
                text = _quantity_text(value, "s")
            elif isinstance(value, (list, tuple)):
                text = "[" + ", ".join(repr(float(v)) for v in value) + "]"
            else:
                text = repr(value)
            lines.append(f"{key} = {text}")
    return "\n".join(lines) + "\n"


def _loop_numbers(design) -> dict:
    """``{a0, a1, b0, b1}`` of a :class:`~flexarm.control.motor_loop.MotorLoopDesign` or of
    :class:`LoopCoefficients`."""
    return {key: float(getattr(design, key)) for key in MOTOR_LOOP_KEYS}


def motor_loop_toml(design) -> str:
    """``{a0 = ..., a1 = ..., b0 = ..., b1 = ...}``: a
    :class:`~flexarm.control.motor_loop.MotorLoopDesign`'s compensators (or
    :class:`LoopCoefficients`)
    as the inline table of ``[controller] motor_loop`` (shortest text that reads back bit
    for bit; its period is ``[controller] period``)."""
    return "{" + ", ".join(f"{k} = {v!r}" for k, v in _loop_numbers(design).items()) + "}"


_SECTION = re.compile(r"^[ \t]*\[[^\]]*\][ \t]*(#.*)?$")
_CONTROLLER_HEADER = re.compile(r"^[ \t]*\[[ \t]*controller[ \t]*\][ \t]*(#.*)?$")
_LOOP_LINE = re.compile(r"^[ \t]*motor_loop[ \t]*=")


def with_motor_loop(text: str, design, *, where: str = "arm file") -> str:
    """The arm file ``text`` with ``[controller] motor_loop`` set to ``design``'s
    compensators (:func:`motor_loop_toml`), everything else as it was: the key's line
    replaced, or added at the top of ``[controller]``, or a ``[controller]`` section
    appended. The result is read back and must give the same compensators.

    Raises
    ------
    ModelError
        If ``text`` is not an arm file, or if the edited text does not read back to
        ``design`` (e.g. the section written with dotted keys); the text is then not to
        be written.
    """
    lines = text.splitlines()
    entry = f"motor_loop = {motor_loop_toml(design)}  # flexarm design --write-loop"
    header = next((i for i, line in enumerate(lines) if _CONTROLLER_HEADER.match(line)), None)
    if header is None:
        lines += ["", "[controller]", entry]
    else:
        end = next((i for i in range(header + 1, len(lines)) if _SECTION.match(lines[i])),
                   len(lines))
        existing = next((i for i in range(header + 1, end) if _LOOP_LINE.match(lines[i])), None)
        if existing is None:
            lines.insert(header + 1, entry)
        else:
            lines[existing] = entry
    edited = "\n".join(lines) + "\n"
    try:
        loop = parse_arm(tomllib.loads(edited), where=where).controller_options.get("motor_loop")
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"{where}: cannot add [controller] motor_loop to it ({exc})") from None
    if not isinstance(loop, LoopCoefficients) or _loop_numbers(loop) != _loop_numbers(design):
        raise ModelError(f"{where}: [controller] motor_loop written but read back as "
                         f"{describe(loop)}; expected {design}")
    return edited


def _toml_string(text: str) -> str:
    """A TOML basic string."""
    escaped = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{escaped}"'
