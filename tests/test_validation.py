"""Issue 6 (parts 1 and 5): every entry point refuses bad input with a clear error.

Each case asserts the exception *type* (a subclass of ValueError, and of TypeError for a
wrong type) and the *message*: the field, the value received and what was expected.
Arm files are parsed safely (tomllib, no eval, no pickle) and refused when too large or
too deep. The CLI side is in ``test_cli_errors.py``.
"""

import builtins
import dataclasses
import math
import pickle
import re
import textwrap
import time
import warnings

import numpy as np
import pytest

import flexarm
from flexarm.control.feedback import closed_loop_poles, lqr_design
from flexarm.control.feedforward import Feedforward, feedforward_filters, filter_response
from flexarm.control.optimal_filter import OptimalFilter, ise_cost, optimal_filter_coefficients
from flexarm.control.profiles import ParabolicProfile, QuasiParabolicProfile
from flexarm.errors import (DesignError, DesignTypeError, FlexarmError, FlexarmTypeError,
                            FlexarmValueError, ModelConsistencyWarning, ModelError, ModelTypeError, SimulationError,
                            SimulationTypeError, UnitError, UnitTypeError, describe,
                            finite_number, positive_number, type_error)
from flexarm.model.arm import (COUPLING_ERROR_RTOL, IDENTITY_SILENT_RTOL,
                               RIGID_ROTATION_ERROR_RTOL, Arm, Beam, Maneuver, Motor)
from flexarm.model.arm_file import (MAX_DEPTH, MAX_FILE_BYTES, MAX_MASSES, parse_arm,
                                    read_arm_file)
from flexarm.model.geometry import (beam_from_geometry, lumped_distributed_beam,
                                    radius_from_identified)
from flexarm.units import MAX_TEXT, parse_quantity

from arm_texts import MOTOR


def _exact(text: str) -> str:
    """A regex matching ``text`` literally."""
    return re.escape(text)


