"""BRAKE (custom_mode 17), the mode MAVSDK's ``hold()`` and QGroundControl's pause ask for:
in the air it stops as hard as the tilt limit allows and holds where it stopped; on the ground
it is armable with the motors off (MAVSDK switches to it before arming after a landing); in the
water it is the aquatic hold, AQUA_GUIDED holding position and depth. Physics, sensors and the
estimator in the loop (simulated time only), as in test_autopilot_flight.py."""

from __future__ import annotations

import math

import numpy as np

from firmware_sim.autopilot.closed_loop import ClosedLoop
from firmware_sim.autopilot.modes import Mode, resolve
from firmware_sim.vehicle.hydrostatics import floating_equilibrium
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from protocols.base import mavlink
from protocols.vocabulary import Medium
from world.geo import DEFAULT_HOME as HOME

M = mavlink
FLOAT_Z = floating_equilibrium(P, 1000.0).centre_of_mass_depth_m


def ok(outcome) -> None:
    assert outcome.result == M.MAV_RESULT_ACCEPTED, outcome.reason


def latlon(n: float, e: float) -> tuple[float, float]:
    lat, lon, _ = HOME.ned_to_geodetic(n, e, 0.0)
    return lat, lon


def speed(loop: ClosedLoop) -> float:
    """The true horizontal speed (m/s)."""
    vn, ve, _ = loop.sim.state[7:10]
    return math.hypot(float(vn), float(ve))


def test_brake_in_flight_stops_harder_than_loiter_and_holds():
    def cruise() -> ClosedLoop:
        loop = ClosedLoop.start()
        ap = loop.ap
        loop.run(2.5)
        ok(ap.set_mode(Mode.GUIDED, loop.now))
        ok(ap.arm(loop.now))
        ok(ap.takeoff(5.0, loop.now))
        loop.run_until(lambda: ap.air.takeoff_done, 15.0)
        ok(ap.reposition(*latlon(-40.0, 0.0), 5.0, loop.now))  # far: it cruises at 3 m/s
        loop.run_until(lambda: speed(loop) > 2.8, 20.0)
        return loop

    def stop(loop: ClosedLoop, mode: Mode) -> tuple[float, float]:
        """(distance from where the stop began to where the vehicle came to rest, time)."""
        start, t0 = loop.truth_position.copy(), loop.now
        ok(loop.ap.set_mode(mode, loop.now))
        loop.run(0.5)
        loop.run_until(lambda: speed(loop) < 0.1, 10.0)
        return float(np.linalg.norm(loop.truth_position[:2] - start[:2])), loop.now - t0

    loop = cruise()
    yaw = loop.estimate.euler_rad[2]
    brake_m, brake_s = stop(loop, Mode.BRAKE)
    assert loop.ap.mode == Mode.BRAKE
    assert brake_m < 2.0 and brake_s < 2.0  # 3 m/s: about 1.6 m in 1 s
    rest, hold = loop.truth_position.copy(), np.array(loop.ap.air.hold_point[:2])
    track: list[tuple[float, float, float]] = []
    loop.run(5.0, lambda lp: track.append((
        float(np.linalg.norm(np.array(lp.estimate.position_ned_m[:2]) - hold)),
        float(np.linalg.norm(lp.truth_position[:2] - rest[:2])), lp.truth_altitude)))
    # holds where it stopped: its estimate on the hold point (the truth moves only as much
    # as the GPS-based estimate wanders)
    assert max(est for est, _, _ in track) < 0.5
    assert max(truth for _, truth, _ in track) < 1.0
    assert all(abs(alt - 5.0) < 0.3 for _, _, alt in track)
    assert abs(loop.estimate.euler_rad[2] - yaw) < math.radians(5.0)  # heading held
    assert loop.ap.landed_state == M.MAV_LANDED_STATE_IN_AIR

    loiter_m, _ = stop(cruise(), Mode.LOITER)  # LOITER glides to its stopping point
    assert brake_m < loiter_m


