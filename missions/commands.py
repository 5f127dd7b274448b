"""MAVLink commands in a plan: their names, their frames, and what a kept command does.

A mission file's item that no typed plan item says exactly becomes a ``Command`` (the raw
MAVLink item, kept as it was) so that every file converts without loss; a DO_JUMP becomes a
``Jump`` whose target is a phase item, not a seq. This module

- names commands and frames as the TOML format writes them (``command_text(183)`` is
  "DO_SET_SERVO", ``frame_text(3)`` is "GLOBAL_RELATIVE_ALT"; both read back with or without
  the ``MAV_CMD_`` / ``MAV_FRAME_`` prefix, or as numbers);
- turns a Command into its MissionItem and back (``command_item``, ``command_from_item``);
- says what a Command does for the planning rules and the estimate (``planning_item``): a
  NAV_TAKEOFF at "here" is a takeoff, a NAV_WAYPOINT with an acceptance radius or in an
  absolute-altitude frame a waypoint, a NAV_SPLINE_WAYPOINT a waypoint (the vehicle flies it
  straight), NAV_LOITER_TURNS a loiter of the time its circles take at the default speed, a
  DO_CHANGE_SPEED of any speed type a speed change, a DO_JUMP by seq a jump. What has no such
  meaning (a servo, a camera, a gripper) stays the Command: it takes no time and goes nowhere.
"""

from __future__ import annotations

import math
from functools import cache

from missions.model import (
    ChangeSpeed,
    Command,
    Delay,
    Domain,
    Item,
    Jump,
    Land,
    LatLon,
    Loiter,
    ReturnToLaunch,
    Takeoff,
    Waypoint,
)
from missions.performance import DEFAULT
from protocols.base import mavlink as mav
from protocols.mission import DIALECT_COMMANDS, MissionItem
from world.geo import Home

__all__ = [
    "ABSOLUTE_FRAMES",
    "RELATIVE_FRAMES",
    "command_from_item",
    "command_item",
    "command_number",
    "command_text",
    "frame_number",
    "frame_text",
    "is_positional",
    "planning_item",
]

