"""Real clients fly the SITL as a subprocess over UDP on loopback: a plain pymavlink script,
MAVProxy (headless, driven through its command prompt) and MAVSDK-Python 4.x.

The paper's 400 mAh pack gives about half a minute of flight (docs/vehicle.md), so these runs
fit the vehicle with a 3000 mAh pack (``--param lipo_capacity_mah=3000``), as one would set
SIM_BATT_CAP_AH in ArduPilot's SITL. Clients send heartbeats in wall time, so the SITL runs at
a modest speedup: the GCS failsafe counts simulated seconds.
"""

from __future__ import annotations

import math
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from firmware_sim.testing import SitlProcess, free_udp_port

ROOT = Path(__file__).parents[1]
BIG_PACK = ("--param", "lipo_capacity_mah=3000")


@pytest.mark.timeout(300)
def test_pymavlink_script_flies_its_mission(tmp_path):
    with SitlProcess(tmp_path / "state", speedup=3.0, extra_args=BIG_PACK) as sitl:
        out = subprocess.run([sys.executable, str(ROOT / "examples" / "pymavlink_mission.py"),
                              f"udpin:127.0.0.1:{sitl.ground_port('wired')}"],
                             capture_output=True, text=True, timeout=280)
    assert out.returncode == 0, out.stdout + out.stderr
    for step in ("took off", "reached the point", "uploaded 10 items", "reached item 9",
                 "landed"):
        assert step in out.stdout


@pytest.mark.timeout(300)
def test_mavsdk_flies_takeoff_goto_mission_land(tmp_path):
    # Over the wired link: MAVSDK's 1 Hz heartbeat meets FS_GCS_TIMEOUT (5 simulated s) at
    # 3x only on a link that loses nothing; our own ground station is tested over the radios.
    with SitlProcess(tmp_path / "state", speedup=3.0, extra_args=BIG_PACK) as sitl:
        out = subprocess.run([sys.executable, str(ROOT / "tests" / "interop" / "mavsdk_flight.py"),
                              f"udpin://127.0.0.1:{sitl.ground_port('wired')}"],
                             capture_output=True, text=True, timeout=280)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    lines = [ln for ln in out.stdout.splitlines() if not ln.startswith("\x1b")]
    assert lines == ["connected", "armed", "took off", "reached the point",
                     "uploaded 10 items", "started", "landed"], out.stdout[-2000:]


def _wpl(home_lat: float, home_lon: float) -> str:
    """A QGC WPL 110 mission: home, takeoff, four waypoints over land, land."""
    deg_e = 1.0 / (111_111.0 * math.cos(math.radians(home_lat)))
    rows = [(0, 0, 16, 0, 0, 0), (1, 3, 22, 0, 0, 5), (2, 3, 16, -4, 0, 5), (3, 3, 16, -4, 4, 5),
            (4, 3, 16, -8, 4, 6), (5, 3, 16, -8, 0, 6), (6, 3, 21, -4, 0, 0)]
    lines = ["QGC WPL 110"]
    for seq, frame, cmd, n, e, alt in rows:
        lat, lon = home_lat + n / 111_111.0, home_lon + e * deg_e
        lines.append(f"{seq}\t{1 if seq == 0 else 0}\t{frame}\t{cmd}\t0\t0\t0\t0\t"
                     f"{lat:.7f}\t{lon:.7f}\t{alt:.2f}\t1")
    return "\n".join(lines) + "\n"


class _Lines:
    """MAVProxy's stdout, read on a thread so its pipe never fills."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.append(line.rstrip())

    def wait_for(self, text: str, timeout: float) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in self.lines:
                if text in line:
                    return line
            time.sleep(0.1)
        raise TimeoutError(f"MAVProxy never printed {text!r}; last: {self.lines[-15:]}")


@pytest.mark.timeout(300)
def test_mavproxy_names_the_mode_loads_a_wpl_mission_and_flies_it(tmp_path):
    with SitlProcess(tmp_path / "state", speedup=2.0, extra_args=BIG_PACK) as sitl:
        watch_port = free_udp_port()
        watch = mavutil.mavlink_connection(f"udpin:127.0.0.1:{watch_port}")
        mavproxy = subprocess.Popen(
            [str(Path(sys.executable).with_name("mavproxy.py")),
             f"--master=udpin:127.0.0.1:{sitl.ground_port('wired')}",
             f"--out=udp:127.0.0.1:{watch_port}", "--no-state", "--streamrate=-1"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            cwd=tmp_path)
        out = _Lines(mavproxy.stdout)
        try:
            assert watch.wait_heartbeat(timeout=60) is not None
            pos = watch.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=30)
            out.wait_for("STABILIZE>", 60)  # MAVProxy names the vehicle's mode
            (tmp_path / "m.waypoints").write_text(_wpl(pos.lat / 1e7, pos.lon / 1e7))
            gps = watch.recv_match(type="GPS_RAW_INT", blocking=True, timeout=30,
                                   condition="GPS_RAW_INT.fix_type>=3")
            assert gps is not None

            def say(line: str) -> None:
                assert mavproxy.stdin is not None
                mavproxy.stdin.write(line + "\n")
                mavproxy.stdin.flush()

            say("wp load m.waypoints")
            out.wait_for("Sent all 7 waypoints", 60)
            say("mode GUIDED")
            out.wait_for("GUIDED>", 30)
            time.sleep(3.0)  # let the estimator settle before arming, as a pilot would
            say("arm throttle")
            watch.recv_match(type="HEARTBEAT", blocking=True, timeout=30,
                             condition="HEARTBEAT.base_mode & 128")
            say("mode AUTO")
            out.wait_for("AUTO>", 30)
            reached = set()
            deadline = time.monotonic() + 200
            while 6 not in reached and time.monotonic() < deadline:
                msg = watch.recv_match(type="MISSION_ITEM_REACHED", blocking=True, timeout=1)
                if msg is not None:
                    reached.add(msg.seq)
            assert reached >= {1, 2, 3, 4, 5, 6}, (reached, out.lines[-20:])
            landed = watch.recv_match(type="EXTENDED_SYS_STATE", blocking=True, timeout=60,
                                      condition="EXTENDED_SYS_STATE.landed_state==1")
            assert landed is not None
        finally:
            if mavproxy.stdin is not None:
                try:
                    mavproxy.stdin.write("exit\n")
                    mavproxy.stdin.close()
                except OSError:
                    pass
            try:
                mavproxy.wait(15)
            except subprocess.TimeoutExpired:
                mavproxy.kill()
                mavproxy.wait(5)
            if mavproxy.stdout is not None:
                mavproxy.stdout.close()
            watch.close()
