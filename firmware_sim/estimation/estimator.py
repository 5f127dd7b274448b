"""The navigation estimator: attitude, position and velocity from the sensor samples.

    est = Estimator(EstimatorParams.for_vehicle(vehicle_params, sensor_params), home)
    e = est.update(samples, u, dt_s)          # every physics step (400 Hz)

- Attitude: ``AttitudeFilter`` (explicit complementary filter with gyro-bias estimation).
- Position and velocity: three ``kalman.Axis`` filters (north, east, down), each on
  (position, velocity, accelerometer bias), predicted with the accelerometer rotated into the
  world. Updates:
  - GPS position and velocity (north, east; velocity only on down) with a 3D fix, corrected for
    the antenna's lever arm;
  - depth-sensor depth on down whenever the sensor reads water (z = depth, corrected for the
    port's lever arm) - also while floating, when it is the best height there is;
  - barometer altitude on down in air; while floating, when both are valid, the barometer's
    offset is learned against the depth sensor (so it does not jump at take-off).
- Under water there is no GPS: the horizontal position is dead-reckoned. The surge model
  (``surge.SurgeModel``) turns the rear-thrust command into a speed through the water, fused as
  a velocity measurement along the estimated heading, and the horizontal variance grows by a
  drift rate (an unknown current, the model's error) that a white-noise filter would not
  produce: σ_dr(t) = ∫ (dr_drift + dr_drift_fraction |u|) dt, added to the position variance.
  When the fix returns the large variance makes the first GPS updates pull the estimate onto
  the GPS at once.

Pure: the state lives in the object; no I/O, no clock (time comes from the samples and dt_s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from firmware_sim.estimation.attitude import (
    AttitudeFilter,
    AttitudeParams,
    VelocityReference,
    euler_from_quat,
)
from firmware_sim.estimation.kalman import Axis
from firmware_sim.estimation.surge import SurgeModel, SurgeParams
from firmware_sim.sensors.gps import GpsSample
from firmware_sim.sensors.suite import Samples, SensorParams
from firmware_sim.vehicle.params import DEFAULT_PARAMS, VehicleParams
from firmware_sim.vehicle.state import U_REAR_LEFT, U_REAR_RIGHT
from world.geo import DEFAULT_HOME, Home

Vec3 = tuple[float, float, float]
_DEFAULT_SENSORS = SensorParams()


@dataclass(frozen=True)
class EstimatorParams:
    """Tuning (SI units). ``for_vehicle`` matches the lever arms, measurement noises and the
    surge model to a vehicle and its sensors."""

    attitude: AttitudeParams = field(default_factory=AttitudeParams)
    gravity_m_s2: float = 9.80665
    # process noise
    accel_noise_m_s2_rt_hz: float = 0.05  # white accel error in the world (incl. attitude)
    accel_bias_walk_m_s2_rt_s: float = 0.01
    initial_bias_sigma_m_s2: float = 0.1
    cov_period_s: float = 0.02
    # measurements (1σ)
    gps_position_sigma_m: float = 2.4  # per horizontal axis: the receiver's 1.7 m inflated
    gps_velocity_sigma_m_s: float = 0.12  # for its time correlation
    gps_vertical_velocity_sigma_m_s: float = 0.25
    gps_vertical_sigma_m: float = 4.0  # used only without a baro or depth height
    gps_timeout_s: float = 0.5
    baro_sigma_m: float = 0.3
    baro_offset_time_constant_s: float = 5.0
    depth_sigma_m: float = 0.01
    in_water_depth_m: float = 0.01  # the depth sensor reads water beyond this
    gate_sigma: float = 5.0
    gate_reset_count: int = 10
    # dead reckoning under water
    model_velocity_sigma_m_s: float = 0.05
    model_period_s: float = 0.1
    dr_drift_m_s: float = 0.1  # per horizontal axis: an unknown current of a slow river
    dr_drift_fraction: float = 0.1  # plus 10 % of the modelled speed
    # geometry (body FRD, m from the centre of mass) and the vehicle model
    gps_antenna_body_m: Vec3 = _DEFAULT_SENSORS.gps.antenna_body_m
    baro_port_body_m: Vec3 = _DEFAULT_SENSORS.baro.port_body_m
    depth_port_body_m: Vec3 = _DEFAULT_SENSORS.depth.port_body_m
    surge: SurgeParams = field(default_factory=SurgeParams.from_vehicle)

    @classmethod
    def for_vehicle(cls, vehicle: VehicleParams = DEFAULT_PARAMS,
                    sensors: SensorParams | None = None, **changes: Any) -> EstimatorParams:
        s = sensors or _DEFAULT_SENSORS
        base: dict[str, Any] = {
            "gps_antenna_body_m": s.gps.antenna_body_m,
            "baro_port_body_m": s.baro.port_body_m,
            "depth_port_body_m": s.depth.port_body_m,
            "gps_position_sigma_m": 1.4 * s.gps.horizontal_axis_sigma_m,
            "gps_vertical_sigma_m": 1.4 * s.gps.vertical_total_sigma_m,
            "surge": SurgeParams.from_vehicle(vehicle),
        }
        base.update(changes)
        return cls(**base)


class Estimate(NamedTuple):
    """The estimator's output at ``time_s``. NED metres and m/s, radians, body rates (rad/s).
    ``eph_m``/``epv_m``: 1σ horizontal (radial) and vertical position uncertainty.

    ``geodetic()``: the position as latitude, longitude (degrees) and altitude AMSL (m), from
    ``home``; worked out when asked (telemetry), not at every step.

    A named tuple, not a frozen dataclass: one is made every step, and a frozen dataclass
    with sixteen fields costs several microseconds to build."""

    time_s: float
    position_ned_m: Vec3
    velocity_ned_m_s: Vec3
    quaternion: tuple[float, float, float, float]
    euler_rad: Vec3
    rates_body_rad_s: Vec3
    altitude_m: float  # above home (the water surface), = -z; negative under water
    depth_m: float  # = z
    eph_m: float
    epv_m: float
    gps_ok: bool
    dead_reckoning: bool
    in_water: bool
    home: Home = DEFAULT_HOME

    def geodetic(self) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_amsl_m) of ``position_ned_m``."""
        return self.home.ned_to_geodetic(*self.position_ned_m)


