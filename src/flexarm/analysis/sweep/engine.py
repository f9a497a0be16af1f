"""The sweep's runner (:func:`run_sweep`): the scenarios in this process while that is
faster, then on Dask — an embedded ``LocalCluster`` bound to 127.0.0.1 with no dashboard,
or an existing scheduler — in chunks, each chunk one task that calls
:func:`~flexarm.analysis.batch.run_scenario` serially; the table written as it ends
(:mod:`~flexarm.analysis.sweep.io`, partial on Ctrl-C).

Part of :mod:`flexarm.analysis.sweep` (docs/sweeps.md).
"""

from __future__ import annotations

import contextlib
import logging
import math
import sys
import time
import uuid
import warnings
from typing import Iterable, Sequence

from ...errors import describe
from ..batch import (Scenario, ScenarioError, _error_record,
                     check_scenarios, check_workers, records_frame, run_chunk)
from .io import _check_out, write_sweep

__all__ = ["run_sweep", "default_chunk_size", "ENGINES"]

MIN_CHUNK = 4    # runs per task when there are enough of them
MAX_CHUNK = 256  # compiled runs take ~2–10 ms: 256 of them ≈ 1 s, so progress, load
                 # balance and Ctrl-C losses stay fine-grained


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
