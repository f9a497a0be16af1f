"""Parameter sweeps on Dask: payload × friction × sensor noise × controller × seed.

- :func:`scenario_grid` builds the list of :class:`~flexarm.analysis.batch.Scenario`;
  :func:`random_scenarios` draws them at random (Monte Carlo) over the same ranges;
- :func:`parse_range` reads ``"20g:200g:10"`` (start:stop:count), ``"54g,133g"`` or ``"0.1mrad"``;
- :func:`run_sweep` runs the scenarios in this process while that is faster, then on
  Dask — an embedded ``LocalCluster`` bound to 127.0.0.1 with no dashboard, or an
  existing scheduler — in chunks, each chunk one task that calls
  :func:`~flexarm.analysis.batch.run_scenario` serially, and optionally writes the
  table to Parquet or CSV (:func:`write_sweep`; :func:`read_sweep` reads both);
- :func:`sweep_map_figure` draws heat maps of the tracking error (reads the table only);
- :func:`add_sweep_command` / :func:`cmd_sweep` wire ``flexarm sweep`` into the CLI.

See ``docs/sweeps.md``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import sys
import tempfile
import time
import uuid
import warnings
from pathlib import Path
from typing import Iterable, Sequence

from ..errors import FlexarmError, FlexarmTypeError, FlexarmValueError, UnitError, describe
from ..outputs import check_destination, new_file_mode, temporary_beside
from ..units import parse_quantity
from .batch import (CONTROLLERS, Scenario, ScenarioError, _error_record,
                    check_scenarios, check_workers, records_frame, run_chunk)

__all__ = ["scenario_grid", "random_scenarios", "sweep_scatter_figure", "parse_range", "run_sweep", "default_chunk_size", "read_sweep",
           "sweep_map_figure", "add_sweep_command", "cmd_sweep", "PARQUET_METADATA_KEY",
           "write_sweep", "write_csv", "write_parquet", "SWEEP_SUFFIXES", "ENGINES"]

PARQUET_METADATA_KEY = b"flexarm.sweep"
MIN_CHUNK = 4    # runs per task when there are enough of them
MAX_CHUNK = 256  # compiled runs take ~2–10 ms: 256 of them ≈ 1 s, so progress, load
                 # balance and Ctrl-C losses stay fine-grained


# --------------------------------------------------------------------------- grid, ranges

def _values(name: str, values) -> list:
    if isinstance(values, (int, float)) and not isinstance(values, bool):
        return [values]
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise ScenarioError(f"{name}: expected a sequence of values, got {describe(values)}"
                            + (" (use parse_range for text)" if isinstance(values, str) else ""))
    items = list(values)
    if not items:
        raise ScenarioError(f"{name}: expected at least one value, got an empty sequence")
    return items


def scenario_grid(arm: str, payloads, controllers, friction_scales=(1.0,), noises=(1e-4,),
                  seeds=(0,)) -> list[Scenario]:
    """Every combination, as a list of :class:`Scenario`.

    Order (outermost first): friction scale, noise, payload, controller, seed — so
    consecutive rows of a table differ by seed, then by controller. Values are taken as
    given (SI: kg, rad); each is validated by :class:`Scenario`.
    """
    payloads = _values("payloads", payloads)
    controllers = [controllers] if isinstance(controllers, str) else _values("controllers", controllers)
    friction_scales = _values("friction_scales", friction_scales)
    noises = _values("noises", noises)
    seeds = _values("seeds", seeds)
    return [Scenario(arm=arm, payload_kg=payload, controller=controller, friction_scale=friction,
                     mass_noise_rad=noise, seed=seed)
            for friction in friction_scales for noise in noises for payload in payloads
            for controller in controllers for seed in seeds]


def _bounds(name: str, values) -> tuple[float, float]:
    items = [float(v) for v in _values(name, values)]
    return min(items), max(items)


def random_scenarios(arm: str, controllers, *, samples: int, payloads, friction_scales=(1.0,),
                     noises=(1e-4,), seed: int = 0) -> list[Scenario]:
    """``samples`` random points, each run with every controller (paired comparison).

    Each point draws its payload, friction scale and noise independently and uniformly
    between the smallest and largest of the given values (a single value is fixed), and
    a noise seed, from ``numpy.random.default_rng(seed)``: the same ``seed`` gives the
    same scenarios. Order: point, then controller.
    """
    import numpy as np

    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ScenarioError(f"samples: expected an integer >= 1, got {describe(samples)}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"seed: expected an integer >= 0, got {describe(seed)}")
    controllers = [controllers] if isinstance(controllers, str) else _values("controllers", controllers)
    ranges = [_bounds("payloads", payloads), _bounds("friction_scales", friction_scales),
              _bounds("noises", noises)]
    rng = np.random.default_rng(seed)
    points = rng.uniform([low for low, _ in ranges], [high for _, high in ranges],
                         size=(samples, 3))
    seeds = rng.integers(0, 2**31 - 1, size=samples)
    return [Scenario(arm=arm, payload_kg=float(payload), controller=controller,
                     friction_scale=float(friction), mass_noise_rad=float(noise),
                     seed=int(run_seed))
            for (payload, friction, noise), run_seed in zip(points, seeds)
            for controller in controllers]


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


# --------------------------------------------------------------------------- running

def default_chunk_size(n_scenarios: int, workers: int) -> int:
    """Runs per Dask task: ``ceil(n / (4·workers))`` (about four tasks per worker),
    raised to ``min(4, ceil(n / workers))`` so that small sweeps do not pay the per-task
    overhead (about 1.6 ms here) on every run without idling workers, and capped at
    256 (about a second of compiled runs). Always ≥ 1.
    """
    if n_scenarios <= 0:
        return 1
    workers = max(1, workers)
    per_worker = math.ceil(n_scenarios / workers)
    size = max(math.ceil(n_scenarios / (4 * workers)), min(MIN_CHUNK, per_worker))
    return max(1, min(size, MAX_CHUNK))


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


_CSV_TEXT = ("experiment", "figure", "arm", "controller", "error")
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
    if name == "stable" and all(t in _CSV_BOOLS for t in texts):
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


@contextlib.contextmanager
def _workers_ignore_sigint():
    """Ignore SIGINT while the embedded cluster's worker processes are spawned, so that
    they inherit it ignored: Ctrl-C in a terminal signals the whole process group, and
    only this process should see it (it cancels the tasks and shuts the workers down);
    workers that saw it would each print a traceback. Only in the main thread (where
    signal handlers can be set); Ctrl-C during the cluster's start-up is ignored."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


