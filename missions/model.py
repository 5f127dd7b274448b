"""The amphibious plan: frozen dataclasses, no I/O, no MAVLink.

A ``Plan`` is metadata, the vehicle(s), home, the world, the ground antennas, plan-wide
constraints and an ordered list of ``Phase``s. Each phase is flown in one medium (aerial in
AUTO, aquatic in AQUA_AUTO) by one vehicle, and becomes one MAVLink mission
(``missions.translate``). Its items are the typed classes below, one per thing the plan can
say; their fields carry units in their names (metres, seconds, m/s, degrees).

Positions are either ``NE`` (metres north and east of home, the SITL's world frame) or
``LatLon`` (WGS84 degrees); a plan may mix them and keeps each as written, so saving it gives
back what the user wrote. ``resolve`` turns either into NED metres through the plan's home.
An item's position may be None where the item means "here" (land, dive, surface, loiter),
the vehicle's position when the item starts.

A plan may also carry a geofence (``Fence``: zones, a ceiling and a floor, a breach action)
and rally points (``RallyPoint``), which the vehicle keeps for the whole plan.

Construction checks nothing beyond types: a plan built in code can hold any mistake, and
``missions.check`` finds them all (so the loaders and code-built plans share one set of
rules and messages).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum, StrEnum
from typing import ClassVar

from world.geo import DEFAULT_HOME, Home

__all__ = [
    "AERIAL_ITEMS",
    "AQUATIC_ITEMS",
    "DEFAULT_AERIAL_MAH",
    "DEFAULT_AQUATIC_MAH",
    "DEFAULT_FENCE_ACTION",
    "DEFAULT_FENCE_MARGIN_M",
    "DEFAULT_MAX_DEPTH_M",
    "FORMAT_VERSION",
    "ITEM_CLASSES",
    "MAX_OFFSET_M",
    "NE",
    "Antenna",
    "Band",
    "ChangeSpeed",
    "Command",
    "Constraints",
    "Delay",
    "Dive",
    "Domain",
    "Fence",
    "FenceAction",
    "FenceCircle",
    "FencePolygon",
    "Item",
    "Jump",
    "Land",
    "LatLon",
    "Loiter",
    "Metadata",
    "Phase",
    "Plan",
    "Position",
    "RallyPoint",
    "ReturnToLaunch",
    "Speeds",
    "StartMedium",
    "Surface",
    "Takeoff",
    "Vehicle",
    "Waypoint",
    "World",
    "item_type_name",
    "resolve",
    "to_latlon",
]

FORMAT_VERSION = 1


class Domain(StrEnum):
    """What a phase flies through, and so which mission mode runs it."""

    AERIAL = "aerial"  # AUTO (custom_mode 3)
    AQUATIC = "aquatic"  # AQUA_AUTO (custom_mode 102)


class StartMedium(StrEnum):
    """What the vehicle stands on when the plan starts."""

    GROUND = "ground"  # standing on land (the default world's slipway)
    FLOATING = "floating"  # afloat (launched from a boat, say)


class Band(StrEnum):
    """The vehicle's two radios (docs/design.md, Ports)."""

    B2G4 = "2g4"  # 2.4 GHz, the aerial link: 80 m in air, lost under water
    B40M = "40m"  # 40 MHz, the aquatic link: penetrates water over a short range


# -- positions --------------------------------------------------------------------------------


@dataclass(frozen=True)
class NE:
    """Metres north and east of home (the SITL world frame's horizontal axes)."""

    north_m: float
    east_m: float


@dataclass(frozen=True)
class LatLon:
    """WGS84 latitude and longitude, degrees."""

    lat_deg: float
    lon_deg: float


Position = NE | LatLon


def resolve(home: Home, position: Position) -> tuple[float, float]:
    """(north m, east m) of ``position`` relative to ``home``."""
    if isinstance(position, NE):
        return position.north_m, position.east_m
    north, east, _ = home.geodetic_to_ned(position.lat_deg, position.lon_deg, home.alt_m)
    return north, east


def to_latlon(home: Home, position: Position) -> tuple[float, float]:
    """(lat deg, lon deg) of ``position``."""
    if isinstance(position, LatLon):
        return position.lat_deg, position.lon_deg
    lat, lon, _ = home.ned_to_geodetic(position.north_m, position.east_m, 0.0)
    return lat, lon


# -- items ------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Takeoff:
    """Climb vertically to ``alt_m`` above the water surface (aerial)."""

    TYPE: ClassVar[str] = "takeoff"
    alt_m: float
    note: str = ""


