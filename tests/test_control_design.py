"""The autopilot design: trims, linear models, mixers, margins, and the gains flown on the
nonlinear model (rk4_step at 400 Hz), not on the linear one they were designed on."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from firmware_sim.control import lti
from firmware_sim.control.design import (
    CHANNELS,
    GM_REQUIRED_DB,
    PM_REQUIRED_DEG,
    AutopilotGains,
    channel_leak,
    design_gains,
    designed_loops,
    operating_models,
)
from firmware_sim.control.linearize import (
    E_ATT,
    E_RATE,
    N_ERROR,
    boxminus,
    boxplus,
    depth_trim,
    error_derivative,
    hover_trim,
    linearize,
    net_buoyancy,
)
from firmware_sim.control.mixer import (
    max_thrust,
    mix_air,
    mix_water,
    rotor_wrench,
    water_wrench,
)
from firmware_sim.control.pid import PidState, pid_update
from firmware_sim.reports.control_report import control_report, format_control_report
from firmware_sim.vehicle.hydro import thruster_layout
from firmware_sim.vehicle.integrator import rk4_step
from firmware_sim.vehicle.params import DEFAULT_PARAMS, replace
from firmware_sim.vehicle.rotation import quat_to_euler, quat_to_rotmat
from firmware_sim.vehicle.rotors import rotor_torques, total_thrust

DT = 1.0 / 400.0
DOCS = Path(__file__).resolve().parents[1] / "docs" / "control.md"


@pytest.fixture(scope="module")
def gains() -> AutopilotGains:
    return design_gains()


@pytest.fixture(scope="module")
def loops():
    return designed_loops()


# --- trims and linear models ----------------------------------------------------------------


def test_hover_trim_is_an_equilibrium(params, land_w):
    op = hover_trim(params, land_w)
    assert op.residual < 1e-9
    omega_h = math.sqrt(params.mass_kg * land_w.gravity / (4.0 * params.lift_constant))
    np.testing.assert_allclose(op.x[13:17], omega_h, rtol=1e-9)
    np.testing.assert_allclose(op.u[0:4] * params.rotor_speed_max_rad_s, omega_h, rtol=1e-9)
    assert op.x[2] == pytest.approx(-10.0)
    # the whole state is at rest, actuators included
    dz = error_derivative(op.x, np.zeros(N_ERROR), op.u, params, land_w)
    assert np.max(np.abs(dz)) < 1e-6


def test_depth_trim_cancels_net_buoyancy(params, water_w):
    op = depth_trim(params, water_w)
    assert op.residual < 1e-9
    assert op.x[2] == pytest.approx(1.0)
    assert op.x[17] == pytest.approx(net_buoyancy(params, water_w), rel=1e-9)
    assert 0.0 < op.u[4] < 1.0  # the heave motor can hold it
    assert op.u[5] == pytest.approx(0.0, abs=1e-12) and op.u[6] == pytest.approx(0.0, abs=1e-12)
    dz = error_derivative(op.x, np.zeros(N_ERROR), op.u, params, water_w)
    assert np.max(np.abs(dz)) < 1e-9


def test_error_state_chart_round_trips(params):
    x0 = hover_trim(params).x
    rng = np.random.default_rng(3)
    for _ in range(20):
        dz = rng.normal(scale=0.2, size=N_ERROR)
        np.testing.assert_allclose(boxminus(boxplus(x0, dz), x0), dz, atol=1e-12)


def test_linear_model_predicts_the_nonlinear_derivative(params, land_w):
    """A δz + B δu against f at a small perturbation: the Jacobians are right."""
    op = hover_trim(params, land_w)
    lin = linearize(op, params, land_w)
    rng = np.random.default_rng(7)
    dz = rng.normal(scale=1e-4, size=N_ERROR)
    du = np.concatenate([rng.normal(scale=1e-4, size=4), np.zeros(3)])
    exact = error_derivative(op.x, dz, op.u + du, params, land_w)
    np.testing.assert_allclose(lin.A @ dz + lin.B @ du, exact, atol=2e-6)
    # small-angle kinematics at zero rate: δθ̇ = δν
    np.testing.assert_allclose(lin.A[E_ATT : E_ATT + 3, E_RATE : E_RATE + 3], np.eye(3), atol=1e-8)


def _count_near(values: np.ndarray, target: float, tol: float = 1e-6) -> int:
    return int(np.sum(np.abs(values - target) < tol * max(1.0, abs(target))))


def test_hover_eigenvalues_are_physical(params):
    m = operating_models(params)
    ev = np.linalg.eigvals(m.air.linear.A)
    assert np.max(np.abs(ev.imag)) < 1e-9  # nothing oscillates in hover open loop
    ev = ev.real
    assert _count_near(ev, -1.0 / params.motor_time_constant_s) == 4  # the four motors
    assert _count_near(ev, -1.0 / params.thruster_time_constant_s) == 3  # thrusters (dry)
    assert _count_near(ev, -params.aero_drag_linear / params.mass_kg) == 3  # linear drag
    assert _count_near(ev, -params.aero_drag_angular / params.ixx) == 2  # roll, pitch damping
    assert _count_near(ev, -params.aero_drag_angular / params.izz) == 1  # yaw damping
    assert int(np.sum(np.abs(ev) < 1e-9)) == 6  # position (3) and attitude (3) integrators
    assert np.all(ev <= 1e-9)


def test_depth_hold_eigenvalues_are_physical(params, water_w):
    m = operating_models(params)
    ev = np.linalg.eigvals(m.water.linear.A)
    p = params
    assert _count_near(ev.real, -1.0 / p.motor_time_constant_s) == 4
    assert _count_near(ev.real, -1.0 / p.thruster_time_constant_s) == 3
    assert _count_near(ev.real, -p.damping_linear_z / (p.mass_kg + p.added_mass_z_kg)) == 1
    assert _count_near(ev.real, -p.damping_linear_x / (p.mass_kg + p.added_mass_x_kg)) == 1
    assert _count_near(ev.real, -p.damping_linear_y / (p.mass_kg + p.added_mass_y_kg)) == 1
    assert _count_near(ev.real, -p.damping_angular_linear / (p.izz + p.added_inertia_z)) == 1
    # roll and pitch: the buoyancy pendulum, ω² = ρ g V h / (I + I_A)
    k = water_w.fluid_density * water_w.gravity * p.hull_volume_m3 * p.buoyancy_centre_height_m
    expected = np.concatenate(
        [
            np.roots([j, p.damping_angular_linear, k])
            for j in (p.ixx + p.added_inertia_x, p.iyy + p.added_inertia_y)
        ]
    )
    pend = ev[np.abs(ev.imag) > 1e-6]
    assert pend.size == 4
    for e in pend:
        assert np.min(np.abs(expected - e)) < 1e-6 * abs(e)
    assert int(np.sum(np.abs(ev) < 1e-9)) == 4  # position (3) and heading
    assert np.all(ev.real <= 1e-9)


def test_channels_are_exact_subsystems():
    m = operating_models()
    for ch in CHANNELS:
        model = m.air if ch.regime == "air" else m.water
        assert channel_leak(model, ch) < 1e-9, ch.name


def test_channel_plants_match_first_principles(loops, params):
    """Roll rate per N m: 1/(I s) behind the motor lag (delay Padé aside)."""
    _, d = loops["roll_rate"]
    w = np.array([3.0, 30.0])
    tau = params.motor_time_constant_s
    expected = 1.0 / ((tau * 1j * w + 1.0) * (params.ixx * 1j * w + params.aero_drag_angular))
    delay = np.exp(-1j * w * 0.5 * DT)
    got = lti.frequency_response(d.plant, w)
    np.testing.assert_allclose(got, expected * delay, rtol=1e-3)


# --- mixers ---------------------------------------------------------------------------------


def test_air_mixer_round_trips_through_the_physics(params):
    rng = np.random.default_rng(11)
    hover = params.mass_kg * 9.80665
    for _ in range(50):
        thrust = hover * rng.uniform(0.6, 1.4)
        torque = rng.uniform(-1, 1, 3) * np.array([0.05, 0.05, 0.03])
        u = mix_air(thrust, torque, params)
        assert np.all((u >= 0.0) & (u <= 1.0))
        omega = u * params.rotor_speed_max_rad_s
        # physics: eqs. 12-16 as the simulator computes them (in air, steady rotors)
        tau = rotor_torques(omega, np.zeros(4), np.ones(4), params)
        assert total_thrust(omega, params) == pytest.approx(thrust, rel=1e-9)
        np.testing.assert_allclose(tau, torque, atol=1e-12)
        np.testing.assert_allclose(rotor_wrench(omega, params), np.r_[thrust, torque], atol=1e-9)


def test_air_mixer_yaw_sign_follows_rotor_spin(params):
    flipped = replace(params, rotor_spin_13=-params.rotor_spin_13)
    for p in (params, flipped):
        u = mix_air(4.0, np.array([0.0, 0.0, 0.02]), p)
        tau = rotor_torques(u * p.rotor_speed_max_rad_s, np.zeros(4), np.ones(4), p)
        assert tau[2] == pytest.approx(0.02, rel=1e-9)


def test_air_mixer_saturation_keeps_roll_and_pitch(params):
    torque = np.array([0.15, -0.1, 1.0])  # yaw far beyond what the rotors can give
    u = mix_air(params.mass_kg * 9.80665, torque, params)
    assert np.all((u >= 0.0) & (u <= 1.0))
    got = rotor_wrench(u * params.rotor_speed_max_rad_s, params)
    np.testing.assert_allclose(got[1:3], torque[0:2], rtol=1e-9)
    assert 0.0 < got[3] < torque[2]
    # asking for more than the maximum thrust gives the maximum thrust
    u = mix_air(2.0 * max_thrust(params), np.zeros(3), params)
    np.testing.assert_allclose(u, 1.0)


def test_water_mixer_round_trips_through_the_thruster_geometry(params):
    pos, axis = thruster_layout(params)
    rng = np.random.default_rng(5)
    f_max = params.rear_thrust_max_n
    for _ in range(50):
        heave = rng.uniform(-0.7, 0.7)
        surge = rng.uniform(-0.5, 0.5) * f_max
        yaw = rng.uniform(-0.5, 0.5) * f_max * params.rear_thruster_y_m
        u = mix_water(heave, surge, yaw, params)
        f = u * np.array([params.heave_thrust_max_n, f_max, f_max])
        force = sum(f[i] * axis[i] for i in range(3))
        moment = sum(np.cross(pos[i], f[i] * axis[i]) for i in range(3))
        assert force[2] == pytest.approx(heave) and force[0] == pytest.approx(surge)
        assert moment[2] == pytest.approx(yaw)
        np.testing.assert_allclose(water_wrench(f, params), [heave, surge, yaw], atol=1e-12)


def test_water_mixer_gives_yaw_priority(params):
    f_max = params.rear_thrust_max_n
    yaw = 0.5 * f_max * params.rear_thruster_y_m * 2.0  # half the differential authority
    u = mix_water(0.0, 10.0, yaw, params)  # surge far beyond the motors
    f = u * np.array([params.heave_thrust_max_n, f_max, f_max])
    assert water_wrench(f, params)[2] == pytest.approx(yaw)
    assert np.all(np.abs(u[1:]) <= 1.0 + 1e-12)


# --- the design -----------------------------------------------------------------------------


def test_every_loop_is_stable_with_margins(gains):
    for g in gains.loops():
        a = g.analysis
        assert a.stable, g.name
        assert a.gain_margin_db is None or a.gain_margin_db > GM_REQUIRED_DB, g.name
        assert a.phase_margin_deg is not None and a.phase_margin_deg > PM_REQUIRED_DEG, g.name
        assert a.margins_ok
        assert g.kp > 0.0 and g.ki >= 0.0 and g.kd >= 0.0, g.name
        assert 0.0 < a.rise_time_s < a.settling_time_s, g.name
        for placed in a.placed_poles:  # the targets are met exactly
            assert min(abs(np.array(a.closed_loop_poles) - placed)) < 1e-6 * abs(placed)
        if g.target.method == "crossover":
            assert a.gain_crossover_rad_s == pytest.approx(g.target.omega_rad_s, rel=1e-3)


def test_cascades_are_separated_in_bandwidth(gains):
    """Inner loops cross over 2.5x or more above the loop around them."""
    pairs = [
        ("roll_rate", "roll_angle"),
        ("roll_angle", "velocity_right"),
        ("velocity_right", "position_right"),
        ("pitch_rate", "pitch_angle"),
        ("yaw_rate", "yaw_angle"),
        ("climb_rate", "altitude"),
    ]
    for inner, outer in pairs:
        wi = getattr(gains, inner).analysis.gain_crossover_rad_s
        wo = getattr(gains, outer).analysis.gain_crossover_rad_s
        assert wi > 2.5 * wo, (inner, outer, wi, wo)


def test_margins_agree_with_a_direct_nyquist_check(loops):
    """Raising the loop gain by the gain margin puts a closed-loop pole on the axis."""
    _, d = loops["roll_rate"]
    gm = d.analysis.gain_margin_db
    k = 10 ** (gm / 20.0)
    for factor, stable in ((0.95 * k, True), (1.05 * k, False)):
        t = dataclasses.replace(
            d.terms, kp=d.terms.kp * factor, ki=d.terms.ki * factor, kd=d.terms.kd * factor
        )
        closed = lti.close_loop(d.plant, d.plant.C[0], t)
        assert bool(np.all(np.linalg.eigvals(closed.A).real < 0.0)) is stable


def test_design_is_deterministic_and_cached():
    p = replace(DEFAULT_PARAMS, mass_kg=0.47)  # not designed yet in this session
    first = design_gains(p)
    assert design_gains(p) is first
    design_gains.cache_clear()
    again = design_gains(p)
    assert again == first
    assert again.roll_rate.kp != design_gains().roll_rate.kp  # it depends on the vehicle


def test_design_follows_the_medium():
    from world.fluids import fluid
    from world.world import World

    sea = design_gains(DEFAULT_PARAMS, World(fluid=fluid("sea")))
    fresh = design_gains()
    assert sea.net_buoyancy_n > fresh.net_buoyancy_n
    assert sea.depth.feedforward == pytest.approx(sea.net_buoyancy_n, rel=1e-9)
    assert all(g.analysis.margins_ok for g in sea.loops())


def test_transfer_functions_are_clean(loops):
    """Minimal TFs, accepted by scipy without BadCoefficients (warnings are errors here),
    with the same frequency response as the state space."""
    w = np.logspace(-2, 3, 50)
    for _, d in loops.values():
        for sys in (d.plant, d.closed):
            tf = lti.transfer_function(sys)
            _, h = signal.freqresp(tf, w)
            np.testing.assert_allclose(h, lti.frequency_response(sys, w), rtol=1e-6)


# --- the discrete PID -----------------------------------------------------------------------


def test_pid_does_not_wind_up(gains):
    g = gains.depth
    state = PidState(0.0, 1.0, 1.0)
    for _ in range(4000):  # 10 s asking for 10 m more depth than the motor can give quickly
        u, state = pid_update(g, state, 11.0, 1.0, DT)
        assert g.output_min <= u <= g.output_max
    assert state.integral == 0.0  # held: every step was saturated in the error's direction
    # unsaturated, it integrates, and never past its limit
    state = PidState(0.0, 1.0, 1.0)
    for _ in range(40000):
        u, state = pid_update(g, state, 1.01, 1.0, DT)
    assert 0.0 < state.integral <= g.integrator_limit + 1e-12


def test_pid_first_update_does_not_kick(gains):
    u, _ = pid_update(gains.roll_rate, PidState(), 0.3, 0.3, DT)
    assert u == pytest.approx(0.0, abs=1e-12)


# --- the nonlinear model flown with the gains ----------------------------------------------


def _linear_step(loops, name: str, t: np.ndarray) -> np.ndarray:
    _, d = loops[name]
    sys = d.closed
    _, y = signal.step(signal.StateSpace(sys.A, sys.B, sys.C[:1], sys.D[:1]), T=t)
    return y


def _metrics(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(overshoot %, rise time 10-90 % s) of a normalised step response."""

    def first(level: float) -> float:
        i = int(np.argmax(y >= level))
        return float(np.interp(level, y[i - 1 : i + 1], t[i - 1 : i + 1]))

    return max(0.0, float(np.max(y)) - 1.0) * 100.0, first(0.9) - first(0.1)


