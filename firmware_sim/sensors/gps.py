"""GNSS receiver (u-blox M8 class) with its antenna on top of the vehicle, 5 Hz.

Position error per axis is a first-order Gauss-Markov process (multipath, ionosphere, orbit
and clock errors change over tens of seconds, so consecutive fixes are correlated, not
independent) plus a small white jitter; velocity error is white. Defaults:

- horizontal 1.7 m per axis (Gauss-Markov, τ = 30 s) + 0.3 m jitter: 2.0 m CEP, the u-blox
  NEO-M8N datasheet's 2.5 m CEP (GPS + GLONASS) to 2.0 m (with SBAS);
- vertical 3.0 m + 0.5 m jitter (receivers are 1.5-2× worse vertically);
- velocity 0.08 m/s per horizontal axis, 0.15 m/s vertical (datasheet 0.05 m/s at 50 %);
- 9-12 satellites, HDOP 0.9, VDOP 1.4 with a fix (open sky); ``h_acc_m`` and ``v_acc_m`` are
  the receiver's 1σ accuracy estimates (horizontal radial and vertical), as u-blox hAcc/vAcc;
- 5 Hz (ArduPilot configures u-blox receivers to 5 Hz).

No fix (fix_type 0, 0 satellites, no position) while the antenna (8 cm above the centre of
mass) is under the water surface where there is water: a few millimetres of water absorb the
1.575 GHz signal. After it comes out, the fix returns only after ``reacquire_s`` (3 s: the
u-blox M8 re-acquires in about 1 s and hot-starts in 1-3 s; the antenna must also shed its
water film). Wetness is looked at when a sample is due (5 Hz), so the delay resolves to 0.2 s.

Receivers (``GPS_TYPES``, ``amphib-sitl --gps NAME``; ArduPilot's SITL picks its simulated
receiver with SIM_GPS1_TYPE and its noise with SIM_GPS1_NOISE):

- ``m8`` (default): the u-blox M8 standalone receiver above, 2.0 m CEP, fix_type 3 (3D).
- ``rtk``: an RTK receiver (u-blox ZED-F9P class) with corrections from a base station nearby,
  reporting fix_type 6 (GPS_FIX_TYPE_RTK_FIXED): the ZED-F9P datasheet's RTK accuracy is
  0.01 m + 1 ppm CEP horizontal and about twice that vertically; here 0.012 m per horizontal
  axis (Gauss-Markov, τ = 60 s) + 0.006 m jitter (1.6 cm CEP, 2 cm at the 1 ppm of a few
  kilometres' baseline), vertical 0.02 m + 0.01 m, velocity 0.05 m/s (datasheet), 14-20
  satellites (GPS, GLONASS, Galileo, BeiDou), HDOP 0.6, VDOP 1.0. After the antenna comes out
  of the liquid the fix returns after the same 3 s and at once as RTK fixed: a real F9P
  re-solves its carrier ambiguities in a few seconds (RTK float, fix_type 5, meanwhile),
  which is not modelled. An operator uses RTK, or a local positioning system, where metres of
  GPS error are more than the space there is (inside and beside a pipe).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.sensors.noise import GaussMarkov, NormalStream
from firmware_sim.sensors.truth import Vec3, point_ned, point_velocity_ned, rotation, submerged
from world.geo import DEFAULT_HOME, Home

if TYPE_CHECKING:
    from world.world import WorldParams

FIX_NONE = 0
FIX_3D = 3
FIX_RTK_FIXED = 6  # MAVLink GPS_FIX_TYPE_RTK_FIXED


@dataclass(frozen=True)
class GpsParams:
    """GNSS receiver model (SI units; sources in the module docstring)."""

    rate_hz: float = 5.0
    antenna_body_m: Vec3 = (0.0, 0.0, -0.08)
    horizontal_sigma_m: float = 1.7
    vertical_sigma_m: float = 3.0
    correlation_time_s: float = 30.0
    horizontal_jitter_m: float = 0.3
    vertical_jitter_m: float = 0.5
    velocity_sigma_m_s: float = 0.08
    vertical_velocity_sigma_m_s: float = 0.15
    satellites_min: int = 9
    satellites_max: int = 12
    hdop: float = 0.9
    vdop: float = 1.4
    reacquire_s: float = 3.0
    first_fix_s: float = 0.0  # from the first sample; 0: locked at start, as SITLs are
    fix_type: int = FIX_3D  # reported with a fix (GPS_RAW_INT.fix_type)

    @property
    def horizontal_axis_sigma_m(self) -> float:
        """Total position error per horizontal axis (1σ)."""
        return math.hypot(self.horizontal_sigma_m, self.horizontal_jitter_m)

    @property
    def vertical_total_sigma_m(self) -> float:
        return math.hypot(self.vertical_sigma_m, self.vertical_jitter_m)

    @property
    def cep_m(self) -> float:
        """Circular error probable of the horizontal fix (m): 1.1774 σ per axis."""
        return math.sqrt(2.0 * math.log(2.0)) * self.horizontal_axis_sigma_m


@dataclass(frozen=True, slots=True)
class GpsSample:
    """One receiver report. Without a fix the position, velocity and accuracies are None."""

    time_s: float
    fix_type: int
    satellites: int
    lat_deg: float | None
    lon_deg: float | None
    alt_m: float | None  # AMSL, of the antenna
    vel_ned_m_s: Vec3 | None
    h_acc_m: float | None
    v_acc_m: float | None
    speed_acc_m_s: float | None
    hdop: float | None
    vdop: float | None

    @property
    def has_fix(self) -> bool:
        return self.fix_type >= FIX_3D


RTK_GPS = GpsParams(
    horizontal_sigma_m=0.012, vertical_sigma_m=0.02, correlation_time_s=60.0,
    horizontal_jitter_m=0.006, vertical_jitter_m=0.01, velocity_sigma_m_s=0.05,
    vertical_velocity_sigma_m_s=0.05, satellites_min=14, satellites_max=20, hdop=0.6,
    vdop=1.0, fix_type=FIX_RTK_FIXED)

GPS_TYPES: dict[str, GpsParams] = {"m8": GpsParams(), "rtk": RTK_GPS}


class UnknownGpsError(ValueError):
    """A receiver name that is not in ``GPS_TYPES``."""


def gps_type(name: str) -> GpsParams:
    """The receiver model called ``name`` (``GPS_TYPES``)."""
    try:
        return GPS_TYPES[name.strip().lower()]
    except KeyError:
        raise UnknownGpsError(f"unknown GPS {name!r}: expected one of "
                              f"{', '.join(GPS_TYPES)}") from None


class Gps:
    """The receiver over the truth, with its own random stream."""

    def __init__(self, params: GpsParams, rng: np.random.Generator,
                 home: Home = DEFAULT_HOME) -> None:
        self.params = params
        self.home = home
        self._noise = NormalStream(rng)
        n = self._noise.take(3)
        p = params
        self._err = (GaussMarkov(p.horizontal_sigma_m, p.correlation_time_s, n[0]),
                     GaussMarkov(p.horizontal_sigma_m, p.correlation_time_s, n[1]),
                     GaussMarkov(p.vertical_sigma_m, p.correlation_time_s, n[2]))
        self._last_t: float | None = None
        self._dry_since: float | None = None  # time the antenna was first seen dry
        self._satellites = 0
        # The receiver switched off (the SITL's SIM_GPS_DISABLE): no fix, as with the antenna
        # under water, until switched on and reacquired.
        self.disabled = False

    @property
    def position_error_ned_m(self) -> Vec3:
        """The current correlated position error (for tests and truth logs)."""
        return self._err[0].value, self._err[1].value, self._err[2].value

    def sample(self, x: np.ndarray, xdot: np.ndarray, diag: np.ndarray, w: WorldParams,
               t: float) -> GpsSample:
        """Read the receiver at time ``t`` (s); ``w`` is the compiled world."""
        p = self.params
        n = self._noise.take(9)
        dt = 0.0 if self._last_t is None else t - self._last_t
        if self._last_t is None:
            self._dry_since = t - p.reacquire_s + p.first_fix_s
        self._last_t = t
        errs = (self._err[0].step(dt, n[0]), self._err[1].step(dt, n[1]),
                self._err[2].step(dt, n[2]))
        r = rotation(x)
        antenna = point_ned(x, p.antenna_body_m, r)
        if self.disabled or submerged(antenna, w):
            self._dry_since = None
            self._satellites = 0
            return GpsSample(t, FIX_NONE, 0, None, None, None, None, None, None, None, None,
                             None)
        if self._dry_since is None:
            self._dry_since = t
        if t - self._dry_since < p.reacquire_s - 1e-9:
            return GpsSample(t, FIX_NONE, 0, None, None, None, None, None, None, None, None,
                             None)
        if self._satellites == 0:
            self._satellites = self._noise.uniform_int(p.satellites_min, p.satellites_max)
        north = antenna[0] + errs[0] + p.horizontal_jitter_m * n[3]
        east = antenna[1] + errs[1] + p.horizontal_jitter_m * n[4]
        down = antenna[2] + errs[2] + p.vertical_jitter_m * n[5]
        lat, lon, alt = self.home.ned_to_geodetic(north, east, down)
        v = point_velocity_ned(x, p.antenna_body_m, r)
        vel = (v[0] + p.velocity_sigma_m_s * n[6], v[1] + p.velocity_sigma_m_s * n[7],
               v[2] + p.vertical_velocity_sigma_m_s * n[8])
        return GpsSample(t, p.fix_type, self._satellites, lat, lon, alt, vel,
                         math.sqrt(2.0) * p.horizontal_axis_sigma_m, p.vertical_total_sigma_m,
                         p.velocity_sigma_m_s, p.hdop, p.vdop)
