"""The two batteries of the paper (section 5) and the loads the motors put on them.

Pure functions and frozen dataclasses, no I/O. Units: volts (V), amperes (A), watts (W),
ohms, milliampere-hours (mAh), seconds (s) unless a name says minutes (``_min``); state of
charge ``soc`` is a fraction 0..1, ``remaining_pct`` is 0..100 (what MAVLink BATTERY_STATUS
reports as ``battery_remaining``).

Packs (paper, section 5)
    - aerial system: a 400 mAh micro LiPo, one cell (1S), charged over USB;
    - aquatic system: a 120 mAh Ni-MH 3.6 V pack, i.e. three 1.2 V cells, that "lasts for 10
      minutes".
    Capacities and internal resistances are vehicle parameters (``params.SPECS``).

Open-circuit voltage (OCV) against state of charge, per cell, linear interpolation
(``np.interp``) in the tables below; both tables rise strictly with charge.
    - LiPo: the resting-voltage chart circulated in the RC hobby (the AMPOW "LiPo voltage
      chart", blog.ampow.com/lipo-voltage-chart; its 0 % point is 3.27 V, a cell that was run
      to 3.0 V under load and then rested): 4.20 V full, 3.84 V at 50 %, a 3.7-3.8 V plateau
      from 40 % to 10 %, then the knee to 3.27 V. Nominal 3.7 V.
    - NiMH: the curve described for NiMH cells (Wikipedia, "Nickel-metal hydride battery",
      discharge section; Energizer's NiMH handbook gives the same shape and the 1.0 V end):
      1.40 V/cell just after charging once the surface charge has gone, a quick fall to about
      1.25 V within the first 10 % of discharge, a flat 1.20-1.26 V plateau until about 80 %
      discharged, then a steep fall to 1.0 V/cell. Nominal 1.2 V/cell (the paper's 3.6 V).

Thresholds (compared with the loaded terminal voltage, as a flight controller measures it)
    - LiPo: low 3.6 V, critical 3.3 V per cell: the "recommended_low" and "recommended_crit"
      of ArduPilot's Methodic Configurator (battery_cell_voltages.py, "Lipo"), the same 3.3 V
      critical cell voltage ArduPilot's forum quotes for Mission Planner's initial parameters.
      3.0 V is the absolute minimum. (A 3.5 V low, as INAV suggests, only delays the warning.)
    - NiMH: low 1.1 V, critical 1.0 V per cell, i.e. 3.3 V and 3.0 V for the pack: 1.0 V/cell
      is the universal NiMH end-of-discharge voltage (Energizer handbook, Wikipedia); below it
      the weakest cell of a series pack can be driven into reversal. 1.1 V/cell is where the
      resting curve leaves its plateau (the last 5 % of the charge; earlier under load).

Internal resistance: terminal voltage V = OCV - I R. Loads are electrical POWER P (W) plus,
optionally, a constant current I_c (A). With I = I_c + P/V and E' = OCV - I_c R,
    V² - E' V + P R = 0,  V = (E' + sqrt(E'² - 4 P R)) / 2   (the larger, physical root).
If E'² < 4 P R the pack cannot deliver P at all: it is held at its maximum-power point
V = E'/2, I = I_c + E'/(2R) (delivering E'²/(4R)) and the reading is flagged ``brownout``;
there is never a NaN. Charge is counted in coulombs: ΔmAh = I Δt / 3.6.

Loads
    - aerial: rotor shaft power (dynamics diag ``D_ROTOR_SHAFT_POWER``, motoring only) divided
      by ``motor_efficiency``, plus the avionics. The avionics are a current
      (``aerial_avionics_current_a``). Reasoned: the flight controller and receiver sit behind
      a linear regulator, which draws a constant current whatever the cell voltage. ``discharge``
      takes that current directly (``current_a``); for callers that want one power number,
      ``aerial_power_w`` converts it at the last measured voltage (``voltage_v``) or, by
      default, at the nominal 3.7 V (3.6 V for the NiMH). At hover the difference is below
      0.1 % of the draw; at the aquatic cruise about 1 %.
    - aquatic: actuator-disc (momentum) theory for each thruster at rest in the water,
      P_shaft = |T|^1.5 / sqrt(2 ρ A), A = π d²/4 (``thruster_prop_diameter_m``), divided by
      ``thruster_efficiency``, plus ``aquatic_avionics_current_a`` as for the aerial system.
      A thruster leaving the water (wetness w < 1) acts through a wetted disc of area w A, so
      for its effective thrust T_e = w T: P = |T_e|^1.5 / sqrt(2 ρ w A) = w |T|^1.5 /
      sqrt(2 ρ A), its shaft power scaled by its wetness; out of the water it draws nothing.
      The static (bollard) form is used for the rear thrusters too, although they advance at
      the cruise speed: the inflow is not in the diagnostics, and ``thruster_efficiency``,
      calibrated below, absorbs the difference (and the tiny motors' real losses).

Calibration ("aquatic cruise", defines the default ``thruster_efficiency``)
    Steady surge at 0.25 m/s, level, 1 m deep in fresh water: the two rear thrusters share the
    surge drag d_x v + d_xx v² (immersed fraction from the hull model, 1 at that depth) and the
    heave thruster holds down the net buoyancy ρ g V_hull - m g. The load (thrusters at
    constant electrical power, avionics at constant current) is stepped through ``discharge``
    until the terminal voltage reaches the critical 3.0 V; ``calibrate_thruster_efficiency``
    solves (brentq) for the efficiency that makes this last the paper's 10 min. Result at the
    default parameters: drag 0.3125 N (0.156 N per rear thruster), net buoyancy 0.422 N,
    ideal shaft power 0.335 W, efficiency 0.1875 (default 0.188, rounded), 1.78 W into the
    thrusters plus 0.12 A avionics: 0.58 A at the start, 0.66 A mean, 3.85 V falling to 3.0 V
    after 10.0 min with 109 of the 120 mAh drawn. Stepping is converged to 0.001 min at 0.5 s.

Hover ("model report")
    ω_h = sqrt(m g / 4k), shaft power 4 b ω_h³ (eqs. 12-13 at steady speed), through the LiPo
    until its terminal voltage reaches 3.3 V or it browns out. At the paper's k, b and 0.476 kg
    (ω_h = 626 rad/s) this is 112 W of shaft power, 149 W electrical at 75 %: 41.9 A from the
    full cell (terminal 3.57 V, already under the 3.6 V low warning), 43.5 A on average, and
    the terminal voltage reaches 3.3 V after 8.3 s with 100 of the 400 mAh drawn. Judged on
    the sag-compensated voltage it lasts 30 s; the whole capacity at 41.9 A would be 34 s.
    A full cell browns out at this load above 0.0295 ohm of internal resistance (the default
    is 0.015 ohm). The 400 mAh pack gives seconds, not minutes, of hover: that is what the
    paper's numbers imply, and it is kept.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from firmware_sim.vehicle.dynamics import D_ROTOR_SHAFT_POWER
from firmware_sim.vehicle.hydro import hull_immersion, thruster_wetness
from firmware_sim.vehicle.params import VehicleParams
from firmware_sim.vehicle.params import replace as replace_params
from world.world import World, open_water

MAH_PER_AMP_SECOND = 1.0 / 3.6  # 1 A for 1 s is 1000/3600 mAh

# MAVLink MAV_BATTERY_TYPE values, for BATTERY_STATUS.type.
MAV_BATTERY_TYPE_LIPO = 1
MAV_BATTERY_TYPE_NIMH = 4


@dataclass(frozen=True)
class Chemistry:
    """A pack of ``cells`` identical cells in series: its OCV curve and its thresholds.

    ``soc_table`` (0..1, increasing) and ``cell_ocv_table`` (V per cell, increasing) define the
    open-circuit voltage; the ``*_cell_v`` values are per cell. Pack values are properties.
    """

    name: str
    cells: int
    soc_table: tuple[float, ...]
    cell_ocv_table: tuple[float, ...]
    nominal_cell_v: float
    low_cell_v: float
    critical_cell_v: float
    mavlink_type: int
    source: str

    def __post_init__(self) -> None:
        soc = np.asarray(self.soc_table)
        ocv = np.asarray(self.cell_ocv_table)
        if soc.shape != ocv.shape or soc.size < 2:
            raise ValueError(f"{self.name}: SoC and OCV tables must match and have 2+ points")
        if soc[0] != 0.0 or soc[-1] != 1.0 or np.any(np.diff(soc) <= 0.0):
            raise ValueError(f"{self.name}: SoC table must rise strictly from 0 to 1")
        if np.any(np.diff(ocv) <= 0.0):
            raise ValueError(f"{self.name}: OCV table must rise strictly with charge")
        if not ocv[0] <= self.critical_cell_v < self.low_cell_v < ocv[-1]:
            raise ValueError(f"{self.name}: thresholds must lie inside the OCV range")

    @property
    def full_v(self) -> float:
        """Pack OCV at 100 % charge (V)."""
        return self.cells * self.cell_ocv_table[-1]

    @property
    def empty_v(self) -> float:
        """Pack OCV at 0 % charge (V)."""
        return self.cells * self.cell_ocv_table[0]

    @property
    def nominal_v(self) -> float:
        """Pack nominal voltage (V)."""
        return self.cells * self.nominal_cell_v

    @property
    def low_v(self) -> float:
        """Pack low-battery warning voltage (V)."""
        return self.cells * self.low_cell_v

    @property
    def critical_v(self) -> float:
        """Pack critical (end of discharge) voltage (V)."""
        return self.cells * self.critical_cell_v


LIPO_1S = Chemistry(
    name="LiPo 1S",
    cells=1,
    soc_table=(0.00, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50,
               0.55, 0.60, 0.65, 0.70, 0.75, 0.80, 0.85, 0.90, 0.95, 1.00),
    cell_ocv_table=(3.27, 3.61, 3.69, 3.71, 3.73, 3.75, 3.77, 3.79, 3.80, 3.82, 3.84,
                    3.85, 3.87, 3.91, 3.95, 3.98, 4.02, 4.08, 4.11, 4.15, 4.20),
    nominal_cell_v=3.7,
    low_cell_v=3.6,
    critical_cell_v=3.3,
    mavlink_type=MAV_BATTERY_TYPE_LIPO,
    source="OCV: AMPOW LiPo voltage chart (RC-hobby resting voltages, 5 % steps); "
           "low/critical: ArduPilot Methodic Configurator 'Lipo' recommended_low/crit",
)

NIMH_3S = Chemistry(
    name="NiMH 3 cells",
    cells=3,
    soc_table=(0.00, 0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 0.95, 1.00),
    cell_ocv_table=(1.00, 1.10, 1.16, 1.20, 1.21, 1.22, 1.23, 1.24, 1.25, 1.26, 1.28, 1.32,
                    1.40),
    nominal_cell_v=1.2,
    low_cell_v=1.1,
    critical_cell_v=1.0,
    mavlink_type=MAV_BATTERY_TYPE_NIMH,
    source="OCV: NiMH discharge shape (Wikipedia 'Nickel-metal hydride battery'; Energizer "
           "NiMH handbook): 1.40 V/cell after charge, 1.20-1.26 V plateau, 1.0 V/cell end",
)


def open_circuit_voltage(chemistry: Chemistry, soc: float) -> float:
    """Pack OCV (V) at state of charge ``soc`` (clamped to 0..1)."""
    s = min(1.0, max(0.0, float(soc)))
    soc_table, ocv_table = _tables(chemistry)
    return chemistry.cells * float(np.interp(s, soc_table, ocv_table))


@functools.cache
def _tables(chemistry: Chemistry) -> tuple[np.ndarray, np.ndarray]:
    """The chemistry's tables as arrays, once (np.interp converts tuples on every call)."""
    return np.asarray(chemistry.soc_table), np.asarray(chemistry.cell_ocv_table)


