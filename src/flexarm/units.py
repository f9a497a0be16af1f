"""Units at the edges: parse user quantities with pint, return SI floats.

Inside flexarm every number is SI (kg, m, s, rad, A, N·m). Strings such as ``"133g"``,
``"0.5 mrad"`` or ``"0.674 lbf*in/rad"`` are converted here, and only here; a bare
number is taken as already SI.
"""

from __future__ import annotations

import math
import numbers
import re
from functools import lru_cache

from .errors import UnitError, UnitTypeError, describe

__all__ = ["parse_quantity"]

MAX_TEXT = 100  # characters: a quantity is short; longer text is refused, not evaluated
# a plain decimal number, then the unit expression (evaluated by pint as units only)
_NUMBER = re.compile(r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf))\s*(.*?)\s*$",
                     re.IGNORECASE)


@lru_cache(maxsize=1)
def _registry():
    """pint's unit registry, built on first use: pint is imported only when a quantity
    with units is parsed (it imports dask when dask is installed, which the arm side
    must not load)."""
    import pint

    return pint.UnitRegistry()


def _dimensionality_error() -> type:
    import pint

    return pint.DimensionalityError


@lru_cache(maxsize=64)
def _target(unit: str):
    """The pint unit ``unit`` (parsed once: pint re-parses a string target every time)."""
    return _registry().parse_units(unit)


def parse_quantity(value: str | float | int, unit: str, *, field: str) -> float:
    """Convert ``value`` to a float in ``unit`` (an SI unit string).

    Parameters
    ----------
    value
        A string with units (``"54 g"``), or a bare number taken as SI.
    unit
        The SI unit to convert to, e.g. ``"kg"``, ``"rad"``, ``"s"``.
    field
        Name used in error messages (e.g. ``"--payload"``).

    Raises
    ------
    UnitError
        If the text is not a quantity, has the wrong dimension, or is not finite.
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
        except Exception:  # pint raises many types for malformed text
            raise UnitError(
                f"{field}: cannot read {describe(value)} as a quantity (expected e.g. '1.5 {unit}')"
            ) from None
        quantity = magnitude if units is None else ureg.Quantity(magnitude, units)
        if isinstance(quantity, (int, float)):
            number = float(quantity)
        elif quantity.unitless:  # a bare number in a string is SI too
            number = float(quantity.magnitude)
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
    if not math.isfinite(number):
        raise UnitError(f"{field}: expected a finite quantity, got {describe(value)}")
    return number
