"""The paper's worked example (section 6), recomputed by the model, beside the printed values.

Every "model" number comes from calling the model's code at the paper's inputs; the "paper"
numbers are the values printed in the paper. The model works in FRD/NED; the paper in FLU and a
z-up world. The two differ by a half turn about x, C = diag(1, -1, -1), which maps vectors,
angular rates and Euler angles (φ, θ, ψ) -> (φ, -θ, -ψ) alike; rows are shown in the paper's
frame.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from firmware_sim.vehicle import battery, euler_lagrange
from firmware_sim.vehicle.hydrostatics import (
    SinksError,
    floating_equilibrium,
    neutral_heave_thrust_n,
)
from firmware_sim.vehicle.params import DEFAULT_PARAMS, VehicleParams
from firmware_sim.vehicle.rigid_body import angular_acceleration, world_acceleration
from firmware_sim.vehicle.rotation import euler_to_rotmat, w_eta_inv, w_eta_inv_dot
from firmware_sim.vehicle.rotors import (
    gyroscopic_torque,
    omega_gamma,
    rotor_torques,
    total_thrust,
)
from world.fluids import FLUIDS
from world.world import GRAVITY_M_S2

PAPER_FRAME = np.array([1.0, -1.0, -1.0])  # FRD <-> FLU, and NED <-> z-up (x north, y west)

# The paper's worked-example inputs.
PAPER_ROTOR_SPEEDS = (100.0, -100.0, 100.0, -100.0)  # rad/s, signed as printed
PAPER_RATES_FLU = (100.0, 100.0, 100.0)  # p, q, r in rad/s
PAPER_GRAVITY = 9.81


@dataclass(frozen=True)
class Row:
    """One line of the report (see docs/vehicle.md, "Model report")."""

    key: str
    equation: str
    quantity: str
    unit: str
    model: list[float]
    paper: list[float] | None
    agrees: bool | None
    reason: str


def _close(model: np.ndarray, paper: np.ndarray, rel: float = 5e-3, abs_: float = 5e-4) -> bool:
    """Agreement within the paper's printed precision (3-4 significant digits)."""
    return bool(np.all(np.abs(model - paper) <= abs_ + rel * np.abs(paper)))


def _row(key: str, equation: str, quantity: str, unit: str, model: np.ndarray,
         paper: list[float] | None, reason_if_differs: str, same_reason: str = "") -> Row:
    model = np.atleast_1d(np.asarray(model, dtype=float))
    if paper is None:
        return Row(key, equation, quantity, unit, model.tolist(), None, None, same_reason)
    agrees = _close(model, np.asarray(paper, dtype=float))
    return Row(key, equation, quantity, unit, model.tolist(), paper, agrees,
               same_reason if agrees else reason_if_differs)


