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

import math
from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.vehicle.contact import contact_loads_tuple
from firmware_sim.vehicle.hydro import (
    hull_buoyancy,
    hull_cut,
    hydro_loads_tuple,
    point_depth,
    point_wetness,
    thruster_layout_tuple,
    wetness,
    wetness_argument,
)
from firmware_sim.vehicle.kernels import kernel
from firmware_sim.vehicle.rigid_body import cross_tuple
from firmware_sim.vehicle.rotation import Rotmat, rotate_back_tuple, rotate_tuple, rotmat_tuple
from firmware_sim.vehicle.rotors import rotor_hubs, rotor_positions, rotor_torques_tuple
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
from world.terrain import terrain_ceiling, water_here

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
def actuator_rates_into(x: np.ndarray, u: np.ndarray, p: VehicleParams, dx: np.ndarray) -> None:
    """``actuator_rates`` written into the ROTOR and THRUST parts of ``dx``."""
    for i in range(4):
        cmd = min(1.0, max(0.0, u[U_ROTOR + i])) * p.rotor_speed_max_rad_s
        dx[ROTOR + i] = (cmd - x[ROTOR + i]) / p.motor_time_constant_s
    limits = (p.heave_thrust_max_n, p.rear_thrust_max_n, p.rear_thrust_max_n)
    commands = (u[U_HEAVE], u[U_REAR_LEFT], u[U_REAR_RIGHT])
    for i in range(3):
        cmd = min(1.0, max(-1.0, commands[i])) * limits[i]
        dx[THRUST + i] = (cmd - x[THRUST + i]) / p.thruster_time_constant_s


