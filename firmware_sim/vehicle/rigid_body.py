"""Newton-Euler rigid-body equations (eqs. 17-21), body frame FRD, world NED.

eq. 17: m V̇_B + ν × (m V_B) = Rᵀ G + F_B  (linear, body frame)
eq. 18: m ξ̈ = G + R F_B                    (linear, world frame)
eq. 20: I ν̇ + ν × (I ν) + Γ = τ           (angular, body frame)
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.vehicle.kernels import kernel
from firmware_sim.vehicle.rotors import gyroscopic_torque

if TYPE_CHECKING:
    from firmware_sim.vehicle.params import VehicleParams


@kernel(aot="a1, a1 -> a1")
def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for 3-vectors."""
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@kernel
def cross_tuple(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float
                ) -> tuple[float, float, float]:
    """``cross`` on scalars."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@kernel
def inertia_diagonal(p: VehicleParams) -> np.ndarray:
    """(Ixx, Iyy, Izz) of eqs. 9-11 (kg m²)."""
    return np.array([p.ixx, p.iyy, p.izz])


@kernel(aot="a1, a1, a1, P -> a1")
def angular_acceleration(nu: np.ndarray, tau: np.ndarray, omega: np.ndarray,
                         p: VehicleParams) -> np.ndarray:
    """Eq. 21: ν̇ = I⁻¹(-ν × (I ν) - Γ + τ), body rates (rad/s²)."""
    inertia = inertia_diagonal(p)
    # Typed: numpy's overloads make arithmetic on a Kernel's results Any to mypy.
    rhs: np.ndarray = tau - cross(nu, inertia * nu) - gyroscopic_torque(nu, omega, p)
    out: np.ndarray = rhs / inertia
    return out


@kernel(aot="a2, f8, f8, f8 -> a1")
def world_acceleration(rotmat: np.ndarray, thrust: float, gravity: float, mass: float
                       ) -> np.ndarray:
    """Eq. 19 in NED: ξ̈ = g ẑ - (T/m) R ẑ (m/s²), thrust along body -z, no drag."""
    acc = np.empty(3)
    for i in range(3):
        acc[i] = -thrust / mass * rotmat[i, 2]
    acc[2] += gravity
    return acc
