"""The rules a plan must keep, checked all at once: ``check(plan) -> Report``.

``check`` never raises: it returns every problem it finds, each located by its path in the
plan (``phases[1].items[2]``) and the key concerned, with a message that says what is wrong
and why. The loaders add file and line. The rules, in the order they are checked:

1. Names: vehicles, antennas and phases are unique; each phase's vehicle exists (and with
   several vehicles each phase names one).
2. Items against their phase's medium: an aquatic item (dive, surface, a depth) in an aerial
   phase, or an aerial one (takeoff, land, RTL, an altitude) in an aquatic phase.
3. Values: positions within 10 km of home; altitudes above the surface and under the
   ceiling (``max_alt_m``); depths within the vehicle's limit and the phase's or plan's
   ``max_depth_m``; speeds within what the firmware accepts in that medium.
4. The medium sequence, per vehicle: an aquatic phase must find the vehicle afloat (after a
   landing on water), an aerial phase must not find it submerged, and a waypoint needs the
   vehicle in the air (a takeoff first).
5. The world: aquatic items over water and their legs not crossing land, and no deeper than
   the bed allows; no path through the bridge; the start (ground or floating) matches the
   world there.
6. Batteries: by the end of each phase, each pack's estimated use within its usable charge
   less the reserve, with the estimate in the message.
7. Warnings: aerial legs beyond the 2.4 GHz range (80 m) from every ground antenna of that
   band; a plan ending in the air or submerged; a liquid the vehicle cannot float in.
8. The fence and rally points (checked with rules 3 and 5): the fence's own values (a
   FENCE_ACTION number, polygons of 3 to 255 points without crossing edges, positive radii,
   an inclusion circle wider than the margin); home, the start and the rally points inside
   it; every item's position at least ``margin_m`` inside it, aerial altitudes under its
   ``max_alt_m`` and depths above its ``max_depth_m``; and no leg between items crossing
   its edge.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from missions import performance
from missions.errors import Issue, PathKey, Severity
from missions.estimate import (
    MAX_STEPS,
    Leg,
    PackUse,
    PlanEstimate,
    Point,
    State,
    battery_model,
    estimate,
    limits_for,
)
from missions.fence import ACTION_NAMES, clearance_m, polygon_problem, zone_path, zone_words
from missions.geometry import WorldView, build_world, sample_segment
from missions.limits import MISSION_MAX_ITEMS, brief
from missions.model import (
    AERIAL_ITEMS,
    AQUATIC_ITEMS,
    DEFAULT_AERIAL_MAH,
    DEFAULT_AQUATIC_MAH,
    MAX_OFFSET_M,
    ChangeSpeed,
    Command,
    Dive,
    Domain,
    Fence,
    Item,
    Jump,
    Land,
    LatLon,
    Loiter,
    Phase,
    Plan,
    Position,
    ReturnToLaunch,
    StartMedium,
    Surface,
    Takeoff,
    Waypoint,
    item_type_name,
    resolve,
)

__all__ = ["LINK_RANGE_2G4_M", "MAX_OFFSET_M", "Report", "check"]

#: The aerial link's range in air (the paper, section 5).
LINK_RANGE_2G4_M = 80.0
#: Sampling steps along paths: fine enough for a 0.6 m pier and a 3 m bank.
_BRIDGE_STEP_M = 0.1
_WATER_STEP_M = 0.25
_LINK_STEP_M = 1.0


@dataclass(frozen=True)
class Report:
    """What ``check`` found: ``issues`` (errors and warnings, each located) and the
    ``estimate`` the battery and range rules used (None if the plan's names or positions
    were too broken to estimate; there are errors then)."""

    plan: Plan
    issues: tuple[Issue, ...]
    estimate: PlanEstimate | None  # None when names or positions made it meaningless

    @property
    def errors(self) -> tuple[Issue, ...]:
        return tuple(i for i in self.issues if i.is_error)

    @property
    def warnings(self) -> tuple[Issue, ...]:
        return tuple(i for i in self.issues if not i.is_error)

    @property
    def ok(self) -> bool:
        return not self.errors


class _Issues:
    def __init__(self) -> None:
        self.items: list[Issue] = []
        self.broken = False  # names or positions too broken to follow the vehicle

    def error(self, path: PathKey, key: str | None, message: str) -> None:
        self.items.append(Issue(message, path, key))

    def warn(self, path: PathKey, key: str | None, message: str) -> None:
        self.items.append(Issue(message, path, key, severity=Severity.WARNING))


def _ip(i: int, j: int) -> PathKey:
    return ("phases", i, "items", j)


def _where(n: float, e: float) -> str:
    return f"({n:.1f} m N, {e:.1f} m E of home)"


def _g(x: float) -> str:
    return f"{x:g}"


def check(plan: Plan) -> Report:
    """Every problem with ``plan`` (see the module docstring for the rules).

    Rules 4-7 follow the vehicle along the plan, so they run only when rules 1-3 found no
    broken names or unusable positions: a phase flown by an unknown vehicle, or a NaN
    position, would only make them report knock-on nonsense.
    """
    out = _Issues()
    if not _sizes(plan, out):  # nothing else is worth walking a list the vehicle cannot hold
        return Report(plan, tuple(out.items), None)
    given = plan
    # the rules read what each kept MAVLink command does (missions.commands.planning_item)
    plan = planning_plan(given)
    view = WorldView(build_world(plan))
    _names(plan, out)
    start_ok = _start(plan, view, out)
    raw = _command_rules(given, plan, out)
    for i, phase in enumerate(plan.phases):
        _phase_values(plan, i, phase, out, raw)
    _fence_rules(plan, out)
    if out.broken:
        _buoyancy(plan, view, out)
        return Report(given, tuple(out.items), None)
    est = estimate(plan, view)
    for i in sorted(est.overflow):
        out.error(("phases", i), None,
                  f"the phase's jumps repeat more than {MAX_STEPS} items: the estimate stops "
                  "there, and a mission that long cannot be flown on the vehicle's packs")
    bad_starts = _sequence(plan, est, out)
    if not start_ok:
        bad_starts |= {min(i for i, p in enumerate(est.phases) if p.vehicle == v)
                       for v in {p.vehicle for p in est.phases}}
    _world_rules(plan, est, view, out, skip=bad_starts)
    if not any(i.path[:1] in (("fence",), ("rally",)) and i.is_error for i in out.items):
        _fence_legs(plan, est, out)
    _batteries(plan, est, out)
    _link(plan, est, out)
    _endings(plan, est, out)
    _buoyancy(plan, view, out)
    return Report(given, tuple(out.items), est)


# -- 0. sizes ---------------------------------------------------------------------------------


def mission_length(phase: Phase) -> int:
    """How many MAVLink items ``phase`` uploads as (translate.to_missions): home, one speed
    item per speed the phase sets, one per plan item."""
    speeds = sum(v is not None for v in (phase.speeds.speed_m_s, phase.speeds.up_m_s,
                                         phase.speeds.down_m_s))
    return 1 + speeds + len(phase.items)


def _sizes(plan: Plan, out: _Issues) -> bool:
    """Every list fits the vehicle's storage (MISSION_MAX_ITEMS); False if one does not."""
    ok = True
    for i, phase in enumerate(plan.phases):
        n = mission_length(phase)
        if n > MISSION_MAX_ITEMS:
            ok = False
            out.error(("phases", i), "items",
                      f"the phase is {n} MAVLink items (home, its speeds, one per item): the "
                      f"vehicle stores at most {MISSION_MAX_ITEMS}, so it could not be "
                      "uploaded; split it into phases")
    fence = plan.fence
    zones = 0 if fence is None else sum(len(p.points) for p in fence.polygons) + len(
        fence.circles)
    for what, path, n in (("fence", ("fence",), zones), ("rally", ("rally",), len(plan.rally))):
        if n > MISSION_MAX_ITEMS:
            ok = False
            out.error(path, None, f"the {what} list is {n} items: the vehicle stores at most "
                                  f"{MISSION_MAX_ITEMS}")
    return ok


