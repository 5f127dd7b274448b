"""The plan's geofence and rally points: their geometry, their MAVLink form, and a summary.

Geometry is in the plan's local frame (metres north and east of home, ``resolve``), which is
good to a metre within the 10 km a plan may reach. A point's **clearance** is its distance
inside the fence: the least, over every zone, of how far it is inside an inclusion zone or
outside an exclusion zone (negative where it breaches one). The vehicle must be inside every
inclusion zone and outside every exclusion zone, as ArduPilot's AC_PolyFence_loader has it
(its default intersection of inclusion zones).

MAVLink, as ArduPilot stores and serves them (``MAV_MISSION_TYPE_FENCE`` and
``MAV_MISSION_TYPE_RALLY``: lists of their own, seq from 0, no home item):

- a polygon is one item per vertex, ``MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION`` or
  ``_EXCLUSION``, param1 = the polygon's vertex count on every vertex (param2, the inclusion
  group, 0); a circle one ``MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION`` or ``_EXCLUSION`` item,
  param1 = the radius in metres; x, y the point in degE7, z unused (0). Written in
  ``MAV_FRAME_GLOBAL_INT``; read in any global frame, as ArduPilot does (QGroundControl
  uploads fence items in ``MAV_FRAME_GLOBAL``, and ArduPilot answers downloads in it).
- a rally point is one ``MAV_CMD_NAV_RALLY_POINT`` in ``MAV_FRAME_GLOBAL_RELATIVE_ALT_INT``,
  z = its altitude above the surface (ArduPilot takes only the relative frames).
- the rest of the fence is parameters (``fence_params``): FENCE_ENABLE, FENCE_TYPE (ArduPilot's
  bits: 1 maximum altitude, 4 polygons and circles; 2, ArduPilot's home-centred FENCE_RADIUS
  circle, is never set; and 16, the aquatic maximum depth), FENCE_ALT_MAX, FENCE_DEPTH_MAX,
  FENCE_ACTION and FENCE_MARGIN.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from missions.errors import Issue, PathKey, PlanError, format_path
from missions.estimate import PlanEstimate
from missions.geometry import sample_segment
from missions.model import (
    DEFAULT_FENCE_ACTION,
    DEFAULT_FENCE_MARGIN_M,
    NE,
    Fence,
    FenceAction,
    FenceCircle,
    FencePolygon,
    LatLon,
    Plan,
    Position,
    RallyPoint,
    resolve,
    to_latlon,
)
from protocols.base import mavlink as mav
from protocols.mission import FENCE, RALLY, MissionItem
from world.geo import Home

__all__ = [
    "ACTION_NAMES",
    "FENCE_FRAME",
    "FENCE_TYPE_ALT_MAX",
    "FENCE_TYPE_CIRCLE",
    "FENCE_TYPE_DEPTH_MAX",
    "FENCE_TYPE_POLYGON",
    "MAX_POLYGON_POINTS",
    "RALLY_FRAME",
    "FenceApproach",
    "approach",
    "clearance_m",
    "describe_fence",
    "fence_from_items",
    "fence_items",
    "fence_params",
    "polygon_problem",
    "rally_from_items",
    "rally_items",
    "summary_lines",
    "zone_path",
]

FENCE_FRAME = mav.MAV_FRAME_GLOBAL_INT
RALLY_FRAME = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT

# FENCE_TYPE bits: ArduPilot's (AC_Fence) and the aquatic floor
FENCE_TYPE_ALT_MAX = 1
FENCE_TYPE_CIRCLE = 2  # ArduPilot's FENCE_RADIUS circle about home: plans never use it
FENCE_TYPE_POLYGON = 4  # every polygon and circle of the fence list
FENCE_TYPE_DEPTH_MAX = 16

#: ArduPilot keeps a polygon's vertex count in a byte (and refuses fewer than 3).
MAX_POLYGON_POINTS = 255

ACTION_NAMES: dict[int, str] = {
    FenceAction.REPORT_ONLY: "report only",
    FenceAction.RTL_OR_LAND: "RTL or LAND",
    FenceAction.ALWAYS_LAND: "always LAND",
    FenceAction.SMART_RTL_OR_RTL_OR_LAND: "SmartRTL or RTL or LAND",
    FenceAction.BRAKE_OR_LAND: "BRAKE or LAND",
    FenceAction.SMART_RTL_OR_LAND: "SmartRTL or LAND",
}

_POLYGON_CMDS = {mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: True,
                 mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: False}
_CIRCLE_CMDS = {mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: True,
                mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: False}
# ArduPilot's MissionItemProtocol_Fence takes these (z is not used, so any altitude frame)
_FENCE_FRAMES = {mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT,
                 mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                 mav.MAV_FRAME_GLOBAL_TERRAIN_ALT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
# ... and MissionItemProtocol_Rally only these
_RALLY_FRAMES = {mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


def zone_path(fence: Fence, zone: FencePolygon | FenceCircle) -> PathKey:
    """Where a zone is in the plan: ``("fence", "polygon", k)`` or ``("fence", "circle", k)``."""
    if isinstance(zone, FencePolygon):
        return ("fence", "polygon", next(k for k, z in enumerate(fence.polygons) if z is zone))
    return ("fence", "circle", next(k for k, z in enumerate(fence.circles) if z is zone))


def zone_words(fence: Fence, zone: FencePolygon | FenceCircle) -> str:
    """"the inclusion polygon fence.polygon[0]"."""
    kind = "inclusion" if zone.inclusion else "exclusion"
    shape = "polygon" if isinstance(zone, FencePolygon) else "circle"
    return f"the {kind} {shape} {format_path(zone_path(fence, zone))}"


# -- geometry ---------------------------------------------------------------------------------


def _polygon_signed(poly: npt.NDArray[np.float64],
                    pts: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Distance of each of ``pts`` (k, 2) to the edge of ``poly`` (m, 2): positive inside."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    ab = b - a
    length2 = (ab ** 2).sum(axis=1)
    ap = pts[:, None, :] - a[None, :, :]
    t = np.clip((ap * ab[None]).sum(axis=2) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    distance = np.linalg.norm(pts[:, None, :] - nearest, axis=2).min(axis=1)
    # inside by the crossing number, along the east axis
    pn, pe = pts[:, 0][:, None], pts[:, 1][:, None]
    an, ae, bn, be = a[:, 0][None], a[:, 1][None], b[:, 0][None], b[:, 1][None]
    straddles = (an > pn) != (bn > pn)
    with np.errstate(divide="ignore", invalid="ignore"):
        crossing_e = ae + (pn - an) * (be - ae) / (bn - an)
    inside = (straddles & (pe < crossing_e)).sum(axis=1) % 2 == 1
    signed: npt.NDArray[np.float64] = np.where(inside, distance, -distance)
    return signed


def _zone_signed(home: Home, zone: FencePolygon | FenceCircle,
                 pts: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """How far each point is on the allowed side of one zone's edge (negative: breach)."""
    if isinstance(zone, FencePolygon):
        poly = np.array([resolve(home, p) for p in zone.points], dtype=float)
        inside: npt.NDArray[np.float64] = _polygon_signed(poly, pts)
    else:
        c = np.array(resolve(home, zone.center), dtype=float)
        inside = zone.radius_m - np.linalg.norm(pts - c[None], axis=1)
    return inside if zone.inclusion else -inside


