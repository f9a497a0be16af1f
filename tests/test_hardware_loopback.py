"""The runner and the virtual arm as separate processes over loopback (issue 26).

Each test starts its processes, runs them for a second or two of real time and bounds
every wait. The arm's own log (``virtual-arm --log``: what it sent, the current it
applied, the plant's true angles) is the independent record the runner's log is checked
against.
"""

from __future__ import annotations

import json
import signal
import socket
import struct
import time

import numpy as np
import pandas as pd
import pytest

import flexarm
from flexarm.analysis.run_log import read_run_log
from flexarm.hardware.replay import replay

from hardware_processes import (BYE_MAGIC, COMMAND_MAGIC, FakeArm, LossyProxy, command_datagram,
                                runner, sample_datagram, udp_port, virtual_arm)

#: The processes of these tests keep real time (the runner and the virtual arm each pin a
#: core): one such test at a time, whatever the pytest workers (``--dist loadgroup``).
pytestmark = pytest.mark.xdist_group("realtime")

MOVE = 0.2   # rad: the two-mass arm's maneuver
SETTLED = 0.02 * MOVE   # flexarm's settle tolerance (analysis.metrics.SETTLE_TOLERANCE)


def _json(path):
    return json.loads(path.read_text())


def _arm_log(path) -> pd.DataFrame:
    return pd.read_csv(path)


def test_adaptive_run_through_the_virtual_arm(tmp_path):
    """Two-mass arm carrying 133 g, 1 mrad of mass-angle noise, the adaptive controller:
    the estimate within 10 % of 133 g, the arm settled at the end (true tip within 2 % of
    the move of the reference over the last 0.5 s), and the run replayable: step() over
    the log gives its commands bit for bit, ``flexarm estimate`` its estimate."""
    arm_child, url = virtual_arm("two-mass", "--payload", "133g", "--noise", "1mrad", "--seed",
                                 "0", "--log", str(tmp_path / "arm.csv"), "--sessions", "1")
    try:
        run = runner("two-mass", "--arm", url, "--controller", "adaptive", "--duration", "3s",
                     "--log", str(tmp_path / "run.csv"), "--json", str(tmp_path / "run.json"))
        status, err = run.finish()
        assert status == 0, (run.lines, err)
        assert arm_child.finish(timeout=30)[0] == 0
    finally:
        arm_child.stop()
    record = _json(tmp_path / "run.json")
    assert record["samples"] == 1001 and record["status"] == "completed"
    estimate = record["payload_estimate_kg"]
    assert abs(estimate / 0.133 - 1) < 0.10, estimate
    assert any(line.startswith("event  t = ") and "estimate-released" in line for line in run.lines)

    log = read_run_log(tmp_path / "run.csv", 2, period=0.003, missing=True)
    arm_log = _arm_log(tmp_path / "arm.csv")
    true_tip = arm_log["true_mass2_angle_rad"].to_numpy()[:len(log)]
    error = log.extra["tip_reference_rad"] - true_tip
    final = log.t >= log.t[-1] - 0.5
    assert np.isfinite(error).all()
    assert np.abs(error[final]).max() <= SETTLED, np.abs(error[final]).max()

    arm = flexarm.load_arm("two-mass")
    replayed = replay(flexarm.build_controller(arm, "adaptive"), log)
    np.testing.assert_array_equal(replayed, log.current_command)

    if record["missed_samples"] == 0:
        estimated = runner_estimate(tmp_path)
        assert estimated["status"] == "released"
        np.testing.assert_allclose(estimated["estimate_kg"], estimate, rtol=1e-9)
    else:   # a sample lost under load: the log holds its NaN, which the estimator refuses
        assert "expected a finite number" in estimate_error(tmp_path)


def runner_estimate(tmp_path) -> dict:
    from flexarm.cli import main

    assert main(["estimate", "two-mass", str(tmp_path / "run.csv"),
                 "--json", str(tmp_path / "estimate.json")]) == 0
    return _json(tmp_path / "estimate.json")


def estimate_error(tmp_path) -> str:
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "flexarm", "estimate", "two-mass",
                           str(tmp_path / "run.csv")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    return done.stderr


