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


# -- issue 16: bare numbers and ambiguous unit symbols ----------------------------------------
@pytest.mark.parametrize("text, unit, message", [
    ("133", "kg", "--x: '133' has no unit; expected a mass such as '133 g' or '0.133 kg'"),
    ("5", "rad", "--x: '5' has no unit; expected an angle such as '5 mrad' or '0.005 rad'"),
    ("2", "s", "--x: '2' has no unit; expected a time such as '2 s' or '2000 ms'"),
    (133, "kg", "--x: '133' has no unit"),
])
def test_a_bare_number_is_refused_where_a_unit_is_required(text, unit, message):
    with pytest.raises(UnitError) as caught:
        parse_quantity(text, unit, field="--x", require_unit=True)
    assert str(caught.value).startswith(message)


@pytest.mark.parametrize("text", ["0", 0, "0.0", " 0 "])
def test_a_bare_zero_needs_no_unit(text):
    assert parse_quantity(text, "rad", field="--x", require_unit=True) == 0.0


def test_bare_numbers_stay_si_by_default_and_nan_is_still_not_finite():
    assert parse_quantity("133", "kg", field="x") == 133.0  # arm files, Python callers
    with pytest.raises(UnitError, match="expected a finite quantity"):
        parse_quantity("nan", "kg", field="x", require_unit=True)


@pytest.mark.parametrize("text, token, reading", [
    ("133gr", "gr", "grain"), ("0.1 kgr", "kgr", "kilograin"), ("2 dr", "dr", "dram"),
    ("5 ct", "ct", "carat"), ("5 g*gr/g", "gr", "grain"),
])
@pytest.mark.parametrize("require_unit", [False, True])
def test_ambiguous_unit_symbols_are_refused(text, token, reading, require_unit):
    with pytest.raises(UnitError) as caught:
        parse_quantity(text, "kg", field="--payload", require_unit=require_unit)
    message = str(caught.value)
    assert message.startswith(f"--payload: '{text}': the unit '{token}' is ambiguous (read as {reading}")
    assert "write 'g' for grams" in message


@pytest.mark.parametrize("text, expected", [
    ("1 grain", 64.79891e-6), ("1 dram", 1.7718452e-3), ("1 carat", 2e-4), ("1 oz", 28.349523e-3),
    ("133 g", 0.133), ("1 mg", 1e-6),
])
def test_spelled_out_units_and_ounces_are_accepted(text, expected):
    assert_allclose(parse_quantity(text, "kg", field="x", require_unit=True), expected, rtol=1e-6)


_CONVERSIONS = [("133g", "kg"), ("0.674 lbf*in/rad", "N*m/rad"), ("6 in", "m"), ("10 deg", "rad"),
                ("0.5mrad", "rad"), ("300 ms", "s"), ("3 oz", "kg"), ("1.5 kgf*cm", "N*m")]


def _converted(registry):
    return [registry.Quantity(text).to(unit).magnitude for text, unit in _CONVERSIONS]


def test_the_unit_cache_gives_the_same_conversions_to_the_bit(tmp_path, monkeypatch):
    import pint

    from flexarm import units

    plain = _converted(pint.UnitRegistry())
    folder = tmp_path / "cache"
    monkeypatch.setattr(units, "unit_cache_folder", lambda: folder)
    units._registry.cache_clear()
    try:
        written = units._registry()              # parses the definitions, writes the cache
        assert list(folder.glob("*.pickle")) and written.cache_folder == folder
        units._registry.cache_clear()
        read = units._registry()                 # from the cache
        assert _converted(written) == plain and _converted(read) == plain
        assert parse_quantity("133 g", "kg", field="x") == 0.133
    finally:
        units._registry.cache_clear()
    # the comparison sees a changed definition
    changed = pint.UnitRegistry()
    changed.define("inch = 2.55 cm = in")
    assert _converted(changed) != plain


def test_an_unusable_unit_cache_falls_back_to_parsing(tmp_path, monkeypatch):
    from flexarm import units

    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setattr(units, "unit_cache_folder", lambda: blocker / "pint")
    units._registry.cache_clear()
    try:
        assert units._registry().cache_folder is None
        assert parse_quantity("54 g", "kg", field="x") == 0.054
    finally:
        units._registry.cache_clear()


def test_a_unit_cache_of_another_environment_is_not_read(tmp_path, monkeypatch):
    """pint's cached definitions record the absolute paths of the files they include: a
    cache written from another copy of pint's files, since deleted (a removed virtual
    environment), makes pint itself fail (FileNotFoundError), and flexarm would parse
    the definitions on every start. flexarm's cache folder names the pint installation,
    so each environment has its own."""
    import shutil
    from pathlib import Path

    import pint
    import platformdirs

    from flexarm import units

    source = Path(pint.__file__).parent
    old = tmp_path / "old-venv" / "pint"
    old.mkdir(parents=True)
    for name in ("default_en.txt", "constants_en.txt"):
        shutil.copy(source / name, old / name)
    shared = tmp_path / "shared"
    pint.UnitRegistry(str(old / "default_en.txt"), cache_folder=shared)
    shutil.rmtree(old)
    with pytest.raises(FileNotFoundError):
        pint.UnitRegistry(cache_folder=shared)
    monkeypatch.setattr(platformdirs, "user_cache_path", lambda *args, **kwargs: tmp_path / "user")
    here = units.unit_cache_folder()
    assert here.parent == tmp_path / "user" / "pint"
    monkeypatch.setattr(pint, "__file__", str(old / "__init__.py"))
    assert units.unit_cache_folder() != here
