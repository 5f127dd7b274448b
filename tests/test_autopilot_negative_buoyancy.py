"""A vehicle heavier than its liquid (the pipeline plan's oil: 870 kg/m³ against the vehicle's
915) sinks with its thrusters off. The autopilot holds it at the surface with the heave
thruster: from the splashdown on (an aerial mode, before the ground station switches to
AQUA_AUTO), at AQUA_SURFACE's end, for depth-0 targets and in AQUA_DEPTH_HOLD; it takes off
from there; the NiMH-critical failsafe takes off and RTLs. A vehicle that floats still floats
with every motor off. Closed loop (physics, sensors, estimator, autopilot), the pipe's world
with the RTK receiver the plan needs."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

import missions
from firmware_sim.autopilot import events as ev
from firmware_sim.autopilot import failsafe, guidance
from firmware_sim.autopilot.autopilot import Autopilot
from firmware_sim.autopilot.closed_loop import ClosedLoop
from firmware_sim.autopilot.modes import Mode
from firmware_sim.control.design import design_gains
from firmware_sim.sensors.gps import gps_type
from firmware_sim.sensors.suite import SensorParams
from firmware_sim.vehicle.params import DEFAULT_PARAMS
from missions.geometry import build_world
from protocols.base import mavlink
from protocols.mission import MissionItem
from protocols.vocabulary import Medium
from world.geo import DEFAULT_HOME, Home

M = mavlink
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
PLAN = missions.load(Path(__file__).resolve().parents[1] / "missions" / "plans" /
                     "pipeline_inspection.toml")
PIPE = build_world(PLAN)
PIPE_HOME = Home(PLAN.home.lat_deg, PLAN.home.lon_deg, PLAN.home.alt_m)
HOLD_M = guidance.surface_hold_depth_m(DEFAULT_PARAMS.hull_semi_z_m,
                                       DEFAULT_PARAMS.buoyancy_centre_height_m)


def _item(home: Home, seq: int, cmd: int, n: float = 0.0, e: float = 0.0, z: float = 0.0
          ) -> MissionItem:
    lat, lon, _ = home.ned_to_geodetic(n, e, 0.0)
    return MissionItem(seq, REL, cmd, x=round(lat * 1e7), y=round(lon * 1e7), z=z)


def _land_in_oil(params: dict[str, float] | None = None, density: float | None = None
                 ) -> ClosedLoop:
    """From the inlet platform, AUTO: take off to 0.35 m and land on the oil 3 m in (the
    plan's first phase). ``density``: the fluid density the autopilot is told (default the
    world's)."""
    loop = ClosedLoop.start(world=PIPE, home=PIPE_HOME, heading_rad=math.pi / 2,
                            sensors=SensorParams(gps=gps_type("rtk")), params=params)
    if density is not None:
        loop.ap = Autopilot(DEFAULT_PARAMS, design_gains(DEFAULT_PARAMS, PIPE), PIPE_HOME,
                            loop.params, density)
    ap = loop.ap
    loop.run(2.5)
    ap.set_mission([_item(PIPE_HOME, 0, M.MAV_CMD_NAV_WAYPOINT),
                    _item(PIPE_HOME, 1, M.MAV_CMD_NAV_TAKEOFF, z=0.35),
                    _item(PIPE_HOME, 2, M.MAV_CMD_NAV_LAND, 0.0, 3.0)])
    assert ap.set_mode(Mode.AUTO, loop.now).result == M.MAV_RESULT_ACCEPTED
    assert ap.arm(loop.now).result == M.MAV_RESULT_ACCEPTED
    loop.run_until(lambda: ap.air.landed and ap.air.landed_on_water, 20.0)
    return loop


def _depth(loop: ClosedLoop) -> float:
    return float(loop.sim.state[2])  # centre of mass, m below the surface (truth)


def _surface_held(loop: ClosedLoop, seconds: float) -> tuple[float, float]:
    """Run ``seconds``; the shallowest and deepest true centre-of-mass depth, checking the
    autopilot saw itself at the surface throughout."""
    lo, hi = math.inf, -math.inf
    for _ in range(round(seconds / loop.sim.dt_s)):
        loop.step()
        d = _depth(loop)
        lo, hi = min(lo, d), max(hi, d)
        assert loop.ap.medium == Medium.SURFACE
    return lo, hi


def test_the_hold_depth_keeps_the_hull_top_just_out() -> None:
    p = DEFAULT_PARAMS
    top_under_m = p.hull_semi_z_m + p.buoyancy_centre_height_m  # 4.3 cm
    assert pytest.approx(top_under_m - guidance.HOLD_FREEBOARD_M) == HOLD_M
    assert HOLD_M < 0.05  # inside the medium estimator's SURFACE band


def test_splashdown_in_oil_holds_the_surface_on_the_heave_thruster() -> None:
    loop = _land_in_oil()
    ap = loop.ap
    assert ap.sinks_by_design and ap.holds_surface and not ap.sinking_seen
    assert "Splashdown: holding the surface" in loop.texts()
    loop.run(2.0)  # the splashdown's plunge (a few centimetres under, briefly)
    loop.run_until(lambda: ap.medium == Medium.SURFACE and _depth(loop) < 0.05, 5.0)
    assert ap.mode == Mode.AUTO  # still the aerial mode: the GCS has not switched yet
    lo, hi = _surface_held(loop, 10.0)
    assert lo > 0.025 and hi < 0.055, (lo, hi)  # hull top about at the surface, not sunk
    assert loop.u[4] < -0.1  # the heave thruster pushes up (+ down)
    assert ap.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    # disarming would sink it: refused unless forced
    out = ap.disarm(loop.now)
    assert out.result == M.MAV_RESULT_DENIED and "sinks" in out.reason
    assert ap.armed


def test_a_floater_still_floats_with_every_motor_off() -> None:
    loop = ClosedLoop.start()
    ap = loop.ap
    loop.run(2.5)
    ap.set_mission([_item(DEFAULT_HOME, 0, M.MAV_CMD_NAV_WAYPOINT),
                    _item(DEFAULT_HOME, 1, M.MAV_CMD_NAV_TAKEOFF, z=2.0),
                    _item(DEFAULT_HOME, 2, M.MAV_CMD_NAV_LAND, 12.0, 0.0)])
    assert ap.set_mode(Mode.AUTO, loop.now).result == M.MAV_RESULT_ACCEPTED
    assert ap.arm(loop.now).result == M.MAV_RESULT_ACCEPTED
    loop.run_until(lambda: ap.air.landed and ap.air.landed_on_water, 30.0)
    assert not ap.holds_surface
    loop.run(5.0)
    assert "Splashdown: floating" in loop.texts()
    assert not loop.u.any()  # motors and thrusters off
    assert ap.medium == Medium.SURFACE and not ap.sinking_seen
    assert ap.disarm(loop.now).result == M.MAV_RESULT_ACCEPTED


def test_aqua_surface_and_depth_zero_hold_the_surface_then_takeoff() -> None:
    loop = _land_in_oil()
    ap = loop.ap
    loop.run_until(lambda: ap.medium == Medium.SURFACE and _depth(loop) < 0.05, 5.0)
    assert ap.set_mode(Mode.AQUA_GUIDED, loop.now).result == M.MAV_RESULT_ACCEPTED
    assert ap.reposition(math.nan, math.nan, -0.3, loop.now).result == M.MAV_RESULT_ACCEPTED
    loop.run_until(lambda: _depth(loop) > 0.27, 10.0)
    loop.run(3.0)
    assert ap.set_mode(Mode.AQUA_SURFACE, loop.now).result == M.MAV_RESULT_ACCEPTED
    loop.run_until(lambda: "Surfaced: holding the surface" in loop.texts(), 10.0)
    lo, hi = _surface_held(loop, 8.0)
    assert lo > 0.025 and hi < 0.055, (lo, hi)
    # a depth-0 target (AQUA_GUIDED at alt 0) and AQUA_DEPTH_HOLD at the surface hold it too
    assert ap.set_mode(Mode.AQUA_GUIDED, loop.now).result == M.MAV_RESULT_ACCEPTED
    assert ap.reposition(math.nan, math.nan, 0.0, loop.now).result == M.MAV_RESULT_ACCEPTED
    lo, hi = _surface_held(loop, 4.0)
    assert lo > 0.025 and hi < 0.055, (lo, hi)
    assert ap.set_mode(Mode.AQUA_DEPTH_HOLD, loop.now).result == M.MAV_RESULT_ACCEPTED
    lo, hi = _surface_held(loop, 4.0)
    assert lo > 0.025 and hi < 0.055, (lo, hi)
    # back to an aerial mode: still held (the GCS's switch before the takeoff), then off
    assert ap.set_mode(Mode.GUIDED, loop.now).result == M.MAV_RESULT_ACCEPTED
    lo, hi = _surface_held(loop, 2.0)
    assert lo > 0.025 and hi < 0.055, (lo, hi)
    assert ap.takeoff(0.35, loop.now).result == M.MAV_RESULT_ACCEPTED
    deepest = 0.0

    def watch(lp: ClosedLoop) -> None:
        nonlocal deepest
        deepest = max(deepest, _depth(lp))
        assert lp.ap.medium != Medium.SUBMERGED
    loop.run_until(lambda: ap.air.takeoff_done, 10.0, watch)
    assert deepest < 0.06, deepest  # the rotors lift it out before it sinks
    loop.run(3.0)
    assert abs(loop.truth_altitude - 0.35) < 0.15
    assert ap.mode == Mode.GUIDED and not ap.air.landed


def test_seen_sinking_with_a_wrong_density_it_holds_the_surface() -> None:
    # told fresh water, in oil: it floats with its motors off at the splashdown, sees itself
    # sinking and holds the surface from then on
    loop = _land_in_oil(density=1000.0)
    ap = loop.ap
    assert not ap.sinks_by_design
    assert "Splashdown: floating" in loop.texts()
    loop.run_until(lambda: ap.sinking_seen, 3.0)
    assert "Sinking: holding the surface on the heave" in loop.texts()
    assert _depth(loop) < 0.3
    loop.run_until(lambda: ap.medium == Medium.SURFACE and _depth(loop) < 0.05, 10.0)
    lo, hi = _surface_held(loop, 8.0)
    assert lo > 0.02 and hi < 0.06, (lo, hi)


def test_nimh_critical_in_oil_takes_off_and_returns() -> None:
    loop = _land_in_oil(params={"BATT_LOW_TIMER": 0.5, "RTL_ALT": 0})
    ap = loop.ap
    loop.run_until(lambda: ap.medium == Medium.SURFACE and _depth(loop) < 0.05, 5.0)
    loop.run(1.0)
    assert ap.set_mode(Mode.AQUA_GUIDED, loop.now).result == M.MAV_RESULT_ACCEPTED
    assert ap.reposition(math.nan, math.nan, -0.3, loop.now).result == M.MAV_RESULT_ACCEPTED
    loop.run_until(lambda: _depth(loop) > 0.25, 10.0)
    # the NiMH "critical" from now: its remaining capacity is under BATT2_CRT_MAH
    assert loop.params.set("BATT2_CRT_MAH", 120).accepted
    loop.run_until(lambda: ap.mode == Mode.AQUA_SURFACE, 3.0)
    assert "Sinks in this liquid: taking off on the LiPo" in loop.texts()
    assert [f.action for f in loop.of_type(ev.FailsafeTriggered)] == [failsafe.TAKEOFF_RTL]
    loop.run_until(lambda: ap.mode == Mode.GUIDED, 10.0)  # surfaced, then the takeoff
    loop.run_until(lambda: ap.mode == Mode.RTL, 10.0)
    loop.run_until(lambda: ap.air.landed, 30.0)
    assert not ap.air.landed_on_water  # back on the inlet platform, out of the oil
    n, e, _ = loop.truth_position
    assert math.hypot(n, e) < 1.0


def test_sinking_nimh_decisions() -> None:
    d = failsafe.sinking_nimh_decision
    crt, low = failsafe.CRITICAL, failsafe.LOW
    assert d(crt, 1, True, True, Mode.AQUA_AUTO).action == failsafe.TAKEOFF_RTL
    assert d(crt, 1, True, False, Mode.AUTO).action == failsafe.TAKEOFF_RTL
    no_lipo = d(crt, 1, False, True, Mode.AQUA_AUTO)
    assert no_lipo.action == "surface" and no_lipo.mode == Mode.AQUA_SURFACE
    assert d(crt, 1, False, False, Mode.AUTO).action == "hold the surface"
    assert d(low, 1, True, True, Mode.AQUA_SURFACE).mode is None
    assert d(crt, 0, True, True, Mode.AQUA_AUTO).action == "warn"
