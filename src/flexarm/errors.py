"""Exceptions raised by flexarm.

Every error names the offending field, the value it got and what was expected, so a
user can fix the input without reading a traceback. All derive from ``FlexarmError``,
which is a ``ValueError`` so generic callers can still catch it.
"""

from __future__ import annotations

import math

__all__ = ["FlexarmError", "ModelError", "UnitError", "DesignError", "SimulationError",
           "describe", "positive_number"]


class FlexarmError(ValueError):
    """Base class of all flexarm errors."""


class ModelError(FlexarmError):
    """An arm, beam or motor description is invalid."""


class UnitError(FlexarmError):
    """A quantity could not be parsed or has the wrong physical dimension."""


class DesignError(FlexarmError):
    """A controller cannot be designed for the given arm or options."""


class SimulationError(FlexarmError):
    """A simulation was asked for with inconsistent settings."""


def describe(value: object) -> str:
    """Short representation of a value for error messages."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def positive_number(name: str, value, *, error: type[FlexarmError] = FlexarmError,
                    allow_zero: bool = False, unit: str = "") -> float:
    """``value`` as a finite float ``> 0`` (``>= 0`` with ``allow_zero``), else ``error``.

    The message names ``name``, the value received and what was expected.
    """
    suffix = f" {unit}" if unit else ""
    expected = f"a finite number >= 0{suffix}" if allow_zero else f"a finite number > 0{suffix}"
    if isinstance(value, bool):
        raise error(f"{name}: expected {expected}, got {describe(value)}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise error(f"{name}: expected {expected}, got {describe(value)}") from None
    if not math.isfinite(number) or number < 0 or (number == 0 and not allow_zero):
        raise error(f"{name}: expected {expected}, got {describe(value)}")
    return number
