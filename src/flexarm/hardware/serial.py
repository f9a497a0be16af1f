"""The serial link to a microcontroller that reads the encoders and drives the amplifier:
its frames, the runner's adapter (:class:`SerialArm`, on pyserial) and the arm's end on
a pseudo-terminal (:class:`PtyEndpoint`, used by the virtual arm).

Frames (little-endian, no padding; docs/hardware.md has the microcontroller's side in C):

=========  ==============================================================  ==============
frame      layout                                                          size
=========  ==============================================================  ==============
sample     ``A5 5A`` · ``'S'`` · u32 sequence · u32 time [µs] · f32 θm ·     ``17 + 4 n``
           f32 θ1 … θn [rad] · u16 CRC
command    ``A5 5A`` · ``'C'`` · u32 sequence · f32 current [A] · u16 CRC     13 bytes
hello      ``A5 5A`` · ``'H'`` · u32 0 · f32 0 · u16 CRC                       13 bytes
bye        ``A5 5A`` · ``'B'`` · u32 0 · f32 0 · u16 CRC                       13 bytes
=========  ==============================================================  ==============

The CRC is CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF, as
``binascii.crc_hqx(data, 0xFFFF)``) of the bytes from the kind to the last payload byte.
Single-precision floats keep the frames short: a two-mass sample is 25 bytes, 8.3 kB/s
at 3 ms, which 115 200 baud carries (the adapter refuses a baud rate too slow for its
frames); a float32 resolves 0.1 µrad at 1 rad, far below any encoder. A receiver that
loses the frame boundary (noise, a byte dropped) scans for the next ``A5 5A`` whose frame
checks.
"""

from __future__ import annotations

import binascii
import os
import struct
import tty
from urllib.parse import parse_qs, urlsplit

import numpy as np

from .protocol import (BYE, COMMAND, HELLO, HardwareError, LinkCounters, Sample, StreamingArm,
                       finite_values)

__all__ = ["SerialArm", "PtyEndpoint", "FrameDecoder", "sample_frame", "command_frame",
           "sample_frame_size", "COMMAND_FRAME_SIZE", "parse_serial_url", "DEFAULT_BAUD"]

SYNC = b"\xa5\x5a"
_KIND = {"sample": b"S", COMMAND: b"C", HELLO: b"H", BYE: b"B"}
_NAMES = {code: name for name, code in _KIND.items()}
_COMMAND = struct.Struct("<If")
_CRC = struct.Struct("<H")
COMMAND_FRAME_SIZE = len(SYNC) + 1 + _COMMAND.size + _CRC.size
DEFAULT_BAUD = 115_200
BITS_PER_BYTE = 10  # 8N1: a start bit, 8 data bits, a stop bit


def _sample_struct(n: int) -> struct.Struct:
    return struct.Struct(f"<II{n + 1}f")


def sample_frame_size(n: int) -> int:
    """Bytes of a sample frame with ``n`` mass angles."""
    return len(SYNC) + 1 + _sample_struct(n).size + _CRC.size


def _crc(data: bytes) -> int:
    return binascii.crc_hqx(data, 0xFFFF)


def _frame(kind: str, payload: bytes) -> bytes:
    body = _KIND[kind] + payload
    return SYNC + body + _CRC.pack(_crc(body))


def sample_frame(sequence: int, t: float, motor_angle: float, mass_angles) -> bytes:
    """The sample frame (time in whole microseconds, wrapping at 2^32)."""
    masses = [float(v) for v in mass_angles]
    microseconds = int(round(t * 1e6)) & 0xFFFFFFFF
    return _frame("sample", _sample_struct(len(masses)).pack(
        sequence & 0xFFFFFFFF, microseconds, float(motor_angle), *masses))


def command_frame(kind: str, sequence: int = 0, current: float = 0.0) -> bytes:
    """A ``"command"``, ``"hello"`` or ``"bye"`` frame."""
    return _frame(kind, _COMMAND.pack(sequence & 0xFFFFFFFF, float(current)))