def max_power_w(ocv_v: float, resistance_ohm: float) -> float:
    """The most power a source of EMF ``ocv_v`` behind ``resistance_ohm`` can deliver (W)."""
    if resistance_ohm <= 0.0:
        return math.inf
    return ocv_v * ocv_v / (4.0 * resistance_ohm)


@dataclass(frozen=True)
class OperatingPoint:
    """Terminal voltage (V), current drawn (A), power delivered (W), and brownout."""

    voltage_v: float
    current_a: float
    power_w: float
    brownout: bool


def operating_point(ocv_v: float, resistance_ohm: float, power_w: float,
                    current_a: float = 0.0) -> OperatingPoint:
    """Solve V = OCV - I R for a load of ``power_w`` (W) plus ``current_a`` (A) constant.

    Larger root of V² - E'V + PR = 0 with E' = OCV - I_c R. If the pack cannot deliver the
    power, the maximum-power point with ``brownout`` set (module docstring).
    """
    if not (power_w >= 0.0 and current_a >= 0.0 and resistance_ohm >= 0.0 and ocv_v > 0.0):
        raise ValueError(f"need power >= 0, current >= 0, R >= 0, OCV > 0; got "
                         f"P={power_w!r}, I={current_a!r}, R={resistance_ohm!r}, OCV={ocv_v!r}")
    if resistance_ohm == 0.0:
        current = current_a + power_w / ocv_v
        return OperatingPoint(ocv_v, current, ocv_v * current, False)
    e_eff = ocv_v - current_a * resistance_ohm
    if e_eff <= 0.0:  # the constant current alone exceeds what the cell can push
        return OperatingPoint(0.0, ocv_v / resistance_ohm, 0.0, True)
    disc = e_eff * e_eff - 4.0 * power_w * resistance_ohm
    if disc < 0.0:
        v = 0.5 * e_eff
        current = current_a + v / resistance_ohm
        return OperatingPoint(v, current, v * current, True)
    v = 0.5 * (e_eff + math.sqrt(disc))
    current = current_a + power_w / v
    return OperatingPoint(v, current, v * current, False)