@dataclass(frozen=True, kw_only=True)
class Waypoint:
    """Go to ``position``: at ``alt_m`` above the surface (aerial) or ``depth_m`` below it
    (aquatic, 0 = swim at the surface); hold there ``hold_s``."""

    TYPE: ClassVar[str] = "waypoint"
    position: Position
    alt_m: float | None = None
    depth_m: float | None = None
    hold_s: float = 0.0
    note: str = ""


@dataclass(frozen=True, kw_only=True)
class Loiter:
    """Hold at ``position`` (None: where the vehicle is) and ``alt_m``/``depth_m`` (None: the
    current height or depth) for ``time_s``. ``inspect`` marks an inspection hold: the same
    MAVLink item (NAV_LOITER_TIME), a different intent for the reader."""

    TYPE: ClassVar[str] = "loiter"
    time_s: float
    position: Position | None = None
    alt_m: float | None = None
    depth_m: float | None = None
    inspect: bool = False
    note: str = ""

    @property
    def type_name(self) -> str:
        return "inspect" if self.inspect else "loiter"


@dataclass(frozen=True, kw_only=True)
class Land:
    """Fly to ``position`` (None: here) and descend until down: on the water if the point is
    over water ("land on water"), else on the ground (aerial)."""

    TYPE: ClassVar[str] = "land"
    position: Position | None = None
    note: str = ""


@dataclass(frozen=True, kw_only=True)
class Dive:
    """Go down to ``depth_m`` at ``position`` (None: straight down from here) (aquatic)."""

    TYPE: ClassVar[str] = "dive"
    depth_m: float
    position: Position | None = None
    note: str = ""


@dataclass(frozen=True, kw_only=True)
class Surface:
    """Rise to the surface at ``position`` (None: straight up from here) (aquatic)."""

    TYPE: ClassVar[str] = "surface"
    position: Position | None = None
    note: str = ""


@dataclass(frozen=True, kw_only=True)
class ReturnToLaunch:
    """Return to home and land there (aerial; RTL climbs to RTL_ALT first)."""

    TYPE: ClassVar[str] = "rtl"
    note: str = ""


@dataclass(frozen=True, kw_only=True)
class ChangeSpeed:
    """Change one speed from here on in the phase: horizontal ``speed_m_s``, or the vertical
    ``up_m_s`` (climb, rise) or ``down_m_s`` (descent, dive). Exactly one is given."""

    TYPE: ClassVar[str] = "speed"
    speed_m_s: float | None = None
    up_m_s: float | None = None
    down_m_s: float | None = None
    note: str = ""

    @classmethod
    def one(cls, key: str, value: float) -> ChangeSpeed:
        """The item changing the one speed named ``key``: "speed_m_s", "up_m_s" or
        "down_m_s"."""
        if key not in ("speed_m_s", "up_m_s", "down_m_s"):
            raise TypeError(f"ChangeSpeed has no speed {key!r}")
        return cls(speed_m_s=value if key == "speed_m_s" else None,
                   up_m_s=value if key == "up_m_s" else None,
                   down_m_s=value if key == "down_m_s" else None)


@dataclass(frozen=True, kw_only=True)
class Delay:
    """Wait ``time_s`` where the vehicle is (NAV_DELAY)."""

    TYPE: ClassVar[str] = "delay"
    time_s: float
    note: str = ""


@dataclass(frozen=True, kw_only=True)
class Jump:
    """DO_JUMP: go back (or on) to the phase's item ``to_item`` (its index in the phase's
    items, so the target stays right however the MAVLink items are numbered), ``repeat``
    more times (-1: forever). ``frame`` is the MAVLink frame the item is written in (it
    means nothing to a jump; kept so that a file's item comes back as it was)."""

    TYPE: ClassVar[str] = "jump"
    to_item: int
    repeat: int
    frame: int = 2  # MAV_FRAME_MISSION
    note: str = ""


@dataclass(frozen=True, kw_only=True, eq=False)
class Command:
    """Any MAVLink mission command, kept exactly as the file had it: the command number,
    the frame (the in-memory one: relative altitude as MAV_FRAME_GLOBAL_RELATIVE_ALT_INT),
    ``params`` 1-4, ``x`` and ``y`` as MISSION_ITEM_INT holds them (degE7 in global frames)
    and ``z``. Items that the typed classes above say exactly become those; everything else a
    mission file holds (a takeoff at "here", a waypoint with an acceptance radius, a spline
    waypoint, a servo, a camera trigger) is a Command, so a file converts without loss. The
    checks and the estimate read what it does (``missions.commands.planning_item``)."""

    TYPE: ClassVar[str] = "command"
    command: int
    frame: int
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1
    note: str = ""

    def _key(self) -> tuple[object, ...]:
        # NaN is a value here ("unused", "keep the heading"): equal to itself
        def k(v: float) -> object:
            return "nan" if isinstance(v, float) and math.isnan(v) else v
        return (self.command, self.frame, tuple(k(v) for v in self.params), self.x, self.y,
                k(self.z), self.autocontinue, self.note)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Command):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())