def test_replay_detects_a_changed_sample(tmp_path):
    """The replay check can fail: one motor angle of a simulated run's log moved by 1 µrad
    changes the replayed commands from that sample on."""
    from flexarm.analysis.run_log import write_run_log

    arm = flexarm.load_arm("two-mass")
    result = flexarm.simulate(arm, flexarm.build_controller(arm, "nominal"), duration=0.6)
    write_run_log(result, tmp_path / "sim.csv")
    log = read_run_log(tmp_path / "sim.csv", 2, period=0.003)
    np.testing.assert_array_equal(replay(flexarm.build_controller(arm, "nominal"), log),
                                  log.current_command)
    frame = pd.read_csv(tmp_path / "sim.csv")
    frame.loc[100, "motor_angle_rad"] += 1e-6
    frame.to_csv(tmp_path / "changed.csv", index=False)
    changed = replay(flexarm.build_controller(arm, "nominal"),
                     read_run_log(tmp_path / "changed.csv", 2, period=0.003))
    assert np.array_equal(changed[:100], log.current_command[:100])
    assert not np.array_equal(changed[100:], log.current_command[100:])


def test_killed_arm_stops_the_run_with_exit_3(tmp_path):
    """The virtual arm killed mid-run: the runner commands 0 A and exits with status 3
    within 2 s, one line on stderr naming the arm and the last sample, and a complete log
    (every sample stepped, the one after the last received as missed). A loaded machine
    may miss a sample before the kill too: the log's missed rows are the record's count."""
    arm_child, url = virtual_arm("two-mass", "--sessions", "1")
    run = runner("two-mass", "--arm", url, "--controller", "nominal", "--duration", "20s",
                 "--log", str(tmp_path / "run.csv"), "--json", str(tmp_path / "run.json"),
                 silent_after=None)
    try:
        run.wait_for("connected to ")
        time.sleep(0.5)
        arm_child.proc.kill()
        killed = time.monotonic()
        status, err = run.finish(timeout=30)
        elapsed = time.monotonic() - killed
    finally:
        arm_child.stop()
        run.stop()
    assert status == 3, (run.lines, err)
    assert elapsed < 2.0, elapsed
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert url in lines[0] and "silent" in lines[0] and "last sample was sequence" in lines[0]
    record = _json(tmp_path / "run.json")
    log = read_run_log(tmp_path / "run.csv", 2, period=0.003, missing=True)
    assert len(log) == record["samples"] > 100
    last = record["last_sample"]["sequence"]
    assert f"sequence {last} " in lines[0]
    trailing = len(log) - (last + 1)
    assert np.isnan(log.motor_angle[last + 1:]).all() and trailing <= 2
    assert np.isfinite(log.motor_angle[last])
    assert np.isnan(log.motor_angle).sum() == record["missed_samples"]


def test_lost_and_reordered_datagrams_are_counted_and_held(tmp_path):
    """A proxy drops samples 100, 200, 300 and delivers 150 and 250 after the next one:
    each is stepped as missed (NaN in the log, held by the controller's guard as a bad
    sample), a reordered one that arrives late is dropped as out of sequence, and the run
    goes on (held like a bad sample, replayable). The arm counts as silent only after
    100 ms (``--silent-after``): a lost sample leaves a gap of two periods, which the
    default 2.5 periods would turn into a stop whenever loopback is 1.5 ms late under load."""
    drop, swap = {100, 200, 300}, {150, 250}
    arm_child, url = virtual_arm("two-mass", "--sessions", "1", "--log", str(tmp_path / "arm.csv"))
    proxy = LossyProxy(udp_port(url), drop=drop, swap=swap)
    try:
        run = runner("two-mass", "--arm", f"udp://127.0.0.1:{proxy.port}", "--controller",
                     "nominal", "--duration", "1.5s", "--log", str(tmp_path / "run.csv"),
                     "--json", str(tmp_path / "run.json"), "--silent-after", "100ms")
        status, err = run.finish()
        assert arm_child.finish(timeout=30)[0] == 0   # its session ended: its log written
    finally:
        proxy.close()
        arm_child.stop()
    assert status == 0, (run.lines, err)
    assert sorted(proxy.dropped) == sorted(drop) and sorted(proxy.swapped) == sorted(swap)
    record = _json(tmp_path / "run.json")
    log = read_run_log(tmp_path / "run.csv", 2, period=0.003, missing=True)
    missing = set(np.flatnonzero(np.isnan(log.motor_angle)).tolist())
    assert drop | swap <= missing
    assert record["missed_samples"] == len(missing)
    assert record["bad_samples"] == len(missing)
    assert record["link"]["dropped"]["sequence"] >= len(swap)
    assert np.isnan(log.mass_angles[sorted(drop | swap)]).all()
    arm_log = _arm_log(tmp_path / "arm.csv")
    kept = sorted(set(range(len(log))) - missing)
    np.testing.assert_array_equal(log.motor_angle[kept], arm_log["motor_angle_rad"].to_numpy()[kept])
    arm = flexarm.load_arm("two-mass")
    np.testing.assert_array_equal(replay(flexarm.build_controller(arm, "nominal"), log),
                                  log.current_command)
    tip = arm_log["true_mass2_angle_rad"].to_numpy()[:len(log)]
    assert abs(tip[-1] - MOVE) < SETTLED


