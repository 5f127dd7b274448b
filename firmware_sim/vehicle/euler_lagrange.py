"""Euler-Lagrange rotational dynamics (the paper's eqs. 25-31), written separately from eq. 21.

This module is a cross-check of the Newton-Euler body-rate equations in ``rigid_body``. It uses
plain numpy and shares no code with the Newton-Euler path: W_η and the gyroscopic torque Γ are
computed again here. The tests show that both give the same Euler-angle accelerations.

Generalised coordinates are the ZYX Euler angles η = (φ, θ, ψ) (rad), so R = Rz(ψ) Ry(θ) Rx(φ).
The body rates are ν = W_η η̇ (eq. 8), with

    W_η = [[1, 0, -Sθ], [0, Cφ, Cθ Sφ], [0, -Sφ, Cθ Cφ]].

These kinematics hold for any right-handed pair of body and world frames, so the equations below
apply unchanged to the package's FRD body frame and NED world frame.

- Rotational kinetic energy (eqs. 25, 29): E_rot = ½ νᵀ I ν = ½ η̇ᵀ J η̇, I = diag(Ixx, Iyy, Izz).
- Eq. 27: J(η) = W_ηᵀ I W_η. Written out (eq. 28):

      J11 = Ixx,  J12 = 0,  J13 = -Ixx Sθ,
      J22 = Iyy Cφ² + Izz Sφ²,  J23 = (Iyy - Izz) Cφ Sφ Cθ,
      J33 = Ixx Sθ² + Iyy Sφ² Cθ² + Izz Cφ² Cθ².

  J is symmetric, and positive definite when Cθ ≠ 0 (det J = Ixx Iyy Izz Cθ²).
- Eq. 30: J η̈ + C(η, η̇) η̇ = Q, where C η̇ = J̇ η̇ - ½ ∂(η̇ᵀ J η̇)/∂η.
- Eq. 31: C(η, η̇) written out, as given by Luukkonen (2011, "Modelling and control of
  quadcopter"). Its C η̇ equals the C η̇ built from the Christoffel symbols of J,

      C_ij = Σ_k ½ (∂J_ij/∂η_k + ∂J_ik/∂η_j - ∂J_jk/∂η_i) η̇_k.

  The two matrices are different: they differ by a skew-symmetric matrix that gives zero when it
  multiplies η̇. For both of them, J̇ - 2C is skew-symmetric.
- The equation of motion solved here:
  η̈ = J⁻¹ (W_ηᵀ (τ_B - Γ) - C η̇), with Γ = ν × (I_M s13 ω_Γ ẑ) and ω_Γ = ω1 - ω2 + ω3 - ω4.

Units are SI: rad, rad/s and rad/s² for η, η̇ and η̈; N m for torques; kg m² for inertias;
rad/s for rotor speeds. Rotor speeds are magnitudes, and ``rotor_spin_13`` gives the spin
sense, as in ``rotors``.

Corrections to the paper:

1. Generalised torque. The paper writes τ = τ_B in eq. 30. The torque that does work on η is
   Q = W_ηᵀ τ_B, because the virtual work is τ_B · δθ_body = τ_B · W_η δη. So τ = τ_B holds only
   when W_η = I, that is at φ = θ = 0, which is the only case the paper's worked example uses.
   The gyroscopic body torque Γ of eq. 20 is mapped to η in the same way, as W_ηᵀ Γ.
2. Eq. 28, J33. The paper prints Iyy Sθ² Cθ². The correct term is Iyy Sφ² Cθ².
3. Eq. 31. The OCR'd text writes ψ̇ as φ̇ in C12, C13, C21, C23, C31 and C32. It also drops the
   square on Sφ² in C21, prints C23 under the name C33, and merges C31 and C32 into one line.
   This module uses Luukkonen's published entries. Checked against the Christoffel form (see
   above), they needed no further correction.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from firmware_sim.vehicle.params import VehicleParams

ArrayLike3 = Sequence[float] | np.ndarray

# At |cos θ| below this, J is numerically singular (gimbal lock), so there is no unique η̈.
_GIMBAL_LOCK_COS = 1e-9


def _angles(eta: ArrayLike3) -> tuple[float, float, float, float]:
    """(Sφ, Cφ, Sθ, Cθ)."""
    phi, theta = float(eta[0]), float(eta[1])
    return math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)


def w_eta_matrix(eta: ArrayLike3) -> npt.NDArray[np.float64]:
    """Eq. 8: W_η, mapping η̇ to the body rates, ν = W_η η̇ (dimensionless, (3, 3))."""
    sf, cf, st, ct = _angles(eta)
    return np.array([
        [1.0, 0.0, -st],
        [0.0, cf, ct * sf],
        [0.0, -sf, ct * cf],
    ])


def inertia_matrix(p: VehicleParams) -> npt.NDArray[np.float64]:
    """I = diag(Ixx, Iyy, Izz) of eqs. 9-11 (kg m²)."""
    return np.diag([p.ixx, p.iyy, p.izz])


def jacobian_j(eta: ArrayLike3, p: VehicleParams) -> npt.NDArray[np.float64]:
    """Eq. 27: J(η) = W_ηᵀ I W_η (kg m², (3, 3))."""
    w = w_eta_matrix(eta)
    return w.T @ inertia_matrix(p) @ w


def jacobian_j_explicit(eta: ArrayLike3, p: VehicleParams) -> np.ndarray:
    """Eq. 28 written out, with J33 corrected to Ixx Sθ² + Iyy Sφ² Cθ² + Izz Cφ² Cθ²."""
    sf, cf, st, ct = _angles(eta)
    ixx, iyy, izz = p.ixx, p.iyy, p.izz
    j13 = -ixx * st
    j22 = iyy * cf * cf + izz * sf * sf
    j23 = (iyy - izz) * cf * sf * ct
    j33 = ixx * st * st + iyy * sf * sf * ct * ct + izz * cf * cf * ct * ct
    return np.array([
        [ixx, 0.0, j13],
        [0.0, j22, j23],
        [j13, j23, j33],
    ])


def jacobian_j_partials(eta: ArrayLike3, p: VehicleParams) -> np.ndarray:
    """∂J/∂η_k for k = φ, θ, ψ, computed analytically: (3, 3, 3), index [k, i, j].

    J does not depend on ψ, so the slice for k = ψ is zero.
    """
    sf, cf, st, ct = _angles(eta)
    ixx, iyy, izz = p.ixx, p.iyy, p.izz
    d = iyy - izz
    out = np.zeros((3, 3, 3))
    # ∂/∂φ
    out[0, 1, 1] = -2.0 * d * sf * cf
    out[0, 1, 2] = out[0, 2, 1] = d * ct * (cf * cf - sf * sf)
    out[0, 2, 2] = 2.0 * d * sf * cf * ct * ct
    # ∂/∂θ
    out[1, 0, 2] = out[1, 2, 0] = -ixx * ct
    out[1, 1, 2] = out[1, 2, 1] = -d * sf * cf * st
    out[1, 2, 2] = 2.0 * st * ct * (ixx - iyy * sf * sf - izz * cf * cf)
    return out


def jacobian_j_dot(eta: ArrayLike3, eta_dot: ArrayLike3, p: VehicleParams) -> np.ndarray:
    """J̇ = Σ_k ∂J/∂η_k η̇_k (kg m²/s, (3, 3))."""
    j_dot: npt.NDArray[np.float64] = np.einsum(
        "kij,k->ij", jacobian_j_partials(eta, p), np.asarray(eta_dot, dtype=float))
    return j_dot


def coriolis_c(eta: ArrayLike3, eta_dot: ArrayLike3, p: VehicleParams) -> np.ndarray:
    """Eq. 31 in Luukkonen's (2011) form: C(η, η̇) (kg m²/s, (3, 3))."""
    sf, cf, st, ct = _angles(eta)
    phd, thd, psd = float(eta_dot[0]), float(eta_dot[1]), float(eta_dot[2])
    ixx, iyy, izz = p.ixx, p.iyy, p.izz
    sf2, cf2 = sf * sf, cf * cf
    c = np.zeros((3, 3))
    c[0, 1] = ((iyy - izz) * (thd * cf * sf + psd * sf2 * ct)
               + (izz - iyy) * psd * cf2 * ct - ixx * psd * ct)
    c[0, 2] = (izz - iyy) * psd * cf * sf * ct * ct
    c[1, 0] = ((izz - iyy) * (thd * cf * sf + psd * sf2 * ct)
               + (iyy - izz) * psd * cf2 * ct + ixx * psd * ct)
    c[1, 1] = (izz - iyy) * phd * cf * sf
    c[1, 2] = (-ixx * psd * st * ct + iyy * psd * sf2 * st * ct
               + izz * psd * cf2 * st * ct)
    c[2, 0] = (iyy - izz) * psd * ct * ct * sf * cf - ixx * thd * ct
    c[2, 1] = ((izz - iyy) * (thd * cf * sf * st + phd * sf2 * ct)
               + (iyy - izz) * phd * cf2 * ct
               + ixx * psd * st * ct - iyy * psd * sf2 * st * ct - izz * psd * cf2 * st * ct)
    c[2, 2] = ((iyy - izz) * phd * cf * sf * ct * ct
               - iyy * thd * sf2 * ct * st - izz * thd * cf2 * ct * st
               + ixx * thd * ct * st)
    return c


