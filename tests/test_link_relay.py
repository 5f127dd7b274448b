"""``amphib-link relay``: the sans-IO core (geometry from the vehicle's GLOBAL_POSITION_INT,
losses where the band's model says, order, seeds) and the relay over real UDP sockets, in
front of a real SITL subprocess and in front of a synthetic vehicle that dives."""

from __future__ import annotations

import contextlib
import json
import math
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink import mavutil

from firmware_sim.testing import SitlProcess, free_udp_port
from link_models.budget import GroundAntenna
from link_models.cli import main
from link_models.radio_status import SIK_SYSTEM_ID
from link_models.relay import RelayCore, euler_to_quaternion, watched_frames
from link_models.relay_udp import Endpoint, EndpointError, UdpRelay
from protocols.base import mavlink
from world.geo import DEFAULT_HOME, Home

HOME = DEFAULT_HOME


class Vehicle:
    """Real MAVLink 2 frames from a synthetic vehicle, system 1."""

    def __init__(self, sysid: int = 1, home: Home = HOME) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.home = home

    def position(self, north: float, east: float, alt: float) -> bytes:
        """GLOBAL_POSITION_INT at NED (north, east) m from home, ``alt`` m above home (< 0:
        depth)."""
        lat, lon, _ = self.home.ned_to_geodetic(north, east, 0.0)
        return bytes(self.mav.global_position_int_encode(
            1000, round(lat * 1e7), round(lon * 1e7), round((self.home.alt_m + alt) * 1e3),
            round(alt * 1e3), 0, 0, 0, 0).pack(self.mav))

    def attitude(self, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0) -> bytes:
        return bytes(self.mav.attitude_encode(1000, roll, pitch, yaw, 0.0, 0.0, 0.01)
                     .pack(self.mav))

    def heartbeat(self, seq: int = 0) -> bytes:
        """A HEARTBEAT whose custom_mode carries ``seq`` (to check order)."""
        return bytes(self.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR,
                                               mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, seq, 4)
                     .pack(self.mav))


def _decode(frames: list[bytes]) -> list:
    mav = mavlink.MAVLink(None)
    return [mav.decode(bytearray(f)) for f in frames]


def _offer(core: RelayCore, frames: list[bytes], t0: float, dt: float,
           up: bool = False) -> tuple[list[bytes], float]:
    """Feed frames ``dt`` apart from ``t0``, poll as they go; return what arrived and the
    time after the last delivery could fall due."""
    out: list[bytes] = []
    t = t0
    for f in frames:
        (core.from_ground if up else core.from_vehicle)(f, t)
        got = core.poll(t)
        out += got[1] if up else got[0]
        t += dt
    t += 1.0
    got = core.poll(t)
    return out + (got[1] if up else got[0]), t


# -- the core ------------------------------------------------------------------------------

def test_geometry_from_the_first_position_and_relative_alt() -> None:
    v = Vehicle()
    core = RelayCore("2g4", 1)
    core.from_vehicle(v.position(0.0, 0.0, 0.0), 0.0)
    assert core.home is not None and math.isclose(core.home.lat_deg, HOME.lat_deg, abs_tol=1e-7)
    assert core.vehicle_sysid == 1
    core.from_vehicle(v.position(30.0, -12.0, -1.5), 0.1)  # 1.5 m deep, 30 m north, 12 m west
    p = core.position
    assert p is not None
    assert p.north_m == pytest.approx(30.0, abs=0.02)
    assert p.east_m == pytest.approx(-12.0, abs=0.02)
    assert p.down_m == pytest.approx(1.5)
    g = core.channel.geometry
    assert g.in_water and g.depth_m == pytest.approx(1.5 - 0.08, abs=1e-6)  # 2g4 antenna 8 cm up


