"""What the sensors measure, from the physics' ground truth, in plain floats.

The truth is the state vector x (``firmware_sim.vehicle.state``), its derivative ẋ from
``dynamics.evaluate`` and the world. Body FRD, world NED, SI units.

Specific force (what an accelerometer at the centre of mass reads) in body axes:

    f = a_b − g_b,   a_b = V̇ + ω × V,   g_b = Rᵀ (0, 0, g)

where V is the body-frame velocity (x[7:10]), V̇ its derivative (ẋ[7:10]; a derivative taken in
the rotating body frame, hence the ω × V) and R the body → world rotation. At rest f = −g_b:
(0, 0, −g) when level, i.e. the accelerometer "reads +g up".
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.vehicle.state import POS, QUAT, RATE, VEL
from world.terrain import water_here

if TYPE_CHECKING:
    from world.world import WorldParams

Vec3 = tuple[float, float, float]
Rot = tuple[float, float, float, float, float, float, float, float, float]


def _floats(x: np.ndarray, start: int, count: int) -> list[float]:
    """Plain floats x[start:start + count] (much faster to compute with than numpy scalars)."""
    values: list[float] = x[start:start + count].tolist()
    return values


def rotation(x: np.ndarray) -> Rot:
    """Row-major body → world rotation matrix of the state's quaternion (normalised)."""
    return quaternion_rotation(*_floats(x, QUAT, 4))


def quaternion_rotation(w: float, qx: float, qy: float, qz: float) -> Rot:
    """Row-major body → world rotation matrix of the quaternion (w, x, y, z), normalised."""
    n = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
    w, qx, qy, qz = w / n, qx / n, qy / n, qz / n
    return (1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - w * qz), 2.0 * (qx * qz + w * qy),
            2.0 * (qx * qy + w * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - w * qx),
            2.0 * (qx * qz - w * qy), 2.0 * (qy * qz + w * qx), 1.0 - 2.0 * (qx * qx + qy * qy))


def specific_force_body(x: np.ndarray, xdot: np.ndarray, gravity_m_s2: float,
                        r: Rot | None = None) -> Vec3:
    """Accelerometer truth f = V̇ + ω × V − Rᵀ(0, 0, g) in body axes (m/s²)."""
    if r is None:
        r = rotation(x)
    u, v, w, p, q, rr = _floats(x, VEL, 6)
    du, dv, dw = _floats(xdot, VEL, 3)
    g = gravity_m_s2
    return (du + q * w - rr * v - g * r[6],
            dv + rr * u - p * w - g * r[7],
            dw + p * v - q * u - g * r[8])


def body_rates(x: np.ndarray) -> Vec3:
    """Gyro truth: body angular rates p, q, r (rad/s)."""
    p, q, r = _floats(x, RATE, 3)
    return p, q, r


def point_ned(x: np.ndarray, r_body: Vec3, r: Rot | None = None) -> Vec3:
    """World NED position (m) of a body-fixed point ``r_body`` (m from the centre of mass)."""
    if r is None:
        r = rotation(x)
    bx, by, bz = r_body
    n, e, d = _floats(x, POS, 3)
    return (n + r[0] * bx + r[1] * by + r[2] * bz,
            e + r[3] * bx + r[4] * by + r[5] * bz,
            d + r[6] * bx + r[7] * by + r[8] * bz)


def point_velocity_ned(x: np.ndarray, r_body: Vec3, r: Rot | None = None) -> Vec3:
    """World velocity (m/s) of a body-fixed point: R (V + ω × r)."""
    if r is None:
        r = rotation(x)
    u, v, w, p, q, rr = _floats(x, VEL, 6)
    bx, by, bz = r_body
    vb = (u + q * bz - rr * by, v + rr * bx - p * bz, w + p * by - q * bx)
    return (r[0] * vb[0] + r[1] * vb[1] + r[2] * vb[2],
            r[3] * vb[0] + r[4] * vb[1] + r[5] * vb[2],
            r[6] * vb[0] + r[7] * vb[1] + r[8] * vb[2])


def submerged(point: Vec3, w: WorldParams) -> bool:
    """True when a world point is under the water surface (z > 0 where there is water)."""
    return point[2] > 0.0 and bool(water_here(point[0], point[1], w))