def test_sigint_commands_zero_and_exits_130(tmp_path):
    """Ctrl-C (SIGINT to the runner): its last command is 0 A, then bye; exit 130; the log
    is flushed (every sample stepped is in it)."""
    arm = FakeArm()
    run = runner("two-mass", "--arm", f"udp://127.0.0.1:{arm.port}", "--controller",
                 "nominal", "--duration", "20s", "--log", str(tmp_path / "run.csv"),
                 "--json", str(tmp_path / "run.json"))
    try:
        run.wait_for("connected to ")
        time.sleep(0.6)
        run.proc.send_signal(signal.SIGINT)
        status, err = run.finish(timeout=30)
    finally:
        run.stop()
        arm.close()
    assert status == 130, (run.lines, err)
    assert "interrupted" in err and len(err.strip().splitlines()) == 1
    commands = [(magic, current) for magic, _, current in arm.received if magic == COMMAND_MAGIC]
    assert any(current != 0.0 for _, current in commands)   # the motion had begun
    assert commands[-1][1] == 0.0
    assert arm.received[-1][0] == BYE_MAGIC
    record = _json(tmp_path / "run.json")
    log = read_run_log(tmp_path / "run.csv", 2, period=0.003, missing=True)
    assert len(log) == record["samples"] > 100 and record["status"] == "interrupted"


def test_serial_adapter_over_a_pty_pair(tmp_path):
    """The virtual arm speaking the serial frames on a pseudo-terminal, the runner on
    ``serial:///dev/pts/N`` through pyserial: the nominal move of 200 mrad is made (the true
    tip within 2 % of it at the end) and the runner read what the arm sent, in single
    precision."""
    arm_child, url = virtual_arm("two-mass", "--pty", "--sessions", "1", "--log",
                                 str(tmp_path / "arm.csv"))
    assert url.startswith("serial:///dev/")
    try:
        run = runner("two-mass", "--arm", url, "--controller", "nominal", "--duration", "1.5s",
                     "--log", str(tmp_path / "run.csv"), "--json", str(tmp_path / "run.json"))
        status, err = run.finish()
        assert arm_child.finish(timeout=30)[0] == 0
    finally:
        arm_child.stop()
    assert status == 0, (run.lines, err)
    log = read_run_log(tmp_path / "run.csv", 2, period=0.003, missing=True)
    arm_log = _arm_log(tmp_path / "arm.csv")
    record = _json(tmp_path / "run.json")
    assert record["samples"] == 501 and record["link"]["dropped_total"] == 0
    received = np.isfinite(log.motor_angle)
    sent = arm_log["mass2_angle_rad"].to_numpy()[:len(log)]
    np.testing.assert_array_equal(log.mass_angles[received, 1], sent[received])
    assert np.array_equal(sent, sent.astype(np.float32).astype(float))
    assert abs(arm_log["true_mass2_angle_rad"].to_numpy()[len(log) - 1] - MOVE) < SETTLED


