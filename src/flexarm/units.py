"""Units at the edges: parse user quantities with pint, return SI floats.

Inside flexarm every number is SI (kg, m, s, rad, A, N·m). Strings such as ``"133g"``,
``"0.5 mrad"`` or ``"0.674 lbf*in/rad"`` are converted here, and only here.

Bare numbers
    In arm files and from Python a bare number (``0.054``, ``"0.054"``) is taken as
    already SI: arm files are written with care, identified matrices are often pasted
    as plain numbers, and the library's callers pass SI floats. On the command line
    (``require_unit=True``, used by every quantity option of :mod:`flexarm.cli`) a bare
    number is refused: ``--payload 133`` would otherwise be a 133 kg tip, ``--noise 5``
    five radians. The error names the option, the value and a unit to use, e.g.
    ``--payload: '133' has no unit; expected a mass such as '133 g' or '0.133 kg'``. A
    bare ``0`` is accepted (zero in any unit).

Ambiguous unit symbols (refused everywhere, arm files included)
    pint reads ``gr`` as the grain (64.8 mg: ``133gr`` is 8.6 g, not 133 g), ``dr`` as
    the dram (1.77 g) and ``ct`` as the carat (0.2 g; also a centi-tonne). These symbols,
    and their prefixed forms (``mgr``, ``kgr``), are refused with a message naming what
    pint would have read; the spelled-out names (``grain``, ``dram``, ``carat``) are
    accepted, as they cannot be a typo for gram. ``oz`` is accepted: it is the
    avoirdupois ounce (28.35 g; the troy ounce is ``ozt``, the fluid ounce ``floz``, a
    volume, refused for a mass by its dimension). See :data:`AMBIGUOUS_SYMBOLS`.
"""

from __future__ import annotations

import hashlib
import math
import numbers
import os
import re
from functools import lru_cache

from .errors import UnitError, UnitTypeError, describe

__all__ = ["AMBIGUOUS_SYMBOLS", "parse_quantity", "unit_cache_folder"]

#: pint unit (as pint names it) → (spelled-out names accepted, what pint reads the
#: symbol as). A symbol (or prefixed symbol) reading as one of these units is refused.
AMBIGUOUS_SYMBOLS = {
    "grain": (("grain",), "a grain is 64.8 mg; write 'g' for grams, 'grain' for grains"),
    "dram": (("dram",), "a dram is 1.77 g; write 'g' for grams, 'dram' for drams"),
    "apothecary_dram": (("drachm", "dram"), "a drachm is 3.89 g; write 'g' for grams"),
    "carat": (("carat",), "a carat is 0.2 g, and 'ct' is also a centi-tonne; write 'g' for "
                          "grams, 'carat' for carats"),
}
#: the SI unit of a CLI quantity → (what it is, a smaller everyday unit, its size in SI)
_SUGGESTIONS = {"kg": ("a mass", "g", 1e-3), "rad": ("an angle", "mrad", 1e-3),
                "s": ("a time", "ms", 1e-3), "m": ("a length", "mm", 1e-3)}

MAX_TEXT = 100  # characters: a quantity is short; longer text is refused, not evaluated
# a plain decimal number, then the unit expression (evaluated by pint as units only)
_NUMBER = re.compile(r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf))\s*(.*?)\s*$",
                     re.IGNORECASE)


def unit_cache_folder():
    """Where pint keeps its parsed unit definitions for flexarm (``pathlib.Path``): the
    user's cache folder (``platformdirs``), ``flexarm/pint/<installation>`` below it.

    ``<installation>`` names the pint installation (a hash of its folder and version):
    pint's cached definitions record the absolute paths of the files they include, so a
    cache written by another environment — a virtual environment since deleted — sends
    pint to files that are gone (``FileNotFoundError``; flexarm would then parse the
    definitions on every start, tests/test_units.py)."""
    import platformdirs
    import pint

    installation = os.path.dirname(os.path.abspath(pint.__file__))
    key = hashlib.sha256(f"{installation}\0{pint.__version__}".encode()).hexdigest()[:16]
    return platformdirs.user_cache_path("flexarm", appauthor=False) / "pint" / key


@lru_cache(maxsize=1)
def _registry():
    """pint's unit registry, built on first use: pint is imported only when a quantity
    with units is parsed (it imports dask when dask is installed, which the arm side
    must not load).

    Parsing pint's definition files takes about 0.25 s; pint keeps the parsed result
    in :func:`unit_cache_folder` (``cache_folder``: files named by the hash of the
    definitions, pint's and Python's versions; local files only, no network), which
    makes later builds about 0.02 s. The cached registry holds the same definitions, so
    every conversion is the same to the bit (tested). If the cache cannot be used (a
    read-only home, a file another process is still writing) the registry is built
    from the definitions, as without a cache."""
    import pint

    try:
        folder = unit_cache_folder()
        folder.mkdir(parents=True, exist_ok=True)
        return pint.UnitRegistry(cache_folder=folder)
    except Exception:  # noqa: BLE001 - any failure of the cache: build without it
        return pint.UnitRegistry()


def _dimensionality_error() -> type:
    import pint

    return pint.DimensionalityError


@lru_cache(maxsize=64)
def _target(unit: str):
    """The pint unit ``unit`` (parsed once: pint re-parses a string target every time)."""
    return _registry().parse_units(unit)