_NOISY_LOGGERS = ("distributed", "tornado", "asyncio")


@contextlib.contextmanager
def _silenced_logs():
    """Disable the loggers of ``distributed`` (and of tornado and asyncio beneath it)
    for the duration: while a cluster shuts down after Ctrl-C they report every
    connection the interruption broke ("Failed to communicate with scheduler", ...)."""
    manager = logging.Logger.manager
    names = [name for name in list(manager.loggerDict)
             if name.split(".")[0] in _NOISY_LOGGERS] + list(_NOISY_LOGGERS)
    loggers = [logging.getLogger(name) for name in dict.fromkeys(names)]
    states = [(logger, logger.disabled) for logger in loggers]
    for logger in loggers:
        logger.disabled = True
    try:
        yield
    finally:
        for logger, disabled in states:
            logger.disabled = disabled


def _close_quietly(client, cluster, *, quiet: bool = True) -> None:
    """Close ``client`` and then ``cluster`` (either may be ``None``); with ``quiet``,
    distributed's loggers are silenced meanwhile and a failing close is ignored (the
    interrupted sweep's own message is what the user should see)."""
    context = _silenced_logs() if quiet else contextlib.nullcontext()
    with context:
        for closing in (client, cluster):
            if closing is None:
                continue
            try:
                closing.close()
            except Exception:
                if not quiet:
                    raise


def _connect(scheduler, workers: int):
    """``(client, cluster)``; ``cluster`` is ``None`` for an existing scheduler."""
    from distributed import Client, LocalCluster

    if scheduler is None:
        with warnings.catch_warnings():
            # No dashboard, but the scheduler still serves /health on 127.0.0.1, default
            # port 8787; if that is taken (another cluster) it picks a free port and warns.
            warnings.filterwarnings("ignore", message="Port 8787 is already in use",
                                    category=UserWarning)
            with _workers_ignore_sigint():
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None,
                                       silence_logs=logging.ERROR)
        try:
            return Client(cluster, set_as_default=False), cluster
        except BaseException:
            _close_quietly(None, cluster)
            raise
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise ScenarioError(f"scheduler: expected an address such as 'tcp://host:8786', got {describe(scheduler)}")
    try:
        return Client(scheduler, timeout="10s", set_as_default=False), None
    except (OSError, TimeoutError, ValueError) as exc:
        raise ScenarioError(f"scheduler: cannot connect to {scheduler!r}: {exc}") from None


ENGINES = ("auto", "local", "dask")
"""Where :func:`run_sweep` runs the scenarios: ``"auto"`` (in this process while that is
faster, then on Dask), ``"local"`` (all in this process) or ``"dask"`` (all on Dask)."""
CLUSTER_OVERHEAD_S = 5.0
"""What an embedded 2-worker cluster costs before and after its runs, measured on the
2-core machine of docs/performance.md (load average about 2): its start 0.8 s, each
worker's imports about 3 s (two workers importing at once), the kernels and designs
loaded again in every worker 0.4–0.7 s, its close 0.9 s."""
LOCAL_PROBE_S = 1.0
"""``engine="auto"`` runs at least this long [s] in this process before it projects the
rest of the sweep (the first runs of each arm and controller also pay the kernels'
loading and the design)."""
LOCAL_RECHECK_S = 0.25
"""How often [s] ``engine="auto"`` projects the rest again after that."""


def _kind(scenario: Scenario) -> tuple[str, str]:
    return scenario.arm, scenario.controller


def _worth_a_cluster(projected: float, workers: int) -> bool:
    """True if ``projected`` s of runs left in this process take longer than on
    ``workers`` cluster processes, the cluster's start-up included:
    ``projected > CLUSTER_OVERHEAD_S + projected/workers``."""
    return workers >= 2 and projected > CLUSTER_OVERHEAD_S * workers / (workers - 1)


