"""Barometer (MS5611 class) inside the upper body, 50 Hz.

Reads the absolute pressure at its port (6 cm above the centre of mass, just under the GPS
antenna) with white noise and a slow random-walk drift, and reports it as the pressure altitude
above the surface datum (ISA, 101325 Pa at z = 0). Defaults:

- noise 1.2 Pa (MS5611 datasheet: 0.012 mbar RMS resolution at OSR 4096, about 10 cm);
- drift, a random walk of 0.1 Pa/√s (about 1 cm/√s: thermal drift of the die and the weather;
  0.2 m after 10 minutes);
- 50 Hz (ArduPilot samples the MS5611 at 50-100 Hz, alternating pressure and temperature).

When its port is under water the reading (the water pressure at the port) is flagged
``valid = False``: a barometer is not a depth gauge and the estimator must not use it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.sensors.atmosphere import (
    SURFACE_PRESSURE_PA,
    air_pressure_pa,
    pressure_altitude_m,
    water_pressure_pa,
)
from firmware_sim.sensors.noise import NormalStream
from firmware_sim.sensors.truth import Vec3, point_ned, submerged

if TYPE_CHECKING:
    from world.world import WorldParams


@dataclass(frozen=True)
class BaroParams:
    """Barometer model (SI units; sources in the module docstring)."""

    rate_hz: float = 50.0
    port_body_m: Vec3 = (0.0, 0.0, -0.06)
    noise_pa: float = 1.2
    drift_pa_rt_s: float = 0.1
    surface_pressure_pa: float = SURFACE_PRESSURE_PA
    temperature_c: float = 20.0


@dataclass(frozen=True, slots=True)
class BaroSample:
    """Absolute pressure (Pa), temperature (°C), pressure altitude above the datum (m), and
    whether the port was dry (``valid``)."""

    time_s: float
    pressure_pa: float
    temperature_c: float
    altitude_m: float
    valid: bool


class Baro:
    """The barometer over the truth, with its own random stream."""

    def __init__(self, params: BaroParams, rng: np.random.Generator) -> None:
        self.params = params
        self._noise = NormalStream(rng)
        self._drift_pa = 0.0
        self._last_t: float | None = None

    @property
    def drift_pa(self) -> float:
        return self._drift_pa

    def sample(self, x: np.ndarray, xdot: np.ndarray, diag: np.ndarray, w: WorldParams,
               t: float) -> BaroSample:
        p = self.params
        n = self._noise.take(2)
        if self._last_t is not None and t > self._last_t:
            self._drift_pa += p.drift_pa_rt_s * (t - self._last_t) ** 0.5 * n[1]
        self._last_t = t
        port = point_ned(x, p.port_body_m)
        wet = submerged(port, w)
        if wet:
            true_pa = water_pressure_pa(port[2], w.fluid_density, w.gravity,
                                        p.surface_pressure_pa)
        else:
            true_pa = air_pressure_pa(-port[2], p.surface_pressure_pa)
        pa = true_pa + self._drift_pa + p.noise_pa * n[0]
        return BaroSample(t, pa, p.temperature_c,
                          pressure_altitude_m(pa, p.surface_pressure_pa), not wet)
