"""How far and which way one place is from another, in words a pre-flight refusal can use.

The plan's local frame (``world.geo``) is flat-earth, good for the few kilometres a
mission spans but not for a vehicle on the wrong continent; these are great-circle figures on
a sphere of the Earth's mean radius, within 0.5 % anywhere, which is all a message needs.
"""

from __future__ import annotations

import math

__all__ = ["EARTH_RADIUS_M", "bearing_deg", "compass_point", "describe_offset", "distance_m",
           "format_distance"]

EARTH_RADIUS_M = 6_371_008.8  # the IUGG mean radius
_POINTS = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")


def distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Great-circle distance (m) between two points given in degrees (haversine)."""
    p1, p2 = math.radians(lat1), math.radians(lat2)
    dp, dl = p2 - p1, math.radians(lon2 - lon1)
    h = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2.0 * EARTH_RADIUS_M * math.asin(min(1.0, math.sqrt(h)))


def bearing_deg(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Initial bearing (degrees from north, 0..360) of the great circle from 1 to 2."""
    p1, p2 = math.radians(lat1), math.radians(lat2)
    dl = math.radians(lon2 - lon1)
    y = math.sin(dl) * math.cos(p2)
    x = math.cos(p1) * math.sin(p2) - math.sin(p1) * math.cos(p2) * math.cos(dl)
    return math.degrees(math.atan2(y, x)) % 360.0


def compass_point(bearing: float) -> str:
    """The nearest of the eight compass points (N, NE, ... NW) to ``bearing`` degrees."""
    return _POINTS[round((bearing % 360.0) / 45.0) % 8]


def format_distance(metres: float) -> str:
    """"3.2 m", "680 m", "4.7 km", "16,980 km": as precise as a person reads it."""
    if metres < 10.0:
        return f"{metres:.1f} m"
    if metres < 1000.0:
        return f"{metres:.0f} m"
    if metres < 10_000.0:
        return f"{metres / 1000.0:.1f} km"
    return f"{metres / 1000.0:,.0f} km"


def describe_offset(lat: float, lon: float, ref_lat: float, ref_lon: float) -> tuple[float, str]:
    """(distance m, "16,980 km SE") of the point (lat, lon) from the reference point."""
    d = distance_m(ref_lat, ref_lon, lat, lon)
    return d, f"{format_distance(d)} {compass_point(bearing_deg(ref_lat, ref_lon, lat, lon))}"
