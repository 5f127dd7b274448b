"""Phases to MAVLink mission items and back, under ArduPilot's conventions. No I/O.

Each phase becomes its own mission (``PhaseMission``), since the aerial phase runs in AUTO
and the aquatic one in AQUA_AUTO and each is uploaded on its own:

- item 0 is home (MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, altitude AMSL), as ArduPilot
  stores it;
- the phase's speeds come next, one MAV_CMD_DO_CHANGE_SPEED each (speed type 1 ground speed,
  2 climb, 3 descent; under water "climb" is rising and "descent" diving);
- then the items, in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: z is metres above the water surface,
  negative under water (docs/design.md).

| plan item | MAVLink item | params, z |
| --- | --- | --- |
| takeoff | NAV_TAKEOFF at the vehicle's position | z = alt_m |
| waypoint (aerial) | NAV_WAYPOINT | p1 = hold_s, z = alt_m |
| waypoint (aquatic) | NAV_WAYPOINT | p1 = hold_s, z = -depth_m |
| loiter, inspect | NAV_LOITER_TIME | p1 = time_s, z = alt_m or -depth_m |
| land (on water or ground) | NAV_LAND at the point | z = 0 |
| dive | NAV_WAYPOINT at the point (default: straight down) | z = -depth_m |
| surface | NAV_WAYPOINT at the point (default: straight up) | z = 0 |
| rtl | NAV_RETURN_TO_LAUNCH | all 0 |
| speed | DO_CHANGE_SPEED | p1 = type, p2 = m/s, p3 = -1 (throttle unchanged) |
| delay | NAV_DELAY | p1 = time_s, p2..p4 = -1 (no time of day) |
| jump | DO_JUMP in its frame | p1 = the seq of item to_item, p2 = repeat |
| command | the MAVLink item as it is | (a file's item no typed item says) |

Positions the plan leaves implicit ("here") are written out: the vehicle's position from
``missions.estimate``, so every item is explicit and any executor flies it the same way.

Back again (``phase_from_items``), what MAVLink cannot tell apart comes back in one form:
inspect as loiter; a depth waypoint straight below the previous position as dive; a
depth-0 waypoint ending an aquatic mission as surface; leading speed items as the phase's
speeds. Items at latitude and longitude 0, 0 mean "here" (ArduPilot's convention), so come
back without a position. ``to_items(phase_from_items(items))`` gives the items back exactly.

From a mission file (``plan_from_items``, ``phases_from_missions``) every item is kept: an
item becomes a typed one only where translating that back gives the item exactly
(``keep_exact``), a DO_JUMP to an item of the phase a ``Jump``, and the rest ``Command``s,
so any file converts to a plan and back without loss.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import cached_property

from missions.commands import command_from_item, command_item
from missions.errors import Issue, PathKey, PlanError
from missions.estimate import Point, estimate
from missions.geometry import WorldView, build_world
from missions.model import (
    MAX_OFFSET_M,
    NE,
    ChangeSpeed,
    Command,
    Delay,
    Dive,
    Domain,
    Item,
    Jump,
    Land,
    LatLon,
    Loiter,
    Metadata,
    Phase,
    Plan,
    Position,
    ReturnToLaunch,
    Speeds,
    StartMedium,
    Surface,
    Takeoff,
    Waypoint,
    resolve,
)
from protocols.base import mavlink as mav
from protocols.mission import MissionItem
from world.geo import Home, HomeError

__all__ = [
    "AQUA_AUTO",
    "AUTO",
    "ITEM_FRAME",
    "PhaseMission",
    "phase_from_items",
    "plan_from_items",
    "to_missions",
]

AUTO = 3  # HEARTBEAT.custom_mode of the aerial mission mode (ArduCopter's)
AQUA_AUTO = 102  # ... and of the aquatic one (docs/design.md)
ITEM_FRAME = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
HOME_FRAME = mav.MAV_FRAME_GLOBAL
CMD_FRAME = mav.MAV_FRAME_MISSION  # commands without a position

_RELATIVE = (mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
_ABSOLUTE = (mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT)
_SPEED_TYPE = {"speed_m_s": mav.SPEED_TYPE_GROUNDSPEED, "up_m_s": mav.SPEED_TYPE_CLIMB_SPEED,
               "down_m_s": mav.SPEED_TYPE_DESCENT_SPEED}


@dataclass(frozen=True)
class PhaseMission:
    """One phase as the MAVLink mission the ground station uploads for it.

    ``mode``: the custom_mode that flies it (AUTO or AQUA_AUTO); ``items``: seq 0 (home)
    onwards; ``plan_item``: for each seq, the index of the phase item it came from (None for
    home and the phase's speeds), so MISSION_ITEM_REACHED can be reported as
    ``phases[i].items[j]``.
    """

    index: int
    name: str
    medium: Domain
    vehicle: str
    sysid: int
    mode: int
    items: tuple[MissionItem, ...]
    plan_item: tuple[int | None, ...]

    def seq_of(self, item_index: int) -> int:
        """The mission seq of the phase's item ``item_index`` (ValueError if none)."""
        seq = self._seqs.get(item_index)
        if seq is None:
            raise ValueError(f"no mission item comes from item {item_index}")
        return seq

    @cached_property
    def _seqs(self) -> dict[int, int]:
        # plan item -> its first seq, built once: a .plan file with an issue on each of its
        # items looked each one up with tuple.index, quadratic in the mission's length
        out: dict[int, int] = {}
        for seq, index in enumerate(self.plan_item):
            if index is not None:
                out.setdefault(index, seq)
        return out


def _e7(deg: float) -> int:
    return round(deg * 1e7)


def _home_item(home: Home) -> MissionItem:
    return MissionItem(seq=0, frame=HOME_FRAME, command=mav.MAV_CMD_NAV_WAYPOINT,
                       x=_e7(home.lat_deg), y=_e7(home.lon_deg), z=home.alt_m)


def _speed_item(seq: int, key: str, value: float) -> MissionItem:
    return MissionItem(seq=seq, frame=CMD_FRAME, command=mav.MAV_CMD_DO_CHANGE_SPEED,
                       param1=_SPEED_TYPE[key], param2=value, param3=-1.0)


def to_missions(plan: Plan) -> tuple[PhaseMission, ...]:
    """Every phase of ``plan`` as its MAVLink mission (for a plan that ``check`` passes)."""
    est = estimate(plan)
    by_phase = {p.index: p for p in est.phases}
    out = []
    for i, phase in enumerate(plan.phases):
        vehicle = plan.vehicle_for(phase)
        if vehicle is None or i not in by_phase:
            raise ValueError(f"phases[{i}] ({phase.name!r}) names vehicle {phase.vehicle!r}, "
                             "which the plan does not have")
        legs = by_phase[i].legs
        items = [_home_item(plan.home)]
        sources: list[int | None] = [None]
        for key in ("speed_m_s", "up_m_s", "down_m_s"):
            value = getattr(phase.speeds, key)
            if value is not None:
                items.append(_speed_item(len(items), key, value))
                sources.append(None)
        offset = len(items)  # the seq of the phase's first item, for the jumps' targets
        for j, (item, leg) in enumerate(zip(phase.items, legs, strict=True)):
            for mi in _item_to_mavlink(plan.home, phase.medium, item, leg.start, leg.end,
                                       len(items), offset):
                items.append(mi)
                sources.append(j)
        out.append(PhaseMission(
            index=i, name=phase.name, medium=phase.medium, vehicle=vehicle.name,
            sysid=vehicle.sysid, mode=AUTO if phase.medium is Domain.AERIAL else AQUA_AUTO,
            items=tuple(items), plan_item=tuple(sources)))
    return tuple(out)


def _item_to_mavlink(home: Home, medium: Domain, item: Item, start: Point, end: Point,
                     seq: int, offset: int = 1) -> list[MissionItem]:
    def at(point: Point, command: int, z: float, param1: float = 0.0) -> MissionItem:
        lat, lon, _ = home.ned_to_geodetic(point.north_m, point.east_m, 0.0)
        return MissionItem(seq=seq, frame=ITEM_FRAME, command=command, x=_e7(lat),
                           y=_e7(lon), z=z, param1=param1)

    def vertical(alt: float | None, depth: float | None, default: float) -> float:
        if medium is Domain.AERIAL:
            return alt if alt is not None else default
        return 0.0 - depth if depth is not None else default

    match item:
        case Takeoff():
            return [at(start, mav.MAV_CMD_NAV_TAKEOFF, item.alt_m)]
        case Waypoint():
            return [at(end, mav.MAV_CMD_NAV_WAYPOINT,
                       vertical(item.alt_m, item.depth_m, end.up_m), param1=item.hold_s)]
        case Loiter():
            return [at(end, mav.MAV_CMD_NAV_LOITER_TIME,
                       vertical(item.alt_m, item.depth_m, end.up_m), param1=item.time_s)]
        case Land():
            return [at(end, mav.MAV_CMD_NAV_LAND, 0.0)]
        case Dive():
            return [at(end, mav.MAV_CMD_NAV_WAYPOINT, 0.0 - item.depth_m)]
        case Surface():
            return [at(end, mav.MAV_CMD_NAV_WAYPOINT, 0.0)]
        case ReturnToLaunch():
            return [MissionItem(seq=seq, frame=CMD_FRAME,
                                command=mav.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
        case ChangeSpeed():
            key = next(k for k in ("speed_m_s", "up_m_s", "down_m_s")
                       if getattr(item, k) is not None)
            return [_speed_item(seq, key, getattr(item, key))]
        case Delay():
            return [MissionItem(seq=seq, frame=CMD_FRAME, command=mav.MAV_CMD_NAV_DELAY,
                                param1=item.time_s, param2=-1.0, param3=-1.0, param4=-1.0)]
        case Jump():
            return [MissionItem(seq=seq, frame=item.frame, command=mav.MAV_CMD_DO_JUMP,
                                param1=offset + item.to_item, param2=item.repeat)]
        case Command():
            return [command_item(item, seq)]
    raise TypeError(f"not a plan item: {item!r}")


# -- back -------------------------------------------------------------------------------------

_NAV_POSITIONAL = {mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_TAKEOFF,
                   mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_LAND,
                   mav.MAV_CMD_NAV_SPLINE_WAYPOINT, mav.MAV_CMD_NAV_LOITER_TURNS,
                   mav.MAV_CMD_NAV_LOITER_UNLIM}
_TYPED_POSITIONAL = {mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_TAKEOFF,
                     mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_LAND}
_AERIAL_ONLY = {mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_NAV_LAND,
                mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, mav.MAV_CMD_NAV_VTOL_TAKEOFF,
                mav.MAV_CMD_NAV_VTOL_LAND}
_SPEED_ORDER = ("speed_m_s", "up_m_s", "down_m_s")
_SPEED_KEY = {mav.SPEED_TYPE_GROUNDSPEED: "speed_m_s", mav.SPEED_TYPE_CLIMB_SPEED: "up_m_s",
              mav.SPEED_TYPE_DESCENT_SPEED: "down_m_s"}


def home_from_item(item: MissionItem, where: PathKey = ("items", 0)) -> Home:
    """Home from a mission's item 0 (its altitude if the frame is absolute, else 0 m)."""
    alt = item.z if item.frame in _ABSOLUTE else 0.0
    try:
        return Home(item.lat_deg, item.lon_deg, alt)
    except HomeError as exc:
        raise PlanError([Issue(f"item 0 is not a usable home: {exc}", where)]) from None


def infer_medium(items: Sequence[MissionItem], home: Home | None = None) -> Domain:
    """Aquatic if a navigation item goes below the surface and none goes above it (an
    ArduSub mission's takeoff to a depth and its closing NAV_LAND do not make it aerial;
    a takeoff to a height, or an RTL, does)."""
    body = items[1:]
    base = home.alt_m if home is not None else items[0].z if items and \
        items[0].frame in _ABSOLUTE else 0.0

    def up(i: MissionItem) -> float:
        return i.z - base if i.frame in _ABSOLUTE else i.z

    located = [i for i in body if i.command in _NAV_POSITIONAL - {mav.MAV_CMD_NAV_LAND}
               and i.frame in (*_RELATIVE, *_ABSOLUTE) and math.isfinite(i.z)]
    deep = any(up(i) < 0 for i in located)
    aerial = any(up(i) > 0 for i in located) or any(
        i.command in _AERIAL_ONLY - {mav.MAV_CMD_NAV_LAND, mav.MAV_CMD_NAV_TAKEOFF}
        for i in body)
    return Domain.AQUATIC if deep and not aerial else Domain.AERIAL


_MAX_HEIGHT_M = 10_000.0  # the TOML form's altitude range (depths go to 11 000 m)
_MAX_TIME_S = 86_400.0  # ... and its times'


def _canonical_speed(mi: MissionItem) -> str | None:
    """The speed key of a DO_CHANGE_SPEED written as to_missions writes one, else None."""
    if not (mi.command == mav.MAV_CMD_DO_CHANGE_SPEED and mi.frame == CMD_FRAME
            and mi.param3 == -1.0 and mi.param4 == 0.0 and mi.x == 0 and mi.y == 0
            and mi.z == 0.0 and mi.autocontinue == 1 and math.isfinite(mi.param2)
            and 0 < mi.param2 <= 100.0 and math.isfinite(mi.param1)):
        return None
    return _SPEED_KEY.get(int(mi.param1)) if mi.param1 == int(mi.param1) else None


def _jump_targets(items: Sequence[MissionItem]) -> set[int]:
    return {int(m.param1) for m in items[1:] if m.command == mav.MAV_CMD_DO_JUMP
            and math.isfinite(m.param1) and m.param1 == int(m.param1)}


def phase_from_items(items: Sequence[MissionItem], *, name: str, medium: Domain | None = None,
                     home: Home | None = None, start: tuple[int, int] | None = None,
                     local: bool = False, paths: Sequence[PathKey] | None = None) -> Phase:
    """One phase from a mission (item 0 is home). ``start``: the vehicle's (x, y) degE7 when
    the phase begins, if known (it lets a dive straight down come back as a dive);
    ``local``: give positions as north/east metres from home (rounded to the millimetre,
    which still gives the same degE7 back) instead of latitude/longitude. ``paths`` locate
    each item in its file for messages (default ``items[seq]``).

    Each item becomes the typed plan item that says it, where there is one, and otherwise a
    ``Command`` holding the item as it is; a DO_JUMP becomes a ``Jump`` to the item its
    target seq names. ``plan_from_items`` and ``phases_from_missions`` then keep a typed item
    only where translating it back gives the file's item exactly.
    """
    if not items:
        raise PlanError([Issue("the mission is empty: it needs at least item 0, home",
                               ("items",))])
    home = home or home_from_item(items[0], (paths or [("items", 0)])[0])
    medium = medium or infer_medium(items, home)
    targets = _jump_targets(items)
    out: list[Item] = []
    speeds: dict[str, float] = {}
    leading = True
    pos = start
    nav = [k for k in range(1, len(items))
           if items[k].command not in (mav.MAV_CMD_DO_CHANGE_SPEED,)]
    last_nav = nav[-1] if nav else None
    # seq -> the index of the phase item it becomes (leading speeds become none)
    index_of: dict[int, int] = {}

    def position(mi: MissionItem) -> Position | None:
        if mi.x == 0 and mi.y == 0:
            return None
        return local_position(home, mi.x, mi.y) if local else LatLon(mi.x / 1e7, mi.y / 1e7)

    for k in range(1, len(items)):
        mi = items[k]
        cmd = mi.command
        key = _canonical_speed(mi)
        if leading and key is not None and k not in targets and all(
                _SPEED_ORDER.index(key) > _SPEED_ORDER.index(q) for q in speeds):
            speeds[key] = mi.param2  # leading speeds become the phase's, in to_missions' order
            continue
        leading = False
        index_of[k] = len(out)
        typed = _typed(mi, medium, home, position, pos, k == last_nav)
        out.append(typed if typed is not None else command_from_item(mi))
        if cmd in _NAV_POSITIONAL and (mi.x, mi.y) != (0, 0):
            pos = (mi.x, mi.y)
    for j, item in enumerate(out):  # DO_JUMP: the target seq as the item it names
        if isinstance(item, Command) and item.command == mav.MAV_CMD_DO_JUMP:
            jump = _jump(item, index_of, j)
            if jump is not None:
                out[j] = jump
    return Phase(name=name, medium=medium, items=tuple(out),
                 speeds=Speeds(speeds.get("speed_m_s"), speeds.get("up_m_s"),
                               speeds.get("down_m_s")))


def _jump(item: Command, index_of: dict[int, int], own: int) -> Jump | None:
    """A DO_JUMP item as a Jump, if it is one as to_missions writes it and its target seq
    is an item of the phase other than itself (else the Command stays, and check says why)."""
    p1, p2, p3, p4 = item.params
    if not (p3 == 0.0 and p4 == 0.0 and item.x == 0 and item.y == 0 and item.z == 0.0
            and item.autocontinue == 1 and math.isfinite(p1) and math.isfinite(p2)
            and p2 == int(p2) and -1 <= p2 <= 0x7FFF):
        return None
    target = index_of.get(int(p1)) if p1 == int(p1) else None
    if target is None or target == own:
        return None
    return Jump(to_item=target, repeat=int(p2), frame=item.frame)


def _typed(mi: MissionItem, medium: Domain, home: Home,
           position: Callable[[MissionItem], Position | None], pos: tuple[int, int] | None,
           last: bool) -> Item | None:
    """The typed plan item for one mission item, or None if none says it (a Command then)."""
    cmd = mi.command
    if mi.autocontinue != 1:
        return None
    if cmd in _TYPED_POSITIONAL:
        if mi.frame not in _RELATIVE or not (math.isfinite(mi.z) and abs(mi.x) <= 90 * 10**7
                                             and abs(mi.y) <= 180 * 10**7):
            return None
        if not (mi.param2 == 0.0 and mi.param3 == 0.0 and mi.param4 == 0.0
                and math.isfinite(mi.param1) and mi.param1 >= 0):
            return None
    z, here = mi.z, (mi.x, mi.y)
    # only values the TOML form takes back (a plan's altitudes, depths, times and offsets
    # have ranges): a file's other values stay in a Command
    if cmd in _TYPED_POSITIONAL or cmd == mav.MAV_CMD_NAV_DELAY:
        up = z if medium is Domain.AERIAL or cmd in _AERIAL_ONLY else 0.0 - z
        if not (0.0 <= up <= _MAX_HEIGHT_M and mi.param1 <= _MAX_TIME_S):
            return None
        where = position(mi)
        if isinstance(where, NE) and max(abs(where.north_m), abs(where.east_m)) > MAX_OFFSET_M:
            return None
    if cmd == mav.MAV_CMD_DO_CHANGE_SPEED:
        key = _canonical_speed(mi)
        return None if key is None else ChangeSpeed.one(key, mi.param2)
    if cmd == mav.MAV_CMD_NAV_TAKEOFF:
        return Takeoff(alt_m=z) if mi.param1 == 0.0 else None
    if cmd == mav.MAV_CMD_NAV_WAYPOINT:
        to = position(mi)
        if to is None:
            return None  # "here": a Command keeps the 0, 0
        if medium is Domain.AERIAL:
            return Waypoint(position=to, alt_m=z, hold_s=mi.param1)
        if z == 0.0 and last and mi.param1 == 0:
            return Surface(position=to)
        if z < 0 and here == pos and mi.param1 == 0:
            return Dive(depth_m=0.0 - z, position=to)
        if z > 0:
            return None
        return Waypoint(position=to, depth_m=0.0 - z, hold_s=mi.param1)
    if cmd == mav.MAV_CMD_NAV_LOITER_TIME:
        if medium is Domain.AQUATIC and z > 0:
            return None
        if medium is Domain.AERIAL:
            return Loiter(time_s=mi.param1, position=position(mi), alt_m=z)
        return Loiter(time_s=mi.param1, position=position(mi), depth_m=0.0 - z)
    if cmd == mav.MAV_CMD_NAV_LAND:
        return Land(position=position(mi)) if z == 0.0 and mi.param1 == 0.0 else None
    if cmd == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return ReturnToLaunch()
    if cmd == mav.MAV_CMD_NAV_DELAY:
        if math.isfinite(mi.param1) and mi.param1 >= 0:
            return Delay(time_s=mi.param1)
        return None
    return None  # DO_JUMP (made a Jump once every item is placed) and the rest


def _same(a: MissionItem, b: MissionItem) -> bool:
    """The same item, whatever its seq and current flag (NaN equal to NaN, as in
    MissionItem's own equality)."""
    def key(i: MissionItem) -> tuple[object, ...]:
        return (i.frame, i.command, i.autocontinue, i.x, i.y, i.mission_type,
                *(("nan" if math.isnan(v) else v)
                  for v in (i.param1, i.param2, i.param3, i.param4, i.z)))
    return key(a) == key(b)


def keep_exact(plan: Plan, missions: Sequence[Sequence[MissionItem]]) -> Plan:
    """``plan`` (made from ``missions``, one per phase) with every typed item that does not
    translate back to its mission item exactly replaced by a ``Command`` holding that item,
    so that ``to_missions`` gives ``missions`` back (item 0, home, aside)."""
    for _ in range(3):  # a Command means what its typed item meant: one pass settles it
        try:
            written = to_missions(plan)
        except ValueError:
            return plan
        changed = False
        phases = []
        for phase, mission, original in zip(plan.phases, written, missions, strict=True):
            items = list(phase.items)
            for j, item in enumerate(items):
                if isinstance(item, Command):
                    continue
                seq = mission.seq_of(j)
                if seq >= len(original) or not _same(mission.items[seq], original[seq]):
                    items[j] = command_from_item(original[seq]) if seq < len(original) \
                        else item
                    changed = changed or items[j] is not item
            phases.append(replace(phase, items=tuple(items)))
        plan = replace(plan, phases=tuple(phases))
        if not changed:
            break
    return plan


def local_position(home: Home, x: int, y: int) -> NE:
    """North/east metres from ``home`` of the degE7 point (x, y), each rounded to the coarsest
    of 1 m, 0.1 m, 1 cm or 1 mm that still gives the same degE7 back (so a plan written in
    round metres comes back in round metres)."""
    n, e, _ = home.geodetic_to_ned(x / 1e7, y / 1e7, home.alt_m)

    def back(north: float, east: float) -> tuple[int, int]:
        lat, lon, _ = home.ned_to_geodetic(north, east, 0.0)
        return round(lat * 1e7), round(lon * 1e7)

    north = next((round(n, d) for d in range(4) if back(round(n, d), e)[0] == x), round(n, 4))
    east = next((round(e, d) for d in range(4) if back(north, round(e, d))[1] == y),
                round(e, 4))
    return NE(float(north), float(east))


def plan_from_items(items: Sequence[MissionItem], *, name: str = "imported",
                    medium: Domain | None = None, local: bool = False,
                    paths: Sequence[PathKey] | None = None) -> Plan:
    """A one-phase plan from one mission (as read from a mission file), in the default world,
    not checked; ``to_missions`` gives the items back exactly (``keep_exact``). Home is item
    0. The vehicle starts where the mission begins (a single mission says nothing of how it
    got there): an aquatic mission afloat at its first position, an aerial one at its
    takeoff's position, on the water if that is over water, else on the ground (at home if
    the takeoff gives no position)."""
    if not items:
        raise PlanError([Issue("the mission is empty: it needs at least item 0, home",
                               ("items",))])
    where = list(paths) if paths is not None else [("items", k) for k in range(len(items))]
    home = home_from_item(items[0], where[0])
    phase = phase_from_items(items, name=name, medium=medium, home=home, local=local,
                             paths=where)
    first = next((m for m in items[1:] if m.command in _NAV_POSITIONAL), None)
    start_xy = (first.x, first.y) if first is not None and (first.x, first.y) != (0, 0) \
        else None
    start_pos: Position | None = None
    if start_xy is not None and start_xy != (items[0].x, items[0].y):
        start_pos = (local_position(home, *start_xy) if local
                     else LatLon(start_xy[0] / 1e7, start_xy[1] / 1e7))
    if start_xy is not None and phase.medium is Domain.AQUATIC:
        # the first aquatic item starts where the vehicle floats: a dive there is a dive
        phase = phase_from_items(items, name=name, medium=medium, home=home, local=local,
                                 paths=where, start=start_xy)
        start = StartMedium.FLOATING
    else:
        start = StartMedium.GROUND
        if first is not None and first.command != mav.MAV_CMD_NAV_TAKEOFF:
            start_pos = None  # an aerial mission without a takeoff: the vehicle is airborne
    if phase.medium is Domain.AQUATIC and start_xy is None:
        start = StartMedium.FLOATING  # afloat at home
    plan = Plan(metadata=Metadata(name=name), phases=(phase,), home=home, start=start,
                start_position=start_pos)
    if start is StartMedium.GROUND and phase.medium is Domain.AERIAL:
        n, e = (0.0, 0.0) if start_pos is None else resolve(home, start_pos)
        if WorldView(build_world(plan)).over_water(n, e):
            plan = replace(plan, start=StartMedium.FLOATING)
    return keep_exact(plan, [items])


def phases_from_missions(plan: Plan, missions: Sequence[Sequence[MissionItem]], *,
                         local: bool = False) -> Plan:
    """``plan`` with its phases rebuilt from ``missions`` (one per phase, in order): the
    inverse of ``to_missions``. Phase names, vehicles, constraints and descriptions are
    kept from ``plan``; each phase starts where the previous one of its vehicle ended."""
    if len(missions) != len(plan.phases):
        raise ValueError(f"{len(missions)} missions for {len(plan.phases)} phases")
    last: dict[str | None, tuple[int, int]] = {}
    phases = []
    for i, (phase, items) in enumerate(zip(plan.phases, missions, strict=True)):
        key = phase.vehicle
        rebuilt = phase_from_items(items, name=phase.name, medium=phase.medium,
                                   home=plan.home, start=last.get(key, (
                                       round(plan.home.lat_deg * 1e7),
                                       round(plan.home.lon_deg * 1e7))), local=local,
                                   paths=[("phases", i, "items", k) for k in range(len(items))])
        phases.append(replace(phase, items=rebuilt.items, speeds=rebuilt.speeds))
        positional = [m for m in items[1:] if m.command in _NAV_POSITIONAL
                      and (m.x, m.y) != (0, 0)]
        if positional:
            last[key] = (positional[-1].x, positional[-1].y)
    return keep_exact(replace(plan, phases=tuple(phases)), missions)