# -- 1. names ---------------------------------------------------------------------------------


def _names(plan: Plan, out: _Issues) -> None:
    seen: dict[tuple[str, object], int] = {}
    for k, v in enumerate(plan.vehicles):
        for key, value in (("name", v.name), ("sysid", v.sysid)):
            first = seen.setdefault((key, value), k)
            if first != k:
                out.broken = out.broken or key == "name"
                out.error(("vehicles", k), key,
                          f"{key} {brief(value)} is also vehicles[{first}]'s: each vehicle needs "
                          "its own (phases and the ground station tell vehicles apart by it)")
        if not 1 <= v.sysid <= 255:
            out.error(("vehicles", k), "sysid", f"sysid {v.sysid} is not a MAVLink system id "
                                                "(1..255)")
        for key in ("max_depth_m", "aerial_battery_mah", "aquatic_battery_mah"):
            value = getattr(v, key)
            if not (math.isfinite(value) and value > 0):
                out.error(("vehicles", k), key, f"{key} = {value} must be a positive number")
    antennas: dict[str, int] = {}
    for k, a in enumerate(plan.antennas):
        first = antennas.setdefault(a.name, k)
        if first != k:
            out.error(("antennas", k), "name", f"antenna name {brief(a.name)} is also "
                                               f"antennas[{first}]'s")
        if a.position is not None:
            _position(plan, ("antennas", k), a.position, out)
    phases: dict[str, int] = {}
    names = [v.name for v in plan.vehicles]
    shown = ", ".join(n if n.isprintable() and len(n) <= 40 else brief(n) for n in names)
    for i, p in enumerate(plan.phases):
        first = phases.setdefault(p.name, i)
        if first != i:
            out.error(("phases", i), "name",
                      f"phase name {brief(p.name)} is also phases[{first}]'s: phases are flown and "
                      "reported by name, so each needs its own")
        if p.vehicle is None and len(plan.vehicles) > 1:
            out.broken = True
            out.error(("phases", i), None,
                      f"the plan has {len(plan.vehicles)} vehicles ({shown}): say "
                      "which flies this phase (vehicle = \"...\")")
        elif p.vehicle is not None and p.vehicle not in names:
            out.broken = True
            out.error(("phases", i), "vehicle",
                      f"vehicle {brief(p.vehicle)} is not one of the plan's vehicles "
                      f"({shown or 'none'})")
        if not p.items:
            out.error(("phases", i), "items", "a phase needs at least one item")
    if not plan.phases:
        out.broken = True
        out.error(("phases",), None, "a plan needs at least one phase")
    if not plan.vehicles:
        out.broken = True
        out.error(("vehicles",), None, "a plan needs a vehicle")


def _start(plan: Plan, view: WorldView, out: _Issues) -> bool:
    """Check the start; False if it is wrong (then the first phase's water rules would only
    repeat it)."""
    n, e = 0.0, 0.0
    where = "home"
    if plan.start_position is not None:
        if not _position(plan, ("start",), plan.start_position, out):
            return False
        n, e = resolve(plan.home, plan.start_position)
        where = f"the start {_where(n, e)}"
    wet = view.over_water(n, e)
    if plan.start is StartMedium.FLOATING and not wet:
        out.error(("start",), "medium",
                  f"start.medium = 'floating' but {where} is on land in this world: the "
                  "vehicle cannot start afloat there (start on the 'ground', or give a start "
                  "position over water)")
        return False
    elif plan.start is StartMedium.GROUND and wet:
        out.error(("start",), "medium",
                  f"{where} is over water in this world, so the vehicle starts afloat: say "
                  "start.medium = 'floating' (the medium sequence is checked from there)")
        return False
    return True


