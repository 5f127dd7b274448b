"""The autopilot's 400 Hz control laws as kernels over flat float64 arrays: the one source of
the PID, the aerial inner loops and mixer, and the aquatic loops, mixer and power limit.

``firmware_sim.autopilot.control`` keeps the controllers' classes (their state and constants
live in the arrays below, their methods call these kernels) and the 50 Hz outer loops; the
fused fast loop (``fastloop.loop``) calls the same kernels from compiled code between two outer
ticks. The arithmetic is that of the former pure-Python controllers, operation for operation
and in the same order (numba without fastmath does IEEE arithmetic as CPython does, and takes
``exp``, ``cos``, ``sin``, ``sqrt`` and ``pow`` from the same libm), so the results
are the same to the last bit. Python's ``min``/``max`` are written out (``_pmin``, ``_pmax``):
their choice on ties (0.0 and -0.0) and NaN is part of that, and is then Python's by
construction rather than by how numba happens to implement its builtins.

Units and frames are the controllers': NED world, FRD body, SI units (m, m/s, rad, rad/s, N,
N m); rotor commands 0..1, thruster commands -1..1. None is NaN in the arrays; modes and flags
are stored as floats (a mode as its integer value, a flag as 1.0 or 0.0).

Array layouts (index constants, all offsets into float64 1-d arrays):

PID state, 6 floats at ``off`` (``PID_*``):
    integral, r_lp (the prefilter's low-pass; NaN: start at the next reference),
    y_lp (the low-passed measurement; NaN: start at the next measurement),
    dt (the step the two filter coefficients are for; -1: none yet), a_r, a_d
    (1 - exp(-z dt), 1 - exp(-n dt)).
PID gains, 12 floats at ``goff`` (``G_*``):
    kp, ki, kd, b (reference weight), z (reference filter, rad/s), n (derivative filter,
    rad/s), omin, omax, lim (integrator limit), ff (default feed-forward), prefilter (1.0 when
    b < 1 and z > 0), deriv (1.0 when kd and n are both non-zero).
Air mixer, 15 floats at ``moff`` (``MIX_*``): the inverted allocation matrix's roll and pitch
    columns (4 pairs: row i's (roll, pitch) at MIX_RP + 2 i), its yaw column (4), span
    (ω_max², rad²/s²), inv4k (1 / 4k), wmax (ω_max, rad/s).
Aerial controller: state ``C`` (``A_*``, AIR_STATE_SIZE) and constants ``K`` (``KA_*``,
    AIR_CONSTS_SIZE), below.
Aquatic controller: state ``C`` (``W_*``, WATER_STATE_SIZE), constants ``K`` (``KW_*``,
    WATER_CONSTS_SIZE), setpoint ``SP`` (``SP_*``, SETPOINT_SIZE), below.
Output ``out``: 7 floats, the vehicle's input vector (rotors 1-4, heave, rear left, rear
    right).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from firmware_sim.vehicle.kernels import kernel

Array = npt.NDArray[np.float64]

# --- PID ------------------------------------------------------------------------------------

PID_INTEGRAL = 0
PID_R_LP = 1
PID_Y_LP = 2
PID_DT = 3
PID_A_R = 4
PID_A_D = 5
PID_STATE_SIZE = 6

G_KP = 0
G_KI = 1
G_KD = 2
G_B = 3
G_Z = 4
G_N = 5
G_OMIN = 6
G_OMAX = 7
G_LIM = 8
G_FF = 9
G_PREFILTER = 10
G_DERIV = 11
PID_GAINS_SIZE = 12

# --- air mixer ------------------------------------------------------------------------------

MIX_RP = 0  # 8: (roll, pitch) coefficients of rotors 1-4
MIX_YAW = 8  # 4: yaw coefficients of rotors 1-4
MIX_SPAN = 12
MIX_INV4K = 13
MIX_WMAX = 14
MIX_SIZE = 15

# --- aerial controller ----------------------------------------------------------------------

# state C
A_THRUST_N = 0  # last collective commanded (N)
A_ROLL_REF = 1  # rad
A_PITCH_REF = 2  # rad
A_YAW_RATE_REF = 3  # rad/s
A_CLIMB_REF = 4  # m/s, + up
A_THRUST_DIRECT = 5  # N; NaN: the climb-rate loop gives the collective
A_ROLL_RATE = 6  # PID states (PID_STATE_SIZE each)
A_PITCH_RATE = 12
A_YAW_RATE = 18
A_CLIMB_RATE = 24
A_VEL_FWD = 30  # the outer loops' velocity PIDs (run by Python, kept here with the others)
A_VEL_RIGHT = 36
AIR_STATE_SIZE = 42

# constants K
KA_ROLL_RATE = 0  # PID gains (PID_GAINS_SIZE each)
KA_PITCH_RATE = 12
KA_YAW_RATE = 24
KA_CLIMB_RATE = 36
KA_VEL_FWD = 48
KA_VEL_RIGHT = 60
KA_KP_ROLL = 72  # roll angle P gain (1/s)
KA_KP_PITCH = 73
KA_RATE_RP_MAX = 74  # roll and pitch rate reference limit (rad/s)
KA_HOVER_N = 75  # climb-rate loop feed-forward (N)
KA_THRUST_MAX = 76  # N
KA_MIXER = 77  # the air mixer (MIX_SIZE)
AIR_CONSTS_SIZE = KA_MIXER + MIX_SIZE

# --- aquatic controller ---------------------------------------------------------------------

D_DEPTH = 0  # hold depth_ref with the depth PID
D_FORCE = 1  # heave force given (AQUA_MANUAL, surfacing near the top)
HD_HEADING = 0
HD_MOMENT = 1
S_SPEED = 0
S_FORCE = 1
SUBMERGED_FF_DEPTH_M = 0.08  # full buoyancy feed-forward below this centre-of-mass depth

# setpoint SP (``WaterSetpoint``)
SP_D_MODE = 0
SP_DEPTH = 1  # m, + down
SP_HEAVE_N = 2  # N, + down
SP_HD_MODE = 3
SP_HEADING = 4  # rad
SP_YAW_NM = 5  # N m, + nose right
SP_S_MODE = 6
SP_SPEED = 7  # m/s
SP_SURGE_N = 8  # N, + forward
SETPOINT_SIZE = 9

# state C
W_PSI_LAST = 0  # the last heading (rad)
W_PSI_UNW = 1  # the unwrapped heading (rad)
W_MODES = 2  # 3: the last step's d_mode, hd_mode, s_mode (-1: none yet)
W_POWER_LIMIT = 5  # the thrusters' electrical power limit (W; inf: none)
W_POWER_SCALE = 6  # the last step's power scale factor (1: not limited)
W_OUTPUT = 7  # 3: the last commands (heave, rear left, rear right)
W_DEPTH = 10  # PID states (PID_STATE_SIZE each)
W_HEADING = 16
W_SURGE = 22
WATER_STATE_SIZE = 28

# constants K
KW_DEPTH = 0  # PID gains (PID_GAINS_SIZE each)
KW_HEADING = 12
KW_SURGE = 24
KW_NEUTRAL_N = 36  # the net-buoyancy feed-forward (N, + down)
KW_SINKS = 37  # flag: heavier than the liquid (the feed-forward in full at every depth)
KW_HEAVE_MAX = 38  # N
KW_REAR_MAX = 39  # N
KW_ARM = 40  # the rear thrusters' lever arm (m)
KW_POWER = 41  # 2: the power model's c_heave, c_rear (W at full command)
WATER_CONSTS_SIZE = 43

OUT_SIZE = 7
TWO_PI = 2.0 * math.pi


# --- Python's min and max on two floats, and the clamp min(max(x, lo), hi) -------------------


@kernel
def _pmin(a: float, b: float) -> float:
    """``min(a, b)``: a unless b < a."""
    return b if b < a else a


@kernel
def _pmax(a: float, b: float) -> float:
    """``max(a, b)``: a unless b > a."""
    return b if b > a else a


@kernel
def _pclamp(x: float, lo: float, hi: float) -> float:
    """``min(max(x, lo), hi)``."""
    return _pmin(_pmax(x, lo), hi)


@kernel
def wrap_angle(angle: float) -> float:
    """``world.geo.wrap_pi`` compiled: the angle in (-π, π] (rad). A copy, tested equal to it
    to the bit: the Python callers of wrap_pi (guidance, missions, the ground station) must
    neither pay a kernel call nor load numba. ``np.fmod``: numba has no ``math.fmod``, and
    fmod is exact (its result is representable), so any correct one gives the same bits."""
    a: float = np.fmod(angle + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


# --- PID ------------------------------------------------------------------------------------


@kernel(aot="a1, i8, a1, i8, f8, f8, f8, f8 -> f8")
def pid_update(state: Array, off: int, gains: Array, goff: int, reference: float,
               measurement: float, dt: float, feedforward: float) -> float:
    """The command for this step of the PID with its state at ``state[off:]`` and gains at
    ``gains[goff:]`` (``control.pid.pid_update``'s law: two-degree-of-freedom PID, prefilter,
    derivative on the filtered measurement, conditional integration, clamps), updating the
    state. ``feedforward`` NaN: the gains' ff. Units are the loop's; dt in s."""
    if dt != state[off + PID_DT]:
        state[off + PID_DT] = dt
        state[off + PID_A_R] = 1.0 - math.exp(-gains[goff + G_Z] * dt)
        state[off + PID_A_D] = 1.0 - math.exp(-gains[goff + G_N] * dt)
    ff = gains[goff + G_FF] if math.isnan(feedforward) else feedforward
    r_f = reference
    if gains[goff + G_PREFILTER] != 0.0:
        r_lp = state[off + PID_R_LP]
        r_lp = reference if math.isnan(r_lp) else r_lp + state[off + PID_A_R] * (reference - r_lp)
        state[off + PID_R_LP] = r_lp
        b = gains[goff + G_B]
        r_f = b * reference + (1.0 - b) * r_lp
    derivative = 0.0
    if gains[goff + G_DERIV] != 0.0:
        prev = state[off + PID_Y_LP]
        if math.isnan(prev):
            prev = measurement
        y_lp = prev + state[off + PID_A_D] * (measurement - prev)
        derivative = (y_lp - prev) / dt
        state[off + PID_Y_LP] = y_lp
    error = r_f - measurement
    fixed: float = ff + gains[goff + G_KP] * error - gains[goff + G_KD] * derivative
    integral: float = state[off + PID_INTEGRAL]
    ki = gains[goff + G_KI]
    omax: float = gains[goff + G_OMAX]
    omin: float = gains[goff + G_OMIN]
    if ki != 0.0:
        lim = gains[goff + G_LIM]
        cand = integral + ki * error * dt
        if cand > lim:
            cand = lim
        elif cand < -lim:
            cand = -lim
        out = fixed + cand
        if not ((out > omax and cand > integral) or (out < omin and cand < integral)):
            integral = cand
            state[off + PID_INTEGRAL] = cand
    cmd = fixed + integral
    if cmd > omax:
        return omax
    if cmd < omin:
        return omin
    return cmd


@kernel(aot="a1, i8, f8, f8, f8 -> none")
def pid_reset(state: Array, off: int, reference: float, measurement: float,
              integral: float) -> None:
    """Restart the PID at ``state[off:]`` at ``reference`` and ``measurement`` (NaN: at the
    next update's), with ``integral``."""
    state[off + PID_INTEGRAL] = integral
    state[off + PID_R_LP] = reference
    state[off + PID_Y_LP] = measurement


# --- air ------------------------------------------------------------------------------------


@kernel
def _min4(v: tuple[float, float, float, float]) -> float:
    """``min`` of a list of four floats."""
    m = v[0]
    for i in range(1, 4):
        if v[i] < m:
            m = v[i]
    return m


@kernel
def _max4(v: tuple[float, float, float, float]) -> float:
    """``max`` of a list of four floats."""
    m = v[0]
    for i in range(1, 4):
        if v[i] > m:
            m = v[i]
    return m


@kernel(aot="a1, i8, f8, f8, f8, f8 -> UniTuple(f8, 4)")
def air_mix(M: Array, moff: int, thrust_n: float, tx: float, ty: float, tz: float
            ) -> tuple[float, float, float, float]:
    """Rotor commands (0..1) for collective T (N, body -z) and body torque (N m, FRD), with the
    mixer's constants at ``M[moff:]``: ``control.mixer.mix_air``'s law (roll and pitch first,
    scaled to fit the rotor speed span; then as much yaw as fits; then the collective)."""
    span = M[moff + MIX_SPAN]
    r = moff + MIX_RP
    rp = (M[r] * tx + M[r + 1] * ty, M[r + 2] * tx + M[r + 3] * ty,
          M[r + 4] * tx + M[r + 5] * ty, M[r + 6] * tx + M[r + 7] * ty)
    lo, hi = _min4(rp), _max4(rp)
    spread = hi - lo
    if spread > span:
        s = span / spread
        rp = (rp[0] * s, rp[1] * s, rp[2] * s, rp[3] * s)
    y = moff + MIX_YAW
    yaw = (M[y] * tz, M[y + 1] * tz, M[y + 2] * tz, M[y + 3] * tz)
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
    diff = (rp[0] + alpha * yaw[0], rp[1] + alpha * yaw[1], rp[2] + alpha * yaw[2],
            rp[3] + alpha * yaw[3])
    dmin, dmax = _min4(diff), _max4(diff)
    col = thrust_n * M[moff + MIX_INV4K]
    if col < -dmin:
        col = -dmin
    if col > span - dmax:
        col = span - dmax
    wmax = M[moff + MIX_WMAX]
    w2 = (col + diff[0], col + diff[1], col + diff[2], col + diff[3])
    u0 = math.sqrt(_rotor_w2(w2[0], span)) / wmax
    u1 = math.sqrt(_rotor_w2(w2[1], span)) / wmax
    u2 = math.sqrt(_rotor_w2(w2[2], span)) / wmax
    u3 = math.sqrt(_rotor_w2(w2[3], span)) / wmax
    return u0, u1, u2, u3


@kernel
def _rotor_w2(w2: float, span: float) -> float:
    """A rotor's ω² (rad²/s²) within 0..span."""
    if w2 < 0.0:
        return 0.0
    if w2 > span:
        return span
    return w2


@kernel(aot="a1, a1, f8, f8, f8, f8, f8, f8, f8, a1 -> none")
def air_inner(C: Array, K: Array, roll: float, pitch: float, p: float, q: float, r: float,
              climb: float, dt: float, out: Array) -> None:
    """The aerial inner loops (attitude P, body-rate PIDs, climb-rate PID with the hover
    feed-forward and the tilt compensation) and the mixer, on the controller's state ``C`` and
    constants ``K``: the rotor commands (0..1) in ``out[0:4]``, zeros in ``out[4:7]``.

    roll, pitch: the estimated Euler angles (rad); p, q, r: body rates (rad/s, FRD); climb:
    the climb rate (m/s, + up); dt: the step (s)."""
    lim = K[KA_RATE_RP_MAX]
    p_ref = _pclamp(K[KA_KP_ROLL] * (C[A_ROLL_REF] - roll), -lim, lim)
    q_ref = _pclamp(K[KA_KP_PITCH] * (C[A_PITCH_REF] - pitch), -lim, lim)
    tx = pid_update(C, A_ROLL_RATE, K, KA_ROLL_RATE, p_ref, p, dt, math.nan)
    ty = pid_update(C, A_PITCH_RATE, K, KA_PITCH_RATE, q_ref, q, dt, math.nan)
    tz = pid_update(C, A_YAW_RATE, K, KA_YAW_RATE, C[A_YAW_RATE_REF], r, dt, math.nan)
    cos_tilt = math.cos(roll) * math.cos(pitch)
    if cos_tilt < 0.5:
        cos_tilt = 0.5
    collective = C[A_THRUST_DIRECT]
    if math.isnan(collective):
        collective = pid_update(C, A_CLIMB_RATE, K, KA_CLIMB_RATE, C[A_CLIMB_REF], climb, dt,
                                K[KA_HOVER_N])
    thrust = _pmin(collective / cos_tilt, K[KA_THRUST_MAX])
    C[A_THRUST_N] = thrust
    u = air_mix(K, KA_MIXER, thrust, tx, ty, tz)
    out[0] = u[0]
    out[1] = u[1]
    out[2] = u[2]
    out[3] = u[3]
    out[4] = 0.0
    out[5] = 0.0
    out[6] = 0.0


# --- water ----------------------------------------------------------------------------------


@kernel(aot="f8, f8, f8, f8, f8, f8 -> UniTuple(f8, 3)")
def mix_water_fast(heave_n: float, surge_n: float, yaw_nm: float, heave_max_n: float,
                   rear_max_n: float, arm_m: float) -> tuple[float, float, float]:
    """``control.mixer.mix_water``'s law: (heave, rear left, rear right) in -1..1 for the heave
    force (N, + down), surge force (N, + forward) and yaw moment (N m, + nose right); yaw
    before surge on the rear pair."""
    diff = yaw_nm / (2.0 * arm_m)
    diff = _pclamp(diff, -rear_max_n, rear_max_n)
    head = rear_max_n - abs(diff)
    common = _pclamp(surge_n / 2.0, -head, head)
    heave = _pclamp(heave_n / heave_max_n, -1.0, 1.0)
    return heave, (common + diff) / rear_max_n, (common - diff) / rear_max_n


@kernel(aot="f8, f8, f8, f8, f8 -> f8")
def thruster_power_w(heave: float, left: float, right: float, c_heave: float,
                     c_rear: float) -> float:
    """The thrusters' predicted electrical power (W) for commands in -1..1:
    P = c_heave |u_h|^1.5 + c_rear (|u_l|^1.5 + |u_r|^1.5)."""
    power: float = (c_heave * abs(heave) ** 1.5
                    + c_rear * (abs(left) ** 1.5 + abs(right) ** 1.5))
    return power


@kernel(aot="f8, f8, f8, f8, f8, f8 -> UniTuple(f8, 4)")
def power_limited(heave: float, left: float, right: float, c_heave: float, c_rear: float,
                  limit_w: float) -> tuple[float, float, float, float]:
    """The commands scaled by one factor s <= 1 so their power is at most ``limit_w`` (W;
    P(s u) = s^1.5 P(u)), and s: (heave, left, right, s)."""
    power = thruster_power_w(heave, left, right, c_heave, c_rear)
    if power <= limit_w:
        return heave, left, right, 1.0
    s = (limit_w / power) ** (2.0 / 3.0) if limit_w > 0.0 else 0.0
    return heave * s, left * s, right * s, s


@kernel(aot="a1, a1, a1, f8, f8, f8, f8, f8, a1 -> none")
def water_step(C: Array, K: Array, SP: Array, psi: float, depth: float, vn: float, ve: float,
               dt: float, out: Array) -> None:
    """The aquatic loops (depth PID with the net-buoyancy feed-forward, heading PID on the
    unwrapped heading, surge-speed PI), the mixer and the power limit, on the controller's
    state ``C`` and constants ``K`` and the setpoint ``SP``: zeros in ``out[0:4]``, the
    thruster commands (heave, rear left, rear right; -1..1) in ``out[4:7]`` (and in C).

    psi: the estimated heading (rad); depth: the centre of mass's depth (m, + down); vn, ve:
    the NED horizontal velocity (m/s); dt: the step (s). A loop whose mode engages starts
    where the vehicle is."""
    C[W_PSI_UNW] += wrap_angle(psi - C[W_PSI_LAST])
    C[W_PSI_LAST] = psi
    c, s = math.cos(psi), math.sin(psi)
    u = c * vn + s * ve
    d_mode, hd_mode, s_mode = SP[SP_D_MODE], SP[SP_HD_MODE], SP[SP_S_MODE]
    old_d, old_hd, old_s = C[W_MODES], C[W_MODES + 1], C[W_MODES + 2]
    if d_mode != old_d or hd_mode != old_hd or s_mode != old_s:
        if d_mode == D_DEPTH and old_d != D_DEPTH:
            pid_reset(C, W_DEPTH, depth, depth, 0.0)
        if hd_mode == HD_HEADING and old_hd != HD_HEADING:
            pid_reset(C, W_HEADING, C[W_PSI_UNW], C[W_PSI_UNW], 0.0)
        if s_mode == S_SPEED and old_s != S_SPEED:
            pid_reset(C, W_SURGE, u, u, 0.0)
        C[W_MODES] = d_mode
        C[W_MODES + 1] = hd_mode
        C[W_MODES + 2] = s_mode
    if d_mode == D_DEPTH:
        neutral = K[KW_NEUTRAL_N]
        if K[KW_SINKS] != 0.0:
            ff = neutral
        else:
            frac = depth / SUBMERGED_FF_DEPTH_M
            ff = neutral * (1.0 if frac > 1.0 else (frac if frac > 0.0 else 0.0))
        heave = pid_update(C, W_DEPTH, K, KW_DEPTH, SP[SP_DEPTH], depth, dt, ff)
    else:
        heave = SP[SP_HEAVE_N]
    if hd_mode == HD_HEADING:
        unw = C[W_PSI_UNW]
        yaw = pid_update(C, W_HEADING, K, KW_HEADING, unw + wrap_angle(SP[SP_HEADING] - psi),
                         unw, dt, math.nan)
    else:
        yaw = SP[SP_YAW_NM]
    if s_mode == S_SPEED:
        surge = pid_update(C, W_SURGE, K, KW_SURGE, SP[SP_SPEED], u, dt, math.nan)
    else:
        surge = SP[SP_SURGE_N]
    h, left, right = mix_water_fast(heave, surge, yaw, K[KW_HEAVE_MAX], K[KW_REAR_MAX],
                                    K[KW_ARM])
    limit = C[W_POWER_LIMIT]
    scale = 1.0
    if limit < math.inf:
        h, left, right, scale = power_limited(h, left, right, K[KW_POWER], K[KW_POWER + 1],
                                              limit)
    C[W_POWER_SCALE] = scale
    C[W_OUTPUT] = h
    C[W_OUTPUT + 1] = left
    C[W_OUTPUT + 2] = right
    out[0] = 0.0
    out[1] = 0.0
    out[2] = 0.0
    out[3] = 0.0
    out[4] = h
    out[5] = left
    out[6] = right
