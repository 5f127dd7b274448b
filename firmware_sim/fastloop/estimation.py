"""The IMU and the estimator's 400 Hz work as kernels over flat float64 arrays.

The fused runner (``fastloop.loop``) calls, at every step of a run,

    imu_sample(imu.state, imu.consts, imu.noise, imu.out, x, xdot, gravity, t)
    estimator_predict(est.state, est.consts, imu.out, dt, t)
    estimator_finish(est.state, est.consts, u, dt, t)

and, at the ticks between runs, Python does what only happens at ticks, on the same arrays
(``Estimator.begin_step``: the alignment and the compass hook, before the prediction;
``Estimator.measure``: the depth, barometer and GPS updates, between the prediction and the
finish; ``Imu.reserve(n)`` before a run of n samples). ``Estimator.update`` is exactly these
pieces in this order, so a run of fused steps gives the estimates ``Estimator.update`` gives,
to the last bit.

Every law is written once, here: the Python classes (``AttitudeFilter``, ``kalman.Axis``,
``SurgeModel``, ``Imu``, ``Estimator``) are views over these arrays that call the same
kernels. Flags are floats (0.0 false, 1.0 true), "None" times are NaN, "never" times -inf.

Layouts (index constants below; units SI, frames as in the Python classes):

IMU state ``imu.state`` (``IMU_N_STATE``): true gyro bias (rad/s, body FRD) ``IMU_GYRO_BIAS``
3, true accelerometer bias (m/s²) ``IMU_ACCEL_BIAS`` 3, time of the last sample (s, NaN before
the first) ``IMU_LAST_T``, read index into ``imu.noise`` ``IMU_NOISE_I``.
IMU constants ``imu.consts`` (``IMU_N_CONSTS``): white-noise σ per sample of the gyro
``IMUK_GYRO_SIGMA`` (rad/s) and accelerometer ``IMUK_ACCEL_SIGMA`` (m/s²), bias random walks
``IMUK_GYRO_WALK`` (rad/s/√s) and ``IMUK_ACCEL_WALK`` (m/s²/√s), full scales
``IMUK_GYRO_RANGE`` (rad/s) and ``IMUK_ACCEL_RANGE`` (m/s²).
IMU noise ``imu.noise``: standard normals from the IMU's seeded generator, ``IMU_DRAWS`` per
sample, read from ``IMU_NOISE_I`` on.
IMU output ``imu.out`` (``IMU_N_OUT``): specific force (m/s², body FRD) ``IMU_ACCEL`` 3,
angular rate (rad/s) ``IMU_GYRO`` 3 and the sample's time (s) ``IMU_TIME``: the layout of the
estimator's held sample ``Estimator.imu`` too, which ``estimator_predict`` reads (and
``Estimator.begin_step``, which aligns from a sample of the step's time).

Attitude filter (``ATT_N``, at ``E_ATT`` in the estimator's state): quaternion body → world
(w, x, y, z) ``ATT_Q`` 4, gyro bias (rad/s) ``ATT_BIAS`` 3, aligned flag ``ATT_ALIGNED``, held
compass correction (rad, body) ``ATT_MAG_E`` 3, last bias-corrected body rates (rad/s)
``ATT_RATES`` 3, GPS-referenced tilt error (rad, body) ``ATT_GPS_E`` 3, its expiry (s)
``ATT_GPS_UNTIL``, end of the start-up gain boost (s) ``ATT_BOOST_UNTIL``, time (s) ``ATT_T``.
Its constants (``ATTK_N``, at ``K_ATT``): the ``AttitudeParams`` fields the update reads.

Kalman axis (``AX_N``; north, east, down at ``E_AX_N``, ``E_AX_E``, ``E_AX_D``): position (m)
``AX_P``, velocity (m/s) ``AX_V``, accelerometer bias (m/s²) ``AX_B``, covariance ``AX_P00`` ..
``AX_P22`` (six entries, upper triangle), rejected-measurement count ``AX_REJECTED``.

Surge model (``SG_N``, at ``E_SURGE``): rear thrust (N) ``SG_THRUST``, speed through the water
(m/s) ``SG_SPEED``; its constants (``SGK_N``, at ``K_SURGE``): ``SurgeParams``' fields.

Estimator state ``est.state`` (``E_N``): the blocks above and the bookkeeping ``E_*`` below;
what the inner controllers read: ``E_Q`` (quaternion; Euler angles from ``euler_from_quat``),
``E_RATES`` (body rates, rad/s), ``E_VEL_N``/``E_VEL_E``/``E_VEL_D`` (NED velocity, m/s),
``E_POS_N``/``E_POS_E``/``E_POS_D`` (NED position, m; depth = ``E_POS_D``, altitude = −it).
Estimator constants ``est.consts`` (``K_N``): ``K_*`` below, from ``EstimatorParams``.
"""

