"""The pieces of flexarm.hardware in one process: the virtual arm is the simulator's plant
(bit for bit), the datagrams and frames are the documented ones, the adapters drop what
they must and keep what they must, the runner's board path keeps the one-sample delay.
"""

from __future__ import annotations

import binascii
import socket
import struct
import time
import zlib

import numpy as np
import pytest

import flexarm
from flexarm.errors import FlexarmValueError, SimulationError
from flexarm.hardware import serial as serial_link
from flexarm.hardware import udp
from flexarm.hardware.fault_spec import parse_fault
from flexarm.hardware.protocol import LinkCounters, Sample
from flexarm.hardware.runner import COMPLETED, run
from flexarm.hardware.timing import normal, realtime
from flexarm.hardware.virtual_arm import VirtualArm
from flexarm.sim.faults import (CalibrationOffset, FrictionScale, NoiseBurst, PayloadChange,
                                SampleJitter, SensorDropout)
from flexarm.sim.sensors import Sensors

from hardware_processes import command_datagram, sample_datagram

FAULTS = [NoiseBurst("tip", 0.3, 0.05, 2e-3), PayloadChange(0.1, 1.0),
          SensorDropout("mass1", 0.5, 0.012), FrictionScale(1.5, 0.7)]
SENSORS = Sensors(mass_noise=1e-3, motor_noise=1e-4)


def _lockstep(arm, controller, *, seed, steps, faults=FAULTS, sensors=SENSORS):
    """The virtual arm driven sample by sample: the controller's current from one sample
    earlier (0 A at the first), as the simulator's loop applies it."""
    virtual = VirtualArm(arm, period=controller.period, sensors=sensors, faults=faults,
                         seed=seed, steps=steps)
    controller.reset()
    held, commands, measured, true, applied = 0.0, [], [], [], []
    for _ in range(steps + 1):
        reading = virtual.sample()
        current = controller.step(reading.t, reading.motor_angle, reading.mass_angles)
        applied.append(virtual.advance(held))
        held = current
        commands.append(current)
        measured.append(reading.mass_angles)
        true.append(reading.true_mass_angles)
    return np.array(commands), np.array(measured), np.array(true), np.array(applied)


def test_virtual_arm_is_the_simulators_plant():
    """Stepped in lockstep with a controller, the virtual arm gives flexarm.simulate's run
    bit for bit: noise (motor and masses), a noise burst, a dropout, a payload change and a
    friction change included."""
    arm = flexarm.load_arm("two-mass").with_tip_mass(0.133)
    controller = flexarm.build_controller(flexarm.load_arm("two-mass"), "adaptive")
    result = flexarm.simulate(arm, controller, seed=3, sensors=SENSORS, faults=FAULTS, duration=2.0)
    commands, measured, true, applied = _lockstep(arm, controller, seed=3, steps=len(result.t) - 1)
    np.testing.assert_array_equal(commands, result.current_command)
    np.testing.assert_array_equal(measured, result.measured_mass_angles)
    np.testing.assert_array_equal(true, result.mass_angles)
    np.testing.assert_array_equal(applied, result.current)
    assert np.isnan(measured[:, 0]).sum() == 4   # the dropout reached the controller


def test_lockstep_check_can_fail():
    """Another seed, or the current applied without the one-sample delay, is another run."""
    arm = flexarm.load_arm("two-mass")
    controller = flexarm.build_controller(arm, "nominal")
    result = flexarm.simulate(arm, controller, seed=3, sensors=SENSORS, duration=0.5)
    steps = len(result.t) - 1
    other, _, _, _ = _lockstep(arm, controller, seed=4, steps=steps, faults=())
    assert not np.array_equal(other, result.current_command)
    virtual = VirtualArm(arm, period=controller.period, sensors=SENSORS, seed=3, steps=steps)
    controller.reset()
    undelayed = []
    for _ in range(steps + 1):
        reading = virtual.sample()
        current = controller.step(reading.t, reading.motor_angle, reading.mass_angles)
        virtual.advance(current)
        undelayed.append(current)
    assert not np.array_equal(undelayed, result.current_command)


def test_virtual_arm_refuses_what_it_cannot_be():
    arm = flexarm.load_arm("two-mass")
    with pytest.raises(SimulationError, match="faults\\[0\\].*SampleJitter"):
        VirtualArm(arm, period=0.003, faults=[SampleJitter(0.1)], steps=10)
    with pytest.raises(SimulationError, match="steps"):
        VirtualArm(arm, period=0.003, steps=0)
    virtual = VirtualArm(arm, period=0.003, steps=1)
    with pytest.raises(SimulationError, match="sample\\(\\) first"):
        virtual.advance(0.0)
    virtual.sample()
    with pytest.raises(SimulationError, match="advance\\(\\) first"):
        virtual.sample()
    with pytest.raises(SimulationError, match="finite current"):
        virtual.advance(float("nan"))


