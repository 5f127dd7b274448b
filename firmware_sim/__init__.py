"""The vehicle: physics, sensors, estimation, control, the autopilot and the SITL around them."""

from __future__ import annotations

import os

# The vehicle's matrices are a few rows wide: OpenBLAS's own worker threads gain nothing on
# them and spin between products, taking a third of a core each from whatever runs beside
# (another SITL, a campaign worker, the ground station). Read once, when a BLAS library
# loads (numpy's, or scipy's own later): so here, before either, unless the user chose.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from world.performance import VehiclePerformance  # after the line above: numpy comes with it


def performance() -> VehiclePerformance:
    """What the plan tools need to know of the default vehicle (``world.performance``): the
    firmware's numbers, computed on first call (the battery model runs) and kept."""
    from firmware_sim.performance_model import performance as measure

    return measure()
