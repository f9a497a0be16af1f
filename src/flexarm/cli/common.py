"""What every ``flexarm`` command shares: the parser that fails in one line, warnings as one
line, quantities with units, printing for people."""

from __future__ import annotations

import argparse
import math
import re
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


def band_option(text: str | None, option: str = "--band") -> tuple[float, float]:
    """``"low,high"`` frequencies with units (e.g. ``"2 rad/s,100 rad/s"``, ``"0.5Hz,15Hz"``:
    hertz are cycles, times 2π) as ``(low, high)`` [rad/s]; ``None`` gives the excitation's
    default band (:data:`flexarm.control.excitation.DEFAULT_BAND`)."""
    from ..control.excitation import DEFAULT_BAND
    from ..errors import FlexarmValueError

    if text is None:
        return DEFAULT_BAND
    parts = str(text).split(",")
    if len(parts) != 2:
        raise FlexarmValueError(f"{option}: expected two frequencies 'low,high', e.g. "
                                f"'2 rad/s,100 rad/s', got {text!r}")
    low, high = (_angular_frequency(p.strip(), option) for p in parts)
    if not 0 < low < high:
        raise FlexarmValueError(f"{option}: expected 0 < low < high, got {text!r}")
    return float(low), float(high)


def _angular_frequency(text: str, option: str) -> float:
    """``text`` [rad/s]. pint takes the radian as dimensionless, so ``1 Hz`` would convert
    to ``1 rad/s``: a frequency in hertz (cycles per second) is converted by 2π here."""
    if re.search(r"hz|hertz", text, flags=re.IGNORECASE):
        return 2.0 * math.pi * quantity(text, "Hz", option)
    return quantity(text, "rad/s", option)


def excitation_option(arm, controller: str, band: str | None):
    """``--controller``/``--band`` of ``flexarm simulate`` and ``flexarm run``: the
    excitation for ``arm`` over ``--band`` if ``controller`` is ``excite``, else ``None``
    (and ``--band`` refused: it is the excitation's)."""
    from ..control.excitation import build_excitation
    from ..errors import DesignError, FlexarmValueError
    from ..names import EXCITATION_KIND

    if controller != EXCITATION_KIND:
        if band is not None:
            raise FlexarmValueError(f"--band: the band of the excitation; expected it with "
                                    f"--controller {EXCITATION_KIND}, got --controller {controller}")
        return None
    try:
        return build_excitation(arm, band=band_option(band))
    except DesignError as exc:
        text = str(exc)
        if text.startswith("band: "):
            raise FlexarmValueError(f"--band: {band!r}: {text[len('band: '):]}") from None
        raise


def add_band_option(parser) -> None:
    """``--band`` of the commands that run the identification experiment (``simulate``,
    ``run``: ``--controller excite``, docs/identification.md)."""
    parser.add_argument("--band", help="excite: the band to excite, 'low,high' with units "
                        "(e.g. '2 rad/s,100 rad/s' or '0.3Hz,16Hz'; default 2-100 rad/s)")
