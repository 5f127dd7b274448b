"""Where the SITL's default river is: at its place on the map, so that at ArduPilot's and PX4's
standard SITL homes a flight ends on the ground; ``--water none`` for dry land anywhere.

The flights are lockstep runs (``gcs.lockstep``): the real ``Sitl`` and a ground station over
its three links, on one virtual clock, deterministic."""

from __future__ import annotations

import pytest

from firmware_sim.autopilot.modes import Mode
from firmware_sim.cli import UsageError, config_from_argv
from firmware_sim.sitl.vehicle import SitlConfig
from gcs import lockstep
from missions.geometry import WorldView
from protocols.base import mavlink
from world.fluids import fluid
from world.geo import DEFAULT_HOME, Home
from world.site import REACH_M, default_world, describe, is_dry, river_offset_ne
from world.world import World

M = mavlink
# ArduPilot's Tools/autotest/locations.txt CMAC, and PX4's PX4_HOME_LAT/LON/ALT defaults.
CMAC = Home(-35.363261, 149.165230, 584.0, 353.0)
ZURICH = Home(47.397742, 8.545594, 488.0, 0.0)
OUT_NE = (15.0, 0.0)  # where the short flight goes: mid-river at the default home


# -- the world, as built -------------------------------------------------------------------------

def test_at_the_default_home_the_default_world_is_the_river_preset_exactly() -> None:
    # What the ready plans (preset "river"), make demo and the suite's flights fly in.
    assert default_world(DEFAULT_HOME) == World()
    assert default_world(DEFAULT_HOME, "sea") == World(fluid=fluid("sea"))
    assert describe(World(), DEFAULT_HOME) == \
        "world: fresh water, the nearest waterline is 3 m from home"


@pytest.mark.parametrize("home", [CMAC, ZURICH], ids=["cmac", "zurich"])
def test_at_the_standard_sitl_homes_there_is_no_water(home: Home) -> None:
    world = default_world(home, "sea")
    view = WorldView(world)
    assert is_dry(world) and world.bridge is None
    for n, e in ((0.0, 0.0), (3.5, 0.0), OUT_NE, (30.0, 20.0), (-40.0, -40.0)):
        assert not view.over_water(n, e)
    line = describe(world, home)
    assert line.startswith("world: dry land, no water (the default river is by 51.7463,-1.2585")
    assert line.endswith(" km away)")


def test_a_home_near_the_river_sees_it_where_it_is() -> None:
    # 100 m east and 60 m north of the default home: the river is 60 m further south in this
    # home's frame, the bridge 100 m further west.
    lat, lon, alt = DEFAULT_HOME.ned_to_geodetic(60.0, 100.0, 0.0)
    home = Home(lat, lon, alt)
    n, e = river_offset_ne(home)
    assert n == pytest.approx(-60.0, abs=0.01) and e == pytest.approx(-100.0, abs=0.01)
    world = default_world(home)
    view, river = WorldView(world), WorldView(World())
    for pn, pe in ((0.0, 0.0), (-50.0, -100.0), (-20.0, 0.0), (-10.0, 5.0)):
        assert view.over_water(pn, pe) == river.over_water(pn + 60.0, pe + 100.0)
    assert world.bridge is not None and world.bridge.east_m == pytest.approx(-80.0, abs=0.01)
    assert [p.north_m for p in world.bridge.piers] == pytest.approx([-44.0, -30.0], abs=0.01)
    assert describe(world, home) == "world: fresh water, the nearest waterline is 17 m from home"


def test_beyond_reach_of_the_river_it_is_dry_land() -> None:
    lat, lon, alt = DEFAULT_HOME.ned_to_geodetic(REACH_M + 10.0, 0.0, 0.0)
    assert is_dry(default_world(Home(lat, lon, alt)))
    lat, lon, alt = DEFAULT_HOME.ned_to_geodetic(REACH_M - 10.0, 0.0, 0.0)
    assert not is_dry(default_world(Home(lat, lon, alt)))


def test_water_none_is_dry_land_even_at_the_default_home_and_with_a_plan() -> None:
    for argv in (["--water", "none"], ["--water", "none", "--world", "smoke"],
                 ["--water", "NONE", "--home", CMAC.as_string()]):
        config = config_from_argv([*argv, "--no-zenoh"])
        assert config.world is not None and is_dry(config.world), argv
    plan = config_from_argv(["--world", "smoke", "--water", "none", "--no-zenoh"])
    assert plan.home == DEFAULT_HOME  # the plan's home and antennas stay; only water goes
    with pytest.raises(UsageError) as err:
        config_from_argv(["--water", "lava", "--no-zenoh"])
    assert err.value.lines == ["--water: unknown water type 'lava' (choose one of fresh, "
                               "brackish, sea, oil), or none for no water"]