def _run_local(items: Sequence[Scenario], done: dict[int, dict], bar, *, workers: int,
               auto: bool) -> int:
    """Run ``items`` in this process in order into ``done``; returns the first index not
    run. With ``auto``, from :data:`LOCAL_PROBE_S` on, it projects the runs left — each
    at the median wall time of the runs of its arm and controller so far (of all runs,
    for a kind with none yet), the first run of each kind left out (it also pays the
    imports, the kernels' loading and the design) — and stops when they are worth a
    cluster (:func:`_worth_a_cluster`)."""
    import statistics
    from collections import Counter

    check = time.perf_counter() + LOCAL_PROBE_S   # then every LOCAL_RECHECK_S
    left = Counter(_kind(scenario) for scenario in items)
    times: dict[tuple[str, str], list[float]] = {}   # each kind's runs after its first
    every: list[float] = []
    for index, scenario in enumerate(items):
        if auto and workers >= 2 and every and time.perf_counter() >= check:
            typical = statistics.median(every)
            projected = sum(count * (statistics.median(times[kind]) if times.get(kind)
                                     else typical)
                            for kind, count in left.items() if count)
            if _worth_a_cluster(projected, workers):
                return index
            check = time.perf_counter() + LOCAL_RECHECK_S
        begun = time.perf_counter()
        done[index] = run_chunk((scenario,))[0]
        spent = time.perf_counter() - begun
        kind = _kind(scenario)
        if kind in times:
            times[kind].append(spent)
            every.append(spent)
        else:
            times[kind] = []
        left[kind] -= 1
        bar.update(1)
    return len(items)


def _run_dask(items: Sequence[Scenario], first_index: int, done: dict[int, dict], bar,
              client, chunk_size: int) -> None:
    """Run ``items[first_index:]`` on ``client`` in chunks of ``chunk_size`` into ``done``
    (a lost task gives error rows for its scenarios)."""
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    futures = {}
    for number, first in enumerate(range(first_index, len(items), chunk_size)):
        chunk = tuple(items[first:first + chunk_size])
        future = client.submit(run_chunk, chunk, key=f"flexarm-sweep-{token}-{number}",
                               pure=False)
        futures[future] = first
    try:
        for future in as_completed(list(futures), loop=client.loop):
            first = futures[future]
            chunk = items[first:first + chunk_size]
            try:
                records = future.result()
            except Exception as exc:  # lost task, killed worker: error rows, go on
                message = f"dask task failed: {type(exc).__name__}: {exc}"
                records = [_error_record(s, message, math.nan) for s in chunk]
            for offset, record in enumerate(records):
                done[first + offset] = record
            bar.update(len(records))
    except KeyboardInterrupt:
        pending = [f for f in futures if not f.done()]
        with _silenced_logs():
            try:
                client.cancel(pending, force=True)
            except Exception:
                pass
        raise


def run_sweep(scenarios: Iterable[Scenario], *, scheduler: str | None = None, workers: int = 2,
              chunk_size: int | None = None, progress: bool = True, out=None,
              engine: str = "auto"):
    """Run ``scenarios``; the same table as :func:`~flexarm.analysis.batch.run_batch`.

    Parameters
    ----------
    scenarios
        The runs; rows come back in this order (column ``scenario_index``).
    scheduler
        Address of an existing Dask scheduler (``"tcp://host:8786"``); its workers need
        flexarm installed; every run goes there. ``None``: an embedded ``LocalCluster``
        of ``workers`` single-threaded processes on 127.0.0.1, no dashboard, closed on
        return, when the ``engine`` uses one.
    workers
        Worker processes of the embedded cluster (ignored with ``scheduler``).
    chunk_size
        Runs per Dask task; default :func:`default_chunk_size`.
    progress
        Show a tqdm progress bar on stderr.
    out
        A ``.parquet`` or ``.csv`` path: the table is written there (atomically; CSV
        with the floats in full precision, see :func:`write_csv`).
    engine
        One of :data:`ENGINES`. ``"auto"`` (without ``scheduler``): the runs start in
        this process, in order; once it has run for :data:`LOCAL_PROBE_S` and the rest,
        projected at its pace, would take longer than the cluster's start-up
        (:data:`CLUSTER_OVERHEAD_S`) plus the rest shared by ``workers`` processes, the
        rest goes to an embedded cluster. A small sweep (the comparison of
        docs/comparison.md) thus never waits for a cluster; a large one loses about a
        second. ``workers=1`` runs everything here. ``"local"``: everything in this
        process; ``"dask"``: everything on Dask. With ``scheduler``, ``"auto"`` is
        ``"dask"``. Each run is seeded and independent, so the table (except
        ``wall_time_s``) is the same whichever runs where.

    On ``KeyboardInterrupt`` the tasks not yet finished are cancelled, the finished runs
    are written to ``out`` (metadata ``partial: true``; the returned table would carry
    ``attrs["partial"]``) and the interrupt is re-raised. A task lost by Dask (e.g. a
    killed worker) gives error rows for its scenarios. The client and cluster are
    always closed.
    """
    items = check_scenarios(scenarios)
    workers = check_workers(workers)
    if chunk_size is not None:
        chunk_size = check_workers(chunk_size, field="chunk_size")
    if engine not in ENGINES:
        raise ScenarioError(f"engine: expected one of {', '.join(ENGINES)}, got {describe(engine)}")
    path = _check_out(out)
    if not items:
        frame = records_frame([])
        frame.attrs.update(partial=False, completed=0, total=0)
        if path is not None:
            write_sweep(frame, path, partial=False, total=0)
        return frame
    if scheduler is not None:
        engine = "dask"

    from tqdm import tqdm

    client = cluster = None
    done: dict[int, dict] = {}
    bar = tqdm(total=len(items), unit="run", desc="sweep", file=sys.stderr,
               disable=not progress, dynamic_ncols=True)
    try:
        first = 0
        if engine != "dask":
            first = _run_local(items, done, bar, workers=workers, auto=engine == "auto")
        if first < len(items):
            client, cluster = _connect(scheduler, workers)
            if chunk_size is None:
                threads = sum(client.nthreads().values()) or workers
                chunk_size = default_chunk_size(len(items) - first, threads)
            _run_dask(items, first, done, bar, client, chunk_size)
    except KeyboardInterrupt:
        frame = _frame(done, total=len(items))
        if path is not None:
            write_sweep(frame, path, partial=True, total=len(items))
        bar.close()
        _close_quietly(client, cluster)  # before the message: nothing printed under it
        if path is not None and progress:
            print(f"flexarm: interrupted; wrote {len(done)} of {len(items)} runs to "
                  f"{path} (partial)", file=sys.stderr, flush=True)
        raise
    except BaseException:
        bar.close()
        _close_quietly(client, cluster)  # no worker's complaint under the one message
        raise
    bar.close()
    try:
        if client is not None:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()
    frame = _frame(done, total=len(items))
    if path is not None:
        write_sweep(frame, path, partial=False, total=len(items))
    return frame


