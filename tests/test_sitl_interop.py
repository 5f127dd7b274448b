"""Real clients fly the SITL as a subprocess over UDP on loopback: a plain pymavlink script,
MAVProxy (headless, driven through its command prompt) and MAVSDK-Python 4.x, at 5x and 10x.

They beat at 1 Hz of wall time, 5 or 10 simulated seconds apart; the vehicle counts a sped-up
client's silence in that client's own heartbeat periods (docs/time.md), so none of them sees a
spurious GCS failsafe, and when one really goes silent the failsafe still fires.

The paper's 400 mAh pack gives about half a minute of flight (docs/vehicle.md), so these runs
fit the vehicle with a 3000 mAh pack (``--param lipo_capacity_mah=3000``), as one would set
SIM_BATT_CAP_AH in ArduPilot's SITL.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from pymavlink import mavutil

from firmware_sim.testing import SitlProcess, free_udp_port

ROOT = Path(__file__).parents[1]
BIG_PACK = ("--param", "lipo_capacity_mah=3000")
M = mavutil.mavlink
RTL = 6


@pytest.mark.timeout(300)
def test_pymavlink_script_flies_its_mission(tmp_path):
    with SitlProcess(tmp_path / "state", speedup=10.0, extra_args=BIG_PACK) as sitl:
        out = subprocess.run([sys.executable, str(ROOT / "examples" / "pymavlink_mission.py"),
                              f"udpin:127.0.0.1:{sitl.ground_port('wired')}"],
                             capture_output=True, text=True, timeout=280)
    log = list(sitl.log_lines)  # after the SITL stopped: its whole log (testing.SitlProcess)
    assert out.returncode == 0, out.stdout + out.stderr
    for step in ("took off", "reached the point", "uploaded 10 items", "reached item 9",
                 "landed"):
        assert step in out.stdout
    assert not [ln for ln in log if "Failsafe GCS" in ln], log


def _mavsdk(url: str, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, str(ROOT / "tests" / "interop" / "mavsdk_flight.py"),
                             url, *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


@pytest.mark.timeout(300)
def test_mavsdk_flies_takeoff_goto_mission_land_over_2g4_at_10x(tmp_path):
    # Over the modelled 2.4 GHz radio, heartbeats at 1 Hz of wall time: 10 simulated seconds
    # apart, twice FS_GCS_TIMEOUT, and no failsafe. (At 5x: the test after this one.)
    speedup = 10.0
    with SitlProcess(tmp_path / "state", speedup=speedup, extra_args=BIG_PACK) as sitl:
        proc = _mavsdk(f"udpin://127.0.0.1:{sitl.ground_port('2g4')}")
        stdout, stderr = proc.communicate(timeout=280)
    log = list(sitl.log_lines)
    assert proc.returncode == 0, stdout[-2000:] + stderr[-2000:] + "\n".join(log[-10:])
    lines = [ln for ln in stdout.splitlines() if not ln.startswith("\x1b")]
    assert lines == ["connected", "armed", "took off", "reached the point",
                     "uploaded 10 items", "started", "landed"], stdout[-2000:]
    assert not [ln for ln in log if "Failsafe GCS" in ln], log


class _Watch:
    """A listener on one of the SITL's ground ports that never sends: telemetry and the
    vehicle's STATUSTEXTs, with the vehicle's clock (time_boot_ms) when each came."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
        self.boot_s = 0.0

    def until(self, cond, timeout_s: float, what: str):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self.conn.recv_match(blocking=True, timeout=0.2)
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            if hasattr(msg, "time_boot_ms") and msg.get_srcComponent() == 1:
                self.boot_s = max(self.boot_s, msg.time_boot_ms / 1e3)
            if cond(msg):
                return msg
        raise TimeoutError(f"never saw {what}")

    def close(self) -> None:
        self.conn.close()


def _failsafe(msg) -> bool:
    return msg.get_type() == "STATUSTEXT" and "Failsafe GCS lost" in msg.text


