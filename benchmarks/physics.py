"""Physics-only RK4 speed: steps per second for one vehicle and for a batch of 100.

Method: each case is warmed up (numba compiles and caches, or the AOT extension loads), then
timed with time.perf_counter over a fixed number of steps, five times; the median is reported.
Physics only: no sensors, no autopilot, no I/O. The kernels are what the SITL runs (the AOT
extension when built, see ``firmware_sim.vehicle.kernels``; each result says which), and the
flying case is also timed on numba's JIT for comparison. The batch is JIT only (``prange``).
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable

import numpy as np

from firmware_sim.vehicle.hydrostatics import neutral_heave_thrust_n
from firmware_sim.vehicle.integrator import DEFAULT_RATE_HZ, rk4_step, simulate_constant, step_batch
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from firmware_sim.vehicle.state import make_input, make_state
from world.world import GRAVITY_M_S2, World, dry_land, open_water

DT = 1.0 / DEFAULT_RATE_HZ
TARGET_STEPS_PER_S = 50.0 * DEFAULT_RATE_HZ  # 50x real time at 400 Hz
REPEATS = 5


def _median_rate(run: Callable[[], None], steps: int) -> float:
    run()  # warm-up: compile or load from cache
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    return steps / statistics.median(times)


def _hover():
    wh = math.sqrt(P.mass_kg * GRAVITY_M_S2 / (4.0 * P.lift_constant))
    x = make_state(position_ned=(0.0, 0.0, -10.0), rates_body=(0.1, -0.2, 0.05),
                   rotor_speeds=(wh,) * 4)
    u = make_input(rotors=(wh / P.rotor_speed_max_rad_s,) * 4)
    return x, u


def _submerged():
    neutral = neutral_heave_thrust_n(P, 998.2)
    x = make_state(position_ned=(30.0, 0.0, 1.0), thrusts=(neutral, 0.1, 0.1))
    u = make_input(heave=neutral / P.heave_thrust_max_n, rear_left=0.3, rear_right=0.3)
    return x, u


def run() -> dict[str, dict]:
    results: dict[str, dict] = {}
    n = 40_000
    cases = {
        "rk4_steps_per_s_air": (_hover(), dry_land().compiled()),
        "rk4_steps_per_s_submerged": (_submerged(), open_water().compiled()),
        "rk4_steps_per_s_default_world_river": (_submerged(), World().compiled()),
    }
    physics = "aot" if simulate_constant.aot is not None else "jit"
    for name, ((x, u), w) in cases.items():
        rate = _median_rate(lambda x=x, u=u, w=w: simulate_constant(x, u, n, DT, P, w), n)
        results[name] = {"value": round(rate), "unit": "steps/s", "target": TARGET_STEPS_PER_S,
                         "peer": None, "physics": physics}
    (x, u), w = cases["rk4_steps_per_s_air"]
    jit = simulate_constant.jit
    rate = _median_rate(lambda: jit(x, u, n, DT, P, w), n)
    results["rk4_steps_per_s_air_jit"] = {"value": round(rate), "unit": "steps/s",
                                          "target": TARGET_STEPS_PER_S, "peer": None,
                                          "physics": "jit"}

    (x, u), w = _hover(), dry_land().compiled()
    calls = 20_000

    def from_python(x=x, u=u, w=w) -> None:
        s = x
        for _ in range(calls):
            s = rk4_step(s, u, DT, P, w)

    rate = _median_rate(from_python, calls)
    results["rk4_steps_per_s_called_from_python"] = {
        "value": round(rate), "unit": "steps/s", "target": TARGET_STEPS_PER_S, "peer": None,
        "physics": physics}

    batch, steps = 100, 4_000
    xs = np.tile(x, (batch, 1))
    xs[:, 0] = np.arange(batch)
    us = np.tile(u, (batch, 1))
    rate = _median_rate(lambda: step_batch(xs, us, steps, DT, P, w), batch * steps)
    results["rk4_vehicle_steps_per_s_batch_100"] = {
        "value": round(rate), "unit": "vehicle-steps/s", "target": batch * DEFAULT_RATE_HZ,
        "peer": None, "physics": "jit"}
    for value in results.values():
        value["real_time_factor_at_400_hz"] = round(value["value"] / DEFAULT_RATE_HZ, 1)
    return results
