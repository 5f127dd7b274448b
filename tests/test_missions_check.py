"""The plan rules (missions.check), each error and warning path with its message, and the
time and battery estimate behind them."""

from __future__ import annotations

import importlib
import math
from dataclasses import replace

import pytest

from missions import (
    NE,
    Antenna,
    Band,
    ChangeSpeed,
    Constraints,
    Delay,
    Dive,
    Domain,
    Land,
    LatLon,
    Loiter,
    Metadata,
    Phase,
    Plan,
    ReturnToLaunch,
    Speeds,
    StartMedium,
    Surface,
    Takeoff,
    Vehicle,
    Waypoint,
    World,
    battery_model,
    check,
    estimate,
)
from missions.estimate import State, _trap, aquatic_model

est_mod = importlib.import_module("missions.estimate")  # missions.estimate is the function


def _plan(*phases: Phase, **kw: object) -> Plan:
    return Plan(metadata=Metadata("t"), phases=phases, **kw)  # type: ignore[arg-type]


def aerial(name: str, *items: object, **kw: object) -> Phase:
    return Phase(name, Domain.AERIAL, items, **kw)  # type: ignore[arg-type]


def aquatic(name: str, *items: object, **kw: object) -> Phase:
    return Phase(name, Domain.AQUATIC, items, **kw)  # type: ignore[arg-type]


HOP = aerial("out", Takeoff(alt_m=1.5), Land(position=NE(6.0, 0.0)))
DIP = aquatic("dip", Dive(depth_m=0.5), Surface())
BACK = aerial("back", Takeoff(alt_m=1.5), Land(position=NE(0.0, 0.0)))
OPEN = World(preset="open_water")


def errors(plan: Plan) -> list[str]:
    return [str(i) for i in check(plan).errors]


def warnings(plan: Plan) -> list[str]:
    return [str(i) for i in check(plan).warnings]


def one_error(plan: Plan) -> str:
    found = errors(plan)
    assert len(found) == 1, found
    return found[0]


def test_base_plan_is_valid() -> None:
    report = check(_plan(HOP, DIP, BACK))
    assert report.ok and not report.warnings, report.issues


# -- 1. names ----------------------------------------------------------------------------------


def test_duplicate_and_unknown_names() -> None:
    assert one_error(_plan(HOP, replace(DIP, name="out"), BACK)) == (
        "phases[1]: phase name 'out' is also phases[0]'s: phases are flown and reported by "
        "name, so each needs its own")
    assert one_error(_plan(replace(HOP, vehicle="ghost"), DIP, BACK)).startswith(
        "phases[0]: vehicle 'ghost' is not one of the plan's vehicles (vehicle)")
    two = (Vehicle("a", 1), Vehicle("b", 2))
    found = errors(_plan(HOP, DIP, BACK, vehicles=two))
    assert len(found) == 3 and all("say which flies this phase" in f for f in found)
    same = (Vehicle("a", 1), Vehicle("a", 2))
    assert "vehicles[1]: name 'a' is also vehicles[0]'s" in errors(
        _plan(*(replace(p, vehicle="a") for p in (HOP, DIP, BACK)), vehicles=same))[0]
    antennas = (Antenna("x", Band.B2G4), Antenna("x", Band.B40M))
    assert one_error(_plan(HOP, DIP, BACK, antennas=antennas)) == (
        "antennas[1]: antenna name 'x' is also antennas[0]'s")


def test_code_built_values_are_checked_too() -> None:
    assert "sysid 0 is not a MAVLink system id" in one_error(
        _plan(HOP, DIP, BACK, vehicles=(Vehicle(sysid=0),)))
    assert "aerial_battery_mah = nan must be a positive number" in one_error(
        _plan(HOP, DIP, BACK, vehicles=(Vehicle(aerial_battery_mah=math.nan),)))
    assert one_error(_plan()) == "phases: a plan needs at least one phase"
    assert "a phase needs at least one item" in one_error(_plan(HOP, DIP, BACK, aerial("x")))
    nan = aerial("out", Takeoff(alt_m=1.5), Land(position=NE(math.nan, 0.0)))
    assert any("is not finite: a NaN or infinite coordinate" in e
               for e in errors(_plan(nan, DIP, BACK)))
    assert any("time_s = -1 must be a time of 0 s or more" in e for e in errors(
        _plan(HOP, aquatic("dip", Dive(depth_m=0.5), Loiter(time_s=-1.0), Surface()), BACK)))