def _position(plan: Plan, path: PathKey, position: Position, out: _Issues,
              key: str | None = None) -> bool:
    """Range-check one position; False if unusable."""
    values = ((position.lat_deg, position.lon_deg) if isinstance(position, LatLon)
              else (position.north_m, position.east_m))
    if not all(math.isfinite(v) for v in values):
        out.broken = True
        out.error(path, key or _pos_key(position),
                  f"position {values} is not finite: a NaN or infinite coordinate has no place")
        return False
    if isinstance(position, LatLon) and not (
            -90.0 <= position.lat_deg <= 90.0 and -180.0 <= position.lon_deg <= 180.0):
        out.broken = True
        out.error(path, key or "lat_deg",
                  f"latitude {position.lat_deg:g}, longitude {position.lon_deg:g} is out of "
                  "range (-90..90, -180..180 degrees)")
        return False
    n, e = resolve(plan.home, position)
    distance = math.hypot(n, e)
    if distance > MAX_OFFSET_M:
        out.broken = True
        hint = (" (a latitude and longitude swapped?)" if isinstance(position, LatLon)
                else "")
        out.error(path, key or _pos_key(position),
                  f"this position is {distance / 1000:.1f} km from home, beyond the "
                  f"{MAX_OFFSET_M / 1000:g} km the plan's local frame covers{hint}")
        return False
    return True


def _pos_key(position: Position) -> str:
    return "lat_deg" if isinstance(position, LatLon) else "north_m"


# -- 2, 3. items and values -------------------------------------------------------------------


def _phase_values(plan: Plan, i: int, phase: Phase, out: _Issues,
                  raw: frozenset[tuple[int, int]] = frozenset()) -> None:
    constraints = phase.constraints.over(plan.constraints)
    vehicle = plan.vehicle_for(phase)
    lim = limits_for(phase.medium)
    aerial = phase.medium is Domain.AERIAL
    medium_word = "aerial" if aerial else "aquatic"
    for key, rng, param in (("speed_m_s", lim.speed_range, lim.params[0]),
                            ("up_m_s", lim.up_range, lim.params[1]),
                            ("down_m_s", lim.down_range, lim.params[2])):
        value = getattr(phase.speeds, key)
        if value is not None:
            _speed(("phases", i), key, value, rng, param, medium_word, out)
    for j, item in enumerate(phase.items):
        path = _ip(i, j)
        kind = item_type_name(item)
        if aerial and type(item) in AQUATIC_ITEMS:
            out.error(path, "type", f"an aquatic item ({kind}) in an aerial phase: {kind} "
                                    "belongs in an aquatic phase, after a landing on water")
            continue
        if not aerial and type(item) in AERIAL_ITEMS:
            out.error(path, "type", f"an aerial item ({kind}) in an aquatic phase: the "
                                    f"aquatic system cannot {_verb(kind)}; end the aquatic "
                                    "phase at the surface and do it in an aerial phase")
            continue
        depth = getattr(item, "depth_m", None)
        alt = getattr(item, "alt_m", None)
        if aerial and depth is not None:
            out.error(path, "depth_m", f"a depth in an aerial phase ({kind} with depth_m = "
                                       f"{_g(depth)} m) is an aquatic item: aerial items "
                                       "give alt_m")
        if not aerial and alt is not None:
            out.error(path, "alt_m", f"an altitude in an aquatic phase ({kind} with alt_m = "
                                     f"{_g(alt)} m): aquatic items give depth_m (0 at the "
                                     "surface)")
        position = getattr(item, "position", None)
        if position is not None:
            _position(plan, path, position, out)
        if alt is not None and aerial:
            _altitude(path, kind, alt, constraints.max_alt_m, out)
        if depth is not None and not aerial:
            _depth(path, depth, vehicle.max_depth_m if vehicle else None,
                   constraints.max_depth_m, out)
        if isinstance(item, ReturnToLaunch) and constraints.max_alt_m is not None \
                and constraints.max_alt_m < 7.0:
            out.error(path, "type", f"rtl climbs to RTL_ALT (7 m) before returning, above "
                                    f"the {_g(constraints.max_alt_m)} m max_alt_m here: "
                                    "fly back with waypoints and land instead")
        for key in ("time_s", "hold_s"):
            value = getattr(item, key, None)
            if value is not None and not (math.isfinite(value) and value >= 0):
                out.error(path, key, f"{key} = {value:g} must be a time of 0 s or more")
        if isinstance(item, ChangeSpeed) and (i, j) not in raw:
            given = [k for k in ("speed_m_s", "up_m_s", "down_m_s")
                     if getattr(item, k) is not None]
            if len(given) != 1:
                out.error(path, None, "a speed item changes exactly one speed (speed_m_s, "
                                      "up_m_s or down_m_s)")
            for key, rng, param in (("speed_m_s", lim.speed_range, lim.params[0]),
                                    ("up_m_s", lim.up_range, lim.params[1]),
                                    ("down_m_s", lim.down_range, lim.params[2])):
                value = getattr(item, key)
                if value is not None:
                    _speed(path, key, value, rng, param, medium_word, out)


def _verb(kind: str) -> str:
    return {"takeoff": "take off", "land": "land", "rtl": "return to launch"}.get(kind, kind)


