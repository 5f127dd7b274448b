"""Today's IMU and estimator, as they were before the fused fast loop (issue 16), kept
verbatim as the reference the array kernels must equal bit for bit
(``tests/test_fastloop_estimation.py``). Copied from main's ``firmware_sim/sensors/imu.py``
(``Imu``), ``firmware_sim/estimation/attitude.py`` (``AttitudeFilter``, ``euler_from_quat``),
``kalman.py`` (``Axis``), ``surge.py`` (``SurgeModel``) and ``estimator.py`` (``Estimator``);
only the class names (``Ref*``) and the imports changed (the parameters, the samples and
``VelocityReference`` are the project's)."""

# mypy: ignore-errors
# ruff: noqa

from __future__ import annotations

import math

import numpy as np

from firmware_sim.estimation.attitude import (
    AttitudeParams,
    VelocityReference,
    quat_from_euler,
    tilt_from_accel,
)
from firmware_sim.estimation.estimator import Estimate, EstimatorParams
from firmware_sim.estimation.surge import SurgeParams
from firmware_sim.sensors.compass import tilt_compensated_heading
from firmware_sim.sensors.imu import ImuParams, ImuSample
from firmware_sim.sensors.noise import NormalStream
from firmware_sim.sensors.suite import Samples
from firmware_sim.sensors.truth import Vec3, quaternion_rotation
from firmware_sim.vehicle.state import QUAT, U_REAR_LEFT, U_REAR_RIGHT, VEL
from world.geo import DEFAULT_HOME, Home

Quat = tuple[float, float, float, float]

class RefImu:
    """The IMU over the truth, with its own random stream."""

    def __init__(self, params: ImuParams, rng: np.random.Generator) -> None:
        self.params = params
        self._noise = NormalStream(rng)
        n = self._noise.take(6)
        gb, ab = params.gyro_bias_sigma_rad_s, params.accel_bias_sigma_m_s2
        self._gyro_bias = [gb * n[0], gb * n[1], gb * n[2]]
        self._accel_bias = [ab * n[3], ab * n[4], ab * n[5]]
        self._last_t: float | None = None
        self._gs = params.gyro_sigma_rad_s
        self._as = params.accel_sigma_m_s2

    @property
    def gyro_bias_rad_s(self) -> Vec3:
        """The current true gyro bias (for tests and truth logs)."""
        b = self._gyro_bias
        return b[0], b[1], b[2]

    @property
    def accel_bias_m_s2(self) -> Vec3:
        """The current true accelerometer bias."""
        b = self._accel_bias
        return b[0], b[1], b[2]

    def sample(self, x: np.ndarray, xdot: np.ndarray, diag: np.ndarray, w, t: float
               ) -> ImuSample:
        """Read the IMU at time ``t`` (s) from the truth; ``w`` is the compiled world."""
        p = self.params
        n = self._noise.take(12)
        gb, ab = self._gyro_bias, self._accel_bias
        if self._last_t is not None and t > self._last_t:
            rt = math.sqrt(t - self._last_t)
            kg, ka = p.gyro_bias_walk_rad_s_rt_s * rt, p.accel_bias_walk_m_s2_rt_s * rt
            for i in range(3):
                gb[i] += kg * n[6 + i]
                ab[i] += ka * n[9 + i]
        self._last_t = t
        # The truth's floats at once (one conversion, not one per quantity), then what
        # truth.specific_force_body and body_rates compute, term for term.
        s = x.tolist()
        r = quaternion_rotation(s[QUAT], s[QUAT + 1], s[QUAT + 2], s[QUAT + 3])
        u, v, w_, rp, rq, rr = s[VEL:VEL + 6]
        du, dv, dw = xdot[VEL:VEL + 3].tolist()
        g = w.gravity
        f = (du + rq * w_ - rr * v - g * r[6],
             dv + rr * u - rp * w_ - g * r[7],
             dw + rp * v - rq * u - g * r[8])
        gs, as_ = self._gs, self._as
        gl, al = p.gyro_range_rad_s, p.accel_range_m_s2
        gyro = (_clip(rp + gb[0] + gs * n[0], gl),
                _clip(rq + gb[1] + gs * n[1], gl),
                _clip(rr + gb[2] + gs * n[2], gl))
        accel = (_clip(f[0] + ab[0] + as_ * n[3], al),
                 _clip(f[1] + ab[1] + as_ * n[4], al),
                 _clip(f[2] + ab[2] + as_ * n[5], al))
        return ImuSample(t, accel, gyro)