def paper_rows(p: VehicleParams = DEFAULT_PARAMS) -> list[Row]:
    """The worked example of section 6, row by row."""
    speeds = np.abs(np.array(PAPER_ROTOR_SPEEDS))  # the sign is the spin direction only
    no_accel = np.zeros(4)
    dry = np.ones(4)
    nu = PAPER_FRAME * np.array(PAPER_RATES_FLU)  # body rates in FRD
    rows: list[Row] = []

    inertia = np.array([p.ixx, p.iyy, p.izz])
    rows.append(_row(
        "inertia", "9-11", "Ixx, Iyy, Izz", "kg m^2", inertia, [11.52e-3, 11.52e-3, 23.04e-3],
        "the parameters differ from the paper's",
        "2ml² and 4ml² with m = 0.476 kg, l = 0.11 m and the central sphere r → 0"))

    thrust = total_thrust(speeds, p)
    rows.append(_row(
        "thrust", "15", "T at ω = (100, -100, 100, -100) rad/s", "N", np.array([thrust]),
        [0.1192], "the parameters differ from the paper's", "T = k Σ ω_i², the sign of ω only "
        "gives the spin direction"))

    tau = PAPER_FRAME * rotor_torques(speeds, no_accel, dry, p)
    rows.append(_row(
        "torque", "16", "τ_B = (τφ, τθ, τψ)", "N m", tau, [6.556e-3, 6.556e-3, 4.56e-3],
        "at equal rotor speeds the torques cancel: lk(-ω2² + ω4²) = lk(-ω1² + ω3²) = 0, and the "
        "yaw reactions of rotors spinning opposite ways cancel (b ω1² - b ω2² + b ω3² - b ω4² "
        "= 0); the paper printed 2lkω² and 4bω², the magnitudes with all signs dropped"))

    rotmat = euler_to_rotmat(0.0, 0.0, 0.0)
    accel = PAPER_FRAME * world_acceleration(rotmat, thrust, GRAVITY_M_S2, p.mass_kg)
    rows.append(_row(
        "linear_acceleration", "19", "ξ̈ at η = 0 (z up)", "m/s^2", accel, [0.0, 0.0, -9.56],
        "the parameters differ from the paper's",
        "-g + T/m; the model uses standard gravity 9.80665 m/s² where the paper rounds to 9.81"))

    centripetal = -np.cross(nu, inertia * nu) / inertia
    rows.append(_row(
        "centripetal_term", "21", "-I⁻¹ ν × (I ν) at p = q = r = 100 rad/s", "rad/s^2",
        PAPER_FRAME * centripetal, [-10000.0, 10000.0, 0.0],
        "the parameters differ from the paper's", "(Iyy - Izz) q r / Ixx and (Izz - Ixx) p r / "
        "Iyy, as printed"))

    gyro = PAPER_FRAME * gyroscopic_torque(nu, speeds, p) / inertia
    rows.append(_row(
        "gyroscopic_term", "21", "-I⁻¹ Γ, Γ = I_M (ν × ẑ) ω_Γ", "rad/s^2", -gyro,
        [-1.53e-3, -1.53e-3, 0.0],
        f"ω_Γ = ω1 - ω2 + ω3 - ω4 of the speed magnitudes is {omega_gamma(speeds):g} at equal "
        "speeds (opposite spins cancel); the paper took ω_Γ = 400 by subtracting the signed "
        "speeds, counting the direction twice (its printed factors, 4.4e-16 and 1.53e-3, do not "
        "follow from I_M = 3.357e-5 kg m² either)"))

    torque_term = tau / inertia
    rows.append(_row(
        "torque_term", "21", "I⁻¹ τ", "rad/s^2", torque_term, [0.5691, 0.5691, 0.1979],
        "follows from the τ_B row: the torques cancel at equal speeds"))

    nu_dot = PAPER_FRAME * angular_acceleration(nu, PAPER_FRAME * tau, speeds, p)
    rows.append(_row(
        "angular_acceleration", "21", "ν̇ = (ṗ, q̇, ṙ) at p = q = r = 100 rad/s", "rad/s^2",
        nu_dot, [-0.5824, 1.5706, 0.1979],
        "ν̇ is the sum of the three rows above; the paper's sum drops the ∓10000 centripetal "
        "terms it had just computed and adds its τ and Γ terms, which are themselves slips"))

    eta = np.zeros(3)
    eta_dot = w_eta_inv(eta[0], eta[1]) @ nu
    eta_ddot = (w_eta_inv_dot(eta[0], eta[1], eta_dot[0], eta_dot[1]) @ nu
                + w_eta_inv(eta[0], eta[1]) @ (PAPER_FRAME * nu_dot))
    rows.append(_row(
        "euler_acceleration", "22-24", "η̈ at η = 0, η̇ = ν", "rad/s^2",
        PAPER_FRAME * eta_ddot, [141.06, 111.43, 110.05],
        "d(W_η⁻¹)/dt at η = 0 is [[0, 0, θ̇], [0, 0, -φ̇], [0, φ̇, 0]] with η̇ = ν = 100 rad/s; "
        "the paper filled it with the angles 1.4165 and 1.0986 rad of its eq. 7 example instead "
        "of rates, and carried its ν̇ slip"))

    force = p.mass_kg * accel + p.mass_kg * GRAVITY_M_S2 * np.array([0.0, 0.0, 1.0])
    rows.append(_row(
        "force", "26", "F = m ξ̈ + m g ẑ (z up)", "N", force, [0.0, 0.0, 0.061],
        "F = R T_B = T = 0.1192 N when ξ̈ comes from eq. 19 with one mass; the paper used "
        "m = 0.476 kg in m ξ̈ but 0.47 kg in m g, with ξ̈ rounded to -9.56"))

    jac = euler_lagrange.jacobian_j(np.zeros(3), p)
    rows.append(_row(
        "jacobian", "28", "J(η) at η = 0, diagonal", "kg m^2", np.diag(jac),
        [0.01152, 0.01152, 0.02304], "the parameters differ from the paper's",
        "J = W_ηᵀ I W_η = I at η = 0 (the paper's J33 also has a typo, Sθ² for Sφ², which "
        "vanishes here)"))
    return rows


