"""The geofence and rally points: the zones, the breach actions in air and in water, RTL to
the nearest rally point, arming outside the fence, and fence/rally lists over the mission
protocol (the vehicle's server)."""

from __future__ import annotations

import math

import pytest

from firmware_sim.autopilot import events as ev
from firmware_sim.autopilot import fence
from firmware_sim.autopilot.closed_loop import ClosedLoop
from firmware_sim.autopilot.modes import Mode
from firmware_sim.vehicle.hydrostatics import floating_equilibrium
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from protocols.base import Peer, mavlink
from protocols.mission import (
    FENCE,
    RALLY,
    MissionItem,
    MissionReplaced,
    MissionServer,
    UploadFailed,
)
from protocols.vocabulary import Medium
from world.geo import DEFAULT_HOME as HOME

M = mavlink
FLOAT_Z = floating_equilibrium(P, 1000.0).centre_of_mass_depth_m
ACCEPTED = M.MAV_RESULT_ACCEPTED


def _at(seq: int, cmd: int, n: float, e: float, p1: float = 0.0, z: float = 0.0,
        mission_type: int = FENCE) -> MissionItem:
    lat, lon, _ = HOME.ned_to_geodetic(n, e, 0.0)
    return MissionItem(seq, M.MAV_FRAME_GLOBAL_INT, cmd, param1=p1, x=round(lat * 1e7),
                       y=round(lon * 1e7), z=z, mission_type=mission_type)


def _square(half: float, inclusion: bool = True, first: int = 0,
            centre: tuple[float, float] = (0.0, 0.0)) -> list[MissionItem]:
    cmd = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if inclusion else \
        M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    n0, e0 = centre
    corners = [(n0 - half, e0 - half), (n0 - half, e0 + half), (n0 + half, e0 + half),
               (n0 + half, e0 - half)]
    return [_at(first + i, cmd, n, e, p1=4) for i, (n, e) in enumerate(corners)]


def ok(outcome) -> None:
    assert outcome.result == ACCEPTED, outcome.reason


# -- the zones ---------------------------------------------------------------------------------

def test_the_zones_inclusion_exclusion_altitude_depth_and_the_home_circle():
    zones = fence.zones_from_items(
        [*_square(10.0), _at(4, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 5.0, 5.0, p1=2.0)],
        lambda lat, lon: HOME.geodetic_to_ned(lat, lon, HOME.alt_m)[:2])
    limits = fence.Limits(alt_max_m=20.0, radius_m=50.0, depth_max_m=2.0)

    def b(n, e, alt=5.0, depth=0.0):
        return fence.breaches(zones, limits, n, e, alt, depth, (0.0, 0.0))

    assert b(0.0, 0.0) == frozenset()
    assert b(12.0, 0.0) == {"zone"}  # outside the inclusion square
    assert b(5.5, 5.0) == {"zone"}  # inside the exclusion circle
    assert b(0.0, 0.0, alt=21.0) == {"altitude"}
    assert b(0.0, 0.0, alt=0.0, depth=2.5) == {"depth"}
    far = fence.Limits(types=fence.TYPE_CIRCLE, radius_m=50.0)
    assert fence.breaches(zones, far, 60.0, 0.0, 5.0, 0.0, (0.0, 0.0)) == {"circle"}
    # Arming, as ArduPilot's: refused for a breach, not for standing within FENCE_MARGIN.
    assert fence.arming_allowed(zones, limits, 0.0, -9.0, (0.0, 0.0))  # 1 m inside the edge
    assert not fence.arming_allowed(zones, limits, 0.0, -11.0, (0.0, 0.0))  # 1 m outside
    assert not fence.arming_allowed(zones, limits, 5.5, 5.0, (0.0, 0.0))  # in the exclusion


# -- breaches in flight ------------------------------------------------------------------------

def _fly_out(action: int, params: dict | None = None) -> ClosedLoop:
    """Take off inside a 20 m square fence and fly north out of it."""
    loop = ClosedLoop.start(params={"FENCE_ENABLE": 1, "FENCE_ACTION": action,
                                    "RTL_ALT": 400, **(params or {})})
    ap = loop.ap
    ap.set_fence(_square(10.0, centre=(-5.0, 0.0)))  # home at 5 m from the north edge
    loop.run(2.5)
    ok(ap.set_mode(Mode.GUIDED, loop.now))
    ok(ap.arm(loop.now))
    ok(ap.takeoff(3.0, loop.now))
    loop.run_until(lambda: ap.air.phase == "hold", 20.0)
    lat, lon, _ = HOME.ned_to_geodetic(-20.0, 0.0, 0.0)  # 5 m beyond the south edge
    ok(ap.reposition(lat, lon, 3.0, loop.now))
    loop.run_until(lambda: ap.mode != Mode.GUIDED, 30.0)
    return loop


