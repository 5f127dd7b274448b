"""Fixed-step RK4 (400 Hz by default) with the input held over each step.

The quaternion is renormalised after every step; everything else is plain classical RK4.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.vehicle.dynamics import derivative, evaluate
from firmware_sim.vehicle.kernels import kernel, prange
from firmware_sim.vehicle.state import N_STATE, QUAT

if TYPE_CHECKING:
    from firmware_sim.vehicle.params import VehicleParams
    from world.world import WorldParams

DEFAULT_RATE_HZ = 400.0


@kernel(aot="a1, a1, f8, P, W -> a1")
def rk4_step(x: np.ndarray, u: np.ndarray, dt: float, p: VehicleParams, w: WorldParams
             ) -> np.ndarray:
    """One RK4 step of length dt (s) with input u held constant."""
    k1 = derivative(x, u, p, w)
    k2 = derivative(x + 0.5 * dt * k1, u, p, w)
    k3 = derivative(x + 0.5 * dt * k2, u, p, w)
    k4 = derivative(x + dt * k3, u, p, w)
    # Typed: numpy's overloads make arithmetic on a Kernel's results Any to mypy.
    out: np.ndarray = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    q = out[QUAT:QUAT + 4]
    out[QUAT:QUAT + 4] = q / np.sqrt(np.sum(q * q))
    return out


@kernel(aot="a1, a1, f8, P, W -> UniTuple(a1, 3)")
def step_evaluate(x: np.ndarray, u: np.ndarray, dt: float, p: VehicleParams, w: WorldParams
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``rk4_step`` then ``evaluate`` at the new state: (x', ẋ(x', u), diagnostics), in one
    call from Python (what ``VehicleSim.step`` needs each step)."""
    out = rk4_step(x, u, dt, p, w)
    dx, diag = evaluate(out, u, p, w)
    return out, dx, diag


@kernel(aot="a1, a2, f8, P, W -> a2")
def simulate(x0: np.ndarray, inputs: np.ndarray, dt: float, p: VehicleParams, w: WorldParams
             ) -> np.ndarray:
    """Integrate from x0 with inputs[k] held over step k; returns (n + 1, N_STATE) states."""
    n = inputs.shape[0]
    out = np.empty((n + 1, N_STATE))
    out[0] = x0
    x = x0.copy()
    for k in range(n):
        x = rk4_step(x, inputs[k], dt, p, w)
        out[k + 1] = x
    return out


@kernel(aot="a1, a1, i8, f8, P, W -> a1")
def simulate_constant(x0: np.ndarray, u: np.ndarray, n: int, dt: float, p: VehicleParams,
                      w: WorldParams) -> np.ndarray:
    """Integrate n steps with a constant input; returns only the final state."""
    x = x0.copy()
    for _ in range(n):
        x = rk4_step(x, u, dt, p, w)
    return x


@kernel(parallel=True)
def step_batch(xs: np.ndarray, us: np.ndarray, n: int, dt: float, p: VehicleParams,
               w: WorldParams) -> np.ndarray:
    """Advance a batch of vehicles (rows of xs, inputs us) n RK4 steps each, in parallel."""
    out = np.empty_like(xs)
    for i in prange(xs.shape[0]):
        out[i] = simulate_constant(xs[i], us[i], n, dt, p, w)
    return out