def extra_rows(p: VehicleParams = DEFAULT_PARAMS) -> list[Row]:
    """What the paper leaves open, as the model derives it."""
    rows: list[Row] = []
    hover = math.sqrt(p.mass_kg * GRAVITY_M_S2 / (4.0 * p.lift_constant))
    rows.append(_row("hover_speed", "12", "hover rotor speed ω_h = sqrt(m g / 4k)", "rad/s",
                     np.array([hover]), None, "", "thrust balances weight"))
    shaft = 4.0 * p.drag_constant * hover ** 3
    rows.append(_row("hover_shaft_power", "13", "hover shaft power 4 b ω_h³", "W",
                     np.array([shaft]), None, "",
                     "the paper's b at hover: the power a 400 mAh 1S pack must supply"))
    hover_run = battery.hover_endurance(p)
    rows.append(_row(
        "hover_current", "", "hover current from the 1S LiPo (full)", "A",
        np.array([hover_run.initial_current_a]), None, "",
        f"{hover_run.motor_power_w:.0f} W into the motors at {p.motor_efficiency:g} efficiency, "
        f"{hover_run.initial_voltage_v:.2f} V under load"))
    rows.append(_row(
        "hover_endurance", "", "hover endurance on the LiPo", "s",
        np.array([hover_run.endurance_s, hover_run.resting_cutoff_s]), None, "",
        "to the 3.3 V critical cell voltage under load, and judged on the sag-compensated "
        f"voltage; {p.lipo_capacity_mah:g} mAh at {hover_run.initial_current_a:.0f} A: the "
        "paper's mass and rotor constants ask far more than its battery gives"))
    cruise = battery.aquatic_cruise_endurance_min(p)
    rows.append(_row(
        "aquatic_cruise_current", "", "aquatic cruise current from the NiMH (mean)", "A",
        np.array([cruise.mean_current_a]), None, "",
        f"cruise: {cruise.speed_m_s:g} m/s at {cruise.depth_m:g} m in fresh water, rear motors "
        f"{cruise.rear_thrust_n:.3f} N each, heave {cruise.heave_thrust_n:.3f} N"))
    rows.append(_row(
        "aquatic_endurance", "", "aquatic cruise endurance on the NiMH", "min",
        np.array([cruise.endurance_min]), None, "",
        f"the paper's 'lasts for 10 minutes'; calibration: thruster_efficiency = "
        f"{p.thruster_efficiency:g} (battery.calibrate_thruster_efficiency)"))
    for name, fluid in FLUIDS.items():
        try:
            eq = floating_equilibrium(p, fluid.density_kg_m3)
        except SinksError:
            rows.append(_row(f"floating_{name}", "", f"floating in {name}", "m",
                             np.array([]), None, "", "sinks: heavier than the "
                             "displaced fluid, the heave motor must push up"))
            continue
        rows.append(_row(
            f"freeboard_{name}", "", f"freeboard floating in {name} ({fluid.density_kg_m3:g} "
            "kg/m³)", "m", np.array([eq.freeboard_m]), None, "",
            f"hull top above the water; draft {eq.draft_m * 1000:.1f} mm, immersed "
            f"{eq.immersed_fraction:.3f}"))
        rows.append(_row(
            f"neutral_heave_{name}", "", f"heave thrust holding depth in {name}", "N",
            np.array([neutral_heave_thrust_n(p, fluid.density_kg_m3)]), None, "",
            "buoyancy minus weight fully submerged"))
    return rows


def model_report(p: VehicleParams = DEFAULT_PARAMS) -> dict[str, Any]:
    """The report as JSON-ready data (keys documented in docs/vehicle.md)."""
    return {
        "frame": "paper (body FLU, world z up); the model runs in FRD/NED",
        "inputs": {"rotor_speeds_rad_s": list(PAPER_ROTOR_SPEEDS),
                   "body_rates_rad_s": list(PAPER_RATES_FLU), "euler_rad": [0.0, 0.0, 0.0]},
        "rows": [asdict(r) for r in paper_rows(p)],
        "extras": [asdict(r) for r in extra_rows(p)],
    }


def _fmt(values: list[float] | None) -> str:
    if values is None:
        return "-"
    return ", ".join(f"{v:.5g}" for v in values)


def format_model_report(report: dict[str, Any]) -> str:
    """A readable text version of ``model_report``."""
    lines = ["Model report: the paper's worked example recomputed (paper's frame: FLU, z up)",
             ""]
    for row in report["rows"]:
        mark = "ok  " if row["agrees"] else "DIFF"
        lines.append(f"[{mark}] eq. {row['equation']:<6} {row['quantity']} ({row['unit']})")
        lines.append(f"         model: {_fmt(row['model'])}")
        lines.append(f"         paper: {_fmt(row['paper'])}")
        lines.append(f"         {'why' if not row['agrees'] else 'note'}: {row['reason']}")
    lines += ["", "What the paper leaves open, derived by the model:"]
    for row in report["extras"]:
        lines.append(f"  {row['quantity']}: {_fmt(row['model'])} {row['unit']}  ({row['reason']})")
    return "\n".join(lines)
