"""Pressure in the air above the water and in the water below it (SI units).

The air follows the ISA troposphere from the water surface (z = 0, home's datum) with
``SURFACE_PRESSURE_PA`` there; the water adds ρ g d below the surface.
"""

from __future__ import annotations

SURFACE_PRESSURE_PA = 101325.0  # standard atmosphere, at the water surface
ISA_LAPSE_PER_M = 0.0065 / 288.15  # L / T0 (1/m)
ISA_EXPONENT = 5.255877  # g M / (R L)


def air_pressure_pa(height_m: float, surface_pa: float = SURFACE_PRESSURE_PA) -> float:
    """ISA pressure at ``height_m`` above the surface datum."""
    # float ** float is typed Any (a negative base gives a complex); the base is positive here.
    return surface_pa * float((1.0 - ISA_LAPSE_PER_M * height_m) ** ISA_EXPONENT)


def pressure_altitude_m(pressure_pa: float, surface_pa: float = SURFACE_PRESSURE_PA) -> float:
    """Height above the datum whose ISA pressure is ``pressure_pa`` (inverse of the above)."""
    return (1.0 - float((pressure_pa / surface_pa) ** (1.0 / ISA_EXPONENT))) / ISA_LAPSE_PER_M


def water_pressure_pa(depth_m: float, density_kg_m3: float, gravity_m_s2: float,
                      surface_pa: float = SURFACE_PRESSURE_PA) -> float:
    """Absolute pressure ``depth_m`` below the surface: atmospheric + ρ g d."""
    return surface_pa + density_kg_m3 * gravity_m_s2 * depth_m
