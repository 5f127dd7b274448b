"""How long a plan takes, where the vehicle goes, and what it costs each battery.

``estimate(plan)`` walks the phases in order, per vehicle, and turns each item into straight
``Segment``s (north, east, up metres; up is negative under water) with durations, the
vehicle's state before and after (ground, floating, submerged, in the air), and the charge
drawn from each pack. It is forgiving: an item in the wrong medium takes no time, a waypoint
before a takeoff is flown as if airborne. Judging the plan is ``missions.check``'s job; this
only measures, so a later link prediction or the ground station's phase sequencer can use the
same trajectory and timings.

Timing (defaults are the firmware's parameter defaults, firmware_sim/autopilot/params.py)
    - aerial: horizontal speed 3 m/s (WPNAV_SPEED), climb 1.5 m/s (WPNAV_SPEED_UP), descent
      1 m/s (WPNAV_SPEED_DN), acceleration 2 m/s² (WPNAV_ACCEL). A leg from stop to stop on
      one axis takes d/v + v/a (a trapezoid; 2·sqrt(d/a) if too short to reach v); a leg
      moving both ways takes the longer of its horizontal and vertical times (ArduCopter
      flies them together). Landing descends at the descent speed to 2 m (LAND_ALT_LOW),
      then at 0.5 m/s (LAND_SPEED); NAV_LAND with a position first flies there at its
      height. RTL climbs to at least 7 m (RTL_ALT), flies to the nearer of home and the nearest
      rally point, and lands there.
    - aquatic, as the firmware flies it (guidance.WaterNav; docs/missions.md): a swim turns
      onto its bearing first (TURN_RATE_RAD_S), cruises at the speed the surge loop holds for
      AQUA_SPEED (SURGE_HELD_M_S), slows within SLOW_RADIUS_M and arrives at AQUA_WP_RADIUS;
      a dive goes at the slower of AQUA_SPEED_DN and what the usable heave thrust reaches
      against the fluid's buoyancy, plus the depth loop's lag; a rise at the held rate
      (RISE_HELD_M_S), a surfacing to AQUA_DEPTH_TOL under the surface-hold depth then on the
      buoyancy; after a phase's last item surfaces, the float up to the surface band. The
      longer of the horizontal and vertical times, as before.
    - a phase's speeds and speed items change these; each phase starts from the defaults
      (ArduPilot resets its navigation speeds when a mission starts).

Energy (``BatteryModel``, from firmware_sim/vehicle/battery.py's own calibration)
    - aerial pack: every second in the air draws the hover current (about 43 A: the paper's
      vehicle hovers about 30 s on its 400 mAh pack, to the sag-compensated critical voltage);
      forward flight at these speeds costs about the same as hovering, so this holds for
      every airborne second. Standing or floating with the rotors stopped costs nothing.
    - aquatic pack (``aquatic_model(fluid)``): each segment draws the avionics plus its
      thrusters' power (battery.aquatic_motor_power_w in the plan's fluid): at depth the heave
      thruster holds the net buoyancy rho g V - m g (0.42 N fresh, 0.56 N sea), plus a dive's
      heave drag or less a rise's; afloat it is off; the rear thrusters share the surge drag.
      Power becomes current at the calibrated cruise's amperes per watt (means over a whole
      discharge: a fresh pack draws a little less).
    - usable charge is what the pack gives before its critical voltage at the hover current
      (aerial: 398 of 400 mAh) or the cruise in the plan's fluid (aquatic,
      battery.aquatic_cruise_endurance_min: 110 mAh fresh, 101 mAh at sea); a pack's rating
      other than the paper's scales it.
    - the budget (``PackUse.budget_mah``) is the usable charge less the plan's reserve, and
      never more than the pack's rating less what the firmware's low failsafe keeps back
      (BATT_LOW_MAH 150 mAh, BATT2_LOW_MAH 12 mAh, firmware_sim/autopilot/params.py): the
      charge a LAND from 5 m (a surfacing) needs, so a plan that draws more is landed where
      it is by the failsafe. That reserve does not scale with the pack (a landing needs the
      same charge from any). On the paper's 400 mAh LiPo the failsafe binds: 250 mAh.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from enum import StrEnum
from functools import cache
from typing import NamedTuple

from missions import performance
from missions.geometry import WorldView, build_world
from missions.model import (
    ChangeSpeed,
    Command,
    Delay,
    Dive,
    Domain,
    Item,
    Jump,
    Land,
    Loiter,
    Phase,
    Plan,
    Position,
    ReturnToLaunch,
    StartMedium,
    Surface,
    Takeoff,
    Vehicle,
    Waypoint,
    item_type_name,
    resolve,
)
from world.geo import wrap_pi
from world.performance import Speeds, VehiclePerformance
from world.world import open_water

__all__ = [
    "AERIAL_DEFAULTS",
    "AQUATIC_DEFAULTS",
    "AquaticModel",
    "BatteryModel",
    "Leg",
    "PackUse",
    "PhaseEstimate",
    "PlanEstimate",
    "Point",
    "Segment",
    "SpeedLimits",
    "State",
    "aquatic_model",
    "battery_model",
    "estimate",
    "limits_for",
]

# The firmware's parameter defaults, as the default vehicle's performance has them
# (missions.performance.DEFAULT, checked against the firmware's in tests/test_layers.py).
LAND_ALT_LOW_M = performance.DEFAULT.land_alt_low_m  # LAND_ALT_LOW 200 cm: the landing slows
LAND_SPEED_M_S = performance.DEFAULT.land_speed_m_s  # LAND_SPEED 50 cm/s
RTL_ALT_M = performance.DEFAULT.rtl_alt_m  # RTL_ALT 700 cm (clears the default bridge deck)
AERIAL_ACCEL_M_S2 = performance.DEFAULT.aerial_accel_m_s2  # WPNAV_ACCEL 200 cm/s/s


@dataclass(frozen=True)
class SpeedLimits:
    """A medium's default speeds and the range the firmware accepts for each (m/s)."""

    speed_m_s: float
    up_m_s: float
    down_m_s: float
    speed_range: tuple[float, float]
    up_range: tuple[float, float]
    down_range: tuple[float, float]
    params: tuple[str, str, str]  # the firmware parameters behind them


