"""What standard clients read off the vehicle's status and ask of it on connect: SYS_STATUS's
PREARM_CHECK and GEOFENCE bits, MAV_CMD_GET_HOME_POSITION, MAVFTP (answered with a NAK at once:
there is no file system) and MISSION_CURRENT; then MAVProxy connecting with nothing to
complain about and MAVSDK's health, hold(), arm() after a landing and is_mission_finished().
A real SITL subprocess at 10x on loopback."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from firmware_sim.sitl import ftp
from firmware_sim.testing import SitlProcess

ROOT = Path(__file__).parents[1]
M = mavutil.mavlink
PREARM, GEOFENCE = M.MAV_SYS_STATUS_PREARM_CHECK, M.MAV_SYS_STATUS_GEOFENCE


def request(opcode: int, data: bytes = b"", seq: int = 7, session: int = 3) -> bytes:
    header = ftp.HEADER.pack(seq, session, opcode, len(data), 0, 0, 0, 0)
    return (header + data).ljust(ftp.PAYLOAD_LEN, b"\0")


def parse(payload: bytes) -> tuple[tuple[int, ...], bytes]:
    fields = ftp.HEADER.unpack_from(payload)
    return fields, payload[ftp.HEADER.size:ftp.HEADER.size + fields[3]]


# --- MAVFTP, sans-IO ---------------------------------------------------------------------------

def test_ftp_open_of_the_parameter_file_is_a_prompt_nak():
    fields, data = parse(ftp.reply(request(ftp.OPEN_FILE_RO, b"@PARAM/param.pck")))
    seq, session, opcode, _size, req_opcode, *_ = fields
    assert (seq, session, opcode, req_opcode) == (8, 3, ftp.NAK, ftp.OPEN_FILE_RO)
    assert data == bytes([ftp.ERR_FILE_NOT_FOUND])


@pytest.mark.parametrize(("opcode", "opcode_out", "data"), [
    (ftp.RESET_SESSIONS, ftp.ACK, b""),
    (ftp.TERMINATE_SESSION, ftp.ACK, b""),
    (ftp.LIST_DIRECTORY, ftp.NAK, bytes([ftp.ERR_FILE_NOT_FOUND])),
    (ftp.CREATE_FILE, ftp.NAK, bytes([ftp.ERR_FILE_PROTECTED])),
    (ftp.BURST_READ_FILE, ftp.NAK, bytes([ftp.ERR_INVALID_SESSION])),
    (99, ftp.NAK, bytes([ftp.ERR_UNKNOWN_COMMAND])),
])
def test_ftp_answers_every_request(opcode, opcode_out, data):
    fields, got = parse(ftp.reply(request(opcode)))
    assert (fields[2], fields[4], got) == (opcode_out, opcode, data)


def test_ftp_ignores_what_is_no_request():
    assert ftp.reply(b"\x01\x02") is None  # no header
    assert ftp.reply(request(ftp.NAK)) is None  # a reply, not a request
    bad = bytearray(request(ftp.OPEN_FILE_RO))
    bad[4] = 250  # more data than a payload holds
    assert parse(ftp.reply(bytes(bad)))[1] == bytes([ftp.ERR_INVALID_DATA_SIZE])


# --- the SITL over UDP ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    with SitlProcess(tmp_path_factory.mktemp("state"), speedup=10.0,
                     extra_args=("--param", "lipo_capacity_mah=3000")) as proc:
        yield proc


@pytest.fixture
def conn(sitl):
    c = mavutil.mavlink_connection(f"udpin:127.0.0.1:{sitl.ground_port('wired')}",
                                   source_system=255, source_component=190)
    assert c.wait_heartbeat(timeout=30) is not None
    yield c
    c.close()


def test_sys_status_says_ready_and_no_fence(conn):
    status = conn.recv_match(type="SYS_STATUS", blocking=True, timeout=30,
                             condition="SYS_STATUS.onboard_control_sensors_health & "
                                       f"{PREARM}")
    assert status is not None, "the pre-arm checks never passed"
    assert status.onboard_control_sensors_present & PREARM
    assert status.onboard_control_sensors_enabled & PREARM  # ARMING_CHECK 1
    # no geofence: as ArduPilot with FENCE_ENABLE 0, not present, not enabled, healthy
    assert not status.onboard_control_sensors_present & GEOFENCE
    assert not status.onboard_control_sensors_enabled & GEOFENCE
    assert status.onboard_control_sensors_health & GEOFENCE


def test_get_home_position_is_answered_with_home(conn):
    conn.mav.command_long_send(1, 1, M.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
    home = ack = None
    deadline = time.monotonic() + 20.0
    while ack is None and time.monotonic() < deadline:
        msg = conn.recv_match(type=["HOME_POSITION", "COMMAND_ACK"], blocking=True, timeout=1)
        if msg is not None and msg.get_type() == "HOME_POSITION":
            home = msg
        elif msg is not None and msg.command == M.MAV_CMD_GET_HOME_POSITION:
            ack = msg
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert home is not None  # before the ACK
    fix = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=10)
    assert abs(home.latitude - fix.lat) < 1000 and abs(home.longitude - fix.lon) < 1000


def test_ftp_request_gets_a_nak_addressed_to_its_sender(conn):
    conn.mav.file_transfer_protocol_send(0, 1, 1, list(request(ftp.OPEN_FILE_RO,
                                                               b"@PARAM/param.pck")))
    msg = conn.recv_match(type="FILE_TRANSFER_PROTOCOL", blocking=True, timeout=10)
    assert msg is not None, "no answer to MAVFTP"
    assert (msg.target_system, msg.target_component) == (255, 190)
    fields, data = parse(bytes(msg.payload))
    assert (fields[0], fields[1], fields[2]) == (8, 3, ftp.NAK)
    assert data == bytes([ftp.ERR_FILE_NOT_FOUND])


def test_mission_current_without_a_mission(conn):
    msg = conn.recv_match(type="MISSION_CURRENT", blocking=True, timeout=10)
    assert (msg.total, msg.mission_state) == (65535, M.MISSION_STATE_NO_MISSION)


# --- real clients --------------------------------------------------------------------------------

class _Lines:
    """A process's stdout, read on a thread so its pipe never fills."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.append(line.rstrip())

    def wait_for(self, text: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not any(text in line for line in self.lines):
            if time.monotonic() > deadline:
                raise TimeoutError(f"never printed {text!r}; last: {self.lines[-15:]}")
            time.sleep(0.1)


@pytest.mark.timeout(120)
def test_mavproxy_connects_with_no_complaint_and_reads_the_parameters(sitl, tmp_path):
    proc = subprocess.Popen(
        [str(Path(sys.executable).with_name("mavproxy.py")),
         f"--master=udpin:127.0.0.1:{sitl.ground_port('wired')}", "--no-state"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        cwd=tmp_path)
    out = _Lines(proc.stdout)
    try:
        out.wait_for("STABILIZE>", 60)
        out.wait_for("Received ", 60)
        time.sleep(1.0)  # a few more SYS_STATUS and HOME_POSITION rounds
    finally:
        proc.kill()
        proc.wait(10)
        proc.stdin.close()
        proc.stdout.close()
    text = "\n".join(out.lines)
    received = [ln for ln in out.lines if "Received " in ln and "parameters" in ln]
    assert received and "(ftp)" not in received[0], text  # PARAM_REQUEST_LIST after the NAK
    assert "FTP: request timed out" not in text  # it never waited on MAVFTP
    assert "fence breach" not in text
    assert "unsupported" not in text.lower()


class _MissionCurrents:
    """Every MISSION_CURRENT on a ground port, listened to on a thread (never sending)."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
        self.seen: list[tuple[int, int, int, int]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._listen, daemon=True)
        self._thread.start()

    def _listen(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(type="MISSION_CURRENT", blocking=True, timeout=0.2)
            if msg is not None:
                self.seen.append((msg.seq, msg.total, msg.mission_state, msg.mission_mode))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.conn.close()


@pytest.mark.timeout(240)
def test_mavsdk_is_armable_holds_rearms_and_sees_the_mission_finished(sitl):
    watch = _MissionCurrents(sitl.ground_port("2g4"))
    try:
        proc = subprocess.run(
            [sys.executable, str(ROOT / "tests" / "interop" / "mavsdk_health.py"),
             f"udpin://127.0.0.1:{sitl.ground_port('wired')}"],
            capture_output=True, text=True, timeout=220)
    finally:
        watch.close()
    lines = [ln for ln in proc.stdout.splitlines() if not ln.startswith("\x1b")]
    log = "\n".join(sitl.log_lines[-15:])
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:] + log
    assert lines == ["armable", "mission finished", "armed after the landing", "held",
                     "armed after the RTL"], proc.stdout[-2000:]
    # The first mission (home and 3 items) ended as ArduPilot ends one: the last item
    # current, seq == total (home left out of the count), COMPLETE, in AUTO.
    assert (3, 3, M.MISSION_STATE_ACTIVE, 1) in watch.seen
    assert (3, 3, M.MISSION_STATE_COMPLETE, 1) in watch.seen
