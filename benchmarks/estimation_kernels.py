"""The IMU's and the estimator's cost per 400 Hz step (issue 16), on whichever tree is imported.

    python -m benchmarks.estimation_kernels          # prints one JSON line

- ``estimator_update_us``: ``Estimator.update`` per call (median and mean) over the replay of
  a recorded open-loop flight (30 s: afloat, a dive with dead reckoning, a swim): the samples
  and inputs are recorded once, then replayed into a fresh estimator, each call timed;
- ``imu_sample_us``: ``Imu.sample`` per call over the flight's truth;
- ``fused_step_us`` (when ``firmware_sim.fastloop.estimation`` exists): ``imu_sample`` +
  ``estimator_predict`` + ``estimator_finish`` per step inside one compiled loop (numba JIT)
  over 40 000 steps of the flight's truth, after the flight (dead reckoning).

Run it on main's tree (``PYTHONPATH`` a checkout of main) for the "before" numbers.
"""

from __future__ import annotations

import json
import math
import statistics
import time
from typing import Any

import numpy as np

from firmware_sim.estimation.estimator import Estimator, EstimatorParams
from firmware_sim.sensors.imu import Imu, ImuParams
from firmware_sim.sensors.suite import SensorSuite
from firmware_sim.vehicle.hydrostatics import floating_equilibrium, neutral_heave_thrust_n
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from firmware_sim.vehicle.sim import VehicleSim
from firmware_sim.vehicle.state import make_input, make_state
from world.world import World


def _flight() -> tuple[Any, list[Any], list[Any]]:
    """An open-loop dive (as tests/test_estimation.py's): afloat 5 s, down with the heave
    motor, then a swim at depth; the samples and inputs of every step, and the truth."""
    world = World(current_ned_m_s=(0.0, 0.1, 0.0))
    x0 = make_state(position_ned=(30.0, 0.0, floating_equilibrium(
        P, world.fluid.density_kg_m3).centre_of_mass_depth_m), euler_rad=(0.0, 0.0, -1.5))
    neutral = neutral_heave_thrust_n(P, world.fluid.density_kg_m3) / P.heave_thrust_max_n
    sim = VehicleSim(P, world, x0)
    suite = SensorSuite(np.random.default_rng(1))
    est = Estimator(EstimatorParams.for_vehicle(P, suite.params), suite.home)
    steps: list[Any] = []
    truth: list[Any] = []
    for _ in range(400 * 30):
        t = sim.time_s
        truth.append((sim.state.copy(), sim.xdot.copy(), sim.diag.copy(), t))
        samples = suite.sample_vehicle(sim)
        steps.append((samples, sim.input.copy(), sim.dt_s))
        est.update(samples, sim.input, sim.dt_s)
        if t < 5.0:
            u = make_input()
        elif t < 13.0:
            u = make_input(heave=1.0)
        else:
            u = make_input(heave=neutral, rear_left=1.0, rear_right=0.8)
        sim.step(u)
    return est, steps, truth


def _per_call_us(calls: list[float]) -> dict[str, float]:
    return {"median": round(statistics.median(calls) * 1e6, 2),
            "mean": round(statistics.fmean(calls) * 1e6, 2)}


def main() -> None:
    flown, steps, truth = _flight()
    params, home = flown.params, flown.home
    pos = None
    result: dict[str, Any] = {"steps": len(steps)}
    for _ in range(2):  # the second round is the one kept (the first warms everything up)
        est = Estimator(params, home, initial_position_ned_m=pos)
        calls = []
        for s, u, dt in steps:
            t0 = time.perf_counter()
            est.update(s, u, dt)
            calls.append(time.perf_counter() - t0)
        result["estimator_update_us"] = _per_call_us(calls)
    w = World(current_ned_m_s=(0.0, 0.1, 0.0)).compiled()
    imu = Imu(ImuParams(), np.random.default_rng(1))
    calls = []
    for x, xdot, diag, t in truth:
        t0 = time.perf_counter()
        imu.sample(x, xdot, diag, w, t)
        calls.append(time.perf_counter() - t0)
    result["imu_sample_us"] = _per_call_us(calls)
    try:
        from firmware_sim.fastloop import estimation as fe
        from firmware_sim.vehicle import kernels
    except ImportError:
        print(json.dumps(result))
        return
    result["kernels"] = "aot" if kernels.aot_module() is not None else "jit"

    import numba

    @numba.njit
    def run(imu_s: np.ndarray, imu_k: np.ndarray, noise: np.ndarray, imu_out: np.ndarray,
            E: np.ndarray, K: np.ndarray, xs: np.ndarray, xdots: np.ndarray, us: np.ndarray,
            times: np.ndarray, gravity: float, dt: float) -> float:
        for k in range(times.shape[0]):
            fe.imu_sample(imu_s, imu_k, noise, imu_out, xs[k], xdots[k], gravity, times[k])
            fe.estimator_predict(E, K, imu_out, dt, times[k])
            fe.estimator_finish(E, K, us[k], dt, times[k])
        return float(E[fe.E_POS_N])

    n_tr = len(truth)
    n = 40000
    idx = [k % n_tr for k in range(n)]
    xs = np.array([truth[k][0] for k in idx])
    xdots = np.array([truth[k][1] for k in idx])
    us = np.array([steps[k][1] for k in idx])
    dt = steps[0][2]
    times = truth[-1][3] + dt * np.arange(1, n + 1)  # time goes on past the flight
    best = math.inf
    for _ in range(4):
        est = Estimator(params, home, initial_position_ned_m=pos)
        for s, u, d in steps:  # into the dive: dead reckoning, the surge model running
            est.update(s, u, d)
        imu = Imu(ImuParams(), np.random.default_rng(1))
        imu.reserve(n)
        t0 = time.perf_counter()
        run(imu.state, imu.consts, imu.noise, imu.out, est.state, est.consts, xs, xdots, us,
            times, w.gravity, dt)
        best = min(best, time.perf_counter() - t0)
    result["fused_step_us"] = round(best / n * 1e6, 3)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
