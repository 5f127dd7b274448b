"""The TOML plan format: read (``tomllib``) into a ``Plan``, and write a ``Plan`` back.

Reading is in two passes. ``parse_document`` turns the parsed dict into a Plan, checking the
form: known keys, types, units, required keys, finite numbers. ``missions.check`` then checks
the meaning (media, depths, water, batteries, range). Every problem of both passes is
collected; the loader raises one PlanError with all of them or returns the plan. The second
pass runs only if the first found no errors, since a plan with a dropped item would produce
knock-on complaints (a missing land item makes the next phase "not preceded by a landing").

Line numbers come from ``missions.tomlscan`` (tomllib reports none): each problem is located
by its path in the document, and the scan maps paths to lines.

Writing produces the canonical form: units in key names, items as one inline table per line.
Comments are not kept (tomllib drops them); the ready plans are written by hand.
"""

from __future__ import annotations

import datetime as dt
import difflib
import enum
import math
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from typing import Any, Final, TypedDict

from missions.check import Report, check
from missions.errors import Issue, PathKey, PlanError, Severity
from missions.limits import MAX_NESTING, MISSION_MAX_ITEMS, brief, too_big, too_deep
from missions.model import (
    DEFAULT_AERIAL_MAH,
    DEFAULT_AQUATIC_MAH,
    DEFAULT_FENCE_ACTION,
    DEFAULT_FENCE_MARGIN_M,
    DEFAULT_MAX_DEPTH_M,
    FORMAT_VERSION,
    MAX_OFFSET_M,
    NE,
    Antenna,
    Band,
    ChangeSpeed,
    Command,
    Constraints,
    Delay,
    Dive,
    Domain,
    Fence,
    FenceCircle,
    FencePolygon,
    Item,
    Jump,
    Land,
    LatLon,
    Loiter,
    Metadata,
    Phase,
    Plan,
    Position,
    RallyPoint,
    ReturnToLaunch,
    Speeds,
    StartMedium,
    Surface,
    Takeoff,
    Vehicle,
    Waypoint,
    World,
    item_type_name,
    to_latlon,
)
from missions.tomlscan import line_for, scan
from missions.units import UNITS, QuantityError, parse_quantity, split_unit_key
from world.fluids import FLUIDS
from world.geo import DEFAULT_HOME, Home, HomeError

__all__ = ["WORLD_PRESETS", "dumps_toml", "loads_toml", "parse_document"]

WORLD_PRESETS = ("river", "open_water", "dry_land")


class _MissingType(enum.Enum):
    """A value present but unusable (its problem already recorded): unlike None, "absent"."""

    MISSING = enum.auto()


_Missing: Final = _MissingType.MISSING


class _Range(TypedDict, total=False):
    """The bounds ``_Table.quantity`` takes, kept apart for the items that share them."""

    lo: float
    hi: float
    why: str


class _Reader:
    """Collects the problems of one document."""

    def __init__(self) -> None:
        self.issues: list[Issue] = []

    def error(self, path: PathKey, key: str | None, message: str) -> None:
        self.issues.append(Issue(message, path, key))

    def warn(self, path: PathKey, key: str | None, message: str) -> None:
        self.issues.append(Issue(message, path, key, severity=Severity.WARNING))