def test_garbage_changes_nothing_and_is_counted(tmp_path):
    """Random bytes, frames with a wrong checksum and valid frames from another sender, sent
    to both ends during a run: each is counted by its reason, none is applied as a current
    or read as a sample (the runner read exactly what the arm sent; the arm applied exactly
    the runner's commands)."""
    arm_child, url = virtual_arm("two-mass", "--sessions", "1", "--log", str(tmp_path / "arm.csv"),
                                 "--json", str(tmp_path / "arm.json"))
    run = runner("two-mass", "--arm", url, "--controller", "nominal", "--duration", "1.5s",
                 "--log", str(tmp_path / "run.csv"), "--json", str(tmp_path / "run.json"))
    rng = np.random.default_rng(0)
    count = 20
    try:
        line = run.wait_for("connected to ")
        runner_port = udp_port(line.split()[-1])
        arm_port = udp_port(url)
        stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        stranger.bind(("127.0.0.1", 0))
        time.sleep(0.2)
        for i in range(count):
            for port, size in ((arm_port, 20), (runner_port, 44)):
                length = int(rng.integers(1, 80))
                length += length == size
                stranger.sendto(rng.bytes(length), ("127.0.0.1", port))
            bad = bytearray(command_datagram(COMMAND_MAGIC, 10 + i, 2.5))
            bad[-1] ^= 0xFF
            stranger.sendto(bytes(bad), ("127.0.0.1", arm_port))
            bad = bytearray(sample_datagram(10**6 + i, 0.0, 1.0, [1.0, 1.0]))
            bad[-1] ^= 0xFF
            stranger.sendto(bytes(bad), ("127.0.0.1", runner_port))
            stranger.sendto(command_datagram(COMMAND_MAGIC, 10 + i, 2.5), ("127.0.0.1", arm_port))
            stranger.sendto(sample_datagram(10**6 + i, 0.0, 1.0, [1.0, 1.0]),
                            ("127.0.0.1", runner_port))
            time.sleep(0.01)
        stranger.close()
        status, err = run.finish()
        assert arm_child.finish(timeout=30)[0] == 0
    finally:
        run.stop()
        arm_child.stop()
    assert status == 0, (run.lines, err)
    record = _json(tmp_path / "run.json")
    session = _json(tmp_path / "arm.json")["sessions"][0]
    for dropped in (record["link"]["dropped"], session["link"]["dropped"]):
        assert {k: dropped[k] for k in ("size", "checksum", "sender", "value")} == {
            "size": count, "checksum": count, "sender": count, "value": 0}
    # out of sequence, by timing alone: a sample the arm sent late, stepped as missed, whose
    # command then names a sample the arm had not sent yet
    assert session["link"]["dropped"]["sequence"] <= record["missed_samples"]
    assert record["link"]["dropped"]["sequence"] == 0
    log = read_run_log(tmp_path / "run.csv", 2, period=0.003, missing=True)
    arm_log = _arm_log(tmp_path / "arm.csv")
    received = np.isfinite(log.motor_angle)
    for column in ("motor_angle_rad", "mass1_angle_rad", "mass2_angle_rad"):
        sent = arm_log[column].to_numpy()[:len(log)]
        logged = log.motor_angle if column == "motor_angle_rad" else \
            log.mass_angles[:, int(column[4]) - 1]
        np.testing.assert_array_equal(logged[received], sent[received])
    source = arm_log["command_sequence"].to_numpy().astype(int)
    applied = arm_log["applied_current_A"].to_numpy()
    taken = source >= 0
    taken[-1] = False   # the closing 0 A may be latched at the last tick, after the last sample
    np.testing.assert_array_equal(applied[taken], log.current_command[source[taken]])
    assert not np.any(applied == 2.5)


def test_current_beyond_the_limit_is_clamped_at_the_arm(tmp_path):
    """A client (written from docs/hardware.md) commanding ±10 A: the arm applies its
    3 A limit and counts every clamped command."""
    arm_child, url = virtual_arm("two-mass", "--sessions", "1", "--log", str(tmp_path / "arm.csv"),
                                 "--json", str(tmp_path / "arm.json"))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    address = ("127.0.0.1", udp_port(url))
    sent = 0
    try:
        sock.sendto(command_datagram(b"FXH1"), address)
        for _ in range(60):
            data, _ = sock.recvfrom(4096)
            sequence = struct.unpack_from("<I", data, 4)[0]
            sock.sendto(command_datagram(COMMAND_MAGIC, sequence, 10.0 if sequence % 2 else -10.0),
                        address)
            sent += 1
        sock.sendto(command_datagram(BYE_MAGIC), address)
        assert arm_child.finish(timeout=30)[0] == 0
    finally:
        sock.close()
        arm_child.stop()
    session = _json(tmp_path / "arm.json")["sessions"][0]
    assert session["clamped"] == session["commands_applied"] >= sent - 2
    applied = _arm_log(tmp_path / "arm.csv")["applied_current_A"].to_numpy()
    assert set(np.unique(np.abs(applied[applied != 0.0]))) == {3.0}


def test_the_excitation_runs_through_the_virtual_arm(tmp_path):
    """``flexarm run --controller excite`` (issue 25: the experiment runs on a real arm like
    any controller): the log's commands are the excitation controller's, stepped offline
    over the log, bit for bit; the motor moves and the command stays under the 90 % margin
    of the 3 A limit."""
    arm_child, url = virtual_arm("two-mass", "--noise", "1mrad", "--seed", "0", "--sessions", "1")
    try:
        run = runner("two-mass", "--arm", url, "--controller", "excite", "--duration", "3s",
                     "--log", str(tmp_path / "id.csv"))
        status, err = run.finish()
        assert status == 0, (run.lines, err)
        assert arm_child.finish(timeout=30)[0] == 0
    finally:
        arm_child.stop()
    log = read_run_log(tmp_path / "id.csv", 2, period=0.003, missing=True)
    assert len(log) == 1001
    replayed = replay(flexarm.build_controller(flexarm.load_arm("two-mass"), "excite"), log)
    np.testing.assert_array_equal(replayed, log.current_command)
    assert np.nanmax(np.abs(log.current_command)) < 0.9 * 3.0
    assert np.nanmax(np.abs(log.motor_angle - log.motor_angle[0])) > 0.02   # rad: it moved
