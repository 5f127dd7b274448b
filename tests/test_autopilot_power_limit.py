"""The aquatic thrusters' battery power limit (AQUA_BAT_PWR_PCT, ArduSub's MOT_BAT_CURR_MAX in
spirit): the 0.6 ohm NiMH can give at most E'^2/4R (about 5.7 W half full) and the three
thrusters at full command ask for 7.3 W, so without a limit a dive with a turn browns a
half-full pack out for seconds and the battery-2 critical failsafe surfaces the vehicle with
half its charge left. With the limit the autopilot keeps the load under 70 % of what the pack
can give, and a brownout is left to mean what it should: a pack that cannot deliver.

The closed-loop runs are in the black-box plan's sea world (sea water, 30 m deep), from the
datum where the plan lands, simulated time only.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import missions
from firmware_sim.autopilot import events as ev
from firmware_sim.autopilot.closed_loop import ClosedLoop
from firmware_sim.autopilot.control import ThrusterPowerModel
from firmware_sim.autopilot.failsafe import BatteryMonitor, BatterySettings
from firmware_sim.autopilot.modes import Mode
from firmware_sim.vehicle import battery
from firmware_sim.vehicle.hydrostatics import floating_equilibrium
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from firmware_sim.vehicle.params import replace as replace_params
from missions.geometry import build_world
from protocols.base import mavlink

SEA_PLAN = missions.load_ready("blackbox_search")
SEA = build_world(SEA_PLAN)
DATUM = (120.0, 30.0)


def test_the_power_model_is_the_vehicles_thruster_load() -> None:
    model = ThrusterPowerModel(P, 1025.0)
    limits = np.array([P.heave_thrust_max_n, P.rear_thrust_max_n, P.rear_thrust_max_n])
    for u in ((1.0, 1.0, 1.0), (0.4, -0.7, 0.2), (-0.9, 0.0, -1.0), (0.0, 0.0, 0.0)):
        expected = battery.aquatic_motor_power_w(np.array(u) * limits, (1.0, 1.0, 1.0),
                                                 1025.0, P)
        assert model.power_w(*u) == pytest.approx(expected, rel=1e-12, abs=1e-15)
    # Full command on all three is more than a half-full pack can give at all.
    e = battery.open_circuit_voltage(battery.NIMH_3S, 0.5)
    assert model.power_w(1.0, 1.0, 1.0) > battery.max_power_w(e, P.nimh_internal_resistance_ohm)


def test_scaling_keeps_the_direction_and_meets_the_limit() -> None:
    model = ThrusterPowerModel(P, 1000.0)
    out = (1.0, -0.5, 0.8)
    scaled, s = model.scale_to(out, 3.0)
    assert 0.0 < s < 1.0
    assert model.power_w(*scaled) == pytest.approx(3.0, rel=1e-9)
    assert np.allclose(np.array(scaled) / s, out)
    assert model.scale_to(out, 100.0) == (out, 1.0)
    assert model.scale_to(out, 0.0) == ((0.0, 0.0, 0.0), 0.0)


def test_the_monitor_knows_the_packs_maximum_power_once_it_has_fitted_r() -> None:
    mon = BatteryMonitor(2)
    s = BatterySettings(3.3, 3.0, 12, 6, 120, 1, 2.0, 1, 1)
    assert mon.max_power_w(0.12) == math.inf  # no resistance fit yet: no limit
    state = battery.aquatic_battery(P)
    t = 0.0
    for power in (0.0, 0.0, 2.0, 2.0, 0.5, 3.0, 1.0):  # current steps for the fit
        state, reading = battery.discharge(state, power, 0.1, current_a=0.12)
        mon.update(reading, s, t)
        t += 0.1
    assert mon.resistance_ohm == pytest.approx(P.nimh_internal_resistance_ohm, rel=1e-3)
    e = state.ocv_v - 0.12 * P.nimh_internal_resistance_ohm
    assert mon.max_power_w(0.12) == pytest.approx(e * e / (4 * 0.6), rel=2e-3)


def _dive_and_turn(used_mah: float, params: dict[str, float] | None = None,
                   vehicle=P, seconds: float = 40.0) -> tuple[ClosedLoop, dict]:
    """Floating at the datum with the NiMH ``used_mah`` down: AQUA_GUIDED to 10 m behind, 2.5 m
    deep (a 180° turn on the rear thrusters while the heave thruster pulls it under)."""
    fz = floating_equilibrium(vehicle, SEA.fluid.density_kg_m3).centre_of_mass_depth_m
    loop = ClosedLoop.start(position_ned=(*DATUM, fz), world=SEA, vehicle=vehicle,
                            home=SEA_PLAN.home, params=params)
    sim = loop.sim
    sim.aquatic = replace(sim.aquatic, charge_used_mah=used_mah)  # a pack used before
    sim.aquatic_reading = battery.discharge(sim.aquatic, 0.0, 0.0,
                                            vehicle.aquatic_avionics_current_a)[1]
    ap = loop.ap
    loop.run(2.5)
    assert ap.set_mode(Mode.AQUA_GUIDED, loop.now).result == mavlink.MAV_RESULT_ACCEPTED
    assert ap.arm(loop.now).result == mavlink.MAV_RESULT_ACCEPTED
    lat, lon, _ = SEA_PLAN.home.ned_to_geodetic(DATUM[0] - 10.0, DATUM[1], 0.0)
    assert ap.reposition(lat, lon, -2.5, loop.now).result == mavlink.MAV_RESULT_ACCEPTED
    rec = {"brownout_s": 0.0, "limited_s": 0.0, "max_load": 0.0, "max_depth_m": 0.0}
    r_true = vehicle.nimh_internal_resistance_ohm

    def each(lp: ClosedLoop) -> None:
        r = lp.sim.aquatic_reading
        rec["brownout_s"] += lp.sim.dt_s * r.brownout
        rec["limited_s"] += lp.sim.dt_s * (lp.ap.water_ctrl.power_scale < 1.0)
        # the load as a share of what the pack can give now (the truth's OCV and R)
        rec["max_load"] = max(rec["max_load"], r.power_w / battery.max_power_w(r.ocv_v, r_true))
        rec["max_depth_m"] = max(rec["max_depth_m"], float(lp.sim.state[2]))
    loop.run(seconds, each)
    return loop, rec


def _battery_failsafes(loop: ClosedLoop) -> list[str]:
    return [e.kind for e in loop.of_type(ev.FailsafeTriggered) if e.kind.startswith("battery")]


def test_without_the_limit_a_half_full_pack_browns_out_and_surfaces() -> None:
    # The flight the black-box plan failed on: 62 of 120 mAh used, the dive with a turn.
    loop, rec = _dive_and_turn(62.0, {"AQUA_BAT_PWR_PCT": 0.0}, seconds=15.0)
    assert rec["brownout_s"] > 2.0  # BATT_LOW_TIMER: the brownout counts as critical
    assert "battery2_critical" in _battery_failsafes(loop)
    assert loop.ap.mode == Mode.AQUA_SURFACE
    assert any(t.startswith("Battery 2 critical") for t in loop.texts())


@pytest.mark.parametrize("used_mah", [0.0, 62.0, 85.0])
def test_the_limit_keeps_a_healthy_pack_out_of_brownout(used_mah: float) -> None:
    loop, rec = _dive_and_turn(used_mah)
    assert rec["brownout_s"] == 0.0
    assert _battery_failsafes(loop) == []
    assert rec["limited_s"] > 0.5  # the limit did act: full heave and a full turn at once
    assert 0.6 < rec["max_load"] < 0.8  # AQUA_BAT_PWR_PCT 70, plus the avionics' 0.4 W
    # ... and it still dives to 2.5 m and turns round: the limit costs speed, not the job.
    assert loop.ap.mode == Mode.AQUA_GUIDED
    assert abs(loop.estimate.depth_m - 2.5) < 0.2
    assert rec["max_depth_m"] < 2.5 + 0.3
    assert abs(math.remainder(loop.estimate.euler_rad[2] - math.pi, 2 * math.pi)) < 0.5


def test_the_limit_follows_a_worn_pack() -> None:
    # A pack of three times the resistance: the monitor fits it and the limit comes down.
    worn = replace_params(P, nimh_internal_resistance_ohm=1.8)
    loop, rec = _dive_and_turn(30.0, vehicle=worn)
    assert loop.ap.batteries[1].resistance_ohm == pytest.approx(1.8, rel=0.05)
    assert rec["brownout_s"] == 0.0
    assert _battery_failsafes(loop) == []


def test_a_failing_pack_still_browns_out_and_that_is_critical() -> None:
    # A cell fails mid-dive: the pack's resistance jumps from 0.6 to 4 ohm. The monitor takes
    # the step for a glitch (more than 3 R), so the limit still believes 0.6 ohm, the pack
    # cannot give what the thrusters draw, and the brownout is the critical failsafe.
    loop, _ = _dive_and_turn(20.0, seconds=12.0)
    assert _battery_failsafes(loop) == []
    sim = loop.sim
    sim.aquatic = replace(sim.aquatic, resistance_ohm=4.0)
    loop.run_until(lambda: loop.ap.mode == Mode.AQUA_SURFACE, 10.0)
    assert "battery2_critical" in _battery_failsafes(loop)
    assert sim.aquatic_reading.brownout or any(
        t.startswith("Battery 2 critical") for t in loop.texts())
