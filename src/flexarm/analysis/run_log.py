"""Run logs: a run's time series as the controller read it, and offline estimation from it.

A run log has **one row per controller sample** and SI columns whose names carry their
units (format version 1, ``docs/run-logs.md``):

====================================  ===============================================
column                                what
====================================  ===============================================
``t_s``                               the sample instant the controller was given [s]
``motor_angle_rad``                   the motor angle it read (encoder) [rad]
``mass1_angle_rad`` … ``massN_angle_rad``  the mass angles it read, base to tip [rad]
``current_command_A``                 the current it returned (applied one sample later) [A]
====================================  ===============================================

These are the columns the payload estimator uses (``t_s``, ``motor_angle_rad``,
``mass*_angle_rad``) plus the command; :func:`read_run_log` requires them. A log
written by :func:`write_run_log` adds, for study only (never used by the estimator):
``true_t_s``, ``true_motor_angle_rad``, ``true_mass1_angle_rad`` … ``true_massN_angle_rad``,
``true_motor_velocity_rad_per_s`` (the plant's true values), ``applied_current_A`` (after
the amplifier's saturation), ``tip_reference_rad`` and ``running_estimate_kg`` (the
controller's own running payload estimate, NaN while it has none; adaptive controllers
only).

CSV: a plain header row of column names, then the rows; floats written in the shortest
form that reads back exactly (``repr``), NaN as ``nan``. No comment lines and no
metadata. Written with the standard library's :mod:`csv` (an arm's PC writes logs
without the analysis extra); read with pandas. Parquet: the same columns (float64) and schema metadata under
:data:`PARQUET_METADATA_KEY`, a JSON object with ``format``, ``version``, ``arm``,
``period_s``, ``masses``, ``seed``, ``tip_mass_kg`` (the simulated arm's true tip mass)
and ``payload_estimate_kg`` (the controller's released estimate, or null).

:func:`estimate_from_log` feeds an estimator (``ctrl.estimator`` of an adaptive
controller, see :func:`offline_estimator`) the logged samples in order, as the
controller fed it, until it is done; ``flexarm estimate ARM LOG`` prints the result.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from ..conventions import TIME_SLACK
from ..errors import FlexarmValueError, describe
from ..extras import require_analysis
from ..outputs import temporary_beside

__all__ = ["RunLog", "RunLogError", "OfflineEstimate", "write_run_log", "write_log_table",
           "load_log_writer", "read_run_log",
           "run_log_columns", "offline_estimator", "estimator_settings", "estimate_from_log",
           "estimate_figure", "run_log_figure",
           "LOG_SUFFIXES", "PARQUET_METADATA_KEY", "TIME_TOLERANCE", "FORMAT_VERSION"]

#: Suffixes of the two formats (case-insensitive).
LOG_SUFFIXES = (".csv", ".parquet")
#: Key of the Parquet schema metadata (a JSON object).
PARQUET_METADATA_KEY = b"flexarm.run_log"
FORMAT_VERSION = 1
#: Relative tolerance of every time step against the controller period.
TIME_TOLERANCE = 1e-6

TIME, MOTOR, CURRENT = "t_s", "motor_angle_rad", "current_command_A"
_MASS = re.compile(r"^mass(\d+)_angle_rad$")
_TRUE_MASS = re.compile(r"^true_mass(\d+)_angle_rad$")
#: Optional columns read into :attr:`RunLog.extra` when present (never used by the estimator).
EXTRA_COLUMNS = ("true_t_s", "true_motor_angle_rad", "true_motor_velocity_rad_per_s",
                 "applied_current_A", "tip_reference_rad", "running_estimate_kg", "phase")


class RunLogError(FlexarmValueError):
    """A run log cannot be read, or is not a valid log for the arm: the message names the
    file, the column (and row: 1 is the first sample), what was found and what was
    expected."""


def mass_column(i: int) -> str:
    """Name of the column of mass ``i`` (1 = nearest the motor, ``n`` = the tip)."""
    return f"mass{i}_angle_rad"


def run_log_columns(n: int) -> tuple[str, ...]:
    """The required columns of a log for an arm of ``n`` masses, in order."""
    return (TIME, MOTOR, *(mass_column(i) for i in range(1, n + 1)), CURRENT)


def _suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in LOG_SUFFIXES:
        raise RunLogError(f"{path}: expected a .csv or .parquet file, got "
                          f"{'no suffix' if not suffix else repr(path.suffix)}")
    return suffix


# ---------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------
def _log_table(result) -> dict[str, np.ndarray]:
    """The columns of ``result``'s log, in order."""
    n = result.arm.n
    steps = len(result.t)
    columns = {TIME: np.arange(steps) * result.period,  # the controller's clock (k·T)
               MOTOR: np.asarray(result.measured_motor_angle, dtype=float)}
    # what the sensors delivered: one angle per mass, or those at the points of a
    # reduced design model (issue 12), in their order
    for i in range(result.measured_mass_angles.shape[1]):
        columns[mass_column(i + 1)] = np.asarray(result.measured_mass_angles[:, i], dtype=float)
    columns[CURRENT] = np.asarray(result.current_command, dtype=float)
    columns["true_t_s"] = np.asarray(result.t, dtype=float)
    columns["true_motor_angle_rad"] = np.asarray(result.motor_angle, dtype=float)
    for i in range(n):
        columns[f"true_mass{i + 1}_angle_rad"] = np.asarray(result.mass_angles[:, i], dtype=float)
    columns["true_motor_velocity_rad_per_s"] = np.asarray(result.motor_velocity, dtype=float)
    columns["applied_current_A"] = np.asarray(result.current, dtype=float)
    if "tip_reference" in result.signals:
        columns["tip_reference_rad"] = np.asarray(result.signals["tip_reference"], dtype=float)
    if "payload_estimate_kg" in result.signals:
        columns["running_estimate_kg"] = np.asarray(result.signals["payload_estimate_kg"],
                                                    dtype=float)
    if "phase" in result.signals:  # the supervisor's phase of 6.2.3 (a code, no unit)
        columns["phase"] = np.asarray(result.signals["phase"], dtype=float)
    return columns


