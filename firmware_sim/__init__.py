"""The vehicle: physics, sensors, estimation, control, the autopilot and the SITL around them."""

from __future__ import annotations

from world.performance import VehiclePerformance


def performance() -> VehiclePerformance:
    """What the plan tools need to know of the default vehicle (``world.performance``): the
    firmware's numbers, computed on first call (the battery model runs) and kept."""
    from firmware_sim.performance_model import performance as measure

    return measure()