def _speed(path: PathKey, key: str, value: float, rng: tuple[float, float], param: str,
           medium: str, out: _Issues) -> None:
    lo, hi = rng
    if not (math.isfinite(value) and lo <= value <= hi):
        out.error(path, key, f"{key} = {_g(value)} m/s is outside the vehicle's {medium} range "
                             f"{_g(lo)}..{_g(hi)} m/s (what the firmware's {param} accepts)")


def _altitude(path: PathKey, kind: str, alt: float, ceiling: float | None,
              out: _Issues) -> None:
    if not math.isfinite(alt):
        out.error(path, "alt_m", f"alt_m = {alt} is not a finite number")
    elif alt <= 0.0:
        what = ("a takeoff must climb" if kind == "takeoff"
                else "0 m is the water surface and below it is water")
        out.error(path, "alt_m", f"alt_m = {_g(alt)} m in an aerial phase: {what}; "
                                 "to come down use a land item")
    elif ceiling is not None and alt > ceiling:
        out.error(path, "alt_m", f"altitude {_g(alt)} m is above the {_g(ceiling)} m "
                                 "max_alt_m constraint")


def _depth(path: PathKey, depth: float, vehicle_max: float | None,
           constraint: float | None, out: _Issues) -> None:
    if not math.isfinite(depth) or depth < 0:
        out.error(path, "depth_m", f"depth_m = {depth} must be 0 m (the surface) or deeper")
    elif vehicle_max is not None and depth > vehicle_max:
        out.error(path, "depth_m", f"depth {_g(depth)} m is beyond the vehicle's "
                                   f"{_g(vehicle_max)} m limit (its max_depth_m: deeper, the "
                                   "firmware's AQUA_DEPTH_MAX failsafe surfaces it)")
    elif constraint is not None and depth > constraint:
        out.error(path, "depth_m", f"depth {_g(depth)} m is beyond the {_g(constraint)} m "
                                   "max_depth_m constraint")


# -- 3b. kept MAVLink commands and jumps ------------------------------------------------------


def planning_plan(plan: Plan) -> Plan:
    """``plan`` with each kept Command (and DO_JUMP by seq) as the item it acts as."""
    from dataclasses import replace

    from missions.commands import planning_item

    if not any(isinstance(it, Command) for p in plan.phases for it in p.items):
        return plan
    phases = []
    for phase in plan.phases:
        offset = mission_length(phase) - len(phase.items)
        items = tuple(planning_item(it, phase.medium, plan.home, offset, len(phase.items))
                      for it in phase.items)
        phases.append(replace(phase, items=items))
    return replace(plan, phases=tuple(phases))


def _command_rules(given: Plan, plan: Plan, out: _Issues) -> frozenset[tuple[int, int]]:
    """What the vehicle does with each kept Command and each jump: refused at upload (the
    vehicle's own ``item_problem``), skipped in flight, a jump to no item or forever. Returns
    the (phase, item) of the speed changes that came from Commands (their ranges are
    checked here, with what the firmware does with them)."""
    from missions.commands import command_item, describe
    from protocols.base import mavlink as mav
    from protocols.mission import DEFAULT_FRAMES, item_problem
    from protocols.vocabulary import is_nav

    vehicle = performance.current()
    NAV_COMMANDS, SUPPORTED_COMMANDS = vehicle.nav_commands, vehicle.supported_commands
    UPLOAD_COMMANDS = vehicle.upload_commands

    raw: set[tuple[int, int]] = set()
    for i, (phase, seen) in enumerate(zip(given.phases, plan.phases, strict=True)):
        count = mission_length(phase)
        offset = count - len(phase.items)
        n = len(phase.items)
        lim = limits_for(phase.medium)
        for j, (item, acts) in enumerate(zip(phase.items, seen.items, strict=True)):
            path = _ip(i, j)
            if isinstance(acts, Jump):
                if not 0 <= acts.to_item < n or acts.to_item == j:
                    out.error(path, "to_item", f"a jump to items[{acts.to_item}]: the phase's "
                                               f"items are 0..{n - 1}, and a jump cannot go to "
                                               "itself; the vehicle stops the mission here")
                elif acts.repeat < -1:
                    out.error(path, "repeat", f"repeat = {acts.repeat}: a jump repeats 0 or more "
                                              "times, or -1 for ever")
                elif acts.repeat == -1:
                    out.error(path, "repeat",
                              "this jump repeats forever: the mission never ends, so the vehicle "
                              "flies until a battery failsafe, and no budget can be checked; "
                              "give a number of repeats")
                if not isinstance(item, Command):
                    continue
            if not isinstance(item, Command):
                continue
            name = describe(item.command)
            problem = item_problem(command_item(item, offset + j), UPLOAD_COMMANDS,
                                   DEFAULT_FRAMES, count)
            if problem is not None:
                out.error(path, None, f"{name}: {problem.reason}: the vehicle refuses this item "
                                      "at upload")
                continue
            c, p1 = item.command, item.params[0]
            if is_nav(c) and c not in NAV_COMMANDS:
                out.error(path, None, f"{name}: the vehicle does not fly this navigation "
                                      "command (it skips it in flight), so the mission would "
                                      "not go as written")
            elif not is_nav(c) and c not in SUPPORTED_COMMANDS:
                out.warn(path, None, f"{name}: the vehicle does not run this command: it skips "
                                     "it in flight, with a message")
            elif c == mav.MAV_CMD_NAV_LOITER_UNLIM:
                out.warn(path, None, f"{name} holds there until the ground station moves the "
                                     "mission on: the estimate counts no time for it")
            elif c == mav.MAV_CMD_NAV_DELAY and p1 < 0:
                out.error(path, None, f"{name} until a time of day: the vehicle cannot wait for "
                                      "one, so it stops the mission here (give param1, a delay "
                                      "in seconds)")
            elif c == mav.MAV_CMD_DO_JUMP and not isinstance(acts, Jump):
                out.error(path, None, f"{name} to seq {p1:g}: no item of this phase (its items "
                                      f"are seq {offset}..{offset + n - 1}): the vehicle stops "
                                      "the mission here")
            elif isinstance(acts, ChangeSpeed):
                raw.add((i, j))
                for key, (lo, hi), param in (("speed_m_s", lim.speed_range, lim.params[0]),
                                             ("up_m_s", lim.up_range, lim.params[1]),
                                             ("down_m_s", lim.down_range, lim.params[2])):
                    value = getattr(acts, key)
                    if value is None or lo <= value <= hi:
                        continue
                    what = (f"the firmware caps it to {_g(hi)} m/s" if value > hi else
                            "the firmware refuses it and keeps the speed it had")
                    # a warning: the vehicle flies the mission all the same (as ArduPilot caps
                    # a DO_CHANGE_SPEED to what the frame can do), only not as timed
                    out.warn(path, None, f"{name}: {_g(value)} m/s is outside the vehicle's "
                                          f"{phase.medium.value} range {_g(lo)}..{_g(hi)} m/s "
                                          f"({param}): {what}, so the mission would not be "
                                          "flown as timed")
    return frozenset(raw)