@pytest.mark.timeout(300)
def test_mavsdk_that_dies_in_flight_fires_the_failsafe_at_5x(tmp_path):
    with SitlProcess(tmp_path / "state", speedup=5.0, extra_args=BIG_PACK) as sitl:
        watch = _Watch(sitl.ground_port("wired"))
        proc = _mavsdk(f"udpin://127.0.0.1:{sitl.ground_port('2g4')}", "hover")
        try:
            assert proc.stdout is not None
            for line in proc.stdout:
                if line.strip() == "hovering":
                    break
            else:
                pytest.fail("MAVSDK never hovered")
            # Hover 15 simulated seconds (3 of MAVSDK's heartbeats), then it dies mid-flight.
            watch.until(lambda m: m.get_type() == "HEARTBEAT", 10, "a heartbeat")
            hover_from = watch.boot_s
            watch.until(lambda m: watch.boot_s > hover_from + 15.0, 60, "15 s of hover")
            proc.send_signal(signal.SIGKILL)
            proc.wait(10)
            silent_at = watch.boot_s
            watch.until(_failsafe, 60, "the GCS failsafe")
            fired_at = watch.boot_s
            rtl = watch.until(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == RTL,
                              30, "RTL")
            assert rtl is not None
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.communicate(timeout=10)
            watch.close()
    # Not at FS_GCS_TIMEOUT (5 simulated seconds, one of MAVSDK's heartbeat periods at 5x):
    # after FS_GCS_TIMEOUT of its periods.
    assert fired_at - silent_at > 10.0, (silent_at, fired_at)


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


@contextmanager
def mavproxy(sitl: SitlProcess, cwd: Path) -> Iterator[tuple[subprocess.Popen[str], _Lines,
                                                              mavutil.mavfile]]:
    """MAVProxy on the wired link with its output forwarded to a pymavlink watcher."""
    watch_port = free_udp_port()
    watch = mavutil.mavlink_connection(f"udpin:127.0.0.1:{watch_port}")
    proc = subprocess.Popen(
        [str(Path(sys.executable).with_name("mavproxy.py")),
         f"--master=udpin:127.0.0.1:{sitl.ground_port('wired')}",
         f"--out=udp:127.0.0.1:{watch_port}", "--no-state", "--streamrate=-1"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        cwd=cwd)
    out = _Lines(proc.stdout)
    try:
        yield proc, out, watch
    finally:
        if proc.stdin is not None:
            try:
                proc.stdin.write("exit\n")
                proc.stdin.close()
            except OSError:
                pass
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
        if proc.stdout is not None:
            proc.stdout.close()
        watch.close()


def _say(proc: subprocess.Popen[str], line: str) -> None:
    assert proc.stdin is not None
    proc.stdin.write(line + "\n")
    proc.stdin.flush()


def _arm(proc: subprocess.Popen[str], watch: mavutil.mavfile) -> None:
    """``arm throttle`` until the heartbeat says armed, as a pilot retries while the pre-arm
    checks settle."""
    for _ in range(20):
        _say(proc, "arm throttle")
        if watch.recv_match(type="HEARTBEAT", blocking=True, timeout=3,
                            condition="HEARTBEAT.base_mode & 128") is not None:
            return
    raise TimeoutError("the vehicle never armed")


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


@pytest.mark.timeout(300)
def test_mavproxy_names_the_mode_loads_a_wpl_mission_and_flies_it_at_5x(tmp_path):
    speedup = 5.0  # (at 10x: the failsafe test after this one)
    with SitlProcess(tmp_path / "state", speedup=speedup, extra_args=BIG_PACK) as sitl, \
            mavproxy(sitl, tmp_path) as (proc, out, watch):
        assert watch.wait_heartbeat(timeout=60) is not None
        pos = watch.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=30)
        out.wait_for("STABILIZE>", 60)  # MAVProxy names the vehicle's mode
        (tmp_path / "m.waypoints").write_text(_wpl(pos.lat / 1e7, pos.lon / 1e7))
        gps = watch.recv_match(type="GPS_RAW_INT", blocking=True, timeout=30,
                               condition="GPS_RAW_INT.fix_type>=3")
        assert gps is not None
        _say(proc, "wp load m.waypoints")
        out.wait_for("Sent all 7 waypoints", 60)
        _say(proc, "mode GUIDED")
        out.wait_for("GUIDED>", 30)
        _arm(proc, watch)
        _say(proc, "mode AUTO")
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
    log = list(sitl.log_lines)
    assert not [ln for ln in log if "Failsafe GCS" in ln], log


