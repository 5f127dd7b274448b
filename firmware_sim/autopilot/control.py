"""The runtime controllers: the cascades of ``docs/control.md`` with the gains of
``control.design.design_gains``. The 400 Hz laws are the compiled kernels of
``firmware_sim.fastloop.control`` (the autopilot runs at 400 Hz inside a SITL that must keep
25x real time, and the fused fast loop calls the same kernels from compiled code); these
classes hold their state and constants in the kernels' float64 arrays (``state``, ``consts``,
``WaterSetpoint.array``; layouts in ``fastloop.control``) and show the entries as attributes.
The arrays are allocated once: write into them, never rebind them (the PIDs and the mixer
hold views of them).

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
derivative on the filtered measurement, conditional integration, clamps: the kernel
``fastloop.control.pid_update``) with its state kept in an array instead of a new frozen
dataclass per call; the tests check the two agree to the last bit. Every loop is started at
the current reference and measurement when it engages.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Generic, TypeVar, overload

import numpy as np

from firmware_sim.control.design import AutopilotGains, LoopGains
from firmware_sim.control.mixer import allocation_matrix, max_thrust, rear_arm
from firmware_sim.fastloop.control import (
    A_CLIMB_RATE,
    A_CLIMB_REF,
    A_PITCH_RATE,
    A_PITCH_REF,
    A_ROLL_RATE,
    A_ROLL_REF,
    A_THRUST_DIRECT,
    A_THRUST_N,
    A_VEL_FWD,
    A_VEL_RIGHT,
    A_YAW_RATE,
    A_YAW_RATE_REF,
    AIR_CONSTS_SIZE,
    AIR_STATE_SIZE,
    G_B,
    G_DERIV,
    G_FF,
    G_KD,
    G_KI,
    G_KP,
    G_LIM,
    G_N,
    G_OMAX,
    G_OMIN,
    G_PREFILTER,
    G_Z,
    KA_CLIMB_RATE,
    KA_HOVER_N,
    KA_KP_PITCH,
    KA_KP_ROLL,
    KA_MIXER,
    KA_PITCH_RATE,
    KA_RATE_RP_MAX,
    KA_ROLL_RATE,
    KA_THRUST_MAX,
    KA_VEL_FWD,
    KA_VEL_RIGHT,
    KA_YAW_RATE,
    KW_ARM,
    KW_DEPTH,
    KW_HEADING,
    KW_HEAVE_MAX,
    KW_NEUTRAL_N,
    KW_POWER,
    KW_REAR_MAX,
    KW_SINKS,
    KW_SURGE,
    MIX_INV4K,
    MIX_RP,
    MIX_SIZE,
    MIX_SPAN,
    MIX_WMAX,
    MIX_YAW,
    OUT_SIZE,
    PID_GAINS_SIZE,
    PID_INTEGRAL,
    PID_R_LP,
    PID_STATE_SIZE,
    PID_Y_LP,
    SETPOINT_SIZE,
    SP_D_MODE,
    SP_DEPTH,
    SP_HD_MODE,
    SP_HEADING,
    SP_HEAVE_N,
    SP_S_MODE,
    SP_SPEED,
    SP_SURGE_N,
    SP_YAW_NM,
    W_DEPTH,
    W_HEADING,
    W_MODES,
    W_OUTPUT,
    W_POWER_LIMIT,
    W_POWER_SCALE,
    W_PSI_LAST,
    W_PSI_UNW,
    W_SURGE,
    WATER_CONSTS_SIZE,
    WATER_STATE_SIZE,
    Array,
    air_inner,
    air_mix,
    pid_reset,
    pid_update,
    power_limited,
    thruster_power_w,
    water_step,
)
from firmware_sim.fastloop.control import D_DEPTH as D_DEPTH
from firmware_sim.fastloop.control import D_FORCE as D_FORCE
from firmware_sim.fastloop.control import HD_HEADING as HD_HEADING
from firmware_sim.fastloop.control import HD_MOMENT as HD_MOMENT
from firmware_sim.fastloop.control import S_FORCE as S_FORCE
from firmware_sim.fastloop.control import S_SPEED as S_SPEED
from firmware_sim.fastloop.control import SUBMERGED_FF_DEPTH_M as SUBMERGED_FF_DEPTH_M
from firmware_sim.fastloop.control import mix_water_fast as mix_water_fast
from firmware_sim.vehicle.params import VehicleParams
from world.geo import wrap_pi

if TYPE_CHECKING:
    from firmware_sim.estimation.estimator import Estimate

V = TypeVar("V")


class _Entry(Generic[V]):
    """An attribute kept at ``index`` of the owner's float64 array ``array`` (where the kernels
    read or write it); ``load`` and ``store`` convert between the attribute and the float."""

    __slots__ = ("array", "index")

    def __init__(self, array: str, index: int) -> None:
        self.array = array
        self.index = index

    def load(self, x: float) -> V:
        raise NotImplementedError

    def store(self, value: V) -> float:
        raise NotImplementedError

    @overload
    def __get__(self, obj: None, owner: type[Any] | None = None) -> _Entry[V]: ...

    @overload
    def __get__(self, obj: object, owner: type[Any] | None = None) -> V: ...

    def __get__(self, obj: object | None, owner: type[Any] | None = None) -> V | _Entry[V]:
        if obj is None:
            return self
        return self.load(float(getattr(obj, self.array)[self.index]))

    def __set__(self, obj: object, value: V) -> None:
        getattr(obj, self.array)[self.index] = self.store(value)


class _Float(_Entry[float]):
    def load(self, x: float) -> float:
        return x

    def store(self, value: float) -> float:
        return value


class _Optional(_Entry["float | None"]):
    """None is NaN in the array."""

    def load(self, x: float) -> float | None:
        return None if math.isnan(x) else x

    def store(self, value: float | None) -> float:
        return math.nan if value is None else value


class _Flag(_Entry[bool]):
    def load(self, x: float) -> bool:
        return x != 0.0

    def store(self, value: bool) -> float:
        return 1.0 if value else 0.0


class _Mode(_Entry[int]):
    def load(self, x: float) -> int:
        return int(x)

    def store(self, value: int) -> float:
        return float(value)


def _none_nan(x: float | None) -> float:
    return math.nan if x is None else x


class Pid:
    """One loop of ``control.pid``'s PID with mutable state (see the module docstring): its
    state at ``state[off:off + PID_STATE_SIZE]`` and its gains at
    ``consts[goff:goff + PID_GAINS_SIZE]`` (its own small arrays unless given a controller's)."""

    __slots__ = ("_g", "_s", "consts", "goff", "off", "state")

    kp = _Float("_g", G_KP)
    ki = _Float("_g", G_KI)
    kd = _Float("_g", G_KD)
    b = _Float("_g", G_B)
    z = _Float("_g", G_Z)
    n = _Float("_g", G_N)
    omin = _Float("_g", G_OMIN)
    omax = _Float("_g", G_OMAX)
    lim = _Float("_g", G_LIM)
    ff = _Float("_g", G_FF)
    prefilter = _Flag("_g", G_PREFILTER)
    deriv = _Flag("_g", G_DERIV)
    integral = _Float("_s", PID_INTEGRAL)
    r_lp = _Optional("_s", PID_R_LP)
    y_lp = _Optional("_s", PID_Y_LP)

    def __init__(self, g: LoopGains, state: Array | None = None, off: int = 0,
                 consts: Array | None = None, goff: int = 0) -> None:
        self.state = np.zeros(PID_STATE_SIZE) if state is None else state
        self.off = off
        self.consts = np.zeros(PID_GAINS_SIZE) if consts is None else consts
        self.goff = goff
        self._s = self.state[off:off + PID_STATE_SIZE]
        self._g = self.consts[goff:goff + PID_GAINS_SIZE]
        self.kp, self.ki, self.kd = float(g.kp), float(g.ki), float(g.kd)
        self.b, self.z, self.n = (float(g.reference_weight), float(g.reference_filter_rad_s),
                                  float(g.derivative_filter_rad_s))
        self.omin, self.omax = float(g.output_min), float(g.output_max)
        self.lim, self.ff = float(g.integrator_limit), float(g.feedforward)
        self.prefilter = self.b < 1.0 and self.z > 0.0
        self.deriv = bool(self.kd and self.n)
        self._s[:] = (0.0, math.nan, math.nan, -1.0, 0.0, 0.0)

    def reset(self, reference: float | None = None, measurement: float | None = None,
              integral: float = 0.0) -> None:
        """Restart the loop at ``reference`` and ``measurement`` (None: at the first update's)."""
        pid_reset(self.state, self.off, _none_nan(reference), _none_nan(measurement), integral)

    def update(self, reference: float, measurement: float, dt: float,
               feedforward: float | None = None) -> float:
        """The command for this step (``pid_update`` with this object as its state)."""
        return pid_update(self.state, self.off, self.consts, self.goff, reference, measurement,
                          dt, math.nan if feedforward is None else feedforward)


class AirMixer:
    """``control.mixer.mix_air`` (the kernel ``air_mix``), with the allocation matrix inverted
    once; its constants at ``consts[off:off + MIX_SIZE]``."""

    __slots__ = ("consts", "off")

    def __init__(self, p: VehicleParams, consts: Array | None = None, off: int = 0) -> None:
        self.consts = np.zeros(MIX_SIZE) if consts is None else consts
        self.off = off
        m = self.consts[off:off + MIX_SIZE]
        minv = np.linalg.inv(allocation_matrix(p))
        for i in range(4):
            m[MIX_RP + 2 * i] = float(minv[i, 1])
            m[MIX_RP + 2 * i + 1] = float(minv[i, 2])
            m[MIX_YAW + i] = float(minv[i, 3])
        m[MIX_SPAN] = float(p.rotor_speed_max_rad_s) ** 2
        m[MIX_INV4K] = 1.0 / (4.0 * float(p.lift_constant))
        m[MIX_WMAX] = float(p.rotor_speed_max_rad_s)

    def mix(self, thrust_n: float, tx: float, ty: float, tz: float
            ) -> tuple[float, float, float, float]:
        """Rotor commands (0..1) for collective T (N) and body torque (N m); see mix_air."""
        return air_mix(self.consts, self.off, thrust_n, tx, ty, tz)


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
    """The aerial cascade (module docstring). ``state`` (``fastloop.control.A_*``) holds the
    inner loops' references, the last collective and the six PIDs' states; ``consts``
    (``KA_*``) the PIDs' gains, the inner loops' constants and the mixer's; ``out`` the last
    vehicle input ``inner`` computed."""

    kp_roll = _Float("consts", KA_KP_ROLL)  # 1/s
    kp_pitch = _Float("consts", KA_KP_PITCH)
    rate_rp_max = _Float("consts", KA_RATE_RP_MAX)  # rad/s
    hover_n = _Float("consts", KA_HOVER_N)
    thrust_max = _Float("consts", KA_THRUST_MAX)
    roll_ref = _Float("state", A_ROLL_REF)  # rad
    pitch_ref = _Float("state", A_PITCH_REF)
    yaw_rate_ref = _Float("state", A_YAW_RATE_REF)  # rad/s
    climb_ref = _Float("state", A_CLIMB_REF)  # m/s, + up
    thrust_direct = _Optional("state", A_THRUST_DIRECT)  # N
    thrust_n = _Float("state", A_THRUST_N)  # last collective commanded (N)

    def __init__(self, gains: AutopilotGains, p: VehicleParams) -> None:
        g = gains
        self.gains = g
        self.state: Array = np.zeros(AIR_STATE_SIZE)
        self.consts: Array = np.zeros(AIR_CONSTS_SIZE)
        self.out: Array = np.zeros(OUT_SIZE)
        s, k = self.state, self.consts
        self.roll_rate = Pid(g.roll_rate, s, A_ROLL_RATE, k, KA_ROLL_RATE)
        self.pitch_rate = Pid(g.pitch_rate, s, A_PITCH_RATE, k, KA_PITCH_RATE)
        self.yaw_rate = Pid(g.yaw_rate, s, A_YAW_RATE, k, KA_YAW_RATE)
        self.climb_rate = Pid(g.climb_rate, s, A_CLIMB_RATE, k, KA_CLIMB_RATE)
        self.vel_fwd = Pid(g.velocity_forward, s, A_VEL_FWD, k, KA_VEL_FWD)
        self.vel_right = Pid(g.velocity_right, s, A_VEL_RIGHT, k, KA_VEL_RIGHT)
        # The outer loops' constants stay Python floats: ``outer`` runs in Python.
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
        self.mixer = AirMixer(p, k, KA_MIXER)
        # references for inner
        self.roll_ref = self.pitch_ref = 0.0
        self.yaw_rate_ref = 0.0
        self.climb_ref = 0.0
        self.thrust_direct = None
        self.thrust_n = 0.0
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
        out = self.out
        air_inner(self.state, self.consts, phi, theta, p, q, r, -est.velocity_ned_m_s[2], dt,
                  out)
        u1, u2, u3, u4, _, _, _ = out.tolist()
        return u1, u2, u3, u4


# --- water ----------------------------------------------------------------------------------


class WaterSetpoint:
    """What the aquatic controller is asked to do. Depth m (+ down), heading rad, speed m/s,
    forces N (heave + down, surge + forward), yaw moment N m (+ nose right). Kept in ``array``
    (``fastloop.control.SP_*``), which ``water_step`` reads; the modes as floats there."""

    __slots__ = ("array",)

    d_mode = _Mode("array", SP_D_MODE)
    depth = _Float("array", SP_DEPTH)
    heave_n = _Float("array", SP_HEAVE_N)
    hd_mode = _Mode("array", SP_HD_MODE)
    heading = _Float("array", SP_HEADING)
    yaw_nm = _Float("array", SP_YAW_NM)
    s_mode = _Mode("array", SP_S_MODE)
    speed = _Float("array", SP_SPEED)
    surge_n = _Float("array", SP_SURGE_N)

    def __init__(self) -> None:
        self.array: Array = np.zeros(SETPOINT_SIZE)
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
    ``coeffs`` holds (c_heave, c_rear) (its own array unless given a controller's view).
    """

    __slots__ = ("coeffs",)

    c_heave = _Float("coeffs", 0)
    c_rear = _Float("coeffs", 1)

    def __init__(self, p: VehicleParams, density_kg_m3: float,
                 coeffs: Array | None = None) -> None:
        self.coeffs = np.zeros(2) if coeffs is None else coeffs
        area = math.pi * p.thruster_prop_diameter_m ** 2 / 4.0
        k = 1.0 / (math.sqrt(2.0 * density_kg_m3 * area) * p.thruster_efficiency)
        self.c_heave = k * p.heave_thrust_max_n ** 1.5
        self.c_rear = k * p.rear_thrust_max_n ** 1.5

    def power_w(self, heave: float, left: float, right: float) -> float:
        """Predicted electrical power (W) of the commands (each -1..1)."""
        return thruster_power_w(heave, left, right, self.c_heave, self.c_rear)

    def scale_to(self, out: tuple[float, float, float], limit_w: float
                 ) -> tuple[tuple[float, float, float], float]:
        """The commands scaled by one factor s <= 1 so their power is at most ``limit_w``
        (P(s u) = s^1.5 P(u)), and s."""
        h, left, right, s = power_limited(*out, self.c_heave, self.c_rear, limit_w)
        return (h, left, right), s


class AquaticController:
    """Depth, heading and surge loops, the aquatic mixer and the battery power limit (module
    docstring). ``state`` (``fastloop.control.W_*``) holds the unwrapped heading, the last
    modes, the power limit and scale, the last output and the three PIDs' states; ``consts``
    (``KW_*``) the PIDs' gains, the feed-forward, the mixer's and the power model's constants;
    ``out`` the last vehicle input ``step`` computed."""

    neutral_n = _Float("consts", KW_NEUTRAL_N)
    sinks = _Flag("consts", KW_SINKS)
    heave_max = _Float("consts", KW_HEAVE_MAX)
    rear_max = _Float("consts", KW_REAR_MAX)
    arm = _Float("consts", KW_ARM)
    _psi_last = _Float("state", W_PSI_LAST)
    _psi_unw = _Float("state", W_PSI_UNW)
    power_limit_w = _Float("state", W_POWER_LIMIT)  # the thrusters' electrical power limit (W)
    power_scale = _Float("state", W_POWER_SCALE)  # the last step's scale factor (1: not limited)

    def __init__(self, gains: AutopilotGains, p: VehicleParams, neutral_heave_n: float,
                 density_kg_m3: float = 1000.0) -> None:
        self.state: Array = np.zeros(WATER_STATE_SIZE)
        self.consts: Array = np.zeros(WATER_CONSTS_SIZE)
        self.out: Array = np.zeros(OUT_SIZE)
        s, k = self.state, self.consts
        self.depth = Pid(gains.depth, s, W_DEPTH, k, KW_DEPTH)
        self.heading = Pid(gains.heading, s, W_HEADING, k, KW_HEADING)
        self.surge = Pid(gains.surge, s, W_SURGE, k, KW_SURGE)
        self.neutral_n = float(neutral_heave_n)
        self.heave_max = float(p.heave_thrust_max_n)
        self.rear_max = float(p.rear_thrust_max_n)
        self.arm = float(rear_arm(p))
        self._psi_last = 0.0
        self._psi_unw = 0.0
        self._modes = (-1, -1, -1)
        self.output = (0.0, 0.0, 0.0)
        self.power_model = ThrusterPowerModel(p, density_kg_m3, k[KW_POWER:KW_POWER + 2])
        self.power_limit_w = math.inf
        self.power_scale = 1.0
        # Heavier than the liquid: the fully submerged feed-forward at every depth. Near the
        # surface, where such a vehicle is held, the buoyancy of the hull's immersed part
        # falls steeply as it rises: a feed-forward cancelling it exactly would also cancel
        # that restoring stiffness (and the depth estimate's error would drive it); the
        # integrator trims the few tenths of a newton left.
        self.sinks = self.neutral_n < 0.0

    @property
    def _modes(self) -> tuple[int, int, int]:
        """The last step's (d_mode, hd_mode, s_mode); -1: none yet."""
        d, hd, s = self.state[W_MODES:W_MODES + 3].tolist()
        return int(d), int(hd), int(s)

    @_modes.setter
    def _modes(self, modes: tuple[int, int, int]) -> None:
        self.state[W_MODES:W_MODES + 3] = modes

    @property
    def output(self) -> tuple[float, float, float]:
        """The last thruster commands (heave, rear left, rear right), each -1..1."""
        h, left, right = self.state[W_OUTPUT:W_OUTPUT + 3].tolist()
        return h, left, right

    @output.setter
    def output(self, value: tuple[float, float, float]) -> None:
        self.state[W_OUTPUT:W_OUTPUT + 3] = value

    def engage(self, est: Estimate) -> None:
        self._psi_last = self._psi_unw = est.euler_rad[2]
        self._modes = (-1, -1, -1)

    def step(self, sp: WaterSetpoint, est: Estimate, dt: float) -> tuple[float, float, float]:
        """Thruster commands (heave, rear left, rear right), each -1..1."""
        vn, ve, _ = est.velocity_ned_m_s
        out = self.out
        water_step(self.state, self.consts, sp.array, est.euler_rad[2], est.depth_m, vn, ve, dt,
                   out)
        _, _, _, _, h, left, right = out.tolist()
        return h, left, right
