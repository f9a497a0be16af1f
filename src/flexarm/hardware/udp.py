"""The UDP link: its datagrams, the runner's adapter (:class:`UdpArm`) and the arm's end
(:class:`UdpEndpoint`, used by the virtual arm).

Datagrams (all little-endian, no padding; docs/hardware.md gives a client in C and in
Python):

=========  ===========================================  =================================
datagram   layout                                       size
=========  ===========================================  =================================
sample     ``"FXS1"`` · u32 sequence · f64 time [s] ·   ``28 + 8 n`` bytes
           f64 θm [rad] · f64 θ1 … θn [rad] · u32 CRC
command    ``"FXC1"`` · u32 sequence · f64 current [A]  20 bytes
           · u32 CRC
hello      ``"FXH1"`` · u32 0 · f64 0 · u32 CRC           20 bytes
bye        ``"FXB1"`` · u32 0 · f64 0 · u32 CRC           20 bytes
=========  ===========================================  =================================

The CRC is CRC-32 (IEEE 802.3, as ``zlib.crc32``) of every byte before it. A command's
sequence is that of the sample it was computed from. The arm streams samples to the
first client that says hello, until it says bye (or falls silent, see
:mod:`flexarm.hardware.arm_server`).

Both ends bind 127.0.0.1 unless another address is given: the virtual arm's ``--host``;
the runner's ``?bind=`` (``udp://HOST:PORT?bind=ADDR``; default 127.0.0.1 for an arm
on a loopback address, all interfaces otherwise, since a device on a network can only
be reached from one of them).
"""

from __future__ import annotations

import errno
import ipaddress
import socket
import struct
import zlib
from urllib.parse import parse_qs, urlsplit

from .protocol import (BYE, COMMAND, HELLO, HardwareError, LinkCounters, Sample, StreamingArm,
                       finite_values)

__all__ = ["UdpArm", "UdpEndpoint", "sample_datagram", "command_datagram", "parse_sample",
           "parse_command", "MAGIC", "COMMAND_SIZE", "sample_size", "parse_udp_url"]

#: The first four bytes of each datagram.
MAGIC = {"sample": b"FXS1", COMMAND: b"FXC1", HELLO: b"FXH1", BYE: b"FXB1"}
_KINDS = {MAGIC[kind]: kind for kind in (COMMAND, HELLO, BYE)}
_COMMAND = struct.Struct("<4sId")
_CRC = struct.Struct("<I")
COMMAND_SIZE = _COMMAND.size + _CRC.size
#: The receive buffer asked for (a runner busy for a while catches up on what waits).
RECEIVE_BUFFER = 1 << 20


def _sample_struct(n: int) -> struct.Struct:
    return struct.Struct(f"<4sId{n + 1}d")


def sample_size(n: int) -> int:
    """Bytes of a sample datagram with ``n`` mass angles."""
    return _sample_struct(n).size + _CRC.size


def _sealed(body: bytes) -> bytes:
    return body + _CRC.pack(zlib.crc32(body))


def sample_datagram(sequence: int, t: float, motor_angle: float, mass_angles) -> bytes:
    """The sample datagram."""
    masses = [float(v) for v in mass_angles]
    return _sealed(_sample_struct(len(masses)).pack(MAGIC["sample"], sequence & 0xFFFFFFFF, float(t),
                                                    float(motor_angle), *masses))


def command_datagram(kind: str, sequence: int = 0, current: float = 0.0) -> bytes:
    """A ``"command"``, ``"hello"`` or ``"bye"`` datagram."""
    return _sealed(_COMMAND.pack(MAGIC[kind], sequence & 0xFFFFFFFF, float(current)))


def _checked(data: bytes, size: int) -> str | None:
    """Why ``data`` is no frame of ``size`` bytes (``"size"``, ``"checksum"``), or None."""
    if len(data) != size:
        return "size"
    if _CRC.unpack_from(data, size - _CRC.size)[0] != zlib.crc32(data[:size - _CRC.size]):
        return "checksum"
    return None


def parse_sample(data: bytes, n: int):
    """``(sequence, time, θm, (θ1 … θn))`` of a sample datagram, or the reason it is none
    (``"size"``: wrong length or kind, ``"checksum"``, ``"value"``: a time that is not
    finite)."""
    layout = _sample_struct(n)
    reason = _checked(data, layout.size + _CRC.size)
    if reason is not None:
        return reason
    magic, sequence, t, motor, *masses = layout.unpack_from(data)
    if magic != MAGIC["sample"]:
        return "size"
    if not finite_values(t):
        return "value"
    return sequence, t, motor, tuple(masses)


def parse_command(data: bytes):
    """``(kind, sequence, current)`` of a command, hello or bye datagram, or the reason it
    is none (``"size"``, ``"checksum"``, ``"value"``: a current that is not finite)."""
    reason = _checked(data, COMMAND_SIZE)
    if reason is not None:
        return reason
    magic, sequence, current = _COMMAND.unpack_from(data)
    kind = _KINDS.get(magic)
    if kind is None:
        return "size"
    if not finite_values(current):
        return "value"
    return kind, sequence, current


