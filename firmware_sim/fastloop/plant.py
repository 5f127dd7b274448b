"""The vehicle's side of a fast-loop step: the physics advanced with the input held, and the
aerial battery's energy counted, in place on the simulation's arrays.

``clock`` holds the simulation's time and the battery's accumulators (indices below); the
batteries themselves are discharged in Python every BATTERY_PERIOD_S (``VehicleSim``), when
``plant_step`` says the period is over: a battery monitor samples at 10-50 Hz and the cells'
state moves slowly, so their model (``vehicle.battery``) stays plain Python.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.vehicle.dynamics import D_ROTOR_SHAFT_POWER
from firmware_sim.vehicle.integrator import step_evaluate
from firmware_sim.vehicle.kernels import kernel

if TYPE_CHECKING:
    from firmware_sim.vehicle.params import VehicleParams
    from world.world import WorldParams

# clock[...]
C_TIME = 0  # s, simulated time of the state
C_BATTERY_S = 1  # s since the batteries were last discharged
C_AERIAL_J = 2  # J drawn from the aerial battery by the rotors over that span
C_DT = 3  # s, the physics step
C_MOTOR_EFFICIENCY = 4  # rotor shaft power / electrical power
C_BATTERY_PERIOD = 5  # s, how often the batteries are discharged
N_CLOCK = 6


@kernel(aot="a1, a1, a1, a1, a1, P, W -> b1")
def plant_step(x: np.ndarray, xdot: np.ndarray, diag: np.ndarray, u: np.ndarray,
               clock: np.ndarray, p: VehicleParams, w: WorldParams) -> bool:
    """One physics step of ``clock[C_DT]`` with ``u`` held: ``x``, ``xdot`` (ẋ at the new
    state) and ``diag`` overwritten, the clock and the aerial energy advanced. True when the
    batteries are due to be discharged."""
    dt = clock[C_DT]
    nx, ndx, nd = step_evaluate(x, u, dt, p, w)
    x[:] = nx
    xdot[:] = ndx
    diag[:] = nd
    clock[C_TIME] += dt
    # The rotors' power changes within a step (30 ms motors): it is integrated step by step,
    # as battery.aerial_motor_power_w, term for term.
    shaft = nd[D_ROTOR_SHAFT_POWER]
    clock[C_AERIAL_J] += (shaft if shaft > 0.0 else 0.0) / clock[C_MOTOR_EFFICIENCY] * dt
    clock[C_BATTERY_S] += dt
    due: bool = clock[C_BATTERY_S] >= clock[C_BATTERY_PERIOD] - 1e-12
    return due
