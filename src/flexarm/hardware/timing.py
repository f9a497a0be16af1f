"""Real-time plumbing shared by the runner and the virtual arm: the process's scheduling
(priority, core), absolute deadlines (sleep to just before, then spin), and the timing
statistics of a run.

Deadlines are absolute instants on ``time.perf_counter()`` (the monotonic clock), so
that a late sample does not shift every later one. :func:`sleep_until` sleeps until
``spin`` before the deadline (the operating system wakes a sleeper some tens of µs late,
more on a loaded machine) and spins the rest.

:func:`realtime` asks, where the operating system allows it, for the real-time
scheduling class ``SCHED_FIFO`` (Linux; the process runs until it sleeps, ahead of every
normal one) and for one core, and says in words what it got;
:func:`normal` gives them back. The garbage collector is frozen and disabled while the
loop runs (a collection of a large heap takes milliseconds).
"""

from __future__ import annotations

import gc
import os
import time
from dataclasses import dataclass

import numpy as np

__all__ = ["sleep_to", "sleep_until", "realtime", "normal", "Scheduling", "timing_summary",
           "DEFAULT_PRIORITY", "DEFAULT_SPIN"]

#: ``SCHED_FIFO`` priority asked for (1-99; the kernel's own threads run at 50 and above).
DEFAULT_PRIORITY = 40
#: Time spun before each deadline [s].
DEFAULT_SPIN = 3e-4


def sleep_to(instant: float) -> float:
    """Sleep until ``instant`` (a ``time.perf_counter()`` instant; the operating system may
    wake the process a little later) and return the time then."""
    now = time.perf_counter()
    if instant > now:
        time.sleep(instant - now)
        now = time.perf_counter()
    return now


def sleep_until(deadline: float, spin: float = DEFAULT_SPIN) -> float:
    """Sleep until ``spin`` [s] before ``deadline`` (a ``time.perf_counter()`` instant),
    spin to it, and return the time then."""
    now = time.perf_counter()
    if deadline - now > spin:
        time.sleep(deadline - now - spin)
    while True:
        now = time.perf_counter()
        if now >= deadline:
            return now


@dataclass(frozen=True)
class Scheduling:
    """What :func:`realtime` got, and what to give back."""

    description: str
    policy: int | None = None
    priority: int | None = None
    niceness: int | None = None
    affinity: frozenset | None = None


def realtime(*, enabled: bool = True, priority: int = DEFAULT_PRIORITY, cpu: int | None = None,
             prefer: str = "last") -> Scheduling:
    """Raise this process to ``SCHED_FIFO`` ``priority`` (else the lowest niceness
    allowed) and pin it to ``cpu`` (default: the ``prefer`` = ``"last"`` or ``"first"`` core
    it may run on); freeze and disable the garbage collector.

    Returns what was got as a :class:`Scheduling` whose ``description`` says it in words,
    e.g. ``"SCHED_FIFO priority 40, pinned to CPU 1"``; nothing is raised when the
    operating system refuses (the description then says why)."""
    if not enabled:
        return Scheduling("normal priority, not pinned (real time not asked for)")
    parts = []
    policy = priority_before = niceness = None
    if hasattr(os, "sched_setscheduler"):
        try:
            policy = os.sched_getscheduler(0)
            priority_before = os.sched_getparam(0).sched_priority
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            parts.append(f"SCHED_FIFO priority {priority}")
        except OSError as exc:
            policy = None
            parts.append(f"no real-time class ({exc.strerror or exc})")
    if not parts or not parts[0].startswith("SCHED_FIFO"):
        try:
            niceness = os.getpriority(os.PRIO_PROCESS, 0)
            os.setpriority(os.PRIO_PROCESS, 0, -10)
            parts.append("niceness -10")
        except (OSError, AttributeError) as exc:
            niceness = None
            parts.append(f"normal priority ({getattr(exc, 'strerror', None) or exc})")
    affinity = None
    if hasattr(os, "sched_setaffinity"):
        allowed = sorted(os.sched_getaffinity(0))
        chosen = cpu if cpu is not None else (allowed[-1] if prefer == "last" else allowed[0])
        try:
            os.sched_setaffinity(0, {chosen})
            affinity = frozenset(allowed)
            parts.append(f"pinned to CPU {chosen}")
        except OSError as exc:
            parts.append(f"not pinned ({exc.strerror or exc})")
    else:
        parts.append("not pinned (not supported here)")
    gc.collect()
    gc.freeze()
    gc.disable()
    return Scheduling(", ".join(parts), policy=policy, priority=priority_before,
                      niceness=niceness, affinity=affinity)


def normal(scheduling: Scheduling) -> None:
    """Give back what :func:`realtime` took (scheduling, core) and enable the collector."""
    if scheduling.policy is not None:
        try:
            os.sched_setscheduler(0, scheduling.policy, os.sched_param(scheduling.priority or 0))
        except OSError:
            pass
    if scheduling.niceness is not None:
        try:
            os.setpriority(os.PRIO_PROCESS, 0, scheduling.niceness)
        except OSError:
            pass
    if scheduling.affinity is not None:
        try:
            os.sched_setaffinity(0, scheduling.affinity)
        except OSError:
            pass
    gc.unfreeze()
    gc.enable()


def timing_summary(values) -> dict:
    """``{"p50", "p99", "max"}`` of ``values`` [s] (NaN left out; None if none)."""
    array = np.asarray(values, dtype=float)
    array = array[np.isfinite(array)]
    if array.size == 0:
        return {"p50": None, "p99": None, "max": None}
    return {"p50": float(np.percentile(array, 50)), "p99": float(np.percentile(array, 99)),
            "max": float(array.max())}
