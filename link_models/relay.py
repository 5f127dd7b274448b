"""The sans-IO core of ``amphib-link relay``: one band's link model between any MAVLink vehicle
and any ground station, with the geometry taken from the vehicle's own telemetry.

Datagrams and time go in; what to send to each side comes out. Nothing here opens a socket or
reads a clock (``link_models.relay_udp`` does, around this core):

    core = RelayCore("2g4", rng=1)
    core.from_vehicle(datagram, now)        # vehicle → ground, through the downlink
    core.from_ground(datagram, now)         # ground → vehicle, through the uplink
    to_ground, to_vehicle = core.poll(now)  # what fell due by now (and RADIO_STATUS)
    core.next_event_s()                     # when to poll next (inf: nothing pending)

Geometry: the relay watches the vehicle's datagrams for ``GLOBAL_POSITION_INT`` (decoded with
the project's pymavlink dialect, CRC checked) from the first system that sends one. Home is
the ``home`` given or else that first position's latitude and longitude; the water surface is
home's altitude, so ``relative_alt`` < 0 is depth (the ArduSub convention this vehicle follows;
docs/design.md). North and east come from the local flat earth of ``world.geo``; the
attitude from ``ATTITUDE`` (decoded at most every ``attitude_interval_s``) turns the band's
antenna offset into the antenna's position, as in the SITL. Until the first position the
channel keeps its default geometry (the vehicle on the slipway at home).

The relay is transparent: every datagram is offered to the channel as it came (several frames
in one datagram stay one datagram on the air), non-MAVLink bytes included; a frame that fails
its CRC is forwarded and just not used for the geometry.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from link_models import rf
from link_models.bands import Band
from link_models.budget import GroundAntenna
from link_models.channel import BandChannel
from protocols.base import mavlink
from world.fluids import Fluid
from world.geo import Home

MSG_ATTITUDE = 30
MSG_GLOBAL_POSITION_INT = 33
_WATCHED = (MSG_ATTITUDE, MSG_GLOBAL_POSITION_INT)
_V1, _V2 = 0xFE, 0xFD
# Header bytes before the payload plus the CRC, per version; a signed v2 frame has 13 more.
_V1_FRAME_EXTRA, _V2_FRAME_EXTRA, _SIGNATURE = 8, 12, 13


@dataclass(frozen=True)
class VehiclePosition:
    """What the relay last learned about the vehicle: NED metres from home (z > 0 is depth)."""

    north_m: float
    east_m: float
    down_m: float
    sysid: int
    time_s: float


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float,
                                                                          float]:
    """Body → NED quaternion (w, x, y, z) of ZYX Euler angles (rad), as ATTITUDE gives them."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def watched_frames(datagram: bytes) -> list[tuple[int, int, int]]:
    """(start, end, msgid) of each ATTITUDE / GLOBAL_POSITION_INT frame in a datagram, read
    from the MAVLink v1/v2 headers alone (cheap: most datagrams hold neither). Stops at the
    first byte that does not start a frame."""
    out: list[tuple[int, int, int]] = []
    i, n = 0, len(datagram)
    while i + 6 <= n:
        magic = datagram[i]
        if magic == _V2:
            if i + 10 > n:
                break
            end = i + datagram[i + 1] + _V2_FRAME_EXTRA + (
                _SIGNATURE if datagram[i + 2] & 1 else 0)
            msgid = datagram[i + 7] | datagram[i + 8] << 8 | datagram[i + 9] << 16
        elif magic == _V1:
            end = i + datagram[i + 1] + _V1_FRAME_EXTRA
            msgid = datagram[i + 5]
        else:
            break
        if end > n:
            break
        if msgid in _WATCHED:
            out.append((i, end, msgid))
        i = end
    return out


