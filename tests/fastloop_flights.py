"""The closed-loop flights that pin the fast loop's behaviour: hover, an AUTO mission to a
splashdown, a dive and surfacing, a dead-reckoned swim under water, a takeoff from the water
with an RTL. Each is scripted in fixed spans of simulated time (multiples of the autopilot's
20 ms outer period, so a command always lands on a tick) and records the vehicle's truth
twice a second.

``python -m tests.fastloop_flights`` writes ``tests/data/fastloop_flights.npz``: the flights
as the step-by-step Python loop flew them before the loop was fused (issue 16), kept so that
any later loop is checked against the same trajectories (``tests/test_fastloop_flights.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from firmware_sim.autopilot.closed_loop import ClosedLoop
from firmware_sim.autopilot.modes import Mode
from firmware_sim.vehicle.hydrostatics import floating_equilibrium
from firmware_sim.vehicle.params import DEFAULT_PARAMS
from protocols.base import mavlink
from protocols.command import CommandOutcome
from protocols.mission import MissionItem
from world.geo import DEFAULT_HOME as HOME

DATA = Path(__file__).parent / "data" / "fastloop_flights.npz"
RECORD_PERIOD_S = 0.5
FLOAT_Z = floating_equilibrium(DEFAULT_PARAMS, 1000.0).centre_of_mass_depth_m
M = mavlink
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def _item(seq: int, cmd: int, n: float | None = None, e: float | None = None,
          z: float = 0.0, p1: float = 0.0) -> MissionItem:
    x = y = 0
    if n is not None:
        lat, lon, _ = HOME.ned_to_geodetic(n, e or 0.0, 0.0)
        x, y = round(lat * 1e7), round(lon * 1e7)
    return MissionItem(seq, REL, cmd, param1=p1, x=x, y=y, z=z)


def _ok(outcome: CommandOutcome) -> None:
    if outcome.result != M.MAV_RESULT_ACCEPTED:
        raise AssertionError(outcome.reason)


# Set to a callback to fly every step through ``ClosedLoop.step`` (``run``'s ``each``) instead
# of the fused runs: the flights must be the same either way.
EACH: list[Callable[[ClosedLoop], None] | None] = [None]


class Recorder:
    """Runs a loop in spans and keeps its truth state every RECORD_PERIOD_S."""

    def __init__(self, loop: ClosedLoop) -> None:
        self.loop = loop
        self.rows: list[np.ndarray] = [self._row()]

    def _row(self) -> np.ndarray:
        lp = self.loop
        return np.concatenate(([lp.now], lp.sim.state, lp.u))

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / RECORD_PERIOD_S)):
            self.loop.run(RECORD_PERIOD_S, EACH[0])
            self.rows.append(self._row())

    def array(self) -> np.ndarray:
        return np.array(self.rows)


def hover() -> np.ndarray:
    """From the slipway: GUIDED takeoff to 5 m, hold, LAND."""
    rec = Recorder(ClosedLoop.start())
    ap, lp = rec.loop.ap, rec.loop
    rec.run(3.0)
    _ok(ap.set_mode(Mode.GUIDED, lp.now))
    _ok(ap.arm(lp.now))
    _ok(ap.takeoff(5.0, lp.now))
    rec.run(15.0)
    _ok(ap.land(lp.now))
    rec.run(12.0)
    return rec.array()


def mission() -> np.ndarray:
    """AUTO: takeoff to 3 m, two waypoints, a landing on the river."""
    rec = Recorder(ClosedLoop.start())
    ap, lp = rec.loop.ap, rec.loop
    _ok(ap.set_mission([
        _item(0, M.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0),
        _item(1, M.MAV_CMD_NAV_TAKEOFF, z=3.0),
        _item(2, M.MAV_CMD_NAV_WAYPOINT, 4.0, 2.0, 3.0),
        _item(3, M.MAV_CMD_NAV_WAYPOINT, 12.0, 2.0, 3.0),
        _item(4, M.MAV_CMD_NAV_LAND, 12.0, 2.0, 0.0),
    ]))
    rec.run(2.5)
    _ok(ap.set_mode(Mode.AUTO, lp.now))
    _ok(ap.arm(lp.now))
    rec.run(30.0)
    return rec.array()


def dive_and_surface() -> np.ndarray:
    """Floating on the river: AQUA_GUIDED to 1 m deep, hold, AQUA_SURFACE."""
    rec = Recorder(ClosedLoop.start(position_ned=(20.0, 0.0, FLOAT_Z)))
    ap, lp = rec.loop.ap, rec.loop
    rec.run(2.5)
    _ok(ap.set_mode(Mode.AQUA_GUIDED, lp.now))
    _ok(ap.arm(lp.now))
    _ok(ap.reposition(math.nan, math.nan, -1.0, lp.now))
    lp.heartbeat_links = {"40m"}
    rec.run(15.0)
    _ok(ap.set_mode(Mode.AQUA_SURFACE, lp.now))
    rec.run(15.0)
    return rec.array()


def swim_dead_reckoned() -> np.ndarray:
    """AQUA_AUTO: dive to 1.5 m, swim 4 m north and back without GPS."""
    rec = Recorder(ClosedLoop.start(position_ned=(20.0, 0.0, FLOAT_Z)))
    ap, lp = rec.loop.ap, rec.loop
    _ok(ap.set_mission([
        _item(0, M.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0),
        _item(1, M.MAV_CMD_NAV_WAYPOINT, z=-1.5),
        _item(2, M.MAV_CMD_NAV_WAYPOINT, 24.0, 0.0, -1.5),
        _item(3, M.MAV_CMD_NAV_WAYPOINT, 20.0, 0.0, -1.5),
    ]))
    rec.run(2.5)
    _ok(ap.set_mode(Mode.AQUA_AUTO, lp.now))
    _ok(ap.arm(lp.now))
    lp.heartbeat_links = {"40m"}
    rec.run(45.0)
    return rec.array()


def takeoff_from_water() -> np.ndarray:
    """Floating: GUIDED takeoff to 3 m, 5 m east, RTL to a splashdown where it armed."""
    rec = Recorder(ClosedLoop.start(position_ned=(20.0, 0.0, FLOAT_Z)))
    ap, lp = rec.loop.ap, rec.loop
    rec.run(2.5)
    _ok(ap.set_mode(Mode.GUIDED, lp.now))
    _ok(ap.arm(lp.now))
    _ok(ap.takeoff(3.0, lp.now))
    rec.run(6.0)
    n, e, _ = lp.ap.est.position_ned_m if lp.ap.est is not None else (0.0, 0.0, 0.0)
    lat, lon, _ = HOME.ned_to_geodetic(n, e + 5.0, 0.0)
    _ok(ap.reposition(lat, lon, 3.0, lp.now))
    rec.run(6.0)
    _ok(ap.rtl(lp.now))
    rec.run(25.0)
    return rec.array()


FLIGHTS: dict[str, Callable[[], np.ndarray]] = {
    "hover": hover,
    "mission": mission,
    "dive_and_surface": dive_and_surface,
    "swim_dead_reckoned": swim_dead_reckoned,
    "takeoff_from_water": takeoff_from_water,
}

# Columns of a recorded row: time, the 20 states, the 7 inputs.
COLUMNS = 1 + 20 + 7


def main() -> None:
    flights = {name: fly() for name, fly in FLIGHTS.items()}
    DATA.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(DATA, **flights)
    for name, rows in flights.items():
        print(f"{name}: {rows.shape[0]} rows, {rows[-1, 0]:.1f} s")


if __name__ == "__main__":
    main()