def _fly_air(g: AutopilotGains, refs: dict[str, float], seconds: float, p, w) -> np.ndarray:
    """Hover trim, then step the references; the cascade at 400 Hz around rk4_step.

    Rows: t, φ, θ, ψ (rad), altitude (m)."""
    m = operating_models(p)
    x = np.array(m.hover.x)
    alt0 = -x[2]
    ref = {"roll": 0.0, "pitch": 0.0, "yaw": 0.0, "altitude": alt0} | refs
    # the loops start at the trim, as a running autopilot would be
    st = {
        name: PidState(0.0, 0.0, 0.0)
        for name in (
            "roll_angle",
            "pitch_angle",
            "yaw_angle",
            "roll_rate",
            "pitch_rate",
            "yaw_rate",
            "climb_rate",
        )
    }
    st["altitude"] = PidState(0.0, alt0, alt0)

    def run(name: str, r: float, y: float, ff: float | None = None) -> float:
        u, st[name] = pid_update(getattr(g, name), st[name], r, y, DT, ff)
        return u

    rows = []
    for k in range(round(seconds / DT)):
        eul = quat_to_euler(x[3:7])
        v_world = quat_to_rotmat(x[3:7]) @ x[7:10]
        rates = [
            run("roll_angle", ref["roll"], eul[0]),
            run("pitch_angle", ref["pitch"], eul[1]),
            run("yaw_angle", ref["yaw"], eul[2]),
        ]
        torque = np.array(
            [
                run("roll_rate", rates[0], x[10]),
                run("pitch_rate", rates[1], x[11]),
                run("yaw_rate", rates[2], x[12]),
            ]
        )
        climb = run("altitude", ref["altitude"], -x[2])
        thrust = run("climb_rate", climb, -v_world[2])
        thrust /= math.cos(eul[0]) * math.cos(eul[1])  # tilt compensation of the collective
        u = np.zeros(7)
        u[0:4] = mix_air(thrust, torque, p)
        x = rk4_step(x, u, DT, p, w)
        e = quat_to_euler(x[3:7])
        rows.append(((k + 1) * DT, e[0], e[1], e[2], -x[2]))
    return np.array(rows)


