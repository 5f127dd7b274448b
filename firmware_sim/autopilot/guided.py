"""GUIDED and AQUA_GUIDED targets: DO_REPOSITION and SET_POSITION_TARGET_* (``targets`` reads
the messages), checked whole against the vehicle's limits before anything changes, then
handed to guidance (``AirNav.goto`` / ``velocity`` / ``posvel`` / ``set_yaw``,
``WaterNav.goto``)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from firmware_sim.autopilot import guidance
from firmware_sim.autopilot.mode_machine import Trigger
from firmware_sim.autopilot.modes import Mode
from firmware_sim.autopilot.speeds import above, speed_limits
from firmware_sim.autopilot.targets import ALT_MAX_M, DEPTH_MAX_M, GuidedTarget
from protocols.command import CommandOutcome

if TYPE_CHECKING:
    from firmware_sim.autopilot.autopilot import Autopilot

__all__ = ["GOTO_CLEARANCE_M", "GUIDED_TIMEOUT_S", "Guided"]

GOTO_CLEARANCE_M = 1.0  # height above the takeoff point before a takeoff takes a new target
# A GUIDED velocity or turn rate not renewed within this (s) stops (ArduCopter's GUID_TIMEOUT)
GUIDED_TIMEOUT_S = 3.0


class Guided:
    """The guided modes' targets on one autopilot (module docstring)."""

    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap

    def reposition(self, lat_deg: float, lon_deg: float, alt_m: float,
                   change_mode: bool = False) -> CommandOutcome:
        """MAV_CMD_DO_REPOSITION: GUIDED (alt above home, 0-ALT_MAX_M) or AQUA_GUIDED (alt
        negative = depth). ``change_mode``: switch to the family's guided mode first. NaN
        lat/lon: here; NaN alt: the current height or depth."""
        ap = self.ap
        if change_mode and ap.mode not in (Mode.GUIDED, Mode.AQUA_GUIDED):
            why = ap.modes.fire(Trigger.REPOSITION)
            if why is not None:
                return CommandOutcome.denied(why)
        if ap.mode == Mode.GUIDED:
            return self._guided_air(lat_deg, lon_deg, alt_m, "Reposition refused")
        if ap.mode == Mode.AQUA_GUIDED:
            return self._guided_water(lat_deg, lon_deg, alt_m, "Reposition refused")
        return CommandOutcome.denied(f"Reposition needs GUIDED (mode {ap.mode.name})")

    def target_ne(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """(lat, lon) as NED from home; NaN: where the vehicle is."""
        if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
            n, e, _ = self.ap.require_est().position_ned_m
            return n, e
        return self.ap.item_ned(lat_deg, lon_deg)

    def _air_not_ready(self) -> str | None:
        """Why a GUIDED target cannot be taken now, or None."""
        ap = self.ap
        est = ap.est
        if est is None or not ap.armed:
            return "not armed"
        # During a takeoff a new target is taken once the vehicle is clear of the ground
        # (MAVSDK and scripts send the goto as soon as they see some height).
        if ap.air.landed or (ap.air.taking_off and est.altitude_m
                             < ap.air.takeoff_start_alt + GOTO_CLEARANCE_M):
            return "take off first"
        return None

    def _air_alt(self, alt_m: float) -> tuple[float, str | None]:
        """A GUIDED target's altitude above home: NaN is the current height; (alt, None), or
        (NaN, why) outside 0..ALT_MAX_M (targets.ALT_MAX_M says why that band)."""
        if math.isnan(alt_m):
            air = self.ap.air
            held = air.phase == guidance.AirPhase.HOLD
            return (air.hold_point[2] if held else self.ap.require_est().altitude_m), None
        if alt_m < 0.0:
            return math.nan, "alt < 0 (AQUA_GUIDED)"
        if alt_m > ALT_MAX_M:
            return math.nan, f"alt {alt_m:.3g} m > {ALT_MAX_M:.0f} m max"
        return alt_m, None

    def _guided_air(self, lat_deg: float, lon_deg: float, alt_m: float, what: str
                    ) -> CommandOutcome:
        """Fly to (lat, lon, alt above home) in GUIDED; ``what`` begins a refusal's text."""
        why = self._air_not_ready()
        if why is None:
            alt_m, why = self._air_alt(alt_m)
        if why is not None:
            return CommandOutcome.denied(f"{what}: {why}")
        n, e = self.target_ne(lat_deg, lon_deg)
        self.ap.air.goto(self.ap.require_est(), n, e, alt_m)
        return CommandOutcome.accepted()

    def _water_depth(self, alt_m: float) -> tuple[float, str | None]:
        """An AQUA_GUIDED target's depth (m, + down) from its altitude (negative = depth; NaN:
        the current depth), or (NaN, why) above the surface or below the depth limit
        (AQUA_DEPTH_MAX, or DEPTH_MAX_M when that is 0)."""
        ap = self.ap
        if math.isnan(alt_m):
            return (ap.water.target[2] if ap.water.phase in (
                guidance.WaterPhase.GOTO, guidance.WaterPhase.HOLD)
                else max(ap.require_est().depth_m, 0.0)), None
        if alt_m > 0.0:
            return math.nan, "alt > 0 in AQUA_GUIDED"
        limit = ap.params_si["AQUA_DEPTH_MAX"]
        limit = limit if limit > 0.0 else DEPTH_MAX_M
        if -alt_m > limit:
            return math.nan, f"deeper than {limit:.1f} m"
        return -alt_m, None

    def _guided_water(self, lat_deg: float, lon_deg: float, alt_m: float, what: str
                      ) -> CommandOutcome:
        """Swim to (lat, lon; NaN: here) at depth -alt in AQUA_GUIDED; ``what`` begins a
        refusal."""
        if self.ap.est is None or not self.ap.armed:
            return CommandOutcome.denied(f"{what}: not armed")
        return self._swim_to(*self.target_ne(lat_deg, lon_deg), alt_m, what)

    def _swim_to(self, n: float, e: float, alt_m: float, what: str) -> CommandOutcome:
        ap = self.ap
        if ap.est is None or not ap.armed:
            return CommandOutcome.denied(f"{what}: not armed")
        depth, why = self._water_depth(alt_m)
        if why is not None:
            return CommandOutcome.denied(f"{what}: {why}")
        ap.water.goto(ap.est, n, e, depth, radius=ap.params_si["AQUA_WP_RADIUS"])
        return CommandOutcome.accepted()

    def set_target(self, target: GuidedTarget, now: float, what: str, timeout_s: float
                   ) -> CommandOutcome:
        """``Autopilot.set_guided_target`` (its docstring)."""
        ap = self.ap
        if ap.mode == Mode.AQUA_GUIDED:
            if target.velocity is not None or target.yaw is not None or \
                    target.yaw_rate is not None or target.position is None:
                return CommandOutcome.denied(f"{what}: only positions in AQUA_GUIDED")
            return self._swim_to(*target.position, what)
        if ap.mode != Mode.GUIDED:
            return CommandOutcome.denied(f"{what}: needs GUIDED (mode {ap.mode.name})")
        why = self._air_not_ready() or self._motion_refusal(target)
        position = target.position
        if why is None and position is not None:
            alt, why = self._air_alt(position[2])
            position = (position[0], position[1], alt)
        if why is not None:
            return CommandOutcome.denied(f"{what}: {why}")
        self._fly_target(position, target, now + timeout_s)
        return CommandOutcome.accepted()

    def _motion_refusal(self, target: GuidedTarget) -> str | None:
        """Why a target's velocity or turn rate is beyond the vehicle, or None. The limits
        are the speed parameters' ranges (``speeds``) and the heading loop's rate limit."""
        if target.velocity is not None:
            vn, ve, vd = target.velocity
            speed, top = math.hypot(vn, ve), speed_limits(1, False)[1]
            if above(speed, top):
                return f"speed {speed:.3g} m/s > {top:.2f} max"
            up, down = speed_limits(2, False)[1], speed_limits(3, False)[1]
            if above(-vd, up):
                return f"climb {-vd:.3g} m/s > {up:.2f} max"
            if above(vd, down):
                return f"descent {vd:.3g} m/s > {down:.2f} max"
        rate, top = target.yaw_rate, self.ap.air_ctrl.rate_yaw_max
        if rate is not None and above(abs(rate), top):
            return f"yaw rate {rate:.3g} rad/s > {top:.2f}"
        return None

    def _fly_target(self, position: tuple[float, float, float] | None, target: GuidedTarget,
                    until: float) -> None:
        """Apply a checked GUIDED target (its altitude resolved in ``position``)."""
        est, air = self.ap.require_est(), self.ap.air
        if position is not None and target.velocity is not None:
            air.posvel(est, position, target.velocity, until)
        elif position is not None:
            air.goto(est, *position)
        elif target.velocity is not None:
            air.velocity(est, target.velocity, until)
        if target.yaw is not None:
            air.set_yaw(target.yaw)
        if target.yaw_rate is not None:
            air.set_yaw_rate(target.yaw_rate, until)