# -- 4. medium sequence -----------------------------------------------------------------------


def _state_words(state: State, at: Point) -> str:
    where = _where(at.north_m, at.east_m)
    return {
        State.GROUND: f"on the ground {where}",
        State.FLOATING: f"afloat {where}",
        State.SUBMERGED: f"{-at.up_m:g} m under water {where}",
        State.AIR: f"in the air at {at.up_m:g} m {where}",
    }[state]


def _sequence(plan: Plan, est: PlanEstimate, out: _Issues) -> set[int]:
    """The medium rules; returns the phases that start in the wrong medium."""
    previous: dict[str, int] = {}
    bad: set[int] = set()
    for p in est.phases:
        phase = plan.phases[p.index]
        before = p.before
        after_what = (f"at the end of phases[{previous[p.vehicle]}] "
                      f"({brief(plan.phases[previous[p.vehicle]].name)})"
                      if p.vehicle in previous else "at the start of the plan")
        if phase.medium is Domain.AQUATIC and before in (State.AIR, State.GROUND):
            if before is State.AIR:
                fix = "end it with a land item at a point over water"
            elif p.vehicle not in previous:
                fix = ("fly there and land on water first, or start afloat "
                       "([start] medium = 'floating')")
            else:
                fix = "land on water (a land item at a point over water) before this phase"
            bad.add(p.index)
            out.error(("phases", p.index), "medium",
                      f"an aquatic phase must follow a landing on water, but the vehicle is "
                      f"{_state_words(before, p.start)} {after_what}: {fix}")
        if phase.medium is Domain.AERIAL and before is State.SUBMERGED:
            out.error(("phases", p.index), "medium",
                      f"an aerial phase cannot start submerged: the vehicle is "
                      f"{_state_words(before, p.start)} {after_what}; the aerial system can "
                      "only take off from the surface, so end that phase with a surface item")
        if phase.medium is Domain.AERIAL:
            for leg in p.legs:
                item = phase.items[leg.item]
                if isinstance(item, Waypoint | Loiter) and leg.before is not State.AIR:
                    out.error(_ip(p.index, leg.item), "type",
                              f"{leg.kind} before a takeoff: the vehicle is "
                              f"{_state_words(leg.before, leg.start)}, and AUTO only leaves "
                              "the ground or the water with a takeoff item first")
                    break
                if isinstance(item, Takeoff) and leg.before is State.AIR:
                    out.warn(_ip(p.index, leg.item), "type",
                             "takeoff while already in the air: ArduCopter skips it")
                if isinstance(item, ReturnToLaunch | Land) and leg.before is not State.AIR:
                    out.error(_ip(p.index, leg.item), "type",
                              f"{leg.kind} while not flying: the vehicle is "
                              f"{_state_words(leg.before, leg.start)}")
        previous[p.vehicle] = p.index
    return bad


# -- 5. the world -----------------------------------------------------------------------------


def _world_rules(plan: Plan, est: PlanEstimate, view: WorldView, out: _Issues,
                 skip: set[int]) -> None:
    radius = _collision_radius_m()
    for p in est.phases:
        phase = plan.phases[p.index]
        aquatic = phase.medium is Domain.AQUATIC and p.index not in skip
        for leg in p.legs:
            item = phase.items[leg.item]
            path = _ip(p.index, leg.item)
            if aquatic and isinstance(item, Waypoint | Loiter | Dive | Surface) \
                    and _water_leg(path, item, leg, view, radius, out):
                continue
            if isinstance(item, Takeoff | Waypoint | Loiter | Dive | Surface | Land
                          | ReturnToLaunch):
                _bridge(path, leg, view, radius, out)


def _water_leg(path: PathKey, item: Item, leg: Leg, view: WorldView, radius: float,
               out: _Issues) -> bool:
    """Water rules for one aquatic leg; True if it reported a problem."""
    end = leg.end
    start = leg.start
    if start.up_m < 0 and -start.up_m + radius > view.bed_depth_m(start.north_m,
                                                                  start.east_m) + 1e-9:
        return True  # already in the bed: the item that went there was reported
    if not view.over_water(end.north_m, end.east_m):
        position = getattr(item, "position", None)
        out.error(path, _pos_key(position) if position is not None else None,
                  f"aquatic {leg.kind} over land at {_where(end.north_m, end.east_m)}: the "
                  "world's water region does not cover it, so the vehicle cannot swim there")
        return True
    for seg in leg.segments:
        pts = sample_segment(seg.start, seg.end, _WATER_STEP_M)
        for n, e, up in pts:
            if not view.over_water(n, e):
                out.error(path, None, f"the way to this {leg.kind} crosses land at "
                                      f"{_where(n, e)}: the vehicle swims straight between "
                                      "items; add a waypoint to go round")
                return True
            bed = view.bed_depth_m(n, e)
            if -up + radius > bed + 1e-9 and up < 0:
                out.error(path, "depth_m" if hasattr(item, "depth_m") else None,
                          f"on the way to {-end.up_m:g} m deep the vehicle (its radius "
                          f"{radius:g} m) would hit the bed at {_where(n, e)}, where the water "
                          f"is only {bed:.2f} m deep")
                return True
    return False