def _fly_water(
    g: AutopilotGains, depth_ref: float, heading_ref: float, seconds: float, p, w
) -> np.ndarray:
    """Depth-hold trim, then step depth and heading. Rows: t, depth (m), ψ (rad), u (m/s)."""
    m = operating_models(p)
    x = np.array(m.dive.x)
    st = {
        "depth": PidState(0.0, x[2], x[2]),
        "heading": PidState(0.0, 0.0, 0.0),
        "surge": PidState(0.0, 0.0, 0.0),
    }
    rows = []
    for k in range(round(seconds / DT)):
        psi = quat_to_euler(x[3:7])[2]
        heave, st["depth"] = pid_update(g.depth, st["depth"], depth_ref, x[2], DT)
        yaw, st["heading"] = pid_update(g.heading, st["heading"], heading_ref, psi, DT)
        surge, st["surge"] = pid_update(g.surge, st["surge"], 0.0, x[7], DT)
        u = np.zeros(7)
        u[4:7] = mix_water(heave, surge, yaw, p)
        x = rk4_step(x, u, DT, p, w)
        rows.append(((k + 1) * DT, x[2], quat_to_euler(x[3:7])[2], x[7]))
    return np.array(rows)


def test_roll_step_on_the_nonlinear_model(gains, loops, params, land_w):
    step = math.radians(10.0)
    r = _fly_air(gains, {"roll": step}, 2.0, params, land_w)
    t, y = r[:, 0], r[:, 1] / step
    lin = _linear_step(loops, "roll_angle", t)
    os_nl, rise_nl = _metrics(t, y)
    a = gains.roll_angle.analysis
    assert abs(os_nl - a.overshoot_pct) < 3.0
    assert rise_nl == pytest.approx(a.rise_time_s, rel=0.1)
    assert np.max(np.abs(y - lin)) < 0.05  # the whole response, not just two numbers
    assert abs(y[-1] - 1.0) < 0.01  # settled
    assert np.max(np.abs(r[:, 4] - 10.0)) < 0.02  # altitude held through the tilt
    assert np.max(np.abs(r[:, 2:4])) < math.radians(0.5)  # pitch and yaw undisturbed