class RelayCore:
    """One band's channel between a vehicle and a ground station, fed by the vehicle's own
    position.

    ``band``: ``"2g4"``, ``"40m"`` or a ``Band``; ``rng``: a seed or generator (the same seed
    and the same datagrams at the same times give the same losses); ``water``: the fluid the
    vehicle swims in; ``ground``: the ground antenna (NED m from home and height above the
    water); ``home``: (lat, lon) degrees of home, or None to take the first position's;
    ``radio_status_interval_s``: each SiK-like radio injects RADIO_STATUS into its own host's
    stream at this interval (None: off).
    """

    def __init__(self, band: Band | str, rng: np.random.Generator | int | None = None, *,
                 water: str | Fluid | rf.Dielectric = "fresh",
                 ground: GroundAntenna | None = None,
                 home: tuple[float, float] | None = None,
                 radio_status_interval_s: float | None = None,
                 attitude_interval_s: float = 0.02) -> None:
        self.channel = BandChannel(band, rng, water=water, ground=ground,
                                   radio_status_interval_s=radio_status_interval_s)
        self.band = self.channel.band
        self.home: Home | None = None if home is None else Home(home[0], home[1], 0.0)
        self.vehicle_sysid: int | None = None
        self.position: VehiclePosition | None = None
        self.attitude_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
        self.attitude_interval_s = attitude_interval_s
        self.bad_frames = 0  # watched frames that failed to decode (CRC, length)
        self.positions = 0  # GLOBAL_POSITION_INT used for the geometry
        self._next_attitude = -math.inf
        self._status_interval = radio_status_interval_s
        self._next_status = 0.0
        self._mav = mavlink.MAVLink(None)
        self._to_ground: list[bytes] = []
        self._to_vehicle: list[bytes] = []
        self._downlink: Callable[[bytes, float], list[bytes]] = self.channel.downlink
        self._uplink: Callable[[bytes, float], list[bytes]] = self.channel.uplink

    # -- traffic -----------------------------------------------------------------------------
    def from_vehicle(self, datagram: bytes, now: float) -> None:
        """A datagram the vehicle sent: learn from it, then put it on the downlink."""
        if datagram and (datagram[0] == _V2 or datagram[0] == _V1):
            frames = watched_frames(datagram)
            if frames:
                self._learn(datagram, frames, now)
        out = self._downlink(datagram, now)
        if out:
            self._to_ground.extend(out)

    def from_ground(self, datagram: bytes, now: float) -> None:
        """A datagram the ground station sent: put it on the uplink."""
        out = self._uplink(datagram, now)
        if out:
            self._to_vehicle.extend(out)

    def poll(self, now: float) -> tuple[list[bytes], list[bytes]]:
        """What falls due by ``now``: (to the ground, to the vehicle), in delivery order, with
        each radio's RADIO_STATUS when one is due."""
        to_ground, to_vehicle = self.channel.tick(now)
        if self._to_ground:
            to_ground[:0] = self._to_ground
            self._to_ground = []
        if self._to_vehicle:
            to_vehicle[:0] = self._to_vehicle
            self._to_vehicle = []
        if self._status_interval is not None and now >= self._next_status:
            # The channel's own rule (tick emitted them just now): mirrored for next_event_s.
            self._next_status = max(self._next_status + self._status_interval, now)
        return to_ground, to_vehicle

    def next_event_s(self) -> float:
        """When ``poll`` next has something to give (inf when nothing is pending)."""
        t = self.channel.next_delivery_s()
        if self._to_ground or self._to_vehicle:
            t = -math.inf
        if self._status_interval is not None and self._next_status < t:
            t = self._next_status
        return t

    # -- geometry ----------------------------------------------------------------------------
    def _learn(self, datagram: bytes, frames: list[tuple[int, int, int]], now: float) -> None:
        for start, end, msgid in frames:
            if msgid == MSG_ATTITUDE and now < self._next_attitude:
                continue
            try:
                msg = self._mav.decode(bytearray(datagram[start:end]))
            except (mavlink.MAVError, ValueError, TypeError, IndexError):
                self.bad_frames += 1
                continue
            sysid = msg.get_srcSystem()
            if msgid == MSG_GLOBAL_POSITION_INT:
                if self.vehicle_sysid is None and (msg.lat or msg.lon):
                    self.vehicle_sysid = sysid
                if sysid == self.vehicle_sysid:
                    self._position(msg, sysid, now)
            elif sysid == self.vehicle_sysid or self.vehicle_sysid is None:
                self._next_attitude = now + self.attitude_interval_s
                self.attitude_wxyz = euler_to_quaternion(msg.roll, msg.pitch, msg.yaw)

    def _position(self, msg: Any, sysid: int, now: float) -> None:
        if not (msg.lat or msg.lon):
            return  # no position yet (0, 0 is "unknown" in GLOBAL_POSITION_INT)
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        if self.home is None:
            try:
                self.home = Home(lat, lon, 0.0)
            except ValueError:
                self.bad_frames += 1
                return
        north, east, _ = self.home.geodetic_to_ned(lat, lon, 0.0)
        down = -msg.relative_alt * 1e-3
        self.position = VehiclePosition(north, east, down, sysid, now)
        self.positions += 1
        self.channel.update_pose((north, east, down), self.attitude_wxyz, now=now)

    # -- what others read --------------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        """Counters per direction, the vehicle's last position and the home used (JSON-ready)."""
        p = self.position
        g = self.channel.geometry
        return {"band": self.band.name,
                "down": self.channel.stats("down").as_dict(),
                "up": self.channel.stats("up").as_dict(),
                "vehicle_sysid": self.vehicle_sysid,
                "positions": self.positions, "bad_frames": self.bad_frames,
                "home": None if self.home is None else [self.home.lat_deg, self.home.lon_deg],
                "position_ned_m": None if p is None else [p.north_m, p.east_m, p.down_m],
                "antenna_ned_m": list(g.antenna_ned_m), "in_water": g.in_water}


__all__ = ["MSG_ATTITUDE", "MSG_GLOBAL_POSITION_INT", "RelayCore", "VehiclePosition",
           "euler_to_quaternion", "watched_frames"]
