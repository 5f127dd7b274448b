"""Three-axis magnetometer, 50 Hz: the earth's field in body axes, plus a hard-iron offset.

The field is horizontal north + vertical down, declination 0 (by design: the compass heading is
the true heading). Default strength: the WMM at the default home (Oxford), about 19.6 µT
horizontal and 45.0 µT down (49 µT total, inclination 66.5°). Defaults:

- noise 0.5 µT per axis, about 1.5° of heading at 19.6 µT horizontal (IST8310 / HMC5883L
  class: 2-3 mG RMS plus motor and wiring interference);
- hard-iron residual 0.3 µT per axis (1σ, constant, from the seed): what is left after the
  compass calibration; worth up to about 1° of heading, varying with the heading;
- 50 Hz (ArduPilot reads external compasses at 50-100 Hz).

Motor-current interference (ArduPilot's COMPASS_MOT) is not modelled. Water does not screen a
static field, so the compass works submerged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.sensors.noise import NormalStream
from firmware_sim.sensors.truth import Vec3, rotation

if TYPE_CHECKING:
    from world.world import WorldParams


@dataclass(frozen=True)
class CompassParams:
    """Magnetometer model (µT; sources in the module docstring)."""

    rate_hz: float = 50.0
    field_ned_ut: Vec3 = (19.6, 0.0, 45.0)
    noise_ut: float = 0.5
    hard_iron_sigma_ut: float = 0.3


@dataclass(frozen=True, slots=True)
class CompassSample:
    """The magnetic field in body FRD axes (µT)."""

    time_s: float
    field_body_ut: Vec3


class Compass:
    """The magnetometer over the truth, with its own random stream."""

    def __init__(self, params: CompassParams, rng: np.random.Generator) -> None:
        self.params = params
        self._noise = NormalStream(rng)
        n = self._noise.take(3)
        s = params.hard_iron_sigma_ut
        self.hard_iron_ut: Vec3 = (s * n[0], s * n[1], s * n[2])

    def sample(self, x: np.ndarray, xdot: np.ndarray, diag: np.ndarray, w: WorldParams,
               t: float) -> CompassSample:
        p = self.params
        r = rotation(x)
        mn, me, md = p.field_ned_ut
        n = self._noise.take(3)
        hi, s = self.hard_iron_ut, p.noise_ut
        return CompassSample(t, (
            r[0] * mn + r[3] * me + r[6] * md + hi[0] + s * n[0],
            r[1] * mn + r[4] * me + r[7] * md + hi[1] + s * n[1],
            r[2] * mn + r[5] * me + r[8] * md + hi[2] + s * n[2]))


def tilt_compensated_heading(field_body: Vec3, roll_rad: float, pitch_rad: float,
                             declination_rad: float = 0.0) -> float:
    """Heading (rad, from north, in (-π, π]) from a body field and the roll and pitch."""
    mx, my, mz = field_body
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    hx = cp * mx + sp * (sr * my + cr * mz)
    hy = cr * my - sr * mz
    return math.atan2(-hy, hx) + declination_rad