def test_checksums_are_the_documented_ones():
    """CRC-32 (IEEE) and CRC-16/CCITT-FALSE: their standard check values on "123456789"."""
    assert zlib.crc32(b"123456789") == 0xCBF43926
    assert binascii.crc_hqx(b"123456789", 0xFFFF) == 0x29B1


def test_datagrams_are_the_documented_layout():
    """The datagrams built from docs/hardware.md's table alone (tests/hardware_processes)
    are flexarm's, byte for byte, and parse back."""
    masses = (0.125, -0.25)
    assert udp.sample_datagram(7, 0.021, 0.5, masses) == sample_datagram(7, 0.021, 0.5, masses)
    assert len(udp.sample_datagram(7, 0.021, 0.5, masses)) == udp.sample_size(2) == 44
    assert udp.command_datagram("command", 9, -1.5) == command_datagram(b"FXC1", 9, -1.5)
    assert udp.parse_sample(sample_datagram(7, 0.021, 0.5, masses), 2) == (7, 0.021, 0.5, masses)
    assert udp.parse_command(command_datagram(b"FXC1", 9, -1.5)) == ("command", 9, -1.5)
    assert udp.parse_command(command_datagram(b"FXH1")) == ("hello", 0, 0.0)
    good = sample_datagram(7, 0.021, 0.5, masses)
    assert udp.parse_sample(good, 3) == "size"
    assert udp.parse_sample(good[:-1], 2) == "size"
    assert udp.parse_sample(good[:-1] + bytes([good[-1] ^ 1]), 2) == "checksum"
    assert udp.parse_sample(sample_datagram(7, float("nan"), 0.5, masses), 2) == "value"
    assert udp.parse_command(command_datagram(b"FXZZ")) == "size"
    assert udp.parse_command(command_datagram(b"FXC1", 1, float("inf"))) == "value"
    nan_angle = udp.parse_sample(sample_datagram(7, 0.021, float("nan"), masses), 2)
    assert np.isnan(nan_angle[2])   # a sensor that delivered nothing: passed on


def test_serial_frames_are_the_documented_layout():
    frame = serial_link.sample_frame(5, 0.015, 0.5, (0.25, -0.125))
    body = b"S" + struct.pack("<II3f", 5, 15000, 0.5, 0.25, -0.125)
    assert frame == b"\xa5\x5a" + body + struct.pack("<H", binascii.crc_hqx(body, 0xFFFF))
    assert len(frame) == serial_link.sample_frame_size(2) == 25
    assert len(serial_link.command_frame("command", 3, 1.0)) == serial_link.COMMAND_FRAME_SIZE == 13


def test_frame_decoder_resynchronises():
    """Garbage before a frame, a frame split across reads, a corrupted frame and a frame of
    another kind: the good frames come out, the rest is counted."""
    counters = LinkCounters()
    decoder = serial_link.FrameDecoder({"sample": serial_link.sample_frame_size(2)}, counters, 2)
    first = serial_link.sample_frame(1, 0.003, 0.1, (0.2, 0.3))
    second = serial_link.sample_frame(2, 0.006, 0.4, (0.5, 0.6))
    corrupted = bytearray(serial_link.sample_frame(3, 0.009, 0.7, (0.8, 0.9)))
    corrupted[6] ^= 0xFF
    stream = b"\x00\xa5garbage" + first + bytes(corrupted) + serial_link.command_frame("hello") + second
    frames = decoder.feed(stream[:10]) + decoder.feed(stream[10:31]) + decoder.feed(stream[31:])
    assert [frame[1] for frame in frames] == [1, 2]
    assert frames[1][3] == np.float32(0.4) and frames[1][4] == (np.float32(0.5), np.float32(0.6))
    assert counters.dropped["checksum"] == 1
    assert counters.dropped["size"] >= 2   # the garbage, the hello (not a sample)


