"""Flight modes and the one table of what each needs and which switches are allowed.

Aerial modes keep ArduCopter's custom_mode numbers, so ground stations name them; aquatic modes
use numbers ArduCopter does not use. Every mode change, from the GCS, a failsafe or the mission,
goes through ``check_mode_change``, which answers None (allowed) or the reason for a refusal,
worded for the operator (the MAVLink layer sends it as STATUSTEXT with COMMAND_ACK DENIED).

The guard between the families (the vehicle's own medium estimate, ``medium.Medium``):

- aerial -> aquatic only while the vehicle is in the water: floating (landed on water), or,
  as a recovery, submerged (an aerial mode under water can do nothing useful);
- aquatic -> aerial only at the surface (floating), or on the ground;
- aquatic modes are never entered on the ground or in flight; aerial modes never under water.

Within a family any switch is allowed, except that modes that navigate (``needs_position``)
need a horizontal position estimate (a GPS fix in air; under water dead reckoning counts).

BRAKE is ArduCopter's stop-and-hold, the mode MAVSDK's ``hold()`` and QGroundControl's pause
ask for. It is an aerial mode, yet a pause must work wherever the vehicle is, so ``resolve``
turns a BRAKE request in the water (an aquatic mode, or under water) into the aquatic hold:
AQUA_GUIDED holding the current position and depth (AQUA_DEPTH_HOLD without a position). Unlike
ArduCopter's, BRAKE is armable: MAVSDK's ``arm()`` switches to it first from a mode that cannot
arm (AUTO, RTL, LAND after a landing), then arms; on the ground it keeps the motors off.
"""

from __future__ import annotations

from dataclasses import dataclass

from protocols.modes import Mode, mode_name
from protocols.vocabulary import Medium

__all__ = ["MODES", "Mode", "ModeInfo", "check_mode_change", "family", "is_aquatic", "mode_name",
           "resolve"]


AIR = "air"
WATER = "water"


@dataclass(frozen=True)
class ModeInfo:
    """``family``: "air" or "water"; ``armable``: arming is allowed in it; ``needs_position``:
    it navigates, so it needs a horizontal position estimate; ``manual``: it takes pilot sticks
    (MANUAL_CONTROL / RC override); ``meaning``: one line for the docs."""

    mode: Mode
    family: str
    armable: bool
    needs_position: bool
    manual: bool
    meaning: str


MODES: dict[Mode, ModeInfo] = {m.mode: m for m in (
    ModeInfo(Mode.STABILIZE, AIR, True, False, True, "attitude from RC/MANUAL_CONTROL"),
    ModeInfo(Mode.ALT_HOLD, AIR, True, False, True, "altitude hold, attitude from the sticks"),
    ModeInfo(Mode.AUTO, AIR, True, True, False, "fly the uploaded mission"),
    ModeInfo(Mode.GUIDED, AIR, True, True, False, "go where commanded (takeoff, goto)"),
    ModeInfo(Mode.LOITER, AIR, True, True, False, "hold position"),
    ModeInfo(Mode.RTL, AIR, False, True, False, "return to launch and land"),
    ModeInfo(Mode.LAND, AIR, False, False, False, "descend and land, on ground or on water"),
    ModeInfo(Mode.BRAKE, AIR, True, True, False,
             "stop as fast as it can and hold there (in water: AQUA_GUIDED holds)"),
    ModeInfo(Mode.AQUA_MANUAL, WATER, True, False, True, "thrusters from RC/MANUAL_CONTROL"),
    ModeInfo(Mode.AQUA_DEPTH_HOLD, WATER, True, False, True,
             "hold depth and heading; sticks change them and drive surge"),
    ModeInfo(Mode.AQUA_AUTO, WATER, True, True, False, "run the uploaded aquatic mission"),
    ModeInfo(Mode.AQUA_SURFACE, WATER, False, False, False, "rise to the surface and float"),
    ModeInfo(Mode.AQUA_GUIDED, WATER, True, True, False,
             "go to a commanded point and depth"),
)}


def family(mode: Mode) -> str:
    return MODES[mode].family


def is_aquatic(mode: Mode) -> bool:
    return MODES[mode].family == WATER


def resolve(current: Mode, requested: Mode, medium: Medium, *, position_ok: bool) -> Mode:
    """The mode a request means where the vehicle is: ``requested`` itself, except BRAKE in
    the water (an aquatic mode now, or under water), which is the aquatic hold: AQUA_GUIDED
    (it holds position and depth), or AQUA_DEPTH_HOLD without a position estimate."""
    if requested != Mode.BRAKE:
        return requested
    if MODES[current].family == WATER or medium == Medium.SUBMERGED:
        return Mode.AQUA_GUIDED if position_ok else Mode.AQUA_DEPTH_HOLD
    return requested


_WHERE = {Medium.AIR: "flying", Medium.GROUND: "on ground", Medium.SURFACE: "floating",
          Medium.SUBMERGED: "under water"}


def check_mode_change(current: Mode, requested: int, medium: Medium, *,
                      position_ok: bool, depth_m: float = 0.0) -> str | None:
    """None if ``current`` -> ``requested`` is allowed where the vehicle is (``medium``, the
    autopilot's estimate), else why not, in at most 50 characters (one STATUSTEXT).
    ``position_ok``: a horizontal position estimate exists (GPS in air and at the surface,
    dead reckoning under water)."""
    try:
        new = Mode(requested)
    except ValueError:
        return f"Mode {requested} refused: no such mode"
    if new == current:
        return None
    info = MODES[new]
    if info.family == WATER:
        if medium not in (Medium.SURFACE, Medium.SUBMERGED):
            if MODES[current].family == AIR:
                return f"{new.name} refused: not floating ({_WHERE[medium]})"
            return f"{new.name} refused: not in water ({_WHERE[medium]})"
    elif medium == Medium.SUBMERGED:
        return f"{new.name} refused: under water ({depth_m:.1f} m)"
    if info.needs_position and not position_ok:
        return f"{new.name} refused: no position estimate"
    return None
