"""What the runner needs from an arm's I/O: the adapter protocol, a sample, link counters.

An **adapter** connects :func:`flexarm.hardware.runner.run` to one arm. It has four
methods and a few attributes (:class:`ArmAdapter`, a :class:`typing.Protocol`: any class
with these members is one; nothing to inherit):

``open()``
    Connect (and, for a device that streams, ask it to start).
``read() -> Sample | None``
    The next valid sample. Never blocks on a device that streams (``clock ==
    "device"``): ``None`` when none is waiting. A board that the runner samples
    (``clock == "host"``, a DAQ card) reads its inputs now and returns them.
``write(current, sequence)``
    Command ``current`` [A], computed from sample ``sequence``.
``close()``
    Command 0 A and disconnect; safe to call twice, and after a failed ``open``.

``url`` names the arm in messages, ``n`` is the number of mass angles a sample holds,
``counters`` (:class:`LinkCounters`) counts what the adapter received, dropped and sent.
``clock`` says who keeps time:

- ``"device"``: the arm samples at its own period, sends each sample, and applies a
  command from its next sample on (the virtual arm, a microcontroller): the runner
  waits for the samples and writes each command as soon as it is computed;
- ``"host"``: the runner samples at its deadlines (a DAQ board): it reads at the
  deadline and writes the command computed from sample ``k`` at the deadline of
  ``k + 1``, so that either way the current computed at ``t_k`` acts from ``t_{k+1}``
  (the one-sample computational delay of the simulator).

A device adapter drops, and counts, every sample that is malformed (wrong size or kind),
fails its checksum, has a time stamp that is not a finite number, comes from another
sender, or does not come after the last one (``sequence`` not above the last read:
duplicated or reordered) — counted by the first of these checks it fails, in this
order; none is ever returned. An angle may be NaN (a sensor that
delivered nothing): the controller's guard holds that channel.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from ..errors import FlexarmValueError

__all__ = ["Sample", "LinkCounters", "ArmAdapter", "StreamingArm", "HardwareError",
           "DROP_REASONS", "COMMAND", "HELLO", "BYE"]

#: Why a received frame was dropped (the keys of :attr:`LinkCounters.dropped`).
DROP_REASONS = ("size", "checksum", "sequence", "sender", "value")
#: What a frame from the runner to the arm says: a current, start streaming, stop.
COMMAND, HELLO, BYE = "command", "hello", "bye"


class HardwareError(FlexarmValueError):
    """An arm cannot be reached or set up as asked (bad URL, port in use, no such serial
    device, a baud rate too slow for the frames): the message names the arm and what
    was expected."""


@dataclass(frozen=True)
class Sample:
    """One sample from an arm.

    Attributes
    ----------
    sequence
        The arm's sample counter (0 at the start of a session; consecutive).
    time
        The arm's time stamp of the sample [s].
    motor_angle
        Motor angle θm [rad].
    mass_angles
        Mass angles θ1 … θn, base to tip [rad].
    received
        When the adapter got it (``time.perf_counter()``) [s].
    """

    sequence: int
    time: float
    motor_angle: float
    mass_angles: tuple[float, ...]
    received: float


@dataclass
class LinkCounters:
    """What one end of a link received, dropped (by reason, :data:`DROP_REASONS`) and sent."""

    received: int = 0
    sent: int = 0
    dropped: dict = field(default_factory=lambda: dict.fromkeys(DROP_REASONS, 0))

    def drop(self, reason: str) -> None:
        """Count a dropped frame."""
        self.dropped[reason] += 1

    @property
    def total_dropped(self) -> int:
        return sum(self.dropped.values())

    def as_dict(self) -> dict:
        return {"received": self.received, "sent": self.sent, "dropped": dict(self.dropped),
                "dropped_total": self.total_dropped}


@runtime_checkable
class ArmAdapter(Protocol):
    """The I/O of one arm (the module docstring says what each member does)."""

    url: str
    n: int
    clock: str
    counters: LinkCounters

    def open(self) -> None: ...

    def read(self) -> Sample | None: ...

    def write(self, current: float, sequence: int) -> None: ...

    def close(self) -> None: ...


class StreamingArm:
    """What the adapters to a device that streams share (UDP, serial): samples kept in
    sequence (:meth:`accept`), a command sent with the sequence it answers, and a close
    that commands 0 A then says bye. A subclass sets ``counters`` and defines
    ``_frame(kind, sequence, current) -> bytes`` and ``_send(frame)``."""

    clock = "device"
    counters: LinkCounters
    _last = -1
    _sequence = 0

    def accept(self, sequence: int, t: float, motor: float, masses) -> Sample | None:
        """The sample, if it comes after the last one accepted (else counted
        ``"sequence"``: a repeat or a reordering)."""
        if sequence <= self._last:
            self.counters.drop("sequence")
            return None
        self._last = sequence
        self.counters.received += 1
        return Sample(sequence, t, motor, masses, time.perf_counter())

    def hello(self) -> None:
        """Ask the arm to stream (again: a hello may be lost)."""
        self._send(self._frame(HELLO, 0, 0.0))

    def write(self, current: float, sequence: int) -> None:
        self._sequence = sequence
        self._send(self._frame(COMMAND, sequence, current))

    def _goodbye(self) -> None:
        """0 A for the last sample answered, then bye."""
        self._send(self._frame(COMMAND, self._sequence, 0.0))
        self._send(self._frame(BYE, 0, 0.0))


def finite_values(*values: float) -> bool:
    """Every value a finite float (a command or a time stamp that is not is dropped as
    ``value``)."""
    return all(math.isfinite(v) for v in values)
