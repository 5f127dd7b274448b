"""Phases to MAVLink mission items under ArduPilot's conventions, and back."""

from __future__ import annotations

from dataclasses import replace

import pytest

from missions import (
    AQUA_AUTO,
    AUTO,
    NE,
    ChangeSpeed,
    Command,
    Delay,
    Dive,
    Domain,
    Jump,
    Land,
    LatLon,
    Loiter,
    Metadata,
    Phase,
    Plan,
    PlanError,
    ReturnToLaunch,
    Speeds,
    StartMedium,
    Surface,
    Takeoff,
    Vehicle,
    Waypoint,
    check,
    load_ready,
    phase_from_items,
    phases_from_missions,
    plan_from_items,
    to_missions,
)
from missions.commands import planning_item
from missions.translate import local_position
from protocols.base import mavlink as mav
from protocols.mission import MissionItem, validate_item

REL = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def _plan(*phases: Phase, **kw: object) -> Plan:
    return Plan(metadata=Metadata("t"), phases=phases, **kw)  # type: ignore[arg-type]


def test_conventions_of_every_item_kind() -> None:
    plan = _plan(
        Phase("out", Domain.AERIAL, (
            Takeoff(alt_m=2.0),
            ChangeSpeed(speed_m_s=2.0),
            Waypoint(position=NE(2.0, 0.0), alt_m=3.0, hold_s=1.5),
            Loiter(time_s=4.0, inspect=True),
            Delay(time_s=2.0),
            Land(position=NE(6.0, 0.0)),
        ), speeds=Speeds(speed_m_s=2.5, up_m_s=1.0, down_m_s=0.5)),
        Phase("dip", Domain.AQUATIC, (
            Dive(depth_m=1.0),
            Waypoint(position=NE(6.0, 2.0), depth_m=1.5),
            Loiter(time_s=10.0, depth_m=1.0),
            Surface(),
        )),
        Phase("back", Domain.AERIAL, (Takeoff(alt_m=1.5), ReturnToLaunch())),
    )
    out, dip, back = to_missions(plan)
    assert (out.mode, dip.mode, back.mode) == (AUTO, AQUA_AUTO, AUTO)
    assert (out.medium, dip.medium) == (Domain.AERIAL, Domain.AQUATIC)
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


def test_foreign_missions_import_exactly() -> None:
    # Mission Planner style: "here" (lat/lon 0, 0) items, an absolute altitude: no typed item
    # says them exactly, so each is kept as a Command, and the rules read what it does
    items = [
        HOME,
        _item(1, mav.MAV_CMD_NAV_TAKEOFF, 5.0, x=0, y=0),
        _item(2, mav.MAV_CMD_NAV_WAYPOINT, 60.0, frame=mav.MAV_FRAME_GLOBAL, x=517464000),
        _item(3, mav.MAV_CMD_NAV_LOITER_TIME, 0.0, x=0, y=0, param1=5.0),
        _item(4, mav.MAV_CMD_NAV_WAYPOINT, 4.0, x=517464100),  # a typed waypoint
        _item(5, mav.MAV_CMD_NAV_LAND, 0.0, x=0, y=0),
    ]
    plan = plan_from_items(items, name="imported")
    phase = plan.phases[0]
    assert phase.medium is Domain.AERIAL
    assert [type(i).__name__ for i in phase.items] == ["Command", "Command", "Command",
                                                       "Waypoint", "Command"]
    assert phase.items[0] == Command(command=mav.MAV_CMD_NAV_TAKEOFF, frame=REL, z=5.0)
    assert [planning_item(i, phase.medium, plan.home) for i in phase.items] == [
        Takeoff(alt_m=5.0),
        Waypoint(position=LatLon(51.7464, -1.2585), alt_m=4.0),
        Loiter(time_s=5.0),  # altitude 0: at the current height, as the executor loiters
        Waypoint(position=LatLon(51.74641, -1.2585), alt_m=4.0),
        Land(),
    ]
    assert plan.start is StartMedium.GROUND and plan.start_position is None
    (mission,) = to_missions(plan)
    assert [replace(i, current=0) for i in mission.items[1:]] == list(items[1:])
    report = check(replace(plan, vehicles=(Vehicle(aerial_battery_mah=1000.0),)))
    assert report.ok, report.issues


def test_aquatic_missions_start_afloat_where_they_begin() -> None:
    items = [HOME, _item(1, mav.MAV_CMD_NAV_WAYPOINT, -1.0, x=517464000),
             _item(2, mav.MAV_CMD_NAV_WAYPOINT, -1.0, x=517464100),
             _item(3, mav.MAV_CMD_NAV_WAYPOINT, 0.0, x=517464100)]
    plan = plan_from_items(items)
    assert plan.phases[0].medium is Domain.AQUATIC
    assert plan.start is StartMedium.FLOATING
    assert plan.start_position == LatLon(51.7464, -1.2585)
    assert plan.phases[0].items[0] == Dive(depth_m=1.0, position=LatLon(51.7464, -1.2585))
    assert plan.phases[0].items[-1] == Surface(position=LatLon(51.74641, -1.2585))


