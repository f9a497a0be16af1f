"""Quantities at the edges: pint parsing to SI."""

import pytest
from numpy.testing import assert_allclose

from flexarm.errors import UnitError, UnitTypeError
from flexarm.units import parse_quantity


@pytest.mark.parametrize("text, unit, expected", [
    ("133g", "kg", 0.133), ("54 g", "kg", 0.054), ("0.12136 lb", "kg", 0.055048),
    ("0.5mrad", "rad", 5e-4), ("2 s", "s", 2.0), ("300 ms", "s", 0.3),
    ("0.674 lbf*in/rad", "N*m/rad", 0.0761518), ("6 in", "m", 0.1524), (0.2, "kg", 0.2),
    ("0.2", "kg", 0.2), ("10 deg", "rad", 0.174533),
])
def test_parse_quantity(text, unit, expected):
    assert_allclose(parse_quantity(text, unit, field="x"), expected, rtol=1e-5)


@pytest.mark.parametrize("text, message, error", [
    ("20 m", r"--payload: '20 m' has units of \[length\], expected a quantity convertible to kg",
     UnitError),
    ("heavy", "--payload: cannot read 'heavy' as a quantity", UnitError),
    ("", "--payload: expected a quantity in kg, got an empty string", UnitError),
    ("nan g", "--payload: expected a finite quantity", UnitError),
    (True, "--payload: expected a quantity in kg", UnitTypeError),
])
def test_bad_quantities_name_field_value_and_expectation(text, message, error):
    with pytest.raises(error, match=message):
        parse_quantity(text, "kg", field="--payload")