@dataclass(frozen=True)
class BatteryState:
    """A pack and how much charge has been drawn from it (coulomb counter, mAh)."""

    chemistry: Chemistry
    capacity_mah: float
    resistance_ohm: float
    charge_used_mah: float = 0.0

    def __post_init__(self) -> None:
        if not self.capacity_mah > 0.0 or not self.resistance_ohm >= 0.0:
            raise ValueError("capacity must be > 0 mAh and resistance >= 0 ohm")
        if not self.charge_used_mah >= 0.0:
            raise ValueError("charge used must be >= 0 mAh")

    @property
    def soc(self) -> float:
        """State of charge, 0..1 (0 once the rated capacity is used)."""
        return max(0.0, 1.0 - self.charge_used_mah / self.capacity_mah)

    @property
    def remaining_pct(self) -> float:
        """Remaining charge, percent of the rated capacity (0..100)."""
        return 100.0 * self.soc

    @property
    def ocv_v(self) -> float:
        """Open-circuit voltage of the pack now (V)."""
        return open_circuit_voltage(self.chemistry, self.soc)


@dataclass(frozen=True)
class BatteryReading:
    """What a battery monitor sees over one step.

    ``voltage_v`` and ``current_a`` hold during the step (evaluated at its start);
    ``remaining_pct`` and ``consumed_mah`` are after it.
    """

    voltage_v: float
    current_a: float
    power_w: float
    ocv_v: float
    remaining_pct: float
    consumed_mah: float
    brownout: bool
    low: bool  # terminal voltage at or below the chemistry's low threshold
    critical: bool  # at or below the critical threshold (or brownout)


