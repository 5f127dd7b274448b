"""Depth / water-pressure sensor (MS5837-30BA, as on the BlueROV2), 25 Hz.

Absolute pressure at its port (on the hull side at the centre of mass height, 4 cm aft):
atmospheric + ρ g d when the port is under water (ρ the world's fluid density), the air's
pressure at its height otherwise, plus a constant offset drawn from the seed and white noise.
The derived depth is (p − p_surface) / (ρ g), what ArduSub computes (it calibrates the surface
pressure at boot; here the datum is the world's surface pressure). Defaults:

- noise 20 Pa, 2 mm of water (MS5837-30BA datasheet: 0.2 mbar resolution at OSR 8192);
- offset 20 Pa (1σ), the residual after the surface calibration;
- 25 Hz: a pressure and a temperature conversion at OSR 8192 take 2 × 17 ms.

The pressure goes to MAVLink's SCALED_PRESSURE2 (docs/design.md), the depth to the estimator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.sensors.atmosphere import (
    SURFACE_PRESSURE_PA,
    air_pressure_pa,
    water_pressure_pa,
)
from firmware_sim.sensors.noise import NormalStream
from firmware_sim.sensors.truth import Vec3, point_ned, submerged

if TYPE_CHECKING:
    from world.world import WorldParams


@dataclass(frozen=True)
class DepthParams:
    """Depth sensor model (SI units; sources in the module docstring)."""

    rate_hz: float = 25.0
    port_body_m: Vec3 = (-0.04, 0.0, 0.0)
    noise_pa: float = 20.0
    offset_sigma_pa: float = 20.0
    surface_pressure_pa: float = SURFACE_PRESSURE_PA
    temperature_c: float = 20.0


@dataclass(frozen=True, slots=True)
class DepthSample:
    """Absolute pressure (Pa), temperature (°C) and the derived depth of the port (m)."""

    time_s: float
    pressure_pa: float
    temperature_c: float
    depth_m: float


class DepthSensor:
    """The depth sensor over the truth, with its own random stream."""

    def __init__(self, params: DepthParams, rng: np.random.Generator) -> None:
        self.params = params
        self._noise = NormalStream(rng)
        self.offset_pa = params.offset_sigma_pa * self._noise.next()

    def sample(self, x: np.ndarray, xdot: np.ndarray, diag: np.ndarray, w: WorldParams,
               t: float) -> DepthSample:
        p = self.params
        port = point_ned(x, p.port_body_m)
        if submerged(port, w):
            true_pa = water_pressure_pa(port[2], w.fluid_density, w.gravity,
                                        p.surface_pressure_pa)
        else:
            true_pa = air_pressure_pa(-port[2], p.surface_pressure_pa)
        pa = true_pa + self.offset_pa + p.noise_pa * self._noise.next()
        depth = (pa - p.surface_pressure_pa) / (w.fluid_density * w.gravity)
        return DepthSample(t, pa, p.temperature_c, depth)
