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
from firmware_sim.vehicle.rigid_body import cross
from firmware_sim.vehicle.rotation import rotate, rotate_back
from world.terrain import obstacle_force, terrain_elevation

if TYPE_CHECKING:
    from firmware_sim.vehicle.params import VehicleParams
    from world.world import WorldParams


@kernel
def feet_body(p: VehicleParams) -> np.ndarray:
    """(4, 3) foot positions in the body frame (m)."""
    s, h = p.gear_half_span_m, p.gear_height_m
    feet = np.empty((4, 3))
    for i, (sx, sy) in enumerate(((1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0))):
        feet[i, 0] = sx * s
        feet[i, 1] = sy * s
        feet[i, 2] = h
    return feet


@kernel
def contact_loads(pos: np.ndarray, rotmat: np.ndarray, vel: np.ndarray, nu: np.ndarray,
                  p: VehicleParams, w: WorldParams
                  ) -> tuple[np.ndarray, np.ndarray, float]:
    """Body-frame force (N) and moment (N m) from the ground and the bridge, and the total
    normal load on the feet (N, world vertical)."""
    force = np.zeros(3)
    moment = np.zeros(3)
    feet = feet_body(p)
    normal_total = 0.0
    for i in range(4):
        r = feet[i]
        foot = pos + rotate(rotmat, r)
        ground_z = -terrain_elevation(foot[0], foot[1], w)
        penetration = foot[2] - ground_z
        if penetration <= 0.0:
            continue
        v = rotate(rotmat, vel + cross(nu, r))
        normal = max(0.0, p.contact_stiffness_n_m * penetration + p.contact_damping_n_s_m * v[2])
        slip = math.sqrt(v[0] * v[0] + v[1] * v[1] + p.friction_slip_speed_m_s ** 2)
        f_world = np.array([-p.friction_coefficient * normal * v[0] / slip,
                            -p.friction_coefficient * normal * v[1] / slip,
                            -normal])
        f_body = rotate_back(rotmat, f_world)
        force += f_body
        moment += cross(r, f_body)
        normal_total += normal
    hit = obstacle_force(pos, rotate(rotmat, vel), p.collision_radius_m,
                         4.0 * p.contact_stiffness_n_m, 4.0 * p.contact_damping_n_s_m, w)
    force += rotate_back(rotmat, hit)
    return force, moment, normal_total
