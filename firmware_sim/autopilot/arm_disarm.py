"""Arming and disarming on one autopilot: the armed state, COMPONENT_ARM_DISARM's two
commands, the disarms of the failsafes and of DISARM_DELAY after a landing. The checks
themselves are ``arming.py``'s."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from firmware_sim.autopilot import arming
from firmware_sim.autopilot.events import INFO, ArmedChanged, StatusText
from firmware_sim.autopilot.modes import AIR
from protocols.base import mavlink
from protocols.command import CommandOutcome
from protocols.vocabulary import Medium

if TYPE_CHECKING:
    from firmware_sim.autopilot.autopilot import Autopilot


class ArmDisarm:
    """Whether the vehicle is armed, and the ways in and out (module docstring)."""

    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap
        self.armed = False
        self.prearm_ok = False  # the pre-arm checks, the mode aside, passed (10 Hz)
        self.landed_since: float | None = None  # for DISARM_DELAY

    def context(self) -> arming.ArmingContext:
        """What the pre-arm checks look at, now."""
        ap = self.ap
        est, now, p = ap.est, ap.now, ap.params_si
        b1, b2 = ap.batteries
        s1, s2 = ap.battery_settings
        first = ap.first_estimate_s
        return arming.ArmingContext(
            mode=ap.mode, medium=ap.medium,
            estimate_age_s=0.0 if first is None else now - first,
            epv_m=est.epv_m if est else math.inf, eph_m=est.eph_m if est else math.inf,
            speed_m_s=math.sqrt(sum(v * v for v in est.velocity_ned_m_s)) if est else 0.0,
            position_ok=ap.position_ok(), gps_ok=bool(est and est.gps_ok),
            battery1=(b1.level, b1.used_v, b1.brownout),
            battery2=(b2.level, b2.used_v, b2.brownout),
            battery1_thresholds=(s1.low_v, s1.crt_v), battery2_thresholds=(s2.low_v, s2.crt_v),
            has_mission=ap.mission.has_items,
            throttle=ap.pilot.values(now)[2] / 1000.0 if ap.pilot.live(now) else 0.0,
            arming_check=p["ARMING_CHECK"] != 0,
            fence_ok=ap.geofence.ok_to_arm(est, ap.fence_limits(), ap.home_ned,
                                           ap.fence_enabled))

    def refresh(self) -> None:
        """The pre-arm health SYS_STATUS reports (10 Hz)."""
        self.prearm_ok = not self.armed and arming.checks_failure(self.context()) is None

    def arm(self, now: float, force: bool) -> CommandOutcome:
        ap = self.ap
        if self.armed:
            return CommandOutcome.accepted()
        if ap.est is None:
            return CommandOutcome.temporarily_rejected("PreArm: Estimator not settled")
        if not force:
            why = arming.prearm_failure(self.context())
            if why is not None:
                if why == "PreArm: Estimator not settled":
                    return CommandOutcome.temporarily_rejected(why)
                return CommandOutcome(mavlink.MAV_RESULT_FAILED, reason=why)
        est = ap.est
        self.armed = True
        ap.on_armed(est)
        in_water = ap.medium in (Medium.SURFACE, Medium.SUBMERGED)
        ap.air.set_landed(on_water=in_water)
        self.landed_since = now
        ap.pilot.contact_since = None
        ap.emit(ArmedChanged(True))
        ap.modes.enter(ap.mode)
        return CommandOutcome.accepted()

    def disarm(self, now: float, force: bool) -> CommandOutcome:
        ap = self.ap
        if not self.armed:
            return CommandOutcome.accepted()
        if ap.flying and not force:
            return CommandOutcome.denied("Disarm refused: flying (force to override)")
        if ap.water_on and ap.holds_surface and not force:
            return CommandOutcome.denied("Disarm refused: it sinks here (force it)")
        self.disarm_now("gcs")
        return CommandOutcome.accepted()

    def disarm_now(self, reason: str) -> None:
        ap = self.ap
        self.armed = False
        ap.drive_off()
        if ap.mission.running:
            ap.mission.pause()
        in_water = bool(ap.est and ap.est.in_water)
        ap.air.set_landed(on_water=in_water)
        ap.water.float_()
        ap.emit(ArmedChanged(False))
        if reason != "gcs":
            ap.emit(StatusText(INFO, f"Disarmed: {reason}"))

    def auto_disarm(self, now: float) -> None:
        """DISARM_DELAY after landing on the ground (or arming there without taking off)."""
        ap = self.ap
        air = ap.air
        delay = ap.params_si["DISARM_DELAY"]
        if delay <= 0 or ap.family != AIR or not air.landed or air.landed_on_water or \
                ap.air_on or ap.medium != Medium.GROUND:
            self.landed_since = None if not air.landed else self.landed_since
            return
        if self.landed_since is None:
            self.landed_since = now
        elif now - self.landed_since >= delay:
            self.disarm_now("landed")
