"""The mode machine and the failsafe table: every (mode, trigger) pair is a transition or a
refusal, a refusal is answered (the operator's) or raised (anyone else's), the failsafes'
decisions land in the modes their table cell lists, and a listed failsafe in each medium ends
in that cell's mode on an autopilot fed scripted estimates, or flown in the closed loop."""

from __future__ import annotations

import itertools
from dataclasses import replace

import pytest

from firmware_sim.autopilot import events as ev
from firmware_sim.autopilot import failsafe, fence
from firmware_sim.autopilot.autopilot import Autopilot
from firmware_sim.autopilot.closed_loop import ClosedLoop
from firmware_sim.autopilot.failsafes import ACTIONS, PRIORITY, Failsafe, FsTakeoff, Where
from firmware_sim.autopilot.mode_machine import (
    FAILSAFE_TRIGGERS,
    REQUESTED,
    TRANSITIONS,
    ModeMachineError,
    Refusal,
    Trigger,
)
from firmware_sim.autopilot.modes import AIR, MODES, WATER, Mode
from firmware_sim.autopilot.param_store import ParamTable
from firmware_sim.autopilot.params import autopilot_param_specs
from firmware_sim.control.design import design_gains
from firmware_sim.estimation.estimator import Estimate
from firmware_sim.vehicle import battery
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from firmware_sim.vehicle.rotation import euler_to_quat
from protocols.base import mavlink
from protocols.vocabulary import Medium
from world.geo import DEFAULT_HOME as HOME

M = mavlink
FULL = (battery.discharge(battery.aerial_battery(P), 0.0, 0.0, 0.15)[1],
        battery.discharge(battery.aquatic_battery(P), 0.0, 0.0, 0.12)[1])
# 4 mAh left of the NiMH's 120: under BATT2_CRT_MAH (6), which acts at once
NIMH_CRITICAL = battery.discharge(replace(battery.aquatic_battery(P), charge_used_mah=116.0),
                                  0.0, 0.1, 0.12)[1]
AIR_MODES = [m for m in Mode if MODES[m].family == AIR]
WATER_MODES = [m for m in Mode if MODES[m].family == WATER]
OIL_KG_M3 = 870.0  # the pipeline's oil: the vehicle sinks in it


class Bench:
    """An autopilot fed a scripted estimate at 400 Hz, GCS heartbeats every second."""

    def __init__(self, density_kg_m3: float = 1000.0) -> None:
        self.ap = Autopilot(P, design_gains(P), HOME, ParamTable(autopilot_param_specs()),
                            density_kg_m3)
        self.t = 0.0
        q = tuple(float(v) for v in euler_to_quat(0.0, 0.0, 0.0))
        self.est = Estimate(0.0, (0.0, 0.0, -0.05), (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0),
                            (0.0, 0.0, 0.0), 0.05, -0.05, 2.4, 0.05, True, False, False, HOME)
        self.batteries = FULL
        self.links = {"2g4", "40m", "wired"}
        self.events: list = []
        self._hb = 0.0

    def at(self, depth: float, **changes) -> Bench:
        self.est = self.est._replace(position_ned_m=(20.0, 0.0, depth), altitude_m=-depth,
                                     depth_m=depth, **changes)
        return self

    def run(self, seconds: float) -> Bench:
        for _ in range(round(seconds * 400)):
            if self.links and self.t >= self._hb:
                for link in self.links:
                    self.ap.gcs_heartbeat(link, self.t)
                self._hb = self.t + 1.0
            self.est = self.est._replace(time_s=self.t)
            self.ap.update(self.est, self.batteries, self.t)
            self.t += 0.0025
            self.events.extend(self.ap.take_events())
        return self

    def floating(self) -> Bench:
        return self.at(0.035, in_water=True).run(max(0.5, 2.5 - self.t))

    def submerged(self, depth: float = 1.0) -> Bench:
        return self.at(depth, in_water=True, gps_ok=False, dead_reckoning=True,
                       eph_m=3.0).run(0.5)

    def failsafes(self) -> list[ev.FailsafeTriggered]:
        return [e for e in self.events if isinstance(e, ev.FailsafeTriggered)]