@pytest.fixture()
def no_warnings():
    """Turn warnings into errors: valid input must pass silently."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


# -- the exception hierarchy --------------------------------------------------------------
def test_hierarchy_value_errors_and_type_errors():
    assert FlexarmError.__bases__ == (Exception,)
    assert FlexarmValueError.__bases__ == (FlexarmError, ValueError)
    assert FlexarmTypeError.__bases__ == (FlexarmError, TypeError)
    assert type_error(FlexarmError) is FlexarmTypeError
    assert type_error(FlexarmValueError) is FlexarmTypeError
    for cls, flavour in ((ModelError, ModelTypeError), (UnitError, UnitTypeError),
                         (DesignError, DesignTypeError), (SimulationError, SimulationTypeError)):
        # single inheritance below the two flavours
        assert cls.__bases__ == (FlexarmValueError,) and flavour.__bases__ == (FlexarmTypeError,)
        assert issubclass(cls, FlexarmError) and issubclass(cls, ValueError)
        assert not issubclass(cls, TypeError)
        assert issubclass(flavour, FlexarmError) and issubclass(flavour, TypeError)
        assert not issubclass(flavour, ValueError) and not issubclass(flavour, cls)
        assert type_error(cls) is flavour and type_error(flavour) is flavour
    assert not issubclass(FlexarmError, (ValueError, TypeError))
    assert issubclass(ModelConsistencyWarning, UserWarning)

    class OtherError(FlexarmError):
        pass

    assert type_error(OtherError) is OtherError  # what callers catch never changes


def test_describe_is_short_even_for_huge_or_deep_values():
    deep = []
    for _ in range(5000):
        deep = [deep]
    started = time.perf_counter()
    for value in (list(range(10**6)), deep, "x" * 10**6, {"k": list(range(10**5))}):
        assert len(describe(value)) <= 80
    assert time.perf_counter() - started < 1.0
    assert describe([0.1, 0.2]) == "[0.1, 0.2]" and describe("54 g") == "'54 g'"


@pytest.mark.parametrize("value, error", [
    ("0.1", FlexarmTypeError), (b"1", FlexarmTypeError), (True, FlexarmTypeError),
    (None, FlexarmTypeError), ([0.1], FlexarmTypeError), (1 + 2j, FlexarmTypeError),
    (-1.0, FlexarmValueError), (0.0, FlexarmValueError), (math.nan, FlexarmValueError),
    (math.inf, FlexarmValueError), (10**400, FlexarmValueError),
])
def test_positive_number_refuses_with_field_value_and_expectation(value, error):
    with pytest.raises(error, match=r"^x: expected a finite number > 0 kg, got ") as info:
        positive_number("x", value, unit="kg")
    # a wrong type is a TypeError, a wrong value a ValueError, never both
    assert isinstance(info.value, TypeError) != isinstance(info.value, ValueError)
    assert positive_number("x", 0.0, allow_zero=True) == 0.0
    assert positive_number("x", np.float64(0.5)) == 0.5 and positive_number("x", 2) == 2.0


@pytest.mark.parametrize("value, error", [
    ("1", ModelTypeError), (False, ModelTypeError), (0.0, ModelError), (math.inf, ModelError),
])
def test_finite_number(value, error):
    with pytest.raises(error, match=_exact(f"d: expected a finite non-zero number in rad, got {value!r}")):
        finite_number("d", value, error=ModelError, nonzero=True, unit="rad")


# -- Motor ----------------------------------------------------------------------------------
GOOD_MOTOR = dict(inertia=6.24693e-4, viscous_friction=1.3739e-3, torque_constant=0.246759,
                  coulomb_friction=0.0325735, current_limit=3.0)
MOTOR_UNITS = {"inertia": "kg*m^2", "viscous_friction": "N*m*s/rad", "torque_constant": "N*m/A",
               "coulomb_friction": "N*m", "current_limit": "A", "static_friction": "N*m"}


@pytest.mark.parametrize("field", ["inertia", "torque_constant", "current_limit"])
@pytest.mark.parametrize("value, error", [
    (0.0, ModelError), (-1.0, ModelError), (math.nan, ModelError), (math.inf, ModelError),
    ("1", ModelTypeError), (True, ModelTypeError), (None, ModelTypeError), ([1.0], ModelTypeError),
])
def test_motor_positive_fields(field, value, error):
    message = f"motor.{field}: expected a finite number > 0 {MOTOR_UNITS[field]}, got {value!r}"
    with pytest.raises(error, match=_exact(message)):
        Motor(**{**GOOD_MOTOR, field: value})


@pytest.mark.parametrize("field", ["viscous_friction", "coulomb_friction", "static_friction"])
@pytest.mark.parametrize("value, error", [
    (-1e-3, ModelError), (math.nan, ModelError), (math.inf, ModelError), ("0", ModelTypeError),
    (False, ModelTypeError),
])
def test_motor_frictions_may_be_zero_but_not_negative(field, value, error):
    message = f"motor.{field}: expected a finite number >= 0 {MOTOR_UNITS[field]}, got {value!r}"
    with pytest.raises(error, match=_exact(message)):
        Motor(**{**GOOD_MOTOR, field: value})
    kwargs = {**GOOD_MOTOR, "coulomb_friction": 0.0, field: 0.0}
    assert getattr(Motor(**kwargs), field) == 0.0


def test_motor_static_below_coulomb_and_friction_scale():
    with pytest.raises(ModelError, match=_exact("motor.static_friction: expected >= coulomb_friction "
                                                "(0.0325735 N*m), got 0.01 N*m")):
        Motor(**GOOD_MOTOR, static_friction=0.01)
    motor = Motor(**GOOD_MOTOR)
    with pytest.raises(ModelError, match=_exact("friction scale: expected a finite number >= 0, got -1")):
        motor.with_friction_scale(-1)
    with pytest.raises(ModelTypeError, match="friction scale"):
        motor.with_friction_scale("2")


# -- Beam: values, shapes, types --------------------------------------------------------------
def _two_mass_beam():
    return flexarm.load_arm("two-mass").beam


def _beam(**changes):
    return dataclasses.replace(_two_mass_beam(), **changes)


@pytest.mark.parametrize("masses, error, message", [
    ([0.054, -0.01], ModelError, "beam.masses[1]: expected a finite number > 0 kg, got -0.01"),
    ([0.054, 0.0], ModelError, "beam.masses[1]: expected a finite number > 0 kg, got 0.0"),
    ([math.nan, 0.054], ModelError, "beam.masses: expected finite numbers, got [nan, 0.054]"),
    ([True, 0.054], ModelTypeError, "beam.masses[0]: expected a real number, got True"),
    (["54 g", 0.054], ModelTypeError, "beam.masses[0]: expected a real number, got '54 g'"),
    ([0.054, None], ModelTypeError, "beam.masses[1]: expected a real number, got None"),
    ("0.054", ModelTypeError, "beam.masses: expected a sequence of masses in kg, got '0.054'"),
    ([], ModelError, "beam.masses: expected at least one mass, got none"),
    ([0.054, 0.054, 0.054], ModelError, "beam.stiffness: expected shape (3, 3), got shape (2, 2)"),
])
def test_beam_masses(masses, error, message):
    with pytest.raises(error, match=_exact(message)):
        _beam(masses=masses)


@pytest.mark.parametrize("changes, error, message", [
    (dict(stiffness=[[-1.0, 1.0]]), ModelError, "beam.stiffness: expected shape (2, 2), got shape (1, 2)"),
    (dict(stiffness=[[-1.0, 1.0], [1.0]]), ModelError,
     "beam.stiffness: expected a regular array of numbers (rows of equal length) of shape (2, 2)"),
    (dict(stiffness=[[-1.0, "1"], [1.0, -1.0]]), ModelTypeError,
     "beam.stiffness[0][1]: expected a real number, got '1'"),
    (dict(stiffness=[[-1.0, math.inf], [1.0, -1.0]]), ModelError, "beam.stiffness: expected finite numbers"),
    (dict(input=[1.0, 2.0, 3.0]), ModelError, "beam.input: expected shape (2,), got shape (3,)"),
    (dict(input=np.array([True, False])), ModelTypeError, "beam.input: expected a real number, got [True, False]"),
    (dict(coupling=[0.1]), ModelError, "beam.coupling: expected shape (2,), got shape (1,)"),
    (dict(coupling="ab"), ModelTypeError, "beam.coupling: expected a real number, got 'ab'"),
    (dict(coupling_motor="0.46"), ModelTypeError,
     "beam.coupling_motor: expected a finite number in N*m/rad, got '0.46'"),
    (dict(coupling_motor=True), ModelTypeError, "beam.coupling_motor: expected a finite number in N*m/rad, got True"),
    (dict(coupling_motor=math.nan), ModelError, "beam.coupling_motor: expected a finite number in N*m/rad, got nan"),
    (dict(stiffness=[[1.0, 0.0], [0.0, 1.0]], input=[-1.0, -1.0]), ModelError,
     "beam.stiffness: expected EI*A such that -M^-1*EI*A has positive real eigenvalues"),
])
def test_beam_shapes_types_and_values(changes, error, message):
    with pytest.raises(error, match=_exact(message)):
        _beam(**changes)


def test_type_errors_are_caught_as_type_error_and_flexarm_error_not_value_error():
    for catch in (TypeError, ModelTypeError, FlexarmTypeError, FlexarmError,
                  (ModelError, ModelTypeError)):
        with pytest.raises(catch):
            _beam(masses=[True, 0.054])
    with pytest.raises(ModelTypeError) as info:
        _beam(masses=[True, 0.054])
    assert not isinstance(info.value, (ValueError, ModelError))
    with pytest.raises(ModelError) as info:  # and a wrong value is no TypeError
        _beam(masses=[-0.1, 0.054])
    assert isinstance(info.value, ValueError) and not isinstance(info.value, TypeError)


# -- Beam: the identities B = -A·1 and H·1 + h_{n+1} = 0 ---------------------------------------
def _residuals(beam):
    rows = np.abs(beam.stiffness.sum(axis=1) + beam.input) / (
        np.abs(beam.stiffness).sum(axis=1) + np.abs(beam.input))
    coupling = abs(beam.coupling.sum() + beam.coupling_motor) / (
        np.abs(beam.coupling).sum() + abs(beam.coupling_motor))
    return rows, coupling


@pytest.mark.parametrize("name", ["single-mass", "two-mass"])
def test_presets_satisfy_the_identities_to_rounding(name, no_warnings):
    beam = flexarm.load_arm(name).beam
    rows, coupling = _residuals(beam)
    assert np.all(rows <= 1e-15) and coupling <= 1e-15   # the paper's printed data are exact


def test_data_rounded_to_4_digits_pass_silently(no_warnings):
    b = _two_mass_beam()

    def r(x):
        return float(f"{x:.4g}")

    rounded = Beam(masses=b.masses, stiffness=[[r(v) for v in row] for row in b.stiffness],
                   input=[r(v) for v in b.input], coupling=[r(v) for v in b.coupling],
                   coupling_motor=r(b.coupling_motor))
    rows, coupling = _residuals(rounded)
    assert 0 < rows.max() <= 5e-4 and coupling <= 5e-4


def test_geometry_built_beams_satisfy_the_identities_by_construction(no_warnings):
    rng = np.random.default_rng(6)
    for _ in range(50):
        n = int(rng.integers(1, 25))
        x = np.cumsum(rng.uniform(0.01, 0.2, n))
        beam = beam_from_geometry(float(rng.uniform(0.01, 10.0)), x, rng.uniform(0.001, 1.0, n))
        rows, coupling = _residuals(beam)
        assert np.all(rows <= 1e-12) and coupling <= 1e-8
    for lumps in (1, 10, 500):
        beam, _ = lumped_distributed_beam(0.5, 2.0, 0.12, 0.054, lumps)
        rows, coupling = _residuals(beam)
        assert np.all(rows <= 1e-12) and coupling <= 1e-8
    assert IDENTITY_SILENT_RTOL == 1e-3


def test_sign_error_in_input_is_a_model_error_naming_the_row():
    b = _two_mass_beam()
    flipped = b.input * np.array([1.0, -1.0])
    message = ("beam.input[1]: expected EI*B = -EI*A*1 (a rigid rotation stresses nothing), "
               "i.e. input[1] = -(sum of row 1 of beam.stiffness) = -2.45565 kg/s^2, got 2.45565 "
               "(relative residual 0.2 > 0.01)")
    with pytest.raises(ModelError, match=_exact(message)):
        _beam(input=flipped)
    with pytest.raises(ModelError, match=_exact("beam.input[0]")):  # single mass: B = +A·1
        dataclasses.replace(flexarm.load_arm("single-mass").beam, input=[-2.3625])


def test_gross_violation_of_rigid_rotation_is_an_error():
    b = _two_mass_beam()
    with pytest.raises(ModelError, match=r"beam\.input\[0\].*got 32\.4146 \(relative residual 0\.018 > 0\.01\)"):
        _beam(input=b.input * np.array([1.1, 1.0]))
    assert RIGID_ROTATION_ERROR_RTOL == 1e-2


def test_moderate_violation_of_rigid_rotation_warns_and_keeps_the_beam():
    b = _two_mass_beam()
    changed = b.input * np.array([1.0, 1.03])   # row 1: relative residual 3e-3
    with pytest.warns(ModelConsistencyWarning,
                      match=r"beam\.input\[1\]: expected EI\*B = -EI\*A\*1 .*\(relative residual "
                            r"0\.003 > 0\.001, more than the rounding of printed data\); the beam "
                            r"is used as given"):
        beam = _beam(input=changed)
    assert np.array_equal(beam.input, changed)


def test_coupling_identity():
    b = _two_mass_beam()
    message = ("beam.coupling_motor: expected H*1 + h_(n+1) = 0 (a rigid rotation produces no "
               "coupling torque), i.e. coupling_motor = -(sum of beam.coupling) = 0.463916 N*m/rad, "
               "got -0.463916 (relative residual 0.67 > 0.1)")
    with pytest.raises(ModelError, match=_exact(message)):
        _beam(coupling_motor=-b.coupling_motor)          # sign error
    with pytest.raises(ModelError, match=r"beam\.coupling_motor: .*relative residual 0\.14 > 0\.1\)"):
        _beam(coupling_motor=1.5 * b.coupling_motor)
    with pytest.warns(ModelConsistencyWarning, match=r"beam\.coupling_motor: .*relative residual 0\.016"):
        _beam(coupling=b.coupling * np.array([1.0, 1.1]))  # identified separately: may be meant
    assert COUPLING_ERROR_RTOL == 1e-1


def test_no_coupling_at_all_is_allowed(no_warnings):
    beam = _beam(coupling=[0.0, 0.0], coupling_motor=0.0)
    assert beam.coupling_motor == 0.0


# -- Maneuver, Arm ------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, error, message", [
    (dict(distance=0.0, duration=1.0), ModelError,
     "maneuver.distance: expected a finite non-zero number in rad, got 0.0"),
    (dict(distance=math.nan, duration=1.0), ModelError,
     "maneuver.distance: expected a finite non-zero number in rad, got nan"),
    (dict(distance="0.2", duration=1.0), ModelTypeError,
     "maneuver.distance: expected a finite non-zero number in rad, got '0.2'"),
    (dict(distance=True, duration=1.0), ModelTypeError,
     "maneuver.distance: expected a finite non-zero number in rad, got True"),
    (dict(distance=0.2, duration=-1.0), ModelError, "maneuver.duration: expected a finite number > 0, got -1.0"),
    (dict(distance=0.2, duration=None), ModelTypeError, "maneuver.duration: expected a finite number > 0, got None"),
])
def test_maneuver(kwargs, error, message):
    with pytest.raises(error, match=_exact(message)):
        Maneuver(**kwargs)


def test_arm_fields(single_mass):
    beam, motor = single_mass.beam, single_mass.motor
    cases = [
        (dict(name=3), ModelTypeError, "arm.name: expected a non-empty string, got 3"),
        (dict(name="  "), ModelError, "arm.name: expected a non-empty string, got '  '"),
        (dict(beam="beam"), ModelTypeError, "arm.beam: expected a flexarm Beam, got 'beam'"),
        (dict(motor=None), ModelTypeError, "arm.motor: expected a flexarm Motor, got None"),
        (dict(maneuver=(0.3, 1.0)), ModelTypeError,
         "arm.maneuver: expected a flexarm Maneuver or None, got (0.3, 1.0)"),
        (dict(controller_options=[("feedback", "lqr")]), ModelTypeError,
         "arm.controller_options: expected a mapping of feedback, retune, estimator"),
        (dict(controller_options={"feedbak": "lqr"}), ModelError,
         "arm.controller_options: unknown key 'feedbak'; expected one of feedback, retune, estimator, "
         "transition, state_weight, input_weight"),
    ]
    for changes, error, message in cases:
        with pytest.raises(error, match=_exact(message)):
            dataclasses.replace(single_mass, **changes)
    with pytest.raises(ModelTypeError, match=_exact("arm.motor: expected a flexarm Motor, got 'x'")):
        single_mass.with_motor("x")
    assert Arm("a", beam, motor).controller_options == {}


@pytest.mark.parametrize("mass, error", [(-0.01, ModelError), (0.0, ModelError), (math.inf, ModelError),
                                         ("142 g", ModelTypeError), (True, ModelTypeError)])
def test_with_tip_mass(single_mass, mass, error):
    with pytest.raises(error, match=_exact(f"tip mass: expected a finite number > 0 kg, got {mass!r}")):
        single_mass.with_tip_mass(mass)


@pytest.mark.parametrize("index, error", [(2, ModelError), (-1, ModelError), (True, ModelTypeError),
                                          ("0", ModelTypeError), (0.0, ModelTypeError)])
def test_mass_index(two_mass, index, error):
    with pytest.raises(error, match=_exact("mass index: expected")):
        two_mass.mass_transfer_function(index)
    assert two_mass.mass_transfer_function(np.int64(1)) is not None


# -- geometry --------------------------------------------------------------------------------
@pytest.mark.parametrize("args, error, message", [
    ((0.05, [0.1, 0.3, 0.2], [0.1] * 3), ModelError,
     "positions: expected strictly increasing radii, got positions[1] = 0.3 m followed by positions[2] = 0.2 m"),
    ((0.05, [0.1, 0.1], [0.1] * 2), ModelError, "positions: expected strictly increasing radii"),
    ((0.05, [-0.1, 0.1], [0.1] * 2), ModelError, "positions[0]: expected a radius > 0 m"),
    ((0.05, [0.1, "0.2"], [0.1] * 2), ModelTypeError, "positions[1]: expected a real number, got '0.2'"),
    ((0.05, [0.1, True], [0.1] * 2), ModelTypeError, "positions[1]: expected a real number, got True"),
    ((0.05, 0.1, [0.1]), ModelTypeError, "positions: expected a sequence of numbers, got 0.1"),
    ((0.05, [0.1, 0.2], [0.1]), ModelError, "masses: expected one mass per position (2), got 1"),
    ((0.05, [0.1, 0.2], [0.1, -1.0]), ModelError, "masses[1]: expected a mass > 0 kg, got -1 kg"),
    ((True, [0.1], [0.1]), ModelTypeError, "flexural_rigidity: expected a finite number > 0 N*m^2, got True"),
    ((-0.05, [0.1], [0.1]), ModelError, "flexural_rigidity: expected a finite number > 0 N*m^2, got -0.05"),
])
def test_beam_from_geometry(args, error, message):
    with pytest.raises(error, match=_exact(message)):
        beam_from_geometry(*args)


def test_distributed_and_identified_geometry_arguments():
    with pytest.raises(ModelTypeError, match=_exact("lumps: expected an integer >= 1, got '4'")):
        lumped_distributed_beam(0.5, 2.0, 0.12, 0.054, "4")
    with pytest.raises(ModelError, match=_exact("lumps: expected an integer >= 1, got 0")):
        lumped_distributed_beam(0.5, 2.0, 0.12, 0.054, 0)
    with pytest.raises(ModelError, match=_exact("length: expected a finite number > 0 m, got 0.0")):
        lumped_distributed_beam(0.0, 2.0, 0.12, 0.054, 4)
    with pytest.raises(ModelTypeError, match=_exact("beam: expected a flexarm Beam, got 'two-mass'")):
        radius_from_identified("two-mass")


# -- quantities ---------------------------------------------------------------------------------
@pytest.mark.parametrize("value, error, message", [
    ([1.0], UnitTypeError, "m: expected a number or a string with units (e.g. '1.5 kg'), got [1.0]"),
    (None, UnitTypeError, "m: expected a number or a string with units (e.g. '1.5 kg'), got None"),
    (False, UnitTypeError, "m: expected a quantity in kg, got False"),
    (10**400, UnitError, "m: expected a finite quantity in kg, got an integer too large for a float"),
    ("1" * (MAX_TEXT + 1) + " g", UnitError, f"m: {MAX_TEXT + 3} characters; a quantity has at most {MAX_TEXT}"),
    ("20 m", UnitError, "m: '20 m' has units of [length], expected a quantity convertible to kg"),
    ("__import__('os').system('true') g", UnitError, "m: cannot read"),
    ("1e999 g", UnitError, "m: expected a finite quantity, got '1e999 g'"),
])
def test_parse_quantity_refuses(value, error, message):
    with pytest.raises(error, match=_exact(message)):
        parse_quantity(value, "kg", field="m")


# -- arm files ----------------------------------------------------------------------------------
IDENTIFIED = 'name = "two"\n' + MOTOR + """
[beam]
masses = ["54 g", "54 g"]
stiffness = [["-78.58085695451548 N/m", "49.11303559657218 N/m"],
             ["12.278258899143045 N/m", "-9.822607119314435 N/m"]]
