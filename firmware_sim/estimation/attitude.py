"""Attitude: an explicit complementary filter (Mahony et al. 2008) on a unit quaternion.

    ω̂ = ω_gyro − b̂ + k_a w_a (a × v̂) + k_m e_ψ,      b̂̇ = −k_i (w_a (a × v̂) + e_ψ)
    q̇ = ½ q ⊗ (0, ω̂)

- a = f/|f| is the measured "up" in body axes (at rest the accelerometer reads the reaction
  to gravity) and v̂ = R̂ᵀ(0, 0, −1) the estimated one; for a small body-frame attitude error φ,
  a × v̂ = −φ⊥, so the correction turns the estimate toward the truth. The accelerometer is a
  gravity reference only when the vehicle is not accelerating: its weight w_a falls linearly
  from 1 at |f| = g to 0 at | |f| − g | = ``accel_gate`` · g (a tumble, a hard manoeuvre, an
  impact), leaving the gyro alone.
- The compass corrects yaw only: the measured field is rotated into the world with R̂, its
  horizontal angle from north (declination 0) is the heading error e, and the correction is a
  rotation about the world's vertical, −k_m e R̂ᵀ ẑ, so a disturbed compass cannot tilt the
  estimate. It is held between compass samples (50 Hz).
- The same errors drive the gyro-bias integrator (k_i), clamped to ±``bias_limit``.

The gyro is integrated with the mean of the previous and current bias-corrected rates
(trapezoid) and the quaternion renormalised each step. The update is a compiled kernel over the
filter's state array (``fastloop.estimation.attitude_update``, which the fused fast loop calls
too); the alignment, the compass hook and the GPS tilt reference, which run at the slow
sensors' rates, are Python on the same array.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_sim.fastloop import estimation as fe
from firmware_sim.fastloop.estimation import euler_from_quat
from firmware_sim.sensors.compass import tilt_compensated_heading

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

__all__ = ["AttitudeFilter", "AttitudeParams", "VelocityReference", "euler_from_quat",
           "quat_from_euler", "tilt_from_accel"]


@dataclass(frozen=True)
class AttitudeParams:
    """Complementary-filter gains (rad/s per rad of error) and limits."""

    accel_kp: float = 0.4
    mag_kp: float = 0.3
    bias_ki: float = 0.03
    accel_gate: float = 0.15  # fraction of g
    gps_window_s: float = 1.0  # span of the GPS-velocity tilt reference
    gps_timeout_s: float = 0.5  # the GPS reference is used for this long after each fix
    startup_s: float = 3.0  # gains are ×startup_gain for this long after alignment
    startup_gain: float = 5.0
    bias_limit_rad_s: float = math.radians(5.0)
    gravity_m_s2: float = 9.80665
    declination_rad: float = 0.0


def quat_from_euler(roll: float, pitch: float, yaw: float) -> Quat:
    cr, sr = math.cos(roll / 2.0), math.sin(roll / 2.0)
    cp, sp = math.cos(pitch / 2.0), math.sin(pitch / 2.0)
    cy, sy = math.cos(yaw / 2.0), math.sin(yaw / 2.0)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def tilt_from_accel(accel: Vec3) -> tuple[float, float]:
    """Roll and pitch (rad) of a vehicle at rest from its specific force (FRD)."""
    fx, fy, fz = accel
    return math.atan2(-fy, -fz), math.atan2(fx, math.sqrt(fy * fy + fz * fz))


class AttitudeFilter:
    """The filter's state: quaternion (w, x, y, z) body → world and the gyro bias (rad/s).

    The state and the constants the update reads are float64 arrays (layouts
    ``fastloop.estimation.ATT_*`` and ``ATTK_*``): its own, or views into an estimator's
    (``state``, ``consts``), which the compiled update ``attitude_update`` works on."""

    __slots__ = ("_k", "_s", "params")

    def __init__(self, params: AttitudeParams | None = None, state: np.ndarray | None = None,
                 consts: np.ndarray | None = None) -> None:
        self.params = p = params or AttitudeParams()
        self._s = s = np.empty(fe.ATT_N) if state is None else state
        self._k = k = np.empty(fe.ATTK_N) if consts is None else consts
        s[:] = 0.0
        s[fe.ATT_Q] = 1.0
        s[fe.ATT_GPS_UNTIL] = -math.inf
        s[fe.ATT_BOOST_UNTIL] = -math.inf
        k[fe.ATTK_ACCEL_KP] = p.accel_kp
        k[fe.ATTK_MAG_KP] = p.mag_kp
        k[fe.ATTK_BIAS_KI] = p.bias_ki
        k[fe.ATTK_ACCEL_GATE] = p.accel_gate
        k[fe.ATTK_STARTUP_GAIN] = p.startup_gain
        k[fe.ATTK_BIAS_LIMIT] = p.bias_limit_rad_s
        k[fe.ATTK_GRAVITY] = p.gravity_m_s2

    @property
    def state(self) -> np.ndarray:
        """The state array (``fastloop.estimation.ATT_*``)."""
        return self._s

    @property
    def consts(self) -> np.ndarray:
        """The constants array (``fastloop.estimation.ATTK_*``)."""
        return self._k

    @property
    def q(self) -> Quat:
        w, x, y, z = self._s[fe.ATT_Q:fe.ATT_Q + 4].tolist()
        return w, x, y, z

    @q.setter
    def q(self, value: Quat) -> None:
        self._s[fe.ATT_Q:fe.ATT_Q + 4] = value

    @property
    def bias(self) -> np.ndarray:
        """The gyro bias estimate (rad/s): a view, writable."""
        return self._s[fe.ATT_BIAS:fe.ATT_BIAS + 3]

    @property
    def aligned(self) -> bool:
        return bool(self._s[fe.ATT_ALIGNED])

    @aligned.setter
    def aligned(self, value: bool) -> None:
        self._s[fe.ATT_ALIGNED] = 1.0 if value else 0.0

    def align(self, accel: Vec3, field_body: Vec3 | None, yaw_rad: float = 0.0,
              time_s: float = 0.0) -> None:
        """Start at ``time_s`` from the accelerometer's tilt and the compass heading (or
        ``yaw_rad`` without a compass sample); the gains are boosted for ``startup_s``."""
        s = self._s
        s[fe.ATT_T] = time_s
        roll, pitch = tilt_from_accel(accel)
        if field_body is not None:
            yaw_rad = tilt_compensated_heading(field_body, roll, pitch,
                                               self.params.declination_rad)
        self.q = quat_from_euler(roll, pitch, yaw_rad)
        self.aligned = True
        s[fe.ATT_BOOST_UNTIL] = time_s + self.params.startup_s

    def gps_tilt_error(self, error_world: Vec3, time_s: float) -> None:
        """Take a tilt error measured against GPS velocity (world axes, rad, see
        ``VelocityReference``): used instead of the accelerometer's until the timeout."""
        w, x, y, z = self.q
        ex, ey, ez = error_world
        # e_body = -R̂ᵀ e_world
        self._s[fe.ATT_GPS_E:fe.ATT_GPS_E + 3] = (
            -((1.0 - 2.0 * (y * y + z * z)) * ex + 2.0 * (x * y + w * z) * ey
              + 2.0 * (x * z - w * y) * ez),
            -(2.0 * (x * y - w * z) * ex + (1.0 - 2.0 * (x * x + z * z)) * ey
              + 2.0 * (y * z + w * x) * ez),
            -(2.0 * (x * z + w * y) * ex + 2.0 * (y * z - w * x) * ey
              + (1.0 - 2.0 * (x * x + y * y)) * ez))
        self._s[fe.ATT_GPS_UNTIL] = time_s + self.params.gps_timeout_s

    def gps_lost(self) -> None:
        fe.attitude_gps_lost(self._s)

    def compass(self, field_body: Vec3) -> None:
        """Take a compass sample: recompute the yaw correction held until the next one."""
        w, x, y, z = self.q
        mx, my, mz = field_body
        hn = (1.0 - 2.0 * (y * y + z * z)) * mx + 2.0 * (x * y - w * z) * my \
            + 2.0 * (x * z + w * y) * mz
        he = 2.0 * (x * y + w * z) * mx + (1.0 - 2.0 * (x * x + z * z)) * my \
            + 2.0 * (y * z - w * x) * mz
        me = fe.ATT_MAG_E
        if hn * hn + he * he < 1e-12:
            self._s[me:me + 3] = 0.0
            return
        err = math.atan2(he, hn) - self.params.declination_rad
        if err > math.pi:
            err -= 2.0 * math.pi
        elif err < -math.pi:
            err += 2.0 * math.pi
        # rotation about world down by -err, in body axes: -err R̂ᵀ ẑ
        self._s[me:me + 3] = (-err * 2.0 * (x * z - w * y), -err * 2.0 * (y * z + w * x),
                              -err * (1.0 - 2.0 * (x * x + y * y)))

    def update(self, gyro: Vec3, accel: Vec3, dt_s: float, time_s: float) -> None:
        """Advance by ``dt_s`` to ``time_s`` with an IMU sample (rad/s, m/s², body FRD)."""
        fe.attitude_update(self._s, self._k, gyro[0], gyro[1], gyro[2],
                           accel[0], accel[1], accel[2], dt_s, time_s)

    def rates(self) -> Vec3:
        """The latest bias-corrected body rates (rad/s)."""
        r = fe.ATT_RATES
        g0, g1, g2 = self._s[r:r + 3].tolist()
        return g0, g1, g2


