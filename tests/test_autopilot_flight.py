"""The autopilot flying the simulated vehicle: physics, sensors and the real estimator in the loop
at 400 Hz in the default World() (home on the slipway, the river from 3 m north), simulated
time only. The controllers see the estimate, never the truth; the assertions look at both."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.autopilot import events as ev
from firmware_sim.autopilot.closed_loop import ClosedLoop
from firmware_sim.autopilot.modes import Mode
from firmware_sim.vehicle.hydrostatics import floating_equilibrium
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from firmware_sim.vehicle.params import replace as replace_params
from protocols.base import mavlink
from protocols.mission import MissionItem
from protocols.vocabulary import Medium
from world.geo import DEFAULT_HOME as HOME

M = mavlink
ACCEPTED = M.MAV_RESULT_ACCEPTED
DENIED = M.MAV_RESULT_DENIED
ON_GROUND = M.MAV_LANDED_STATE_ON_GROUND
IN_AIR = M.MAV_LANDED_STATE_IN_AIR
FLOAT_Z = floating_equilibrium(P, 1000.0).centre_of_mass_depth_m
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def item(seq: int, cmd: int, n: float | None = None, e: float | None = None, z: float = 0.0,
         p1: float = 0.0, p2: float = 0.0) -> MissionItem:
    """A mission item at (n, e) m from home (None: "here", lat = lon = 0)."""
    x = y = 0
    if n is not None:
        lat, lon, _ = HOME.ned_to_geodetic(n, e, 0.0)
        x, y = round(lat * 1e7), round(lon * 1e7)
    return MissionItem(seq, REL, cmd, param1=p1, param2=p2, x=x, y=y, z=z)


def home_item() -> MissionItem:
    return item(0, M.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0)


def latlon(n: float, e: float) -> tuple[float, float]:
    lat, lon, _ = HOME.ned_to_geodetic(n, e, 0.0)
    return lat, lon


def ok(outcome) -> None:
    assert outcome.result == ACCEPTED, outcome.reason


def finished(loop: ClosedLoop, count: int = 1):
    return lambda: len(loop.of_type(ev.MissionFinished)) >= count


def assert_texts_fit(loop: ClosedLoop) -> None:
    """Every STATUSTEXT fits one MAVLink STATUSTEXT (50 characters)."""
    for text in loop.texts():
        assert len(text) <= 50, text


# --- ground takeoff, hold, GCS loss -> RTL over land ------------------------------------------

# A takeoff to 5 m, a hold, an RTL up to RTL_ALT (7 m) and back, and a landing from 7 m draw
# about 330 mAh: more than the 250 the low failsafe (BATT_LOW_MAH 150) leaves on the paper's
# 400 mAh, where it would land the RTL short of home. This flight is about the GCS failsafe,
# so it carries a 600 mAh pack (BATT_CAPACITY set to match, as the SITL does).
BIG_PACK_MAH = 600.0


@pytest.fixture(scope="module")
def ground_flight():
    loop = ClosedLoop.start(vehicle=replace_params(P, lipo_capacity_mah=BIG_PACK_MAH),
                            params={"BATT_CAPACITY": BIG_PACK_MAH})
    ap = loop.ap
    loop.run(2.5)
    rec: dict = {}
    ok(ap.set_mode(Mode.GUIDED, loop.now))
    ok(ap.arm(loop.now))
    rec["landed_before"] = (ap.landed_state, ap.medium)
    ok(ap.takeoff(5.0, loop.now))
    t0 = loop.now
    states: set[int] = set()
    loop.run_until(lambda: ap.air.takeoff_done, 15.0,
                   lambda lp: states.add(lp.ap.landed_state))
    rec["takeoff_s"] = loop.now - t0
    rec["takeoff_states"] = states
    alt_err, pos_err = [], []
    hold = np.array(ap.air.hold_point[:2])

    def track(lp: ClosedLoop) -> None:
        alt_err.append(lp.truth_altitude - 5.0)
        pos_err.append(float(np.linalg.norm(np.array(lp.estimate.position_ned_m[:2]) - hold)))
    loop.heartbeat_links = set()  # the GCS goes silent on every link from here
    t_lost = max(ap.gcs.last.values())  # its last heartbeat
    loop.run(1.0)  # settle after the takeoff's end
    loop.run(3.0, track)
    rec["alt_err"] = np.array(alt_err)
    rec["pos_err"] = np.array(pos_err)
    rec["in_air"] = (ap.landed_state, ap.medium)
    rec["aqua_in_air"] = ap.set_mode(Mode.AQUA_AUTO, loop.now)
    n, e, _ = loop.estimate.position_ned_m
    ok(ap.reposition(*latlon(n - 3.0, e + 3.0), 5.0, loop.now))
    loop.run_until(lambda: ap.mode == Mode.RTL, 10.0)
    rec["failsafe_after_s"] = loop.now - t_lost
    loop.run_until(lambda: ap.air.landed, 40.0)
    loop.run(1.0)
    rec["landed"] = (ap.landed_state, ap.medium, ap.mode, loop.sim.medium)
    rec["landed_at"] = loop.truth_position[:2]
    rec["consumed_mah"] = loop.sim.aerial_reading.consumed_mah
    loop.heartbeat_links = {"wired"}
    loop.run(1.5)
    return loop, rec


def test_takes_off_from_the_ground_and_holds_5_m(ground_flight):
    _, rec = ground_flight
    assert rec["landed_before"] == (ON_GROUND, Medium.GROUND)
    assert M.MAV_LANDED_STATE_TAKEOFF in rec["takeoff_states"]
    assert rec["takeoff_s"] < 6.0
    assert np.max(np.abs(rec["alt_err"])) < 0.3  # the truth, against the 5 m asked
    assert np.max(rec["pos_err"]) < 0.5  # the estimate, against the hold point
    assert rec["in_air"] == (IN_AIR, Medium.AIR)


def test_aquatic_mode_refused_in_flight(ground_flight):
    _, rec = ground_flight
    outcome = rec["aqua_in_air"]
    assert outcome.result == DENIED
    assert outcome.reason == "AQUA_AUTO refused: not floating (flying)"


def test_gcs_loss_in_air_returns_home_and_lands_on_land(ground_flight):
    loop, rec = ground_flight
    assert 5.0 <= rec["failsafe_after_s"] < 5.05  # FS_GCS_TIMEOUT, default 5 s
    fired = loop.of_type(ev.FailsafeTriggered)
    assert fired[0] == ev.FailsafeTriggered("gcs", "RTL")
    assert "Failsafe GCS lost: RTL" in loop.texts()
    assert ev.ModeChanged(int(Mode.GUIDED), int(Mode.RTL), "failsafe: gcs") in loop.events
    assert rec["landed"] == (ON_GROUND, Medium.GROUND, Mode.RTL, Medium.GROUND)
    # home is where it armed (the estimate's frame), so it lands by the takeoff point
    assert np.linalg.norm(rec["landed_at"]) < 2.0
    assert 250.0 < rec["consumed_mah"] < BIG_PACK_MAH - 150.0  # before the low failsafe
    assert "Landed" in loop.texts()
    assert ev.FailsafeCleared("gcs") in loop.events  # the GCS came back, the mode stays
    assert loop.ap.mode == Mode.RTL
    assert_texts_fit(loop)


# --- the amphibious mission: AUTO to a splashdown, AQUA_AUTO under water, surfacing -----------

@pytest.fixture(scope="module")
def amphibious():
    loop = ClosedLoop.start()
    ap = loop.ap
    rec: dict = {}
    ok(ap.set_mission([
        home_item(),
        item(1, M.MAV_CMD_NAV_TAKEOFF, z=3.0),
        item(2, M.MAV_CMD_NAV_WAYPOINT, 4.0, 2.0, 3.0),
        item(3, M.MAV_CMD_NAV_WAYPOINT, 12.0, 2.0, 3.0),
        item(4, M.MAV_CMD_NAV_LAND, 12.0, 2.0, 0.0),
    ]))
    loop.run(2.5)
    ok(ap.set_mode(Mode.AUTO, loop.now))
    ok(ap.arm(loop.now))
    t0 = loop.now
    states: set[int] = set()
    loop.run_until(finished(loop), 30.0, lambda lp: states.add(lp.ap.landed_state))
    rec["auto_s"] = loop.now - t0
    rec["auto_states"] = states
    loop.run(1.0)
    rec["after_auto"] = (ap.mode, ap.landed_state, ap.medium, ap.armed, loop.sim.medium,
                         ap.active_battery, ap.mission_progress)
    rec["splash_truth"] = loop.truth_position
    rec["lipo_mah"] = loop.sim.aerial_reading.consumed_mah
    rec["n_auto_events"] = len(loop.events)
    # the aquatic phase: dive here to 1.5 m, swim 4 m north, inspect 5 s, come back, end
    n0, e0, _ = loop.estimate.position_ned_m
    aqua = [home_item(),
            item(1, M.MAV_CMD_NAV_WAYPOINT, z=-1.5),
            item(2, M.MAV_CMD_NAV_WAYPOINT, n0 + 4.0, e0, -1.5),
            item(3, M.MAV_CMD_NAV_LOITER_TIME, n0 + 4.0, e0, -1.5, p1=5.0),
            item(4, M.MAV_CMD_NAV_WAYPOINT, n0, e0, -1.5)]
    ok(ap.set_mission(aqua))
    rec["aqua_set"] = ap.set_mode(Mode.AQUA_AUTO, loop.now)
    loop.heartbeat_links = {"40m"}  # 2.4 GHz is dead under water; the 40 MHz link hears
    rec["aqua_start"] = (loop.now, np.array(loop.estimate.position_ned_m), loop.truth_position)
    depth, loiter = [], []

    def each(lp: ClosedLoop) -> None:
        if lp.ap.mission.current == 3 and lp.ap.medium == Medium.SUBMERGED:
            loiter.append((lp.now, float(lp.sim.state[2]),
                           np.array(lp.estimate.position_ned_m)))
        depth.append(float(lp.sim.state[2]))
    t1 = loop.now
    loop.run_until(finished(loop, 2), 120.0, each)
    rec["aqua_s"] = loop.now - t1
    rec["max_depth"] = max(depth)
    rec["loiter"] = loiter
    rec["ended"] = (ap.mode, ap.medium)
    loop.run_until(lambda: ap.medium == Medium.SURFACE and ap.water.phase == "float", 30.0)
    loop.run(2.0)
    rec["surfaced"] = (ap.mode, ap.medium, ap.landed_state, loop.sim.medium, ap.active_battery)
    rec["aqua_events"] = loop.events[rec["n_auto_events"]:]
    # and into the air again: GUIDED takeoff from the surface, then LAND on the water
    rec["guided"] = ap.set_mode(Mode.GUIDED, loop.now)
    rec["takeoff"] = ap.takeoff(2.0, loop.now)
    loop.run_until(lambda: ap.air.takeoff_done, 10.0)
    rec["airborne"] = (ap.medium, loop.truth_altitude)
    ok(ap.land(loop.now))
    loop.run_until(lambda: ap.air.landed, 15.0)
    loop.run(2.0)
    rec["floating_again"] = (ap.medium, ap.landed_state, loop.sim.medium)
    return loop, rec


def test_auto_mission_lands_on_the_river_and_floats(amphibious):
    loop, rec = amphibious
    mode, landed, medium, armed, truth, battery, progress = rec["after_auto"]
    assert mode == Mode.AUTO and armed
    assert landed == ON_GROUND and medium == Medium.SURFACE and truth == Medium.SURFACE
    assert battery == 1  # the NiMH powers what runs in the water
    assert progress == (4, 5, M.MISSION_STATE_COMPLETE)
    assert {M.MAV_LANDED_STATE_TAKEOFF, IN_AIR, M.MAV_LANDED_STATE_LANDING} <= \
        rec["auto_states"]
    assert rec["auto_s"] < 20.0
    assert 3.0 < rec["splash_truth"][0] < 43.0  # in the river
    assert rec["lipo_mah"] < 320.0
    events = loop.events[:rec["n_auto_events"]]
    assert [e.seq for e in events if isinstance(e, ev.ItemReached)] == [1, 2, 3, 4]
    assert [e.seq for e in events if isinstance(e, ev.CurrentChanged)] == [1, 2, 3, 4]
    assert "Splashdown: floating" in [e.text for e in events if isinstance(e, ev.StatusText)]


def test_aquatic_mission_dives_inspects_and_surfaces(amphibious):
    _, rec = amphibious
    ok(rec["aqua_set"])
    assert 1.4 < rec["max_depth"] < 1.75
    assert rec["ended"] == (Mode.AQUA_SURFACE, Medium.SUBMERGED)  # ended deep -> surfaces
    assert rec["surfaced"] == (Mode.AQUA_SURFACE, Medium.SURFACE, ON_GROUND, Medium.SURFACE, 1)
    events = rec["aqua_events"]
    assert [e.seq for e in events if isinstance(e, ev.ItemReached)] == [1, 2, 3, 4]
    assert ev.ModeChanged(int(Mode.AQUA_AUTO), int(Mode.AQUA_SURFACE), "mission end") in events
    # the inspection: 5 s at 1.5 m, holding its (dead-reckoned) position
    loiter = rec["loiter"]
    t = [r[0] for r in loiter]
    assert t[-1] - t[0] == pytest.approx(5.0, abs=0.1)
    assert all(abs(r[1] - 1.5) < 0.2 for r in loiter)
    target = rec["aqua_start"][1][:2] + np.array([4.0, 0.0])
    assert all(np.linalg.norm(r[2][:2] - target) < 1.0 for r in loiter)
    assert rec["aqua_s"] < 90.0


def test_takes_off_from_the_surface_after_the_dive_and_lands_on_the_water(amphibious):
    _, rec = amphibious
    ok(rec["guided"])
    ok(rec["takeoff"])
    medium, alt = rec["airborne"]
    assert medium == Medium.AIR and alt > 1.7
    assert rec["floating_again"] == (Medium.SURFACE, ON_GROUND, Medium.SURFACE)


def test_losing_only_the_2g4_link_under_water_is_no_failsafe(amphibious):
    _, rec = amphibious
    assert not [e for e in rec["aqua_events"] if isinstance(e, ev.FailsafeTriggered)]


def test_amphibious_texts_fit_statustext(amphibious):
    assert_texts_fit(amphibious[0])


# --- takeoff from the water, RTL over water ---------------------------------------------------

def test_takes_off_from_the_water_and_returns_to_splash_down():
    loop = ClosedLoop.start(position_ned=(20.0, 0.0, FLOAT_Z))
    ap = loop.ap
    loop.run(2.5)
    assert (ap.medium, ap.landed_state) == (Medium.SURFACE, ON_GROUND)
    ok(ap.set_mode(Mode.GUIDED, loop.now))
    ok(ap.arm(loop.now))
    start = loop.truth_position
    ok(ap.takeoff(3.0, loop.now))
    took = loop.run_until(lambda: ap.air.takeoff_done, 10.0)
    assert took < 5.0
    loop.run(0.5)
    assert ap.medium == Medium.AIR and loop.truth_altitude > 2.5
    n, e, _ = loop.estimate.position_ned_m
    ok(ap.reposition(*latlon(n, e + 5.0), 3.0, loop.now))
    loop.run(5.0)
    assert loop.truth_position[1] > start[1] + 4.0
    ok(ap.rtl(loop.now))
    peak = []
    loop.run_until(lambda: ap.air.landed, 30.0, lambda lp: peak.append(lp.truth_altitude))
    assert max(peak) > 6.5  # RTL_ALT 7 m
    loop.run(2.0)
    assert (ap.medium, ap.landed_state, loop.sim.medium) == \
        (Medium.SURFACE, ON_GROUND, Medium.SURFACE)
    assert np.linalg.norm(loop.truth_position[:2] - start[:2]) < 2.0  # back where it armed
    assert "Splashdown: floating" in loop.texts()
    assert ap.armed  # no auto-disarm on water: the aquatic phase may follow
    assert_texts_fit(loop)


# --- missions that cannot be flown where the vehicle is ----------------------------------------

def test_a_depth_waypoint_in_auto_stops_the_mission_and_loiters():
    loop = ClosedLoop.start()
    ap = loop.ap
    ok(ap.set_mission([home_item(), item(1, M.MAV_CMD_NAV_TAKEOFF, z=2.0),
                       item(2, M.MAV_CMD_NAV_WAYPOINT, 2.0, 0.0, -1.0),
                       item(3, M.MAV_CMD_NAV_LAND)]))
    loop.run(2.5)
    ok(ap.set_mode(Mode.AUTO, loop.now))
    ok(ap.arm(loop.now))
    loop.run_until(lambda: ap.mode != Mode.AUTO, 15.0)
    assert "Item 2 NAV_WAYPOINT z<0 needs AQUA_AUTO: stopped" in loop.texts()
    assert ap.mode == Mode.LOITER and not ap.air.landed
    loop.run(2.0)
    assert abs(loop.truth_altitude - 2.0) < 0.3  # holding
    assert ap.mission_progress[2] == M.MISSION_STATE_PAUSED
    ok(ap.set_mode(Mode.LAND, loop.now))
    loop.run_until(lambda: ap.air.landed, 15.0)
    loop.run(0.1)
    assert ap.medium == Medium.GROUND


def _dive(loop: ClosedLoop, depth: float) -> None:
    ap = loop.ap
    ok(ap.set_mode(Mode.AQUA_GUIDED, loop.now))
    ok(ap.arm(loop.now))
    ok(ap.reposition(math.nan, math.nan, -depth, loop.now))


def test_a_takeoff_item_under_water_stops_the_mission_and_holds_depth():
    loop = ClosedLoop.start(position_ned=(20.0, 0.0, FLOAT_Z))
    ap = loop.ap
    ok(ap.set_mission([home_item(), item(1, M.MAV_CMD_NAV_WAYPOINT, z=-1.0),
                       item(2, M.MAV_CMD_NAV_DELAY, p1=1.0),
                       item(3, M.MAV_CMD_NAV_TAKEOFF, z=3.0)]))
    loop.run(2.5)
    ok(ap.set_mode(Mode.AQUA_AUTO, loop.now))
    ok(ap.arm(loop.now))
    loop.run_until(lambda: ap.mode != Mode.AQUA_AUTO, 30.0)
    assert "Item 3 NAV_TAKEOFF can't fly under water: stopped" in loop.texts()
    assert ap.mode == Mode.AQUA_DEPTH_HOLD and ap.medium == Medium.SUBMERGED
    depth0 = float(loop.sim.state[2])
    loop.run(4.0)
    assert abs(float(loop.sim.state[2]) - depth0) < 0.15
    assert [e.seq for e in loop.of_type(ev.ItemReached)] == [1, 2]


# --- failsafes in the water -------------------------------------------------------------------

def test_aquatic_battery_critical_surfaces():
    loop = ClosedLoop.start(position_ned=(20.0, 0.0, FLOAT_Z))
    ap = loop.ap
    loop.run(2.5)
    _dive(loop, 1.0)
    loop.run_until(lambda: ap.medium == Medium.SUBMERGED and loop.estimate.depth_m > 0.9,
                   20.0)
    loop.run(1.0)
    sim = loop.sim
    sim.aquatic = type(sim.aquatic)(sim.aquatic.chemistry, sim.aquatic.capacity_mah,
                                    sim.aquatic.resistance_ohm, charge_used_mah=115.0)
    t0 = loop.now
    loop.run_until(lambda: ap.mode == Mode.AQUA_SURFACE, 10.0)
    assert loop.now - t0 < 3.0  # BATT_LOW_TIMER 2 s
    kinds = [e.kind for e in loop.of_type(ev.FailsafeTriggered)]
    assert "battery2_critical" in kinds
    assert any(t.startswith("Battery 2 critical") and t.endswith(": surface")
               for t in loop.texts())
    loop.run_until(lambda: ap.medium == Medium.SURFACE, 20.0)
    loop.run(2.0)
    assert loop.sim.medium == Medium.SURFACE and ap.landed_state == ON_GROUND
    assert_texts_fit(loop)


def test_maximum_depth_surfaces():
    loop = ClosedLoop.start(position_ned=(20.0, 0.0, FLOAT_Z), params={"AQUA_DEPTH_MAX": 0.6})
    ap = loop.ap
    loop.run(2.5)
    ok(ap.set_mode(Mode.AQUA_GUIDED, loop.now))
    ok(ap.arm(loop.now))
    refused = ap.reposition(math.nan, math.nan, -1.0, loop.now)
    assert refused.result == DENIED and refused.reason == \
        "Reposition refused: deeper than 0.6 m"
    ok(ap.set_mode(Mode.AQUA_MANUAL, loop.now))  # the pilot dives instead
    ok(ap.manual_control(0, 0, 0, 0, loop.now))  # z = 0: full down on the heave thruster
    deepest = []

    def each(lp: ClosedLoop) -> None:
        deepest.append(float(lp.sim.state[2]))
        if lp.now - lp.ap._sticks.t > 0.5:
            lp.ap.manual_control(0, 0, 0, 0, lp.now)
    loop.run_until(lambda: ap.mode == Mode.AQUA_SURFACE, 15.0, each)
    assert "Max depth 0.6 m exceeded: surfacing" in loop.texts()
    assert ev.FailsafeTriggered("depth", "surface") in loop.events
    loop.run_until(lambda: ap.medium == Medium.SURFACE, 20.0, each)
    assert max(deepest) < 0.9
    assert ev.FailsafeCleared("depth") in loop.events


def test_gcs_lost_on_every_link_under_water_surfaces_at_once_with_fs_aqua_gcs_1():
    loop = ClosedLoop.start(position_ned=(20.0, 0.0, FLOAT_Z), params={"FS_AQUA_GCS": 1})
    ap = loop.ap
    loop.run(2.5)
    _dive(loop, 1.0)
    loop.run_until(lambda: ap.medium == Medium.SUBMERGED, 20.0)
    loop.heartbeat_links = set()
    t0 = max(ap.gcs.last.values())
    loop.run_until(lambda: ap.mode == Mode.AQUA_SURFACE, 10.0)
    assert 5.0 <= loop.now - t0 < 5.05
    assert ev.FailsafeTriggered("gcs", "surface") in loop.events
    loop.run_until(lambda: ap.medium == Medium.SURFACE, 20.0)


# --- the pilot modes ----------------------------------------------------------------------------

def test_alt_hold_and_stabilize_fly_from_the_sticks():
    loop = ClosedLoop.start()
    ap = loop.ap
    loop.run(2.5)
    ok(ap.set_mode(Mode.ALT_HOLD, loop.now))
    ok(ap.manual_control(0, 0, 500, 0, loop.now))
    ok(ap.arm(loop.now))

    def sticks(x: float, y: float, z: float, r: float):
        return lambda lp: lp.ap.manual_control(x, y, z, r, lp.now) \
            if round(lp.now * 400) % 40 == 0 else None
    loop.run(1.0, sticks(0, 0, 500, 0))
    assert ap.air.landed and not ap._air_on  # centred throttle: stays on the ground
    loop.run(2.5, sticks(0, 0, 900, 0))  # full climb stick: PILOT_SPEED_UP 1.5 m/s
    assert not ap.air.landed and loop.truth_altitude > 1.5
    loop.run(1.0, sticks(0, 0, 500, 0))
    alt = []
    loop.run(2.0, lambda lp: (sticks(0, 0, 500, 0)(lp), alt.append(lp.truth_altitude)))
    assert max(alt) - min(alt) < 0.15  # centred: holds its height
    ok(ap.set_mode(Mode.STABILIZE, loop.now))
    roll = []
    loop.run(1.0, lambda lp: (sticks(0, 400, 500, 0)(lp),
                              roll.append(lp.estimate.euler_rad[0])))
    assert math.degrees(roll[-1]) == pytest.approx(0.4 * 25.0, abs=1.5)  # ANGLE_MAX 25°
    ok(ap.set_mode(Mode.ALT_HOLD, loop.now))
    loop.run_until(lambda: ap.air.landed, 15.0, sticks(0, 0, 0, 0))
    loop.run(0.1)
    assert ap.medium == Medium.GROUND and "Landed" in loop.texts()
