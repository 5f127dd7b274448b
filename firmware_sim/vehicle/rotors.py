"""The rotors: forces and torques of eqs. 12-16 and the gyroscopic term of eq. 21.

Body frame FRD. Rotor i sits at r_i = (x_i, y_i, -rotor_height) in the paper's "+" layout (1
forward, 2 right, 3 aft, 4 left) and spins with sense s_i about body z: s = (s13, -s13, s13,
-s13). Rotor speeds ω_i are magnitudes; the paper's signed ω only marks the direction.

- thrust (eq. 12): f_i = k ω_i², along body -z (up);
- rotor torque (eq. 13): τ_Mi = b ω_i² + I_M ω̇_i, about the rotor axis, reacting on the body
  against the spin: τ_z = -Σ s_i τ_Mi;
- roll and pitch (eq. 16): τ_x = Σ -y_i f_i, τ_y = Σ x_i f_i; in FRD this is
  τ_x = lk(-ω2² + ω4²) and τ_y = lk(ω1² - ω3²) (the paper's FLU τθ with the sign of its y axis);
- gyroscopic (eq. 21): Γ = ν × h with h = I_M Σ s_i ω_i ẑ = I_M s13 ω_Γ ẑ,
  ω_Γ = ω1 - ω2 + ω3 - ω4.

``air`` scales each rotor's aerodynamic thrust and drag torque (1 in air, 0 submerged).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.vehicle.kernels import kernel

if TYPE_CHECKING:
    from firmware_sim.vehicle.params import VehicleParams


#: Four rotors' values (one per rotor, in order), as the compiled physics passes them.
Quad = tuple[float, float, float, float]
Triple = tuple[float, float, float]


@kernel
def rotor_hubs(p: VehicleParams) -> tuple[Triple, Triple, Triple, Triple]:
    """``rotor_positions`` as a tuple of rows."""
    arm, z = p.arm_length_m, -p.rotor_height_m
    return (arm, 0.0, z), (0.0, arm, z), (-arm, 0.0, z), (0.0, -arm, z)


@kernel
def rotor_spins_tuple(p: VehicleParams) -> Quad:
    """``rotor_spins`` as a tuple."""
    s = p.rotor_spin_13
    return s, -s, s, -s


@kernel
def rotor_positions(p: VehicleParams) -> np.ndarray:
    """(4, 3) rotor hub positions in the body frame (m)."""
    hubs = rotor_hubs(p)
    r = np.empty((4, 3))
    for i in range(4):
        for j in range(3):
            r[i, j] = hubs[i][j]
    return r


@kernel
def rotor_spins(p: VehicleParams) -> np.ndarray:
    """Spin sense of each rotor about body z (+1 clockwise seen from above)."""
    s = rotor_spins_tuple(p)
    return np.array([s[0], s[1], s[2], s[3]])


@kernel(aot="a1, P -> a1")
def rotor_thrusts(omega: np.ndarray, p: VehicleParams) -> np.ndarray:
    """Eq. 12: f_i = k ω_i² (N)."""
    f: np.ndarray = p.lift_constant * omega * omega
    return f


@kernel(aot="a1, P -> f8")
def total_thrust(omega: np.ndarray, p: VehicleParams) -> float:
    """Eq. 15: T = k Σ ω_i² (N), along body -z."""
    return float(np.sum(rotor_thrusts(omega, p)))


@kernel
def rotor_torques_tuple(omega: Quad, omega_dot: Quad, air: Quad, p: VehicleParams
                        ) -> tuple[float, float, float]:
    """``rotor_torques`` on tuples (no arrays to allocate)."""
    hubs = rotor_hubs(p)
    spins = rotor_spins_tuple(p)
    tau0 = 0.0
    tau1 = 0.0
    tau2 = 0.0
    for i in range(4):
        f = p.lift_constant * omega[i] * omega[i] * air[i]
        tau0 -= hubs[i][1] * f
        tau1 += hubs[i][0] * f
        tau_m = p.drag_constant * omega[i] * omega[i] * air[i] + p.rotor_inertia * omega_dot[i]
        tau2 -= spins[i] * tau_m
    return tau0, tau1, tau2


@kernel(aot="a1, a1, a1, P -> a1")
def rotor_torques(omega: np.ndarray, omega_dot: np.ndarray, air: np.ndarray, p: VehicleParams
                  ) -> np.ndarray:
    """Eq. 16 with correct signs: body torque (τ_x, τ_y, τ_z) in FRD (N m)."""
    t = rotor_torques_tuple((omega[0], omega[1], omega[2], omega[3]),
                            (omega_dot[0], omega_dot[1], omega_dot[2], omega_dot[3]),
                            (air[0], air[1], air[2], air[3]), p)
    tau = np.empty(3)
    tau[0] = t[0]
    tau[1] = t[1]
    tau[2] = t[2]
    return tau


@kernel(aot="a1 -> f8")
def omega_gamma(omega: np.ndarray) -> float:
    """ω_Γ = ω1 - ω2 + ω3 - ω4 (rad/s)."""
    return float(omega[0] - omega[1] + omega[2] - omega[3])


@kernel(aot="a1, a1, P -> a1")
def gyroscopic_torque(nu: np.ndarray, omega: np.ndarray, p: VehicleParams) -> np.ndarray:
    """Γ = ν × (I_M s13 ω_Γ ẑ), the term that eq. 20 moves to the left-hand side (N m)."""
    h = p.rotor_inertia * p.rotor_spin_13 * omega_gamma(omega)
    g = np.zeros(3)
    g[0] = nu[1] * h
    g[1] = -nu[0] * h
    return g