def test_brake_stops_a_climb_and_holds_the_height():
    loop = ClosedLoop.start()
    ap = loop.ap
    loop.run(2.5)
    ok(ap.set_mode(Mode.GUIDED, loop.now))
    ok(ap.arm(loop.now))
    ok(ap.takeoff(8.0, loop.now))
    loop.run_until(lambda: loop.truth_altitude > 3.0, 15.0)
    ok(ap.set_mode(Mode.BRAKE, loop.now))
    loop.run(3.0)
    alt = loop.truth_altitude
    assert 3.0 < alt < 4.5  # stopped soon after, nowhere near 8 m
    loop.run(3.0)
    assert abs(loop.truth_altitude - alt) < 0.3


def test_arms_in_brake_after_a_landing_and_takes_off_from_there():
    """MAVSDK's arm() after a landing (mode still LAND): BRAKE first, then arm."""
    loop = ClosedLoop.start(params={"DISARM_DELAY": 2})
    ap = loop.ap
    loop.run(2.5)
    ok(ap.set_mode(Mode.GUIDED, loop.now))
    ok(ap.arm(loop.now))
    ok(ap.takeoff(2.0, loop.now))
    loop.run_until(lambda: ap.air.takeoff_done, 15.0)
    ok(ap.land(loop.now))
    loop.run_until(lambda: not ap.armed, 30.0)
    assert ap.mode == Mode.LAND
    assert ap.arm(loop.now).reason == "PreArm: Mode LAND not armable"
    loop.run(0.5)
    assert ap.prearm_healthy  # yet "armable" as MAVSDK and QGroundControl read it
    ok(ap.set_mode(Mode.BRAKE, loop.now))
    ok(ap.arm(loop.now))
    loop.run(1.0)
    assert ap.air.landed and max(loop.u[:4]) == 0.0  # armed in BRAKE: motors off
    ok(ap.set_mode(Mode.GUIDED, loop.now))
    ok(ap.takeoff(2.0, loop.now))
    loop.run_until(lambda: ap.air.takeoff_done, 15.0)
    assert loop.truth_altitude > 1.5


def test_brake_in_the_water_is_the_aquatic_hold():
    loop = ClosedLoop.start(position_ned=(20.0, 0.0, FLOAT_Z))
    ap = loop.ap
    loop.run(2.5)
    ok(ap.set_mode(Mode.AQUA_GUIDED, loop.now))
    ok(ap.arm(loop.now))
    ok(ap.reposition(*latlon(40.0, 0.0), -1.0, loop.now))  # swim away, diving to 1 m
    loop.run_until(lambda: loop.estimate.depth_m > 0.6 and speed(loop) > 0.15, 60.0)
    assert ap.medium == Medium.SUBMERGED
    ok(ap.set_mode(Mode.BRAKE, loop.now))
    assert ap.mode == Mode.AQUA_GUIDED  # the aquatic hold, not an aerial mode under water
    loop.run(4.0)
    assert "BRAKE in water: AQUA_GUIDED holds here" in loop.texts()
    rest, depth = loop.truth_position.copy(), float(loop.sim.state[2])
    loop.run(6.0)
    assert float(np.linalg.norm(loop.truth_position[:2] - rest[:2])) < 0.5
    assert abs(float(loop.sim.state[2]) - depth) < 0.15
    assert speed(loop) < 0.1


def test_brake_request_by_where_the_vehicle_is():
    both = (Mode.AQUA_GUIDED, Mode.AQUA_DEPTH_HOLD)
    assert resolve(Mode.AUTO, Mode.BRAKE, Medium.AIR, position_ok=True) == Mode.BRAKE
    # floating after a splashdown in an aerial mode: aerial BRAKE (it floats, motors off)
    assert resolve(Mode.LAND, Mode.BRAKE, Medium.SURFACE, position_ok=True) == Mode.BRAKE
    assert resolve(Mode.AQUA_AUTO, Mode.BRAKE, Medium.SURFACE, position_ok=True) == both[0]
    assert resolve(Mode.AQUA_AUTO, Mode.BRAKE, Medium.SUBMERGED, position_ok=False) == both[1]
    assert resolve(Mode.LAND, Mode.BRAKE, Medium.SUBMERGED, position_ok=True) == both[0]
    assert resolve(Mode.AQUA_AUTO, Mode.GUIDED, Medium.SURFACE, position_ok=True) == Mode.GUIDED
