"""Trim and linearise the nonlinear vehicle model: ẋ = f(x, u) -> δż = A δz + B δu.

The state x (20, see ``firmware_sim.vehicle.state``) carries a unit quaternion, so it is not a
vector space: four numbers for three degrees of freedom. The Jacobians are therefore taken in a
minimal *error state* δz (19) about an operating point (x0, u0):

    δz = (δξ [m, NED], δθ [rad, body], δV [m/s, body], δν [rad/s, body],
          δω [rad/s, rotors 1-4], δF [N, heave, rear left, rear right])

with the attitude as a small rotation in the body frame: q = q0 ⊗ δq, δq = (1, δθ/2)/‖·‖.
The chart is the exact inverse δθ = 2 vec(δq) / w(δq) (twice the Gibbs vector), so the error
dynamics of δθ are computed exactly from q̇ = f_q(x, u) (q0 is held fixed) and differentiated
numerically like everything else. At a trim with zero body rates, δθ̇ = δν to first order, and
(δφ, δθ, δψ) coincide with small roll, pitch and yaw about a level q0.

Jacobians are central differences of the compiled ``derivative`` with a relative step and one
Richardson extrapolation (the quadratic damping is only C¹ at rest). The actuator commands are
clamped inside the model (rotors to [0, 1], thrusters to [-1, 1]); an input sitting on a clamp
(the stopped rotors of the dive trim) is differentiated one-sided into the admissible range,
which gives the slope the actuator actually has there.

Pure functions, no I/O. SI units throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from firmware_sim.vehicle.dynamics import derivative
from firmware_sim.vehicle.params import DEFAULT_PARAMS, VehicleParams
from firmware_sim.vehicle.rotation import quat_multiply
from firmware_sim.vehicle.state import (
    N_INPUT,
    N_STATE,
    QUAT,
    RATE,
    ROTOR,
    THRUST,
    U_HEAVE,
    VEL,
    make_input,
    make_state,
)
from world.world import WorldParams, dry_land, open_water

# Error-state layout (19).
E_POS = 0
E_ATT = 3
E_VEL = 6
E_RATE = 9
E_ROTOR = 12
E_THRUST = 16
N_ERROR = 19

ERROR_STATE_NAMES: tuple[str, ...] = (
    "north_m", "east_m", "down_m",
    "dtheta_x_rad", "dtheta_y_rad", "dtheta_z_rad",
    "u_m_s", "v_m_s", "w_m_s",
    "p_rad_s", "q_rad_s", "r_rad_s",
    "omega1_rad_s", "omega2_rad_s", "omega3_rad_s", "omega4_rad_s",
    "heave_n", "rear_left_n", "rear_right_n",
)
INPUT_NAMES: tuple[str, ...] = (
    "rotor1", "rotor2", "rotor3", "rotor4", "heave", "rear_left", "rear_right",
)
# Clamp ranges the model applies to each command (see dynamics.actuator_rates).
INPUT_LOWER = np.array([0.0, 0.0, 0.0, 0.0, -1.0, -1.0, -1.0])
INPUT_UPPER = np.ones(N_INPUT)

HOVER_ALTITUDE_M = 10.0
DIVE_DEPTH_M = 1.0


TRIM_TOLERANCE = 1e-8  # m/s², rad/s²: what is left at a trim that exists


class TrimError(ValueError):
    """The operating point does not exist for these parameters (e.g. the rotors cannot lift
    the vehicle, or the heave thruster cannot overcome its buoyancy)."""


@dataclass(frozen=True)
class OperatingPoint:
    """A trimmed state/input pair and how well it is trimmed.

    ``residual`` is the largest |translational (m/s²) or angular (rad/s²) acceleration| left at
    (x, u); ``x`` is the full 20-state, ``u`` the 7 normalised commands.
    """

    name: str
    x: np.ndarray
    u: np.ndarray
    residual: float
    description: str


@dataclass(frozen=True)
class LinearModel:
    """δż = A δz + B δu about ``op``; rows/columns named by ERROR_STATE_NAMES/INPUT_NAMES.

    A is (19, 19) in 1/s (mixed units: e.g. ∂V̇/∂δθ is m/s² per rad), B is (19, 7) in
    state-rate units per unit (normalised) command.
    """

    op: OperatingPoint
    A: np.ndarray
    B: np.ndarray


def boxplus(x0: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """The full state x0 ⊞ δz (quaternion q0 ⊗ normalised (1, δθ/2))."""
    x = np.empty(N_STATE)
    x[0:3] = x0[0:3] + dz[E_POS:E_POS + 3]
    dq = np.concatenate(([1.0], 0.5 * dz[E_ATT:E_ATT + 3]))
    dq /= np.linalg.norm(dq)
    x[QUAT:QUAT + 4] = quat_multiply(np.ascontiguousarray(x0[QUAT:QUAT + 4]), dq)
    x[VEL:] = x0[VEL:] + dz[E_VEL:]
    return x


def boxminus(x: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """δz with x = x0 ⊞ δz (inverse of ``boxplus``; δq is taken in the hemisphere w > 0)."""
    dz = np.empty(N_ERROR)
    dz[E_POS:E_POS + 3] = x[0:3] - x0[0:3]
    dq = _relative_quat(x0, x[QUAT:QUAT + 4])
    if dq[0] < 0.0:
        dq = -dq
    dz[E_ATT:E_ATT + 3] = 2.0 * dq[1:] / dq[0]
    dz[E_VEL:] = x[VEL:] - x0[VEL:]
    return dz


def _relative_quat(x0: np.ndarray, q: np.ndarray) -> np.ndarray:
    """δq = q0* ⊗ q."""
    q0 = x0[QUAT:QUAT + 4]
    conj = np.array([q0[0], -q0[1], -q0[2], -q0[3]])
    return quat_multiply(conj, np.ascontiguousarray(q))


def error_derivative(x0: np.ndarray, dz: np.ndarray, u: np.ndarray, p: VehicleParams,
                     w: WorldParams) -> npt.NDArray[np.float64]:
    """δż at x0 ⊞ δz under input u: exact time derivative of the chart coordinates."""
    x = boxplus(x0, dz)
    xdot = derivative(x, np.asarray(u, dtype=np.float64), p, w)
    out = np.empty(N_ERROR)
    out[E_POS:E_POS + 3] = xdot[0:3]
    dq = _relative_quat(x0, x[QUAT:QUAT + 4])
    dq_dot = _relative_quat(x0, xdot[QUAT:QUAT + 4])  # q0 is constant: δq̇ = q0* ⊗ q̇
    # d/dt (2 v / w) = 2 (v̇ w - v ẇ) / w²
    out[E_ATT:E_ATT + 3] = 2.0 * (dq_dot[1:] * dq[0] - dq[1:] * dq_dot[0]) / dq[0] ** 2
    out[E_VEL:] = xdot[VEL:]
    return out


def linearize(op: OperatingPoint, p: VehicleParams, w: WorldParams,
              rel_step: float = 1e-5) -> LinearModel:
    """Jacobians A = ∂δż/∂δz, B = ∂δż/∂u at ``op`` by finite differences.

    The step for component j is rel_step * max(1, |x0_j|) (rotor speeds are ~600 rad/s, the
    rest order one). Central differences are O(h²) accurate for smooth terms, but the
    quadratic damping d|v|v is only C¹ at v = 0 and biases them by O(h); one Richardson step,
    2 D(h/2) - D(h), removes that bias and keeps O(h²) everywhere (the same for the
    one-sided differences used on clamped inputs).
    """
    x0 = np.ascontiguousarray(op.x, dtype=np.float64)
    u0 = np.ascontiguousarray(op.u, dtype=np.float64)
    scale = np.ones(N_ERROR)
    scale[E_VEL:] = np.maximum(1.0, np.abs(x0[VEL:]))
    zero = np.zeros(N_ERROR)
    f0 = error_derivative(x0, zero, u0, p, w)

    def state_diff(j: int, h: float) -> np.ndarray:
        dz = zero.copy()
        dz[j] = h
        plus = error_derivative(x0, dz, u0, p, w)
        dz[j] = -h
        return (plus - error_derivative(x0, dz, u0, p, w)) / (2.0 * h)

    def input_diff(j: int, h: float) -> np.ndarray:
        lo, hi = u0.copy(), u0.copy()
        at_lower = u0[j] - h < INPUT_LOWER[j]
        at_upper = u0[j] + h > INPUT_UPPER[j]
        if at_lower and not at_upper:  # one-sided, into the admissible range
            hi[j] += h
            return (error_derivative(x0, zero, hi, p, w) - f0) / h
        if at_upper and not at_lower:
            lo[j] -= h
            return (f0 - error_derivative(x0, zero, lo, p, w)) / h
        hi[j] += h
        lo[j] -= h
        return (error_derivative(x0, zero, hi, p, w)
                - error_derivative(x0, zero, lo, p, w)) / (2.0 * h)

    A = np.empty((N_ERROR, N_ERROR))
    for j in range(N_ERROR):
        h = rel_step * scale[j]
        A[:, j] = 2.0 * state_diff(j, h / 2.0) - state_diff(j, h)
    B = np.empty((N_ERROR, N_INPUT))
    for j in range(N_INPUT):
        B[:, j] = 2.0 * input_diff(j, rel_step / 2.0) - input_diff(j, rel_step)
    return LinearModel(op=op, A=A, B=B)


def acceleration_residual(x: np.ndarray, u: np.ndarray, p: VehicleParams, w: WorldParams
                          ) -> np.ndarray:
    """(V̇ [m/s²], ν̇ [rad/s²]) in the body frame at (x, u): zero at a trim."""
    xdot = derivative(np.ascontiguousarray(x, dtype=np.float64),
                      np.ascontiguousarray(u, dtype=np.float64), p, w)
    return xdot[VEL:RATE + 3].copy()


def hover_trim(p: VehicleParams = DEFAULT_PARAMS, w: WorldParams | None = None,
               altitude_m: float = HOVER_ALTITUDE_M) -> OperatingPoint:
    """Level hover at ``altitude_m`` above z = 0 (default world: ``dry_land``), still air.

    Unknowns: the four rotor commands, with the rotor speeds at their steady value
    (ω_i = u_i ω_max, so the motors are in equilibrium too). Residual: the six body
    accelerations, solved by least squares from the analytic ω_h = sqrt(m g / 4k).
    """
    w = dry_land().compiled() if w is None else w
    x = make_state((0.0, 0.0, -altitude_m))
    omega_h = np.sqrt(p.mass_kg * w.gravity / (4.0 * p.lift_constant))
    guess = np.full(4, omega_h / p.rotor_speed_max_rad_s)
    if guess[0] >= 1.0:
        raise TrimError(f"the rotors cannot hover the vehicle: ω_h = {omega_h:.1f} rad/s is "
                        f"beyond rotor_speed_max ({p.rotor_speed_max_rad_s:g} rad/s)")

    def assemble(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xx = x.copy()
        xx[ROTOR:ROTOR + 4] = c * p.rotor_speed_max_rad_s
        return xx, make_input(rotors=tuple(c))

    def residual(c: np.ndarray) -> np.ndarray:
        return acceleration_residual(*assemble(c), p, w)

    from scipy.optimize import least_squares  # only to trim (gains are cached, see design)

    sol = least_squares(residual, guess, bounds=(0.0, 1.0), x_scale=0.1, xtol=1e-15,
                        ftol=1e-15, gtol=1e-15)
    xx, uu = assemble(sol.x)
    left = float(np.max(np.abs(residual(sol.x))))
    if left > TRIM_TOLERANCE:
        raise TrimError(f"no level hover trim: {left:.2e} of acceleration left at the best fit")
    return OperatingPoint(
        name="hover", x=xx, u=uu, residual=left,
        description=f"level hover at {altitude_m:g} m altitude, still air, rotors at ω_h")


def net_buoyancy(p: VehicleParams, w: WorldParams) -> float:
    """Net upward force when fully submerged, ρ g V - m g (N); the heave trim cancels it."""
    return w.fluid_density * w.gravity * p.hull_volume_m3 - p.mass_kg * w.gravity


def depth_trim(p: VehicleParams = DEFAULT_PARAMS, w: WorldParams | None = None,
               depth_m: float = DIVE_DEPTH_M) -> OperatingPoint:
    """Neutral depth hold: at rest, centre of mass ``depth_m`` below the surface (default
    world: fresh ``open_water``), heading north, rotors stopped.

    Unknowns: heave, rear-left and rear-right commands (thrust states at their steady value)
    and the roll and pitch the vehicle settles at (level for the default, symmetric layout; an
    off-centre heave thruster pitches it until buoyancy rights the moment). Residual: the six
    body accelerations. The analytic guess is level with heave = net buoyancy / maximum.
    Raises TrimError when no trim exists (the heave thruster cannot hold the vehicle down or
    up, or the moments cannot be balanced).
    """
    w = open_water("fresh").compiled() if w is None else w
    limits = np.array([p.heave_thrust_max_n, p.rear_thrust_max_n, p.rear_thrust_max_n])
    heave = net_buoyancy(p, w) / p.heave_thrust_max_n
    if abs(heave) >= 1.0:
        direction = "down" if heave > 0.0 else "up"
        raise TrimError(f"the heave thruster ({p.heave_thrust_max_n:g} N) cannot hold the "
                        f"vehicle {direction} against its net buoyancy "
                        f"({net_buoyancy(p, w):.3f} N)")
    guess = np.array([heave, 0.0, 0.0, 0.0, 0.0])

    def assemble(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xx = make_state((0.0, 0.0, depth_m), euler_rad=(c[3], c[4], 0.0))
        xx[THRUST:THRUST + 3] = c[0:3] * limits
        u = np.zeros(N_INPUT)
        u[U_HEAVE:U_HEAVE + 3] = c[0:3]
        return xx, u

    def residual(c: np.ndarray) -> np.ndarray:
        return acceleration_residual(*assemble(c), p, w)

    bound = np.array([1.0, 1.0, 1.0, 0.5 * np.pi, 0.5 * np.pi])
    from scipy.optimize import least_squares  # only to trim (gains are cached, see design)

    sol = least_squares(residual, guess, bounds=(-bound, bound), x_scale=0.1, xtol=1e-15,
                        ftol=1e-15, gtol=1e-15)
    xx, uu = assemble(sol.x)
    left = float(np.max(np.abs(residual(sol.x))))
    if left > TRIM_TOLERANCE:
        raise TrimError(f"no depth-hold trim: {left:.2e} of acceleration left at the best fit")
    tilt = [f"{name} {np.degrees(a):.2f}°" for name, a in (("roll", sol.x[3]),
                                                            ("pitch", sol.x[4]))
            if abs(a) > 1e-6]
    attitude = ", ".join(tilt) if tilt else "level"
    return OperatingPoint(
        name="depth_hold", x=xx, u=uu, residual=left,
        description=(f"fully submerged at {depth_m:g} m depth, at rest, {attitude}, heave "
                     "thrust trimmed against the net buoyancy, rotors stopped"))
