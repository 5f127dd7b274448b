"""All the sensors together, each producing a sample only when it is due at its own rate.

    suite = SensorSuite(np.random.default_rng(seed))
    samples = suite.sample(x, xdot, diag, world, t)     # or suite.sample_vehicle(sim)

``world`` is a ``World`` (compiled once and cached) or its compiled ``WorldParams``. Each sensor
draws from its own child generator spawned from the one given, so a sensor's noise does not
depend on which other sensors exist or how often they are read, and the same seed gives the
same samples. Schedules start at the first call (every sensor is due then) and keep their
phase: a sensor at rate f is read at t0 + k/f (to the caller's step), never drifting.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from firmware_sim.sensors.baro import Baro, BaroParams, BaroSample
from firmware_sim.sensors.compass import Compass, CompassParams, CompassSample
from firmware_sim.sensors.depth import DepthParams, DepthSample, DepthSensor
from firmware_sim.sensors.gps import Gps, GpsParams, GpsSample
from firmware_sim.sensors.imu import Imu, ImuParams, ImuSample
from firmware_sim.vehicle.dynamics import evaluate
from world.geo import DEFAULT_HOME, Home
from world.world import World, WorldParams

if TYPE_CHECKING:
    from firmware_sim.vehicle.sim import VehicleSim

_EPS_S = 1e-9


@dataclass(frozen=True)
class SensorParams:
    """Every sensor's parameters (each with documented defaults)."""

    imu: ImuParams = field(default_factory=ImuParams)
    gps: GpsParams = field(default_factory=GpsParams)
    baro: BaroParams = field(default_factory=BaroParams)
    depth: DepthParams = field(default_factory=DepthParams)
    compass: CompassParams = field(default_factory=CompassParams)


class Samples(NamedTuple):
    """What the sensors produced at one step; a field is None when that sensor was not due.
    (A named tuple: one is made every step.)"""

    time_s: float
    imu: ImuSample | None = None
    gps: GpsSample | None = None
    baro: BaroSample | None = None
    depth: DepthSample | None = None
    compass: CompassSample | None = None


class _Schedule:
    __slots__ = ("next_s", "period_s")

    def __init__(self, rate_hz: float) -> None:
        if not rate_hz > 0.0:
            raise ValueError(f"sensor rate must be positive, got {rate_hz!r} Hz")
        self.period_s = 1.0 / rate_hz
        # -inf: due at the first call, whose re-anchoring below sets the phase to t0.
        self.next_s = -math.inf

    def due(self, t: float) -> bool:
        nxt = self.next_s
        if t + _EPS_S < nxt:
            return False
        nxt += self.period_s
        if nxt <= t + _EPS_S:  # fell behind by more than a period: re-anchor
            nxt = t + self.period_s
        self.next_s = nxt
        return True


class SensorSuite:
    """The RNG, the sensors and their schedules."""

    def __init__(self, rng: np.random.Generator, params: SensorParams | None = None,
                 home: Home = DEFAULT_HOME) -> None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError("SensorSuite needs a seeded numpy.random.Generator, e.g. "
                            f"numpy.random.default_rng(1), got {type(rng).__name__}")
        self.params = params or SensorParams()
        self.home = home
        self.rng = rng
        p = self.params
        g_imu, g_gps, g_baro, g_depth, g_mag = rng.spawn(5)
        self.imu = Imu(p.imu, g_imu)
        self.gps = Gps(p.gps, g_gps, home)
        self.baro = Baro(p.baro, g_baro)
        self.depth = DepthSensor(p.depth, g_depth)
        self.compass = Compass(p.compass, g_mag)
        self._sched = (_Schedule(p.imu.rate_hz), _Schedule(p.gps.rate_hz),
                       _Schedule(p.baro.rate_hz), _Schedule(p.depth.rate_hz),
                       _Schedule(p.compass.rate_hz))
        self._world: World | None = None
        self._compiled: WorldParams | None = None
        # When the next of the slow sensors (all but the IMU) is due: most steps only the
        # IMU is, and asking each of the others costs more than the IMU's own sample.
        self._slow_next = -math.inf

    def _world_params(self, world: World | WorldParams) -> WorldParams:
        if isinstance(world, WorldParams):
            return world
        compiled = self._compiled
        if world is not self._world or compiled is None:
            compiled = world.compiled()
            self._world, self._compiled = world, compiled
        return compiled

    def sample(self, x: np.ndarray, xdot: np.ndarray, diag: np.ndarray,
               world: World | WorldParams, t: float) -> Samples:
        """The samples due at time ``t`` (s) from the truth: state ``x``, its derivative
        ``xdot`` and the diagnostics ``diag`` of ``dynamics.evaluate``."""
        w = self._world_params(world)
        s_imu, s_gps, s_baro, s_depth, s_mag = self._sched
        imu = self.imu.sample(x, xdot, diag, w, t) if s_imu.due(t) else None
        if t + _EPS_S < self._slow_next:
            return Samples(t, imu)
        out = Samples(
            t, imu,
            self.gps.sample(x, xdot, diag, w, t) if s_gps.due(t) else None,
            self.baro.sample(x, xdot, diag, w, t) if s_baro.due(t) else None,
            self.depth.sample(x, xdot, diag, w, t) if s_depth.due(t) else None,
            self.compass.sample(x, xdot, diag, w, t) if s_mag.due(t) else None,
        )
        self._slow_next = min(s_gps.next_s, s_baro.next_s, s_depth.next_s,
                              s_mag.next_s)
        return out

    def sample_slow(self, x: np.ndarray, xdot: np.ndarray, diag: np.ndarray,
                    world: World | WorldParams, t: float) -> Samples:
        """The samples of the slow sensors (all but the IMU) due at ``t``: what ``sample``
        gives without its IMU sample. The fused fast loop reads the IMU in compiled code, on
        the IMU's schedule (``imu_schedule``)."""
        if t + _EPS_S < self._slow_next:
            return Samples(t)
        w = self._world_params(world)
        _, s_gps, s_baro, s_depth, s_mag = self._sched
        out = Samples(
            t, None,
            self.gps.sample(x, xdot, diag, w, t) if s_gps.due(t) else None,
            self.baro.sample(x, xdot, diag, w, t) if s_baro.due(t) else None,
            self.depth.sample(x, xdot, diag, w, t) if s_depth.due(t) else None,
            self.compass.sample(x, xdot, diag, w, t) if s_mag.due(t) else None,
        )
        self._slow_next = min(s_gps.next_s, s_baro.next_s, s_depth.next_s, s_mag.next_s)
        return out

    @property
    def slow_next_s(self) -> float:
        """When the next slow sensor is due (-inf before the first call)."""
        return self._slow_next

    @property
    def imu_schedule(self) -> _Schedule:
        """The IMU's schedule (its ``next_s``, -inf before the first sample, and period)."""
        return self._sched[0]

    def sample_vehicle(self, sim: VehicleSim) -> Samples:
        """The samples due now from a ``VehicleSim``: its state, the ẋ and diagnostics it
        keeps from its last step (evaluated here if it has none), its time."""
        w = getattr(sim, "world_params", None) or self._world_params(sim.world)
        xdot = getattr(sim, "xdot", None)
        if xdot is None:
            xdot, diag = evaluate(sim.state, sim.input, sim.params, w)
        else:
            diag = sim.diag
        return self.sample(sim.state, xdot, diag, w, sim.time_s)
