"""The controllers' kernels (``firmware_sim.fastloop.control``) against the pure-Python
controllers they replaced, to the bit: that code is copied below as the reference (from
``firmware_sim/autopilot/control.py`` before issue 16), and both are driven with the same
seeded random sequences of references, measurements, step changes, resets, mode switches,
saturation and power limits. Run both ways the kernels can run: the AOT extension (what the
SITL calls from Python) and numba's JIT (what the fused fast loop compiles them into); and
the AOT path in a process that never imports numba.

Bits, not tolerances: both sides do the same IEEE operations in the same order, and take
exp, cos, sin, sqrt, fmod and pow from the same libm.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from firmware_sim.autopilot.control import (
    D_DEPTH,
    D_FORCE,
    H_ANGLE,
    H_POS,
    H_VEL,
    HD_HEADING,
    HD_MOMENT,
    S_FORCE,
    S_SPEED,
    SUBMERGED_FF_DEPTH_M,
    V_ALT,
    V_RATE,
    V_THRUST,
    Y_ANGLE,
    Y_RATE,
    AerialController,
    AirMixer,
    AirSetpoint,
    AquaticController,
    Pid,
    ThrusterPowerModel,
    WaterSetpoint,
    mix_water_fast,
)
from firmware_sim.control.design import AutopilotGains, LoopGains, design_gains
from firmware_sim.control.mixer import allocation_matrix, max_thrust, rear_arm
from firmware_sim.estimation.estimator import Estimate
from firmware_sim.fastloop import control as fc
from firmware_sim.vehicle import kernels
from firmware_sim.vehicle.hydrostatics import neutral_heave_thrust_n
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from firmware_sim.vehicle.params import VehicleParams
from world import kernels as world_kernels
from world.geo import wrap_pi

pytestmark = pytest.mark.timeout(900)

# =============================================================================================
# The reference: the controllers as they were, verbatim but for the names.
# =============================================================================================


class RefPid:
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


class RefAirMixer:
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


def ref_mix_water_fast(heave_n: float, surge_n: float, yaw_nm: float, heave_max_n: float,
                   rear_max_n: float, arm_m: float) -> tuple[float, float, float]:
    """``control.mixer.mix_water`` in floats: (heave, rear left, rear right) in -1..1."""
    diff = yaw_nm / (2.0 * arm_m)
    diff = min(max(diff, -rear_max_n), rear_max_n)
    head = rear_max_n - abs(diff)
    common = min(max(surge_n / 2.0, -head), head)
    heave = min(max(heave_n / heave_max_n, -1.0), 1.0)
    return heave, (common + diff) / rear_max_n, (common - diff) / rear_max_n


# --- air ------------------------------------------------------------------------------------


class RefAerialController:
    """The aerial cascade (module docstring)."""

    def __init__(self, gains: AutopilotGains, p: VehicleParams) -> None:
        g = gains
        self.gains = g
        self.roll_rate = RefPid(g.roll_rate)
        self.pitch_rate = RefPid(g.pitch_rate)
        self.yaw_rate = RefPid(g.yaw_rate)
        self.climb_rate = RefPid(g.climb_rate)
        self.vel_fwd = RefPid(g.velocity_forward)
        self.vel_right = RefPid(g.velocity_right)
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
        self.mixer = RefAirMixer(p)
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

class RefWaterSetpoint:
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


class RefThrusterPowerModel:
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
        return (self.c_heave * abs(heave) ** 1.5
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


class RefAquaticController:
    """Depth, heading and surge loops, the aquatic mixer and the battery power limit (module
    docstring)."""

    def __init__(self, gains: AutopilotGains, p: VehicleParams, neutral_heave_n: float,
                 density_kg_m3: float = 1000.0) -> None:
        self.depth = RefPid(gains.depth)
        self.heading = RefPid(gains.heading)
        self.surge = RefPid(gains.surge)
        self.neutral_n = float(neutral_heave_n)
        self.heave_max = float(p.heave_thrust_max_n)
        self.rear_max = float(p.rear_thrust_max_n)
        self.arm = float(rear_arm(p))
        self._psi_last = 0.0
        self._psi_unw = 0.0
        self._modes = (-1, -1, -1)
        self.output = (0.0, 0.0, 0.0)
        self.power_model = RefThrusterPowerModel(p, density_kg_m3)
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

    def step(self, sp: RefWaterSetpoint, est: Estimate, dt: float) -> tuple[float, float, float]:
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
        out = ref_mix_water_fast(heave, surge, yaw, self.heave_max, self.rear_max, self.arm)
        if self.power_limit_w < math.inf:
            out, self.power_scale = self.power_model.scale_to(out, self.power_limit_w)
        else:
            self.power_scale = 1.0
        self.output = out
        return out


# =============================================================================================
# The tests
# =============================================================================================

DT = 0.0025
GAINS: AutopilotGains = design_gains(P)
LOOPS = ("roll_rate", "pitch_rate", "yaw_rate", "climb_rate", "velocity_forward",
         "velocity_right", "depth", "heading", "surge")


def _bits(*values: float) -> list[str]:
    """Exact: float.hex tells -0.0 from 0.0 and every last bit."""
    return [float(v).hex() for v in values]


def _reresolve() -> None:
    """Every kernel picks its compilation again (after AMPHIB_KERNELS changed)."""
    world_kernels.use_aot(lambda: kernels.aot_module())


@pytest.fixture(scope="module")
def built() -> None:
    """A fresh AOT build of the current sources (built now if missing or stale)."""
    if kernels.mode() == "jit":
        pytest.skip("AMPHIB_KERNELS=jit")
    if kernels.aot_module() is None:
        subprocess.run([sys.executable, "-m", "firmware_sim.vehicle.aot", "build"], check=True,
                       capture_output=True, timeout=900)
        kernels.aot_module.cache_clear()
    assert kernels.aot_module() is not None


@pytest.fixture(params=["aot", "jit"])
def compiled(request: pytest.FixtureRequest) -> Iterator[str]:
    """The kernels called through the AOT extension, then through numba's JIT."""
    if request.param == "aot":
        request.getfixturevalue("built")
    # AMPHIB_KERNELS=aot: an exported kernel without its AOT build fails rather than falling
    # back to the JIT; =jit: never the AOT build.
    before = os.environ.get(kernels.MODE_ENV)
    os.environ[kernels.MODE_ENV] = request.param
    _reresolve()
    try:
        yield request.param
    finally:
        if before is None:
            del os.environ[kernels.MODE_ENV]
        else:
            os.environ[kernels.MODE_ENV] = before
        _reresolve()


