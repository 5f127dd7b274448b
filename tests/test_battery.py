"""Battery models: OCV curves, I·R sag, coulomb counting, brownout, calibration, endurance."""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_sim.vehicle import battery as bat
from firmware_sim.vehicle.dynamics import D_ROTOR_SHAFT_POWER, evaluate
from firmware_sim.vehicle.params import DEFAULT_PARAMS, replace
from firmware_sim.vehicle.state import make_input, make_state
from world.world import dry_land, open_water

CHEMISTRIES = (bat.LIPO_1S, bat.NIMH_3S)


@pytest.mark.parametrize("chem", CHEMISTRIES, ids=lambda c: c.name)
def test_ocv_rises_with_charge(chem: bat.Chemistry) -> None:
    soc = np.linspace(0.0, 1.0, 1001)
    ocv = np.array([bat.open_circuit_voltage(chem, s) for s in soc])
    assert np.all(np.diff(ocv) > 0.0)
    assert ocv[0] == pytest.approx(chem.empty_v)
    assert ocv[-1] == pytest.approx(chem.full_v)
    assert chem.empty_v <= chem.critical_v < chem.low_v < chem.nominal_v < chem.full_v
    # clamped outside 0..1
    assert bat.open_circuit_voltage(chem, -0.5) == pytest.approx(chem.empty_v)
    assert bat.open_circuit_voltage(chem, 1.5) == pytest.approx(chem.full_v)


def test_ocv_curves_match_published_shapes() -> None:
    lipo, nimh = bat.LIPO_1S, bat.NIMH_3S
    assert lipo.full_v == pytest.approx(4.20)
    assert 3.25 <= lipo.empty_v <= 3.35
    assert 3.7 <= bat.open_circuit_voltage(lipo, 0.5) <= 3.9  # plateau around nominal
    assert nimh.full_v == pytest.approx(3 * 1.40)
    assert nimh.empty_v == pytest.approx(3 * 1.00)
    for s in (0.2, 0.5, 0.8):  # flat 1.2-1.26 V/cell plateau
        assert 1.19 * 3 <= bat.open_circuit_voltage(nimh, s) <= 1.27 * 3
    assert (lipo.low_v, lipo.critical_v) == (3.6, 3.3)
    assert (nimh.low_v, nimh.critical_v) == pytest.approx((3.3, 3.0))


def test_bad_tables_are_refused() -> None:
    with pytest.raises(ValueError, match="rise strictly"):
        bat.Chemistry("bad", 1, (0.0, 0.5, 1.0), (3.0, 3.9, 3.8), 3.7, 3.5, 3.3, 0, "test")


def test_voltage_sags_by_ir() -> None:
    state = bat.BatteryState(bat.NIMH_3S, 120.0, 0.6, charge_used_mah=30.0)
    ocv = state.ocv_v
    # a pure current load: V = OCV - I R exactly
    _, reading = bat.discharge(state, 0.0, 1.0, current_a=0.5)
    assert reading.voltage_v == pytest.approx(ocv - 0.5 * 0.6, abs=1e-12)
    # a power load: V = OCV - I R and V I = P
    _, reading = bat.discharge(state, 2.0, 1.0)
    assert reading.voltage_v == pytest.approx(ocv - reading.current_a * 0.6, abs=1e-12)
    assert reading.voltage_v * reading.current_a == pytest.approx(2.0, rel=1e-12)
    assert not reading.brownout
    # no resistance, no sag
    point = bat.operating_point(ocv, 0.0, 2.0)
    assert point.voltage_v == ocv and point.current_a == pytest.approx(2.0 / ocv)


def test_heavier_load_sags_more() -> None:
    state = bat.aerial_battery(DEFAULT_PARAMS)
    volts = [bat.discharge(state, p, 0.1)[1].voltage_v for p in (0.0, 10.0, 50.0, 150.0)]
    assert volts[0] == pytest.approx(state.ocv_v)
    assert all(a > b for a, b in pairwise(volts))


def test_coulomb_counting_is_exact() -> None:
    state = bat.BatteryState(bat.LIPO_1S, 2000.0, 0.05)
    new, reading = bat.discharge(state, 0.0, 3600.0, current_a=1.0)
    assert reading.consumed_mah == pytest.approx(1000.0, abs=1e-9)
    assert new.charge_used_mah == pytest.approx(1000.0, abs=1e-9)
    assert reading.remaining_pct == pytest.approx(50.0)
    stepped = state
    for _ in range(3600):
        stepped, _ = bat.discharge(stepped, 0.0, 1.0, current_a=1.0)
    assert stepped.charge_used_mah == pytest.approx(1000.0, rel=1e-12)