def _bridge(path: PathKey, leg: Leg, view: WorldView, radius: float, out: _Issues) -> None:
    start = np.array([leg.start])
    if view.bridge_hit(start, radius) is not None:
        return  # already inside: the item that went there was reported
    for seg in leg.segments:
        if not view.near_bridge(seg.start, seg.end, radius):
            continue
        hit = view.bridge_hit(sample_segment(seg.start, seg.end, _BRIDGE_STEP_M), radius)
        if hit is not None:
            height = (f"{hit.up_m:.1f} m up" if hit.up_m >= 0 else f"{-hit.up_m:.1f} m deep")
            out.error(path, None, f"the way to this {leg.kind} runs into the bridge's "
                                  f"{hit.part} at {_where(hit.north_m, hit.east_m)}, "
                                  f"{height}: the vehicle goes straight between items; add a "
                                  "waypoint to go round")
            return


def _collision_radius_m() -> float:
    return performance.current().collision_radius_m


# -- 6. batteries -----------------------------------------------------------------------------


def pack_summary(name: str, use: PackUse, reserve_pct: float) -> str:
    """One line on a pack's use: "aerial pack: 26.1 s, 345 mAh of 398 usable (400 mAh)"."""
    limit = (f"the low failsafe's {use.failsafe_mah:g} mAh" if use.failsafe_binds(reserve_pct)
             else f"a {reserve_pct:g} % reserve")
    return (f"{name} pack {use.capacity_mah:g} mAh: {_duration(use.time_s)} at "
            f"{use.current_a:.3g} A = {use.used_mah:.0f} mAh of {use.usable_mah:.0f} mAh "
            f"usable, budget {use.budget_mah(reserve_pct):.0f} mAh with {limit}")


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.1f} s"
    return f"{seconds / 60:.1f} min"


def _batteries(plan: Plan, est: PlanEstimate, out: _Issues) -> None:
    reported: set[tuple[str, str]] = set()
    for p in est.phases:
        phase = plan.phases[p.index]
        reserve = phase.constraints.over(plan.constraints).reserve_pct or 0.0
        for pack, use, what in (("aerial", p.aerial, "in the air"),
                                ("aquatic", p.aquatic, "in the water")):
            if (p.vehicle, pack) in reported:
                continue
            budget = use.budget_mah(reserve)
            if use.used_mah > budget + 1e-9:
                reported.add((p.vehicle, pack))
                out.error(("phases", p.index), None,
                          f"battery budget exceeded by the end of this phase: the {pack} pack "
                          f"({use.capacity_mah:g} mAh) would need to give {use.used_mah:.0f} mAh "
                          f"({_duration(use.time_s)} {what} at {use.current_a:.3g} A), more "
                          f"than its budget of {budget:.0f} mAh "
                          f"({_budget_words(pack, use, reserve)}); for a bigger pack give "
                          f"[vehicle] {pack}_battery_mah in a plan, or --{pack}-mah or "
                          "--vehicle FILE on the command line")


def _budget_words(pack: str, use: PackUse, reserve: float) -> str:
    """Where a budget comes from: the plan's reserve, or the firmware's low failsafe."""
    model = battery_model()
    aerial = pack == "aerial"
    if use.failsafe_binds(reserve):
        action = "land" if aerial else "surface"
        seconds = use.budget_mah(reserve) * 3.6 / use.current_a if use.current_a > 0 else 0.0
        return (f"its {use.capacity_mah:g} mAh less the {use.failsafe_mah:g} mAh the low "
                f"failsafe keeps to {action}, about {_duration(seconds)}")
    endurance = model.aerial_endurance_s if aerial else model.aquatic_endurance_s
    scale = use.capacity_mah / (DEFAULT_AERIAL_MAH if aerial else DEFAULT_AQUATIC_MAH)
    return (f"{use.usable_mah:.0f} mAh usable, about {_duration(endurance * scale)}, less a "
            f"{reserve:g} % reserve")


# -- 7. warnings ------------------------------------------------------------------------------


def _link(plan: Plan, est: PlanEstimate, out: _Issues) -> None:
    antennas = [a for a in plan.effective_antennas() if a.band.value == "2g4"]
    if not antennas:
        if any(p.medium is Domain.AERIAL for p in plan.phases):
            out.warn(("antennas",), None, "no 2.4 GHz ground antenna: the aerial link cannot "
                                          "reach the vehicle anywhere, and its range is not "
                                          "checked")
        return
    spots = np.array([(*(resolve(plan.home, a.position) if a.position else (0.0, 0.0)),
                       a.height_m) for a in antennas])
    for leg in est.legs:
        worst: tuple[float, Sequence[float]] | None = None
        out_s = 0.0
        for seg in leg.segments:
            if not seg.airborne:
                continue
            pts = sample_segment(seg.start, seg.end, _LINK_STEP_M)
            d = np.linalg.norm(pts[:, None, :] - spots[None, :, :], axis=2).min(axis=1)
            beyond = d > LINK_RANGE_2G4_M
            if beyond.any():
                out_s += seg.duration_s * float(beyond.mean())
                k = int(np.argmax(d))
                if worst is None or d[k] > worst[0]:
                    worst = (float(d[k]), pts[k])
        if worst is not None:
            n, e, up = worst[1]
            names = ", ".join(repr(a.name) for a in antennas)
            out.warn(_ip(leg.phase, leg.item), None,
                     f"this aerial leg goes {worst[0]:.0f} m from the nearest 2.4 GHz ground "
                     f"antenna ({names}), beyond its {LINK_RANGE_2G4_M:g} m range, at "
                     f"{_where(n, e)}, {up:.1f} m up, for about {out_s:.0f} s: the aerial "
                     "link will drop there")