def discharge(state: BatteryState, power_w: float, dt_s: float,
              current_a: float = 0.0) -> tuple[BatteryState, BatteryReading]:
    """Draw ``power_w`` (W) plus ``current_a`` (A) for ``dt_s`` (s); the new state and reading.

    Coulomb counting with the current at the start of the step (exact for a constant current).
    """
    if not dt_s >= 0.0:
        raise ValueError(f"dt must be >= 0 s, got {dt_s!r}")
    ocv = state.ocv_v
    op = operating_point(ocv, state.resistance_ohm, power_w, current_a)
    used = state.charge_used_mah + op.current_a * dt_s * MAH_PER_AMP_SECOND
    new_state = BatteryState(state.chemistry, state.capacity_mah, state.resistance_ohm, used)
    chem = state.chemistry
    reading = BatteryReading(
        voltage_v=op.voltage_v,
        current_a=op.current_a,
        power_w=op.power_w,
        ocv_v=ocv,
        remaining_pct=new_state.remaining_pct,
        consumed_mah=used,
        brownout=op.brownout,
        low=op.voltage_v <= chem.low_v,
        critical=op.brownout or op.voltage_v <= chem.critical_v,
    )
    return new_state, reading


def aerial_battery(p: VehicleParams) -> BatteryState:
    """The full 1S LiPo of the aerial system."""
    return BatteryState(LIPO_1S, p.lipo_capacity_mah, p.lipo_internal_resistance_ohm)


def aquatic_battery(p: VehicleParams) -> BatteryState:
    """The full 3-cell NiMH pack of the aquatic system."""
    return BatteryState(NIMH_3S, p.nimh_capacity_mah, p.nimh_internal_resistance_ohm)