def test_brownout_is_flagged_not_nan() -> None:
    state = bat.aerial_battery(DEFAULT_PARAMS)
    ocv, r = state.ocv_v, state.resistance_ohm
    limit = bat.max_power_w(ocv, r)
    _, ok = bat.discharge(state, 0.99 * limit, 0.01)
    assert not ok.brownout
    _, bad = bat.discharge(state, 2.0 * limit, 0.01)
    assert bad.brownout and bad.critical
    assert bad.voltage_v == pytest.approx(ocv / 2.0)
    assert bad.current_a == pytest.approx(ocv / (2.0 * r))
    assert bad.power_w == pytest.approx(limit)
    assert all(math.isfinite(x) for x in (bad.voltage_v, bad.current_a, bad.power_w))
    # a constant current larger than the short-circuit current
    point = bat.operating_point(ocv, r, 0.0, current_a=2.0 * ocv / r)
    assert point.brownout and point.voltage_v == 0.0


def test_negative_loads_are_refused() -> None:
    state = bat.aquatic_battery(DEFAULT_PARAMS)
    with pytest.raises(ValueError):
        bat.discharge(state, -1.0, 0.1)
    with pytest.raises(ValueError):
        bat.discharge(state, 1.0, -0.1)
    with pytest.raises(ValueError):
        bat.discharge(state, math.nan, 0.1)


def test_cruise_lasts_ten_minutes_at_defaults() -> None:
    cruise = bat.aquatic_cruise_endurance_min(DEFAULT_PARAMS, open_water("fresh"))
    assert cruise.endurance_min == pytest.approx(10.0, abs=0.2)
    assert cruise.ended_by == "critical voltage"
    assert cruise.surge_drag_n == pytest.approx(0.5 * 0.25 + 3.0 * 0.25**2)
    assert cruise.rear_thrust_n == pytest.approx(cruise.surge_drag_n / 2.0)
    g = 9.80665
    buoyancy = 998.2 * g * DEFAULT_PARAMS.hull_volume_m3 - DEFAULT_PARAMS.mass_kg * g
    assert cruise.heave_thrust_n == pytest.approx(buoyancy)
    # ~0.66 A mean draws nearly the whole 120 mAh in 10 min
    drawn = cruise.mean_current_a * cruise.endurance_min * 60.0 / 3.6
    assert 90.0 < drawn < 120.0


def test_calibration_reproduces_the_default() -> None:
    eta = bat.calibrate_thruster_efficiency(DEFAULT_PARAMS, open_water("fresh"))
    assert float(f"{eta:.3g}") == DEFAULT_PARAMS.thruster_efficiency
    exact = replace(DEFAULT_PARAMS, thruster_efficiency=eta)
    assert bat.aquatic_cruise_endurance_min(exact).endurance_min == pytest.approx(10.0,
                                                                                  abs=1e-4)


def test_cruise_thrusts_hold_the_vehicle_steady() -> None:
    """The calibration's cruise really is a steady state of the equations of motion."""
    p = DEFAULT_PARAMS
    world = open_water("fresh")
    cruise = bat.aquatic_cruise_endurance_min(p, world)
    x = make_state(position_ned=(0.0, 0.0, cruise.depth_m), velocity_body=(0.25, 0.0, 0.0),
                   thrusts=(cruise.heave_thrust_n, cruise.rear_thrust_n, cruise.rear_thrust_n))
    u = make_input(heave=cruise.heave_thrust_n / p.heave_thrust_max_n,
                   rear_left=cruise.rear_thrust_n / p.rear_thrust_max_n,
                   rear_right=cruise.rear_thrust_n / p.rear_thrust_max_n)
    xdot, diag = evaluate(x, u, p, world.compiled())
    assert np.allclose(xdot[7:13], 0.0, atol=1e-9)
    power = bat.aquatic_motor_power_w(diag[9:12], diag[5:8], 998.2, p)
    assert power == pytest.approx(cruise.motor_power_w)


