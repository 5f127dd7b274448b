"""A mission written as ArduPilot's autotest writes them (QGC WPL 110, absolute coordinates
around ArduPilot's CMAC SITL home), using the commands copter missions use, uploaded by a
pymavlink script and by MAVProxy to a real SITL at 10x and flown to the end.

``tests/missions/copter_commands.txt``, item by item: takeoff to 10 m; DO_CHANGE_SPEED 3 m/s;
waypoint A; ROI; spline waypoint B (hold 2 s); ROI none; CONDITION_YAW 90°; DO_SET_SERVO 9;
waypoint C; CONDITION_DISTANCE 5 m; DO_DIGICAM_CONTROL; DO_SET_CAM_TRIGG_DIST 4 m; waypoint
D; trigger off; CONDITION_DELAY 1 s; DO_SET_RELAY 0; LOITER_TURNS 1 (r 5 m); DO_JUMP to D
once; LOITER_TIME 3 s; DO_GRIPPER (not on this vehicle: skipped); DO_SET_HOME 5 m south of the
launch point; DO_FENCE_ENABLE 0; DO_LAND_START; NAV_DELAY 2 s; RTL.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil, mavwp

from firmware_sim.sitl.persistence import StateDir
from firmware_sim.testing import SitlProcess, free_udp_port
from protocols.command import statustext_of

ROOT = Path(__file__).parents[1]
MISSION = ROOT / "tests" / "missions" / "copter_commands.txt"
CMAC = ("--home", "-35.363261,149.165230,584,353", "--param", "lipo_capacity_mah=3000")
M = mavutil.mavlink
NAV_ORDER = [1, 3, 5, 9, 13, 17, 13, 17, 19, 24, 25]  # the DO_JUMP flies D and the circle twice
NEW_HOME_NE = (-5.0, 0.0)


class _Flight:
    """What a watcher sees of the flight on one connection."""

    def __init__(self, conn: mavutil.mavfile) -> None:
        self.conn = conn
        self.reached: list[int] = []
        self.texts: list[str] = []
        self.images = 0
        self.yaw_at: dict[int, float] = {}
        self.last_yaw = 0.0
        self.landed = False
        self.position: tuple[float, float] | None = None
        self._beat = 0.0

    def beat(self) -> None:
        if time.monotonic() - self._beat >= 1.0:
            self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._beat = time.monotonic()

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.beat()
            msg = self.conn.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "MISSION_ITEM_REACHED":
                if not self.reached or self.reached[-1] != msg.seq:
                    self.reached.append(msg.seq)
                    self.yaw_at[msg.seq] = self.last_yaw
            elif kind == "STATUSTEXT":
                self.texts.append(statustext_of(msg))
            elif kind == "CAMERA_FEEDBACK":
                self.images += 1
            elif kind == "ATTITUDE":
                self.last_yaw = math.degrees(msg.yaw) % 360.0
            elif kind == "GLOBAL_POSITION_INT":
                self.position = (msg.lat / 1e7, msg.lon / 1e7)
            elif kind == "EXTENDED_SYS_STATE":
                self.landed = bool(self.reached and self.reached[-1] == 25
                                   and msg.landed_state == M.MAV_LANDED_STATE_ON_GROUND)

    def fly_to_the_end(self, timeout_s: float = 120.0) -> None:
        end = time.monotonic() + timeout_s
        while not self.landed and time.monotonic() < end:
            self.pump(0.5)

    def wait(self, kind: str, cond=lambda m: True, timeout: float = 30.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.beat()
            msg = self.conn.recv_match(type=kind, blocking=True, timeout=0.5)
            if msg is not None and cond(msg):
                return msg
        raise TimeoutError(f"no {kind} within {timeout:.0f} s")

    def command(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        for _ in range(20):
            self.conn.mav.command_long_send(1, 1, cmd, 0, *p)
            try:
                ack = self.wait("COMMAND_ACK", lambda m: m.command == cmd, 3.0)
            except TimeoutError:
                continue
            if ack.result == M.MAV_RESULT_ACCEPTED:
                return
            time.sleep(0.5)  # e.g. the pre-arm checks still settling
        raise TimeoutError(f"command {cmd} never accepted")


def _check(flight: _Flight) -> None:
    """What a user checks after flying the file: every navigation item in order, the
    payload's work, the skipped item named, the turn, and the landing at the new home."""
    assert flight.reached == NAV_ORDER, (flight.reached, flight.texts[-15:])
    assert "Item 20 DO_GRIPPER unsupported: skipped" in flight.texts
    assert "Item 8 servo 9 = 1900 us" in flight.texts
    assert "Item 16 relay 0 on" in flight.texts
    assert "Item 21 home set" in flight.texts
    assert "Fence disabled" in flight.texts
    # CONDITION_DISTANCE holds the camera items until 5 m before D: a shot, one as the trigger
    # starts, then one 4 m on.
    assert flight.images == 3
    yaw_err = (flight.yaw_at[9] - 90.0 + 180.0) % 360.0 - 180.0
    assert abs(yaw_err) < 10.0, flight.yaw_at  # CONDITION_YAW 90° held on to waypoint C
    assert flight.landed and flight.position is not None
    lat, lon = flight.position
    lat0, lon0 = -35.363261, 149.165230
    n = (lat - lat0) * 111_111.0
    e = (lon - lon0) * 111_111.0 * math.cos(math.radians(lat0))
    assert math.hypot(n - NEW_HOME_NE[0], e - NEW_HOME_NE[1]) < 2.5, (n, e)


