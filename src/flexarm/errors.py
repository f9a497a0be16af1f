"""Exceptions raised by flexarm.

Every error names the offending field, the value it got and what was expected, so a
user can fix the input without reading a traceback. All derive from ``FlexarmError``,
which is a ``ValueError`` so generic callers can still catch it.
"""

from __future__ import annotations

__all__ = ["FlexarmError", "ModelError", "UnitError", "DesignError", "SimulationError"]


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