class FrameDecoder:
    """Frames out of a byte stream: :meth:`feed` bytes, get the decoded frames.

    ``sizes`` maps each kind expected (``"sample"``, ``"command"``, ``"hello"``,
    ``"bye"``) to its frame size; bytes outside a frame, a frame of another kind and a
    frame whose CRC fails are dropped (counted in ``counters`` as ``"size"`` or
    ``"checksum"``; ``counters`` may be replaced between feeds) and the scan resumes one
    byte after the sync that failed."""

    def __init__(self, sizes: dict[str, int], counters: LinkCounters, n: int = 0) -> None:
        self._sizes = {_KIND[kind]: size for kind, size in sizes.items()}
        self.counters = counters
        self._buffer = bytearray()
        self._sample = _sample_struct(n)

    def feed(self, data: bytes) -> list[tuple]:
        """Decoded frames: ``("sample", sequence, time [s], θm, (θ1 … θn))`` or
        ``(kind, sequence, current)``."""
        buffer = self._buffer
        buffer += data
        frames = []
        while True:
            start = buffer.find(SYNC)
            if start < 0:
                keep = 1 if buffer[-1:] == SYNC[:1] else 0
                if len(buffer) > keep:
                    self.counters.drop("size")
                    del buffer[:len(buffer) - keep]
                return frames
            if start > 0:
                self.counters.drop("size")
                del buffer[:start]
            if len(buffer) < 3:
                return frames
            code = bytes(buffer[2:3])
            size = self._sizes.get(code)
            if size is None:
                self.counters.drop("size")
                del buffer[0]
                continue
            if len(buffer) < size:
                return frames
            frame = bytes(buffer[:size])
            if _CRC.unpack_from(frame, size - _CRC.size)[0] != _crc(frame[2:size - _CRC.size]):
                self.counters.drop("checksum")
                del buffer[0]
                continue
            del buffer[:size]
            decoded = self._decode(_NAMES[code], frame[3:size - _CRC.size])
            if isinstance(decoded, str):
                self.counters.drop(decoded)
            else:
                frames.append(decoded)

    def _decode(self, kind: str, payload: bytes):
        if kind == "sample":
            sequence, microseconds, motor, *masses = self._sample.unpack(payload)
            return "sample", sequence, microseconds * 1e-6, motor, tuple(masses)
        sequence, current = _COMMAND.unpack(payload)
        if not finite_values(current):
            return "value"
        return kind, sequence, current


def parse_serial_url(url: str) -> tuple[str, int]:
    """``(device, baud)`` of ``serial:///dev/ttyX[?baud=N]`` (``serial://COM3`` too)."""
    parts = urlsplit(url)
    device = parts.netloc + parts.path
    if parts.scheme != "serial" or not device:
        raise HardwareError(f"--arm: expected serial:///dev/ttyX[?baud=N], got {url!r}")
    query = parse_qs(parts.query, keep_blank_values=True)
    unknown = sorted(set(query) - {"baud"})
    if unknown:
        raise HardwareError(f"--arm: {url!r} has the option {unknown[0]!r}; expected only baud=N")
    baud = DEFAULT_BAUD
    if "baud" in query:
        text = query["baud"][-1]
        if not text.isdigit() or int(text) <= 0:
            raise HardwareError(f"--arm: baud={text!r} in {url!r}; expected a whole number of "
                                "bits per second, e.g. baud=115200")
        baud = int(text)
    return device, baud