def _metadata(result) -> dict:
    estimate = result.payload_estimate
    return {"format": "flexarm run log", "version": FORMAT_VERSION, "arm": result.arm.name,
            "period_s": float(result.period),
            "masses": int(np.shape(result.measured_mass_angles)[1]),
            "seed": result.seed, "tip_mass_kg": float(result.arm.tip_mass),
            "payload_estimate_kg": None if estimate is None else float(estimate)}


def write_run_log(result, path) -> Path:
    """Write the log of a :class:`~flexarm.sim.simulate.SimulationResult` to ``path``.

    The format follows the suffix: ``.csv`` or ``.parquet``. ``t_s`` is the controller's
    clock ``k·T`` (the instants it was given; with a
    :class:`~flexarm.sim.faults.SampleJitter` fault the true instants are in
    ``true_t_s``); the angle columns are the sensors' output, what the controller read —
    a NaN a fault fed it is written as ``nan`` (and refused by :func:`read_run_log`).
    The file is written to a temporary file beside ``path`` and renamed into place.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    RunLogError
        If the suffix is neither ``.csv`` nor ``.parquet``.
    flexarm.extras.MissingExtraError
        For ``.parquet`` without pyarrow (a CSV log needs only the standard library).
    FlexarmValueError
        If the folder cannot be created; an ``OSError`` while writing propagates (no
        file is left behind).
    """
    return write_log_table(_log_table(result), path, metadata=_metadata(result))


