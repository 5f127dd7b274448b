"""QGC WPL 110, the plain-text mission format of MAVProxy, Mission Planner and QGroundControl.

A header line ``QGC WPL 110``, then one line per item, tab-separated:
``INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 X Y Z AUTOCONTINUE`` (MAVProxy's ``mavwp``). X and
Y are latitude and longitude in degrees, written as floats (pymavlink's ``MAVWPLoader``
keeps items as float MISSION_ITEMs and writes them with ``%f``), never the degE7 integers of
MISSION_ITEM_INT. One file holds one mission, so one phase.

Writing: x and y with 8 decimals (so degE7 comes back exactly), parameters and z in the
shortest form that gives the same float32 back; relative-altitude items in
MAV_FRAME_GLOBAL_RELATIVE_ALT (3), the frame MAVProxy and QGroundControl write in files.
Reading: what MAVWPLoader reads (any whitespace between fields, ``#`` comment lines, blank
lines), frame 3 back to the in-memory MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (6), and every bad
line reported with its line number.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from missions.errors import Issue, PlanError
from missions.limits import brief
from protocols.base import mavlink as mav
from protocols.mission import MissionItem

__all__ = ["HEADER", "dumps_wpl", "loads_wpl"]

HEADER = "QGC WPL 110"

# In-memory frame -> file frame, and back.
_TO_FILE = {mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
            mav.MAV_FRAME_GLOBAL_INT: mav.MAV_FRAME_GLOBAL}
_FROM_FILE = {mav.MAV_FRAME_GLOBAL_RELATIVE_ALT: mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_LOCAL = {mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_ENU, mav.MAV_FRAME_LOCAL_OFFSET_NED,
          mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED, mav.MAV_FRAME_BODY_FRD,
          mav.MAV_FRAME_LOCAL_FRD, mav.MAV_FRAME_LOCAL_FLU}


def file_frame(frame: int) -> int:
    """The frame an item is written with in a file (QGC WPL or .plan)."""
    return _TO_FILE.get(frame, frame)


def memory_frame(frame: int) -> int:
    """The frame a file's item gets in memory (relative altitude: the _INT frame)."""
    return _FROM_FILE.get(frame, frame)


def _num(value: float) -> str:
    """Shortest text that reads back as the same float32."""
    if math.isnan(value):
        return "nan"
    return np.format_float_positional(np.float32(value), unique=True, trim="-")


def _xy(value: int, frame: int) -> str:
    scale = 1e4 if frame in _LOCAL else 1e7
    return f"{value / scale:.8f}"


def dumps_wpl(items: Sequence[MissionItem]) -> str:
    """``items`` (seq 0 = home) as a QGC WPL 110 file."""
    lines = [HEADER]
    for it in items:
        frame = file_frame(it.frame)
        lines.append("\t".join([
            str(it.seq), str(it.current), str(frame), str(it.command),
            _num(it.param1), _num(it.param2), _num(it.param3), _num(it.param4),
            _xy(it.x, it.frame), _xy(it.y, it.frame), _num(it.z), str(it.autocontinue),
        ]))
    return "\n".join(lines) + "\n"


def loads_wpl(text: str, source: str | None = None
              ) -> tuple[tuple[MissionItem, ...], tuple[int, ...]]:
    """The items of a QGC WPL 110 file and the line each came from (so later messages about
    an item can point at its line). Raises PlanError listing every bad line."""
    problems: list[Issue] = []
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        first = lines[0].strip() if lines else ""
        hint = (" (QGC WPL 100 files have a different column order: save as 110)"
                if first.startswith("QGC WPL") else "")
        raise PlanError([Issue(f"not a QGC WPL 110 file: the first line is {brief(first)}, "
                               f"expected {brief(HEADER)}{hint}", line=1, source=source)])
    items: list[MissionItem] = []
    where: list[int] = []
    for number, raw in enumerate(lines[1:], start=2):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split()
        bad = _line_problem(fields, len(items))
        if bad is None:
            try:
                items.append(_item(fields))
                where.append(number)
                continue
            except (ValueError, OverflowError) as exc:
                bad = str(exc)
        problems.append(Issue(bad, line=number, source=source))
    if problems:
        raise PlanError(problems)
    if not items:
        raise PlanError([Issue("the file has no items: a mission needs at least item 0, home",
                               line=1, source=source)])
    return tuple(items), tuple(where)


def _line_problem(fields: list[str], expected_seq: int) -> str | None:
    if len(fields) != 12:
        return (f"expected 12 tab-separated fields (INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 X Y "
                f"Z AUTOCONTINUE), got {len(fields)}")
    names = ("INDEX", "CURRENT", "FRAME", "COMMAND")
    for name, text in (*zip(names, fields[:4], strict=True), ("AUTOCONTINUE", fields[11])):
        if not (text.isascii() and text.isdigit()):  # "²".isdigit(), but int() refuses it
            return f"{name} {brief(text)} is not a whole number"
        if len(text) > 10:  # past any field's range (and int() refuses 4300 digits)
            return f"{name} {brief(text)} is out of range"
    for name, text in zip(("P1", "P2", "P3", "P4", "X", "Y", "Z"), fields[4:11], strict=True):
        try:
            float(text)
        except ValueError:
            return f"{name} {brief(text)} is not a number"
    if int(fields[0]) != expected_seq:
        return (f"INDEX {fields[0]} is out of order (expected {expected_seq}): items are "
                "numbered 0, 1, 2, ... in file order")
    for name, text in (("X (latitude)", fields[8]), ("Y (longitude)", fields[9])):
        if not math.isfinite(float(text)):
            return f"{name} {text if len(text) <= 40 else brief(text)} is not a finite number"
    return None


def _item(fields: list[str]) -> MissionItem:
    frame = int(fields[2])
    scale = 1e4 if frame in _LOCAL else 1e7
    x, y = float(fields[8]), float(fields[9])
    if frame not in _LOCAL and (abs(x) > 90.0 or abs(y) > 180.0) and int(fields[3]) != 0:
        positional = int(fields[3]) in (mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_TAKEOFF,
                                        mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_LAND)
        if positional:
            raise ValueError(f"latitude {x:g}, longitude {y:g} is out of range (-90..90, "
                             "-180..180 degrees)")
    return MissionItem(
        seq=int(fields[0]), current=int(fields[1]), frame=memory_frame(frame),
        command=int(fields[3]), param1=float(fields[4]), param2=float(fields[5]),
        param3=float(fields[6]), param4=float(fields[7]), x=round(x * scale),
        y=round(y * scale), z=float(fields[10]), autocontinue=int(fields[11]))