def _frame(done: dict[int, dict], *, total: int):
    indices = sorted(done)
    frame = records_frame([done[i] for i in indices], indices)
    frame.attrs.update(partial=len(indices) < total, completed=len(indices), total=total)
    return frame


# --------------------------------------------------------------------------- figure

_VALUE_LABELS = {
    "rms_tip_error_rad": "RMS tip error",
    "max_tip_error_rad": "max tip error",
    "final_tip_error_rad": "final tip error",
    "max_current_A": "max current",
}


def _display(value: str) -> tuple[str, float, str]:
    """(label, scale, unit) for a value column."""
    label = _VALUE_LABELS.get(value, value.replace("_", " "))
    if value.endswith("_rad"):
        return label, 1e3, "mrad"
    if value.endswith("_A"):
        return label, 1.0, "A"
    if value.endswith("_kg"):
        return label, 1e3, "g"
    return label, 1.0, ""


def _ticks(values: Sequence[float], scale: float) -> list[str]:
    return [f"{v * scale:.4g}" for v in values]


def sweep_map_figure(df, *, value: str = "rms_tip_error_rad"):
    """Heat maps of ``value`` over payload × friction scale, one panel per controller.

    The y axis is the friction scale; if the table has a single friction scale, the
    sensor noise; if that is single too, one row (payload alone). When both friction and
    noise vary, there is one row of panels per noise level. Cells average the seeds
    (finite values only). A cell where any run was unstable or failed is drawn grey
    and hatched, off the colour scale, with its mean value on a white label; one with
    no finite value carries a ×. The log colour scale, shared by all panels, spans the
    stable cells only (the colour bar says so); the legend counts the unstable cells.
    Returns a ``matplotlib.figure.Figure`` (Agg canvas; ``fig.savefig(path)``).
    """
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch, Rectangle
    from matplotlib.ticker import FuncFormatter, LogLocator
    import matplotlib

    needed = {"arm", "payload_kg", "controller", "friction_scale", "mass_noise_rad", "stable", value}
    missing = sorted(needed - set(getattr(df, "columns", ())))
    if missing:
        raise ScenarioError(f"df: expected a sweep table with columns {', '.join(sorted(needed))}; "
                            f"missing {', '.join(missing)}")
    if len(df) == 0:
        raise ScenarioError("df: the sweep table is empty; nothing to plot")
    arms = list(dict.fromkeys(df["arm"]))
    if len(arms) != 1:
        raise ScenarioError(f"df: expected runs of one arm, got {', '.join(map(str, arms))}; "
                            "filter the table first")
    label, scale, unit = _display(value)
    known = [c for c in CONTROLLERS if c in set(df["controller"])]
    controllers = known + sorted(set(df["controller"]) - set(known))
    payloads = sorted(set(df["payload_kg"]))
    frictions = sorted(set(df["friction_scale"]))
    noises = sorted(set(df["mass_noise_rad"]))
    if len(frictions) > 1:
        y_name, y_values, facets = "friction_scale", frictions, noises
        y_label, y_ticks = "Coulomb friction scale\n[× nominal CF]", _ticks(frictions, 1.0)
        over = "payload × friction scale"
    elif len(noises) > 1:
        y_name, y_values, facets = "mass_noise_rad", noises, [None]
        y_label, y_ticks = "mass-angle sensor\nnoise [mrad]", _ticks(noises, 1e3)
        over = "payload × sensor noise"
    else:
        y_name, y_values, facets = None, [None], [None]
        y_label, y_ticks = "", [""]
        over = "payload"
    n_seeds = int(df.groupby(["payload_kg", "controller", "friction_scale", "mass_noise_rad"])
                  .size().max())

    values = np.asarray(df[value], dtype=float) * scale
    finite = np.isfinite(values) & (values > 0)
    bad_run = ~np.asarray(df["stable"], dtype=bool)
    if "error" in df.columns:
        bad_run |= df["error"].notna().to_numpy()

    # Cell means first (finite values only), and which cells had a bad run: the colour
    # scale spans the stable cells only; an unstable cell is not coloured at all (its
    # error would otherwise take the top colour, like the worst stable cell's).
    payload_index = {p: i for i, p in enumerate(payloads)}
    y_index = {y: i for i, y in enumerate(y_values)}
    panels = {}
    for row, facet in enumerate(facets):
        for col, controller in enumerate(controllers):
            shape = (len(y_values), len(payloads))
            sums, counts = np.zeros(shape), np.zeros(shape)
            hatched = np.zeros(shape, dtype=bool)
            select = (df["controller"] == controller).to_numpy().copy()
            if facet is not None:
                select &= (df["mass_noise_rad"] == facet).to_numpy()
            for i in np.nonzero(select)[0]:
                y = df[y_name].iloc[i] if y_name else None
                cell = (y_index[y], payload_index[df["payload_kg"].iloc[i]])
                if bad_run[i]:
                    hatched[cell] = True
                if finite[i]:
                    sums[cell] += values[i]
                    counts[cell] += 1
            grid = np.full(shape, np.nan)
            grid[counts > 0] = sums[counts > 0] / counts[counts > 0]
            panels[row, col] = grid, hatched
    stable_cells = np.concatenate([grid[~hatched & np.isfinite(grid)]
                                   for grid, hatched in panels.values()])
    if stable_cells.size:
        vmin, vmax = float(stable_cells.min()), float(stable_cells.max())
        if vmin == vmax:
            vmin, vmax = vmin / 2, vmax * 2
    else:
        vmin, vmax = 1e-3, 1.0

    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="#d9d9d9")
    norm = LogNorm(vmin=vmin, vmax=vmax)
    ncols, nrows = len(controllers), len(facets)
    height = max(2.4, 0.38 * len(y_values) + 1.9)
    fig = Figure(figsize=(1.2 + 4.6 * ncols, 1.0 + height * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    annotate = len(payloads) * len(y_values) <= 80
    readable = {"boxstyle": "round,pad=0.15", "facecolor": "white", "edgecolor": "none",
                "alpha": 0.85}
    mesh = None
    for row, facet in enumerate(facets):
        for col, controller in enumerate(controllers):
            ax = axes[row][col]
            grid, hatched = panels[row, col]
            coloured = np.where(hatched, np.nan, grid)
            mesh = ax.pcolormesh(np.ma.masked_invalid(coloured), cmap=cmap, norm=norm,
                                 edgecolors="white", linewidth=0.5)
            for (r, c), bad in np.ndenumerate(hatched):
                if bad:
                    ax.add_patch(Rectangle((c, r), 1, 1, facecolor=_UNSTABLE_FACE, hatch="////",
                                           edgecolor=_UNSTABLE_EDGE, linewidth=0.8,
                                           label="_unstable"))
                if not np.isfinite(grid[r, c]):
                    ax.text(c + 0.5, r + 0.5, "×", ha="center", va="center", color="#b00000",
                            fontsize=12)
                elif bad and annotate:
                    ax.text(c + 0.5, r + 0.5, _cell_text(grid[r, c], unit), ha="center",
                            va="center", fontsize=7, color="black", bbox=readable)
                elif annotate:
                    shade = norm(grid[r, c])
                    ax.text(c + 0.5, r + 0.5, _cell_text(grid[r, c], unit), ha="center", va="center",
                            fontsize=7, color="black" if shade > 0.6 else "white")
            ax.set_xticks(np.arange(len(payloads)) + 0.5)
            ax.set_xticklabels(_ticks(payloads, 1e3), rotation=45 if len(payloads) > 8 else 0,
                               fontsize=8)
            ax.set_yticks(np.arange(len(y_values)) + 0.5)
            ax.set_yticklabels(y_ticks, fontsize=8)
            if y_name is None:
                ax.tick_params(axis="y", left=False)
            ax.set_xlabel("payload (tip mass) [g]")
            ax.set_ylabel(y_label if col == 0 else "")
            title = f"{controller} controller"
            if facet is not None and len(facets) > 1:
                title += f", noise {facet * 1e3:.4g} mrad"
            ax.set_title(title, fontsize=10)
    bar_label = f"{label} [{unit}]" if unit else label
    colorbar = fig.colorbar(mesh, ax=axes.ravel().tolist(),
                            label=f"{bar_label}, log scale\n(colours: stable cells only)")
    plain = FuncFormatter(lambda v, _: f"{v:g}")
    colorbar.ax.yaxis.set_major_formatter(plain)
    colorbar.ax.yaxis.set_minor_locator(LogLocator(base=10, subs=(2.0, 5.0)))
    colorbar.ax.yaxis.set_minor_formatter(plain)
    seeds = f", mean over {n_seeds} seeds" if n_seeds > 1 else ""
    fig.suptitle(f"{arms[0]} arm: {label} over {over}{seeds}", fontsize=11)
    n_unstable = int(sum(hatched.sum() for _, hatched in panels.values()))
    number = f"; number: mean {label} [{unit}]" if unit else f"; number: mean {label}"
    handles = []
    if n_unstable:
        handles.append(Patch(facecolor=_UNSTABLE_FACE, edgecolor=_UNSTABLE_EDGE, hatch="////",
                             label=f"unstable or failed, any seed ({n_unstable} cells): "
                                   f"off the colour scale{number}"))
    if any((~np.isfinite(grid)).any() for grid, _ in panels.values()):
        handles.append(Patch(facecolor="#d9d9d9", edgecolor="#b00000", label="× no finite result"))
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8,
                   frameon=False)
    return fig


def _cell_text(value: float, unit: str) -> str:
    """A cell's number: 3 significant digits; thousands of mrad (a diverged run) in rad."""
    if unit == "mrad" and abs(value) >= 1000:
        return f"{value / 1e3:.3g} rad"
    return f"{value:.3g}"


_UNSTABLE_FACE = "#cfcfcf"
_UNSTABLE_EDGE = "#8a0000"


def sweep_scatter_figure(df, *, value: str = "rms_tip_error_rad"):
    """``value`` against the payload for randomly sampled scenarios, one panel per
    controller; the colour is the friction scale, unstable or failed runs are crosses.
    Values above ten times the worst stable run (diverged runs, errors of rad) are
    clipped to that line, drawn as open triangles on it; each panel's legend counts
    them (with their median) and the title gives the total.
    Returns a ``matplotlib.figure.Figure`` (Agg canvas; ``fig.savefig(path)``).
    """
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    needed = {"payload_kg", "controller", "friction_scale", "stable", value}
    missing = sorted(needed - set(getattr(df, "columns", ())))
    if missing:
        raise ScenarioError(f"df: expected a sweep table with columns {', '.join(sorted(needed))}; "
                            f"missing {', '.join(missing)}")
    if len(df) == 0:
        raise ScenarioError("df: the sweep table is empty; nothing to plot")
    label, scale, unit = _display(value)
    known = [c for c in CONTROLLERS if c in set(df["controller"])]
    controllers = known + sorted(set(df["controller"]) - set(known))
    fig = Figure(figsize=(4.2 * len(controllers) + 1.0, 4.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(controllers), sharey=True, squeeze=False)[0]
    frictions = np.asarray(df["friction_scale"], dtype=float)
    low, high = float(frictions.min()), float(frictions.max())
    all_values = np.asarray(df[value], dtype=float) * scale
    good_all = np.asarray(df["stable"], dtype=bool) & np.isfinite(all_values) & (all_values > 0)
    if "error" in df.columns:
        good_all &= df["error"].isna().to_numpy()
    # A diverged run's error (rad) would squash the stable runs into the bottom of the
    # plot: such values are clipped, to one line shared by the panels, and marked.
    clip = 10 * (float(np.nanmax(all_values[good_all])) if good_all.any() else 1.0)
    mappable = None
    clipped_total = 0
    for ax, controller in zip(axes, controllers):
        select = (df["controller"] == controller).to_numpy()
        rows = df[select]
        payload = np.asarray(rows["payload_kg"], dtype=float) * 1e3
        values = all_values[select]
        good = good_all[select]
        mappable = ax.scatter(payload[good], values[good], c=np.asarray(rows["friction_scale"])[good],
                              s=14, cmap="viridis", vmin=low, vmax=max(high, low + 1e-12),
                              label=f"stable ({int(good.sum())})")
        shown = np.isfinite(values) & (values > 0) & (values <= clip)
        bad_shown = ~good & shown
        clipped = ~good & ~shown
        if bad_shown.any():
            ax.scatter(payload[bad_shown], values[bad_shown], marker="x", color="#b00000", s=18,
                       label=f"unstable or failed ({int(bad_shown.sum())})")
        if clipped.any():
            beyond = values[clipped]
            beyond = beyond[np.isfinite(beyond)]
            median = (f", median {_cell_text(float(np.median(beyond)), unit)} {unit}".replace(
                f" rad {unit}", " rad") if beyond.size else "")
            ax.scatter(payload[clipped], np.full(int(clipped.sum()), clip), marker="^",
                       facecolor="none", edgecolor="#b00000", s=30, linewidth=1.1,
                       label=f"unstable, off the scale: {int(clipped.sum())} clipped to "
                             f"{clip:.3g} {unit}{median}")
            ax.axhline(clip, color="#b00000", linestyle=":", linewidth=0.8)
        clipped_total += int(clipped.sum())
        ax.set_yscale("log")
        ax.set_xlabel("tip mass incl. payload [g]")
        title = f"{controller} ({len(rows)} runs"
        title += f", {int(clipped.sum())} clipped)" if clipped.any() else ")"
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), fontsize=8, frameon=False)
    axes[0].set_ylabel(f"{label} [{unit}]")
    if clipped_total:
        axes[0].set_ylim(top=clip * 2.5)
    if mappable is not None and high > low:
        fig.colorbar(mappable, ax=list(axes), label="Coulomb friction scale [× nominal CF]")
    arm = ", ".join(map(str, dict.fromkeys(df["arm"]))) if "arm" in df.columns else ""
    note = (f"; {clipped_total} unstable runs clipped to {clip:.3g} {unit} (▵)"
            if clipped_total else "")
    fig.suptitle(f"{arm}: {label} over {len(df)} random scenarios{note}", fontsize=11)
    return fig


