"""The runtime controllers: the cascades of ``docs/control.md`` with the gains of
``control.design.design_gains``, in plain floats for speed (the autopilot runs at 400 Hz inside
a SITL that must keep 25x real time).

Air (``AerialController``), NED world, FRD body, SI units:

    position (P) -> velocity (PI, heading frame) -> roll/pitch (P) -> body rates (PID) -> τ
    altitude (P) -> climb rate (PI + hover feed-forward) -> collective T / (cos φ cos θ)
    heading (P, wrapped error) -> yaw rate (PI) -> τz
    (T, τ) -> rotor commands (``AirMixer``: ``control.mixer.mix_air``, the matrix inverted once)

``outer`` (position, velocity, altitude, heading; 50 Hz in the autopilot) sets the references
of ``inner`` (attitude, rates, climb rate and the mixer; every 400 Hz step). STABILIZE gives
roll/pitch angles and a collective directly; ALT_HOLD angles and a climb rate.

Water (``AquaticController``): depth (PID + the net-buoyancy feed-forward, + down; faded in
over the top 8 cm for a vehicle that floats, in full at every depth for one heavier than its
liquid, which is held near the surface by the heave thruster), heading
(PID on an unwrapped heading), surge speed (PI) -> (Z, X, N) -> thruster commands
(``mix_water``'s law, yaw before surge). AQUA_MANUAL passes forces straight to the mixer.
The mixer's output then goes through the battery power limit (``power_limit_w``, set by the
autopilot from the battery-2 monitor): when the thrusters' predicted electrical power
(``ThrusterPowerModel``) exceeds it, all three commands are scaled down together, so the
force's direction is kept and the NiMH never browns out (ArduSub's MOT_BAT_CURR_MAX limits its
thrusters' outputs the same way, from their predicted current).

``Pid`` is ``control.pid.pid_update``'s law exactly (two-degree-of-freedom PID, prefilter,
derivative on the filtered measurement, conditional integration, clamps) with its state kept in
the object instead of a new frozen dataclass per call; the tests check the two agree to the
last bit. Every loop is started at the current reference and measurement when it engages.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from firmware_sim.control.design import AutopilotGains, LoopGains
from firmware_sim.control.mixer import allocation_matrix, max_thrust, rear_arm
from firmware_sim.vehicle.params import VehicleParams
from world.geo import wrap_pi

if TYPE_CHECKING:
    from firmware_sim.estimation.estimator import Estimate


class Pid:
    """One loop of ``control.pid``'s PID with mutable state (see the module docstring)."""

    __slots__ = ("_a_d", "_a_r", "_dt", "b", "deriv", "ff", "integral", "kd", "ki", "kp",
                 "lim", "n", "omax", "omin", "prefilter", "r_lp", "y_lp", "z")

    def __init__(self, g: LoopGains) -> None:
        self.kp, self.ki, self.kd = float(g.kp), float(g.ki), float(g.kd)
        self.b, self.z, self.n = (float(g.reference_weight), float(g.reference_filter_rad_s),
                                  float(g.derivative_filter_rad_s))
        self.omin, self.omax = float(g.output_min), float(g.output_max)
        self.lim, self.ff = float(g.integrator_limit), float(g.feedforward)
        self.prefilter = self.b < 1.0 and self.z > 0.0
        self.deriv = bool(self.kd and self.n)
        self.integral = 0.0
        self.r_lp: float | None = None
        self.y_lp: float | None = None
        self._dt = -1.0
        self._a_r = self._a_d = 0.0

    def reset(self, reference: float | None = None, measurement: float | None = None,
              integral: float = 0.0) -> None:
        """Restart the loop at ``reference`` and ``measurement`` (None: at the first update's)."""
        self.integral = integral
        self.r_lp = reference
        self.y_lp = measurement

    def update(self, reference: float, measurement: float, dt: float,
               feedforward: float | None = None) -> float:
        """The command for this step (``pid_update`` with this object as its state)."""
        if dt != self._dt:
            self._dt = dt
            self._a_r = 1.0 - math.exp(-self.z * dt)
            self._a_d = 1.0 - math.exp(-self.n * dt)
        ff = self.ff if feedforward is None else feedforward
        r_f = reference
        if self.prefilter:
            r_lp = self.r_lp
            r_lp = reference if r_lp is None else r_lp + self._a_r * (reference - r_lp)
            self.r_lp = r_lp
            r_f = self.b * reference + (1.0 - self.b) * r_lp
        derivative = 0.0
        if self.deriv:
            prev = self.y_lp
            if prev is None:
                prev = measurement
            y_lp = prev + self._a_d * (measurement - prev)
            derivative = (y_lp - prev) / dt
            self.y_lp = y_lp
        error = r_f - measurement
        fixed = ff + self.kp * error - self.kd * derivative
        integral = self.integral
        if self.ki:
            lim = self.lim
            cand = integral + self.ki * error * dt
            if cand > lim:
                cand = lim
            elif cand < -lim:
                cand = -lim
            out = fixed + cand
            if not ((out > self.omax and cand > integral) or
                    (out < self.omin and cand < integral)):
                integral = cand
                self.integral = cand
        cmd = fixed + integral
        if cmd > self.omax:
            return self.omax
        if cmd < self.omin:
            return self.omin
        return cmd


