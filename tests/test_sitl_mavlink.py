"""The SITL's MAVLink surface over real UDP: what it streams on each endpoint, and the
requests that change it (REQUEST_DATA_STREAM, SET_MESSAGE_INTERVAL, REQUEST_MESSAGE, TIMESYNC,
unknown commands, missions kept across a restart).

The SITL runs at 5x; rates are counted over seconds of the vehicle's own clock (the
``time_boot_ms`` of what it sends), so they read as a client at real time would see them."""

from __future__ import annotations

import time
from collections import Counter

import pytest
from pymavlink import mavutil

from firmware_sim.testing import SitlProcess
from protocols.base import Peer
from protocols.mission import MissionClient, MissionItem

M = mavutil.mavlink
STREAMED = {"HEARTBEAT", "SYS_STATUS", "ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
            "VFR_HUD", "GPS_RAW_INT", "BATTERY_STATUS", "EXTENDED_SYS_STATE",
            "SCALED_PRESSURE2", "MISSION_CURRENT", "NAMED_VALUE_INT", "SYSTEM_TIME"}


SPEEDUP = 5.0


@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    with SitlProcess(tmp_path_factory.mktemp("state"), speedup=SPEEDUP) as proc:
        yield proc


def _connect(sitl: SitlProcess, link: str) -> mavutil.mavfile:
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{sitl.ground_port(link)}",
                                      source_system=255, source_component=190)
    assert conn.wait_heartbeat(timeout=30) is not None
    return conn


def _collect(conn, seconds: float) -> list:
    """What arrives over ``seconds`` of the vehicle's clock (from the first message with a
    time_boot_ms on); a wall-clock bound only against a vehicle that stopped."""
    out: list = []
    start = end = None
    deadline = time.monotonic() + 10.0 + 2.0 * seconds
    while time.monotonic() < deadline:
        msg = conn.recv_match(blocking=True, timeout=0.2)
        if msg is None or msg.get_type() == "BAD_DATA":
            continue
        boot = getattr(msg, "time_boot_ms", None) if msg.get_srcSystem() == 1 else None
        if boot is not None:
            start = boot if start is None else start
            end = boot
            if end - start >= seconds * 1000.0:
                return out
        out.append(msg)
    raise TimeoutError(f"the vehicle's clock did not advance {seconds} s")


def test_every_message_of_the_contract_streams_on_the_wired_link(sitl):
    conn = _connect(sitl, "wired")
    msgs = _collect(conn, 3.0)
    kinds = {m.get_type() for m in msgs}
    assert kinds >= STREAMED, STREAMED - kinds
    hb = next(m for m in msgs if m.get_type() == "HEARTBEAT")
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert mavutil.mode_string_v10(hb) == "STABILIZE"
    assert {m.id for m in msgs if m.get_type() == "BATTERY_STATUS"} == {0, 1}
    medium = [m for m in msgs if m.get_type() == "NAMED_VALUE_INT" and m.name == "MEDIUM"]
    assert medium and medium[-1].value == 3  # GROUND: standing at home
    ext = [m for m in msgs if m.get_type() == "EXTENDED_SYS_STATE"][-1]
    assert ext.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    conn.close()


def test_each_endpoint_has_its_own_rates(sitl):
    rates = {}
    for link in ("wired", "2g4", "40m"):
        conn = _connect(sitl, link)
        counts = Counter(m.get_type() for m in _collect(conn, 4.0))
        rates[link] = counts["ATTITUDE"] / 4.0
        conn.close()
    assert rates["wired"] > 15.0
    assert 2.0 < rates["2g4"] < 6.0
    assert 0.5 <= rates["40m"] < 2.0  # thinned for the 40 MHz link's bandwidth