# --------------------------------------------------------------------------- CLI

MAX_SWEEP_RUNS = 100_000
"""The most runs ``flexarm sweep`` starts in one go: the size of the grid (payloads ×
friction scales × noise levels × controllers × seeds) or ``--samples`` × controllers.
At a few ms a run that is minutes of CPU and a table of tens of MB; split a larger
study into several sweeps."""
MAX_WORKERS_PER_CORE = 4
"""``--workers`` is at most this many times the usable cores
(:func:`~flexarm.analysis.batch.available_cores`): more worker processes than that only
cost memory and start-up time."""


def add_sweep_command(subparsers):
    """Add ``flexarm sweep`` to an ``argparse`` subparsers object; returns its parser.

    Every argument is read as text and checked in :func:`cmd_sweep`, which raises
    :class:`~flexarm.errors.FlexarmValueError` (one line from the CLI) for bad values.
    """
    sweep = subparsers.add_parser(
        "sweep", help="run a grid of payload × friction × noise × controller × seed (Dask)")
    sweep.add_argument("arm", help="preset name (single-mass, two-mass) or arm file (.toml)")
    sweep.add_argument("--payload", required=True,
                       help="tip masses: start:stop:count (20g:200g:10), a list (54g,133g) or one value")
    sweep.add_argument("--friction", default="1",
                       help="Coulomb-friction scales on the actual motor (e.g. 1,2 or 0.5:2:4); default 1")
    sweep.add_argument("--noise", default="0.1mrad",
                       help="mass-angle sensor noise std. dev. (e.g. 0.1mrad or 0:0.5mrad:3); default 0.1mrad")
    sweep.add_argument("--controller", default="nominal,adaptive",
                       help=f"comma list of {', '.join(CONTROLLERS)} (default nominal,adaptive)")
    sweep.add_argument("--seeds", default=None, help="number of noise seeds 0..N-1 (default 1)")
    sweep.add_argument("--samples", default=None,
                       help="instead of the grid: N random points drawn uniformly over the "
                            "--payload, --friction and --noise ranges, each with its own "
                            "noise seed and every --controller")
    sweep.add_argument("--sample-seed", default="0",
                       help="seed of the random points (default 0)")
    sweep.add_argument("--out", help="write the table to this .parquet or .csv file")
    sweep.add_argument("--plot", help="write heat maps of the RMS tip error to this PNG file")
    sweep.add_argument("--scheduler", help="existing Dask scheduler (tcp://host:port); "
                       "default: a local cluster on 127.0.0.1")
    sweep.add_argument("--workers", default="2",
                       help=f"worker processes of the local cluster (default 2, at most "
                            f"{MAX_WORKERS_PER_CORE} × the usable cores)")
    sweep.add_argument("--chunk-size", default=None, help="runs per Dask task (default: automatic)")
    add_engine_option(sweep)
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    sweep.epilog = (f"At most {MAX_SWEEP_RUNS} runs per sweep (grid size × controllers × "
                    "seeds, or samples × controllers).")
    sweep.set_defaults(func=cmd_sweep)
    return sweep


