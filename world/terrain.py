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
        ax, ay = polygon[i, 0], polygon[i, 1]
        bx, by = polygon[(i + 1) % n, 0], polygon[(i + 1) % n, 1]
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
        return w.land_elevation * smoothstep(-d / w.bank_width)
    return -w.water_depth * smoothstep(d / w.bank_width)


@kernel(aot="f8, f8, W -> b1")
def water_here(north: float, east: float, w: WorldParams) -> bool:
    """True where the surface above the point is water."""
    return signed_distance_to_water(north, east, w.water_polygon) > 0.0


@kernel(aot="a1, a1, f8, f8, f8, W -> a1")
def obstacle_force(pos: np.ndarray, vel_world: np.ndarray, radius: float, stiffness: float,
                   damping: float, w: WorldParams) -> np.ndarray:
    """Penalty force (N, world) on a sphere of ``radius`` at ``pos`` from the bridge piers
    (vertical cylinders from the bed to the deck) and the deck slab."""
    force = np.zeros(3)
    if w.has_deck == 0.0:
        return force
    deck = w.deck
    for k in range(w.piers.shape[0]):
        pn, pe, pr = w.piers[k, 0], w.piers[k, 1], w.piers[k, 2]
        if pos[2] < deck[4]:
            continue  # above the pier top
        dn, de = pos[0] - pn, pos[1] - pe
        dist = math.sqrt(dn * dn + de * de)
        depth = pr + radius - dist
        if depth > 0.0 and dist > 1e-9:
            nn, ne = dn / dist, de / dist
            rate = -(vel_world[0] * nn + vel_world[1] * ne)
            push = max(0.0, stiffness * depth + damping * rate)
            force[0] += push * nn
            force[1] += push * ne
    # Deck: an axis-aligned slab; push out along the axis of least penetration.
    lo = np.array([deck[0], deck[2] - deck[3], deck[5]])
    hi = np.array([deck[1], deck[2] + deck[3], deck[4]])
    best_depth = 1e300
    best_axis = -1
    best_sign = 0.0
    for axis in range(3):
        d_lo = pos[axis] + radius - lo[axis]
        d_hi = hi[axis] - (pos[axis] - radius)
        if d_lo <= 0.0 or d_hi <= 0.0:
            return force
        if d_lo < best_depth:
            best_depth, best_axis, best_sign = d_lo, axis, -1.0
        if d_hi < best_depth:
            best_depth, best_axis, best_sign = d_hi, axis, 1.0
    rate = -best_sign * vel_world[best_axis]
    force[best_axis] += best_sign * max(0.0, stiffness * best_depth + damping * rate)
    return force