class Estimator:
    """Attitude and position filters with their bookkeeping."""

    def __init__(self, params: EstimatorParams | None = None, home: Home = DEFAULT_HOME,
                 initial_position_ned_m: Vec3 | None = None) -> None:
        self.params = p = params or EstimatorParams()
        self.home = home
        self.attitude = AttitudeFilter(p.attitude)
        self._vref = VelocityReference(p.attitude.gps_window_s)
        self._f_cum = [0.0, 0.0, 0.0]  # ∫ R̂ f dt, world (m/s)
        vb = p.initial_bias_sigma_m_s2 ** 2
        self.axes = (Axis(var_b=vb), Axis(var_b=vb), Axis(var_b=vb))
        self.surge = SurgeModel(p.surge)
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

    def _gps(self, gps: GpsSample) -> None:
        """Fuse a sample with a 3D fix (which always has a position and a velocity)."""
        lat, lon, alt, vel = gps.lat_deg, gps.lon_deg, gps.alt_m, gps.vel_ned_m_s
        if lat is None or lon is None or alt is None or vel is None:
            raise ValueError(f"GPS sample at t={gps.time_s} s with fix type {gps.fix_type} "
                             "has no position or velocity")
        p = self.params
        r = self._r
        n_ant, e_ant, d_ant = self.home.geodetic_to_ned(lat, lon, alt)
        bx, by, bz = p.gps_antenna_body_m
        pn = n_ant - (r[0] * bx + r[1] * by + r[2] * bz)
        pe = e_ant - (r[3] * bx + r[4] * by + r[5] * bz)
        pd = d_ant - (r[6] * bx + r[7] * by + r[8] * bz)
        gx, gy, gz = self.attitude.rates()
        cx, cy, cz = gy * bz - gz * by, gz * bx - gx * bz, gx * by - gy * bx  # ω × r
        vn = vel[0] - (r[0] * cx + r[1] * cy + r[2] * cz)
        ve = vel[1] - (r[3] * cx + r[4] * cy + r[5] * cz)
        vd = vel[2] - (r[6] * cx + r[7] * cy + r[8] * cz)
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
        fc = self._f_cum
        tilt = self._vref.push(gps.time_s, (vn, ve, vd), (fc[0], fc[1], fc[2]), p.gravity_m_s2)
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
