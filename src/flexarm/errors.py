"""Exceptions and warnings raised by flexarm, and the checks that raise them.

Every error names the offending field, the value it got and what was expected, so a
user can fix the input without reading a traceback. All derive from ``FlexarmError``;
each is *either* a ``ValueError`` (a wrong value) *or* a ``TypeError`` (a wrong type),
never both::

    FlexarmError (Exception)                      any flexarm error
    ├── FlexarmValueError (also ValueError)       a value is wrong
    │   ├── ModelError          an arm, beam or motor description (or arm file) is invalid
    │   ├── UnitError           a quantity cannot be read or has the wrong dimension
    │   ├── DesignError         a controller cannot be designed for the arm or options
    │   └── SimulationError     a simulation was asked for with inconsistent settings
    └── FlexarmTypeError (also TypeError)         a value has the wrong *type*
        ├── ModelTypeError      ... in a model description
        ├── UnitTypeError       ... where a quantity is expected
        ├── DesignTypeError     ... in a design argument
        └── SimulationTypeError ... in a simulation argument

Below the two flavours every class has a single base. Only ``FlexarmValueError`` and
``FlexarmTypeError`` have two, ``FlexarmError`` and the built-in exception: that is what
makes ``except FlexarmError`` catch everything flexarm raises while ``except ValueError``
and ``except TypeError`` keep their usual meaning.

Wrong types — a string, a bool, ``None`` or a list where a number is expected, an
object that is not an :class:`~flexarm.model.arm.Arm` where one is expected — raise the
``*TypeError`` flavour of the domain error (:func:`type_error`: ``ModelError`` →
``ModelTypeError``). It is a ``TypeError`` and a ``FlexarmError``, but *not* the domain
error nor a ``ValueError``: ``except ModelError`` does not catch a ``ModelTypeError``.
To catch both flavours of a domain, catch ``(ModelError, ModelTypeError)``; to catch
every flexarm error, ``FlexarmError``. Numbers are never parsed from strings outside
:func:`flexarm.units.parse_quantity`; a bool is never taken as 0 or 1.

``FlexarmWarning`` (a ``UserWarning``) is the base of flexarm's warnings; a
``ModelConsistencyWarning`` reports a model that breaks an identity of the paper by
more than rounding but less than the error threshold (see
:class:`~flexarm.model.arm.Beam`).
"""

from __future__ import annotations

import math
import numbers
import reprlib

import numpy as np

__all__ = ["FlexarmError", "FlexarmValueError", "FlexarmTypeError",
           "ModelError", "UnitError", "DesignError", "SimulationError",
           "ModelTypeError", "UnitTypeError", "DesignTypeError", "SimulationTypeError",
           "FlexarmWarning", "ModelConsistencyWarning",
           "type_error", "describe", "positive_number", "finite_number", "real_array",
           "check_numbers"]


class FlexarmError(Exception):
    """Base class of all flexarm errors (raise one of its flavours, not this class)."""


class FlexarmValueError(FlexarmError, ValueError):
    """A value is wrong: out of range, inconsistent, or not readable (a ``ValueError``)."""


class FlexarmTypeError(FlexarmError, TypeError):
    """A value has the wrong type, e.g. a string or a bool where a number is expected
    (a ``TypeError``, not a ``ValueError``)."""


class ModelError(FlexarmValueError):
    """An arm, beam or motor description is invalid."""


class UnitError(FlexarmValueError):
    """A quantity could not be parsed or has the wrong physical dimension."""


class DesignError(FlexarmValueError):
    """A controller cannot be designed for the given arm or options."""


class SimulationError(FlexarmValueError):
    """A simulation was asked for with inconsistent settings."""


class ModelTypeError(FlexarmTypeError):
    """A model field has the wrong type (the ``TypeError`` flavour of :class:`ModelError`)."""


class UnitTypeError(FlexarmTypeError):
    """A quantity is neither a number nor a string with units (the ``TypeError`` flavour
    of :class:`UnitError`)."""


class DesignTypeError(FlexarmTypeError):
    """A design argument has the wrong type (the ``TypeError`` flavour of
    :class:`DesignError`)."""


class SimulationTypeError(FlexarmTypeError):
    """A simulation argument has the wrong type (the ``TypeError`` flavour of
    :class:`SimulationError`)."""


class FlexarmWarning(UserWarning):
    """Base class of flexarm's warnings."""


class ModelConsistencyWarning(FlexarmWarning):
    """A model breaks one of the paper's identities by more than rounding, but is used."""


_TYPE_ERRORS: dict[type, type] = {
    FlexarmError: FlexarmTypeError, FlexarmValueError: FlexarmTypeError,
    ModelError: ModelTypeError, UnitError: UnitTypeError, DesignError: DesignTypeError,
    SimulationError: SimulationTypeError,
}


def type_error(error: type[FlexarmError]) -> type[FlexarmError]:
    """The ``TypeError`` flavour of ``error`` (``ModelError`` → ``ModelTypeError``, …).

    ``error`` itself when it is already a ``TypeError`` or has no registered flavour
    (a subclass defined elsewhere, e.g. a scenario error), so that what callers catch
    never changes.
    """
    if issubclass(error, TypeError):
        return error
    return _TYPE_ERRORS.get(error, error)


_REPR = reprlib.Repr()
_REPR.maxlevel = 6
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = _REPR.maxfrozenset = 30
_REPR.maxstring = _REPR.maxother = _REPR.maxlong = 200