def coriolis_c_christoffel(eta: ArrayLike3, eta_dot: ArrayLike3, p: VehicleParams
                           ) -> np.ndarray:
    """C_ij = Σ_k ½ (∂J_ij/∂η_k + ∂J_ik/∂η_j - ∂J_jk/∂η_i) η̇_k (kg m²/s, (3, 3))."""
    dj = jacobian_j_partials(eta, p)  # [k, i, j]
    qd = np.asarray(eta_dot, dtype=float)
    term_k: npt.NDArray[np.float64] = np.einsum("kij,k->ij", dj, qd)   # Σ_k ∂_k J_ij η̇_k
    term_j: npt.NDArray[np.float64] = np.einsum("jik,k->ij", dj, qd)   # Σ_k ∂_j J_ik η̇_k
    term_i: npt.NDArray[np.float64] = np.einsum("ijk,k->ij", dj, qd)   # Σ_k ∂_i J_jk η̇_k
    return 0.5 * (term_k + term_j - term_i)


def gyroscopic_torque_body(nu: ArrayLike3, omega_rotors: ArrayLike3, p: VehicleParams
                           ) -> np.ndarray:
    """Γ = ν × (I_M s13 ω_Γ ẑ), the rotors' gyroscopic body torque of eq. 20 (N m)."""
    omega = np.asarray(omega_rotors, dtype=float)
    omega_g = omega[0] - omega[1] + omega[2] - omega[3]
    h = np.array([0.0, 0.0, p.rotor_inertia * p.rotor_spin_13 * omega_g])
    return np.cross(np.asarray(nu, dtype=float), h)


def euler_angle_acceleration(eta: ArrayLike3, eta_dot: ArrayLike3, tau_body: ArrayLike3,
                             omega_rotors: ArrayLike3, p: VehicleParams) -> np.ndarray:
    """η̈ = J⁻¹ (W_ηᵀ (τ_B - Γ) - C η̇) (rad/s²).

    ``tau_body`` is the body-frame torque τ_B (N m). ``omega_rotors`` holds the four rotor
    speed magnitudes (rad/s). Raises ValueError at gimbal lock (cos θ ≈ 0), where J is singular.
    """
    if abs(math.cos(float(eta[1]))) < _GIMBAL_LOCK_COS:
        raise ValueError(f"theta = {float(eta[1])!r} rad is at gimbal lock; J(eta) is singular")
    qd = np.asarray(eta_dot, dtype=float)
    w = w_eta_matrix(eta)
    gamma = gyroscopic_torque_body(w @ qd, omega_rotors, p)
    generalised = w.T @ (np.asarray(tau_body, dtype=float) - gamma)
    rhs = generalised - coriolis_c(eta, qd, p) @ qd
    return np.linalg.solve(jacobian_j(eta, p), rhs)