class AirMixer:
    """``control.mixer.mix_air`` in floats, with the allocation matrix inverted once."""

    __slots__ = ("_c_rp", "_inv4k", "_span", "_wmax", "_yaw")

    def __init__(self, p: VehicleParams) -> None:
        minv = np.linalg.inv(allocation_matrix(p))
        self._c_rp = tuple((float(minv[i, 1]), float(minv[i, 2])) for i in range(4))
        self._yaw = tuple(float(minv[i, 3]) for i in range(4))
        self._span = float(p.rotor_speed_max_rad_s) ** 2
        self._inv4k = 1.0 / (4.0 * float(p.lift_constant))
        self._wmax = float(p.rotor_speed_max_rad_s)

    def mix(self, thrust_n: float, tx: float, ty: float, tz: float
            ) -> tuple[float, float, float, float]:
        """Rotor commands (0..1) for collective T (N) and body torque (N m); see mix_air."""
        span = self._span
        rp = [a * tx + b * ty for a, b in self._c_rp]
        lo, hi = min(rp), max(rp)
        spread = hi - lo
        if spread > span:
            s = span / spread
            rp = [v * s for v in rp]
        yaw = [c * tz for c in self._yaw]
        alpha = 1.0
        for i in range(4):
            yi, ri = yaw[i], rp[i]
            for j in range(4):
                dy = yi - yaw[j]
                if dy > 0.0:
                    a = (span - (ri - rp[j])) / dy
                    if a < alpha:
                        alpha = a
        if alpha < 0.0:
            alpha = 0.0
        diff = [rp[i] + alpha * yaw[i] for i in range(4)]
        dmin, dmax = min(diff), max(diff)
        col = thrust_n * self._inv4k
        if col < -dmin:
            col = -dmin
        if col > span - dmax:
            col = span - dmax
        wmax = self._wmax
        out = []
        for d in diff:
            w2 = col + d
            if w2 < 0.0:
                w2 = 0.0
            elif w2 > span:
                w2 = span
            out.append(math.sqrt(w2) / wmax)
        return out[0], out[1], out[2], out[3]


def mix_water_fast(heave_n: float, surge_n: float, yaw_nm: float, heave_max_n: float,
                   rear_max_n: float, arm_m: float) -> tuple[float, float, float]:
    """``control.mixer.mix_water`` in floats: (heave, rear left, rear right) in -1..1."""
    diff = yaw_nm / (2.0 * arm_m)
    diff = min(max(diff, -rear_max_n), rear_max_n)
    head = rear_max_n - abs(diff)
    common = min(max(surge_n / 2.0, -head), head)
    heave = min(max(heave_n / heave_max_n, -1.0), 1.0)
    return heave, (common + diff) / rear_max_n, (common - diff) / rear_max_n


# --- air ------------------------------------------------------------------------------------

H_POS = 0  # position reference with velocity feed-forward
H_VEL = 1  # velocity reference only
H_ANGLE = 2  # roll and pitch angles given (STABILIZE, ALT_HOLD)
V_ALT = 0  # altitude reference with climb feed-forward
V_RATE = 1  # climb rate given
V_THRUST = 2  # collective given (STABILIZE)
Y_ANGLE = 0
Y_RATE = 1