RELATIVE_FRAMES = frozenset({mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                             mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
ABSOLUTE_FRAMES = frozenset({mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT})
_LOCAL_FRAMES = frozenset({mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_ENU,
                           mav.MAV_FRAME_LOCAL_OFFSET_NED, mav.MAV_FRAME_BODY_NED,
                           mav.MAV_FRAME_BODY_OFFSET_NED, mav.MAV_FRAME_BODY_FRD,
                           mav.MAV_FRAME_LOCAL_FRD, mav.MAV_FRAME_LOCAL_FLU})

#: Navigation commands with a position (x, y, z), as the vehicle's executor flies them.
_NAV_AT = frozenset({mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_SPLINE_WAYPOINT,
                     mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_LOITER_TURNS,
                     mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_NAV_TAKEOFF,
                     mav.MAV_CMD_NAV_LAND})
_LOITERS = frozenset({mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_LOITER_TURNS,
                      mav.MAV_CMD_NAV_LOITER_UNLIM})
#: The executor's circle radius for LOITER_TURNS with radius 0 (CIRCLE_RADIUS's default).
_CIRCLE_RADIUS_M = 5.0
_SPEED_KEYS: dict[int, str] = {
    mav.SPEED_TYPE_AIRSPEED: "speed_m_s", mav.SPEED_TYPE_GROUNDSPEED: "speed_m_s",
    mav.SPEED_TYPE_CLIMB_SPEED: "up_m_s", mav.SPEED_TYPE_DESCENT_SPEED: "down_m_s"}


# -- names ------------------------------------------------------------------------------------


@cache
def _command_names() -> dict[str, int]:
    out: dict[str, int] = {}
    for value, entry in mav.enums["MAV_CMD"].items():
        if value in DIALECT_COMMANDS:
            out[entry.name.removeprefix("MAV_CMD_")] = value
    return out


@cache
def _frame_names() -> dict[str, int]:
    return {entry.name.removeprefix("MAV_FRAME_"): value
            for value, entry in mav.enums["MAV_FRAME"].items()
            if not entry.name.endswith("ENUM_END")}


def command_text(command: int) -> str | int:
    """"DO_SET_SERVO" for 183; the number itself for a command the dialect lacks."""
    entry = mav.enums["MAV_CMD"].get(command)
    if command in DIALECT_COMMANDS and entry is not None:
        name: str = entry.name
        return name.removeprefix("MAV_CMD_")
    return command


def command_number(value: object) -> int | None:
    """183 for "DO_SET_SERVO", "MAV_CMD_DO_SET_SERVO" or 183 (0..65535); None if unknown."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value if 0 <= value <= 0xFFFF else None
    if isinstance(value, str):
        return _command_names().get(value.strip().upper().removeprefix("MAV_CMD_"))
    return None


def command_choices() -> list[str]:
    return sorted(_command_names())


def frame_text(frame: int) -> str | int:
    """The name a file writes for an in-memory frame ("GLOBAL_RELATIVE_ALT" for 3 and 6)."""
    from missions.wpl import file_frame

    written = file_frame(frame)
    entry = mav.enums["MAV_FRAME"].get(written)
    return entry.name.removeprefix("MAV_FRAME_") if entry is not None else written


def frame_number(value: object) -> int | None:
    """The in-memory frame for "GLOBAL_RELATIVE_ALT", "MAV_FRAME_MISSION" or a number."""
    from missions.wpl import memory_frame

    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return memory_frame(value) if 0 <= value <= 0xFF else None
    if isinstance(value, str):
        number = _frame_names().get(value.strip().upper().removeprefix("MAV_FRAME_"))
        return None if number is None else memory_frame(number)
    return None


def frame_choices() -> list[str]:
    return sorted(_frame_names())


def describe(command: int) -> str:
    """"DO_SET_SERVO (183)" for messages; "command 31000" for a number the dialect lacks."""
    text = command_text(command)
    return f"{text} ({command})" if isinstance(text, str) else f"command {command}"


# -- Command <-> MissionItem ------------------------------------------------------------------


def command_item(cmd: Command, seq: int) -> MissionItem:
    """The Command as mission item ``seq``."""
    p1, p2, p3, p4 = cmd.params
    return MissionItem(seq=seq, frame=cmd.frame, command=cmd.command,
                       autocontinue=cmd.autocontinue, param1=p1, param2=p2, param3=p3,
                       param4=p4, x=cmd.x, y=cmd.y, z=cmd.z)


def command_from_item(mi: MissionItem) -> Command:
    """A mission item kept as it is (its seq and current flag aside)."""
    return Command(command=mi.command, frame=mi.frame,
                   params=(mi.param1, mi.param2, mi.param3, mi.param4), x=mi.x, y=mi.y, z=mi.z,
                   autocontinue=mi.autocontinue)


def is_positional(command: int, frame: int) -> bool:
    """x and y are a latitude and longitude the vehicle flies to (a global frame)."""
    return command in _NAV_AT and frame in RELATIVE_FRAMES | ABSOLUTE_FRAMES


def xy_scale(frame: int) -> float:
    """degE7 (1e7) in global frames and MAV_FRAME_MISSION; metres·1e4 in local frames."""
    return 1e4 if frame in _LOCAL_FRAMES else 1e7


# -- what a Command does ----------------------------------------------------------------------


def planning_item(item: Item, medium: Domain, home: Home, seq_offset: int = 1,
                  count: int | None = None) -> Item:
    """What ``item`` does, as the typed item the rules and the estimate know (the item itself
    if it is typed, or a Command that has no typed meaning). ``seq_offset``: the seq of the
    phase's first item (1 + the phase's speed items), to read a DO_JUMP's target seq as an
    item; ``count``: the phase's number of items."""
    if not isinstance(item, Command):
        return item
    c, (p1, p2, p3, _p4) = item.command, item.params
    if c in _NAV_AT:
        if item.frame not in RELATIVE_FRAMES | ABSOLUTE_FRAMES or not math.isfinite(item.z) \
                or abs(item.x) > 90 * 10**7 or abs(item.y) > 180 * 10**7:
            return item  # check says why (a terrain frame, a NaN altitude ...)
        z = item.z - home.alt_m if item.frame in ABSOLUTE_FRAMES else item.z
        pos = None if item.x == 0 and item.y == 0 else LatLon(item.x / 1e7, item.y / 1e7)
        aerial = medium is Domain.AERIAL
        if c == mav.MAV_CMD_NAV_TAKEOFF:
            return Takeoff(alt_m=z)
        if c == mav.MAV_CMD_NAV_LAND:
            return Land(position=pos)
        hold = p1 if math.isfinite(p1) and p1 > 0 else 0.0
        if c in _LOITERS:
            if c == mav.MAV_CMD_NAV_LOITER_TURNS:
                radius = abs(p3) if math.isfinite(p3) and abs(p3) >= 1.0 else _CIRCLE_RADIUS_M
                # the default WPNAV_SPEED / AQUA_SPEED
                speeds = DEFAULT.aerial_speeds if aerial else DEFAULT.aquatic_speeds
                speed = speeds.speed_m_s
                turns = p1 if math.isfinite(p1) and p1 > 0 else 0.0
                hold = turns * 2 * math.pi * radius / speed
            elif c == mav.MAV_CMD_NAV_LOITER_UNLIM:
                hold = 0.0  # check warns: it holds until the ground station moves it on
            if aerial:
                # the executor loiters at the current height for an altitude of 0
                return Loiter(time_s=hold, position=pos, alt_m=None if z == 0.0 else z)
            if z > 0.0:
                return Loiter(time_s=hold, position=pos, alt_m=z)
            return Loiter(time_s=hold, position=pos, depth_m=0.0 - z)
        # NAV_WAYPOINT, NAV_SPLINE_WAYPOINT (flown as straight legs); None: "here". A plan's
        # Waypoint always has a position; only this planning view has one at "here", which
        # the rules and the estimate read as the vehicle's position (Estimator._xy), hence
        # the ignores: widening Waypoint.position would untype every plan's waypoints.
        if aerial or z > 0.0:
            return Waypoint(position=pos, alt_m=z, hold_s=hold)  # type: ignore[arg-type]
        return Waypoint(position=pos, depth_m=0.0 - z, hold_s=hold)  # type: ignore[arg-type]
    if c == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return ReturnToLaunch()
    if c == mav.MAV_CMD_NAV_DELAY:
        return Delay(time_s=p1 if math.isfinite(p1) and p1 >= 0 else 0.0)
    if c == mav.MAV_CMD_DO_CHANGE_SPEED:
        key = _SPEED_KEYS.get(int(p1)) if math.isfinite(p1) else None
        if key is not None and math.isfinite(p2) and p2 > 0:
            return ChangeSpeed.one(key, p2)
        return item  # -1 / -2: no change
    if c == mav.MAV_CMD_DO_JUMP:
        target = jump_index(item, seq_offset, count)
        if target is not None and math.isfinite(p2) and p2 == int(p2):
            return Jump(to_item=target, repeat=int(p2), frame=item.frame)
        return item
    return item


def jump_index(item: Command, seq_offset: int, count: int | None) -> int | None:
    """The phase item a DO_JUMP Command's target seq names, if it names one."""
    target = item.params[0]
    if not (math.isfinite(target) and target == int(target)):
        return None
    index = int(target) - seq_offset
    if index < 0 or (count is not None and index >= count):
        return None
    return index