input = ["29.46782135794331 N/m", "-2.455651779828609 N/m"]
coupling = ["-6.159 lbf*in/rad", "2.053 lbf*in/rad"]
coupling_motor = "4.106 lbf*in/rad"

[maneuver]
distance = "200 mrad"
duration = "0.4 s"
"""
GEOMETRY = MOTOR + """
[beam]
flexural_rigidity = "0.1 N*m^2"
positions = ["0.25 m", "0.50 m", "0.75 m"]
masses = ["80 g", "60 g", "60 g"]
"""
DISTRIBUTED = MOTOR + """
[beam]
length = "0.5 m"
flexural_rigidity = "2 N*m^2"
linear_density = "0.12 kg/m"
tip_mass = "54 g"
lumps = 4
"""


def _write(tmp_path, text, name="arm.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def _read(tmp_path, text):
    return read_arm_file(_write(tmp_path, text))


def test_the_reference_files_are_valid(tmp_path, no_warnings):
    assert _read(tmp_path, IDENTIFIED).n == 2
    assert _read(tmp_path, GEOMETRY).n == 3
    assert _read(tmp_path, DISTRIBUTED).n == 4
    two = _read(tmp_path, IDENTIFIED)
    assert np.array_equal(two.beam.stiffness, flexarm.load_arm("two-mass").beam.stiffness)


@pytest.mark.parametrize("key", list(MOTOR_UNITS)[:5])
def test_motor_quantity_with_the_wrong_dimension_names_the_key(tmp_path, key):
    text = re.sub(rf'^{key} = .*$', f'{key} = "20 m"', IDENTIFIED, flags=re.M)
    unit = MOTOR_UNITS[key]
    with pytest.raises(UnitError, match=_exact(f"[motor] {key}: '20 m' has units of [length], "
                                               f"expected a quantity convertible to {unit}")):
        _read(tmp_path, text)


@pytest.mark.parametrize("key, value", [("inertia", '"-1 kg*m^2"'), ("torque_constant", '"0 N*m/A"'),
                                        ("current_limit", '"nan A"'), ("viscous_friction", '"-1 N*m*s/rad"'),
                                        ("current_limit", "inf")])
def test_motor_non_positive_or_non_finite(tmp_path, key, value):
    text = re.sub(rf'^{key} = .*$', f'{key} = {value}', IDENTIFIED, flags=re.M)
    with pytest.raises((ModelError, UnitError), match=rf"(motor\.|\[motor\] ){key}: expected a finite"):
        _read(tmp_path, text)


@pytest.mark.parametrize("edit, error, message", [
    # wrong dimension, every section
    (('masses = ["54 g", "54 g"]', 'masses = ["20 m", "54 g"]'), UnitError,
     "[beam] masses[0]: '20 m' has units of [length], expected a quantity convertible to kg"),
    (('input = ["29.46782135794331 N/m"', 'input = ["29.46782135794331 N"'), UnitError,
     "[beam] input[0]: '29.46782135794331 N' has units of "),
    (('coupling_motor = "4.106 lbf*in/rad"', 'coupling_motor = "4.106 kg"'), UnitError,
     "[beam] coupling_motor: '4.106 kg' has units of [mass], expected a quantity convertible to N*m/rad"),
    (('distance = "200 mrad"', 'distance = "200 mm"'), UnitError,
     "[maneuver] distance: '200 mm' has units of [length], expected a quantity convertible to rad"),
    (('duration = "0.4 s"', 'duration = "0.4 kg"'), UnitError, "[maneuver] duration: '0.4 kg' has units of [mass]"),
    # wrong types
    (('inertia = "6.24693e-4 kg*m^2"', "inertia = true"), UnitTypeError,
     "[motor] inertia: expected a quantity in kg*m^2, got True"),
    (('inertia = "6.24693e-4 kg*m^2"', "inertia = 1979-05-27"), UnitTypeError,
     "[motor] inertia: expected a number or a string with units"),
    (('inertia = "6.24693e-4 kg*m^2"', 'inertia = ["6e-4 kg*m^2"]'), ModelTypeError,
     "[motor] inertia: expected one quantity in kg*m^2, got ['6e-4 kg*m^2']"),
    (('masses = ["54 g", "54 g"]', 'masses = "54 g"'), ModelTypeError,
     "[beam] masses: expected a non-empty list of quantities in kg, got '54 g'"),
    (('masses = ["54 g", "54 g"]', 'masses = [["54 g"], "54 g"]'), ModelTypeError,
     "[beam] masses[0]: expected a quantity in kg, got a list"),
    (('masses = ["54 g", "54 g"]', 'masses = [true, "54 g"]'), UnitTypeError,
     "[beam] masses[0]: expected a quantity in kg, got True"),
    (('name = "two"', 'name = ["two"]'), ModelTypeError, "name: expected a non-empty string"),
    (('name = "two"', 'name = ""'), ModelError, "name: expected a non-empty string of at most 200 characters"),
    (('name = "two"', f'name = "{"x" * 201}"'), ModelError, "name: expected a non-empty string of at most 200"),
    (('[maneuver]\n', 'maneuver = 3\n[maneuvre]\n'), ModelError, "[top level] maneuvre: unknown key"),
    # values
    (('masses = ["54 g", "54 g"]', 'masses = ["54 g", "-54 g"]'), ModelError,
     "beam.masses[1]: expected a finite number > 0 kg, got -0.054"),
    (('masses = ["54 g", "54 g"]', 'masses = ["54 g", "0 g"]'), ModelError, "beam.masses[1]: expected a finite number > 0 kg"),
    (('masses = ["54 g", "54 g"]', 'masses = []'), ModelError, "[beam] masses: expected a non-empty list of quantities in kg"),
    (('distance = "200 mrad"', 'distance = "0 rad"'), ModelError,
     "maneuver.distance: expected a finite non-zero number in rad, got 0.0"),
    (('duration = "0.4 s"', 'duration = "-0.4 s"'), ModelError, "maneuver.duration: expected a finite number > 0, got -0.4"),
    # shapes
    (('masses = ["54 g", "54 g"]', 'masses = ["54 g", "54 g", "54 g"]'), ModelError,
     "[beam] stiffness: 2 rows but masses has 3; expected one row and one column per mass"),
    (('["12.278258899143045 N/m", "-9.822607119314435 N/m"]]', '["12.278258899143045 N/m"]]'), ModelError,
     "[beam] stiffness[1]: 1 entries; expected 2 (a square matrix, one row and one column per mass)"),
    (('input = ["29.46782135794331 N/m", "-2.455651779828609 N/m"]', 'input = ["29.46782135794331 N/m"]'),
     ModelError, "beam.input: expected shape (2,), got shape (1,)"),
    (('coupling = ["-6.159 lbf*in/rad", "2.053 lbf*in/rad"]', 'coupling = ["-6.159 lbf*in/rad"]'),
     ModelError, "beam.coupling: expected shape (2,), got shape (1,)"),
    # identities
    (('input = ["29.46782135794331 N/m"', 'input = ["-29.46782135794331 N/m"'), ModelError,
     "beam.input[0]: expected EI*B = -EI*A*1 (a rigid rotation stresses nothing)"),
    (('coupling_motor = "4.106 lbf*in/rad"', 'coupling_motor = "-4.106 lbf*in/rad"'), ModelError,
     "beam.coupling_motor: expected H*1 + h_(n+1) = 0"),
])
def test_bad_identified_files(tmp_path, edit, error, message):
    old, new = edit
    assert old in IDENTIFIED
    with pytest.raises(error, match=_exact(message)):
        _read(tmp_path, IDENTIFIED.replace(old, new, 1))


@pytest.mark.parametrize("text, section, key, allowed", [
    (IDENTIFIED + "\nfoo = 1\n", "maneuver", "foo", "distance, duration"),
    ("colour = 1\n" + IDENTIFIED, "top level", "colour", "beam, controller, maneuver, motor, name"),
    (IDENTIFIED.replace("[motor]", "[motor]\ninertai = 1"), "motor", "inertai",
     "coulomb_friction, current_limit, gear_efficiency, gear_ratio, hub_inertia, inertia, "
     "rotor_inertia, static_friction, torque_constant, viscous_friction"),
    (IDENTIFIED.replace("[beam]", "[beam]\nflexural_rigidity = 1"), "beam", "flexural_rigidity",
     "coupling, coupling_motor, damping, input, masses, stiffness"),
    (GEOMETRY.replace("[beam]", "[beam]\ntip_mass = 1"), "beam", "tip_mass",
     "damping, flexural_rigidity, masses, positions"),
    (DISTRIBUTED.replace("[beam]", "[beam]\npositions = []"), "beam", "positions",
     "damping, flexural_rigidity, length, linear_density, lumps, tip_mass"),
    (IDENTIFIED + "\n[controller]\nfeedbak = 'lqr'\n", "controller", "feedbak",
     "design_modes, estimator, feedback, input_weight, motor_loop, period, retune, "
     "state_weight, transition"),
])
def test_unknown_keys_name_the_key_and_the_allowed_ones(tmp_path, text, section, key, allowed):
    with pytest.raises(ModelError, match=_exact(f"[{section}] {key}: unknown key") + r".*"
                       + _exact(f"; expected one of {allowed}")):
        _read(tmp_path, text)


def test_a_typo_that_hides_the_beam_form_is_named(tmp_path):
    text = GEOMETRY.replace("positions =", "position =")
    with pytest.raises(ModelError, match=_exact("[beam] position: unknown key; expected one of coupling, "
                                                "coupling_motor, flexural_rigidity, input, length")):
        _read(tmp_path, text)


@pytest.mark.parametrize("edit, error, message", [
    (('positions = ["0.25 m", "0.50 m", "0.75 m"]', 'positions = ["0.25 m", "0.75 m", "0.50 m"]'), ModelError,
     "positions: expected strictly increasing radii, got positions[1] = 0.75 m followed by positions[2] = 0.5 m"),
    (('positions = ["0.25 m", "0.50 m", "0.75 m"]', 'positions = ["0.25 m", "0.25 m", "0.75 m"]'), ModelError,
     "positions: expected strictly increasing radii"),
    (('positions = ["0.25 m", "0.50 m", "0.75 m"]', 'positions = ["0 m", "0.50 m", "0.75 m"]'), ModelError,
     "positions[0]: expected a radius > 0 m (the hub is at x = 0), got 0 m"),
    (('positions = ["0.25 m", "0.50 m", "0.75 m"]', 'positions = ["0.25 m", "0.50 m"]'), ModelError,
     "[beam] positions: 2 entries but masses has 3; expected one position per mass"),
    (('positions = ["0.25 m", "0.50 m", "0.75 m"]', 'positions = ["0.25 m", "50 g", "0.75 m"]'), UnitError,
     "[beam] positions[1]: '50 g' has units of [mass], expected a quantity convertible to m"),
    (('flexural_rigidity = "0.1 N*m^2"', 'flexural_rigidity = "-0.1 N*m^2"'), ModelError,
     "flexural_rigidity: expected a finite number > 0 N*m^2, got -0.1"),
    (('flexural_rigidity = "0.1 N*m^2"', 'flexural_rigidity = "0.1 N*m"'), UnitError,
     "[beam] flexural_rigidity: '0.1 N*m' has units of"),
])
def test_bad_geometry_files(tmp_path, edit, error, message):
    old, new = edit
    assert old in GEOMETRY
    with pytest.raises(error, match=_exact(message)):
        _read(tmp_path, GEOMETRY.replace(old, new))


@pytest.mark.parametrize("edit, error, message", [
    (("lumps = 4", "lumps = 0"), ModelError, f"[beam] lumps: expected an integer from 1 to {MAX_MASSES}, got 0"),
    (("lumps = 4", f"lumps = {MAX_MASSES + 1}"), ModelError, f"[beam] lumps: expected an integer from 1 to {MAX_MASSES}"),
    (("lumps = 4", "lumps = true"), ModelTypeError, "[beam] lumps: expected an integer from 1 to 500, got True"),
    (("lumps = 4", "lumps = 4.0"), ModelTypeError, "[beam] lumps: expected an integer from 1 to 500, got 4.0"),
    (('length = "0.5 m"', 'length = "-0.5 m"'), ModelError, "length: expected a finite number > 0 m, got -0.5"),
    (('linear_density = "0.12 kg/m"', 'linear_density = "0.12 kg"'), UnitError,
     "[beam] linear_density: '0.12 kg' has units of [mass], expected a quantity convertible to kg/m"),
    (('tip_mass = "54 g"', 'tip_mass = "-54 g"'), ModelError, "tip_mass: expected a finite number >= 0 kg, got -0.054"),
])
def test_bad_distributed_files(tmp_path, edit, error, message):
    old, new = edit
    assert old in DISTRIBUTED
    with pytest.raises(error, match=_exact(message)):
        _read(tmp_path, DISTRIBUTED.replace(old, new))


@pytest.mark.parametrize("section, error, message", [
    ('transition = "-0.1 s"', ModelError, "[controller] transition: expected a finite number > 0 s, got -0.1"),
    ('transition = "0.1 kg"', UnitError, "[controller] transition: '0.1 kg' has units of [mass]"),
    ("input_weight = inf", ModelError, "[controller] input_weight: expected a finite number > 0, got inf"),
    ("input_weight = true", ModelTypeError, "[controller] input_weight: expected a finite number > 0, got True"),
    ('input_weight = "1"', ModelTypeError, "[controller] input_weight: expected a finite number > 0, got '1'"),
    ("state_weight = [1, 2, nan, 0]", ModelError,
     "[controller] state_weight[2]: expected a finite number >= 0, got nan"),
    ("state_weight = [1, 2, -1, 0]", ModelError, "[controller] state_weight[2]: expected a finite number >= 0, got -1"),
    ("state_weight = [1, true, 0, 0]", ModelTypeError,
     "[controller] state_weight[1]: expected a finite number >= 0, got True"),
    ("state_weight = [1, 2, 0]", ModelError,
     "[controller] state_weight: expected 4 numbers >= 0 (the diagonal of R1), got 3 entries [1, 2, 0]"),
    ('state_weight = "1 2 0 0"', ModelTypeError, "[controller] state_weight: expected 4 numbers >= 0"),
    ('feedback = "magic"', ModelError, "[controller] feedback: expected one of auto, lqr, sampled, got 'magic'"),
    ('estimator = 3', ModelError, "[controller] estimator: expected one of double-integration, acceleration, "
                                  "intermediate, output-error, got 3"),
])
def test_bad_controller_sections(tmp_path, section, error, message):
    with pytest.raises(error, match=_exact(message)):
        _read(tmp_path, IDENTIFIED + "\n[controller]\n" + section + "\n")


def test_sections_must_be_tables(tmp_path):
    with pytest.raises(ModelTypeError, match=_exact("[motor]: expected a table (a [motor] section), got 3")):
        _read(tmp_path, "motor = 3\n")
    with pytest.raises(ModelError, match=_exact("missing section [beam]")):
        _read(tmp_path, MOTOR)
    with pytest.raises(ModelTypeError, match=_exact("arm file: expected a TOML table, got [1]")):
        parse_arm([1])


# -- arm files: size, depth, safety ---------------------------------------------------------------
def test_file_too_large_is_refused_before_reading(tmp_path, monkeypatch):
    big = _write(tmp_path, IDENTIFIED + "#" * MAX_FILE_BYTES)
    monkeypatch.setattr("tomllib.loads", lambda *a, **k: pytest.fail("parsed a file that is too large"))
    with pytest.raises(ModelError, match=rf"arm file '.*arm\.toml': {big.stat().st_size} bytes; "
                                         rf"at most {MAX_FILE_BYTES} are accepted"):
        read_arm_file(big)


@pytest.mark.parametrize("key", ["masses", "input", "coupling"])
def test_huge_arrays_are_refused(tmp_path, key):
    values = ", ".join(['"1 g"'] * (MAX_MASSES + 1))
    text = re.sub(rf"^{key} = \[.*?\]$", f"{key} = [{values}]", IDENTIFIED, flags=re.M | re.S)
    with pytest.raises(ModelError, match=_exact(f"[beam] {key}: {MAX_MASSES + 1} entries; "
                                                f"at most {MAX_MASSES} are supported")):
        _read(tmp_path, text)


def test_huge_matrices_are_refused(tmp_path):
    rows = ", ".join(["[1]"] * (MAX_MASSES + 1))
    text = re.sub(r"^stiffness = \[\[.*?\]\]$", f"stiffness = [{rows}]", IDENTIFIED, flags=re.M | re.S)
    with pytest.raises(ModelError, match=_exact(f"[beam] stiffness: {MAX_MASSES + 1} rows; at most "
                                                f"{MAX_MASSES} are supported")):
        _read(tmp_path, text)
    long_row = "[" + ", ".join(["1"] * 100_000) + "]"
    text = re.sub(r"^stiffness = \[\[.*?\]\]$", f"stiffness = [{long_row}, [1]]", IDENTIFIED,
                  flags=re.M | re.S)
    started = time.perf_counter()
    with pytest.raises(ModelError, match=_exact("[beam] stiffness[0]: 100000 entries; expected 2")):
        _read(tmp_path, text)
    assert time.perf_counter() - started < 5.0


@pytest.mark.parametrize("snippet, message", [
    ("x = " + "[" * 100_000 + "]" * 100_000, f"arrays or tables nested deeper than {MAX_DEPTH} levels"),
    ("x = " + "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1), "arrays or tables nested deeper than"),
    ("x = " + "{a = " * 1000 + "1" + "}" * 1000, "arrays or tables nested deeper than"),
    ("a" + ".a" * 100_000 + " = 1", f"a dotted key of more than {MAX_DEPTH} parts"),
    ("[a" + ' . "b"' * 50_000 + "]", f"a dotted key of more than {MAX_DEPTH} parts"),
])
def test_deep_nesting_is_refused_fast_with_a_clear_message(tmp_path, snippet, message):
    path = _write(tmp_path, IDENTIFIED + "\n" + snippet + "\n")
    assert path.stat().st_size <= MAX_FILE_BYTES
    started = time.perf_counter()
    line = IDENTIFIED.count("\n") + 2
    with pytest.raises(ModelError, match=rf"arm file '.*': line {line}: " + _exact(message)):
        read_arm_file(path)
    assert time.perf_counter() - started < 2.0


def test_nesting_inside_strings_and_comments_does_not_count(tmp_path, no_warnings):
    text = IDENTIFIED.replace('name = "two"', 'name = "[[[[[[[[[[ a.b.c.d.e.f.g.h.i.j"  # [[[[[[[[[[ x.y.z.a.b.c.d.e.f')
    text += '\n[controller]\nestimator = """acceleration"""\n'
    arm = _read(tmp_path, text.replace('"""acceleration"""', "'acceleration'"))
    assert arm.name.startswith("[[[[")
    assert _read(tmp_path, text).controller_options == {"estimator": "acceleration"}


def test_many_unknown_keys_are_refused(tmp_path):
    junk = "\n".join(f"k{i} = {i}" for i in range(20_000))
    started = time.perf_counter()
    with pytest.raises(ModelError, match=_exact("[top level] k0: unknown key; expected one of beam, controller")):
        _read(tmp_path, junk + "\n" + IDENTIFIED)
    assert time.perf_counter() - started < 3.0


def test_not_a_regular_file_not_utf8_not_toml(tmp_path):
    with pytest.raises(ModelError, match=r"arm file '.*': not a regular file; expected an arm file \(TOML\)"):
        read_arm_file(tmp_path)
    from pathlib import Path
    if Path("/dev/zero").exists():
        with pytest.raises(ModelError, match="not a regular file"):
            flexarm.load_arm("/dev/zero")
    bad = tmp_path / "latin.toml"
    bad.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    with pytest.raises(ModelError, match=r"arm file '.*latin\.toml': not UTF-8 text"):
        read_arm_file(bad)
    with pytest.raises(ModelError, match=r"arm file '.*': not valid TOML \(.*line 1"):
        _read(tmp_path, "[motor\n")
    with pytest.raises(ModelError, match=r"arm file '.*missing\.toml': cannot read it \(No such file"):
        read_arm_file(tmp_path / "missing.toml")
    with pytest.raises(ModelTypeError, match=_exact("arm file: expected a path, got 3")):
        read_arm_file(3)


def test_parsing_executes_nothing(tmp_path, monkeypatch):
    """tomllib and pint's unit parser only: no eval/exec, no pickle, and code in a value is
    just an unreadable quantity."""
    def refuse(*args, **kwargs):
        raise AssertionError("eval/exec/pickle used while reading an arm file")

    monkeypatch.setattr(builtins, "eval", refuse)
    monkeypatch.setattr(builtins, "exec", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    monkeypatch.setattr(pickle, "load", refuse)
    assert _read(tmp_path, IDENTIFIED).n == 2
    marker = tmp_path / "pwned"
    payload = f"__import__('os').system('touch {marker}') g"
    with pytest.raises(UnitError, match=r"\[beam\] masses\[0\]: "):
        _read(tmp_path, IDENTIFIED.replace('masses = ["54 g"', f'masses = ["{payload}"'))
    assert not marker.exists()


def test_load_arm_arguments(tmp_path):
    with pytest.raises(ModelTypeError, match=_exact("arm: expected a preset name (single-mass, two-mass) "
                                                    "or the path of an arm file (.toml), got 3")):
        flexarm.load_arm(3)
    with pytest.raises(ModelError, match=_exact("arm: unknown preset ''; expected one of single-mass, two-mass")):
        flexarm.load_arm("")
    assert flexarm.load_arm(_write(tmp_path, IDENTIFIED)).n == 2


# -- controller constructors ------------------------------------------------------------------------
@pytest.mark.parametrize("cls, kwargs", [
    (ParabolicProfile, dict(distance=0.3, duration=1.0)),
    (QuasiParabolicProfile, dict(distance=0.2, duration=0.4, transition=0.1)),
])
@pytest.mark.parametrize("field, value, error, expected", [
    ("distance", True, DesignTypeError, "expected a finite number, got True"),
    ("distance", "0.3", DesignTypeError, "expected a finite number, got '0.3'"),
    ("distance", 0.0, DesignError, "expected a non-zero angle in rad, got 0"),
    ("duration", math.inf, DesignError, "expected a finite number, got inf"),
    ("duration", -1.0, DesignError, "expected a time > 0 s, got -1.0"),
    ("start", None, DesignTypeError, "expected a finite number, got None"),
    ("initial", math.nan, DesignError, "expected a finite number, got nan"),
])
def test_profiles(cls, kwargs, field, value, error, expected):
    with pytest.raises(error, match=_exact(f"profile.{field}: {expected}")):
        cls(**{**kwargs, field: value})
    profile = cls(**kwargs)
    with pytest.raises(DesignTypeError, match=_exact("profile derivative order: expected 0..4, got True")):
        profile.evaluate(0.1, True)
    with pytest.raises(DesignTypeError, match=_exact("t: expected a time in s (a number or an array of "
                                                     "numbers), got '0.1'")):
        profile.evaluate("0.1")
    assert cls(**{**kwargs, "start": np.int64(0)}).start == 0.0


def test_lqr_and_gains(two_mass):
    with pytest.raises(DesignTypeError, match=_exact("arm: expected a flexarm Arm (e.g. "
                                                     "flexarm.load_arm('two-mass')), got 'two-mass'")):
        lqr_design("two-mass", [1, 2, 0, 0])
    with pytest.raises(DesignTypeError, match=_exact("R1[1]: expected a real number, got '2'")):
        lqr_design(two_mass, [1, "2", 0, 0])
    with pytest.raises(DesignTypeError, match=_exact("R1[0]: expected a real number, got True")):
        lqr_design(two_mass, [True, 2, 0, 0])
    with pytest.raises(DesignError, match=_exact("R1: expected a finite 4x4 matrix or 4 diagonal entries, "
                                                 "got shape (3,)")):
        lqr_design(two_mass, [1, 2, 0])
    with pytest.raises(DesignTypeError, match=_exact("R2: expected a finite number > 0, got True")):
        lqr_design(two_mass, [1, 2, 0, 0], True)
    with pytest.raises(DesignTypeError, match=_exact("gains[0]: expected a real number, got '0.4'")):
        closed_loop_poles(two_mass, ["0.4", 0.5, 0.05, 0.18])
    with pytest.raises(DesignError, match=_exact("gains: expected 4 finite numbers")):
        closed_loop_poles(two_mass, [0.4, 0.5, math.nan, 0.18])


def test_optimal_filter_arguments(two_mass):
    with pytest.raises(DesignTypeError, match=_exact("filter zeros[0]: expected a number, got True")):
        optimal_filter_coefficients([True])
    with pytest.raises(DesignTypeError, match=_exact("filter zeros: expected a number, got '35'")):
        OptimalFilter("35")
    with pytest.raises(DesignError, match=_exact("filter zeros: expected right half-plane zeros b_j with "
                                                 "Re(b_j) > 0, got [-1.0]")):
        OptimalFilter((-1.0,))
    with pytest.raises(DesignTypeError, match=_exact("arm: expected a flexarm Arm, got 'two-mass'")):
        OptimalFilter.from_arm("two-mass")
    with pytest.raises(DesignTypeError, match=_exact("filter Q[1]: expected a real number, got '0.05'")):
        ise_cost([35.0], [1.0, "0.05", 0.0015])
    assert OptimalFilter.from_arm(two_mass).zeros


def test_feedforward_arguments(two_mass):
    profile = QuasiParabolicProfile(0.2, 0.4, 0.1)
    times = np.arange(0.0, 1.0, 0.006)
    with pytest.raises(DesignTypeError, match=_exact("arm: expected a flexarm Arm, got 'two-mass'")):
        Feedforward.design("two-mass", profile, times)
    with pytest.raises(DesignTypeError, match=_exact("arm: expected a flexarm Arm, got None")):
        feedforward_filters(None)
    with pytest.raises(DesignTypeError, match=_exact("profile: expected a rest-to-rest profile "
                                                     "(QuasiParabolicProfile or ParabolicProfile), got 0.2")):
        Feedforward.design(two_mass, 0.2, times)
    with pytest.raises(DesignTypeError, match=_exact("times[1]: expected a real number, got '0.1'")):
        Feedforward.design(two_mass, profile, [0.0, "0.1"])
    with pytest.raises(DesignTypeError, match=_exact("times: expected a 1-D array of finite times, got '0 1'")):
        filter_response(([1.0], [1.0, 1.0]), profile, "0 1")
    with pytest.raises(DesignError, match=_exact("times: expected strictly increasing sample times")):
        Feedforward.design(two_mass, profile, [0.0, 0.2, 0.1])
    filters = feedforward_filters(two_mass)
    with pytest.raises(DesignTypeError, match=_exact("mass index: expected an integer 0..1, got True")):
        filters.mass_filter(True, 0.054)
    with pytest.raises(DesignError, match=_exact("mass index: expected an integer 0..1, got 2")):
        filters.mass_filter(2, 0.054)
    with pytest.raises(DesignTypeError, match=_exact("tip_mass: expected a finite number > 0 kg, got '54 g'")):
        filters.motor_filter("54 g")
