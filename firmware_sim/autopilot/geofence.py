"""The fence and the rally points on board: what was uploaded, whether the fence is on, what
it is breached by now. The geometry is ``fence.py``'s; what a breach does is ``failsafes.py``'s.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from firmware_sim.autopilot import fence
from protocols.mission import MissionItem

if TYPE_CHECKING:
    from firmware_sim.estimation.estimator import Estimate

NE = tuple[float, float]


class Geofence:
    """The uploaded zones and rally points, DO_FENCE_ENABLE's override, the breach now."""

    def __init__(self) -> None:
        self.override: int | None = None  # DO_FENCE_ENABLE's, over FENCE_ENABLE
        self.zones = fence.Zones()
        self.breach: frozenset[str] = frozenset()
        self.rally: tuple[NE, ...] = ()

    def enabled(self, fence_enable: float) -> bool:
        """On: DO_FENCE_ENABLE's setting if one came, else FENCE_ENABLE."""
        if self.override is not None:
            return self.override != 0
        return fence_enable != 0

    def status(self, fence_enable: float) -> tuple[bool, bool, bool]:
        """(present, enabled, breached) for SYS_STATUS's geofence bits: present once a fence
        is uploaded or enabled, as ArduPilot reports it."""
        enabled = self.enabled(fence_enable)
        present = enabled or bool(self.zones.zones)
        return present, enabled, enabled and bool(self.breach)

    def enable(self, setting: int) -> str:
        """DO_FENCE_ENABLE: 0 off, 1 on, 2 the floor off (there is no floor: stays on); the
        STATUSTEXT saying so."""
        self.override = 0 if setting == 0 else 1
        if setting == 0:
            self.breach = frozenset()
        return {0: "Fence disabled", 1: "Fence enabled"}.get(setting, "Fence enabled (no floor)")

    def set_fence(self, items: list[MissionItem], item_ned: Callable[[float, float], NE]
                  ) -> None:
        """A fence list (uploaded and checked whole) replaces the zones."""
        self.zones = fence.zones_from_items(items, item_ned)
        self.breach = frozenset()

    def set_rally(self, items: Sequence[MissionItem], item_ned: Callable[[float, float], NE]
                  ) -> None:
        self.rally = tuple(item_ned(i.lat_deg, i.lon_deg) for i in items)

    def rtl_point(self, est: Estimate | None, home_ne: NE, include_home: bool) -> NE:
        """Where RTL goes: the nearest rally point, or home when it is nearer
        (``include_home``, RALLY_INCL_HOME) or there is none."""
        if not self.rally or est is None:
            return home_ne
        n, e, _ = est.position_ned_m
        choices = list(self.rally)
        if include_home:
            choices.append(home_ne)
        point = fence.nearest(choices, n, e)
        return home_ne if point is None else point

    def ok_to_arm(self, est: Estimate | None, limits: fence.Limits, home_ne: NE,
                  enabled: bool) -> bool:
        """The pre-arm check (``fence.arming_allowed``: a breach refuses, as ArduPilot's)."""
        if not enabled or est is None:
            return True
        n, e, _ = est.position_ned_m
        return fence.arming_allowed(self.zones, limits, n, e, home_ne)

    def update(self, est: Estimate, limits: fence.Limits, home_ne: NE
               ) -> tuple[frozenset[str], bool]:
        """Check the estimate: (the kinds newly breached, whether a breach just cleared)."""
        n, e, _ = est.position_ned_m
        alt = est.altitude_m if not est.in_water else 0.0
        depth = est.depth_m if est.in_water else 0.0
        now = fence.breaches(self.zones, limits, n, e, alt, depth, home_ne)
        new = now - self.breach
        cleared = not now and bool(self.breach)
        self.breach = now
        return new, cleared