class SerialArm(StreamingArm):
    """The runner's adapter to a microcontroller speaking the frames above.

    Parameters
    ----------
    device
        The serial device (``/dev/ttyACM0``, ``COM3``, a pseudo-terminal).
    n
        Mass angles per sample.
    baud
        Bits per second (8N1); must carry a sample frame every ``period``.
    period
        The controller's period [s].
    """

    def __init__(self, device: str, n: int, *, baud: int = DEFAULT_BAUD, period: float) -> None:
        self.device, self.n, self.baud = device, int(n), int(baud)
        self.url = f"serial://{device}" + ("" if baud == DEFAULT_BAUD else f"?baud={baud}")
        size = sample_frame_size(self.n)
        needed = size * BITS_PER_BYTE / period
        if needed > self.baud:
            raise HardwareError(f"--arm: {self.url}: a sample frame of {size} bytes every "
                                f"{period * 1e3:g} ms needs at least {needed:.0f} baud; got "
                                f"baud={self.baud} (expected ?baud= at least {needed:.0f})")
        self.counters = LinkCounters()
        self._decoder = FrameDecoder({"sample": size}, self.counters, self.n)
        self._port = None
        self._pending: list = []

    @classmethod
    def from_url(cls, url: str, n: int, *, period: float) -> "SerialArm":
        device, baud = parse_serial_url(url)
        return cls(device, n, baud=baud, period=period)

    local_url = "the serial port"

    def fileno(self) -> int:
        return self._port.fileno()

    def open(self) -> None:
        import serial as pyserial

        try:
            self._port = pyserial.Serial(self.device, baudrate=self.baud, timeout=0,
                                         write_timeout=1.0, exclusive=True)
        except (pyserial.SerialException, OSError, ValueError) as exc:
            raise HardwareError(f"--arm: cannot open {self.url} ({exc})") from None
        self._port.reset_input_buffer()
        self.hello()

    _frame = staticmethod(command_frame)

    def _send(self, frame: bytes) -> None:
        import serial as pyserial

        try:
            self._port.write(frame)
            self.counters.sent += 1
        except (pyserial.SerialException, OSError):   # the device went away: silence
            pass

    def read(self) -> Sample | None:
        import serial as pyserial

        if not self._pending:
            try:
                data = self._port.read(4096)
            except (pyserial.SerialException, OSError):
                data = b""
            if data:
                self._pending = self._decoder.feed(data)
        while self._pending:
            sample = self.accept(*self._pending.pop(0)[1:])
            if sample is not None:
                return sample
        return None

    def close(self) -> None:
        if self._port is None:
            return
        try:
            self._goodbye()
            self._port.flush()
        except Exception:  # noqa: BLE001 - closing must not fail
            pass
        finally:
            self._port.close()
            self._port = None


class PtyEndpoint:
    """The arm's end of a serial link on a new pseudo-terminal pair: the runner opens
    :attr:`device` (``/dev/pts/N``) as its serial port."""

    def __init__(self, *, n: int) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)          # no echo, no line editing: bytes pass unchanged
        os.set_blocking(self._master, False)
        self.device = os.ttyname(self._slave)
        self.url = f"serial://{self.device}"
        self.n = int(n)
        sizes = dict.fromkeys((COMMAND, HELLO, BYE), COMMAND_FRAME_SIZE)
        self._decoder = FrameDecoder(sizes, LinkCounters())

    def fileno(self) -> int:
        return self._master

    def receive(self, counters: LinkCounters):
        """The decoded frames waiting: ``(kind, sequence, current, None)``."""
        decoder = self._decoder
        decoder.counters = counters
        frames = []
        while True:
            try:
                data = os.read(self._master, 4096)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:   # no slave open: nothing to read
                break
            if not data:
                break
            frames.extend((*frame, None) for frame in decoder.feed(data))
        return frames

    def send_sample(self, client, sequence: int, t: float, motor_angle: float, mass_angles):
        """Send a sample; returns ``(θm, Θ)`` as sent (rounded to single precision)."""
        try:
            os.write(self._master, sample_frame(sequence, t, motor_angle, mass_angles))
        except (BlockingIOError, OSError):   # nobody reads: the sample is lost
            pass
        return (float(np.float32(motor_angle)),
                tuple(float(np.float32(v)) for v in mass_angles))

    @staticmethod
    def name(client) -> str:
        return "the serial port"

    def close(self) -> None:
        os.close(self._master)
        os.close(self._slave)