def write_log_table(columns: Mapping[str, np.ndarray], path, *,
                    metadata: dict | None = None) -> Path:
    """Write float ``columns`` (name → 1-D array, all of one length, in order) to ``path``
    as :func:`write_run_log` writes a log, to a temporary file beside ``path`` renamed into
    place. (``flexarm run`` and ``flexarm virtual-arm`` write their logs with it.)

    ``.csv``: written with the standard library (:func:`_write_csv`: floats as ``repr``,
    NaN as ``nan``), so that a computer without the analysis extra writes it — an arm's
    PC; ``metadata`` is not written. ``.parquet``: float64 columns, ``metadata`` as JSON
    under :data:`PARQUET_METADATA_KEY`; needs pyarrow (``flexarm[analysis]``).

    Raises
    ------
    RunLogError
        If the suffix is neither ``.csv`` nor ``.parquet``.
    flexarm.extras.MissingExtraError
        For ``.parquet`` without pyarrow: one line saying what to install (nothing is
        written).
    FlexarmValueError
        If a column is not 1-D or the columns differ in length.
    """
    path = Path(path)
    suffix = _suffix(path)
    arrays = {name: np.asarray(values, dtype=float) for name, values in columns.items()}
    lengths = {name: values.shape for name, values in arrays.items()}
    if len(set(lengths.values())) > 1 or any(len(shape) != 1 for shape in lengths.values()):
        raise FlexarmValueError(f"{path}: expected 1-D log columns of one length, got the shapes "
                                + ", ".join(f"{name} {shape}" for name, shape in lengths.items()))
    if suffix == ".parquet":
        pa, pq = _parquet_writer(f"writing the run log {path}")
    tmp = temporary_beside(path, "run log")
    try:
        if suffix == ".csv":
            with open(tmp, "w", encoding="utf-8", newline="") as handle:
                _write_csv(arrays, handle)
        else:
            table = pa.table({name: pa.array(values, type=pa.float64())
                              for name, values in arrays.items()})
            if metadata is not None:
                table = table.replace_schema_metadata(
                    {PARQUET_METADATA_KEY: json.dumps(metadata).encode()})
            pq.write_table(table, tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)  # gone already once moved into place
    return path


def _write_csv(arrays: Mapping[str, np.ndarray], handle) -> None:
    """The CSV of a log: a header row of the column names, then one row per sample, each
    float as ``repr`` (the shortest text that reads back bit for bit: ``-0.0``, ``nan``,
    ``inf``, ``5e-324``), ``\\n`` line ends — byte for byte what pandas'
    ``DataFrame.to_csv(index=False, na_rep="nan", lineterminator="\\n")`` wrote before
    (``tests/test_extras.py`` compares them)."""
    writer = csv.writer(handle, lineterminator="\n")
    writer.writerow(list(arrays))
    writer.writerows(zip(*(map(repr, values.tolist()) for values in arrays.values())))


def _parquet_writer(what: str):
    """``(pyarrow, pyarrow.parquet)``, imported; a one-line
    :class:`~flexarm.extras.MissingExtraError` naming ``what`` if pyarrow is not installed."""
    require_analysis(what, modules=("pyarrow",))
    import pyarrow as pa
    import pyarrow.parquet as pq

    return pa, pq


def load_log_writer(path, field: str = "run log") -> None:
    """Check, before any work, that a log can be written at ``path`` on this computer, and
    load its writer now: nothing to load for ``.csv`` (the standard library); pyarrow for
    ``.parquet``, a one-line :class:`~flexarm.extras.MissingExtraError` naming ``field``
    (``"--log"``) and what to install if it is not installed. ``flexarm run`` calls it
    before its loop, so that it never runs an arm for a log it cannot write, and writes
    the log as soon as the run ends.

    Raises
    ------
    RunLogError
        If the suffix is neither ``.csv`` nor ``.parquet``.
    """
    path = Path(path)
    if _suffix(path) == ".parquet":
        _parquet_writer(f"{field} {path}")


# ---------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------
def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class RunLog:
    """A run log as read by :func:`read_run_log` (arrays read-only, SI units).

    Attributes
    ----------
    path
        The file it was read from.
    t
        Sample instants ``t_s`` [s], shape ``(N,)``.
    motor_angle
        ``motor_angle_rad`` [rad], shape ``(N,)``.
    mass_angles
        ``mass1_angle_rad`` … ``massN_angle_rad`` [rad], shape ``(N, n)``.
    current_command
        ``current_command_A`` [A], shape ``(N,)``.
    extra
        The optional columns present (``true_*``, ``applied_current_A``,
        ``tip_reference_rad``, ``running_estimate_kg``), by column name; may hold NaN
        (also read from an empty CSV cell or a Parquet null).
    metadata
        The Parquet schema metadata (:data:`PARQUET_METADATA_KEY`); empty for CSV.
    period
        The sample period the times were checked against [s] (``None`` for a log of one
        row read without a period).
    """

    path: str
    t: np.ndarray
    motor_angle: np.ndarray
    mass_angles: np.ndarray
    current_command: np.ndarray
    extra: Mapping[str, np.ndarray]
    metadata: Mapping[str, object]
    period: float | None

    @property
    def n(self) -> int:
        """Number of masses."""
        return self.mass_angles.shape[1]

    @property
    def tip_angle(self) -> np.ndarray:
        """The measured tip angle (the last mass column) [rad]."""
        return self.mass_angles[:, -1]

    def __len__(self) -> int:
        return self.t.size


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _shown(value) -> str:
    """A found value for a message: a float as a number (``nan``, ``inf``), else its repr;
    an empty CSV cell as such."""
    if isinstance(value, str):
        if value.strip() == "":
            return "an empty cell"
        number = _number(value)
        return describe(value) if number is None else repr(number)
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return describe(value)