def add_engine_option(parser) -> None:
    """The ``--engine`` option of ``flexarm sweep`` and ``flexarm compare`` (:data:`ENGINES`)."""
    parser.add_argument("--engine", default="auto", choices=ENGINES,
                        help="auto (default): in this process while that is faster, the rest "
                             "on the Dask cluster; local: all in this process; dask: all on "
                             "the cluster (--scheduler implies dask)")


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


_PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def cmd_sweep(args) -> int:
    """Handler of ``flexarm sweep`` (``args`` from :func:`add_sweep_command`).

    Every argument is checked before any cluster is started, each error a
    :class:`~flexarm.errors.FlexarmValueError` naming the option, the value and what was
    expected. Limits: ``--workers`` at most :data:`MAX_WORKERS_PER_CORE` × the usable
    cores (checked also with ``--scheduler``, where it is ignored); ``--seeds``,
    ``--samples``, the count of each ``start:stop:count`` range and the total number
    of runs (payloads × friction scales × noise levels × controllers × seeds, or
    samples × controllers) at most :data:`MAX_SWEEP_RUNS`.

    The ``--out`` and ``--plot`` destinations are checked before the sweep (the folder
    must exist or be creatable, and be writable). The figure is written to a temporary
    file beside ``--plot`` and renamed into place; if drawing or writing it fails, the
    table just written to ``--out`` is removed too, so that a failed command leaves no
    output that looks complete. (On Ctrl-C during the sweep, the finished runs are
    written to ``--out`` marked partial, as by :func:`run_sweep`.)
    """
    from ..model.presets import load_arm
    from .batch import available_cores

    load_arm(args.arm)  # an unknown arm is one error line, not a table of error rows
    payloads = _bounded_range(args.payload, "kg", "--payload", positive=True)
    frictions = _bounded_range(args.friction, "dimensionless", "--friction", non_negative=True)
    noises = _bounded_range(args.noise, "rad", "--noise", non_negative=True)
    controllers = [c.strip() for c in str(args.controller).split(",")]
    for controller in controllers:
        if controller not in CONTROLLERS:
            raise FlexarmValueError(f"--controller: expected a comma list of {', '.join(CONTROLLERS)}, "
                               f"got {args.controller!r}")
    if args.samples is not None and args.seeds is not None:
        raise FlexarmValueError("--samples: random points draw their own noise seeds; "
                           "expected either --samples or --seeds, got both")
    runs_limit = " (the most runs in one sweep)"
    seeds = range(_count(args.seeds if args.seeds is not None else 1, "--seeds",
                         maximum=MAX_SWEEP_RUNS, limit=runs_limit))
    cores = available_cores()
    workers = _count(args.workers, "--workers", maximum=MAX_WORKERS_PER_CORE * cores,
                     limit=f" ({MAX_WORKERS_PER_CORE} × the {cores} usable cores)")
    chunk_size = None if args.chunk_size is None else _count(args.chunk_size, "--chunk-size")
    if args.out is not None and Path(args.out).suffix.lower() not in SWEEP_SUFFIXES:
        raise FlexarmValueError(f"--out: expected a .parquet or .csv path, got {args.out!r}")
    if args.plot is not None and Path(args.plot).suffix.lower() not in _PLOT_SUFFIXES:
        raise FlexarmValueError(f"--plot: expected a {', '.join(_PLOT_SUFFIXES)} path, got {args.plot!r}")
    out = None if args.out is None else check_destination(Path(args.out), "--out")
    plot = None if args.plot is None else check_destination(Path(args.plot), "--plot")
    if args.samples is not None:
        samples = _count(args.samples, "--samples", maximum=MAX_SWEEP_RUNS, limit=runs_limit)
        sample_seed = _count(args.sample_seed, "--sample-seed", minimum=0)
        sizes = {"--samples": samples, "--controller": len(controllers)}
    else:
        sizes = {"--payload": len(payloads), "--friction": len(frictions), "--noise": len(noises),
                 "--controller": len(controllers), "--seeds": len(seeds)}
    total = math.prod(sizes.values())
    if total > MAX_SWEEP_RUNS:
        raise FlexarmValueError(f"{' × '.join(sizes)}: {' × '.join(map(str, sizes.values()))} = {total} "
                           f"runs; expected at most {MAX_SWEEP_RUNS} runs in one sweep (split it "
                           "into several)")
    if args.samples is not None:
        scenarios = random_scenarios(args.arm, controllers, samples=samples, payloads=payloads,
                                     friction_scales=frictions, noises=noises, seed=sample_seed)
    else:
        scenarios = scenario_grid(args.arm, payloads, controllers, frictions, noises, seeds)
    started = time.perf_counter()
    table = run_sweep(scenarios, scheduler=args.scheduler, workers=workers, chunk_size=chunk_size,
                      progress=not args.no_progress, out=args.out, engine=args.engine)
    wall = time.perf_counter() - started
    failed = int(table["error"].notna().sum())
    unstable = int((~table["stable"]).sum()) - failed
    simulated = float(table["duration_s"].sum(skipna=True))
    print(f"{len(table)} runs in {wall:.1f} s: {len(table) - unstable - failed} stable, "
          f"{unstable} unstable, {failed} failed; {simulated:.0f} simulated s "
          f"({simulated / wall:.0f} per wall s, any cluster's start-up included)")
    if out is None:
        columns = ["payload_kg", "friction_scale", "mass_noise_rad", "controller", "seed",
                   "rms_tip_error_rad", "stable"]
        print(table[columns].to_string(index=False))
    if plot is not None:
        _write_sweep_figure(table, plot, scatter=args.samples is not None, table_path=out)
    if out is not None:
        print(f"wrote {args.out}")
    if plot is not None:
        print(f"wrote {args.plot}")
    return 0