Item = (Takeoff | Waypoint | Loiter | Land | Dive | Surface | ReturnToLaunch | ChangeSpeed
        | Delay | Jump | Command)

ITEM_CLASSES: tuple[type, ...] = (Takeoff, Waypoint, Loiter, Land, Dive, Surface,
                                  ReturnToLaunch, ChangeSpeed, Delay, Jump, Command)

#: Item types that only make sense in one medium (the others go anywhere).
AERIAL_ITEMS: frozenset[type] = frozenset({Takeoff, Land, ReturnToLaunch})
AQUATIC_ITEMS: frozenset[type] = frozenset({Dive, Surface})


def item_type_name(item: Item) -> str:
    """The item's ``type`` as the TOML format writes it."""
    return item.type_name if isinstance(item, Loiter) else item.TYPE


# -- the rest of the plan ---------------------------------------------------------------------


@dataclass(frozen=True)
class Speeds:
    """A phase's speeds at its start (None: the vehicle's default, see docs/missions.md):
    horizontal, and vertical up (climb, rise) and down (descent, dive). m/s."""

    speed_m_s: float | None = None
    up_m_s: float | None = None
    down_m_s: float | None = None


@dataclass(frozen=True)
class Constraints:
    """Limits a plan or phase must keep (None: not constrained here).

    ``max_depth_m``: deepest allowed (the vehicle's own limit always applies too);
    ``max_alt_m``: highest allowed above the surface (a pipe's ceiling, a legal limit);
    ``reserve_pct``: at the end of the phase, this share of each pack's usable charge must
    be left.
    """

    max_depth_m: float | None = None
    max_alt_m: float | None = None
    reserve_pct: float | None = None

    def over(self, base: Constraints) -> Constraints:
        """These constraints, with ``base``'s where these give none."""
        return Constraints(
            self.max_depth_m if self.max_depth_m is not None else base.max_depth_m,
            self.max_alt_m if self.max_alt_m is not None else base.max_alt_m,
            self.reserve_pct if self.reserve_pct is not None else base.reserve_pct,
        )


@dataclass(frozen=True)
class Phase:
    """One medium, one vehicle, one MAVLink mission."""

    name: str
    medium: Domain
    items: tuple[Item, ...]
    speeds: Speeds = Speeds()
    constraints: Constraints = Constraints()
    vehicle: str | None = None  # a Vehicle.name; None: the plan's only (or first) vehicle
    description: str = ""


#: How far from home a position may be. The local flat-earth frame (world.geo) is
#: good to a metre within a few km, and nothing this vehicle flies goes beyond 10 km.
MAX_OFFSET_M = 10_000.0

#: The vehicle's own limits (firmware_sim/autopilot/params.py): AQUA_DEPTH_MAX's default,
#: the paper's packs (section 5).
DEFAULT_MAX_DEPTH_M = 3.0
DEFAULT_AERIAL_MAH = 400.0
DEFAULT_AQUATIC_MAH = 120.0


@dataclass(frozen=True)
class Vehicle:
    """A vehicle flying (some of) the phases. ``aerial_battery_mah`` and
    ``aquatic_battery_mah`` are the packs' rated capacities (the paper's 400 and 120 mAh by
    default; a plan that needs more says so explicitly); ``max_depth_m`` its depth limit."""

    name: str = "vehicle"
    sysid: int = 1
    max_depth_m: float = DEFAULT_MAX_DEPTH_M
    aerial_battery_mah: float = DEFAULT_AERIAL_MAH
    aquatic_battery_mah: float = DEFAULT_AQUATIC_MAH


@dataclass(frozen=True)
class World:
    """The world the plan is checked against (and the SITL can be started with).

    ``preset``: "river" (the SITL's default world: waterline 3 m north of home, a river 40 m
    wide, a bridge 20 m east), "open_water" (water everywhere) or "dry_land" (no water).
    ``fluid``: the water type, a world.fluids preset (fresh, brackish, sea, oil).
    ``water_polygon``: the water region's edge, replacing the preset's; ``water_depth_m``:
    the depth away from the banks; ``bank_width_m``: how far from the waterline the bed takes
    to reach that depth; ``bridge``: whether the default bridge stands (default: only in the
    river preset without a custom water region). None: the preset's.
    """

    preset: str = "river"
    fluid: str = "fresh"
    water_polygon: tuple[Position, ...] | None = None
    water_depth_m: float | None = None
    bank_width_m: float | None = None
    bridge: bool | None = None


