"""A NAV_RETURN_TO_LAUNCH item in an AUTO mission flies the RTL sequence (the black-box plan's
last phase: takeoff from the water, then RTL). It used to raise inside the autopilot (the
mission executor called ``home_ned`` as a method; it is the autopilot's property), which
killed the SITL at the first RTL item."""

from __future__ import annotations

from firmware_sim.autopilot import events as ev
from firmware_sim.autopilot.closed_loop import ClosedLoop
from firmware_sim.autopilot.modes import Mode
from protocols.base import mavlink
from protocols.mission import MissionItem
from world.geo import DEFAULT_HOME as HOME

M = mavlink
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def _item(seq: int, cmd: int, n: float = 0.0, e: float = 0.0, z: float = 0.0) -> MissionItem:
    lat, lon, _ = HOME.ned_to_geodetic(n, e, 0.0)
    return MissionItem(seq, REL, cmd, x=round(lat * 1e7), y=round(lon * 1e7), z=z)


def test_an_rtl_item_in_auto_returns_and_lands() -> None:
    loop = ClosedLoop.start(params={"RTL_ALT": 400})
    ap = loop.ap
    loop.run(2.5)
    ap.set_mission([_item(0, M.MAV_CMD_NAV_WAYPOINT), _item(1, M.MAV_CMD_NAV_TAKEOFF, z=3.0),
                    _item(2, M.MAV_CMD_NAV_WAYPOINT, -4.0, 4.0, 3.0),
                    _item(3, M.MAV_CMD_NAV_RETURN_TO_LAUNCH)])
    assert ap.set_mode(Mode.AUTO, loop.now).result == M.MAV_RESULT_ACCEPTED
    assert ap.arm(loop.now).result == M.MAV_RESULT_ACCEPTED
    loop.run_until(lambda: ap.mission.current == 3, 30.0)
    loop.run_until(lambda: ap.air.landed, 40.0)
    loop.run(1.0)
    assert not ap.air.landed_on_water  # home is the slipway
    n, e, _ = loop.truth_position
    assert (n * n + e * e) ** 0.5 < 3.0  # back where it armed (the GPS's metres of error)
    assert not any("internal" in t.lower() for t in loop.texts())
    assert loop.of_type(ev.MissionFinished)