def describe(value: object) -> str:
    """Short representation of a value for error messages (at most 80 characters).

    Containers are represented lazily (:mod:`reprlib`, the first 30 items and 6 levels),
    so a huge or deeply nested value costs no more than a small one; NumPy scalars as
    Python numbers (``-0.01``, not ``np.float64(-0.01)``).
    """
    if isinstance(value, np.generic):  # a NumPy scalar reads as the number it is
        value = value.item()
    if isinstance(value, (list, tuple, dict, set, frozenset)):
        text = _REPR.repr(value)
    else:
        text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _is_number_type(value) -> bool:
    """A real number: not a bool, a string, ``None``, a container or a complex number
    (a NumPy array of one real number counts as a number)."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        return False
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "fiu" and value.size == 1
    if isinstance(value, numbers.Real):
        return True
    if isinstance(value, (numbers.Complex, list, tuple, dict, set, frozenset)):
        return False
    return hasattr(value, "__float__")


def _as_float(name: str, value, error: type[FlexarmError], expected: str) -> float:
    """``float(value)`` of a real number; the ``TypeError`` flavour of ``error`` for other
    types, ``error`` if it does not convert (overflow)."""
    if not _is_number_type(value):
        raise type_error(error)(f"{name}: expected {expected}, got {describe(value)}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise error(f"{name}: expected {expected}, got {describe(value)}") from None


def positive_number(name: str, value, *, error: type[FlexarmError] = FlexarmValueError,
                    allow_zero: bool = False, unit: str = "") -> float:
    """``value`` as a finite float ``> 0`` (``>= 0`` with ``allow_zero``), else ``error``.

    The message names ``name``, the value received and what was expected. A value that
    is not a real number (a string, a bool, ``None``, a list, a complex number) raises
    the ``TypeError`` flavour of ``error`` (:func:`type_error`).
    """
    suffix = f" {unit}" if unit else ""
    expected = f"a finite number >= 0{suffix}" if allow_zero else f"a finite number > 0{suffix}"
    number = _as_float(name, value, error, expected)
    if not math.isfinite(number) or number < 0 or (number == 0 and not allow_zero):
        raise error(f"{name}: expected {expected}, got {describe(value)}")
    return number


def finite_number(name: str, value, *, error: type[FlexarmError] = FlexarmValueError,
                  nonzero: bool = False, unit: str = "") -> float:
    """``value`` as a finite float (``!= 0`` with ``nonzero``), else ``error``.

    Like :func:`positive_number` for quantities of either sign (an angle, a time
    origin); wrong types raise the ``TypeError`` flavour of ``error``.
    """
    suffix = f" in {unit}" if unit else ""
    expected = f"a finite non-zero number{suffix}" if nonzero else f"a finite number{suffix}"
    number = _as_float(name, value, error, expected)
    if not math.isfinite(number) or (nonzero and number == 0):
        raise error(f"{name}: expected {expected}, got {describe(value)}")
    return number


def check_numbers(name: str, value, *, error: type[FlexarmError] = FlexarmValueError,
                  complex_ok: bool = False) -> None:
    """Raise the ``TypeError`` flavour of ``error`` unless ``value`` holds only numbers.

    ``value`` is a number, a NumPy array or a (nested) list/tuple of them. Strings,
    bytes, bools, ``None`` and other objects are refused, naming the first offending
    entry (``name[i][j]``): NumPy would otherwise read ``"1.5"`` as 1.5 and ``True``
    as 1. Complex numbers are accepted with ``complex_ok``.
    """
    def bad(where: str, item) -> FlexarmError:
        kind = "a number" if complex_ok else "a real number"
        return type_error(error)(f"{where}: expected {kind}, got {describe(item)}")

    allowed = "fiuc" if complex_ok else "fiu"
    stack = [(name, value)]
    while stack:
        where, item = stack.pop()
        if isinstance(item, np.ndarray):
            if item.dtype.kind == "O":
                stack.extend((f"{where}[{i}]" if item.ndim == 1 else where, v)
                             for i, v in reversed(list(enumerate(item.ravel()))))
            elif item.dtype.kind not in allowed:
                raise bad(where, item.tolist() if item.size <= 30 else item)
        elif isinstance(item, (list, tuple)):
            stack.extend((f"{where}[{i}]", v) for i, v in reversed(list(enumerate(item))))
        elif _is_number_type(item):
            continue
        elif complex_ok and isinstance(item, numbers.Complex) and not isinstance(item, (bool, np.bool_)):
            continue
        else:
            raise bad(where, item)


def real_array(name: str, value, *, error: type[FlexarmError] = FlexarmValueError,
               shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``value`` as a finite float array (of ``shape`` if given), else ``error``.

    Entries that are not numbers raise the ``TypeError`` flavour of ``error``
    (:func:`check_numbers`); ragged rows, a wrong shape or non-finite entries raise
    ``error``. The message names ``name``, what was received and what was expected.
    """
    check_numbers(name, value, error=error)
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise error(f"{name}: expected a regular array of numbers (rows of equal length)"
                    f"{'' if shape is None else f' of shape {shape}'}, got {describe(value)}") from None
    if shape is not None and array.shape != shape:
        raise error(f"{name}: expected shape {shape}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise error(f"{name}: expected finite numbers, got {describe(array.tolist())}")
    return array