from __future__ import annotations

import math

import numpy as np

from firmware_sim.vehicle.kernels import kernel
from firmware_sim.vehicle.state import QUAT, U_REAR_LEFT, U_REAR_RIGHT, VEL

# --- IMU ------------------------------------------------------------------------------------
IMU_GYRO_BIAS = 0
IMU_ACCEL_BIAS = 3
IMU_LAST_T = 6
IMU_NOISE_I = 7
IMU_N_STATE = 8

IMUK_GYRO_SIGMA = 0
IMUK_ACCEL_SIGMA = 1
IMUK_GYRO_WALK = 2
IMUK_ACCEL_WALK = 3
IMUK_GYRO_RANGE = 4
IMUK_ACCEL_RANGE = 5
IMU_N_CONSTS = 6

IMU_ACCEL = 0
IMU_GYRO = 3
IMU_TIME = 6
IMU_N_OUT = 7

IMU_DRAWS = 12  # white noise gyro 3, accel 3; bias walk gyro 3, accel 3

# --- attitude filter ------------------------------------------------------------------------
ATT_Q = 0
ATT_BIAS = 4
ATT_ALIGNED = 7
ATT_MAG_E = 8
ATT_RATES = 11
ATT_GPS_E = 14
ATT_GPS_UNTIL = 17
ATT_BOOST_UNTIL = 18
ATT_T = 19
ATT_N = 20

ATTK_ACCEL_KP = 0
ATTK_MAG_KP = 1
ATTK_BIAS_KI = 2
ATTK_ACCEL_GATE = 3
ATTK_STARTUP_GAIN = 4
ATTK_BIAS_LIMIT = 5
ATTK_GRAVITY = 6
ATTK_N = 7

# --- Kalman axis ----------------------------------------------------------------------------
AX_P = 0
AX_V = 1
AX_B = 2
AX_P00 = 3
AX_P01 = 4
AX_P02 = 5
AX_P11 = 6
AX_P12 = 7
AX_P22 = 8
AX_REJECTED = 9
AX_N = 10

# --- surge model ----------------------------------------------------------------------------
SG_THRUST = 0
SG_SPEED = 1
SG_N = 2

SGK_MASS = 0
SGK_DAMPING_LINEAR = 1
SGK_DAMPING_QUADRATIC = 2
SGK_REAR_THRUST_MAX = 3
SGK_TIME_CONSTANT = 4
SGK_N = 5