class VelocityReference:
    """The tilt error seen by comparing GPS velocity with the integrated accelerometer (the
    "drift correction" of ArduPilot's DCM). Over a window [t0, t1] of GPS fixes:

        F_true = v(t1) − v(t0) − (0, 0, g)(t1 − t0)      (specific-force impulse, world)
        F_est  = ∫ R̂ f dt                                (the same, from the estimate)

    and for a small world-frame tilt error δ of R̂, F_true × F_est / |F|² = δ⊥. Both sides cover
    the same span, so the vehicle's own acceleration (a tilted hover, a tumble, where the
    accelerometer measures thrust rather than gravity) cancels out; what is left is the
    attitude error, with the GPS velocity noise averaged over the window."""

    __slots__ = ("_hist", "window_s")

    def __init__(self, window_s: float) -> None:
        self.window_s = window_s
        self._hist: list[tuple[float, float, float, float, float, float, float]] = []

    def clear(self) -> None:
        self._hist.clear()

    def push(self, t: float, v: Vec3, f_cum: Vec3, gravity: float) -> Vec3 | None:
        """Add a fix (time, NED velocity of the centre of mass, ∫ R̂ f dt so far); returns the
        world tilt error (rad) once the window is at least half full."""
        h = self._hist
        h.append((t, v[0], v[1], v[2], f_cum[0], f_cum[1], f_cum[2]))
        while len(h) > 2 and t - h[1][0] >= self.window_s - 1e-9:
            h.pop(0)
        t0, v0n, v0e, v0d, f0n, f0e, f0d = h[0]
        span = t - t0
        if span < 0.5 * self.window_s:
            return None
        an, ae, ad = v[0] - v0n, v[1] - v0e, v[2] - v0d - gravity * span
        bn, be, bd = f_cum[0] - f0n, f_cum[1] - f0e, f_cum[2] - f0d
        na = an * an + ae * ae + ad * ad
        nb = bn * bn + be * be + bd * bd
        if na < 1e-6 or nb < 1e-6:
            return None
        k = 1.0 / math.sqrt(na * nb)
        return ((ae * bd - ad * be) * k, (ad * bn - an * bd) * k, (an * be - ae * bn) * k)