def test_yaw_and_altitude_steps_on_the_nonlinear_model(gains, loops, params, land_w):
    r = _fly_air(gains, {"yaw": math.radians(20.0), "altitude": 10.5}, 6.0, params, land_w)
    t = r[:, 0]
    for col, amp, start, name in (
        (3, math.radians(20.0), 0.0, "yaw_angle"),
        (4, 0.5, 10.0, "altitude"),
    ):
        y = (r[:, col] - start) / amp
        os_nl, rise_nl = _metrics(t, y)
        a = getattr(gains, name).analysis
        assert abs(os_nl - a.overshoot_pct) < 3.0, name
        assert rise_nl == pytest.approx(a.rise_time_s, rel=0.1), name
        assert np.max(np.abs(y - _linear_step(loops, name, t))) < 0.05, name
        assert abs(y[-1] - 1.0) < 0.02, name


def test_depth_step_on_the_nonlinear_model(gains, params, water_w):
    """0.5 m deeper: the heave motor saturates (0.8 N against 0.42 N of buoyancy), so this is
    a large-signal check: it must settle, without wind-up overshoot."""
    r = _fly_water(gains, 1.5, 0.0, 16.0, params, water_w)
    y = (r[:, 1] - 1.0) / 0.5
    assert np.max(y) < 1.10
    late = r[:, 0] > 13.0
    assert np.max(np.abs(y[late] - 1.0)) < 0.02
    assert np.max(np.abs(r[:, 2])) < math.radians(0.5)  # heading held