class AirSetpoint:
    """What the aerial cascade is asked to do (set by the navigation, read by ``outer``).

    NED metres and m/s; altitude above home (m, + up); climb (m/s, + up); angles rad."""

    __slots__ = ("alt", "climb", "e", "h_mode", "max_climb", "max_descent", "max_speed", "n",
                 "pitch", "relax", "roll", "thrust", "tilt_max", "v_mode", "ve", "vn", "y_mode",
                 "yaw", "yaw_rate")

    def __init__(self) -> None:
        self.h_mode = H_POS
        self.n = self.e = self.vn = self.ve = 0.0
        self.roll = self.pitch = 0.0
        self.v_mode = V_ALT
        self.alt = self.climb = self.thrust = 0.0
        self.y_mode = Y_ANGLE
        self.yaw = self.yaw_rate = 0.0
        self.max_speed = 3.0
        self.max_climb = 1.5
        self.max_descent = 1.5
        self.tilt_max = math.radians(25.0)
        self.relax = False  # on the ground: attitude level, integrators held at zero


class AerialController:
    """The aerial cascade (module docstring)."""

    def __init__(self, gains: AutopilotGains, p: VehicleParams) -> None:
        g = gains
        self.gains = g
        self.roll_rate = Pid(g.roll_rate)
        self.pitch_rate = Pid(g.pitch_rate)
        self.yaw_rate = Pid(g.yaw_rate)
        self.climb_rate = Pid(g.climb_rate)
        self.vel_fwd = Pid(g.velocity_forward)
        self.vel_right = Pid(g.velocity_right)
        self.fwd_sign = float(g.velocity_forward.command_sign)
        self.right_sign = float(g.velocity_right.command_sign)
        self.kp_roll, self.kp_pitch = float(g.roll_angle.kp), float(g.pitch_angle.kp)
        self.kp_yaw = float(g.yaw_angle.kp)
        self.kp_pos = float(g.position_forward.kp)
        self.kp_pos_r = float(g.position_right.kp)
        self.kp_alt = float(g.altitude.kp)
        self.rate_rp_max = float(g.roll_angle.output_max)
        self.rate_yaw_max = float(g.yaw_angle.output_max)
        self.hover_n = float(g.hover_thrust_n)
        self.thrust_max = float(max_thrust(p))
        self.mixer = AirMixer(p)
        # references for inner
        self.roll_ref = self.pitch_ref = 0.0
        self.yaw_rate_ref = 0.0
        self.climb_ref = 0.0
        self.thrust_direct: float | None = None
        self.thrust_n = 0.0  # last collective commanded (N)
        self.engaged = False

    def engage(self, est: Estimate) -> None:
        """Start every loop at the current state (bumpless)."""
        p, q, r = est.rates_body_rad_s
        self.roll_rate.reset(p, p)
        self.pitch_rate.reset(q, q)
        self.yaw_rate.reset(r, r)
        climb = -est.velocity_ned_m_s[2]
        self.climb_rate.reset(climb, climb)
        self._reset_velocity(est)
        self.roll_ref = self.pitch_ref = self.yaw_rate_ref = 0.0
        self.climb_ref = climb
        self.engaged = True

    def _reset_velocity(self, est: Estimate) -> None:
        vn, ve, _ = est.velocity_ned_m_s
        psi = est.euler_rad[2]
        c, s = math.cos(psi), math.sin(psi)
        f, r = c * vn + s * ve, -s * vn + c * ve
        self.vel_fwd.reset(f, f)
        self.vel_right.reset(r, r)

    def disengage(self) -> None:
        self.engaged = False
        self.thrust_n = 0.0

    def outer(self, sp: AirSetpoint, est: Estimate, dt: float) -> None:
        """Position, velocity, altitude and heading loops: the references of ``inner``."""
        psi = est.euler_rad[2]
        tilt = sp.tilt_max
        if sp.relax:
            self._reset_velocity(est)
            self.roll_ref = self.pitch_ref = 0.0
        elif sp.h_mode == H_ANGLE:
            self._reset_velocity(est)
            self.roll_ref = min(max(sp.roll, -tilt), tilt)
            self.pitch_ref = min(max(sp.pitch, -tilt), tilt)
        else:
            vn_ref, ve_ref = sp.vn, sp.ve
            pn, pe, _ = est.position_ned_m
            if sp.h_mode == H_POS:
                vn_ref += self.kp_pos * (sp.n - pn)
                ve_ref += self.kp_pos_r * (sp.e - pe)
            speed = math.hypot(vn_ref, ve_ref)
            limit = sp.max_speed
            if speed > limit > 0.0:
                k = limit / speed
                vn_ref *= k
                ve_ref *= k
            vn, ve, _ = est.velocity_ned_m_s
            c, s = math.cos(psi), math.sin(psi)
            u_f = self.vel_fwd.update(c * vn_ref + s * ve_ref, c * vn + s * ve, dt)
            u_r = self.vel_right.update(-s * vn_ref + c * ve_ref, -s * vn + c * ve, dt)
            self.pitch_ref = min(max(self.fwd_sign * u_f, -tilt), tilt)
            self.roll_ref = min(max(self.right_sign * u_r, -tilt), tilt)
        if sp.v_mode == V_THRUST:
            self.thrust_direct = sp.thrust
        else:
            self.thrust_direct = None
            if sp.v_mode == V_ALT:
                climb = sp.climb + self.kp_alt * (sp.alt - est.altitude_m)
            else:
                climb = sp.climb
            self.climb_ref = min(max(climb, -sp.max_descent), sp.max_climb)
        rate = self.kp_yaw * wrap_pi(sp.yaw - psi) if sp.y_mode == Y_ANGLE else sp.yaw_rate
        lim = self.rate_yaw_max
        self.yaw_rate_ref = min(max(rate, -lim), lim)
        if sp.relax:
            self.roll_rate.integral = 0.0
            self.pitch_rate.integral = 0.0
            self.yaw_rate.integral = 0.0

    def inner(self, est: Estimate, dt: float) -> tuple[float, float, float, float]:
        """Attitude, rates, climb rate and the mixer: the four rotor commands (0..1)."""
        phi, theta, _ = est.euler_rad
        p, q, r = est.rates_body_rad_s
        lim = self.rate_rp_max
        p_ref = min(max(self.kp_roll * (self.roll_ref - phi), -lim), lim)
        q_ref = min(max(self.kp_pitch * (self.pitch_ref - theta), -lim), lim)
        tx = self.roll_rate.update(p_ref, p, dt)
        ty = self.pitch_rate.update(q_ref, q, dt)
        tz = self.yaw_rate.update(self.yaw_rate_ref, r, dt)
        cos_tilt = math.cos(phi) * math.cos(theta)
        if cos_tilt < 0.5:
            cos_tilt = 0.5
        if self.thrust_direct is not None:
            collective = self.thrust_direct
        else:
            collective = self.climb_rate.update(self.climb_ref, -est.velocity_ned_m_s[2], dt,
                                                self.hover_n)
        thrust = min(collective / cos_tilt, self.thrust_max)
        self.thrust_n = thrust
        return self.mixer.mix(thrust, tx, ty, tz)