@pytest.mark.timeout(240)
def test_pymavlink_uploads_the_autotest_style_mission_and_it_is_flown_to_the_end(tmp_path):
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(MISSION)) == 26
    with SitlProcess(tmp_path / "state", speedup=10.0, extra_args=CMAC) as sitl:
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{sitl.ground_port('wired')}",
                                          source_system=255, source_component=190)
        try:
            flight = _Flight(conn)
            flight.wait("HEARTBEAT")
            conn.mav.mission_count_send(1, 1, loader.count())
            ack = None
            while ack is None:
                msg = flight.wait(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"])
                if msg.get_type() == "MISSION_ACK":
                    ack = msg
                else:
                    item = loader.wp(msg.seq)
                    item.target_system, item.target_component = 1, 1
                    conn.mav.send(item)
            assert ack.type == M.MAV_MISSION_ACCEPTED, ack
            flight.wait("GPS_RAW_INT", lambda m: m.fix_type >= 3, 60)
            flight.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
            flight.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            flight.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3)
            flight.fly_to_the_end()
        finally:
            conn.close()
    log = list(sitl.log_lines)  # after the SITL stopped: all its log
    _check(flight)
    assert any("servo 9 = 1900 us" in line for line in log)


def _say(proc: subprocess.Popen[str], line: str) -> None:
    assert proc.stdin is not None
    proc.stdin.write(line + "\n")
    proc.stdin.flush()


@pytest.mark.timeout(240)
def test_mavproxy_loads_the_autotest_style_mission_and_it_is_flown_to_the_end(tmp_path):
    with SitlProcess(tmp_path / "state", speedup=10.0, extra_args=CMAC) as sitl:
        watch_port = free_udp_port()
        watch = mavutil.mavlink_connection(f"udpin:127.0.0.1:{watch_port}")
        out = tmp_path / "mavproxy.out"
        with out.open("w") as sink:
            proc = subprocess.Popen(
                [str(Path(sys.executable).with_name("mavproxy.py")),
                 f"--master=udpin:127.0.0.1:{sitl.ground_port('wired')}",
                 f"--out=udp:127.0.0.1:{watch_port}", "--no-state", "--streamrate=-1"],
                stdin=subprocess.PIPE, stdout=sink, stderr=subprocess.STDOUT, text=True,
                cwd=tmp_path)
            try:
                flight = _Flight(watch)
                flight.wait("GPS_RAW_INT", lambda m: m.fix_type >= 3, 60)
                _say(proc, f"wp load {MISSION}")
                deadline = time.monotonic() + 60
                while "Sent all 26 waypoints" not in out.read_text():
                    assert time.monotonic() < deadline, out.read_text()[-2000:]
                    flight.pump(0.5)
                _say(proc, "mode GUIDED")
                flight.wait("HEARTBEAT", lambda m: m.custom_mode == 4, 30)
                for _ in range(20):
                    _say(proc, "arm throttle")
                    if flight.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3,
                                              condition="HEARTBEAT.base_mode & 128"):
                        break
                _say(proc, "mode AUTO")
                flight.fly_to_the_end()
            finally:
                _say(proc, "exit")
                assert proc.stdin is not None
                proc.stdin.close()
                try:
                    proc.wait(15)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(5)
                watch.close()
    text = out.read_text()
    assert "unsupported" not in text.lower().replace("do_gripper unsupported", ""), text[-3000:]
    _check(flight)


