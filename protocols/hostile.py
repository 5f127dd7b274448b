"""Hostile MAVLink for tests: frames a correct vehicle must refuse or ignore, and the ways
they arrive broken. A testing helper shipped with the API (as ``protocols.testing``), so a
user's suite can flood its own vehicle the way this project's does.

``refusable_frames(rng)`` gives well-formed, valid-CRC MAVLink 2 frames, each of a message type
the vehicle handles, each carrying something the vehicle must not act on: NaN, infinite or
out-of-range fields, unknown command numbers, items of an upload nobody started, or a target
system other than the vehicle's. None of them is a legitimate request (an unsigned vehicle
must obey a well-formed LAND from anyone, so there are none of those). ``mutate`` breaks a
frame as a radio or an attacker does: flipped bits, a cut, random bytes behind a start marker,
frames glued together with junk.
"""

from __future__ import annotations

import math
import random

from protocols.base import mavlink

M = mavlink
_ODD = (math.nan, math.inf, -math.inf)
# Commands the vehicle handles, each with the parameter whose NaN it must refuse (1-7).
_NEEDS = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: 1, M.MAV_CMD_NAV_TAKEOFF: 7, M.MAV_CMD_DO_SET_MODE: 2,
    M.MAV_CMD_DO_REPOSITION: 5, M.MAV_CMD_DO_CHANGE_SPEED: 2,
    M.MAV_CMD_DO_SET_MISSION_CURRENT: 1, M.MAV_CMD_SET_MESSAGE_INTERVAL: 1,
    M.MAV_CMD_REQUEST_MESSAGE: 1, M.MAV_CMD_DO_FENCE_ENABLE: 1,
}


def _command_frames(rng: random.Random, sysid: int) -> list[mavlink.MAVLink_message]:
    out: list[mavlink.MAVLink_message] = []
    for cmd, needed in _NEEDS.items():
        params = [rng.uniform(-1e3, 1e3) for _ in range(7)]
        params[needed - 1] = rng.choice(_ODD)
        out.append(M.MAVLink_command_long_message(sysid, 1, cmd, rng.randrange(256), *params))
    # Commands nobody defines, and real ones addressed to another vehicle.
    for cmd in (0, 9999, 65535, rng.randrange(40000, 65535)):
        out.append(M.MAVLink_command_long_message(sysid, 1, cmd, 0, *[1.0] * 7))
    for cmd in (M.MAV_CMD_NAV_LAND, M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE):
        out.append(M.MAVLink_command_long_message(sysid + 1, 1, cmd, 0, 0.0, 21196.0, 0, 0, 0,
                                                  0, 0))
    out.append(M.MAVLink_command_int_message(
        sysid, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1.0, 0,
        0, 0, 2**31 - 1, -2**31, math.inf))
    return out


def _other_frames(rng: random.Random, sysid: int) -> list[mavlink.MAVLink_message]:
    other = sysid + 1
    big = (1e38, -1e38)
    return [
        M.MAVLink_param_set_message(sysid, 1, b"FS_GCS_TIMEOUT", rng.choice(_ODD), 9),
        M.MAVLink_param_set_message(sysid, 1, b"WPNAV_SPEED", rng.choice(big), 9),
        M.MAVLink_param_set_message(sysid, 1, b"NO_SUCH_PARAM", 1.0, 9),
        M.MAVLink_param_request_read_message(sysid, 1, b"", rng.randrange(5000, 32767)),
        M.MAVLink_mission_item_int_message(  # an item of an upload nobody started
            sysid, 1, rng.randrange(1, 65535), 6, 16, 0, 1, math.nan, 0, 0, 0, 2**31 - 1,
            -2**31, math.inf),
        M.MAVLink_mission_request_int_message(sysid, 1, rng.randrange(1000, 65535), 0),
        M.MAVLink_mission_set_current_message(sysid, 1, 65535),
        M.MAVLink_mission_clear_all_message(other, 1, 0),
        M.MAVLink_mission_ack_message(sysid, 1, rng.randrange(1, 16), 0),
        M.MAVLink_set_mode_message(other, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 9),
        M.MAVLink_set_mode_message(sysid, 0, rng.randrange(1000, 2**32)),
        M.MAVLink_manual_control_message(other, 0, 0, 1000, 0, 0),
        M.MAVLink_rc_channels_override_message(other, 1, *[1000] * 8),
        M.MAVLink_set_position_target_global_int_message(
            0, sysid, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0, 2**31 - 1, -2**31,
            *[rng.choice(_ODD) for _ in range(9)]),
        M.MAVLink_set_position_target_local_ned_message(
            0, sysid, 1, 200, 0, *[rng.choice(_ODD) for _ in range(11)]),
        M.MAVLink_timesync_message(rng.randrange(2**63), rng.randrange(1, 2**63)),
        M.MAVLink_file_transfer_protocol_message(0, sysid, 1, rng.randbytes(251)),
        M.MAVLink_request_data_stream_message(other, 1, 0, 65535, 1),
        M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0,
                                    0, 3),  # another vehicle's
    ]


def refusable_frames(rng: random.Random, sysid: int = 1, sender: tuple[int, int] = (255, 190),
                     copies: int = 4) -> list[bytes]:
    """Valid-CRC frames the vehicle ``sysid`` must refuse or ignore, packed as from
    ``sender`` (system, component); ``copies`` draws of each kind."""
    enc = M.MAVLink(None, srcSystem=sender[0], srcComponent=sender[1])
    frames: list[bytes] = []
    for _ in range(copies):
        for msg in _command_frames(rng, sysid) + _other_frames(rng, sysid):
            frames.append(bytes(msg.pack(enc)))
    return frames


def mutate(frame: bytes, rng: random.Random) -> bytes:
    """``frame`` broken one of five ways (one in five stays whole)."""
    kind = rng.randrange(5)
    data = bytearray(frame)
    if kind == 0:  # bit flips (the CRC rejects them)
        for _ in range(rng.randint(1, 4)):
            i = rng.randrange(len(data))
            data[i] ^= 1 << rng.randrange(8)
    elif kind == 1:  # cut short
        data = data[:rng.randrange(len(data))]
    elif kind == 2:  # random bytes behind a MAVLink 2 start marker
        data = bytearray([0xFD]) + bytearray(rng.randbytes(rng.randrange(1, 300)))
    elif kind == 3:  # several frames glued with junk
        data = data + bytearray(rng.randbytes(rng.randrange(20))) + data
    return bytes(data)
