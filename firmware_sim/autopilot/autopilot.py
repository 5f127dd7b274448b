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

Commands return ``protocols.command.CommandOutcome`` (result MAV_RESULT, reason: at most 50
characters, the STATUSTEXT the MAVLink layer sends with the refusal).
"""

from __future__ import annotations

import math

import numpy as np

from firmware_sim.autopilot import arming, failsafe, fence, guidance
from firmware_sim.autopilot.control import (
    D_DEPTH,
    D_FORCE,
    H_ANGLE,
    HD_HEADING,
    S_FORCE,
    V_ALT,
    V_THRUST,
    Y_ANGLE,
    AerialController,
    AquaticController,
    wrap_pi,
)
from firmware_sim.autopilot.events import (
    CRITICAL,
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
from firmware_sim.autopilot.failsafe import (
    LEVEL_NAMES,
    BatteryMonitor,
    BatterySettings,
    Decision,
    GcsMonitor,
)
from firmware_sim.autopilot.medium import MediumEstimator, landed_state
from firmware_sim.autopilot.mission import NAV_TAKEOFF, MissionExecutor
from firmware_sim.autopilot.modes import AIR, MODES, WATER, Mode, check_mode_change, resolve
from firmware_sim.autopilot.param_store import ParamTable
from firmware_sim.autopilot.speeds import (
    SpeedChange,
    SpeedRefusedError,
    above,
    check_speed_change,
    speed_limits,
)
from firmware_sim.autopilot.targets import ALT_MAX_M, DEPTH_MAX_M, GuidedTarget
from firmware_sim.control.design import AutopilotGains
from firmware_sim.control.mixer import max_thrust, rear_arm
from firmware_sim.vehicle.hydrostatics import neutral_heave_thrust_n
from firmware_sim.vehicle.params import VehicleParams
from protocols.base import mavlink
from protocols.command import CommandOutcome
from protocols.mission import MissionItem
from protocols.vocabulary import Medium, is_nav
from world.geo import Home

__all__ = [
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
MAX_YAW_STICK_RAD_S = 1.5
AQUA_YAW_STICK_RAD_S = 0.5
STICK_IDLE = 0.05  # STABILIZE: motors stay off on the ground below this throttle
_ZEROS = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


GOTO_CLEARANCE_M = 1.0  # height above the takeoff point before a takeoff takes a new target
# A GUIDED velocity or turn rate not renewed within this (s) stops (ArduCopter's GUID_TIMEOUT)
GUIDED_TIMEOUT_S = 3.0


class _Sticks:
    """The latest pilot input, MANUAL_CONTROL axes: x pitch (+ forward), y roll (+ right),
    z throttle 0..1000 (500 centre), r yaw (+ clockwise); each -1000..1000."""

    __slots__ = ("r", "t", "x", "y", "z")

    def __init__(self) -> None:
        self.x = self.y = self.r = 0.0
        self.z = 500.0
        self.t: float | None = None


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
        # floating with every motor off.
        self.surface_hold_m = guidance.surface_hold_depth_m(vehicle_params.hull_semi_z_m,
                                                            vehicle_params.buoyancy_centre_height_m)
        self.sinks_by_design = self.neutral_heave_n < 0.0
        self.sinking_seen = False
        self._sink_since: float | None = None
        self._fs_takeoff = ""  # "" | "surface" (surfacing first) | "climb" (then RTL)
        if self.sinks_by_design:
            self.water.surface_depth_m = self.surface_hold_m
        self.mission = MissionExecutor()
        self.medium_est = MediumEstimator(Medium.GROUND)
        self.gcs = GcsMonitor()
        self.batteries = (BatteryMonitor(1), BatteryMonitor(2))
        self._batt_settings: tuple[BatterySettings, BatterySettings] | None = None
        self._mode = Mode.STABILIZE
        self._armed = False
        self._events: list[Event] = []
        self._sticks = _Sticks()
        self._home_ne = (0.0, 0.0)
        self._home_set = False
        self._fence_override: int | None = None  # DO_FENCE_ENABLE's, over FENCE_ENABLE
        self._fence_zones = fence.Zones()
        self._fence_breach: frozenset[str] = frozenset()
        self._rally: tuple[tuple[float, float], ...] = ()
        self.est = None
        self.now = 0.0
        self._first_est_s: float | None = None
        self._last_now: float | None = None
        self._next_outer = -math.inf
        self._last_outer: float | None = None
        self._outer_count = 0
        self._readings = None
        self._fs: dict[str, bool] = {}
        self._fs_gcs = False
        self._fs_depth = False
        self.finite_jumps_only = False
        self._landed_since: float | None = None
        self._air_on = False  # the aerial cascade drives the rotors
        self._water_on = False
        self._speed_override: dict[str, float] = {}
        self._pilot_yaw = 0.0
        self._pilot_alt = 0.0
        self._pilot_depth = 0.0
        self._pilot_heading = 0.0
        self._contact_since: float | None = None
        self._p: dict[str, float] = {}
        self._thrust_max = max_thrust(vehicle_params)
        self._surge_max = 2.0 * vehicle_params.rear_thrust_max_n
        self._yaw_moment_max = 2.0 * rear_arm(vehicle_params) * vehicle_params.rear_thrust_max_n
        self._u = _ZEROS
        self._prearm_ok = False  # the pre-arm checks, the mode aside, passed (10 Hz)
        self._refresh_params()

    # ================================================================== read-only state
    @property
    def mode(self) -> Mode:
        return self._mode

    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def medium(self) -> Medium:
        return self.medium_est.medium

    @property
    def holds_surface(self) -> bool:
        """It does not float in this liquid (by design or seen sinking): "the surface" is
        held by the heave thruster."""
        return self.water.surface_depth_m is not None

    @property
    def family(self) -> str:
        return MODES[self._mode].family

    @property
    def flying(self) -> bool:
        """Armed in an aerial mode and not landed (taking off and landing count)."""
        return self._armed and self.family == AIR and not self.air.landed

    @property
    def landed_state(self) -> int:
        """MAV_LANDED_STATE (docs/design.md, Medium)."""
        air = self.family == AIR and self._armed
        return landed_state(self.medium, air and self.air.taking_off,
                            air and self.air.landing)

    @property
    def system_status(self) -> int:
        """MAV_STATE."""
        if self.est is None:
            return M.MAV_STATE_BOOT
        if not self._settled():
            return M.MAV_STATE_CALIBRATING
        if not self._armed:
            return M.MAV_STATE_STANDBY
        if self._fs_gcs or self._fs_depth or any(self._fs.values()):
            return M.MAV_STATE_CRITICAL
        return M.MAV_STATE_ACTIVE

    @property
    def prearm_checks_enabled(self) -> bool:
        """ARMING_CHECK is not 0 (SYS_STATUS's PREARM_CHECK "enabled" bit)."""
        return self._p["ARMING_CHECK"] != 0

    @property
    def prearm_healthy(self) -> bool:
        """Armed, or every pre-arm check but the mode's passes now (SYS_STATUS's PREARM_CHECK
        health bit, MAVSDK's ``is_armable``, QGroundControl's "Ready"). The mode is left out
        as ArduPilot leaves it out: a client switches to an armable mode as it arms."""
        return self._armed or self._prearm_ok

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
        if self._air_on:
            return 100.0 * self.air_ctrl.thrust_n / self._thrust_max
        if self._water_on:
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
    def update(self, est, batteries, now: float) -> np.ndarray:
        """One 400 Hz step: the seven inputs for ``VehicleSim.step`` (see vehicle.state)."""
        last = self._last_now
        dt = INNER_DT_S if last is None else now - last
        if not 1e-5 < dt < 0.1:
            dt = INNER_DT_S
        self._last_now = now
        self.now = now
        self.est = est
        self._readings = batteries
        if self._first_est_s is None:
            self._first_est_s = now
        if now >= self._next_outer - 1e-9:
            odt = OUTER_DT_S if self._last_outer is None else now - self._last_outer
            if not 1e-5 < odt < 0.5:
                odt = OUTER_DT_S
            self._last_outer = now
            self._next_outer = self._next_outer + OUTER_DT_S
            if self._next_outer <= now:
                self._next_outer = now + OUTER_DT_S
            self._outer(est, now, odt)
        if self._air_on:
            u1, u2, u3, u4 = self.air_ctrl.inner(est, dt)
            u = (u1, u2, u3, u4, 0.0, 0.0, 0.0)
        elif self._water_on:
            h, left, right = self.water_ctrl.step(self.water.sp, est, dt)
            u = (0.0, 0.0, 0.0, 0.0, h, left, right)
        else:
            u = _ZEROS
        self._u = u
        return np.array(u)

    def _outer(self, est, now: float, dt: float) -> None:
        self._outer_count += 1
        if self._outer_count % PARAM_EVERY == 1:
            self._refresh_params()
            self._update_batteries(now)
            self._prearm_ok = not self._armed and \
                arming.checks_failure(self._arming_context()) is None
        on_ground = self.air.landed and not self.air.landed_on_water
        self.medium_est.update(est.in_water, est.depth_m, est.velocity_ned_m_s[2], on_ground,
                               now)
        self._check_failsafes(est, now)
        if not self._armed:
            self._air_on = self._water_on = False
            return
        if self.family == AIR:
            self._outer_air(est, now, dt)
            self._surface_hold_air(est, now, dt)
        else:
            self._air_on = False
            self._outer_water(est, now, dt)
        self._auto_disarm(now)

    # ------------------------------------------------------------------ air
    def _outer_air(self, est, now: float, dt: float) -> None:
        mode = self._mode
        air = self.air
        if mode in (Mode.STABILIZE, Mode.ALT_HOLD):
            on = self._pilot_air(est, now, dt)
        else:
            if mode == Mode.AUTO:
                self.mission.update(self)
            if self.family != AIR or self._mode != mode or not self._armed:
                return  # the mission changed the mode (stopped) or disarmed
            air.update(est, dt, now, self.air_ctrl.thrust_n)
            if air.just_landed:
                self._on_landed(air.landed_on_water)
            if self._fs_takeoff == "climb" and air.takeoff_done:
                self._fs_takeoff = ""
                self._change_mode(Mode.RTL, "failsafe: battery2_critical", forced=True)
            on = air.phase != guidance.A_IDLE
        if on and not self._air_on:
            self.air_ctrl.engage(est)
        elif not on and self._air_on:
            self.air_ctrl.disengage()
        self._air_on = on
        if on:
            sp = air.sp
            if mode not in (Mode.STABILIZE, Mode.ALT_HOLD):
                sp.y_mode = Y_ANGLE
            self.air_ctrl.outer(sp, est, dt)

    def _surface_hold_air(self, est, now: float, dt: float) -> None:
        """Landed on a liquid in an aerial mode (after a splashdown, or switched back to
        fly): a floating vehicle rests on its buoyancy, motors off; one that sinks here is
        held at the surface by the aquatic controller until the rotors take over."""
        water = self.water
        landed_wet = (self._armed and self.family == AIR and not self._air_on and
                      self.air.landed and self.air.landed_on_water and est.in_water)
        if landed_wet and not self.holds_surface:
            self._watch_sinking(est, now)
        if not (landed_wet and self.holds_surface):
            self._water_on = False
            return
        if water.phase != guidance.W_FLOAT:
            water.float_()
        water.update(est, dt)
        if not self._water_on:
            self.water_ctrl.engage(est)
        self._water_on = True

    def _watch_sinking(self, est, now: float) -> None:
        """Floating with every motor off, yet going down past SUBMERGED (the parameters or
        the fluid density are wrong): from now on hold the surface with the heave thruster."""
        if est.depth_m > guidance.SINK_DETECT_DEPTH_M and \
                est.velocity_ned_m_s[2] > guidance.SINK_DETECT_SPEED_M_S:
            if self._sink_since is None:
                self._sink_since = now
            elif now - self._sink_since >= guidance.SINK_DETECT_S:
                self.sinking_seen = True
                self.water.surface_depth_m = self.surface_hold_m
                if self.water_ctrl.neutral_n > 0.0:  # a wrong density: no feed-forward
                    self.water_ctrl.neutral_n = 0.0  # (the integrator holds it)
                self.water_ctrl.sinks = True
                self._emit(StatusText(WARNING, "Sinking: holding the surface on the heave"))
        else:
            self._sink_since = None

    def _pilot_air(self, est, now: float, dt: float) -> bool:
        """STABILIZE / ALT_HOLD from the sticks; True while the motors run."""
        st = self._stick_values(now)
        x, y, z, r = st
        sp = self.air.sp
        s = self.settings
        sp.h_mode = H_ANGLE
        sp.tilt_max = s.tilt_max
        sp.roll = y / 1000.0 * s.tilt_max
        sp.pitch = -x / 1000.0 * s.tilt_max
        sp.y_mode = Y_ANGLE
        self._pilot_yaw = wrap_pi(self._pilot_yaw + r / 1000.0 * MAX_YAW_STICK_RAD_S * dt)
        sp.yaw = self._pilot_yaw
        thr = min(max(z / 1000.0, 0.0), 1.0)
        hover = self.gains.hover_thrust_n
        sp.max_climb, sp.max_descent = self._p["PILOT_SPEED_UP"], self._p["PILOT_SPEED_DN"]
        if self._mode == Mode.STABILIZE:
            sp.v_mode = V_THRUST
            sp.thrust = hover * thr / 0.5 if thr <= 0.5 else \
                hover + (self._thrust_max - hover) * (thr - 0.5) / 0.5
            if self.air.landed:
                if thr < STICK_IDLE:
                    self._pilot_yaw = est.euler_rad[2]
                    return False
                sp.relax = True
                if sp.thrust > 0.9 * hover:
                    self._lift_off()
            else:
                sp.relax = False
                self._detect_touchdown(est, now, sp.thrust, commanded_down=thr < 0.5)
            return True
        # ALT_HOLD: throttle is a climb rate (10 % dead band around the centre)
        if thr > 0.6:
            climb = (thr - 0.6) / 0.4 * sp.max_climb
        elif thr < 0.4:
            climb = (thr - 0.4) / 0.4 * sp.max_descent
        else:
            climb = 0.0
        if self.air.landed:
            if climb <= 0.0:
                self._pilot_yaw = est.euler_rad[2]
                return False
            self._pilot_alt = est.altitude_m
            self._lift_off()
        sp.v_mode = V_ALT
        self._pilot_alt += climb * dt
        alt = est.altitude_m
        self._pilot_alt = min(max(self._pilot_alt, alt - 1.0), alt + 1.0)
        sp.alt, sp.climb = self._pilot_alt, climb
        sp.relax = est.altitude_m < 0.3 and climb <= 0.0 and self._contact_since is not None
        self._detect_touchdown(est, now, self.air_ctrl.thrust_n, commanded_down=climb < 0.0)
        return True

    def _lift_off(self) -> None:
        self.air.landed = False
        self.air.landed_on_water = False
        self._landed_since = None
        self._contact_since = None

    def _detect_touchdown(self, est, now: float, thrust_n: float, commanded_down: bool) -> None:
        """The land detector of the pilot modes (the navigated ones use AirNav's)."""
        if est.in_water and commanded_down:
            self.air.set_landed(on_water=True)
            self._on_landed(True)
            return
        contact = (commanded_down and abs(est.velocity_ned_m_s[2]) < 0.15 and
                   thrust_n < guidance.LAND_DETECT_THRUST * self.gains.hover_thrust_n)
        if not contact:
            self._contact_since = None
            return
        if self._contact_since is None:
            self._contact_since = now
        elif now - self._contact_since >= guidance.LAND_DETECT_S:
            self.air.set_landed(on_water=False)
            self._on_landed(False)

    def _on_landed(self, on_water: bool) -> None:
        if on_water:  # the landing detector saw the water: floating now, not after the dwell
            self.medium_est.reset(Medium.SURFACE)
        self._landed_since = self.now
        self._contact_since = None
        self._air_on = False
        self.air_ctrl.disengage()
        text = "Landed"
        if on_water:
            text = "Splashdown: holding the surface" if self.holds_surface else \
                "Splashdown: floating"
        self._emit(StatusText(INFO, text))

    # ------------------------------------------------------------------ water
    def _outer_water(self, est, now: float, dt: float) -> None:
        mode = self._mode
        water = self.water
        if mode == Mode.AQUA_AUTO:
            self.mission.update(self)
            if self._mode != mode or not self._armed:
                return
        elif mode in (Mode.AQUA_MANUAL, Mode.AQUA_DEPTH_HOLD):
            self._pilot_water(est, now, dt)
        elif mode == Mode.AQUA_SURFACE and water.phase == guidance.W_SURFACE and \
                self.medium == Medium.SURFACE and est.depth_m < guidance.SURFACE_HOLD_DEPTH_M:
            water.float_()
            self._emit(StatusText(INFO, "Surfaced: holding the surface" if self.holds_surface
                                  else "Surfaced: floating"))
            if self._fs_takeoff == "surface":
                self._failsafe_takeoff()
                return
        if water.phase == guidance.W_FLOAT and not self.holds_surface:
            self._watch_sinking(est, now)
        water.update(est, dt)
        if not self._water_on:
            self.water_ctrl.engage(est)
        self._water_on = True

    def _pilot_water(self, est, now: float, dt: float) -> None:
        x, _y, z, r = self._stick_values(now)
        sp = self.water.sp
        if self.water.phase != guidance.W_PILOT:
            self.water.pilot(est)
        if self._mode == Mode.AQUA_MANUAL:
            sp.d_mode, sp.s_mode = D_FORCE, S_FORCE
            sp.heave_n = -(z - 500.0) / 500.0 * self.p.heave_thrust_max_n
            sp.surge_n = x / 1000.0 * self._surge_max
            sp.hd_mode = 1  # HD_MOMENT
            sp.yaw_nm = r / 1000.0 * self._yaw_moment_max
            return
        s = self.settings
        rate = (z - 500.0) / 500.0
        if abs(rate) < 0.1:
            rate = 0.0
        self._pilot_depth -= rate * (s.aqua_up if rate > 0 else s.aqua_dn) * dt
        limit = self._p["AQUA_DEPTH_MAX"]
        if limit > 0.0:
            self._pilot_depth = min(self._pilot_depth, limit)
        self._pilot_depth = max(self._pilot_depth, 0.0)
        hold = self.water.surface_depth_m
        if self._pilot_depth < guidance.SURFACE_HOLD_DEPTH_M and hold is not None:
            sp.d_mode, sp.depth = D_DEPTH, hold  # it sinks here: hold the surface
        elif self._pilot_depth < guidance.SURFACE_HOLD_DEPTH_M:
            sp.d_mode, sp.heave_n = D_FORCE, 0.0
        else:
            sp.d_mode, sp.depth = D_DEPTH, self._pilot_depth
        self._pilot_heading = wrap_pi(self._pilot_heading + r / 1000.0 * AQUA_YAW_STICK_RAD_S
                                      * dt)
        sp.hd_mode, sp.heading = HD_HEADING, self._pilot_heading
        sp.s_mode, sp.surge_n = S_FORCE, x / 1000.0 * self._surge_max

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
        self._batt_settings = tuple(
            BatterySettings(p[f"{k}_LOW_VOLT"], p[f"{k}_CRT_VOLT"], p[f"{k}_LOW_MAH"],
                            p[f"{k}_CRT_MAH"], p[f"{k}_CAPACITY"], int(p[f"{k}_FS_VOLTSRC"]),
                            timer, int(p[f"{k}_FS_LOW_ACT"]), int(p[f"{k}_FS_CRT_ACT"]))
            for k in ("BATT", "BATT2"))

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
    def _emit(self, event: Event) -> None:
        self._events.append(event)

    def _settled(self) -> bool:
        est = self.est
        return (est is not None and self._first_est_s is not None and
                self.now - self._first_est_s >= arming.SETTLE_S and
                est.epv_m < arming.EPV_MAX_M)

    def _position_ok(self) -> bool:
        est = self.est
        if est is None:
            return False
        if est.gps_ok:
            return True
        return est.dead_reckoning and est.in_water and math.isfinite(est.eph_m)

    def _sticks_live(self) -> bool:
        st = self._sticks
        timeout = self._p["RC_OVERRIDE_TIME"]
        return st.t is not None and (timeout < 0.0 or self.now - st.t <= timeout)

    def _stick_values(self, now: float) -> tuple[float, float, float, float]:
        st = self._sticks
        timeout = self._p["RC_OVERRIDE_TIME"]
        if st.t is None or (timeout >= 0.0 and now - st.t > timeout):
            # No pilot: STABILIZE idles its motors (a centred throttle would lift off the
            # moment a GCS arms in STABILIZE, as MAVSDK does before it switches to GUIDED);
            # the altitude-holding modes hold.
            return 0.0, 0.0, (0.0 if self._mode == Mode.STABILIZE else 500.0), 0.0
        return st.x, st.y, st.z, st.r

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
                self._battery_changed(mon, s, change)
        # The aquatic thrusters' power limit, from what the NiMH can give now (failsafe.py).
        pct = self._p["AQUA_BAT_PWR_PCT"]
        self.water_ctrl.power_limit_w = math.inf if pct <= 0.0 else \
            pct / 100.0 * self.batteries[1].max_power_w(self.p.aquatic_avionics_current_a)

    # ================================================================== failsafes
    def _apply(self, kind: str, decision: Decision, text: str, severity: int) -> None:
        self._emit(StatusText(severity, text))
        self._emit(FailsafeTriggered(kind, decision.action))
        if decision.disarm:
            self._disarm_now("failsafe")
        elif decision.mode is not None:
            self._change_mode(decision.mode, f"failsafe: {kind}", forced=True)

    def _check_failsafes(self, est, now: float) -> None:
        p = self._p
        # GCS link
        lost = self.gcs.lost(now, p["FS_GCS_TIMEOUT"])
        if lost and not self._fs_gcs:
            self._fs_gcs = True
            if self._armed:
                d = failsafe.gcs_decision(self.flying, self.medium, self._mode,
                                          self.mission.running, int(p["FS_GCS_ENABLE"]),
                                          int(p["FS_AQUA_GCS"]))
                if d.action == "finish mission, surface":
                    self.finite_jumps_only = True
                self._apply("gcs", d, f"Failsafe GCS lost: {d.action}", CRITICAL)
        elif not lost and self._fs_gcs:
            self._fs_gcs = False
            self.finite_jumps_only = False
            self._emit(StatusText(INFO, "GCS link restored"))
            self._emit(FailsafeCleared("gcs"))
        self._check_fence(est)
        # depth
        limit = p["AQUA_DEPTH_MAX"]
        deep = limit > 0.0 and est.in_water and est.depth_m > limit
        if deep and not self._fs_depth:
            self._fs_depth = True
            if self._armed:
                to = None if self._mode == Mode.AQUA_SURFACE else Mode.AQUA_SURFACE
                self._apply("depth", Decision("surface", to),
                            f"Max depth {limit:.1f} m exceeded: surfacing", CRITICAL)
        elif self._fs_depth and (limit <= 0.0 or est.depth_m < limit - failsafe.DEPTH_CLEAR_M):
            self._fs_depth = False
            self._emit(FailsafeCleared("depth"))

    def _battery_changed(self, mon: BatteryMonitor, s: BatterySettings,
                         change: tuple[int, int]) -> None:
        old, new = change
        kind_low, kind_crt = f"battery{mon.index}_low", f"battery{mon.index}_critical"
        if new < old:  # cleared
            for level, kind in ((failsafe.CRITICAL, kind_crt), (failsafe.LOW, kind_low)):
                if new < level <= old and self._fs.pop(kind, False):
                    self._emit(FailsafeCleared(kind))
            return
        kind = kind_crt if new == failsafe.CRITICAL else kind_low
        self._fs[kind] = True
        if not self._armed:
            return
        act = s.crt_act if new == failsafe.CRITICAL else s.low_act
        in_water_use = self.family == WATER and self.medium in (Medium.SURFACE,
                                                                Medium.SUBMERGED)
        sinking = mon.index == 2 and self.holds_surface and (in_water_use or self._water_on)
        if sinking:
            lipo_ok = self.batteries[0].level < failsafe.LOW
            d = failsafe.sinking_nimh_decision(new, act, lipo_ok, self.family == WATER,
                                               self._mode)
        else:
            d = failsafe.battery_decision(mon.index, new, act, self.flying, in_water_use,
                                          self._mode)
        left = f", {mon.remaining_mah:.0f} mAh" if math.isfinite(mon.remaining_mah) else ""
        text = f"Battery {mon.index} {LEVEL_NAMES[new]}: {mon.used_v:.2f} V{left}: {d.action}"
        severity = CRITICAL if new == failsafe.CRITICAL else WARNING
        if not sinking or d.action == "warn":
            self._apply(kind, d, text, severity)
            return
        if d.action == failsafe.TAKEOFF_RTL:
            self._emit(StatusText(severity, text))
            self._emit(FailsafeTriggered(kind, d.action))
            self._emit(StatusText(severity, "Sinks in this liquid: taking off on the LiPo"))
            est = self.est
            under = self.medium == Medium.SUBMERGED or (
                est is not None and est.depth_m > guidance.SURFACE_HOLD_DEPTH_M)
            if under:
                self._change_mode(Mode.AQUA_SURFACE, f"failsafe: {kind}", forced=True)
                self._fs_takeoff = "surface"
            else:
                self._failsafe_takeoff()
            return
        self._apply(kind, d, text, severity)
        self._emit(StatusText(severity, "Sinks in this liquid: LiPo low, holding on"))

    def _failsafe_takeoff(self) -> None:
        """The sinking-NiMH failsafe's way out: GUIDED, take off (PILOT_TKOFF_ALT), then RTL
        (``_outer_air``)."""
        self._change_mode(Mode.GUIDED, "failsafe: battery2_critical", forced=True)
        alt = self._p["PILOT_TKOFF_ALT"] / 100.0
        self._start_takeoff(alt if alt > 0.0 else 1.0)
        self._fs_takeoff = "climb"

    # ================================================================== modes
    def _change_mode(self, new: Mode, reason: str, forced: bool = False) -> str | None:
        """Switch (guards unless ``forced``: failsafes and the mission's own holds are always
        allowed within the medium's rules). None on success, else the refusal. BRAKE in the
        water is the aquatic hold (``modes.resolve``)."""
        requested = Mode(new)
        old = self._mode
        new = resolve(old, requested, self.medium, position_ok=self._position_ok())
        if not reason.startswith("failsafe"):
            self._fs_takeoff = ""  # the pilot or the mission took over
        if not forced:
            why = check_mode_change(old, int(new), self.medium,
                                    position_ok=self._position_ok(),
                                    depth_m=self.est.depth_m if self.est else 0.0)
            if why:
                return why
            why = self._auto_guard(new)
            if why:
                return why
        if new != requested:
            self._emit(StatusText(INFO, f"{requested.name} in water: {new.name} holds here"))
        if new == old:
            if new != requested:  # already in the aquatic hold's mode: stop here all the same
                self._enter(new)
            return None
        if MODES[old].family != MODES[new].family:
            self._air_on = self._water_on = False
            self.air_ctrl.disengage()
            if MODES[new].family == WATER:
                if not self.air.landed:  # (a forced switch from a flying state)
                    self.air.set_landed(on_water=True)
                self.air.idle()
            else:
                self.water.float_()
        if old in (Mode.AUTO, Mode.AQUA_AUTO):
            self.mission.pause()
        self._mode = new
        self._emit(ModeChanged(int(old), int(new), reason))
        self._enter(new)
        return None

    def _auto_guard(self, new: Mode) -> str | None:
        if new not in (Mode.AUTO, Mode.AQUA_AUTO):
            return None
        if not self.mission.has_items:
            return f"{new.name} refused: no mission"
        if new == Mode.AUTO and self._armed and self.air.landed:
            seq = self._restart_seq()
            item = self._next_nav(seq)
            if item is not None and item.command != NAV_TAKEOFF:
                return "AUTO refused: landed, needs NAV_TAKEOFF"
        return None

    def _restart_seq(self) -> int:
        m = self.mission
        if m.complete or not m.started or self._p["MIS_RESTART"] == 1:
            return 1
        return m.current

    def _next_nav(self, seq: int) -> MissionItem | None:
        for item in self.mission.items[seq:]:
            if is_nav(item.command):
                return item
        return None

    def _enter(self, mode: Mode) -> None:
        est = self.est
        if est is None:
            return
        air, water = self.air, self.water
        if mode == Mode.STABILIZE or mode == Mode.ALT_HOLD:
            self._pilot_yaw = est.euler_rad[2]
            self._pilot_alt = est.altitude_m
            self._contact_since = None
            if not air.landed:
                air.phase = guidance.A_HOLD  # not IDLE: the motors keep running
        elif mode in (Mode.GUIDED, Mode.LOITER):
            if not air.landed:
                air.hold(est)
            else:
                air.idle()
        elif mode == Mode.RTL:
            if not air.landed:
                air.rtl(est, self.rtl_point, self.setting("rtl_alt"))
        elif mode == Mode.LAND:
            if not air.landed:
                air.land(est)
        elif mode == Mode.BRAKE:
            air.brake(est)  # landed: motors off
        elif mode in (Mode.AUTO, Mode.AQUA_AUTO):
            if mode == Mode.AQUA_AUTO:
                water.hold(est)
            if self._armed:
                self.mission.resume(restart=self._p["MIS_RESTART"] == 1)
        elif mode in (Mode.AQUA_MANUAL, Mode.AQUA_DEPTH_HOLD):
            water.pilot(est)
            d = est.depth_m
            self._pilot_depth = d if d > guidance.SURFACE_HOLD_DEPTH_M else 0.0
            self._pilot_heading = est.euler_rad[2]
        elif mode == Mode.AQUA_SURFACE:
            if est.depth_m < guidance.SURFACE_HOLD_DEPTH_M and self.medium != Medium.SUBMERGED:
                water.float_()
            else:
                water.surface(est)
        elif mode == Mode.AQUA_GUIDED:
            water.hold(est)

    # mission host -------------------------------------------------------------------------
    def mission_takeoff(self, alt_m: float) -> str | None:
        if not self._armed:
            return "not armed"
        if self.medium == Medium.SUBMERGED:
            return "under water"
        if self.batteries[0].level >= failsafe.LOW:
            return "battery 1 low"
        self._start_takeoff(alt_m)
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
        self._fence_override = 0 if setting == 0 else 1
        text = {0: "Fence disabled", 1: "Fence enabled"}.get(setting, "Fence enabled (no floor)")
        self._emit(StatusText(INFO, text))
        if setting == 0:
            self._fence_breach = frozenset()

    @property
    def fence_enabled(self) -> bool:
        if self._fence_override is not None:
            return self._fence_override != 0
        return self._p["FENCE_ENABLE"] != 0

    @property
    def fence_status(self) -> tuple[bool, bool, bool]:
        """(present, enabled, breached) for SYS_STATUS's geofence bits: present once a fence
        is uploaded or enabled, as ArduPilot reports it."""
        enabled = self.fence_enabled
        present = enabled or bool(self._fence_zones.zones)
        return present, enabled, enabled and bool(self._fence_breach)

    def set_fence(self, items: list[MissionItem]) -> None:
        """A fence list (uploaded and checked whole) replaces the fence's zones."""
        self._fence_zones = fence.zones_from_items(items, self.item_ned)
        self._fence_breach = frozenset()

    def set_rally(self, items: list[MissionItem]) -> None:
        """A rally list replaces the rally points RTL may go to."""
        self._rally = tuple(self.item_ned(i.lat_deg, i.lon_deg) for i in items)

    @property
    def rtl_point(self) -> tuple[float, float]:
        """Where RTL goes (NED): the nearest rally point, or home when it is nearer
        (RALLY_INCL_HOME 1) or there is none."""
        est = self.est
        if not self._rally or est is None:
            return self._home_ne
        n, e, _ = est.position_ned_m
        choices = list(self._rally)
        if self._p["RALLY_INCL_HOME"] != 0:
            choices.append(self._home_ne)
        point = fence.nearest(choices, n, e)
        return self._home_ne if point is None else point

    def _fence_limits(self) -> fence.Limits:
        p = self._p
        return fence.Limits(int(p["FENCE_TYPE"]), p["FENCE_ALT_MAX"], p["FENCE_RADIUS"],
                            p["FENCE_DEPTH_MAX"])

    def _check_fence(self, est) -> None:
        if not self.fence_enabled:
            return
        n, e, _ = est.position_ned_m
        alt = est.altitude_m if not est.in_water else 0.0
        depth = est.depth_m if est.in_water else 0.0
        now = fence.breaches(self._fence_zones, self._fence_limits(), n, e, alt, depth,
                             self._home_ne)
        new = now - self._fence_breach
        if not now and self._fence_breach:
            self._emit(StatusText(INFO, "Fence breach cleared"))
            self._emit(FailsafeCleared("fence"))
        self._fence_breach = now
        if not new:
            return
        text = f"Fence breach: {', '.join(sorted(new))}"
        action = int(self._p["FENCE_ACTION"])
        if not self._armed or not (self.flying or self.family == WATER):
            self._emit(StatusText(CRITICAL, text))
            return
        if self.family == WATER:
            to = None if action == fence.ACTION_REPORT or self._mode == Mode.AQUA_SURFACE \
                else Mode.AQUA_SURFACE
            self._apply("fence", Decision("surface" if to else "report", to), text, CRITICAL)
            return
        target = fence.air_action(action, hasattr(Mode, "BRAKE"))
        to = None if target is None else Mode[target]
        if to == self._mode:
            to = None
        self._apply("fence", Decision(target.lower() if target else "report", to), text,
                    CRITICAL)

    def mission_stopped(self, text: str) -> None:
        est = self.est
        if self.family == WATER:
            self._change_mode(Mode.AQUA_DEPTH_HOLD, "mission stopped", forced=True)
        else:
            self._change_mode(Mode.LOITER, "mission stopped", forced=True)
            if not self.air.landed and est is not None:
                self.air.hold(est)

    def mission_finished(self) -> None:
        est = self.est
        if self.family == WATER:
            if self.medium == Medium.SUBMERGED or (est is not None and
                                                   est.depth_m > guidance.SURFACE_HOLD_DEPTH_M):
                self._change_mode(Mode.AQUA_SURFACE, "mission end", forced=True)
            else:
                self.water.float_()
        elif not self.air.landed and est is not None:
            self.air.hold(est)

    def emit(self, event: Event) -> None:
        self._emit(event)

    # ================================================================== commands
    def set_mode(self, custom_mode: int, now: float) -> CommandOutcome:
        try:
            mode = Mode(custom_mode)
        except ValueError:
            return CommandOutcome.denied(f"Mode {custom_mode} refused: no such mode")
        why = self._change_mode(mode, "gcs")
        if why is None:
            return CommandOutcome.accepted()
        return CommandOutcome.denied(why)

    def _arming_context(self) -> arming.ArmingContext:
        est = self.est
        b1, b2 = self.batteries
        s1, s2 = self._batt_settings
        return arming.ArmingContext(
            mode=self._mode, medium=self.medium,
            estimate_age_s=0.0 if self._first_est_s is None else self.now - self._first_est_s,
            epv_m=est.epv_m if est else math.inf, eph_m=est.eph_m if est else math.inf,
            speed_m_s=math.sqrt(sum(v * v for v in est.velocity_ned_m_s)) if est else 0.0,
            position_ok=self._position_ok(), gps_ok=bool(est and est.gps_ok),
            battery1=(b1.level, b1.used_v, b1.brownout),
            battery2=(b2.level, b2.used_v, b2.brownout),
            battery1_thresholds=(s1.low_v, s1.crt_v), battery2_thresholds=(s2.low_v, s2.crt_v),
            has_mission=self.mission.has_items,
            throttle=self._stick_values(self.now)[2] / 1000.0 if self._sticks_live() else 0.0,
            arming_check=self._p["ARMING_CHECK"] != 0,
            fence_ok=self._fence_ok_to_arm())

    def _fence_ok_to_arm(self) -> bool:
        est = self.est
        if not self.fence_enabled or est is None:
            return True
        n, e, _ = est.position_ned_m
        return fence.arming_allowed(self._fence_zones, self._fence_limits(), n, e,
                                    self._home_ne)

    def arm(self, now: float, force: bool = False) -> CommandOutcome:
        if self._armed:
            return CommandOutcome.accepted()
        if self.est is None:
            return CommandOutcome.temporarily_rejected("PreArm: Estimator not settled")
        if not force:
            why = arming.prearm_failure(self._arming_context())
            if why is not None:
                if why == "PreArm: Estimator not settled":
                    return CommandOutcome.temporarily_rejected(why)
                return CommandOutcome(M.MAV_RESULT_FAILED, reason=why)
        est = self.est
        self._armed = True
        self._speed_override.clear()
        self._refresh_params()
        if est.gps_ok:
            n, e, _ = est.position_ned_m
            self._home_ne = (n, e)
            self._home_set = True
        in_water = self.medium in (Medium.SURFACE, Medium.SUBMERGED)
        self.air.set_landed(on_water=in_water)
        self._landed_since = now
        self._contact_since = None
        self._emit(ArmedChanged(True))
        self._enter(self._mode)
        return CommandOutcome.accepted()

    def disarm(self, now: float, force: bool = False) -> CommandOutcome:
        if not self._armed:
            return CommandOutcome.accepted()
        if self.flying and not force:
            return CommandOutcome.denied("Disarm refused: flying (force to override)")
        if self._water_on and self.holds_surface and not force:
            return CommandOutcome.denied("Disarm refused: it sinks here (force it)")
        self._disarm_now("gcs")
        return CommandOutcome.accepted()

    def _disarm_now(self, reason: str) -> None:
        self._armed = False
        self._air_on = self._water_on = False
        self.air_ctrl.disengage()
        if self.mission.running:
            self.mission.pause()
        in_water = bool(self.est and self.est.in_water)
        self.air.set_landed(on_water=in_water)
        self.water.float_()
        self._emit(ArmedChanged(False))
        if reason != "gcs":
            self._emit(StatusText(INFO, f"Disarmed: {reason}"))

    def _auto_disarm(self, now: float) -> None:
        delay = self._p["DISARM_DELAY"]
        if delay <= 0 or self.family != AIR or not self.air.landed or \
                self.air.landed_on_water or self._air_on or self.medium != Medium.GROUND:
            self._landed_since = None if not self.air.landed else self._landed_since
            return
        if self._landed_since is None:
            self._landed_since = now
        elif now - self._landed_since >= delay:
            self._disarm_now("landed")

    def _start_takeoff(self, alt_m: float) -> None:
        est = self.est
        self._lift_off()
        self.air.takeoff(est, alt_m)
        self._emit(StatusText(INFO, f"Takeoff to {alt_m:.1f} m"))

    def takeoff(self, alt_m: float, now: float) -> CommandOutcome:
        if self._mode != Mode.GUIDED:
            return CommandOutcome.denied(f"Takeoff needs GUIDED (mode {self._mode.name})")
        if not self._armed:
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
        self._start_takeoff(alt_m)
        return CommandOutcome.accepted()

    def land(self, now: float) -> CommandOutcome:
        if self.family == WATER:
            return CommandOutcome.denied("Land refused: in water (AQUA_SURFACE)")
        why = self._change_mode(Mode.LAND, "gcs")
        return CommandOutcome.accepted() if why is None else CommandOutcome.denied(why)

    def rtl(self, now: float) -> CommandOutcome:
        if self.family == WATER:
            return CommandOutcome.denied("RTL refused: in water (surface, take off)")
        why = self._change_mode(Mode.RTL, "gcs")
        return CommandOutcome.accepted() if why is None else CommandOutcome.denied(why)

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
        target = Mode.AQUA_AUTO if self.family == WATER else Mode.AUTO
        if target == Mode.AUTO and self._armed and self.air.landed:
            item = self._next_nav(first or 1)
            if item is not None and item.command != NAV_TAKEOFF:
                return CommandOutcome.denied("Mission start refused: needs NAV_TAKEOFF")
        if self._mode != target:
            why = self._change_mode(target, "gcs")
            if why is not None:
                return CommandOutcome.denied(why)
        if self._armed:
            self.mission.start(first, last)
        else:  # runs from ``first`` once armed
            self.mission.set_current(first or 1)
            self.mission.last_seq = last
            self.mission.started = False
        return CommandOutcome.accepted()

    def reposition(self, lat_deg: float, lon_deg: float, alt_m: float, now: float,
                   change_mode: bool = False) -> CommandOutcome:
        """MAV_CMD_DO_REPOSITION: GUIDED (alt above home, 0-ALT_MAX_M) or AQUA_GUIDED (alt
        negative = depth). ``change_mode``: switch to the family's guided mode first. NaN
        lat/lon: here; NaN alt: the current height or depth."""
        if change_mode and self._mode not in (Mode.GUIDED, Mode.AQUA_GUIDED):
            why = self._change_mode(Mode.AQUA_GUIDED if self.family == WATER else Mode.GUIDED,
                                    "gcs")
            if why is not None:
                return CommandOutcome.denied(why)
        if self._mode == Mode.GUIDED:
            return self._guided_air(lat_deg, lon_deg, alt_m, "Reposition refused")
        if self._mode == Mode.AQUA_GUIDED:
            return self._guided_water(lat_deg, lon_deg, alt_m, "Reposition refused")
        return CommandOutcome.denied(f"Reposition needs GUIDED (mode {self._mode.name})")

    def _target_ne(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        est = self.est
        if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
            n, e, _ = est.position_ned_m
            return n, e
        return self.item_ned(lat_deg, lon_deg)

    def _air_not_ready(self) -> str | None:
        """Why a GUIDED target cannot be taken now, or None."""
        est = self.est
        if est is None or not self._armed:
            return "not armed"
        # During a takeoff a new target is taken once the vehicle is clear of the ground
        # (MAVSDK and scripts send the goto as soon as they see some height).
        if self.air.landed or (self.air.taking_off and est.altitude_m
                               < self.air.takeoff_start_alt + GOTO_CLEARANCE_M):
            return "take off first"
        return None

    def _air_alt(self, alt_m: float) -> tuple[float, str | None]:
        """A GUIDED target's altitude above home: NaN is the current height; (alt, None), or
        (NaN, why) outside 0..ALT_MAX_M (targets.ALT_MAX_M says why that band)."""
        if math.isnan(alt_m):
            est = self.est
            held = self.air.phase == guidance.A_HOLD
            return (self.air.hold_point[2] if held else est.altitude_m), None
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
        n, e = self._target_ne(lat_deg, lon_deg)
        self.air.goto(self.est, n, e, alt_m)
        return CommandOutcome.accepted()

    def _water_depth(self, alt_m: float) -> tuple[float, str | None]:
        """An AQUA_GUIDED target's depth (m, + down) from its altitude (negative = depth; NaN:
        the current depth), or (NaN, why) above the surface or below the depth limit
        (AQUA_DEPTH_MAX, or DEPTH_MAX_M when that is 0)."""
        est = self.est
        if math.isnan(alt_m):
            return (self.water.target[2] if self.water.phase in (
                guidance.W_GOTO, guidance.W_HOLD) else max(est.depth_m, 0.0)), None
        if alt_m > 0.0:
            return math.nan, "alt > 0 in AQUA_GUIDED"
        limit = self._p["AQUA_DEPTH_MAX"]
        limit = limit if limit > 0.0 else DEPTH_MAX_M
        if -alt_m > limit:
            return math.nan, f"deeper than {limit:.1f} m"
        return -alt_m, None

    def _guided_water(self, lat_deg: float, lon_deg: float, alt_m: float, what: str
                      ) -> CommandOutcome:
        """Swim to (lat, lon; NaN: here) at depth -alt in AQUA_GUIDED; ``what`` begins a
        refusal."""
        if self.est is None or not self._armed:
            return CommandOutcome.denied(f"{what}: not armed")
        return self._swim_to(*self._target_ne(lat_deg, lon_deg), alt_m, what)

    def _swim_to(self, n: float, e: float, alt_m: float, what: str) -> CommandOutcome:
        if self.est is None or not self._armed:
            return CommandOutcome.denied(f"{what}: not armed")
        depth, why = self._water_depth(alt_m)
        if why is not None:
            return CommandOutcome.denied(f"{what}: {why}")
        self.water.goto(self.est, n, e, depth, radius=self._p["AQUA_WP_RADIUS"])
        return CommandOutcome.accepted()

    def set_position_target_global(self, lat_deg: float, lon_deg: float, alt_m: float,
                                   now: float) -> CommandOutcome:
        """A position target (lat, lon, NaN: here; alt above home, NaN: keep), as
        ``set_guided_target``."""
        n, e = self._target_ne(lat_deg, lon_deg) if self.est is not None else (0.0, 0.0)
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
        if self._mode == Mode.AQUA_GUIDED:
            if target.velocity is not None or target.yaw is not None or \
                    target.yaw_rate is not None or target.position is None:
                return CommandOutcome.denied(f"{what}: only positions in AQUA_GUIDED")
            return self._swim_to(*target.position, what)
        if self._mode != Mode.GUIDED:
            return CommandOutcome.denied(f"{what}: needs GUIDED (mode {self._mode.name})")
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
        rate, top = target.yaw_rate, self.air_ctrl.rate_yaw_max
        if rate is not None and above(abs(rate), top):
            return f"yaw rate {rate:.3g} rad/s > {top:.2f}"
        return None

    def _fly_target(self, position: tuple[float, float, float] | None, target: GuidedTarget,
                    until: float) -> None:
        """Apply a checked GUIDED target (its altitude resolved in ``position``)."""
        est, air = self.est, self.air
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
        """MANUAL_CONTROL axes (x pitch, y roll, r yaw: -1000..1000; z throttle 0..1000, 500
        centre). Always remembered (as an RC override is); used in STABILIZE, ALT_HOLD,
        AQUA_MANUAL and AQUA_DEPTH_HOLD, refused (DENIED) elsewhere."""
        st = self._sticks
        st.x = min(max(float(x), -1000.0), 1000.0)
        st.y = min(max(float(y), -1000.0), 1000.0)
        st.z = min(max(float(z), 0.0), 1000.0)
        st.r = min(max(float(r), -1000.0), 1000.0)
        st.t = now
        if MODES[self._mode].manual:
            return CommandOutcome.accepted()
        return CommandOutcome.denied(f"Manual control ignored in {self._mode.name}")

    def rc_override(self, channels, now: float) -> CommandOutcome:
        """RC_CHANNELS_OVERRIDE (PWM µs): 1 roll, 2 pitch (low = forward), 3 throttle, 4 yaw
        (ArduPilot's RCMAP defaults); 0 and 65535 leave a channel as it was."""
        st = self._sticks
        vals = list(channels) + [0] * 4
        c1, c2, c3, c4 = (int(v) for v in vals[:4])
        def given(c: int) -> bool:
            return 800 <= c <= 2200
        x, y, z, r = st.x, st.y, st.z, st.r
        if given(c1):
            y = (c1 - 1500) * 2.0
        if given(c2):
            x = (1500 - c2) * 2.0
        if given(c3):
            z = float(c3 - 1000)
        if given(c4):
            r = (c4 - 1500) * 2.0
        return self.manual_control(x, y, z, r, now)

    def set_mission(self, items: list[MissionItem]) -> CommandOutcome:
        """Replace the mission. While AUTO / AQUA_AUTO is running, the new mission restarts
        cleanly from item 1 (a replan is flown, not the plan the GCS no longer holds)."""
        running = self.mission.running
        try:
            self.mission.load(list(items))
        except ValueError as exc:
            return CommandOutcome.denied(str(exc)[:50])
        if running and self._armed and self._mode in (Mode.AUTO, Mode.AQUA_AUTO):
            if self._mode == Mode.AUTO and self.air.landed:
                item = self._next_nav(1)
                if item is None or item.command != NAV_TAKEOFF:
                    return CommandOutcome.accepted()
            if self.mission.has_items:
                self.mission.start()
                self._emit(StatusText(WARNING, "Mission replaced: restarting at item 1"))
            else:
                self.mission_stopped("Mission cleared")
        return CommandOutcome.accepted()

    def set_current(self, seq: int) -> CommandOutcome:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: the item to fly next (0 means 1);
        while running, it is flown at once."""
        if not self.mission.set_current(int(seq)):
            return CommandOutcome.denied(f"Set current refused: no item {seq}")
        self._emit(CurrentChanged(self.mission.current))
        return CommandOutcome.accepted()

    def gcs_heartbeat(self, link: str, now: float, system: int = 255, component: int = 190
                      ) -> None:
        """A GCS HEARTBEAT from ``system``/``component`` arrived on ``link`` ("2g4", "40m",
        "wired", ...)."""
        self.gcs.heartbeat(link, now, system, component)