def test_small_depth_step_matches_the_linear_design(gains, loops, params, water_w):
    r = _fly_water(gains, 1.05, 0.0, 10.0, params, water_w)
    t, y = r[:, 0], (r[:, 1] - 1.0) / 0.05
    os_nl, rise_nl = _metrics(t, y)
    a = gains.depth.analysis
    assert abs(os_nl - a.overshoot_pct) < 3.0
    assert rise_nl == pytest.approx(a.rise_time_s, rel=0.1)
    assert np.max(np.abs(y - _linear_step(loops, "depth", t))) < 0.05


def test_heading_step_on_the_nonlinear_model(gains, loops, params, water_w):
    step = math.radians(30.0)
    r = _fly_water(gains, 1.0, step, 10.0, params, water_w)
    t, y = r[:, 0], r[:, 2] / step
    os_nl, rise_nl = _metrics(t, y)
    a = gains.heading.analysis
    assert abs(os_nl - a.overshoot_pct) < 3.0
    assert rise_nl == pytest.approx(a.rise_time_s, rel=0.1)
    assert np.max(np.abs(y[t > 8.0] - 1.0)) < 0.02  # settled
    assert np.max(np.abs(r[:, 1] - 1.0)) < 0.01  # depth held
    assert np.max(np.abs(r[:, 3])) < 0.02  # surge held near zero