def test_world_takes_a_ready_plan_by_name() -> None:
    by_name = config_from_argv(["--world", "smoke", "--no-zenoh"])
    assert by_name.world == World() and by_name.home == DEFAULT_HOME
    with pytest.raises(UsageError) as err:
        config_from_argv(["--world", "no_such_plan", "--no-zenoh"])
    (line,) = err.value.lines
    assert line.startswith("--world no_such_plan: no such file, nor a ready plan (")
    assert "smoke" in line


# -- flown ---------------------------------------------------------------------------------------

def _fly_out_and(end: str, config: SitlConfig, water_mode: bool = False
                 ) -> tuple[str, list[str]]:
    """Take off to 5 m, fly to OUT_NE, then RTL or LAND there; the medium the vehicle ends in
    (the physics' truth) and the vehicle's log. ``water_mode``: then ask for AQUA_GUIDED,
    which must be refused on the ground."""
    lines: list[str] = []

    async def main(ls: lockstep.Lockstep) -> str:
        v = await ls.station.wait_vehicle()
        await v.wait_for(lambda s: (s.gps_fix or 0) >= 3, 30.0, "a 3D fix")
        await v.set_mode("GUIDED")
        for _ in range(20):  # TEMPORARILY_REJECTED while the estimator settles
            result = await v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0), check=False)
            if result.result != M.MAV_RESULT_TEMPORARILY_REJECTED:
                break
            await ls.station.sleep(0.5)
        assert result.ok, result.error
        await v.takeoff(5.0)
        await v.wait_for(lambda s: (s.relative_alt_m or 0.0) > 4.5, 30.0, "5 m up")
        ls.station.send(M.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, OUT_NE[0], OUT_NE[1], -5.0,
            0, 0, 0, 0, 0, 0, 0, 0), sysid=1)
        await ls.station.sleep(10.0)  # there, within the GPS's metres of error
        north = ls.sitl.truth()["position"]["north_m"]
        assert north > 9.0, north  # 6 m past where the default river's waterline would be
        await (v.rtl() if end == "rtl" else v.land())
        await v.wait_for(lambda s: s.landed_state == M.MAV_LANDED_STATE_ON_GROUND, 60.0,
                         "the landing")
        await ls.station.sleep(2.0)
        if water_mode:
            result = await v.command(M.MAV_CMD_DO_SET_MODE, (
                M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(Mode.AQUA_GUIDED)), check=False)
            assert result.result == M.MAV_RESULT_DENIED, result
            await ls.station.sleep(1.0)
        return str(ls.sitl.truth()["medium_name"])

    medium = lockstep.run(main, config, vehicle_log=LOGGER or lines.append, max_sim_s=200.0)
    return medium, lines


LOGGER = None  # print, to watch a flight
# The paper's 400 mAh pack, as a user starts the SITL: out there, its battery failsafe lands the
# vehicle where it is on the way back (what made RTLs at these homes splash into the river
# that used to follow home); a bigger pack flies the path asked for.
PACKS = {"rtl": {}, "land": {"lipo_capacity_mah": "2000"}}


@pytest.mark.parametrize("home", [CMAC, ZURICH], ids=["cmac", "zurich"])
@pytest.mark.parametrize("end", ["rtl", "land"])
def test_a_short_flight_at_a_standard_sitl_home_ends_on_the_ground(home: Home, end: str) -> None:
    medium, log = _fly_out_and(end, SitlConfig(home=home, vehicle_params=PACKS[end], seed=2))
    assert medium == "ground", log
    assert "Landed" in log and not [ln for ln in log if "Splashdown" in ln], log


def test_the_same_flight_at_the_default_home_lands_in_the_river() -> None:
    # The river is still there for the plans: landing mid-river splashes down.
    medium, log = _fly_out_and("land", SitlConfig(vehicle_params=PACKS["land"], seed=2))
    assert medium == "surface", log
    assert "Splashdown: floating" in log, log


def test_with_water_none_a_landing_mid_river_is_on_the_ground_and_no_water_mode_is_had() -> None:
    # At the default home, where the river is, --water none takes it away: the same landing
    # ends on the ground, and the aquatic modes are refused (not floating), so no dive.
    config = config_from_argv(["--water", "none", "--no-zenoh", "--seed", "2", "--param",
                               "lipo_capacity_mah=2000"])
    medium, log = _fly_out_and("land", config, water_mode=True)
    assert medium == "ground", log
    assert "Landed" in log and not [ln for ln in log if "Splashdown" in ln], log
    assert any("AQUA_GUIDED refused: not floating (on ground)" in ln for ln in log), log