# --- loads ------------------------------------------------------------------------------------


def aerial_motor_power_w(diag: np.ndarray, p: VehicleParams) -> float:
    """Electrical power into the four rotor motors (W): shaft power / motor efficiency."""
    return max(0.0, float(diag[D_ROTOR_SHAFT_POWER])) / p.motor_efficiency


def aerial_power_w(diag: np.ndarray, p: VehicleParams, voltage_v: float | None = None) -> float:
    """Aerial system's electrical load (W): motors plus the avionics current at ``voltage_v``
    (the last measured pack voltage; the LiPo's nominal 3.7 V if None)."""
    v = LIPO_1S.nominal_v if voltage_v is None else voltage_v
    return aerial_motor_power_w(diag, p) + p.aerial_avionics_current_a * v


def thruster_disc_area_m2(p: VehicleParams) -> float:
    """Actuator-disc area of one aquatic thruster, π d²/4 (m²)."""
    return math.pi * p.thruster_prop_diameter_m ** 2 / 4.0


def thruster_shaft_power_w(thrust_n: float, fluid_density: float, p: VehicleParams) -> float:
    """Ideal (momentum theory) shaft power of a fully wet thruster at rest, |T|^1.5/sqrt(2ρA)."""
    return float(abs(thrust_n) ** 1.5) / math.sqrt(2.0 * fluid_density * thruster_disc_area_m2(p))


def aquatic_motor_power_w(thrusts_effective: Sequence[float] | np.ndarray,
                          wetness: Sequence[float] | np.ndarray, fluid_density: float,
                          p: VehicleParams) -> float:
    """Electrical power into the heave, rear-left and rear-right thrusters (W).

    ``thrusts_effective`` are the dynamics' effective thrusts (thrust × wetness, N). Each
    thruster draws w |T|^1.5 / sqrt(2ρA) / efficiency with T its own thrust (T_e / w, capped at
    its rating): the module docstring explains the wetted-disc reasoning.
    """
    return ThrusterLoad(p, fluid_density).power_w(thrusts_effective, wetness)


class ThrusterLoad:
    """``aquatic_motor_power_w`` for one vehicle in one fluid, its constants worked out once
    (a simulation asks fifty times a second)."""

    __slots__ = ("_efficiency", "_limits", "_root")

    def __init__(self, p: VehicleParams, fluid_density: float) -> None:
        self._limits = (p.heave_thrust_max_n, p.rear_thrust_max_n, p.rear_thrust_max_n)
        self._root = math.sqrt(2.0 * fluid_density * thruster_disc_area_m2(p))
        self._efficiency = p.thruster_efficiency

    def power_w(self, thrusts_effective: Sequence[float] | np.ndarray,
                wetness: Sequence[float] | np.ndarray) -> float:
        total = 0.0
        for t_eff, wet, limit in zip(thrusts_effective, wetness, self._limits, strict=True):
            w = min(1.0, max(0.0, float(wet)))
            if w <= 1e-9:
                continue
            own = min(limit, abs(float(t_eff)) / w)
            total += w * (abs(own) ** 1.5 / self._root)
        return total / self._efficiency


def aquatic_power_w(thrusts_effective: Sequence[float] | np.ndarray,
                    wetness: Sequence[float] | np.ndarray, fluid_density: float,
                    p: VehicleParams, voltage_v: float | None = None) -> float:
    """Aquatic system's electrical load (W): thrusters plus the avionics current at
    ``voltage_v`` (the last measured pack voltage; the NiMH's nominal 3.6 V if None)."""
    v = NIMH_3S.nominal_v if voltage_v is None else voltage_v
    return (aquatic_motor_power_w(thrusts_effective, wetness, fluid_density, p)
            + p.aquatic_avionics_current_a * v)


# --- endurance ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Endurance:
    """A constant load run through ``discharge`` until the critical voltage or a brownout."""

    duration_s: float  # time at which the terminal voltage reaches critical (interpolated)
    ended_by: str  # "critical voltage", "brownout" or "never" (within max_s)
    initial_voltage_v: float
    initial_current_a: float
    mean_current_a: float  # charge drawn / duration
    mean_power_w: float  # energy delivered / duration
    charge_used_mah: float  # drawn by the end