@kernel
def actuator_rates(x: np.ndarray, u: np.ndarray, p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """First-order rotor speed and thruster thrust rates, commands clamped to their limits."""
    dx = np.empty(N_STATE)
    actuator_rates_into(x, u, p, dx)
    return dx[ROTOR:ROTOR + 4].copy(), dx[THRUST:THRUST + 3].copy()


@kernel
def rotor_air_factors(pos: np.ndarray, rotmat: np.ndarray, wet_surface: bool,
                      p: VehicleParams) -> np.ndarray:
    """Each rotor's aerodynamic effectiveness: 1 in air, 0 with its hub under water."""
    hubs = rotor_positions(p)
    air = np.empty(4)
    for i in range(4):
        depth = point_depth(pos, rotmat, hubs[i])
        air[i] = 1.0 - point_wetness(depth, p.rotor_wet_band_m, wet_surface)
    return air


@kernel
def point_depth_tuple(depth: float, r: Rotmat, b0: float, b1: float, b2: float) -> float:
    """``point_depth`` of the body point (b0, b1, b2) of a vehicle at ``depth``."""
    return depth + r[6] * b0 + r[7] * b1 + r[8] * b2


@kernel
def evaluate_into(x: np.ndarray, u: np.ndarray, p: VehicleParams, w: WorldParams,
                  dx: np.ndarray, diag: np.ndarray) -> None:
    """``evaluate`` written into ``dx`` (N_STATE) and ``diag`` (N_DIAG), neither of them x.

    The same arithmetic as the array expressions it replaced, operation for operation (the
    results are pinned to the bit: tests/test_physics_bits.py), on scalars and tuples: the
    small arrays cost more to allocate than to compute."""
    pos0, pos1, pos2 = x[POS], x[POS + 1], x[POS + 2]
    qw, qx, qy, qz = x[QUAT], x[QUAT + 1], x[QUAT + 2], x[QUAT + 3]
    vel = (x[VEL], x[VEL + 1], x[VEL + 2])
    nu = (x[RATE], x[RATE + 1], x[RATE + 2])
    omega = (x[ROTOR], x[ROTOR + 1], x[ROTOR + 2], x[ROTOR + 3])
    thrusts = (x[THRUST], x[THRUST + 1], x[THRUST + 2])
    norm2 = 0.0  # np.sum's order
    norm2 += qw * qw
    norm2 += qx * qx
    norm2 += qy * qy
    norm2 += qz * qz
    norm = math.sqrt(norm2)
    r = rotmat_tuple(qw / norm, qx / norm, qy / norm, qz / norm)
    actuator_rates_into(x, u, p, dx)
    omega_dot = (dx[ROTOR], dx[ROTOR + 1], dx[ROTOR + 2], dx[ROTOR + 3])

    # Whether there is water under the vehicle matters only to a part near the surface: where
    # every rotor hub, thruster and the hull are dry whatever the answer, the polygon is not
    # asked (the answer changes nothing: both ways give the same zeros).
    hubs = rotor_hubs(p)
    band = p.rotor_wet_band_m
    rotor_arg = (wetness_argument(point_depth_tuple(pos2, r, *hubs[0]), band),
                 wetness_argument(point_depth_tuple(pos2, r, *hubs[1]), band),
                 wetness_argument(point_depth_tuple(pos2, r, *hubs[2]), band),
                 wetness_argument(point_depth_tuple(pos2, r, *hubs[3]), band))
    layout, _ = thruster_layout_tuple(p)
    band = p.thruster_wet_band_m
    thruster_arg = (
        wetness_argument(point_depth_tuple(pos2, r, *layout[0]), band),
        wetness_argument(point_depth_tuple(pos2, r, *layout[1]), band),
        wetness_argument(point_depth_tuple(pos2, r, *layout[2]), band))
    height, half_height, hm0, hm1, hm2 = hull_cut(pos2, r[6], r[7], r[8], p)
    need_water = not height <= 0.0
    for a in rotor_arg:
        if not a <= 0.0:
            need_water = True
    for a in thruster_arg:
        if not a <= 0.0:
            need_water = True
    wet_surface = need_water and water_here(pos0, pos1, w)

    air = (1.0 - wetness(rotor_arg[0], wet_surface), 1.0 - wetness(rotor_arg[1], wet_surface),
           1.0 - wetness(rotor_arg[2], wet_surface), 1.0 - wetness(rotor_arg[3], wet_surface))
    wet = (wetness(thruster_arg[0], wet_surface), wetness(thruster_arg[1], wet_surface),
           wetness(thruster_arg[2], wet_surface))
    if wet_surface:
        immersion, cob0, cob1, cob2 = hull_buoyancy(height, half_height, hm0, hm1, hm2, p)
    else:
        immersion, cob0, cob1, cob2 = 0.0, 0.0, 0.0, -p.buoyancy_centre_height_m

    lift = 0.0
    for i in range(4):
        lift += p.lift_constant * omega[i] * omega[i] * air[i]
    force0 = 0.0
    force1 = 0.0
    force2 = -lift
    weight = p.mass_kg * w.gravity
    force0 += weight * r[6]
    force1 += weight * r[7]
    force2 += weight * r[8]
    moment0, moment1, moment2 = rotor_torques_tuple(omega, omega_dot, air, p)

    h = hydro_loads_tuple(r, vel, nu, thrusts, wet, immersion, (cob0, cob1, cob2), p, w)
    if immersion <= 0.0:
        immersion = 0.0
    force0 += h[0]
    force1 += h[1]
    force2 += h[2]
    moment0 += h[3]
    moment1 += h[4]
    moment2 += h[5]
    dry = 1.0 - immersion
    wind = rotate_back_tuple(r, w.wind_n, w.wind_e, w.wind_d)
    drag = dry * p.aero_drag_linear
    force0 -= drag * (vel[0] - wind[0])
    force1 -= drag * (vel[1] - wind[1])
    force2 -= drag * (vel[2] - wind[2])
    drag = dry * p.aero_drag_angular
    moment0 -= drag * nu[0]
    moment1 -= drag * nu[1]
    moment2 -= drag * nu[2]

    vel_world = rotate_tuple(r, vel[0], vel[1], vel[2])
    c = contact_loads_tuple((pos0, pos1, pos2), r, vel, nu, vel_world, terrain_ceiling(w), p, w)
    force0 += c[0]
    force1 += c[1]
    force2 += c[2]
    moment0 += c[3]
    moment1 += c[4]
    moment2 += c[5]
    ground_load = c[6]

    mass = p.mass_kg
    inertia = (p.ixx, p.iyy, p.izz)
    k = cross_tuple(nu[0], nu[1], nu[2], mass * vel[0], mass * vel[1], mass * vel[2])
    force0 -= k[0]
    force1 -= k[1]
    force2 -= k[2]
    k = cross_tuple(nu[0], nu[1], nu[2], inertia[0] * nu[0], inertia[1] * nu[1],
                    inertia[2] * nu[2])
    # gyroscopic_torque: ν × (I_M s13 ω_Γ ẑ), whose z is 0
    spin = p.rotor_inertia * p.rotor_spin_13 * (omega[0] - omega[1] + omega[2] - omega[3])
    moment0 -= k[0] + nu[1] * spin
    moment1 -= k[1] + -nu[0] * spin
    moment2 -= k[2] + 0.0

    dx[POS] = vel_world[0]
    dx[POS + 1] = vel_world[1]
    dx[POS + 2] = vel_world[2]
    # quat_derivative
    dx[QUAT] = 0.5 * (-qx * nu[0] - qy * nu[1] - qz * nu[2])
    dx[QUAT + 1] = 0.5 * (qw * nu[0] + qy * nu[2] - qz * nu[1])
    dx[QUAT + 2] = 0.5 * (qw * nu[1] + qz * nu[0] - qx * nu[2])
    dx[QUAT + 3] = 0.5 * (qw * nu[2] + qx * nu[1] - qy * nu[0])
    # added_mass
    dx[VEL] = force0 / (mass + immersion * p.added_mass_x_kg)
    dx[VEL + 1] = force1 / (mass + immersion * p.added_mass_y_kg)
    dx[VEL + 2] = force2 / (mass + immersion * p.added_mass_z_kg)
    dx[RATE] = moment0 / (inertia[0] + immersion * p.added_inertia_x)
    dx[RATE + 1] = moment1 / (inertia[1] + immersion * p.added_inertia_y)
    dx[RATE + 2] = moment2 / (inertia[2] + immersion * p.added_inertia_z)

    diag[D_IMMERSION] = immersion
    shaft = 0.0
    for i in range(4):
        diag[D_ROTOR_AIR + i] = air[i]
        torque = p.drag_constant * omega[i] * omega[i] * air[i] + p.rotor_inertia * omega_dot[i]
        shaft += max(0.0, torque * omega[i])
    diag[D_ROTOR_SHAFT_POWER] = shaft
    for i in range(3):
        diag[D_THRUSTER_WET + i] = wet[i]
        diag[D_THRUSTER_THRUST + i] = thrusts[i] * wet[i]
    diag[D_GROUND_LOAD] = ground_load
    diag[D_HULL_DEPTH] = pos2 - p.buoyancy_centre_height_m * r[8]


@kernel(aot="a1, a1, P, W -> UniTuple(a1, 2)")
def evaluate(x: np.ndarray, u: np.ndarray, p: VehicleParams, w: WorldParams
             ) -> tuple[np.ndarray, np.ndarray]:
    """State derivative ẋ and the diagnostics vector at (x, u)."""
    dx = np.empty(N_STATE)
    diag = np.empty(N_DIAG)
    evaluate_into(x, u, p, w, dx, diag)
    return dx, diag


@kernel(aot="a1, a1, P, W -> a1")
def derivative(x: np.ndarray, u: np.ndarray, p: VehicleParams, w: WorldParams) -> np.ndarray:
    """ẋ = f(x, u) (see the module docstring)."""
    dx, _ = evaluate(x, u, p, w)
    return dx
