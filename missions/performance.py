"""The vehicle's performance as the plan tools use it, without importing the firmware.

``DEFAULT`` is the default vehicle's ``world.performance.VehiclePerformance``, written out from
``firmware_sim.performance()``: tests/test_layers.py checks that the two are equal, so a change
of the firmware's guidance, battery model or parameter defaults fails there until the numbers
here are brought along (and with them the estimates). ``use`` puts another vehicle's in its
place (its caller, a layer above both, asks the firmware); ``current`` is what the checks and
the estimate read.

``thruster_power_w`` is the battery model's thruster load (``firmware_sim.vehicle.battery
.ThrusterLoad``) over these numbers; the same test checks it against the firmware's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from protocols.mission import DIALECT_COMMANDS
from world.performance import FluidPerformance, Speeds, VehiclePerformance

__all__ = ["DEFAULT", "current", "thruster_power_w", "use"]

DEFAULT = VehiclePerformance(
    mass_kg=0.476,
    hull_volume_m3=0.00052,
    hull_semi_z_m=0.02298904733549599,
    gear_height_m=0.05,
    collision_radius_m=0.17,
    damping_linear_x=0.5,
    damping_quadratic_x=3.0,
    damping_linear_z=2.0,
    damping_quadratic_z=8.0,
    heave_thrust_max_n=1.2,
    rear_thrust_max_n=0.3,
    thruster_disc_area_m2=0.0007068583470577034,
    thruster_efficiency=0.188,
    lipo_capacity_mah=400.0,
    nimh_capacity_mah=120.0,
    aquatic_avionics_current_a=0.12,
    hover_current_a=47.5410173007265,
    hover_charge_mah=398.23529411764684,
    hover_duration_s=30.156002968022737,
    fluids=(
        FluidPerformance(
            fluid="fresh",
            rest_depth_m=0.034847338219217504,
            surface_immersion=0.9170352788866112,
            surface_wetness=(1.0, 1.0, 1.0),
            cruise_current_a=0.6566556869467137,
            cruise_endurance_s=601.52153708085,
            cruise_motor_power_w=1.7819774841562306,
        ),
        FluidPerformance(
            fluid="brackish",
            rest_depth_m=0.03429828075804182,
            surface_immersion=0.9063214013709064,
            surface_wetness=(1.0, 1.0, 1.0),
            cruise_current_a=0.743912207703346,
            cruise_endurance_s=522.4745533447849,
            cruise_motor_power_w=2.041733336763415,
        ),
        FluidPerformance(
            fluid="sea",
            rest_depth_m=0.03365333013261401,
            surface_immersion=0.8930581613508443,
            surface_wetness=(1.0, 1.0, 1.0),
            cruise_current_a=0.8642596331103072,
            cruise_endurance_s=420.49739324129285,
            cruise_motor_power_w=2.3925149578557394,
        ),
        FluidPerformance(
            fluid="oil",
            rest_depth_m=0.0,
            surface_immersion=0.596965862119875,
            surface_wetness=(1.0, 1.0, 1.0),
            cruise_current_a=0.4482660927833554,
            cruise_endurance_s=915.9596958603469,
            cruise_motor_power_w=1.1264743602603047,
        ),
    ),
    slow_radius_m=2.0,
    stop_radius_m=0.5,
    surface_hold_depth_m=0.1,
    submerged_exit_m=0.05,
    aerial_speeds=Speeds(speed_m_s=3.0, up_m_s=1.5, down_m_s=1.0, speed_range=(0.2, 3.0),
                         up_range=(0.1, 1.5), down_range=(0.1, 1.5)),
    aquatic_speeds=Speeds(speed_m_s=0.25, up_m_s=0.25, down_m_s=0.2, speed_range=(0.05, 0.35),
                          up_range=(0.02, 0.4), down_range=(0.02, 0.3)),
    aerial_accel_m_s2=2.0,
    land_alt_low_m=2.0,
    land_speed_m_s=0.5,
    rtl_alt_m=7.0,
    aqua_wp_radius_m=1.0,
    aqua_depth_tol_m=0.2,
    batt_low_mah=150.0,
    batt2_low_mah=12.0,
    mission_max_items=700,
    nav_commands=frozenset({16, 17, 18, 19, 20, 21, 22, 82, 93}),
    supported_commands=frozenset({16, 17, 18, 19, 20, 21, 22, 82, 93, 112, 114, 115, 177, 178,
                                179, 181, 182, 183, 184, 189, 195, 197, 201, 203, 206, 207}),
    upload_commands=frozenset(int(c) for c in DIALECT_COMMANDS),
)

_current: list[VehiclePerformance] = [DEFAULT]


def use(performance: VehiclePerformance) -> None:
    """Check and estimate plans for ``performance`` from now on (``DEFAULT`` to go back)."""
    _current[0] = performance


def current() -> VehiclePerformance:
    """The performance the checks and the estimate use now."""
    return _current[0]


def thruster_power_w(perf: VehiclePerformance, thrusts_effective: Sequence[float],
                     wetness: Sequence[float], fluid_density: float) -> float:
    """Electrical power into the heave, rear-left and rear-right thrusters (W) for effective
    thrusts (thrust x wetness, N): each draws w |T|^1.5 / sqrt(2 rho A) / efficiency with T its
    own thrust (T_e / w, capped at its rating), as the firmware's battery model has it."""
    limits = (perf.heave_thrust_max_n, perf.rear_thrust_max_n, perf.rear_thrust_max_n)
    root = math.sqrt(2.0 * fluid_density * perf.thruster_disc_area_m2)
    total = 0.0
    for t_eff, wet, limit in zip(thrusts_effective, wetness, limits, strict=True):
        w = min(1.0, max(0.0, float(wet)))
        if w <= 1e-9:
            continue
        own = min(limit, abs(float(t_eff)) / w)
        total += w * (abs(own) ** 1.5 / root)
    return total / perf.thruster_efficiency