class _Table:
    """One table of the document, read key by key; ``finish`` reports the keys nobody read."""

    def __init__(self, reader: _Reader, data: Mapping[str, Any], path: PathKey) -> None:
        self.r = reader
        self.data = data
        self.path = path
        self.known: set[str] = set()
        self.bases: dict[str, str] = {}  # quantity base name -> its unit suffix

    def error(self, key: str | None, message: str) -> None:
        self.r.error(self.path, key, message)

    def has(self, *keys: str) -> bool:
        return any(k in self.data for k in keys)

    def text(self, key: str, *, required: bool = False, default: str = "",
             choices: Sequence[str] | None = None) -> str | None:
        self.known.add(key)
        if key not in self.data:
            if required:
                self.error(None, f"missing {brief(key)}" + (f" (one of {_names(choices)})"
                                                        if choices else ""))
                return None
            return default
        value = self.data[key]
        if isinstance(value, dt.date | dt.datetime | dt.time) and choices is None:
            return value.isoformat()
        if not isinstance(value, str):
            self.error(key, f"{key} must be a string, got {_kind(value)}")
            return None
        if choices is not None and value not in choices:
            close = difflib.get_close_matches(value, choices, n=1)
            hint = f" (did you mean {brief(close[0])}?)" if close else ""
            self.error(key, f"{key} = {brief(value)} is not one of {_names(choices)}{hint}")
            return None
        return value

    def integer(self, key: str, lo: int, hi: int, *, default: int | None = None,
                required: bool = False, why: str = "") -> int | None:
        self.known.add(key)
        if key not in self.data:
            if required:
                self.error(None, f"missing {brief(key)}")
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int):
            self.error(key, f"{key} must be a whole number, got {_kind(value)}")
            return None
        if not lo <= value <= hi:
            self.error(key, f"{key} = {value} is out of range: must be within {lo}..{hi}"
                       + (f" ({why})" if why else ""))
            return None
        return value

    def boolean(self, key: str, default: bool | None) -> bool | None:
        self.known.add(key)
        if key not in self.data:
            return default
        value = self.data[key]
        if not isinstance(value, bool):
            self.error(key, f"{key} must be true or false, got {_kind(value)}")
            return None
        return value

    def quantity(self, base: str, suffix: str, *, required: bool = False,
                 default: float | None = None, lo: float | None = None,
                 hi: float | None = None, lo_open: bool = False, why: str = "") -> Any:
        """The quantity ``base`` in unit ``suffix``: from ``base_suffix = number`` or
        ``base = "number unit"``. Returns the value, ``default`` if absent, or _Missing if
        present but unusable (the problem is recorded)."""
        unit = UNITS[suffix]
        key = f"{base}_{suffix}"
        self.known.update((key, base))
        self.bases[base] = suffix
        in_key, in_value = key in self.data, base in self.data
        if in_key and in_value:
            self.error(base, f"{key} and {base} both given: give one")
            return _Missing
        if not (in_key or in_value):
            # (only a required key looks for a foreign unit: this runs for every absent
            # quantity of every item, and the scan over the table's keys is what cost)
            if required and not any(split_unit_key(k)[0] == base for k in self.data):
                # a foreign unit (alt_ft) is reported by finish
                self.error(None, f"missing {brief(key)} ({unit.kind} in {unit.symbol})")
                return _Missing
            return default
        name = key if in_key else base
        try:
            value = parse_quantity(self.data[name], unit, unit_in_key=in_key)
        except QuantityError as exc:
            self.error(name, f"{name}: {exc}")
            return _Missing
        bad_lo = lo is not None and (value <= lo if lo_open else value < lo)
        bad_hi = hi is not None and value > hi
        if bad_lo or bad_hi:
            if lo is not None and hi is not None:
                bound = f"must be within {_g(lo)}..{_g(hi)} {unit.symbol}"
                if lo_open:
                    bound = f"must be above {_g(lo)} and at most {_g(hi)} {unit.symbol}"
            elif lo is not None:
                bound = f"must be {'above' if lo_open else 'at least'} {_g(lo)} {unit.symbol}"
            else:
                bound = f"must be at most {_g(hi or 0.0)} {unit.symbol}"
            self.error(name, f"{name} = {_g(value)} {unit.symbol} is out of range: {bound}"
                       + (f" ({why})" if why else ""))
            return _Missing
        return value

    def position(self, *, required: bool) -> Any:
        """A position from north_m/east_m or lat_deg/lon_deg; None if absent and optional,
        _Missing if unusable."""
        ne = [self.has(f"{b}_m", b) for b in ("north", "east")]
        ll = [self.has(f"{b}_deg", b) for b in ("lat", "lon")]
        lim: _Range = dict(lo=-MAX_OFFSET_M, hi=MAX_OFFSET_M,
                           why="positions are metres from home, and the local frame is only "
                               "good within about 10 km")
        north = self.quantity("north", "m", **lim)
        east = self.quantity("east", "m", **lim)
        lat = self.quantity("lat", "deg", lo=-90.0, hi=90.0, why="latitude")
        lon = self.quantity("lon", "deg", lo=-180.0, hi=180.0, why="longitude")
        if any(ne) and any(ll):
            self.error(None, "give the position either as north_m/east_m or as "
                             "lat_deg/lon_deg, not both")
            return _Missing
        if any(ne) or any(ll):
            pair, names = (ne, ("north_m", "east_m")) if any(ne) else (ll, ("lat_deg",
                                                                              "lon_deg"))
            if not all(pair):
                missing = names[pair.index(False)]
                self.error(None, f"{names[pair.index(True)]} without {missing}: a position "
                                 "needs both")
                return _Missing
            if any(v is _Missing for v in ((north, east) if any(ne) else (lat, lon))):
                return _Missing
            return NE(north, east) if any(ne) else LatLon(lat, lon)
        if required:
            self.error(None, "missing the position: give north_m and east_m (metres from "
                             "home) or lat_deg and lon_deg")
            return _Missing
        return None

    def subtable(self, key: str, *, required: bool = False) -> _Table | None:
        self.known.add(key)
        if key not in self.data:
            if required:
                self.error(None, f"missing the [{_dotted(self.path, key)}] table")
            return None
        value = self.data[key]
        if not isinstance(value, dict):
            self.error(key, f"{key} must be a table, got {_kind(value)}")
            return None
        return _Table(self.r, value, (*self.path, key))

    def tables(self, key: str, *, required: bool = False) -> list[_Table] | None:
        """An array of tables (``[[key]]`` or ``key = [{...}, ...]``)."""
        self.known.add(key)
        if key not in self.data:
            if required:
                self.error(None, f"missing {brief(key)}")
            return [] if not required else None
        value = self.data[key]
        if not isinstance(value, list):
            self.error(key, f"{key} must be an array of tables, got {_kind(value)}")
            return None
        out: list[_Table] = []
        ok = True
        for i, element in enumerate(value):
            if not isinstance(element, dict):
                self.r.error((*self.path, key, i), None,
                             f"must be a table ({{ type = ... }}), got {_kind(element)}")
                ok = False
                continue
            out.append(_Table(self.r, element, (*self.path, key, i)))
        return out if ok else None

    def finish(self) -> None:
        for key in self.data:
            if key in self.known:
                continue
            base, suffix = split_unit_key(key)
            if suffix is not None and base in self.bases:
                right = UNITS[self.bases[base]]
                self.error(key, f"{key}: '{suffix}' is not a unit this format writes in a key: "
                                f"use {base}_{right.suffix} ({right.kind} in {right.symbol}), "
                                f"or {base} = \"<number> <unit>\" to have it converted")
                continue
            close = difflib.get_close_matches(key, sorted(self.known), n=1, cutoff=0.6)
            hint = f" (did you mean {brief(close[0])}?)" if close else ""
            where = _dotted(self.path, "") or "the top level"
            self.error(key, f"unknown key {brief(key)} in {where}{hint}: the format has no such "
                            "key, and ignoring it could silently change the plan")


def _dotted(path: PathKey, key: str) -> str:
    parts = [p for p in path if isinstance(p, str)]
    if key:
        parts.append(key)
    return ".".join(parts)


def _names(choices: Sequence[str] | None) -> str:
    return ", ".join(repr(c) for c in choices or ())


def _kind(value: object) -> str:
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, int | float):
        return f"the number {brief(value)}"
    if isinstance(value, str):
        return f"the string {brief(value)}"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__


def _g(value: float) -> str:
    return f"{value:g}"


# -- reading ----------------------------------------------------------------------------------


def _metadata(t: _Table | None) -> Metadata | None:
    if t is None:
        return None
    version = t.integer("format_version", 1, 1_000_000, default=FORMAT_VERSION)
    if version is not None and version != FORMAT_VERSION:
        t.error("format_version", f"format_version {version} is not supported (this reader "
                                  f"knows version {FORMAT_VERSION})")
    name = t.text("name", required=True)
    if name is not None and not name.strip():
        t.error("name", "name is empty")
    meta = Metadata(
        name=name or "",
        description=t.text("description") or "",
        author=t.text("author") or "",
        created=t.text("created") or "",
        format_version=FORMAT_VERSION,
    )
    t.finish()
    return meta if name else None


