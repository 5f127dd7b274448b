"""Terrain, water presence and the bridge as solid obstacles (compiled, pure functions).

All positions are NED metres; elevations are metres above the still-water surface.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from world.kernels import kernel

if TYPE_CHECKING:
    from world.world import WorldParams



@kernel(aot="f8 -> f8")
def smoothstep(s: float) -> float:
    """3s² - 2s³ on [0, 1], clamped: C¹, and exactly the immersed volume fraction of a sphere
    (or an ellipsoid) whose normalised immersion is s."""
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * (3.0 - 2.0 * s)


@kernel(aot="f8, f8, a2 -> f8")
def signed_distance_to_water(north: float, east: float, polygon: np.ndarray) -> float:
    """Distance (m) to the waterline polygon: positive inside the water, negative on land."""
    n = polygon.shape[0]
    best = 1e300
    inside = False
    for i in range(n):
        j = i + 1 if i + 1 < n else 0  # (i + 1) % n without the division
        ax, ay = polygon[i, 0], polygon[i, 1]
        bx, by = polygon[j, 0], polygon[j, 1]
        ex, ey = bx - ax, by - ay
        length2 = ex * ex + ey * ey
        t = 0.0 if length2 == 0.0 else ((north - ax) * ex + (east - ay) * ey) / length2
        t = min(1.0, max(0.0, t))
        dx, dy = north - (ax + t * ex), east - (ay + t * ey)
        best = min(best, math.sqrt(dx * dx + dy * dy))
        if (ay > east) != (by > east):
            cross_n = ax + (east - ay) * ex / ey
            if north < cross_n:
                inside = not inside
    return best if inside else -best


@kernel(aot="f8, f8, W -> f8")
def terrain_elevation(north: float, east: float, w: WorldParams) -> float:
    """Ground (or bed) elevation above the water surface (m): the bank slopes smoothly from
    the waterline to land_elevation on one side and to -water_depth on the other."""
    d = signed_distance_to_water(north, east, w.water_polygon)
    if d <= 0.0:
        return float(w.land_elevation * smoothstep(-d / w.bank_width))
    return float(-w.water_depth * smoothstep(d / w.bank_width))


@kernel(aot="f8, f8, W -> b1")
def water_here(north: float, east: float, w: WorldParams) -> bool:
    """True where the surface above the point is water."""
    return signed_distance_to_water(north, east, w.water_polygon) > 0.0


@kernel
def terrain_ceiling(w: WorldParams) -> float:
    """A height (m) no computed ``terrain_elevation`` exceeds anywhere: the elevation is
    land_elevation or -water_depth times a smoothstep in [0, 1] (to within a few ulps, hence
    the margin), so a point below it in NED (z + ceiling <= 0) is certainly above the ground
    and needs no polygon query. Infinite (no point is ever spared the query) for a world whose
    elevation could be NaN or infinite, where skipping the query could change the result."""
    land, depth, bank = w.land_elevation, w.water_depth, w.bank_width
    if not (math.isfinite(land) and math.isfinite(depth) and math.isfinite(bank)
            and bank > 0.0):
        return math.inf
    polygon = w.water_polygon
    for i in range(polygon.shape[0]):
        if not (math.isfinite(polygon[i, 0]) and math.isfinite(polygon[i, 1])):
            return math.inf
    top = max(0.0, max(land, -depth))
    return top + 1e-6 * top + 1e-9


@kernel
def obstacle_force_tuple(p0: float, p1: float, p2: float, v0: float, v1: float, v2: float,
                         radius: float, stiffness: float, damping: float, w: WorldParams
                         ) -> tuple[float, float, float]:
    """``obstacle_force`` on scalars, its result as a tuple (no arrays for the compiled
    physics to allocate)."""
    f0 = 0.0
    f1 = 0.0
    f2 = 0.0
    if w.has_deck == 0.0:
        return f0, f1, f2
    deck = w.deck
    piers = w.piers
    for k in range(piers.shape[0]):
        pn, pe, pr = piers[k, 0], piers[k, 1], piers[k, 2]
        if p2 < deck[4]:
            continue  # above the pier top
        dn, de = p0 - pn, p1 - pe
        dist = math.sqrt(dn * dn + de * de)
        depth = pr + radius - dist
        if depth > 0.0 and dist > 1e-9:
            nn, ne = dn / dist, de / dist
            rate = -(v0 * nn + v1 * ne)
            push = max(0.0, stiffness * depth + damping * rate)
            f0 += push * nn
            f1 += push * ne
    # Deck: an axis-aligned slab; push out along the axis of least penetration.
    pos = (p0, p1, p2)
    lo = (deck[0], deck[2] - deck[3], deck[5])
    hi = (deck[1], deck[2] + deck[3], deck[4])
    best_depth = 1e300
    best_axis = -1
    best_sign = 0.0
    for axis in range(3):
        d_lo = pos[axis] + radius - lo[axis]
        d_hi = hi[axis] - (pos[axis] - radius)
        if d_lo <= 0.0 or d_hi <= 0.0:
            return f0, f1, f2
        if d_lo < best_depth:
            best_depth, best_axis, best_sign = d_lo, axis, -1.0
        if d_hi < best_depth:
            best_depth, best_axis, best_sign = d_hi, axis, 1.0
    # best_axis stays -1 only with NaNs: index -1 is the last axis, as in an array.
    if best_axis == 0:
        f0 += best_sign * max(0.0, stiffness * best_depth + damping * (-best_sign * v0))
    elif best_axis == 1:
        f1 += best_sign * max(0.0, stiffness * best_depth + damping * (-best_sign * v1))
    else:
        f2 += best_sign * max(0.0, stiffness * best_depth + damping * (-best_sign * v2))
    return f0, f1, f2


@kernel(aot="a1, a1, f8, f8, f8, W -> a1")
def obstacle_force(pos: np.ndarray, vel_world: np.ndarray, radius: float, stiffness: float,
                   damping: float, w: WorldParams) -> np.ndarray:
    """Penalty force (N, world) on a sphere of ``radius`` at ``pos`` from the bridge piers
    (vertical cylinders from the bed to the deck) and the deck slab."""
    f0, f1, f2 = obstacle_force_tuple(pos[0], pos[1], pos[2], vel_world[0], vel_world[1],
                                      vel_world[2], radius, stiffness, damping, w)
    force = np.empty(3)
    force[0] = f0
    force[1] = f1
    force[2] = f2
    return force
