"""The outer loop of each family at 50 Hz: which controller drives the vehicle (``Drive``),
the mode's navigation or the mission, landings and lift-offs, and the surface held by the
heave thruster where the vehicle does not float (docs/autopilot.md, "Liquids it does not float
in")."""

from __future__ import annotations

import enum
from typing import TYPE_CHECKING

from firmware_sim.autopilot import guidance
from firmware_sim.autopilot.control import Y_ANGLE
from firmware_sim.autopilot.events import INFO, WARNING, StatusText
from firmware_sim.autopilot.modes import AIR, Mode
from protocols.vocabulary import Medium

if TYPE_CHECKING:
    from firmware_sim.autopilot.autopilot import Autopilot
    from firmware_sim.estimation.estimator import Estimate

__all__ = ["Drive", "Flight"]

_PILOT_AIR = (Mode.STABILIZE, Mode.ALT_HOLD)
_PILOT_WATER = (Mode.AQUA_MANUAL, Mode.AQUA_DEPTH_HOLD)


class Drive(enum.Enum):
    """Which controller's output goes to the actuators (at most one)."""

    NONE = "motors off"
    AIR = "the aerial cascade drives the rotors"
    WATER = "the aquatic controller drives the thrusters"


class Flight:
    """The family's outer loop on one autopilot (module docstring)."""

    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap
        self.sinking_seen = False  # floating with every motor off, it went down
        self._sink_since: float | None = None

    # ------------------------------------------------------------------ air
    def outer_air(self, est: Estimate, now: float, dt: float) -> None:
        ap = self.ap
        mode = ap.mode
        air = ap.air
        if mode in _PILOT_AIR:
            on = ap.pilot.fly_air(est, now, dt)
        else:
            if mode == Mode.AUTO:
                ap.mission.update(ap)
            if ap.family != AIR or ap.mode != mode or not ap.armed:
                return  # the mission changed the mode (stopped) or disarmed
            air.update(est, dt, now, ap.air_ctrl.thrust_n)
            if air.just_landed:
                self.on_landed(air.landed_on_water)
            ap.failsafes.climbed()
            on = air.phase != guidance.A_IDLE
        if on and not ap.air_on:
            ap.air_ctrl.engage(est)
        elif not on and ap.air_on:
            ap.air_ctrl.disengage()
        ap.set_drive(Drive.AIR, on)
        if on:
            sp = air.sp
            if mode not in _PILOT_AIR:
                sp.y_mode = Y_ANGLE
            ap.air_ctrl.outer(sp, est, dt)

    def surface_hold_air(self, est: Estimate, now: float, dt: float) -> None:
        """Landed on a liquid in an aerial mode (after a splashdown, or switched back to
        fly): a floating vehicle rests on its buoyancy, motors off; one that sinks here is
        held at the surface by the aquatic controller until the rotors take over."""
        ap = self.ap
        water = ap.water
        landed_wet = (ap.armed and ap.family == AIR and not ap.air_on and
                      ap.air.landed and ap.air.landed_on_water and est.in_water)
        if landed_wet and not ap.holds_surface:
            self.watch_sinking(est, now)
        if not (landed_wet and ap.holds_surface):
            ap.set_drive(Drive.WATER, False)
            return
        if water.phase != guidance.W_FLOAT:
            water.float_()
        water.update(est, dt)
        if not ap.water_on:
            ap.water_ctrl.engage(est)
        ap.set_drive(Drive.WATER, True)

    def watch_sinking(self, est: Estimate, now: float) -> None:
        """Floating with every motor off, yet going down past SUBMERGED (the parameters or
        the fluid density are wrong): from now on hold the surface with the heave thruster."""
        ap = self.ap
        if est.depth_m > guidance.SINK_DETECT_DEPTH_M and \
                est.velocity_ned_m_s[2] > guidance.SINK_DETECT_SPEED_M_S:
            if self._sink_since is None:
                self._sink_since = now
            elif now - self._sink_since >= guidance.SINK_DETECT_S:
                self.sinking_seen = True
                ap.water.surface_depth_m = ap.surface_hold_m
                if ap.water_ctrl.neutral_n > 0.0:  # a wrong density: no feed-forward
                    ap.water_ctrl.neutral_n = 0.0  # (the integrator holds it)
                ap.water_ctrl.sinks = True
                ap.emit(StatusText(WARNING, "Sinking: holding the surface on the heave"))
        else:
            self._sink_since = None

    def lift_off(self) -> None:
        ap = self.ap
        ap.air.landed = False
        ap.air.landed_on_water = False
        ap.arm_disarm.landed_since = None
        ap.pilot.contact_since = None

    def on_landed(self, on_water: bool) -> None:
        ap = self.ap
        if on_water:  # the landing detector saw the water: floating now, not after the dwell
            ap.medium_est.reset(Medium.SURFACE)
        ap.arm_disarm.landed_since = ap.now
        ap.pilot.contact_since = None
        ap.set_drive(Drive.AIR, False)
        ap.air_ctrl.disengage()
        text = "Landed"
        if on_water:
            text = "Splashdown: holding the surface" if ap.holds_surface else \
                "Splashdown: floating"
        ap.emit(StatusText(INFO, text))

    # ------------------------------------------------------------------ water
    def outer_water(self, est: Estimate, now: float, dt: float) -> None:
        ap = self.ap
        mode = ap.mode
        water = ap.water
        if mode == Mode.AQUA_AUTO:
            ap.mission.update(ap)
            if ap.mode != mode or not ap.armed:
                return
        elif mode in _PILOT_WATER:
            ap.pilot.fly_water(est, now, dt)
        elif mode == Mode.AQUA_SURFACE and water.phase == guidance.W_SURFACE and \
                ap.medium == Medium.SURFACE and est.depth_m < guidance.SURFACE_HOLD_DEPTH_M:
            water.float_()
            ap.emit(StatusText(INFO, "Surfaced: holding the surface" if ap.holds_surface
                               else "Surfaced: floating"))
            if ap.failsafes.surfaced():
                return
        if water.phase == guidance.W_FLOAT and not ap.holds_surface:
            self.watch_sinking(est, now)
        water.update(est, dt)
        if not ap.water_on:
            ap.water_ctrl.engage(est)
        ap.set_drive(Drive.WATER, True)