# -- 2. items against the medium ------------------------------------------------------------------


def test_aquatic_item_in_an_aerial_phase() -> None:
    wet = aerial("out", Takeoff(alt_m=1.5), Dive(depth_m=1.0), Land(position=NE(6.0, 0.0)))
    assert one_error(_plan(wet, DIP, BACK)) == (
        "phases[0].items[1]: an aquatic item (dive) in an aerial phase: dive belongs in an "
        "aquatic phase, after a landing on water")
    deep = aerial("out", Takeoff(alt_m=1.5), Waypoint(position=NE(5.0, 0.0), depth_m=1.0),
                  Land(position=NE(6.0, 0.0)))
    assert one_error(_plan(deep, DIP, BACK)).startswith(
        "phases[0].items[1]: a depth in an aerial phase (waypoint with depth_m = 1 m) is an "
        "aquatic item")


def test_aerial_item_in_an_aquatic_phase() -> None:
    dry = aquatic("dip", Dive(depth_m=0.5), Surface(), Takeoff(alt_m=1.0))
    assert one_error(_plan(HOP, dry, BACK)).startswith(
        "phases[1].items[2]: an aerial item (takeoff) in an aquatic phase: the aquatic system "
        "cannot take off")
    high = aquatic("dip", Waypoint(position=NE(6.0, 1.0), alt_m=1.0), Surface())
    assert one_error(_plan(HOP, high, BACK)).startswith(
        "phases[1].items[0]: an altitude in an aquatic phase (waypoint with alt_m = 1 m)")


# -- 3. values ----------------------------------------------------------------------------------


def test_far_positions_and_swapped_coordinates() -> None:
    swapped = aerial("out", Takeoff(alt_m=1.5), Land(position=LatLon(-1.2585, 51.7463)))
    found = one_error(_plan(swapped, DIP, BACK))
    assert found.startswith("phases[0].items[1]: this position is ")
    assert "km from home, beyond the 10 km the plan's local frame covers (a latitude and " \
           "longitude swapped?)" in found


def test_altitudes() -> None:
    low = aerial("out", Takeoff(alt_m=1.5), Waypoint(position=NE(3.0, 0.0), alt_m=0.0),
                 Land(position=NE(6.0, 0.0)))
    assert one_error(_plan(low, DIP, BACK)).startswith(
        "phases[0].items[1]: alt_m = 0 m in an aerial phase: 0 m is the water surface")
    ground = aerial("out", Takeoff(alt_m=0.0), Land(position=NE(6.0, 0.0)))
    assert "alt_m = 0 m in an aerial phase: a takeoff must climb" in errors(
        _plan(ground, DIP, BACK))[0]
    ceiling = Constraints(max_alt_m=1.0)
    assert errors(_plan(HOP, DIP, BACK, constraints=ceiling)) == [
        f"phases[{i}].items[0]: altitude 1.5 m is above the 1 m max_alt_m constraint"
        for i in (0, 2)]
    # a phase's constraint overrides the plan's
    assert check(_plan(replace(HOP, constraints=Constraints(max_alt_m=2.0)), DIP,
                       replace(BACK, constraints=Constraints(max_alt_m=2.0)),
                       constraints=ceiling)).ok
    rtl = aerial("back", Takeoff(alt_m=1.5), ReturnToLaunch())
    big = (Vehicle(aerial_battery_mah=1000.0),)  # the climb to 7 m overdraws the paper's pack
    assert "rtl climbs to RTL_ALT (7 m) before returning, above the 2 m max_alt_m here" in \
        one_error(_plan(HOP, DIP, rtl, constraints=Constraints(max_alt_m=2.0), vehicles=big))