def _no_unit(value, number: float, unit: str, field: str) -> UnitError:
    """The error for a bare number where a unit is required."""
    text = value.strip() if isinstance(value, str) else repr(value)
    kind, small, size = _SUGGESTIONS.get(unit, ("a quantity", None, None))
    if small is None:
        example = f"'{text} {unit}'"
    elif unit == "s":  # a bare time is most likely seconds: suggest them first
        example = f"'{text} s' or '{number / size:g} ms'"
    else:
        example = f"'{text} {small}' or '{number * size:g} {unit}'"
    return UnitError(f"{field}: '{text}' has no unit; expected {kind} such as {example}")


def _check_symbols(ureg, units_text: str, value, field: str) -> None:
    """Refuse the ambiguous unit symbols of :data:`AMBIGUOUS_SYMBOLS` in ``units_text``."""
    for token in re.findall(r"[^\W\d]\w*", units_text):
        try:
            readings = ureg.parse_unit_name(token)
        except Exception:
            continue
        for prefix, name, _suffix in readings:
            if name in AMBIGUOUS_SYMBOLS:
                spelled, meaning = AMBIGUOUS_SYMBOLS[name]
                if any(word in token.lower() for word in spelled):
                    continue
                raise UnitError(f"{field}: {describe(value)}: the unit {token!r} is ambiguous "
                                f"(read as {prefix}{name}: {meaning})")


def parse_quantity(value: str | float | int, unit: str, *, field: str,
                   require_unit: bool = False) -> float:
    """Convert ``value`` to a float in ``unit`` (an SI unit string).

    Parameters
    ----------
    value
        A string with units (``"54 g"``), or a bare number taken as SI (unless
        ``require_unit``).
    unit
        The SI unit to convert to, e.g. ``"kg"``, ``"rad"``, ``"s"``.
    field
        Name used in error messages (e.g. ``"--payload"``).
    require_unit
        Refuse a bare number other than zero (the command line's rule; see the module's
        docstring), with a message suggesting a unit.

    Raises
    ------
    UnitError
        If the text is not a quantity, has the wrong dimension, is not finite, uses an
        ambiguous unit symbol (``gr``, ``dr``, ``ct``), or (``require_unit``) has no unit.
    UnitTypeError
        (a ``TypeError``, not a ``UnitError``) when
        ``value`` is neither a number nor a string (a bool, a list, a date, ``None``).

    Notes
    -----
    The text is matched against a plain decimal number followed by a unit expression of
    at most :data:`MAX_TEXT` characters in all; only the unit part is given to pint,
    which reads it as units (no Python is evaluated), and repeated powers such as
    ``10**10**10`` are refused before pint sees them.
    """
    if isinstance(value, bool):
        raise UnitTypeError(f"{field}: expected a quantity in {unit}, got {describe(value)}")
    if isinstance(value, numbers.Real):
        try:
            number = float(value)
        except OverflowError:
            raise UnitError(f"{field}: expected a finite quantity in {unit}, got an integer "
                            f"too large for a float ({value.bit_length()} bits)") from None
    elif isinstance(value, str):
        text = value.strip()
        if not text:
            raise UnitError(f"{field}: expected a quantity in {unit}, got an empty string")
        if len(text) > MAX_TEXT:
            raise UnitError(f"{field}: {len(text)} characters; a quantity has at most {MAX_TEXT}")
        match = _NUMBER.match(text)
        if match is None or re.search(r"\d\s*(\*\*|\^)\s*\d+\s*(\*\*|\^)", match.group(2)):
            raise UnitError(
                f"{field}: cannot read {describe(value)} as a quantity (expected a number and "
                f"a unit, e.g. '1.5 {unit}')")
        ureg = _registry()
        try:
            magnitude = float(match.group(1))
            units = ureg.parse_units(match.group(2)) if match.group(2) else None
        except UnitError:
            raise
        except Exception:  # pint raises many types for malformed text
            raise UnitError(
                f"{field}: cannot read {describe(value)} as a quantity (expected e.g. '1.5 {unit}')"
            ) from None
        if units is not None:
            _check_symbols(ureg, match.group(2), value, field)
        quantity = magnitude if units is None else ureg.Quantity(magnitude, units)
        if isinstance(quantity, (int, float)) or quantity.unitless:  # a bare number
            number = float(quantity if isinstance(quantity, (int, float)) else quantity.magnitude)
            if (require_unit and number != 0 and math.isfinite(number)
                    and unit not in ("", "dimensionless")):
                raise _no_unit(value, number, unit, field)
        else:
            try:
                number = float(quantity.to(_target(unit)).magnitude)
            except _dimensionality_error():
                raise UnitError(
                    f"{field}: {describe(value)} has units of {quantity.dimensionality}, "
                    f"expected a quantity convertible to {unit}"
                ) from None
    else:
        raise UnitTypeError(f"{field}: expected a number or a string with units (e.g. '1.5 {unit}'), "
                            f"got {describe(value)}")
    if (require_unit and not isinstance(value, str) and number != 0
            and unit not in ("", "dimensionless") and math.isfinite(number)):
        raise _no_unit(value, number, unit, field)
    if not math.isfinite(number):
        raise UnitError(f"{field}: expected a finite quantity, got {describe(value)}")
    return number
