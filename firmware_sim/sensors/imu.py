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

from firmware_sim.fastloop import estimation as fe
from firmware_sim.sensors.noise import BLOCK
from firmware_sim.sensors.truth import Vec3

if TYPE_CHECKING:
    from world.world import WorldParams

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
    """The IMU over the truth, with its own random stream.

    The sample is the compiled ``fastloop.estimation.imu_sample`` over float64 arrays (the
    fused fast loop calls it too): ``state`` (true biases, last sample time, the read index
    into ``noise``), ``consts``, ``noise`` (standard normals from the seeded generator,
    refilled by ``reserve``) and ``out`` (the last sample). The draws are those of a
    ``NormalStream`` on the generator: the first six give the turn-on biases, then twelve per
    sample, in blocks of ``noise.BLOCK``."""

    def __init__(self, params: ImuParams, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"expected a seeded numpy.random.Generator, got {type(rng).__name__}")
        self.params = params
        self._rng = rng
        self.noise = rng.standard_normal(BLOCK)
        n = self.noise[:6].tolist()
        gb, ab = params.gyro_bias_sigma_rad_s, params.accel_bias_sigma_m_s2
        self.state = np.empty(fe.IMU_N_STATE)
        self.state[fe.IMU_GYRO_BIAS:fe.IMU_GYRO_BIAS + 3] = (gb * n[0], gb * n[1], gb * n[2])
        self.state[fe.IMU_ACCEL_BIAS:fe.IMU_ACCEL_BIAS + 3] = (ab * n[3], ab * n[4], ab * n[5])
        self.state[fe.IMU_LAST_T] = math.nan
        self.state[fe.IMU_NOISE_I] = 6
        self.consts = np.empty(fe.IMU_N_CONSTS)
        k = self.consts
        k[fe.IMUK_GYRO_SIGMA] = params.gyro_sigma_rad_s
        k[fe.IMUK_ACCEL_SIGMA] = params.accel_sigma_m_s2
        k[fe.IMUK_GYRO_WALK] = params.gyro_bias_walk_rad_s_rt_s
        k[fe.IMUK_ACCEL_WALK] = params.accel_bias_walk_m_s2_rt_s
        k[fe.IMUK_GYRO_RANGE] = params.gyro_range_rad_s
        k[fe.IMUK_ACCEL_RANGE] = params.accel_range_m_s2
        self.out = np.zeros(fe.IMU_N_OUT)

    def reserve(self, n_samples: int) -> None:
        """Make sure ``noise`` holds the draws of the next ``n_samples`` samples (before a
        compiled run of them). The unread draws are kept and new ones appended from the
        generator, at least a block at a time: the sequence is the same however it is cut."""
        need = fe.IMU_DRAWS * n_samples
        i = int(self.state[fe.IMU_NOISE_I])
        left = self.noise.shape[0] - i
        if need <= left:
            return
        fresh = self._rng.standard_normal(max(BLOCK, need - left))
        self.noise = np.concatenate((self.noise[i:], fresh))
        self.state[fe.IMU_NOISE_I] = 0

    @property
    def gyro_bias_rad_s(self) -> Vec3:
        """The current true gyro bias (for tests and truth logs)."""
        b = self.state[fe.IMU_GYRO_BIAS:fe.IMU_GYRO_BIAS + 3].tolist()
        return b[0], b[1], b[2]

    @property
    def accel_bias_m_s2(self) -> Vec3:
        """The current true accelerometer bias."""
        b = self.state[fe.IMU_ACCEL_BIAS:fe.IMU_ACCEL_BIAS + 3].tolist()
        return b[0], b[1], b[2]

    def sample(self, x: np.ndarray, xdot: np.ndarray, diag: np.ndarray, w: WorldParams,
               t: float) -> ImuSample:
        """Read the IMU at time ``t`` (s) from the truth; ``w`` is the compiled world."""
        self.reserve(1)
        fe.imu_sample(self.state, self.consts, self.noise, self.out, x, xdot, w.gravity, t)
        o = self.out.tolist()
        return ImuSample(t, (o[0], o[1], o[2]), (o[3], o[4], o[5]))