class _Columns:
    """The columns of a file: ``names`` in order, ``rows``, and ``floats(name)``.

    ``convert(name)`` returns ``(values, None)``, or ``(None, (row, found))`` for the
    first entry that is not a number (``found`` describes it)."""

    def __init__(self, path: Path, names: list[str], rows: int, convert) -> None:
        self.path, self.names, self.rows = path, names, rows
        self._convert = convert

    def floats(self, name: str, *, finite: bool) -> np.ndarray:
        """The column as floats: every entry finite (``finite``), or NaN allowed, an empty
        CSV cell then read as NaN (an optional column)."""
        values, bad = self._convert(name, not finite)
        if bad is not None:
            row, found = bad
            raise RunLogError(f"{self.path}: column {name!r}, row {row + 1}: found {found}; "
                              "expected a number")
        if finite:
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:
                row = int(bad[0])
                raise RunLogError(f"{self.path}: column {name!r}, row {row + 1}: found "
                                  f"{_shown(values[row])}; expected a finite number")
        return values


def _csv_floats(raw: np.ndarray, empty_is_nan: bool):
    """Text cells as floats (exactly as Python reads them: what ``repr`` wrote reads back
    bit for bit); empty cells as NaN if ``empty_is_nan``."""
    if empty_is_nan:
        raw = np.where(np.char.strip(raw) == "", "nan", raw)
    try:
        return raw.astype(float), None
    except ValueError:
        pass
    for row, text in enumerate(raw):
        if _number(text) is None:
            return None, (row, _shown(str(text)))
    raise AssertionError("unreachable: a column that does not convert has a bad entry")


def _read_csv(path: Path, handle, n: int) -> _Columns:
    import pandas as pd

    try:
        text = handle.read().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RunLogError(f"{path}: cannot read it as CSV (not UTF-8 text: byte {exc.start} is "
                          f"{exc.object[exc.start:exc.start + 1]!r})") from None
    if not text.strip():
        raise RunLogError(_empty(path, n))
    header = next((row for row in csv.reader(io.StringIO(text)) if row), [])
    _check_unique(path, header)
    try:
        frame = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False,
                            na_filter=False, skip_blank_lines=True, index_col=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError) as exc:
        message = " ".join(str(exc).split())
        raise RunLogError(f"{path}: cannot read it as CSV ({message})") from None
    names = [str(name) for name in frame.columns]

    def convert(name, empty_is_nan):
        return _csv_floats(np.array(frame[name].to_numpy(dtype=object), dtype=str), empty_is_nan)

    return _Columns(path, names, len(frame), convert)


def _read_parquet(path: Path, handle) -> tuple[_Columns, dict]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(handle)
    except (pa.ArrowException, OSError, ValueError) as exc:
        message = " ".join(str(exc).split())
        raise RunLogError(f"{path}: cannot read it as Parquet ({message})") from None
    names = [str(name) for name in table.column_names]
    _check_unique(path, names)
    metadata = {}
    raw = (table.schema.metadata or {}).get(PARQUET_METADATA_KEY)
    if raw is not None:
        try:
            metadata = json.loads(raw)
        except ValueError:
            metadata = {}
        if not isinstance(metadata, dict):
            metadata = {}

    def convert(name, null_is_nan):
        column = table.column(name).combine_chunks()
        if column.null_count and not null_is_nan:
            row = int(np.flatnonzero(column.is_null().to_numpy(zero_copy_only=False))[0])
            return None, (row, "a missing value (null)")
        if not (pa.types.is_floating(column.type) or pa.types.is_integer(column.type)):
            # a column of text (or bools, dates...): its first entry
            return None, (0, f"{describe(column[0].as_py())} (a column of type {column.type})")
        values = column.to_numpy(zero_copy_only=False)  # nulls become NaN
        return np.asarray(values, dtype=float), None

    return _Columns(path, names, table.num_rows, convert), metadata


