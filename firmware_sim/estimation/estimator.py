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

Pure: the state lives in the object (one float64 array, which the fused fast loop's compiled
kernels work on: ``fastloop.estimation``); no I/O, no clock (time comes from the samples and
dt_s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from firmware_sim.estimation.attitude import AttitudeFilter, AttitudeParams, VelocityReference
from firmware_sim.estimation.kalman import Axis
from firmware_sim.estimation.surge import SurgeModel, SurgeParams
from firmware_sim.fastloop import estimation as fe
from firmware_sim.sensors.gps import GpsSample
from firmware_sim.sensors.suite import Samples, SensorParams
from firmware_sim.vehicle.params import DEFAULT_PARAMS, VehicleParams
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
    # The last GPS fusion's innovation test ratios (|innovation| / (gate · its σ), the worst
    # axis; 1: at the gate), and whether the estimator has ever had a horizontal position
    # (the origin): what the estimator failsafe reads (autopilot.failsafe.EkfMonitor).
    position_ratio: float = 0.0
    velocity_ratio: float = 0.0
    has_origin: bool = False

    def geodetic(self) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_amsl_m) of ``position_ned_m``."""
        return self.home.ned_to_geodetic(*self.position_ned_m)


def _ratio(innovation: float, variance: float, gate: float) -> float:
    """An innovation's test ratio: its size over the gate's (``gate`` σ of its variance)."""
    return abs(innovation) / (gate * math.sqrt(variance)) if variance > 0.0 else 0.0


_NO_INPUT = np.empty(0)  # estimator_finish's "no command": no dead-reckoning model


class Estimator:
    """Attitude and position filters with their bookkeeping.

    The state is one float64 array, ``state``, and the constants another, ``consts`` (layouts
    ``fastloop.estimation.E_*`` and ``K_*``); ``attitude``, ``axes`` and ``surge`` are views
    into them. A step is ``begin_step`` (Python: alignment, compass hook), the compiled
    ``estimator_predict``, ``measure`` (Python: depth, barometer, GPS) and the compiled
    ``estimator_finish``: ``update`` runs them in turn, the fused fast loop runs the compiled
    ones for a run of steps and the Python ones at the ticks between."""

    def __init__(self, params: EstimatorParams | None = None, home: Home = DEFAULT_HOME,
                 initial_position_ned_m: Vec3 | None = None) -> None:
        self.params = p = params or EstimatorParams()
        self.home = home
        self.position_ratio = 0.0  # the last GPS fusion's innovation test ratios (Estimate)
        self.velocity_ratio = 0.0
        self.state = E = np.zeros(fe.E_N)
        self.consts = K = np.zeros(fe.K_N)
        self.attitude = AttitudeFilter(p.attitude, E[fe.E_ATT:fe.E_ATT + fe.ATT_N],
                                       K[fe.K_ATT:fe.K_ATT + fe.ATTK_N])
        self._vref = VelocityReference(p.attitude.gps_window_s)
        vb = p.initial_bias_sigma_m_s2 ** 2
        self.axes = tuple(Axis(var_b=vb, state=E[i:i + fe.AX_N])
                          for i in (fe.E_AX_N, fe.E_AX_E, fe.E_AX_D))
        self.surge = SurgeModel(p.surge, state=E[fe.E_SURGE:fe.E_SURGE + fe.SG_N],
                                consts=K[fe.K_SURGE:fe.K_SURGE + fe.SGK_N])
        K[fe.K_GRAVITY] = p.gravity_m_s2
        K[fe.K_QA] = p.accel_noise_m_s2_rt_hz ** 2
        K[fe.K_QB] = p.accel_bias_walk_m_s2_rt_s ** 2
        K[fe.K_COV_PERIOD] = p.cov_period_s
        K[fe.K_GPS_TIMEOUT] = p.gps_timeout_s
        K[fe.K_DR_DRIFT] = p.dr_drift_m_s
        K[fe.K_DR_DRIFT_FRACTION] = p.dr_drift_fraction
        K[fe.K_MODEL_PERIOD] = p.model_period_s
        K[fe.K_MODEL_VAR] = p.model_velocity_sigma_m_s ** 2
        K[fe.K_GATE] = p.gate_sigma
        K[fe.K_GATE_RESET] = p.gate_reset_count
        if initial_position_ned_m is not None:
            n, e, d = initial_position_ned_m
            for ax, v in zip(self.axes, (n, e, d), strict=True):
                ax.reset_position(v, 1.0)
            E[fe.E_H_INIT] = E[fe.E_V_INIT] = 1.0
        E[fe.E_ACCEL + 2] = -p.gravity_m_s2
        E[fe.E_LAST_FIX] = -math.inf
        E[fe.E_GPS_H_VAR] = p.gps_position_sigma_m ** 2
        E[fe.E_LAST_HEIGHT] = -math.inf
        E[fe.E_LAST_BARO] = math.nan
        E[fe.E_R] = E[fe.E_R + 4] = E[fe.E_R + 8] = 1.0
        # The IMU sample held (imu.out's layout), refreshed by each sample and kept without
        # one: the fused loop's imu_sample writes it, Estimator.update copies samples.imu.
        self.imu = np.zeros(fe.IMU_N_OUT)
        self.imu[fe.IMU_ACCEL + 2] = -p.gravity_m_s2
        self.imu[fe.IMU_TIME] = math.nan

    # --- the hot path --------------------------------------------------------------------

    def update(self, samples: Samples, u: np.ndarray | None, dt_s: float) -> Estimate:
        """Advance by ``dt_s`` with the samples of this step and the input ``u`` being held
        (``u`` may be None: no dead-reckoning model then)."""
        t = samples.time_s
        if not self.begin_step(samples):
            return self._estimate()
        fe.estimator_predict(self.state, self.consts, self.imu, dt_s, t)
        self.measure(samples)
        fe.estimator_finish(self.state, self.consts, _NO_INPUT if u is None else u, dt_s, t)
        return self._estimate()

    def begin_step(self, samples: Samples) -> bool:
        """The step's start in Python: its time, the IMU sample into ``imu`` (``samples.imu``,
        or one ``imu_sample`` wrote there at the step's time), the alignment if not aligned
        yet, the compass hook. False if there is nothing to predict (not aligned and no IMU
        sample of this step to align with)."""
        att = self.attitude
        t = samples.time_s
        self.state[fe.E_TIME] = t
        imu = samples.imu
        if imu is not None:
            a, g = fe.IMU_ACCEL, fe.IMU_GYRO
            self.imu[a:a + 3] = imu.accel_m_s2
            self.imu[g:g + 3] = imu.gyro_rad_s
            self.imu[fe.IMU_TIME] = t
        mag = samples.compass
        if not att.aligned:
            if imu is None and self.imu[fe.IMU_TIME] != t:  # NaN: never sampled
                return False
            a = fe.IMU_ACCEL
            accel = self.imu[a:a + 3].tolist()
            att.align((accel[0], accel[1], accel[2]),
                      None if mag is None else mag.field_body_ut, self.home.heading_rad, t)
        if mag is not None:
            att.compass(mag.field_body_ut)
        return True

    def measure(self, samples: Samples) -> None:
        """The slow sensors' measurement updates of the step (after ``estimator_predict``,
        before ``estimator_finish``)."""
        if samples.depth is not None:
            self._depth(samples.depth.depth_m)
        if samples.baro is not None and samples.baro.valid:
            self._baro(samples.baro.altitude_m)
        gps = samples.gps
        if gps is not None:
            if gps.fix_type >= 3:
                self._gps(gps)
            else:
                # the receiver says so: no waiting for a timeout
                self.state[fe.E_LAST_FIX] = -math.inf

    # --- measurements --------------------------------------------------------------------

    def _propagate(self) -> None:
        fe.estimator_propagate(self.state, self.consts)

    def _rotation(self) -> list[float]:
        r: list[float] = self.state[fe.E_R:fe.E_R + 9].tolist()
        return r

    def _depth(self, depth_m: float) -> None:
        p = self.params
        E = self.state
        in_water = depth_m > p.in_water_depth_m
        E[fe.E_IN_WATER] = 1.0 if in_water else 0.0
        if not in_water:
            return
        r = self._rotation()
        bx, by, bz = p.depth_port_body_m
        z_cg = depth_m - (r[6] * bx + r[7] * by + r[8] * bz)
        d = self.axes[2]
        E[fe.E_LAST_HEIGHT] = E[fe.E_TIME]
        if not E[fe.E_V_INIT]:
            d.reset_position(z_cg, p.depth_sigma_m ** 2)
            E[fe.E_V_INIT] = 1.0
            return
        self._propagate()
        d.update_position(z_cg, p.depth_sigma_m ** 2, p.gate_sigma, p.gate_reset_count)

    def _baro(self, altitude_m: float) -> None:
        p = self.params
        E = self.state
        r = self._rotation()
        bx, by, bz = p.baro_port_body_m
        lever = r[6] * bx + r[7] * by + r[8] * bz
        d = self.axes[2]
        now = float(E[fe.E_TIME])
        if E[fe.E_IN_WATER]:
            # floating: the depth sensor holds z; learn the barometer's offset against it
            last = float(E[fe.E_LAST_BARO])
            if E[fe.E_V_INIT] and not math.isnan(last):
                dt = now - last
                k = min(1.0, dt / p.baro_offset_time_constant_s)
                offset = float(E[fe.E_BARO_OFFSET])
                E[fe.E_BARO_OFFSET] = offset + k * (altitude_m + d.p + lever - offset)
            E[fe.E_LAST_BARO] = now
            return
        E[fe.E_LAST_BARO] = now
        E[fe.E_LAST_HEIGHT] = now
        z_cg = -(altitude_m - float(E[fe.E_BARO_OFFSET])) - lever
        if not E[fe.E_V_INIT]:
            d.reset_position(z_cg, p.baro_sigma_m ** 2)
            E[fe.E_V_INIT] = 1.0
            return
        self._propagate()
        d.update_position(z_cg, p.baro_sigma_m ** 2, p.gate_sigma, p.gate_reset_count)

    def _gps(self, gps: GpsSample) -> None:
        p = self.params
        E = self.state
        lat, lon, alt, vel = gps.lat_deg, gps.lon_deg, gps.alt_m, gps.vel_ned_m_s
        if lat is None or lon is None or alt is None or vel is None:
            raise ValueError(f"GPS sample of fix type {gps.fix_type} without a position")
        r = self._rotation()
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
        E[fe.E_GPS_H_VAR] = pos_var
        vel_var = p.gps_velocity_sigma_m_s ** 2
        if not E[fe.E_H_INIT]:
            n.reset_position(pn, pos_var)
            e.reset_position(pe, pos_var)
            n.reset_velocity(vn, vel_var)
            e.reset_velocity(ve, vel_var)
            d.reset_velocity(vd, p.gps_vertical_velocity_sigma_m_s ** 2)
            if not E[fe.E_V_INIT]:
                d.reset_position(pd, p.gps_vertical_sigma_m ** 2)
                E[fe.E_V_INIT] = 1.0
            E[fe.E_H_INIT] = 1.0
        else:
            self._propagate()
            g, k = p.gate_sigma, p.gate_reset_count
            vd_var = p.gps_vertical_velocity_sigma_m_s ** 2
            self.position_ratio = max(_ratio(pn - n.p, n.P00 + pos_var, g),
                                      _ratio(pe - e.p, e.P00 + pos_var, g))
            self.velocity_ratio = max(_ratio(vn - n.v, n.P11 + vel_var, g),
                                      _ratio(ve - e.v, e.P11 + vel_var, g),
                                      _ratio(vd - d.v, d.P11 + vd_var, g))
            n.update_position(pn, pos_var, g, k)
            e.update_position(pe, pos_var, g, k)
            n.update_velocity(vn, vel_var, g, k)
            e.update_velocity(ve, vel_var, g, k)
            d.update_velocity(vd, p.gps_vertical_velocity_sigma_m_s ** 2, g, k)
            if float(E[fe.E_TIME]) - float(E[fe.E_LAST_HEIGHT]) > 1.0:  # no baro or depth
                d.update_position(pd, p.gps_vertical_sigma_m ** 2, g, k)
        if E[fe.E_VREF_CLEAR]:
            # dead reckoning began since the last fix (estimator_finish flags it; the
            # reference is read only here, so clearing it now is clearing it then)
            self._vref.clear()
            E[fe.E_VREF_CLEAR] = 0.0
        f = E[fe.E_F_CUM:fe.E_F_CUM + 3].tolist()
        tilt = self._vref.push(gps.time_s, (vn, ve, vd), (f[0], f[1], f[2]), p.gravity_m_s2)
        if tilt is not None:
            self.attitude.gps_tilt_error(tilt, gps.time_s)
        E[fe.E_LAST_FIX] = gps.time_s
        E[fe.E_GPS_EPH] = gps.h_acc_m or 0.0
        E[fe.E_DR_SIGMA] = 0.0

    # --- output --------------------------------------------------------------------------

    def current(self) -> Estimate:
        """The estimate as it stands, without a step (before the first update: the initial
        state)."""
        return self._estimate()

    def _estimate(self) -> Estimate:
        s = self.state.tolist()
        q = s[fe.E_Q], s[fe.E_Q + 1], s[fe.E_Q + 2], s[fe.E_Q + 3]
        dr = s[fe.E_DR] != 0.0
        gps_ok = not dr and s[fe.E_H_INIT] != 0.0
        eph = math.sqrt(max(0.0, s[fe.E_AX_N + fe.AX_P00]) + max(0.0, s[fe.E_AX_E + fe.AX_P00]))
        if gps_ok and eph < s[fe.E_GPS_EPH]:
            eph = s[fe.E_GPS_EPH]  # never better than the receiver says it is
        pd = s[fe.E_POS_D]
        return Estimate(
            s[fe.E_TIME], (s[fe.E_POS_N], s[fe.E_POS_E], pd),
            (s[fe.E_VEL_N], s[fe.E_VEL_E], s[fe.E_VEL_D]), q, fe.euler_from_quat(*q),
            (s[fe.E_RATES], s[fe.E_RATES + 1], s[fe.E_RATES + 2]), -pd, pd, eph,
            math.sqrt(max(0.0, s[fe.E_AX_D + fe.AX_P00])), gps_ok, dr,
            s[fe.E_IN_WATER] != 0.0, self.home, self.position_ratio, self.velocity_ratio,
            s[fe.E_H_INIT] != 0.0)

    @property
    def gyro_bias_rad_s(self) -> Vec3:
        b = self.attitude.bias.tolist()
        return b[0], b[1], b[2]

    @property
    def accel_bias_world_m_s2(self) -> Vec3:
        n, e, d = self.axes
        return n.b, e.b, d.b