def _vehicle_values(t: _Table, index: int, defaults: bool = True) -> tuple[Any, ...]:
    name = t.text("name", default="vehicle" if index == 0 else f"vehicle{index + 1}")
    if not defaults and "name" not in t.data:
        name = None
    sysid = t.integer("sysid", 1, 255, default=1 + index if defaults else None,
                      why="a MAVLink system id; 0 is broadcast")
    depth = t.quantity("max_depth", "m", default=DEFAULT_MAX_DEPTH_M if defaults else None,
                       lo=0.0, hi=100.0, lo_open=True, why="AQUA_DEPTH_MAX accepts up to 100 m")
    aerial = t.quantity("aerial_battery", "mah", default=DEFAULT_AERIAL_MAH if defaults
                        else None, lo=0.0, hi=100_000.0, lo_open=True)
    aquatic = t.quantity("aquatic_battery", "mah", default=DEFAULT_AQUATIC_MAH if defaults
                         else None, lo=0.0, hi=100_000.0, lo_open=True)
    t.finish()
    return name, sysid, depth, aerial, aquatic


def _vehicle(t: _Table, index: int) -> Vehicle | None:
    values = _vehicle_values(t, index)
    if any(v is None or v is _Missing for v in values):
        return None
    return Vehicle(*values)


def _parse(text: str, source: str | None) -> tuple[Any, dict[str, Any]]:
    """``(scanned lines, the TOML document)``; PlanError, located where it can be, if the
    text is not TOML a plan or a vehicle file can be read from."""
    # The scan first: tomllib recurses on nesting, and a note of a thousand nested arrays
    # would exhaust the stack before it said anything.
    lines, deep = scan(text, MAX_NESTING)
    if deep is not None:
        raise too_deep(deep[0], deep[1], source)
    try:
        return lines, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = _TOML_LINE.search(str(exc))
        raise PlanError([Issue(f"not valid TOML: {exc}", line=int(m.group(1)) if m else None,
                               source=source)]) from None
    except ValueError:  # an integer past Python's 4300 digits (tomllib lets int() raise)
        raise PlanError([Issue("not readable TOML: a number too long to convert",
                               source=source)]) from None
    except RecursionError:  # nesting the scan did not follow (it stops on what it cannot)
        raise PlanError([Issue(f"arrays and tables nest too deep to read (a plan nests at "
                               f"most 4; {MAX_NESTING} are allowed)", source=source)]) from None


def loads_vehicle(text: str, source: str | None = None) -> dict[str, Any]:
    """The keys a vehicle file's ``[vehicle]`` table gives (``missions.vehicles``), read as
    a plan's are (units, ranges, unknown keys); PlanError listing every problem, each
    located by line."""
    lines, data = _parse(text, source)
    r = _Reader()
    top = _Table(r, data, ())
    table = top.subtable("vehicle", required=True)
    top.finish()
    values: tuple[Any, ...] = (None,) * 5
    if table is not None:
        values = _vehicle_values(table, 0, defaults=False)
    if any(i.is_error for i in r.issues) or _Missing in values:
        raise PlanError([_locate(i, lines, source, False) for i in r.issues])
    keys = ("name", "sysid", "max_depth_m", "aerial_battery_mah", "aquatic_battery_mah")
    return dict(zip(keys, values, strict=True))


def _home(t: _Table | None) -> Home | None:
    if t is None:
        return DEFAULT_HOME
    lat = t.quantity("lat", "deg", required=True)
    lon = t.quantity("lon", "deg", required=True)
    alt = t.quantity("alt", "m", default=0.0)
    hdg = t.quantity("heading", "deg", default=0.0)
    t.finish()
    if any(v is _Missing or v is None for v in (lat, lon, alt, hdg)):
        return None
    try:
        home = Home(lat, lon, alt, hdg)
    except HomeError as exc:
        # geo's message names the field: "home LAT: latitude 95 is out of range (...)"
        text = str(exc)
        field = text.split(":")[0].split()[-1] if ":" in text else ""
        key = {"LAT": "lat_deg", "LON": "lon_deg", "ALT": "alt_m", "HDG": "heading_deg"}.get(
            field)
        t.error(key if key in t.data else None, text.split(": ", 1)[-1])
        return None
    return home


def _start(t: _Table | None) -> tuple[StartMedium, Position | None] | None:
    if t is None:
        return StartMedium.GROUND, None
    medium = t.text("medium", default=StartMedium.GROUND.value,
                    choices=[m.value for m in StartMedium])
    pos = t.position(required=False)
    t.finish()
    if medium is None or pos is _Missing:
        return None
    return StartMedium(medium), pos


def _polygon(t: _Table) -> Any:
    keys = [k for k in ("water_polygon_ne_m", "water_polygon_deg") if k in t.data]
    t.known.update(("water_polygon_ne_m", "water_polygon_deg"))
    if not keys:
        return None
    if len(keys) == 2:
        t.error(keys[1], "give the water region once, as water_polygon_ne_m or "
                         "water_polygon_deg")
        return _Missing
    key = keys[0]
    value = t.data[key]
    if not isinstance(value, list) or len(value) < 3:
        t.error(key, f"{key} must be an array of at least 3 [a, b] pairs (the waterline's "
                     "corners, in order)")
        return _Missing
    points: list[Position] = []
    ok = True
    for i, pair in enumerate(value):
        where = (*t.path, key, i)
        if (not isinstance(pair, list) or len(pair) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool)
                           for v in pair)):
            t.r.error(where, None, f"must be a pair of numbers, got {brief(pair)}")
            ok = False
            continue
        a, b = float(pair[0]), float(pair[1])
        if not (math.isfinite(a) and math.isfinite(b)):
            t.r.error(where, None, f"{brief(pair)} is not a pair of finite numbers")
            ok = False
            continue
        if key == "water_polygon_deg":
            if not (-90.0 <= a <= 90.0 and -180.0 <= b <= 180.0):
                t.r.error(where, None, f"[{a:g}, {b:g}] is not a latitude, longitude in "
                                       "range (-90..90, -180..180 degrees)")
                ok = False
                continue
            points.append(LatLon(a, b))
        else:
            points.append(NE(a, b))
    return tuple(points) if ok else _Missing