def test_udp_adapter_drops_strangers_and_repeats():
    """A sample from another socket is dropped as ``sender``; from the arm's, taken; a repeat
    of an older sequence dropped as ``sequence`` — the checks can fail either way."""
    arm = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    arm.bind(("127.0.0.1", 0))
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", 0))
    adapter = udp.UdpArm("127.0.0.1", arm.getsockname()[1], 2)
    try:
        adapter.open()
        local = adapter._sock.getsockname()
        assert arm.recvfrom(64)[0] == command_datagram(b"FXH1")
        stranger.sendto(sample_datagram(5, 0.0, 1.0, [1.0, 1.0]), local)
        arm.sendto(sample_datagram(3, 0.009, 0.1, [0.2, 0.3]), local)
        arm.sendto(sample_datagram(3, 0.009, 0.1, [0.2, 0.3]), local)
        arm.sendto(sample_datagram(2, 0.006, 0.1, [0.2, 0.3]), local)
        time.sleep(0.05)
        got = adapter.read()
        assert (got.sequence, got.motor_angle, got.mass_angles) == (3, 0.1, (0.2, 0.3))
        assert adapter.read() is None
        assert adapter.counters.dropped == {"size": 0, "checksum": 0, "sequence": 2, "sender": 1,
                                            "value": 0}
        adapter.write(0.5, 3)
        assert udp.parse_command(arm.recvfrom(64)[0]) == ("command", 3, 0.5)
    finally:
        adapter.close()
        closing = [udp.parse_command(arm.recvfrom(64)[0]) for _ in range(2)]
        arm.close()
        stranger.close()
    assert closing == [("command", 3, 0.0), ("bye", 0, 0.0)]


def test_urls_are_checked():
    assert udp.parse_udp_url("udp://127.0.0.1:5000") == ("127.0.0.1", 5000, None)
    assert udp.parse_udp_url("udp://10.0.0.2:5000?bind=10.0.0.1") == ("10.0.0.2", 5000, "10.0.0.1")
    assert serial_link.parse_serial_url("serial:///dev/ttyACM0?baud=1000000") == ("/dev/ttyACM0", 1000000)
    for bad, match in (("udp://127.0.0.1", "HOST:PORT"), ("udp://h:70000", "HOST:PORT"),
                       ("udp://h:1?x=1", "'x'"), ("serial://", "serial:///dev/ttyX"),
                       ("serial:///dev/x?baud=fast", "baud")):
        with pytest.raises(FlexarmValueError, match=match):
            (udp.parse_udp_url if bad.startswith("udp") else serial_link.parse_serial_url)(bad)
    with pytest.raises(FlexarmValueError, match="needs at least 83333 baud"):
        serial_link.SerialArm("/dev/null", 2, baud=9600, period=0.003)


@pytest.mark.parametrize("command", [["run", "two-mass", "--arm", "udp://127.0.0.1:9"],
                                     ["virtual-arm", "two-mass"]])
def test_outputs_are_checked_before_any_work(tmp_path, capsys, monkeypatch, command):
    """``--log`` and ``--json`` of both commands are checked as every command's
    (flexarm.cli.staging.check_outputs), before the arm file is read or an arm is run:
    one line naming the option, the value and what was expected, exit 2, nothing
    written."""
    from flexarm.cli import main

    def no_work(*args, **kwargs):
        raise AssertionError("the outputs were not checked first")

    monkeypatch.setattr("flexarm.model.presets.load_arm", no_work)
    (tmp_path / "folder").mkdir()
    cases = [(["--log", "run.txt"], "--log: 'run.txt' has no supported suffix; expected one of "
                                    ".csv, .parquet"),
             (["--log", "same.csv", "--json", "same.csv"],
              "--log: 'same.csv' is also the --json file; expected different paths"),
             (["--json", "folder"], "--json: cannot write 'folder': it is a folder; expected a "
                                    "file path in a writable folder")]
    monkeypatch.chdir(tmp_path)
    for options, message in cases:
        assert main([*command, *options]) == 2, options
        assert capsys.readouterr().err == f"flexarm: error: {message}\n"
    assert sorted(path.name for path in tmp_path.iterdir()) == ["folder"]


def test_silent_after_sets_the_runners_limit(capsys):
    """``--silent-after`` is the time without a sample that stops the run: 20 ms at 3 ms is
    20/3 - 0.5 periods of silence; less than 1.5 periods (one lost sample would stop the
    run) and no time at all are refused in one line naming the option."""
    from flexarm.cli import main
    from flexarm.hardware.cli import _runner_settings
    from flexarm.hardware.runner import RunnerSettings

    assert _runner_settings(None, 0.003) == RunnerSettings()
    settings = _runner_settings(0.020, 0.003)
    np.testing.assert_allclose((settings.silence_periods + settings.late_fraction) * 0.003, 0.020,
                               rtol=1e-12)
    with pytest.raises(FlexarmValueError, match=r"--silent-after: expected at least 4.5 ms"):
        _runner_settings(0.004, 0.003)
    assert main(["run", "two-mass", "--arm", "udp://127.0.0.1:9", "--silent-after", "3"]) == 2
    assert "--silent-after" in capsys.readouterr().err