def _endings(plan: Plan, est: PlanEstimate, out: _Issues) -> None:
    last: dict[str, int] = {}
    for k, p in enumerate(est.phases):
        last[p.vehicle] = k
    for k in last.values():
        p = est.phases[k]
        if p.after is State.AIR:
            out.warn(("phases", p.index), None,
                     "the plan ends with the vehicle in the air: it hovers until the aerial "
                     "battery runs down; end with land or rtl")
        elif p.after is State.SUBMERGED:
            out.warn(("phases", p.index), None,
                     f"the plan ends with the vehicle {-p.end.up_m:g} m under water, out of "
                     "radio reach: end with a surface item")


def _buoyancy(plan: Plan, view: WorldView, out: _Issues) -> None:
    p = performance.current()
    uses_water = any(ph.medium is Domain.AQUATIC for ph in plan.phases)
    fluid = view.world.fluid
    density = p.mass_kg / p.hull_volume_m3
    if uses_water and fluid.density_kg_m3 < density:
        out.warn(("world",), "fluid",
                 f"in {fluid.name} ({fluid.density_kg_m3:g} kg/m³) the vehicle "
                 f"({density:.0f} kg/m³ on average) is heavier than the liquid: it does not "
                 "float, so after landing on it the heave thruster must hold it up at once, "
                 "and it sinks if the aquatic system stops")


# -- 8. the fence and the rally points --------------------------------------------------------


def _finite_position(plan: Plan, path: PathKey, position: Position, out: _Issues,
                     key: str | None = None) -> bool:
    """``_position`` for the fence and rally points: a bad one is reported but only stops
    the fence rules, not the rules that follow the vehicle."""
    broken = out.broken
    ok = _position(plan, path, position, out, key)
    out.broken = broken
    return ok


def _fence_values(plan: Plan, out: _Issues) -> bool:
    """The fence's and rally points' own values; True if the fence's zones are usable (the
    containment rules need them)."""
    ok = True
    for k, point in enumerate(plan.rally):
        _finite_position(plan, ("rally", k), point.position, out)
        if not (math.isfinite(point.alt_m) and 0.0 <= point.alt_m <= 10_000.0):
            out.error(("rally", k), "alt_m", f"alt_m = {_g(point.alt_m)} must be 0 to 10000 m "
                                             "above the surface (RTL flies there)")
    fence = plan.fence
    if fence is None:
        return False
    where = ("fence",)
    if not (isinstance(fence.action, int) and fence.action in ACTION_NAMES):
        out.error(where, "action", f"action = {fence.action!r} is not a FENCE_ACTION: one of "
                                   "ArduPilot's 0..5 (0 report only, 1 RTL or LAND, 2 always "
                                   "LAND, 3 SmartRTL or RTL or LAND, 4 BRAKE or LAND, 5 "
                                   "SmartRTL or LAND)")
    if not (math.isfinite(fence.margin_m) and fence.margin_m >= 0.0):
        out.error(where, "margin_m", f"margin_m = {_g(fence.margin_m)} must be 0 m or more")
        ok = False
    for key in ("max_alt_m", "max_depth_m"):
        value = getattr(fence, key)
        if value is not None and not (math.isfinite(value) and value > 0.0):
            out.error(where, key, f"{key} = {_g(value)} must be a positive number of metres")
    if not fence.zones and fence.max_alt_m is None and fence.max_depth_m is None:
        out.error(where, None, "the fence has nothing to enforce: give max_alt_m, max_depth_m, "
                               "a polygon or a circle (or no [fence] at all)")
    for k, poly in enumerate(fence.polygons):
        path = ("fence", "polygon", k)
        points_ok = all([_finite_position(plan, (*path, "points", v), p, out)
                         for v, p in enumerate(poly.points)])  # report every bad point
        if not points_ok:
            ok = False
            continue
        problem = polygon_problem([resolve(plan.home, p) for p in poly.points])
        if problem is not None:
            vertex, why = problem
            out.error((*path, "points", vertex) if vertex is not None else path,
                      None if vertex is not None else "points", why)
            ok = False
    for k, circle in enumerate(fence.circles):
        path = ("fence", "circle", k)
        if not _finite_position(plan, path, circle.center, out, "center"):
            ok = False
        if not (math.isfinite(circle.radius_m) and circle.radius_m > 0.0):
            out.error(path, "radius_m", f"radius_m = {_g(circle.radius_m)} must be a positive "
                                        "number of metres")
            ok = False
        elif circle.inclusion and math.isfinite(fence.margin_m) \
                and circle.radius_m <= fence.margin_m:
            out.error(path, "radius_m", f"an inclusion circle of radius {_g(circle.radius_m)} m "
                                        f"within the fence's {_g(fence.margin_m)} m margin "
                                        "leaves no room inside (ArduPilot refuses to arm "
                                        "with it)")
            ok = False
    return ok