def _world(t: _Table | None) -> World | None:
    if t is None:
        return World()
    preset = t.text("preset", default="river", choices=WORLD_PRESETS)
    fluid = t.text("fluid", default="fresh", choices=list(FLUIDS))
    polygon = _polygon(t)
    depth = t.quantity("water_depth", "m", lo=0.0, hi=11_000.0, lo_open=True,
                       why="the deepest ocean is 11 km")
    bank = t.quantity("bank_width", "m", lo=0.0, hi=10_000.0, lo_open=True)
    bridge = t.boolean("bridge", None)
    t.finish()
    if any(v is None for v in (preset, fluid)) or _Missing in (polygon, depth, bank):
        return None
    if bridge is None and "bridge" in t.data:
        return None
    return World(preset or "river", fluid or "fresh", polygon, depth, bank, bridge)


def _antenna(t: _Table, index: int) -> Antenna | None:
    name = t.text("name", default=f"antenna{index}")
    band = t.text("band", required=True, choices=[b.value for b in Band])
    pos = t.position(required=False)
    height = t.quantity("height", "m", default=1.5, lo=0.0, hi=1000.0)
    t.finish()
    if name is None or band is None or _Missing in (pos, height):
        return None
    return Antenna(name, Band(band), pos, height)


def _constraints(t: _Table | None) -> Constraints | None:
    if t is None:
        return Constraints()
    depth = t.quantity("max_depth", "m", lo=0.0, hi=11_000.0, lo_open=True)
    alt = t.quantity("max_alt", "m", lo=0.0, hi=10_000.0, lo_open=True)
    reserve = t.quantity("reserve", "pct", lo=0.0, hi=100.0,
                         why="the share of each pack to keep unused")
    t.finish()
    if _Missing in (depth, alt, reserve):
        return None
    if reserve is not None and reserve >= 100.0:
        t.error("reserve_pct", f"reserve_pct = {reserve:g} % leaves nothing to fly on: must "
                               "be below 100 %")
        return None
    return Constraints(depth, alt, reserve)


# The fence and rally points (docs/missions.md, "Geofence and rally points").
_FENCE_KINDS = ("inclusion", "exclusion")


def _point_table(t: _Table, key: str, value: Any, path: PathKey) -> Any:
    """A position written as an inline table (``{ north_m = 1, east_m = 2 }``)."""
    if not isinstance(value, dict):
        t.r.error(path, None, f"{key} must be a position table ({{ north_m = ..., east_m = ... "
                              f"}} or {{ lat_deg = ..., lon_deg = ... }}), got {_kind(value)}")
        return _Missing
    pt = _Table(t.r, value, path)
    pos = pt.position(required=True)
    pt.finish()
    return pos


def _fence_polygon(t: _Table) -> FencePolygon | None:
    kind = t.text("kind", required=True, choices=_FENCE_KINDS)
    t.known.add("points")
    value = t.data.get("points", _Missing)
    points: list[Any] = []
    if value is _Missing:
        t.error(None, "missing 'points': a polygon's corners, in order, each a position "
                      "({ north_m = ..., east_m = ... } or { lat_deg = ..., lon_deg = ... })")
    elif not isinstance(value, list) or len(value) < 3:
        count = f"{len(value)} point{'s' if len(value) != 1 else ''}" if isinstance(
            value, list) else _kind(value)
        t.error("points", f"points must be an array of at least 3 positions (the polygon's "
                          f"corners, in order), got {count}")
    else:
        points = [_point_table(t, "points[]", p, (*t.path, "points", v))
                  for v, p in enumerate(value)]
    t.finish()
    if kind is None or not points or _Missing in points:
        return None
    return FencePolygon(kind == "inclusion", tuple(points))


def _fence_circle(t: _Table) -> FenceCircle | None:
    kind = t.text("kind", required=True, choices=_FENCE_KINDS)
    t.known.add("center")
    center: Any = _Missing
    if "center" not in t.data:
        t.error(None, "missing 'center': the circle's centre, a position ({ north_m = ..., "
                      "east_m = ... } or { lat_deg = ..., lon_deg = ... })")
    else:
        center = _point_table(t, "center", t.data["center"], (*t.path, "center"))
    radius = t.quantity("radius", "m", required=True, lo=0.0, hi=2 * MAX_OFFSET_M, lo_open=True,
                        why="a circle's radius")
    t.finish()
    if kind is None or _Missing in (center, radius):
        return None
    return FenceCircle(kind == "inclusion", center, radius)


def _fence(t: _Table | None) -> Any:
    """The [fence] table: None if absent, _Missing if unusable."""
    if t is None:
        return None
    max_alt = t.quantity("max_alt", "m", lo=0.0, hi=10_000.0, lo_open=True,
                         why="the fence's ceiling above the surface")
    max_depth = t.quantity("max_depth", "m", lo=0.0, hi=11_000.0, lo_open=True,
                           why="the fence's floor below the surface")
    action = t.integer("action", 0, 5, default=DEFAULT_FENCE_ACTION,
                       why="ArduPilot's FENCE_ACTION: 0 report only, 1 RTL or LAND, 2 always "
                           "LAND, 3 SmartRTL or RTL or LAND, 4 BRAKE or LAND, 5 SmartRTL or "
                           "LAND")
    margin = t.quantity("margin", "m", default=DEFAULT_FENCE_MARGIN_M, lo=0.0, hi=1000.0,
                        why="how far inside the fence the items keep")
    polygon_tables = t.tables("polygon")
    circle_tables = t.tables("circle")
    polygons = [_fence_polygon(pt) for pt in polygon_tables or []]
    circles = [_fence_circle(ct) for ct in circle_tables or []]
    t.finish()
    if (_Missing in (max_alt, max_depth, margin) or action is None or polygon_tables is None
            or circle_tables is None or None in polygons or None in circles):
        return _Missing
    if not polygons and not circles and max_alt is None and max_depth is None:
        t.error(None, "the fence has nothing to enforce: give max_alt_m, max_depth_m, a "
                      "[[fence.polygon]] or a [[fence.circle]] (or leave [fence] out)")
        return _Missing
    return Fence(tuple(p for p in polygons if p is not None),
                 tuple(c for c in circles if c is not None), max_alt, max_depth, action,
                 margin)


