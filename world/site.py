"""Where the SITL's default world is: the river is a place on the map, not a place beside home.

The default world (``World()``, the "river" preset of a plan) is drawn in metres from home:
waterline 3 m north, a river 40 m wide and 4 km long flowing east, a bridge 20 m east. That is
the riverside at the default home (``geo.DEFAULT_HOME``, by Folly Bridge in Oxford). A SITL
started at another ``--home`` with no ``--world`` keeps that river where it is on the earth:
``default_world`` moves it by the offset of the default home from the given one. So at
ArduPilot's CMAC field or PX4's Zurich field (or anywhere more than ``REACH_M`` from Oxford)
the world is dry land, and a takeoff, a landing or an RTL ends on the ground, as it does in
their SITLs; at the default home everything the ready plans and the suite fly is unchanged.

``describe`` gives the one line the SITL logs about it at start-up.
"""

from __future__ import annotations

import math
from dataclasses import replace

from world.fluids import fluid
from world.geo import DEFAULT_HOME, Home
from world.terrain import signed_distance_to_water
from world.world import Bridge, Pier, World, dry_land

#: The default river's anchor: the default home (its slipway, 3 m south of the waterline).
RIVER_ANCHOR = DEFAULT_HOME
#: Beyond this distance from the anchor a home has no river in reach (the river is 4 km
#: long, so nothing of it is within 3 km of such a home) and the world is dry land. It also
#: keeps the shift within the range where the local flat earth is good to metres.
REACH_M = 5_000.0


def river_offset_ne(home: Home) -> tuple[float, float]:
    """(north, east) m of the river's anchor from ``home``, in ``home``'s NED frame."""
    n, e, _ = home.geodetic_to_ned(RIVER_ANCHOR.lat_deg, RIVER_ANCHOR.lon_deg,
                                   RIVER_ANCHOR.alt_m)
    return n, e


def shifted(world: World, north_m: float, east_m: float) -> World:
    """``world`` with its water region and bridge moved ``north_m``, ``east_m``."""
    polygon = tuple((n + north_m, e + east_m) for n, e in world.water_polygon_ne)
    bridge = world.bridge
    if bridge is not None:
        bridge = Bridge(
            east_m=bridge.east_m + east_m, north_min_m=bridge.north_min_m + north_m,
            north_max_m=bridge.north_max_m + north_m, width_m=bridge.width_m,
            deck_bottom_height_m=bridge.deck_bottom_height_m,
            deck_thickness_m=bridge.deck_thickness_m,
            piers=tuple(Pier(p.north_m + north_m, p.east_m + east_m, p.radius_m)
                        for p in bridge.piers))
    return replace(world, water_polygon_ne=polygon, bridge=bridge)


def default_world(home: Home = DEFAULT_HOME, water: str = "fresh") -> World:
    """The SITL's world when no plan gives one: the default river of ``water`` (a fluid
    preset) where it is on the map, seen from ``home``; dry land beyond ``REACH_M``."""
    n, e = river_offset_ne(home)
    if math.hypot(n, e) > REACH_M:
        return replace(dry_land(), fluid=fluid(water))
    river = World(fluid=fluid(water))
    # At the default home the offset is exactly 0: the river preset itself, bit for bit.
    return river if (n, e) == (0.0, 0.0) else shifted(river, n, e)


def is_dry(world: World) -> bool:
    """Whether ``world`` is ``dry_land``'s: no water anywhere near home."""
    return world.water_polygon_ne == dry_land().water_polygon_ne


def describe(world: World, home: Home) -> str:
    """The world in one line, for the SITL's start-up log: how far home is from water."""
    if is_dry(world):
        km = _great_circle_km(home, RIVER_ANCHOR)
        if km <= REACH_M / 1000.0:
            return "world: dry land, no water"
        return (f"world: dry land, no water (the default river is by "
                f"{RIVER_ANCHOR.lat_deg:.4f},{RIVER_ANCHOR.lon_deg:.4f}, {km:.0f} km away)")
    d = float(signed_distance_to_water(0.0, 0.0, world.compiled().water_polygon))
    where = "home is on the water" if d > 0.0 else \
        f"the nearest waterline is {-d:.0f} m from home"
    return f"world: {world.fluid.name} water, {where}"


def _great_circle_km(a: Home, b: Home) -> float:
    """The distance between two homes on a sphere of the earth's mean radius (haversine):
    for the log line only, where the flat earth of ``geo`` is meaningless."""
    p1, p2 = math.radians(a.lat_deg), math.radians(b.lat_deg)
    dp, dl = p2 - p1, math.radians(b.lon_deg - a.lon_deg)
    h = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2.0 * 6371.0 * math.asin(min(1.0, math.sqrt(h)))