def _breach_words(plan: Plan, fence: Fence, n: float, e: float,
                  margin: float) -> tuple[str, bool, PathKey] | None:
    """Why (n, e) is not at least ``margin`` inside the fence, whether it is a breach (not
    only within the margin), and the zone concerned; None if it is well inside."""
    clear, which = clearance_m(fence, plan.home, [(n, e)])
    if clear[0] >= margin - 1e-9:
        return None
    zone = fence.zones[int(which[0])]
    if clear[0] < 0.0:
        side = "outside" if zone.inclusion else "inside"
        return f"is {side} {zone_words(fence, zone)}", True, zone_path(fence, zone)
    return (f"is only {clear[0]:.2f} m from the edge of {zone_words(fence, zone)}, within the "
            f"fence's {_g(margin)} m margin (margin_m)", False, zone_path(fence, zone))


def _action_words(fence: Fence, breach: bool = True) -> str:
    if not breach:
        return ("items keep that far inside so that a GPS error or an overshoot does not "
                "breach the fence")
    name = ACTION_NAMES.get(fence.action, "?")
    return (f"the vehicle would breach the fence there (action {fence.action}: {name} in the "
            "air, surface in the water)" if fence.action else
            "the vehicle would breach the fence there (action 0: report only)")


def _fence_rules(plan: Plan, out: _Issues) -> None:
    """Home, the start, every item's position and height, and the rally points against the
    fence (the legs between items are ``_fence_legs``')."""
    zones_ok = _fence_values(plan, out)
    fence = plan.fence
    if fence is None:
        return
    if zones_ok and fence.zones:
        where = [("home", (0.0, 0.0))]
        if plan.start_position is not None and _usable(plan.start_position):
            n, e = resolve(plan.home, plan.start_position)
            where.append((f"the start {_where(n, e)}", (n, e)))
        for what, (n, e) in where:
            found = _breach_words(plan, fence, n, e, 0.0)
            if found is not None:
                out.error(found[2], None, f"{what} {found[0]}: the vehicle starts there, and "
                                          "ArduCopter will not arm outside its fence")
        for k, point in enumerate(plan.rally):
            if not _usable(point.position):
                continue
            n, e = resolve(plan.home, point.position)
            found = _breach_words(plan, fence, n, e, 0.0)
            if found is not None:
                out.error(("rally", k), _pos_key(point.position),
                          f"this rally point {_where(n, e)} {found[0]}: RTL would fly into "
                          "a breach")
    if fence.max_alt_m is not None:
        for k, point in enumerate(plan.rally):
            if math.isfinite(point.alt_m) and point.alt_m > fence.max_alt_m:
                out.error(("rally", k), "alt_m",
                          f"rally altitude {_g(point.alt_m)} m is above the fence's "
                          f"{_g(fence.max_alt_m)} m ceiling (fence.max_alt_m)")
    for i, phase in enumerate(plan.phases):
        aerial = phase.medium is Domain.AERIAL
        for j, item in enumerate(phase.items):
            _fence_item(plan, fence, _ip(i, j), item, aerial, zones_ok, out)


def _usable(position: Position) -> bool:
    values = ((position.lat_deg, position.lon_deg) if isinstance(position, LatLon)
              else (position.north_m, position.east_m))
    return all(math.isfinite(v) for v in values)


def _fence_item(plan: Plan, fence: Fence, path: PathKey, item: Item, aerial: bool,
                zones_ok: bool, out: _Issues) -> None:
    """One item against the fence: its position (with the margin), its altitude or depth."""
    problems: list[tuple[str | None, str]] = []
    position = getattr(item, "position", None)
    kind = item_type_name(item)
    if zones_ok and fence.zones and position is not None and _usable(position):
        n, e = resolve(plan.home, position)
        found = _breach_words(plan, fence, n, e, fence.margin_m)
        if found is not None:
            problems.append((_pos_key(position), f"this {kind} {_where(n, e)} {found[0]}: "
                                                  + _action_words(fence, found[1])))
    alt = getattr(item, "alt_m", None)
    if aerial and fence.max_alt_m is not None and alt is not None and alt > fence.max_alt_m:
        problems.append(("alt_m", f"altitude {_g(alt)} m is above the fence's "
                                   f"{_g(fence.max_alt_m)} m ceiling (fence.max_alt_m): "
                                   + _action_words(fence)))
    depth = getattr(item, "depth_m", None)
    if not aerial and fence.max_depth_m is not None and depth is not None \
            and depth > fence.max_depth_m:
        problems.append(("depth_m", f"depth {_g(depth)} m is below the fence's "
                                     f"{_g(fence.max_depth_m)} m floor (fence.max_depth_m): "
                                     + _action_words(fence)))
    for key, message in problems:
        out.error(path, key, message)


def _fence_legs(plan: Plan, est: PlanEstimate, out: _Issues) -> None:
    """The way between items: a leg from inside the fence that leaves it on the way
    (through an exclusion zone, or out across a concave edge) is a breach too."""
    fence = plan.fence
    if fence is None or not fence.zones:
        return
    for leg in est.legs:
        for seg in leg.segments:
            pts = sample_segment(seg.start, seg.end, _WATER_STEP_M)[:, :2]
            clear, which = clearance_m(fence, plan.home, pts)
            if clear[0] < 0.0 or clear[-1] < 0.0 or clear.min() >= 0.0:
                continue  # the ends' own rules report a breach at either end
            k = int(np.argmax(clear < 0.0))
            zone = fence.zones[int(which[k])]
            out.error(_ip(leg.phase, leg.item), None,
                      f"the way to this {leg.kind} crosses the edge of "
                      f"{zone_words(fence, zone)} at {_where(pts[k, 0], pts[k, 1])}: the "
                      "vehicle goes straight between items, so it would breach the fence; add "
                      "a waypoint to go round")
            break
