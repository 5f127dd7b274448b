"""The autopilot's 400 Hz controllers: the cost of one ``AerialController.inner`` and one
``AquaticController.step`` called from Python (the kernels, through the AOT extension when it
is built), the same for the pure-Python controllers they replaced (the reference copy in
``tests/test_fastloop_control.py``), and of ``air_inner`` and ``water_step`` called 1000 times
inside a numba-compiled loop (what the fused fast loop pays per step). Not part of
``python -m benchmarks``:

    python -m benchmarks.fast_control

Method: the medians of five timed runs of ``N_CALLS`` calls each (time.perf_counter), after a
warm-up; a hovering estimate with small, changing attitude and rate errors so the PIDs do
their full work (prefilter, derivative, integration).
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from typing import Any

from firmware_sim.autopilot.control import (
    D_DEPTH,
    HD_HEADING,
    S_SPEED,
    AerialController,
    AquaticController,
    WaterSetpoint,
)
from firmware_sim.control.design import design_gains
from firmware_sim.estimation.estimator import Estimate
from firmware_sim.vehicle import kernels
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from tests.test_fastloop_control import (
    RefAerialController,
    RefAquaticController,
    RefWaterSetpoint,
)

N_CALLS = 20_000
REPEATS = 5
DT = 0.0025


def _median_us(run: Callable[[], None], calls: int) -> float:
    run()
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    return 1e6 * statistics.median(times) / calls


def _estimate(k: int) -> Estimate:
    s = math.sin(0.01 * k)
    return Estimate(time_s=k * DT, position_ned_m=(0.0, 0.0, 1.0 + 0.1 * s),
                    velocity_ned_m_s=(0.1 * s, -0.05 * s, 0.02 * s), quaternion=(1.0, 0, 0, 0),
                    euler_rad=(0.02 * s, -0.01 * s, 0.3 + 0.05 * s),
                    rates_body_rad_s=(0.1 * s, -0.05 * s, 0.02 * s), altitude_m=-1.0,
                    depth_m=1.0 + 0.1 * s, eph_m=0.5, epv_m=0.5, gps_ok=True,
                    dead_reckoning=False, in_water=True)


def _from_python(aerial: Any, aquatic: Any, setpoint: Any) -> tuple[float, float, Any, Any,
                                                                      Any]:
    """(µs per inner, µs per step, the controllers, the setpoint)."""
    gains = design_gains(P)
    ests = [_estimate(k) for k in range(100)]
    air = aerial(gains, P)
    air.engage(ests[0])
    air.roll_ref, air.pitch_ref, air.climb_ref, air.yaw_rate_ref = 0.05, -0.03, 0.2, 0.1

    def air_python() -> None:
        inner = air.inner
        for k in range(N_CALLS):
            inner(ests[k % 100], DT)

    water = aquatic(gains, P, 0.5, 1000.0)
    water.engage(ests[0])
    water.power_limit_w = 3.0
    sp = setpoint()
    sp.d_mode, sp.depth, sp.hd_mode, sp.heading, sp.s_mode, sp.speed = (
        D_DEPTH, 1.5, HD_HEADING, 1.0, S_SPEED, 0.3)

    def water_python() -> None:
        step = water.step
        for k in range(N_CALLS):
            step(sp, ests[k % 100], DT)

    return (_median_us(air_python, N_CALLS), _median_us(water_python, N_CALLS), air, water,
            sp)


def run() -> dict[str, float]:
    air_us, water_us, *_ = _from_python(RefAerialController, RefAquaticController,
                                        RefWaterSetpoint)
    results = {"python_controllers_air_inner_us": air_us,
               "python_controllers_water_step_us": water_us}
    air_us, water_us, air, water, sp = _from_python(AerialController, AquaticController,
                                                    WaterSetpoint)
    how = "aot" if kernels.aot_module() is not None else "jit"
    results[f"kernels_air_inner_from_python_{how}_us"] = air_us
    results[f"kernels_water_step_from_python_{how}_us"] = water_us
    results.update(_compiled(air, water, sp))
    return results


def _compiled(air: Any, water: Any, sp: Any) -> dict[str, float]:
    """The kernels 1000 times in a row inside one numba-compiled loop."""
    import numba
    import numpy as np

    from firmware_sim.fastloop.control import air_inner, water_step

    n_inner = 1000

    @numba.njit(cache=False)
    def air_loop(C: np.ndarray, K: np.ndarray, out: np.ndarray, n: int) -> float:
        acc = 0.0
        for k in range(n):
            s = math.sin(0.01 * k)
            air_inner(C, K, 0.02 * s, -0.01 * s, 0.1 * s, -0.05 * s, 0.02 * s, -0.02 * s,
                      DT, out)
            acc += out[0]
        return acc

    @numba.njit(cache=False)
    def water_loop(C: np.ndarray, K: np.ndarray, SP: np.ndarray, out: np.ndarray, n: int
                   ) -> float:
        acc = 0.0
        for k in range(n):
            s = math.sin(0.01 * k)
            water_step(C, K, SP, 0.3 + 0.05 * s, 1.0 + 0.1 * s, 0.1 * s, -0.05 * s, DT, out)
            acc += out[4]
        return acc

    out = np.zeros(7)
    calls = 200
    air_s = _median_us(lambda: [air_loop(air.state, air.consts, out, n_inner)
                                for _ in range(calls)] and None, calls * n_inner)
    water_s = _median_us(lambda: [water_loop(water.state, water.consts, sp.array, out, n_inner)
                                  for _ in range(calls)] and None, calls * n_inner)
    return {"air_inner_in_numba_loop_us": air_s, "water_step_in_numba_loop_us": water_s}


def main() -> None:
    for name, value in run().items():
        print(f"{name:<42} {value:8.3f} us")


if __name__ == "__main__":
    main()
