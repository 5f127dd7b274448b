"""Navigation: the setpoints the controllers follow, phase by phase (takeoff, hold, track,
land, return; dive, swim, hold, surface). Runs at the autopilot's outer rate.

Air. A waypoint leg is a straight segment from the current reference (or the stopping point) to
the target, flown by a moving reference point: its progress f (0..1) accelerates at WPNAV_ACCEL,
cruises at WPNAV_SPEED horizontally (WPNAV_SPEED_UP / _DN vertically: whichever binds) and
brakes to stop at the end (v <= sqrt(2 a d)); the reference's velocity is the velocity
feed-forward of the position loop. The reference waits while the vehicle is more than a leash
(3 m horizontally, 1 m vertically) behind it. Takeoff is the same profile straight up, with the
attitude loops relaxed (level, integrators at zero) until 0.3 m above the start. Landing
descends at WPNAV_SPEED_DN down to LAND_ALT_LOW above home, then at LAND_SPEED, holding the
landing point; it ends on the ground (descending commanded, |vz| < 0.15 m/s, collective under
85 % of hover, for 1 s: ArduPilot's land detector) or on the water (the depth sensor wets:
splashdown, motors off, the vehicle floats). RTL climbs to max(RTL_ALT, current height), flies
home and lands there. GUIDED also flies SET_POSITION_TARGET's velocities: a velocity alone
(velocity and climb-rate loops) or a position moving at a velocity (the velocity its
feed-forward), each until ``vel_until``, then it holds (ArduCopter's GUID_TIMEOUT); and
headings: a yaw, a turn rate, or both (from that yaw at that rate), on top of any steered
phase. BRAKE (ArduCopter's) stops from whatever the vehicle is doing as hard as
ANGLE_MAX allows (horizontal velocity reference zero at once; the climb rate ramps to zero at
BRAKE_DECEL_Z_M_S2), heading held; where it comes to rest it holds.

Water. Depth targets are approached by a reference ramp (AQUA_SPEED_DN down, AQUA_SPEED_UP up)
that the depth PID follows; "at the surface" (depth 0) means the heave thruster off and the
vehicle floating on its buoyancy, unless the vehicle does not float in this liquid
(``WaterNav.surface_depth_m`` set, see ``surface_hold_depth_m``): then the depth PID holds it
at that depth, its hull's top just out of the liquid, on the heave thruster. Horizontally
the vehicle turns to the bearing of its target and swims at AQUA_SPEED scaled by
cos²(heading error) and by distance within 2 m; within 0.5 m it stops and holds its heading
(it has no sway thruster). Under water the horizontal position is
dead-reckoned (docs/design.md, Units and frames), so "arrived" is in the estimate's frame.
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import TYPE_CHECKING

from firmware_sim.autopilot.control import (
    D_DEPTH,
    D_FORCE,
    H_POS,
    H_VEL,
    HD_HEADING,
    HD_MOMENT,
    S_FORCE,
    S_SPEED,
    V_ALT,
    V_RATE,
    AirSetpoint,
    WaterSetpoint,
)
from world.geo import wrap_pi

if TYPE_CHECKING:
    from firmware_sim.estimation.estimator import Estimate

LEASH_H_M = 3.0
LEASH_V_M = 1.0
TAKEOFF_RELAX_M = 0.3
TAKEOFF_DONE_M = 0.2  # takeoff complete within this of the target height
WP_ALT_TOL_M = 0.5  # a waypoint counts as reached within this of its height
LAND_DETECT_S = 1.0
LAND_DETECT_SPEED_M_S = 0.15
LAND_DETECT_THRUST = 0.85  # of hover
SURFACE_HOLD_DEPTH_M = 0.1  # a depth target shallower than this means "float"
HOLD_FREEBOARD_M = 0.005  # a sinking vehicle held at the surface: its hull's top this far out
# Floating with the motors off yet sinking (deeper than this, going down faster, for this
# long): the vehicle does not float here after all. A floater's splashdown plunge is shallower
# and shorter.
SINK_DETECT_DEPTH_M = 0.12
SINK_DETECT_SPEED_M_S = 0.04
SINK_DETECT_S = 0.3
STOP_RADIUS_M = 0.5
# BRAKE: the horizontal velocity reference drops to zero at once, so the velocity loop tilts
# as far as ANGLE_MAX lets it (a softer reference, ArduCopter's 7.5 m/s/s, stopped 25 % farther
# here: this vehicle's tilt lags); the climb rate ramps to zero at ArduCopter's vertical rate.
BRAKE_DECEL_Z_M_S2 = 2.5
BRAKE_REST_M_S = 0.2  # slower than this: hold where it is
BRAKE_SETTLE_S = 4.0  # ... or this long after the brake began, whatever the speed
LOOKAHEAD_M = 1.0  # swimming a leg: steer for the point this far ahead on the leg's line
SLOW_RADIUS_M = 2.0


class NavSettings:
    """The navigation parameters in SI (the autopilot refreshes them from its ParamTable)."""

    __slots__ = ("accel", "aqua_dn", "aqua_speed", "aqua_up", "land_alt_low", "land_speed",
                 "speed", "speed_dn", "speed_up", "tilt_max")

    def __init__(self) -> None:
        self.speed, self.speed_up, self.speed_dn, self.accel = 3.0, 1.5, 1.0, 2.0
        self.land_speed, self.land_alt_low = 0.5, 2.0
        self.tilt_max = math.radians(25.0)
        self.aqua_speed, self.aqua_dn, self.aqua_up = 0.25, 0.2, 0.25


class Track:
    """A straight leg start -> end (north, east, altitude) flown by a moving reference.

    Its speed limits are read from the settings at every step, so a speed changed mid-leg
    (DO_CHANGE_SPEED) applies to the leg being flown, as ArduCopter's does: a leg begun at a
    crawl is not stuck at that crawl once a normal speed is set again."""

    __slots__ = ("d", "f", "fdot", "lh", "lv", "s", "start")

    def __init__(self, start: tuple[float, float, float], end: tuple[float, float, float],
                 s: NavSettings) -> None:
        self.start = start
        self.s = s
        self.d = (end[0] - start[0], end[1] - start[1], end[2] - start[2])
        self.lh = math.hypot(self.d[0], self.d[1])
        self.lv = abs(self.d[2])
        self.f = 0.0 if self.lh > 1e-6 or self.lv > 1e-6 else 1.0
        self.fdot = 0.0

    @property
    def f_max(self) -> float:
        """Cruise rate of progress (1/s): WPNAV_SPEED horizontally, _UP or _DN vertically,
        whichever binds."""
        s, rates = self.s, []
        if self.lh > 1e-6:
            rates.append(s.speed / self.lh)
        if self.lv > 1e-6:
            rates.append((s.speed_up if self.d[2] > 0.0 else s.speed_dn) / self.lv)
        return min(rates) if rates else 0.0

    @property
    def f_acc(self) -> float:
        """Acceleration of the progress (1/s²): WPNAV_ACCEL along the longer axis."""
        length = max(self.lh, self.lv)
        return self.s.accel / length if length > 1e-6 else 0.0

    @property
    def done(self) -> bool:
        return self.f >= 1.0

    @property
    def end(self) -> tuple[float, float, float]:
        s, d = self.start, self.d
        return s[0] + d[0], s[1] + d[1], s[2] + d[2]

    def step(self, dt: float, leashed: bool) -> None:
        if self.f >= 1.0:
            self.fdot = 0.0
            return
        a, f_max = self.f_acc, self.f_max
        target = 0.0 if leashed else min(f_max, math.sqrt(2.0 * a * (1.0 - self.f)))
        if self.fdot < target:
            self.fdot = min(target, self.fdot + a * dt)
        else:
            self.fdot = max(target, self.fdot - a * dt)
        if not leashed and self.fdot < 0.05 * f_max:
            self.fdot = 0.05 * f_max  # creep in at the very end
        self.f += self.fdot * dt
        if self.f >= 1.0:
            self.f, self.fdot = 1.0, 0.0

    def reference(self) -> tuple[float, float, float, float, float, float]:
        """(n, e, alt, vn, ve, climb) of the moving reference."""
        s, d, f, v = self.start, self.d, self.f, self.fdot
        return (s[0] + f * d[0], s[1] + f * d[1], s[2] + f * d[2], v * d[0], v * d[1],
                v * d[2])


class AirPhase(StrEnum):
    """What ``AirNav`` is flying. A StrEnum: each compares equal to its value ("hold"), which
    logs and scripts read."""

    IDLE = "idle"  # landed (ground or water), motors off
    TAKEOFF = "takeoff"
    HOLD = "hold"
    TRACK = "track"
    LAND = "land"  # approach (if far) then descend
    RTL = "rtl"  # RtlStage says where in the return it is
    VEL = "velocity"  # GUIDED: fly a velocity (SET_POSITION_TARGET_*, velocity only)
    POSVEL = "posvel"  # GUIDED: a position that moves at a velocity (both given)
    BRAKE = "brake"  # stopping (then HOLD where it stopped)


class RtlStage(StrEnum):
    """The stages of ``AirPhase.RTL``: climb to the return height, fly home, land there."""

    NONE = ""  # not returning
    CLIMB = "climb"
    RETURN = "return"
    LAND = "land"


# The phases as module-level names, which the code here reads: on Python 3.11 an Enum class
# attribute costs about 0.6 us to look up, a global a tenth of that, and the phases are
# compared many times per outer step.
A_IDLE, A_TAKEOFF, A_HOLD, A_TRACK = AirPhase.IDLE, AirPhase.TAKEOFF, AirPhase.HOLD, AirPhase.TRACK
A_LAND, A_RTL, A_VEL, A_POSVEL = AirPhase.LAND, AirPhase.RTL, AirPhase.VEL, AirPhase.POSVEL
A_BRAKE = AirPhase.BRAKE
# Phases that keep their heading target when another begins (no snap to the current heading).
_STEERED = (A_HOLD, A_TRACK, A_TAKEOFF, A_VEL, A_POSVEL)


def expired(now: float, until: float) -> bool:
    """A guided velocity or turn rate given until ``until`` (s) has run out at ``now``."""
    return now >= until


def braking(v0: float, decel: float, t: float) -> tuple[float, float]:
    """(distance, speed) after ``t`` s of braking from speed ``v0`` (signed) at ``decel``
    (> 0): both keep v0's sign, the speed ends at 0."""
    speed = abs(v0)
    stop_s = speed / decel
    tt = min(max(t, 0.0), stop_s)
    sign = 1.0 if v0 >= 0.0 else -1.0
    return sign * (speed * tt - 0.5 * decel * tt * tt), sign * (speed - decel * tt)