def _estimate(rng: np.random.Generator, big: bool = False) -> Estimate:
    s = 3.0 if big else 1.0
    n, e, d = (float(v) for v in rng.normal(0.0, [20.0, 20.0, 3.0]))
    vn, ve, vd = (float(v) for v in rng.normal(0.0, 1.5 * s, 3))
    vel = (vn, ve, vd)
    euler = (float(rng.normal(0.0, 0.3 * s)), float(rng.normal(0.0, 0.3 * s)),
             float(rng.uniform(-4.0, 4.0)))
    p, q, r = (float(v) for v in rng.normal(0.0, 0.8 * s, 3))
    rates = (p, q, r)
    return Estimate(time_s=0.0, position_ned_m=(n, e, d), velocity_ned_m_s=vel,
                    quaternion=(1.0, 0.0, 0.0, 0.0), euler_rad=euler, rates_body_rad_s=rates,
                    altitude_m=-d, depth_m=float(rng.choice([d, rng.uniform(-0.1, 0.15)])),
                    eph_m=0.5, epv_m=0.5, gps_ok=True, dead_reckoning=False, in_water=True)


def _dt(rng: np.random.Generator, k: int) -> float:
    if k % 11 == 0:
        return float(rng.uniform(1e-5, 0.1))
    return DT if k % 5 else 0.02


def _same_pid(got: Pid, want: RefPid) -> None:
    assert _bits(got.integral) == _bits(want.integral)
    for name in ("r_lp", "y_lp"):
        g, w = getattr(got, name), getattr(want, name)
        assert (g is None) == (w is None), name
        if w is not None:
            assert _bits(g) == _bits(w), name


# --- the PID --------------------------------------------------------------------------------


