"""The geofence: zones from the uploaded fence list, the limits from FENCE_* parameters, and
which of them the vehicle is breaching (pure functions, no I/O).

Positions are NED metres from the datum (home's horizontal position, z = 0 at the water
surface); altitude is metres above that surface, depth metres below it.

As ArduCopter's fence, with one aquatic addition. FENCE_TYPE bits: 1 the maximum altitude
(FENCE_ALT_MAX), 2 a circle of FENCE_RADIUS round home, 4 the uploaded zones, 16 the maximum
depth (FENCE_DEPTH_MAX, this vehicle's). The uploaded zones: the vehicle must be inside every
inclusion polygon and circle, and outside every exclusion one. FENCE_ACTION is ArduPilot's
numbering (0 report only, 1 RTL or LAND, 2 LAND, 3 SmartRTL or RTL or LAND, 4 BRAKE or LAND,
5 SmartRTL or LAND; there is no SmartRTL here, so 3 is 1 and 5 is 2); in water any action
but 0 surfaces the vehicle (AQUA_SURFACE), which stops it where it is.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from protocols.base import mavlink
from protocols.mission import MissionItem

M = mavlink
TYPE_ALT_MAX = 1
TYPE_CIRCLE = 2
TYPE_ZONES = 4
TYPE_DEPTH_MAX = 16

ACTION_REPORT = 0
ACTION_RTL = 1
ACTION_LAND = 2
ACTION_SMART_RTL = 3
ACTION_BRAKE = 4
ACTION_SMART_RTL_OR_LAND = 5

NE = tuple[float, float]
HORIZONTAL = frozenset({"circle", "zone"})  # the breaches that a position alone makes


@dataclass(frozen=True)
class Zone:
    """One uploaded zone: a polygon (``vertices``) or a circle (``centre``, ``radius_m``)."""

    inclusion: bool
    vertices: tuple[NE, ...] = ()
    centre: NE = (0.0, 0.0)
    radius_m: float = 0.0

    def contains(self, n: float, e: float) -> bool:
        if self.vertices:
            return inside_polygon(n, e, self.vertices)
        return math.hypot(n - self.centre[0], e - self.centre[1]) <= self.radius_m


@dataclass(frozen=True)
class Zones:
    """The uploaded fence, in NED."""

    zones: tuple[Zone, ...] = ()
    return_point: NE | None = None


@dataclass(frozen=True)
class Limits:
    """The FENCE_* parameters the check needs."""

    types: int = TYPE_ALT_MAX | TYPE_CIRCLE | TYPE_ZONES | TYPE_DEPTH_MAX
    alt_max_m: float = 100.0
    radius_m: float = 300.0
    depth_max_m: float = 3.0


def inside_polygon(n: float, e: float, vertices: Sequence[NE]) -> bool:
    """Even-odd rule (a point on an edge may fall either way)."""
    inside = False
    count = len(vertices)
    for i in range(count):
        n1, e1 = vertices[i]
        n2, e2 = vertices[(i + 1) % count]
        if (e1 > e) != (e2 > e):
            n_cross = n1 + (e - e1) * (n2 - n1) / (e2 - e1)
            if n < n_cross:
                inside = not inside
    return inside


def zones_from_items(items: Sequence[MissionItem],
                     to_ned: Callable[[float, float], NE]) -> Zones:
    """The zones of a fence list that passed ``protocols.mission.fence_problem``;
    ``to_ned(lat_deg, lon_deg)`` places a vertex."""
    zones: list[Zone] = []
    ret: NE | None = None
    i = 0
    while i < len(items):
        item = items[i]
        cmd = item.command
        if cmd in (M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                   M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
            count = int(item.param1)
            vertices = tuple(to_ned(v.lat_deg, v.lon_deg) for v in items[i:i + count])
            zones.append(Zone(cmd == M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, vertices))
            i += count
            continue
        if cmd in (M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION):
            zones.append(Zone(cmd == M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
                              centre=to_ned(item.lat_deg, item.lon_deg),
                              radius_m=float(item.param1)))
        elif cmd == M.MAV_CMD_NAV_FENCE_RETURN_POINT:
            ret = to_ned(item.lat_deg, item.lon_deg)
        i += 1
    return Zones(tuple(zones), ret)


def breaches(zones: Zones, limits: Limits, n: float, e: float, alt_m: float, depth_m: float,
             home_ne: NE) -> frozenset[str]:
    """Which fences the vehicle at (``n``, ``e``), ``alt_m`` above the surface and
    ``depth_m`` below it is breaching: a subset of "altitude", "circle", "zone", "depth"."""
    out: set[str] = set()
    t = limits.types
    if t & TYPE_ALT_MAX and alt_m > limits.alt_max_m:
        out.add("altitude")
    if t & TYPE_DEPTH_MAX and depth_m > limits.depth_max_m > 0.0:
        out.add("depth")
    if t & TYPE_CIRCLE and limits.radius_m > 0.0 and \
            math.hypot(n - home_ne[0], e - home_ne[1]) > limits.radius_m:
        out.add("circle")
    if t & TYPE_ZONES and any(z.contains(n, e) != z.inclusion for z in zones.zones):
        out.add("zone")
    return frozenset(out)


def arming_allowed(zones: Zones, limits: Limits, n: float, e: float, home_ne: NE) -> bool:
    """The pre-arm check: False while (``n``, ``e``) breaches a horizontal fence (the circle
    or a zone). As ArduPilot's (AC_Fence::pre_arm_check refuses "vehicle outside fence" for a
    breach): outside the fence, not within FENCE_MARGIN of its edge. With a margin, a vehicle
    whose GPS fix lands a metre or two off (an M8's 2 m CEP) could not arm on its own home."""
    return not breaches(zones, limits, n, e, 0.0, 0.0, home_ne) & HORIZONTAL


def air_action(action: int, has_brake: bool) -> str | None:
    """The mode a breach in the air switches to ("RTL", "LAND", "BRAKE"), None to report."""
    if action == ACTION_REPORT:
        return None
    if action in (ACTION_RTL, ACTION_SMART_RTL):
        return "RTL"
    if action == ACTION_BRAKE and has_brake:
        return "BRAKE"
    return "LAND"


def nearest(points: Sequence[NE], n: float, e: float) -> NE | None:
    """The point of ``points`` nearest (``n``, ``e``) (None if there is none)."""
    if not points:
        return None
    return min(points, key=lambda p: math.hypot(p[0] - n, p[1] - e))
