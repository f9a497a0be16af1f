"""The virtual arm's real-time loop: a :class:`~flexarm.hardware.virtual_arm.VirtualArm`
behind an endpoint (UDP or a pseudo-terminal), stepped by the clock like an arm with a
microcontroller and an amplifier.

A **session** starts when a client says hello: the arm starts afresh (at rest, its noise
seeded, its faults timed from the session's first sample) and, every period ``T``, at the
absolute instants ``t0 + k·T``:

1. takes the commands received since the last tick: those of the session's client whose
   sequence is at least the last one taken's (a second command for the same sample
   replaces the first: the runner's closing 0 A) and at most ``k − 1`` (the last sample
   sent) —
   others are dropped and counted (``"sequence"``, ``"sender"``; malformed ones are
   counted by the endpoint: ``"size"``, ``"checksum"``, ``"value"``); a current beyond
   the amplifier's limit is clamped to it and counted (``clamped``);
2. latches the newest command taken, like an amplifier with a **watchdog**: if no command
   came for the last two samples (the newest is for a sample before ``k − 2``), 0 A
   (counted: ``watchdog_samples``);
3. measures sample ``k`` and sends it to the client;
4. integrates the plant over ``[t_k, t_{k+1})`` with the latched current.

So a command computed from sample ``k`` and received before ``t_{k+1}`` acts from
``t_{k+1}``: the one-sample delay of the simulator, with which, commands arriving in time,
the session repeats ``flexarm.simulate`` sample for sample. The session ends when the
client says bye, when it has been silent for :data:`SESSION_TIMEOUT` (the current is 0 A
by then), or when the arm has served ``steps`` samples; the amplifier then holds 0 A.
"""

from __future__ import annotations

import math
import select
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .protocol import BYE, HELLO, LinkCounters
from .timing import DEFAULT_SPIN, sleep_until
from .virtual_arm import VirtualArm

__all__ = ["ArmServer", "Session", "SESSION_TIMEOUT", "WATCHDOG_PERIODS"]

#: A client silent this long [s] has left: the session ends.
SESSION_TIMEOUT = 1.0
#: No command for this many periods: the amplifier's watchdog sets 0 A.
WATCHDOG_PERIODS = 2


@dataclass
class Session:
    """What happened in one session (:meth:`as_dict` for the virtual arm's ``--json``)."""

    client: str
    counters: LinkCounters = field(default_factory=LinkCounters)
    samples: int = 0
    commands: int = 0
    clamped: int = 0
    watchdog_samples: int = 0
    ended: str = ""
    last_command: float | None = None
    rows: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"client": self.client, "samples": self.samples, "commands_applied": self.commands,
                "clamped": self.clamped, "watchdog_samples": self.watchdog_samples,
                "ended": self.ended, "last_command_A": self.last_command,
                "link": self.counters.as_dict()}

    def summary(self) -> str:
        """One line for the virtual arm's output."""
        dropped = ", ".join(f"{k} {v}" for k, v in self.counters.dropped.items())
        return (f"session {self.client} ended ({self.ended}): {self.samples} samples sent, "
                f"{self.commands} commands taken, dropped {self.counters.total_dropped} "
                f"({dropped}), clamped {self.clamped}, watchdog 0 A for {self.watchdog_samples} "
                f"samples, last command "
                f"{'none' if self.last_command is None else f'{self.last_command:g} A'}")

    def columns(self, n_measured: int, n: int) -> dict[str, np.ndarray]:
        """The session's samples as columns (SI units in the names): what the arm sent, the
        current it applied (and the sequence of the command it came from, −1 for none),
        and the plant's true values."""
        names = (["t_s", "sequence", "motor_angle_rad"]
                 + [f"mass{i}_angle_rad" for i in range(1, n_measured + 1)]
                 + ["applied_current_A", "command_sequence", "true_motor_angle_rad"]
                 + [f"true_mass{i}_angle_rad" for i in range(1, n + 1)]
                 + ["true_motor_velocity_rad_per_s"])
        table = np.array(self.rows, dtype=float).reshape(-1, len(names))
        return {name: table[:, i] for i, name in enumerate(names)}


