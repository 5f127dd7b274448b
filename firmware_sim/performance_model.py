"""The firmware's answer to ``world.performance.VehiclePerformance``: what the plan tools need.

Every number comes from where the firmware itself keeps it: the vehicle model
(``vehicle.params.DEFAULT_PARAMS``), the battery model's calibrations (``vehicle.battery``),
the hydrostatics and hull immersion, the water navigator's radii (``autopilot.guidance``), the
medium estimator's hysteresis, the parameter defaults (``autopilot.params``) and the mission
executor's tables (``autopilot.mission``). ``missions`` keeps a default built from the same
numbers; tests/test_layers.py checks that it equals this, so a change here cannot silently
move the plan estimates.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from firmware_sim.autopilot import guidance, mission
from firmware_sim.autopilot import medium as medium_estimator
from firmware_sim.autopilot.param_store import ParamSpec
from firmware_sim.autopilot.params import autopilot_param_specs
from firmware_sim.vehicle import battery as b
from firmware_sim.vehicle.hydro import hull_immersion, thruster_wetness
from firmware_sim.vehicle.hydrostatics import SinksError, floating_equilibrium
from firmware_sim.vehicle.params import DEFAULT_PARAMS
from world.fluids import FLUIDS
from world.performance import FluidPerformance, Speeds, VehiclePerformance
from world.world import open_water


def _fluid(name: str) -> FluidPerformance:
    p = DEFAULT_PARAMS
    world = open_water(name)
    rho, g = world.fluid.density_kg_m3, world.gravity_m_s2
    try:
        rest = floating_equilibrium(p, rho).centre_of_mass_depth_m
    except SinksError:
        rest = 0.0
    # Afloat at rest; a vehicle that sinks is held with the hull's top at the surface, its
    # centre of mass about the hull's half-height under.
    floats = rho * g * p.hull_volume_m3 - p.mass_kg * g > 0.0
    z = rest if floats else p.hull_semi_z_m
    pos, level = np.array([0.0, 0.0, z]), np.eye(3)
    immersion, _ = hull_immersion(pos, level, True, p)
    wet = thruster_wetness(pos, level, True, p)
    cruise = b.aquatic_cruise_endurance_min(p, world)
    return FluidPerformance(
        fluid=name, rest_depth_m=float(rest), surface_immersion=float(immersion),
        surface_wetness=(float(wet[0]), float(wet[1]), float(wet[2])),
        cruise_current_a=float(cruise.mean_current_a),
        cruise_endurance_s=float(cruise.endurance_min * 60.0),
        cruise_motor_power_w=float(cruise.motor_power_w))


def _speeds(specs: dict[str, ParamSpec], names: tuple[str, str, str], scale: float) -> Speeds:
    """Defaults and ranges of the three speed parameters ``names``, times ``scale`` (m/s)."""
    values = [(specs[n].default * scale, (specs[n].minimum * scale, specs[n].maximum * scale))
              for n in names]
    return Speeds(float(values[0][0]), float(values[1][0]), float(values[2][0]),
                  values[0][1], values[1][1], values[2][1])


@cache
def performance() -> VehiclePerformance:
    """The default vehicle's performance, computed once (about a second: the battery runs)."""
    p = DEFAULT_PARAMS
    specs = {s.name: s for s in autopilot_param_specs()}
    defaults = {name: s.default for name, s in specs.items()}
    cm = 0.01  # the aerial parameters are in centimetres, as ArduCopter's
    hover = b.hover_endurance(p)
    resting = b.run_to_cutoff(b.aerial_battery(p), hover.motor_power_w,
                              p.aerial_avionics_current_a, b.HOVER_STEP_S, resting=True)
    return VehiclePerformance(
        mass_kg=p.mass_kg, hull_volume_m3=p.hull_volume_m3, hull_semi_z_m=p.hull_semi_z_m,
        gear_height_m=p.gear_height_m, collision_radius_m=p.collision_radius_m,
        damping_linear_x=p.damping_linear_x, damping_quadratic_x=p.damping_quadratic_x,
        damping_linear_z=p.damping_linear_z, damping_quadratic_z=p.damping_quadratic_z,
        heave_thrust_max_n=p.heave_thrust_max_n, rear_thrust_max_n=p.rear_thrust_max_n,
        thruster_disc_area_m2=b.thruster_disc_area_m2(p),
        thruster_efficiency=p.thruster_efficiency,
        lipo_capacity_mah=p.lipo_capacity_mah, nimh_capacity_mah=p.nimh_capacity_mah,
        aquatic_avionics_current_a=p.aquatic_avionics_current_a,
        hover_current_a=float(resting.mean_current_a),
        hover_charge_mah=float(resting.charge_used_mah),
        hover_duration_s=float(resting.duration_s),
        fluids=tuple(_fluid(name) for name in FLUIDS),
        slow_radius_m=guidance.SLOW_RADIUS_M, stop_radius_m=guidance.STOP_RADIUS_M,
        surface_hold_depth_m=guidance.SURFACE_HOLD_DEPTH_M,
        submerged_exit_m=medium_estimator.SUBMERGED_EXIT_M,
        aerial_speeds=_speeds(specs, ("WPNAV_SPEED", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN"), cm),
        aquatic_speeds=_speeds(specs, ("AQUA_SPEED", "AQUA_SPEED_UP", "AQUA_SPEED_DN"), 1.0),
        aerial_accel_m_s2=float(defaults["WPNAV_ACCEL"]) * cm,
        land_alt_low_m=float(defaults["LAND_ALT_LOW"]) * cm,
        land_speed_m_s=float(defaults["LAND_SPEED"]) * cm,
        rtl_alt_m=float(defaults["RTL_ALT"]) * cm,
        aqua_wp_radius_m=float(defaults["AQUA_WP_RADIUS"]),
        aqua_depth_tol_m=float(defaults["AQUA_DEPTH_TOL"]),
        batt_low_mah=float(defaults["BATT_LOW_MAH"]),
        batt2_low_mah=float(defaults["BATT2_LOW_MAH"]),
        mission_max_items=mission.MISSION_MAX_ITEMS,
        nav_commands=frozenset(int(c) for c in mission.NAV_COMMANDS),
        supported_commands=frozenset(int(c) for c in mission.SUPPORTED_COMMANDS),
        upload_commands=frozenset(int(c) for c in mission.UPLOAD_COMMANDS))