def test_a_breach_in_the_air_with_action_1_returns_home_and_lands():
    loop = _fly_out(fence.ACTION_RTL)
    ap = loop.ap
    assert ap.mode == Mode.RTL
    assert "Fence breach: zone" in loop.texts()
    assert ev.FailsafeTriggered("fence", "rtl") in loop.events
    assert loop.truth_position[0] < -15.0 + 1.0  # it was past the edge (at -15 m)
    assert ap.fence_status == (True, True, True)
    loop.run_until(lambda: ap.air.landed, 40.0)
    n, e, _ = loop.truth_position
    assert math.hypot(n, e) < 3.0
    assert ap.fence_status == (True, True, False)
    assert "Fence breach cleared" in loop.texts()


def test_a_breach_with_action_2_lands_where_it_is():
    loop = _fly_out(fence.ACTION_LAND)
    ap = loop.ap
    assert ap.mode == Mode.LAND
    loop.run_until(lambda: ap.air.landed, 30.0)
    assert loop.truth_position[0] < -14.0  # outside, where the breach stopped it


def test_action_0_only_reports():
    loop = ClosedLoop.start(params={"FENCE_ENABLE": 1, "FENCE_ACTION": 0,
                                    "FENCE_ALT_MAX": 4.0})
    ap = loop.ap
    loop.run(2.5)
    ok(ap.set_mode(Mode.GUIDED, loop.now))
    ok(ap.arm(loop.now))
    ok(ap.takeoff(6.0, loop.now))
    loop.run_until(lambda: "Fence breach: altitude" in loop.texts(), 20.0)
    loop.run(1.0)
    assert ap.mode == Mode.GUIDED
    assert ap.fence_status == (True, True, True)


def test_a_depth_breach_under_water_surfaces():
    loop = ClosedLoop.start(position_ned=(20.0, 0.0, FLOAT_Z),
                            params={"FENCE_ENABLE": 1, "FENCE_DEPTH_MAX": 0.5,
                                    "FENCE_TYPE": fence.TYPE_DEPTH_MAX})
    ap = loop.ap
    loop.run(2.5)
    ok(ap.set_mode(Mode.AQUA_GUIDED, loop.now))
    ok(ap.arm(loop.now))
    ok(ap.reposition(math.nan, math.nan, -1.0, loop.now))
    loop.run_until(lambda: ap.mode == Mode.AQUA_SURFACE, 30.0)
    assert "Fence breach: depth" in loop.texts()
    assert ev.FailsafeTriggered("fence", "surface") in loop.events
    loop.run_until(lambda: ap.medium == Medium.SURFACE, 30.0)


def test_a_zone_breach_under_water_surfaces():
    loop = ClosedLoop.start(position_ned=(20.0, 0.0, FLOAT_Z),
                            params={"FENCE_ENABLE": 1, "FENCE_TYPE": fence.TYPE_ZONES})
    ap = loop.ap
    ap.set_fence(_square(6.0, centre=(20.0, 0.0)))
    loop.run(2.5)
    ok(ap.set_mode(Mode.AQUA_GUIDED, loop.now))
    ok(ap.arm(loop.now))
    lat, lon, _ = HOME.ned_to_geodetic(32.0, 0.0, 0.0)
    ok(ap.reposition(lat, lon, -0.5, loop.now))
    loop.run_until(lambda: ap.mode == Mode.AQUA_SURFACE, 60.0)
    assert "Fence breach: zone" in loop.texts()
    n = float(loop.truth_position[0])
    assert 21.0 < n < 28.0  # stopped near the edge at 26 m (dead-reckoned), short of 32 m


def test_arming_outside_the_fence_is_refused_and_do_fence_enable_switches_it():
    loop = ClosedLoop.start(params={"FENCE_ENABLE": 1})
    ap = loop.ap
    ap.set_fence(_square(5.0, centre=(20.0, 20.0)))  # home is outside it
    loop.run(2.5)
    ok(ap.set_mode(Mode.GUIDED, loop.now))
    refused = ap.arm(loop.now)
    assert refused.result != ACCEPTED and refused.reason == "PreArm: vehicle outside fence"
    ap.fence_enable(0)
    assert ap.fence_status == (True, False, False)
    ok(ap.arm(loop.now))