def test_fault_specs():
    assert parse_fault("sensor-dropout:channel=tip,start=0.5s,duration=30ms") == \
        SensorDropout("tip", 0.5, 0.03)
    assert parse_fault("payload-change:tip_mass=200g,start=2s") == PayloadChange(0.2, 2.0)
    assert parse_fault("friction-scale:factor=2") == FrictionScale(2.0)
    assert parse_fault("calibration-offset:channel=mass1,offset=2mrad") == \
        CalibrationOffset("mass1", 0.002)
    for bad, match in (("jitter:fraction=0.1", "names no fault"),
                       ("sample-jitter:fraction=0.1", "names no fault"),
                       ("sensor-dropout:channel=tip", "lacks start, duration"),
                       ("sensor-dropout:channel=tip,start=1,duration=1s", "no unit"),
                       ("sensor-dropout:chanel=tip", "chanel")):
        with pytest.raises(FlexarmValueError, match=match):
            parse_fault(bad)


class SimulatedBoard:
    """A board the runner samples (``clock = "host"``, like a DAQ card) in front of a
    virtual arm: a write sets the amplifier now; a read integrates the plant over the
    interval just ended with the current that was acting, and measures."""

    clock = "host"

    def __init__(self, virtual: VirtualArm) -> None:
        self.virtual, self.n, self.url = virtual, virtual.n, "board://simulated"
        self.counters = LinkCounters()
        self.acting = self.written = 0.0
        self.writes: list[float] = []
        self._first = True

    def open(self) -> None:
        pass

    def read(self) -> Sample:
        if not self._first:
            self.virtual.advance(self.acting)
        self._first = False
        self.acting = self.written
        reading = self.virtual.sample()
        return Sample(reading.k, reading.t, reading.motor_angle, tuple(reading.mass_angles),
                      time.perf_counter())

    def write(self, current: float, sequence: int) -> None:
        self.written = current
        self.writes.append(current)

    def close(self) -> None:
        self.writes.append(0.0)


class StallingBoard(SimulatedBoard):
    """A simulated board whose read at ``stall_at`` takes ``stall`` seconds (a machine
    that stalls the runner for several periods)."""

    def __init__(self, virtual: VirtualArm, *, stall_at: int, stall: float) -> None:
        super().__init__(virtual)
        self.stall_at, self.stall, self.reads = stall_at, stall, 0

    def read(self) -> Sample:
        if self.reads == self.stall_at:
            time.sleep(self.stall)
        self.reads += 1
        return super().read()


@pytest.mark.xdist_group("realtime")   # raises the priority: one such test at a time
@pytest.mark.parametrize("stall", [0.0, 0.012])
def test_runner_on_a_board_keeps_the_one_sample_delay(stall):
    """The runner on a board it samples: it writes the current computed at k at the
    deadline of k + 1, so the run is flexarm.simulate's bit for bit, and its last write is
    0 A. A board is not sampled in the past: when the machine stalls the runner for 4
    periods the deadlines it passed are skipped and counted as missed, and the samples it
    steps are still the board's next ones (the run is unchanged, only later). Whether an
    unstalled run misses a deadline depends on the machine's load, so it is not asserted."""
    arm = flexarm.load_arm("two-mass")
    controller = flexarm.build_controller(arm, "nominal")
    result = flexarm.simulate(arm, controller, seed=2, sensors=SENSORS, duration=0.6)
    virtual = VirtualArm(arm, period=0.003, sensors=SENSORS, seed=2, steps=200)
    board = StallingBoard(virtual, stall_at=50, stall=stall)
    scheduling = realtime()
    try:
        outcome = run(controller, board, duration=0.6)
    finally:
        normal(scheduling)
    assert outcome.status == COMPLETED and outcome.samples == 201
    if stall:
        assert outcome.missed >= 3, outcome.missed    # 12 ms = 4 periods, ≥ 3 deadlines passed
    np.testing.assert_array_equal(outcome.columns["current_command_A"], result.current_command)
    np.testing.assert_array_equal(outcome.columns["mass2_angle_rad"],
                                  result.measured_mass_angles[:, 1])
    assert board.writes[-1] == 0.0 and board.writes[:-1] == list(result.current_command[:-1])