# --- estimator state ------------------------------------------------------------------------
E_ATT = 0
E_AX_N = E_ATT + ATT_N
E_AX_E = E_AX_N + AX_N
E_AX_D = E_AX_E + AX_N
E_SURGE = E_AX_D + AX_N
E_F_CUM = E_SURGE + SG_N  # ∫ R̂ f dt, world (m/s), 3
E_ACCEL = E_F_CUM + 3  # the IMU sample held (m/s², body), 3
E_GYRO = E_ACCEL + 3  # (rad/s), 3
E_A_PREV = E_GYRO + 3  # the previous step's world acceleration (m/s²), 3
E_HAS_A_PREV = E_A_PREV + 3
E_PENDING = E_HAS_A_PREV + 1  # time the covariances have not been propagated over (s)
E_H_INIT = E_PENDING + 1
E_V_INIT = E_H_INIT + 1
E_LAST_FIX = E_V_INIT + 1  # time of the last 3D fix (s, -inf: none)
E_GPS_H_VAR = E_LAST_FIX + 1  # the last fix's horizontal position variance (m²)
E_GPS_EPH = E_GPS_H_VAR + 1  # the receiver's h_acc (m)
E_IN_WATER = E_GPS_EPH + 1
E_DR = E_IN_WATER + 1  # dead reckoning
E_DR_SIGMA = E_DR + 1  # σ_dr (m)
E_DR_SIGMA_STEP = E_DR_SIGMA + 1  # its growth rate (m/s)
E_MODEL_DUE = E_DR_SIGMA_STEP + 1  # the next model-velocity update (s)
E_LAST_HEIGHT = E_MODEL_DUE + 1  # the last baro or depth height (s, -inf: none)
E_LAST_BARO = E_LAST_HEIGHT + 1  # the last barometer sample (s, NaN: none)
E_BARO_OFFSET = E_LAST_BARO + 1  # (m)
E_TIME = E_BARO_OFFSET + 1  # (s)
E_R = E_TIME + 1  # rotation body → world of the attitude, row-major, 9
E_VREF_CLEAR = E_R + 9  # set on entering dead reckoning: clear the GPS velocity reference
E_N = E_VREF_CLEAR + 1

E_Q = E_ATT + ATT_Q
E_RATES = E_ATT + ATT_RATES
E_POS_N = E_AX_N + AX_P
E_POS_E = E_AX_E + AX_P
E_POS_D = E_AX_D + AX_P
E_VEL_N = E_AX_N + AX_V
E_VEL_E = E_AX_E + AX_V
E_VEL_D = E_AX_D + AX_V

# --- estimator constants --------------------------------------------------------------------
K_ATT = 0
K_SURGE = K_ATT + ATTK_N
K_GRAVITY = K_SURGE + SGK_N  # (m/s²)
K_QA = K_GRAVITY + 1  # accelerometer white-noise density² ((m/s²)²/Hz)
K_QB = K_QA + 1  # accelerometer bias walk density² ((m/s²)²/s)
K_COV_PERIOD = K_QB + 1  # (s)
K_GPS_TIMEOUT = K_COV_PERIOD + 1  # (s)
K_DR_DRIFT = K_GPS_TIMEOUT + 1  # (m/s)
K_DR_DRIFT_FRACTION = K_DR_DRIFT + 1
K_MODEL_PERIOD = K_DR_DRIFT_FRACTION + 1  # (s)
K_MODEL_VAR = K_MODEL_PERIOD + 1  # model velocity variance ((m/s)²)
K_GATE = K_MODEL_VAR + 1  # innovation gate (σ)
K_GATE_RESET = K_GATE + 1  # rejections before an axis resets to the measurement
K_N = K_GATE_RESET + 1


# --- the IMU --------------------------------------------------------------------------------

@kernel
def imu_clip(v: float, limit: float) -> float:
    """v clipped to [−limit, limit]."""
    return limit if v > limit else (-limit if v < -limit else v)