def _rally(t: _Table) -> RallyPoint | None:
    pos = t.position(required=True)
    alt = t.quantity("alt", "m", required=True, lo=0.0, hi=10_000.0,
                     why="a rally point is where RTL flies, above the surface")
    t.finish()
    if _Missing in (pos, alt):
        return None
    return RallyPoint(pos, alt)


# Per item type: a function reading the item's own keys (``note`` and ``type`` are common).
_ALT: _Range = dict(lo=0.0, hi=10_000.0)
_DEPTH: _Range = dict(lo=0.0, hi=11_000.0)
_TIME: _Range = dict(lo=0.0, hi=86_400.0, why="a day at most")


def _item_takeoff(t: _Table) -> Item | _MissingType:
    alt = t.quantity("alt", "m", required=True, **_ALT)
    return _Missing if alt is _Missing else Takeoff(alt_m=alt)


def _item_waypoint(t: _Table) -> Item | _MissingType:
    pos = t.position(required=True)
    alt = t.quantity("alt", "m", **_ALT)
    depth = t.quantity("depth", "m", **_DEPTH)
    hold = t.quantity("hold", "s", default=0.0, **_TIME)
    if _Missing in (pos, alt, depth, hold):
        return _Missing
    if alt is None and depth is None:
        t.error(None, "a waypoint needs alt_m (aerial: metres above the surface) or depth_m "
                      "(aquatic: metres below it)")
        return _Missing
    if alt is not None and depth is not None:
        t.error("depth_m" if "depth_m" in t.data else "depth",
                "give alt_m or depth_m, not both: a waypoint is either above the surface or "
                "below it")
        return _Missing
    return Waypoint(position=pos, alt_m=alt, depth_m=depth, hold_s=hold)


def _item_loiter(inspect: bool) -> Callable[[_Table], Item | _MissingType]:
    def read(t: _Table) -> Item | _MissingType:
        time_s = t.quantity("time", "s", required=True, **_TIME)
        pos = t.position(required=False)
        alt = t.quantity("alt", "m", **_ALT)
        depth = t.quantity("depth", "m", **_DEPTH)
        if _Missing in (time_s, pos, alt, depth):
            return _Missing
        if alt is not None and depth is not None:
            t.error("depth_m" if "depth_m" in t.data else "depth",
                    "give alt_m or depth_m, not both")
            return _Missing
        return Loiter(time_s=time_s, position=pos, alt_m=alt, depth_m=depth, inspect=inspect)
    return read


def _item_land(t: _Table) -> Item | _MissingType:
    pos = t.position(required=False)
    return _Missing if pos is _Missing else Land(position=pos)


def _item_dive(t: _Table) -> Item | _MissingType:
    depth = t.quantity("depth", "m", required=True, lo=0.0, hi=11_000.0, lo_open=True,
                       why="a dive goes below the surface")
    pos = t.position(required=False)
    return _Missing if _Missing in (depth, pos) else Dive(depth_m=depth, position=pos)


def _item_surface(t: _Table) -> Item | _MissingType:
    pos = t.position(required=False)
    return _Missing if pos is _Missing else Surface(position=pos)


def _item_rtl(t: _Table) -> Item | _MissingType:
    return ReturnToLaunch()


def _item_speed(t: _Table) -> Item | _MissingType:
    values = {k: t.quantity(k, "m_s", lo=0.0, hi=100.0, lo_open=True)
              for k in ("speed", "up", "down")}
    if _Missing in values.values():
        return _Missing
    given = [k for k, v in values.items() if v is not None]
    if len(given) != 1:
        t.error(None, "a speed item changes exactly one speed: give one of speed_m_s "
                      "(horizontal), up_m_s or down_m_s" + (
                          f" (it has {', '.join(k + '_m_s' for k in given)}: use one item "
                          "each)" if given else ""))
        return _Missing
    return ChangeSpeed(speed_m_s=values["speed"], up_m_s=values["up"],
                       down_m_s=values["down"])


def _item_delay(t: _Table) -> Item | _MissingType:
    time_s = t.quantity("time", "s", required=True, **_TIME)
    return _Missing if time_s is _Missing else Delay(time_s=time_s)


_MISSION_FRAME = 2  # MAV_FRAME_MISSION


def _frame(t: _Table, default: int) -> Any:
    from missions.commands import frame_choices, frame_number

    t.known.add("frame")
    if "frame" not in t.data:
        return default
    raw = t.data["frame"]
    number = frame_number(raw)
    if number is None:
        close = (difflib.get_close_matches(raw.upper(), frame_choices(), n=1)
                 if isinstance(raw, str) else [])
        hint = f" (did you mean {brief(close[0])}?)" if close else ""
        t.error("frame", f"frame = {brief(raw)} is not a MAV_FRAME: give its name "
                         f"(\"GLOBAL_RELATIVE_ALT\", \"GLOBAL\", \"MISSION\") or number{hint}")
        return _Missing
    return number


def _item_jump(t: _Table) -> Item | _MissingType:
    to = t.integer("to_item", 0, MISSION_MAX_ITEMS - 1, required=True,
                   why="the index of an item of this phase, from 0")
    repeat = t.integer("repeat", -1, 0x7FFF, required=True,
                       why="how many more times: 0 or more, or -1 for ever")
    frame = _frame(t, _MISSION_FRAME)
    if to is None or repeat is None or frame is _Missing:
        return _Missing
    return Jump(to_item=to, repeat=repeat, frame=frame)