class ArmServer:
    """Serve sessions of a virtual arm on ``endpoint``.

    Parameters
    ----------
    endpoint
        :class:`~flexarm.hardware.udp.UdpEndpoint` or
        :class:`~flexarm.hardware.serial.PtyEndpoint`.
    make_arm
        Makes the :class:`VirtualArm` of a new session.
    period
        ``T`` [s].
    limit
        The amplifier's command range [A] (the arm's current limit): a command beyond it
        is clamped and counted.
    spin
        Time spun before each tick [s].
    """

    def __init__(self, endpoint, make_arm: Callable[[], VirtualArm], *, period: float,
                 limit: float, spin: float = DEFAULT_SPIN) -> None:
        self.endpoint = endpoint
        self.make_arm = make_arm
        self.period = float(period)
        self.limit = float(limit)
        self.spin = float(spin)
        #: Frames received while no session was open (dropped: no client yet).
        self.idle = LinkCounters()

    def serve(self, stop: Callable[[], bool], *, on_start: Callable[[Session], None] = None,
              on_end: Callable[[Session], None] = None, sessions: int | None = None) -> None:
        """Serve until ``stop()`` (checked every tick and every 0.1 s while idle), or
        after ``sessions`` sessions."""
        served = 0
        while not stop() and (sessions is None or served < sessions):
            client = self._wait_for_hello(stop)
            if client is None:
                continue
            session = Session(client=self.endpoint.name(client))
            if on_start is not None:
                on_start(session)
            self._session(client, session, stop)
            served += 1
            if on_end is not None:
                on_end(session)

    def _wait_for_hello(self, stop):
        """The first client to say hello (None when ``stop()`` before one does)."""
        while not stop():
            ready, _, _ = select.select([self.endpoint.fileno()], [], [], 0.1)
            if not ready:
                continue
            for kind, _, _, sender in self.endpoint.receive(self.idle):
                if kind == HELLO:
                    return sender if sender is not None else "serial"
                self.idle.drop("sender")
        return None

    def _session(self, client, session: Session, stop) -> None:
        arm = self.make_arm()
        endpoint, counters, period = self.endpoint, session.counters, self.period
        wire_client = None if client == "serial" else client
        last_sequence, last_current = -1, 0.0
        start = time.perf_counter()
        heard = start
        k = 0
        while True:
            now = sleep_until(start + k * period, self.spin)
            for kind, sequence, current, sender in endpoint.receive(counters):
                if sender != wire_client:
                    counters.drop("sender")
                elif kind == BYE:
                    session.ended = "bye"
                elif kind == HELLO:
                    heard = now
                elif not last_sequence <= sequence <= k - 1:
                    counters.drop("sequence")
                else:
                    counters.received += 1
                    heard = now
                    if abs(current) > self.limit:
                        session.clamped += 1
                        current = math.copysign(self.limit, current)
                    last_sequence, last_current = sequence, current
                    session.commands += 1
                    session.last_command = current
            if not session.ended and now - heard > SESSION_TIMEOUT:
                session.ended = f"client silent for {SESSION_TIMEOUT:g} s"
            if not session.ended and stop():
                session.ended = "stopped"
            if not session.ended and arm.finished:
                session.ended = f"served its {arm.steps + 1} samples"
            if session.ended:
                break
            if last_sequence >= 0 and last_sequence >= k - WATCHDOG_PERIODS:
                current, source = last_current, last_sequence
            else:
                current, source = 0.0, -1
                if last_sequence >= 0:
                    session.watchdog_samples += 1
            reading = arm.sample()
            motor, masses = endpoint.send_sample(wire_client, k, reading.t, reading.motor_angle,
                                                 reading.mass_angles)
            counters.sent += 1
            applied = arm.advance(current)
            session.rows.append((reading.t, k, motor, *masses, applied, source,
                                 reading.true_motor_angle, *reading.true_mass_angles,
                                 reading.true_motor_velocity))
            session.samples += 1
            k += 1
