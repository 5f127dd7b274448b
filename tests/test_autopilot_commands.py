"""The autopilot's command API and its refusals, driven by synthetic estimates (no physics):
arming, mode guards, takeoff, reposition, manual control, missions, and the GCS failsafe's
per-link logic. Every refusal carries its reason, which fits one STATUSTEXT."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from firmware_sim.autopilot import events as ev
from firmware_sim.autopilot.autopilot import Autopilot
from firmware_sim.autopilot.modes import Mode
from firmware_sim.autopilot.param_store import ParamTable
from firmware_sim.autopilot.params import autopilot_param_specs
from firmware_sim.autopilot.targets import GuidedTarget
from firmware_sim.control.design import design_gains
from firmware_sim.estimation.estimator import Estimate
from firmware_sim.vehicle import battery
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from firmware_sim.vehicle.rotation import euler_to_quat
from protocols.base import mavlink
from protocols.mission import MissionItem
from protocols.vocabulary import Medium
from world.geo import DEFAULT_HOME as HOME

M = mavlink
ACCEPTED, DENIED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED
FAILED, TEMP = M.MAV_RESULT_FAILED, M.MAV_RESULT_TEMPORARILY_REJECTED
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
FULL = (battery.discharge(battery.aerial_battery(P), 0.0, 0.0, 0.15)[1],
        battery.discharge(battery.aquatic_battery(P), 0.0, 0.0, 0.12)[1])


def estimate(t: float, pos=(0.0, 0.0, -0.05), vel=(0.0, 0.0, 0.0), gps_ok=True,
             in_water=False, eph=2.4) -> Estimate:
    q = tuple(float(v) for v in euler_to_quat(0.0, 0.0, 0.0))
    return Estimate(t, pos, vel, q, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), -pos[2], pos[2], eph,
                    0.05, gps_ok, not gps_ok, in_water, HOME)


class Bench:
    """An autopilot fed a scripted estimate at 400 Hz."""

    def __init__(self, **params: float) -> None:
        table = ParamTable(autopilot_param_specs())
        for name, value in params.items():
            assert table.set(name, value).accepted
        self.ap = Autopilot(P, design_gains(P), HOME, table, 1000.0)
        self.t = 0.0
        self.est = estimate(0.0)
        self.batteries = FULL
        self.links = {"2g4", "40m", "wired"}
        self.events: list = []
        self._hb = 0.0

    def at(self, **changes) -> Bench:
        e = self.est
        if "pos" in changes:
            d = changes["pos"][2]
            changes.setdefault("altitude_m", -d)
            changes.setdefault("depth_m", d)
            changes["position_ned_m"] = changes.pop("pos")
        if "vel" in changes:
            changes["velocity_ned_m_s"] = changes.pop("vel")
        self.est = e._replace(**changes)
        return self

    def run(self, seconds: float) -> Bench:
        for _ in range(round(seconds * 400)):
            if self.t >= self._hb:
                for link in self.links:
                    self.ap.gcs_heartbeat(link, self.t)
                self._hb = self.t + 1.0
            self.est = self.est._replace(time_s=self.t)
            self.ap.update(self.est, self.batteries, self.t)
            self.t += 0.0025
            self.events.extend(self.ap.take_events())
        return self

    def floating(self) -> Bench:
        return self.at(pos=(20.0, 0.0, 0.035), in_water=True).run(max(0.5, 2.5 - self.t))

    def submerged(self, depth: float = 1.0) -> Bench:
        return self.at(pos=(20.0, 0.0, depth), in_water=True, gps_ok=False,
                       dead_reckoning=True, eph_m=3.0).run(0.5)

    def drain(self) -> list:
        self.events.extend(self.ap.take_events())
        return self.events

    def texts(self) -> list[str]:
        return [e.text for e in self.drain() if isinstance(e, ev.StatusText)]


def refused(outcome, result: int, reason: str) -> None:
    assert (outcome.result, outcome.reason) == (result, reason)
    assert len(reason) <= 50


def ok(outcome) -> None:
    assert outcome.result == ACCEPTED, outcome.reason


def item(seq: int, cmd: int, z: float = 0.0, p1: float = 0.0) -> MissionItem:
    return MissionItem(seq, REL, cmd, param1=p1, z=z)


WP, TAKEOFF = M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_TAKEOFF


# --- arming -------------------------------------------------------------------------------

def test_arming_waits_for_the_estimator():
    b = Bench().run(0.5)
    refused(b.ap.arm(b.t), TEMP, "PreArm: Estimator not settled")
    b.run(2.0)
    ok(b.ap.arm(b.t))
    assert b.ap.armed and ev.ArmedChanged(True) in b.drain()
    ok(b.ap.arm(b.t))  # already armed: fine


def test_modes_that_cannot_arm():
    b = Bench().run(2.5)
    for mode in (Mode.RTL, Mode.LAND):
        ok(b.ap.set_mode(mode, b.t))  # selectable disarmed, not armable
        refused(b.ap.arm(b.t), FAILED, f"PreArm: Mode {mode.name} not armable")
    b = Bench(ARMING_CHECK=0).run(2.5)
    ok(b.ap.set_mode(Mode.LAND, b.t))
    refused(b.ap.arm(b.t), FAILED, "PreArm: Mode LAND not armable")
    ok(b.ap.arm(b.t, force=True))


def test_arming_needs_a_gps_fix_for_a_mode_that_navigates():
    b = Bench().run(2.5)
    ok(b.ap.set_mode(Mode.GUIDED, b.t))
    b.at(gps_ok=False).run(0.1)
    refused(b.ap.arm(b.t), FAILED, "PreArm: GUIDED needs a GPS fix")
    ok(b.ap.set_mode(Mode.STABILIZE, b.t))
    refused(b.ap.set_mode(Mode.LOITER, b.t), DENIED, "LOITER refused: no position estimate")
    ok(b.ap.arm(b.t))  # STABILIZE does not need one


def test_arming_refuses_a_low_battery_of_the_system_in_use():
    b = Bench().run(2.5)
    lipo = battery.aerial_battery(P)
    # 140 mAh left: under BATT_LOW_MAH (150), over BATT_CRT_MAH (120)
    low = battery.discharge(replace(lipo, charge_used_mah=260.0), 0.0, 0.1, 0.15)[1]
    b.batteries = (low, FULL[1])
    b.run(2.5)  # the capacity acts at once; the monitor's readings settle
    ok(b.ap.set_mode(Mode.GUIDED, b.t))
    refused(b.ap.arm(b.t), FAILED, f"PreArm: Battery 1 low ({b.ap.batteries[0].used_v:.2f} V)")
    ok(b.ap.arm(b.t, force=True))


def test_stabilize_needs_the_throttle_down():
    b = Bench().run(2.5)
    b.ap.manual_control(0, 0, 600, 0, b.t)
    refused(b.ap.arm(b.t), FAILED, "PreArm: Throttle too high")
    b.ap.manual_control(0, 0, 0, 0, b.t)
    ok(b.ap.arm(b.t))
    b = Bench(ARMING_CHECK=0).run(0.5)
    b.ap.manual_control(0, 0, 600, 0, b.t)
    ok(b.ap.arm(b.t))  # every check skipped (the mode check stays)


def test_aquatic_modes_arm_in_the_water_only():
    b = Bench().run(2.5)
    refused(b.ap.set_mode(Mode.AQUA_MANUAL, b.t), DENIED,
            "AQUA_MANUAL refused: not floating (on ground)")
    b.floating()
    ok(b.ap.set_mode(Mode.AQUA_MANUAL, b.t))
    ok(b.ap.arm(b.t))
    assert b.ap.active_battery == 1


def test_auto_disarm_on_the_ground_but_not_on_water():
    b = Bench(DISARM_DELAY=3).run(2.5)
    ok(b.ap.set_mode(Mode.GUIDED, b.t))
    ok(b.ap.arm(b.t))
    b.run(3.1)
    assert not b.ap.armed and "Disarmed: landed" in b.texts()
    b = Bench(DISARM_DELAY=3).floating().run(2.0)
    ok(b.ap.set_mode(Mode.GUIDED, b.t))
    ok(b.ap.arm(b.t))
    b.run(5.0)
    assert b.ap.armed


# --- mode guards --------------------------------------------------------------------------

def test_family_guards_with_the_estimated_medium():
    b = Bench().run(2.5)
    refused(b.ap.set_mode(Mode.AQUA_AUTO, b.t), DENIED,
            "AQUA_AUTO refused: not floating (on ground)")
    refused(b.ap.set_mode(42, b.t), DENIED, "Mode 42 refused: no such mode")
    b.floating()
    assert b.ap.medium == Medium.SURFACE
    refused(b.ap.set_mode(Mode.AQUA_AUTO, b.t), DENIED, "AQUA_AUTO refused: no mission")
    ok(b.ap.set_mode(Mode.AQUA_DEPTH_HOLD, b.t))
    b.submerged(1.0)
    assert b.ap.medium == Medium.SUBMERGED
    refused(b.ap.set_mode(Mode.GUIDED, b.t), DENIED, "GUIDED refused: under water (1.0 m)")
    refused(b.ap.set_mode(Mode.STABILIZE, b.t), DENIED,
            "STABILIZE refused: under water (1.0 m)")
    ok(b.ap.set_mode(Mode.AQUA_GUIDED, b.t))  # dead reckoning is a position under water
    b.floating()
    ok(b.ap.set_mode(Mode.GUIDED, b.t))  # at the surface
    modes = [(e.old, e.new) for e in b.drain() if isinstance(e, ev.ModeChanged)]
    assert modes == [(0, 101), (101, 104), (104, 4)]


def test_auto_when_landed_needs_a_takeoff_item():
    b = Bench().run(2.5)
    ok(b.ap.set_mission([item(0, WP), item(1, WP, 3.0)]))
    ok(b.ap.set_mode(Mode.STABILIZE, b.t))
    ok(b.ap.arm(b.t))
    refused(b.ap.set_mode(Mode.AUTO, b.t), DENIED, "AUTO refused: landed, needs NAV_TAKEOFF")
    refused(b.ap.start_mission(b.t), DENIED, "Mission start refused: needs NAV_TAKEOFF")
    ok(b.ap.set_mission([item(0, WP), item(1, TAKEOFF, 3.0), item(2, WP, 3.0)]))
    ok(b.ap.start_mission(b.t))
    assert b.ap.mode == Mode.AUTO
    b.run(0.1)
    assert b.ap.air.taking_off and "Takeoff to 3.0 m" in b.texts()
    refused(b.ap.start_mission(b.t, first=7), DENIED, "Mission start refused: no item 7")


# --- commands -----------------------------------------------------------------------------

def test_takeoff_refusals():
    b = Bench().run(2.5)
    refused(b.ap.takeoff(3.0, b.t), DENIED, "Takeoff needs GUIDED (mode STABILIZE)")
    ok(b.ap.set_mode(Mode.GUIDED, b.t))
    refused(b.ap.takeoff(3.0, b.t), DENIED, "Takeoff refused: not armed")
    ok(b.ap.arm(b.t))
    ok(b.ap.takeoff(0.0, b.t))  # 0: PILOT_TKOFF_ALT (3 m)
    assert b.ap.air.takeoff_target == pytest.approx(3.0)
    b.at(pos=(0.0, 0.0, -1.0)).run(0.1)
    refused(b.ap.takeoff(3.0, b.t), DENIED, "Takeoff refused: already flying")
    refused(b.ap.disarm(b.t), DENIED, "Disarm refused: flying (force to override)")
    ok(b.ap.disarm(b.t, force=True))
    assert not b.ap.armed


def test_takeoff_refused_under_water():
    b = Bench().floating()
    ok(b.ap.set_mode(Mode.GUIDED, b.t))
    ok(b.ap.arm(b.t))
    b.submerged(0.5)
    refused(b.ap.takeoff(3.0, b.t), DENIED, "Takeoff refused: under water")


def test_reposition_and_targets():
    b = Bench().run(2.5)
    lat, lon, _ = HOME.ned_to_geodetic(5.0, 5.0, 0.0)
    refused(b.ap.reposition(lat, lon, 3.0, b.t), DENIED,
            "Reposition needs GUIDED (mode STABILIZE)")
    ok(b.ap.set_mode(Mode.GUIDED, b.t))
    ok(b.ap.arm(b.t))
    refused(b.ap.reposition(lat, lon, 3.0, b.t), DENIED, "Reposition refused: take off first")
    refused(b.ap.set_position_target_global(lat, lon, 3.0, b.t), DENIED,
            "Target refused: take off first")
    ok(b.ap.takeoff(3.0, b.t))
    b.at(pos=(0.0, 0.0, -3.0)).run(0.2)
    assert b.ap.air.takeoff_done
    refused(b.ap.reposition(lat, lon, -1.0, b.t), DENIED,
            "Reposition refused: alt < 0 (AQUA_GUIDED)")
    ok(b.ap.reposition(lat, lon, 4.0, b.t))
    assert b.ap.air.track.end == pytest.approx((5.0, 5.0, 4.0), abs=1e-6)
    ok(b.ap.set_position_target_global(lat, lon, math.nan, b.t))
    assert b.ap.air.track.end[2] == pytest.approx(3.0, abs=0.05)  # NaN: keep the height
    ok(b.ap.change_speed(1.0, b.t))
    assert b.ap.settings.speed == 1.0


def test_aquatic_reposition_takes_negative_altitude_as_depth():
    b = Bench().floating()
    ok(b.ap.set_mode(Mode.AQUA_GUIDED, b.t))
    ok(b.ap.arm(b.t))
    lat, lon, _ = HOME.ned_to_geodetic(22.0, 1.0, 0.0)
    refused(b.ap.reposition(lat, lon, 1.0, b.t), DENIED,
            "Reposition refused: alt > 0 in AQUA_GUIDED")
    refused(b.ap.reposition(lat, lon, -3.5, b.t), DENIED,
            "Reposition refused: deeper than 3.0 m")
    ok(b.ap.reposition(lat, lon, -1.2, b.t))
    assert b.ap.water.target == pytest.approx((22.0, 1.0, 1.2), abs=1e-6)
    ok(b.ap.set_position_target_global(lat, lon, -1.0, b.t))  # a position target: depth 1 m
    assert b.ap.water.target == pytest.approx((22.0, 1.0, 1.0), abs=1e-6)
    refused(b.ap.set_guided_target(GuidedTarget(velocity=(0.2, 0.0, 0.0)), b.t,
                                   "POS_TARGET_LOCAL"), DENIED,
            "POS_TARGET_LOCAL: only positions in AQUA_GUIDED")
    refused(b.ap.land(b.t), DENIED, "Land refused: in water (AQUA_SURFACE)")


def test_manual_control_only_in_manual_modes_and_rc_override_maps_channels():
    b = Bench().run(2.5)
    ok(b.ap.manual_control(100, -200, 300, 400, b.t))
    ok(b.ap.set_mode(Mode.GUIDED, b.t))
    refused(b.ap.manual_control(0, 0, 500, 0, b.t), DENIED,
            "Manual control ignored in GUIDED")
    ok(b.ap.set_mode(Mode.ALT_HOLD, b.t))
    ok(b.ap.rc_override([1600, 1400, 1700, 1300, 0, 0, 0, 0], b.t))
    assert b.ap._stick_values(b.t) == (200.0, 200.0, 700.0, -400.0)
    ok(b.ap.rc_override([0, 65535, 1000, 0, 0, 0, 0, 0], b.t))  # 0 / 65535: unchanged
    assert b.ap._stick_values(b.t) == (200.0, 200.0, 0.0, -400.0)
    assert b.ap._stick_values(b.t + 3.5) == (0.0, 0.0, 500.0, 0.0)  # RC_OVERRIDE_TIME


def test_set_mission_while_running_restarts_and_set_current_jumps():
    b = Bench().run(2.5)
    ok(b.ap.set_mission([item(0, WP), item(1, TAKEOFF, 3.0), item(2, WP, 8.0),
                         item(3, WP, 8.0)]))
    ok(b.ap.set_mode(Mode.AUTO, b.t))
    ok(b.ap.arm(b.t))
    b.run(0.1)
    b.at(pos=(0.0, 0.0, -3.0)).run(0.5)
    assert b.ap.mission.current >= 2
    ok(b.ap.set_mission([item(0, WP), item(1, WP, 9.0), item(2, WP, 9.0)]))
    assert "Mission replaced: restarting at item 1" in b.texts()
    b.run(0.1)
    assert b.ap.mission.running and b.ap.mission.current == 1
    ok(b.ap.set_current(2))
    assert b.ap.mission.current == 2
    refused(b.ap.set_current(9), DENIED, "Set current refused: no item 9")
    assert b.ap.mission_progress == (2, 3, M.MISSION_STATE_ACTIVE)


# --- GCS failsafe, per link ----------------------------------------------------------------

def test_no_gcs_failsafe_before_the_first_heartbeat():
    b = Bench()
    b.links = set()
    b.run(2.5)
    ok(b.ap.set_mode(Mode.GUIDED, b.t))
    ok(b.ap.arm(b.t))
    ok(b.ap.takeoff(3.0, b.t))
    b.at(pos=(0.0, 0.0, -2.0)).run(8.0)
    assert not [e for e in b.events if isinstance(e, ev.FailsafeTriggered)]


def test_losing_2g4_while_submerged_is_no_failsafe_losing_all_is():
    b = Bench().floating()
    ok(b.ap.set_mission([item(0, WP), item(1, WP, -1.0), item(2, M.MAV_CMD_NAV_DELAY, p1=60)]))
    ok(b.ap.set_mode(Mode.AQUA_AUTO, b.t))
    ok(b.ap.arm(b.t))
    b.submerged(1.0)
    b.links = {"40m", "wired"}
    b.run(8.0)
    assert not [e for e in b.events if isinstance(e, ev.FailsafeTriggered)]
    b.links = set()
    b.run(6.0)
    assert ev.FailsafeTriggered("gcs", "finish mission, surface") in b.events
    assert "Failsafe GCS lost: finish mission, surface" in b.texts()
    assert b.ap.mode == Mode.AQUA_AUTO and b.ap.mission.running  # FS_AQUA_GCS 0
    assert b.ap.system_status == M.MAV_STATE_CRITICAL
    b.links = {"40m"}
    b.run(1.5)
    assert ev.FailsafeCleared("gcs") in b.events and "GCS link restored" in b.texts()
    assert b.ap.system_status == M.MAV_STATE_ACTIVE
    assert len([e for e in b.events if isinstance(e, ev.FailsafeTriggered)]) == 1


def test_gcs_failsafe_while_floating_holds_without_a_mode_change():
    b = Bench().floating()
    ok(b.ap.set_mode(Mode.GUIDED, b.t))
    ok(b.ap.arm(b.t))
    b.links = set()
    b.run(7.0)
    assert ev.FailsafeTriggered("gcs", "hold") in b.events
    assert b.ap.mode == Mode.GUIDED and b.ap.armed
    assert not [e for e in b.events if isinstance(e, ev.ModeChanged) and "failsafe" in e.reason]


def test_gcs_failsafe_landed_on_the_ground_disarms():
    b = Bench(DISARM_DELAY=0).run(2.5)
    ok(b.ap.set_mode(Mode.GUIDED, b.t))
    ok(b.ap.arm(b.t))
    b.links = set()
    b.run(7.0)
    assert ev.FailsafeTriggered("gcs", "disarm") in b.events and not b.ap.armed


def test_gcs_failsafe_land_option():
    b = Bench(FS_GCS_ENABLE=5).run(2.5)
    ok(b.ap.set_mode(Mode.GUIDED, b.t))
    ok(b.ap.arm(b.t))
    ok(b.ap.takeoff(3.0, b.t))
    b.at(pos=(0.0, 0.0, -3.0)).run(0.5)
    b.links = set()
    b.run(6.5)
    assert b.ap.mode == Mode.LAND
    assert ev.FailsafeTriggered("gcs", "LAND") in b.events


def test_telemetry_state():
    b = Bench()
    assert b.ap.system_status == M.MAV_STATE_BOOT
    b.run(0.5)
    assert b.ap.system_status == M.MAV_STATE_CALIBRATING
    b.run(2.0)
    assert b.ap.system_status == M.MAV_STATE_STANDBY
    assert (b.ap.medium, b.ap.landed_state, b.ap.active_battery) == \
        (Medium.GROUND, M.MAV_LANDED_STATE_ON_GROUND, 0)
    assert b.ap.mission_progress == (0, 0, M.MISSION_STATE_NO_MISSION)
    assert b.ap.throttle_pct == 0.0
    lat, lon, alt = b.ap.home_position
    assert (lat, lon, alt) == pytest.approx((HOME.lat_deg, HOME.lon_deg, HOME.alt_m))
    ok(b.ap.set_mode(Mode.GUIDED, b.t))
    b.at(pos=(2.0, 1.0, -0.05)).run(0.1)
    ok(b.ap.arm(b.t))
    assert b.ap.home_ned == (2.0, 1.0)  # home is where it armed
    assert b.ap.system_status == M.MAV_STATE_ACTIVE
    ok(b.ap.takeoff(3.0, b.t))
    b.run(0.2)
    assert 30.0 < b.ap.throttle_pct < 100.0


def test_change_speed_in_water_sets_the_surge_of_the_leg_being_swum():
    b = Bench().floating()
    ok(b.ap.set_mode(Mode.AQUA_GUIDED, b.t))
    ok(b.ap.arm(b.t))
    lat, lon, _ = HOME.ned_to_geodetic(30.0, 0.0, 0.0)
    ok(b.ap.reposition(lat, lon, -1.0, b.t))
    assert b.ap.water.speed == pytest.approx(0.25)  # AQUA_SPEED
    out = b.ap.change_speed(1.0, b.t)
    assert (out.result, out.reason) == (ACCEPTED, "Surge 1 m/s capped to 0.35 m/s")
    assert b.ap.water.speed == pytest.approx(0.35)  # the leg already begun follows
    refused(b.ap.change_speed(0.01, b.t, speed_type=3), DENIED,
            "Dive 0.01 m/s refused: min 0.02 m/s")
    refused(b.ap.change_speed(math.nan, b.t), DENIED, "Surge nan m/s refused: must be > 0")