def clearance_m(fence: Fence, home: Home,
                pts: npt.NDArray[np.float64] | Sequence[tuple[float, float]]
                ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.intp]]:
    """For each point (north, east m): its clearance (metres inside the fence, negative
    outside; +inf without zones) and the index in ``fence.zones`` of the zone that sets it
    (-1 without zones)."""
    arr = np.asarray(pts, dtype=float).reshape(-1, 2)
    zones = fence.zones
    if not zones:
        return np.full(len(arr), math.inf), np.full(len(arr), -1)
    per_zone = np.stack([_zone_signed(home, z, arr) for z in zones])
    which = per_zone.argmin(axis=0)
    return per_zone[which, np.arange(len(arr))], which


def polygon_problem(points: Sequence[tuple[float, float]]) -> tuple[int | None, str] | None:
    """What is wrong with a polygon (north, east m), if anything: (the vertex concerned, or
    None, and why). Too few or too many vertices, a repeated vertex, no area, or edges that
    cross (a self-intersecting polygon has no clear inside)."""
    n = len(points)
    if n < 3:
        return None, f"a polygon needs at least 3 points, this one has {n}"
    if n > MAX_POLYGON_POINTS:
        return None, (f"a polygon has at most {MAX_POLYGON_POINTS} points (ArduPilot keeps the "
                      f"vertex count in a byte), this one has {n}")
    for k in range(n):
        if math.dist(points[k], points[k - 1]) < 1e-6:
            return k, f"points[{k}] is the same as points[{(k - 1) % n}]"
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # neighbours through the closing edge
            if _segments_meet(points[i], points[(i + 1) % n], points[j], points[(j + 1) % n]):
                return j, (f"the edge from points[{j}] crosses the edge from points[{i}]: a "
                           "self-intersecting polygon has no clear inside (put the points "
                           "in order round the edge)")
    area2 = sum(points[k - 1][0] * points[k][1] - points[k][0] * points[k - 1][1]
                for k in range(n))
    if abs(area2) < 1e-6:
        return None, "the points are all on one line: the polygon encloses no area"
    return None


