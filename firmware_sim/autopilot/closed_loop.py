"""The autopilot in the loop with the physics, the sensors and the estimator, without MAVLink:
for tests, benchmarks and scripted scenarios (the SITL does the same with its links).

    loop = ClosedLoop.start(position_ned=(0, 0, -p.gear_height_m))
    loop.run(3.0)                                   # simulated seconds
    loop.ap.set_mode(Mode.GUIDED, loop.now); loop.ap.arm(loop.now); loop.ap.takeoff(5, loop.now)
    loop.run_until(lambda: loop.ap.air.takeoff_done, 20.0)

Each step is the SITL's order: sensors sample the truth, the estimator updates with the input
being held, the autopilot computes the next input from the estimate (never the truth), the
physics steps. ``heartbeat_links`` get a GCS heartbeat every second of simulated time.

The steps run fused (``fastloop.loop``): Python does a step's slow work (the slow sensors and
their measurement updates, the autopilot's 50 Hz outer layer, heartbeats, the batteries) only
at the steps where some is due, and one compiled call runs every step in between. ``run``,
``run_steps`` and ``run_until`` without ``each`` run so; ``step`` and ``each`` callbacks see
every step, and the flight is the same to the last bit either way. Between ticks the Python
objects hold what they held at the last tick; after a run, ``estimate``, the autopilot's
estimate and time, and the batteries are those of its last step.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np

from firmware_sim.autopilot.autopilot import Autopilot
from firmware_sim.autopilot.events import Event
from firmware_sim.autopilot.flight import Drive
from firmware_sim.autopilot.param_store import ParamSpec, ParamTable
from firmware_sim.autopilot.params import INT8, autopilot_param_specs
from firmware_sim.control.design import design_gains
from firmware_sim.estimation.estimator import Estimate, Estimator, EstimatorParams
from firmware_sim.fastloop.estimation import estimator_finish, estimator_predict, imu_sample
from firmware_sim.fastloop.loop import (
    DRIVE_AIR,
    DRIVE_NONE,
    DRIVE_WATER,
    R_BEGIN,
    R_DRIVE,
    R_DUE,
    R_IMU_NEXT,
    R_IMU_PERIOD,
    R_LAST_NOW,
    R_N_MAX,
    R_STOP,
    STOP_BATTERY,
    new_run_array,
    run_fast,
)
from firmware_sim.sensors.depth import DepthSample
from firmware_sim.sensors.gps import GpsSample
from firmware_sim.sensors.suite import Samples, SensorParams, SensorSuite
from firmware_sim.vehicle.params import DEFAULT_PARAMS, VehicleParams
from firmware_sim.vehicle.sim import VehicleSim, standing_state
from firmware_sim.vehicle.state import make_state
from world.geo import DEFAULT_HOME, Home
from world.world import World


def simulation_param_specs() -> list[ParamSpec]:
    """The simulator's own parameters, beside the autopilot's (ArduPilot SITL's SIM_*)."""
    return [ParamSpec("SIM_GPS_DISABLE", 0, INT8, 0, 1,
                      "Simulation: 1 switches the GPS receiver off (no fix until switched on "
                      "and reacquired)")]


DRIVES = {Drive.NONE: DRIVE_NONE, Drive.AIR: DRIVE_AIR, Drive.WATER: DRIVE_WATER}
MAX_RUN_STEPS = 400  # steps of one fused run at most (the IMU's draws are reserved for them)
_E = TypeVar("_E")


@dataclass
class ClosedLoop:
    """One vehicle and its autopilot stepped at the physics rate (400 Hz)."""

    sim: VehicleSim
    sensors: SensorSuite
    estimator: Estimator
    ap: Autopilot
    params: ParamTable
    heartbeat_links: set[str] = field(default_factory=lambda: {"2g4", "40m", "wired"})
    events: list[Event] = field(default_factory=list)
    u: np.ndarray = field(default_factory=lambda: np.zeros(7))
    estimate: Estimate | None = None
    ap_time_s: float = 0.0
    ap_calls: int = 0
    _next_hb: float = 0.0
    _r: np.ndarray = field(default_factory=lambda: new_run_array())
    _before_tick: float | None = None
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
        table = ParamTable(autopilot_param_specs() + simulation_param_specs())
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
        """One step, its slow work in Python whether due or not (what a test that watches the
        Python objects step by step expects); the compiled run does only its E."""
        self._tick()
        self._run(1)
        self._settle()

    def run_steps(self, n: int, due_s: float = math.inf) -> int:
        """``n`` steps, fused between ticks; ``due_s``: a time at which the caller has work
        of its own, the run ends before the step that reaches it (the SITL's link service).
        Returns the steps run."""
        done = 0
        while done < n:
            begin = not self._python_due()
            if not begin:
                self._tick()
            done += self._run(n - done, due_s, begin)
            if self.sim.time_s + 1e-9 >= due_s:
                break
        self._settle()
        return done

    def _tick(self) -> None:
        """The step's slow work at the step's time: A, B, C and D of ``fastloop.loop``."""
        sim, ap = self.sim, self.ap
        now = sim.time_s
        if self.heartbeat_links and now + 1e-9 >= self._next_hb:
            for link in self.heartbeat_links:
                ap.gcs_heartbeat(link, now)
            self._next_hb = now + 1.0
        self.sensors.gps.disabled = self.params.get("SIM_GPS_DISABLE", 0.0) != 0.0
        samples = self.sensors.sample_slow(sim.state, sim.xdot, sim.diag, sim.world_params,
                                           now)
        if samples.gps is not None:
            self.last_gps = samples.gps
        if samples.depth is not None:
            self.last_depth = samples.depth
        self.estimate = e = self._estimate(samples)
        # The inner loops of this step run compiled, with the time step tick worked out from
        # the step before (``_run`` hands that step's time to the kernel).
        self._before_tick = ap.last_step_s
        t0 = time.perf_counter()
        ap.tick(e, (sim.aerial_reading, sim.aquatic_reading), now)
        self.ap_time_s += time.perf_counter() - t0
        self.ap_calls += 1
        self.events.extend(ap.take_events())

    def _estimate(self, samples: Samples) -> Estimate:
        """The estimator's step at a tick: the IMU sample if due, the prediction, the slow
        sensors' ``samples``, the finish (A, B and C of ``fastloop.loop``)."""
        sim, est, imu = self.sim, self.estimator, self.sensors.imu
        now = samples.time_s
        if self.sensors.imu_schedule.due(now):
            imu.reserve(1)
            imu_sample.unchecked(imu.state, imu.consts, imu.noise, est.imu, sim.state,
                                 sim.xdot, sim.world_params.gravity, now)
        dt = sim.dt_s
        if est.begin_step(samples):
            # Unchecked: the arrays are the estimator's and the IMU's own (float64, made once).
            estimator_predict.unchecked(est.state, est.consts, est.imu, dt, now)
            est.measure(samples)
            estimator_finish.unchecked(est.state, est.consts, self.u, dt, now)
        return est.current()

    def _python_due(self) -> bool:
        """Whether the step now has Python work (a tick), or could be the compiled run's."""
        now = self.sim.time_s
        return (now + 1e-9 >= self._due_s() or self.ap.last_step_s is None
                or not self.estimator.attitude.aligned)

    def _due_s(self) -> float:
        """When Python next has work (the next tick's time, to 1 ns)."""
        due = min(self.sensors.slow_next_s, self.ap.next_outer_s)
        if self.heartbeat_links:
            due = min(due, self._next_hb)
        return due

    def _run(self, n: int, due_s: float = math.inf, begin: bool = False) -> int:
        """``fastloop.loop.run_fast`` from the tick just done (``begin``: from a step with no
        tick, whose A and C the run does): at most ``n`` steps, none reaching ``due_s`` or
        the next tick."""
        sim, est, ap, imu = self.sim, self.estimator, self.ap, self.sensors.imu
        R = self._r
        n = min(n, MAX_RUN_STEPS)
        R[R_N_MAX] = n
        R[R_DUE] = min(self._due_s(), due_s)
        last = ap.last_step_s if begin else self._before_tick
        R[R_LAST_NOW] = math.nan if last is None else last
        R[R_BEGIN] = 1.0 if begin else 0.0
        R[R_DRIVE] = DRIVES[ap.drive]
        sched = self.sensors.imu_schedule
        R[R_IMU_NEXT] = sched.next_s
        R[R_IMU_PERIOD] = sched.period_s
        imu.reserve(n)
        # Fresh arrays for each run: a caller may keep the last state, input or ẋ.
        x, xdot, diag, u = sim.state.copy(), sim.xdot.copy(), sim.diag.copy(), self.u.copy()
        air, water = ap.air_ctrl, ap.water_ctrl
        steps = run_fast.unchecked(R, x, xdot, diag, u, sim.clock, imu.state, imu.consts, imu.noise,
                         est.imu, est.state, est.consts, air.state, air.consts, water.state,
                         water.consts, ap.water.sp.array, sim.params, sim.world_params)
        sim.state, sim.xdot, sim.diag, sim.input, self.u = x, xdot, diag, u, u
        ap.last_step_s = float(R[R_LAST_NOW])
        sched.next_s = float(R[R_IMU_NEXT])
        if R[R_STOP] == STOP_BATTERY:
            sim.discharge()
        return int(steps)

    def _settle(self) -> None:
        """After a run: the estimate, and what the autopilot holds of it, of the last step."""
        self.estimate = e = self.estimator.current()
        self.ap.observe(e, (self.sim.aerial_reading, self.sim.aquatic_reading), e.time_s)

    def take_events(self) -> list[Event]:
        """The events gathered since the last call, oldest first, and forget them (the SITL
        drains them every step; tests that want the whole history read ``events``)."""
        out, self.events = self.events, []
        return out

    def run(self, seconds: float, each: Callable[[ClosedLoop], None] | None = None) -> None:
        """``seconds`` of simulated time; ``each(loop)`` after every step if given."""
        steps = round(seconds / self.sim.dt_s)
        if each is None:
            self.run_steps(steps)
            return
        for _ in range(steps):
            self.step()
            each(self)

    def run_until(self, done: Callable[[], bool], timeout_s: float,
                  each: Callable[[ClosedLoop], None] | None = None) -> float:
        """Step until ``done()``; the simulated time it took. TimeoutError after
        ``timeout_s`` (with the last STATUSTEXTs, to see why). Without ``each``, ``done`` is
        asked at every tick (what the autopilot decides changes only there), not every step."""
        t0 = self.now
        while not done():
            if self.now - t0 > timeout_s:
                texts = [e.text for e in self.events if hasattr(e, "text")][-8:]
                raise TimeoutError(f"not done after {timeout_s:g} s (t = {self.now:.2f} s, "
                                   f"mode {self.ap.mode.name}, medium {self.ap.medium.name}); "
                                   f"last texts: {texts}")
            if each is None:
                self._tick()
                self._run(MAX_RUN_STEPS)
                self._settle()
            else:
                self.step()
                each(self)
        return self.now - t0

    @property
    def ap_cost_us(self) -> float:
        """Mean wall time of one ``Autopilot.update`` so far (µs)."""
        return 1e6 * self.ap_time_s / max(self.ap_calls, 1)

    def texts(self) -> list[str]:
        return [e.text for e in self.events if hasattr(e, "text")]

    def of_type(self, kind: type[_E]) -> list[_E]:
        return [e for e in self.events if isinstance(e, kind)]


def heading_to(dn: float, de: float) -> float:
    return math.atan2(de, dn)
