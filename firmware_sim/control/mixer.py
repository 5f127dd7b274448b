"""Mixers: desired body forces and torques -> actuator commands, in air and under water.

Frames: body FRD (x forward, y right, z down). Torques are about the centre of mass in N m,
forces in N.

Air (the "+" quadrotor, eqs. 12-16 in FRD, see ``firmware_sim.vehicle.rotors``):

    T  = k (ω1² + ω2² + ω3² + ω4²)            collective thrust along body -z (up)
    τx = l k (ω4² - ω2²)                       roll, right side down positive
    τy = l k (ω1² - ω3²)                       pitch, nose up positive
    τz = -s13 b (ω1² - ω2² + ω3² - ω4²)        yaw, nose right positive

i.e. (T, τ) = M ω² with the 4x4 allocation matrix M of ``allocation_matrix``. ``mix_air``
inverts M exactly (the yaw sign follows ``rotor_spin_13``) and then resolves saturation with
the usual priority: roll/pitch first, yaw second, collective thrust last (a vehicle that keeps
its attitude and loses some climb recovers; one that keeps thrust and loses attitude does not).
The rotor-inertia reaction I_M ω̇ of eq. 13 is a transient and is not inverted here: the yaw
loop sees it as part of its plant (a lead) and the design includes it.

Water (the paper's section 5): a heave thruster along body +z (+ dives) and two rear thrusters
along body +x at y = ∓rear_thruster_y_m (left, right):

    Z = F_heave,   X = F_L + F_R,   N = y_r (F_L - F_R)   (yaw moment, nose right positive)

``mix_water`` inverts this, giving yaw priority over surge when the rear motors saturate (the
heading is what keeps the vehicle on its track; surge can wait).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from firmware_sim.vehicle.params import VehicleParams


def allocation_matrix(p: VehicleParams) -> np.ndarray:
    """M (4x4) with (T [N], τx, τy, τz [N m]) = M @ ω² (ω in rad/s), steady state in air."""
    k, b, lk = p.lift_constant, p.drag_constant, p.arm_length_m * p.lift_constant
    s = p.rotor_spin_13
    return np.array([
        [k, k, k, k],
        [0.0, -lk, 0.0, lk],
        [lk, 0.0, -lk, 0.0],
        [-s * b, s * b, -s * b, s * b],
    ])


def rotor_wrench(omega: np.ndarray, p: VehicleParams) -> np.ndarray:
    """(T [N], τx, τy, τz [N m]) produced in air by steady rotor speeds ω (rad/s)."""
    omega = np.asarray(omega, dtype=float)
    wrench: npt.NDArray[np.float64] = allocation_matrix(p) @ (omega * omega)
    return wrench


def hover_rotor_speed(p: VehicleParams, gravity: float) -> float:
    """ω_h = sqrt(m g / 4k) (rad/s): each rotor's speed in level hover out of ground effect."""
    return float(np.sqrt(p.mass_kg * gravity / (4.0 * p.lift_constant)))


def max_thrust(p: VehicleParams) -> float:
    """Collective thrust with every rotor at rotor_speed_max (N)."""
    return 4.0 * p.lift_constant * p.rotor_speed_max_rad_s ** 2


def mix_air(thrust_n: float, torque_nm: np.ndarray, p: VehicleParams) -> np.ndarray:
    """Rotor speed commands (fractions of rotor_speed_max, 0..1) for a desired collective
    thrust T (N, along body -z) and body torque (τx, τy, τz) (N m, FRD).

    Exact inverse of eqs. 12-16 while no rotor saturates. Under saturation the roll/pitch
    part is scaled down only if it alone does not fit, then yaw is scaled down to fit the
    remaining headroom, then the collective is moved (thrust is given up last).
    """
    torque = np.asarray(torque_nm, dtype=float)
    minv = np.linalg.inv(allocation_matrix(p))
    span = p.rotor_speed_max_rad_s ** 2  # admissible ω² lies in [0, span]
    rp = minv[:, 1] * torque[0] + minv[:, 2] * torque[1]
    yaw = minv[:, 3] * torque[2]
    spread = np.ptp(rp)
    if spread > span:
        rp = rp * (span / spread)
    # Largest α in [0, 1] with max(rp + α yaw) - min(rp + α yaw) <= span: every pair (i, j)
    # gives (rp_i - rp_j) + α (yaw_i - yaw_j) <= span, a bound on α when yaw_i > yaw_j.
    d_rp = rp[:, None] - rp[None, :]
    d_yaw = yaw[:, None] - yaw[None, :]
    alpha = 1.0
    pos = d_yaw > 0.0
    if np.any(pos):
        alpha = float(np.clip(np.min((span - d_rp[pos]) / d_yaw[pos]), 0.0, 1.0))
    diff = rp + alpha * yaw
    collective = thrust_n / (4.0 * p.lift_constant)
    collective = min(max(collective, -float(np.min(diff))), span - float(np.max(diff)))
    omega_sq: npt.NDArray[np.float64] = np.clip(collective + diff, 0.0, span)
    return np.sqrt(omega_sq) / p.rotor_speed_max_rad_s


def rear_arm(p: VehicleParams) -> float:
    """Yaw moment arm of the rear thrusters (m): N = y_r (F_L - F_R)."""
    return p.rear_thruster_y_m


def water_wrench(thrusts: np.ndarray, p: VehicleParams) -> np.ndarray:
    """(Z [N, +down], X [N, +forward], N [N m, +nose right]) of aquatic thrusts (heave, rear
    left, rear right) (N), fully submerged."""
    heave, left, right = (float(t) for t in thrusts)
    return np.array([heave, left + right, rear_arm(p) * (left - right)])


def mix_water(heave_n: float, surge_n: float, yaw_nm: float, p: VehicleParams) -> np.ndarray:
    """Aquatic thruster commands (heave, rear left, rear right), fractions in -1..1, for a
    desired heave force Z (N, + dives), surge force X (N, + forward) and yaw moment N (N m,
    + nose right). Yaw has priority over surge on the shared rear motors."""
    f_max = p.rear_thrust_max_n
    diff = yaw_nm / (2.0 * rear_arm(p))
    diff = min(max(diff, -f_max), f_max)
    head = f_max - abs(diff)
    common = min(max(surge_n / 2.0, -head), head)
    heave = min(max(heave_n / p.heave_thrust_max_n, -1.0), 1.0)
    return np.array([heave, (common + diff) / f_max, (common - diff) / f_max])