def _item_command(t: _Table) -> Item | _MissingType:
    from missions.commands import command_choices, command_number, xy_scale

    t.known.update(("command", "params", "autocontinue"))
    if "command" not in t.data:
        t.error(None, "missing 'command' (a MAV_CMD name such as \"DO_SET_SERVO\", or its "
                      "number)")
        return _Missing
    raw = t.data["command"]
    command = command_number(raw)
    if command is None:
        close = (difflib.get_close_matches(raw.strip().upper().removeprefix("MAV_CMD_"),
                                           command_choices(), n=1)
                 if isinstance(raw, str) else [])
        hint = f" (did you mean {brief(close[0])}?)" if close else ""
        t.error("command", f"command = {brief(raw)} is not a MAV_CMD: give its name "
                           f"(\"DO_SET_SERVO\") or its number, 0..65535{hint}")
        return _Missing
    positional = 16 <= command <= 95  # a navigation command: x, y, z are a position
    frame = _frame(t, mav_frame_relative() if positional else _MISSION_FRAME)
    auto = t.data.get("autocontinue", True)
    if isinstance(auto, bool):
        auto = int(auto)
    elif not (isinstance(auto, int) and 0 <= auto <= 255):
        t.error("autocontinue", f"autocontinue must be true or false, got {_kind(auto)}")
        auto = None
    params = t.data.get("params")
    if params is None:
        t.error(None, "missing 'params': the item's 7 numbers [p1, p2, p3, p4, x, y, z], x and "
                      "y in degrees (metres in a local frame), nan where the command leaves one "
                      "empty")
        return _Missing
    if not (isinstance(params, list) and len(params) == 7 and all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in params)):
        t.error("params", f"params must be 7 numbers [p1, p2, p3, p4, x, y, z], got "
                          f"{brief(params)}")
        return _Missing
    values = [float(v) for v in params]
    if any(math.isinf(v) for v in values):
        t.error("params", "params must be finite numbers or nan (the command's \"empty\")")
        return _Missing
    if frame is _Missing or auto is None:
        return _Missing
    scale = xy_scale(frame)
    xy = [0 if math.isnan(v) else round(v * scale) for v in values[4:6]]
    if any(not -(2**31) <= v < 2**31 for v in xy):
        t.error("params", f"x and y ({_g(values[4])}, {_g(values[5])}) do not fit the item "
                          "(degrees·1e7 in 32 bits: at most ±214.7°)")
        return _Missing
    return Command(command=command, frame=frame, params=(values[0], values[1], values[2],
                                                         values[3]),
                   x=xy[0], y=xy[1], z=values[6], autocontinue=auto)


def mav_frame_relative() -> int:
    from missions.commands import frame_number

    number = frame_number("GLOBAL_RELATIVE_ALT")
    assert number is not None
    return number


_ITEM_READERS: dict[str, Callable[[_Table], Item | _MissingType]] = {
    "takeoff": _item_takeoff,
    "waypoint": _item_waypoint,
    "loiter": _item_loiter(False),
    "inspect": _item_loiter(True),
    "land": _item_land,
    "dive": _item_dive,
    "surface": _item_surface,
    "rtl": _item_rtl,
    "speed": _item_speed,
    "delay": _item_delay,
    "jump": _item_jump,
    "command": _item_command,
}


def _item(t: _Table) -> Item | None:
    kind = t.text("type", required=True, choices=list(_ITEM_READERS))
    note = t.text("note")
    if kind is None:
        t.known.update(t.data)  # unknown type: its other keys mean nothing to check
        return None
    item = _ITEM_READERS[kind](t)
    t.finish()
    if item is _Missing or note is None:
        return None
    return replace(item, note=note)


def _phase(t: _Table, index: int) -> Phase | None:
    name = t.text("name", required=True)
    medium = t.text("medium", required=True, choices=[m.value for m in Domain])
    vehicle = t.text("vehicle", default="")
    description = t.text("description")
    speed = t.quantity("speed", "m_s", lo=0.0, hi=100.0, lo_open=True)
    up = t.quantity("up", "m_s", lo=0.0, hi=100.0, lo_open=True)
    down = t.quantity("down", "m_s", lo=0.0, hi=100.0, lo_open=True)
    constraints = _constraints(t.subtable("constraints"))
    raw_items = t.data.get("items")
    if isinstance(raw_items, list) and len(raw_items) > MISSION_MAX_ITEMS:
        # refused before reading them: each is a MAVLink item, and the vehicle stores at
        # most MISSION_MAX_ITEMS (check says the same of a plan built in code)
        t.known.add("items")
        t.error("items", f"{len(raw_items)} items: a phase is one MAVLink mission, and the "
                         f"vehicle stores at most {MISSION_MAX_ITEMS} items (home and the "
                         "phase's speeds among them)")
        t.finish()
        return None
    tables = t.tables("items", required=True)
    items: list[Item] = []
    ok = tables is not None  # (no items at all: check's rule, so a converted file reads back)
    for it in tables or []:
        item = _item(it)
        if item is None:
            ok = False
        else:
            items.append(item)
    t.finish()
    if (not ok or name is None or medium is None or vehicle is None or description is None
            or constraints is None or _Missing in (speed, up, down)):
        return None
    return Phase(
        name=name or "", medium=Domain(medium), items=tuple(items),
        speeds=Speeds(speed, up, down), constraints=constraints or Constraints(),
        vehicle=vehicle or None, description=description or "",
    )


