"""The MAVLink mission protocol (mavlink.io/en/services/mission.html), sans-IO.

Two cores share one item type and one validator:

- ``MissionServer``: the vehicle side. It owns the stored mission, answers downloads, and
  drives uploads (it requests each item, re-requests on silence, gives up after a while).
  Uploads are staged and replace the mission atomically: a peer only ever reads the old
  mission or the whole new one, never a mix.
- ``MissionClient``: the ground side. One operation at a time (upload, download, clear, set
  current), each started by a ``start_*`` call that returns the first messages to send.

Both take decoded pymavlink messages and the caller's time (float seconds on any monotonic
clock) in ``receive(msg, now)`` and ``tick(now)`` and return the messages to send; neither
reads a clock, touches a socket or raises for what a peer sends. The rules of each state
machine are in one table per core (``_SERVER_UPLOAD_TABLE``, ``_CLIENT_TABLE``), described in
``docs/protocols.md``, "Mission protocol".
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Collection, Iterable, Sequence
from dataclasses import dataclass, field, fields
from enum import Enum

from protocols.base import LocalProtocolError, Peer, RemoteProtocolError, mavlink
from protocols.vocabulary import CurrentChanged

__all__ = [
    "ARDUPILOT_GIVE_UP_S",
    "ARDUPILOT_REREQUEST_S",
    "DEFAULT_COMMANDS",
    "DEFAULT_FRAMES",
    "DIALECT_COMMANDS",
    "FENCE_COMMANDS",
    "MAX_REPEATED_REQUESTS",
    "RALLY_COMMANDS",
    "SPEC_ACK_TIMEOUT_S",
    "SPEC_ITEM_TIMEOUT_S",
    "SPEC_RETRIES",
    "ClearRefused",
    "InvalidItemError",
    "ItemProblem",
    "MissionCleared",
    "MissionClient",
    "MissionEvent",
    "MissionItem",
    "MissionRejectedError",
    "MissionReplaced",
    "MissionServer",
    "MissionTimeoutError",
    "MissionTimeouts",
    "MissionTransferError",
    "Operation",
    "TransferResult",
    "UploadFailed",
    "command_name",
    "fence_problem",
    "item_problem",
    "validate_item",
]

Msg = mavlink.MAVLink_message

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
ALL = mavlink.MAV_MISSION_TYPE_ALL

ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
CANCELLED = mavlink.MAV_MISSION_OPERATION_CANCELLED

INT32_MAX = 2**31 - 1
INT32_MIN = -(2**31)
# ArduPilot stores an item's altitude in 24 bits of centimetres: about ±83 km.
LOCATION_ALT_MAX_M = 83_000.0

# What the spec and the peers in /work/shared/REFERENCE.md use.
SPEC_ACK_TIMEOUT_S = 1.5  # spec default and QGC's ack timeout
SPEC_ITEM_TIMEOUT_S = 0.25  # spec per-item timeout and QGC's retry timeout
SPEC_RETRIES = 5  # spec, QGC and MAVSDK
ARDUPILOT_REREQUEST_S = 1.0  # ArduPilot re-requests an upload item after about 1 s
ARDUPILOT_GIVE_UP_S = 8.0  # ... and cancels the upload after 8 s without progress
# Requests an uploading client answers without the vehicle asking for anything new before it
# concludes the vehicle is stuck (a vehicle asking for item 0 forever would otherwise keep the
# upload alive forever). A healthy vehicle re-requests about once a second and gives up after
# 8 s, so even a lossy, duplicating link stays far below this.
MAX_REPEATED_REQUESTS = 24


def _result_name(result: int) -> str:
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT({result})"


# ---------------------------------------------------------------------------------------------
# Errors


class MissionTransferError(RemoteProtocolError):
    """A mission transfer failed because of the peer; ``result`` is a MAV_MISSION_RESULT."""

    def __init__(self, message: str, result: int) -> None:
        super().__init__(message)
        self.result = result


class MissionRejectedError(MissionTransferError):
    """The peer answered with a MISSION_ACK other than MAV_MISSION_ACCEPTED."""


class MissionTimeoutError(MissionTransferError):
    """The peer stopped answering: every retry timed out (result OPERATION_CANCELLED)."""


class InvalidItemError(ValueError):
    """A received item cannot be represented as a MissionItem (e.g. a NaN latitude in a
    legacy MISSION_ITEM); ``result`` is the MAV_MISSION_RESULT to answer it with."""

    def __init__(self, message: str, result: int) -> None:
        super().__init__(message)
        self.result = result


# ---------------------------------------------------------------------------------------------
# Items

# Frames whose x/y are latitude/longitude (degE7 in MISSION_ITEM_INT).
_GLOBAL_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL,
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
# Frames whose x/y are metres (metres·1e4 in MISSION_ITEM_INT, per the message definition).
_LOCAL_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_LOCAL_NED,
        mavlink.MAV_FRAME_LOCAL_ENU,
        mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
        mavlink.MAV_FRAME_BODY_NED,
        mavlink.MAV_FRAME_BODY_OFFSET_NED,
        mavlink.MAV_FRAME_BODY_FRD,
        mavlink.MAV_FRAME_LOCAL_FRD,
        mavlink.MAV_FRAME_LOCAL_FLU,
    }
)


def _xy_scale(frame: int) -> float:
    """Float x/y (MISSION_ITEM) to int x/y (MISSION_ITEM_INT) factor for ``frame``.

    Local frames use metres·1e4 (message definition). Everything else, MAV_FRAME_MISSION
    included, uses 1e7: ArduPilot converts every command that way, and MAVProxy multiplies by
    1e7 unconditionally, so this is what the peers actually put on the wire.
    """
    return 1e4 if frame in _LOCAL_FRAMES else 1e7


def _f32(value: float) -> float:
    """``value`` rounded to the float32 the wire carries (inf beyond float32's range)."""
    try:
        return float(struct.unpack("<f", struct.pack("<f", value))[0])
    except OverflowError:
        return math.copysign(math.inf, value)


def _check_range(name: str, value: int, lo: int, hi: int) -> None:
    if not lo <= value <= hi:
        raise ValueError(f"MissionItem.{name} = {value} is outside [{lo}, {hi}]")


_FLOAT_FIELDS = ("param1", "param2", "param3", "param4", "z")


@dataclass(frozen=True, eq=False)
class MissionItem:
    """One mission item, as in MISSION_ITEM_INT.

    ``x``/``y`` are latitude/longitude in degrees·1e7 for global frames (metres·1e4 for local
    ones); ``z`` is altitude in metres in the item's frame (negative under water, per
    docs/design.md). ``param1..4`` follow the command's MAV_CMD definition. Floats are rounded to
    float32 on construction, so an item compares equal to itself after a trip over the wire.
    Equality treats NaN as equal to NaN (a NaN yaw is a value, "keep the current heading").
    """

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = MISSION

    def __post_init__(self) -> None:
        for name in _FLOAT_FIELDS:
            object.__setattr__(self, name, _f32(float(getattr(self, name))))
        for name in (
            "seq",
            "frame",
            "command",
            "current",
            "autocontinue",
            "x",
            "y",
            "mission_type",
        ):
            value = getattr(self, name)
            # A fractional x is almost surely degrees where degrees·1e7 were meant: say so
            # rather than truncate 47.39 to 47.
            if isinstance(value, float) and not value.is_integer():
                raise ValueError(f"MissionItem.{name} = {value} must be an integer")
            object.__setattr__(self, name, int(value))
        _check_range("seq", self.seq, 0, 0xFFFF)
        _check_range("command", self.command, 0, 0xFFFF)
        for name in ("frame", "current", "autocontinue", "mission_type"):
            _check_range(name, getattr(self, name), 0, 0xFF)
        _check_range("x", self.x, INT32_MIN, INT32_MAX)
        _check_range("y", self.y, INT32_MIN, INT32_MAX)

    # Equality with NaN == NaN, so items holding a NaN yaw survive round-trip comparisons.
    def _key(self) -> tuple[object, ...]:
        return tuple(
            ("nan" if isinstance(v, float) and math.isnan(v) else v)
            for v in (getattr(self, f.name) for f in fields(self))
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @property
    def lat_deg(self) -> float:
        """x as degrees (meaningful in global frames)."""
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        """y as degrees (meaningful in global frames)."""
        return self.y / 1e7

    @classmethod
    def from_message(cls, msg: Msg) -> MissionItem:
        """An item from a MISSION_ITEM_INT, or from a legacy MISSION_ITEM (float x/y, converted
        with the frame's scale and rounded). Duck-typed, so MAVWPLoader's items (pymavlink's
        MAVLink 1 classes, possibly never packed) work too.

        Raises InvalidItemError if a legacy x/y is NaN, infinite or beyond int32 once scaled.
        """
        kind = msg.get_type()
        frame = int(msg.frame)
        if kind == "MISSION_ITEM_INT":
            x, y = int(msg.x), int(msg.y)
        elif kind == "MISSION_ITEM":
            scale = _xy_scale(frame)
            x = _legacy_to_int(msg.x, scale, mavlink.MAV_MISSION_INVALID_PARAM5_X, "x")
            y = _legacy_to_int(msg.y, scale, mavlink.MAV_MISSION_INVALID_PARAM6_Y, "y")
        else:
            raise TypeError(f"not a mission item: {kind}")
        return cls(
            seq=msg.seq,
            frame=frame,
            command=msg.command,
            current=msg.current,
            autocontinue=msg.autocontinue,
            param1=msg.param1,
            param2=msg.param2,
            param3=msg.param3,
            param4=msg.param4,
            x=x,
            y=y,
            z=msg.z,
            # MAVLink 1 messages carry no mission_type: they are always the mission.
            mission_type=getattr(msg, "mission_type", MISSION),
        )

    def to_message(self, target: Peer, legacy: bool = False) -> Msg:
        """This item as a MISSION_ITEM_INT addressed to ``target`` (as MISSION_ITEM, float
        x/y, if ``legacy``: the answer to a MISSION_REQUEST)."""
        if legacy:
            scale = _xy_scale(self.frame)
            return mavlink.MAVLink_mission_item_message(
                target.system, target.component, self.seq, self.frame, self.command,
                self.current, self.autocontinue, self.param1, self.param2, self.param3,
                self.param4, self.x / scale, self.y / scale, self.z, self.mission_type,
            )  # fmt: skip
        return mavlink.MAVLink_mission_item_int_message(
            target.system, target.component, self.seq, self.frame, self.command,
            self.current, self.autocontinue, self.param1, self.param2, self.param3,
            self.param4, self.x, self.y, self.z, self.mission_type,
        )  # fmt: skip


def _legacy_to_int(value: float, scale: float, result: int, name: str) -> int:
    scaled = float(value) * scale
    if not math.isfinite(scaled) or not INT32_MIN <= round(scaled) <= INT32_MAX:
        raise InvalidItemError(f"legacy MISSION_ITEM {name} = {value} is not representable", result)
    return round(scaled)


# ---------------------------------------------------------------------------------------------
# Validation

_C = mavlink

#: The command set of this vehicle's mission executor (the brief's list).
DEFAULT_COMMANDS: frozenset[int] = frozenset(
    {
        _C.MAV_CMD_NAV_WAYPOINT,
        _C.MAV_CMD_NAV_TAKEOFF,
        _C.MAV_CMD_NAV_LOITER_TIME,
        _C.MAV_CMD_NAV_LAND,
        _C.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        _C.MAV_CMD_NAV_DELAY,
        _C.MAV_CMD_DO_CHANGE_SPEED,
        _C.MAV_CMD_DO_JUMP,
    }
)

#: Frames accepted for commands with a position. Terrain frames are left out: the simulated
#: vehicle has no terrain database to follow, so accepting them would be a lie.
DEFAULT_FRAMES: frozenset[int] = frozenset(
    {
        _C.MAV_FRAME_GLOBAL,
        _C.MAV_FRAME_GLOBAL_INT,
        _C.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        _C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    }
)


@dataclass(frozen=True)
class _ParamRule:
    """One parameter's allowed values: ``ok(value)`` for parameter ``index`` (1-4), else the
    item is refused with MAV_MISSION_INVALID_PARAM<index> and ``must`` as the reason."""

    index: int
    ok: Callable[[float], bool]
    must: str


@dataclass(frozen=True)
class _CommandSpec:
    """What validation needs to know about a MAV_CMD.

    positional: x/y/z are a position, so the frame matters and lat/lon must be in range.
    nan_ok: parameters (1-4, 7 = z) where NaN is allowed, because the command marks them
    empty/reserved or gives NaN a meaning ("NaN: use the current yaw heading mode").
    rules: the ranges common.xml gives the parameters that carry a value.
    """

    positional: bool
    nan_ok: frozenset[int] = frozenset()
    rules: tuple[_ParamRule, ...] = ()


def _spec(positional: bool, *nan_ok: int, rules: tuple[_ParamRule, ...] = ()) -> _CommandSpec:
    return _CommandSpec(positional, frozenset(nan_ok), rules)


def _at_least(index: int, lo: float, what: str) -> _ParamRule:
    return _ParamRule(index, lambda v: v >= lo, f"{what} must be >= {lo:g}")


def _within(index: int, lo: float, hi: float, what: str) -> _ParamRule:
    return _ParamRule(index, lambda v: lo <= v <= hi, f"{what} must be {lo:g}..{hi:g}")


def _one_of(index: int, values: tuple[float, ...], what: str) -> _ParamRule:
    shown = ", ".join(f"{v:g}" for v in values)
    return _ParamRule(index, lambda v: v in values, f"{what} must be one of {shown}")


def _whole(index: int, lo: float, hi: float, what: str) -> _ParamRule:
    return _ParamRule(index, lambda v: lo <= v <= hi and v == int(v),
                      f"{what} must be a whole number {lo:g}..{hi:g}")


def _pwm(v: float) -> bool:
    return v == 0 or (500 <= v <= 2500 and v == int(v))


# From common.xml's MAV_CMD parameter descriptions (NaN where it marks "unused" or "keep").
_COMMAND_SPECS: dict[int, _CommandSpec] = {
    _C.MAV_CMD_NAV_WAYPOINT: _spec(True, 4, rules=(
        _at_least(1, 0, "hold time (s)"), _at_least(2, 0, "acceptance radius (m)"))),
    _C.MAV_CMD_NAV_SPLINE_WAYPOINT: _spec(True, 2, 3, 4, rules=(
        _at_least(1, 0, "hold time (s)"),)),
    _C.MAV_CMD_NAV_LOITER_UNLIM: _spec(True, 1, 2, 3, 4),
    _C.MAV_CMD_NAV_LOITER_TURNS: _spec(True, 2, 4, rules=(
        _within(1, 0, 255, "turns"), _within(3, -1000, 1000, "radius (m)"))),
    _C.MAV_CMD_NAV_LOITER_TIME: _spec(True, 2, 3, 4, rules=(_at_least(1, 0, "time (s)"),)),
    _C.MAV_CMD_NAV_RETURN_TO_LAUNCH: _spec(False, 1, 2, 3, 4, 7),  # all empty
    _C.MAV_CMD_NAV_LAND: _spec(True, 1, 2, 3, 4),  # 1 abort alt, 2 precision mode; 4 yaw NaN
    _C.MAV_CMD_NAV_TAKEOFF: _spec(True, 1, 2, 3, 4),  # 1 pitch; 4 yaw NaN
    _C.MAV_CMD_NAV_LOITER_TO_ALT: _spec(True, 3, 4),
    _C.MAV_CMD_NAV_DELAY: _spec(False, 7, rules=(  # 1 delay s, or -1 and 2-4 a time of day
        _at_least(1, -1, "delay (s)"),)),
    _C.MAV_CMD_CONDITION_DELAY: _spec(False, 2, 3, 4, 7, rules=(
        _at_least(1, 0, "delay (s)"),)),
    _C.MAV_CMD_CONDITION_DISTANCE: _spec(False, 2, 3, 4, 7, rules=(
        _at_least(1, 0, "distance (m)"),)),
    _C.MAV_CMD_CONDITION_YAW: _spec(False, 7, rules=(
        _within(1, -360, 360, "angle (deg)"), _at_least(2, 0, "rate (deg/s)"),
        _one_of(3, (-1, 0, 1), "direction"), _one_of(4, (0, 1), "relative"))),
    _C.MAV_CMD_DO_JUMP: _spec(False, 3, 4, 7, rules=(  # 1 target seq, 2 repeat count
        _whole(2, -1, 32767, "repeat count"),)),
    _C.MAV_CMD_DO_CHANGE_SPEED: _spec(False, 3, 4, 7, rules=(  # 1 type, 2 speed, 3 throttle
        _whole(1, 0, 3, "speed type"),
        _ParamRule(2, lambda v: v in (-1, -2) or 0 <= v <= 100,
                   "speed must be 0..100 m/s, or -1/-2 for no change"))),
    _C.MAV_CMD_DO_SET_HOME: _spec(True, 2, 3, 4, rules=(_one_of(1, (0, 1), "use current"),)),
    _C.MAV_CMD_DO_LAND_START: _spec(True, 1, 2, 3, 4),
    _C.MAV_CMD_DO_SET_ROI_LOCATION: _spec(True, 1, 2, 3, 4),
    _C.MAV_CMD_DO_SET_ROI_NONE: _spec(False, 1, 2, 3, 4, 7),
    _C.MAV_CMD_DO_SET_ROI: _spec(True, 2, 3, 4, rules=(_whole(1, 0, 4, "ROI mode"),)),
    _C.MAV_CMD_DO_SET_SERVO: _spec(False, 3, 4, 7, rules=(
        _whole(1, 1, 32, "servo number"),
        _ParamRule(2, _pwm, "PWM must be 0 or 500..2500 us"))),
    _C.MAV_CMD_DO_REPEAT_SERVO: _spec(False, 7, rules=(
        _whole(1, 1, 32, "servo number"), _ParamRule(2, _pwm, "PWM must be 0 or 500..2500 us"),
        _whole(3, 0, 10000, "repeat count"), _at_least(4, 0, "cycle time (s)"))),
    _C.MAV_CMD_DO_SET_RELAY: _spec(False, 3, 4, 7, rules=(
        _whole(1, 0, 15, "relay number"), _one_of(2, (0, 1, 2), "setting"))),
    _C.MAV_CMD_DO_REPEAT_RELAY: _spec(False, 4, 7, rules=(
        _whole(1, 0, 15, "relay number"), _whole(2, 0, 10000, "repeat count"),
        _at_least(3, 0, "cycle time (s)"))),
    _C.MAV_CMD_DO_DIGICAM_CONTROL: _spec(False, 1, 2, 3, 4, 7),
    _C.MAV_CMD_DO_SET_CAM_TRIGG_DIST: _spec(False, 2, 3, 4, 7, rules=(
        _at_least(1, 0, "distance (m)"), _one_of(3, (0, 1), "trigger once"))),
    _C.MAV_CMD_DO_FENCE_ENABLE: _spec(False, 2, 3, 4, 7, rules=(
        _one_of(1, (0, 1, 2), "enable"),)),
    _C.MAV_CMD_NAV_FENCE_RETURN_POINT: _spec(True, 1, 2, 3, 4),
    _C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: _spec(True, 2, 3, 4, 7, rules=(
        _whole(1, 3, 0xFFFF, "vertex count"),)),
    _C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: _spec(True, 2, 3, 4, 7, rules=(
        _whole(1, 3, 0xFFFF, "vertex count"),)),
    _C.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: _spec(True, 2, 3, 4, 7, rules=(
        _ParamRule(1, lambda v: 0 < v <= 100_000, "radius must be 0..100000 m"),)),
    _C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: _spec(True, 2, 3, 4, 7, rules=(
        _ParamRule(1, lambda v: 0 < v <= 100_000, "radius must be 0..100000 m"),)),
    _C.MAV_CMD_NAV_RALLY_POINT: _spec(True, 1, 2, 3, 4),
}

#: What a fence list holds: polygon vertices and circles, inclusion or exclusion, and the
#: return point; and what a rally list holds.
FENCE_COMMANDS: frozenset[int] = frozenset({
    _C.MAV_CMD_NAV_FENCE_RETURN_POINT,
    _C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    _C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    _C.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    _C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
})
RALLY_COMMANDS: frozenset[int] = frozenset({_C.MAV_CMD_NAV_RALLY_POINT})
_VERTEX_COMMANDS = (_C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                    _C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)


def fence_problem(items: Sequence[MissionItem]) -> str | None:
    """None if a fence list holds together, else why not: each polygon is a run of
    consecutive vertices of one kind whose param1 (the vertex count, at least 3) is the run's
    length, as ArduPilot's fence loader requires."""
    i = 0
    while i < len(items):
        item = items[i]
        if item.command not in _VERTEX_COMMANDS:
            i += 1
            continue
        count = int(item.param1)
        run = items[i:i + count]
        if len(run) < count or any(v.command != item.command or int(v.param1) != count
                                   for v in run):
            return (f"item {item.seq} starts a polygon of {count} vertices, but the next "
                    f"{count} items are not all its vertices")
        i += count
    return None


#: Every MAV_CMD the common dialect defines. A vehicle that stores what it cannot fly (as
#: ArduPilot does, to skip it in flight with a message) accepts these at upload.
DIALECT_COMMANDS: frozenset[int] = frozenset(
    value for value, entry in mavlink.enums["MAV_CMD"].items()
    if not entry.name.endswith("ENUM_END"))

_NAN_RESULT = {
    1: mavlink.MAV_MISSION_INVALID_PARAM1,
    2: mavlink.MAV_MISSION_INVALID_PARAM2,
    3: mavlink.MAV_MISSION_INVALID_PARAM3,
    4: mavlink.MAV_MISSION_INVALID_PARAM4,
    7: mavlink.MAV_MISSION_INVALID_PARAM7,
}


def _command_spec(command: int) -> _CommandSpec:
    spec = _COMMAND_SPECS.get(command)
    if spec is not None:
        return spec
    # A command the vehicle supports but this table does not describe: treat it strictly.
    # MAV_CMD numbers 16-99 are NAV commands, which carry a position by convention.
    return _CommandSpec(positional=16 <= command < 100)


def command_name(command: int) -> str:
    """``NAV_WAYPOINT`` for 16; the number for a command the dialect does not define."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    if entry is None or entry.name.endswith("ENUM_END"):
        return f"command {command}"
    return entry.name.removeprefix("MAV_CMD_")


@dataclass(frozen=True)
class ItemProblem:
    """Why an item is refused: the MAV_MISSION_RESULT, and the reason in words."""

    result: int
    reason: str


def item_problem(
    item: MissionItem,
    supported_commands: Collection[int] = DEFAULT_COMMANDS,
    supported_frames: Collection[int] = DEFAULT_FRAMES,
    count: int | None = None,
) -> ItemProblem | None:
    """None if the item is good, else the result and reason (see ``validate_item``)."""
    if item.command not in supported_commands:
        if item.command in DIALECT_COMMANDS:
            return ItemProblem(mavlink.MAV_MISSION_UNSUPPORTED, "not supported by this vehicle")
        return ItemProblem(mavlink.MAV_MISSION_UNSUPPORTED, "no such MAV_CMD")
    spec = _command_spec(item.command)
    if spec.positional and item.frame not in supported_frames:
        entry = mavlink.enums["MAV_FRAME"].get(item.frame)
        name = entry.name.removeprefix("MAV_FRAME_") if entry is not None else str(item.frame)
        return ItemProblem(mavlink.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {name} unsupported")
    values = {1: item.param1, 2: item.param2, 3: item.param3, 4: item.param4, 7: item.z}
    for index, value in values.items():
        if math.isnan(value) and index not in spec.nan_ok:
            where = "z" if index == 7 else f"param{index}"
            return ItemProblem(_NAN_RESULT[index], f"{where} is NaN")
        if math.isinf(value):
            where = "z" if index == 7 else f"param{index}"
            return ItemProblem(_NAN_RESULT[index], f"{where} is infinite")
    for rule in spec.rules:
        value = values[rule.index]
        if not math.isnan(value) and not rule.ok(value):
            return ItemProblem(_NAN_RESULT[rule.index], f"{rule.must}, got {value:g}")
    if spec.positional and item.frame in _GLOBAL_FRAMES:
        if abs(item.x) > 90 * 10**7:
            return ItemProblem(mavlink.MAV_MISSION_INVALID_PARAM5_X,
                               f"latitude {item.x / 1e7:g} is beyond ±90°")
        if abs(item.y) > 180 * 10**7:
            return ItemProblem(mavlink.MAV_MISSION_INVALID_PARAM6_Y,
                               f"longitude {item.y / 1e7:g} is beyond ±180°")
        if not -LOCATION_ALT_MAX_M <= item.z <= LOCATION_ALT_MAX_M:
            return ItemProblem(mavlink.MAV_MISSION_INVALID_PARAM7,
                               f"altitude {item.z:g} m is beyond ±{LOCATION_ALT_MAX_M:g} m")
    if item.command == mavlink.MAV_CMD_DO_JUMP and count is not None:
        target = item.param1
        if not math.isfinite(target) or target != int(target) or not 0 <= target < count:
            return ItemProblem(mavlink.MAV_MISSION_INVALID_PARAM1,
                               f"jump target {target:g} is not an item of 0..{count - 1}")
    return None


def validate_item(
    item: MissionItem,
    supported_commands: Collection[int] = DEFAULT_COMMANDS,
    supported_frames: Collection[int] = DEFAULT_FRAMES,
    count: int | None = None,
) -> int:
    """Check one item; return a MAV_MISSION_RESULT (MAV_MISSION_ACCEPTED if it is good).

    In order: an unsupported command is MAV_MISSION_UNSUPPORTED; a command with a position in a
    frame outside ``supported_frames`` is MAV_MISSION_UNSUPPORTED_FRAME; NaN or infinity in a
    parameter that needs a value is MAV_MISSION_INVALID_PARAM1..4 / PARAM7 (z), as is a value
    outside the range common.xml gives it; for commands with a position, latitude beyond ±90°
    is MAV_MISSION_INVALID_PARAM5_X, longitude beyond ±180° MAV_MISSION_INVALID_PARAM6_Y (0, 0
    is in range and means "here" to ArduPilot) and an altitude beyond ArduPilot's ±83 km
    INVALID_PARAM7. If the mission length ``count`` is known, a DO_JUMP to a missing item is
    INVALID_PARAM1. ``item_problem`` says the same with the reason in words.
    """
    problem = item_problem(item, supported_commands, supported_frames, count)
    return ACCEPTED if problem is None else problem.result


# ---------------------------------------------------------------------------------------------
# Server events


@dataclass(frozen=True)
class MissionReplaced:
    """An upload from ``peer`` completed; ``items`` is now the mission, fence or rally list
    (``mission_type``; persist it)."""

    items: tuple[MissionItem, ...]
    peer: Peer
    mission_type: int = MISSION


@dataclass(frozen=True)
class MissionCleared:
    """The mission was cleared (MISSION_CLEAR_ALL, or an upload of 0 items). May repeat when
    the peer retransmits its request. ``mission_type``: which list (a clear of ALL gives one
    event per list)."""

    peer: Peer
    mission_type: int = MISSION


@dataclass(frozen=True)
class UploadFailed:
    """An upload from ``peer`` ended without replacing the mission (the old one stays)."""

    result: int
    reason: MissionTransferError
    peer: Peer
    mission_type: int = MISSION


@dataclass(frozen=True)
class ClearRefused:
    """A MISSION_CLEAR_ALL (or an upload of 0 items) from ``peer`` was refused with
    MAV_MISSION_DENIED: the host had set ``clear_refusal`` to ``reason``."""

    peer: Peer
    reason: str


MissionEvent = MissionReplaced | MissionCleared | UploadFailed | CurrentChanged | ClearRefused


# ---------------------------------------------------------------------------------------------
# Server


class _Up(Enum):
    """Upload state of the server."""

    IDLE = "idle"
    RECEIVING = "receiving"


@dataclass
class _Upload:
    """A staged upload: what has arrived so far, and when we last heard/asked (s)."""

    peer: Peer
    count: int
    items: list[MissionItem] = field(default_factory=list)
    last_progress: float = 0.0
    last_request: float = 0.0
    mission_type: int = MISSION

    @property
    def expected(self) -> int:
        return len(self.items)


@dataclass(frozen=True)
class _Ended:
    """How the last upload ended, to answer a peer that retransmits its final item because our
    MISSION_ACK was lost. ``seq`` None matches any item (after we gave up on the peer)."""

    peer: Peer
    seq: int | None
    result: int
    mission_type: int = MISSION


def _ack(target: Peer, result: int, mission_type: int) -> Msg:
    return mavlink.MAVLink_mission_ack_message(
        target.system, target.component, result, mission_type
    )


class MissionServer:
    """The vehicle side of the mission protocol, for one MAVLink system/component.

    Holds the mission (item 0 is home, by ArduPilot convention; the server stores it like any
    other item) and the current item, and, if ``supported_types`` names them, the fence and
    the rally points (no home item in those: ArduPilot's lists start at their first item).
    Requests for a type it does not keep are answered MAV_MISSION_UNSUPPORTED. A fence upload
    must also hold together (``fence_problem``).

    Time ``now`` is float seconds from the caller's clock. ``rerequest_s`` (1.0 s) and
    ``give_up_s`` (8.0 s) are ArduPilot's upload timeouts. ``max_items``: a MISSION_COUNT
    above it is answered MAV_MISSION_NO_SPACE at once, and starts nothing.

    One upload at a time: a MISSION_COUNT from another peer meanwhile is DENIED, unless the
    host's ``ground_station(peer)`` says the newcomer is an established ground station (it
    sends GCS HEARTBEATs) and the uploader is not: the stalled or hostile upload of a sender
    that never said it was a ground station is then cancelled (OPERATION_CANCELLED to it,
    ``UploadFailed``) and the ground station's starts, rather than being locked out for
    ``give_up_s``. ``ground_station`` None: nobody outranks anybody.
    """

    def __init__(
        self,
        system: int = 1,
        component: int = 1,
        supported_commands: Collection[int] = DEFAULT_COMMANDS,
        *,
        supported_frames: Collection[int] = DEFAULT_FRAMES,
        items: Iterable[MissionItem] = (),
        max_items: int = 0xFFFF,
        rerequest_s: float = ARDUPILOT_REREQUEST_S,
        give_up_s: float = ARDUPILOT_GIVE_UP_S,
        supported_types: Collection[int] = (MISSION,),
        fence: Iterable[MissionItem] = (),
        rally: Iterable[MissionItem] = (),
    ) -> None:
        self.system = system
        self.component = component
        self.supported_commands = frozenset(supported_commands)
        self.supported_frames = frozenset(supported_frames)
        self.max_items = max_items
        self.rerequest_s = rerequest_s
        self.give_up_s = give_up_s
        self.supported_types = frozenset(supported_types) | {MISSION}
        self._stored: dict[int, tuple[MissionItem, ...]] = {t: () for t in self.supported_types}
        for mission_type, given in ((MISSION, items), (FENCE, fence), (RALLY, rally)):
            listed = tuple(given)
            if listed and mission_type not in self.supported_types:
                raise LocalProtocolError(f"initial items of unsupported type {mission_type}")
            for i, item in enumerate(listed):
                if item.seq != i or item.mission_type != mission_type:
                    raise LocalProtocolError(f"initial item {i} has seq {item.seq}")
            if mission_type in self._stored:
                self._stored[mission_type] = listed
        self._current = 0
        self._upload: _Upload | None = None
        self._ended: _Ended | None = None
        self._events: list[MissionEvent] = []
        #: Set by the host while the mission must not be cleared (ArduPilot refuses to clear
        #: a running mission): the reason, which the refusal's event carries.
        self.clear_refusal: str | None = None
        #: Set by the host: whether a peer is an established ground station (class docstring).
        self.ground_station: Callable[[Peer], bool] | None = None

    # -- state -----------------------------------------------------------------------------

    @property
    def items(self) -> tuple[MissionItem, ...]:
        """The stored mission (never a partial upload)."""
        return self._stored[MISSION]

    @property
    def _items(self) -> tuple[MissionItem, ...]:
        return self._stored[MISSION]

    def items_of(self, mission_type: int) -> tuple[MissionItem, ...]:
        """The stored mission, fence or rally list (empty for a type not kept)."""
        return self._stored.get(mission_type, ())

    @property
    def current(self) -> int:
        """The current item's seq (0 after a replace or clear)."""
        return self._current

    @property
    def busy(self) -> bool:
        """An upload is in progress."""
        return self._upload is not None

    @property
    def uploader(self) -> Peer | None:
        """Who the upload in progress is from (None: no upload)."""
        return None if self._upload is None else self._upload.peer

    @property
    def _state(self) -> _Up:
        return _Up.IDLE if self._upload is None else _Up.RECEIVING

    def events(self) -> list[MissionEvent]:
        """The events since the last call, oldest first (and forget them)."""
        out, self._events = self._events, []
        return out

    def set_current(self, seq: int) -> bool:
        """Make ``seq`` the current item; False (and no change) if there is no such item.

        For MAV_CMD_DO_SET_MISSION_CURRENT in the command layer; MISSION_SET_CURRENT arriving
        in ``receive`` comes here too. Send ``current_message()`` afterwards: the spec wants a
        MISSION_CURRENT in answer whether or not the item changed.
        """
        if not 0 <= seq < len(self._items):
            return False
        if seq != self._current:
            self._current = seq
            self._events.append(CurrentChanged(seq))
        return True

    def current_message(self, mission_state: int | None = None, mission_mode: int = 0) -> Msg:
        """MISSION_CURRENT for the present state. ``total`` excludes item 0 (home), per the
        message definition, and is UINT16_MAX with no mission. The executor knows the mission
        state; without it we say NO_MISSION or UNKNOWN."""
        if mission_state is None:
            mission_state = (
                mavlink.MISSION_STATE_NO_MISSION if not self._items
                else mavlink.MISSION_STATE_UNKNOWN
            )  # fmt: skip
        total = len(self._items) - 1 if self._items else 0xFFFF
        return mavlink.MAVLink_mission_current_message(
            self._current, total, mission_state, mission_mode
        )

    # -- input -----------------------------------------------------------------------------

    def receive(self, msg: Msg, now: float) -> list[Msg]:
        """Handle one decoded message from a peer at time ``now`` (s); return the replies."""
        kind = msg.get_type()
        if kind not in _SERVER_KINDS or not self._addressed_to_us(msg):
            return []
        peer = Peer.of(msg)
        if kind == "MISSION_SET_CURRENT":
            return self._on_set_current(msg, peer)
        mission_type = msg.mission_type
        if mission_type not in self.supported_types:
            if kind == "MISSION_CLEAR_ALL" and mission_type == ALL:
                # "Clear all" of every type: every list this vehicle keeps.
                return self._upload_event("CLEAR", msg, peer, now)
            if kind == "MISSION_ACK":
                return []  # never answer an ACK: two cores would ping-pong forever
            return [_ack(peer, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)]
        if kind == "MISSION_REQUEST_LIST":
            return [
                mavlink.MAVLink_mission_count_message(
                    peer.system, peer.component, len(self._stored[mission_type]), mission_type
                )
            ]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_request(msg, peer, legacy=(kind == "MISSION_REQUEST"))
        event = {
            "MISSION_COUNT": "COUNT",
            "MISSION_ITEM_INT": "ITEM",
            "MISSION_ITEM": "ITEM",
            "MISSION_ACK": "ACK",
            "MISSION_CLEAR_ALL": "CLEAR",
        }[kind]
        return self._upload_event(event, msg, peer, now)

    def tick(self, now: float) -> list[Msg]:
        """Advance timers to ``now`` (s): re-request a late item, or give up on the upload."""
        up = self._upload
        if up is None:
            return []
        if now - up.last_progress >= self.give_up_s:
            return self._dispatch("GIVE_UP", None, up.peer, now)
        if now - up.last_request >= self.rerequest_s:
            return self._dispatch("REREQUEST", None, up.peer, now)
        return []

    # -- helpers ---------------------------------------------------------------------------

    def _addressed_to_us(self, msg: Msg) -> bool:
        # 0 is broadcast. Every message this core handles carries a target.
        system_ok = msg.target_system in (0, self.system)
        return system_ok and msg.target_component in (0, self.component)

    def _on_request(self, msg: Msg, peer: Peer, legacy: bool) -> list[Msg]:
        # Downloads are stateless on this side: any peer may read at any time, even during an
        # upload (it reads the old mission, whole). The peer's final MISSION_ACK needs no answer.
        stored = self._stored[msg.mission_type]
        if not 0 <= msg.seq < len(stored):
            return [_ack(peer, mavlink.MAV_MISSION_INVALID_SEQUENCE, msg.mission_type)]
        return [stored[msg.seq].to_message(peer, legacy=legacy)]

    def _on_set_current(self, msg: Msg, peer: Peer) -> list[Msg]:
        if self.set_current(msg.seq):
            return [self.current_message()]
        # Not in the spec for this message; our choice so the requester need not time out.
        return [_ack(peer, mavlink.MAV_MISSION_INVALID_SEQUENCE, MISSION)]

    def _upload_event(self, event: str, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        """Classify an upload-related message into a table event, then dispatch it."""
        up = self._upload
        if event == "ITEM":
            if up is None or peer != up.peer or msg.mission_type != up.mission_type:
                event = "ITEM_OTHER"
            elif msg.seq == up.expected:
                event = "ITEM_EXPECTED"
            elif msg.seq < up.expected:
                event = "ITEM_OLD"
            else:
                event = "ITEM_AHEAD"
        elif up is not None and event in ("COUNT", "ACK", "CLEAR"):
            event += "_SAME" if peer == up.peer else "_OTHER"
            if event == "COUNT_OTHER" and self._outranks(peer, up.peer):
                event = "COUNT_GCS_OVER_OTHER"
        return self._dispatch(event, msg, peer, now)

    def _outranks(self, newcomer: Peer, uploader: Peer) -> bool:
        known = self.ground_station
        return known is not None and known(newcomer) and not known(uploader)

    def _dispatch(self, event: str, msg: Msg | None, peer: Peer, now: float) -> list[Msg]:
        handler = _SERVER_UPLOAD_TABLE.get((self._state, event))
        if handler is None:
            return []
        return handler(self, msg, peer, now)

    def _request(self, up: _Upload, now: float) -> list[Msg]:
        up.last_request = now
        return [
            mavlink.MAVLink_mission_request_int_message(
                up.peer.system, up.peer.component, up.expected, up.mission_type
            )
        ]

    def _end(self, ended: _Ended | None) -> None:
        self._upload = None
        self._ended = ended

    def _fail(self, peer: Peer, seq: int | None, result: int, why: str,
              mission_type: int = MISSION) -> list[Msg]:
        self._end(_Ended(peer, seq, result, mission_type))
        cls = MissionTimeoutError if result == CANCELLED else MissionRejectedError
        self._events.append(UploadFailed(result, cls(why, result), peer, mission_type))
        return [_ack(peer, result, mission_type)]

    def _clear(self, peer: Peer, mission_type: int) -> None:
        for kept in sorted(self._stored):
            if mission_type in (ALL, kept):
                self._stored[kept] = ()
                if kept == MISSION:
                    self._current = 0
                self._events.append(MissionCleared(peer, kept))

    # -- transitions (see _SERVER_UPLOAD_TABLE) -------------------------------------------------

    def _t_start(self, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        count = msg.count
        mission_type = msg.mission_type
        if count == 0:
            if self.clear_refusal is not None and mission_type == MISSION:
                return self._refuse_clear(peer, mission_type)
            self._end(None)
            self._clear(peer, mission_type)
            return [_ack(peer, ACCEPTED, mission_type)]
        if count > self.max_items:
            self._end(None)
            why = f"{count} items do not fit ({self.max_items} at most)"
            self._events.append(
                UploadFailed(
                    mavlink.MAV_MISSION_NO_SPACE,
                    MissionRejectedError(why, mavlink.MAV_MISSION_NO_SPACE),
                    peer,
                    mission_type,
                )
            )
            return [_ack(peer, mavlink.MAV_MISSION_NO_SPACE, mission_type)]
        # self._ended stays: another peer's lost final ACK can still be repeated meanwhile.
        self._upload = _Upload(peer, count, last_progress=now, mission_type=mission_type)
        return self._request(self._upload, now)

    def _t_take_over(self, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        # A ground station's upload replaces one from a sender that never said it was one.
        up = self._upload
        assert up is not None
        why = (f"replaced by an upload from ground station {peer.system}/{peer.component} "
               f"after {up.expected} of {up.count} items")
        self._end(_Ended(up.peer, None, CANCELLED, up.mission_type))
        self._events.append(UploadFailed(CANCELLED, MissionRejectedError(why, CANCELLED),
                                         up.peer, up.mission_type))
        return [_ack(up.peer, CANCELLED, up.mission_type), *self._t_start(msg, peer, now)]

    def _t_deny(self, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        # Busy with someone else's upload. Their transfer is not disturbed.
        return [_ack(peer, mavlink.MAV_MISSION_DENIED, msg.mission_type)]

    def _t_item(self, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        up = self._upload
        assert up is not None
        kind = up.mission_type
        what = {FENCE: "fence item", RALLY: "rally point"}.get(kind, "item")
        try:
            item = MissionItem.from_message(msg)
        except InvalidItemError as exc:
            return self._fail(peer, msg.seq, exc.result, f"{what} {msg.seq}: {exc}", kind)
        commands = {FENCE: FENCE_COMMANDS, RALLY: RALLY_COMMANDS}.get(kind,
                                                                     self.supported_commands)
        problem = item_problem(item, commands, self.supported_frames, up.count)
        if problem is not None:
            why = (f"{what} {item.seq} {command_name(item.command)}: {problem.reason} "
                   f"({_result_name(problem.result)})")
            return self._fail(peer, item.seq, problem.result, why, kind)
        up.items.append(item)
        up.last_progress = now
        if up.expected < up.count:
            return self._request(up, now)
        if kind == FENCE:
            broken = fence_problem(up.items)
            if broken is not None:
                return self._fail(peer, item.seq, mavlink.MAV_MISSION_INVALID,
                                  f"fence: {broken} (MAV_MISSION_INVALID)", kind)
        # The last item: swap the whole list in at once.
        self._stored[kind] = tuple(up.items)
        if kind == MISSION:
            self._current = 0
        self._end(_Ended(peer, item.seq, ACCEPTED, kind))
        self._events.append(MissionReplaced(self._stored[kind], peer, kind))
        return [_ack(peer, ACCEPTED, kind)]

    def _t_ignore(self, msg: Msg | None, peer: Peer, now: float) -> list[Msg]:
        return []

    def _t_rerequest(self, msg: Msg | None, peer: Peer, now: float) -> list[Msg]:
        assert self._upload is not None
        return self._request(self._upload, now)

    def _t_give_up(self, msg: Msg | None, peer: Peer, now: float) -> list[Msg]:
        up = self._upload
        assert up is not None
        why = f"no item {up.expected} of {up.count} for {self.give_up_s:g} s"
        # The peer will come back, if at all, with whatever item it sent last: match any.
        return self._fail(peer, None, CANCELLED, why)

    def _t_peer_cancel(self, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        # The uploader sent MISSION_ACK mid-transfer: it is cancelling (spec). No answer.
        up = self._upload
        assert up is not None
        result = msg.type if msg.type != ACCEPTED else CANCELLED
        self._end(None)
        why = f"cancelled by the uploader ({_result_name(msg.type)})"
        self._events.append(UploadFailed(result, MissionRejectedError(why, result), peer,
                                         up.mission_type))
        return []

    def _refuse_clear(self, peer: Peer, mission_type: int) -> list[Msg]:
        assert self.clear_refusal is not None
        self._events.append(ClearRefused(peer, self.clear_refusal))
        return [_ack(peer, mavlink.MAV_MISSION_DENIED, mission_type)]

    def _t_clear(self, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        if self.clear_refusal is not None and msg.mission_type in (MISSION, ALL):
            return self._refuse_clear(peer, msg.mission_type)
        if self._upload is not None:  # the uploader itself clears: its upload is over
            self._upload = None
        self._ended = None
        self._clear(peer, msg.mission_type)
        return [_ack(peer, ACCEPTED, msg.mission_type)]

    def _t_repeat_ack(self, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        # A retransmitted final item: the peer lost our MISSION_ACK. Say it again.
        ended = self._ended
        if ended is not None and ended.peer == peer and ended.seq in (None, msg.seq):
            return [_ack(peer, ended.result, ended.mission_type)]
        return []


_SERVER_KINDS = frozenset(
    {
        "MISSION_COUNT",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "MISSION_ACK",
        "MISSION_CLEAR_ALL",
        "MISSION_REQUEST_LIST",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_SET_CURRENT",
    }
)

_ServerHandler = Callable[[MissionServer, Msg | None, Peer, float], list[Msg]]

#: The server's upload state machine: (state, event) -> transition. Events: COUNT, ITEM_*,
#: ACK_*, CLEAR_* from a peer (_SAME = the uploader, _OTHER = anyone else; COUNT_GCS_OVER_OTHER
#: = an established ground station while the uploader is not one); REREQUEST and GIVE_UP from
#: tick(). Pairs not listed are ignored.
_SERVER_UPLOAD_TABLE: dict[tuple[_Up, str], _ServerHandler] = {
    (_Up.IDLE, "COUNT"): MissionServer._t_start,
    (_Up.IDLE, "CLEAR"): MissionServer._t_clear,
    (_Up.IDLE, "ITEM_OTHER"): MissionServer._t_repeat_ack,
    (_Up.RECEIVING, "COUNT_SAME"): MissionServer._t_start,  # the uploader restarts
    (_Up.RECEIVING, "COUNT_OTHER"): MissionServer._t_deny,
    (_Up.RECEIVING, "COUNT_GCS_OVER_OTHER"): MissionServer._t_take_over,
    (_Up.RECEIVING, "ITEM_EXPECTED"): MissionServer._t_item,
    (_Up.RECEIVING, "ITEM_OLD"): MissionServer._t_ignore,  # duplicate
    (_Up.RECEIVING, "ITEM_AHEAD"): MissionServer._t_rerequest,  # out of order: ask again
    (_Up.RECEIVING, "ITEM_OTHER"): MissionServer._t_repeat_ack,
    (_Up.RECEIVING, "ACK_SAME"): MissionServer._t_peer_cancel,
    (_Up.RECEIVING, "CLEAR_SAME"): MissionServer._t_clear,
    (_Up.RECEIVING, "CLEAR_OTHER"): MissionServer._t_deny,
    (_Up.RECEIVING, "REREQUEST"): MissionServer._t_rerequest,
    (_Up.RECEIVING, "GIVE_UP"): MissionServer._t_give_up,
}


# ---------------------------------------------------------------------------------------------
# Client


class Operation(Enum):
    """What a MissionClient is doing."""

    UPLOAD = "upload"
    DOWNLOAD = "download"
    CLEAR = "clear"
    SET_CURRENT = "set_current"


@dataclass(frozen=True)
class TransferResult:
    """How a client operation ended.

    ``result`` is the MAV_MISSION_RESULT (the vehicle's, or OPERATION_CANCELLED for a timeout
    or a local cancel); ``items`` the downloaded mission (None for other operations);
    ``reason`` the MissionTransferError for a remote failure (None on success or local
    cancel).
    """

    operation: Operation
    ok: bool
    result: int
    mission_type: int = MISSION
    items: tuple[MissionItem, ...] | None = None
    reason: MissionTransferError | None = None


@dataclass(frozen=True)
class MissionTimeouts:
    """Client timeouts (s) and retries.

    ack_s: waiting for a MISSION_COUNT, MISSION_REQUEST, MISSION_ACK or MISSION_CURRENT (spec
    default and QGC: 1.5 s). item_s: waiting for a requested item in a download (spec and QGC:
    0.25 s). retries: resends before giving up (spec, QGC, MAVSDK: 5).
    """

    ack_s: float = SPEC_ACK_TIMEOUT_S
    item_s: float = SPEC_ITEM_TIMEOUT_S
    retries: int = SPEC_RETRIES


class _St(Enum):
    """Client state."""

    IDLE = "idle"
    UPLOAD = "upload"  # COUNT sent; answering requests until the MISSION_ACK
    DOWNLOAD_COUNT = "download_count"  # REQUEST_LIST sent; waiting for MISSION_COUNT
    DOWNLOAD_ITEMS = "download_items"  # requesting items
    CLEAR = "clear"  # CLEAR_ALL sent; waiting for MISSION_ACK
    SET_CURRENT = "set_current"  # SET_CURRENT sent; waiting for MISSION_CURRENT


_OP_OF = {
    _St.UPLOAD: Operation.UPLOAD,
    _St.DOWNLOAD_COUNT: Operation.DOWNLOAD,
    _St.DOWNLOAD_ITEMS: Operation.DOWNLOAD,
    _St.CLEAR: Operation.CLEAR,
    _St.SET_CURRENT: Operation.SET_CURRENT,
}


class MissionClient:
    """The ground side of the mission protocol, talking to one vehicle ``target``.

    ``own``, if given, is this ground station's system/component: messages addressed to
    someone else are dropped (as MAVSDK does). ``download_window`` is how many item requests
    may be in flight in a download (1 as the spec, QGC and MAVSDK; MAVProxy uses 5);
    ``upload_window`` how many items answer one request in an upload (1 as the spec: the item
    asked for; n: also the n - 1 after it).
    """

    def __init__(
        self,
        target: Peer,
        own: Peer | None = None,
        *,
        timeouts: MissionTimeouts | None = None,
        download_window: int = 1,
        upload_window: int = 1,
    ) -> None:
        if download_window < 1 or upload_window < 1:
            raise LocalProtocolError("download_window and upload_window must be at least 1")
        self.upload_window = upload_window
        self.target = target
        self.own = own
        self.timeouts = timeouts if timeouts is not None else MissionTimeouts()
        self.download_window = download_window
        self._rtt_s = 0.0
        self._state = _St.IDLE
        self._result: TransferResult | None = None
        self._mission_type = MISSION
        self._deadline = math.inf
        self._retries = 0
        # upload
        self._items: tuple[MissionItem, ...] = ()
        self._highest_legacy = False  # the highest item went out as a legacy MISSION_ITEM
        self._highest_sent = -1
        self._last_out = False  # the last item has gone out (asked for, or sent ahead)
        self._repeats = 0  # requests since the vehicle last asked for a new item
        # download
        self._got: list[MissionItem | None] = []
        self._in_flight: dict[int, tuple[float, int]] = {}  # seq -> (sent at s, sends)
        self._next = 0
        # set current
        self._seq = 0

    # -- state -----------------------------------------------------------------------------

    @property
    def result(self) -> TransferResult | None:
        """None while an operation runs (or before the first); then how it ended."""
        return self._result

    @property
    def busy(self) -> bool:
        return self._state is not _St.IDLE

    @property
    def progress(self) -> tuple[int, int]:
        """(items done, items in all) of the running upload or download."""
        if self._state is _St.UPLOAD:
            return (self._highest_sent + 1, len(self._items))
        if self._state is _St.DOWNLOAD_ITEMS:
            return (sum(i is not None for i in self._got), len(self._got))
        return (0, 0)

    def set_round_trip(self, rtt_s: float) -> None:
        """Tell the client the link's round trip (s); timeouts become max(default, 4·rtt),
        so a slow 40 MHz link does not time out on every item."""
        if not (math.isfinite(rtt_s) and rtt_s >= 0):
            raise LocalProtocolError(f"round trip must be a finite >= 0 s, not {rtt_s}")
        self._rtt_s = rtt_s

    @property
    def ack_timeout_s(self) -> float:
        return max(self.timeouts.ack_s, 4 * self._rtt_s)

    @property
    def item_timeout_s(self) -> float:
        return max(self.timeouts.item_s, 4 * self._rtt_s)

    # -- operations ------------------------------------------------------------------------

    def start_upload(
        self, items: Sequence[MissionItem], now: float, mission_type: int = MISSION
    ) -> list[Msg]:
        """Begin uploading ``items`` (seq 0..n-1, in order; an empty list clears)."""
        for i, item in enumerate(items):
            if item.seq != i:
                raise LocalProtocolError(f"item {i} has seq {item.seq}; renumber the items")
            if item.mission_type != mission_type:
                raise LocalProtocolError(f"item {i} has mission_type {item.mission_type}")
        if len(items) > 0xFFFF:
            raise LocalProtocolError(f"{len(items)} items do not fit MISSION_COUNT")
        self._begin(_St.UPLOAD, mission_type, now)
        self._items = tuple(items)
        self._highest_legacy = False
        self._highest_sent = -1
        self._last_out = not items  # an empty upload (a clear) is answered at once
        self._repeats = 0
        return [self._count_message()]

    def start_download(self, now: float, mission_type: int = MISSION) -> list[Msg]:
        """Begin downloading the vehicle's mission."""
        self._begin(_St.DOWNLOAD_COUNT, mission_type, now)
        self._got = []
        self._in_flight = {}
        self._next = 0
        return [self._request_list_message()]

    def start_clear(self, now: float, mission_type: int = MISSION) -> list[Msg]:
        """Begin clearing the vehicle's mission."""
        self._begin(_St.CLEAR, mission_type, now)
        return [self._clear_message()]

    def start_set_current(self, seq: int, now: float) -> list[Msg]:
        """Ask the vehicle to make item ``seq`` current; done when its MISSION_CURRENT says so."""
        if not 0 <= seq <= 0xFFFF:
            raise LocalProtocolError(f"seq {seq} does not fit MISSION_SET_CURRENT")
        self._begin(_St.SET_CURRENT, MISSION, now)
        self._seq = seq
        return [self._set_current_message()]

    def cancel(self, now: float) -> list[Msg]:
        """Abandon the running operation (result: not ok, OPERATION_CANCELLED, no reason)."""
        if self._state is _St.IDLE:
            return []
        out = self._cancel_messages()
        self._finish(False, CANCELLED)
        return out

    # -- input -----------------------------------------------------------------------------

    def receive(self, msg: Msg, now: float) -> list[Msg]:
        """Handle one decoded message at ``now`` (s); return what to send."""
        if self._state is _St.IDLE or not self._from_target(msg):
            return []
        if getattr(msg, "mission_type", self._mission_type) != self._mission_type:
            return []
        handler = _CLIENT_TABLE.get((self._state, msg.get_type()))
        return handler(self, msg, now) if handler is not None else []

    def tick(self, now: float) -> list[Msg]:
        """Advance timers to ``now`` (s): resend, or give up after the retries."""
        if self._state is _St.IDLE:
            return []
        if self._state is _St.DOWNLOAD_ITEMS:
            return self._tick_items(now)
        if now < self._deadline:
            return []
        if self._retries >= self.timeouts.retries:
            return self._time_out(self._waiting_for())
        self._retries += 1
        self._deadline = now + self.ack_timeout_s
        return _CLIENT_TABLE[(self._state, "TIMEOUT")](self, None, now)

    # -- helpers ---------------------------------------------------------------------------

    def _begin(self, state: _St, mission_type: int, now: float) -> None:
        if self._state is not _St.IDLE:
            raise LocalProtocolError(
                f"a mission {_OP_OF[self._state].value} is running; wait for its result"
            )
        self._state = state
        self._mission_type = mission_type
        self._result = None
        self._retries = 0
        self._deadline = now + self.ack_timeout_s

    def _from_target(self, msg: Msg) -> bool:
        if msg.get_srcSystem() != self.target.system:
            return False
        if self.target.component not in (0, msg.get_srcComponent()):
            return False
        if self.own is not None and hasattr(msg, "target_system"):
            if msg.target_system not in (0, self.own.system):
                return False
            if msg.target_component not in (0, self.own.component):
                return False
        return True

    def _finish(
        self,
        ok: bool,
        result: int,
        items: tuple[MissionItem, ...] | None = None,
        reason: MissionTransferError | None = None,
    ) -> None:
        self._result = TransferResult(
            _OP_OF[self._state], ok, result, self._mission_type, items, reason
        )
        self._state = _St.IDLE
        self._deadline = math.inf
        self._in_flight = {}

    def _waiting_for(self) -> str:
        if self._state is _St.UPLOAD:
            return (
                "MISSION_ACK" if self._last_out else "MISSION_REQUEST"
            )  # fmt: skip
        return {
            _St.DOWNLOAD_COUNT: "MISSION_COUNT",
            _St.CLEAR: "MISSION_ACK",
            _St.SET_CURRENT: "MISSION_CURRENT",
        }[self._state]

    def _time_out(self, waiting_for: str) -> list[Msg]:
        out = self._cancel_messages()
        why = f"timed out waiting for {waiting_for} after {self.timeouts.retries} retries"
        self._finish(False, CANCELLED, reason=MissionTimeoutError(why, CANCELLED))
        return out

    def _cancel_messages(self) -> list[Msg]:
        # The spec's way to cancel a transfer: tell the vehicle, so it need not wait 8 s.
        if self._state in (_St.UPLOAD, _St.DOWNLOAD_ITEMS):
            return [_ack(self.target, CANCELLED, self._mission_type)]
        return []

    def _count_message(self) -> Msg:
        t = self.target
        return mavlink.MAVLink_mission_count_message(
            t.system, t.component, len(self._items), self._mission_type
        )

    def _request_list_message(self) -> Msg:
        t = self.target
        return mavlink.MAVLink_mission_request_list_message(
            t.system, t.component, self._mission_type
        )

    def _clear_message(self) -> Msg:
        t = self.target
        return mavlink.MAVLink_mission_clear_all_message(t.system, t.component, self._mission_type)

    def _set_current_message(self) -> Msg:
        t = self.target
        return mavlink.MAVLink_mission_set_current_message(t.system, t.component, self._seq)

    def _request_item(self, seq: int, now: float) -> Msg:
        _, sends = self._in_flight.get(seq, (now, 0))
        self._in_flight[seq] = (now, sends + 1)
        t = self.target
        return mavlink.MAVLink_mission_request_int_message(
            t.system, t.component, seq, self._mission_type
        )

    def _fill_window(self, now: float) -> list[Msg]:
        out: list[Msg] = []
        while len(self._in_flight) < self.download_window and self._next < len(self._got):
            if self._got[self._next] is None and self._next not in self._in_flight:
                out.append(self._request_item(self._next, now))
            self._next += 1
        return out

    def _tick_items(self, now: float) -> list[Msg]:
        out: list[Msg] = []
        timeout = self.item_timeout_s
        for seq, (sent_at, sends) in sorted(self._in_flight.items()):
            if now - sent_at < timeout:
                continue
            if sends > self.timeouts.retries:
                return self._time_out(f"MISSION_ITEM_INT {seq}")
            out.append(self._request_item(seq, now))  # re-request the gap
        return out

    # -- transitions (see _CLIENT_TABLE) -------------------------------------------------------

    def _u_request(self, msg: Msg, now: float) -> list[Msg]:
        seq = msg.seq
        if not 0 <= seq < len(self._items):
            return []  # not an item we have: a stale or corrupt request
        legacy = msg.get_type() == "MISSION_REQUEST"
        if seq > self._highest_sent:
            self._repeats = 0
        else:
            self._repeats += 1
            if self._repeats > MAX_REPEATED_REQUESTS:
                why = (f"vehicle asked {self._repeats} times for items already sent (item "
                       f"{seq}, after item {self._highest_sent}) without asking for a new one")
                out = self._cancel_messages()
                self._finish(False, CANCELLED, reason=MissionTransferError(why, CANCELLED))
                return out
        if seq >= self._highest_sent:
            self._highest_sent = seq
            self._highest_legacy = legacy
        self._retries = 0
        self._deadline = now + self.ack_timeout_s
        # With an upload window of n, the n - 1 items after the one asked for go too: the
        # vehicle has the next before it asks, so a lost request costs nothing, and a lossy
        # link moves at one-way latency rather than a round trip per item. The vehicle
        # ignores what it already has (ArduPilot answers INVALID_SEQUENCE, a nudge here).
        last = min(seq + self.upload_window, len(self._items)) - 1
        self._last_out = self._last_out or last == len(self._items) - 1
        return [self._items[j].to_message(self.target, legacy=legacy)
                for j in range(seq, last + 1)]

    def _u_ack(self, msg: Msg, now: float) -> list[Msg]:
        if msg.type == ACCEPTED:
            # Accept only once the last item has gone out: an earlier ACCEPTED is a stale
            # duplicate from a previous transfer (this dialect has no opaque_id to tell).
            if not self._last_out:
                return []
            self._finish(True, ACCEPTED)
        elif msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
            # ArduPilot answers an item out of sequence so and keeps the transfer open (it then
            # asks again for the one it expects): a nudge, not a refusal.
            return []
        elif msg.type == CANCELLED:
            # ArduPilot (and our server) cancel an upload only when they give up waiting.
            why = "vehicle timed out waiting for an item and cancelled the upload"
            self._finish(False, CANCELLED, reason=MissionTimeoutError(why, CANCELLED))
        else:
            why = f"vehicle refused the upload: {_result_name(msg.type)}"
            self._finish(False, msg.type, reason=MissionRejectedError(why, msg.type))
        return []

    def _u_timeout(self, msg: None, now: float) -> list[Msg]:
        if self._highest_sent < 0:
            return [self._count_message()]  # the COUNT (or the first request) was lost
        # Our item, or the vehicle's next request or ACK, was lost. Resend the highest item
        # asked for (not the last: a late duplicate request may have been answered since),
        # and the one after it: if what was lost is the vehicle's request for that next
        # item, it arrives now instead of after the vehicle's own re-request; if our item was
        # lost, the one ahead makes the vehicle ask again at once (ours re-requests, ArduPilot
        # answers INVALID_SEQUENCE and asks again). If it already has everything, it repeats
        # its ACK.
        seq = self._highest_sent
        out = [self._items[seq].to_message(self.target, legacy=self._highest_legacy)]
        if seq + 1 < len(self._items):
            out.append(self._items[seq + 1].to_message(self.target, legacy=self._highest_legacy))
            self._last_out = self._last_out or seq + 1 == len(self._items) - 1
        return out

    def _d_count(self, msg: Msg, now: float) -> list[Msg]:
        count = msg.count
        if count == 0:
            self._finish(True, ACCEPTED, items=())
            return [_ack(self.target, ACCEPTED, self._mission_type)]
        self._state = _St.DOWNLOAD_ITEMS
        self._got = [None] * count
        self._next = 0
        return self._fill_window(now)

    def _d_count_again(self, msg: Msg, now: float) -> list[Msg]:
        # The same count again answers a resent MISSION_REQUEST_LIST. Another count means the
        # vehicle's mission changed under us: what we have is part of a mission it no longer
        # holds, and carrying on would return a mix of two missions.
        if msg.count == len(self._got):
            return []
        why = (f"vehicle changed its mission count mid-download ({len(self._got)}, then "
               f"{msg.count}); download again")
        out = self._cancel_messages()
        self._finish(False, mavlink.MAV_MISSION_ERROR, reason=MissionTransferError(
            why, mavlink.MAV_MISSION_ERROR))
        return out

    def _d_item(self, msg: Msg, now: float) -> list[Msg]:
        try:
            item = MissionItem.from_message(msg)
        except InvalidItemError:
            return []  # unusable; the request times out and is sent again
        seq = item.seq
        if not 0 <= seq < len(self._got) or self._got[seq] is not None:
            return []  # duplicate or not ours
        self._got[seq] = item
        self._in_flight.pop(seq, None)
        if all(i is not None for i in self._got):
            items = tuple(i for i in self._got if i is not None)
            self._finish(True, ACCEPTED, items=items)
            return [_ack(self.target, ACCEPTED, self._mission_type)]
        return self._fill_window(now)

    def _nack(self, msg: Msg, now: float) -> list[Msg]:
        # For download, clear and set-current: an error ACK ends it; an ACCEPTED one is the
        # answer only to a clear (else it is stale and ignored).
        if msg.type == ACCEPTED:
            if self._state is _St.CLEAR:
                self._finish(True, ACCEPTED)
            return []
        why = f"vehicle refused the {_OP_OF[self._state].value}: {_result_name(msg.type)}"
        self._finish(False, msg.type, reason=MissionRejectedError(why, msg.type))
        return []

    def _c_current(self, msg: Msg, now: float) -> list[Msg]:
        if msg.seq == self._seq:
            self._finish(True, ACCEPTED)
        return []  # a streamed MISSION_CURRENT from before our request: keep waiting

    def _resend_list(self, msg: None, now: float) -> list[Msg]:
        return [self._request_list_message()]

    def _resend_clear(self, msg: None, now: float) -> list[Msg]:
        return [self._clear_message()]

    def _resend_set_current(self, msg: None, now: float) -> list[Msg]:
        return [self._set_current_message()]


_ClientHandler = Callable[[MissionClient, Msg | None, float], list[Msg]]

#: The client's state machine: (state, message type or TIMEOUT) -> transition. TIMEOUT means
#: the ack timeout passed with retries left (DOWNLOAD_ITEMS has per-item timers instead).
#: Pairs not listed are ignored.
_CLIENT_TABLE: dict[tuple[_St, str], _ClientHandler] = {
    (_St.UPLOAD, "MISSION_REQUEST_INT"): MissionClient._u_request,
    (_St.UPLOAD, "MISSION_REQUEST"): MissionClient._u_request,
    (_St.UPLOAD, "MISSION_ACK"): MissionClient._u_ack,
    (_St.UPLOAD, "TIMEOUT"): MissionClient._u_timeout,
    (_St.DOWNLOAD_COUNT, "MISSION_COUNT"): MissionClient._d_count,
    (_St.DOWNLOAD_COUNT, "MISSION_ACK"): MissionClient._nack,
    (_St.DOWNLOAD_COUNT, "TIMEOUT"): MissionClient._resend_list,
    (_St.DOWNLOAD_ITEMS, "MISSION_COUNT"): MissionClient._d_count_again,
    (_St.DOWNLOAD_ITEMS, "MISSION_ITEM_INT"): MissionClient._d_item,
    (_St.DOWNLOAD_ITEMS, "MISSION_ITEM"): MissionClient._d_item,
    (_St.DOWNLOAD_ITEMS, "MISSION_ACK"): MissionClient._nack,
    (_St.CLEAR, "MISSION_ACK"): MissionClient._nack,
    (_St.CLEAR, "TIMEOUT"): MissionClient._resend_clear,
    (_St.SET_CURRENT, "MISSION_CURRENT"): MissionClient._c_current,
    (_St.SET_CURRENT, "MISSION_ACK"): MissionClient._nack,
    (_St.SET_CURRENT, "TIMEOUT"): MissionClient._resend_set_current,
}