@dataclass(frozen=True)
class Antenna:
    """A ground antenna of one band at ``position`` (None: home), ``height_m`` above the
    water surface."""

    name: str
    band: Band
    position: Position | None = None
    height_m: float = 1.5



# -- geofence and rally points -----------------------------------------------------------------


class FenceAction(IntEnum):
    """What the vehicle does on a fence breach: ArduPilot's FENCE_ACTION numbers, as
    ArduCopter acts on them in the air. In the water any action other than REPORT_ONLY
    surfaces the vehicle (AQUA_SURFACE)."""

    REPORT_ONLY = 0
    RTL_OR_LAND = 1
    ALWAYS_LAND = 2
    SMART_RTL_OR_RTL_OR_LAND = 3
    BRAKE_OR_LAND = 4
    SMART_RTL_OR_LAND = 5


@dataclass(frozen=True)
class FencePolygon:
    """A fence zone bounded by ``points`` (in order, the edge closing back to the first): the
    vehicle must stay inside an ``inclusion`` zone, outside an exclusion one."""

    inclusion: bool
    points: tuple[Position, ...]


@dataclass(frozen=True)
class FenceCircle:
    """A round fence zone of ``radius_m`` about ``center`` (inclusion: stay inside)."""

    inclusion: bool
    center: Position
    radius_m: float


#: ArduCopter's defaults: FENCE_ACTION 1 (RTL or LAND), FENCE_MARGIN 2 m.
DEFAULT_FENCE_ACTION = int(FenceAction.RTL_OR_LAND)
DEFAULT_FENCE_MARGIN_M = 2.0


@dataclass(frozen=True)
class Fence:
    """The vehicle's geofence, in three dimensions: zones (``polygons``, ``circles``; inside
    every inclusion zone and outside every exclusion zone), a ceiling ``max_alt_m`` above the
    water surface and a floor ``max_depth_m`` below it (None: no such limit). ``action``: a
    FENCE_ACTION number (``FenceAction``); ``margin_m``: how far inside the fence the plan's
    items must keep (FENCE_MARGIN).

    Unlike ``Constraints`` (limits the plan is checked against), the fence is uploaded and
    the vehicle enforces it in flight."""

    polygons: tuple[FencePolygon, ...] = ()
    circles: tuple[FenceCircle, ...] = ()
    max_alt_m: float | None = None
    max_depth_m: float | None = None
    action: int = DEFAULT_FENCE_ACTION
    margin_m: float = DEFAULT_FENCE_MARGIN_M

    @property
    def zones(self) -> tuple[FencePolygon | FenceCircle, ...]:
        return (*self.polygons, *self.circles)


@dataclass(frozen=True)
class RallyPoint:
    """Where RTL may go instead of home (the closest of home and the rally points, as in
    ArduCopter), at ``alt_m`` above the water surface."""

    position: Position
    alt_m: float


@dataclass(frozen=True)
class Metadata:
    name: str
    description: str = ""
    author: str = ""
    created: str = ""
    format_version: int = FORMAT_VERSION


@dataclass(frozen=True)
class Plan:
    """A whole amphibious plan. ``start``: what the vehicles stand on when it starts, at
    ``start_position`` (None: home). ``antennas`` empty means one antenna per band at home,
    1.5 m high (``effective_antennas``). ``fence`` (None: none) and ``rally`` are the whole
    plan's: uploaded once, kept through every phase."""

    metadata: Metadata
    phases: tuple[Phase, ...]
    vehicles: tuple[Vehicle, ...] = (Vehicle(),)
    home: Home = DEFAULT_HOME
    start: StartMedium = StartMedium.GROUND
    start_position: Position | None = None
    world: World = World()
    antennas: tuple[Antenna, ...] = ()
    constraints: Constraints = Constraints()
    fence: Fence | None = None
    rally: tuple[RallyPoint, ...] = ()

    def vehicle_for(self, phase: Phase) -> Vehicle | None:
        """The vehicle that flies ``phase`` (None if it names one the plan lacks)."""
        if phase.vehicle is None:
            return self.vehicles[0] if self.vehicles else None
        return next((v for v in self.vehicles if v.name == phase.vehicle), None)

    def effective_antennas(self) -> tuple[Antenna, ...]:
        if self.antennas:
            return self.antennas
        return (Antenna("home-2g4", Band.B2G4), Antenna("home-40m", Band.B40M))