def test_depth_beyond_the_vehicle_and_the_constraint() -> None:
    deep = aquatic("dip", Dive(depth_m=3.5), Surface())
    assert one_error(_plan(HOP, deep, BACK)) == (
        "phases[1].items[0]: depth 3.5 m is beyond the vehicle's 3 m limit (its max_depth_m: "
        "deeper, the firmware's AQUA_DEPTH_MAX failsafe surfaces it)")
    assert one_error(_plan(HOP, aquatic("dip", Dive(depth_m=2.0), Surface()), BACK,
                           constraints=Constraints(max_depth_m=1.5))) == (
        "phases[1].items[0]: depth 2 m is beyond the 1.5 m max_depth_m constraint")
    roomy = (Vehicle(max_depth_m=10.0),)
    assert check(_plan(HOP, aquatic("dip", Dive(depth_m=3.5), Surface()), BACK,
                       vehicles=roomy)).ok


def test_speeds_within_the_firmware_ranges() -> None:
    fast = replace(HOP, speeds=Speeds(speed_m_s=5.0))
    assert one_error(_plan(fast, DIP, BACK)) == (
        "phases[0]: speed_m_s = 5 m/s is outside the vehicle's aerial range 0.2..3 m/s (what "
        "the firmware's WPNAV_SPEED accepts)")
    swim = aquatic("dip", ChangeSpeed(down_m_s=0.5), Dive(depth_m=0.5), Surface())
    assert one_error(_plan(HOP, swim, BACK)) == (
        "phases[1].items[0]: down_m_s = 0.5 m/s is outside the vehicle's aquatic range "
        "0.02..0.3 m/s (what the firmware's AQUA_SPEED_DN accepts)")
    two = aquatic("dip", ChangeSpeed(speed_m_s=0.2, up_m_s=0.2), Dive(depth_m=0.5), Surface())
    assert "a speed item changes exactly one speed" in one_error(_plan(HOP, two, BACK))


# -- 4. the medium sequence -----------------------------------------------------------------------


def test_aquatic_phase_needs_a_landing_on_water() -> None:
    airborne = aerial("out", Takeoff(alt_m=1.5), Waypoint(position=NE(6.0, 0.0), alt_m=1.5))
    assert one_error(_plan(airborne, DIP, BACK)) == (
        "phases[1]: an aquatic phase must follow a landing on water, but the vehicle is in the "
        "air at 1.5 m (6.0 m N, 0.0 m E of home) at the end of phases[0] ('out'): end it with "
        "a land item at a point over water")
    on_land = aerial("out", Takeoff(alt_m=1.5), Land(position=NE(-5.0, 0.0)))
    assert "the vehicle is on the ground (-5.0 m N, 0.0 m E of home) at the end of phases[0] " \
           "('out'): land on water" in one_error(_plan(on_land, DIP, BACK))
    assert "at the start of the plan: fly there and land on water first, or start afloat" in \
        one_error(_plan(DIP, BACK))


def test_aerial_phase_cannot_start_submerged() -> None:
    stays = aquatic("dip", Dive(depth_m=0.5))
    assert one_error(_plan(HOP, stays, BACK)) == (
        "phases[2]: an aerial phase cannot start submerged: the vehicle is 0.5 m under water "
        "(6.0 m N, 0.0 m E of home) at the end of phases[1] ('dip'); the aerial system can only "
        "take off from the surface, so end that phase with a surface item")


def test_takeoff_comes_first_and_land_needs_flight() -> None:
    no_takeoff = aerial("out", Waypoint(position=NE(3.0, 0.0), alt_m=2.0),
                        Land(position=NE(6.0, 0.0)))
    assert one_error(_plan(no_takeoff, DIP, BACK)).startswith(
        "phases[0].items[0]: waypoint before a takeoff: the vehicle is on the ground (0.0 m N, "
        "0.0 m E of home), and AUTO only leaves the ground or the water with a takeoff item")
    land_twice = aerial("back", Takeoff(alt_m=1.5), Land(position=NE(0.0, 0.0)), Land())
    assert one_error(_plan(HOP, DIP, land_twice)).startswith(
        "phases[2].items[2]: land while not flying: the vehicle is on the ground")
    twice = aerial("out", Takeoff(alt_m=1.5), Takeoff(alt_m=2.0), Land(position=NE(6.0, 0.0)))
    assert warnings(_plan(twice, DIP, BACK)) == [
        "phases[0].items[1]: warning: takeoff while already in the air: ArduCopter skips it"]


