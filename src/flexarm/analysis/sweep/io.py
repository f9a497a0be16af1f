"""Sweep tables on disk: Parquet or CSV (:func:`write_sweep`, :func:`read_sweep`), written
atomically, with the sweep's metadata (partial or complete, runs done of how many).

Part of :mod:`flexarm.analysis.sweep` (docs/sweeps.md).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

from ...errors import describe
from ...outputs import new_file_mode
from ..batch import ScenarioError

__all__ = ["PARQUET_METADATA_KEY", "SWEEP_SUFFIXES", "CSV_METADATA_PREFIX", "write_sweep", "write_csv", "write_parquet", "read_sweep"]

PARQUET_METADATA_KEY = b"flexarm.sweep"
SWEEP_SUFFIXES = (".parquet", ".csv")
"""The formats of a sweep table: Parquet, or CSV (floats written exactly: the shortest
text that reads back to the same double)."""
CSV_METADATA_PREFIX = "# flexarm.sweep: "
"""First line of a CSV sweep table: this prefix, then the metadata as JSON."""


def _check_out(out) -> Path | None:
    if out is None:
        return None
    if not isinstance(out, (str, os.PathLike)) or not str(out).strip():
        raise ScenarioError(f"out: expected the path of a .parquet or .csv file, got {describe(out)}")
    path = Path(out)
    if path.suffix.lower() not in SWEEP_SUFFIXES:
        raise ScenarioError(f"out: expected the path of a .parquet or .csv file, got {describe(str(out))}")
    return path


def _sweep_info(frame, *, partial: bool, total: int) -> dict:
    return {"partial": bool(partial), "completed": int(len(frame)), "total": int(total)}


def _write_atomic(path: Path, write) -> Path:
    """``write(tmp)`` to a temporary file beside ``path``, then rename it to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, new_file_mode())  # a new file's permissions, not mkstemp's 0600
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_parquet(frame, path: Path, *, partial: bool, total: int) -> Path:
    """Write ``frame`` to ``path`` atomically, with sweep metadata (partial, counts)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    info = _sweep_info(frame, partial=partial, total=total)
    table = pa.Table.from_pandas(frame, preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                           PARQUET_METADATA_KEY: json.dumps(info).encode()})
    return _write_atomic(Path(path), lambda tmp: pq.write_table(table, tmp))


def write_csv(frame, path: Path, *, partial: bool, total: int) -> Path:
    """Write ``frame`` to ``path`` as CSV, atomically.

    The first line is :data:`CSV_METADATA_PREFIX` and the metadata (partial, counts) as
    JSON; then a header and one row per run. Floats are written in full precision
    (``repr``: they read back bit for bit), a missing value as an empty field.
    """
    info = _sweep_info(frame, partial=partial, total=total)
    text = CSV_METADATA_PREFIX + json.dumps(info) + "\n" + frame.to_csv(index=False,
                                                                       lineterminator="\n")

    def write(tmp):
        with open(tmp, "w", encoding="utf-8", newline="") as handle:
            handle.write(text)

    return _write_atomic(Path(path), write)


def write_sweep(frame, path, *, partial: bool, total: int) -> Path:
    """Write a sweep table to ``path``: Parquet or CSV by its suffix (:data:`SWEEP_SUFFIXES`)."""
    path = Path(path)
    if path.suffix.lower() == ".csv":
        return write_csv(frame, path, partial=partial, total=total)
    return write_parquet(frame, path, partial=partial, total=total)


_CSV_TEXT = ("experiment", "figure", "arm", "controller", "error", "phase_reached",
             "incomplete_reason")
_CSV_INTEGERS = ("scenario_index", "seed")
_CSV_BOOLS = {"True": True, "False": False}


def _csv_column(name: str, texts: list[str]):
    """A column read from CSV text: text (empty → None), integers, bools, else floats
    (parsed by Python's correctly rounded ``float``: bit for bit what was written)."""
    import numpy as np

    if name in _CSV_TEXT:
        return np.array([t if t != "" else None for t in texts], dtype=object)
    if name in _CSV_INTEGERS and all(texts):
        return np.array([int(t) for t in texts], dtype=np.int64)
    if name in ("stable", "completed") and all(t in _CSV_BOOLS for t in texts):
        return np.array([_CSV_BOOLS[t] for t in texts], dtype=bool)
    try:
        return np.array([float(t) if t != "" else math.nan for t in texts], dtype=float)
    except ValueError:
        return np.array([t if t != "" else None for t in texts], dtype=object)


def _read_csv_sweep(path: Path):
    import csv

    import pandas as pd

    with open(path, encoding="utf-8", newline="") as handle:
        first = handle.readline()
        info = {}
        if first.startswith(CSV_METADATA_PREFIX):
            try:
                info = json.loads(first[len(CSV_METADATA_PREFIX):])
            except ValueError:
                raise ScenarioError(f"{path}: the first line is not valid sweep metadata: "
                                    f"{first.strip()!r}") from None
        else:
            handle.seek(0)
        rows = list(csv.reader(handle))
    if not rows:
        raise ScenarioError(f"{path}: no header line; expected a sweep table written by "
                            "flexarm sweep --out")
    header, body = rows[0], rows[1:]
    for number, row in enumerate(body, start=1):
        if len(row) != len(header):
            raise ScenarioError(f"{path}: row {number} has {len(row)} fields; expected "
                                f"{len(header)} (the header's)")
    columns = {name: _csv_column(name, [row[i] for row in body]) for i, name in enumerate(header)}
    return pd.DataFrame(columns, columns=header), info


def read_sweep(path):
    """Read a sweep table written by :func:`run_sweep` (``.parquet`` or ``.csv``);
    ``attrs`` holds ``partial``, ``completed`` and ``total``."""
    import pandas as pd
    import pyarrow.parquet as pq

    path = Path(path)
    if path.suffix.lower() == ".csv":
        frame, info = _read_csv_sweep(path)
    else:
        frame = pd.read_parquet(path)
        metadata = pq.read_schema(path).metadata or {}
        info = json.loads(metadata.get(PARQUET_METADATA_KEY, b"{}"))
    frame.attrs.update(info)
    return frame
