"""The estimator (EKF) failsafe: ArduCopter's ekf_check on this estimator. Its monitor and
decisions as functions, then in closed loop: the GPS switched off in flight (the simulator's
SIM_GPS_DISABLE, as in ArduPilot's SITL) lands the vehicle, or holds its altitude, and a dive
(dead reckoning under water) never trips it."""

from __future__ import annotations

import math

import pytest

from firmware_sim.autopilot import events as ev
from firmware_sim.autopilot import failsafe
from firmware_sim.autopilot.closed_loop import ClosedLoop
from firmware_sim.autopilot.failsafe import EkfMonitor, ekf_decision, ekf_over_threshold
from firmware_sim.autopilot.modes import Mode
from firmware_sim.vehicle.hydrostatics import floating_equilibrium
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from firmware_sim.vehicle.params import replace as replace_params
from protocols.base import mavlink
from protocols.vocabulary import Medium

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
FLOAT_Z = floating_equilibrium(P, 1000.0).centre_of_mass_depth_m


def _run_checks(monitor: EkfMonitor, pattern: list[bool], t0: float = 0.0
                ) -> list[tuple[float, bool]]:
    """Feed ``pattern`` at 50 Hz, as the autopilot does: the changes and when."""
    out = []
    for k, over in enumerate(pattern):
        now = t0 + k * 0.02
        change = monitor.update(over, True, now)
        if change is not None:
            out.append((round(now, 3), change))
    return out


def test_it_fires_after_a_second_of_bad_checks_and_clears_after_as_many_good() -> None:
    m = EkfMonitor()
    # 10 checks at 10 Hz: the tenth bad check, 0.9 s after the first, fires
    changes = _run_checks(m, [True] * 60 + [False] * 60)
    assert changes == [(0.9, True), (2.1, False)]


def test_a_good_check_between_bad_ones_delays_it() -> None:
    m = EkfMonitor()
    # 5 bad checks (0 to 0.4 s), a good one (0.5 s: back to 4), then 6 more bad ones
    pattern = [True] * 25 + [False] * 5 + [True] * 60
    assert _run_checks(m, pattern)[0] == (1.1, True)


def test_disarmed_or_disabled_it_resets() -> None:
    m = EkfMonitor()
    _run_checks(m, [True] * 60)
    assert m.bad
    assert m.update(True, False, 2.0) is False  # the check stops applying: cleared
    assert (m.count, m.bad) == (0, False)
    assert m.update(True, False, 2.1) is None


@pytest.mark.parametrize(("pos", "vel", "ok", "thresh", "over"), [
    (0.1, 0.1, True, 0.8, False),
    (0.9, 0.1, True, 0.8, False),  # one ratio over is not enough
    (0.9, 0.85, True, 0.8, True),  # both
    (0.0, 0.0, False, 0.8, True),  # no position at all
    (0.9, 0.9, False, 0.0, False),  # disabled
])
def test_over_threshold(pos: float, vel: float, ok: bool, thresh: float, over: bool) -> None:
    assert ekf_over_threshold(pos, vel, ok, thresh) is over


@pytest.mark.parametrize(("flying", "mode", "action", "to"), [
    (True, Mode.GUIDED, 1, Mode.LAND),
    (True, Mode.AUTO, 2, Mode.ALT_HOLD),
    (True, Mode.LAND, 2, None),  # landing already
    (True, Mode.ALT_HOLD, 1, None),  # needs no position: warns
    (True, Mode.STABILIZE, 3, Mode.LAND),  # 3: in any aerial mode
    (False, Mode.GUIDED, 1, None),  # on the ground
])
def test_decision(flying: bool, mode: Mode, action: int, to: Mode | None) -> None:
    assert ekf_decision(flying, mode, action).mode == to


def _hovering(params: dict[str, float] | None = None) -> ClosedLoop:
    loop = ClosedLoop.start(vehicle=replace_params(P, lipo_capacity_mah=800.0),
                            params={"BATT_CAPACITY": 800.0, **(params or {})})
    ap = loop.ap
    loop.run(3.0)
    for outcome in (ap.set_mode(Mode.GUIDED, loop.now), ap.arm(loop.now),
                    ap.takeoff(4.0, loop.now)):
        assert outcome.result == ACCEPTED, outcome.reason
    loop.run_until(lambda: ap.air.takeoff_done, 15.0)
    loop.run(2.0)
    assert not loop.of_type(ev.FailsafeTriggered)
    return loop


def test_gps_lost_in_flight_lands() -> None:
    loop = _hovering()
    ap = loop.ap
    assert loop.params.set("SIM_GPS_DISABLE", 1).accepted
    t0 = loop.now
    loop.run(3.0)
    assert ap.mode == Mode.GUIDED  # a position lost a little while still counts
    loop.run_until(lambda: ap.mode == Mode.LAND, 5.0)
    # the receiver says "no fix" at its next sample (5 Hz); the position counts for
    # EKF_DEAD_RECKONING_S more, then ten bad checks at 10 Hz
    lost = failsafe.EKF_DEAD_RECKONING_S
    assert lost + 0.9 <= loop.now - t0 <= lost + 1.3
    assert ev.FailsafeTriggered("ekf", "LAND") in loop.events
    assert "EKF variance: LAND" in loop.texts()
    loop.run_until(lambda: ap.air.landed, 30.0)
    loop.run(1.0)
    assert ap.medium == Medium.GROUND and loop.truth_altitude < 0.2
    # the GPS back: the estimate recovers and the failsafe clears
    assert loop.params.set("SIM_GPS_DISABLE", 0).accepted
    loop.run_until(lambda: ev.FailsafeCleared("ekf") in loop.events, 10.0)


def test_fs_ekf_action_2_holds_the_altitude_instead() -> None:
    loop = _hovering({"FS_EKF_ACTION": 2})
    ap = loop.ap
    alt = loop.truth_altitude
    loop.params.set("SIM_GPS_DISABLE", 1)
    loop.run_until(lambda: ap.mode == Mode.ALT_HOLD, 10.0)
    assert ev.FailsafeTriggered("ekf", "ALT_HOLD") in loop.events
    loop.run(3.0)
    assert abs(loop.truth_altitude - alt) < 0.5 and not ap.air.landed


def test_fs_ekf_thresh_0_disables_it() -> None:
    loop = _hovering({"FS_EKF_THRESH": 0.0})
    loop.params.set("SIM_GPS_DISABLE", 1)
    loop.run(8.0)
    assert loop.ap.mode == Mode.GUIDED
    assert not [e for e in loop.of_type(ev.FailsafeTriggered) if e.kind == "ekf"]


def test_a_dive_without_gps_never_trips_it() -> None:
    loop = ClosedLoop.start(position_ned=(20.0, 0.0, FLOAT_Z))
    ap = loop.ap
    loop.run(2.5)
    assert ap.set_mode(Mode.AQUA_GUIDED, loop.now).result == ACCEPTED
    assert ap.arm(loop.now).result == ACCEPTED
    assert ap.reposition(math.nan, math.nan, -1.0, loop.now).result == ACCEPTED
    loop.heartbeat_links = {"40m"}
    loop.run_until(lambda: ap.medium == Medium.SUBMERGED, 20.0)
    loop.run(10.0)
    assert loop.estimate is not None and loop.estimate.dead_reckoning
    assert not [e for e in loop.of_type(ev.FailsafeTriggered) if e.kind == "ekf"]
    assert failsafe.EKF_CHECK_ITERATIONS == 10