# -- 5. the world -------------------------------------------------------------------------------


def test_start_must_match_the_world() -> None:
    assert one_error(_plan(DIP, BACK, start=StartMedium.FLOATING)).startswith(
        "start: start.medium = 'floating' but home is on land in this world")
    assert check(_plan(DIP, BACK, start=StartMedium.FLOATING,
                       start_position=NE(6.0, 0.0))).ok
    assert one_error(_plan(BACK, world=OPEN)).startswith(
        "start: home is over water in this world, so the vehicle starts afloat: say "
        "start.medium = 'floating'")


def test_aquatic_waypoints_over_land_and_legs_across_it() -> None:
    ashore = aquatic("dip", Dive(depth_m=0.5), Waypoint(position=NE(-4.0, 0.0), depth_m=0.5),
                     Surface())
    found = errors(_plan(HOP, ashore, BACK))
    assert found[0] == (
        "phases[1].items[1]: aquatic waypoint over land at (-4.0 m N, 0.0 m E of home): the "
        "world's water region does not cover it, so the vehicle cannot swim there")
    # a peninsula from the south bank, 4 m wide, 27 m long: swimming across it crosses land
    world = World(preset="dry_land", water_polygon=(
        NE(3.0, -50.0), NE(3.0, -2.0), NE(30.0, -2.0), NE(30.0, 2.0), NE(3.0, 2.0),
        NE(3.0, 50.0), NE(43.0, 50.0), NE(43.0, -50.0)))
    hop = aerial("out", Takeoff(alt_m=1.5), Land(position=NE(10.0, -10.0)))
    across = aquatic("swim", Waypoint(position=NE(10.0, 10.0), depth_m=0.0))
    around = aquatic("swim", Waypoint(position=NE(35.0, -10.0), depth_m=0.0),
                     Waypoint(position=NE(35.0, 10.0), depth_m=0.0),
                     Waypoint(position=NE(10.0, 10.0), depth_m=0.0))
    back = aerial("back", Takeoff(alt_m=1.5), Land(position=NE(0.0, 0.0)))
    big = (Vehicle(aerial_battery_mah=1000.0),)
    assert check(_plan(hop, around, back, world=world, vehicles=big)).ok
    assert one_error(_plan(hop, across, back, world=world, vehicles=big)) == (
        "phases[1].items[0]: the way to this waypoint crosses land at (10.0 m N, -2.0 m E of "
        "home): the vehicle swims straight between items; add a waypoint to go round")


def test_the_bed() -> None:
    shallow = aquatic("dip", Dive(depth_m=0.5), Surface())
    near_bank = aerial("out", Takeoff(alt_m=1.5), Land(position=NE(3.3, 0.0)))
    found = one_error(_plan(near_bank, shallow, BACK))
    assert found.startswith("phases[1].items[0]: on the way to 0.5 m deep the vehicle (its "
                            "radius 0.17 m) would hit the bed at (3.3 m N, 0.0 m E of home), "
                            "where the water is only")


def test_the_bridge() -> None:
    into_pier = aquatic("dip", Dive(depth_m=0.5), Waypoint(position=NE(16.0, 25.0),
                                                            depth_m=0.5), Surface())
    hop = aerial("out", Takeoff(alt_m=1.5), Land(position=NE(16.0, 14.0)))
    found = errors(_plan(hop, into_pier, BACK))
    assert any(f.startswith("phases[1].items[1]: the way to this waypoint runs into the "
                            "bridge's pier 1 at (16.0 m N, 1") for f in found), found
    over_deck = aerial("out", Takeoff(alt_m=5.5), Land(position=NE(10.0, 25.0)))
    assert "runs into the bridge's deck" in errors(_plan(over_deck, DIP, BACK))[0]
    no_bridge = World(bridge=False)
    assert not any("bridge" in f for f in errors(_plan(over_deck, DIP, BACK,
                                                       world=no_bridge)))


# -- 6. batteries -------------------------------------------------------------------------------


