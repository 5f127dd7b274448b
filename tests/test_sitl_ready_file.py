"""``amphib-sitl --ready-file``: a program that starts the SITL learns it is up, and where its
sockets are, from a JSON file rather than its log (``firmware_sim.sitl.ready_file``)."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from firmware_sim.sitl import ready_file
from firmware_sim.testing import free_tcp_port, free_udp_port
from protocols.base import mavlink


def test_the_ready_file_names_the_live_sockets_and_goes_when_the_sitl_stops(
        tmp_path: Path) -> None:
    ground = free_udp_port()
    plane = f"tcp/127.0.0.1:{free_tcp_port()}"
    path = tmp_path / "ready.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "firmware_sim", "--sysid", "3", "--speedup", "2",
         "--out", f"wired=127.0.0.1:{ground}", "--out", f"2g4=127.0.0.1:{free_udp_port()}",
         "--out", f"40m=127.0.0.1:{free_udp_port()}", "--zenoh-listen", plane,
         "--ready-file", str(path)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ})
    try:
        deadline = time.monotonic() + 60.0  # a bound on a hung start, not a speed check
        while not path.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        data = json.loads(path.read_text())
        assert data["format"] == "amphib-sitl-ready" and data["version"] == 1
        r = ready_file.read(path)
        assert r is not None and r.pid == proc.pid and r.sysid == 3 and r.speedup == 2.0
        assert r.zenoh == (plane,) and set(r.vehicle) == {"2g4", "40m", "wired"}
        assert r.ground["wired"] == ("127.0.0.1", ground)
        # The vehicle's wired socket is the one the file names: a heartbeat to it is answered
        # (on the ground port the file names too).
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", ground))
            s.settimeout(10.0)
            mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
            host, port = r.vehicle["wired"]
            s.sendto(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav), (host, port))
            data, sender = s.recvfrom(4096)
            assert sender[1] == port and data[:1] == b"\xfd"  # MAVLink 2, from that socket
    finally:
        proc.terminate()
        proc.wait(30)
    assert proc.returncode == 0 and not path.exists()


def test_a_file_that_is_not_a_ready_file_is_said_to_be_so(tmp_path: Path) -> None:
    path = tmp_path / "ready.json"
    path.write_text('{"format": "something-else"}')
    with pytest.raises(ValueError, match=r"^not an amphib-sitl-ready file$"):
        ready_file.read(path)
    assert ready_file.read(tmp_path / "absent.json") is None
