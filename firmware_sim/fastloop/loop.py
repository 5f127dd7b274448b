"""The fused run of fast-loop steps: one compiled call for every step until Python has work.

One step of the closed loop at time t is, in order (``autopilot.closed_loop``):

    A  the IMU sample; the estimator's prediction         (kernel, every step)
       (the alignment, the compass hook between the two)  (Python, at ticks)
    B  the slow sensors' measurement updates              (Python, at ticks)
    C  the estimator's finish: dead reckoning, covariance (kernel, every step)
    D  the autopilot's bookkeeping and 50 Hz outer layer  (Python, at ticks)
    E  the inner loops and mixer, the physics, the energy (kernel, every step)

A tick is a step at which Python has work: a slow sensor, the outer layer, a heartbeat or the
caller's own (the SITL's link service) is due, or the batteries were due at the step before.
``run_fast`` does E of the tick's step, then A, C and E of each following step, and returns
before the A of the next tick; Python does that tick and calls it again. A run asked for at a
step where Python has nothing to do (the SITL's link service falls between ticks) begins
with that step's A and C (``R_BEGIN``). The arithmetic and its
order are the step-by-step loop's, so a fused run flies the same flight to the last bit
(``tests/test_fastloop_flights.py``).

The run's own array ``R`` (``R_*``) carries what the kernel needs from Python and returns:
the step budget, when Python's next work is due, the autopilot's last step time (its inner
time step is the difference), which controller drives, the IMU's schedule.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.fastloop.control import air_inner, water_step
from firmware_sim.fastloop.estimation import (
    E_POS_D,
    E_Q,
    E_RATES,
    E_TIME,
    E_VEL_D,
    E_VEL_E,
    E_VEL_N,
    estimator_finish,
    estimator_predict,
    euler_from_quat,
    imu_sample,
)
from firmware_sim.fastloop.plant import C_DT, C_TIME, plant_step
from firmware_sim.vehicle.kernels import kernel

if TYPE_CHECKING:
    from firmware_sim.vehicle.params import VehicleParams
    from world.world import WorldParams

# R[...]
R_N_MAX = 0  # steps at most in this run
R_STEPS = 1  # out: steps run
R_STOP = 2  # out: why the run ended (STOP_*)
R_DUE = 3  # s: Python's next work; the run ends before the step whose time + 1 ns reaches it
R_LAST_NOW = 4  # s: the autopilot's last step (NaN before the first)
R_DRIVE = 5  # DRIVE_*: which controller drives
R_IMU_NEXT = 6  # s: the IMU's next sample (the sensor suite's schedule)
R_IMU_PERIOD = 7  # s
R_BEGIN = 8  # 1: Python had nothing to do at the first step, the run begins with its A and C
N_R = 9

STOP_BUDGET = 0.0  # R_N_MAX steps run
STOP_DUE = 1.0  # Python's work is due at the next step
STOP_BATTERY = 2.0  # the batteries are due to be discharged

DRIVE_NONE = 0.0
DRIVE_AIR = 1.0
DRIVE_WATER = 2.0

INNER_DT_S = 1.0 / 400.0  # the autopilot's inner step when the steps' times do not say
_EPS_S = 1e-9  # the schedules' tolerance on a step's time


def new_run_array() -> np.ndarray:
    """A run array: no step yet, the IMU never read."""
    R = np.zeros(N_R)
    R[R_LAST_NOW] = math.nan
    R[R_IMU_NEXT] = -math.inf
    return R


@kernel(aot="a1, f8 -> b1")
def imu_due(R: np.ndarray, t: float) -> bool:
    """The IMU's schedule (``sensors.suite``'s, term for term): due at ``t``? Advances it."""
    nxt = R[R_IMU_NEXT]
    period = R[R_IMU_PERIOD]
    if t + _EPS_S < nxt:
        return False
    nxt += period
    if nxt <= t + _EPS_S:  # fell behind by more than a period (or never read): re-anchor
        nxt = t + period
    R[R_IMU_NEXT] = nxt
    return True


@kernel
def inner_loops(R: np.ndarray, E: np.ndarray, AC: np.ndarray, AK: np.ndarray,
                WC: np.ndarray, WK: np.ndarray, SP: np.ndarray, u: np.ndarray,
                t: float) -> None:
    """The autopilot's inner loops at step time ``t`` from the estimate in ``E``: ``u``."""
    last = R[R_LAST_NOW]
    dt = INNER_DT_S if math.isnan(last) else t - last
    if not 1e-5 < dt < 0.1:
        dt = INNER_DT_S
    R[R_LAST_NOW] = t
    drive = R[R_DRIVE]
    if drive == DRIVE_AIR:
        roll, pitch, _ = euler_from_quat(E[E_Q], E[E_Q + 1], E[E_Q + 2], E[E_Q + 3])
        air_inner(AC, AK, roll, pitch, E[E_RATES], E[E_RATES + 1], E[E_RATES + 2],
                  -E[E_VEL_D], dt, u)
    elif drive == DRIVE_WATER:
        _, _, psi = euler_from_quat(E[E_Q], E[E_Q + 1], E[E_Q + 2], E[E_Q + 3])
        water_step(WC, WK, SP, psi, E[E_POS_D], E[E_VEL_N], E[E_VEL_E], dt, u)
    else:
        for i in range(u.shape[0]):
            u[i] = 0.0


