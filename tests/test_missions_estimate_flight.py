"""missions.estimate against closed-loop flights of aquatic phases, in fresh and sea water.

The vehicle starts afloat where the phase starts, heading north (as it lands after an aerial
phase that held its yaw), with an RTK GPS so the estimate's frame and the truth agree; the
phase's mission (missions.to_missions) is flown in AQUA_AUTO until it floats at the surface,
as the ground station counts a phase. Measured this way (docs/missions.md, "The time and
battery estimate"), the estimate is within 2 % of the flown time on the ready plans' aquatic
phases, the NiMH within 15 %."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

import missions
from missions.model import NE, Dive, Metadata, Phase, Plan, StartMedium, Surface, Waypoint
from missions.model import World as PlanWorld

TIME_TOL = 0.12  # relative, either way
MAH_TOL = 0.25


@dataclass(frozen=True)
class Flown:
    duration_s: float
    aquatic_mah: float


def _plan(fluid: str) -> Plan:
    swim = Phase("swim", missions.Domain.AQUATIC, (
        Dive(depth_m=1.0), Waypoint(position=NE(20.0, 4.0), depth_m=1.0), Surface()))
    return Plan(Metadata(f"swim-{fluid}"), (swim,),
                world=PlanWorld(preset="open_water", fluid=fluid), start=StartMedium.FLOATING,
                start_position=NE(20.0, 0.0))


def fly_phase(plan: Plan, seed: int = 1) -> Flown:
    from firmware_sim.autopilot.closed_loop import ClosedLoop
    from firmware_sim.autopilot.events import MissionFinished
    from firmware_sim.autopilot.modes import Mode
    from firmware_sim.sensors.gps import GPS_TYPES
    from firmware_sim.sensors.suite import SensorParams
    from firmware_sim.vehicle.hydrostatics import floating_equilibrium
    from firmware_sim.vehicle.params import DEFAULT_PARAMS
    from missions.geometry import build_world
    from protocols.vocabulary import Medium as ApMedium

    world = build_world(plan)
    (mission,) = missions.to_missions(plan)
    n, e = missions.model.resolve(plan.home, plan.start_position)
    z = floating_equilibrium(DEFAULT_PARAMS, world.fluid.density_kg_m3).centre_of_mass_depth_m
    loop = ClosedLoop.start(position_ned=(n, e, z), world=world, home=plan.home, seed=seed,
                            sensors=SensorParams(gps=GPS_TYPES["rtk"]))
    ap = loop.ap
    loop.run(2.5)  # the estimator settles
    assert ap.set_mission(list(mission.items)).result == 0
    t0, mah0 = loop.now, loop.sim.aquatic_reading.consumed_mah
    assert ap.set_mode(Mode.AQUA_AUTO, loop.now).result == 0
    assert ap.arm(loop.now).result == 0
    loop.run_until(lambda: bool(loop.of_type(MissionFinished)), 120.0)
    loop.run_until(lambda: ap.medium == ApMedium.SURFACE, 30.0)
    return Flown(loop.now - t0, loop.sim.aquatic_reading.consumed_mah - mah0)


@pytest.mark.parametrize("fluid", ["fresh", "sea"])
def test_the_estimate_matches_a_flight_of_an_aquatic_phase(fluid: str) -> None:
    plan = _plan(fluid)
    (phase,) = missions.estimate(plan).phases
    flown = fly_phase(plan)
    assert flown.duration_s == pytest.approx(phase.duration_s, rel=TIME_TOL)
    assert flown.aquatic_mah == pytest.approx(phase.aquatic.used_mah, rel=MAH_TOL)


def test_sea_water_costs_more_than_fresh_as_flown() -> None:
    fresh, sea = (missions.estimate(_plan(f)).phases[0] for f in ("fresh", "sea"))
    # the heave thruster holds 0.56 N down at sea against 0.42 N in fresh water, and dives
    # slower against it
    assert sea.aquatic.used_mah > 1.2 * fresh.aquatic.used_mah
    assert sea.duration_s > fresh.duration_s
