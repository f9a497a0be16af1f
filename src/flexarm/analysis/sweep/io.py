"""Sweep tables on disk: Parquet or CSV (:func:`write_sweep`, :func:`read_sweep`), written
atomically, with the sweep's metadata (partial or complete, runs done of how many).

Any tool reads them as they are: a CSV starts with its header (``pandas.read_csv`` gives
the table), its metadata is in a JSON sidecar ``NAME.csv.json`` (:func:`csv_sidecar`), a
Parquet file's in its schema metadata; and both carry a ``partial`` column (the same on
every row), so the table alone says whether the sweep was cut short.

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

__all__ = ["PARQUET_METADATA_KEY", "SWEEP_SUFFIXES", "CSV_METADATA_PREFIX", "PARTIAL_COLUMN",
           "csv_sidecar", "sweep_files", "write_sweep", "write_csv", "write_parquet", "read_sweep"]

PARQUET_METADATA_KEY = b"flexarm.sweep"
SWEEP_SUFFIXES = (".parquet", ".csv")
"""The formats of a sweep table: Parquet, or CSV (floats written exactly: the shortest
text that reads back to the same double)."""
CSV_METADATA_PREFIX = "# flexarm.sweep: "
"""First line of a CSV sweep table written before the sidecar (flexarm ≤ issue 29): this
prefix, then the metadata as JSON. :func:`read_sweep` still reads such files; nothing
writes them."""
PARTIAL_COLUMN = "partial"
"""The column, after the record columns, that says on every row whether the sweep was
cut short (the metadata's ``partial``); :func:`read_sweep` moves it into ``attrs``."""


def csv_sidecar(path) -> Path:
    """The metadata file of the CSV sweep table ``path``: ``NAME.csv.json`` beside it."""
    path = Path(path)
    return path.with_name(path.name + ".json")


def sweep_files(path) -> list[Path]:
    """Every file :func:`write_sweep` writes for ``path``: the table, and for a CSV its
    sidecar (:func:`csv_sidecar`) — the destinations to check, or remove together."""
    path = Path(path)
    return [path, csv_sidecar(path)] if path.suffix.lower() == ".csv" else [path]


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


def _write_atomic(path: Path, write, *, sidecar: tuple[Path, str] | None = None) -> Path:
    """``write(tmp)`` to a temporary file beside ``path``, then rename it to ``path``;
    with ``sidecar = (file, text)``, ``text`` is written beside it the same way and both
    are renamed only once both are written (the sidecar first)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    temporaries = []
    try:
        for destination in [path] + ([sidecar[0]] if sidecar else []):
            fd, tmp = tempfile.mkstemp(dir=destination.parent, prefix=f".{destination.name}.",
                                       suffix=".tmp")
            os.close(fd)
            temporaries.append(tmp)
        write(temporaries[0])
        if sidecar:
            Path(temporaries[1]).write_text(sidecar[1], encoding="utf-8")
        for tmp in temporaries:
            os.chmod(tmp, new_file_mode())  # a new file's permissions, not mkstemp's 0600
        if sidecar:
            os.replace(temporaries[1], sidecar[0])
        os.replace(temporaries[0], path)
    except BaseException:
        for tmp in temporaries:
            Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _with_partial(frame, partial: bool):
    """``frame`` with the :data:`PARTIAL_COLUMN` appended (``partial`` on every row)."""
    return frame.assign(**{PARTIAL_COLUMN: [bool(partial)] * len(frame)}).astype(
        {PARTIAL_COLUMN: bool})


def write_parquet(frame, path: Path, *, partial: bool, total: int) -> Path:
    """Write ``frame`` to ``path`` atomically, with the :data:`PARTIAL_COLUMN` and the
    sweep metadata (partial, counts) under :data:`PARQUET_METADATA_KEY`."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    info = _sweep_info(frame, partial=partial, total=total)
    table = pa.Table.from_pandas(_with_partial(frame, partial), preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                           PARQUET_METADATA_KEY: json.dumps(info).encode()})
    return _write_atomic(Path(path), lambda tmp: pq.write_table(table, tmp))