def _limits(s: Speeds, params: tuple[str, str, str]) -> SpeedLimits:
    return SpeedLimits(s.speed_m_s, s.up_m_s, s.down_m_s, s.speed_range, s.up_range,
                       s.down_range, params)


AERIAL_DEFAULTS = _limits(performance.DEFAULT.aerial_speeds,
                          ("WPNAV_SPEED", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN"))
AQUATIC_DEFAULTS = _limits(performance.DEFAULT.aquatic_speeds,
                           ("AQUA_SPEED", "AQUA_SPEED_UP", "AQUA_SPEED_DN"))


def limits_for(medium: Domain) -> SpeedLimits:
    return AERIAL_DEFAULTS if medium is Domain.AERIAL else AQUATIC_DEFAULTS


# -- batteries --------------------------------------------------------------------------------


@dataclass(frozen=True)
class BatteryModel:
    """Currents and usable shares of the two packs, from the vehicle model.

    ``aerial_current_a``: mean hover draw until the sag-compensated critical voltage;
    ``aerial_usable_fraction``: the share of the rated capacity drawn by then;
    ``aerial_endurance_s``: that hover time on the paper's 400 mAh. The same for the aquatic
    pack at the calibrated cruise (0.25 m/s at 1 m in fresh water). ``*_reserve_mah``: what
    the firmware's low failsafe keeps back (BATT_LOW_MAH, BATT2_LOW_MAH): no plan may use it.
    """

    aerial_current_a: float
    aerial_usable_fraction: float
    aerial_endurance_s: float
    aquatic_current_a: float
    aquatic_usable_fraction: float
    aquatic_endurance_s: float
    aerial_reserve_mah: float = 0.0
    aquatic_reserve_mah: float = 0.0


def battery_model() -> BatteryModel:
    """From the vehicle's performance (``missions.performance.current``): the firmware's
    battery model run to its cutoffs, the calibrated cruise in fresh water."""
    return _battery_model(performance.current())


@cache
def _battery_model(perf: VehiclePerformance) -> BatteryModel:
    cruise = perf.fluid("fresh")
    aq_s = cruise.cruise_endurance_s
    return BatteryModel(
        aerial_current_a=perf.hover_current_a,
        aerial_usable_fraction=perf.hover_charge_mah / perf.lipo_capacity_mah,
        aerial_endurance_s=perf.hover_duration_s,
        aquatic_current_a=cruise.cruise_current_a,
        aquatic_usable_fraction=(cruise.cruise_current_a * aq_s / 3.6) / perf.nimh_capacity_mah,
        aquatic_endurance_s=aq_s,
        aerial_reserve_mah=perf.batt_low_mah,
        aquatic_reserve_mah=perf.batt2_low_mah,
    )


# -- the aquatic system in the plan's fluid ----------------------------------------------------

# Calibrated on closed-loop flights (firmware_sim.autopilot.closed_loop, RTK GPS, fresh and sea
# water; docs/missions.md "The time and battery estimate"): what the firmware's guidance,
# controllers and power limit make of the set speeds. Everything else below comes from the
# firmware's own constants and the vehicle model.
TURN_RATE_RAD_S = 0.8  # turning onto a leg on the rear thrusters: about 2 s per 90°
# (set speed, speed through the water it actually holds) for AQUA_SPEED and AQUA_SPEED_UP:
# the surge loop settles short of its setpoint above about 0.15 m/s, and the depth loop lags
# its rising reference more the faster the reference moves
SURGE_HELD_M_S = ((0.0, 0.0), (0.15, 0.148), (0.25, 0.202), (0.35, 0.235))
RISE_HELD_M_S = ((0.0, 0.0), (0.15, 0.139), (0.25, 0.181), (0.35, 0.203))
SWIM_END_S = -0.8  # the slowing within SLOW_RADIUS_M ends sooner than the pure law says
HEAVE_USABLE_FRACTION = 0.85  # of the heave thruster's rating, under AQUA_BAT_PWR_PCT
DIVE_LAG_S = 0.65  # the depth loop's lag behind its diving reference, to AQUA_DEPTH_TOL
SURFACE_LAG_S = 1.5  # the last AQUA_DEPTH_TOL of a surfacing, on the buoyancy


def _held(table: tuple[tuple[float, float], ...], speed: float) -> float:
    """The speed held for a set ``speed`` (linear in ``table``, proportional beyond it)."""
    for (s0, v0), (s1, v1) in itertools.pairwise(table):
        if speed <= s1:
            return v0 + (v1 - v0) * (speed - s0) / (s1 - s0)
    s_last, v_last = table[-1]
    return v_last * speed / s_last


def _drag_speed(force_n: float, linear: float, quadratic: float) -> float:
    """The speed at which linear·v + quadratic·v² equals ``force_n`` (0 if not positive)."""
    if force_n <= 0.0:
        return 0.0
    return (-linear + math.sqrt(linear * linear + 4.0 * quadratic * force_n)) / (2.0 * quadratic)


@dataclass(frozen=True)
class AquaticModel:
    """The aquatic system in one fluid, from the vehicle's performance (``world.performance``:
    the firmware's vehicle and battery models' numbers).

    ``net_buoyancy_n``: ρ g V_hull - m g, fully submerged (N, + up), what the heave thruster
    holds down at depth (negative: the vehicle sinks, the thruster holds it up);
    ``surface_immersion`` and ``surface_wetness`` (heave, rear left, rear right): afloat at
    rest; ``dive_max_m_s``: the fastest descent the usable heave thrust gives against the
    buoyancy and the heave damping; ``float_m_s``: the rise on the buoyancy alone (the heave
    thruster off); ``usable_fraction`` of the NiMH's rating at the cruise in this fluid,
    ``cruise`` the calibration itself (aquatic_cruise_endurance_min in this fluid).
    """

    fluid: str
    density_kg_m3: float
    gravity_m_s2: float
    net_buoyancy_n: float
    floats: bool
    surface_immersion: float
    surface_wetness: tuple[float, float, float]
    dive_max_m_s: float
    float_m_s: float
    usable_fraction: float
    endurance_s: float
    cruise_current_a: float
    avionics_current_a: float
    amps_per_motor_watt: float  # at the cruise: (mean current - avionics) / motor power
    vehicle: VehiclePerformance = field(repr=False, compare=False, default=performance.DEFAULT)

    def current_a(self, heave_n: float, surge_n: float, yaw_nm: float = 0.0, *,
                  surface: bool = False) -> float:
        """Mean NiMH current (A) while the thrusters deliver ``heave_n`` (either sign) and
        ``surge_n`` (shared by the two rear thrusters), submerged or afloat: their electrical
        power (battery.aquatic_motor_power_w) at the calibrated cruise's amperes per watt,
        plus the avionics."""
        del yaw_nm  # turning costs little beside holding depth; not modelled
        wet = self.surface_wetness if surface else (1.0, 1.0, 1.0)
        thrusts = (abs(heave_n), abs(surge_n) / 2.0, abs(surge_n) / 2.0)
        motor = performance.thruster_power_w(self.vehicle, thrusts, wet, self.density_kg_m3)
        return self.avionics_current_a + motor * self.amps_per_motor_watt

    def surge_drag_n(self, speed_m_s: float, *, surface: bool = False) -> float:
        """The hull's surge drag (N) at ``speed_m_s``, at depth or afloat."""
        p, f = self.vehicle, self.surface_immersion if surface else 1.0
        return f * (p.damping_linear_x * speed_m_s + p.damping_quadratic_x * speed_m_s ** 2)

    def heave_drag_n(self, speed_m_s: float) -> float:
        """The hull's heave drag (N) at ``speed_m_s``, submerged."""
        p, v = self.vehicle, abs(speed_m_s)
        return p.damping_linear_z * v + p.damping_quadratic_z * v * v


def aquatic_model(fluid: str = "fresh") -> AquaticModel:
    """The aquatic system in ``fluid`` ("fresh", "brackish", "sea", "oil"), from the
    vehicle's performance (``missions.performance.current``)."""
    return _aquatic_model(performance.current(), fluid)


@cache
def _aquatic_model(p: VehiclePerformance, fluid: str) -> AquaticModel:
    world = open_water(fluid)
    rho, g = world.fluid.density_kg_m3, world.gravity_m_s2
    net = rho * g * p.hull_volume_m3 - p.mass_kg * g
    at = p.fluid(fluid)
    usable_heave = HEAVE_USABLE_FRACTION * p.heave_thrust_max_n
    dive = _drag_speed(usable_heave - net, p.damping_linear_z, p.damping_quadratic_z)
    rise = _drag_speed(net, p.damping_linear_z, p.damping_quadratic_z)
    endurance = at.cruise_endurance_s
    return AquaticModel(
        fluid=fluid, density_kg_m3=rho, gravity_m_s2=g, net_buoyancy_n=net, floats=net > 0.0,
        surface_immersion=at.surface_immersion, surface_wetness=at.surface_wetness,
        dive_max_m_s=dive, float_m_s=rise,
        usable_fraction=(at.cruise_current_a * endurance / 3.6) / p.nimh_capacity_mah,
        endurance_s=endurance, cruise_current_a=at.cruise_current_a,
        avionics_current_a=p.aquatic_avionics_current_a,
        amps_per_motor_watt=(at.cruise_current_a - p.aquatic_avionics_current_a)
        / at.cruise_motor_power_w,
        vehicle=p,
    )


def _nav_constants() -> tuple[float, float]:
    """AQUA_WP_RADIUS and AQUA_DEPTH_TOL defaults (m), the firmware's parameter defaults."""
    p = performance.current()
    return p.aqua_wp_radius_m, p.aqua_depth_tol_m


# -- results ----------------------------------------------------------------------------------


class State(StrEnum):
    """Where the vehicle is between items."""

    GROUND = "ground"  # standing on land, rotors stopped
    FLOATING = "floating"  # at the surface
    SUBMERGED = "submerged"
    AIR = "air"


class Point(NamedTuple):
    """Metres north and east of home, and up from the water surface (negative: depth)."""

    north_m: float
    east_m: float
    up_m: float


@dataclass(frozen=True)
class Segment:
    """A straight piece of the path, flown in ``duration_s``; ``airborne`` if in the air."""

    start: Point
    end: Point
    duration_s: float
    airborne: bool


@dataclass(frozen=True)
class Leg:
    """What one item does: ``phase`` and ``item`` indices (the plan's), its segments, time,
    charge drawn from each pack, and the vehicle's state and position before and after."""

    phase: int
    item: int
    kind: str
    vehicle: str
    start_time_s: float
    duration_s: float
    segments: tuple[Segment, ...]
    aerial_mah: float
    aquatic_mah: float
    before: State
    after: State
    start: Point
    end: Point


@dataclass(frozen=True)
class PackUse:
    """A pack's charge drawn so far against what it can give (mAh), and the time it ran;
    ``failsafe_mah``: what the firmware's low failsafe keeps back (BATT_LOW_MAH)."""

    capacity_mah: float
    usable_mah: float
    current_a: float
    used_mah: float
    time_s: float
    failsafe_mah: float = 0.0

    @property
    def used_pct(self) -> float:
        """Share of the usable charge drawn, percent."""
        return 100.0 * self.used_mah / self.usable_mah if self.usable_mah > 0 else math.inf

    def budget_mah(self, reserve_pct: float) -> float:
        """The usable charge less ``reserve_pct`` of it, and at most the rating less the
        failsafe's reserve: a plan must leave both (module docstring). NaN for a pack
        without a rating (a plan's own error, reported by check)."""
        if not (math.isfinite(self.capacity_mah) and self.capacity_mah > 0.0):
            return math.nan
        return max(0.0, min(self.usable_mah * (1.0 - reserve_pct / 100.0),
                            self.capacity_mah - self.failsafe_mah))

    def failsafe_binds(self, reserve_pct: float) -> bool:
        """The low failsafe's reserve, not the plan's, sets the budget."""
        return self.failsafe_mah > 0.0 and self.budget_mah(reserve_pct) >= \
            self.capacity_mah - self.failsafe_mah - 1e-9


@dataclass(frozen=True)
class PhaseEstimate:
    """One phase: its legs, its own time, and each pack's use by its end (cumulative over the
    vehicle's phases so far)."""

    index: int
    name: str
    medium: Domain
    vehicle: str
    start_time_s: float
    duration_s: float
    legs: tuple[Leg, ...]
    before: State
    after: State
    start: Point
    end: Point
    aerial: PackUse
    aquatic: PackUse


@dataclass(frozen=True)
class PlanEstimate:
    """Every phase's estimate, in plan order; times run per vehicle from its plan start."""

    phases: tuple[PhaseEstimate, ...]
    #: phases whose jumps repeat more than MAX_STEPS items: the walk stopped there
    overflow: frozenset[int] = frozenset()

    def totals(self) -> dict[str, tuple[PackUse, PackUse]]:
        """Per vehicle name: the (aerial, aquatic) pack use at the end of the plan."""
        out: dict[str, tuple[PackUse, PackUse]] = {}
        for p in self.phases:
            out[p.vehicle] = (p.aerial, p.aquatic)
        return out

    @property
    def legs(self) -> tuple[Leg, ...]:
        return tuple(leg for p in self.phases for leg in p.legs)


# -- timing -----------------------------------------------------------------------------------


def _trap(distance: float, speed: float, accel: float) -> float:
    """Stop-to-stop time over ``distance`` at cruise ``speed`` and ``accel`` (inf: instant)."""
    if distance <= 0.0:
        return 0.0
    if math.isinf(accel):
        return distance / speed
    if distance >= speed * speed / accel:
        return distance / speed + speed / accel
    return 2.0 * math.sqrt(distance / accel)


@dataclass
class _Vehicle:
    """A vehicle's running state during the walk."""

    spec: Vehicle
    state: State
    pos: Point
    time_s: float = 0.0
    air_s: float = 0.0
    aqua_s: float = 0.0
    aqua_mah: float = 0.0
    heading_rad: float = 0.0  # changes only when it swims (the aerial phases hold their yaw)


class _Walker:
    def __init__(self, plan: Plan, view: WorldView) -> None:
        self.plan = plan
        self.view = view
        self.model = battery_model()
        self.aqua = aquatic_model(plan.world.fluid)
        state = State.FLOATING if plan.start is StartMedium.FLOATING else State.GROUND
        n, e = (0.0, 0.0) if plan.start_position is None else resolve(plan.home,
                                                                       plan.start_position)
        heading = math.radians(plan.home.heading_deg)
        self.overflow: set[int] = set()
        self.vehicles: dict[str, _Vehicle] = {
            v.name: _Vehicle(v, state, Point(n, e, 0.0), heading_rad=heading)
            for v in plan.vehicles}

    def _pack(self, v: _Vehicle, aerial: bool) -> PackUse:
        m = self.model
        if aerial:
            cap, cur, t = v.spec.aerial_battery_mah, m.aerial_current_a, v.air_s
            return PackUse(cap, cap * m.aerial_usable_fraction, cur, t * cur / 3.6, t,
                           m.aerial_reserve_mah)
        a = self.aqua
        cap, t = v.spec.aquatic_battery_mah, v.aqua_s
        cur = v.aqua_mah * 3.6 / t if t > 0 else a.cruise_current_a
        return PackUse(cap, cap * a.usable_fraction, cur, v.aqua_mah, t, m.aquatic_reserve_mah)

    def phase(self, index: int, phase: Phase) -> PhaseEstimate | None:
        spec = self.plan.vehicle_for(phase)
        if spec is None:
            return None
        v = self.vehicles[spec.name]
        lim = limits_for(phase.medium)
        speeds = {"speed": phase.speeds.speed_m_s or lim.speed_m_s,
                  "up": phase.speeds.up_m_s or lim.up_m_s,
                  "down": phase.speeds.down_m_s or lim.down_m_s}
        before, start, t0 = v.state, v.pos, v.time_s
        # A phase can only start at the surface or on the ground (check says so if not):
        # measure from there.
        if phase.medium is Domain.AQUATIC and v.state in (State.AIR, State.GROUND):
            v.state, v.pos = State.FLOATING, Point(v.pos.north_m, v.pos.east_m, 0.0)
        if phase.medium is Domain.AERIAL and v.state is State.SUBMERGED:
            v.state, v.pos = State.FLOATING, Point(v.pos.north_m, v.pos.east_m, 0.0)
        legs = self._run(index, phase, v, speeds)
        if phase.medium is Domain.AQUATIC and legs:
            legs[-1] = self._float_up(legs[-1], v)
        return PhaseEstimate(
            index=index, name=phase.name, medium=phase.medium, vehicle=spec.name,
            start_time_s=t0, duration_s=v.time_s - t0, legs=tuple(legs), before=before,
            after=v.state, start=start, end=v.pos,
            aerial=self._pack(v, True), aquatic=self._pack(v, False),
        )

    def _run(self, index: int, phase: Phase, v: _Vehicle,
             speeds: dict[str, float]) -> list[Leg]:
        """Fly the phase's items in the executor's order: one leg per item, its first time
        through; the laps a jump repeats are added to the leg of the innermost jump whose
        loop they are (so a jump's leg is its repeats). DO_JUMP counters are kept as the
        executor keeps them (reset when a jump is used up); a jump that repeats forever is
        followed no time (check says so), and a jump to no item ends the phase there, as it
        stops the mission. Items a forward jump skips take no time."""
        from missions.commands import planning_item

        offset = 1 + sum(x is not None for x in (phase.speeds.speed_m_s, phase.speeds.up_m_s,
                                                 phase.speeds.down_m_s))
        n = len(phase.items)
        items = [planning_item(it, phase.medium, self.plan.home, offset, n)
                 for it in phase.items]
        legs: dict[int, Leg] = {}
        extra: dict[int, list[Leg]] = {}  # the repeats each jump's leg gathers
        left: dict[int, int] = {}
        loops: list[int] = []  # the jumps whose loops are being flown, innermost last
        j = steps = 0
        while j < n:
            steps += 1
            if steps > MAX_STEPS:
                self.overflow.add(index)
                break
            item = items[j]
            if isinstance(item, Jump):
                if j not in legs:
                    legs[j] = self.item(index, j, phase.medium, item, v, speeds)
                target = item.to_item
                if not 0 <= target < n or target == j:
                    break  # the executor stops the mission here
                count = left.get(j, item.repeat)
                if count > 0:
                    left[j] = count - 1
                    if j in loops:
                        del loops[loops.index(j) + 1:]
                    else:
                        loops.append(j)
                    j = target
                    continue
                left.pop(j, None)
                if j in loops:
                    del loops[loops.index(j):]
                j += 1
                continue
            leg = self.item(index, j, phase.medium, item, v, speeds)
            if j not in legs:
                legs[j] = leg
            else:
                extra.setdefault(loops[-1] if loops else j, []).append(leg)
            j += 1
        for k in range(n):  # never reached: no time, where the vehicle ended
            if k not in legs:
                legs[k] = Leg(phase=index, item=k, kind=_kind(items[k]), vehicle=v.spec.name,
                              start_time_s=v.time_s, duration_s=0.0, segments=(),
                              aerial_mah=0.0, aquatic_mah=0.0, before=v.state, after=v.state,
                              start=v.pos, end=v.pos)
        return [_joined(legs[k], extra.get(k, [])) for k in range(n)]

    def _float_up(self, leg: Leg, v: _Vehicle) -> Leg:
        """After a phase's last item surfaces the vehicle, it floats up on its buoyancy from
        AQUA_DEPTH_TOL under the surface-hold depth until the medium estimator calls it at
        the surface (SUBMERGED_EXIT_M), before the ground station sees the phase done."""
        a = self.aqua
        if not (leg.before is State.SUBMERGED and leg.after is State.FLOATING and a.floats
                and a.float_m_s > 0.0):
            return leg
        _, tol = _nav_constants()
        perf = performance.current()
        tail = (perf.surface_hold_depth_m + tol - perf.submerged_exit_m) / a.float_m_s
        seg = Segment(v.pos, v.pos, tail, False)
        mah = self._aqua_current(seg) * tail / 3.6
        v.time_s += tail
        v.aqua_s += tail
        v.aqua_mah += mah
        return replace(leg, duration_s=leg.duration_s + tail, segments=(*leg.segments, seg),
                       aquatic_mah=leg.aquatic_mah + mah)

    def _aqua_time(self, a: Point, to: Point, speeds: dict[str, float], v: _Vehicle) -> float:
        """An aquatic move as the firmware flies it (guidance.WaterNav, module docstring):
        the turn onto the leg, the swim with its slowing within SLOW_RADIUS_M to the arrival
        radius, the depth reference's ramp and the depth loop's lag; the longer of the two."""
        perf = performance.current()
        SLOW_RADIUS_M, STOP_RADIUS_M = perf.slow_radius_m, perf.stop_radius_m
        SURFACE_HOLD_DEPTH_M = perf.surface_hold_depth_m
        radius, tol = _nav_constants()
        dn, de = to.north_m - a.north_m, to.east_m - a.east_m
        h = math.hypot(dn, de)
        t_h = 0.0
        if h > STOP_RADIUS_M:
            bearing = math.atan2(de, dn)
            if h > radius:
                turn = abs(wrap_pi(bearing - v.heading_rad)) / TURN_RATE_RAD_S
                speed = max(_held(SURGE_HELD_M_S, speeds["speed"]), 1e-3)
                slow = min(h, SLOW_RADIUS_M)
                path = max(h - SLOW_RADIUS_M, 0.0) + SLOW_RADIUS_M * math.log(slow / radius)
                t_h = turn + max(path / speed + SWIM_END_S, 0.0)
            v.heading_rad = bearing
        dz = to.up_m - a.up_m  # + rising
        t_v = 0.0
        if dz < -tol:  # diving
            rate = max(min(speeds["down"], self.aqua.dive_max_m_s), 1e-3)
            t_v = -dz / rate + DIVE_LAG_S
        elif dz > 0.0:
            rate = max(_held(RISE_HELD_M_S, speeds["up"]), 1e-3)
            if to.up_m >= 0.0:  # surfacing: arrived within AQUA_DEPTH_TOL of the float depth
                t_v = max(-a.up_m - (SURFACE_HOLD_DEPTH_M + tol), 0.0) / rate + SURFACE_LAG_S
            elif dz > tol:
                t_v = dz / rate
        return max(t_h, t_v)

    def _aqua_current(self, seg: Segment) -> float:
        """Mean NiMH current (A) over an aquatic segment: at depth the heave thruster holds
        the net buoyancy in the plan's fluid (plus the heave drag of a dive, less that of a
        rise), afloat it is off (unless the vehicle sinks here); the rear thrusters share the
        surge drag at the segment's mean speed."""
        a, b, t = seg.start, seg.end, seg.duration_s
        if t <= 0.0:
            return 0.0
        m = self.aqua
        surface = a.up_m >= 0.0 and b.up_m >= 0.0
        h = math.hypot(b.north_m - a.north_m, b.east_m - a.east_m)
        surge = m.surge_drag_n(h / t, surface=surface)
        if surface:
            heave = 0.0 if m.floats else -m.net_buoyancy_n
        else:
            vz = (b.up_m - a.up_m) / t  # + rising
            drag = m.heave_drag_n(vz)
            heave = m.net_buoyancy_n + (drag if vz < 0 else -drag)
        return m.current_a(heave, surge, surface=surface)

    def _rtl_point(self, v: _Vehicle) -> tuple[float, float]:
        """Where RTL goes, as the firmware picks it: the nearest of home and the plan's rally
        points (RALLY_INCL_HOME 1)."""
        here = (v.pos.north_m, v.pos.east_m)
        points = [(0.0, 0.0), *(resolve(self.plan.home, r.position) for r in self.plan.rally)]
        return min(points, key=lambda p: math.hypot(p[0] - here[0], p[1] - here[1]))

    def _xy(self, position: Position | None, v: _Vehicle) -> tuple[float, float]:
        if position is None:
            return v.pos.north_m, v.pos.east_m
        return resolve(self.plan.home, position)

    def item(self, pi: int, ij: int, medium: Domain, item: Item, v: _Vehicle,
             speeds: dict[str, float]) -> Leg:
        before, start, t0 = v.state, v.pos, v.time_s
        segs: list[Segment] = []
        aerial = medium is Domain.AERIAL
        accel = AERIAL_ACCEL_M_S2

        def move(to: Point, airborne: bool) -> None:
            a = v.pos
            h = math.hypot(to.north_m - a.north_m, to.east_m - a.east_m)
            dz = to.up_m - a.up_m
            if aerial:
                vz = speeds["up"] if dz > 0 else speeds["down"]
                t = max(_trap(h, speeds["speed"], accel), _trap(abs(dz), vz, accel))
            else:  # under water "up" is rising and "down" diving: the same speed names
                t = self._aqua_time(a, to, speeds, v)
            segs.append(Segment(a, to, t, airborne))
            v.pos = to

        def hold(seconds: float, airborne: bool) -> None:
            if seconds > 0:
                segs.append(Segment(v.pos, v.pos, seconds, airborne))

        match item:
            case ChangeSpeed():
                lim = limits_for(medium)
                for key, (lo, hi) in (("speed", lim.speed_range), ("up", lim.up_range),
                                      ("down", lim.down_range)):
                    value = getattr(item, f"{key}_m_s")
                    # as the firmware takes it: capped at the top, refused below the bottom
                    if value is not None and math.isfinite(value) and value >= lo:
                        speeds[key] = min(value, hi)
            case Delay():
                hold(item.time_s, v.state is State.AIR)
            case Takeoff() if aerial:
                if v.state is not State.AIR:
                    v.state = State.AIR
                    target = Point(v.pos.north_m, v.pos.east_m, max(item.alt_m, v.pos.up_m))
                    move(target, True)
            case Waypoint() | Loiter() if aerial:
                v.state = State.AIR
                n, e = self._xy(item.position, v)
                z = item.alt_m if item.alt_m is not None else v.pos.up_m
                move(Point(n, e, z), True)
                hold(item.hold_s if isinstance(item, Waypoint) else item.time_s, True)
            case Land() if aerial:
                n, e = self._xy(item.position, v)
                if v.state is State.AIR:
                    move(Point(n, e, v.pos.up_m), True)
                    self._descend(v, segs, speeds)
                v.state = State.FLOATING if self.view.over_water(n, e) else State.GROUND
            case ReturnToLaunch() if aerial:
                n, e = self._rtl_point(v)
                if v.state is State.AIR:
                    if v.pos.up_m < RTL_ALT_M:
                        move(Point(v.pos.north_m, v.pos.east_m, RTL_ALT_M), True)
                    move(Point(n, e, v.pos.up_m), True)
                    self._descend(v, segs, speeds)
                v.state = State.FLOATING if self.view.over_water(n, e) else State.GROUND
            case Waypoint() | Loiter() | Dive() | Surface() if not aerial:
                n, e = self._xy(item.position, v)
                if isinstance(item, Surface):
                    z = 0.0
                elif item.depth_m is not None:
                    z = 0.0 - item.depth_m  # not -depth: 0 m deep is +0.0, never -0.0
                else:
                    z = v.pos.up_m
                move(Point(n, e, z), False)
                if isinstance(item, Waypoint | Loiter):
                    hold(item.hold_s if isinstance(item, Waypoint) else item.time_s, False)
                v.state = State.SUBMERGED if v.pos.up_m < 0 else State.FLOATING
            case _:
                pass  # an item of the other medium: check reports it; it takes no time
        duration = sum(s.duration_s for s in segs)
        air = sum(s.duration_s for s in segs if s.airborne)
        aqua = duration if not aerial else 0.0
        aqua_mah = 0.0 if aerial else sum(self._aqua_current(s) * s.duration_s / 3.6
                                          for s in segs)
        v.time_s += duration
        v.air_s += air
        v.aqua_s += aqua
        v.aqua_mah += aqua_mah
        m = self.model
        return Leg(
            phase=pi, item=ij, kind=_kind(item),
            vehicle=v.spec.name, start_time_s=t0, duration_s=duration, segments=tuple(segs),
            aerial_mah=air * m.aerial_current_a / 3.6,
            aquatic_mah=aqua_mah,
            before=before, after=v.state, start=start, end=v.pos,
        )

    @staticmethod
    def _descend(v: _Vehicle, segs: list[Segment], speeds: dict[str, float]) -> None:
        """Land from here: the descent speed to LAND_ALT_LOW, then LAND_SPEED to the surface."""
        a = v.pos
        high = max(0.0, a.up_m - LAND_ALT_LOW_M)
        low = min(a.up_m, LAND_ALT_LOW_M)
        if high > 0:
            mid = Point(a.north_m, a.east_m, LAND_ALT_LOW_M)
            segs.append(Segment(a, mid, _trap(high, speeds["down"], AERIAL_ACCEL_M_S2), True))
            a = mid
        if low > 0:
            ground = Point(a.north_m, a.east_m, 0.0)
            segs.append(Segment(a, ground, low / LAND_SPEED_M_S, True))
            a = ground
        v.pos = Point(a.north_m, a.east_m, 0.0)


def _kind(item: Item) -> str:
    if isinstance(item, Command):
        from missions.commands import command_text

        return str(command_text(item.command))
    return item_type_name(item)


def _joined(leg: Leg, more: list[Leg]) -> Leg:
    """``leg`` with other runs' segments, time and charge added (a jump's repeats)."""
    if not more:
        return leg
    return replace(leg, duration_s=leg.duration_s + sum(m.duration_s for m in more),
                   segments=(*leg.segments, *(s for m in more for s in m.segments)),
                   aerial_mah=leg.aerial_mah + sum(m.aerial_mah for m in more),
                   aquatic_mah=leg.aquatic_mah + sum(m.aquatic_mah for m in more),
                   after=more[-1].after, end=more[-1].end)


#: How many items a phase's jumps may have the estimate walk (a 700-item phase repeated
#: 28 times): beyond it the estimate stops, and check says the jumps repeat too much.
MAX_STEPS = 20_000


def estimate(plan: Plan, view: WorldView | None = None) -> PlanEstimate:
    """Time, path and battery use of every phase (see the module docstring for the model).
    Phases naming a vehicle the plan lacks are left out."""
    walker = _Walker(plan, view or WorldView(build_world(plan)))
    phases = [walker.phase(i, p) for i, p in enumerate(plan.phases)]
    return PlanEstimate(tuple(p for p in phases if p is not None), frozenset(walker.overflow))
