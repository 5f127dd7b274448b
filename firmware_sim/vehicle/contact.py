"""Ground contact through the landing gear, and collisions with the bridge.

Each of the four feet (body (±s, ±s, gear_height)) is a spring-damper against the terrain
below it, with regularised Coulomb friction μ N v_t / sqrt(|v_t|² + v_slip²). The terrain is
the land or the river bed, so the vehicle stands on land and rests on the bed, never sinks in.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.vehicle.kernels import kernel
from firmware_sim.vehicle.rigid_body import cross_tuple
from firmware_sim.vehicle.rotation import Rotmat, rotate_back_tuple, rotate_tuple
from world.terrain import obstacle_force_tuple, terrain_ceiling, terrain_elevation

if TYPE_CHECKING:
    from firmware_sim.vehicle.params import VehicleParams
    from world.world import WorldParams


Triple = tuple[float, float, float]


@kernel
def feet_tuple(p: VehicleParams) -> tuple[Triple, Triple, Triple, Triple]:
    """``feet_body`` as a tuple of rows."""
    s, h = p.gear_half_span_m, p.gear_height_m
    return (1.0 * s, 1.0 * s, h), (1.0 * s, -1.0 * s, h), (-1.0 * s, -1.0 * s, h), \
        (-1.0 * s, 1.0 * s, h)


@kernel
def feet_body(p: VehicleParams) -> np.ndarray:
    """(4, 3) foot positions in the body frame (m)."""
    feet = feet_tuple(p)
    out = np.empty((4, 3))
    for i in range(4):
        for j in range(3):
            out[i, j] = feet[i][j]
    return out


@kernel
def contact_loads_tuple(pos: Triple, r: Rotmat, vel: Triple, nu: Triple, vel_world: Triple,
                        ceiling: float, p: VehicleParams, w: WorldParams
                        ) -> tuple[float, float, float, float, float, float, float]:
    """``contact_loads`` on tuples (force, moment, normal load), with ``vel_world`` the
    velocity in the world frame and ``ceiling`` the world's ``terrain_ceiling``: a foot below
    it in NED cannot touch, so its terrain query is skipped."""
    feet = feet_tuple(p)
    f0 = f1 = f2 = 0.0
    m0 = m1 = m2 = 0.0
    normal_total = 0.0
    for i in range(4):
        r0, r1, r2 = feet[i]
        offset = rotate_tuple(r, r0, r1, r2)
        foot0, foot1, foot2 = pos[0] + offset[0], pos[1] + offset[1], pos[2] + offset[2]
        # foot2 + ceiling rounds no lower than the penetration below (rounding is monotonic),
        # so at most 0 means the test below would skip this foot too.
        if foot2 + ceiling <= 0.0 and math.isfinite(foot0) and math.isfinite(foot1):
            continue
        ground_z = -terrain_elevation(foot0, foot1, w)
        penetration = foot2 - ground_z
        if penetration <= 0.0:
            continue
        c = cross_tuple(nu[0], nu[1], nu[2], r0, r1, r2)
        v = rotate_tuple(r, vel[0] + c[0], vel[1] + c[1], vel[2] + c[2])
        normal = max(0.0, p.contact_stiffness_n_m * penetration + p.contact_damping_n_s_m * v[2])
        slip = math.sqrt(v[0] * v[0] + v[1] * v[1] + p.friction_slip_speed_m_s ** 2)
        fb = rotate_back_tuple(r, -p.friction_coefficient * normal * v[0] / slip,
                               -p.friction_coefficient * normal * v[1] / slip,
                               -normal)
        f0 += fb[0]
        f1 += fb[1]
        f2 += fb[2]
        c = cross_tuple(r0, r1, r2, fb[0], fb[1], fb[2])
        m0 += c[0]
        m1 += c[1]
        m2 += c[2]
        normal_total += normal
    hit = obstacle_force_tuple(pos[0], pos[1], pos[2], vel_world[0], vel_world[1],
                               vel_world[2], p.collision_radius_m,
                               4.0 * p.contact_stiffness_n_m, 4.0 * p.contact_damping_n_s_m, w)
    hb = rotate_back_tuple(r, hit[0], hit[1], hit[2])
    f0 += hb[0]
    f1 += hb[1]
    f2 += hb[2]
    return f0, f1, f2, m0, m1, m2, normal_total


@kernel
def contact_loads(pos: np.ndarray, rotmat: np.ndarray, vel: np.ndarray, nu: np.ndarray,
                  p: VehicleParams, w: WorldParams) -> tuple[np.ndarray, np.ndarray, float]:
    """Body-frame force (N) and moment (N m) from the ground and the bridge, and the total
    normal load on the feet (N, world vertical)."""
    r = (rotmat[0, 0], rotmat[0, 1], rotmat[0, 2], rotmat[1, 0], rotmat[1, 1], rotmat[1, 2],
         rotmat[2, 0], rotmat[2, 1], rotmat[2, 2])
    v = (vel[0], vel[1], vel[2])
    loads = contact_loads_tuple((pos[0], pos[1], pos[2]), r, v, (nu[0], nu[1], nu[2]),
                                rotate_tuple(r, v[0], v[1], v[2]), terrain_ceiling(w), p, w)
    force = np.empty(3)
    moment = np.empty(3)
    for i in range(3):
        force[i] = loads[i]
        moment[i] = loads[3 + i]
    return force, moment, loads[6]