def _orient(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float]) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _segments_meet(p1: tuple[float, float], p2: tuple[float, float], q1: tuple[float, float],
                   q2: tuple[float, float]) -> bool:
    d1, d2 = _orient(q1, q2, p1), _orient(q1, q2, p2)
    d3, d4 = _orient(p1, p2, q1), _orient(p1, p2, q2)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and 0 not in (d1, d2, d3, d4):
        return True

    def on(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float],
           d: float) -> bool:
        return d == 0 and min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and \
            min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    return on(q1, q2, p1, d1) or on(q1, q2, p2, d2) or on(p1, p2, q1, d3) or \
        on(p1, p2, q2, d4)


# -- MAVLink ----------------------------------------------------------------------------------


def _e7(deg: float) -> int:
    return round(deg * 1e7)


def _xy(home: Home, position: Position) -> tuple[int, int]:
    lat, lon = to_latlon(home, position)
    return _e7(lat), _e7(lon)


def fence_items(plan: Plan) -> tuple[MissionItem, ...]:
    """The plan's fence zones as the MAV_MISSION_TYPE_FENCE list (polygons, then circles;
    seq from 0); empty without a fence or zones."""
    fence = plan.fence
    if fence is None:
        return ()
    out: list[MissionItem] = []
    for poly in fence.polygons:
        command = (mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if poly.inclusion
                   else mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
        for point in poly.points:
            x, y = _xy(plan.home, point)
            out.append(MissionItem(seq=len(out), frame=FENCE_FRAME, command=command,
                                   autocontinue=0, param1=len(poly.points), x=x, y=y,
                                   mission_type=FENCE))
    for circle in fence.circles:
        command = (mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if circle.inclusion
                   else mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)
        x, y = _xy(plan.home, circle.center)
        out.append(MissionItem(seq=len(out), frame=FENCE_FRAME, command=command,
                               autocontinue=0, param1=circle.radius_m, x=x, y=y,
                               mission_type=FENCE))
    return tuple(out)


def rally_items(plan: Plan) -> tuple[MissionItem, ...]:
    """The plan's rally points as the MAV_MISSION_TYPE_RALLY list (seq from 0)."""
    out = []
    for k, point in enumerate(plan.rally):
        x, y = _xy(plan.home, point.position)
        out.append(MissionItem(seq=k, frame=RALLY_FRAME, command=mav.MAV_CMD_NAV_RALLY_POINT,
                               autocontinue=0, x=x, y=y, z=point.alt_m, mission_type=RALLY))
    return tuple(out)


def fence_params(plan: Plan) -> dict[str, float]:
    """The parameters that go with ``fence_items``: FENCE_ENABLE 0 alone without a fence;
    else FENCE_ENABLE 1, FENCE_TYPE, FENCE_ACTION, FENCE_MARGIN, and FENCE_ALT_MAX and
    FENCE_DEPTH_MAX where the fence has that limit (metres above and below the surface)."""
    fence = plan.fence
    if fence is None:
        return {"FENCE_ENABLE": 0.0}
    kind = 0
    out: dict[str, float] = {"FENCE_ENABLE": 1.0}
    if fence.max_alt_m is not None:
        kind |= FENCE_TYPE_ALT_MAX
        out["FENCE_ALT_MAX"] = float(fence.max_alt_m)
    if fence.zones:
        kind |= FENCE_TYPE_POLYGON
    if fence.max_depth_m is not None:
        kind |= FENCE_TYPE_DEPTH_MAX
        out["FENCE_DEPTH_MAX"] = float(fence.max_depth_m)
    out["FENCE_TYPE"] = float(kind)
    out["FENCE_ACTION"] = float(fence.action)
    out["FENCE_MARGIN"] = float(fence.margin_m)
    return dict(sorted(out.items()))


def _position_of(home: Home, x: int, y: int, local: bool) -> Position:
    if local:
        from missions.translate import local_position

        return local_position(home, x, y)
    return LatLon(x / 1e7, y / 1e7)


def _cmd_name(command: int) -> str:
    """"MAV_CMD_NAV_RALLY_POINT (5100)", or "command 5005" for one the dialect lacks."""
    entry = mav.enums["MAV_CMD"].get(command)
    return f"{entry.name} ({command})" if entry is not None else f"command {command}"


def _frame_name(frame: int) -> str:
    entry = mav.enums["MAV_FRAME"].get(frame)
    return entry.name if entry is not None else f"frame {frame}"


def _latlon_ok(item: MissionItem) -> bool:
    return abs(item.x) <= 90 * 10**7 and abs(item.y) <= 180 * 10**7


def fence_from_items(items: Sequence[MissionItem], home: Home,
                     params: Mapping[str, float] | None = None, *,
                     local: bool = False) -> Fence | None:
    """The fence that a fence item list (and ``fence_params``' parameters, if given) say:
    the inverse of ``fence_items`` and ``fence_params``. Without ``params`` the fence has no
    altitude or depth limit and ArduCopter's default action and margin. None if there is
    nothing to fence. ``local``: positions as north/east metres from ``home`` (rounded as
    ``translate.local_position`` does) instead of latitude/longitude.

    A return point (MAV_CMD_NAV_FENCE_RETURN_POINT, used by ArduPlane, ignored by ArduCopter)
    is skipped, and the inclusion group (param2) ignored, as ArduCopter does. Raises
    PlanError, each problem at ``items[seq]``, for anything else a plan cannot say or
    ArduPilot would refuse: an item of another mission type or out of sequence, an unknown
    command, a non-global frame, a position out of range, a polygon whose vertices disagree
    on their count or that ends early, a count below 3, a radius that is not positive."""
    problems: list[Issue] = []
    polygons: list[FencePolygon] = []
    circles: list[FenceCircle] = []
    run: list[MissionItem] = []  # the vertices of the polygon being read

    def bad(seq: int, message: str) -> None:
        problems.append(Issue(message, ("items", seq)))

    def close_run() -> None:
        first = run[0]
        polygons.append(FencePolygon(_POLYGON_CMDS[first.command],
                                     tuple(_position_of(home, v.x, v.y, local) for v in run)))
        run.clear()

    for k, item in enumerate(items):
        if item.mission_type != FENCE:
            bad(k, f"a mission_type {item.mission_type} item in a fence list (a fence list "
                   f"is all MAV_MISSION_TYPE_FENCE, {FENCE})")
            continue
        if item.seq != k:
            bad(k, f"seq {item.seq} at position {k}: a fence list runs from seq 0 in order")
            continue
        if item.command == mav.MAV_CMD_NAV_FENCE_RETURN_POINT:
            if run:
                bad(k, f"a return point inside the polygon that starts at seq {run[0].seq}")
            continue
        if item.command not in _POLYGON_CMDS and item.command not in _CIRCLE_CMDS:
            bad(k, f"{_cmd_name(item.command)} has no plan equivalent: a "
                   "fence is polygon vertices and circles (ArduCopter's home circle is "
                   "FENCE_RADIUS, not a fence item)")
            run.clear()
            continue
        if item.frame not in _FENCE_FRAMES:
            bad(k, f"{_cmd_name(item.command)} in {_frame_name(item.frame)}: fence points "
                   "are latitude and longitude, in a global frame")
            continue
        if not _latlon_ok(item):
            bad(k, f"latitude {item.x / 1e7:g}, longitude {item.y / 1e7:g} is out of range "
                   "(-90..90, -180..180 degrees)")
            continue
        if item.command in _CIRCLE_CMDS:
            if run:
                bad(k, f"a circle inside the polygon that starts at seq {run[0].seq}, which "
                       f"says {run[0].param1:g} vertices and has only {len(run)}")
                run.clear()
            radius = item.param1
            if not (math.isfinite(radius) and radius > 0):
                bad(k, f"circle radius {radius:g} m: a circle's radius (param1) must be a "
                       "positive number of metres")
                continue
            circles.append(FenceCircle(_CIRCLE_CMDS[item.command],
                                       _position_of(home, item.x, item.y, local), radius))
            continue
        count = item.param1
        if run and (item.command != run[0].command or count != run[0].param1):
            what = ("is of the other kind" if item.command != run[0].command
                    else f"says {count:g} vertices")
            bad(k, f"this vertex {what}, but the polygon it is in (from seq {run[0].seq}) "
                   f"says {run[0].param1:g} {_kind(run[0].command)} vertices and has only "
                   f"{len(run)} so far")
            run.clear()
            continue
        if not run and not (math.isfinite(count) and count == int(count)
                            and 3 <= count <= MAX_POLYGON_POINTS):
            bad(k, f"vertex count (param1) {count:g}: a polygon has 3 to "
                   f"{MAX_POLYGON_POINTS} vertices, and every vertex gives the count")
            continue
        run.append(item)
        if len(run) == int(count):
            close_run()
    if run:
        bad(run[-1].seq, f"the list ends inside the polygon that starts at seq {run[0].seq}: "
                         f"it says {run[0].param1:g} vertices and has {len(run)}")
    fence = _fence_from_params(polygons, circles, params, problems)
    if problems:
        raise PlanError(problems)
    return fence


def _kind(command: int) -> str:
    return "inclusion" if _POLYGON_CMDS.get(command, _CIRCLE_CMDS.get(command)) else "exclusion"


def _fence_from_params(polygons: list[FencePolygon], circles: list[FenceCircle],
                       params: Mapping[str, float] | None, problems: list[Issue]
                       ) -> Fence | None:
    params = params or {}
    kind = params.get("FENCE_TYPE")

    def limit(name: str, bit: int) -> float | None:
        value = params.get(name)
        if value is None or (kind is not None and not int(kind) & bit):
            return None
        if not (math.isfinite(value) and value > 0):
            problems.append(Issue(f"{name} = {value:g} must be a positive number of metres",
                                  ("params", name)))
            return None
        return float(value)

    max_alt = limit("FENCE_ALT_MAX", FENCE_TYPE_ALT_MAX)
    max_depth = limit("FENCE_DEPTH_MAX", FENCE_TYPE_DEPTH_MAX)
    action = params.get("FENCE_ACTION", DEFAULT_FENCE_ACTION)
    if action not in ACTION_NAMES:
        problems.append(Issue(f"FENCE_ACTION = {action:g} is not one of ArduPilot's 0..5",
                              ("params", "FENCE_ACTION")))
        action = DEFAULT_FENCE_ACTION
    margin = params.get("FENCE_MARGIN", DEFAULT_FENCE_MARGIN_M)
    if not (math.isfinite(margin) and margin >= 0):
        problems.append(Issue(f"FENCE_MARGIN = {margin:g} must be 0 m or more",
                              ("params", "FENCE_MARGIN")))
        margin = DEFAULT_FENCE_MARGIN_M
    if not (polygons or circles) and max_alt is None and max_depth is None:
        return None
    return Fence(tuple(polygons), tuple(circles), max_alt, max_depth, int(action),
                 float(margin))


def rally_from_items(items: Sequence[MissionItem], home: Home, *,
                     local: bool = False) -> tuple[RallyPoint, ...]:
    """The rally points of a rally item list (the inverse of ``rally_items``). Raises
    PlanError, each problem at ``items[seq]``, for an item of another type, command or
    frame than ArduPilot takes (MAV_CMD_NAV_RALLY_POINT, relative altitude), out of sequence,
    out of range, or below the surface."""
    problems: list[Issue] = []
    out: list[RallyPoint] = []
    for k, item in enumerate(items):
        why = None
        if item.mission_type != RALLY:
            why = (f"a mission_type {item.mission_type} item in a rally list (a rally list is "
                   f"all MAV_MISSION_TYPE_RALLY, {RALLY})")
        elif item.seq != k:
            why = f"seq {item.seq} at position {k}: a rally list runs from seq 0 in order"
        elif item.command != mav.MAV_CMD_NAV_RALLY_POINT:
            why = (f"{_cmd_name(item.command)} in a rally list: rally points "
                   "are MAV_CMD_NAV_RALLY_POINT")
        elif item.frame not in _RALLY_FRAMES:
            why = (f"a rally point in {_frame_name(item.frame)}: ArduPilot takes rally points "
                   "with an altitude relative to home (MAV_FRAME_GLOBAL_RELATIVE_ALT[_INT])")
        elif not _latlon_ok(item):
            why = (f"latitude {item.x / 1e7:g}, longitude {item.y / 1e7:g} is out of range "
                   "(-90..90, -180..180 degrees)")
        elif not (math.isfinite(item.z) and 0 <= item.z <= 10_000):
            why = (f"rally altitude {item.z:g} m: a rally point is 0 to 10000 m above the "
                   "surface (RTL flies there)")
        if why is not None:
            problems.append(Issue(why, ("items", k)))
            continue
        out.append(RallyPoint(_position_of(home, item.x, item.y, local), float(item.z)))
    if problems:
        raise PlanError(problems)
    return tuple(out)


# -- summary ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class FenceApproach:
    """How close the predicted path comes to the fence: ``clearance_m`` (the least distance
    inside the zones' edges, negative if it breaches; None without zones) at ``north_m``,
    ``east_m`` on the leg of ``phases[phase].items[item]``, and the highest and deepest
    points of the path (m above and below the surface; RTL legs left out, since ArduCopter
    keeps its RTL altitude under the fence's ceiling)."""

    clearance_m: float | None
    north_m: float
    east_m: float
    phase: int
    item: int
    zone: str
    highest_m: float
    deepest_m: float


_STEP_M = 0.25


def approach(plan: Plan, est: PlanEstimate) -> FenceApproach | None:
    """Along ``est``'s path (sampled every 0.25 m): how close it comes to the fence."""
    fence = plan.fence
    if fence is None:
        return None
    best: tuple[float, float, float, int, int, int] | None = None
    highest, deepest = 0.0, 0.0
    for leg in est.legs:
        for seg in leg.segments:
            pts = sample_segment(seg.start, seg.end, _STEP_M)
            if leg.kind != "rtl":
                highest = max(highest, float(pts[:, 2].max()))
                deepest = max(deepest, float(-pts[:, 2].min()))
            if not fence.zones:
                continue
            clear, which = clearance_m(fence, plan.home, pts[:, :2])
            k = int(np.argmin(clear))
            if best is None or clear[k] < best[0]:
                best = (float(clear[k]), float(pts[k, 0]), float(pts[k, 1]), leg.phase,
                        leg.item, int(which[k]))
    if best is None:
        return FenceApproach(None, 0.0, 0.0, 0, 0, "", highest, deepest)
    least, n, e, phase, item, zone = best
    return FenceApproach(least, n, e, phase, item, format_path(zone_path(fence,
                                                                         fence.zones[zone])),
                         highest, deepest)


def _g(x: float) -> str:
    return f"{x:g}"


def describe_fence(fence: Fence) -> str:
    """"1 inclusion polygon (5 points), max alt 8 m, max depth 2.8 m, action 1 (RTL or
    LAND; in water: surface), margin 1 m"."""
    parts = []
    for inclusion in (True, False):
        kind = "inclusion" if inclusion else "exclusion"
        polys = [p for p in fence.polygons if p.inclusion is inclusion]
        circles = [c for c in fence.circles if c.inclusion is inclusion]
        if polys:
            points = ", ".join(str(len(p.points)) for p in polys)
            parts.append(f"{len(polys)} {kind} polygon{'s' if len(polys) > 1 else ''} "
                         f"({points} points)")
        if circles:
            radii = ", ".join(_g(c.radius_m) for c in circles)
            parts.append(f"{len(circles)} {kind} circle{'s' if len(circles) > 1 else ''} "
                         f"(radius {radii} m)")
    if fence.max_alt_m is not None:
        parts.append(f"max alt {_g(fence.max_alt_m)} m")
    if fence.max_depth_m is not None:
        parts.append(f"max depth {_g(fence.max_depth_m)} m")
    water = "nothing" if fence.action == FenceAction.REPORT_ONLY else "surface"
    parts.append(f"action {fence.action} ({ACTION_NAMES.get(fence.action, '?')}; in water: "
                 f"{water})")
    parts.append(f"margin {_g(fence.margin_m)} m")
    return ", ".join(parts)


def summary_lines(plan: Plan, est: PlanEstimate | None,
                  near: FenceApproach | None = None) -> list[str]:
    """The fence and rally lines ``python -m missions validate`` and ``amphib-gcs check``
    print (none for a plan without either); ``near``: ``approach(plan, est)`` if already
    computed."""
    lines = []
    fence = plan.fence
    if fence is not None:
        line = f"fence: {describe_fence(fence)}"
        if near is None and est is not None:
            near = approach(plan, est)
        if near is not None:
            if near.clearance_m is not None:
                side = "inside" if near.clearance_m >= 0 else "OUTSIDE"
                line += (f"; closest approach {abs(near.clearance_m):.1f} m {side} "
                         f"{near.zone}'s edge at N {near.north_m:.1f} E {near.east_m:.1f}, "
                         f"on the way to phases[{near.phase}].items[{near.item}]")
            if fence.max_alt_m is not None:
                line += f"; highest {near.highest_m:.1f} m of {_g(fence.max_alt_m)} m"
            if fence.max_depth_m is not None:
                line += f"; deepest {near.deepest_m:.1f} m of {_g(fence.max_depth_m)} m"
        lines.append(line)
    if plan.rally:
        spots = "; ".join(_rally_words(plan.home, r) for r in plan.rally)
        count = len(plan.rally)
        lines.append(f"rally: {count} point{'s' if count > 1 else ''}: {spots}")
    return lines


def _rally_words(home: Home, point: RallyPoint) -> str:
    n, e = resolve(home, point.position)
    where = (f"N {n:.1f} E {e:.1f}" if isinstance(point.position, NE)
             else f"{point.position.lat_deg:.7f}, {point.position.lon_deg:.7f} "
                  f"(N {n:.1f} E {e:.1f})")
    return f"{where} at {_g(point.alt_m)} m"