# --- water ----------------------------------------------------------------------------------

D_DEPTH = 0  # hold depth_ref with the depth PID
D_FORCE = 1  # heave force given (AQUA_MANUAL, surfacing near the top)
HD_HEADING = 0
HD_MOMENT = 1
S_SPEED = 0
S_FORCE = 1
SUBMERGED_FF_DEPTH_M = 0.08  # full buoyancy feed-forward below this centre-of-mass depth


class WaterSetpoint:
    """What the aquatic controller is asked to do. Depth m (+ down), heading rad, speed m/s,
    forces N (heave + down, surge + forward), yaw moment N m (+ nose right)."""

    __slots__ = (
        "d_mode",
        "depth",
        "hd_mode",
        "heading",
        "heave_n",
        "s_mode",
        "speed",
        "surge_n",
        "yaw_nm",
    )

    def __init__(self) -> None:
        self.d_mode = D_FORCE
        self.depth = 0.0
        self.heave_n = 0.0
        self.hd_mode = HD_MOMENT
        self.heading = 0.0
        self.yaw_nm = 0.0
        self.s_mode = S_FORCE
        self.speed = 0.0
        self.surge_n = 0.0


class ThrusterPowerModel:
    """The electrical power the three aquatic thrusters draw for given commands (W).

    The autopilot's model of its own thrusters, as a thrust stand would give it: thrust is
    linear in the command (heave_thrust_max_n, rear_thrust_max_n at +-1) and the shaft power of
    a thruster in the fluid is momentum theory's |T|^1.5 / sqrt(2 rho A), divided by the
    thrusters' efficiency: P = sum c_i |u_i|^1.5. Fully wet thrusters are assumed (at the
    surface a thruster half out of the water draws less: the limit is then conservative).
    """

    __slots__ = ("c_heave", "c_rear")

    def __init__(self, p: VehicleParams, density_kg_m3: float) -> None:
        area = math.pi * p.thruster_prop_diameter_m ** 2 / 4.0
        k = 1.0 / (math.sqrt(2.0 * density_kg_m3 * area) * p.thruster_efficiency)
        self.c_heave = k * p.heave_thrust_max_n ** 1.5
        self.c_rear = k * p.rear_thrust_max_n ** 1.5

    def power_w(self, heave: float, left: float, right: float) -> float:
        """Predicted electrical power (W) of the commands (each -1..1)."""
        # float ** float is typed Any (a negative base gives a complex); these bases are not.
        return float(self.c_heave * abs(heave) ** 1.5
                     + self.c_rear * (abs(left) ** 1.5 + abs(right) ** 1.5))

    def scale_to(self, out: tuple[float, float, float], limit_w: float
                 ) -> tuple[tuple[float, float, float], float]:
        """The commands scaled by one factor s <= 1 so their power is at most ``limit_w``
        (P(s u) = s^1.5 P(u)), and s."""
        power = self.power_w(*out)
        if power <= limit_w:
            return out, 1.0
        s = (limit_w / power) ** (2.0 / 3.0) if limit_w > 0.0 else 0.0
        return (out[0] * s, out[1] * s, out[2] * s), s


