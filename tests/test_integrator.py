"""The fixed-step RK4 against scipy's adaptive DOP853 at rtol 1e-10."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from firmware_sim.vehicle.dynamics import derivative
from firmware_sim.vehicle.hydrostatics import floating_equilibrium
from firmware_sim.vehicle.integrator import simulate
from firmware_sim.vehicle.state import N_INPUT, POS, make_state
from world.world import open_water

RATE_HZ = 400.0
INPUT_HZ = 50.0  # inputs held for 20 ms, as from a radio link
DURATION_S = 10.0


def _inputs(fn) -> np.ndarray:
    """Per-RK4-step inputs from a function of time sampled at INPUT_HZ."""
    n = round(DURATION_S * RATE_HZ)
    hold = round(RATE_HZ / INPUT_HZ)
    u = np.empty((n, N_INPUT))
    for k in range(n):
        u[k] = fn((k // hold) * hold / RATE_HZ)
    return u


def _reference(x0: np.ndarray, inputs: np.ndarray, p, w) -> np.ndarray:
    """solve_ivp over each input-hold segment; returns the state at each segment end."""
    hold = round(RATE_HZ / INPUT_HZ)
    x = x0.copy()
    ends = []
    for k in range(0, inputs.shape[0], hold):
        u = inputs[k]
        t0, t1 = k / RATE_HZ, (k + hold) / RATE_HZ
        sol = solve_ivp(lambda _t, y, u=u: derivative(y, u, p, w), (t0, t1), x, method="DOP853",
                        rtol=1e-10, atol=1e-12)
        assert sol.success
        x = sol.y[:, -1]
        ends.append(x)
    return np.array(ends)


def _max_position_error(x0, inputs, p, w) -> float:
    rk4 = simulate(x0, inputs, 1.0 / RATE_HZ, p, w)
    hold = round(RATE_HZ / INPUT_HZ)
    ref = _reference(x0, inputs, p, w)
    err = rk4[hold::hold, POS:POS + 3] - ref[:, POS:POS + 3]
    return float(np.abs(err).max())


def test_aggressive_manoeuvre_matches_solve_ivp(params):
    w = open_water().compiled()  # high above deep water: nothing but air in reach

    def stick(t: float) -> np.ndarray:
        base = 0.72 + 0.15 * np.sin(1.3 * t)
        roll = 0.2 * np.sin(2.0 * np.pi * 0.7 * t)
        pitch = 0.10 * np.cos(2.0 * np.pi * 0.45 * t)
        yaw = 0.05 * np.sin(2.0 * np.pi * 0.3 * t)
        return np.array([base + pitch + yaw, base - roll - yaw, base - pitch + yaw,
                         base + roll - yaw, 0.0, 0.0, 0.0])

    x0 = make_state(position_ned=(0.0, 0.0, -200.0), rotor_speeds=(626.0,) * 4)
    inputs = _inputs(stick)
    rk4 = simulate(x0, inputs, 1.0 / RATE_HZ, params, w)
    assert np.abs(rk4[:, 10:13]).max() > 5.0  # rates over 5 rad/s: aggressive
    assert _max_position_error(x0, inputs, params, w) < 1e-3


def test_dive_matches_solve_ivp(params):
    w = open_water().compiled()
    eq = floating_equilibrium(params, 998.2)

    def sub(t: float) -> np.ndarray:
        heave = 1.0 if t < 6.5 else -0.2
        left = 0.8 if t > 2.0 else 0.0
        right = 0.8 if t < 6.0 else -0.3
        return np.array([0.0, 0.0, 0.0, 0.0, heave, left, right])

    x0 = make_state(position_ned=(0.0, 0.0, eq.centre_of_mass_depth_m))
    inputs = _inputs(sub)
    rk4 = simulate(x0, inputs, 1.0 / RATE_HZ, params, w)
    assert rk4[:, POS + 2].max() > 0.5  # went well under (the hull is 46 mm tall)
    assert _max_position_error(x0, inputs, params, w) < 1e-3


def test_rk4_converges_at_fourth_order(params):
    w = open_water().compiled()
    x0 = make_state(position_ned=(0.0, 0.0, -100.0), rates_body=(3.0, -2.0, 1.0),
                    rotor_speeds=(600.0, 650.0, 610.0, 640.0))
    u = np.array([0.7, 0.72, 0.69, 0.73, 0.0, 0.0, 0.0])
    errors = []
    fine = simulate(x0, np.tile(u, (3200, 1)), 1.0 / 3200.0, params, w)[-1]
    for n in (100, 200):
        coarse = simulate(x0, np.tile(u, (n, 1)), 1.0 / n, params, w)[-1]
        errors.append(np.abs(coarse[:3] - fine[:3]).max())
    assert 12.0 < errors[0] / errors[1] < 20.0  # 2⁴ = 16