def test_set_message_interval_and_request_message(sitl):
    conn = _connect(sitl, "2g4")
    conn.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                               M.MAVLINK_MSG_ID_ATTITUDE, 100_000, 0, 0, 0, 0, 0)
    ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
    assert ack.result == M.MAV_RESULT_ACCEPTED and ack.target_system == 255
    _collect(conn, 0.5)
    fast = Counter(m.get_type() for m in _collect(conn, 3.0))["ATTITUDE"] / 3.0
    assert fast > 8.0
    conn.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                               M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    ver = conn.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=5)
    assert ver is not None
    for bit in (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT, M.MAV_PROTOCOL_CAPABILITY_MAVLINK2):
        assert ver.capabilities & bit
    conn.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                               M.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0)  # back to default
    conn.close()


def test_request_data_stream_stops_a_group(sitl):
    conn = _connect(sitl, "wired")
    conn.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 0, 0)
    _collect(conn, 0.5)
    assert "ATTITUDE" not in {m.get_type() for m in _collect(conn, 1.5)}
    conn.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 10, 1)
    assert Counter(m.get_type() for m in _collect(conn, 2.0))["ATTITUDE"] >= 12
    conn.close()


def test_timesync_and_unknown_commands(sitl):
    conn = _connect(sitl, "wired")
    conn.mav.timesync_send(0, 123456789)
    sync = conn.recv_match(type="TIMESYNC", blocking=True, timeout=5,
                           condition="TIMESYNC.ts1==123456789")
    assert sync is not None and sync.tc1 > 0
    conn.mav.command_long_send(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0)
    got = _collect(conn, 2.0)  # the reason (STATUSTEXT) and the ACK, in either order
    ack = next(m for m in got if m.get_type() == "COMMAND_ACK" and m.command == 31999)
    assert ack.result == M.MAV_RESULT_UNSUPPORTED
    assert any(m.get_type() == "STATUSTEXT" and "not supported" in m.text for m in got)
    conn.mav.command_long_send(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, float("nan"))
    ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=5,
                          condition=f"COMMAND_ACK.command=={M.MAV_CMD_NAV_TAKEOFF}")
    assert ack.result == M.MAV_RESULT_DENIED
    conn.close()


def _mission_transfer(conn, client: MissionClient, msgs: list) -> None:
    for msg in msgs:
        conn.mav.send(msg)
    deadline = time.monotonic() + 30
    while client.result is None and time.monotonic() < deadline:
        msg = conn.recv_match(blocking=True, timeout=0.1)
        out = client.tick(time.monotonic()) if msg is None else client.receive(msg,
                                                                               time.monotonic())
        for m in out:
            conn.mav.send(m)
    assert client.result is not None and client.result.ok, client.result


def test_the_mission_survives_a_restart(tmp_path):
    items = [MissionItem(seq=i, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                         command=M.MAV_CMD_NAV_WAYPOINT if i != 1 else M.MAV_CMD_NAV_TAKEOFF,
                         x=517463000 - 100 * i, y=-12585000, z=5.0) for i in range(5)]
    with SitlProcess(tmp_path / "state", speedup=SPEEDUP) as sitl:
        conn = _connect(sitl, "wired")
        client = MissionClient(Peer(1, 1), Peer(255, 190))
        _mission_transfer(conn, client, client.start_upload(items, time.monotonic()))
        conn.close()
    with SitlProcess(tmp_path / "state", speedup=SPEEDUP) as sitl:
        conn = _connect(sitl, "wired")
        client = MissionClient(Peer(1, 1), Peer(255, 190))
        _mission_transfer(conn, client, client.start_download(time.monotonic()))
        assert list(client.result.items) == items
        conn.close()


def test_radio_endpoints_go_through_their_band_and_report_radio_status(sitl):
    """The 2g4 and 40m endpoints pass through the link models: each ground radio reports
    RADIO_STATUS as a SiK radio does (its own system id); the wired link has no radio."""
    for link in ("2g4", "40m"):
        conn = _connect(sitl, link)
        got = [m for m in _collect(conn, 3.0) if m.get_type() == "RADIO_STATUS"]
        assert got, link
        assert got[-1].get_srcSystem() != 1  # the radio, not the autopilot
        assert got[-1].rssi > 0 and got[-1].txbuf <= 100
        conn.close()
    conn = _connect(sitl, "wired")
    assert not [m for m in _collect(conn, 2.0) if m.get_type() == "RADIO_STATUS"]
    conn.close()
