"""Mission items and their validation, shared by both sides of the mission protocol.

``MissionItem`` mirrors MISSION_ITEM_INT (and reads the legacy MISSION_ITEM); ``validate_item``
and ``item_problem`` judge one item against a vehicle's commands and frames, ``fence_problem``
a whole fence. The server (``protocols.mission_server``) and the client
(``protocols.mission_client``) build on this; ``protocols.mission`` is the public surface.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, fields
from typing import TypeAlias

from protocols.base import Peer, RemoteProtocolError, mavlink

__all__ = [
    "DEFAULT_COMMANDS",
    "DEFAULT_FRAMES",
    "DIALECT_COMMANDS",
    "FENCE_COMMANDS",
    "RALLY_COMMANDS",
    "InvalidItemError",
    "ItemProblem",
    "MissionItem",
    "MissionRejectedError",
    "MissionTimeoutError",
    "MissionTransferError",
    "ack_message",
    "command_name",
    "fence_problem",
    "item_problem",
    "result_name",
    "validate_item",
]

# pymavlink ships no types: a message is Any, named for the reader.
Msg: TypeAlias = mavlink.MAVLink_message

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


def result_name(result: int) -> str:
    """``MAV_MISSION_DENIED`` for 3; a readable fallback for a value the dialect lacks."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT({result})"


def ack_message(target: Peer, result: int, mission_type: int) -> Msg:
    """The MISSION_ACK carrying ``result`` to ``target``."""
    return mavlink.MAVLink_mission_ack_message(
        target.system, target.component, result, mission_type
    )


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
    return str(entry.name).removeprefix("MAV_CMD_")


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