def _qgc_plan(path: Path) -> None:
    """A QGroundControl plan as QGC writes one, around the SITL's default home over land
    (the river is north): take off, speed, an ROI, a waypoint, CONDITION_YAW, a photo, a
    loiter, camera spacing along a leg, RTL; a fence round the work area and a rally point."""
    from world.geo import DEFAULT_HOME as H

    def at(n: float, e: float) -> tuple[float, float]:
        lat, lon, _ = H.ned_to_geodetic(n, e, 0.0)
        return lat, lon

    def item(jump: int, cmd: int, params: list, frame: int = 3) -> dict:
        return {"type": "SimpleItem", "autoContinue": True, "command": cmd,
                "doJumpId": jump, "frame": frame, "params": params}

    rows = []
    for cmd, p, pos, alt in [
            (22, [0, 0, 0, None], (0, 0), 6), (178, [1, 3, -1, 0], None, 0),
            (195, [0, 0, 0, 0], (-20, 8), 0), (16, [0, 0, 0, None], (-10, 0), 6),
            (197, [0, 0, 0, 0], None, 0), (115, [180, 45, 0, 0], None, 0),
            (203, [0, 0, 0, 0], "shoot", 0), (19, [3, 0, 0, None], (-15, -5), 6),
            (206, [3, 0, 1, 0], None, 0), (16, [0, 0, 0, None], (-15, 8), 6),
            (206, [0, 0, 0, 0], None, 0), (20, [0, 0, 0, 0], None, 0)]:
        if pos == "shoot":
            tail = [1, 0, 0]
        elif pos is None:
            tail = [0, 0, alt]
        else:
            tail = [*at(*pos), alt]
        rows.append(item(len(rows) + 1, cmd, [*p, *tail]))
    lat0, lon0 = at(0, 0)
    corners = [at(6, -12), at(6, 14), at(-28, 14), at(-28, -12)]
    plan = {"fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
            "mission": {"cruiseSpeed": 3, "firmwareType": 3, "hoverSpeed": 3,
                        "items": rows, "plannedHomePosition": [lat0, lon0, H.alt_m],
                        "vehicleType": 2, "version": 2},
            "geoFence": {"circles": [], "polygons": [
                {"inclusion": True, "polygon": [list(c) for c in corners], "version": 1}],
                "version": 2},
            "rallyPoints": {"points": [[*at(-3, 3), 5]], "version": 2}}
    path.write_text(json.dumps(plan, indent=4))


@pytest.mark.timeout(240)
def test_mavsdk_imports_a_qgc_plan_with_fence_and_rally_and_flies_it_to_the_end(tmp_path):
    plan = tmp_path / "inspection.plan"
    _qgc_plan(plan)
    with SitlProcess(tmp_path / "state", speedup=10.0,
                     extra_args=("--param", "lipo_capacity_mah=3000")) as sitl:
        proc = subprocess.run(
            [sys.executable, str(ROOT / "tests" / "interop" / "mavsdk_qgc_plan.py"),
             f"udpin://127.0.0.1:{sitl.ground_port('wired')}", str(plan)],
            capture_output=True, text=True, timeout=220)
    log = list(sitl.log_lines)  # after the SITL stopped: all its log
    state = StateDir(tmp_path / "state")  # what the vehicle kept (after it stopped)
    try:
        held = {"mission": len(state.load_mission()), "fence": len(state.load_fence()),
                "rally": len(state.load_rally())}
    finally:
        state.close()
    lines = [ln for ln in proc.stdout.splitlines() if not ln.startswith("\x1b")]
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:] + "\n".join(log[-15:])
    assert lines == ["imported 13 mission items, 4 fence items, 1 rally points", "uploaded",
                     "mission finished"], proc.stdout[-2000:]
    assert held == {"mission": 13, "fence": 4, "rally": 1}
    assert not [ln for ln in log if "unsupported" in ln or "Fence breach" in ln], log
    assert any("camera image" in ln for ln in log), log
