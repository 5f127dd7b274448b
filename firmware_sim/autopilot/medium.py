"""The vehicle's own idea of where it is (AIR, SURFACE, SUBMERGED, GROUND) and its landed state.

The physics knows the truth (``firmware_sim.vehicle.medium.classify``); the autopilot only has
its estimate and sensors, so it decides with thresholds and hysteresis (docs/design.md, Medium):

- the depth sensor port (at the centre of mass height) reads water (``Estimate.in_water``), held
  for ``WET_DWELL_S`` before it counts (a splash or a sensor flicker is not a medium change);
- wet and the centre of mass deeper than ``SUBMERGED_ENTER_M`` -> SUBMERGED; back to SURFACE
  only above ``SUBMERGED_EXIT_M`` and rising or still slowly (< ``FLOAT_SPEED_M_S``). The
  default hull floats with its centre of mass 3.5 cm deep and is fully under at 4.3 cm, so the
  band 5-7 cm sits just past the hull top: GPS and the 2.4 GHz link are gone by 8 cm;
- wet and shallow -> SURFACE (floating);
- dry -> GROUND if the land detector (the caller's ``on_ground``) says so and the vertical
  speed is under 0.5 m/s, else AIR.

``landed_state`` (MAV_LANDED_STATE) follows docs/design.md: ON_GROUND while floating or standing on
the ground, IN_AIR in flight and under water, TAKEOFF and LANDING while those phases run.
"""

from __future__ import annotations

from protocols.base import mavlink
from protocols.vocabulary import Medium

__all__ = ["MediumEstimator", "landed_state"]

SUBMERGED_ENTER_M = 0.07
SUBMERGED_EXIT_M = 0.05
FLOAT_SPEED_M_S = 0.3
WET_DWELL_S = 0.2
GROUND_SPEED_M_S = 0.5  # "on the ground" also needs the vertical speed small

LANDED_ON_GROUND: int = mavlink.MAV_LANDED_STATE_ON_GROUND
LANDED_IN_AIR: int = mavlink.MAV_LANDED_STATE_IN_AIR
LANDED_TAKEOFF: int = mavlink.MAV_LANDED_STATE_TAKEOFF
LANDED_LANDING: int = mavlink.MAV_LANDED_STATE_LANDING


class MediumEstimator:
    """Hysteresis over the estimate; ``update`` at the autopilot's outer rate."""

    __slots__ = ("_change_since", "_wet", "medium")

    def __init__(self, medium: Medium = Medium.GROUND) -> None:
        self.medium = medium
        self._wet = medium in (Medium.SURFACE, Medium.SUBMERGED)
        self._change_since: float | None = None

    def update(self, in_water: bool, depth_m: float, down_speed_m_s: float, on_ground: bool,
               now: float) -> Medium:
        """``in_water``: the depth sensor reads water; ``depth_m``: estimated depth of the
        centre of mass (m, + down); ``down_speed_m_s``: estimated vertical speed (+ down);
        ``on_ground``: the land detector (or disarmed and dry)."""
        if in_water != self._wet:
            if self._change_since is None:
                self._change_since = now
            if now - self._change_since >= WET_DWELL_S:
                self._wet = in_water
                self._change_since = None
        else:
            self._change_since = None
        m = self.medium
        if self._wet:
            if m == Medium.SUBMERGED:
                if depth_m < SUBMERGED_EXIT_M and down_speed_m_s < FLOAT_SPEED_M_S:
                    m = Medium.SURFACE
            elif depth_m > SUBMERGED_ENTER_M:
                m = Medium.SUBMERGED
            else:
                m = Medium.SURFACE
        else:
            m = Medium.GROUND if on_ground and abs(down_speed_m_s) < GROUND_SPEED_M_S \
                else Medium.AIR
        self.medium = m
        return m

    def reset(self, medium: Medium) -> None:
        self.medium = medium
        self._wet = medium in (Medium.SURFACE, Medium.SUBMERGED)
        self._change_since = None


def landed_state(medium: Medium, taking_off: bool, landing: bool) -> int:
    """MAV_LANDED_STATE for EXTENDED_SYS_STATE (docs/design.md, Medium)."""
    if taking_off:
        return LANDED_TAKEOFF
    if landing:
        return LANDED_LANDING
    if medium in (Medium.GROUND, Medium.SURFACE):
        return LANDED_ON_GROUND
    return LANDED_IN_AIR
