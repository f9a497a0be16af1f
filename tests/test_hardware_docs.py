"""docs/hardware.md as written: its Python client runs against the virtual arm, and its
frame tables give the sizes the code uses."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from flexarm.hardware import serial as serial_link
from flexarm.hardware import udp

from hardware_processes import ENV, udp_port, virtual_arm

DOC = (Path(__file__).resolve().parents[1] / "docs" / "hardware.md").read_text()


def _client() -> str:
    blocks = re.findall(r"```python\n(.*?)```", DOC, flags=re.S)
    clients = [block for block in blocks if block.startswith("import socket, struct, sys, zlib")]
    assert len(clients) == 1
    return clients[0]


@pytest.mark.xdist_group("realtime")   # real-time processes: one such test at a time
def test_the_documented_client_drives_the_virtual_arm(tmp_path):
    """The page's client, without flexarm, holds the motor near 50 mrad (a PD loop: the
    Coulomb friction leaves an offset of a few mrad) and leaves the amplifier at 0 A."""
    code = _client()
    assert len(code.strip().splitlines()) <= 32      # "a client in ~30 lines"
    (tmp_path / "client.py").write_text(code)
    arm, url = virtual_arm("two-mass", "--sessions", "1", "--json", str(tmp_path / "arm.json"))
    try:
        done = subprocess.run([sys.executable, str(tmp_path / "client.py"), str(udp_port(url))],
                              capture_output=True, text=True, timeout=60, env=ENV)
        assert arm.finish(timeout=30)[0] == 0
    finally:
        arm.stop()
    assert done.returncode == 0, done.stderr
    motor = float(re.match(r"motor at (-?[0-9.]+) mrad", done.stdout).group(1))
    assert 40.0 <= motor <= 60.0, done.stdout
    session = json.loads((tmp_path / "arm.json").read_text())["sessions"][0]
    assert session["ended"] == "bye" and session["last_command_A"] == 0.0
    assert session["commands_applied"] >= 290 and session["link"]["dropped_total"] == 0


def test_the_documented_sizes():
    """The tables' sizes are the code's: 28 + 8n and 20 bytes (UDP), 17 + 4n and 13
    (serial)."""
    for n in (1, 2, 10):
        assert 28 + 8 * n == udp.sample_size(n)
        assert 17 + 4 * n == serial_link.sample_frame_size(n)
    assert "| 28 + 8n |" in DOC and "| 17 + 4n |" in DOC
    assert DOC.count(f"| {udp.COMMAND_SIZE} |") == 3
    assert DOC.count(f"| {serial_link.COMMAND_FRAME_SIZE} |") == 3