def accepted(outcome) -> None:
    assert outcome.result == M.MAV_RESULT_ACCEPTED, outcome.reason


# ---------------------------------------------------------------------- the table
def test_every_mode_and_trigger_pair_is_a_transition_or_a_refusal():
    assert set(TRANSITIONS) == set(itertools.product(Mode, Trigger))
    for (mode, trigger), target in TRANSITIONS.items():
        assert isinstance(target, Mode | Refusal) or target is REQUESTED, (mode, trigger)
        assert (target is REQUESTED) == (trigger == Trigger.SET_MODE), (mode, trigger)
        if isinstance(target, Refusal) and trigger.operator:
            assert 0 < len(target.reason) <= 50, target  # one STATUSTEXT


def test_the_mission_and_failsafe_triggers_stay_in_the_family_but_for_the_recoveries():
    """An aquatic target from an aerial mode only for the failsafes' surfacing (a vehicle in
    the water in an aerial mode); an aerial one from an aquatic mode only for the takeoff."""
    for (mode, trigger), target in TRANSITIONS.items():
        if trigger.operator or not isinstance(target, Mode):
            continue
        if MODES[target].family != MODES[mode].family:
            assert (trigger, target) in {(Trigger.FS_SURFACE, Mode.AQUA_SURFACE),
                                         (Trigger.FS_TAKEOFF, Mode.GUIDED)}, (mode, trigger)


def test_each_failsafe_trigger_leads_to_the_mode_it_stands_for():
    for mode, trigger in FAILSAFE_TRIGGERS.items():
        assert trigger.failsafe
        targets = {TRANSITIONS[(m, trigger)] for m in Mode}
        assert {t for t in targets if not isinstance(t, Refusal)} == {mode}, trigger


def test_a_refused_operator_trigger_is_answered_and_changes_nothing():
    b = Bench().floating()
    accepted(b.ap.set_mode(Mode.AQUA_GUIDED, b.t))
    accepted(b.ap.arm(b.t))
    b.events.clear()
    for outcome, reason in ((b.ap.land(b.t), "Land refused: in water (AQUA_SURFACE)"),
                            (b.ap.rtl(b.t), "RTL refused: in water (surface, take off)")):
        assert (outcome.result, outcome.reason) == (M.MAV_RESULT_DENIED, reason)
    assert b.ap.mode == Mode.AQUA_GUIDED
    assert not [e for e in b.events if isinstance(e, ev.ModeChanged)]


@pytest.mark.parametrize(("trigger", "mode"), [(Trigger.FS_HOLD, Mode.GUIDED),
                                               (Trigger.MISSION_END, Mode.LOITER)])
def test_a_refusal_met_by_a_trigger_not_the_operators_is_a_bug_and_raises(trigger, mode):
    b = Bench().run(2.5)
    accepted(b.ap.set_mode(mode, b.t))
    with pytest.raises(ModeMachineError, match=trigger.name):
        b.ap.modes.fire(trigger, kind="gcs")
    assert b.ap.mode == mode


# ---------------------------------------------------------------------- the failsafe table
def test_every_failsafe_has_an_action_everywhere_and_the_priority_is_the_enums_order():
    assert tuple(Failsafe) == PRIORITY
    assert PRIORITY[-4:] == (Failsafe.GCS, Failsafe.FENCE, Failsafe.EKF, Failsafe.DEPTH)
    for fs in Failsafe:
        assert set(ACTIONS[fs]) == set(Where), fs
        for where, response in ACTIONS[fs].items():
            assert response.does and response.modes, (fs, where)


def _modes_of(where: Where) -> list[Mode]:
    """The modes the vehicle can be in there (an aerial mode in the water: after a
    splashdown; no aquatic mode in the air or on the ground)."""
    return AIR_MODES if where in (Where.FLYING, Where.GROUND) else list(Mode)


