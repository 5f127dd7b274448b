"""The plan's world as the simulator builds it, and the questions the checks ask of it.

``build_world(plan)`` gives the ``world.World`` the plan describes (so the SITL,
the checks and a later link prediction all see the same river, sea or pipe), and
``WorldView`` answers: is this point over water, how deep is the bed here, does a sphere here
touch the bridge. Water and bed come from the simulator's own compiled terrain functions
(``world.terrain``), so the checks and the physics agree to the centimetre.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from missions.model import Plan, resolve
from world.fluids import fluid
from world.terrain import signed_distance_to_water, terrain_elevation
from world.world import World, WorldParams, dry_land, open_water

__all__ = ["WorldView", "build_world"]

_DEFAULT_BRIDGE = World().bridge


def build_world(plan: Plan) -> World:
    """The simulator world of ``plan`` (preset, fluid, water region, depth, bank, bridge)."""
    spec = plan.world
    presets: dict[str, Callable[[], World]] = {"river": World, "open_water": open_water,
                                               "dry_land": dry_land}
    base = presets[spec.preset]()
    bridge = spec.bridge
    if bridge is None:
        bridge = spec.preset == "river" and spec.water_polygon is None
    return replace(
        base, fluid=fluid(spec.fluid),
        water_polygon_ne=(base.water_polygon_ne if spec.water_polygon is None
                          else tuple(resolve(plan.home, p) for p in spec.water_polygon)),
        water_depth_m=(base.water_depth_m if spec.water_depth_m is None
                       else spec.water_depth_m),
        bank_width_m=base.bank_width_m if spec.bank_width_m is None else spec.bank_width_m,
        bridge=_DEFAULT_BRIDGE if bridge else None)


@dataclass(frozen=True)
class BridgeHit:
    """Where a sphere touches the bridge: which part and the point (north, east, up m)."""

    part: str  # "deck" or "pier 1", "pier 2", ...
    north_m: float
    east_m: float
    up_m: float


class WorldView:
    """Point queries on a built world. Heights are metres up from the water surface."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.params: WorldParams = world.compiled()
        self._polygon = self.params.water_polygon

    def water_distance_m(self, north_m: float, east_m: float) -> float:
        """Distance to the waterline: positive over water, negative over land."""
        return float(signed_distance_to_water(float(north_m), float(east_m), self._polygon))

    def over_water(self, north_m: float, east_m: float) -> bool:
        return self.water_distance_m(north_m, east_m) > 0.0

    def bed_depth_m(self, north_m: float, east_m: float) -> float:
        """Depth of the bed below the surface here (negative over land: its height)."""
        return -float(terrain_elevation(float(north_m), float(east_m), self.params))

    def near_bridge(self, start: tuple[float, float, float], end: tuple[float, float, float],
                    radius_m: float) -> bool:
        """Whether a segment's bounding box, grown by ``radius_m``, meets the bridge's (deck
        and piers, from the bed up): if not, no point of it can touch the bridge, and
        ``bridge_hit`` need not sample it (most legs of a long plan are nowhere near)."""
        bridge = self.world.bridge
        if bridge is None:
            return False
        norths = [bridge.north_min_m, bridge.north_max_m, *(p.north_m for p in bridge.piers)]
        easts = [bridge.east_m - bridge.width_m / 2.0, bridge.east_m + bridge.width_m / 2.0,
                 *(p.east_m for p in bridge.piers)]
        grow = radius_m + max((p.radius_m for p in bridge.piers), default=0.0)
        top = bridge.deck_bottom_height_m + bridge.deck_thickness_m + radius_m
        lo = [min(start[i], end[i]) for i in range(3)]
        hi = [max(start[i], end[i]) for i in range(3)]
        return (hi[0] > min(norths) - grow and lo[0] < max(norths) + grow
                and hi[1] > min(easts) - grow and lo[1] < max(easts) + grow and lo[2] < top)

    def bridge_hit(self, points: np.ndarray, radius_m: float) -> BridgeHit | None:
        """The first of ``points`` ((k, 3): north, east, up) at which a sphere of
        ``radius_m`` touches the deck or a pier, or None."""
        bridge = self.world.bridge
        if bridge is None or len(points) == 0:
            return None
        n, e, up = points[:, 0], points[:, 1], points[:, 2]
        r = radius_m
        deck = ((n > bridge.north_min_m - r) & (n < bridge.north_max_m + r)
                & (np.abs(e - bridge.east_m) < bridge.width_m / 2.0 + r)
                & (up > bridge.deck_bottom_height_m - r)
                & (up < bridge.deck_bottom_height_m + bridge.deck_thickness_m + r))
        hits = [(int(np.argmax(deck)), "deck")] if deck.any() else []
        for k, pier in enumerate(bridge.piers, start=1):
            # a pier stands from the bed up to the deck's underside
            near = (np.hypot(n - pier.north_m, e - pier.east_m) < pier.radius_m + r) & (
                up < bridge.deck_bottom_height_m)
            if near.any():
                hits.append((int(np.argmax(near)), f"pier {k}"))
        if not hits:
            return None
        index, part = min(hits)
        return BridgeHit(part, float(n[index]), float(e[index]), float(up[index]))


def sample_segment(start: tuple[float, float, float], end: tuple[float, float, float],
                   step_m: float) -> npt.NDArray[np.float64]:
    """Points every ``step_m`` or closer from ``start`` to ``end`` (both included), (k, 3)."""
    a = np.asarray(start, dtype=np.float64)
    b = np.asarray(end, dtype=np.float64)
    length = float(np.linalg.norm(b - a))
    count = max(2, min(20_000, math.ceil(length / step_m) + 1))
    t: npt.NDArray[np.float64] = np.linspace(0.0, 1.0, count)[:, None]
    return a + t * (b - a)
