"""One simulated vehicle: the physics stepped at a fixed rate, with both batteries drawn by
the motors that use them. No I/O and no clock: the caller says when to step.
"""

from __future__ import annotations

import numpy as np

from firmware_sim.fastloop.plant import (
    C_AERIAL_J,
    C_BATTERY_PERIOD,
    C_BATTERY_S,
    C_DT,
    C_MOTOR_EFFICIENCY,
    C_TIME,
    N_CLOCK,
    plant_step,
)
from firmware_sim.vehicle import battery
from firmware_sim.vehicle.dynamics import D_THRUSTER_THRUST, D_THRUSTER_WET, evaluate
from firmware_sim.vehicle.integrator import DEFAULT_RATE_HZ
from firmware_sim.vehicle.medium import classify
from firmware_sim.vehicle.params import VehicleParams
from firmware_sim.vehicle.state import N_INPUT, make_state
from protocols.vocabulary import Medium
from world.world import World

BATTERY_PERIOD_S = 0.02


class VehicleSim:
    """The vehicle's ground truth advanced by ``step``; batteries are coulomb-counted each step
    from the power the rotors (LiPo) and the aquatic thrusters (NiMH) drew over it."""

    def __init__(self, params: VehicleParams, world: World, state: np.ndarray | None = None,
                 rate_hz: float = DEFAULT_RATE_HZ) -> None:
        self.params = params
        self.world = world
        self.dt_s = 1.0 / rate_hz
        self.world_params = world.compiled()
        self._weight_n = params.mass_kg * world.gravity_m_s2
        self.state = make_state() if state is None else np.array(state, dtype=np.float64)
        self.clock = np.zeros(N_CLOCK)
        self.clock[C_DT] = self.dt_s
        self.clock[C_MOTOR_EFFICIENCY] = params.motor_efficiency
        self.clock[C_BATTERY_PERIOD] = BATTERY_PERIOD_S
        self.aerial = battery.aerial_battery(params)
        self.aquatic = battery.aquatic_battery(params)
        self.input = np.zeros(N_INPUT)
        self.xdot, self.diag = evaluate(self.state, self.input, params, self.world_params)
        self.aerial_reading = battery.discharge(self.aerial, 0.0, 0.0)[1]
        self.aquatic_reading = battery.discharge(self.aquatic, 0.0, 0.0)[1]
        self._thrusters = battery.ThrusterLoad(params, self.world_params.fluid_density)

    @property
    def time_s(self) -> float:
        """Simulated time of ``state`` (s)."""
        return float(self.clock[C_TIME])

    @property
    def medium(self) -> Medium:
        """Where the vehicle is, from the truth (no hysteresis)."""
        return classify(self.diag, self._weight_n)

    def step(self, u: np.ndarray) -> None:
        """Advance one step with input ``u`` held (see ``state`` for its layout).

        One evaluation of the dynamics per step serves the diagnostics, the batteries and the
        IMU's ẋ (``fastloop.plant.plant_step``). The batteries are charged every
        BATTERY_PERIOD_S with the mean power drawn over that period."""
        self.input = np.array(u, dtype=np.float64)
        # New arrays each step: a caller may keep the last state, ẋ or diagnostics.
        self.state, self.xdot, self.diag = self.state.copy(), self.xdot.copy(), self.diag.copy()
        if plant_step(self.state, self.xdot, self.diag, self.input, self.clock, self.params,
                      self.world_params):
            self.discharge()

    def discharge(self) -> None:
        """Draw the period's energy from both batteries (the aerial from the rotors' energy
        counted step by step, the aquatic from the thrusters' power now) and restart it."""
        p, clock, diag = self.params, self.clock, self.diag
        span = float(clock[C_BATTERY_S])
        # The thrusters' power (100 ms) is sampled once per period.
        aquatic_w = self._thrusters.power_w(
            diag[D_THRUSTER_THRUST:D_THRUSTER_THRUST + 3].tolist(),
            diag[D_THRUSTER_WET:D_THRUSTER_WET + 3].tolist())
        self.aerial, self.aerial_reading = battery.discharge(
            self.aerial, float(clock[C_AERIAL_J]) / span, span,
            current_a=p.aerial_avionics_current_a)
        self.aquatic, self.aquatic_reading = battery.discharge(
            self.aquatic, aquatic_w, span, current_a=p.aquatic_avionics_current_a)
        clock[C_AERIAL_J] = clock[C_BATTERY_S] = 0.0


def standing_state(params: VehicleParams, world: World, north_m: float = 0.0,
                   east_m: float = 0.0, heading_rad: float = 0.0) -> np.ndarray:
    """The vehicle at rest on its landing gear on dry ground at (north, east): the feet
    compressed by exactly their share of the weight, so the state is an equilibrium (the
    accelerometer reads gravity from the first sample)."""
    from world.terrain import terrain_elevation

    ground_z = -terrain_elevation(north_m, east_m, world.compiled())
    squash = params.mass_kg * world.gravity_m_s2 / (4.0 * params.contact_stiffness_n_m)
    return make_state(position_ned=(north_m, east_m, ground_z - params.gear_height_m + squash),
                      euler_rad=(0.0, 0.0, heading_rad))