@kernel(aot="a1, a1, a1, a1, a1, a1, f8, f8 -> f8")
def imu_sample(S: np.ndarray, K: np.ndarray, noise: np.ndarray, out: np.ndarray,
               x: np.ndarray, xdot: np.ndarray, gravity: float, t: float) -> float:
    """Read the IMU at time ``t`` (s) from the truth (state ``x``, its derivative ``xdot``,
    gravity in m/s²) into ``out``: the bias random walk, the specific force and rates with
    bias and white noise, clipped to full scale. Takes ``IMU_DRAWS`` normals from ``noise``
    (ValueError if fewer are left: ``Imu.reserve`` refills it). Returns t (also written to
    ``out[IMU_TIME]``)."""
    i = int(S[IMU_NOISE_I])
    if i + IMU_DRAWS > noise.shape[0]:
        raise ValueError("imu_sample: the noise buffer is used up (Imu.reserve refills it)")
    last = S[IMU_LAST_T]
    if not math.isnan(last) and t > last:
        rt = math.sqrt(t - last)
        kg, ka = K[IMUK_GYRO_WALK] * rt, K[IMUK_ACCEL_WALK] * rt
        for j in range(3):
            S[IMU_GYRO_BIAS + j] += kg * noise[i + 6 + j]
            S[IMU_ACCEL_BIAS + j] += ka * noise[i + 9 + j]
    S[IMU_LAST_T] = t
    S[IMU_NOISE_I] = i + IMU_DRAWS
    # truth.specific_force_body and body_rates, term for term (the rotation normalised as
    # truth.quaternion_rotation does; only its third row is needed)
    qw, qx, qy, qz = x[QUAT], x[QUAT + 1], x[QUAT + 2], x[QUAT + 3]
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw, qx, qy, qz = qw / n, qx / n, qy / n, qz / n
    r6 = 2.0 * (qx * qz - qw * qy)
    r7 = 2.0 * (qy * qz + qw * qx)
    r8 = 1.0 - 2.0 * (qx * qx + qy * qy)
    u, v, w_ = x[VEL], x[VEL + 1], x[VEL + 2]
    rp, rq, rr = x[VEL + 3], x[VEL + 4], x[VEL + 5]
    du, dv, dw = xdot[VEL], xdot[VEL + 1], xdot[VEL + 2]
    g = gravity
    f0 = du + rq * w_ - rr * v - g * r6
    f1 = dv + rr * u - rp * w_ - g * r7
    f2 = dw + rp * v - rq * u - g * r8
    gs, as_ = K[IMUK_GYRO_SIGMA], K[IMUK_ACCEL_SIGMA]
    gl, al = K[IMUK_GYRO_RANGE], K[IMUK_ACCEL_RANGE]
    out[IMU_GYRO] = imu_clip(rp + S[IMU_GYRO_BIAS] + gs * noise[i], gl)
    out[IMU_GYRO + 1] = imu_clip(rq + S[IMU_GYRO_BIAS + 1] + gs * noise[i + 1], gl)
    out[IMU_GYRO + 2] = imu_clip(rr + S[IMU_GYRO_BIAS + 2] + gs * noise[i + 2], gl)
    out[IMU_ACCEL] = imu_clip(f0 + S[IMU_ACCEL_BIAS] + as_ * noise[i + 3], al)
    out[IMU_ACCEL + 1] = imu_clip(f1 + S[IMU_ACCEL_BIAS + 1] + as_ * noise[i + 4], al)
    out[IMU_ACCEL + 2] = imu_clip(f2 + S[IMU_ACCEL_BIAS + 2] + as_ * noise[i + 5], al)
    out[IMU_TIME] = t
    return t


# --- the attitude filter --------------------------------------------------------------------