def test_every_command_converts_and_check_says_what_the_vehicle_does_with_it() -> None:
    items = [
        HOME,
        _item(1, mav.MAV_CMD_NAV_TAKEOFF, 5.0, x=0, y=0),
        _item(2, mav.MAV_CMD_DO_JUMP, frame=mav.MAV_FRAME_MISSION, x=0, y=0, param1=1.0,
              param2=3.0),
        _item(3, mav.MAV_CMD_NAV_WAYPOINT, 5.0, frame=mav.MAV_FRAME_GLOBAL_TERRAIN_ALT),
        _item(4, mav.MAV_CMD_DO_CHANGE_SPEED, x=0, y=0, param1=1.0, param2=-1.0),
        _item(5, mav.MAV_CMD_NAV_DELAY, x=0, y=0, param1=-1.0, param2=12.0),
        _item(6, mav.MAV_CMD_DO_SET_SERVO, x=0, y=0, param1=9.0, param2=1500.0),
        _item(7, mav.MAV_CMD_DO_GRIPPER, x=0, y=0, param1=1.0),
        _item(8, mav.MAV_CMD_NAV_VTOL_TAKEOFF, 5.0, x=0, y=0),
        _item(9, mav.MAV_CMD_DO_JUMP, x=0, y=0, param1=40.0, param2=1.0),
        _item(10, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, x=0, y=0),
    ]
    plan = plan_from_items(items)
    phase = plan.phases[0]
    assert phase.items[1] == Jump(to_item=0, repeat=3)  # seq 1 is the phase's item 0
    assert isinstance(phase.items[8], Command)  # a jump to no item stays as it is
    (mission,) = to_missions(plan)
    assert [replace(i, current=0) for i in mission.items[1:]] == list(items[1:])
    found = [str(i) for i in check(plan).issues if "battery" not in i.message
             and "2.4 GHz" not in i.message]
    assert found == [
        "phases[0].items[2]: NAV_WAYPOINT (16): frame GLOBAL_TERRAIN_ALT unsupported: the "
        "vehicle refuses this item at upload",
        "phases[0].items[4]: NAV_DELAY (93) until a time of day: the vehicle cannot wait for "
        "one, so it stops the mission here (give param1, a delay in seconds)",
        "phases[0].items[6]: warning: DO_GRIPPER (211): the vehicle does not run this "
        "command: it skips it in flight, with a message",
        "phases[0].items[7]: NAV_VTOL_TAKEOFF (84): the vehicle does not fly this navigation "
        "command (it skips it in flight), so the mission would not go as written",
        "phases[0].items[8]: DO_JUMP (177): jump target 40 is not an item of 0..10: the "
        "vehicle refuses this item at upload",
    ]
    # what MAVLink cannot hold at all stays a problem of the file: an aquatic waypoint above
    # the surface is kept, and check says so
    above = [HOME, _item(1, mav.MAV_CMD_NAV_WAYPOINT, -1.0), _item(2, mav.MAV_CMD_NAV_WAYPOINT,
                                                                  2.0)]
    phase = phase_from_items(above, name="x", medium=Domain.AQUATIC)
    assert isinstance(phase.items[1], Command)
    with pytest.raises(PlanError, match="the mission is empty"):
        plan_from_items([])


def _speed(seq: int, kind: float, value: float, **kw: object) -> MissionItem:
    fields = dict(frame=mav.MAV_FRAME_MISSION, x=0, y=0, param1=kind, param2=value,
                  param3=-1.0)
    fields.update(kw)  # type: ignore[arg-type]
    return _item(seq, mav.MAV_CMD_DO_CHANGE_SPEED, **fields)  # type: ignore[arg-type]


def test_leading_speeds_become_the_phase_speeds_only_in_order() -> None:
    speed = mav.MAV_CMD_DO_CHANGE_SPEED
    items = [HOME, _speed(1, 2.0, 1.0), _speed(2, 1.0, 2.0),
             _item(3, mav.MAV_CMD_NAV_TAKEOFF, 2.0)]
    phase = phase_from_items(items, name="x")
    # climb then horizontal: the horizontal one cannot go before it, so it stays an item
    assert phase.speeds == Speeds(up_m_s=1.0)
    assert phase.items[0] == ChangeSpeed(speed_m_s=2.0)
    (mission,) = to_missions(_plan(phase))
    assert [(i.command, i.param1, i.param2) for i in mission.items[1:4]] == [
        (speed, 2.0, 1.0), (speed, 1.0, 2.0), (mav.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0)]  # kept
    # not as to_missions writes them (an airspeed, a throttle, another frame): kept as they
    # are, as Commands
    for odd in (_speed(1, 0.0, 2.0), _speed(1, 1.0, 2.0, param3=0.0),
                _speed(1, 1.0, 2.0, frame=REL)):
        plan = plan_from_items([HOME, odd, _item(2, mav.MAV_CMD_NAV_TAKEOFF, 2.0, x=0, y=0)])
        assert plan.phases[0].speeds == Speeds()
        assert isinstance(plan.phases[0].items[0], Command)
        assert replace(to_missions(plan)[0].items[1], current=0) == odd
    # a jump's target is never absorbed into the phase's speeds
    looped = plan_from_items([HOME, _speed(1, 1.0, 2.0),
                              _item(2, mav.MAV_CMD_NAV_TAKEOFF, 2.0, x=0, y=0),
                              _item(3, mav.MAV_CMD_DO_JUMP, frame=mav.MAV_FRAME_MISSION, x=0,
                                    y=0, param1=1.0, param2=1.0)])
    assert looped.phases[0].speeds == Speeds()
    assert looped.phases[0].items[2] == Jump(to_item=0, repeat=1)


def test_a_phase_naming_a_missing_vehicle_cannot_be_translated() -> None:
    plan = _plan(Phase("x", Domain.AERIAL, (Takeoff(alt_m=1.0),), vehicle="ghost"))
    with pytest.raises(ValueError, match="names vehicle 'ghost'"):
        to_missions(plan)
