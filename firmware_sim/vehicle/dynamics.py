"""The vehicle's equations of motion: ẋ = f(x, u) in air, at the surface and under water.

Linear (body frame, eq. 17 with added mass):
    (m + M_A) V̇ = Rᵀ m g ẑ + F_rotors + F_aero + F_water + F_contact - ν × (m V)
Angular (body frame, eq. 20 with added inertia):
    (I + I_A) ν̇ = τ_rotors + τ_aero + τ_water + τ_contact - ν × (I ν) - Γ
Kinematics: ξ̇ = R V, q̇ = ½ q ⊗ (0, ν). Actuators are first order with limits.

Rotors lose their aerodynamic thrust as their hubs go under water and aquatic thrusters lose
theirs as they leave it (smoothly, over a band), so the state never jumps across the surface.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.vehicle.contact import contact_loads
from firmware_sim.vehicle.hydro import (
    added_mass,
    hydro_loads,
    point_depth,
    point_wetness,
)
from firmware_sim.vehicle.kernels import kernel
from firmware_sim.vehicle.rigid_body import cross, inertia_diagonal
from firmware_sim.vehicle.rotation import quat_derivative, quat_to_rotmat, rotate, rotate_back
from firmware_sim.vehicle.rotors import (
    gyroscopic_torque,
    rotor_positions,
    rotor_thrusts,
    rotor_torques,
)
from firmware_sim.vehicle.state import (
    N_STATE,
    POS,
    QUAT,
    RATE,
    ROTOR,
    THRUST,
    U_HEAVE,
    U_REAR_LEFT,
    U_REAR_RIGHT,
    U_ROTOR,
    VEL,
)
from world.terrain import water_here

if TYPE_CHECKING:
    from firmware_sim.vehicle.params import VehicleParams
    from world.world import WorldParams

# Indices of the diagnostics vector returned by ``evaluate``.
D_IMMERSION = 0  # immersed hull volume fraction
D_ROTOR_AIR = 1  # 1:5, each rotor's aerodynamic effectiveness
D_THRUSTER_WET = 5  # 5:8, each thruster's effectiveness in water
D_ROTOR_SHAFT_POWER = 8  # W, all rotors together (motoring only)
D_THRUSTER_THRUST = 9  # 9:12, effective thrust of each thruster (N)
D_GROUND_LOAD = 12  # N, normal load on the feet
D_HULL_DEPTH = 13  # m, depth of the hull centre below the surface (negative above)
N_DIAG = 14


@kernel
def actuator_rates(x: np.ndarray, u: np.ndarray, p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """First-order rotor speed and thruster thrust rates, commands clamped to their limits."""
    omega_dot = np.empty(4)
    for i in range(4):
        cmd = min(1.0, max(0.0, u[U_ROTOR + i])) * p.rotor_speed_max_rad_s
        omega_dot[i] = (cmd - x[ROTOR + i]) / p.motor_time_constant_s
    limits = (p.heave_thrust_max_n, p.rear_thrust_max_n, p.rear_thrust_max_n)
    commands = (u[U_HEAVE], u[U_REAR_LEFT], u[U_REAR_RIGHT])
    thrust_dot = np.empty(3)
    for i in range(3):
        cmd = min(1.0, max(-1.0, commands[i])) * limits[i]
        thrust_dot[i] = (cmd - x[THRUST + i]) / p.thruster_time_constant_s
    return omega_dot, thrust_dot


@kernel
def rotor_air_factors(pos: np.ndarray, rotmat: np.ndarray, wet_surface: bool, p: VehicleParams
                      ) -> np.ndarray:
    """Each rotor's aerodynamic effectiveness: 1 in air, 0 with its hub under water."""
    hubs = rotor_positions(p)
    air = np.empty(4)
    for i in range(4):
        depth = point_depth(pos, rotmat, hubs[i])
        air[i] = 1.0 - point_wetness(depth, p.rotor_wet_band_m, wet_surface)
    return air


@kernel(aot="a1, a1, P, W -> UniTuple(a1, 2)")
def evaluate(x: np.ndarray, u: np.ndarray, p: VehicleParams, w: WorldParams
             ) -> tuple[np.ndarray, np.ndarray]:
    """State derivative ẋ and the diagnostics vector at (x, u)."""
    pos = x[POS:POS + 3]
    q = x[QUAT:QUAT + 4]
    vel = x[VEL:VEL + 3]
    nu = x[RATE:RATE + 3]
    omega = x[ROTOR:ROTOR + 4]
    thrusts = x[THRUST:THRUST + 3]
    rotmat = quat_to_rotmat(q / np.sqrt(np.sum(q * q)))
    omega_dot, thrust_dot = actuator_rates(x, u, p)

    wet_surface = water_here(pos[0], pos[1], w)
    air = rotor_air_factors(pos, rotmat, wet_surface, p)
    f_rotor = rotor_thrusts(omega, p) * air
    force = np.zeros(3)
    force[2] = -np.sum(f_rotor)
    force += p.mass_kg * w.gravity * rotmat[2, :]
    moment = rotor_torques(omega, omega_dot, air, p)

    h_force, h_moment, immersion, wet = hydro_loads(pos, rotmat, vel, nu, thrusts, wet_surface,
                                                    p, w)
    force += h_force
    moment += h_moment
    dry = 1.0 - immersion
    wind = np.array([w.wind_n, w.wind_e, w.wind_d])
    force -= dry * p.aero_drag_linear * (vel - rotate_back(rotmat, wind))
    moment -= dry * p.aero_drag_angular * nu

    c_force, c_moment, ground_load = contact_loads(pos, rotmat, vel, nu, p, w)
    force += c_force
    moment += c_moment

    add_lin, add_rot = added_mass(immersion, p)
    inertia = inertia_diagonal(p)
    mass = p.mass_kg
    force -= cross(nu, mass * vel)
    moment -= cross(nu, inertia * nu) + gyroscopic_torque(nu, omega, p)

    dx = np.empty(N_STATE)
    dx[POS:POS + 3] = rotate(rotmat, vel)
    dx[QUAT:QUAT + 4] = quat_derivative(q, nu)
    dx[VEL:VEL + 3] = force / (mass + add_lin)
    dx[RATE:RATE + 3] = moment / (inertia + add_rot)
    dx[ROTOR:ROTOR + 4] = omega_dot
    dx[THRUST:THRUST + 3] = thrust_dot

    diag = np.zeros(N_DIAG)
    diag[D_IMMERSION] = immersion
    diag[D_ROTOR_AIR:D_ROTOR_AIR + 4] = air
    shaft = 0.0
    for i in range(4):
        torque = p.drag_constant * omega[i] * omega[i] * air[i] + p.rotor_inertia * omega_dot[i]
        shaft += max(0.0, torque * omega[i])
    diag[D_ROTOR_SHAFT_POWER] = shaft
    diag[D_THRUSTER_WET:D_THRUSTER_WET + 3] = wet
    diag[D_THRUSTER_THRUST:D_THRUSTER_THRUST + 3] = thrusts * wet
    diag[D_GROUND_LOAD] = ground_load
    diag[D_HULL_DEPTH] = pos[2] - p.buoyancy_centre_height_m * rotmat[2, 2]
    return dx, diag


@kernel(aot="a1, a1, P, W -> a1")
def derivative(x: np.ndarray, u: np.ndarray, p: VehicleParams, w: WorldParams) -> np.ndarray:
    """ẋ = f(x, u) (see the module docstring)."""
    dx, _ = evaluate(x, u, p, w)
    return dx
