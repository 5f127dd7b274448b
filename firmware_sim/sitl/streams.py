"""Telemetry stream rates per endpoint, and the requests that change them (sans-IO).

Each endpoint has its own rates, as ArduPilot's SRn_ parameters give each serial port its own:
the wired link gets everything fast, the 2.4 GHz radio ArduPilot-like telemetry-radio rates, and
the 40 MHz link a thinned set that fits its bandwidth. REQUEST_DATA_STREAM groups follow
ArduPilot's; MAV_CMD_SET_MESSAGE_INTERVAL sets one message's interval.

Each link has a shortest interval per message (``min_interval_s``), so that a request cannot
choke it: one message may take at most ``STREAM_AIR_SHARE`` of a radio's air time (its signed
frame's air time at the band's bit rate, per ``link_models.bands``), and never more than
``MAX_RATE_HZ`` anywhere. On the 40 MHz link, the only one that works under water, ATTITUDE
(53 bytes signed, 54 ms of air at 9.6 kb/s) can be had every 0.54 s at most; at the 50 Hz
allowed on the wire it would need 2.7 s of air per second. A request below the minimum is
refused with the reason (``set_interval`` returns it), not clamped.
"""

from __future__ import annotations

import math
from functools import cache

from protocols.base import mavlink

M = mavlink

# Rates in Hz by link profile.
PROFILES: dict[str, dict[int, float]] = {
    "wired": {
        M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        M.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
        M.MAVLINK_MSG_ID_ATTITUDE: 20.0,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
        M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
        M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
        M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
        M.MAVLINK_MSG_ID_SCALED_PRESSURE2: 2.0,
        M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
        M.MAVLINK_MSG_ID_NAMED_VALUE_INT: 1.0,
        M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
        M.MAVLINK_MSG_ID_HOME_POSITION: 0.2,
    },
    "2g4": {
        M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
        M.MAVLINK_MSG_ID_ATTITUDE: 4.0,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 2.0,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 2.0,
        M.MAVLINK_MSG_ID_VFR_HUD: 2.0,
        M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
        M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
        M.MAVLINK_MSG_ID_SCALED_PRESSURE2: 1.0,
        M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
        M.MAVLINK_MSG_ID_NAMED_VALUE_INT: 1.0,
        M.MAVLINK_MSG_ID_SYSTEM_TIME: 0.2,
        M.MAVLINK_MSG_ID_HOME_POSITION: 0.1,
    },
    "40m": {
        M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        M.MAVLINK_MSG_ID_SYS_STATUS: 0.5,
        M.MAVLINK_MSG_ID_ATTITUDE: 1.0,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1.0,
        M.MAVLINK_MSG_ID_VFR_HUD: 0.5,
        M.MAVLINK_MSG_ID_GPS_RAW_INT: 0.2,
        M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.2,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 0.5,
        M.MAVLINK_MSG_ID_SCALED_PRESSURE2: 1.0,
        M.MAVLINK_MSG_ID_MISSION_CURRENT: 0.5,
        M.MAVLINK_MSG_ID_NAMED_VALUE_INT: 1.0,
    },
}

# REQUEST_DATA_STREAM stream id -> the messages it governs (ArduPilot's grouping).
DATA_STREAMS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: (M.MAVLINK_MSG_ID_SCALED_PRESSURE2,),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS,
                                        M.MAVLINK_MSG_ID_GPS_RAW_INT,
                                        M.MAVLINK_MSG_ID_MISSION_CURRENT),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                 M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_SYSTEM_TIME,
                               M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                               M.MAVLINK_MSG_ID_NAMED_VALUE_INT),
}
DATA_STREAMS[M.MAV_DATA_STREAM_ALL] = tuple(sorted({m for ms in DATA_STREAMS.values()
                                                    for m in ms}))

# Messages the vehicle can stream at all (others are refused by SET_MESSAGE_INTERVAL).
STREAMABLE: frozenset[int] = frozenset(PROFILES["wired"]) | {M.MAVLINK_MSG_ID_RADIO_STATUS}

MAX_RATE_HZ = 50.0  # half the vehicle's 100 Hz link service: the fastest anything streams
STREAM_AIR_SHARE = 0.1  # one message stream may take at most this share of a radio's air time
_SIGNED_FRAME_OVERHEAD = 12 + 13  # MAVLink 2 header and CRC, signature


