"""Physics invariants of the vehicle model: equilibria, conservation, signs, symmetry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.vehicle.dynamics import derivative, evaluate
from firmware_sim.vehicle.hydrostatics import floating_equilibrium, neutral_heave_thrust_n
from firmware_sim.vehicle.integrator import rk4_step, simulate_constant
from firmware_sim.vehicle.params import replace
from firmware_sim.vehicle.rotation import quat_to_euler, quat_to_rotmat
from firmware_sim.vehicle.state import POS, QUAT, RATE, ROTOR, THRUST, VEL, make_input, make_state
from world.world import GRAVITY_M_S2, dry_land

DT = 1.0 / 400.0


def hover_speed(p) -> float:
    return math.sqrt(p.mass_kg * GRAVITY_M_S2 / (4.0 * p.lift_constant))


def test_hover_equilibrium(params, land_w):
    wh = hover_speed(params)
    x = make_state(position_ned=(0.0, 0.0, -10.0), rotor_speeds=(wh,) * 4)
    u = make_input(rotors=(wh / params.rotor_speed_max_rad_s,) * 4)
    dx = derivative(x, u, params, land_w)
    np.testing.assert_allclose(dx, 0.0, atol=1e-12)
    # ... and it stays there.
    x_end = simulate_constant(x, u, 4000, DT, params, land_w)
    np.testing.assert_allclose(x_end[POS:POS + 3], x[POS:POS + 3], atol=1e-9)


def test_free_fall_without_drag(params):
    p = replace(params, aero_drag_linear=0.0, aero_drag_angular=0.0)
    w = dry_land().compiled()
    x = make_state(position_ned=(0.0, 0.0, -100.0))
    x_end = simulate_constant(x, make_input(), 800, DT, p, w)
    t = 800 * DT
    assert x_end[POS + 2] == pytest.approx(-100.0 + 0.5 * GRAVITY_M_S2 * t * t, abs=1e-9)
    assert x_end[VEL + 2] == pytest.approx(GRAVITY_M_S2 * t, abs=1e-9)


def test_energy_is_conserved_with_drag_off(params):
    p = replace(params, aero_drag_linear=0.0, aero_drag_angular=0.0)
    w = dry_land().compiled()
    x = make_state(position_ned=(0.0, 0.0, -500.0), euler_rad=(0.3, -0.2, 1.0),
                   velocity_body=(2.0, 1.0, -3.0), rates_body=(3.0, -2.0, 1.5))
    inertia = np.array([p.ixx, p.iyy, p.izz])

    def energy(s: np.ndarray) -> float:
        v, nu = s[VEL:VEL + 3], s[RATE:RATE + 3]
        return (0.5 * p.mass_kg * v @ v + 0.5 * nu @ (inertia * nu)
                - p.mass_kg * GRAVITY_M_S2 * s[POS + 2])

    e0 = energy(x)
    for _ in range(20):
        x = simulate_constant(x, make_input(), 100, DT, p, w)
        assert energy(x) == pytest.approx(e0, rel=1e-9)
    assert np.linalg.norm(x[RATE:RATE + 3]) > 1.0  # it really was tumbling


@pytest.mark.parametrize("spin", [1.0, -1.0])
def test_yaw_torque_sign(params, land_w, spin):
    """Rotors spinning clockwise (seen from above) twist the body anticlockwise."""
    p = replace(params, rotor_spin_13=spin)
    wh = hover_speed(p)
    x = make_state(position_ned=(0.0, 0.0, -10.0), rotor_speeds=(wh * 1.1, wh, wh * 1.1, wh))
    u = make_input(rotors=(wh * 1.1 / p.rotor_speed_max_rad_s, wh / p.rotor_speed_max_rad_s) * 2)
    r_dot = derivative(x, u, p, land_w)[RATE + 2]
    # FRD yaw is positive clockwise seen from above: the reaction is opposite to the spin.
    assert np.sign(r_dot) == -spin
    expected = -spin * 2 * p.drag_constant * ((1.1 * wh) ** 2 - wh ** 2) / p.izz
    assert r_dot == pytest.approx(expected, rel=1e-9)


def test_roll_and_pitch_torque_signs(params, land_w):
    wh = hover_speed(params)
    frac = wh / params.rotor_speed_max_rad_s

    def rates(speeds):
        x = make_state(position_ned=(0.0, 0.0, -10.0), rotor_speeds=speeds)
        u = make_input(rotors=tuple(s / params.rotor_speed_max_rad_s for s in speeds))
        return derivative(x, u, params, land_w)[RATE:RATE + 3]

    assert frac < 1.0
    # Left rotor (4) faster: rolls right (positive p). Front rotor (1) faster: nose up (+q).
    assert rates((wh, wh, wh, wh * 1.05))[0] > 0.0
    assert rates((wh * 1.05, wh, wh, wh))[1] > 0.0
    assert rates((wh, wh * 1.05, wh, wh))[0] < 0.0


@pytest.mark.parametrize("water", ["fresh", "sea", "brackish"])
def test_floating_equilibrium_matches_closed_form(params, water):
    from firmware_sim.scenarios import drop_onto_water
    from world.fluids import fluid
    from world.world import World

    world = World(fluid=fluid(water))
    summary = drop_onto_water(params, world, height_m=0.5, duration_s=20.0)
    final = summary.telemetry.states[-1]
    eq = floating_equilibrium(params, world.fluid.density_kg_m3)
    assert final[POS + 2] == pytest.approx(eq.centre_of_mass_depth_m, abs=2e-4)
    assert np.abs(final[VEL:VEL + 3]).max() < 1e-3
    assert summary.telemetry.immersion[-1] == pytest.approx(eq.immersed_fraction, abs=1e-3)
    euler = quat_to_euler(final[QUAT:QUAT + 4])
    assert abs(euler[0]) < 1e-6 and abs(euler[1]) < 1e-6  # floats upright
    assert eq.freeboard_m > 0.005  # the documented freeboard (docs/vehicle.md): 8.1 mm fresh


def test_neutral_buoyancy_holds_depth(params, water_w):
    neutral = neutral_heave_thrust_n(params, 998.2)
    x = make_state(position_ned=(0.0, 0.0, 2.0), thrusts=(neutral, 0.0, 0.0))
    u = make_input(heave=neutral / params.heave_thrust_max_n)
    assert abs(derivative(x, u, params, water_w)[VEL + 2]) < 1e-12
    x_end = simulate_constant(x, u, 4000, DT, params, water_w)
    assert x_end[POS + 2] == pytest.approx(2.0, abs=1e-6)
    # Less thrust than neutral: it rises; more: it sinks.
    weaker = make_input(heave=0.8 * neutral / params.heave_thrust_max_n)
    stronger = make_input(heave=1.2 * neutral / params.heave_thrust_max_n)
    assert simulate_constant(x, weaker, 400, DT, params, water_w)[POS + 2] < 2.0 - 1e-3
    assert simulate_constant(x, stronger, 400, DT, params, water_w)[POS + 2] > 2.0 + 1e-3


def test_buoyancy_rights_the_vehicle_under_water(params, water_w):
    neutral = neutral_heave_thrust_n(params, 998.2)
    x = make_state(position_ned=(0.0, 0.0, 2.0), euler_rad=(0.4, -0.3, 0.0),
                   thrusts=(neutral, 0.0, 0.0))
    u = make_input(heave=neutral / params.heave_thrust_max_n)
    x_end = simulate_constant(x, u, 8000, DT, params, water_w)
    euler = quat_to_euler(x_end[QUAT:QUAT + 4])
    assert abs(euler[0]) < 0.01 and abs(euler[1]) < 0.01


def _mirror_y(x: np.ndarray) -> np.ndarray:
    """Reflect a state in the world and body x-z planes (y -> -y)."""
    m = x.copy()
    m[POS + 1] *= -1.0
    w, qx, qy, qz = x[QUAT:QUAT + 4]
    m[QUAT:QUAT + 4] = (w, -qx, qy, -qz)  # (φ, θ, ψ) -> (-φ, θ, -ψ)
    m[VEL + 1] *= -1.0
    m[RATE] *= -1.0
    m[RATE + 2] *= -1.0
    m[ROTOR + 1], m[ROTOR + 3] = x[ROTOR + 3], x[ROTOR + 1]
    m[THRUST + 1], m[THRUST + 2] = x[THRUST + 2], x[THRUST + 1]
    return m


def test_aquatic_turns_are_mirror_images(params, water_w):
    neutral = neutral_heave_thrust_n(params, 998.2)
    x = make_state(position_ned=(0.0, 0.0, 1.0), thrusts=(neutral, 0.0, 0.0))
    heave = neutral / params.heave_thrust_max_n
    left = simulate_constant(x, make_input(heave=heave, rear_left=0.9, rear_right=0.2), 2400,
                             DT, params, water_w)
    right = simulate_constant(x, make_input(heave=heave, rear_left=0.2, rear_right=0.9), 2400,
                              DT, params, water_w)
    assert abs(left[POS + 1]) > 0.1  # it did turn
    np.testing.assert_allclose(_mirror_y(left), right, atol=1e-9)


def test_aerial_responses_are_mirror_images(params, land_w):
    """A roll one way by the vehicle equals the mirrored roll by its mirror twin (whose rotors
    spin the other way, as reflection demands)."""
    twin = replace(params, rotor_spin_13=-params.rotor_spin_13)
    wh = hover_speed(params) / params.rotor_speed_max_rad_s
    x = make_state(position_ned=(0.0, 0.0, -50.0), rotor_speeds=(hover_speed(params),) * 4)
    u = make_input(rotors=(wh * 1.02, wh * 0.97, wh * 1.01, wh * 1.04))
    u_mirror = make_input(rotors=(wh * 1.02, wh * 1.04, wh * 1.01, wh * 0.97))
    a = simulate_constant(x, u, 800, DT, params, land_w)
    b = simulate_constant(_mirror_y(x), u_mirror, 800, DT, twin, land_w)
    assert abs(a[POS + 1]) > 0.05
    np.testing.assert_allclose(_mirror_y(a), b, atol=1e-9)


def test_no_jumps_across_the_surface(params, water_w):
    """Sweep the vehicle through the surface: the derivative changes smoothly."""
    wh = hover_speed(params)
    u = make_input(rotors=(0.6,) * 4, heave=0.5, rear_left=0.5, rear_right=0.5)
    depths = np.linspace(-0.25, 0.25, 5001)
    rows = []
    for z in depths:
        x = make_state(position_ned=(0.0, 0.0, z), euler_rad=(0.1, 0.05, 0.0),
                       velocity_body=(0.3, 0.0, 0.5), rotor_speeds=(wh,) * 4,
                       thrusts=(0.4, 0.2, 0.2))
        rows.append(derivative(x, u, params, water_w))
    dx = np.array(rows)
    step = np.abs(np.diff(dx, axis=0)).max(axis=0)
    # 0.1 mm of depth never changes an acceleration by more than 0.05 m/s² or rad/s².
    assert step[VEL:RATE + 3].max() < 0.05


def test_rotors_and_thrusters_only_work_in_their_medium(params, water_w):
    wh = hover_speed(params)
    full = make_input(rotors=(wh / params.rotor_speed_max_rad_s,) * 4, heave=1.0)
    deep = make_state(position_ned=(0.0, 0.0, 1.0), rotor_speeds=(wh,) * 4,
                      thrusts=(params.heave_thrust_max_n, 0.0, 0.0))
    _, diag = evaluate(deep, full, params, water_w)
    assert np.all(diag[1:5] == 0.0)  # no aerial thrust under water
    high = make_state(position_ned=(0.0, 0.0, -5.0), rotor_speeds=(wh,) * 4,
                      thrusts=(params.heave_thrust_max_n, 0.0, 0.0))
    dx_high = derivative(high, full, params, water_w)
    assert np.all(evaluate(high, full, params, water_w)[1][5:8] == 0.0)
    assert abs(dx_high[VEL + 2]) < 1e-9  # hover thrust balances weight; the heave motor adds 0


def test_stands_on_land_without_sinking_and_friction_stops_it(params, river):
    w = river.compiled()
    x = make_state(position_ned=(0.0, 0.0, -params.gear_height_m - 0.01),
                   velocity_body=(1.0, 0.0, 0.0))
    x_end = simulate_constant(x, make_input(), 4000, DT, params, w)
    sink = x_end[POS + 2] - (-params.gear_height_m)
    assert 0.0 < sink < 1e-3  # feet compress under 1 mm
    assert np.abs(x_end[VEL:VEL + 3]).max() < 1e-3
    assert x_end[POS] < 0.3  # slid a few centimetres at most
    _, diag = evaluate(x_end, make_input(), params, w)
    assert diag[12] == pytest.approx(params.mass_kg * GRAVITY_M_S2, rel=1e-3)


def test_landing_medium_is_decided_by_position(params, river):
    from firmware_sim.scenarios import run
    from protocols.vocabulary import Medium

    idle = make_input()
    on_land = run(make_state(position_ned=(0.0, 0.0, -1.0)), lambda _t: idle, 4.0, params, river)
    on_water = run(make_state(position_ned=(30.0, 0.0, -1.0)), lambda _t: idle, 8.0, params,
                   river)
    assert on_land.medium[-1] is Medium.GROUND
    assert on_water.medium[-1] is Medium.SURFACE


def test_bridge_pier_is_solid(params, river):
    w = river.compiled()
    neutral = neutral_heave_thrust_n(params, 998.2)
    # Submerged, swimming east straight at the pier at (30, 20).
    x = make_state(position_ned=(30.0, 18.0, 1.0), velocity_body=(0.0, 0.0, 0.0),
                   euler_rad=(0.0, 0.0, math.pi / 2), thrusts=(neutral, 0.3, 0.3))
    u = make_input(heave=neutral / params.heave_thrust_max_n, rear_left=1.0, rear_right=1.0)
    closest = 1e9
    for _ in range(4000):
        x = rk4_step(x, u, DT, params, w)
        closest = min(closest, math.hypot(x[0] - 30.0, x[1] - 20.0))
    touching = 0.6 + params.collision_radius_m
    assert touching - 0.01 < closest < touching + 0.05  # reached the pier, did not go through


def test_quaternion_stays_unit_and_attitude_consistent(params, land_w):
    x = make_state(position_ned=(0.0, 0.0, -100.0), rates_body=(4.0, -3.0, 2.0))
    x_end = simulate_constant(x, make_input(), 4000, DT, params, land_w)
    assert np.linalg.norm(x_end[QUAT:QUAT + 4]) == pytest.approx(1.0, abs=1e-12)
    r = quat_to_rotmat(x_end[QUAT:QUAT + 4])
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