def write_csv(frame, path: Path, *, partial: bool, total: int) -> Path:
    """Write ``frame`` to ``path`` as CSV, and its metadata to :func:`csv_sidecar`,
    atomically (both renamed into place once both are written).

    The first line is the header, then one row per run, the :data:`PARTIAL_COLUMN` last:
    ``pandas.read_csv(path)`` reads the table. Floats are written in full precision
    (``repr``: they read back bit for bit), a missing value as an empty field. The
    sidecar holds ``{"partial", "completed", "total"}`` as JSON.
    """
    path = Path(path)
    info = _sweep_info(frame, partial=partial, total=total)
    text = _with_partial(frame, partial).to_csv(index=False, lineterminator="\n")

    def write(tmp):
        with open(tmp, "w", encoding="utf-8", newline="") as handle:
            handle.write(text)

    return _write_atomic(path, write, sidecar=(csv_sidecar(path), json.dumps(info) + "\n"))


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
    if name in ("stable", "completed", PARTIAL_COLUMN) and all(t in _CSV_BOOLS for t in texts):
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
        info = None
        if first.startswith(CSV_METADATA_PREFIX):  # a table written before the sidecar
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
    sidecar = csv_sidecar(path)
    if info is None and sidecar.exists():
        try:
            info = json.loads(sidecar.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ScenarioError(f"{sidecar}: cannot read the sweep metadata of {path.name} "
                                f"({getattr(exc, 'strerror', None) or exc}); expected the JSON "
                                "file written with it by flexarm sweep --out") from None
        if not isinstance(info, dict):
            raise ScenarioError(f"{sidecar}: found {describe(info)}; expected a JSON object "
                                "with partial, completed and total")
    return pd.DataFrame(columns, columns=header), info


def _metadata(frame, info: dict | None, path: Path) -> dict:
    """The table's ``attrs``: its metadata (``info``), the :data:`PARTIAL_COLUMN` taken out
    of ``frame`` (in place) and checked against it. Without metadata (a CSV copied
    without its sidecar) the column and the row count say what they can: ``partial``
    and ``completed``, and ``total`` for a complete sweep."""
    column = frame.pop(PARTIAL_COLUMN) if PARTIAL_COLUMN in frame.columns else None
    flags = set() if column is None else {bool(v) for v in column}
    if len(flags) > 1:
        raise ScenarioError(f"{path}: column {PARTIAL_COLUMN!r} is true on some rows and "
                            "false on others; expected the same value on every row")
    if info is None:
        if column is None:
            return {}
        partial = flags == {True}
        info = {"partial": partial, "completed": len(frame)}
        return info if partial else {**info, "total": len(frame)}
    if flags and flags != {bool(info.get("partial"))}:
        raise ScenarioError(f"{path}: column {PARTIAL_COLUMN!r} is {flags.pop()} but the "
                            f"metadata says partial {info.get('partial')}; expected the "
                            "metadata written with this table")
    if "completed" in info and info["completed"] != len(frame):
        raise ScenarioError(f"{path}: {len(frame)} rows but the metadata says "
                            f"{info['completed']} runs completed; expected the metadata "
                            "written with this table")
    return info


def read_sweep(path):
    """Read a sweep table written by :func:`run_sweep` (``.parquet`` or ``.csv``, with its
    sidecar :func:`csv_sidecar` if there is one): the record columns, and ``attrs``
    holding ``partial``, ``completed`` and ``total`` (the :data:`PARTIAL_COLUMN` moved
    there). A CSV without its sidecar gives what its rows say (no ``total`` if partial)."""
    import pandas as pd
    import pyarrow.parquet as pq

    path = Path(path)
    if path.suffix.lower() == ".csv":
        frame, info = _read_csv_sweep(path)
    else:
        frame = pd.read_parquet(path)
        metadata = pq.read_schema(path).metadata or {}
        info = json.loads(metadata[PARQUET_METADATA_KEY]) if PARQUET_METADATA_KEY in metadata else None
    frame.attrs.update(_metadata(frame, info, path))
    return frame