def test_arming_inside_the_fence_but_within_its_margin_is_allowed_as_ardupilot_does():
    # Home 10 m from every edge of the square, FENCE_MARGIN 15: within the margin, not out.
    loop = ClosedLoop.start(params={"FENCE_ENABLE": 1, "FENCE_MARGIN": 15.0})
    ap = loop.ap
    ap.set_fence(_square(10.0))
    loop.run(2.5)
    ok(ap.set_mode(Mode.GUIDED, loop.now))
    ok(ap.arm(loop.now))


def test_rtl_goes_to_the_nearest_rally_point():
    loop = ClosedLoop.start(params={"RTL_ALT": 400})
    ap = loop.ap
    ap.set_rally([_at(0, M.MAV_CMD_NAV_RALLY_POINT, -12.0, 4.0, z=5.0, mission_type=RALLY),
                  _at(1, M.MAV_CMD_NAV_RALLY_POINT, 30.0, -30.0, z=5.0, mission_type=RALLY)])
    loop.run(2.5)
    ok(ap.set_mode(Mode.GUIDED, loop.now))
    ok(ap.arm(loop.now))
    ok(ap.takeoff(3.0, loop.now))
    loop.run_until(lambda: ap.air.phase == "hold", 20.0)
    lat, lon, _ = HOME.ned_to_geodetic(-16.0, 4.0, 0.0)
    ok(ap.reposition(lat, lon, 3.0, loop.now))
    loop.run(12.0)
    ok(ap.rtl(loop.now))
    loop.run_until(lambda: ap.air.landed, 40.0)
    n, e, _ = loop.truth_position
    assert math.hypot(n + 12.0, e - 4.0) < 3.0  # at the rally point, not at home


# -- fence and rally lists over the mission protocol -------------------------------------------

def _upload(server: MissionServer, items: list[MissionItem], mission_type: int):
    gcs = Peer(255, 190)

    def send(msg):
        msg._header = type("H", (), {"srcSystem": gcs.system, "srcComponent": gcs.component})()
        return server.receive(msg, 0.0)

    replies = send(M.MAVLink_mission_count_message(1, 1, len(items), mission_type))
    for item in items:
        replies = send(item.to_message(Peer(1, 1)))
    return replies[-1]


def test_the_vehicle_keeps_fence_and_rally_lists_beside_the_mission():
    server = MissionServer(1, 1, supported_types=(0, FENCE, RALLY))
    fence_items = [*_square(10.0), _at(4, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 2.0, 2.0, p1=1.5)]
    ack = _upload(server, fence_items, FENCE)
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, FENCE)
    rally = [_at(0, M.MAV_CMD_NAV_RALLY_POINT, 5.0, 5.0, z=10.0, mission_type=RALLY)]
    assert _upload(server, rally, RALLY).type == M.MAV_MISSION_ACCEPTED
    assert server.items_of(FENCE) == tuple(fence_items)
    assert server.items_of(RALLY) == tuple(rally)
    assert server.items == ()
    kinds = [(type(e).__name__, getattr(e, "mission_type", None)) for e in server.take_events()]
    assert kinds == [("MissionReplaced", FENCE), ("MissionReplaced", RALLY)]


@pytest.mark.parametrize(("items", "reason"), [
    (_square(10.0)[:3], "fence: item 0 starts a polygon of 4 vertices, but the next 4 items "
                        "are not all its vertices (MAV_MISSION_INVALID)"),
    ([_at(0, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0.0, 0.0, p1=0.0)],
     "fence item 0 NAV_FENCE_CIRCLE_INCLUSION: radius must be 0..100000 m, got 0 "
     "(MAV_MISSION_INVALID_PARAM1)"),
    ([_at(0, M.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0)],
     "fence item 0 NAV_WAYPOINT: not supported by this vehicle (MAV_MISSION_UNSUPPORTED)"),
])
def test_a_broken_fence_is_refused_whole_with_its_reason(items, reason):
    server = MissionServer(1, 1, supported_types=(0, FENCE, RALLY),
                           fence=_square(20.0))
    ack = _upload(server, items, FENCE)
    assert ack.type != M.MAV_MISSION_ACCEPTED and ack.mission_type == FENCE
    failed = [e for e in server.take_events() if isinstance(e, UploadFailed)]
    assert [str(f.reason) for f in failed] == [reason]
    assert server.items_of(FENCE) == tuple(_square(20.0))  # the old fence stays
    assert not [e for e in server.take_events() if isinstance(e, MissionReplaced)]
