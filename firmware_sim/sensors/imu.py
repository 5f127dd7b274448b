"""Inertial measurement unit at the centre of mass: 3-axis accelerometer and gyro, 400 Hz.

Each axis reads truth + bias + white noise, clipped to the full-scale range. The bias is a
turn-on offset drawn from the seed (what is left after the boot-time gyro and accelerometer
calibration) plus a random walk. The white noise per sample is the noise density times
√(rate/2): the datasheet density integrated over the Nyquist band of the output rate.

Defaults are MPU-6000 / ICM-20602 class (the usual small flight-controller IMUs):

- gyro noise density 0.005 °/s/√Hz (MPU-6000 datasheet "rate noise spectral density"; the
  ICM-20602 is 0.004): 0.071 °/s RMS per sample at 400 Hz;
- gyro turn-on residual bias 0.2 °/s (1σ per axis) after the boot calibration (the raw zero-rate
  offset is ±20 °/s, removed at boot), random walk 3.9e-5 rad/s/√s (PX4 SITL's
  ``gyroscopeRandomWalk``), i.e. bias instability of a few °/h over a flight;
- accelerometer noise density 400 µg/√Hz (MPU-6000; the ICM-20602 is 100 µg/√Hz): 0.055 m/s²
  RMS per sample at 400 Hz;
- accelerometer residual bias 0.03 m/s² (≈3 mg, 1σ per axis, after the six-face calibration;
  the raw zero-g offset is ±50-80 mg; the ICM-20602 drifts 0.5 mg/°C), worth 0.2° of tilt that
  no attitude filter can see (it looks like a tilt), random walk 0.003 m/s²/√s (half PX4 SITL's
  ``accelerometerRandomWalk`` of 0.006: a part at steady temperature);
- full scale ±2000 °/s and ±16 g.

Vibration is not modelled (the rotors are balanced in simulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from firmware_sim.sensors.noise import NormalStream
from firmware_sim.sensors.truth import Vec3, quaternion_rotation
from firmware_sim.vehicle.state import QUAT, VEL

if TYPE_CHECKING:
    from world.world import WorldParams

G0 = 9.80665


@dataclass(frozen=True)
class ImuParams:
    """IMU noise and bias (SI units; see the module docstring for sources)."""

    rate_hz: float = 400.0
    gyro_noise_density_rad_s_rt_hz: float = math.radians(0.005)
    gyro_bias_sigma_rad_s: float = math.radians(0.2)
    gyro_bias_walk_rad_s_rt_s: float = 3.9e-5
    gyro_range_rad_s: float = math.radians(2000.0)
    accel_noise_density_m_s2_rt_hz: float = 400e-6 * G0
    accel_bias_sigma_m_s2: float = 0.03
    accel_bias_walk_m_s2_rt_s: float = 0.003
    accel_range_m_s2: float = 16.0 * G0

    @property
    def gyro_sigma_rad_s(self) -> float:
        """White noise per sample (1σ per axis)."""
        return self.gyro_noise_density_rad_s_rt_hz * math.sqrt(self.rate_hz / 2.0)

    @property
    def accel_sigma_m_s2(self) -> float:
        """White noise per sample (1σ per axis)."""
        return self.accel_noise_density_m_s2_rt_hz * math.sqrt(self.rate_hz / 2.0)


class ImuSample(NamedTuple):
    """One IMU reading: specific force (m/s²) and angular rate (rad/s), body FRD axes."""

    time_s: float
    accel_m_s2: Vec3
    gyro_rad_s: Vec3


class Imu:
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

    def sample(self, x: np.ndarray, xdot: np.ndarray, diag: np.ndarray, w: WorldParams,
               t: float) -> ImuSample:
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