def parse_document(data: Mapping[str, Any]) -> tuple[Plan | None, list[Issue]]:
    """A Plan from a parsed TOML document, and the problems with its form (path-located).
    The plan is None if any problem is an error."""
    r = _Reader()
    top = _Table(r, data, ())
    meta = _metadata(top.subtable("metadata", required=True))
    vehicles: list[Vehicle | None] = []
    top.known.update(("vehicle", "vehicles"))
    if top.has("vehicle") and top.has("vehicles"):
        top.error("vehicles", "give [vehicle] (one vehicle) or [[vehicles]] (several), not "
                              "both")
    else:
        one = top.subtable("vehicle")
        if one is not None:
            vehicles.append(_vehicle(one, 0))
        for i, vt in enumerate(top.tables("vehicles") or []):
            vehicles.append(_vehicle(vt, i))
    if not vehicles and not top.has("vehicle", "vehicles"):
        vehicles.append(Vehicle())
    home = _home(top.subtable("home"))
    start = _start(top.subtable("start"))
    world = _world(top.subtable("world"))
    antennas = [_antenna(at, i) for i, at in enumerate(top.tables("antennas") or [])]
    constraints = _constraints(top.subtable("constraints"))
    fence = _fence(top.subtable("fence"))
    rally = [_rally(rt) for rt in top.tables("rally") or []]
    phase_tables = top.tables("phases", required=True)
    phases = [_phase(pt, i) for i, pt in enumerate(phase_tables or [])]
    if phase_tables is not None and not phase_tables:
        top.error("phases", "a plan needs at least one phase")
    top.finish()
    if any(i.is_error for i in r.issues):
        return None, r.issues
    assert meta is not None and home is not None and world is not None and start is not None
    assert constraints is not None and fence is not _Missing and None not in rally
    plan = Plan(
        metadata=meta,
        phases=tuple(p for p in phases if p is not None),
        vehicles=tuple(v for v in vehicles if v is not None),
        home=home,
        start=start[0],
        start_position=start[1],
        world=world,
        antennas=tuple(a for a in antennas if a is not None),
        constraints=constraints,
        fence=fence,
        rally=tuple(p for p in rally if p is not None),
    )
    return plan, r.issues


_TOML_LINE = re.compile(r"at line (\d+)")


def loads_toml(text: str, source: str | None = None, *,
               adjust: Callable[[Plan], Plan] | None = None, strict: bool = True) -> Report:
    """Parse and check a TOML plan: its report (the plan, its warnings with file and line,
    the estimate). Raises PlanError with every problem, each located, if there is any
    error. ``adjust`` changes the plan read before it is checked (the packs given on a
    command line); ``strict=False`` raises only for problems of the file's form, and leaves
    the planning rules' errors in the report (``convert``)."""
    big = too_big(len(text.encode("utf-8", "surrogatepass")), source)
    if big is not None:
        raise big
    lines, data = _parse(text, source)
    plan, issues = parse_document(data)
    report = None
    if plan is not None:
        if adjust is not None:
            plan = adjust(plan)
        report = check(plan)
        issues = issues + list(report.issues)
    single = "vehicle" in data
    located = [_locate(i, lines, source, single) for i in issues]
    if plan is None or report is None or (strict and any(i.is_error for i in located)):
        raise PlanError(located)
    return Report(plan, tuple(located), report.estimate)


def _locate(issue: Issue, lines: dict[PathKey, int], source: str | None,
            single_vehicle: bool) -> Issue:
    path = issue.path
    if single_vehicle and path[:1] == ("vehicles",):
        path = ("vehicle", *path[2:])  # the user wrote [vehicle]: point there
    full = (*path, issue.key) if issue.key else path
    line = line_for(lines, full)
    return Issue(issue.message, path, issue.key, line, source, issue.severity)


# -- writing ----------------------------------------------------------------------------------


