"""Which medium the vehicle is in, from the physics' ground truth (docs/design.md, Medium).

The values themselves (``Medium``) are the link's vocabulary, ``protocols.vocabulary``.
"""

from __future__ import annotations

import numpy as np

from firmware_sim.vehicle.dynamics import D_GROUND_LOAD, D_IMMERSION
from protocols.vocabulary import Medium

# The hull is "submerged" once its top is under (the immersed fraction is then exactly 1), and
# "floating" from a few per cent immersion: a touch of spray is not a landing.
SUBMERGED_FRACTION = 1.0 - 1e-9
SURFACE_FRACTION = 0.05


def classify(diag: np.ndarray, weight_n: float) -> Medium:
    """The medium from the diagnostics of ``dynamics.evaluate`` (truth, no hysteresis)."""
    immersion = float(diag[D_IMMERSION])
    if immersion >= SUBMERGED_FRACTION:
        return Medium.SUBMERGED
    if immersion >= SURFACE_FRACTION:
        return Medium.SURFACE
    if float(diag[D_GROUND_LOAD]) > 0.05 * weight_n:
        return Medium.GROUND
    return Medium.AIR
