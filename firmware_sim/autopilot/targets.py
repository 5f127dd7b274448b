"""Guided targets from MAVLink, checked before anything moves: the altitude frames of the
positional commands, and SET_POSITION_TARGET_GLOBAL_INT / _LOCAL_NED with their
``coordinate_frame`` and ``type_mask``. Pure: a message (or a command's fields) and what the
vehicle knows of itself give a ``GuidedTarget`` or a ``TargetError`` naming what is wrong.

Units and frames: positions are NED metres from home's horizontal position (the estimator's
origin) with altitude in metres above home (+ up; home's altitude is the water-surface datum,
so a negative altitude is a depth); velocities NED m/s; yaw radians from north, + clockwise;
yaw rate rad/s, + clockwise.

Altitude frames (COMMAND_INT and the global target): MAV_FRAME_GLOBAL(_INT) is AMSL,
MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT) above home. MAV_FRAME_GLOBAL_TERRAIN_ALT(_INT) is refused
(MAV_RESULT_FAILED, as ArduCopter answers when it has no terrain data): the autopilot carries
no terrain database (the world's terrain is the simulation's truth, which the autopilot never
reads). Any other frame is refused (DENIED).

The type mask (bits set = ignored), as ArduCopter's GUIDED reads it: position (bits 0-2),
velocity (3-5), acceleration (6-8), force (9), yaw (10), yaw rate (11). Position with or without
velocity, velocity alone, and yaw or yaw rate alone are flown; an acceleration of zero is what
the vehicle flies anyway and is taken as ignored, any other acceleration (and force) is refused,
since the cascade has no acceleration input. Where ArduCopter ignores a whole group when any of
its bits is set, a group partly set is refused here: x without y cannot be meant.

SET_POSITION_TARGET_LOCAL_NED frames (ArduCopter's four): MAV_FRAME_LOCAL_NED (from the origin),
MAV_FRAME_LOCAL_OFFSET_NED (position offset from the vehicle, NED), MAV_FRAME_BODY_NED and
MAV_FRAME_BODY_OFFSET_NED (position offset and velocity turned by the heading, yaw relative to
it; ArduCopter treats the two alike).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from protocols.base import mavlink
from world.geo import Home

__all__ = [
    "ALT_MAX_M",
    "AMSL_FRAMES",
    "DEPTH_MAX_M",
    "RELATIVE_FRAMES",
    "TERRAIN_FRAMES",
    "GuidedTarget",
    "TargetError",
    "altitude_above_home",
    "check_lat_lon",
    "command_lat_lon",
    "global_int_target",
    "local_ned_target",
]

M = mavlink
AMSL_FRAMES = frozenset({M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT})
RELATIVE_FRAMES = frozenset({M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
TERRAIN_FRAMES = frozenset({M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})
BODY_FRAMES = frozenset({M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED})
LOCAL_FRAMES = frozenset({M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED}) | BODY_FRAMES

# The altitude band of a flying target, above home: the takeoff command's ceiling, under the
# 120 m a small drone may fly in the open category (EU 2019/947) and far above anything the
# worlds hold (the default bridge deck is under 6 m). A target above it is a mistake (a frame
# mixed up: AMSL read as relative) or garbage (1e30), never a place to fly to.
ALT_MAX_M = 100.0
# The deepest target when AQUA_DEPTH_MAX is 0 (no limit set): that parameter's own maximum.
DEPTH_MAX_M = 100.0

_POS_BITS = (M.POSITION_TARGET_TYPEMASK_X_IGNORE | M.POSITION_TARGET_TYPEMASK_Y_IGNORE
             | M.POSITION_TARGET_TYPEMASK_Z_IGNORE)
_VEL_BITS = (M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE
             | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
_ACC_BITS = (M.POSITION_TARGET_TYPEMASK_AX_IGNORE | M.POSITION_TARGET_TYPEMASK_AY_IGNORE
             | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
_FORCE_BIT = M.POSITION_TARGET_TYPEMASK_FORCE_SET
_YAW_BIT = M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
_YAW_RATE_BIT = M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
_INT32_MAX = 2**31 - 1


class TargetError(ValueError):
    """A target refused; the message (at most 31 characters: the caller prefixes what was
    refused) says why, ``result`` is the MAV_RESULT a command answers with."""

    def __init__(self, reason: str, result: int = M.MAV_RESULT_DENIED) -> None:
        super().__init__(reason)
        self.result = result


@dataclass(frozen=True)
class GuidedTarget:
    """What a guided target asks for (the module docstring's units); None: not given.

    ``position``: (north, east, altitude above home); an altitude of NaN keeps the current
    height. ``velocity``: (north, east, down). ``yaw`` / ``yaw_rate``: heading or turn rate
    (both given: from ``yaw``, turning at ``yaw_rate``, as ArduCopter's angle-and-rate)."""

    position: tuple[float, float, float] | None = None
    velocity: tuple[float, float, float] | None = None
    yaw: float | None = None
    yaw_rate: float | None = None

    @property
    def moves(self) -> bool:
        """It asks for a position or a velocity (not only a heading)."""
        return self.position is not None or self.velocity is not None


def check_lat_lon(lat_deg: float, lon_deg: float) -> None:
    """``TargetError`` unless latitude is within -90..90 and longitude -180..180 degrees."""
    if not (math.isfinite(lat_deg) and -90.0 <= lat_deg <= 90.0):
        raise TargetError(f"lat {lat_deg:.7f} out of range")
    if not (math.isfinite(lon_deg) and -180.0 <= lon_deg <= 180.0):
        raise TargetError(f"lon {lon_deg:.7f} out of range")


def altitude_above_home(frame: int, z: float, home_alt_amsl_m: float) -> float:
    """The altitude above home (m) that ``z`` (m) means in ``frame``; NaN stays NaN ("keep
    the current height"). ``TargetError`` for a terrain or a non-global frame."""
    if frame in RELATIVE_FRAMES:
        return z
    if frame in AMSL_FRAMES:
        return z - home_alt_amsl_m
    if frame in TERRAIN_FRAMES:
        raise TargetError("terrain frame: no terrain data", M.MAV_RESULT_FAILED)
    raise TargetError(f"frame {frame} is not a global frame")


def command_lat_lon(x: int, y: int) -> tuple[float, float]:
    """COMMAND_INT x, y (degrees * 1e7) as degrees; INT32_MAX (the spec's "not given") is
    NaN, which the commands read as "here". Both 0 is refused, as ArduCopter refuses it: a
    client that forgot the position would send the vehicle to 0 N 0 E."""
    if x == 0 and y == 0:
        raise TargetError("lat and lon both 0")
    lat = math.nan if x == _INT32_MAX else x / 1e7
    lon = math.nan if y == _INT32_MAX else y / 1e7
    if math.isnan(lat) != math.isnan(lon):
        raise TargetError("lat and lon: give both or neither")
    if not math.isnan(lat):
        check_lat_lon(lat, lon)
    return lat, lon


def _group(mask: int, bits: int, name: str) -> bool:
    """True if the group ``bits`` of ``mask`` is used (all clear), False if ignored (all set)."""
    got = mask & bits
    if got not in (0, bits):
        raise TargetError(f"mask: {name} must match")
    return got == 0


def _finite(values: tuple[float, ...], name: str) -> None:
    if not all(math.isfinite(v) for v in values):
        raise TargetError(f"{name} not finite")


def _read_mask(msg: mavlink.MAVLink_message) -> tuple[bool, bool, bool, bool]:
    """(position, velocity, yaw, yaw rate) used, from ``msg.type_mask``; acceleration and
    force refused unless zero (module docstring)."""
    mask = int(msg.type_mask)
    use_pos = _group(mask, _POS_BITS, "x,y,z")
    use_vel = _group(mask, _VEL_BITS, "vx,vy,vz")
    if _group(mask, _ACC_BITS, "ax,ay,az"):
        accel = (float(msg.afx), float(msg.afy), float(msg.afz))
        if mask & _FORCE_BIT:
            raise TargetError("force setpoints unsupported")
        if any(a != 0.0 for a in accel):
            raise TargetError("acceleration unsupported")
    use_yaw, use_rate = not mask & _YAW_BIT, not mask & _YAW_RATE_BIT
    if not (use_pos or use_vel or use_yaw or use_rate):
        raise TargetError("mask ignores everything")
    return use_pos, use_vel, use_yaw, use_rate


def _yaws(msg: mavlink.MAVLink_message, use_yaw: bool, use_rate: bool, heading: float = 0.0
          ) -> tuple[float | None, float | None]:
    yaw = rate = None
    if use_yaw:
        _finite((float(msg.yaw),), "yaw")
        yaw = float(msg.yaw) + heading
    if use_rate:
        _finite((float(msg.yaw_rate),), "yaw rate")
        rate = float(msg.yaw_rate)
    return yaw, rate


def global_int_target(msg: mavlink.MAVLink_message, home: Home) -> GuidedTarget:
    """SET_POSITION_TARGET_GLOBAL_INT as a target; ``home``: the NED origin (its altitude is
    the AMSL of "above home"). The frame matters only when the position is used: velocities
    are NED in every global frame."""
    use_pos, use_vel, use_yaw, use_rate = _read_mask(msg)
    position = velocity = None
    if use_pos:
        lat, lon = msg.lat_int / 1e7, msg.lon_int / 1e7
        check_lat_lon(lat, lon)
        alt = altitude_above_home(int(msg.coordinate_frame), float(msg.alt), home.alt_m)
        north, east, _ = home.geodetic_to_ned(lat, lon, home.alt_m)
        position = (north, east, alt)
    if use_vel:
        velocity = (float(msg.vx), float(msg.vy), float(msg.vz))
        _finite(velocity, "velocity")
    yaw, rate = _yaws(msg, use_yaw, use_rate)
    return GuidedTarget(position, velocity, yaw, rate)


def _turn(north: float, east: float, heading: float) -> tuple[float, float]:
    """A body (forward, right) vector as (north, east) for the vehicle's ``heading``."""
    c, s = math.cos(heading), math.sin(heading)
    return c * north - s * east, s * north + c * east


def local_ned_target(msg: mavlink.MAVLink_message, here_ned_m: tuple[float, float, float],
                     heading_rad: float) -> GuidedTarget:
    """SET_POSITION_TARGET_LOCAL_NED as a target; ``here_ned_m`` and ``heading_rad``: the
    vehicle's estimated position (NED m from the origin) and heading, for the offset and body
    frames (module docstring)."""
    frame = int(msg.coordinate_frame)
    if frame not in LOCAL_FRAMES:
        raise TargetError(f"frame {frame} unsupported")
    use_pos, use_vel, use_yaw, use_rate = _read_mask(msg)
    body = frame in BODY_FRAMES
    position = velocity = None
    if use_pos:
        x, y, z = float(msg.x), float(msg.y), float(msg.z)
        _finite((x, y, z), "position")
        if body:
            x, y = _turn(x, y, heading_rad)
        if frame != M.MAV_FRAME_LOCAL_NED:  # every other frame is an offset from here
            x, y, z = x + here_ned_m[0], y + here_ned_m[1], z + here_ned_m[2]
        position = (x, y, -z)
    if use_vel:
        vn, ve, vd = float(msg.vx), float(msg.vy), float(msg.vz)
        _finite((vn, ve, vd), "velocity")
        if body:
            vn, ve = _turn(vn, ve, heading_rad)
        velocity = (vn, ve, vd)
    yaw, rate = _yaws(msg, use_yaw, use_rate, heading_rad if body else 0.0)
    return GuidedTarget(position, velocity, yaw, rate)