@kernel
def sense(R: np.ndarray, x: np.ndarray, xdot: np.ndarray, imu_s: np.ndarray,
          imu_k: np.ndarray, noise: np.ndarray, imu: np.ndarray, E: np.ndarray,
          EK: np.ndarray, u: np.ndarray, dt: float, t: float, gravity: float) -> None:
    """A and C of a step at ``t`` with nothing due in Python: the IMU if due, the
    estimator's prediction with it, its finish (``Estimator.update`` without samples)."""
    if imu_due(R, t):
        imu_sample(imu_s, imu_k, noise, imu, x, xdot, gravity, t)
    E[E_TIME] = t
    estimator_predict(E, EK, imu, dt, t)
    estimator_finish(E, EK, u, dt, t)


@kernel(aot="a1, a1, a1, a1, a1, a1, a1, a1, a1, a1, a1, a1, a1, a1, a1, a1, a1, P, W -> i8")
def run_fast(R: np.ndarray, x: np.ndarray, xdot: np.ndarray, diag: np.ndarray,
             u: np.ndarray, clock: np.ndarray, imu_s: np.ndarray, imu_k: np.ndarray,
             noise: np.ndarray, imu: np.ndarray, E: np.ndarray, EK: np.ndarray,
             AC: np.ndarray, AK: np.ndarray, WC: np.ndarray, WK: np.ndarray,
             SP: np.ndarray, p: VehicleParams, w: WorldParams) -> int:
    """E of the tick's step, then A, C and E of each step after it, until the budget, a
    battery period or Python's next work (module docstring). Every array is written in
    place; ``imu`` is the estimator's IMU sample (``Estimator.imu``), ``noise`` holds the
    IMU's draws for at least ``R[R_N_MAX]`` samples. Returns the steps run."""
    n_max = int(R[R_N_MAX])
    dt = clock[C_DT]
    steps = 0
    stop = STOP_BUDGET
    if R[R_BEGIN] != 0.0:
        sense(R, x, xdot, imu_s, imu_k, noise, imu, E, EK, u, dt, clock[C_TIME], w.gravity)
    while True:
        inner_loops(R, E, AC, AK, WC, WK, SP, u, clock[C_TIME])
        battery = plant_step(x, xdot, diag, u, clock, p, w)
        steps += 1
        if battery:
            stop = STOP_BATTERY
            break
        if steps >= n_max:
            break
        t = clock[C_TIME]
        if t + _EPS_S >= R[R_DUE]:
            stop = STOP_DUE
            break
        sense(R, x, xdot, imu_s, imu_k, noise, imu, E, EK, u, dt, t, w.gravity)
    R[R_STEPS] = steps
    R[R_STOP] = stop
    return steps