def test_aerial_budget_with_the_estimate_shown() -> None:
    long = aerial("out", Takeoff(alt_m=1.5), Loiter(time_s=30.0), Land(position=NE(6.0, 0.0)))
    found = one_error(_plan(long, DIP, BACK))
    assert found.startswith("phases[0]: battery budget exceeded by the end of this phase: the "
                            "aerial pack (400 mAh) would need to give ")
    # the low failsafe keeps 150 mAh to land from 5 m: that, not the reserve, is the limit
    assert "s in the air at 47.5 A), more than its budget of 250 mAh (its 400 mAh less the " \
           "150 mAh the low failsafe keeps to land, about 18.9 s)" in found
    # a reserve that leaves more than the failsafe does is the limit then
    strict = one_error(_plan(long, DIP, BACK, constraints=Constraints(reserve_pct=50)))
    assert "more than its budget of 199 mAh (398 mAh usable, about 30.2 s, less a 50 % " \
           "reserve)" in strict
    # a bigger pack, stated in the plan, makes it fit
    assert check(_plan(long, DIP, BACK, vehicles=(Vehicle(aerial_battery_mah=1000.0),))).ok


def test_reserve_is_honoured_per_phase() -> None:
    plan = _plan(HOP, DIP, BACK)
    used = estimate(plan).phases[-1].aerial.used_pct  # about 55 %
    assert 50 < used < 60
    assert check(replace(plan, constraints=Constraints(reserve_pct=40))).ok
    found = one_error(replace(plan, constraints=Constraints(reserve_pct=50)))
    assert found.startswith("phases[2]: battery budget exceeded") and "a 50 % reserve" in found
    # only the last phase asks for the reserve: the first two are within it
    strict_end = replace(BACK, constraints=Constraints(reserve_pct=50))
    assert one_error(_plan(HOP, DIP, strict_end)).startswith("phases[2]:")


def test_aquatic_budget() -> None:
    swim = aquatic("swim", Dive(depth_m=1.0), Waypoint(position=NE(40.0, -100.0), depth_m=1.0),
                   Waypoint(position=NE(6.0, -100.0), depth_m=1.0), Surface(position=NE(6.0, 0.0)))
    found = one_error(_plan(HOP, swim, BACK))
    assert found.startswith("phases[1]: battery budget exceeded by the end of this phase: the "
                            "aquatic pack (120 mAh) would need to give ")
    # the mean current: holding 1 m down (the net buoyancy) and swimming at the 0.20 m/s the
    # surge loop holds for AQUA_SPEED 0.25, a little under the 0.657 A cruise calibration
    assert "min in the water at 0.593 A), more than its budget of 108 mAh (its 120 mAh less " \
           "the 12 mAh the low failsafe keeps to surface" in found


def test_aquatic_load_follows_the_fluid() -> None:
    fresh, sea, oil = aquatic_model("fresh"), aquatic_model("sea"), aquatic_model("oil")
    assert fresh.net_buoyancy_n == pytest.approx(0.42, abs=0.005)  # the calibration's
    assert sea.net_buoyancy_n == pytest.approx(0.56, abs=0.005)  # what the heave holds at sea
    assert oil.net_buoyancy_n < 0.0 and not oil.floats
    assert fresh.current_a(fresh.net_buoyancy_n, 0.0) < sea.current_a(sea.net_buoyancy_n, 0.0)
    assert sea.dive_max_m_s < fresh.dive_max_m_s < oil.dive_max_m_s
    assert sea.float_m_s > fresh.float_m_s and oil.float_m_s == 0.0
    # the cruise calibration's load gives back the calibrated mean current
    cruise = fresh.current_a(fresh.net_buoyancy_n, fresh.surge_drag_n(0.25))
    assert cruise == pytest.approx(fresh.cruise_current_a)
    assert sea.endurance_s / 60 == pytest.approx(7.0, abs=0.1)  # the NiMH at sea: 7 min
    hold = aquatic("dip", Dive(depth_m=1.0), Loiter(time_s=60.0), Surface())
    use = {f: estimate(_plan(HOP, hold, BACK, world=replace(World(), fluid=f))).phases[1]
           for f in ("fresh", "brackish", "sea")}
    mah = [use[f].legs[1].aquatic_mah for f in ("fresh", "brackish", "sea")]
    assert mah[0] < mah[1] < mah[2]
    # holding 0.56 N down instead of 0.42 N: |T|^1.5 / sqrt(rho) more thruster power
    assert mah[2] / mah[0] == pytest.approx(1.42, abs=0.03)
    assert use["sea"].duration_s > use["fresh"].duration_s  # the slower dive


