"""QGroundControl ``.plan`` files (JSON): one mission, so one phase.

Written as QGroundControl writes them, so it opens them: ``fileType`` "Plan", ``version`` 1,
``groundStation``; ``mission`` with ``version`` 2, ``firmwareType`` 3 (ArduPilot),
``vehicleType`` 2 (quadrotor), ``cruiseSpeed``, ``hoverSpeed``, ``globalPlanAltitudeMode``
1 (relative), ``plannedHomePosition`` [lat, lon, alt AMSL] and ``items``: every item after
home as a ``SimpleItem`` with ``autoContinue``, ``command``, ``doJumpId`` (its seq),
``frame`` (relative altitude as 3, as QGroundControl writes it), ``params`` (7 numbers,
latitude and longitude in degrees, NaN as null) and, for items with a position,
``AltitudeMode`` 1, ``Altitude`` and ``AMSLAltAboveTerrain`` null; ``geoFence`` (version 2)
with the plan's fence zones, as QGroundControl's GeoFenceController saves them: ``polygons``,
each ``{inclusion, polygon: [[lat, lon], ...], version: 1}``, and ``circles``, each
``{circle: {center: [lat, lon], radius}, inclusion, version: 1}``; and ``rallyPoints``
(version 2) with ``points`` ``[[lat, lon, alt], ...]``, the altitude relative to home.

Read: the same, leniently where QGroundControl is (a missing ``doJumpId``, null params as
NaN, the old ``coordinate`` key, a circle without its ``version``, rally points in the newer
version 3 form ``{coordinate, frame}``); a ``ComplexItem`` (survey, corridor) has no
equivalent here and is refused with the advice to convert it to simple items first. The
fence's ceiling, floor, action and margin have no place in a .plan: written, they are
dropped; read, the fence has none of the first two and ArduCopter's default action and
margin. A fence ``breachReturn`` point (ArduPlane's; ArduCopter does not use it) is ignored.
Data QGroundControl itself ignores (geoFence or rallyPoints version 1) is refused rather than
dropped, as is a home-centred circle (ArduCopter's is the FENCE_RADIUS parameter).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, TypeGuard

import numpy as np

from missions.commands import xy_scale
from missions.errors import Issue, PathKey, PlanError, Severity
from missions.limits import brief, json_too_deep, too_big, too_deep
from missions.model import (
    Fence,
    FenceCircle,
    FencePolygon,
    LatLon,
    Position,
    RallyPoint,
    to_latlon,
)
from missions.wpl import file_frame, memory_frame
from protocols.base import mavlink as mav
from protocols.mission import MissionItem
from world.geo import Home, HomeError

__all__ = ["QgcPlanFile", "dumps_qgc_plan", "loads_qgc_document", "loads_qgc_plan"]

GEOFENCE_VERSION = 2  # GeoFenceController's
FENCE_SHAPE_VERSION = 1  # QGCFencePolygon's and the circles'
RALLY_VERSION = 2  # RallyPointController's [lat, lon, alt] form (version 3 is read too)

FIRMWARE_ARDUPILOT = mav.MAV_AUTOPILOT_ARDUPILOTMEGA  # 3
VEHICLE_QUADROTOR = mav.MAV_TYPE_QUADROTOR  # 2
ALTITUDE_MODE_RELATIVE = 1  # QGroundControlQmlGlobal::AltitudeModeRelative

_POSITIONAL = {mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_NAV_LOITER_TIME,
               mav.MAV_CMD_NAV_LAND, mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_NAV_LOITER_TURNS,
               mav.MAV_CMD_NAV_SPLINE_WAYPOINT, mav.MAV_CMD_NAV_LOITER_TO_ALT}


def _json_num(value: float) -> float | None:
    """A float32 value as JSON: its shortest decimal form; NaN as null (QGroundControl)."""
    if math.isnan(value):
        return None
    return float(repr_f32(value))


def repr_f32(value: float) -> str:
    return np.format_float_positional(np.float32(value), unique=True, trim="0")


def _latlon_json(home: Home | None, position: Position) -> list[float]:
    if isinstance(position, LatLon):
        return [position.lat_deg, position.lon_deg]
    if home is None:
        raise ValueError("north/east positions need the plan's home to be written as latitude "
                         "and longitude")
    lat, lon = to_latlon(home, position)
    return [round(lat * 1e7) / 1e7, round(lon * 1e7) / 1e7]  # degE7, as the vehicle keeps it


def _geofence_json(fence: Fence | None, home: Home | None) -> dict[str, Any]:
    polygons = [{"inclusion": p.inclusion, "polygon": [_latlon_json(home, q) for q in p.points],
                 "version": FENCE_SHAPE_VERSION} for p in (fence.polygons if fence else ())]
    circles = [{"circle": {"center": _latlon_json(home, c.center), "radius": c.radius_m},
                "inclusion": c.inclusion, "version": FENCE_SHAPE_VERSION}
               for c in (fence.circles if fence else ())]
    return {"circles": circles, "polygons": polygons, "version": GEOFENCE_VERSION}


def dumps_qgc_plan(items: Sequence[MissionItem], *, cruise_speed_m_s: float = 3.0,
                   hover_speed_m_s: float = 3.0, fence: Fence | None = None,
                   rally: Sequence[RallyPoint] = (), home: Home | None = None) -> str:
    """``items`` (seq 0 = home) as a QGroundControl .plan file, with the plan's ``fence``
    zones and ``rally`` points (``home``: the plan's, to place north/east positions; by
    default item 0's)."""
    if not items:
        raise ValueError("a mission needs at least item 0, home")
    if home is None and (fence is not None or rally):
        home = Home(items[0].x / 1e7, items[0].y / 1e7, items[0].z)
    rally_json = [[*_latlon_json(home, r.position), r.alt_m] for r in rally]
    home_item = items[0]
    out_items: list[dict[str, Any]] = []
    for it in items[1:]:
        entry: dict[str, Any] = {
            "autoContinue": bool(it.autocontinue),
            "command": it.command,
            "doJumpId": it.seq,
            "frame": file_frame(it.frame),
            "params": [_json_num(it.param1), _json_num(it.param2), _json_num(it.param3),
                       _json_num(it.param4), it.x / xy_scale(it.frame),
                       it.y / xy_scale(it.frame), _json_num(it.z)],
            "type": "SimpleItem",
        }
        if it.command in _POSITIONAL:
            entry["AMSLAltAboveTerrain"] = None
            entry["Altitude"] = _json_num(it.z)
            entry["AltitudeMode"] = ALTITUDE_MODE_RELATIVE
        out_items.append(dict(sorted(entry.items())))
    doc = {
        "fileType": "Plan",
        "geoFence": _geofence_json(fence, home),
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": cruise_speed_m_s,
            "firmwareType": FIRMWARE_ARDUPILOT,
            "globalPlanAltitudeMode": ALTITUDE_MODE_RELATIVE,
            "hoverSpeed": hover_speed_m_s,
            "items": out_items,
            "plannedHomePosition": [home_item.x / 1e7, home_item.y / 1e7,
                                    _json_num(home_item.z)],
            "vehicleType": VEHICLE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": rally_json, "version": RALLY_VERSION},
        "version": 1,
    }
    return json.dumps(doc, indent=4, allow_nan=False) + "\n"


def _number(value: Any) -> float | None:
    if isinstance(value, bool):
        return None
    if value is None:
        return math.nan
    if isinstance(value, int | float):
        return float(value)
    return None


@dataclass(frozen=True)
class QgcPlanFile:
    """What a .plan file holds: the mission (home as item 0), the fence (None: no zones) and
    the rally points."""

    items: tuple[MissionItem, ...]
    fence: Fence | None
    rally: tuple[RallyPoint, ...]
    warnings: tuple[Issue, ...] = ()


def loads_qgc_plan(text: str, source: str | None = None) -> tuple[MissionItem, ...]:
    """The mission of a .plan file, home (``plannedHomePosition``) as item 0. Raises
    PlanError listing every problem (the fence's and rally points' too), each located by its
    JSON path."""
    return loads_qgc_document(text, source).items


def loads_qgc_document(text: str, source: str | None = None, *,
                       local: bool = False) -> QgcPlanFile:
    """The mission, fence and rally points of a .plan file. ``local``: fence and rally
    positions as north/east metres from home (rounded as ``translate.local_position``
    does) instead of latitude/longitude. Raises PlanError listing every problem, each located
    by its JSON path."""
    big = too_big(len(text.encode("utf-8", "surrogatepass")), source)
    if big is not None:
        raise big
    deep = json_too_deep(text)  # json recurses on nesting: refuse a deep file before it does
    if deep is not None:
        raise too_deep(deep[0], deep[1], source)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanError([Issue(f"not valid JSON: {exc.msg}", line=exc.lineno,
                               source=source)]) from None
    except (ValueError, RecursionError):  # an integer past Python's 4300 digits
        raise PlanError([Issue("not readable JSON: a number too long to convert",
                               source=source)]) from None
    problems: list[Issue] = []

    def bad(path: PathKey, message: str) -> None:
        problems.append(Issue(message, path, source=source))

    if not isinstance(doc, dict):
        raise PlanError([Issue("a .plan file is a JSON object", source=source)])
    if doc.get("fileType") == "Mission":
        raise PlanError([Issue("a QGroundControl 3 .mission file (fileType 'Mission'), the "
                               "format before .plan: open it in QGroundControl and save it as a "
                               ".plan", ("fileType",), source=source)])
    if doc.get("fileType") != "Plan":
        bad(("fileType",), f"fileType is {brief(doc.get('fileType'))}, expected 'Plan' (this is "
                           "not a QGroundControl plan)")
    if doc.get("version") != 1:
        bad(("version",), f"version {brief(doc.get('version'))} is not supported (expected 1)")
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        bad(("mission",), "missing the 'mission' object")
        raise PlanError(problems)
    if mission.get("version") != 2:
        bad(("mission", "version"), f"mission.version {brief(mission.get('version'))} is not "
                                    "supported (expected 2)")
    home = mission.get("plannedHomePosition")
    home_ok = (isinstance(home, list) and len(home) == 3
               and all(isinstance(v, int | float) and not isinstance(v, bool)
                       and math.isfinite(v) for v in home))
    if not home_ok:
        bad(("mission", "plannedHomePosition"), f"plannedHomePosition must be [lat, lon, alt] "
                                                f"numbers, got {brief(home)}")
    raw_items = mission.get("items")
    if not isinstance(raw_items, list):
        bad(("mission", "items"), "mission.items must be an array")
        raw_items = []
    items: list[MissionItem] = []
    if home_ok:
        assert isinstance(home, list)
        if not (-90 <= home[0] <= 90 and -180 <= home[1] <= 180):
            bad(("mission", "plannedHomePosition"), f"home latitude {home[0]}, longitude "
                                                    f"{home[1]} is out of range")
        else:
            items.append(MissionItem(seq=0, frame=mav.MAV_FRAME_GLOBAL,
                                     command=mav.MAV_CMD_NAV_WAYPOINT, x=round(home[0] * 1e7),
                                     y=round(home[1] * 1e7), z=float(home[2])))
    warnings: list[Issue] = []
    jump_ids: dict[int, int] = {}  # doJumpId -> seq
    ids_complete = True
    jumps: list[tuple[int, PathKey]] = []
    for k, raw in enumerate(raw_items):
        path: PathKey = ("mission", "items", k)
        item = _simple_item(raw, len(items), path, bad)
        if item is not None:
            jump_id = raw.get("doJumpId")
            if isinstance(jump_id, int) and not isinstance(jump_id, bool):
                jump_ids.setdefault(jump_id, item.seq)
            else:
                ids_complete = False
            if item.command == mav.MAV_CMD_DO_JUMP:
                jumps.append((len(items), path))
            items.append(item)
    if ids_complete and home_ok:
        # QGroundControl's DO_JUMP names its target by doJumpId, and loading makes that the
        # target's seq (MissionController); a file without doJumpIds gives seqs already
        for at, path in jumps:
            item = items[at]
            target = item.param1
            whole = math.isfinite(target) and target == int(target)
            seq = 0 if whole and target == 0 else jump_ids.get(int(target)) if whole else None
            if seq is None:
                warnings.append(Issue(f"this DO_JUMP goes to doJumpId {target:g}, which no "
                                      "item has (QGroundControl refuses the file): kept as the "
                                      f"seq {target:g}", (*path, "params"), source=source,
                                      severity=Severity.WARNING))
                continue
            items[at] = replace(item, param1=float(seq))
    plan_home = None
    if items:
        try:
            plan_home = Home(items[0].x / 1e7, items[0].y / 1e7, items[0].z)
        except HomeError:
            plan_home = None
    place = _placer(plan_home, local)
    fence = _geofence(doc.get("geoFence"), place, bad)
    rally = _rally_points(doc.get("rallyPoints"), place, plan_home, bad)
    if problems:
        raise PlanError(problems)
    return QgcPlanFile(tuple(items), fence, rally, tuple(warnings))


Placer = Callable[[float, float], Position]


def _placer(home: Home | None, local: bool) -> Placer:
    def place(lat: float, lon: float) -> Position:
        if local and home is not None:
            from missions.translate import local_position

            return local_position(home, round(lat * 1e7), round(lon * 1e7))
        return LatLon(lat, lon)
    return place


def _is_num(value: Any) -> TypeGuard[float]:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(
        value)


def _latlon(raw: Any, path: PathKey, bad: Any, place: Placer, *,
            with_alt: bool = False) -> tuple[Position, float] | None:
    """A [lat, lon] (or [lat, lon, alt]) array, as QGroundControl's JsonHelper writes it."""
    if not (isinstance(raw, list) and len(raw) in ((3,) if with_alt else (2, 3))
            and all(_is_num(v) for v in raw)):
        what = "[lat, lon, alt]" if with_alt else "[lat, lon]"
        bad(path, f"a point must be {what} numbers, got {brief(raw)}")
        return None
    lat, lon = float(raw[0]), float(raw[1])
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        bad(path, f"latitude {lat:g}, longitude {lon:g} is out of range (-90..90, -180..180 "
                  "degrees)")
        return None
    return place(lat, lon), float(raw[2]) if with_alt else 0.0


def _version(obj: dict[str, Any], path: PathKey, bad: Any, want: int, what: str,
             ignored_by_qgc: bool = False) -> bool:
    version = obj.get("version")
    if version == want:
        return True
    if ignored_by_qgc and version in (None, 1):
        bad((*path, "version"), f"{what} version {brief(version)} is the old format, which "
                                "QGroundControl itself ignores: open and save the plan in a "
                                "current QGroundControl (it is refused here rather than "
                                "silently dropped)")
    else:
        bad((*path, "version"), f"{what} version {brief(version)} is not supported (expected "
                                f"{want})")
    return False


def _geofence(raw: Any, place: Placer, bad: Any) -> Fence | None:
    if raw is None:
        return None
    path: PathKey = ("geoFence",)
    if not isinstance(raw, dict):
        bad(path, "geoFence must be a JSON object")
        return None
    if raw.get("version") in (None, 1) and not any(raw.get(k) for k in (
            "polygon", "polygons", "circles", "circle")):
        return None  # an old, empty geoFence: nothing to drop
    if not _version(raw, path, bad, GEOFENCE_VERSION, "geoFence", ignored_by_qgc=True):
        return None
    polygons = [p for k, entry in enumerate(_array(raw, "polygons", path, bad))
                if (p := _fence_polygon(entry, (*path, "polygons", k), bad, place)) is not None]
    circles = [c for k, entry in enumerate(_array(raw, "circles", path, bad))
               if (c := _fence_circle(entry, (*path, "circles", k), bad, place)) is not None]
    if not polygons and not circles:
        return None
    return Fence(tuple(polygons), tuple(circles))


def _array(obj: dict[str, Any], key: str, path: PathKey, bad: Any) -> list[Any]:
    value = obj.get(key, [])
    if not isinstance(value, list):
        bad((*path, key), f"{key} must be an array, got {brief(value)}")
        return []
    return value


def _inclusion(entry: dict[str, Any], path: PathKey, bad: Any) -> bool | None:
    value = entry.get("inclusion")
    if not isinstance(value, bool):
        bad((*path, "inclusion"), f"inclusion must be true or false, got {brief(value)}")
        return None
    return value


def _fence_polygon(entry: Any, path: PathKey, bad: Any, place: Placer) -> FencePolygon | None:
    if not isinstance(entry, dict):
        bad(path, "a fence polygon must be a JSON object")
        return None
    if not _version(entry, path, bad, FENCE_SHAPE_VERSION, "fence polygon"):
        return None
    inclusion = _inclusion(entry, path, bad)
    raw = entry.get("polygon")
    if not isinstance(raw, list):
        bad((*path, "polygon"), f"polygon must be an array of [lat, lon] points, got {brief(raw)}")
        return None
    points = [_latlon(p, (*path, "polygon", v), bad, place) for v, p in enumerate(raw)]
    if inclusion is None or None in points:
        return None
    return FencePolygon(inclusion, tuple(p[0] for p in points if p is not None))


def _fence_circle(entry: Any, path: PathKey, bad: Any, place: Placer) -> FenceCircle | None:
    if not isinstance(entry, dict):
        bad(path, "a fence circle must be a JSON object")
        return None
    if entry.get("homeCentered") is True or entry.get("version") == 2:
        bad(path, "a home-centred circle has no plan equivalent (ArduCopter's is the "
                  "FENCE_RADIUS parameter): use a circle about a fixed centre")
        return None
    if "version" in entry and not _version(entry, path, bad, FENCE_SHAPE_VERSION,
                                           "fence circle"):
        return None
    inclusion = _inclusion(entry, path, bad)
    circle = entry.get("circle")
    if not isinstance(circle, dict):
        bad((*path, "circle"), f"circle must be an object with center and radius, got "
                               f"{brief(circle)}")
        return None
    center = _latlon(circle.get("center"), (*path, "circle", "center"), bad, place)
    radius = circle.get("radius")
    if not _is_num(radius):
        bad((*path, "circle", "radius"), f"radius must be a number of metres, got {brief(radius)}")
        return None
    if inclusion is None or center is None:
        return None
    return FenceCircle(inclusion, center[0], float(radius))


def _rally_points(raw: Any, place: Placer, home: Home | None,
                  bad: Any) -> tuple[RallyPoint, ...]:
    if raw is None:
        return ()
    path: PathKey = ("rallyPoints",)
    if not isinstance(raw, dict):
        bad(path, "rallyPoints must be a JSON object")
        return ()
    version = raw.get("version")
    if version in (None, 1) and not raw.get("points"):
        return ()  # an old, empty rallyPoints: nothing to drop
    if version != 3 and not _version(raw, path, bad, RALLY_VERSION, "rallyPoints",
                                     ignored_by_qgc=True):
        return ()
    points = raw.get("points", [])
    if not isinstance(points, list):
        bad((*path, "points"), "rallyPoints.points must be an array")
        return ()
    out = []
    for k, entry in enumerate(points):
        where: PathKey = (*path, "points", k)
        alt_offset = 0.0
        if version == 3:  # {coordinate: [lat, lon, alt], frame}
            frame = entry.get("frame") if isinstance(entry, dict) else None
            if frame == mav.MAV_FRAME_GLOBAL and home is not None:
                alt_offset = home.alt_m  # above mean sea level: make it relative to home
            elif frame != mav.MAV_FRAME_GLOBAL_RELATIVE_ALT:
                bad((*where, "frame"), f"a rally point in frame {brief(frame)}: only 3 (relative "
                                       "to home) and 0 (above mean sea level) have a plan "
                                       "equivalent (the vehicle has no terrain database)")
                continue
            entry = entry.get("coordinate")
            where = (*where, "coordinate")
        point = _latlon(entry, where, bad, place, with_alt=True)
        if point is not None:
            out.append(RallyPoint(point[0], point[1] - alt_offset))
    return tuple(out)


def _deg_e7(deg: float, scale: float = 1e7) -> int | None:
    """Degrees as MISSION_ITEM_INT's degE7 (metres·1e4 in a local frame): NaN (null) as 0,
    "here"; None if int32 cannot hold it (±214.7°)."""
    if math.isnan(deg):
        return 0
    if not abs(deg * scale) <= 2_140_000_000:  # inf included
        return None
    return round(deg * scale)


def _simple_item(raw: Any, seq: int, path: PathKey, bad: Any) -> MissionItem | None:
    if not isinstance(raw, dict):
        bad(path, "an item must be a JSON object")
        return None
    kind = raw.get("type")
    if kind == "ComplexItem":
        bad(path, f"a ComplexItem ({raw.get('complexItemType', '?')}) has no equivalent here: "
                  "in QGroundControl, convert it to simple items first")
        return None
    if kind != "SimpleItem":
        bad(path, f"item type {brief(kind)} is not 'SimpleItem'")
        return None
    ok = True
    for key in ("command", "frame"):
        if not isinstance(raw.get(key), int) or isinstance(raw.get(key), bool):
            bad((*path, key), f"{key} must be a whole number, got {brief(raw.get(key))}")
            ok = False
    if not isinstance(raw.get("autoContinue"), bool):
        bad((*path, "autoContinue"), f"autoContinue must be true or false, got "
                                     f"{brief(raw.get('autoContinue'))}")
        ok = False
    params = raw.get("params")
    if isinstance(params, list) and len(params) == 4 and isinstance(raw.get("coordinate"),
                                                                    list):
        params = params + list(raw["coordinate"])  # QGC's older layout
    values = [_number(v) for v in params] if isinstance(params, list) else []
    if len(values) != 7 or any(v is None for v in values):
        bad((*path, "params"), f"params must be 7 numbers (or null), got {brief(params)}")
        return None
    if not ok:
        return None
    p = [float(v) for v in values if v is not None]
    if any(math.isinf(v) for v in p):
        bad((*path, "params"), f"params must be finite numbers or null, got {brief(params)}")
        return None
    frame = memory_frame(raw["frame"])
    command = raw["command"]
    lat, lon = p[4], p[5]
    if command in _POSITIONAL and xy_scale(frame) == 1e7:  # (a local frame's are metres)
        if not (math.isfinite(lat) and math.isfinite(lon)):
            bad((*path, "params"), f"latitude {lat}, longitude {lon}: a position must be "
                                   "finite numbers")
            return None
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            bad((*path, "params"), f"latitude {lat:g}, longitude {lon:g} is out of range "
                                   "(-90..90, -180..180 degrees)")
            return None
    # degrees to degE7 (NaN: 0, "here"); a command without a position may still carry any
    # number there, and one past int32 has no MISSION_ITEM_INT form
    x, y = _deg_e7(lat, xy_scale(frame)), _deg_e7(lon, xy_scale(frame))
    if x is None or y is None:
        bad((*path, "params"), f"latitude {lat:g}, longitude {lon:g}: no MISSION_ITEM_INT "
                               "holds them (degrees·1e7 in 32 bits)")
        return None
    try:
        return MissionItem(seq=seq, frame=frame, command=command,
                           autocontinue=int(raw["autoContinue"]), param1=p[0], param2=p[1],
                           param3=p[2], param4=p[3], x=x, y=y, z=p[6])
    except ValueError as exc:
        bad(path, str(exc))
        return None
