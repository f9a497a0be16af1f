"""Helpers of the hardware tests: ``flexarm virtual-arm`` and ``flexarm run`` as child
processes on loopback, a proxy that loses and reorders datagrams, and an arm and a client
written from the datagram layout of docs/hardware.md alone (struct and zlib, no flexarm
code), so that the layout the tests check is the documented one.

Every wait is bounded: a child that does not answer in time fails the test.
"""

from __future__ import annotations

import os
import select
import socket
import struct
import subprocess
import sys
import threading
import time
import zlib

#: The first run of a process after an edit compiles the kernels (numba, cached on disk).
START_TIMEOUT = 300.0
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
FLEXARM = (sys.executable, "-m", "flexarm")

# the datagrams of docs/hardware.md
SAMPLE_MAGIC, COMMAND_MAGIC, HELLO_MAGIC, BYE_MAGIC = b"FXS1", b"FXC1", b"FXH1", b"FXB1"


def seal(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


def sample_datagram(sequence: int, t: float, motor: float, masses) -> bytes:
    return seal(struct.pack(f"<4sId{len(masses) + 1}d", SAMPLE_MAGIC, sequence, t, motor, *masses))


def command_datagram(magic: bytes, sequence: int = 0, current: float = 0.0) -> bytes:
    return seal(struct.pack("<4sId", magic, sequence, current))


class Child:
    """A child process whose stdout lines are collected by a thread: ``command`` (the
    ``flexarm`` command line by default) followed by ``args``."""

    def __init__(self, args: list[str], command: tuple[str, ...] = FLEXARM) -> None:
        self.args = args
        self.proc = subprocess.Popen(list(command) + args, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, env=ENV)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, prefix: str, timeout: float = START_TIMEOUT) -> str:
        """The first stdout line starting with ``prefix`` (waiting for it)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in list(self.lines):
                if line.startswith(prefix):
                    return line
            if self.proc.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.01)
        raise AssertionError(f"flexarm {' '.join(self.args)}: no line {prefix!r} "
                             f"(exit {self.proc.poll()}; stdout {self.lines}; "
                             f"stderr {self.stderr_text()!r})")

    def stderr_text(self) -> str:
        if self.proc.poll() is None:
            return "(running)"
        return self.proc.stderr.read() if not self.proc.stderr.closed else ""

    def finish(self, timeout: float = START_TIMEOUT) -> tuple[int, str]:
        """Wait for the exit: ``(status, stderr)``."""
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise AssertionError(f"flexarm {' '.join(self.args)} did not end within {timeout} s")
        self._reader.join(timeout=5)
        err = self.proc.stderr.read()
        self.proc.stderr.close()
        return self.proc.returncode, err

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)


def virtual_arm(*args: str, command: tuple[str, ...] = FLEXARM) -> tuple[Child, str]:
    """Start ``flexarm virtual-arm ARGS``: the child and the URL it listens on."""
    child = Child(["virtual-arm", *args], command)
    line = child.wait_for("listening on ")
    return child, line.split()[-1]


def runner(*args: str, command: tuple[str, ...] = FLEXARM,
           silent_after: str | None = "250ms") -> Child:
    """Start ``flexarm run ARGS``. The arm counts as silent after ``silent_after`` of no
    sample (``--silent-after``), not the default 2.5 periods: the tests run beside other
    processes on a small machine, where loopback is late by more than a period now and
    then; ``None`` keeps the default (the test of a silent arm)."""
    if silent_after is not None and "--silent-after" not in args:
        args = (*args, "--silent-after", silent_after)
    return Child(["run", *args], command)


def udp_port(url: str) -> int:
    return int(url.rsplit(":", 1)[1])


class LossyProxy:
    """Forwards datagrams between a runner and an arm on loopback, dropping the samples
    whose sequence is in ``drop`` and delivering each sample ``j`` of ``swap`` after
    ``j + 1`` (a reordering)."""

    def __init__(self, arm_port: int, *, drop=(), swap=()) -> None:
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.arm = ("127.0.0.1", arm_port)
        self.port = self.front.getsockname()[1]
        self.drop, self.swap = set(drop), set(swap)
        self.dropped, self.swapped = [], []
        self._runner = None
        self._held = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._forward, daemon=True)
        self._thread.start()

    def _forward(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self.front, self.back], [], [], 0.05)
            for sock in ready:
                data, sender = sock.recvfrom(4096)
                if sock is self.front:
                    self._runner = sender
                    self.back.sendto(data, self.arm)
                    continue
                sequence = struct.unpack_from("<I", data, 4)[0]
                if sequence in self.drop:
                    self.dropped.append(sequence)
                    continue
                if sequence in self.swap:
                    self._held = data
                    self.swapped.append(sequence)
                    continue
                self.front.sendto(data, self._runner)
                if self._held is not None:
                    self.front.sendto(self._held, self._runner)
                    self._held = None

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.front.close()
        self.back.close()


class FakeArm:
    """An arm that streams samples of an arm at rest every ``period`` to the first client
    that says hello, and records every datagram it receives (written from the layout of
    docs/hardware.md)."""

    def __init__(self, n: int = 2, period: float = 0.003) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.n, self.period = n, period
        self.received: list[tuple[bytes, int, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        try:   # this thread only (Linux): keep time like an arm's microcontroller
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(30))
        except (AttributeError, OSError):
            pass
        client, k, start = None, 0, None
        while not self._stop.is_set():
            timeout = 0.05 if start is None else max(0.0, start + k * self.period - time.monotonic())
            ready, _, _ = select.select([self.sock], [], [], timeout)
            if ready:
                data, sender = self.sock.recvfrom(4096)
                magic, sequence, current = struct.unpack_from("<4sId", data)
                self.received.append((magic, sequence, current))
                if magic == HELLO_MAGIC and client is None:
                    client, start = sender, time.monotonic()
                if magic == BYE_MAGIC:
                    client, start = None, None
                continue
            if client is not None:
                self.sock.sendto(sample_datagram(k, k * self.period, 0.0, [0.0] * self.n), client)
                k += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.sock.close()
