"""The autopilot: modes, arming, navigation, missions, failsafes and the controllers, sans-IO.

    table = ParamTable(autopilot_param_specs())
    ap = Autopilot(vehicle_params, design_gains(p, world), home, table, water_density)
    u = ap.update(estimate, (sim.aerial_reading, sim.aquatic_reading), now)   # at 400 Hz
    outcome = ap.arm(now); outcome = ap.set_mode(Mode.GUIDED, now); ap.takeoff(5.0, now)
    for event in ap.take_events(): ...

No clock, no I/O: time comes in as ``now`` (s). ``update`` runs the attitude, rate, climb and
mixer loops (air) or the depth, heading and surge loops (water) every call; every 20 ms of
``now`` (50 Hz) it also runs the outer layer: parameters (10 Hz), battery monitors (10 Hz), the
medium estimate, failsafes, the mode's navigation or the mission, and the position, velocity,
altitude and heading loops. See docs/autopilot.md.

``Autopilot`` is the facade: the state and the work are its parts', each in its module:

- ``modes`` (``mode_machine.ModeMachine``): the mode, and the one table of its transitions;
- ``arm_disarm`` (``arm_disarm.ArmDisarm``): armed or not, arming, disarming, DISARM_DELAY;
- ``failsafes`` (``failsafes.Failsafes``): the failsafes, their priority and their actions;
- ``flight`` (``flight.Flight``): each family's outer loop, landings, the held surface;
- ``pilot`` (``pilot.Pilot``): the sticks and the pilot's modes;
- ``guided`` (``guided.Guided``): GUIDED / AQUA_GUIDED targets;
- ``air`` / ``water`` (``guidance``): the navigation phases; ``air_ctrl`` / ``water_ctrl``
  (``control``): the controllers; ``mission`` (``mission.MissionExecutor``);
  ``geofence`` (``geofence.Geofence``): the fence and the rally points.

Commands return ``protocols.command.CommandOutcome`` (result MAV_RESULT, reason: at most 50
characters, the STATUSTEXT the MAVLink layer sends with the refusal).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.autopilot import arming, failsafe, fence, guidance
from firmware_sim.autopilot.arm_disarm import ArmDisarm
from firmware_sim.autopilot.control import AerialController, AquaticController
from firmware_sim.autopilot.events import (
    INFO,
    WARNING,
    ArmedChanged,
    CurrentChanged,
    Event,
    FailsafeCleared,
    FailsafeTriggered,
    ItemReached,
    MissionFinished,
    ModeChanged,
    StatusText,
)
from firmware_sim.autopilot.failsafe import BatteryMonitor, BatterySettings, GcsMonitor
from firmware_sim.autopilot.failsafes import Failsafes
from firmware_sim.autopilot.flight import Drive, Flight
from firmware_sim.autopilot.geofence import Geofence
from firmware_sim.autopilot.guided import GUIDED_TIMEOUT_S, Guided
from firmware_sim.autopilot.medium import MediumEstimator, landed_state
from firmware_sim.autopilot.mission import NAV_TAKEOFF, MissionExecutor
from firmware_sim.autopilot.mode_machine import ModeMachine, Trigger
from firmware_sim.autopilot.modes import AIR, MODES, WATER, Mode
from firmware_sim.autopilot.param_store import ParamTable
from firmware_sim.autopilot.pilot import Pilot, Sticks
from firmware_sim.autopilot.speeds import SpeedChange, SpeedRefusedError, check_speed_change
from firmware_sim.autopilot.targets import GuidedTarget
from firmware_sim.control.design import AutopilotGains
from firmware_sim.control.mixer import max_thrust, rear_arm
from firmware_sim.vehicle.hydrostatics import neutral_heave_thrust_n
from firmware_sim.vehicle.params import VehicleParams
from protocols.base import mavlink
from protocols.command import CommandOutcome
from protocols.mission import MissionItem
from protocols.vocabulary import Medium, is_nav
from world.geo import Home

if TYPE_CHECKING:
    from firmware_sim.estimation.estimator import Estimate
    from firmware_sim.vehicle.battery import BatteryReading

__all__ = [
    "GUIDED_TIMEOUT_S",
    "ArmedChanged",
    "Autopilot",
    "CurrentChanged",
    "Event",
    "FailsafeCleared",
    "FailsafeTriggered",
    "ItemReached",
    "MissionFinished",
    "Mode",
    "ModeChanged",
    "StatusText",
]

M = mavlink
OUTER_RATE_HZ = 50.0
OUTER_DT_S = 1.0 / OUTER_RATE_HZ
PARAM_EVERY = 5  # outer ticks between parameter / battery refreshes (10 Hz)
INNER_DT_S = 1.0 / 400.0
_ZEROS = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def inner_dt(last_now: float | None, now: float) -> float:
    """The inner loops' time step from the last step's time: the difference (the steps'
    times carry their rounding), or INNER_DT_S at the first step or after a jump."""
    dt = INNER_DT_S if last_now is None else now - last_now
    if not 1e-5 < dt < 0.1:
        dt = INNER_DT_S
    return dt


# At 400 Hz: globals, not Enum class attributes (about 0.6 us a lookup on Python 3.11)
_AIR, _WATER = Drive.AIR, Drive.WATER


class Autopilot:
    """One vehicle's autopilot (module docstring)."""

    def __init__(self, vehicle_params: VehicleParams, gains: AutopilotGains, home: Home,
                 params_table: ParamTable, water_density_kg_m3: float) -> None:
        self.p = vehicle_params
        self.gains = gains
        self.home = home
        self.params = params_table
        self.neutral_heave_n = neutral_heave_thrust_n(vehicle_params, water_density_kg_m3)
        self.settings = guidance.NavSettings()
        self.air_ctrl = AerialController(gains, vehicle_params)
        self.water_ctrl = AquaticController(gains, vehicle_params, self.neutral_heave_n,
                                            water_density_kg_m3)
        self.air = guidance.AirNav(self.settings, gains.hover_thrust_n)
        self.water = guidance.WaterNav(self.settings)
        # A vehicle heavier than its liquid (the oil pipe) sinks with its thrusters off: it is
        # held at the surface by the heave thruster instead (docs/autopilot.md, "Liquids it
        # does not float in"). Known from the parameters and the fluid, or seen: sinking while
        # floating with every motor off (``flight.Flight.watch_sinking``).
        self.surface_hold_m = guidance.surface_hold_depth_m(vehicle_params.hull_semi_z_m,
                                                            vehicle_params.buoyancy_centre_height_m)
        self.sinks_by_design = self.neutral_heave_n < 0.0
        if self.sinks_by_design:
            self.water.surface_depth_m = self.surface_hold_m
        self.mission = MissionExecutor()
        self.medium_est = MediumEstimator(Medium.GROUND)
        self.gcs = GcsMonitor()
        self.batteries = (BatteryMonitor(1), BatteryMonitor(2))
        self._batt_settings: tuple[BatterySettings, BatterySettings] | None = None
        self.modes = ModeMachine(self)
        self.failsafes = Failsafes(self)
        self.flight = Flight(self)
        self.pilot = Pilot(self)
        self.guided = Guided(self)
        self.geofence = Geofence()
        self.arm_disarm = ArmDisarm(self)
        self.drive = Drive.NONE
        self._events: list[Event] = []
        self._home_ne = (0.0, 0.0)
        self._home_set = False
        self.est: Estimate | None = None
        self.now = 0.0
        self._first_est_s: float | None = None
        self._last_now: float | None = None
        self._next_outer = -math.inf
        self._last_outer: float | None = None
        self._outer_count = 0
        self._readings: Sequence[BatteryReading] | None = None
        self.finite_jumps_only = False
        self._speed_override: dict[str, float] = {}
        self._p: dict[str, float] = {}
        self.thrust_max = max_thrust(vehicle_params)
        self.surge_max = 2.0 * vehicle_params.rear_thrust_max_n
        self.yaw_moment_max = 2.0 * rear_arm(vehicle_params) * vehicle_params.rear_thrust_max_n
        self._u = _ZEROS
        self._refresh_params()

    # ================================================================== read-only state
    @property
    def mode(self) -> Mode:
        return self.modes.mode

    @property
    def armed(self) -> bool:
        return self.arm_disarm.armed

    @property
    def battery_settings(self) -> tuple[BatterySettings, BatterySettings]:
        s = self._batt_settings
        if s is None:
            raise RuntimeError("battery settings read before the parameters were loaded")
        return s

    def require_est(self) -> Estimate:
        """The latest estimate, for what runs only once there is one (armed, flying, a
        command that checked ``est``)."""
        est = self.est
        if est is None:
            raise RuntimeError("no estimate yet: the autopilot has not been updated")
        return est

    @property
    def first_estimate_s(self) -> float | None:
        return self._first_est_s

    @property
    def medium(self) -> Medium:
        return self.medium_est.medium

    @property
    def params_si(self) -> dict[str, float]:
        """The parameters as floats, refreshed at 10 Hz (PILOT_SPEED_* in m/s)."""
        return self._p

    def param(self, name: str) -> float:
        return self._p[name]

    @property
    def holds_surface(self) -> bool:
        """It does not float in this liquid (by design or seen sinking): "the surface" is
        held by the heave thruster."""
        return self.water.surface_depth_m is not None

    @property
    def sinking_seen(self) -> bool:
        return self.flight.sinking_seen

    @property
    def family(self) -> str:
        return MODES[self.mode].family

    @property
    def flying(self) -> bool:
        """Armed in an aerial mode and not landed (taking off and landing count)."""
        return self.armed and self.family == AIR and not self.air.landed

    @property
    def air_on(self) -> bool:
        """The aerial cascade drives the rotors."""
        return self.drive is _AIR

    @property
    def water_on(self) -> bool:
        """The aquatic controller drives the thrusters."""
        return self.drive is _WATER

    _air_on = air_on  # the names tests and scripts read
    _water_on = water_on

    def set_drive(self, drive: Drive, on: bool) -> None:
        """``drive`` on, or (``on`` False) off if it is the one driving."""
        if on:
            self.drive = drive
        elif self.drive == drive:
            self.drive = Drive.NONE

    def drive_off(self) -> None:
        """Both systems off and the aerial cascade disengaged (a hand-over, a disarm)."""
        self.drive = Drive.NONE
        self.air_ctrl.disengage()

    @property
    def _sticks(self) -> Sticks:
        return self.pilot.sticks

    def _stick_values(self, now: float) -> tuple[float, float, float, float]:
        return self.pilot.values(now)

    @property
    def landed_state(self) -> int:
        """MAV_LANDED_STATE (docs/design.md, Medium)."""
        air = self.family == AIR and self.armed
        return landed_state(self.medium, air and self.air.taking_off,
                            air and self.air.landing)

    @property
    def system_status(self) -> int:
        """MAV_STATE."""
        if self.est is None:
            return int(M.MAV_STATE_BOOT)
        if not self._settled():
            return int(M.MAV_STATE_CALIBRATING)
        if not self.armed:
            return int(M.MAV_STATE_STANDBY)
        if self.failsafes.critical:
            return int(M.MAV_STATE_CRITICAL)
        return int(M.MAV_STATE_ACTIVE)

    @property
    def prearm_checks_enabled(self) -> bool:
        """ARMING_CHECK is not 0 (SYS_STATUS's PREARM_CHECK "enabled" bit)."""
        return self._p["ARMING_CHECK"] != 0

    @property
    def prearm_healthy(self) -> bool:
        """Armed, or every pre-arm check but the mode's passes now (SYS_STATUS's PREARM_CHECK
        health bit, MAVSDK's ``is_armable``, QGroundControl's "Ready"). The mode is left out
        as ArduPilot leaves it out: a client switches to an armable mode as it arms."""
        return self.armed or self.arm_disarm.prearm_ok

    @property
    def mission_progress(self) -> tuple[int, int, int]:
        """(current seq, total items, MISSION_STATE)."""
        m = self.mission
        return m.current, m.total, m.state

    @property
    def mission_seq(self) -> int:
        return self.mission.current

    @property
    def mission_total(self) -> int:
        return self.mission.total

    @property
    def mission_state(self) -> int:
        return self.mission.state

    @property
    def throttle_pct(self) -> float:
        """Air: collective / maximum thrust; water: the largest thruster command (%)."""
        if self.air_on:
            return 100.0 * self.air_ctrl.thrust_n / self.thrust_max
        if self.water_on:
            return 100.0 * max(abs(v) for v in self.water_ctrl.output)
        return 0.0

    @property
    def active_battery(self) -> int:
        """BATTERY_STATUS id of the battery SYS_STATUS reports: 0 LiPo in air and on the
        ground, 1 NiMH in the water."""
        return 1 if self.medium in (Medium.SURFACE, Medium.SUBMERGED) else 0

    @property
    def home_position(self) -> tuple[float, float, float]:
        """RTL home (lat, lon deg, alt AMSL m): where the vehicle was armed (ArduPilot sets
        home at arming); before the first arming, the configured home. Its altitude stays
        the water-surface datum, so relative altitudes keep their meaning (docs/design.md)."""
        lat, lon, _ = self.home.ned_to_geodetic(self._home_ne[0], self._home_ne[1], 0.0)
        return lat, lon, self.home.alt_m

    @property
    def home_ned(self) -> tuple[float, float]:
        return self._home_ne

    def take_events(self) -> list[Event]:
        out, self._events = self._events, []
        return out

    # ================================================================== the loop
    def update(self, est: Estimate, batteries: Sequence[BatteryReading], now: float
               ) -> np.ndarray:
        """One 400 Hz step: the seven inputs for ``VehicleSim.step`` (see vehicle.state)."""
        dt = self.tick(est, batteries, now)
        drive = self.drive
        if drive is _AIR:
            u1, u2, u3, u4 = self.air_ctrl.inner(est, dt)
            u = (u1, u2, u3, u4, 0.0, 0.0, 0.0)
        elif drive is _WATER:
            h, left, right = self.water_ctrl.step(self.water.sp, est, dt)
            u = (0.0, 0.0, 0.0, 0.0, h, left, right)
        else:
            u = _ZEROS
        self._u = u
        return np.array(u)

    def tick(self, est: Estimate, batteries: Sequence[BatteryReading], now: float) -> float:
        """A step's bookkeeping and, every 20 ms of ``now``, the outer layer; the inner
        loops' time step (s). The fused fast loop (``fastloop.loop``) calls this at its ticks
        and runs the inner loops compiled, with the same time step (``inner_dt``)."""
        dt = inner_dt(self._last_now, now)
        self._last_now = now
        self.observe(est, batteries, now)
        if self.outer_due(now):
            odt = OUTER_DT_S if self._last_outer is None else now - self._last_outer
            if not 1e-5 < odt < 0.5:
                odt = OUTER_DT_S
            self._last_outer = now
            self._next_outer = self._next_outer + OUTER_DT_S
            if self._next_outer <= now:
                self._next_outer = now + OUTER_DT_S
            self._outer(est, now, odt)
        return dt

    def observe(self, est: Estimate, batteries: Sequence[BatteryReading], now: float) -> None:
        """What a step tells the autopilot: the time, the estimate, the batteries' readings
        (``tick`` at every step; the fused loop after a run, for its last step)."""
        self.now = now
        self.est = est
        self._readings = batteries
        if self._first_est_s is None:
            self._first_est_s = now

    def outer_due(self, now: float) -> bool:
        """Whether a step at ``now`` runs the outer layer."""
        return now >= self._next_outer - 1e-9

    @property
    def next_outer_s(self) -> float:
        """When the outer layer runs next (its step is the first at or after this, to 1 ns)."""
        return self._next_outer

    @property
    def last_step_s(self) -> float | None:
        """The time of the last step (``update`` or ``tick``), None before the first."""
        return self._last_now

    @last_step_s.setter
    def last_step_s(self, now: float) -> None:
        self._last_now = now

    def _outer(self, est: Estimate, now: float, dt: float) -> None:
        self._outer_count += 1
        if self._outer_count % PARAM_EVERY == 1:
            self._refresh_params()
            self._update_batteries(now)
            self.arm_disarm.refresh()
        on_ground = self.air.landed and not self.air.landed_on_water
        self.medium_est.update(est.in_water, est.depth_m, est.velocity_ned_m_s[2], on_ground,
                               now)
        self.failsafes.check(est, now)
        if not self.armed:
            self.drive = Drive.NONE
            return
        if self.family == AIR:
            self.flight.outer_air(est, now, dt)
            self.flight.surface_hold_air(est, now, dt)
        else:
            self.set_drive(Drive.AIR, False)
            self.flight.outer_water(est, now, dt)
        self.arm_disarm.auto_disarm(now)

    def lift_off(self) -> None:
        self.flight.lift_off()

    def on_landed(self, on_water: bool) -> None:
        self.flight.on_landed(on_water)

    # ================================================================== parameters
    def _refresh_params(self) -> None:
        t = self.params
        p = {name: float(value) for name, value in t.items()}
        self._p = p
        s = self.settings
        o = self._speed_override
        s.speed = o.get("speed", p["WPNAV_SPEED"] / 100.0)
        s.speed_up = o.get("speed_up", p["WPNAV_SPEED_UP"] / 100.0)
        s.speed_dn = o.get("speed_dn", p["WPNAV_SPEED_DN"] / 100.0)
        s.accel = p["WPNAV_ACCEL"] / 100.0
        s.land_speed = p["LAND_SPEED"] / 100.0
        s.land_alt_low = p["LAND_ALT_LOW"] / 100.0
        s.tilt_max = math.radians(p["ANGLE_MAX"] / 100.0)
        s.aqua_speed = o.get("aqua_speed", p["AQUA_SPEED"])
        s.aqua_up = o.get("aqua_up", p["AQUA_SPEED_UP"])
        s.aqua_dn = o.get("aqua_dn", p["AQUA_SPEED_DN"])
        p["PILOT_SPEED_UP"] /= 100.0
        p["PILOT_SPEED_DN"] /= 100.0
        timer = p["BATT_LOW_TIMER"]

        def battery(k: str) -> BatterySettings:
            return BatterySettings(p[f"{k}_LOW_VOLT"], p[f"{k}_CRT_VOLT"], p[f"{k}_LOW_MAH"],
                                   p[f"{k}_CRT_MAH"], p[f"{k}_CAPACITY"],
                                   int(p[f"{k}_FS_VOLTSRC"]), timer, int(p[f"{k}_FS_LOW_ACT"]),
                                   int(p[f"{k}_FS_CRT_ACT"]))

        self._batt_settings = (battery("BATT"), battery("BATT2"))

    def setting(self, name: str) -> float:
        """Mission-executor settings in SI."""
        p = self._p
        if name == "wp_radius":
            return p["WPNAV_RADIUS"] / 100.0
        if name == "aqua_radius":
            return p["AQUA_WP_RADIUS"]
        if name == "aqua_depth_tol":
            return p["AQUA_DEPTH_TOL"]
        if name == "depth_max":
            return p["AQUA_DEPTH_MAX"]
        if name == "rtl_alt":
            return p["RTL_ALT"] / 100.0
        raise KeyError(name)

    # ================================================================== helpers
    def emit(self, event: Event) -> None:
        self._events.append(event)

    def _settled(self) -> bool:
        est = self.est
        return (est is not None and self._first_est_s is not None and
                self.now - self._first_est_s >= arming.SETTLE_S and
                est.epv_m < arming.EPV_MAX_M)

    def position_ok(self) -> bool:
        """A horizontal position estimate: GPS, or dead reckoning under water."""
        est = self.est
        if est is None:
            return False
        if est.gps_ok:
            return True
        return est.dead_reckoning and est.in_water and math.isfinite(est.eph_m)

    def item_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        n, e, _ = self.home.geodetic_to_ned(lat_deg, lon_deg, self.home.alt_m)
        return n, e

    def home_alt_amsl(self) -> float:
        return self.home.alt_m

    def _update_batteries(self, now: float) -> None:
        if self._readings is None or self._batt_settings is None:
            return
        for mon, reading, s in zip(self.batteries, self._readings, self._batt_settings,
                                   strict=True):
            change = mon.update(reading, s, now)
            if change is not None:
                self.failsafes.battery_changed(mon, s, change)
        # The aquatic thrusters' power limit, from what the NiMH can give now (failsafe.py).
        pct = self._p["AQUA_BAT_PWR_PCT"]
        self.water_ctrl.power_limit_w = math.inf if pct <= 0.0 else \
            pct / 100.0 * self.batteries[1].max_power_w(self.p.aquatic_avionics_current_a)

    def restart_seq(self) -> int:
        """Where AUTO resumes: item 1 after a completed mission, a never-started one, or with
        MIS_RESTART 1; else the current item."""
        m = self.mission
        if m.complete or not m.started or self._p["MIS_RESTART"] == 1:
            return 1
        return m.current

    def next_nav(self, seq: int) -> MissionItem | None:
        """The first navigation item from ``seq`` on."""
        for item in self.mission.items[seq:]:
            if is_nav(item.command):
                return item
        return None

    # ================================================================== mission host
    def mission_takeoff(self, alt_m: float) -> str | None:
        if not self.armed:
            return "not armed"
        if self.medium == Medium.SUBMERGED:
            return "under water"
        if self.batteries[0].level >= failsafe.LOW:
            return "battery 1 low"
        self.start_takeoff(alt_m)
        return None

    def change_speed_kind(self, kind: float, speed_m_s: float) -> str | None:
        """A mission's DO_CHANGE_SPEED (param1 ``kind``, param2 m/s), checked as the command
        is (``speeds``): the text to report (a refusal or a cap), or None. A speed that is
        not a positive number is the spec's "no change" (-1) and is skipped quietly."""
        if not (math.isfinite(speed_m_s) and speed_m_s > 0.0):
            return None
        try:
            change = check_speed_change(kind, speed_m_s, self.family == WATER)
        except SpeedRefusedError as exc:
            return str(exc)
        self._apply_speed(change)
        return change.note

    def set_home_ne(self, north_m: float, east_m: float) -> None:
        """DO_SET_HOME: RTL now returns here (NED from the datum; the altitude datum stays)."""
        self._home_ne = (float(north_m), float(east_m))
        self._home_set = True

    def fence_enable(self, setting: int) -> None:
        """DO_FENCE_ENABLE: 0 off, 1 on, 2 the floor off (there is no floor: stays on)."""
        self.emit(StatusText(INFO, self.geofence.enable(setting)))

    @property
    def fence_enabled(self) -> bool:
        return self.geofence.enabled(self._p["FENCE_ENABLE"])

    @property
    def fence_status(self) -> tuple[bool, bool, bool]:
        """(present, enabled, breached) for SYS_STATUS's geofence bits."""
        return self.geofence.status(self._p["FENCE_ENABLE"])

    def set_fence(self, items: list[MissionItem]) -> None:
        """A fence list (uploaded and checked whole) replaces the fence's zones."""
        self.geofence.set_fence(items, self.item_ned)

    def set_rally(self, items: list[MissionItem]) -> None:
        """A rally list replaces the rally points RTL may go to."""
        self.geofence.set_rally(items, self.item_ned)

    @property
    def rtl_point(self) -> tuple[float, float]:
        """Where RTL goes (NED): the nearest rally point, or home when it is nearer
        (RALLY_INCL_HOME 1) or there is none."""
        return self.geofence.rtl_point(self.est, self._home_ne,
                                       self._p["RALLY_INCL_HOME"] != 0)

    def fence_limits(self) -> fence.Limits:
        p = self._p
        return fence.Limits(int(p["FENCE_TYPE"]), p["FENCE_ALT_MAX"], p["FENCE_RADIUS"],
                            p["FENCE_DEPTH_MAX"])

    def mission_stopped(self, text: str) -> None:
        est = self.est
        aerial = self.family != WATER
        self.modes.fire(Trigger.MISSION_STOPPED)
        if aerial and not self.air.landed and est is not None:
            self.air.hold(est)

    def mission_finished(self) -> None:
        est = self.est
        if self.family == WATER:
            if self.medium == Medium.SUBMERGED or (est is not None and
                                                   est.depth_m > guidance.SURFACE_HOLD_DEPTH_M):
                self.modes.fire(Trigger.MISSION_END)
            else:
                self.water.float_()
        elif not self.air.landed and est is not None:
            self.air.hold(est)

    # ================================================================== commands
    def set_mode(self, custom_mode: int, now: float) -> CommandOutcome:
        try:
            mode = Mode(custom_mode)
        except ValueError:
            return CommandOutcome.denied(f"Mode {custom_mode} refused: no such mode")
        return self._outcome(self.modes.fire(Trigger.SET_MODE, mode))

    @staticmethod
    def _outcome(why: str | None) -> CommandOutcome:
        return CommandOutcome.accepted() if why is None else CommandOutcome.denied(why)

    def arm(self, now: float, force: bool = False) -> CommandOutcome:
        """COMPONENT_ARM_DISARM 1 (``arm_disarm.ArmDisarm.arm``)."""
        return self.arm_disarm.arm(now, force)

    def on_armed(self, est: Estimate) -> None:
        """Arming: speeds back to their parameters, home where the vehicle is (with a fix)."""
        self._speed_override.clear()
        self._refresh_params()
        if est.gps_ok:
            n, e, _ = est.position_ned_m
            self._home_ne = (n, e)
            self._home_set = True

    def disarm(self, now: float, force: bool = False) -> CommandOutcome:
        """COMPONENT_ARM_DISARM 0: refused while flying or holding a surface it sinks at."""
        return self.arm_disarm.disarm(now, force)

    def disarm_now(self, reason: str) -> None:
        self.arm_disarm.disarm_now(reason)

    def start_takeoff(self, alt_m: float) -> None:
        est = self.require_est()
        self.lift_off()
        self.air.takeoff(est, alt_m)
        self.emit(StatusText(INFO, f"Takeoff to {alt_m:.1f} m"))

    def takeoff(self, alt_m: float, now: float) -> CommandOutcome:
        if self.mode != Mode.GUIDED:
            return CommandOutcome.denied(f"Takeoff needs GUIDED (mode {self.mode.name})")
        if not self.armed:
            return CommandOutcome.denied("Takeoff refused: not armed")
        if self.medium == Medium.SUBMERGED:
            return CommandOutcome.denied("Takeoff refused: under water")
        if not self.air.landed:
            return CommandOutcome.denied("Takeoff refused: already flying")
        if self.batteries[0].level >= failsafe.LOW:
            return CommandOutcome.denied("Takeoff refused: battery 1 low")
        if not math.isfinite(alt_m) or alt_m <= 0.0:
            alt_m = self._p["PILOT_TKOFF_ALT"] / 100.0
        if alt_m <= 0.0:
            return CommandOutcome.denied("Takeoff refused: no altitude given")
        self.start_takeoff(alt_m)
        return CommandOutcome.accepted()

    def land(self, now: float) -> CommandOutcome:
        return self._outcome(self.modes.fire(Trigger.LAND))

    def rtl(self, now: float) -> CommandOutcome:
        return self._outcome(self.modes.fire(Trigger.RTL))

    def start_mission(self, now: float, first: int | None = None, last: int | None = None
                      ) -> CommandOutcome:
        """MAV_CMD_MISSION_START: AUTO (aerial family) or AQUA_AUTO (aquatic) from ``first``
        (default 1) to ``last`` (default the end). Disarmed, it selects the mode; the mission
        runs once armed."""
        if not self.mission.has_items:
            return CommandOutcome.denied("Mission start refused: no mission")
        n = self.mission.total
        if first is not None and not 1 <= first < n:
            return CommandOutcome.denied(f"Mission start refused: no item {first}")
        if last is not None and not (first or 1) <= last < n:
            return CommandOutcome.denied(f"Mission start refused: no item {last}")
        target = self.modes.target(Trigger.MISSION_START)
        if target == Mode.AUTO and self.armed and self.air.landed:
            item = self.next_nav(first or 1)
            if item is not None and item.command != NAV_TAKEOFF:
                return CommandOutcome.denied("Mission start refused: needs NAV_TAKEOFF")
        if self.mode != target:
            why = self.modes.fire(Trigger.MISSION_START)
            if why is not None:
                return CommandOutcome.denied(why)
        if self.armed:
            self.mission.start(first, last)
        else:  # runs from ``first`` once armed
            self.mission.set_current(first or 1)
            self.mission.last_seq = last
            self.mission.started = False
        return CommandOutcome.accepted()

    def reposition(self, lat_deg: float, lon_deg: float, alt_m: float, now: float,
                   change_mode: bool = False) -> CommandOutcome:
        """MAV_CMD_DO_REPOSITION (``guided.Guided.reposition``)."""
        return self.guided.reposition(lat_deg, lon_deg, alt_m, change_mode)

    def set_position_target_global(self, lat_deg: float, lon_deg: float, alt_m: float,
                                   now: float) -> CommandOutcome:
        """A position target (lat, lon, NaN: here; alt above home, NaN: keep), as
        ``set_guided_target``."""
        n, e = self.guided.target_ne(lat_deg, lon_deg) if self.est is not None else (0.0, 0.0)
        return self.set_guided_target(GuidedTarget(position=(n, e, alt_m)), now,
                                      "Target refused")

    def set_guided_target(self, target: GuidedTarget, now: float, what: str = "Target",
                          timeout_s: float = GUIDED_TIMEOUT_S) -> CommandOutcome:
        """SET_POSITION_TARGET_GLOBAL_INT / _LOCAL_NED (``targets`` reads the messages).

        GUIDED: a position (goto), a velocity (flown), both (a moving position), and a yaw,
        a turn rate or both, each within the vehicle's limits; velocities and turn rates
        last ``timeout_s`` (s) unless renewed. AQUA_GUIDED: a position only (altitude
        negative = depth). The whole target is checked before anything changes: refused,
        the previous target stays. ``what`` begins a refusal's text (the message's name)."""
        return self.guided.set_target(target, now, what, timeout_s)

    def change_speed(self, speed_m_s: float, now: float, speed_type: float = 1.0
                     ) -> CommandOutcome:
        """MAV_CMD_DO_CHANGE_SPEED (param1 ``speed_type``: 0/1 ground speed, 2 climb, 3
        descent; in water surge, rise, dive) until disarmed: refused below the minimum,
        flown at the maximum above it, with a STATUSTEXT saying so (``speeds``)."""
        try:
            change = check_speed_change(speed_type, speed_m_s, self.family == WATER)
        except SpeedRefusedError as exc:
            return CommandOutcome.denied(str(exc))
        self._apply_speed(change)
        return CommandOutcome.accepted(change.note)

    def _apply_speed(self, change: SpeedChange) -> None:
        self._speed_override[change.key] = change.speed_m_s
        self._refresh_params()

    def manual_control(self, x: float, y: float, z: float, r: float, now: float
                       ) -> CommandOutcome:
        """MANUAL_CONTROL (``pilot.Pilot.manual_control``)."""
        return self.pilot.manual_control(x, y, z, r, now)

    def rc_override(self, channels: Sequence[int], now: float) -> CommandOutcome:
        """RC_CHANNELS_OVERRIDE (``pilot.Pilot.rc_override``)."""
        return self.pilot.rc_override(channels, now)

    def set_mission(self, items: list[MissionItem]) -> CommandOutcome:
        """Replace the mission. While AUTO / AQUA_AUTO is running, the new mission restarts
        cleanly from item 1 (a replan is flown, not the plan the GCS no longer holds)."""
        running = self.mission.running
        try:
            self.mission.load(list(items))
        except ValueError as exc:
            return CommandOutcome.denied(str(exc)[:50])
        if running and self.armed and self.mode in (Mode.AUTO, Mode.AQUA_AUTO):
            if self.mode == Mode.AUTO and self.air.landed:
                item = self.next_nav(1)
                if item is None or item.command != NAV_TAKEOFF:
                    return CommandOutcome.accepted()
            if self.mission.has_items:
                self.mission.start()
                self.emit(StatusText(WARNING, "Mission replaced: restarting at item 1"))
            else:
                self.mission_stopped("Mission cleared")
        return CommandOutcome.accepted()

    def set_current(self, seq: int) -> CommandOutcome:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: the item to fly next (0 means 1);
        while running, it is flown at once."""
        if not self.mission.set_current(int(seq)):
            return CommandOutcome.denied(f"Set current refused: no item {seq}")
        self.emit(CurrentChanged(self.mission.current))
        return CommandOutcome.accepted()

    def gcs_heartbeat(self, link: str, now: float, system: int = 255, component: int = 190
                      ) -> None:
        """A GCS HEARTBEAT from ``system``/``component`` arrived on ``link`` ("2g4", "40m",
        "wired", ...)."""
        self.gcs.heartbeat(link, now, system, component)