# --- the report -----------------------------------------------------------------------------


def _documented_keys() -> list[str]:
    """Dotted key paths listed in docs/control.md's "Report keys" section."""
    text = DOCS.read_text(encoding="utf-8")
    section = text.split("## Report keys", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^- `([A-Za-z0-9_<>.]+)`", section, flags=re.MULTILINE)


# Report nodes whose keys are names (loops, channels, ...), written <placeholder> in the docs.
_MAPS = {
    "operating_points": "<name>",
    "channels": "<channel>",
    "channels.<channel>.plants": "<loop>",
    "loops": "<loop>",
}


def _report_keys(node, prefix: str = "") -> set[str]:
    if not isinstance(node, dict):
        return {prefix}
    keys: set[str] = set()
    for k, v in node.items():
        name = _MAPS.get(prefix, k) if prefix in _MAPS else k
        keys |= _report_keys(v, f"{prefix}.{name}" if prefix else name)
    return keys


def _resolve(node, parts: list[str]) -> list:
    if not parts:
        return [node]
    head, rest = parts[0], parts[1:]
    if head.startswith("<"):
        assert isinstance(node, dict) and node, head
        return [v for child in node.values() for v in _resolve(child, rest)]
    assert isinstance(node, dict) and head in node, head
    return _resolve(node[head], rest)


def test_report_is_json_and_has_every_documented_key(gains):
    report = control_report()
    text = json.dumps(report, allow_nan=False)
    again = json.loads(text)
    keys = _documented_keys()
    assert len(keys) > 40
    for key in keys:
        _resolve(again, key.split("."))
    assert _report_keys(again) == set(keys)  # and nothing undocumented
    assert set(again["loops"]) == {g.name for g in gains.loops()}
    assert set(again["operating_points"]) == {"hover", "depth_hold"}
    assert again["all_margins_ok"] is True


def test_report_text_lists_every_loop(gains):
    text = format_control_report(control_report())
    for g in gains.loops():
        assert g.name in text
    assert "eigenvalues" in text and "PM" in text