def _toml_str(value: str) -> str:
    out = ['"']
    for ch in value:
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif not ch.isprintable():
            # controls, and line or paragraph separators other tools would break lines at
            out.append(f"\\u{ord(ch):04x}" if ord(ch) <= 0xFFFF else f"\\U{ord(ch):08x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _toml_num(value: float) -> str:
    if not math.isfinite(value):
        raise ValueError(f"cannot write {value} in a plan")
    if float(value).is_integer() and abs(value) < 1e15:
        return f"{float(value):.1f}"
    return repr(float(value))


def _toml_val(value: object) -> str:
    if isinstance(value, _Raw):
        return str(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return _toml_num(value)
    if isinstance(value, str):
        return _toml_str(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_val(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__}")


def _position_fields(pos: Position | None) -> list[tuple[str, object]]:
    if pos is None:
        return []
    if isinstance(pos, NE):
        return [("north_m", pos.north_m), ("east_m", pos.east_m)]
    return [("lat_deg", pos.lat_deg), ("lon_deg", pos.lon_deg)]


def _item_fields(item: Item) -> list[tuple[str, object]]:
    f: list[tuple[str, object]] = [("type", item_type_name(item))]
    match item:
        case Takeoff():
            f.append(("alt_m", item.alt_m))
        case Waypoint():
            f += _position_fields(item.position)
            f.append(("alt_m", item.alt_m) if item.alt_m is not None
                     else ("depth_m", item.depth_m))
            if item.hold_s:
                f.append(("hold_s", item.hold_s))
        case Loiter():
            f += _position_fields(item.position)
            if item.alt_m is not None:
                f.append(("alt_m", item.alt_m))
            if item.depth_m is not None:
                f.append(("depth_m", item.depth_m))
            f.append(("time_s", item.time_s))
        case Land() | Surface():
            f += _position_fields(item.position)
        case Dive():
            f += _position_fields(item.position)
            f.append(("depth_m", item.depth_m))
        case ChangeSpeed():
            for key in ("speed_m_s", "up_m_s", "down_m_s"):
                if getattr(item, key) is not None:
                    f.append((key, getattr(item, key)))
        case Delay():
            f.append(("time_s", item.time_s))
        case ReturnToLaunch():
            pass
        case Jump():
            f += [("to_item", item.to_item), ("repeat", item.repeat)]
            if item.frame != _MISSION_FRAME:
                f.append(("frame", _frame_out(item.frame)))
        case Command():
            f += _command_fields(item)
    if item.note:
        f.append(("note", item.note))
    return [(k, v) for k, v in f if v is not None]


class _Raw(str):
    """Text written into the TOML as it is (a number already formatted)."""


def _frame_out(frame: int) -> object:
    from missions.commands import frame_text

    return frame_text(frame)


def _f32_text(value: float) -> _Raw:
    """The shortest decimal that reads back as the same float32 (nan as TOML's nan)."""
    import numpy as np

    if math.isnan(value):
        return _Raw("nan")
    text = np.format_float_positional(np.float32(value), unique=True, trim="-")
    if not any(c in text for c in ".e"):
        text += ".0"
    return _Raw(text)


def _command_fields(item: Command) -> list[tuple[str, object]]:
    from missions.commands import command_text, xy_scale

    scale = xy_scale(item.frame)
    params = [*(_f32_text(v) for v in item.params), _Raw(repr(item.x / scale)),
              _Raw(repr(item.y / scale)), _f32_text(item.z)]
    f: list[tuple[str, object]] = [("command", command_text(item.command)),
                                   ("frame", _frame_out(item.frame)), ("params", params)]
    if item.autocontinue != 1:
        f.append(("autocontinue", False if item.autocontinue == 0 else item.autocontinue))
    return f


def _inline(fields: Sequence[tuple[str, object]]) -> str:
    return "{ " + ", ".join(f"{k} = {_toml_val(v)}" for k, v in fields) + " }"


def _table(out: list[str], header: str, fields: Sequence[tuple[str, object]]) -> None:
    out.append(header)
    out.extend(f"{k} = {_toml_val(v)}" for k, v in fields if v is not None)
    out.append("")


def _constraint_fields(c: Constraints) -> list[tuple[str, object]]:
    return [(k, v) for k, v in (("max_depth_m", c.max_depth_m), ("max_alt_m", c.max_alt_m),
                                ("reserve_pct", c.reserve_pct)) if v is not None]


def _fence_out(out: list[str], fence: Fence) -> None:
    fields: list[tuple[str, object]] = []
    if fence.max_alt_m is not None:
        fields.append(("max_alt_m", fence.max_alt_m))
    if fence.max_depth_m is not None:
        fields.append(("max_depth_m", fence.max_depth_m))
    fields += [("action", int(fence.action)), ("margin_m", fence.margin_m)]
    _table(out, "[fence]", fields)
    for poly in fence.polygons:
        out.append("[[fence.polygon]]")
        out.append(f"kind = {_toml_str('inclusion' if poly.inclusion else 'exclusion')}")
        out.append("points = [")  # one corner per line, so each has its own line for messages
        out.extend(f"  {_inline(_position_fields(p))}," for p in poly.points)
        out.append("]")
        out.append("")
    for circle in fence.circles:
        out.append("[[fence.circle]]")
        out.append(f"kind = {_toml_str('inclusion' if circle.inclusion else 'exclusion')}")
        out.append(f"center = {_inline(_position_fields(circle.center))}")
        out.append(f"radius_m = {_toml_num(circle.radius_m)}")
        out.append("")


def dumps_toml(plan: Plan) -> str:
    """The plan in the canonical TOML form (``loads_toml`` reads it back to an equal plan)."""
    m = plan.metadata
    out = [f"# Amphibious mission plan, format {FORMAT_VERSION} (docs/missions.md).", ""]
    _table(out, "[metadata]", [("format_version", FORMAT_VERSION), ("name", m.name)]
           + [(k, v) for k, v in (("description", m.description), ("author", m.author),
                                  ("created", m.created)) if v])
    for v in plan.vehicles:
        header = "[vehicle]" if len(plan.vehicles) == 1 else "[[vehicles]]"
        _table(out, header, [("name", v.name), ("sysid", v.sysid),
                             ("max_depth_m", v.max_depth_m),
                             ("aerial_battery_mah", v.aerial_battery_mah),
                             ("aquatic_battery_mah", v.aquatic_battery_mah)])
    h = plan.home
    _table(out, "[home]", [("lat_deg", h.lat_deg), ("lon_deg", h.lon_deg), ("alt_m", h.alt_m),
                           ("heading_deg", h.heading_deg)])
    _table(out, "[start]", [("medium", plan.start.value),
                            *_position_fields(plan.start_position)])
    w = plan.world
    wf: list[tuple[str, object]] = [("preset", w.preset), ("fluid", w.fluid)]
    if w.water_polygon is not None:
        if all(isinstance(p, NE) for p in w.water_polygon):
            wf.append(("water_polygon_ne_m", [[p.north_m, p.east_m] for p in w.water_polygon
                                              if isinstance(p, NE)]))
        else:
            home = plan.home
            wf.append(("water_polygon_deg", [list(to_latlon(home, p))
                                             for p in w.water_polygon]))
    if w.water_depth_m is not None:
        wf.append(("water_depth_m", w.water_depth_m))
    if w.bank_width_m is not None:
        wf.append(("bank_width_m", w.bank_width_m))
    if w.bridge is not None:
        wf.append(("bridge", w.bridge))
    _table(out, "[world]", wf)
    for a in plan.antennas:
        _table(out, "[[antennas]]", [("name", a.name), ("band", a.band.value),
                                     *_position_fields(a.position), ("height_m", a.height_m)])
    if _constraint_fields(plan.constraints):
        _table(out, "[constraints]", _constraint_fields(plan.constraints))
    if plan.fence is not None:
        _fence_out(out, plan.fence)
    for r in plan.rally:
        _table(out, "[[rally]]", [*_position_fields(r.position), ("alt_m", r.alt_m)])
    for p in plan.phases:
        out.append("[[phases]]")
        out.append(f"name = {_toml_str(p.name)}")
        out.append(f"medium = {_toml_str(p.medium.value)}")
        if p.vehicle is not None:
            out.append(f"vehicle = {_toml_str(p.vehicle)}")
        if p.description:
            out.append(f"description = {_toml_str(p.description)}")
        for key in ("speed_m_s", "up_m_s", "down_m_s"):
            value = getattr(p.speeds, key)
            if value is not None:
                out.append(f"{key} = {_toml_num(value)}")
        if _constraint_fields(p.constraints):
            out.append(f"constraints = {_inline(_constraint_fields(p.constraints))}")
        out.append("items = [")
        out.extend(f"  {_inline(_item_fields(item))}," for item in p.items)
        out.append("]")
        out.append("")
    return "\n".join(out)