_MEDIUM = {Where.FLYING: Medium.AIR, Where.GROUND: Medium.GROUND, Where.SURFACE: Medium.SURFACE,
           Where.SUBMERGED: Medium.SUBMERGED}


def test_the_gcs_decisions_end_in_the_modes_of_their_cell():
    for where in Where:
        for mode, running, enable, aqua in itertools.product(
                _modes_of(where), (False, True), range(6), range(2)):
            d = failsafe.gcs_decision(where == Where.FLYING, _MEDIUM[where], mode, running,
                                      enable, aqua)
            assert d.mode in ACTIONS[Failsafe.GCS][where].modes, (where, mode, enable, d)


def test_the_ekf_decisions_end_in_the_modes_of_their_cell():
    for where in Where:
        for mode, action in itertools.product(_modes_of(where), range(1, 4)):
            d = failsafe.ekf_decision(where == Where.FLYING, mode, action)
            assert d.mode in ACTIONS[Failsafe.EKF][where].modes, (where, mode, action, d)


def test_the_battery_decisions_end_in_the_modes_of_their_cell():
    levels = {failsafe.LOW: "low", failsafe.CRITICAL: "critical"}
    for where, index, (level, name), act in itertools.product(
            Where, (1, 2), levels.items(), range(3)):
        cell = ACTIONS[Failsafe(f"battery{index}_{name}")][where]
        wet = where in (Where.SURFACE, Where.SUBMERGED)
        for mode in _modes_of(where):
            aquatic = MODES[mode].family == WATER
            d = failsafe.battery_decision(index, level, act, where == Where.FLYING,
                                          wet and aquatic, mode)
            assert d.mode in cell.modes, (where, index, name, act, mode, d)
            if index != 2 or not wet:
                continue
            for lipo_ok in (False, True):  # where it sinks: the heave holds it up
                d = failsafe.sinking_nimh_decision(level, act, lipo_ok, aquatic, mode)
                first = d.mode
                if d.action == failsafe.TAKEOFF_RTL:  # surfacing first when under
                    first = Mode.AQUA_SURFACE if where == Where.SUBMERGED else Mode.GUIDED
                assert first in cell.modes, (where, name, act, mode, lipo_ok, d)


def test_the_fence_actions_end_in_the_modes_of_their_cell():
    for action in range(6):
        target = fence.air_action(action, True)
        to = None if target is None else Mode[target]
        assert to in ACTIONS[Failsafe.FENCE][Where.FLYING].modes, action


# ---------------------------------------------------------------------- in each medium
def _gcs_lost(b: Bench) -> Bench:
    b.links = set()
    return b.run(7.0)  # FS_GCS_TIMEOUT 5 s


def test_gcs_lost_on_the_ground_disarms_as_its_cell_says():
    b = Bench().run(2.5)
    accepted(b.ap.set_mode(Mode.GUIDED, b.t))
    accepted(b.ap.arm(b.t))
    _gcs_lost(b)
    assert b.failsafes() == [ev.FailsafeTriggered("gcs", "disarm")]
    assert not b.ap.armed and ACTIONS[Failsafe.GCS][Where.GROUND].does == "disarm"


def test_gcs_lost_floating_in_aqua_guided_holds_in_aqua_depth_hold():
    b = Bench().floating()
    accepted(b.ap.set_mode(Mode.AQUA_GUIDED, b.t))
    accepted(b.ap.arm(b.t))
    _gcs_lost(b)
    assert b.failsafes() == [ev.FailsafeTriggered("gcs", "hold")]
    assert b.ap.mode == Mode.AQUA_DEPTH_HOLD
    assert b.ap.mode in ACTIONS[Failsafe.GCS][Where.SURFACE].modes


