"""What every ``flexarm`` command shares: the parser that fails in one line, warnings as one
line, quantities with units, printing for people."""

from __future__ import annotations

import argparse
import math
import sys

from ..units import parse_quantity

__all__ = ["UsageError", "Parser", "show_warning", "warn", "quantity", "human", "grams",
           "progress", "json_ready", "seed_number"]


class UsageError(Exception):
    pass


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump
        raise UsageError(message)


def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """``warnings.showwarning`` for the CLI: one line, ``flexarm: warning: <message>``."""
    text = " ".join(str(message).splitlines()).strip() or category.__name__
    print(f"flexarm: warning: {text}", file=sys.stderr if file is None else file, flush=True)


def warn(text: str) -> None:
    """One line on stderr, ``flexarm: warning: <text>`` (printed directly: Python's
    warning registry would show a repeated message only once per process)."""
    print(f"flexarm: warning: {text}", file=sys.stderr, flush=True)


def quantity(text: str, unit: str, field: str) -> float:
    """A CLI quantity: units required (a bare number other than 0 is refused)."""
    return parse_quantity(text, unit, field=field, require_unit=True)


def human(value) -> str:
    """A value as printed for people: floats to 6 significant digits."""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def grams(kg: float) -> str:
    return f"{kg * 1e3:.4g} g"


def progress(index: int, total: int, label: str) -> None:
    print(f"[{index + 1}/{total}] {label}", file=sys.stderr, flush=True)


def json_ready(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, list):
        return [json_ready(v) for v in value]
    return value


def seed_number(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value
