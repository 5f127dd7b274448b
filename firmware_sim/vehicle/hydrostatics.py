"""Closed-form hydrostatics of the upright vehicle: how it floats and what holds it at depth.

Pure functions of the parameters and the fluid, used by the model report, the tests (which
check them against the simulated vehicle) and the autopilot's feed-forward.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_sim.vehicle.params import VehicleParams
from world.world import GRAVITY_M_S2


@dataclass(frozen=True)
class Floating:
    """The upright floating equilibrium (m, NED depths positive down)."""

    immersed_fraction: float
    hull_centre_depth_m: float
    centre_of_mass_depth_m: float
    draft_m: float  # depth of the hull's lowest point
    freeboard_m: float  # height of the hull's top above the water


class SinksError(ValueError):
    """The vehicle is heavier than the fluid it would displace: it does not float."""


def net_buoyancy_n(p: VehicleParams, density_kg_m3: float,
                   gravity: float = GRAVITY_M_S2) -> float:
    """Buoyancy minus weight when fully submerged (N, positive = rises)."""
    return (density_kg_m3 * p.hull_volume_m3 - p.mass_kg) * gravity


def neutral_heave_thrust_n(p: VehicleParams, density_kg_m3: float,
                           gravity: float = GRAVITY_M_S2) -> float:
    """Heave thrust (N, + pushes down) that holds the submerged vehicle at any depth."""
    return net_buoyancy_n(p, density_kg_m3, gravity)


def floating_equilibrium(p: VehicleParams, density_kg_m3: float) -> Floating:
    """Where the upright vehicle floats at rest in still water."""
    fraction = p.mass_kg / (density_kg_m3 * p.hull_volume_m3)
    if fraction >= 1.0:
        raise SinksError(
            f"the vehicle ({p.mass_kg:g} kg) outweighs the {density_kg_m3:g} kg/m³ fluid its "
            f"hull displaces ({density_kg_m3 * p.hull_volume_m3:.3f} kg): it sinks")
    from scipy.optimize import brentq  # here only: the autopilot needs just the functions above

    # The ellipsoid's immersed fraction is s²(3 - 2s) for normalised immersion s.
    s = brentq(lambda s: s * s * (3.0 - 2.0 * s) - fraction, 0.0, 1.0, xtol=1e-15)
    c = p.hull_semi_z_m
    centre = (2.0 * s - 1.0) * c
    return Floating(
        immersed_fraction=fraction,
        hull_centre_depth_m=centre,
        centre_of_mass_depth_m=centre + p.buoyancy_centre_height_m,
        draft_m=centre + c,
        freeboard_m=c - centre,
    )
