"""Fixed-step RK4 (400 Hz by default) with the input held over each step.

The quaternion is renormalised after every step; everything else is plain classical RK4.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.vehicle.dynamics import N_DIAG, evaluate_into
from firmware_sim.vehicle.kernels import kernel, prange
from firmware_sim.vehicle.state import N_STATE, QUAT

if TYPE_CHECKING:
    from firmware_sim.vehicle.params import VehicleParams
    from world.world import WorldParams


DEFAULT_RATE_HZ = 400.0


@kernel
def rk4_work() -> np.ndarray:
    """Scratch for ``rk4_into``: rows k1..k4, the intermediate state and the diagnostics."""
    return np.empty((6, N_STATE))


@kernel
def rk4_into(x: np.ndarray, u: np.ndarray, dt: float, p: VehicleParams, w: WorldParams,
             out: np.ndarray, work: np.ndarray) -> None:
    """``rk4_step`` written into ``out`` (not x), with ``work`` from ``rk4_work``: the same
    arithmetic as the array expressions it replaced, element by element."""
    k1, k2, k3, k4, xs = work[0], work[1], work[2], work[3], work[4]
    diag = work[5, :N_DIAG]
    evaluate_into(x, u, p, w, k1, diag)
    half = 0.5 * dt
    for i in range(N_STATE):
        xs[i] = x[i] + half * k1[i]
    evaluate_into(xs, u, p, w, k2, diag)
    for i in range(N_STATE):
        xs[i] = x[i] + half * k2[i]
    evaluate_into(xs, u, p, w, k3, diag)
    for i in range(N_STATE):
        xs[i] = x[i] + dt * k3[i]
    evaluate_into(xs, u, p, w, k4, diag)
    sixth = dt / 6.0
    for i in range(N_STATE):
        out[i] = x[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    norm2 = 0.0  # np.sum's order
    for i in range(4):
        norm2 += out[QUAT + i] * out[QUAT + i]
    norm = math.sqrt(norm2)
    for i in range(4):
        out[QUAT + i] = out[QUAT + i] / norm


@kernel(aot="a1, a1, f8, P, W -> a1")
def rk4_step(x: np.ndarray, u: np.ndarray, dt: float, p: VehicleParams, w: WorldParams
             ) -> np.ndarray:
    """One RK4 step of length dt (s) with input u held constant."""
    out = np.empty(N_STATE)
    rk4_into(x, u, dt, p, w, out, rk4_work())
    return out


@kernel(aot="a1, a1, f8, P, W -> UniTuple(a1, 3)")
def step_evaluate(x: np.ndarray, u: np.ndarray, dt: float, p: VehicleParams, w: WorldParams
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``rk4_step`` then ``evaluate`` at the new state: (x', ẋ(x', u), diagnostics), in one
    call from Python (what ``VehicleSim.step`` needs each step)."""
    out = np.empty(N_STATE)
    dx = np.empty(N_STATE)
    diag = np.empty(N_DIAG)
    rk4_into(x, u, dt, p, w, out, rk4_work())
    evaluate_into(out, u, p, w, dx, diag)
    return out, dx, diag


@kernel(aot="a1, a2, f8, P, W -> a2")
def simulate(x0: np.ndarray, inputs: np.ndarray, dt: float, p: VehicleParams, w: WorldParams
             ) -> np.ndarray:
    """Integrate from x0 with inputs[k] held over step k; returns (n + 1, N_STATE) states."""
    n = inputs.shape[0]
    out = np.empty((n + 1, N_STATE))
    out[0] = x0
    work = rk4_work()
    for k in range(n):
        rk4_into(out[k], inputs[k], dt, p, w, out[k + 1], work)
    return out


@kernel(aot="a1, a1, i8, f8, P, W -> a1")
def simulate_constant(x0: np.ndarray, u: np.ndarray, n: int, dt: float, p: VehicleParams,
                      w: WorldParams) -> np.ndarray:
    """Integrate n steps with a constant input; returns only the final state."""
    x = x0.copy()
    nxt = np.empty(N_STATE)
    work = rk4_work()
    for _ in range(n):
        rk4_into(x, u, dt, p, w, nxt, work)
        x, nxt = nxt, x
    return x


@kernel(parallel=True)
def step_batch(xs: np.ndarray, us: np.ndarray, n: int, dt: float, p: VehicleParams,
               w: WorldParams) -> np.ndarray:
    """Advance a batch of vehicles (rows of xs, inputs us) n RK4 steps each, in parallel."""
    out = np.empty_like(xs)
    for i in prange(xs.shape[0]):
        out[i] = simulate_constant(xs[i], us[i], n, dt, p, w)
    return out