class AirNav:
    """The aerial phases (module docstring). ``update`` fills ``sp`` for the controller."""

    def __init__(self, settings: NavSettings, hover_thrust_n: float) -> None:
        self.s = settings
        self.hover_n = hover_thrust_n
        self.sp = AirSetpoint()
        self.phase: AirPhase = A_IDLE
        self.track: Track | None = None
        self.hold_point = (0.0, 0.0, 0.0)
        self.yaw = 0.0
        self.takeoff_start_alt = 0.0
        self.takeoff_target = 0.0
        self.land_point: tuple[float, float] | None = None
        self.land_descending = False
        self.rtl_stage: RtlStage = RtlStage.NONE
        self.rtl_home = (0.0, 0.0)
        self.rtl_alt = 0.0
        self._contact_since: float | None = None
        self.landed = True
        self.landed_on_water = False
        self.just_landed = False  # set by update for one call when a landing completes
        self.takeoff_done = False
        # GUIDED velocity (A_VEL, A_POSVEL): NED m/s, flown until ``vel_until``
        # (s), when the vehicle stops unless a new one came (ArduCopter's GUID_TIMEOUT).
        self.vel = (0.0, 0.0, 0.0)
        self.vel_until = -math.inf
        self.posvel_point = (0.0, 0.0, 0.0)
        # A GUIDED turn rate (rad/s) on top of any phase that steers, until
        # ``_yaw_rate_until`` (s).
        self._yaw_rate = 0.0
        self._yaw_rate_until = -math.inf
        # BRAKE: the altitude and climb rate when it began, the time since
        self.brake_alt0 = 0.0
        self.brake_climb0 = 0.0
        self.brake_t = 0.0

    # -- commands ---------------------------------------------------------------------------
    def _stop_turning(self) -> None:
        """Every new phase ends a GUIDED heading command (as ArduCopter's default yaw
        resumes); ``set_yaw`` and ``set_yaw_rate`` come after the motion they go with."""
        self._yaw_rate = 0.0

    def idle(self) -> None:
        self._stop_turning()
        self.phase = A_IDLE
        self.track = None

    def set_landed(self, on_water: bool) -> None:
        self._stop_turning()
        self.phase = A_IDLE
        self.landed = True
        self.landed_on_water = on_water
        self.track = None

    def takeoff(self, est: Estimate, alt_target: float) -> None:
        n, e, _ = est.position_ned_m
        alt = est.altitude_m
        self._stop_turning()
        self.phase = A_TAKEOFF
        self.landed = False
        self.landed_on_water = False
        self.takeoff_done = False
        self.yaw = est.euler_rad[2]
        self.takeoff_start_alt = alt
        self.takeoff_target = alt_target
        self.track = Track((n, e, alt), (n, e, alt_target), self.s)
        self.hold_point = (n, e, alt_target)

    def stopping_point(self, est: Estimate) -> tuple[float, float, float]:
        n, e, _ = est.position_ned_m
        vn, ve, vd = est.velocity_ned_m_s
        a = max(self.s.accel, 0.5)
        return (n + vn * abs(vn) / (2 * a), e + ve * abs(ve) / (2 * a),
                est.altitude_m - vd * abs(vd) / (2 * a))

    def _reference_now(self, est: Estimate) -> tuple[float, float, float]:
        """Where a new leg starts: the current reference if one is flying, else the stopping
        point."""
        if self.phase in (A_TRACK, A_TAKEOFF) and self.track is not None:
            n, e, alt, *_ = self.track.reference()
            return n, e, alt
        if self.phase == A_HOLD:
            return self.hold_point
        if self.phase == A_POSVEL:
            return self.posvel_point
        return self.stopping_point(est)

    def hold(self, est: Estimate, point: tuple[float, float, float] | None = None) -> None:
        if self.landed:
            self.idle()
            return
        self.hold_point = self.stopping_point(est) if point is None else point
        if self.phase not in _STEERED:
            self.yaw = est.euler_rad[2]
        self._stop_turning()
        self.phase = A_HOLD
        self.track = None

    def brake(self, est: Estimate) -> None:
        """Stop as hard as the tilt limit allows, heading held, then hold where it stopped
        (BRAKE); landed: motors off."""
        if self.landed:
            self.idle()
            return
        self.brake_alt0 = est.altitude_m
        self.brake_climb0 = -est.velocity_ned_m_s[2]
        self.brake_t = 0.0
        self.yaw = est.euler_rad[2]
        self.phase = A_BRAKE
        self.track = None

    def goto(self, est: Estimate, n: float, e: float, alt: float) -> None:
        start = self._reference_now(est)
        if self.phase not in _STEERED:
            self.yaw = est.euler_rad[2]
        self._stop_turning()
        self.track = Track(start, (n, e, alt), self.s)
        self.phase = A_TRACK

    def velocity(self, est: Estimate, vel_ned: tuple[float, float, float], until: float) -> None:
        """GUIDED: fly ``vel_ned`` (NED m/s) until ``until`` (s), then stop and hold."""
        if self.phase not in _STEERED:
            self.yaw = est.euler_rad[2]
        self._stop_turning()
        self.vel = vel_ned
        self.vel_until = until
        self.track = None
        self.phase = A_VEL

    def posvel(self, est: Estimate, point: tuple[float, float, float],
               vel_ned: tuple[float, float, float], until: float) -> None:
        """GUIDED: a position (north, east m; altitude above home m) that moves at ``vel_ned``
        (NED m/s), the velocity being the controller's feed-forward (ArduCopter's posvel
        target), until ``until`` (s); then it holds where the point got to."""
        if self.phase not in _STEERED:
            self.yaw = est.euler_rad[2]
        self._stop_turning()
        self.posvel_point = point
        self.vel = vel_ned
        self.vel_until = until
        self.track = None
        self.phase = A_POSVEL

    def set_yaw(self, yaw: float) -> None:
        """GUIDED: turn to ``yaw`` (rad from north, + clockwise), at the heading loop's rate."""
        self._stop_turning()
        self.yaw = wrap_pi(yaw)

    def set_yaw_rate(self, rate: float, until: float) -> None:
        """GUIDED: turn at ``rate`` (rad/s, + clockwise) from the heading target as it is
        (after ``set_yaw``: from that yaw, ArduCopter's angle-and-rate) until ``until`` (s)."""
        self._yaw_rate, self._yaw_rate_until = rate, until

    def land(self, est: Estimate, point: tuple[float, float] | None = None) -> None:
        if self.landed:
            self.idle()
            return
        if self.phase not in (*_STEERED, A_RTL):
            self.yaw = est.euler_rad[2]
        self._stop_turning()
        n, e, _ = est.position_ned_m
        if point is not None and math.hypot(point[0] - n, point[1] - e) > 1.0:
            self.track = Track(self._reference_now(est), (point[0], point[1], est.altitude_m),
                               self.s)
            self.land_descending = False
        else:
            sn, se, _ = self.stopping_point(est)
            point = (sn, se) if point is None else point
            self.track = None
            self.land_descending = True
        self.land_point = point
        self.phase = A_LAND
        self._contact_since = None
        self._descent = -est.velocity_ned_m_s[2]

    def rtl(self, est: Estimate, home: tuple[float, float], rtl_alt: float) -> None:
        if self.landed:
            self.idle()
            return
        alt = est.altitude_m
        self.rtl_home = home
        self.rtl_alt = max(rtl_alt, alt)
        if self.phase not in _STEERED:
            self.yaw = est.euler_rad[2]
        self._stop_turning()
        start = self._reference_now(est)
        self.phase = A_RTL
        if self.rtl_alt > alt + 0.5:
            self.rtl_stage = RtlStage.CLIMB
            self.track = Track(start, (start[0], start[1], self.rtl_alt), self.s)
        else:
            self.rtl_stage = RtlStage.RETURN
            self.track = Track(start, (home[0], home[1], max(start[2], self.rtl_alt - 0.5)),
                               self.s)

    # -- status -----------------------------------------------------------------------------
    @property
    def taking_off(self) -> bool:
        return self.phase == A_TAKEOFF

    @property
    def landing(self) -> bool:
        return (self.phase == A_LAND and self.land_descending) or \
            (self.phase == A_RTL and self.rtl_stage == RtlStage.LAND)

    def arrived(self, est: Estimate, radius_m: float) -> bool:
        """The leg's reference is at its end and the vehicle within ``radius_m`` of it (and
        WP_ALT_TOL_M of its height)."""
        if self.phase == A_HOLD:
            n, e, alt = self.hold_point
        elif self.phase == A_TRACK and self.track is not None and self.track.done:
            n, e, alt = self.track.end
        else:
            return False
        pn, pe, _ = est.position_ned_m
        return math.hypot(n - pn, e - pe) <= radius_m and abs(alt - est.altitude_m) <= \
            WP_ALT_TOL_M

    # -- the tick ---------------------------------------------------------------------------
    def update(self, est: Estimate, dt: float, now: float, thrust_n: float) -> None:
        sp = self.sp
        s = self.s
        self.just_landed = False
        sp.tilt_max = s.tilt_max
        sp.max_speed = min(3.0, max(1.0, 1.2 * s.speed))
        sp.max_climb = s.speed_up
        sp.max_descent = max(s.speed_dn, s.land_speed)
        sp.h_mode, sp.v_mode = H_POS, V_ALT
        sp.relax = False
        self._turn(dt, now)
        sp.yaw = self.yaw
        phase = self.phase
        if phase == A_IDLE:
            return
        if phase in (A_VEL, A_POSVEL) and expired(now, self.vel_until):
            # No new velocity in time: stop (ArduCopter's GUID_TIMEOUT), where the moving
            # point had got to or at the stopping point.
            self.hold(est, self.posvel_point if phase == A_POSVEL else None)
            phase = self.phase
        if phase == A_TAKEOFF:
            self._follow(est, dt)
            if est.altitude_m < self.takeoff_start_alt + TAKEOFF_RELAX_M:
                sp.relax = True
            if est.altitude_m >= self.takeoff_target - TAKEOFF_DONE_M:
                self.takeoff_done = True
                self.phase = A_HOLD
                self.track = None
            return
        if phase == A_HOLD:
            sp.n, sp.e, sp.alt = self.hold_point
            sp.vn = sp.ve = sp.climb = 0.0
            return
        if phase == A_TRACK:
            self._follow(est, dt)
            return
        if phase in (A_VEL, A_POSVEL):
            self._fly_velocity(est, dt, phase == A_POSVEL)
        if phase == A_BRAKE:
            self._brake(est, dt)
            return
        if phase == A_RTL:
            self._follow(est, dt)
            if self.rtl_stage == RtlStage.CLIMB and self.track is not None and self.track.done:
                start = self.track.end
                self.rtl_stage = RtlStage.RETURN
                self.track = Track(start, (self.rtl_home[0], self.rtl_home[1], start[2]), s)
            elif self.rtl_stage == RtlStage.RETURN and self.track is not None and self.track.done:
                n, e, _ = est.position_ned_m
                if math.hypot(self.rtl_home[0] - n, self.rtl_home[1] - e) < 2.0:
                    self.rtl_stage = RtlStage.LAND
                    self.land_point = self.rtl_home
                    self.track = None
                    self._contact_since = None
                    self._descent = -est.velocity_ned_m_s[2]
            if self.rtl_stage == RtlStage.LAND:
                self._descend(est, dt, now, thrust_n)
            return
        if phase == A_LAND:
            if not self.land_descending:
                self._follow(est, dt)
                if self.track is not None and self.track.done:
                    n, e, _ = est.position_ned_m
                    lp = self.land_point or (n, e)
                    if math.hypot(lp[0] - n, lp[1] - e) < 1.0:
                        self.land_descending = True
                        self.track = None
                        self._descent = -est.velocity_ned_m_s[2]
                return
            self._descend(est, dt, now, thrust_n)

    def _turn(self, dt: float, now: float) -> None:
        """A GUIDED turn rate moves the heading target (``yaw``) until it runs out."""
        if self._yaw_rate:
            if expired(now, self._yaw_rate_until):
                self._yaw_rate = 0.0
            else:
                self.yaw = wrap_pi(self.yaw + self._yaw_rate * dt)

    def _fly_velocity(self, est: Estimate, dt: float, with_point: bool) -> None:
        """A_VEL: the velocity alone (velocity and climb-rate loops); A_POSVEL:
        the moving point with the velocity as feed-forward. The speed limits are raised to what was
        asked (it was checked against the vehicle's limits), so it is flown, not capped."""
        sp = self.sp
        vn, ve, vd = self.vel
        sp.max_speed = max(sp.max_speed, math.hypot(vn, ve))
        sp.max_climb = max(sp.max_climb, -vd)
        sp.max_descent = max(sp.max_descent, vd)
        sp.vn, sp.ve, sp.climb = vn, ve, -vd
        if not with_point:
            sp.h_mode, sp.v_mode = H_VEL, V_RATE
            return
        n, e, alt = self.posvel_point
        n, e, alt = n + vn * dt, e + ve * dt, alt - vd * dt
        self.posvel_point = (n, e, alt)
        sp.n, sp.e, sp.alt = n, e, alt
    def _brake(self, est: Estimate, dt: float) -> None:
        """The stop: horizontal velocity reference zero (the velocity loop alone, so nothing
        pulls the vehicle back to a point it overran), the altitude on its stopping
        reference; at rest, A_HOLD where it is."""
        sp = self.sp
        self.brake_t += dt
        rise, climb = braking(self.brake_climb0, BRAKE_DECEL_Z_M_S2, self.brake_t)
        sp.h_mode = H_VEL
        sp.vn = sp.ve = 0.0
        sp.alt, sp.climb = self.brake_alt0 + rise, climb
        sp.max_climb = max(sp.max_climb, self.brake_climb0 + 0.5)  # never clip the ramp
        sp.max_descent = max(sp.max_descent, -self.brake_climb0 + 0.5)
        vn, ve, _ = est.velocity_ned_m_s
        if climb == 0.0 and (math.hypot(vn, ve) < BRAKE_REST_M_S or
                             self.brake_t > BRAKE_SETTLE_S):
            n, e, _ = est.position_ned_m
            self.hold_point = (n, e, sp.alt)
            self.phase = A_HOLD
            sp.h_mode, sp.n, sp.e = H_POS, n, e

    def _follow(self, est: Estimate, dt: float) -> None:
        sp = self.sp
        tr = self.track
        if tr is None:
            return
        n, e, alt, *_ = tr.reference()
        pn, pe, _ = est.position_ned_m
        leashed = (math.hypot(n - pn, e - pe) > LEASH_H_M or
                   abs(alt - est.altitude_m) > LEASH_V_M)
        tr.step(dt, leashed)
        sp.n, sp.e, sp.alt, sp.vn, sp.ve, sp.climb = tr.reference()

    def _descend(self, est: Estimate, dt: float, now: float, thrust_n: float) -> None:
        sp, s = self.sp, self.s
        lp = self.land_point
        if lp is not None:
            sp.n, sp.e = lp
        sp.vn = sp.ve = 0.0
        sp.v_mode = V_RATE
        target = -(s.speed_dn if est.altitude_m > s.land_alt_low else s.land_speed)
        step = s.accel * dt
        self._descent = min(max(target, self._descent - step), self._descent + step)
        sp.climb = self._descent
        if est.in_water:  # splashdown: motors off, float
            self.set_landed(on_water=True)
            self.just_landed = True
            return
        contact = (abs(est.velocity_ned_m_s[2]) < LAND_DETECT_SPEED_M_S and
                   thrust_n < LAND_DETECT_THRUST * self.hover_n)
        if contact:
            sp.relax = True
            if self._contact_since is None:
                self._contact_since = now
            elif now - self._contact_since >= LAND_DETECT_S:
                self.set_landed(on_water=False)
                self.just_landed = True
        else:
            self._contact_since = None