def _check_unique(path: Path, names: list[str]) -> None:
    seen = set()
    for name in names:
        if name in seen:
            raise RunLogError(f"{path}: column {name!r} appears more than once; expected each "
                              "column once")
        seen.add(name)


def _empty(path: Path, n: int) -> str:
    return (f"{path}: the file is empty; expected a header row ({', '.join(run_log_columns(n))}) "
            "and one row per controller sample")


def _listing(names, limit: int = 8) -> str:
    """``a, b, c`` (at most ``limit`` names, then ``… (k more)``), or ``none``."""
    names = list(names)
    if not names:
        return "none"
    shown = ", ".join(names[:limit])
    return shown if len(names) <= limit else f"{shown}, … ({len(names) - limit} more)"


def read_run_log(path, n: int, *, period: float | None = None, missing: bool = False) -> RunLog:
    """Read and check a run log (``.csv`` or ``.parquet``) for an arm of ``n`` masses.

    Parameters
    ----------
    path
        The log file.
    n
        Number of masses of the arm: the log must have exactly the mass columns
        ``mass1_angle_rad`` … ``mass{n}_angle_rad``.
    period
        The controller period [s]: every step of ``t_s`` must equal it within
        :data:`TIME_TOLERANCE` (relative). ``None``: the first step is the reference.
    missing
        Let the angle columns hold NaN (an empty CSV cell reads as NaN): samples the
        controller was given as missing (a real-time run's lost samples, which
        ``flexarm run`` logs so), for replaying the controller over the log; the
        estimator cannot take them (:func:`estimate_from_log` needs the default).

    Returns
    -------
    RunLog

    Raises
    ------
    RunLogError
        One line naming the file, and the column and row (1 = the first sample) where it
        applies, what was found and what was expected: the file cannot be read or is
        empty or has no rows; a required column is missing or appears twice; a required
        column holds text or a non-finite value (an optional column may hold NaN, not
        text); the number of mass columns is not ``n``; the times do not increase or
        their steps are not the period.
    """
    path = Path(path)
    suffix = _suffix(path)
    if not (isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 1):
        raise RunLogError(f"n: expected a number of masses >= 1, got {describe(n)}")
    if period is not None and not (isinstance(period, (int, float)) and math.isfinite(period)
                                   and period > 0):
        raise RunLogError(f"period: expected a time > 0 in s, got {describe(period)}")
    try:
        with open(path, "rb") as handle:
            if os.fstat(handle.fileno()).st_size == 0:
                raise RunLogError(_empty(path, n))
            if suffix == ".csv":
                columns, metadata = _read_csv(path, handle, n), {}
            else:
                columns, metadata = _read_parquet(path, handle)
    except OSError as exc:
        raise RunLogError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    names = columns.names
    if not names:
        raise RunLogError(_empty(path, n))
    expected_masses = [mass_column(i) for i in range(1, n + 1)]
    masses = [name for name in names if _MASS.match(name)]
    for name in (TIME, MOTOR):
        if name not in names:
            raise RunLogError(f"{path}: column {name!r} missing; expected the columns "
                              f"{', '.join(run_log_columns(n))} (found: {_listing(names)})")
    if len(masses) != n:
        raise RunLogError(f"{path}: found {len(masses)} mass-angle column"
                          f"{'' if len(masses) == 1 else 's'} ({_listing(masses)}); expected "
                          f"{n} for an arm of {n} mass{'' if n == 1 else 'es'} "
                          f"({', '.join(expected_masses)})")
    for name in expected_masses + [CURRENT]:
        if name not in names:
            raise RunLogError(f"{path}: column {name!r} missing; expected the columns "
                              f"{', '.join(run_log_columns(n))} (found: {_listing(names)})")
    if columns.rows == 0:
        where = " after the header" if suffix == ".csv" else ""
        raise RunLogError(f"{path}: no rows{where}; expected one row per controller sample")
    t = columns.floats(TIME, finite=True)
    motor = columns.floats(MOTOR, finite=not missing)
    mass_angles = np.column_stack([columns.floats(name, finite=not missing)
                                   for name in expected_masses])
    current = columns.floats(CURRENT, finite=True)
    extra = {}
    for name in names:
        if name in EXTRA_COLUMNS or (_TRUE_MASS.match(name) and
                                     1 <= int(_TRUE_MASS.match(name).group(1)) <= n):
            extra[name] = _frozen(columns.floats(name, finite=False))
    checked = _check_times(path, t, period)
    return RunLog(path=str(path), t=_frozen(t), motor_angle=_frozen(motor),
                  mass_angles=_frozen(mass_angles), current_command=_frozen(current),
                  extra=MappingProxyType(extra), metadata=MappingProxyType(dict(metadata)),
                  period=checked)