@cache
def min_interval_s(link: str, msg_id: int) -> float:
    """The shortest interval ``msg_id`` may stream at on ``link`` (module docstring)."""
    floor = 1.0 / MAX_RATE_HZ
    if link == "wired":
        return floor
    from link_models.bands import band

    msg_type = M.mavlink_map.get(msg_id)
    payload = msg_type.unpacker.size if msg_type is not None else 255
    airtime = band(link).airtime_s(payload + _SIGNED_FRAME_OVERHEAD)
    return max(floor, airtime / STREAM_AIR_SHARE)


class IntervalRefusedError(ValueError):
    """A requested interval a link cannot carry; the message says why."""


class StreamSchedule:
    """Which messages are due on one endpoint, at what intervals."""

    def __init__(self, profile: str, now: float = 0.0) -> None:
        self.link = profile
        self._defaults = {m: 1.0 / hz for m, hz in PROFILES[profile].items()}
        self._interval: dict[int, float] = dict(self._defaults)
        # Stagger first sends so every message does not leave in the same instant.
        self._next: dict[int, float] = {m: now + (i % 10) * 0.01
                                        for i, m in enumerate(self._interval)}

    def interval_s(self, msg_id: int) -> float | None:
        """Current interval (s) for ``msg_id``; None when not streamed."""
        return self._interval.get(msg_id)

    def set_interval(self, msg_id: int, interval_s: float | None, now: float) -> bool:
        """Stream ``msg_id`` every ``interval_s`` (None stops it). False if not streamable;
        ``IntervalRefusedError`` below the link's minimum (``min_interval_s``)."""
        if msg_id not in STREAMABLE:
            return False
        if interval_s is None:
            self._interval.pop(msg_id, None)
            self._next.pop(msg_id, None)
            return True
        self.check_interval(msg_id, interval_s)
        self._interval[msg_id] = interval_s
        self._next[msg_id] = now
        return True

    def check_interval(self, msg_id: int, interval_s: float) -> None:
        """``IntervalRefusedError`` if ``msg_id`` cannot stream every ``interval_s`` here."""
        shortest = min_interval_s(self.link, msg_id)
        if not interval_s >= shortest - 1e-9:
            msg_type = M.mavlink_map.get(msg_id)
            name = msg_type.msgname if msg_type is not None else f"message {msg_id}"
            # Short: the reason travels in a 50-character STATUSTEXT.
            raise IntervalRefusedError(f"{name} on {self.link}: {shortest:.3g} s at least")

    def reset(self, msg_id: int, now: float) -> bool:
        """Back to this endpoint's default rate (MAV_CMD_SET_MESSAGE_INTERVAL with 0)."""
        default = self._defaults.get(msg_id)
        if default is None:
            return self.set_interval(msg_id, None, now)
        return self.set_interval(msg_id, default, now)

    def request_data_stream(self, stream_id: int, rate_hz: float, start: bool, now: float
                            ) -> str | None:
        """REQUEST_DATA_STREAM: set (or stop) every message of the group. A message the rate
        is too fast for keeps its interval; the first such refusal is returned (it has no ACK
        to travel in: the caller tells it in a STATUSTEXT)."""
        refusal = None
        for msg_id in DATA_STREAMS.get(stream_id, ()):
            if start and rate_hz > 0 and math.isfinite(rate_hz):
                try:
                    self.set_interval(msg_id, 1.0 / rate_hz, now)
                except IntervalRefusedError as exc:
                    refusal = refusal or str(exc)
            elif msg_id != M.MAVLINK_MSG_ID_HEARTBEAT:
                self.set_interval(msg_id, None, now)
        return refusal

    def due(self, now: float) -> list[int]:
        """The messages due at ``now``; each is then rescheduled one interval on."""
        out = []
        for msg_id, nxt in self._next.items():
            if now + 1e-9 >= nxt:
                out.append(msg_id)
                interval = self._interval[msg_id]
                # Skip missed slots after a stall rather than bursting to catch up.
                self._next[msg_id] = max(nxt + interval, now)
        return out