class WaterPhase(StrEnum):
    """What ``WaterNav`` is doing (a StrEnum, as ``AirPhase``)."""

    FLOAT = "float"  # thrusters off (or, where it sinks, the surface held on the heave)
    HOLD = "hold"
    GOTO = "goto"
    SURFACE = "surface"
    PILOT = "pilot"  # AQUA_DEPTH_HOLD / AQUA_MANUAL: set by the autopilot from the sticks


W_FLOAT, W_HOLD, W_GOTO = WaterPhase.FLOAT, WaterPhase.HOLD, WaterPhase.GOTO
W_SURFACE, W_PILOT = WaterPhase.SURFACE, WaterPhase.PILOT


def surface_hold_depth_m(hull_semi_z_m: float, buoyancy_centre_height_m: float) -> float:
    """The centre-of-mass depth (m) at which a vehicle that does not float in its liquid is
    held "at the surface": the hull's top ``HOLD_FREEBOARD_M`` out of the liquid, the least
    heave thrust that keeps it there with the GPS antenna and the rotors dry (the upright
    hull's top is ``hull_semi_z_m`` above its centre, which is ``buoyancy_centre_height_m``
    above the centre of mass). The default hull: 3.8 cm, within the medium estimator's
    SURFACE band (under 5 cm)."""
    return max(hull_semi_z_m + buoyancy_centre_height_m - HOLD_FREEBOARD_M, 0.0)