def _check_times(path: Path, t: np.ndarray, period: float | None) -> float | None:
    """Increasing times, each step the period within :data:`TIME_TOLERANCE`."""
    if t.size < 2:
        return period
    steps = np.diff(t)
    backwards = np.flatnonzero(steps <= 0)
    if backwards.size:
        k = int(backwards[0]) + 1
        raise RunLogError(f"{path}: column {TIME!r}, row {k + 1}: found {t[k]:.9g} s after "
                          f"{t[k - 1]:.9g} s in row {k}; expected increasing times")
    reference = float(steps[0]) if period is None else float(period)
    what = (f"the period of the first two rows, {reference:.9g} s" if period is None
            else f"the controller period {reference:.9g} s")
    irregular = np.flatnonzero(np.abs(steps - reference) > TIME_TOLERANCE * reference)
    if irregular.size:
        k = int(irregular[0]) + 1
        raise RunLogError(f"{path}: column {TIME!r}, row {k + 1}: found a step of "
                          f"{steps[k - 1]:.9g} s (from {t[k - 1]:.9g} s to {t[k]:.9g} s); "
                          f"expected {what} (within {TIME_TOLERANCE:g} relative)")
    return reference


# ---------------------------------------------------------------------------------------
# offline estimation
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class OfflineEstimate:
    """What :func:`estimate_from_log` found.

    Attributes
    ----------
    status
        ``"released"``, ``"rejected"`` or ``"incomplete"`` (the log ended first).
    estimate
        The released estimate [kg], or ``None``.
    released_at, rejected_at
        When it was released / rejected [s], or ``None``.
    rejected
        Why it was rejected (the estimator's text), or ``None``.
    samples
        Samples fed to the estimator (the rows up to the one that decided).
    t, running
        The running-estimate trace: every fed sample from the motion's start (the
        estimator's ``start``) [s], and the running estimate after it [kg] (NaN while
        there is none).
    refined_at
        When a released estimate was refined (the estimator's ``refine_to``) [s], or
        ``None``; ``estimate`` is then the refined one.
    """

    status: str
    estimate: float | None
    released_at: float | None
    rejected_at: float | None
    rejected: str | None
    samples: int
    t: np.ndarray
    running: np.ndarray
    refined_at: float | None = None


def offline_estimator(arm, *, estimator: str | None = None, start: float | None = None,
                      release_after: float | None = None):
    """The estimator an adaptive controller for ``arm`` would use, taken from a freshly
    built one (``flexarm.build_controller(arm, "adaptive", estimator=..., start=...,
    release_after=...)``, so every setting — start, release rule, mass range — is
    identical), and its period. Arguments left at ``None`` keep ``build_controller``'s
    defaults.

    Returns
    -------
    (estimator, period)
    """
    from ..control.design import build_controller

    options = {}
    if start is not None:
        options["start"] = start
    if release_after is not None:
        options["release_after"] = release_after
    controller = build_controller(arm, "adaptive", estimator=estimator, **options)
    return controller.estimator, controller.period


#: Settings of an estimator reported by :func:`estimator_settings` (those it has).
SETTINGS = ("method", "release", "start", "release_after", "max_time", "consistency_samples",
            "consistency_tolerance", "mass_range", "regression", "max_uncertainty", "refine_to")