@pytest.mark.parametrize("loop", LOOPS)
def test_pid_is_the_python_pid_to_the_bit(compiled: str, loop: str) -> None:
    g: LoopGains = getattr(GAINS, loop)
    rng = np.random.default_rng(sum(map(ord, loop)))
    got, want = Pid(g), RefPid(g)
    for name in ("kp", "ki", "kd", "b", "z", "n", "omin", "omax", "lim", "ff", "prefilter",
                 "deriv"):
        assert getattr(got, name) == getattr(want, name), name
    span = g.output_max - g.output_min
    for k in range(3000):
        scale = 10.0 if k % 500 < 100 else 0.1  # long saturated stretches too
        r = float(rng.uniform(-1, 1)) * scale
        y = float(rng.uniform(-1, 1)) * scale * 0.5
        dt = _dt(rng, k)
        ff = None if k % 3 else float(rng.uniform(-0.1, 0.1)) * span
        if k % 397 == 0:
            args = rng.choice([None, r]), rng.choice([None, y]), float(rng.uniform(-1, 1))
            got.reset(*args)
            want.reset(*args)
        if k % 701 == 0:
            got.integral = want.integral = float(rng.uniform(-2.0, 2.0) * g.integrator_limit)
        assert _bits(got.update(r, y, dt, ff)) == _bits(want.update(r, y, dt, ff))
        _same_pid(got, want)


# --- air ------------------------------------------------------------------------------------


def test_air_mixer_is_the_python_mixer_to_the_bit(compiled: str) -> None:
    got, want = AirMixer(P), RefAirMixer(P)
    rng = np.random.default_rng(3)
    for _ in range(3000):
        thrust = float(rng.uniform(-1.0, 12.0))
        tx, ty, tz = (float(v) for v in rng.normal(0.0, [0.1, 0.1, 0.05])
                      * rng.choice([0.1, 1.0, 10.0]))
        assert _bits(*got.mix(thrust, tx, ty, tz)) == _bits(*want.mix(thrust, tx, ty, tz))


def _random_air_setpoint(rng: np.random.Generator, sp: AirSetpoint) -> None:
    sp.h_mode = int(rng.choice([H_POS, H_VEL, H_ANGLE]))
    sp.n, sp.e = (float(v) for v in rng.normal(0.0, 30.0, 2))
    sp.vn, sp.ve = (float(v) for v in rng.normal(0.0, 2.0, 2))
    sp.roll, sp.pitch = (float(v) for v in rng.normal(0.0, 0.5, 2))
    sp.v_mode = int(rng.choice([V_ALT, V_RATE, V_THRUST]))
    sp.alt = float(rng.uniform(-2.0, 30.0))
    sp.climb = float(rng.normal(0.0, 1.5))
    sp.thrust = float(rng.uniform(0.0, 1.5 * GAINS.hover_thrust_n))
    sp.y_mode = int(rng.choice([Y_ANGLE, Y_RATE]))
    sp.yaw = float(rng.uniform(-4.0, 4.0))
    sp.yaw_rate = float(rng.normal(0.0, 1.5))
    sp.max_speed = float(rng.choice([0.0, 1.0, 3.0, 10.0]))
    sp.relax = bool(rng.random() < 0.1)


