"""What a plan's checks and estimate need to know of the vehicle, as plain numbers.

The contract between the firmware, which fills it (``firmware_sim.performance()``, from its
vehicle model, battery model, guidance constants and parameter defaults), and the plan tools
(``missions``), which read it without importing the firmware (``missions.performance``
holds a default built from the same numbers, checked against the firmware's by a test). It
lives in the bottom layer because both sides import it and neither may import the other.

Units are SI with the unit in the name; thrusts in N, charges in mAh, currents in A.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FluidPerformance", "Speeds", "VehiclePerformance"]


@dataclass(frozen=True)
class Speeds:
    """A mission mode's default speeds (m/s) and the ranges its parameters accept: horizontal
    (WPNAV_SPEED, AQUA_SPEED), up (..._SPEED_UP) and down (..._SPEED_DN)."""

    speed_m_s: float
    up_m_s: float
    down_m_s: float
    speed_range: tuple[float, float]
    up_range: tuple[float, float]
    down_range: tuple[float, float]


@dataclass(frozen=True)
class FluidPerformance:
    """The aquatic system at rest and at the calibrated cruise in one fluid preset.

    ``rest_depth_m``: the centre of mass depth afloat at rest (0: the fluid is too light to
    float in, awash); ``surface_immersion`` and ``surface_wetness`` (heave, rear left, rear
    right): afloat at rest, or held with the hull's top at the surface when it sinks;
    ``cruise_*``: the NiMH under the calibrated cruise (0.25 m/s at 1 m) in this fluid.
    """

    fluid: str
    rest_depth_m: float
    surface_immersion: float
    surface_wetness: tuple[float, float, float]
    cruise_current_a: float
    cruise_endurance_s: float
    cruise_motor_power_w: float


@dataclass(frozen=True)
class VehiclePerformance:
    """The vehicle as the plan tools see it (module docstring)."""

    # -- the vehicle model
    mass_kg: float
    hull_volume_m3: float
    hull_semi_z_m: float
    gear_height_m: float
    collision_radius_m: float
    damping_linear_x: float
    damping_quadratic_x: float
    damping_linear_z: float
    damping_quadratic_z: float
    heave_thrust_max_n: float
    rear_thrust_max_n: float
    thruster_disc_area_m2: float
    thruster_efficiency: float
    lipo_capacity_mah: float
    nimh_capacity_mah: float
    aquatic_avionics_current_a: float
    # -- the battery model: hover on the LiPo to its sag-compensated critical voltage
    hover_current_a: float
    hover_charge_mah: float
    hover_duration_s: float
    # -- the aquatic system in each fluid preset
    fluids: tuple[FluidPerformance, ...]
    # -- guidance (the water navigator's radii, the surface hold) and the medium estimator
    slow_radius_m: float
    stop_radius_m: float
    surface_hold_depth_m: float
    submerged_exit_m: float
    # -- parameter defaults (and the speeds' ranges)
    aerial_speeds: Speeds
    aquatic_speeds: Speeds
    aerial_accel_m_s2: float
    land_alt_low_m: float
    land_speed_m_s: float
    rtl_alt_m: float
    aqua_wp_radius_m: float
    aqua_depth_tol_m: float
    batt_low_mah: float
    batt2_low_mah: float
    # -- what the vehicle's mission executor accepts and runs (MAV_CMD ids)
    mission_max_items: int
    nav_commands: frozenset[int]
    supported_commands: frozenset[int]
    upload_commands: frozenset[int]

    def fluid(self, name: str) -> FluidPerformance:
        """The aquatic system in fluid preset ``name``."""
        for f in self.fluids:
            if f.fluid == name:
                return f
        raise KeyError(f"no performance for fluid {name!r}; fluids are "
                       f"{', '.join(f.fluid for f in self.fluids)}")