def estimator_settings(estimator) -> dict:
    """The settings of ``estimator`` among :data:`SETTINGS` (its public attributes: the
    ones it has), JSON-ready."""
    settings = {}
    for name in SETTINGS:
        value = getattr(estimator, name, None)
        if isinstance(value, tuple):
            value = list(value)
        if value is not None:
            settings[name] = value
    return settings


def estimate_from_log(estimator, log: RunLog) -> OfflineEstimate:
    """Reset ``estimator`` and feed it ``log``'s samples in order,
    ``update(t, motor_angle, mass_angles)``, until it is done (or the log ends).

    The controllers feed their estimator the same three signals at every sample; for a
    run without bad samples (none screened out by the controller's guard) this repeats
    the run's estimate exactly. The estimate and the trace are tip masses of the logged
    arm: for an estimator on a reduced design model, its value plus its
    ``tip_offset`` (as ``SimulationResult.payload_estimate``).
    """
    offset = float(getattr(estimator, "tip_offset", 0.0))
    estimator.reset()
    start = getattr(estimator, "start", None)
    times, running = [], []
    samples = 0
    for k in range(len(log)):
        t = float(log.t[k])
        estimator.update(t, float(log.motor_angle[k]), log.mass_angles[k])
        samples += 1
        value = estimator.running
        if (value is not None or times) if start is None else t >= start - TIME_SLACK:
            times.append(t)
            running.append(math.nan if value is None else value + offset)
        if estimator.done:
            break
    trace_t, trace = np.array(times, dtype=float), np.array(running, dtype=float)
    if not estimator.done and estimator.estimate is None:  # (released, not yet refined: released)
        return OfflineEstimate("incomplete", None, None, None, None, samples, trace_t, trace)
    if estimator.estimate is not None:
        return OfflineEstimate("released", estimator.estimate + offset, estimator.released_at,
                               None, None,
                               samples, trace_t, trace, getattr(estimator, "refined_at", None))
    return OfflineEstimate("rejected", None, None, estimator.released_at, estimator.rejected,
                           samples, trace_t, trace)