def test_home_option_and_other_systems_ignored() -> None:
    core = RelayCore("2g4", 1, home=(HOME.lat_deg, HOME.lon_deg))
    v, other = Vehicle(1), Vehicle(2)
    core.from_vehicle(v.position(50.0, 0.0, 10.0), 0.0)
    assert core.position is not None and core.position.north_m == pytest.approx(50.0, abs=0.02)
    core.from_vehicle(other.position(0.0, 0.0, -3.0), 0.1)  # another system's position
    assert core.position.north_m == pytest.approx(50.0, abs=0.02)
    assert not core.channel.geometry.in_water


def test_attitude_moves_the_antenna() -> None:
    v = Vehicle()
    core = RelayCore("2g4", 1)
    core.from_vehicle(v.position(5.0, 0.0, 0.0), 0.0)
    assert core.channel.geometry.antenna_ned_m[2] == pytest.approx(-0.08)  # upright: 8 cm up
    core.from_vehicle(v.attitude(roll=math.pi), 0.1)  # capsized: the antenna is under water
    core.from_vehicle(v.position(5.0, 0.0, 0.0), 0.2)
    assert core.channel.geometry.antenna_ned_m[2] == pytest.approx(0.08)
    assert core.channel.geometry.in_water


def test_euler_to_quaternion_matches_a_yaw_rotation() -> None:
    w, x, y, z = euler_to_quaternion(0.0, 0.0, math.pi / 2)
    assert (w, x, y, z) == pytest.approx((math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)))