def parse_udp_url(url: str) -> tuple[str, int, str | None]:
    """``(host, port, bind)`` of ``udp://HOST:PORT[?bind=ADDR]``."""
    parts = urlsplit(url)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme != "udp" or not parts.hostname or port is None or not 0 < port < 65536:
        raise HardwareError(f"--arm: expected udp://HOST:PORT (a port from 1 to 65535), got {url!r}")
    query = parse_qs(parts.query, keep_blank_values=True)
    unknown = sorted(set(query) - {"bind"})
    if unknown:
        raise HardwareError(f"--arm: {url!r} has the option {unknown[0]!r}; expected only bind=ADDR")
    bind = query["bind"][-1] if "bind" in query else None
    return parts.hostname, port, bind


def _address(host: str, port: int, what: str):
    try:
        info = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    except socket.gaierror as exc:
        raise HardwareError(f"{what}: cannot resolve {host!r} ({exc.strerror})") from None
    family, _, _, _, address = info[0]
    return family, address


def _loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def _url(address) -> str:
    host = address[0]
    return f"udp://[{host}]:{address[1]}" if ":" in host else f"udp://{host}:{address[1]}"


def _bound_socket(family, address, what: str) -> socket.socket:
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER)
        sock.bind(address)
    except OSError as exc:
        sock.close()
        raise HardwareError(f"{what}: cannot bind {_url(address)} ({exc.strerror})") from None
    sock.setblocking(False)
    return sock


def _datagrams(sock: socket.socket):
    """The datagrams waiting on ``sock``, ``(data, sender)``, without blocking."""
    while True:
        try:
            data, sender = sock.recvfrom(4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:   # an ICMP error reported on the socket: nothing to read
            if exc.errno in (errno.ECONNREFUSED, errno.EHOSTUNREACH, errno.ENETUNREACH):
                continue
            raise
        yield data, sender


class UdpArm(StreamingArm):
    """The runner's adapter to an arm speaking the UDP datagrams above.

    Parameters
    ----------
    host, port
        The arm's address.
    n
        Mass angles per sample.
    bind
        Local address to bind (port chosen by the system); default 127.0.0.1 for an arm
        on a loopback address, all interfaces otherwise.
    """

    def __init__(self, host: str, port: int, n: int, *, bind: str | None = None) -> None:
        self.host, self.port, self.n = host, int(port), int(n)
        self.bind = bind if bind is not None else ("127.0.0.1" if _loopback(host) else None)
        self.url = _url((host, self.port))
        self.counters = LinkCounters()
        self._size = sample_size(self.n)
        self._sock: socket.socket | None = None
        self._arm = None

    @classmethod
    def from_url(cls, url: str, n: int) -> "UdpArm":
        host, port, bind = parse_udp_url(url)
        return cls(host, port, n, bind=bind)

    @property
    def local_url(self) -> str:
        """The address the runner's socket is bound to (``udp://ADDR:PORT``)."""
        return _url(self._sock.getsockname()) if self._sock is not None else "not open"

    def fileno(self) -> int:
        return self._sock.fileno()

    def open(self) -> None:
        family, self._arm = _address(self.host, self.port, "--arm")
        if self.bind is None:
            local = ("::", 0) if family == socket.AF_INET6 else ("0.0.0.0", 0)
        else:
            bind_family, local = _address(self.bind, 0, "--arm bind")
            if bind_family != family:
                raise HardwareError(f"--arm: bind={self.bind!r} is not of the arm's address "
                                    f"family ({self.url})")
        self._sock = _bound_socket(family, local, "--arm")
        self.hello()

    _frame = staticmethod(command_datagram)

    def _send(self, data: bytes) -> None:
        try:
            self._sock.sendto(data, self._arm)
            self.counters.sent += 1
        except OSError:   # the arm's host unreachable: it shows as silence
            pass

    def read(self) -> Sample | None:
        for data, sender in _datagrams(self._sock):
            parsed = parse_sample(data, self.n)
            if isinstance(parsed, str):
                self.counters.drop(parsed)
                continue
            if sender[:2] != self._arm[:2]:
                self.counters.drop("sender")
                continue
            sample = self.accept(*parsed)
            if sample is not None:
                return sample
        return None

    def close(self) -> None:
        if self._sock is None:
            return
        try:
            self._goodbye()
        finally:
            self._sock.close()
            self._sock = None


class UdpEndpoint:
    """The arm's end of the UDP link: bound to ``host:port`` (``port`` 0: a free one),
    it decodes commands (:meth:`receive`) and sends samples to the session's client."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, *, n: int) -> None:
        family, address = _address(host, port, "--host")
        self._sock = _bound_socket(family, address, "--port")
        self.n = int(n)
        self.url = _url(self._sock.getsockname())

    def fileno(self) -> int:
        return self._sock.fileno()

    def receive(self, counters: LinkCounters):
        """The decoded frames waiting: ``(kind, sequence, current, sender)``; malformed
        ones are counted in ``counters`` and left out."""
        frames = []
        for data, sender in _datagrams(self._sock):
            parsed = parse_command(data)
            if isinstance(parsed, str):
                counters.drop(parsed)
                continue
            frames.append((*parsed, sender))
        return frames

    def send_sample(self, client, sequence: int, t: float, motor_angle: float, mass_angles):
        """Send a sample to ``client``; returns ``(θm, Θ)`` as sent."""
        try:
            self._sock.sendto(sample_datagram(sequence, t, motor_angle, mass_angles), client)
        except OSError:
            pass
        return float(motor_angle), tuple(float(v) for v in mass_angles)

    @staticmethod
    def name(client) -> str:
        return _url(client)

    def close(self) -> None:
        self._sock.close()