def test_gcs_lost_and_too_deep_under_water_surface():
    b = Bench().floating()
    accepted(b.ap.set_mode(Mode.AQUA_GUIDED, b.t))
    accepted(b.ap.arm(b.t))
    b.submerged(1.0)
    _gcs_lost(b)
    assert b.failsafes() == [ev.FailsafeTriggered("gcs", "surface")]
    assert b.ap.mode == Mode.AQUA_SURFACE in ACTIONS[Failsafe.GCS][Where.SUBMERGED].modes
    b.links = {"40m"}
    accepted(b.ap.set_mode(Mode.AQUA_GUIDED, b.t))
    b.submerged(3.5).run(0.5)  # AQUA_DEPTH_MAX 3 m
    assert b.failsafes()[-1] == ev.FailsafeTriggered("depth", "surface")
    assert b.ap.mode == Mode.AQUA_SURFACE in ACTIONS[Failsafe.DEPTH][Where.SUBMERGED].modes


def _armed_in_rtl_on_the_water(b: Bench) -> Bench:
    """RTL after a splashdown: floating, armed, in RTL (arming forced: RTL is not armable)."""
    b.floating()
    accepted(b.ap.set_mode(Mode.RTL, b.t))
    accepted(b.ap.arm(b.t, force=True))
    return b.run(0.5)


def test_a_critical_nimh_in_rtl_under_water_warns_in_a_vehicle_that_floats():
    """The table's answer (battery2_critical, under water, an aerial mode): warn."""
    b = _armed_in_rtl_on_the_water(Bench())
    b.submerged(0.5)
    assert b.ap.medium == Medium.SUBMERGED and b.ap.mode == Mode.RTL
    b.batteries = (FULL[0], NIMH_CRITICAL)
    b.run(0.5)
    assert b.failsafes() == [ev.FailsafeTriggered("battery2_critical", "warn")]
    assert b.ap.mode == Mode.RTL
    assert None in ACTIONS[Failsafe.BATTERY2_CRITICAL][Where.SUBMERGED].modes


def test_a_critical_nimh_in_rtl_under_water_surfaces_then_takes_off_where_it_sinks():
    """Held at the surface on the heave thruster (the oil), the NiMH keeps it up: critical
    with the LiPo not low, AQUA_SURFACE, then once surfaced GUIDED and a takeoff."""
    b = _armed_in_rtl_on_the_water(Bench(OIL_KG_M3))
    assert b.ap.holds_surface and b.ap.water_on
    b.submerged(0.5)
    b.batteries = (FULL[0], NIMH_CRITICAL)
    b.run(0.5)
    assert b.failsafes() == [ev.FailsafeTriggered("battery2_critical", failsafe.TAKEOFF_RTL)]
    cell = ACTIONS[Failsafe.BATTERY2_CRITICAL][Where.SUBMERGED]
    assert b.ap.mode == Mode.AQUA_SURFACE in cell.modes
    assert b.ap.failsafes.takeoff == FsTakeoff.SURFACING
    b.at(0.035, gps_ok=True, dead_reckoning=False, eph_m=2.4).run(1.5)
    assert b.ap.mode == Mode.GUIDED and b.ap.air.taking_off
    assert b.ap.failsafes.takeoff == FsTakeoff.CLIMBING


def test_gcs_lost_flying_returns_in_the_closed_loop():
    loop = ClosedLoop.start()
    ap = loop.ap
    loop.run(2.5)
    accepted(ap.set_mode(Mode.GUIDED, loop.now))
    accepted(ap.arm(loop.now))
    accepted(ap.takeoff(2.0, loop.now))
    loop.run_until(lambda: ap.air.takeoff_done, 15.0)
    loop.heartbeat_links = set()
    loop.run_until(lambda: ap.mode == Mode.RTL, 8.0)
    assert [e for e in loop.of_type(ev.FailsafeTriggered)] == [
        ev.FailsafeTriggered("gcs", "RTL")]
    assert ap.mode in ACTIONS[Failsafe.GCS][Where.FLYING].modes and ap.flying