def run_to_cutoff(battery: BatteryState, power_w: float, current_a: float, dt_s: float,
                  max_s: float = 360_000.0, resting: bool = False) -> Endurance:
    """Step ``discharge`` with a constant load until the terminal voltage reaches the critical
    voltage (interpolated linearly within the last step, so the result is continuous in the
    load) or the pack browns out. ``resting`` compares the open-circuit (sag-compensated)
    voltage instead, as ArduPilot does with BATT_FS_VOLTSRC = 1."""
    crit = battery.chemistry.critical_v
    state = battery
    first: BatteryReading | None = None
    prev: BatteryReading | None = None
    t = charge_as = energy_j = 0.0
    ended_by = "never"
    while t < max_s:
        new_state, reading = discharge(state, power_w, dt_s, current_a)
        if first is None:
            first = reading
            if reading.current_a <= 0.0:  # no load: the pack never runs down
                break
        v = reading.ocv_v if resting else reading.voltage_v
        if reading.brownout or v <= crit:
            ended_by = "brownout" if reading.brownout else "critical voltage"
            if prev is not None and not reading.brownout:
                # the voltage fell from prev to this reading over the last step: back up
                v_prev = prev.ocv_v if resting else prev.voltage_v
                back = dt_s * (crit - v) / (v_prev - v)
                t -= back
                charge_as -= back * prev.current_a
                energy_j -= back * prev.power_w
            break
        charge_as += reading.current_a * dt_s
        energy_j += reading.power_w * dt_s
        prev = reading
        state = new_state
        t += dt_s
    assert first is not None
    mean_i = charge_as / t if t > 0.0 else first.current_a
    mean_p = energy_j / t if t > 0.0 else first.power_w
    return Endurance(t if ended_by != "never" else math.inf, ended_by, first.voltage_v,
                     first.current_a, mean_i, mean_p,
                     battery.charge_used_mah + charge_as * MAH_PER_AMP_SECOND)


CRUISE_SPEED_M_S = 0.25
CRUISE_DEPTH_M = 1.0
CRUISE_STEP_S = 0.5
HOVER_STEP_S = 0.01


@dataclass(frozen=True)
class CruiseCalibration:
    """The aquatic cruise load on the NiMH pack and how long the pack lasts under it."""

    speed_m_s: float
    depth_m: float
    fluid_density_kg_m3: float
    surge_drag_n: float
    rear_thrust_n: float  # each of the two rear thrusters
    heave_thrust_n: float  # magnitude: the net buoyancy the heave thruster holds
    shaft_power_w: float  # ideal, all three thrusters
    motor_power_w: float  # electrical, into the thrusters
    avionics_current_a: float
    thruster_efficiency: float
    initial_voltage_v: float
    initial_current_a: float
    mean_current_a: float
    mean_power_w: float
    endurance_min: float
    ended_by: str


def aquatic_cruise_endurance_min(p: VehicleParams, world: World | None = None
                                 ) -> CruiseCalibration:
    """Aquatic cruise (module docstring) through the NiMH to its critical voltage.

    ``world`` gives the fluid and gravity (default: open fresh water, the calibration case).
    """
    w = open_water("fresh") if world is None else world
    wp = w.compiled()
    rho, g = wp.fluid_density, wp.gravity
    pos = np.array([0.0, 0.0, CRUISE_DEPTH_M])
    level = np.eye(3)
    immersion, _ = hull_immersion(pos, level, True, p)
    wet = thruster_wetness(pos, level, True, p)
    v = CRUISE_SPEED_M_S
    drag = immersion * (p.damping_linear_x * v + p.damping_quadratic_x * v * v)
    rear = drag / 2.0
    heave = abs(rho * g * p.hull_volume_m3 * immersion - p.mass_kg * g)
    thrusts = np.array([heave, rear, rear])  # effective thrusts (N), what the water feels
    shaft = float(sum(wi * thruster_shaft_power_w(ti / wi, rho, p)
                      for ti, wi in zip(thrusts, wet, strict=True) if wi > 1e-9))
    motor = aquatic_motor_power_w(thrusts, wet, rho, p)
    run = run_to_cutoff(aquatic_battery(p), motor, p.aquatic_avionics_current_a, CRUISE_STEP_S)
    return CruiseCalibration(
        speed_m_s=v, depth_m=CRUISE_DEPTH_M, fluid_density_kg_m3=rho, surge_drag_n=drag,
        rear_thrust_n=rear, heave_thrust_n=heave, shaft_power_w=shaft, motor_power_w=motor,
        avionics_current_a=p.aquatic_avionics_current_a,
        thruster_efficiency=p.thruster_efficiency, initial_voltage_v=run.initial_voltage_v,
        initial_current_a=run.initial_current_a, mean_current_a=run.mean_current_a,
        mean_power_w=run.mean_power_w, endurance_min=run.duration_s / 60.0, ended_by=run.ended_by)