def _clip(v: float, limit: float) -> float:
    return limit if v > limit else (-limit if v < -limit else v)


def euler_from_quat(w: float, x: float, y: float, z: float) -> Vec3:
    """ZYX Euler angles (roll, pitch, yaw) in rad of a unit quaternion body → world."""
    s = 2.0 * (w * y - z * x)
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    return (math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
            math.asin(s),
            math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


class RefAttitudeFilter:
    """The filter's state: quaternion (w, x, y, z) body → world and the gyro bias (rad/s)."""

    __slots__ = ("_boost_until", "_g0", "_g1", "_g2", "_gps_e", "_gps_until", "_mag_e",
                 "_t", "aligned", "bias", "params", "q")

    def __init__(self, params: AttitudeParams | None = None) -> None:
        self.params = params or AttitudeParams()
        self.q: Quat = (1.0, 0.0, 0.0, 0.0)
        self.bias: list[float] = [0.0, 0.0, 0.0]
        self.aligned = False
        self._mag_e: Vec3 = (0.0, 0.0, 0.0)  # compass correction direction × error (rad)
        self._g0 = self._g1 = self._g2 = 0.0  # previous corrected rate
        self._gps_e: Vec3 = (0.0, 0.0, 0.0)  # GPS-referenced tilt error, body axes
        self._gps_until = -math.inf
        self._boost_until = -math.inf
        self._t = 0.0

    def align(self, accel: Vec3, field_body: Vec3 | None, yaw_rad: float = 0.0,
              time_s: float = 0.0) -> None:
        """Start at ``time_s`` from the accelerometer's tilt and the compass heading (or
        ``yaw_rad`` without a compass sample); the gains are boosted for ``startup_s``."""
        self._t = time_s
        roll, pitch = tilt_from_accel(accel)
        if field_body is not None:
            yaw_rad = tilt_compensated_heading(field_body, roll, pitch,
                                               self.params.declination_rad)
        self.q = quat_from_euler(roll, pitch, yaw_rad)
        self.aligned = True
        self._boost_until = self._t + self.params.startup_s

    def gps_tilt_error(self, error_world: Vec3, time_s: float) -> None:
        """Take a tilt error measured against GPS velocity (world axes, rad, see
        ``VelocityReference``): used instead of the accelerometer's until the timeout."""
        w, x, y, z = self.q
        ex, ey, ez = error_world
        # e_body = -R̂ᵀ e_world
        self._gps_e = (
            -((1.0 - 2.0 * (y * y + z * z)) * ex + 2.0 * (x * y + w * z) * ey
              + 2.0 * (x * z - w * y) * ez),
            -(2.0 * (x * y - w * z) * ex + (1.0 - 2.0 * (x * x + z * z)) * ey
              + 2.0 * (y * z + w * x) * ez),
            -(2.0 * (x * z + w * y) * ex + 2.0 * (y * z - w * x) * ey
              + (1.0 - 2.0 * (x * x + y * y)) * ez))
        self._gps_until = time_s + self.params.gps_timeout_s

    def gps_lost(self) -> None:
        self._gps_until = -math.inf

    def compass(self, field_body: Vec3) -> None:
        """Take a compass sample: recompute the yaw correction held until the next one."""
        w, x, y, z = self.q
        mx, my, mz = field_body
        hn = (1.0 - 2.0 * (y * y + z * z)) * mx + 2.0 * (x * y - w * z) * my \
            + 2.0 * (x * z + w * y) * mz
        he = 2.0 * (x * y + w * z) * mx + (1.0 - 2.0 * (x * x + z * z)) * my \
            + 2.0 * (y * z - w * x) * mz
        if hn * hn + he * he < 1e-12:
            self._mag_e = (0.0, 0.0, 0.0)
            return
        err = math.atan2(he, hn) - self.params.declination_rad
        if err > math.pi:
            err -= 2.0 * math.pi
        elif err < -math.pi:
            err += 2.0 * math.pi
        # rotation about world down by -err, in body axes: -err R̂ᵀ ẑ
        self._mag_e = (-err * 2.0 * (x * z - w * y), -err * 2.0 * (y * z + w * x),
                       -err * (1.0 - 2.0 * (x * x + y * y)))

    def update(self, gyro: Vec3, accel: Vec3, dt_s: float, time_s: float) -> None:
        """Advance by ``dt_s`` to ``time_s`` with an IMU sample (rad/s, m/s², body FRD)."""
        p = self.params
        self._t = time_s
        if not self.aligned:
            self._g0, self._g1, self._g2 = (gyro[0] - self.bias[0], gyro[1] - self.bias[1],
                                            gyro[2] - self.bias[2])
            return
        w, x, y, z = self.q
        b = self.bias
        if time_s <= self._gps_until:
            ex, ey, ez = self._gps_e
        else:
            fx, fy, fz = accel
            # estimated up in body axes: -(third row of R)
            vx = -2.0 * (x * z - w * y)
            vy = -2.0 * (y * z + w * x)
            vz = -(1.0 - 2.0 * (x * x + y * y))
            ex = ey = ez = 0.0
            n = math.sqrt(fx * fx + fy * fy + fz * fz)
            if n > 0.0:
                g = p.gravity_m_s2
                wa = 1.0 - abs(n - g) / (p.accel_gate * g)
                if wa > 0.0:
                    k = wa / n
                    ax, ay, az = fx * k, fy * k, fz * k
                    ex, ey, ez = ay * vz - az * vy, az * vx - ax * vz, ax * vy - ay * vx
        me = self._mag_e
        kp, km, ki = p.accel_kp, p.mag_kp, p.bias_ki * dt_s
        if time_s < self._boost_until:
            kp, km, ki = kp * p.startup_gain, km * p.startup_gain, ki * p.startup_gain
        lim = p.bias_limit_rad_s
        for i, e in enumerate((ex + me[0], ey + me[1], ez + me[2])):
            bi = b[i] - ki * e
            b[i] = lim if bi > lim else (-lim if bi < -lim else bi)
        g0 = gyro[0] - b[0]
        g1 = gyro[1] - b[1]
        g2 = gyro[2] - b[2]
        h = 0.25 * dt_s  # ½ · mean of the two rates · dt
        p0 = h * (g0 + self._g0) + 0.5 * dt_s * (kp * ex + km * me[0])
        p1 = h * (g1 + self._g1) + 0.5 * dt_s * (kp * ey + km * me[1])
        p2 = h * (g2 + self._g2) + 0.5 * dt_s * (kp * ez + km * me[2])
        self._g0, self._g1, self._g2 = g0, g1, g2
        w, x, y, z = (w - x * p0 - y * p1 - z * p2, x + w * p0 + y * p2 - z * p1,
                      y + w * p1 + z * p0 - x * p2, z + w * p2 + x * p1 - y * p0)
        n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        self.q = (w * n, x * n, y * n, z * n)

    def rates(self) -> Vec3:
        """The latest bias-corrected body rates (rad/s)."""
        return self._g0, self._g1, self._g2


class RefAxis:
    """State and symmetric covariance (six entries) of one axis."""

    __slots__ = ("P00", "P01", "P02", "P11", "P12", "P22", "b", "p", "rejected", "v")

    def __init__(self, p: float = 0.0, v: float = 0.0, var_p: float = 1e4, var_v: float = 1e2,
                 var_b: float = 0.01) -> None:
        self.p, self.v, self.b = p, v, 0.0
        self.P00, self.P01, self.P02 = var_p, 0.0, 0.0
        self.P11, self.P12, self.P22 = var_v, 0.0, var_b
        self.rejected = 0

    def propagate(self, T: float, qa: float, qb: float) -> None:
        """Covariance over the span T (s): P ← F P Fᵀ + Q."""
        a, b, c = self.P00, self.P01, self.P02
        d, e, f = self.P11, self.P12, self.P22
        h = 0.5 * T * T
        fp00 = a + T * b - h * c
        fp01 = b + T * d - h * e
        fp02 = c + T * e - h * f
        fp11 = d - T * e
        fp12 = e - T * f
        T2 = T * T
        T3 = T2 * T
        self.P00 = fp00 + T * fp01 - h * fp02 + qa * T3 / 3.0 + qb * T3 * T2 / 20.0
        self.P01 = fp01 - T * fp02 + qa * h + qb * T2 * T2 / 8.0
        self.P02 = fp02 - qb * T3 / 6.0
        self.P11 = fp11 - T * fp12 + qa * T + qb * T3 / 3.0
        self.P12 = fp12 - qb * h
        self.P22 = f + qb * T

    def update_position(self, z: float, var: float, gate: float, reset_after: int) -> bool:
        """Fuse a position measurement of variance ``var``; False if gated out."""
        s = self.P00 + var
        inn = z - self.p
        if inn * inn > gate * gate * s:
            self.rejected += 1
            if self.rejected < reset_after:
                return False
            self.p = z
            self.P00, self.P01, self.P02 = var, 0.0, 0.0
            self.rejected = 0
            return True
        self.rejected = 0
        self._correct(self.P00, self.P01, self.P02, s, inn)
        return True

    def update_velocity(self, z: float, var: float, gate: float, reset_after: int) -> bool:
        """Fuse a velocity measurement of variance ``var``; False if gated out."""
        s = self.P11 + var
        inn = z - self.v
        if inn * inn > gate * gate * s:
            self.rejected += 1
            if self.rejected < reset_after:
                return False
            self.v = z
            self.P11, self.P01, self.P12 = var, 0.0, 0.0
            self.rejected = 0
            return True
        self.rejected = 0
        self._correct(self.P01, self.P11, self.P12, s, inn)
        return True

    def _correct(self, h0: float, h1: float, h2: float, s: float, inn: float) -> None:
        """The scalar Kalman correction for a measurement whose covariance column with the
        state is (h0, h1, h2), innovation variance ``s`` and innovation ``inn``."""
        k0, k1, k2 = h0 / s, h1 / s, h2 / s
        self.p += k0 * inn
        self.v += k1 * inn
        self.b += k2 * inn
        self.P00 -= k0 * h0
        self.P01 -= k0 * h1
        self.P02 -= k0 * h2
        self.P11 -= k1 * h1
        self.P12 -= k1 * h2
        self.P22 -= k2 * h2

    def reset_position(self, z: float, var: float) -> None:
        self.p = z
        self.P00, self.P01, self.P02 = var, 0.0, 0.0

    def reset_velocity(self, z: float, var: float) -> None:
        self.v = z
        self.P11, self.P01, self.P12 = var, 0.0, 0.0


class RefSurgeModel:
    """The model's state: combined rear thrust (N) and surge speed through the water (m/s)."""

    __slots__ = ("params", "speed_m_s", "thrust_n")

    def __init__(self, params: SurgeParams, speed_m_s: float = 0.0) -> None:
        self.params = params
        self.thrust_n = 0.0
        self.speed_m_s = speed_m_s

    def step(self, u_left: float, u_right: float, dt_s: float) -> float:
        """Advance by dt_s with the two rear commands (−1..1); returns the speed."""
        p = self.params
        ul = 1.0 if u_left > 1.0 else (-1.0 if u_left < -1.0 else u_left)
        ur = 1.0 if u_right > 1.0 else (-1.0 if u_right < -1.0 else u_right)
        self.thrust_n += ((ul + ur) * p.rear_thrust_max_n - self.thrust_n) \
            * min(1.0, dt_s / p.thruster_time_constant_s)
        u = self.speed_m_s
        drag = p.damping_linear_n_s_m * u + p.damping_quadratic_kg_m * u * abs(u)
        self.speed_m_s = u + (self.thrust_n - drag) / p.mass_kg * dt_s
        return self.speed_m_s


class RefEstimator:
    """Attitude and position filters with their bookkeeping."""

    def __init__(self, params: EstimatorParams | None = None, home: Home = DEFAULT_HOME,
                 initial_position_ned_m: Vec3 | None = None) -> None:
        self.params = p = params or EstimatorParams()
        self.home = home
        self.attitude = RefAttitudeFilter(p.attitude)
        self._vref = VelocityReference(p.attitude.gps_window_s)
        self._f_cum = [0.0, 0.0, 0.0]  # ∫ R̂ f dt, world (m/s)
        vb = p.initial_bias_sigma_m_s2 ** 2
        self.axes = (RefAxis(var_b=vb), RefAxis(var_b=vb), RefAxis(var_b=vb))
        self.surge = RefSurgeModel(p.surge)
        self._qa = p.accel_noise_m_s2_rt_hz ** 2
        self._qb = p.accel_bias_walk_m_s2_rt_s ** 2
        self._pending_s = 0.0
        self._h_init = False
        self._v_init = False
        if initial_position_ned_m is not None:
            n, e, d = initial_position_ned_m
            for ax, v in zip(self.axes, (n, e, d), strict=True):
                ax.reset_position(v, 1.0)
            self._h_init = self._v_init = True
        self._accel: Vec3 = (0.0, 0.0, -p.gravity_m_s2)
        self._gyro: Vec3 = (0.0, 0.0, 0.0)
        self._a_prev: Vec3 | None = None
        self._last_fix_s = -math.inf
        self._gps_h_var = p.gps_position_sigma_m ** 2
        self._gps_eph_m = 0.0
        self._in_water = False
        self._dr = False
        self._dr_sigma = 0.0
        self._dr_sigma_step = 0.0
        self._model_due_s = 0.0
        self._last_height_s = -math.inf
        self._last_baro_s: float | None = None
        self._baro_offset = 0.0
        self._time_s = 0.0
        self._r: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

    # --- the hot path --------------------------------------------------------------------

    def update(self, samples: Samples, u: np.ndarray | None, dt_s: float) -> Estimate:
        """Advance by ``dt_s`` with the samples of this step and the input ``u`` being held
        (``u`` may be None: no dead-reckoning model then)."""
        p = self.params
        att = self.attitude
        t = samples.time_s
        self._time_s = t
        imu = samples.imu
        if imu is not None:
            self._accel, self._gyro = imu.accel_m_s2, imu.gyro_rad_s
        mag = samples.compass
        if not att.aligned:
            if imu is None:
                return self._estimate()
            att.align(self._accel, None if mag is None else mag.field_body_ut,
                      self.home.heading_rad, t)
        if mag is not None:
            att.compass(mag.field_body_ut)
        att.update(self._gyro, self._accel, dt_s, t)

        # rotation body -> world of the new attitude
        w, x, y, z = att.q
        xx, yy, zz = x * x, y * y, z * z
        xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
        r = (1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
             2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
             2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy))
        self._r = r
        fx, fy, fz = self._accel
        a = (r[0] * fx + r[1] * fy + r[2] * fz,
             r[3] * fx + r[4] * fy + r[5] * fz,
             r[6] * fx + r[7] * fy + r[8] * fz + p.gravity_m_s2)
        a_prev = self._a_prev or a
        self._a_prev = a
        fc = self._f_cum
        g = p.gravity_m_s2
        fc[0] += 0.5 * (a[0] + a_prev[0]) * dt_s
        fc[1] += 0.5 * (a[1] + a_prev[1]) * dt_s
        fc[2] += (0.5 * (a[2] + a_prev[2]) - g) * dt_s
        h = 0.5 * dt_s
        for i, ax in enumerate(self.axes):
            acc = h * (a[i] + a_prev[i]) - ax.b * dt_s
            ax.p += (ax.v + 0.5 * acc) * dt_s
            ax.v += acc
        self._pending_s += dt_s

        if samples.depth is not None:
            self._depth(samples.depth.depth_m)
        if samples.baro is not None and samples.baro.valid:
            self._baro(samples.baro.altitude_m)
        gps = samples.gps
        if gps is not None:
            if gps.fix_type >= 3:
                self._gps(gps)
            else:
                self._last_fix_s = -math.inf  # the receiver says so: no waiting for a timeout
        gps_ok = t - self._last_fix_s <= p.gps_timeout_s
        if not gps_ok and not self._dr:
            self._enter_dr()
            self._vref.clear()
            att.gps_lost()
        self._dr = not gps_ok
        if self._dr and self._in_water:
            if u is None:  # no command, no model: only the drift bound
                self._dr_sigma_step = p.dr_drift_m_s
            else:
                speed = self.surge.step(float(u[U_REAR_LEFT]), float(u[U_REAR_RIGHT]), dt_s)
                self._dr_sigma_step = p.dr_drift_m_s + p.dr_drift_fraction * abs(speed)
                if t + 1e-9 >= self._model_due_s:
                    self._model_due_s = t + p.model_period_s
                    self._model_velocity(speed)
        if self._pending_s >= p.cov_period_s:
            self._propagate()
        return self._estimate()

    # --- measurements --------------------------------------------------------------------

    def _propagate(self) -> None:
        T = self._pending_s
        if T <= 0.0:
            return
        self._pending_s = 0.0
        qa, qb = self._qa, self._qb
        n, e, d = self.axes
        n.propagate(T, qa, qb)
        e.propagate(T, qa, qb)
        d.propagate(T, qa, qb)
        if self._dr and self._in_water:
            s0 = self._dr_sigma
            s1 = s0 + self._dr_sigma_step * T
            self._dr_sigma = s1
            grow = s1 * s1 - s0 * s0
            n.P00 += grow
            e.P00 += grow

    def _depth(self, depth_m: float) -> None:
        p = self.params
        self._in_water = depth_m > p.in_water_depth_m
        if not self._in_water:
            return
        r = self._r
        bx, by, bz = p.depth_port_body_m
        z_cg = depth_m - (r[6] * bx + r[7] * by + r[8] * bz)
        d = self.axes[2]
        self._last_height_s = self._time_s
        if not self._v_init:
            d.reset_position(z_cg, p.depth_sigma_m ** 2)
            self._v_init = True
            return
        self._propagate()
        d.update_position(z_cg, p.depth_sigma_m ** 2, p.gate_sigma, p.gate_reset_count)

    def _baro(self, altitude_m: float) -> None:
        p = self.params
        r = self._r
        bx, by, bz = p.baro_port_body_m
        lever = r[6] * bx + r[7] * by + r[8] * bz
        d = self.axes[2]
        if self._in_water:
            # floating: the depth sensor holds z; learn the barometer's offset against it
            if self._v_init and self._last_baro_s is not None:
                dt = self._time_s - self._last_baro_s
                k = min(1.0, dt / p.baro_offset_time_constant_s)
                self._baro_offset += k * (altitude_m + d.p + lever - self._baro_offset)
            self._last_baro_s = self._time_s
            return
        self._last_baro_s = self._time_s
        self._last_height_s = self._time_s
        z_cg = -(altitude_m - self._baro_offset) - lever
        if not self._v_init:
            d.reset_position(z_cg, p.baro_sigma_m ** 2)
            self._v_init = True
            return
        self._propagate()
        d.update_position(z_cg, p.baro_sigma_m ** 2, p.gate_sigma, p.gate_reset_count)

    def _gps(self, gps) -> None:
        p = self.params
        r = self._r
        n_ant, e_ant, d_ant = self.home.geodetic_to_ned(gps.lat_deg, gps.lon_deg, gps.alt_m)
        bx, by, bz = p.gps_antenna_body_m
        pn = n_ant - (r[0] * bx + r[1] * by + r[2] * bz)
        pe = e_ant - (r[3] * bx + r[4] * by + r[5] * bz)
        pd = d_ant - (r[6] * bx + r[7] * by + r[8] * bz)
        gx, gy, gz = self.attitude.rates()
        cx, cy, cz = gy * bz - gz * by, gz * bx - gx * bz, gx * by - gy * bx  # ω × r
        vn = gps.vel_ned_m_s[0] - (r[0] * cx + r[1] * cy + r[2] * cz)
        ve = gps.vel_ned_m_s[1] - (r[3] * cx + r[4] * cy + r[5] * cz)
        vd = gps.vel_ned_m_s[2] - (r[6] * cx + r[7] * cy + r[8] * cz)
        n, e, d = self.axes
        pos_var = max(p.gps_position_sigma_m ** 2, 0.5 * (gps.h_acc_m or 0.0) ** 2)
        self._gps_h_var = pos_var
        vel_var = p.gps_velocity_sigma_m_s ** 2
        if not self._h_init:
            n.reset_position(pn, pos_var)
            e.reset_position(pe, pos_var)
            n.reset_velocity(vn, vel_var)
            e.reset_velocity(ve, vel_var)
            d.reset_velocity(vd, p.gps_vertical_velocity_sigma_m_s ** 2)
            if not self._v_init:
                d.reset_position(pd, p.gps_vertical_sigma_m ** 2)
                self._v_init = True
            self._h_init = True
        else:
            self._propagate()
            g, k = p.gate_sigma, p.gate_reset_count
            n.update_position(pn, pos_var, g, k)
            e.update_position(pe, pos_var, g, k)
            n.update_velocity(vn, vel_var, g, k)
            e.update_velocity(ve, vel_var, g, k)
            d.update_velocity(vd, p.gps_vertical_velocity_sigma_m_s ** 2, g, k)
            if self._time_s - self._last_height_s > 1.0:  # no baro or depth height
                d.update_position(pd, p.gps_vertical_sigma_m ** 2, g, k)
        tilt = self._vref.push(gps.time_s, (vn, ve, vd), tuple(self._f_cum), p.gravity_m_s2)
        if tilt is not None:
            self.attitude.gps_tilt_error(tilt, gps.time_s)
        self._last_fix_s = gps.time_s
        self._gps_eph_m = gps.h_acc_m or 0.0
        self._dr_sigma = 0.0

    def _enter_dr(self) -> None:
        """GPS just lost: floor the horizontal variance at the receiver's own accuracy and
        start the surge model from the current speed along the heading."""
        self._propagate()
        n, e, d = self.axes
        n.P00 = max(n.P00, self._gps_h_var)
        e.P00 = max(e.P00, self._gps_h_var)
        r = self._r
        self.surge.speed_m_s = r[0] * n.v + r[3] * e.v + r[6] * d.v
        self.surge.thrust_n = 0.0
        self._dr_sigma = 0.0
        self._dr_sigma_step = 0.0
        self._model_due_s = self._time_s

    def _model_velocity(self, speed: float) -> None:
        p = self.params
        r = self._r
        self._propagate()
        var = p.model_velocity_sigma_m_s ** 2
        n, e, _ = self.axes
        n.update_velocity(r[0] * speed, var, p.gate_sigma, p.gate_reset_count)
        e.update_velocity(r[3] * speed, var, p.gate_sigma, p.gate_reset_count)

    # --- output --------------------------------------------------------------------------

    def current(self) -> Estimate:
        """The estimate as it stands, without a step (before the first update: the initial
        state)."""
        return self._estimate()

    def _estimate(self) -> Estimate:
        n, e, d = self.axes
        q = self.attitude.q
        gps_ok = not self._dr and self._h_init
        eph = math.sqrt(max(0.0, n.P00) + max(0.0, e.P00))
        if gps_ok and eph < self._gps_eph_m:
            eph = self._gps_eph_m  # never better than the receiver says it is
        return Estimate(
            self._time_s, (n.p, e.p, d.p), (n.v, e.v, d.v), q, euler_from_quat(*q),
            self.attitude.rates(), -d.p, d.p, eph, math.sqrt(max(0.0, d.P00)),
            gps_ok, self._dr, self._in_water, self.home)

    @property
    def gyro_bias_rad_s(self) -> Vec3:
        b = self.attitude.bias
        return b[0], b[1], b[2]

    @property
    def accel_bias_world_m_s2(self) -> Vec3:
        n, e, d = self.axes
        return n.b, e.b, d.b