class WaterNav:
    """The aquatic phases (module docstring). ``update`` fills ``sp`` for the controller.

    ``surface_depth_m``: None for a vehicle that floats in its liquid ("at the surface" =
    heave thruster off); else the depth the depth PID holds instead of floating
    (W_FLOAT and every depth-0 target)."""

    def __init__(self, settings: NavSettings) -> None:
        self.s = settings
        self.sp = WaterSetpoint()
        self.surface_depth_m: float | None = None
        self.phase: WaterPhase = W_FLOAT
        self.target = (0.0, 0.0, 0.0)  # north, east, depth (m, + down)
        self.radius = 1.0
        self.given_speed: float | None = None  # a leg's own surge speed; None: AQUA_SPEED
        self.depth_cmd = 0.0  # the ramped depth reference
        self.leg_start = (0.0, 0.0)  # where the current leg's line starts (north, east)
        self.heading = 0.0
        self._stopped = True

    @property
    def speed(self) -> float:
        """The surge speed of the leg (m/s): its own, or AQUA_SPEED as it is now (a
        DO_CHANGE_SPEED mid-leg applies at once)."""
        return self.s.aqua_speed if self.given_speed is None else self.given_speed

    def float_(self) -> None:
        self.phase = W_FLOAT

    def _start(self, est: Estimate) -> None:
        if self.phase in (W_FLOAT, W_PILOT):
            self.depth_cmd = max(est.depth_m, 0.0)
            self.heading = est.euler_rad[2]
            self._stopped = True

    def goto(self, est: Estimate, n: float, e: float, depth: float, speed: float | None = None,
             radius: float = 1.0) -> None:
        pn, pe, _ = est.position_ned_m
        # The leg's line starts at the previous target, as ArduPilot's legs do (so a drift
        # before the leg is steered out of, not carried along it), else here.
        self.leg_start = (self.target[0], self.target[1]) if self.phase in (
            W_GOTO, W_HOLD) else (pn, pe)
        self._start(est)
        self.target = (n, e, max(depth, 0.0))
        self.radius = radius
        self.given_speed = speed
        self.phase = W_GOTO
        pn, pe, _ = est.position_ned_m
        self._stopped = math.hypot(n - pn, e - pe) < STOP_RADIUS_M

    def hold(self, est: Estimate, point: tuple[float, float, float] | None = None) -> None:
        self._start(est)
        if point is None:
            n, e, _ = est.position_ned_m
            depth = est.depth_m if est.depth_m > SURFACE_HOLD_DEPTH_M else 0.0
            if self.phase in (W_GOTO, W_HOLD):
                depth = self.target[2] if self.phase == W_HOLD else \
                    max(self.depth_cmd, 0.0)
            point = (n, e, depth)
        self.target = (point[0], point[1], max(point[2], 0.0))
        self.given_speed = None
        self.radius = 1.0
        self.phase = W_HOLD
        self._stopped = True

    def face(self, heading: float) -> None:
        """Turn to ``heading`` (rad) whenever stopped; a moving vehicle faces its track (it has
        no sway thruster)."""
        self.heading = heading

    def surface(self, est: Estimate) -> None:
        self._start(est)
        n, e, _ = est.position_ned_m
        self.target = (n, e, 0.0)
        self.phase = W_SURFACE

    def pilot(self, est: Estimate) -> None:
        self._start(est)
        self.phase = W_PILOT

    def arrived(self, est: Estimate, radius_m: float, depth_tol_m: float) -> bool:
        n, e, depth = self.target
        pn, pe, _ = est.position_ned_m
        if math.hypot(n - pn, e - pe) > radius_m:
            return False
        if depth <= 0.0:
            return est.depth_m < SURFACE_HOLD_DEPTH_M + depth_tol_m
        return abs(est.depth_m - depth) <= depth_tol_m

    def update(self, est: Estimate, dt: float) -> None:
        sp, s = self.sp, self.s
        phase = self.phase
        if phase == W_PILOT:
            return
        hold = self.surface_depth_m
        if phase == W_FLOAT:
            sp.hd_mode, sp.s_mode = HD_MOMENT, S_FORCE
            sp.yaw_nm = sp.surge_n = 0.0
            if hold is None:
                sp.d_mode, sp.heave_n = D_FORCE, 0.0
            else:  # it sinks here: the heave thruster holds it at the surface
                sp.d_mode, sp.depth = D_DEPTH, hold
                self.depth_cmd = hold
            return
        # depth: ramp the reference towards the target
        goal = self.target[2]
        if hold is not None and goal < hold:
            goal = hold  # "the surface" for a vehicle that does not float here
        d = self.depth_cmd
        d = min(goal, d + s.aqua_dn * dt) if goal > d else max(goal, d - s.aqua_up * dt)
        self.depth_cmd = d
        if hold is None and goal <= 0.0 and d < SURFACE_HOLD_DEPTH_M:
            sp.d_mode, sp.heave_n = D_FORCE, 0.0  # float up on the buoyancy
        else:
            sp.d_mode, sp.depth = D_DEPTH, d
        # horizontal
        sp.hd_mode = HD_HEADING
        if phase == W_SURFACE:
            sp.s_mode, sp.speed = S_SPEED, 0.0
            sp.heading = self.heading
            return
        n, e, _ = self.target
        pn, pe, _ = est.position_ned_m
        dist = math.hypot(n - pn, e - pe)
        go_radius = max(self.radius, 1.0) if phase == W_HOLD else STOP_RADIUS_M
        if self._stopped and dist > go_radius:
            self._stopped = False
        elif not self._stopped and dist < STOP_RADIUS_M:
            self._stopped = True
            self.heading = est.euler_rad[2]
        if self._stopped:
            sp.s_mode, sp.speed = S_SPEED, 0.0
            sp.heading = self.heading
            return
        an, ae = n, e
        if phase == W_GOTO and dist > LOOKAHEAD_M:
            # line of sight: steer for a point LOOKAHEAD_M ahead of the projection on the leg
            # (no sway thruster: this is how a cross-track error is taken out, which in a
            # 1.5 m pipe matters)
            sn, se = self.leg_start
            ln, le = n - sn, e - se
            length = math.hypot(ln, le)
            if length > LOOKAHEAD_M:
                t = ((pn - sn) * ln + (pe - se) * le) / length + LOOKAHEAD_M
                t = min(max(t, 0.0), length) / length
                an, ae = sn + t * ln, se + t * le
        bearing = math.atan2(ae - pe, an - pn)
        err = wrap_pi(bearing - est.euler_rad[2])
        c = math.cos(err)
        k = c * c if c > 0.0 else 0.0
        sp.s_mode = S_SPEED
        sp.speed = self.speed * k * min(1.0, dist / SLOW_RADIUS_M)
        sp.heading = bearing
        self.heading = bearing