def test_larger_load_gives_shorter_endurance() -> None:
    p = DEFAULT_PARAMS
    base = bat.aquatic_cruise_endurance_min(p).endurance_min
    lossy = bat.aquatic_cruise_endurance_min(replace(p, thruster_efficiency=0.1)).endurance_min
    draggy = bat.aquatic_cruise_endurance_min(replace(p, damping_quadratic_x=9.0)).endurance_min
    assert lossy < base and draggy < base
    pack = bat.aquatic_battery(p)
    runs = [bat.run_to_cutoff(pack, w, 0.1, 1.0).duration_s for w in (0.5, 1.0, 2.0, 4.0)]
    assert all(a > b for a, b in pairwise(runs))


def test_aquatic_power_model() -> None:
    p = DEFAULT_PARAMS
    area = math.pi * p.thruster_prop_diameter_m**2 / 4.0
    ideal = 0.2**1.5 / math.sqrt(2.0 * 998.2 * area)
    full = bat.aquatic_motor_power_w([0.2, 0.0, 0.0], [1.0, 1.0, 1.0], 998.2, p)
    assert full == pytest.approx(ideal / p.thruster_efficiency)
    # half out of the water: half the effective thrust, half the power
    half = bat.aquatic_motor_power_w([0.1, 0.0, 0.0], [0.5, 1.0, 1.0], 998.2, p)
    assert half == pytest.approx(full / 2.0)
    assert bat.aquatic_motor_power_w([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 998.2, p) == 0.0
    # reverse thrust costs the same
    assert bat.aquatic_motor_power_w([-0.2, 0.0, 0.0], [1.0] * 3, 998.2, p) == pytest.approx(full)
    with_avionics = bat.aquatic_power_w([0.2, 0.0, 0.0], [1.0] * 3, 998.2, p, voltage_v=4.0)
    assert with_avionics == pytest.approx(full + p.aquatic_avionics_current_a * 4.0)


def test_aerial_power_from_the_dynamics() -> None:
    p = DEFAULT_PARAMS
    omega = math.sqrt(p.mass_kg * 9.80665 / (4.0 * p.lift_constant))
    x = make_state(position_ned=(0.0, 0.0, -10.0), rotor_speeds=(omega,) * 4)
    u = make_input(rotors=(omega / p.rotor_speed_max_rad_s,) * 4)
    _, diag = evaluate(x, u, p, dry_land().compiled())
    shaft = 4.0 * p.drag_constant * omega**3
    assert diag[D_ROTOR_SHAFT_POWER] == pytest.approx(shaft, rel=1e-9)
    assert bat.aerial_motor_power_w(diag, p) == pytest.approx(shaft / p.motor_efficiency)
    assert bat.aerial_power_w(diag, p) == pytest.approx(
        shaft / p.motor_efficiency + p.aerial_avionics_current_a * 3.7)


def test_hover_endurance_is_seconds() -> None:
    hover = bat.hover_endurance(DEFAULT_PARAMS)
    assert hover.shaft_power_w == pytest.approx(112.0, rel=0.01)
    assert 35.0 < hover.initial_current_a < 50.0
    assert 0.0 < hover.endurance_s < 60.0
    assert hover.endurance_s == bat.hover_endurance_s(DEFAULT_PARAMS)
    assert hover.endurance_s < hover.resting_cutoff_s < hover.capacity_limited_s
    # a worse cell cannot lift the vehicle at all
    weak = replace(DEFAULT_PARAMS, lipo_internal_resistance_ohm=0.05)
    assert bat.hover_endurance(weak).ended_by == "brownout"
    assert bat.hover_endurance_s(weak) == 0.0


@given(
    chem=st.sampled_from(CHEMISTRIES),
    capacity=st.floats(1.0, 10_000.0),
    resistance=st.floats(0.0, 2.0),
    used_frac=st.floats(0.0, 1.5),
    power=st.floats(0.0, 1_000.0),
    current=st.floats(0.0, 100.0),
    dt=st.floats(0.0, 100.0),
)
def test_discharge_never_charges_and_voltage_stays_bounded(
        chem: bat.Chemistry, capacity: float, resistance: float, used_frac: float,
        power: float, current: float, dt: float) -> None:
    state = bat.BatteryState(chem, capacity, resistance, charge_used_mah=used_frac * capacity)
    new, reading = bat.discharge(state, power, dt, current_a=current)
    assert new.remaining_pct <= state.remaining_pct
    assert new.charge_used_mah >= state.charge_used_mah
    assert 0.0 <= reading.remaining_pct <= 100.0
    assert 0.0 <= reading.voltage_v <= chem.full_v + 1e-12
    assert reading.current_a >= 0.0 and math.isfinite(reading.current_a)
    assert reading.voltage_v <= reading.ocv_v + 1e-12