@pytest.mark.parametrize("seed", range(3))
def test_aerial_controller_is_the_python_one_to_the_bit(compiled: str, seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    got, want = AerialController(GAINS, P), RefAerialController(GAINS, P)
    sp = AirSetpoint()
    est = _estimate(rng)
    got.engage(est)
    want.engage(est)
    pids = ("roll_rate", "pitch_rate", "yaw_rate", "climb_rate", "vel_fwd", "vel_right")
    for k in range(4000):
        big = k % 1000 > 800  # saturating errors
        est = _estimate(rng, big)
        if k % 8 == 0:
            if k % 160 == 0:
                _random_air_setpoint(rng, sp)
            odt = 0.02 if k % 64 else float(rng.uniform(1e-5, 0.5))
            got.outer(sp, est, odt)
            want.outer(sp, est, odt)
        if k % 997 == 0:
            got.disengage()
            want.disengage()
            got.engage(est)
            want.engage(est)
        dt = _dt(rng, k)
        assert _bits(*got.inner(est, dt)) == _bits(*want.inner(est, dt))
        assert _bits(got.thrust_n, got.roll_ref, got.pitch_ref, got.yaw_rate_ref,
                     got.climb_ref) == _bits(want.thrust_n, want.roll_ref, want.pitch_ref,
                                             want.yaw_rate_ref, want.climb_ref)
        assert (got.thrust_direct is None) == (want.thrust_direct is None)
        for name in pids:
            _same_pid(getattr(got, name), getattr(want, name))
    assert list(got.out[4:]) == [0.0, 0.0, 0.0]


# --- water ----------------------------------------------------------------------------------


def test_water_mixer_and_power_limit_are_the_python_ones_to_the_bit(compiled: str) -> None:
    rng = np.random.default_rng(4)
    arm = rear_arm(P)
    got_model, want_model = ThrusterPowerModel(P, 1025.0), RefThrusterPowerModel(P, 1025.0)
    assert _bits(got_model.c_heave, got_model.c_rear) == _bits(want_model.c_heave,
                                                                want_model.c_rear)
    for _ in range(3000):
        z, x, n = (float(v) for v in rng.normal(0.0, [1.0, 0.6, 0.03])
                   * rng.choice([0.2, 1.0, 5.0]))
        args = (z, x, n, P.heave_thrust_max_n, P.rear_thrust_max_n, arm)
        out = mix_water_fast(*args)
        assert _bits(*out) == _bits(*ref_mix_water_fast(*args))
        assert _bits(got_model.power_w(*out)) == _bits(want_model.power_w(*out))
        limit = float(rng.choice([0.0, -1.0, 0.5, 2.0, 5.0, 1e3]))
        (h, left, right), s = got_model.scale_to(out, limit)
        (h0, left0, right0), s0 = want_model.scale_to(out, limit)
        assert _bits(h, left, right, s) == _bits(h0, left0, right0, s0)


def _random_water_setpoint(rng: np.random.Generator, sp: Any) -> None:
    sp.d_mode = int(rng.choice([D_DEPTH, D_FORCE]))
    sp.depth = float(rng.uniform(-0.2, 5.0))
    sp.heave_n = float(rng.normal(0.0, 3.0))
    sp.hd_mode = int(rng.choice([HD_HEADING, HD_MOMENT]))
    sp.heading = float(rng.uniform(-7.0, 7.0))
    sp.yaw_nm = float(rng.normal(0.0, 0.1))
    sp.s_mode = int(rng.choice([S_SPEED, S_FORCE]))
    sp.speed = float(rng.uniform(-0.5, 1.0))
    sp.surge_n = float(rng.normal(0.0, 1.0))


@pytest.mark.parametrize(("seed", "neutral"), [(0, None), (1, None), (2, -0.4)],
                         ids=["floats-0", "floats-1", "sinks"])
def test_aquatic_controller_is_the_python_one_to_the_bit(compiled: str, seed: int,
                                                         neutral: float | None) -> None:
    rng = np.random.default_rng(200 + seed)
    n0 = neutral_heave_thrust_n(P, 998.2) if neutral is None else neutral
    got = AquaticController(GAINS, P, n0, 998.2)
    want = RefAquaticController(GAINS, P, n0, 998.2)
    assert got.sinks == want.sinks == (neutral is not None)
    sp, ref_sp = WaterSetpoint(), RefWaterSetpoint()
    est = _estimate(rng)
    got.engage(est)
    want.engage(est)
    for k in range(4000):
        est = _estimate(rng, k % 1000 > 800)
        if k % 40 == 0:  # new modes and setpoints, as the navigation sets them
            _random_water_setpoint(rng, sp)
            for name in RefWaterSetpoint.__slots__:
                setattr(ref_sp, name, getattr(sp, name))
        if k % 100 == 0:
            limit = float(rng.choice([math.inf, 0.0, 0.3, 1.0, 3.0, 1e3]))
            got.power_limit_w = want.power_limit_w = limit
        if k == 2500:  # seen sinking (flight.watch_sinking)
            got.neutral_n = want.neutral_n = min(want.neutral_n, 0.0)
            got.sinks = want.sinks = True
        if k % 1301 == 0:
            got.engage(est)
            want.engage(est)
        dt = _dt(rng, k)
        assert _bits(*got.step(sp, est, dt)) == _bits(*want.step(ref_sp, est, dt))
        assert _bits(*got.output, got.power_scale, got._psi_unw, got._psi_last) == _bits(
            *want.output, want.power_scale, want._psi_unw, want._psi_last)
        assert got._modes == want._modes
        for name in ("depth", "heading", "surge"):
            _same_pid(getattr(got, name), getattr(want, name))
    assert list(got.out[:4]) == [0.0, 0.0, 0.0, 0.0]


def test_min_max_and_clamp_are_pythons_on_ties_zeros_and_nan() -> None:
    specials = [0.0, -0.0, 1.0, -1.0, math.inf, -math.inf, math.nan, 5e-324]
    for a in specials:
        for b in specials:
            assert _bits(fc._pmin(a, b)) == _bits(min(a, b)), (a, b)
            assert _bits(fc._pmax(a, b)) == _bits(max(a, b)), (a, b)
            for hi in specials:
                assert _bits(fc._pclamp(a, b, hi)) == _bits(min(max(a, b), hi)), (a, b, hi)
    v = (0.0, -0.0, math.nan, -1.0)
    assert _bits(fc._min4(v), fc._max4(v)) == _bits(min(v), max(v))


def test_wrap_angle_is_wrap_pi_to_the_bit() -> None:
    rng = np.random.default_rng(5)
    angles = [0.0, -0.0, math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 3 * math.pi, 1e-300,
              math.nextafter(math.pi, 0.0), math.nextafter(-math.pi, 0.0)]
    angles += [float(a) for a in rng.uniform(-30.0, 30.0, 5000)]
    angles += [float(a) for a in rng.normal(0.0, 1.0, 500) * 10.0 ** rng.uniform(-8, 3, 500)]
    for a in angles:
        assert _bits(fc.wrap_angle(a)) == _bits(wrap_pi(a)), a


# --- the arrays the fused loop reads --------------------------------------------------------


def test_the_attributes_are_the_documented_array_entries() -> None:
    air = AerialController(GAINS, P)
    for name, index in (("thrust_n", fc.A_THRUST_N), ("roll_ref", fc.A_ROLL_REF),
                        ("pitch_ref", fc.A_PITCH_REF), ("yaw_rate_ref", fc.A_YAW_RATE_REF),
                        ("climb_ref", fc.A_CLIMB_REF), ("thrust_direct", fc.A_THRUST_DIRECT)):
        setattr(air, name, 1.25)
        assert air.state[index] == 1.25, name
    air.thrust_direct = None
    assert math.isnan(air.state[fc.A_THRUST_DIRECT])
    for name, off, goff in (("roll_rate", fc.A_ROLL_RATE, fc.KA_ROLL_RATE),
                            ("pitch_rate", fc.A_PITCH_RATE, fc.KA_PITCH_RATE),
                            ("yaw_rate", fc.A_YAW_RATE, fc.KA_YAW_RATE),
                            ("climb_rate", fc.A_CLIMB_RATE, fc.KA_CLIMB_RATE),
                            ("vel_fwd", fc.A_VEL_FWD, fc.KA_VEL_FWD),
                            ("vel_right", fc.A_VEL_RIGHT, fc.KA_VEL_RIGHT)):
        pid = getattr(air, name)
        assert pid.state is air.state and pid.consts is air.consts
        assert (pid.off, pid.goff) == (off, goff)
        pid.integral = 0.5
        assert air.state[off + fc.PID_INTEGRAL] == 0.5
        assert air.consts[goff + fc.G_KP] == pid.kp
    assert air.consts[fc.KA_THRUST_MAX] == max_thrust(P)
    minv = np.linalg.inv(allocation_matrix(P))
    m = air.consts[fc.KA_MIXER:fc.KA_MIXER + fc.MIX_SIZE]
    assert list(m[fc.MIX_YAW:fc.MIX_YAW + 4]) == list(minv[:, 3])
    assert list(m[fc.MIX_RP:fc.MIX_RP + 8:2]) == list(minv[:, 1])
    assert m[fc.MIX_WMAX] == P.rotor_speed_max_rad_s

    water = AquaticController(GAINS, P, 0.3, 1000.0)
    water.power_limit_w = 4.0
    water.neutral_n = 0.7
    water.sinks = True
    assert water.state[fc.W_POWER_LIMIT] == 4.0
    assert water.consts[fc.KW_NEUTRAL_N] == 0.7 and water.consts[fc.KW_SINKS] == 1.0
    assert water.power_model.coeffs.base is water.consts
    assert water.consts[fc.KW_POWER + 1] == water.power_model.c_rear
    sp = WaterSetpoint()
    values = {"d_mode": D_DEPTH, "depth": 1.5, "heave_n": -2.0, "hd_mode": HD_HEADING,
              "heading": 0.7, "yaw_nm": 0.05, "s_mode": S_SPEED, "speed": 0.4, "surge_n": 1.1}
    for name, v in values.items():
        setattr(sp, name, v)
        assert sp.array[getattr(fc, "SP_" + name.upper())] == v, name
        assert getattr(sp, name) == v and type(getattr(sp, name)) is type(v)
    assert (D_FORCE, HD_MOMENT, S_FORCE, SUBMERGED_FF_DEPTH_M) == (1, 1, 1, 0.08)


# --- from the AOT build, without numba -----------------------------------------------------

# A run of every controller path; ``Aerial``, ``Aquatic``, ``WaterSp``, ``Mixer``, ``PidClass``,
# ``Power`` and ``mix_water`` are the classes under test or the reference's.
DRIVER = """
import math
import numpy as np
from firmware_sim.autopilot.control import AirSetpoint, H_POS, H_ANGLE, V_ALT, V_THRUST
from firmware_sim.control.design import design_gains
from firmware_sim.estimation.estimator import Estimate
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P

g = design_gains(P)
out = []
def est(k):
    s = math.sin(0.013 * k)
    return Estimate(time_s=0.0, position_ned_m=(3.0 * s, -2.0 * s, 1.0 + s),
                    velocity_ned_m_s=(0.5 * s, 0.2 * s, -0.3 * s), quaternion=(1.0, 0, 0, 0),
                    euler_rad=(0.1 * s, -0.2 * s, 3.0 * s), rates_body_rad_s=(s, -0.5 * s, 0.2),
                    altitude_m=-1.0 - s, depth_m=0.05 + s, eph_m=0.5, epv_m=0.5, gps_ok=True,
                    dead_reckoning=False, in_water=True)
air = Aerial(g, P)
water = Aquatic(g, P, 0.35, 998.2)
sp, wsp = AirSetpoint(), WaterSp()
air.engage(est(0))
water.engage(est(0))
water.power_limit_w = 1.5
pid = PidClass(g.depth)
pid.reset(0.5, None)
for k in range(800):
    e = est(k)
    if k % 8 == 0:
        sp.h_mode = H_ANGLE if k > 400 else H_POS
        sp.v_mode = V_THRUST if k > 600 else V_ALT
        sp.n, sp.alt, sp.roll = 5.0, 3.0, 0.2
        air.outer(sp, e, 0.02)
    wsp.d_mode, wsp.hd_mode, wsp.s_mode = (k // 100) % 2, (k // 150) % 2, (k // 250) % 2
    wsp.depth, wsp.heading, wsp.speed, wsp.heave_n = 1.0, 2.5, 0.3, 0.5
    out += air.inner(e, 0.0025)
    out += water.step(wsp, e, 0.0025)
    out += [air.thrust_n, water.power_scale, pid.update(math.sin(k), 0.1 * k, 0.0025)]
mixer = Mixer(P)
out += mixer.mix(9.0, 0.3, -0.2, 0.05)
out += mix_water(1.0, -0.5, 0.02, 2.0, 1.5, 0.1)
pm = Power(P, 1025.0)
out += [pm.power_w(0.4, -0.7, 0.2)]
out += pm.scale_to((1.0, -0.5, 0.8), 3.0)[0]
bits = [float(v).hex() for v in out]
"""

AOT_PROBE = (
    "import json, sys\n"
    "from firmware_sim.autopilot.control import (AerialController as Aerial,\n"
    "    AquaticController as Aquatic, WaterSetpoint as WaterSp, AirMixer as Mixer,\n"
    "    Pid as PidClass, ThrusterPowerModel as Power, mix_water_fast as mix_water)\n"
    + DRIVER +
    "print(json.dumps({'numba': sorted({m.split('.')[0] for m in sys.modules}\n"
    "                                  & {'numba', 'llvmlite'}), 'bits': bits}))\n")


def test_the_kernels_run_from_the_aot_build_without_numba(built: None) -> None:
    env = dict(os.environ, **{kernels.MODE_ENV: "aot"})  # no fallback to the JIT
    run = subprocess.run([sys.executable, "-c", AOT_PROBE], capture_output=True, text=True,
                         timeout=300, check=True, env=env)
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result["numba"] == []
    reference: dict[str, Any] = {
        "Aerial": RefAerialController, "Aquatic": RefAquaticController,
        "WaterSp": RefWaterSetpoint, "Mixer": RefAirMixer, "PidClass": RefPid,
        "Power": RefThrusterPowerModel, "mix_water": ref_mix_water_fast}
    exec(DRIVER, reference)
    assert len(result["bits"]) == len(reference["bits"]) > 8000
    assert result["bits"] == reference["bits"]