def calibrate_thruster_efficiency(p: VehicleParams, world: World | None = None,
                                  target_min: float = 10.0) -> float:
    """The ``thruster_efficiency`` for which the aquatic cruise lasts ``target_min`` minutes."""

    def gap(eta: float) -> float:
        q = replace_params(p, thruster_efficiency=eta)
        return aquatic_cruise_endurance_min(q, world).endurance_min - target_min

    lo, hi = 1e-3, 1.0
    if gap(hi) < 0.0:
        raise ValueError(f"even a lossless thruster cannot cruise for {target_min} min")
    if gap(lo) > 0.0:
        raise ValueError(f"the cruise lasts over {target_min} min at any efficiency")
    from scipy.optimize import brentq  # here only: the running vehicle never calibrates

    return float(brentq(gap, lo, hi, xtol=1e-7))


@dataclass(frozen=True)
class HoverEndurance:
    """Hover on the aerial LiPo: the load, and how long the pack holds it."""

    rotor_speed_rad_s: float
    shaft_power_w: float  # all four rotors
    motor_power_w: float  # electrical, into the motors
    avionics_current_a: float
    initial_voltage_v: float
    initial_current_a: float
    mean_current_a: float
    endurance_s: float  # to the critical voltage (or brownout)
    ended_by: str
    charge_used_mah: float  # when it ends
    resting_cutoff_s: float  # to the critical voltage judged on the sag-compensated OCV
    capacity_limited_s: float  # if the whole capacity could be drawn at the initial current
    brownout_resistance_ohm: float  # a full pack browns out above this internal resistance


def _hover_rotors(p: VehicleParams, world: World | None) -> tuple[float, float, float]:
    """Hover's rotor speed (rad/s), shaft power and electrical motor power (W)."""
    w = open_water("fresh") if world is None else world
    omega = math.sqrt(p.mass_kg * w.gravity_m_s2 / (4.0 * p.lift_constant))
    shaft = 4.0 * p.drag_constant * omega ** 3
    return omega, shaft, shaft / p.motor_efficiency


def hover_motor_power_w(p: VehicleParams, world: World | None = None) -> float:
    """Electrical power into the four motors at hover (W; the avionics current is extra)."""
    return _hover_rotors(p, world)[2]


def hover_endurance(p: VehicleParams, world: World | None = None) -> HoverEndurance:
    """Hover (module docstring) through the LiPo to its critical voltage or a brownout.

    Only the world's gravity is used: k and b are the paper's constants (sea-level air).
    """
    omega, shaft, motor = _hover_rotors(p, world)
    battery = aerial_battery(p)
    run = run_to_cutoff(battery, motor, p.aerial_avionics_current_a, HOVER_STEP_S)
    e, i_c = LIPO_1S.full_v, p.aerial_avionics_current_a
    # (E - I_c R)² = 4 P R, smaller root, in the form that stays finite for I_c = 0
    b = 2.0 * e * i_c + 4.0 * motor
    r_brownout = 2.0 * e * e / (b + math.sqrt(b * b - 4.0 * i_c * i_c * e * e))
    return HoverEndurance(
        rotor_speed_rad_s=omega, shaft_power_w=shaft, motor_power_w=motor,
        avionics_current_a=p.aerial_avionics_current_a,
        initial_voltage_v=run.initial_voltage_v, initial_current_a=run.initial_current_a,
        mean_current_a=run.mean_current_a, endurance_s=run.duration_s, ended_by=run.ended_by,
        charge_used_mah=run.charge_used_mah,
        resting_cutoff_s=run_to_cutoff(battery, motor, i_c, HOVER_STEP_S, resting=True
                                       ).duration_s,
        capacity_limited_s=p.lipo_capacity_mah / MAH_PER_AMP_SECOND / run.initial_current_a,
        brownout_resistance_ohm=r_brownout,
    )


def hover_endurance_s(p: VehicleParams, world: World | None = None) -> float:
    """Seconds of hover the LiPo gives before its critical voltage (or a brownout)."""
    return hover_endurance(p, world).endurance_s
