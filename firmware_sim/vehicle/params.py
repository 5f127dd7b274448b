"""Every physical parameter of the vehicle, in one place, with its unit and its source.

Frames (stated once for the whole package): the world frame is NED (x north, y east, z down,
origin on the still-water surface at home's horizontal position); the body frame is FRD
(x forward, y right, z down) with its origin at the centre of mass. The paper's frame is FLU in
the body and z-up in the world: the two differ by a half turn about x, diag(1, -1, -1), which the
model report undoes when it prints the paper's numbers.

Rotor layout is the paper's "+" (eq. 16): rotor 1 forward, 2 right, 3 aft, 4 left. Rotors 1 and
3 spin one way, 2 and 4 the other. ``rotor_spin_13`` is the spin of rotors 1 and 3 about body z
(down): +1 is clockwise seen from above, which is what the paper's yaw torque
τψ = b(ω1² − ω2² + ω3² − ω4²) (FLU) implies.

``build_params`` turns user overrides into a ``VehicleParams`` tuple (all floats, so the compiled
physics can take it), adding the quantities derived from the paper's formulas (inertia, eqs.
9-11; the hull's vertical semi-axis from its volume). Bad input is refused whole.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

from firmware_sim.vehicle.units import UnitError, to_canonical


@dataclass(frozen=True)
class Spec:
    """One user-settable parameter: default, canonical unit, allowed range, and provenance."""

    name: str
    default: float
    unit: str
    lo: float
    hi: float
    source: str
    lo_open: bool = False  # True when ``lo`` itself is not allowed (strictly positive)


SPECS: tuple[Spec, ...] = (
    # --- the paper's rigid body -----------------------------------------------------------
    Spec("mass_kg", 0.476, "kg", 0.0, 50.0, "paper, eqs. 19 and 26", lo_open=True),
    Spec("arm_length_m", 0.11, "m", 0.0, 2.0, "paper, eq. 16 worked example", lo_open=True),
    Spec("lift_constant", 2.980e-6, "N s^2", 0.0, 1e-2, "paper, eq. 16 worked example (k)",
         lo_open=True),
    Spec("drag_constant", 1.140e-7, "N m s^2", 0.0, 1e-3,
         "paper's τψ = 4.56e-3 N m at ω = 100 rad/s, so b = 4.56e-3/(4·100²)", lo_open=True),
    Spec("rotor_inertia", 3.357e-5, "kg m^2", 0.0, 1e-2,
         "the paper's reference [14], Luukkonen 2011 (I_M)"),
    Spec("central_radius_m", 0.0, "m", 0.0, 1.0,
         "r in eqs. 9-11; the paper's printed inertia (11.52e-3, 23.04e-3) is r → 0"),
    Spec("rotor_spin_13", 1.0, "1", -1.0, 1.0,
         "spin of rotors 1 and 3 about body z (down): +1 clockwise seen from above, as the "
         "paper's yaw-torque signs imply; must be +1 or -1"),
    Spec("motor_time_constant_s", 0.03, "s", 0.0, 1.0,
         "reasoned: geared coreless micro motors (JJRC H31 class) settle in 20-50 ms",
         lo_open=True),
    Spec("rotor_speed_max_rad_s", 900.0, "rad/s", 0.0, 1e4,
         "reasoned: thrust-to-weight 2.1 at the paper's k and m (hover 626 rad/s)",
         lo_open=True),
    Spec("rotor_height_m", 0.07, "m", -0.5, 0.5,
         "reasoned: rotor plane above the centre of mass (quadcopter on top of the hull)"),
    Spec("rotor_wet_band_m", 0.025, "m", 0.0, 0.2,
         "reasoned: half the 50 mm blade radius; rotor thrust fades to zero over ±band "
         "around the hub as it enters the water", lo_open=True),
    Spec("aero_drag_linear", 0.25, "N s/m", 0.0, 100.0,
         "Luukkonen 2011 (A = 0.25 kg/s on each axis)"),
    Spec("aero_drag_angular", 2e-4, "N m s", 0.0, 1.0,
         "reasoned: small rotor-disc damping; zero in Luukkonen"),
    Spec("motor_efficiency", 0.75, "1", 0.0, 1.0,
         "reasoned: brushed motor, gearbox and driver, electrical to shaft power",
         lo_open=True),
    Spec("aerial_avionics_current_a", 0.15, "A", 0.0, 5.0,
         "reasoned: flight controller and 2.4 GHz receiver"),
    # --- hull and hydrostatics ------------------------------------------------------------
    Spec("hull_volume_m3", 5.2e-4, "m^3", 0.0, 1.0,
         "reasoned: floats with freeboard in fresh water; 0.42 N net buoyancy that the "
         "heave motor overcomes to dive", lo_open=True),
    Spec("hull_length_m", 0.18, "m", 0.0, 5.0, "reasoned: the sealed container and the "
         "submarine body (ellipsoid, 2a)", lo_open=True),
    Spec("hull_width_m", 0.12, "m", 0.0, 5.0, "reasoned: ellipsoid, 2b", lo_open=True),
    Spec("buoyancy_centre_height_m", 0.02, "m", -0.5, 0.5,
         "reasoned: hull centre above the centre of mass (battery and motors low), so "
         "buoyancy rights the vehicle under water"),
    # --- hydrodynamics (Fossen's form, scaled by the immersed fraction) -----------------
    Spec("added_mass_x_kg", 0.16, "kg", 0.0, 100.0,
         "reasoned: 0.3 ρV for the elongated hull in surge"),
    Spec("added_mass_y_kg", 0.26, "kg", 0.0, 100.0, "reasoned: 0.5 ρV in sway"),
    Spec("added_mass_z_kg", 0.47, "kg", 0.0, 100.0,
         "reasoned: 0.9 ρV in heave (flat body with arms and guards)"),
    Spec("added_inertia_x", 1.5e-3, "kg m^2", 0.0, 10.0,
         "reasoned: strip theory on the arms and guards in roll"),
    Spec("added_inertia_y", 1.5e-3, "kg m^2", 0.0, 10.0, "reasoned: as roll"),
    Spec("added_inertia_z", 5e-4, "kg m^2", 0.0, 10.0, "reasoned: smaller in yaw"),
    Spec("damping_linear_x", 0.5, "N s/m", 0.0, 1e3, "reasoned: skin friction, surge"),
    Spec("damping_linear_y", 0.8, "N s/m", 0.0, 1e3, "reasoned: sway"),
    Spec("damping_linear_z", 2.0, "N s/m", 0.0, 1e3, "reasoned: heave, includes wave making"),
    Spec("damping_quadratic_x", 3.0, "kg/m", 0.0, 1e3,
         "½ ρ C_d A with C_d·A ≈ 0.006 m² (hull plus arms) in surge"),
    Spec("damping_quadratic_y", 4.0, "kg/m", 0.0, 1e3, "½ ρ C_d A, sway"),
    Spec("damping_quadratic_z", 8.0, "kg/m", 0.0, 1e3, "½ ρ C_d A, heave (flat body)"),
    Spec("damping_angular_linear", 1e-2, "N m s", 0.0, 10.0, "reasoned: all three axes"),
    Spec("damping_angular_quadratic", 1e-2, "N m s^2", 0.0, 10.0,
         "strip theory: arms and 100 mm propeller guards at 0.11 m, C_d 1.2 (6e-3), plus "
         "the hull's ends (1e-3) and the rest of the frame"),
    # --- aquatic thrusters (paper, section 5) --------------------------------------------
    Spec("heave_thrust_max_n", 1.2, "N", 0.0, 100.0,
         "reasoned: beats the 0.42 N (fresh) and 0.56 N (sea) net buoyancy with enough to "
         "spare to dive at 0.3 m/s", lo_open=True),
    Spec("rear_thrust_max_n", 0.3, "N", 0.0, 100.0,
         "reasoned: each rear motor; 0.35 m/s top speed against the surge drag", lo_open=True),
    Spec("thruster_time_constant_s", 0.1, "s", 0.0, 2.0,
         "reasoned: micro DC motor with a hydrofoil propeller in water", lo_open=True),
    Spec("heave_thruster_x_m", 0.0, "m", -1.0, 1.0, "paper: the suction motor is mid-body"),
    Spec("heave_thruster_z_m", 0.0, "m", -1.0, 1.0, "reasoned: at the centre of mass height"),
    Spec("rear_thruster_x_m", -0.08, "m", -1.0, 1.0, "paper: rear motors aft (pusher)"),
    Spec("rear_thruster_y_m", 0.04, "m", 0.0, 1.0,
         "reasoned: half the spacing of the two rear motors", lo_open=True),
    Spec("rear_thruster_z_m", 0.0, "m", -1.0, 1.0, "reasoned: at the centre of mass height"),
    Spec("thruster_wet_band_m", 0.01, "m", 0.0, 0.2,
         "reasoned: a thruster's force fades to zero over ±band as it leaves the water",
         lo_open=True),
    Spec("thruster_prop_diameter_m", 0.03, "m", 0.0, 0.5,
         "reasoned: toy-submarine propellers; the actuator-disc power model uses it",
         lo_open=True),
    Spec("thruster_efficiency", 0.188, "1", 0.0, 1.0,
         "calibrated: aquatic cruise (0.25 m/s, 1 m depth, fresh water) lasts 10 min on the "
         "120 mAh NiMH (battery.calibrate_thruster_efficiency), see `amphib-sitl model-report`",
         lo_open=True),
    Spec("aquatic_avionics_current_a", 0.12, "A", 0.0, 5.0,
         "reasoned: the 40 MHz receiver and the aquatic controller board"),
    # --- landing gear ----------------------------------------------------------------------
    Spec("gear_half_span_m", 0.06, "m", 0.0, 1.0,
         "reasoned: feet at (±s, ±s) in the body x-y plane", lo_open=True),
    Spec("gear_height_m", 0.05, "m", 0.0, 1.0,
         "reasoned: feet below the centre of mass (the paper's movable landing gear)",
         lo_open=True),
    Spec("contact_stiffness_n_m", 2000.0, "N/m", 0.0, 1e6,
         "reasoned: per foot; 0.6 mm static deflection, 20 Hz, stable at 400 Hz RK4",
         lo_open=True),
    Spec("contact_damping_n_s_m", 15.0, "N s/m", 0.0, 1e4, "reasoned: per foot, ζ ≈ 0.5"),
    Spec("friction_coefficient", 0.8, "1", 0.0, 3.0, "reasoned: rubber feet on grass or soil"),
    Spec("friction_slip_speed_m_s", 0.05, "m/s", 0.0, 10.0,
         "reasoned: regularised Coulomb friction, slow enough for 400 Hz RK4", lo_open=True),
    Spec("collision_radius_m", 0.17, "m", 0.0, 2.0,
         "reasoned: arm plus blade radius, for contact with the bridge", lo_open=True),
    # --- batteries (paper, section 5) ------------------------------------------------------
    Spec("lipo_capacity_mah", 400.0, "mAh", 0.0, 1e5, "paper: 400 mAh micro LiPo (1S)",
         lo_open=True),
    Spec("lipo_internal_resistance_ohm", 0.015, "ohm", 0.0, 10.0,
         "reasoned: a high-rate 1S cell (the hover draw is about 40 A, see docs)"),
    Spec("nimh_capacity_mah", 120.0, "mAh", 0.0, 1e5, "paper: 120 mAh Ni-MH, 3.6 V",
         lo_open=True),
    Spec("nimh_internal_resistance_ohm", 0.6, "ohm", 0.0, 10.0,
         "reasoned: three small AAA-size cells at about 0.2 ohm each"),
)

DERIVED: tuple[str, ...] = (
    "ixx",  # kg m², eq. 9
    "iyy",  # kg m², eq. 10
    "izz",  # kg m², eq. 11
    "hull_semi_x_m",
    "hull_semi_y_m",
    "hull_semi_z_m",  # from the ellipsoid volume 4/3 π a b c
)

class VehicleParams(NamedTuple):
    """SPECS then DERIVED, in their order, all floats (the compiled physics indexes them).

    Written out so that a type checker sees every field; the check below keeps the two lists
    and this class one.
    """

    mass_kg: float  # kg
    arm_length_m: float  # m
    lift_constant: float  # N s^2
    drag_constant: float  # N m s^2
    rotor_inertia: float  # kg m^2
    central_radius_m: float  # m
    rotor_spin_13: float  # 1
    motor_time_constant_s: float  # s
    rotor_speed_max_rad_s: float  # rad/s
    rotor_height_m: float  # m
    rotor_wet_band_m: float  # m
    aero_drag_linear: float  # N s/m
    aero_drag_angular: float  # N m s
    motor_efficiency: float  # 1
    aerial_avionics_current_a: float  # A
    hull_volume_m3: float  # m^3
    hull_length_m: float  # m
    hull_width_m: float  # m
    buoyancy_centre_height_m: float  # m
    added_mass_x_kg: float  # kg
    added_mass_y_kg: float  # kg
    added_mass_z_kg: float  # kg
    added_inertia_x: float  # kg m^2
    added_inertia_y: float  # kg m^2
    added_inertia_z: float  # kg m^2
    damping_linear_x: float  # N s/m
    damping_linear_y: float  # N s/m
    damping_linear_z: float  # N s/m
    damping_quadratic_x: float  # kg/m
    damping_quadratic_y: float  # kg/m
    damping_quadratic_z: float  # kg/m
    damping_angular_linear: float  # N m s
    damping_angular_quadratic: float  # N m s^2
    heave_thrust_max_n: float  # N
    rear_thrust_max_n: float  # N
    thruster_time_constant_s: float  # s
    heave_thruster_x_m: float  # m
    heave_thruster_z_m: float  # m
    rear_thruster_x_m: float  # m
    rear_thruster_y_m: float  # m
    rear_thruster_z_m: float  # m
    thruster_wet_band_m: float  # m
    thruster_prop_diameter_m: float  # m
    thruster_efficiency: float  # 1
    aquatic_avionics_current_a: float  # A
    gear_half_span_m: float  # m
    gear_height_m: float  # m
    contact_stiffness_n_m: float  # N/m
    contact_damping_n_s_m: float  # N s/m
    friction_coefficient: float  # 1
    friction_slip_speed_m_s: float  # m/s
    collision_radius_m: float  # m
    lipo_capacity_mah: float  # mAh
    lipo_internal_resistance_ohm: float  # ohm
    nimh_capacity_mah: float  # mAh
    nimh_internal_resistance_ohm: float  # ohm
    # derived
    ixx: float
    iyy: float
    izz: float
    hull_semi_x_m: float
    hull_semi_y_m: float
    hull_semi_z_m: float


if VehicleParams._fields != tuple(s.name for s in SPECS) + DERIVED:  # pragma: no cover
    raise ImportError("VehicleParams's fields must be SPECS then DERIVED, in order")

SPEC_BY_NAME: dict[str, Spec] = {s.name: s for s in SPECS}


class ParameterError(ValueError):
    """One or more parameters were refused; ``problems`` holds one line per parameter."""

    def __init__(self, problems: list[str]) -> None:
        self.problems = problems
        super().__init__("; ".join(problems))


def _check(spec: Spec, value: float) -> str | None:
    if math.isnan(value) or math.isinf(value):
        return f"parameter {spec.name}: {value} is not a finite number"
    below = value <= spec.lo if spec.lo_open else value < spec.lo
    if below or value > spec.hi:
        bound = f"> {spec.lo:g}" if spec.lo_open else f">= {spec.lo:g}"
        return (f"parameter {spec.name}: {value:g} {spec.unit} is out of range "
                f"(must be {bound} and <= {spec.hi:g} {spec.unit})")
    if spec.name == "rotor_spin_13" and value not in (1.0, -1.0):
        return f"parameter {spec.name}: {value:g} must be +1 or -1"
    return None


def build_params(overrides: Mapping[str, float | int | str] | None = None) -> VehicleParams:
    """Validate ``overrides`` against SPECS and return the full parameter tuple.

    Values may be numbers (canonical unit) or strings with a unit ("476 g"). Every problem is
    collected; if any is found, ParameterError lists them all and nothing is built.
    """
    values = {s.name: s.default for s in SPECS}
    problems: list[str] = []
    for name, raw in (overrides or {}).items():
        spec = SPEC_BY_NAME.get(name)
        if spec is None:
            close = difflib.get_close_matches(name, SPEC_BY_NAME, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            problems.append(f"parameter {name}: unknown name{hint}")
            continue
        try:
            value = to_canonical(raw, spec.unit)
        except UnitError as exc:
            problems.append(f"parameter {name}: {exc}")
            continue
        problem = _check(spec, value)
        if problem:
            problems.append(problem)
        else:
            values[name] = value
    if problems:
        raise ParameterError(problems)
    return _with_derived(values)


def _with_derived(values: dict[str, float]) -> VehicleParams:
    m, r, arm = values["mass_kg"], values["central_radius_m"], values["arm_length_m"]
    sphere = 2.0 * m * r * r / 5.0
    a = values["hull_length_m"] / 2.0
    b = values["hull_width_m"] / 2.0
    c = 3.0 * values["hull_volume_m3"] / (4.0 * math.pi * a * b)
    derived = {
        "ixx": sphere + 2.0 * m * arm * arm,
        "iyy": sphere + 2.0 * m * arm * arm,
        "izz": sphere + 4.0 * m * arm * arm,
        "hull_semi_x_m": a,
        "hull_semi_y_m": b,
        "hull_semi_z_m": c,
    }
    return VehicleParams(**values, **derived)


def replace(params: VehicleParams, **changes: float | int | str) -> VehicleParams:
    """A copy of ``params`` with some user parameters changed (validated, derived redone)."""
    current = {s.name: getattr(params, s.name) for s in SPECS}
    current.update(changes)
    return build_params(current)


DEFAULT_PARAMS: VehicleParams = build_params()


def markdown_table() -> str:
    """The parameter table of docs/vehicle.md (a test keeps the two identical)."""
    lines = ["| name | default | unit | range | source or reasoning |",
             "| --- | --- | --- | --- | --- |"]
    for s in SPECS:
        lo = ("(" if s.lo_open else "[") + f"{s.lo:g}"
        lines.append(f"| `{s.name}` | {s.default:g} | {s.unit} | {lo}, {s.hi:g}] | {s.source} |")
    return "\n".join(lines)