def test_battery_model_matches_the_vehicle_model() -> None:
    m = battery_model()
    assert m.aerial_endurance_s == pytest.approx(30.2, abs=0.2)  # the paper's "about 30 s"
    assert m.aerial_current_a * m.aerial_endurance_s / 3.6 == pytest.approx(
        400 * m.aerial_usable_fraction)
    assert m.aquatic_endurance_s / 60 == pytest.approx(10.0, abs=0.1)  # "lasts 10 minutes"
    assert m.aquatic_current_a == pytest.approx(0.66, abs=0.01)


def test_timing_model() -> None:
    assert _trap(0.0, 3.0, 2.0) == 0.0
    assert _trap(18.0, 3.0, 2.0) == pytest.approx(6.0 + 1.5)  # cruise plus v/a
    assert _trap(1.0, 3.0, 2.0) == pytest.approx(2.0 * math.sqrt(0.5))  # never reaches 3 m/s
    assert _trap(5.0, 0.25, math.inf) == pytest.approx(20.0)
    legs = estimate(_plan(HOP, DIP, BACK)).phases[0].legs
    assert legs[0].duration_s == pytest.approx(1.0 + 0.75)  # climb 1.5 m at 1.5 m/s, 2 m/s²
    # land: 6 m at 3 m/s (2 s + 1.5 s), then 1.5 m down at LAND_SPEED 0.5 m/s
    assert legs[1].duration_s == pytest.approx(3.5 + 3.0)
    assert (legs[0].before, legs[1].after) == (State.GROUND, State.FLOATING)
    # aquatic (changed with the firmware-following model, docs/missions.md): the dive at the
    # slower of AQUA_SPEED_DN and what the usable heave thrust reaches against the buoyancy,
    # plus the depth loop's lag; the surfacing at the rise the depth loop holds, to
    # AQUA_DEPTH_TOL under the float depth, plus the last bit on the buoyancy; then the float
    # up to the surface band after the phase's last item
    fresh = aquatic_model("fresh")
    assert fresh.dive_max_m_s == pytest.approx(0.176, abs=0.001)  # slower than AQUA_SPEED_DN
    dive = 0.5 / fresh.dive_max_m_s + est_mod.DIVE_LAG_S
    rise = (0.5 - 0.3) / est_mod._held(est_mod.RISE_HELD_M_S, 0.25) + est_mod.SURFACE_LAG_S
    tail = (0.1 + 0.2 - 0.05) / fresh.float_m_s
    dip = estimate(_plan(HOP, DIP, BACK)).phases[1]
    assert [leg.duration_s for leg in dip.legs] == pytest.approx([dive, rise + tail])
    assert tail == pytest.approx(1.83, abs=0.01)  # measured 1.8 s in closed loop
    slow = estimate(_plan(HOP, replace(DIP, speeds=Speeds(down_m_s=0.1)), BACK)).phases[1]
    assert slow.duration_s == pytest.approx(0.5 / 0.1 + est_mod.DIVE_LAG_S + rise + tail)
    delayed = aquatic("dip", Delay(time_s=4.0), Dive(depth_m=0.5), Surface())
    assert estimate(_plan(HOP, delayed, BACK)).phases[1].duration_s == pytest.approx(
        4.0 + dive + rise + tail)
    # a swim: the turn onto the leg (heading north after the hop, the leg due east), the
    # cruise at the held speed to SLOW_RADIUS_M, then the slowing to AQUA_WP_RADIUS
    east = aquatic("swim", Waypoint(position=NE(6.0, 8.0), depth_m=0.0))
    swim = estimate(_plan(HOP, east, BACK)).phases[1].legs[0]
    held = est_mod._held(est_mod.SURGE_HELD_M_S, 0.25)
    assert held == pytest.approx(0.202)
    assert swim.duration_s == pytest.approx(
        (math.pi / 2) / est_mod.TURN_RATE_RAD_S
        + (8.0 - 2.0 + 2.0 * math.log(2.0)) / held + est_mod.SWIM_END_S)
    within = aquatic("swim", Waypoint(position=NE(6.0, 0.8), depth_m=0.0))
    assert estimate(_plan(HOP, within, BACK)).phases[1].duration_s == 0.0  # arrived already
    rtl = estimate(_plan(HOP, DIP, aerial("back", Takeoff(alt_m=1.5),
                                          ReturnToLaunch()))).phases[2].legs[1]
    ups = [s.end.up_m for s in rtl.segments]
    assert ups == [7.0, 7.0, 2.0, 0.0]  # climb to RTL_ALT, home, descend, land
    assert rtl.after is State.GROUND