def test_watched_frames_walks_several_frames_signed_and_v1() -> None:
    v = Vehicle()
    signed = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    signed.signing.secret_key = bytes(32)
    signed.signing.sign_outgoing = True
    gpi_signed = bytes(signed.global_position_int_encode(0, 1, 1, 0, 0, 0, 0, 0, 0)
                       .pack(signed))
    v1 = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    att_v1 = bytes(v1.attitude_encode(0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
                   .pack(v1, force_mavlink1=True))
    hb = v.heartbeat()
    datagram = hb + gpi_signed + att_v1 + hb
    frames = watched_frames(datagram)
    assert [m for _, _, m in frames] == [33, 30]
    s, e, _ = frames[0]
    assert datagram[s:e] == gpi_signed
    assert watched_frames(b"\x00garbage") == []
    assert watched_frames(gpi_signed[:-5]) == []  # truncated


def test_a_bad_crc_is_forwarded_but_not_believed() -> None:
    v = Vehicle()
    core = RelayCore("2g4", 1)
    core.from_vehicle(v.position(5.0, 0.0, 2.0), 0.0)
    bad = bytearray(v.position(5.0, 0.0, -2.0))
    bad[-1] ^= 0xFF
    core.from_vehicle(bytes(bad), 0.1)
    assert core.bad_frames == 1
    assert core.position is not None and core.position.down_m == pytest.approx(-2.0)
    got = core.poll(2.0)[0]
    assert bytes(bad) in got


def test_2g4_loses_everything_far_away_or_under_water_and_little_nearby() -> None:
    v = Vehicle()
    n = 300
    for where, expect in (((20.0, 0.0, 5.0), "most"), ((200.0, 0.0, 5.0), "none"),
                          ((5.0, 0.0, -1.0), "none"), ((5.0, 0.0, -0.3), "none")):
        core = RelayCore("2g4", 3, home=(HOME.lat_deg, HOME.lon_deg))
        core.from_vehicle(v.position(*where), 0.0)
        # (the channel recomputes its budget at most every 20 ms, so start after that)
        down, t = _offer(core, [v.heartbeat(i) for i in range(n)], 0.05, 0.01)
        up, _ = _offer(core, [v.heartbeat(i) for i in range(n)], t, 0.01, up=True)
        if expect == "most":
            assert len(down) > 0.95 * n and len(up) > 0.95 * n, where
        else:
            assert len(down) <= 1 and not up, where  # at most the position itself
            st = core.channel.stats("down")
            assert st.lost >= n


def test_40m_carries_at_depth_where_2g4_dies() -> None:
    v = Vehicle()
    core = RelayCore("40m", 3, home=(HOME.lat_deg, HOME.lon_deg))
    core.from_vehicle(v.position(10.0, 0.0, -2.0), 0.0)
    down, _ = _offer(core, [v.heartbeat(i) for i in range(100)], 0.1, 0.1)  # 9.6 kb/s: paced
    assert len(down) > 90


def test_delivery_in_order_with_latency_and_jitter() -> None:
    v = Vehicle()
    core = RelayCore("2g4", 5)
    core.from_vehicle(v.position(10.0, 0.0, 3.0), 0.0)
    frames = [v.heartbeat(i) for i in range(2000)]
    got, _ = _offer(core, frames, 0.01, 0.001)
    seqs = [m.custom_mode for m in _decode(got) if m.get_type() == "HEARTBEAT"]
    assert len(seqs) > 1900
    assert seqs == sorted(seqs)
    # nothing is delivered before its air time and latency
    core2 = RelayCore("2g4", 5)
    core2.from_vehicle(frames[0], 1.0)
    assert core2.poll(1.0 + core2.band.latency_s)[0] == []
    assert core2.next_event_s() > 1.0 + core2.band.latency_s


def test_same_seed_same_losses() -> None:
    v = Vehicle()

    def run(seed: int) -> list[bytes]:
        core = RelayCore("2g4", seed, home=(HOME.lat_deg, HOME.lon_deg))
        core.from_vehicle(v.position(76.0, 0.0, 5.0), 0.0)  # about 30 % PER
        frames = [Vehicle().heartbeat(i) for i in range(400)]
        return _offer(core, frames, 0.01, 0.005)[0]

    a, b, c = run(11), run(11), run(12)
    assert a == b
    assert 0.4 * 400 < len(a) < 0.95 * 400
    assert a != c


def test_radio_status_on_both_sides_each_second() -> None:
    core = RelayCore("2g4", 1, radio_status_interval_s=1.0)
    g, veh = core.poll(0.0)
    assert len(g) == len(veh) == 1
    msg = _decode(g)[0]
    assert msg.get_type() == "RADIO_STATUS" and msg.get_srcSystem() == SIK_SYSTEM_ID
    assert core.next_event_s() == pytest.approx(1.0)
    assert core.poll(0.5) == ([], [])
    assert len(core.poll(1.0)[0]) == 1


def test_ground_antenna_placement_changes_the_link() -> None:
    v = Vehicle()
    far = (150.0, 0.0, 5.0)
    near_antenna = RelayCore("2g4", 1, ground=GroundAntenna(140.0, 0.0, 2.0),
                             home=(HOME.lat_deg, HOME.lon_deg))
    near_antenna.from_vehicle(v.position(*far), 0.0)
    got, _ = _offer(near_antenna, [v.heartbeat(i) for i in range(100)], 0.01, 0.01)
    assert len(got) > 90


# -- endpoints and the command line -----------------------------------------------------------

def test_endpoint_strings() -> None:
    assert Endpoint.parse("udpin:127.0.0.1:14540") == Endpoint("udpin", "127.0.0.1", 14540)
    assert Endpoint.parse("udp:0.0.0.0:14550").mode == "udpin"
    assert Endpoint.parse("udpout:localhost:14550").mode == "udpout"
    for bad in ("tcp:127.0.0.1:5760", "udpin:127.0.0.1", "udpout:127.0.0.1:0",
                "udpin::5", "udpin:127.0.0.1:x"):
        with pytest.raises(EndpointError):
            Endpoint.parse(bad)


@pytest.mark.parametrize(("argv", "reason"), [
    (["relay", "--band", "5g", "--vehicle", "udpin:127.0.0.1:0", "--ground",
      "udpout:127.0.0.1:9"], "unknown band"),
    (["relay", "--band", "2g4", "--vehicle", "tcp:1:2", "--ground", "udpout:127.0.0.1:9"],
     "--vehicle"),
    (["relay", "--band", "2g4", "--vehicle", "udpin:127.0.0.1:0", "--ground", "udpout:h"],
     "--ground"),
    (["relay", "--band", "2g4", "--vehicle", "udpin:127.0.0.1:0", "--ground",
      "udpout:127.0.0.1:9", "--water", "lava"], "--water"),
    (["relay", "--band", "2g4", "--vehicle", "udpin:127.0.0.1:0", "--ground",
      "udpout:127.0.0.1:9", "--ground-antenna", "1,2"], "N,E,HEIGHT"),
    (["relay", "--band", "2g4", "--vehicle", "udpin:127.0.0.1:0", "--ground",
      "udpout:127.0.0.1:9", "--ground-antenna", "0,0,-1"], "height"),
    (["relay", "--band", "2g4", "--vehicle", "udpin:127.0.0.1:0", "--ground",
      "udpout:127.0.0.1:9", "--home", "95,0"], "latitude"),
    (["relay", "--band", "2g4", "--vehicle", "udpin:127.0.0.1:0", "--ground",
      "udpout:127.0.0.1:9", "--seed", "-1"], "--seed"),
    (["relay", "--band", "2g4"], "required"),
])
def test_relay_mistakes_are_one_line_and_exit_2(argv: list[str], reason: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert reason in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_a_port_in_use_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        assert main(["relay", "--band", "2g4", "--vehicle", f"udpin:127.0.0.1:{port}",
                     "--ground", "udpout:127.0.0.1:9"]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot listen" in err and len(err.splitlines()) == 1


# -- over real UDP ------------------------------------------------------------------------------

def _udp(timeout: float = 0.05) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(timeout)
    return s


def _drain(sock: socket.socket, seconds: float) -> list[tuple[bytes, tuple[str, int]]]:
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        with contextlib.suppress(TimeoutError):
            out.append(sock.recvfrom(65535))
    return out


@pytest.fixture
def relay_thread() -> Iterator[tuple[UdpRelay, socket.socket, socket.socket]]:
    """An in-process 2g4 relay on real sockets, running in a thread, between a synthetic
    vehicle socket and a ground socket."""
    vehicle, ground = _udp(), _udp()
    core = RelayCore("2g4", 1, home=(HOME.lat_deg, HOME.lon_deg))
    relay = UdpRelay(core, "udpin:127.0.0.1:0", f"udpout:127.0.0.1:{ground.getsockname()[1]}")
    th = threading.Thread(target=relay.run, daemon=True)
    th.start()
    try:
        yield relay, vehicle, ground
    finally:
        relay.stop()
        th.join(5)
        relay.close()
        vehicle.close()
        ground.close()


def test_relay_drops_2g4_traffic_while_the_vehicle_is_under_water(relay_thread) -> None:
    relay, vehicle, ground = relay_thread
    v = Vehicle()
    to_relay = relay.vehicle_address

    def phase(alt: float) -> tuple[int, int]:
        vehicle.sendto(v.position(10.0, 0.0, alt), to_relay)
        time.sleep(0.05)
        _drain(ground, 0.05)
        for i in range(60):
            vehicle.sendto(v.heartbeat(i), to_relay)
            time.sleep(0.002)
        got_down = _drain(ground, 0.3)
        relay_ground = got_down[0][1] if got_down else None
        ups = 0
        if relay_ground is not None:  # the ground answers where the relay sent from
            cmd = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
            for _ in range(40):
                ground.sendto(bytes(cmd.command_long_encode(
                    1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
                    .pack(cmd)), relay_ground)
                time.sleep(0.002)
            ups = len([d for d, _ in _drain(vehicle, 0.3)
                       if _decode([d])[0].get_type() == "COMMAND_LONG"])
        hbs = [d for d, _ in got_down if _decode([d])[0].get_type() == "HEARTBEAT"]
        return len(hbs), ups

    down, up = phase(3.0)  # flying 3 m up, 10 m out: the link is good
    assert down >= 55 and up >= 35, (down, up)
    ground_addr = relay.ground_address
    down, up = phase(-1.0)  # dived to 1 m: 2.4 GHz is dead both ways
    assert down == 0, down
    st = relay.core.channel.stats("down")
    assert st.lost >= 60
    # the ground's commands are lost on the way up too
    cmd = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    for _ in range(40):
        ground.sendto(bytes(cmd.command_long_encode(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                                    148, 0, 0, 0, 0, 0, 0).pack(cmd)),
                      ground_addr)
    assert [d for d, _ in _drain(vehicle, 0.3) if _decode([d])[0].get_type() ==
            "COMMAND_LONG"] == []
    assert relay.core.channel.stats("up").lost >= 40
    down, up = phase(0.5)  # back at the surface and up: the link returns
    assert down >= 55 and up >= 35, (down, up)


class RelayProcess:
    """``python -m link_models relay ...`` as a subprocess, its stderr read continuously."""

    def __init__(self, args: list[str]) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "link_models", "relay", *args],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True)
        assert self.proc.stderr is not None
        first = self.proc.stderr.readline()
        self.lines = [first]
        if "amphib-link relay: 2g4" not in first:
            self.stop()
            raise AssertionError("relay did not start: " + "".join(self.lines))
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()

    def _drain(self) -> None:
        assert self.proc.stderr is not None
        self.lines.extend(self.proc.stderr)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            code = self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait(10)
        if getattr(self, "_reader", None) is not None:
            self._reader.join(5)
        else:
            assert self.proc.stderr is not None
            self.lines.extend(self.proc.stderr)
        assert self.proc.stderr is not None
        self.proc.stderr.close()
        return code


def _retry(conn: mavutil.mavfile, send, kind: str, cond, tries: int = 10):
    """Send, wait for a ``kind`` message meeting ``cond``; resend on silence (the modelled
    link loses a few frames in bursts)."""
    for _ in range(tries):
        send()
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            msg = conn.recv_match(type=kind, blocking=True, timeout=0.2)
            if msg is not None and cond(msg):
                return msg
    return None


def test_sitl_through_the_relay_heartbeats_down_commands_and_params_up(tmp_path: Path) -> None:
    sitl = SitlProcess(tmp_path / "state", speedup=1.0)
    gport = free_udp_port()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gport}", source_system=255,
                                      source_component=190)
    # The SITL's wired endpoint (no link model of its own) sends to the relay's vehicle port.
    relay = RelayProcess(["--band", "2g4", "--vehicle",
                          f"udpin:127.0.0.1:{sitl.ground_port('wired')}", "--ground",
                          f"udpout:127.0.0.1:{gport}", "--seed", "4", "--radio-status"])
    try:
        with sitl:
            hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=30,
                                 condition="HEARTBEAT.get_srcSystem()==1")
            assert hb is not None and hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
            rs = conn.recv_match(type="RADIO_STATUS", blocking=True, timeout=5)
            assert rs is not None and rs.get_srcSystem() == SIK_SYSTEM_ID
            assert rs.rssi > rs.noise  # the vehicle is at home, next to the ground antenna
            conn.target_system, conn.target_component = 1, 1

            ver = _retry(conn, lambda: conn.mav.command_long_send(
                1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0),
                "AUTOPILOT_VERSION", lambda m: m.get_srcSystem() == 1)
            assert ver is not None
            param = _retry(conn, lambda: conn.mav.param_request_read_send(1, 1, b"SYSID_THISMAV",
                                                                          -1),
                           "PARAM_VALUE", lambda m: m.param_id == "SYSID_THISMAV")
            assert param is not None and param.param_value == 1.0
            gpi = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=5)
            assert gpi is not None
    finally:
        code = relay.stop()
        conn.close()
    assert code == 0
    summary = [ln for ln in relay.lines if "stopped;" in ln]
    assert summary, relay.lines
    stats = json.loads(summary[0].split("stopped; ", 1)[1])
    assert stats["vehicle_sysid"] == 1 and stats["positions"] > 0 and not stats["in_water"]
    assert stats["up"]["delivered"] >= 2 and stats["down"]["delivered"] > 10
    assert stats["ground_side"]["received"] >= 2 and stats["vehicle_side"]["sent"] >= 2
