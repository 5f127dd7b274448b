"""Autopilot gains from the linearised vehicle: channels, pole placement, margins, steps.

This is the paper's closing remark carried out: the equations of motion (eqs. 17-21 plus the
hull's hydrostatics and hydrodynamics) are linearised about two trims (``linearize``), cut into
single-axis channels, and each loop of a classical cascade gets PID gains by *dominant pole
placement*, then is analysed (closed-loop poles, gain/phase margins, step metrics).

Channels (inputs are the mixer's: desired collective thrust T (N) and body torques τ (N m) in
air; heave force Z (N), surge force X (N) and yaw moment N (N m) in water). The actuator states
are re-expressed as the force/torque they deliver in steady state (rotor speeds -> (T, τx, τy,
τz) through the linearised allocation, thrusts -> (Z, X, N)), so each channel carries exactly
one first-order actuator state:

    air,   roll:     τx -> p -> φ -> east velocity -> east position
    air,   pitch:    τy -> q -> θ -> north velocity -> north position
    air,   yaw:      τz -> r -> ψ
    air,   altitude: T  -> climb rate -> altitude
    water, depth:    Z  -> depth
    water, heading:  N  -> ψ
    water, surge:    X  -> surge speed

Each channel is a subset of the 19 error states; ``channel_leak`` checks that nothing outside
it that the channel excites feeds back into it, so its transfer function is exact for the
linear model (not an approximation by neglect).

Loops are closed innermost first on the full channel with the actuator lag and a first-order
Padé of the zero-order hold's half-sample delay at RATE_HZ. The PID has its derivative on the
measurement, low-pass filtered at N rad/s (see ``lti``). Gains solve 1 + C(s) G(s) = 0 at the
target poles, which is linear in (kp, ki, kd):

    P:   one real pole at -σ
    PI:  a complex pair with natural frequency ω and damping ζ
    PD:  the same pair (used for nothing by default; available)
    PID: the pair and a real pole at -σ

G(s) is the exact plant the loop sees (inner loops closed), so the targets are met exactly;
the other closed-loop poles fall where they fall, and are reported. Where pole placement is
ill-conditioned (the yaw channel, see TARGETS) the loop is shaped in frequency instead: P or PI
with |C(jωc) G(jωc)| = 1 at a target crossover. A PID target that needs kd < 0 falls back to a
PI placing the same pair. Each loop crosses over three to six times below the loop inside it.
Output and integrator limits are physical (what the mixer can deliver around the trim) or
stated choices.

Pure functions; ``design_gains`` is cached on (params, world), both hashable.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from firmware_sim.control import lti
from firmware_sim.control.linearize import (
    E_ATT,
    E_POS,
    E_RATE,
    E_ROTOR,
    E_THRUST,
    E_VEL,
    N_ERROR,
    LinearModel,
    OperatingPoint,
    depth_trim,
    hover_trim,
    linearize,
    net_buoyancy,
)
from firmware_sim.control.mixer import (
    allocation_matrix,
    max_thrust,
    mix_air,
    mix_water,
    rear_arm,
)
from firmware_sim.vehicle.params import DEFAULT_PARAMS, VehicleParams
from firmware_sim.vehicle.state import N_INPUT, ROTOR, THRUST, U_HEAVE, U_ROTOR
from world.world import World, WorldParams, dry_land, open_water

RATE_HZ = 400.0
"""Autopilot loop rate (Hz); its zero-order hold adds half a sample of delay."""

GM_REQUIRED_DB = 6.0
PM_REQUIRED_DEG = 45.0


class DesignError(RuntimeError):
    """A loop could not be designed (negative gains or an unstable closed loop)."""


# --------------------------------------------------------------------------------------------
# Targets


@dataclass(frozen=True)
class LoopTarget:
    """What a loop is designed for.

    method "poles" (dominant pole placement): ω (rad/s) and ζ describe the complex pair (PI,
    PD, PID), σ = real_pole_rad_s the real pole (P: its only pole; PID: the third).
    method "crossover" (P or PI loop shaping): ω is the gain-crossover frequency, the PI zero
    sits at ω / zero_ratio. N (rad/s) is the derivative low-pass (PID, PD).
    """

    kind: str
    omega_rad_s: float = 0.0
    zeta: float = 0.0
    real_pole_rad_s: float = 0.0
    derivative_filter_rad_s: float = 0.0
    method: str = "poles"
    zero_ratio: float = 0.0

    def placed_poles(self) -> tuple[complex, ...]:
        """The closed-loop poles the gains put exactly where asked."""
        if self.method != "poles":
            return ()
        poles: list[complex] = []
        if self.kind in ("PI", "PD", "PID"):
            w, z = self.omega_rad_s, self.zeta
            pair = complex(-z * w, w * np.sqrt(1.0 - z * z))
            poles += [pair, pair.conjugate()]
        if self.kind in ("P", "PID"):
            poles.append(complex(-self.real_pole_rad_s, 0.0))
        return tuple(poles)


# Rationale (also in docs/control.md). Air: the motor pole is at 1/0.03 s = 33 rad/s; the rate
# loop's pair sits at 25 rad/s (ζ 0.7), just inside it, which the PID's derivative makes
# possible with 50°+ of phase margin. Each outer loop crosses over 3-6x below the loop inside
# it: angle (real pole 8 rad/s, crossover ~5), velocity (pair 1.4 rad/s, ζ 0.9, crossover
# ~1.5), position (0.4). Yaw: the rotor-inertia reaction gives the plant a lead zero at
# -2bω_h/I_M (-4.25 rad/s), above which it behaves like the motor lag alone; pole placement
# of a PI on it is ill-conditioned (the third pole runs away, and with a faster motor the
# gains turn negative), so the yaw-rate PI is shaped in frequency instead: crossover 10 rad/s,
# zero at 2 rad/s; the yaw-angle P around it (whose plant has that slow zero) likewise, at
# 2.5 rad/s. Altitude: climb-rate pair
# at 4 rad/s, altitude 1 rad/s. Water: the thrusters lag 0.1 s (10 rad/s) and have little
# authority (0.38 N down past the buoyancy trim, ±0.024 N m of yaw), so depth and heading
# run near 1 rad/s; surge at 1.5 rad/s.
TARGETS: dict[str, LoopTarget] = {
    "roll_rate": LoopTarget("PID", 25.0, 0.7, 25.0, 250.0),
    "pitch_rate": LoopTarget("PID", 25.0, 0.7, 25.0, 250.0),
    "yaw_rate": LoopTarget("PI", 10.0, method="crossover", zero_ratio=5.0),
    "roll_angle": LoopTarget("P", real_pole_rad_s=8.0),
    "pitch_angle": LoopTarget("P", real_pole_rad_s=8.0),
    "yaw_angle": LoopTarget("P", 2.5, method="crossover"),
    "velocity_right": LoopTarget("PI", 1.4, 0.9),
    "velocity_forward": LoopTarget("PI", 1.4, 0.9),
    "position_right": LoopTarget("P", real_pole_rad_s=0.4),
    "position_forward": LoopTarget("P", real_pole_rad_s=0.4),
    "climb_rate": LoopTarget("PI", 4.0, 0.8),
    "altitude": LoopTarget("P", real_pole_rad_s=1.0),
    "depth": LoopTarget("PID", 1.0, 0.8, 0.5, 10.0),
    "heading": LoopTarget("PID", 1.2, 0.8, 0.5, 12.0),
    "surge": LoopTarget("PI", 1.5, 0.8),
}

# Command limits that are choices, not physics (rad/s, rad, m/s).
MAX_ROLL_PITCH_RATE_RAD_S = 3.5
MAX_YAW_RATE_RAD_S = 1.5
MAX_TILT_RAD = np.radians(25.0)
MAX_HORIZONTAL_SPEED_M_S = 3.0
MAX_CLIMB_RATE_M_S = 1.5
INTEGRATOR_FRACTION = 0.3  # integral term limited to this fraction of the output range


# --------------------------------------------------------------------------------------------
# Results


@dataclass(frozen=True)
class LoopAnalysis:
    """Linear analysis of one closed loop (inner loops closed, actuator lag and half-sample
    Padé included).

    Poles in rad/s (complex): closed_loop_poles are the roots of the feedback (this loop with
    the inner ones closed), placed_poles the ones the gains put exactly, prefilter_poles the
    reference prefilters' (fixed, not part of any feedback). Margins as in ``lti.Margins``
    (None = infinite); the step is the response of the loop's measurement to a unit step of its
    reference. ``plant_num/den`` is
    the transfer function the loop's controller sees (highest power first).
    """

    closed_loop_poles: tuple[complex, ...]
    placed_poles: tuple[complex, ...]
    prefilter_poles: tuple[complex, ...]
    gain_margin_db: float | None
    phase_crossover_rad_s: float | None
    phase_margin_deg: float | None
    gain_crossover_rad_s: float | None
    delay_margin_s: float | None
    rise_time_s: float
    overshoot_pct: float
    settling_time_s: float
    plant_num: tuple[float, ...]
    plant_den: tuple[float, ...]

    @property
    def margins_ok(self) -> bool:
        """GM > 6 dB (or infinite) and PM > 45°."""
        gm_ok = self.gain_margin_db is None or self.gain_margin_db > GM_REQUIRED_DB
        return gm_ok and self.phase_margin_deg is not None and \
            self.phase_margin_deg > PM_REQUIRED_DEG

    @property
    def stable(self) -> bool:
        return all(p.real < 0.0 for p in self.closed_loop_poles)


@dataclass(frozen=True)
class LoopGains:
    """One loop of the autopilot.

    r_f = b r + (1 - b) r_lp,   ṙ_lp = z (r - r_lp)    (b = reference_weight,
                                                        z = reference_filter_rad_s)
    u = feedforward + kp (r_f - y) + ki ∫(r_f - y) dt - kd ẏ_f

    r is the reference, y the measurement, ẏ_f the measurement's derivative through a
    first-order low-pass at derivative_filter_rad_s (D on the measurement: no kick on steps);
    b = 1 means no reference prefilter (r_f = r). u is
    clamped to [output_min, output_max] (these bound the total, feed-forward included) and the
    integral term to ±integrator_limit. The next loop in gets command_sign * u as its reference.
    Units: input_unit is the measurement's, output_unit the command's; kp in output/input,
    ki output/(input s), kd output s/input.
    """

    name: str
    regime: str
    kind: str
    kp: float
    ki: float
    kd: float
    derivative_filter_rad_s: float
    reference_weight: float
    reference_filter_rad_s: float
    output_min: float
    output_max: float
    integrator_limit: float
    feedforward: float
    command_sign: float
    measurement: str
    input_unit: str
    output_unit: str
    target: LoopTarget
    analysis: LoopAnalysis

    @property
    def terms(self) -> lti.PidTerms:
        return lti.PidTerms(self.kp, self.ki, self.kd, self.derivative_filter_rad_s,
                            self.reference_weight, self.reference_filter_rad_s)


@dataclass(frozen=True)
class AutopilotGains:
    """Every loop's gains and analysis, plus the trim feed-forwards.

    hover_thrust_n: collective thrust at the hover trim (N); net_buoyancy_n: ρ g V - m g (N,
    up) that the heave trim heave_trim_n (N, + down) cancels; rate_hz: the loop rate designed
    for.
    """

    rate_hz: float
    hover_thrust_n: float
    heave_trim_n: float
    net_buoyancy_n: float
    roll_rate: LoopGains
    pitch_rate: LoopGains
    yaw_rate: LoopGains
    roll_angle: LoopGains
    pitch_angle: LoopGains
    yaw_angle: LoopGains
    velocity_right: LoopGains
    velocity_forward: LoopGains
    position_right: LoopGains
    position_forward: LoopGains
    climb_rate: LoopGains
    altitude: LoopGains
    depth: LoopGains
    heading: LoopGains
    surge: LoopGains

    def loops(self) -> tuple[LoopGains, ...]:
        """All loops, in field order."""
        return tuple(getattr(self, f.name) for f in dataclasses.fields(self)
                     if isinstance(getattr(self, f.name), LoopGains))


# --------------------------------------------------------------------------------------------
# Operating points and the channel models


@dataclass(frozen=True)
class WrenchModel:
    """A linear model whose actuator states and inputs are forces/torques.

    A (19, 19) and B (19, n_v) act on the error state with the actuator block replaced by the
    steady force/torque it delivers (air: T, τx, τy, τz at E_ROTOR..; water: Z, X, N at
    E_THRUST..); inputs are the mixer's (same order). ``v0`` is the mixer input at the trim.
    """

    regime: str
    linear: LinearModel
    A: np.ndarray
    B: np.ndarray
    v0: np.ndarray
    input_names: tuple[str, ...]


@dataclass(frozen=True)
class OperatingModels:
    """Both trims, their linear models and the wrench-coordinate models."""

    hover: OperatingPoint
    dive: OperatingPoint
    air: WrenchModel
    water: WrenchModel


def design_worlds(world: World | None) -> tuple[WorldParams, WorldParams]:
    """(air, water) worlds for the trims. ``world`` supplies the medium (fluid, gravity, air
    density); the trims are taken clear of terrain (dry land for hover, open water for the
    dive), in still air and water, so that any world gives meaningful trims."""
    air, water = dry_land(), open_water("fresh")
    if world is not None:
        air = dataclasses.replace(air, gravity_m_s2=world.gravity_m_s2,
                                  air_density_kg_m3=world.air_density_kg_m3, fluid=world.fluid)
        water = dataclasses.replace(water, gravity_m_s2=world.gravity_m_s2,
                                    air_density_kg_m3=world.air_density_kg_m3,
                                    fluid=world.fluid)
    return air.compiled(), water.compiled()


def _jacobian(fun: Callable[[np.ndarray], np.ndarray], v0: np.ndarray, rel_step: float = 1e-6
              ) -> np.ndarray:
    """Central-difference Jacobian of a vector function."""
    cols = []
    for j in range(v0.size):
        h = rel_step * max(1.0, abs(v0[j]))
        hi, lo = v0.copy(), v0.copy()
        hi[j] += h
        lo[j] -= h
        cols.append((np.asarray(fun(hi)) - np.asarray(fun(lo))) / (2.0 * h))
    return np.column_stack(cols)


def _air_model(lin: LinearModel, p: VehicleParams) -> WrenchModel:
    omega = lin.op.x[ROTOR:ROTOR + 4]
    v0 = allocation_matrix(p) @ (omega * omega)

    def mix(v: np.ndarray) -> np.ndarray:
        u = np.zeros(N_INPUT)
        u[U_ROTOR:U_ROTOR + 4] = mix_air(v[0], v[1:4], p)
        return u

    J = _jacobian(mix, v0)
    T = np.eye(N_ERROR)
    T[E_ROTOR:E_ROTOR + 4, E_ROTOR:E_ROTOR + 4] = allocation_matrix(p) * (2.0 * omega)
    A = T @ lin.A @ np.linalg.inv(T)
    B = T @ lin.B @ J
    return WrenchModel("air", lin, A, B, v0, ("thrust_n", "tau_x_nm", "tau_y_nm", "tau_z_nm"))


def _water_model(lin: LinearModel, p: VehicleParams) -> WrenchModel:
    f = lin.op.x[THRUST:THRUST + 3]
    y = rear_arm(p)
    W = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, y, -y]])
    v0 = W @ f

    def mix(v: np.ndarray) -> np.ndarray:
        u = np.zeros(N_INPUT)
        u[U_HEAVE:U_HEAVE + 3] = mix_water(v[0], v[1], v[2], p)
        return u

    J = _jacobian(mix, v0)
    T = np.eye(N_ERROR)
    T[E_THRUST:E_THRUST + 3, E_THRUST:E_THRUST + 3] = W
    A = T @ lin.A @ np.linalg.inv(T)
    B = T @ lin.B @ J
    return WrenchModel("water", lin, A, B, v0, ("heave_n", "surge_n", "yaw_nm"))


def _read_only(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@functools.lru_cache(maxsize=16)
def operating_models(p: VehicleParams = DEFAULT_PARAMS, world: World | None = None
                     ) -> OperatingModels:
    """Trim, linearise and transform both operating points (cached; arrays are read-only)."""
    w_air, w_water = design_worlds(world)
    hover = hover_trim(p, w_air)
    dive = depth_trim(p, w_water)
    lin_air, lin_water = linearize(hover, p, w_air), linearize(dive, p, w_water)
    air, water = _air_model(lin_air, p), _water_model(lin_water, p)
    frozen = []
    for m in (air, water):
        lin = LinearModel(op=m.linear.op, A=_read_only(m.linear.A), B=_read_only(m.linear.B))
        frozen.append(dataclasses.replace(m, linear=lin, A=_read_only(m.A), B=_read_only(m.B),
                                          v0=_read_only(m.v0)))
    return OperatingModels(hover=hover, dive=dive, air=frozen[0], water=frozen[1])


# --------------------------------------------------------------------------------------------
# Channels


@dataclass(frozen=True)
class Level:
    """One loop of a channel: the error states it adds, its measurement and sign.

    ``output`` is ("state", i) for y = sign·δz_i or ("rate", i) for y = sign·δż_i (the
    linearised rate, e.g. a world velocity); ``command_sign`` multiplies this loop's output
    before it becomes the inner loop's reference.
    """

    loop: str
    new_states: tuple[int, ...]
    output: tuple[str, int]
    sign: float = 1.0
    command_sign: float = 1.0
    measurement: str = ""
    input_unit: str = ""
    output_unit: str = ""


@dataclass(frozen=True)
class Channel:
    name: str
    regime: str
    input_index: int
    levels: tuple[Level, ...]

    @property
    def states(self) -> tuple[int, ...]:
        return tuple(i for lv in self.levels for i in lv.new_states)


CHANNELS: tuple[Channel, ...] = (
    Channel("roll", "air", 1, (
        Level("roll_rate", (E_ROTOR + 1, E_RATE + 0), ("state", E_RATE + 0),
              measurement="body roll rate p", input_unit="rad/s", output_unit="N m (τx)"),
        Level("roll_angle", (E_ATT + 0,), ("state", E_ATT + 0),
              measurement="roll angle φ", input_unit="rad", output_unit="rad/s (p ref)"),
        Level("velocity_right", (E_VEL + 1,), ("rate", E_POS + 1),
              measurement="velocity to the right of the heading (east at ψ = 0)",
              input_unit="m/s", output_unit="rad (φ ref)"),
        Level("position_right", (E_POS + 1,), ("state", E_POS + 1),
              measurement="position to the right of the heading", input_unit="m",
              output_unit="m/s (velocity ref)"),
    )),
    Channel("pitch", "air", 2, (
        Level("pitch_rate", (E_ROTOR + 2, E_RATE + 1), ("state", E_RATE + 1),
              measurement="body pitch rate q", input_unit="rad/s", output_unit="N m (τy)"),
        Level("pitch_angle", (E_ATT + 1,), ("state", E_ATT + 1),
              measurement="pitch angle θ", input_unit="rad", output_unit="rad/s (q ref)"),
        # Nose down (θ < 0) accelerates forward: the velocity loop's output is a forward
        # tilt, θ_ref = -u, so its gains come out positive.
        Level("velocity_forward", (E_VEL + 0,), ("rate", E_POS + 0), command_sign=-1.0,
              measurement="velocity along the heading (north at ψ = 0)", input_unit="m/s",
              output_unit="rad (forward tilt, θ ref = -u)"),
        Level("position_forward", (E_POS + 0,), ("state", E_POS + 0),
              measurement="position along the heading", input_unit="m",
              output_unit="m/s (velocity ref)"),
    )),
    Channel("yaw", "air", 3, (
        Level("yaw_rate", (E_ROTOR + 3, E_RATE + 2), ("state", E_RATE + 2),
              measurement="body yaw rate r", input_unit="rad/s", output_unit="N m (τz)"),
        Level("yaw_angle", (E_ATT + 2,), ("state", E_ATT + 2),
              measurement="heading ψ", input_unit="rad", output_unit="rad/s (r ref)"),
    )),
    Channel("altitude", "air", 0, (
        Level("climb_rate", (E_ROTOR + 0, E_VEL + 2), ("rate", E_POS + 2), sign=-1.0,
              measurement="climb rate -ż (up)", input_unit="m/s",
              output_unit="N (collective thrust)"),
        Level("altitude", (E_POS + 2,), ("state", E_POS + 2), sign=-1.0,
              measurement="altitude -z (up)", input_unit="m",
              output_unit="m/s (climb-rate ref)"),
    )),
    Channel("depth", "water", 0, (
        Level("depth", (E_THRUST + 0, E_VEL + 2, E_POS + 2), ("state", E_POS + 2),
              measurement="depth z (down)", input_unit="m", output_unit="N (heave force, + down)"),
    )),
    Channel("heading", "water", 2, (
        Level("heading", (E_THRUST + 2, E_RATE + 2, E_ATT + 2), ("state", E_ATT + 2),
              measurement="heading ψ", input_unit="rad",
              output_unit="N m (yaw moment, rear differential)"),
    )),
    Channel("surge", "water", 1, (
        Level("surge", (E_THRUST + 1, E_VEL + 0), ("state", E_VEL + 0),
              measurement="surge speed u (body x)", input_unit="m/s",
              output_unit="N (surge force, rear common)"),
    )),
)

_ZERO = 1e-6  # |entries| below this in A', B' are numerical-derivative noise


def channel_leak(model: WrenchModel, channel: Channel) -> float:
    """Largest coupling from states outside the channel, that the channel's input reaches,
    back into the channel (should be ~0: then the channel's transfer functions are exact)."""
    A = np.asarray(model.A)
    b = np.asarray(model.B)[:, channel.input_index]
    reached = {int(i) for i in np.nonzero(np.abs(b) > _ZERO)[0]}
    frontier = list(reached)
    while frontier:
        j = frontier.pop()
        for i in np.nonzero(np.abs(A[:, j]) > _ZERO)[0]:
            if i not in reached:
                reached.add(int(i))
                frontier.append(int(i))
    inside = list(channel.states)
    outside = sorted(reached - set(inside))
    if not outside:
        return 0.0
    return float(np.max(np.abs(A[np.ix_(inside, outside)])))


def _output_row(model: WrenchModel, level: Level, states: list[int]) -> np.ndarray:
    kind, i = level.output
    if kind == "state":
        row = np.zeros(N_ERROR)
        row[i] = 1.0
    else:
        row = np.asarray(model.A)[i].copy()
    return level.sign * row[states]


def channel_plant(model: WrenchModel, channel: Channel, level_index: int
                  ) -> lti.StateSpaceModel:
    """The open-loop physical plant from the channel's input to one level's measurement (no
    inner loops, no delay): for the report's channel transfer functions."""
    states = [s for lv in channel.levels[:level_index + 1] for s in lv.new_states]
    A = np.asarray(model.A)[np.ix_(states, states)]
    B = np.asarray(model.B)[states, channel.input_index].reshape(-1, 1)
    C = _output_row(model, channel.levels[level_index], states).reshape(1, -1)
    return lti.StateSpaceModel(A=A, B=B, C=C, D=np.zeros((1, 1)), E=np.eye(len(states)))


# --------------------------------------------------------------------------------------------
# Pole placement and analysis


def _shape(G: lti.StateSpaceModel, target: LoopTarget) -> lti.PidTerms:
    """P or PI by loop shaping: |C(jωc) G(jωc)| = 1, the PI zero ki/kp at ωc / zero_ratio."""
    if target.kind not in ("P", "PI"):
        raise DesignError(f"crossover design is for P and PI loops, not {target.kind}")
    wc = target.omega_rad_s
    zero = wc / target.zero_ratio if target.kind == "PI" else 0.0
    kp = 1.0 / abs((1.0 + zero / (1j * wc)) * lti.evaluate_tf(G, 1j * wc))
    return lti.PidTerms(kp=kp, ki=kp * zero)


def place(G: lti.StateSpaceModel, target: LoopTarget) -> lti.PidTerms:
    """Gains that make ``target.placed_poles()`` roots of 1 + C(s) G(s).

    C(s) = kp + ki/s + kd d(s), d(s) = s N/(s + N), so at each target pole s*:
    kp + ki/s* + kd d(s*) = -1/G(s*), one complex (two real) equation per complex pole and
    one real equation per real pole; solved as a square linear system.
    """
    if target.method == "crossover":
        return _shape(G, target)
    n = target.derivative_filter_rad_s
    names = {"P": ("kp",), "PI": ("kp", "ki"), "PD": ("kp", "kd"),
             "PID": ("kp", "ki", "kd")}[target.kind]
    rows, rhs = [], []
    for s in target.placed_poles():
        if s.imag < 0.0:
            continue  # the conjugate gives the same equations
        basis = {"kp": 1.0 + 0j, "ki": 1.0 / s, "kd": s * n / (s + n) if n else s}
        c = -1.0 / lti.evaluate_tf(G, s)
        row = np.array([basis[k] for k in names])
        if s.imag > 0.0:
            rows += [row.real, row.imag]
            rhs += [c.real, c.imag]
        else:
            rows.append(row.real)
            rhs.append(c.real)
    gains = dict(zip(names, np.linalg.solve(np.array(rows), np.array(rhs)), strict=True))
    kp, ki, kd = (float(gains.get(k, 0.0)) for k in ("kp", "ki", "kd"))
    b, z = 1.0, 0.0
    if target.kind == "PID" and kp > 0.0 and ki > 0.0:
        # Without a prefilter the reference sees the PI zero at -ki/kp, slower than every
        # pole, and overshoots by tens of %. The prefilter replaces it by a zero at -ki/(b kp)
        # placed on the real pole -σ: the two cancel and the step follows the complex pair.
        b = float(np.clip(ki / (kp * target.real_pole_rad_s), 0.0, 1.0))
        z = ki / kp
    return lti.PidTerms(kp=kp, ki=ki, kd=kd, n=n if "kd" in gains else 0.0, b=b, z=z)


FREQUENCY_GRID = np.logspace(-4.0, 5.0, 7200)  # rad/s, 800 points per decade


def analyse(G: lti.StateSpaceModel, closed: lti.StateSpaceModel, terms: lti.PidTerms,
            target: LoopTarget, prefilter_poles: tuple[float, ...] = ()) -> LoopAnalysis:
    """Margins of L = C G on FREQUENCY_GRID, closed-loop poles, step metrics of ``closed``.

    ``prefilter_poles`` are the reference prefilters' poles (this loop's and the inner
    loops'): eigenvalues of the closed loop that no feedback moves, listed apart so that
    closed_loop_poles are the characteristic roots of the feedback.
    """
    w = FREQUENCY_GRID
    L = terms.feedback(1j * w) * lti.frequency_response(G, w)
    m = lti.margins(L, w)
    eig = np.linalg.eigvals(closed.A)
    if np.any(eig.real >= 0.0):
        raise DesignError(f"closed loop unstable: poles {eig}")
    remaining = list(eig)
    for pf in prefilter_poles:
        k = int(np.argmin([abs(e - pf) for e in remaining]))
        remaining.pop(k)
    poles = np.array(remaining)
    poles = poles[np.lexsort((poles.imag, poles.real))]
    st = lti.step_metrics(closed)
    num, den = lti.to_transfer_function(G)
    return LoopAnalysis(
        closed_loop_poles=tuple(complex(p) for p in poles),
        placed_poles=target.placed_poles(),
        prefilter_poles=tuple(complex(p) for p in prefilter_poles),
        gain_margin_db=m.gain_margin_db, phase_crossover_rad_s=m.phase_crossover_rad_s,
        phase_margin_deg=m.phase_margin_deg, gain_crossover_rad_s=m.gain_crossover_rad_s,
        delay_margin_s=m.delay_margin_s,
        rise_time_s=st.rise_time_s, overshoot_pct=st.overshoot_pct,
        settling_time_s=st.settling_time_s,
        plant_num=tuple(num), plant_den=tuple(den),
    )


@dataclass(frozen=True)
class DesignedLoop:
    """Internal: a loop's target as used, gains, plant and closed loop (state space)."""

    level: Level
    target: LoopTarget
    terms: lti.PidTerms
    plant: lti.StateSpaceModel
    closed: lti.StateSpaceModel
    analysis: LoopAnalysis


def design_channel(model: WrenchModel, channel: Channel, targets: dict[str, LoopTarget],
                   rate_hz: float = RATE_HZ) -> list[DesignedLoop]:
    """Design a channel's loops innermost first; each outer loop sees the inner closed."""
    states = list(channel.states)
    A = np.asarray(model.A)[np.ix_(states, states)]
    B = np.asarray(model.B)[states, channel.input_index]
    delay = lti.pade_delay(0.5 / rate_hz)
    out: list[DesignedLoop] = []
    inner: lti.StateSpaceModel | None = None
    prefilters: tuple[float, ...] = ()
    for level in channel.levels:
        new = [states.index(s) for s in level.new_states]
        row = _output_row(model, level, states)
        if inner is None:
            E = np.zeros((len(states), len(new)))
            for j, i in enumerate(new):
                E[i, j] = 1.0
            G = lti.delayed_plant(A[np.ix_(new, new)], B[new], row[new].reshape(1, -1), delay,
                                  E)
        else:
            G = lti.with_output(
                lti.append_states(inner, A, B, new, input_gain=level.command_sign),
                row)
        target = targets[level.loop]
        terms = place(G, target)
        if target.kind == "PID" and terms.kd < 0.0:
            # The plant already has the phase the pair needs (e.g. a faster motor): drop the
            # derivative and place the same pair with a PI.
            target = dataclasses.replace(target, kind="PI", real_pole_rad_s=0.0,
                                         derivative_filter_rad_s=0.0)
            terms = place(G, target)
        if min(terms.kp, terms.ki, terms.kd) < 0.0:
            raise DesignError(f"{level.loop}: negative gain {terms} for target {target}")
        closed = lti.close_loop(G, G.C[0], terms)
        if terms.b < 1.0:
            prefilters += (-terms.z,)
        out.append(DesignedLoop(level, target, terms, G, closed,
                                analyse(G, closed, terms, target, prefilters)))
        inner = closed
    return out


# --------------------------------------------------------------------------------------------
# Limits and the public entry point


def _limits(name: str, p: VehicleParams, models: OperatingModels
            ) -> tuple[float, float, float]:
    """(output_min, output_max, feed-forward) of a loop, in its output unit."""
    omega_h = float(np.mean(models.hover.x[ROTOR:ROTOR + 4]))
    headroom = min(p.rotor_speed_max_rad_s ** 2 - omega_h ** 2, omega_h ** 2)  # on each ω²
    tau_rp = 2.0 * p.arm_length_m * p.lift_constant * headroom
    tau_yaw = 4.0 * p.drag_constant * headroom
    hover_thrust = float(models.air.v0[0])
    heave_trim = float(models.water.v0[0])
    table = {
        "roll_rate": (-tau_rp, tau_rp, 0.0),
        "pitch_rate": (-tau_rp, tau_rp, 0.0),
        "yaw_rate": (-tau_yaw, tau_yaw, 0.0),
        "roll_angle": (-MAX_ROLL_PITCH_RATE_RAD_S, MAX_ROLL_PITCH_RATE_RAD_S, 0.0),
        "pitch_angle": (-MAX_ROLL_PITCH_RATE_RAD_S, MAX_ROLL_PITCH_RATE_RAD_S, 0.0),
        "yaw_angle": (-MAX_YAW_RATE_RAD_S, MAX_YAW_RATE_RAD_S, 0.0),
        "velocity_right": (-MAX_TILT_RAD, MAX_TILT_RAD, 0.0),
        "velocity_forward": (-MAX_TILT_RAD, MAX_TILT_RAD, 0.0),
        "position_right": (-MAX_HORIZONTAL_SPEED_M_S, MAX_HORIZONTAL_SPEED_M_S, 0.0),
        "position_forward": (-MAX_HORIZONTAL_SPEED_M_S, MAX_HORIZONTAL_SPEED_M_S, 0.0),
        "climb_rate": (0.0, max_thrust(p), hover_thrust),
        "altitude": (-MAX_CLIMB_RATE_M_S, MAX_CLIMB_RATE_M_S, 0.0),
        "depth": (-p.heave_thrust_max_n, p.heave_thrust_max_n, heave_trim),
        "heading": (-2.0 * rear_arm(p) * p.rear_thrust_max_n,
                    2.0 * rear_arm(p) * p.rear_thrust_max_n, 0.0),
        "surge": (-2.0 * p.rear_thrust_max_n, 2.0 * p.rear_thrust_max_n, 0.0),
    }
    return table[name]


def designed_loops(p: VehicleParams = DEFAULT_PARAMS, world: World | None = None,
                   targets: dict[str, LoopTarget] | None = None, rate_hz: float = RATE_HZ
                   ) -> dict[str, tuple[Channel, DesignedLoop]]:
    """Every loop designed, with its state-space plant and closed loop (for analysis)."""
    models = operating_models(p, world)
    targets = TARGETS if targets is None else targets
    out: dict[str, tuple[Channel, DesignedLoop]] = {}
    for ch in CHANNELS:
        model = models.air if ch.regime == "air" else models.water
        for d in design_channel(model, ch, targets, rate_hz):
            out[d.level.loop] = (ch, d)
    return out


@functools.lru_cache(maxsize=16)
def design_gains(p: VehicleParams = DEFAULT_PARAMS, world: World | None = None
                 ) -> AutopilotGains:
    """The autopilot's gains for vehicle ``p`` (SI), designed at the hover and depth-hold
    trims with ``world``'s medium (default: fresh water, standard gravity). Deterministic and
    cached on (p, world).

    Raises ``linearize.TrimError`` if the vehicle cannot hover or cannot hold a depth (then
    there is nothing to linearise about) and ``DesignError`` if a loop cannot meet its target
    with positive gains and a stable closed loop.

    The default vehicle's gains in each water type come from ``gains_cache`` (designed ahead
    of time by this same code, so a running vehicle needs no scipy); any other is designed.
    """
    from firmware_sim.control import gains_cache

    cached = gains_cache.lookup(p, world)
    return cached if cached is not None else _design(p, world)


def _design(p: VehicleParams, world: World | None) -> AutopilotGains:
    """``design_gains`` without the cache."""
    models = operating_models(p, world)
    loops: dict[str, LoopGains] = {}
    for name, (ch, d) in designed_loops(p, world).items():
        lo, hi, ff = _limits(name, p, models)
        span = hi - lo
        loops[name] = LoopGains(
            name=name, regime=ch.regime, kind=d.target.kind,
            kp=d.terms.kp, ki=d.terms.ki, kd=d.terms.kd,
            derivative_filter_rad_s=d.terms.n, reference_weight=d.terms.b,
            reference_filter_rad_s=d.terms.z,
            output_min=lo, output_max=hi,
            integrator_limit=INTEGRATOR_FRACTION * span / 2.0 if d.terms.ki else 0.0,
            feedforward=ff, command_sign=d.level.command_sign,
            measurement=d.level.measurement, input_unit=d.level.input_unit,
            output_unit=d.level.output_unit, target=d.target, analysis=d.analysis)
    _, w_water = design_worlds(world)
    return AutopilotGains(
        rate_hz=RATE_HZ, hover_thrust_n=float(models.air.v0[0]),
        heave_trim_n=float(models.water.v0[0]), net_buoyancy_n=net_buoyancy(p, w_water),
        **loops)
