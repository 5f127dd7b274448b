"""Rotations: unit quaternions inside, Euler angles (ZYX, the paper's eq. 6) for reporting.

A quaternion q = (w, x, y, z) rotates body (FRD) vectors into the world (NED): v_world = R(q)
v_body. Euler angles η = (φ, θ, ψ) are roll, pitch, yaw with R = Rz(ψ) Ry(θ) Rx(φ). W_η (eq. 8)
maps η̇ to body rates ν; its inverse (eq. 7) is singular at θ = ±90°, which is why the state
carries a quaternion.
"""

from __future__ import annotations

import math

import numpy as np

from firmware_sim.vehicle.kernels import kernel

#: A rotation matrix as the compiled physics passes it between its kernels: its nine entries,
#: row by row (a tuple lives in registers; a 3x3 array is an allocation per call).
Rotmat = tuple[float, float, float, float, float, float, float, float, float]


@kernel
def rotmat_tuple(w: float, x: float, y: float, z: float) -> Rotmat:
    """``quat_to_rotmat`` of (w, x, y, z), row by row."""
    return (1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y))


@kernel(aot="a1 -> a2")
def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix body -> world of the unit quaternion q = (w, x, y, z)."""
    t = rotmat_tuple(q[0], q[1], q[2], q[3])
    r = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            r[i, j] = t[3 * i + j]
    return r


@kernel(aot="a1, a1 -> a1")
def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b."""
    out = np.empty(4)
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]
    return out


@kernel(aot="a1, a1 -> a1")
def quat_derivative(q: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """q̇ = ½ q ⊗ (0, ν) for body rates ν (rad/s)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    p, qq, r = nu[0], nu[1], nu[2]
    out = np.empty(4)
    out[0] = 0.5 * (-x * p - y * qq - z * r)
    out[1] = 0.5 * (w * p + y * r - z * qq)
    out[2] = 0.5 * (w * qq + z * p - x * r)
    out[3] = 0.5 * (w * r + x * qq - y * p)
    return out


@kernel(aot="f8, f8, f8 -> a1")
def euler_to_quat(phi: float, theta: float, psi: float) -> np.ndarray:
    """Unit quaternion of ZYX Euler angles (rad)."""
    cr, sr = math.cos(phi / 2.0), math.sin(phi / 2.0)
    cp, sp = math.cos(theta / 2.0), math.sin(theta / 2.0)
    cy, sy = math.cos(psi / 2.0), math.sin(psi / 2.0)
    q = np.empty(4)
    q[0] = cr * cp * cy + sr * sp * sy
    q[1] = sr * cp * cy - cr * sp * sy
    q[2] = cr * sp * cy + sr * cp * sy
    q[3] = cr * cp * sy - sr * sp * cy
    return q


@kernel(aot="a1 -> a1")
def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (φ, θ, ψ) in rad; θ in [-π/2, π/2], φ and ψ in (-π, π]."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    out = np.empty(3)
    out[0] = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    s = min(1.0, max(-1.0, s))
    out[1] = math.asin(s)
    out[2] = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return out


@kernel(aot="f8, f8, f8 -> a2")
def euler_to_rotmat(phi: float, theta: float, psi: float) -> np.ndarray:
    """The paper's eq. 6: R = Rz(ψ) Ry(θ) Rx(φ), body -> world."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cs, ss = math.cos(psi), math.sin(psi)
    r = np.empty((3, 3))
    r[0, 0] = cs * ct
    r[0, 1] = cs * st * sf - ss * cf
    r[0, 2] = cs * st * cf + ss * sf
    r[1, 0] = ss * ct
    r[1, 1] = ss * st * sf + cs * cf
    r[1, 2] = ss * st * cf - cs * sf
    r[2, 0] = -st
    r[2, 1] = ct * sf
    r[2, 2] = ct * cf
    return r


@kernel(aot="f8, f8 -> a2")
def w_eta(phi: float, theta: float) -> np.ndarray:
    """The paper's eq. 8: ν = W_η η̇."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    w = np.zeros((3, 3))
    w[0, 0] = 1.0
    w[0, 2] = -st
    w[1, 1] = cf
    w[1, 2] = ct * sf
    w[2, 1] = -sf
    w[2, 2] = ct * cf
    return w


@kernel(aot="f8, f8 -> a2")
def w_eta_inv(phi: float, theta: float) -> np.ndarray:
    """The paper's eq. 7: η̇ = W_η⁻¹ ν. Singular at θ = ±π/2."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, tt = math.cos(theta), math.tan(theta)
    w = np.zeros((3, 3))
    w[0, 0] = 1.0
    w[0, 1] = sf * tt
    w[0, 2] = cf * tt
    w[1, 1] = cf
    w[1, 2] = -sf
    w[2, 1] = sf / ct
    w[2, 2] = cf / ct
    return w


@kernel(aot="f8, f8, f8, f8 -> a2")
def w_eta_inv_dot(phi: float, theta: float, phi_dot: float, theta_dot: float) -> np.ndarray:
    """d/dt W_η⁻¹ (the matrix of eq. 23, differentiated correctly)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    tt = st / ct
    sec2 = 1.0 / (ct * ct)
    d = np.zeros((3, 3))
    d[0, 1] = phi_dot * cf * tt + theta_dot * sf * sec2
    d[0, 2] = -phi_dot * sf * tt + theta_dot * cf * sec2
    d[1, 1] = -phi_dot * sf
    d[1, 2] = -phi_dot * cf
    d[2, 1] = phi_dot * cf / ct + theta_dot * sf * st * sec2
    d[2, 2] = -phi_dot * sf / ct + theta_dot * cf * st * sec2
    return d


@kernel
def rotate_tuple(r: Rotmat, v0: float, v1: float, v2: float) -> tuple[float, float, float]:
    """``rotate`` with the matrix a ``Rotmat``, on scalars."""
    return (r[0] * v0 + r[1] * v1 + r[2] * v2,
            r[3] * v0 + r[4] * v1 + r[5] * v2,
            r[6] * v0 + r[7] * v1 + r[8] * v2)


@kernel
def rotate_back_tuple(r: Rotmat, v0: float, v1: float, v2: float
                      ) -> tuple[float, float, float]:
    """``rotate_back`` with the matrix a ``Rotmat``, on scalars."""
    return (r[0] * v0 + r[3] * v1 + r[6] * v2,
            r[1] * v0 + r[4] * v1 + r[7] * v2,
            r[2] * v0 + r[5] * v1 + r[8] * v2)


@kernel(aot="a2, a1 -> a1")
def rotate(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """r @ v for a 3x3 matrix (hand-written: numba sends @ to BLAS, slow at this size)."""
    out = np.empty(3)
    for i in range(3):
        out[i] = r[i, 0] * v[0] + r[i, 1] * v[1] + r[i, 2] * v[2]
    return out


@kernel(aot="a2, a1 -> a1")
def rotate_back(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """r.T @ v for a 3x3 matrix: world -> body when r is body -> world."""
    out = np.empty(3)
    for i in range(3):
        out[i] = r[0, i] * v[0] + r[1, i] * v[1] + r[2, i] * v[2]
    return out
