"""The pilot's modes: STABILIZE and ALT_HOLD in the air, AQUA_MANUAL and AQUA_DEPTH_HOLD in
the water, flown from MANUAL_CONTROL or RC_CHANNELS_OVERRIDE, with the land detector of the
aerial pilot modes (the navigated modes use ``guidance.AirNav``'s)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from firmware_sim.autopilot import guidance
from firmware_sim.autopilot.control import (
    D_DEPTH,
    D_FORCE,
    H_ANGLE,
    HD_HEADING,
    S_FORCE,
    V_ALT,
    V_THRUST,
    Y_ANGLE,
)
from firmware_sim.autopilot.modes import MODES, Mode
from protocols.command import CommandOutcome
from world.geo import wrap_pi

if TYPE_CHECKING:
    from firmware_sim.autopilot.autopilot import Autopilot
    from firmware_sim.estimation.estimator import Estimate

MAX_YAW_STICK_RAD_S = 1.5
AQUA_YAW_STICK_RAD_S = 0.5
STICK_IDLE = 0.05  # STABILIZE: motors stay off on the ground below this throttle


class Sticks:
    """The latest pilot input, MANUAL_CONTROL axes: x pitch (+ forward), y roll (+ right),
    z throttle 0..1000 (500 centre), r yaw (+ clockwise); each -1000..1000."""

    __slots__ = ("r", "t", "x", "y", "z")

    def __init__(self) -> None:
        self.x = self.y = self.r = 0.0
        self.z = 500.0
        self.t: float | None = None


class Pilot:
    """The sticks and what the pilot modes make of them (module docstring)."""

    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap
        self.sticks = Sticks()
        self.yaw = 0.0  # STABILIZE / ALT_HOLD heading target
        self.alt = 0.0  # ALT_HOLD altitude target
        self.depth = 0.0  # AQUA_DEPTH_HOLD depth target
        self.heading = 0.0  # AQUA_DEPTH_HOLD heading target
        self.contact_since: float | None = None  # the land detector's

    # ------------------------------------------------------------------ input
    def manual_control(self, x: float, y: float, z: float, r: float, now: float
                       ) -> CommandOutcome:
        """MANUAL_CONTROL axes (x pitch, y roll, r yaw: -1000..1000; z throttle 0..1000, 500
        centre). Always remembered (as an RC override is); used in STABILIZE, ALT_HOLD,
        AQUA_MANUAL and AQUA_DEPTH_HOLD, refused (DENIED) elsewhere."""
        st = self.sticks
        st.x = min(max(float(x), -1000.0), 1000.0)
        st.y = min(max(float(y), -1000.0), 1000.0)
        st.z = min(max(float(z), 0.0), 1000.0)
        st.r = min(max(float(r), -1000.0), 1000.0)
        st.t = now
        mode = self.ap.mode
        if MODES[mode].manual:
            return CommandOutcome.accepted()
        return CommandOutcome.denied(f"Manual control ignored in {mode.name}")

    def rc_override(self, channels: Sequence[int], now: float) -> CommandOutcome:
        """RC_CHANNELS_OVERRIDE (PWM µs): 1 roll, 2 pitch (low = forward), 3 throttle, 4 yaw
        (ArduPilot's RCMAP defaults); 0 and 65535 leave a channel as it was."""
        st = self.sticks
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

    def live(self, now: float) -> bool:
        st = self.sticks
        timeout = self.ap.params_si["RC_OVERRIDE_TIME"]
        return st.t is not None and (timeout < 0.0 or now - st.t <= timeout)

    def values(self, now: float) -> tuple[float, float, float, float]:
        st = self.sticks
        timeout = self.ap.params_si["RC_OVERRIDE_TIME"]
        if st.t is None or (timeout >= 0.0 and now - st.t > timeout):
            # No pilot: STABILIZE idles its motors (a centred throttle would lift off the
            # moment a GCS arms in STABILIZE, as MAVSDK does before it switches to GUIDED);
            # the altitude-holding modes hold.
            return 0.0, 0.0, (0.0 if self.ap.mode == Mode.STABILIZE else 500.0), 0.0
        return st.x, st.y, st.z, st.r

    # ------------------------------------------------------------------ entering a mode
    def enter_air(self, est: Estimate) -> None:
        self.yaw = est.euler_rad[2]
        self.alt = est.altitude_m
        self.contact_since = None

    def enter_water(self, est: Estimate) -> None:
        d = est.depth_m
        self.depth = d if d > guidance.SURFACE_HOLD_DEPTH_M else 0.0
        self.heading = est.euler_rad[2]

    # ------------------------------------------------------------------ air
    def fly_air(self, est: Estimate, now: float, dt: float) -> bool:
        """STABILIZE / ALT_HOLD from the sticks; True while the motors run."""
        ap = self.ap
        x, y, z, r = self.values(now)
        air = ap.air
        sp = air.sp
        s = ap.settings
        p = ap.params_si
        sp.h_mode = H_ANGLE
        sp.tilt_max = s.tilt_max
        sp.roll = y / 1000.0 * s.tilt_max
        sp.pitch = -x / 1000.0 * s.tilt_max
        sp.y_mode = Y_ANGLE
        self.yaw = wrap_pi(self.yaw + r / 1000.0 * MAX_YAW_STICK_RAD_S * dt)
        sp.yaw = self.yaw
        thr = min(max(z / 1000.0, 0.0), 1.0)
        hover = ap.gains.hover_thrust_n
        sp.max_climb, sp.max_descent = p["PILOT_SPEED_UP"], p["PILOT_SPEED_DN"]
        if ap.mode == Mode.STABILIZE:
            sp.v_mode = V_THRUST
            sp.thrust = hover * thr / 0.5 if thr <= 0.5 else \
                hover + (ap.thrust_max - hover) * (thr - 0.5) / 0.5
            if air.landed:
                if thr < STICK_IDLE:
                    self.yaw = est.euler_rad[2]
                    return False
                sp.relax = True
                if sp.thrust > 0.9 * hover:
                    ap.lift_off()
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
        if air.landed:
            if climb <= 0.0:
                self.yaw = est.euler_rad[2]
                return False
            self.alt = est.altitude_m
            ap.lift_off()
        sp.v_mode = V_ALT
        self.alt += climb * dt
        alt = est.altitude_m
        self.alt = min(max(self.alt, alt - 1.0), alt + 1.0)
        sp.alt, sp.climb = self.alt, climb
        sp.relax = est.altitude_m < 0.3 and climb <= 0.0 and self.contact_since is not None
        self._detect_touchdown(est, now, ap.air_ctrl.thrust_n, commanded_down=climb < 0.0)
        return True

    def _detect_touchdown(self, est: Estimate, now: float, thrust_n: float,
                          commanded_down: bool) -> None:
        """The land detector of the pilot modes (the navigated ones use AirNav's)."""
        ap = self.ap
        if est.in_water and commanded_down:
            ap.air.set_landed(on_water=True)
            ap.on_landed(True)
            return
        contact = (commanded_down and abs(est.velocity_ned_m_s[2]) < 0.15 and
                   thrust_n < guidance.LAND_DETECT_THRUST * ap.gains.hover_thrust_n)
        if not contact:
            self.contact_since = None
            return
        if self.contact_since is None:
            self.contact_since = now
        elif now - self.contact_since >= guidance.LAND_DETECT_S:
            ap.air.set_landed(on_water=False)
            ap.on_landed(False)

    # ------------------------------------------------------------------ water
    def fly_water(self, est: Estimate, now: float, dt: float) -> None:
        """AQUA_MANUAL (forces) / AQUA_DEPTH_HOLD (depth and heading) from the sticks."""
        ap = self.ap
        x, _y, z, r = self.values(now)
        water = ap.water
        sp = water.sp
        if water.phase != guidance.W_PILOT:
            water.pilot(est)
        if ap.mode == Mode.AQUA_MANUAL:
            sp.d_mode, sp.s_mode = D_FORCE, S_FORCE
            sp.heave_n = -(z - 500.0) / 500.0 * ap.p.heave_thrust_max_n
            sp.surge_n = x / 1000.0 * ap.surge_max
            sp.hd_mode = 1  # HD_MOMENT
            sp.yaw_nm = r / 1000.0 * ap.yaw_moment_max
            return
        s = ap.settings
        rate = (z - 500.0) / 500.0
        if abs(rate) < 0.1:
            rate = 0.0
        self.depth -= rate * (s.aqua_up if rate > 0 else s.aqua_dn) * dt
        limit = ap.params_si["AQUA_DEPTH_MAX"]
        if limit > 0.0:
            self.depth = min(self.depth, limit)
        self.depth = max(self.depth, 0.0)
        hold = water.surface_depth_m
        if self.depth < guidance.SURFACE_HOLD_DEPTH_M and hold is not None:
            sp.d_mode, sp.depth = D_DEPTH, hold  # it sinks here: hold the surface
        elif self.depth < guidance.SURFACE_HOLD_DEPTH_M:
            sp.d_mode, sp.heave_n = D_FORCE, 0.0
        else:
            sp.d_mode, sp.depth = D_DEPTH, self.depth
        self.heading = wrap_pi(self.heading + r / 1000.0 * AQUA_YAW_STICK_RAD_S * dt)
        sp.hd_mode, sp.heading = HD_HEADING, self.heading
        sp.s_mode, sp.surge_n = S_FORCE, x / 1000.0 * ap.surge_max