@kernel(aot="f8, f8, f8, f8 -> UniTuple(f8, 3)")
def euler_from_quat(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw) in rad of a unit quaternion body → world."""
    s = 2.0 * (w * y - z * x)
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    return (math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
            math.asin(s),
            math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


@kernel(aot="a1, a1, f8, f8, f8, f8, f8, f8, f8, f8 -> f8")
def attitude_update(A: np.ndarray, K: np.ndarray, gx: float, gy: float, gz: float,
                    fx: float, fy: float, fz: float, dt_s: float, time_s: float) -> float:
    """The complementary filter (``attitude.AttitudeFilter``, state ``A``, constants ``K``)
    advanced by ``dt_s`` to ``time_s`` with an IMU sample: gyro (rad/s) and specific force
    (m/s²), body FRD. Unaligned, only the corrected rates are kept. Returns 1.0 if the
    attitude moved."""
    A[ATT_T] = time_s
    if A[ATT_ALIGNED] == 0.0:
        A[ATT_RATES] = gx - A[ATT_BIAS]
        A[ATT_RATES + 1] = gy - A[ATT_BIAS + 1]
        A[ATT_RATES + 2] = gz - A[ATT_BIAS + 2]
        return 0.0
    w, x, y, z = A[ATT_Q], A[ATT_Q + 1], A[ATT_Q + 2], A[ATT_Q + 3]
    if time_s <= A[ATT_GPS_UNTIL]:
        ex, ey, ez = A[ATT_GPS_E], A[ATT_GPS_E + 1], A[ATT_GPS_E + 2]
    else:
        # estimated up in body axes: -(third row of R)
        vx = -2.0 * (x * z - w * y)
        vy = -2.0 * (y * z + w * x)
        vz = -(1.0 - 2.0 * (x * x + y * y))
        ex = ey = ez = 0.0
        n = math.sqrt(fx * fx + fy * fy + fz * fz)
        if n > 0.0:
            g = K[ATTK_GRAVITY]
            wa = 1.0 - abs(n - g) / (K[ATTK_ACCEL_GATE] * g)
            if wa > 0.0:
                k = wa / n
                ax, ay, az = fx * k, fy * k, fz * k
                ex, ey, ez = ay * vz - az * vy, az * vx - ax * vz, ax * vy - ay * vx
    me0, me1, me2 = A[ATT_MAG_E], A[ATT_MAG_E + 1], A[ATT_MAG_E + 2]
    kp, km, ki = K[ATTK_ACCEL_KP], K[ATTK_MAG_KP], K[ATTK_BIAS_KI] * dt_s
    if time_s < A[ATT_BOOST_UNTIL]:
        sg = K[ATTK_STARTUP_GAIN]
        kp, km, ki = kp * sg, km * sg, ki * sg
    lim = K[ATTK_BIAS_LIMIT]
    e0, e1, e2 = ex + me0, ey + me1, ez + me2
    bi = A[ATT_BIAS] - ki * e0
    A[ATT_BIAS] = lim if bi > lim else (-lim if bi < -lim else bi)
    bi = A[ATT_BIAS + 1] - ki * e1
    A[ATT_BIAS + 1] = lim if bi > lim else (-lim if bi < -lim else bi)
    bi = A[ATT_BIAS + 2] - ki * e2
    A[ATT_BIAS + 2] = lim if bi > lim else (-lim if bi < -lim else bi)
    g0 = gx - A[ATT_BIAS]
    g1 = gy - A[ATT_BIAS + 1]
    g2 = gz - A[ATT_BIAS + 2]
    h = 0.25 * dt_s  # ½ · mean of the two rates · dt
    p0 = h * (g0 + A[ATT_RATES]) + 0.5 * dt_s * (kp * ex + km * me0)
    p1 = h * (g1 + A[ATT_RATES + 1]) + 0.5 * dt_s * (kp * ey + km * me1)
    p2 = h * (g2 + A[ATT_RATES + 2]) + 0.5 * dt_s * (kp * ez + km * me2)
    A[ATT_RATES] = g0
    A[ATT_RATES + 1] = g1
    A[ATT_RATES + 2] = g2
    w, x, y, z = (w - x * p0 - y * p1 - z * p2, x + w * p0 + y * p2 - z * p1,
                  y + w * p1 + z * p0 - x * p2, z + w * p2 + x * p1 - y * p0)
    n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    A[ATT_Q] = w * n
    A[ATT_Q + 1] = x * n
    A[ATT_Q + 2] = y * n
    A[ATT_Q + 3] = z * n
    return 1.0


@kernel(aot="a1 -> f8")
def attitude_gps_lost(A: np.ndarray) -> float:
    """Forget the GPS tilt reference (back to the accelerometer's at once)."""
    A[ATT_GPS_UNTIL] = -math.inf
    return 0.0


# --- one Kalman axis ------------------------------------------------------------------------

@kernel(aot="a1, f8, f8, f8 -> f8")
def axis_propagate(A: np.ndarray, T: float, qa: float, qb: float) -> float:
    """Covariance of axis ``A`` over the span T (s): P ← F P Fᵀ + Q (``kalman.Axis``)."""
    a, b, c = A[AX_P00], A[AX_P01], A[AX_P02]
    d, e, f = A[AX_P11], A[AX_P12], A[AX_P22]
    h = 0.5 * T * T
    fp00 = a + T * b - h * c
    fp01 = b + T * d - h * e
    fp02 = c + T * e - h * f
    fp11 = d - T * e
    fp12 = e - T * f
    T2 = T * T
    T3 = T2 * T
    A[AX_P00] = fp00 + T * fp01 - h * fp02 + qa * T3 / 3.0 + qb * T3 * T2 / 20.0
    A[AX_P01] = fp01 - T * fp02 + qa * h + qb * T2 * T2 / 8.0
    A[AX_P02] = fp02 - qb * T3 / 6.0
    A[AX_P11] = fp11 - T * fp12 + qa * T + qb * T3 / 3.0
    A[AX_P12] = fp12 - qb * h
    A[AX_P22] = f + qb * T
    return 0.0


@kernel
def axis_correct(A: np.ndarray, h0: float, h1: float, h2: float, s: float, inn: float
                 ) -> float:
    """The scalar Kalman correction of axis ``A`` for a measurement whose covariance column
    with the state is (h0, h1, h2), innovation variance ``s`` and innovation ``inn``."""
    k0, k1, k2 = h0 / s, h1 / s, h2 / s
    A[AX_P] += k0 * inn
    A[AX_V] += k1 * inn
    A[AX_B] += k2 * inn
    A[AX_P00] -= k0 * h0
    A[AX_P01] -= k0 * h1
    A[AX_P02] -= k0 * h2
    A[AX_P11] -= k1 * h1
    A[AX_P12] -= k1 * h2
    A[AX_P22] -= k2 * h2
    return 0.0


@kernel(aot="a1, f8, f8, f8, f8 -> f8")
def axis_update_position(A: np.ndarray, z: float, var: float, gate: float,
                         reset_after: float) -> float:
    """Fuse a position measurement ``z`` (m) of variance ``var`` into axis ``A``, gated at
    ``gate`` σ; after ``reset_after`` rejections in a row, reset to it. 1.0 if used."""
    s = A[AX_P00] + var
    inn = z - A[AX_P]
    if inn * inn > gate * gate * s:
        A[AX_REJECTED] += 1.0
        if A[AX_REJECTED] < reset_after:
            return 0.0
        A[AX_P] = z
        A[AX_P00], A[AX_P01], A[AX_P02] = var, 0.0, 0.0
        A[AX_REJECTED] = 0.0
        return 1.0
    A[AX_REJECTED] = 0.0
    axis_correct(A, A[AX_P00], A[AX_P01], A[AX_P02], s, inn)
    return 1.0


@kernel(aot="a1, f8, f8, f8, f8 -> f8")
def axis_update_velocity(A: np.ndarray, z: float, var: float, gate: float,
                         reset_after: float) -> float:
    """Fuse a velocity measurement ``z`` (m/s) of variance ``var`` into axis ``A`` (as
    ``axis_update_position``). 1.0 if used."""
    s = A[AX_P11] + var
    inn = z - A[AX_V]
    if inn * inn > gate * gate * s:
        A[AX_REJECTED] += 1.0
        if A[AX_REJECTED] < reset_after:
            return 0.0
        A[AX_V] = z
        A[AX_P11], A[AX_P01], A[AX_P12] = var, 0.0, 0.0
        A[AX_REJECTED] = 0.0
        return 1.0
    A[AX_REJECTED] = 0.0
    axis_correct(A, A[AX_P01], A[AX_P11], A[AX_P12], s, inn)
    return 1.0


# --- the surge model ------------------------------------------------------------------------

@kernel(aot="a1, a1, f8, f8, f8 -> f8")
def surge_step(S: np.ndarray, K: np.ndarray, u_left: float, u_right: float, dt_s: float
               ) -> float:
    """Advance the surge model (state ``S``, constants ``K``) by dt_s with the two rear
    commands (−1..1); returns the speed through the water (m/s)."""
    ul = 1.0 if u_left > 1.0 else (-1.0 if u_left < -1.0 else u_left)
    ur = 1.0 if u_right > 1.0 else (-1.0 if u_right < -1.0 else u_right)
    lag = dt_s / K[SGK_TIME_CONSTANT]
    S[SG_THRUST] += ((ul + ur) * K[SGK_REAR_THRUST_MAX] - S[SG_THRUST]) \
        * (lag if lag < 1.0 else 1.0)
    u = S[SG_SPEED]
    drag = K[SGK_DAMPING_LINEAR] * u + K[SGK_DAMPING_QUADRATIC] * u * abs(u)
    S[SG_SPEED] = u + (S[SG_THRUST] - drag) / K[SGK_MASS] * dt_s
    return float(S[SG_SPEED])


# --- the estimator --------------------------------------------------------------------------

@kernel(aot="a1, a1 -> f8")
def estimator_propagate(E: np.ndarray, K: np.ndarray) -> float:
    """Propagate the three axes' covariances over the pending time, and grow the horizontal
    variance by the dead-reckoning drift while dead reckoning in water."""
    T = E[E_PENDING]
    if T <= 0.0:
        return 0.0
    E[E_PENDING] = 0.0
    qa, qb = K[K_QA], K[K_QB]
    axis_propagate(E[E_AX_N:E_AX_N + AX_N], T, qa, qb)
    axis_propagate(E[E_AX_E:E_AX_E + AX_N], T, qa, qb)
    axis_propagate(E[E_AX_D:E_AX_D + AX_N], T, qa, qb)
    if E[E_DR] != 0.0 and E[E_IN_WATER] != 0.0:
        s0 = E[E_DR_SIGMA]
        s1 = s0 + E[E_DR_SIGMA_STEP] * T
        E[E_DR_SIGMA] = s1
        grow = s1 * s1 - s0 * s0
        E[E_AX_N + AX_P00] += grow
        E[E_AX_E + AX_P00] += grow
    return float(T)


@kernel(aot="a1, a1, a1, f8, f8 -> f8")
def estimator_predict(E: np.ndarray, K: np.ndarray, imu: np.ndarray, dt_s: float,
                      t: float) -> float:
    """One step's prediction at time ``t`` (s) over ``dt_s``: hold the IMU sample ``imu``
    (``IMU_N_OUT`` layout), update the attitude, its rotation, the three axes and ∫R̂f dt.
    The attitude must be aligned first (``Estimator.begin_step``); unaligned, only the sample
    and the time are taken and 0.0 returned (1.0 otherwise)."""
    E[E_TIME] = t
    for j in range(3):
        E[E_ACCEL + j] = imu[IMU_ACCEL + j]
        E[E_GYRO + j] = imu[IMU_GYRO + j]
    if E[E_ATT + ATT_ALIGNED] == 0.0:
        return 0.0
    fx, fy, fz = E[E_ACCEL], E[E_ACCEL + 1], E[E_ACCEL + 2]
    attitude_update(E[E_ATT:E_ATT + ATT_N], K[K_ATT:K_ATT + ATTK_N],
                    E[E_GYRO], E[E_GYRO + 1], E[E_GYRO + 2], fx, fy, fz, dt_s, t)
    # rotation body -> world of the new attitude
    w, x, y, z = E[E_Q], E[E_Q + 1], E[E_Q + 2], E[E_Q + 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    r0, r1, r2 = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
    r3, r4, r5 = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
    r6, r7, r8 = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
    E[E_R], E[E_R + 1], E[E_R + 2] = r0, r1, r2
    E[E_R + 3], E[E_R + 4], E[E_R + 5] = r3, r4, r5
    E[E_R + 6], E[E_R + 7], E[E_R + 8] = r6, r7, r8
    g = K[K_GRAVITY]
    a = (r0 * fx + r1 * fy + r2 * fz,
         r3 * fx + r4 * fy + r5 * fz,
         r6 * fx + r7 * fy + r8 * fz + g)
    a_prev = (E[E_A_PREV], E[E_A_PREV + 1], E[E_A_PREV + 2]) if E[E_HAS_A_PREV] != 0.0 else a
    E[E_A_PREV], E[E_A_PREV + 1], E[E_A_PREV + 2] = a
    E[E_HAS_A_PREV] = 1.0
    E[E_F_CUM] += 0.5 * (a[0] + a_prev[0]) * dt_s
    E[E_F_CUM + 1] += 0.5 * (a[1] + a_prev[1]) * dt_s
    E[E_F_CUM + 2] += (0.5 * (a[2] + a_prev[2]) - g) * dt_s
    h = 0.5 * dt_s
    for i in range(3):
        base = E_AX_N + i * AX_N
        acc = h * (a[i] + a_prev[i]) - E[base + AX_B] * dt_s
        E[base + AX_P] += (E[base + AX_V] + 0.5 * acc) * dt_s
        E[base + AX_V] += acc
    E[E_PENDING] += dt_s
    return 1.0


@kernel
def estimator_enter_dr(E: np.ndarray, K: np.ndarray) -> float:
    """GPS just lost: floor the horizontal variance at the receiver's own accuracy and start
    the surge model from the current speed along the heading."""
    estimator_propagate(E, K)
    floor = E[E_GPS_H_VAR]
    if floor > E[E_AX_N + AX_P00]:  # max(P00, floor), as Python's max picks
        E[E_AX_N + AX_P00] = floor
    if floor > E[E_AX_E + AX_P00]:
        E[E_AX_E + AX_P00] = floor
    E[E_SURGE + SG_SPEED] = (E[E_R] * E[E_AX_N + AX_V] + E[E_R + 3] * E[E_AX_E + AX_V]
                             + E[E_R + 6] * E[E_AX_D + AX_V])
    E[E_SURGE + SG_THRUST] = 0.0
    E[E_DR_SIGMA] = 0.0
    E[E_DR_SIGMA_STEP] = 0.0
    E[E_MODEL_DUE] = E[E_TIME]
    return 0.0


@kernel
def estimator_model_velocity(E: np.ndarray, K: np.ndarray, speed: float) -> float:
    """Fuse the surge model's speed (m/s) along the estimated heading as north and east
    velocity measurements."""
    r0, r3 = E[E_R], E[E_R + 3]
    estimator_propagate(E, K)
    var, gate, reset = K[K_MODEL_VAR], K[K_GATE], K[K_GATE_RESET]
    axis_update_velocity(E[E_AX_N:E_AX_N + AX_N], r0 * speed, var, gate, reset)
    axis_update_velocity(E[E_AX_E:E_AX_E + AX_N], r3 * speed, var, gate, reset)
    return 0.0


@kernel(aot="a1, a1, a1, f8, f8 -> f8")
def estimator_finish(E: np.ndarray, K: np.ndarray, u: np.ndarray, dt_s: float, t: float
                     ) -> float:
    """The end of a step at time ``t`` (s), after the measurement updates: GPS timeout and the
    entry into dead reckoning (``E_VREF_CLEAR`` is set for Python to clear the GPS velocity
    reference), the surge model with the input ``u`` being held (an empty array: no input,
    only the drift bound), its velocity update when due, and the covariances' propagation
    when ``cov_period`` has passed. Returns 1.0 if dead reckoning."""
    gps_ok = t - E[E_LAST_FIX] <= K[K_GPS_TIMEOUT]
    if not gps_ok and E[E_DR] == 0.0:
        estimator_enter_dr(E, K)
        E[E_VREF_CLEAR] = 1.0
        attitude_gps_lost(E[E_ATT:E_ATT + ATT_N])
    E[E_DR] = 0.0 if gps_ok else 1.0
    if E[E_DR] != 0.0 and E[E_IN_WATER] != 0.0:
        if u.shape[0] == 0:
            E[E_DR_SIGMA_STEP] = K[K_DR_DRIFT]
        else:
            speed = surge_step(E[E_SURGE:E_SURGE + SG_N], K[K_SURGE:K_SURGE + SGK_N],
                               u[U_REAR_LEFT], u[U_REAR_RIGHT], dt_s)
            E[E_DR_SIGMA_STEP] = K[K_DR_DRIFT] + K[K_DR_DRIFT_FRACTION] * abs(speed)
            if t + 1e-9 >= E[E_MODEL_DUE]:
                E[E_MODEL_DUE] = t + K[K_MODEL_PERIOD]
                estimator_model_velocity(E, K, speed)
    if E[E_PENDING] >= K[K_COV_PERIOD]:
        estimator_propagate(E, K)
    return float(E[E_DR])
