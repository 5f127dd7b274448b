"""The world the vehicle lives in: gravity, a fluid, water regions, terrain and a bridge.

Coordinates are NED metres from home's horizontal position; z = 0 is the still-water surface.
Water exists inside ``water_polygon`` (its edge is the waterline); the bed slopes smoothly from
the waterline to ``water_depth_m`` over ``bank_width_m``, and land rises the same way to
``land_elevation_m``. The default world: home on a slipway whose waterline is 3 m north of it,
a river 40 m wide (3 m to 43 m north) flowing east, crossed by a road bridge 20 m east of home
with two piers standing in the water (16 m and 30 m north).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from world.fluids import Fluid, fluid

GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True)
class Pier:
    """A vertical cylinder from the bed up to the deck. Metres, NED."""

    north_m: float
    east_m: float
    radius_m: float


@dataclass(frozen=True)
class Bridge:
    """A deck slab crossing the river north-south, standing on piers."""

    east_m: float
    north_min_m: float
    north_max_m: float
    width_m: float
    deck_bottom_height_m: float  # above the water surface
    deck_thickness_m: float
    piers: tuple[Pier, ...]


@dataclass(frozen=True)
class World:
    """Everything outside the vehicle. SI units, NED."""

    fluid: Fluid = field(default_factory=lambda: fluid("fresh"))
    water_polygon_ne: tuple[tuple[float, float], ...] = (
        (3.0, -2000.0), (3.0, 2000.0), (43.0, 2000.0), (43.0, -2000.0))
    water_depth_m: float = 4.0
    land_elevation_m: float = 0.0  # home sits on a slipway at water level (ArduSub's datum)
    bank_width_m: float = 3.0
    current_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bridge: Bridge | None = Bridge(
        east_m=20.0, north_min_m=-5.0, north_max_m=51.0, width_m=6.0,
        deck_bottom_height_m=5.0, deck_thickness_m=0.8,
        piers=(Pier(16.0, 20.0, 0.6), Pier(30.0, 20.0, 0.6)),
    )
    gravity_m_s2: float = GRAVITY_M_S2
    air_density_kg_m3: float = 1.225

    def compiled(self) -> WorldParams:
        """The arrays and floats the compiled physics reads."""
        if self.bridge is None:
            piers = np.zeros((0, 3))
            deck = np.zeros(6)
            has_deck = 0.0
        else:
            b = self.bridge
            piers = np.array([[p.north_m, p.east_m, p.radius_m] for p in b.piers],
                             dtype=np.float64).reshape(-1, 3)
            deck = np.array([b.north_min_m, b.north_max_m, b.east_m, b.width_m / 2.0,
                             -b.deck_bottom_height_m,
                             -(b.deck_bottom_height_m + b.deck_thickness_m)])
            has_deck = 1.0
        return WorldParams(
            gravity=self.gravity_m_s2,
            air_density=self.air_density_kg_m3,
            fluid_density=self.fluid.density_kg_m3,
            current_n=self.current_ned_m_s[0],
            current_e=self.current_ned_m_s[1],
            current_d=self.current_ned_m_s[2],
            wind_n=self.wind_ned_m_s[0],
            wind_e=self.wind_ned_m_s[1],
            wind_d=self.wind_ned_m_s[2],
            land_elevation=self.land_elevation_m,
            water_depth=self.water_depth_m,
            bank_width=self.bank_width_m,
            has_deck=has_deck,
            water_polygon=np.array(self.water_polygon_ne, dtype=np.float64).reshape(-1, 2),
            piers=piers,
            deck=deck,
        )


class WorldParams(NamedTuple):
    """The world as the compiled physics takes it (see World for meanings)."""

    gravity: float
    air_density: float
    fluid_density: float
    current_n: float
    current_e: float
    current_d: float
    wind_n: float
    wind_e: float
    wind_d: float
    land_elevation: float
    water_depth: float
    bank_width: float
    has_deck: float
    water_polygon: np.ndarray  # (n, 2) north, east of the waterline
    piers: np.ndarray  # (k, 3) north, east, radius
    deck: np.ndarray  # north min, north max, east centre, half width, z bottom, z top (NED)


def open_water(fluid_name: str = "fresh") -> World:
    """A world that is all water (no land in reach, no bridge): for physics checks."""
    big = 1e6
    return World(fluid=fluid(fluid_name),
                 water_polygon_ne=((-big, -big), (-big, big), (big, big), (big, -big)),
                 water_depth_m=1000.0, bridge=None)


def dry_land() -> World:
    """A world with no water at all near home: for flight and ground checks."""
    far = 1e6
    return World(water_polygon_ne=((far, far), (far, far + 1.0), (far + 1.0, far + 1.0)),
                 bridge=None)