class AquaticController:
    """Depth, heading and surge loops, the aquatic mixer and the battery power limit (module
    docstring)."""

    def __init__(self, gains: AutopilotGains, p: VehicleParams, neutral_heave_n: float,
                 density_kg_m3: float = 1000.0) -> None:
        self.depth = Pid(gains.depth)
        self.heading = Pid(gains.heading)
        self.surge = Pid(gains.surge)
        self.neutral_n = float(neutral_heave_n)
        self.heave_max = float(p.heave_thrust_max_n)
        self.rear_max = float(p.rear_thrust_max_n)
        self.arm = float(rear_arm(p))
        self._psi_last = 0.0
        self._psi_unw = 0.0
        self._modes = (-1, -1, -1)
        self.output = (0.0, 0.0, 0.0)
        self.power_model = ThrusterPowerModel(p, density_kg_m3)
        self.power_limit_w = math.inf  # the thrusters' electrical power limit (W)
        self.power_scale = 1.0  # the last step's scale factor (1: not limited)
        # Heavier than the liquid: the fully submerged feed-forward at every depth. Near the
        # surface, where such a vehicle is held, the buoyancy of the hull's immersed part
        # falls steeply as it rises: a feed-forward cancelling it exactly would also cancel
        # that restoring stiffness (and the depth estimate's error would drive it); the
        # integrator trims the few tenths of a newton left.
        self.sinks = self.neutral_n < 0.0

    def engage(self, est: Estimate) -> None:
        self._psi_last = self._psi_unw = est.euler_rad[2]
        self._modes = (-1, -1, -1)

    def step(self, sp: WaterSetpoint, est: Estimate, dt: float) -> tuple[float, float, float]:
        """Thruster commands (heave, rear left, rear right), each -1..1."""
        psi = est.euler_rad[2]
        self._psi_unw += wrap_pi(psi - self._psi_last)
        self._psi_last = psi
        depth = est.depth_m
        vn, ve, _ = est.velocity_ned_m_s
        c, s = math.cos(psi), math.sin(psi)
        u = c * vn + s * ve
        modes = (sp.d_mode, sp.hd_mode, sp.s_mode)
        if modes != self._modes:  # a loop engages: start it where the vehicle is
            old = self._modes
            if sp.d_mode == D_DEPTH and old[0] != D_DEPTH:
                self.depth.reset(depth, depth)
            if sp.hd_mode == HD_HEADING and old[1] != HD_HEADING:
                self.heading.reset(self._psi_unw, self._psi_unw)
            if sp.s_mode == S_SPEED and old[2] != S_SPEED:
                self.surge.reset(u, u)
            self._modes = modes
        if sp.d_mode == D_DEPTH:
            if self.sinks:
                ff = self.neutral_n
            else:
                frac = depth / SUBMERGED_FF_DEPTH_M
                ff = self.neutral_n * (1.0 if frac > 1.0 else (frac if frac > 0.0 else 0.0))
            heave = self.depth.update(sp.depth, depth, dt, ff)
        else:
            heave = sp.heave_n
        if sp.hd_mode == HD_HEADING:
            yaw = self.heading.update(self._psi_unw + wrap_pi(sp.heading - psi),
                                      self._psi_unw, dt)
        else:
            yaw = sp.yaw_nm
        surge = self.surge.update(sp.speed, u, dt) if sp.s_mode == S_SPEED else sp.surge_n
        out = mix_water_fast(heave, surge, yaw, self.heave_max, self.rear_max, self.arm)
        if self.power_limit_w < math.inf:
            out, self.power_scale = self.power_model.scale_to(out, self.power_limit_w)
        else:
            self.power_scale = 1.0
        self.output = out
        return out
