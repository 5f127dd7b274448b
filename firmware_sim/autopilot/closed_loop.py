"""The autopilot in the loop with the physics, the sensors and the estimator, without MAVLink:
for tests, benchmarks and scripted scenarios (the SITL does the same with its links).

    loop = ClosedLoop.start(position_ned=(0, 0, -p.gear_height_m))
    loop.run(3.0)                                   # simulated seconds
    loop.ap.set_mode(Mode.GUIDED, loop.now); loop.ap.arm(loop.now); loop.ap.takeoff(5, loop.now)
    loop.run_until(lambda: loop.ap.air.takeoff_done, 20.0)

Each step is the SITL's order: sensors sample the truth, the estimator updates with the input
being held, the autopilot computes the next input from the estimate (never the truth), the
physics steps. ``heartbeat_links`` get a GCS heartbeat every second of simulated time.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from firmware_sim.autopilot.autopilot import Autopilot
from firmware_sim.autopilot.param_store import ParamTable
from firmware_sim.autopilot.params import autopilot_param_specs
from firmware_sim.control.design import design_gains
from firmware_sim.estimation.estimator import Estimate, Estimator, EstimatorParams
from firmware_sim.sensors.depth import DepthSample
from firmware_sim.sensors.gps import GpsSample
from firmware_sim.sensors.suite import SensorParams, SensorSuite
from firmware_sim.vehicle.params import DEFAULT_PARAMS, VehicleParams
from firmware_sim.vehicle.sim import VehicleSim, standing_state
from firmware_sim.vehicle.state import make_state
from world.geo import DEFAULT_HOME, Home
from world.world import World


@dataclass
class ClosedLoop:
    """One vehicle and its autopilot stepped at the physics rate (400 Hz)."""

    sim: VehicleSim
    sensors: SensorSuite
    estimator: Estimator
    ap: Autopilot
    params: ParamTable
    heartbeat_links: set[str] = field(default_factory=lambda: {"2g4", "40m", "wired"})
    events: list = field(default_factory=list)
    u: np.ndarray = field(default_factory=lambda: np.zeros(7))
    estimate: Estimate | None = None
    ap_time_s: float = 0.0
    ap_calls: int = 0
    _next_hb: float = 0.0
    last_gps: GpsSample | None = None
    last_depth: DepthSample | None = None

    @classmethod
    def start(cls, position_ned: tuple[float, float, float] | None = None,
              heading_rad: float = 0.0, world: World | None = None,
              vehicle: VehicleParams = DEFAULT_PARAMS, home: Home = DEFAULT_HOME,
              seed: int = 1, params: dict[str, float] | None = None,
              sensors: SensorParams | None = None) -> ClosedLoop:
        world = World() if world is None else world
        if position_ned is None:
            x0 = standing_state(vehicle, world, heading_rad=heading_rad)
            position_ned = (float(x0[0]), float(x0[1]), float(x0[2]))
        else:
            x0 = make_state(position_ned=position_ned, euler_rad=(0.0, 0.0, heading_rad))
        sim = VehicleSim(vehicle, world, x0)
        suite = SensorSuite(np.random.default_rng(seed), sensors, home=home)
        est = Estimator(EstimatorParams.for_vehicle(vehicle, suite.params), home,
                        initial_position_ned_m=position_ned)
        table = ParamTable(autopilot_param_specs())
        for name, value in (params or {}).items():
            result = table.set(name, value)
            if not result.accepted:
                raise ValueError(result.reason)
        ap = Autopilot(vehicle, design_gains(vehicle, world), home, table,
                       world.fluid.density_kg_m3)
        return cls(sim, suite, est, ap, table)

    @property
    def now(self) -> float:
        return self.sim.time_s

    @property
    def truth_position(self) -> np.ndarray:
        return self.sim.state[0:3].copy()

    @property
    def truth_altitude(self) -> float:
        return -float(self.sim.state[2])

    def step(self) -> None:
        sim = self.sim
        now = sim.time_s
        if self.heartbeat_links and now + 1e-9 >= self._next_hb:
            for link in self.heartbeat_links:
                self.ap.gcs_heartbeat(link, now)
            self._next_hb = now + 1.0
        samples = self.sensors.sample(sim.state, sim.xdot, sim.diag, sim.world_params, now)
        if samples.gps is not None:
            self.last_gps = samples.gps
        if samples.depth is not None:
            self.last_depth = samples.depth
        self.estimate = e = self.estimator.update(samples, self.u, sim.dt_s)
        t0 = time.perf_counter()
        self.u = self.ap.update(e, (sim.aerial_reading, sim.aquatic_reading), now)
        self.ap_time_s += time.perf_counter() - t0
        self.ap_calls += 1
        sim.step(self.u)
        self.events.extend(self.ap.take_events())

    def take_events(self) -> list:
        """The events gathered since the last call, oldest first, and forget them (the SITL
        drains them every step; tests that want the whole history read ``events``)."""
        out, self.events = self.events, []
        return out

    def run(self, seconds: float, each: Callable[[ClosedLoop], None] | None = None) -> None:
        for _ in range(round(seconds / self.sim.dt_s)):
            self.step()
            if each is not None:
                each(self)

    def run_until(self, done: Callable[[], bool], timeout_s: float,
                  each: Callable[[ClosedLoop], None] | None = None) -> float:
        """Step until ``done()``; the simulated time it took. TimeoutError after
        ``timeout_s`` (with the last STATUSTEXTs, to see why)."""
        t0 = self.now
        while not done():
            if self.now - t0 > timeout_s:
                texts = [e.text for e in self.events if hasattr(e, "text")][-8:]
                raise TimeoutError(f"not done after {timeout_s:g} s (t = {self.now:.2f} s, "
                                   f"mode {self.ap.mode.name}, medium {self.ap.medium.name}); "
                                   f"last texts: {texts}")
            self.step()
            if each is not None:
                each(self)
        return self.now - t0

    @property
    def ap_cost_us(self) -> float:
        """Mean wall time of one ``Autopilot.update`` so far (µs)."""
        return 1e6 * self.ap_time_s / max(self.ap_calls, 1)

    def texts(self) -> list[str]:
        return [e.text for e in self.events if hasattr(e, "text")]

    def of_type(self, kind: type) -> list:
        return [e for e in self.events if isinstance(e, kind)]


def heading_to(dn: float, de: float) -> float:
    return math.atan2(de, dn)