# -- 7. warnings --------------------------------------------------------------------------------


def test_link_range_warning_names_the_leg_and_antenna() -> None:
    far = aerial("out", Takeoff(alt_m=2.0), Land(position=NE(40.0, 90.0)))
    plan = _plan(far, aquatic("dip", Dive(depth_m=0.5), Surface()),
                 aerial("back", Takeoff(alt_m=2.0), Land(position=NE(0.0, 0.0))),
                 vehicles=(Vehicle(aerial_battery_mah=2000.0),), world=World(bridge=False))
    found = check(plan)
    assert found.ok
    head = ("warning: this aerial leg goes 98 m from the nearest 2.4 GHz ground antenna "
            "('home-2g4'), beyond its 80 m range, at (40.0 m N, 90.0 m E of home), ")
    tail = ": the aerial link will drop there"
    assert [str(w) for w in found.warnings] == [
        f"phases[0].items[1]: {head}0.0 m up, for about 11 s{tail}",  # out and down
        f"phases[2].items[0]: {head}0.0 m up, for about 2 s{tail}",  # the takeoff there
        f"phases[2].items[1]: {head}2.0 m up, for about 7 s{tail}",  # until back in range
    ]
    relay = (Antenna("bank", Band.B2G4), Antenna("pier", Band.B2G4, NE(40.0, 60.0), 2.0))
    assert not check(replace(plan, antennas=relay)).warnings
    no_2g4 = (Antenna("only-40m", Band.B40M),)
    assert [str(w) for w in check(replace(plan, antennas=no_2g4)).warnings] == [
        "antennas: warning: no 2.4 GHz ground antenna: the aerial link cannot reach the vehicle "
        "anywhere, and its range is not checked"]


def test_endings() -> None:
    hover = aerial("back", Takeoff(alt_m=1.5), Waypoint(position=NE(0.0, 0.0), alt_m=1.5))
    assert warnings(_plan(HOP, DIP, hover)) == [
        "phases[2]: warning: the plan ends with the vehicle in the air: it hovers until the "
        "aerial battery runs down; end with land or rtl"]
    assert warnings(_plan(HOP, aquatic("dip", Dive(depth_m=0.5)))) == [
        "phases[1]: warning: the plan ends with the vehicle 0.5 m under water, out of radio "
        "reach: end with a surface item"]


def test_liquid_the_vehicle_cannot_float_in() -> None:
    oil = replace(World(), fluid="oil")
    assert warnings(_plan(HOP, DIP, BACK, world=oil)) == [
        "world: warning: in oil (870 kg/m³) the vehicle (915 kg/m³ on average) is heavier than "
        "the liquid: it does not float, so after landing on it the heave thruster must hold it "
        "up at once, and it sinks if the aquatic system stops"]
    assert not warnings(_plan(HOP, DIP, BACK, world=replace(World(), fluid="sea")))


def test_several_vehicles_are_tracked_apart() -> None:
    a, b = Vehicle("a", 1), Vehicle("b", 2)
    phases = [replace(p, name=f"{p.name}-{v.name}", vehicle=v.name)
              for v in (a, b) for p in (HOP, DIP, BACK)]
    report = check(_plan(*phases, vehicles=(a, b)))
    assert report.ok
    totals = report.estimate.totals()
    assert totals["a"][0].used_mah == pytest.approx(totals["b"][0].used_mah)
    # b's first phase starts on the ground at home, not where a ended
    assert report.estimate.phases[3].before is State.GROUND
