"""Ranges from text: ``"20g:200g:10"`` (start:stop:count), ``"54g,133g"`` or ``"0.1mrad"``
(:func:`parse_range`), and the command-line counts and bounded ranges of ``flexarm sweep``
and ``flexarm compare``.

Part of :mod:`flexarm.analysis.sweep` (docs/sweeps.md).
"""

from __future__ import annotations


from ...errors import FlexarmValueError, UnitError, describe
from ...units import parse_quantity
from .grid import MAX_SWEEP_RUNS

__all__ = ["parse_range"]

def _tidy(value: float) -> float:
    """``value`` rounded to 12 significant digits (0.06000000000000001 → 0.06)."""
    return float(f"{value:.12g}")


def _is_bare(text: str) -> bool | None:
    """True for a bare number, False for a quantity, None for a bare 0 (unit-free)."""
    try:
        number = float(text)
    except ValueError:
        return False
    return None if number == 0 else True


def parse_range(text: str, unit: str, field: str, *, positive: bool = False,
                non_negative: bool = False, require_unit: bool = False) -> list[float]:
    """Values in SI ``unit`` from ``text``.

    ``"20g:200g:10"``
        ``count`` (an integer >= 2) values evenly spaced from start to stop, both
        included (either order). Give both endpoints units or neither (a bare 0 goes
        with either).
    ``"54g,133g"``
        the listed values, in that order.
    ``"0.1mrad"``
        one value.

    A bare number is SI (as everywhere in flexarm); a dimensionless quantity takes
    ``unit="dimensionless"``. ``positive`` / ``non_negative`` check every value. Errors
    (:class:`~flexarm.errors.UnitError`) name ``field``, the text and what was expected.
    """
    if not isinstance(text, str):
        if isinstance(text, (int, float)) and not isinstance(text, bool):
            text = repr(text)
        else:
            raise UnitError(f"{field}: expected text such as '20g:200g:10', '54g,133g' or "
                            f"'54g', got {describe(text)}")
    spec = text.strip()
    if not spec:
        raise UnitError(f"{field}: expected a value, a comma list or start:stop:count, got an empty string")
    if ":" in spec:
        parts = [part.strip() for part in spec.split(":")]
        if len(parts) != 3 or not all(parts):
            raise UnitError(f"{field}: expected start:stop:count (e.g. '20g:200g:10'), got {describe(text)}")
        start_text, stop_text, count_text = parts
        try:
            count = int(count_text)
        except ValueError:
            raise UnitError(f"{field}: the count of {describe(text)} must be an integer >= 2, "
                            f"got {describe(count_text)}") from None
        if count < 2:
            raise UnitError(f"{field}: the count of {describe(text)} must be an integer >= 2, "
                            f"got {count} (give a single value instead)")
        bare = {_is_bare(start_text), _is_bare(stop_text)} - {None}
        if len(bare) > 1:
            raise UnitError(f"{field}: {describe(text)} gives units on one endpoint only; give "
                            f"both endpoints units (a bare number is SI, {unit})")
        start = parse_quantity(start_text, unit, field=field, require_unit=require_unit)
        stop = parse_quantity(stop_text, unit, field=field, require_unit=require_unit)
        values = [_tidy(start + (stop - start) * i / (count - 1)) for i in range(count)]
    else:
        parts = [part.strip() for part in spec.split(",")]
        if not all(parts):
            raise UnitError(f"{field}: empty item in the list {describe(text)}")
        values = [_tidy(parse_quantity(part, unit, field=field, require_unit=require_unit))
                  for part in parts]
    for value in values:
        if positive and not value > 0:
            raise UnitError(f"{field}: expected values > 0 {unit}, got {value:g} {unit} from {describe(text)}")
        if non_negative and not value >= 0:
            raise UnitError(f"{field}: expected values >= 0 {unit}, got {value:g} {unit} from {describe(text)}")
    return values


def _count(text, field: str, *, minimum: int = 1, maximum: int | None = None,
           limit: str = "") -> int:
    """``text`` read as an integer in ``[minimum, maximum]``, else
    :class:`~flexarm.errors.FlexarmValueError`.

    ``limit`` explains ``maximum`` in the message (e.g. ``" (the most runs in one
    sweep)"``).
    """
    try:
        value = int(str(text).strip())
    except ValueError:
        raise FlexarmValueError(f"{field}: expected an integer >= {minimum}, got {text!r}") from None
    if value < minimum:
        raise FlexarmValueError(f"{field}: expected an integer >= {minimum}, got {text!r}")
    if maximum is not None and value > maximum:
        raise FlexarmValueError(f"{field}: expected an integer <= {maximum}{limit}, got {text!r}")
    return value


def _range_size(text) -> int | None:
    """How many values :func:`parse_range` would give for ``text``, read without
    building them; ``None`` if ``text`` is malformed (``parse_range`` then says why)."""
    if not isinstance(text, str):
        return None
    spec = text.strip()
    if ":" not in spec:
        return spec.count(",") + 1
    parts = spec.split(":")
    if len(parts) != 3:
        return None
    try:
        return int(parts[2].strip())
    except ValueError:
        return None


def _bounded_range(text, unit: str, field: str, **checks) -> list[float]:
    """:func:`parse_range`, refusing more than :data:`MAX_SWEEP_RUNS` values before any
    is built (``"20g:200g:10000000000"`` is one error line, not a hung process)."""
    size = _range_size(text)
    if size is not None and size > MAX_SWEEP_RUNS:
        what = "the count of" if ":" in text else "the number of values in"
        raise FlexarmValueError(f"{field}: {what} {describe(text)} must be at most {MAX_SWEEP_RUNS} "
                           f"(the most runs in one sweep), got {size}")
    # a quantity with a dimension needs its unit on the command line (as flexarm simulate)
    return parse_range(text, unit, field, require_unit=bool(unit), **checks)
