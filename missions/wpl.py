"""QGC WPL 110, the plain-text mission format of MAVProxy, Mission Planner and QGroundControl.

A header line ``QGC WPL 110``, then one line per item, tab-separated:
``INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 X Y Z AUTOCONTINUE`` (MAVProxy's ``mavwp``). X and
Y are latitude and longitude in degrees, written as floats (pymavlink's ``MAVWPLoader``
keeps items as float MISSION_ITEMs and writes them with ``%f``), never the degE7 integers of
MISSION_ITEM_INT. One file holds one mission, so one phase.

Writing: x and y with 8 decimals (so degE7 comes back exactly), parameters and z in the
shortest form that gives the same float32 back; relative-altitude items in
MAV_FRAME_GLOBAL_RELATIVE_ALT (3), the frame MAVProxy and QGroundControl write in files.
Reading: what MAVWPLoader reads, as it reads it (any whitespace between fields, ``#`` comment
lines, blank lines, CRLF; the items numbered in file order whatever the INDEX column says, a
gap in it one warning), frame 3 back to the in-memory MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (6),
and every bad line reported with its line number, one problem per line.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from missions.errors import Issue, PlanError, Severity
from missions.limits import brief
from protocols.base import mavlink as mav
from protocols.mission import MissionItem

__all__ = ["HEADER", "WplFile", "dumps_wpl", "loads_wpl", "read_wpl"]

HEADER = "QGC WPL 110"

# In-memory frame -> file frame, and back.
_TO_FILE: dict[int, int] = {
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mav.MAV_FRAME_GLOBAL_INT: mav.MAV_FRAME_GLOBAL}
_FROM_FILE: dict[int, int] = {
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT: mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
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


@dataclass(frozen=True)
class WplFile:
    """A QGC WPL 110 file read: its items (seq 0 = home, numbered in file order), the line
    each came from, and the warnings reading it gave (CRLF line ends, items numbered out of
    sequence: each said once)."""

    items: tuple[MissionItem, ...]
    lines: tuple[int, ...]
    warnings: tuple[Issue, ...] = ()


def loads_wpl(text: str, source: str | None = None
              ) -> tuple[tuple[MissionItem, ...], tuple[int, ...]]:
    """The items of a QGC WPL 110 file and the line each came from (so later messages about
    an item can point at its line). Raises PlanError listing every bad line."""
    read = read_wpl(text, source)
    return read.items, read.lines


def read_wpl(text: str, source: str | None = None) -> WplFile:
    """``loads_wpl`` with the warnings. Read as pymavlink's ``MAVWPLoader`` reads (so as
    MAVProxy and ArduPilot's autotest load missions): the INDEX column is not trusted, the
    items are numbered in file order (a gap or a repeat in it is one warning, not a problem per
    line), a DO_JUMP's target is left as the seq it says; a Mission Planner home of command 0
    is a NAV_WAYPOINT. Raises PlanError listing every line that cannot be read, one problem
    per line."""
    problems: list[Issue] = []
    warnings: list[Issue] = []
    text = text.removeprefix("\ufeff")
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        first = lines[0].strip() if lines else ""
        hint = (" (QGC WPL 100 files have a different column order: save as 110)"
                if first.startswith("QGC WPL") else "")
        raise PlanError([Issue(f"not a QGC WPL 110 file: the first line is {brief(first)}, "
                               f"expected {brief(HEADER)}{hint}", line=1, source=source)])
    if "\r\n" in text:
        warnings.append(Issue("the file has Windows (CRLF) line ends: read as usual (files "
                              "written here end lines with LF)", line=1, source=source,
                              severity=Severity.WARNING))
    items: list[MissionItem] = []
    where: list[int] = []
    index: list[int] = []
    for number, raw in enumerate(lines[1:], start=2):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split()
        bad = _line_problem(fields)
        if bad is None:
            try:
                items.append(_item(fields, len(items)))
                where.append(number)
                index.append(int(fields[0]))
                continue
            except (ValueError, OverflowError) as exc:
                bad = str(exc)
        problems.append(Issue(bad, line=number, source=source))
    if problems:
        raise PlanError(problems)
    if not items:
        raise PlanError([Issue("the file has no items: a mission needs at least item 0, home",
                               line=1, source=source)])
    warnings += _numbering(index, where, items, source)
    return WplFile(tuple(items), tuple(where), tuple(warnings))


def _numbering(index: Sequence[int], where: Sequence[int], items: Sequence[MissionItem],
               source: str | None) -> list[Issue]:
    """One warning if the INDEX column is not 0, 1, 2, ... in file order, and one for each
    DO_JUMP whose target the renumbering moved onto another item."""
    off = [k for k, value in enumerate(index) if value != k]
    if not off:
        return []
    k = off[0]
    more = "" if len(off) == 1 else f"; {len(off) - 1} more lines are off"
    out = [Issue(f"the items are not numbered 0, 1, 2, ... in file order (INDEX {index[k]} "
                 f"where {k} was next{more}): they are numbered in file order, as MAVProxy "
                 "and ArduPilot's tools read them", line=where[k], source=source,
                 severity=Severity.WARNING)]
    if len(set(index)) != len(index):
        return out
    for seq, item in enumerate(items):
        target = item.param1
        if item.command != mav.MAV_CMD_DO_JUMP or not (
                math.isfinite(target) and target == int(target)):
            continue
        t = int(target)
        if t in index and index.index(t) != t:
            out.append(Issue(f"this DO_JUMP goes to seq {t}, as MAVProxy would upload it, but "
                             f"the item the file numbers {t} is seq {index.index(t)} now: "
                             "check that it jumps where it should", ("items", seq),
                             line=where[seq], source=source, severity=Severity.WARNING))
    return out


def _line_problem(fields: list[str]) -> str | None:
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
            value = float(text)
        except ValueError:
            return f"{name} {brief(text)} is not a number"
        if math.isinf(value):
            return f"{name} {brief(text)} is not a finite number (nan may mark one unused)"
    for name, text in (("X (latitude)", fields[8]), ("Y (longitude)", fields[9])):
        if not math.isfinite(float(text)):
            return f"{name} {text if len(text) <= 40 else brief(text)} is not a finite number"
    return None


def _item(fields: list[str], seq: int) -> MissionItem:
    frame = int(fields[2])
    scale = 1e4 if frame in _LOCAL else 1e7
    x, y = float(fields[8]), float(fields[9])
    if frame not in _LOCAL and (abs(x) > 90.0 or abs(y) > 180.0) and int(fields[3]) != 0:
        positional = int(fields[3]) in (mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_TAKEOFF,
                                        mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_LAND)
        if positional:
            raise ValueError(f"latitude {x:g}, longitude {y:g} is out of range (-90..90, "
                             "-180..180 degrees)")
    command = int(fields[3])
    if seq == 0 and command == 0:
        command = mav.MAV_CMD_NAV_WAYPOINT  # Mission Planner's home item (as MAVWPLoader)
    return MissionItem(
        seq=seq, current=int(fields[1]), frame=memory_frame(frame),
        command=command, param1=float(fields[4]), param2=float(fields[5]),
        param3=float(fields[6]), param4=float(fields[7]), x=round(x * scale),
        y=round(y * scale), z=float(fields[10]), autocontinue=int(fields[11]))