def estimate_figure(outcome: OfflineEstimate, *, title: str, start: float | None = None,
                    true_mass: float | None = None,
                    mass_range: tuple[float, float] | None = None):
    """The running estimate [g] against time [s]: the whole trace (top) and a close-up
    of ±15 % about its final value (bottom), with the release (and refinement, or the
    rejection) instant, the
    motion's ``start`` [s] and ``true_mass`` [kg] marked where given. Early values
    outside ``mass_range`` [kg] (the least squares is ill-conditioned over the first
    samples) are left out of the top panel's range, and said so.

    Returns a ``matplotlib.figure.Figure`` (Agg canvas; ``fig.savefig(path)``).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 6.5))
    FigureCanvasAgg(fig)
    top, zoom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [1, 1]})
    grams = outcome.running * 1e3
    finite = np.isfinite(grams)
    final = outcome.estimate if outcome.estimate is not None else (
        float(outcome.running[finite][-1]) if finite.any() else None)
    for ax in (top, zoom):
        ax.plot(outcome.t, grams, color="tab:blue", lw=1.6, marker=".", ms=4,
                label="running estimate")
        if start is not None:
            ax.axvline(start, color="0.5", ls="-.", lw=1.0, label=f"motion starts, t = {start:.4g} s")
        if true_mass is not None:
            ax.axhline(true_mass * 1e3, color="0.3", ls=":", lw=1.4,
                       label=f"true tip mass {true_mass * 1e3:.4g} g (log metadata)")
        if outcome.status == "released":
            refined = outcome.refined_at is not None
            ax.axhline(outcome.estimate * 1e3, color="tab:green", ls="--", lw=1.0,
                       label=f"{'refined' if refined else 'released'} estimate "
                             f"{outcome.estimate * 1e3:.4g} g")
            ax.axvline(outcome.released_at, color="tab:green", lw=1.4,
                       label=f"released at t = {outcome.released_at:.4g} s")
            if refined:
                ax.axvline(outcome.refined_at, color="tab:olive", lw=1.4,
                           label=f"refined at t = {outcome.refined_at:.4g} s")
        elif outcome.status == "rejected":
            ax.axvline(outcome.rejected_at, color="tab:red", lw=1.4,
                       label=f"rejected at t = {outcome.rejected_at:.4g} s")
        ax.set_ylabel("tip mass estimate [g]")
        ax.grid(True, alpha=0.3)
    if mass_range is not None:
        inside = finite & (grams >= mass_range[0] * 1e3) & (grams <= mass_range[1] * 1e3)
        if inside.any() and inside.sum() < finite.sum():
            low, high = float(grams[inside].min()), float(grams[inside].max())
            for value in (outcome.estimate, true_mass):
                if value is not None:
                    low, high = min(low, value * 1e3), max(high, value * 1e3)
            pad = 0.06 * max(high - low, 1e-3)
            top.set_ylim(low - pad, high + pad)
            top.text(1.01, 0.0, f"{int(finite.sum() - inside.sum())} early value(s) outside\n"
                     f"the physical range\n[{mass_range[0] * 1e3:.4g}, {mass_range[1] * 1e3:.4g}] g "
                     "not shown", transform=top.transAxes, fontsize=8, color="0.35",
                     va="bottom", ha="left")
    if final is not None and final > 0:
        zoom.set_ylim(final * 1e3 * 0.85, final * 1e3 * 1.15)
        which = ("last" if outcome.estimate is None else
                 "refined" if outcome.refined_at is not None else "released")
        zoom.set_title(f"close-up: ±15 % about the {which} value", fontsize=9)
    if outcome.status == "incomplete":
        top.text(1.01, 0.5, "the log ends\nbefore the release", transform=top.transAxes,
                 ha="left", va="center", fontsize=8, color="tab:red")
    if outcome.t.size:
        end = (outcome.refined_at or outcome.released_at or outcome.rejected_at
               or float(outcome.t[-1]))
        first = min(float(outcome.t[0]), start if start is not None else math.inf)
        margin = 0.03 * max(end - first, 1e-3)
        zoom.set_xlim(first - margin, end + margin)
    zoom.set_xlabel("time t [s]")
    top.set_title(title, fontsize=10)
    top.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0)
    fig.tight_layout()
    return fig


def run_log_figure(log: RunLog, *, title: str):
    """A logged run drawn: the tip angle (true where the log has it, else measured) and
    the tip reference [mrad] (top), the tip error where both are logged [mrad] (middle),
    and the commanded current [A] (bottom), against time [s].

    Returns a ``matplotlib.figure.Figure`` (Agg canvas; ``fig.savefig(path)``).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 7.5))
    FigureCanvasAgg(fig)
    angle, error, current = fig.subplots(3, 1, sharex=True,
                                         gridspec_kw={"height_ratios": [2, 1, 1]})
    n = log.mass_angles.shape[1]
    true_tip = log.extra.get(f"true_mass{n}_angle_rad")
    measured_tip = log.mass_angles[:, -1]
    reference = log.extra.get("tip_reference_rad")
    angle.plot(log.t, measured_tip * 1e3, color="tab:gray", lw=0.8, alpha=0.7,
               label="tip angle θn, measured")
    if true_tip is not None:
        angle.plot(log.t, true_tip * 1e3, color="tab:blue", lw=1.5, label="tip angle θn, true")
    if reference is not None:
        angle.plot(log.t, reference * 1e3, color="black", ls="--", lw=1.2,
                   label="tip reference θnr")
    angle.set_ylabel("tip angle [mrad]")
    angle.legend(loc="best", fontsize=9)
    if reference is not None:
        tip = true_tip if true_tip is not None else measured_tip
        which = "true" if true_tip is not None else "measured"
        error.plot(log.t, (reference - tip) * 1e3, color="tab:red", lw=1.2,
                   label=f"θnr − θn ({which})")
        error.axhline(0.0, color="black", lw=0.6)
        error.legend(loc="best", fontsize=9)
    else:
        error.text(0.5, 0.5, "no tip_reference_rad column: no tip error", ha="center",
                   va="center", transform=error.transAxes, color="0.4")
    error.set_ylabel("tip error [mrad]")
    current.plot(log.t, log.current_command, color="tab:green", lw=1.0,
                 label="current command")
    current.set_ylabel("current [A]")
    current.set_xlabel("time [s]")
    current.legend(loc="best", fontsize=9)
    for ax in (angle, error, current):
        ax.grid(True, alpha=0.3)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig
