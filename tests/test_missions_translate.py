"""Phases to MAVLink mission items under ArduPilot's conventions, and back."""

from __future__ import annotations

import pytest

from missions import (
    AQUA_AUTO,
    AUTO,
    NE,
    ChangeSpeed,
    Delay,
    Dive,
    Land,
    LatLon,
    Loiter,
    Medium,
    Metadata,
    Phase,
    Plan,
    PlanError,
    ReturnToLaunch,
    Speeds,
    StartMedium,
    Surface,
    Takeoff,
    Waypoint,
    load_ready,
    phase_from_items,
    phases_from_missions,
    plan_from_items,
    to_missions,
)
from missions.translate import local_position
from protocols.base import mavlink as mav
from protocols.mission import MissionItem, validate_item

REL = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def _plan(*phases: Phase, **kw: object) -> Plan:
    return Plan(metadata=Metadata("t"), phases=phases, **kw)  # type: ignore[arg-type]


def test_conventions_of_every_item_kind() -> None:
    plan = _plan(
        Phase("out", Medium.AERIAL, (
            Takeoff(alt_m=2.0),
            ChangeSpeed(speed_m_s=2.0),
            Waypoint(position=NE(2.0, 0.0), alt_m=3.0, hold_s=1.5),
            Loiter(time_s=4.0, inspect=True),
            Delay(time_s=2.0),
            Land(position=NE(6.0, 0.0)),
        ), speeds=Speeds(speed_m_s=2.5, up_m_s=1.0, down_m_s=0.5)),
        Phase("dip", Medium.AQUATIC, (
            Dive(depth_m=1.0),
            Waypoint(position=NE(6.0, 2.0), depth_m=1.5),
            Loiter(time_s=10.0, depth_m=1.0),
            Surface(),
        )),
        Phase("back", Medium.AERIAL, (Takeoff(alt_m=1.5), ReturnToLaunch())),
    )
    out, dip, back = to_missions(plan)
    assert (out.mode, dip.mode, back.mode) == (AUTO, AQUA_AUTO, AUTO)
    assert (out.medium, dip.medium) == (Medium.AERIAL, Medium.AQUATIC)
    home = plan.home
    for mission in (out, dip, back):
        h = mission.items[0]
        # item 0 is home, absolute altitude
        assert (h.seq, h.command, h.frame) == (0, mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_FRAME_GLOBAL)
        assert (h.x, h.y, h.z) == (round(home.lat_deg * 1e7), round(home.lon_deg * 1e7),
                                   home.alt_m)
        assert [i.seq for i in mission.items] == list(range(len(mission.items)))
        for item in mission.items:
            assert validate_item(item, count=len(mission.items)) == mav.MAV_MISSION_ACCEPTED
    cmds = [(i.command, i.param1, i.param2, i.z) for i in out.items[1:]]
    assert cmds == [
        (mav.MAV_CMD_DO_CHANGE_SPEED, mav.SPEED_TYPE_GROUNDSPEED, 2.5, 0.0),
        (mav.MAV_CMD_DO_CHANGE_SPEED, mav.SPEED_TYPE_CLIMB_SPEED, 1.0, 0.0),
        (mav.MAV_CMD_DO_CHANGE_SPEED, mav.SPEED_TYPE_DESCENT_SPEED, 0.5, 0.0),
        (mav.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 2.0),
        (mav.MAV_CMD_DO_CHANGE_SPEED, mav.SPEED_TYPE_GROUNDSPEED, 2.0, 0.0),
        (mav.MAV_CMD_NAV_WAYPOINT, 1.5, 0.0, 3.0),
        (mav.MAV_CMD_NAV_LOITER_TIME, 4.0, 0.0, 3.0),  # here: the waypoint's position
        (mav.MAV_CMD_NAV_DELAY, 2.0, -1.0, 0.0),
        (mav.MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0),
    ]
    assert out.items[3].param3 == -1.0  # DO_CHANGE_SPEED: throttle unchanged
    assert out.plan_item == (None, None, None, None, 0, 1, 2, 3, 4, 5)
    assert out.seq_of(2) == 6
    assert out.items[7].x == out.items[6].x  # the loiter's "here" is written out
    # aquatic: waypoints in the relative frame with negative z
    assert [(i.command, i.frame, i.z) for i in dip.items[1:]] == [
        (mav.MAV_CMD_NAV_WAYPOINT, REL, -1.0),
        (mav.MAV_CMD_NAV_WAYPOINT, REL, -1.5),
        (mav.MAV_CMD_NAV_LOITER_TIME, REL, -1.0),
        (mav.MAV_CMD_NAV_WAYPOINT, REL, 0.0),
    ]
    land = out.items[-1]
    assert (dip.items[1].x, dip.items[1].y) == (land.x, land.y)  # dive straight down
    assert (back.items[1].x, back.items[1].y) == (dip.items[-1].x, dip.items[-1].y)
    assert back.items[2].command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH
    assert back.items[2].frame == mav.MAV_FRAME_MISSION


def test_missions_and_back_give_the_same_items_for_every_ready_plan() -> None:
    for name in ("bridge_inspection", "pipeline_inspection", "blackbox_search", "smoke"):
        plan = load_ready(name)
        missions = to_missions(plan)
        for local in (False, True):
            again = phases_from_missions(plan, [m.items for m in missions], local=local)
            assert [m.items for m in to_missions(again)] == [m.items for m in missions], name


def test_back_translation_names_what_mavlink_cannot_tell_apart() -> None:
    plan = load_ready("bridge_inspection")
    again = phases_from_missions(plan, [m.items for m in to_missions(plan)], local=True)
    fly, dive, ret = again.phases
    # inspect comes back as loiter, with the position it had
    assert fly.items[1] == Loiter(time_s=1.0, position=NE(12.0, 14.5), alt_m=3.5)
    assert fly.items[3] == Land(position=NE(16.0, 18.0))
    assert fly.speeds == Speeds(speed_m_s=3.0)
    # a depth waypoint straight below the landing is a dive; the last depth-0 one a surface
    assert dive.items[0] == Dive(depth_m=1.0, position=NE(16.0, 18.0))
    assert dive.items[-1] == Surface(position=NE(6.5, 1.0))
    assert dive.items[3] == Waypoint(position=NE(16.0, 18.0), depth_m=0.0)  # mid-phase
    assert ret.items == (Takeoff(alt_m=1.0), Land(position=NE(0.0, 0.0)))
    # names, constraints and descriptions stay the plan's
    assert [p.name for p in again.phases] == [p.name for p in plan.phases]
    assert again.constraints == plan.constraints


def test_local_positions_are_the_roundest_that_give_the_same_dege7() -> None:
    home = load_ready("smoke").home
    for n, e in ((16.0, 18.0), (12.3, -4.56), (0.001, 7.0), (-3.25, 1e3)):
        lat, lon, _ = home.ned_to_geodetic(n, e, 0.0)
        x, y = round(lat * 1e7), round(lon * 1e7)
        pos = local_position(home, x, y)
        assert (pos.north_m, pos.east_m) == pytest.approx((n, e), abs=0.006)
        back = home.ned_to_geodetic(pos.north_m, pos.east_m, 0.0)
        assert (round(back[0] * 1e7), round(back[1] * 1e7)) == (x, y)
    lat, lon, _ = home.ned_to_geodetic(16.0, 18.0, 0.0)
    assert local_position(home, round(lat * 1e7), round(lon * 1e7)) == NE(16.0, 18.0)


def _item(seq: int, command: int, z: float = 0.0, frame: int = REL, x: int = 517463000,
          y: int = -12585000, **params: float) -> MissionItem:
    return MissionItem(seq=seq, frame=frame, command=command, x=x, y=y, z=z, **params)


HOME = _item(0, mav.MAV_CMD_NAV_WAYPOINT, 56.0, frame=mav.MAV_FRAME_GLOBAL)


def test_foreign_missions_import() -> None:
    # Mission Planner style: relative frame 3 is fine, an absolute altitude is made relative,
    # lat/lon 0,0 means "here"
    items = [
        HOME,
        _item(1, mav.MAV_CMD_NAV_TAKEOFF, 5.0, x=0, y=0),
        _item(2, mav.MAV_CMD_NAV_WAYPOINT, 60.0, frame=mav.MAV_FRAME_GLOBAL, x=517464000),
        _item(3, mav.MAV_CMD_NAV_LOITER_TIME, 0.0, x=0, y=0, param1=5.0),
        _item(4, mav.MAV_CMD_NAV_LAND, 0.0, x=0, y=0),
    ]
    plan = plan_from_items(items, name="imported")
    phase = plan.phases[0]
    assert phase.medium is Medium.AERIAL
    assert phase.items == (
        Takeoff(alt_m=5.0),
        Waypoint(position=LatLon(51.7464, -1.2585), alt_m=4.0),
        Loiter(time_s=5.0, alt_m=0.0),
        Land(),
    )
    assert plan.start is StartMedium.GROUND and plan.start_position is None


def test_aquatic_missions_start_afloat_where_they_begin() -> None:
    items = [HOME, _item(1, mav.MAV_CMD_NAV_WAYPOINT, -1.0, x=517464000),
             _item(2, mav.MAV_CMD_NAV_WAYPOINT, -1.0, x=517464100),
             _item(3, mav.MAV_CMD_NAV_WAYPOINT, 0.0, x=517464100)]
    plan = plan_from_items(items)
    assert plan.phases[0].medium is Medium.AQUATIC
    assert plan.start is StartMedium.FLOATING
    assert plan.start_position == LatLon(51.7464, -1.2585)
    assert plan.phases[0].items[0] == Dive(depth_m=1.0, position=LatLon(51.7464, -1.2585))
    assert plan.phases[0].items[-1] == Surface(position=LatLon(51.74641, -1.2585))


def test_items_without_a_plan_equivalent_are_all_listed() -> None:
    items = [
        HOME,
        _item(1, mav.MAV_CMD_DO_JUMP, param1=1.0, param2=3.0),
        _item(2, mav.MAV_CMD_NAV_WAYPOINT, 5.0, frame=mav.MAV_FRAME_GLOBAL_TERRAIN_ALT),
        _item(3, mav.MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=-1.0),
        _item(4, mav.MAV_CMD_NAV_DELAY, param1=-1.0, param2=12.0),
        _item(5, mav.MAV_CMD_DO_SET_SERVO, param1=9.0),
    ]
    with pytest.raises(PlanError) as info:
        phase_from_items(items, name="x", medium=Medium.AERIAL)
    found = [str(i) for i in info.value.issues]
    assert found == [
        "items[1]: MAV_CMD_DO_JUMP (177) has no plan equivalent: the plan format (and this "
        "vehicle) flies takeoff, waypoint, loiter, land, RTL, delay and speed changes; unroll "
        "the jump into explicit items",
        "items[2]: MAV_CMD_NAV_WAYPOINT (16) in frame MAV_FRAME_GLOBAL_TERRAIN_ALT: only "
        "global frames with relative or absolute altitude are supported (the vehicle has no "
        "terrain database, and local frames have no place here)",
        "items[3]: MAV_CMD_DO_CHANGE_SPEED (178) with speed type 1 and speed -1 has no plan "
        "equivalent (a plan changes a horizontal, climb or descent speed to a positive value)",
        "items[4]: MAV_CMD_NAV_DELAY (93) until a time of day (param1 = -1) has no plan "
        "equivalent: give a delay in seconds",
        "items[5]: MAV_CMD_DO_SET_SERVO (183) has no plan equivalent: the plan format (and "
        "this vehicle) flies takeoff, waypoint, loiter, land, RTL, delay and speed changes",
    ]
    above = [HOME, _item(1, mav.MAV_CMD_NAV_WAYPOINT, -1.0), _item(2, mav.MAV_CMD_NAV_WAYPOINT,
                                                                  2.0)]
    with pytest.raises(PlanError, match="at 2 m above the surface in an aquatic mission"):
        phase_from_items(above, name="x", medium=Medium.AQUATIC)
    with pytest.raises(PlanError, match="the mission is empty"):
        plan_from_items([])


def test_leading_speeds_become_the_phase_speeds_only_in_order() -> None:
    speed = mav.MAV_CMD_DO_CHANGE_SPEED
    items = [HOME, _item(1, speed, param1=2.0, param2=1.0), _item(2, speed, param1=1.0,
                                                                  param2=2.0),
             _item(3, mav.MAV_CMD_NAV_TAKEOFF, 2.0)]
    phase = phase_from_items(items, name="x")
    # climb then horizontal: the horizontal one cannot go before it, so it stays an item
    assert phase.speeds == Speeds(up_m_s=1.0)
    assert phase.items[0] == ChangeSpeed(speed_m_s=2.0)
    (mission,) = to_missions(_plan(phase))
    assert [(i.command, i.param1, i.param2) for i in mission.items[1:4]] == [
        (speed, 2.0, 1.0), (speed, 1.0, 2.0), (mav.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0)]  # kept


def test_a_phase_naming_a_missing_vehicle_cannot_be_translated() -> None:
    plan = _plan(Phase("x", Medium.AERIAL, (Takeoff(alt_m=1.0),), vehicle="ghost"))
    with pytest.raises(ValueError, match="names vehicle 'ghost'"):
        to_missions(plan)
