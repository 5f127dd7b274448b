"""Fly the SITL with nothing but pymavlink: arm, take off, go to a point, upload a 10-item
mission, start it, follow it to the end and land.

    python examples/pymavlink_mission.py udpin:127.0.0.1:14540

Exits 0 when the mission ran to its end and the vehicle landed; non-zero with the reason.
"""

from __future__ import annotations

import math
import sys
import time

from pymavlink import mavutil

WIRED = "udpin:127.0.0.1:14540"
TIMEOUT_S = 300.0


_last_beat = 0.0


def beat(conn) -> None:
    """Our GCS heartbeat once a second (wall clock), as every ground station: a SITL sped up
    counts our silence in our own heartbeat periods (docs/time.md), so no faster is needed."""
    global _last_beat
    if time.monotonic() - _last_beat >= 1.0:
        conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        _last_beat = time.monotonic()


def wait(conn, kind, cond=lambda m: True, timeout: float = 30.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        beat(conn)
        msg = conn.recv_match(type=kind, blocking=True, timeout=0.5)
        if msg is not None and cond(msg):
            return msg
    raise TimeoutError(f"no {kind} within {timeout:.0f} s")


def command(conn, cmd: int, *params: float, timeout: float = 10.0) -> None:
    p = list(params) + [0.0] * (7 - len(params))
    for attempt in range(3):
        conn.mav.command_long_send(conn.target_system, conn.target_component, cmd, attempt, *p)
        try:
            ack = wait(conn, "COMMAND_ACK", lambda m: m.command == cmd, timeout / 3)
        except TimeoutError:
            continue
        if ack.result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
            raise RuntimeError(f"command {cmd} refused: result {ack.result}")
        return
    raise TimeoutError(f"command {cmd}: no COMMAND_ACK")


def set_mode(conn, mode: int) -> None:
    command(conn, mavutil.mavlink.MAV_CMD_DO_SET_MODE,
            mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
    wait(conn, "HEARTBEAT", lambda m: m.custom_mode == mode, 10.0)


def mission_items(conn, home_lat: float, home_lon: float) -> list:
    """Home, takeoff, a square of waypoints over land, and a landing back home."""
    m = mavutil.mavlink
    frame = m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    deg_n = 1.0 / 111_111.0
    deg_e = deg_n / math.cos(math.radians(home_lat))
    legs = [(0, 0, 6), (-5, 0, 6), (-5, 5, 6), (-10, 5, 7), (-10, -5, 7), (-5, -5, 6),
            (-3, 0, 5)]
    items = [(m.MAV_CMD_NAV_WAYPOINT, 0, 0, 0)]  # 0: home
    items.append((m.MAV_CMD_NAV_TAKEOFF, 0, 0, 5))
    items += [(m.MAV_CMD_NAV_WAYPOINT, n, e, alt) for n, e, alt in legs]
    items.append((m.MAV_CMD_NAV_LAND, 0, 0, 0))
    out = []
    for seq, (cmd, n, e, alt) in enumerate(items):
        lat = home_lat + n * deg_n
        lon = home_lon + e * deg_e
        out.append(m.MAVLink_mission_item_int_message(
            conn.target_system, conn.target_component, seq, frame, cmd, 0, 1,
            0, 1.0 if cmd == m.MAV_CMD_NAV_WAYPOINT else 0, 0, math.nan,
            round(lat * 1e7), round(lon * 1e7), alt))
    return out


def upload(conn, items: list) -> None:
    m = mavutil.mavlink
    conn.mav.mission_count_send(conn.target_system, conn.target_component, len(items))
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        beat(conn)
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                              blocking=True, timeout=1.0)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ACK":
            if msg.type != m.MAV_MISSION_ACCEPTED:
                raise RuntimeError(f"mission refused: {msg.type}")
            return
        conn.mav.send(items[msg.seq])
    raise TimeoutError("mission upload did not finish")


def main(url: str = WIRED) -> int:
    conn = mavutil.mavlink_connection(url, source_system=255, source_component=190)
    hb = conn.wait_heartbeat(timeout=30)
    if hb is None:
        print("no heartbeat", file=sys.stderr)
        return 1
    beat(conn)
    pos = wait(conn, "GLOBAL_POSITION_INT", timeout=30)
    home_lat, home_lon = pos.lat / 1e7, pos.lon / 1e7
    wait(conn, "GPS_RAW_INT", lambda m: m.fix_type >= 3, 60)

    set_mode(conn, 4)  # GUIDED
    command(conn, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    command(conn, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)
    wait(conn, "GLOBAL_POSITION_INT", lambda m: m.relative_alt > 4500, 60)
    print("took off")
    target_lat = home_lat - 5.0 / 111_111.0
    conn.mav.command_int_send(conn.target_system, conn.target_component,
                              mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                              mavutil.mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, math.nan,
                              round(target_lat * 1e7), round(home_lon * 1e7), 5.0)
    ack = wait(conn, "COMMAND_ACK", lambda m: m.command == mavutil.mavlink.MAV_CMD_DO_REPOSITION)
    if ack.result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        raise RuntimeError(f"reposition refused: result {ack.result}")
    wait(conn, "GLOBAL_POSITION_INT", lambda m: abs(m.lat / 1e7 - target_lat) * 111_111 < 1.0,
         60)
    print("reached the point")

    items = mission_items(conn, home_lat, home_lon)
    upload(conn, items)
    print(f"uploaded {len(items)} items")
    set_mode(conn, 3)  # AUTO
    last = len(items) - 1
    reached = set()
    deadline = time.monotonic() + TIMEOUT_S
    while last not in reached and time.monotonic() < deadline:
        beat(conn)
        msg = conn.recv_match(type="MISSION_ITEM_REACHED", blocking=True, timeout=1.0)
        if msg is not None and msg.seq not in reached:
            reached.add(msg.seq)
            print(f"reached item {msg.seq}")
    if last not in reached:
        print("mission did not finish", file=sys.stderr)
        return 1
    wait(conn, "EXTENDED_SYS_STATE",
         lambda m: m.landed_state == mavutil.mavlink.MAV_LANDED_STATE_ON_GROUND, 60)
    print("landed")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:2]))