def _write_sweep_figure(table, plot: Path, *, scatter: bool, table_path: Path | None) -> None:
    """Draw the figure of ``table`` and write it to ``plot`` (temporary file + rename).

    Parameters
    ----------
    table
        The sweep table.
    plot
        The destination (.png, .pdf or .svg).
    scatter
        :func:`sweep_scatter_figure` (random samples) instead of :func:`sweep_map_figure`.
    table_path
        The ``--out`` file already written for ``table``; removed if the figure fails.

    Raises
    ------
    FlexarmValueError
        If the figure cannot be written (an ``OSError``), naming ``--plot`` and the path;
        other errors propagate. Either way the temporary file and ``table_path`` are gone.
    """
    drawn = None
    try:
        figure = sweep_scatter_figure(table) if scatter else sweep_map_figure(table)
        drawn = temporary_beside(plot, "--plot")
        figure.savefig(drawn, dpi=110)
        os.replace(drawn, plot)
    except BaseException as exc:
        if drawn is not None:
            drawn.unlink(missing_ok=True)
        if table_path is not None:
            table_path.unlink(missing_ok=True)
        removed = f"; removed {table_path} too, so that no output looks complete" if table_path else ""
        if isinstance(exc, OSError):
            raise FlexarmValueError(f"--plot: {plot}: cannot write it ({exc.strerror or exc}){removed}") from None
        if isinstance(exc, FlexarmError) and removed:
            flavour = FlexarmTypeError if isinstance(exc, TypeError) else FlexarmValueError
            raise flavour(f"{exc}{removed}") from None
        raise