@pytest.mark.timeout(300)
def test_mavproxy_gone_silent_fires_the_failsafe_at_10x(tmp_path):
    with SitlProcess(tmp_path / "state", speedup=10.0, extra_args=BIG_PACK) as sitl, \
            mavproxy(sitl, tmp_path) as (proc, out, _), \
            closing_watch(sitl.ground_port("2g4")) as watch:
        watch.until(lambda m: m.get_type() == "GPS_RAW_INT" and m.fix_type >= 3, 60, "a fix")
        out.wait_for("STABILIZE>", 60)
        _say(proc, "mode GUIDED")
        out.wait_for("GUIDED>", 30)
        _arm(proc, watch.conn)
        _say(proc, "takeoff 5")
        watch.until(lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.relative_alt > 4000,
                    60, "5 m up")
        # Flying in GUIDED on MAVProxy's 1 Hz heartbeats (10 simulated seconds apart): no
        # failsafe. Then MAVProxy stops beating: the vehicle must return.
        _say(proc, "set heartbeat 0")
        silent_at = watch.boot_s  # its last heartbeat came at most one period before
        said = watch.until(_failsafe, 60, "the GCS failsafe")
        fired_at = watch.boot_s
        watch.until(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == RTL, 30, "RTL")
    # Read after the SITL has stopped (its log is then all in): the log line written with the
    # STATUSTEXT just received may still be on its way through the pipe.
    log = list(sitl.log_lines)
    assert "RTL" in said.text
    failsafes = [ln for ln in log if "Failsafe GCS" in ln]
    assert len(failsafes) == 1, log  # only once MAVProxy fell silent
    assert fired_at - silent_at > 10.0, (silent_at, fired_at)


@contextmanager
def closing_watch(port: int) -> Iterator[_Watch]:
    watch = _Watch(port)
    try:
        yield watch
    finally:
        watch.close()


def _fence_file(home_lat: float, home_lon: float, path: Path) -> None:
    """MAVProxy's classic fence file: the return point, then the polygon (closed): a 30 m
    square south of home, over land, with home 5 m inside its north edge."""
    deg_e = 1.0 / (111_111.0 * math.cos(math.radians(home_lat)))
    corners = [(5, -15), (5, 15), (-25, 15), (-25, -15), (5, -15)]
    lines = [f"{home_lat - 10 / 111_111.0:.7f} {home_lon:.7f}"]
    lines += [f"{home_lat + n / 111_111.0:.7f} {home_lon + e * deg_e:.7f}" for n, e in corners]
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.timeout(300)
def test_mavproxy_loads_a_fence_and_a_breach_brings_the_vehicle_home_at_10x(tmp_path):
    with SitlProcess(tmp_path / "state", speedup=10.0, extra_args=BIG_PACK) as sitl, \
            mavproxy(sitl, tmp_path) as (proc, out, watch):
        assert watch.wait_heartbeat(timeout=60) is not None
        pos = watch.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=30)
        home_lat, home_lon = pos.lat / 1e7, pos.lon / 1e7
        _fence_file(home_lat, home_lon, tmp_path / "fence.txt")
        out.wait_for("STABILIZE>", 60)
        _say(proc, "fence load fence.txt")
        out.wait_for("Sent all 5 fence items", 60)
        _say(proc, "fence enable")
        out.wait_for("fence enabled", 30)
        assert watch.recv_match(type="GPS_RAW_INT", blocking=True, timeout=30,
                                condition="GPS_RAW_INT.fix_type>=3") is not None
        _say(proc, "mode GUIDED")
        out.wait_for("GUIDED>", 30)
        _arm(proc, watch)
        _say(proc, "takeoff 5")
        assert watch.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=60,
                                condition="GLOBAL_POSITION_INT.relative_alt>4000") is not None
        assert not [ln for ln in out.lines if "fence breach" in ln], out.lines  # not yet
        # 10 m north of home: 5 m past the fence's north edge.
        _say(proc, f"guided {home_lat + 10 / 111_111.0:.7f} {home_lon:.7f} 5")
        out.wait_for("fence breach", 60)
        assert watch.recv_match(type="HEARTBEAT", blocking=True, timeout=30,
                                condition=f"HEARTBEAT.custom_mode=={RTL}") is not None
        assert watch.recv_match(type="EXTENDED_SYS_STATE", blocking=True, timeout=90,
                                condition="EXTENDED_SYS_STATE.landed_state==1") is not None
        back = watch.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=10)
        out.wait_for("fence OK", 30)
    log = list(sitl.log_lines)
    n = (back.lat / 1e7 - home_lat) * 111_111.0
    e = (back.lon / 1e7 - home_lon) * 111_111.0 * math.cos(math.radians(home_lat))
    assert math.hypot(n, e) < 3.0, (n, e)  # landed at home, inside the fence
    assert [ln for ln in log if "Fence breach: zone" in ln], log
    assert not [ln for ln in out.lines if "unsupported" in ln.lower()], out.lines
