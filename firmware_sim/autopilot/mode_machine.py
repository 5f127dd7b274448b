"""The mode machine: every mode change of the autopilot, as data in one place.

In the style of h11's ``_state.py``: the transitions are one table, ``TRANSITIONS``, of
``(mode, trigger) -> mode``, with every pair listed. A pair whose answer is a ``Refusal`` is
refused: an operator's trigger (``Trigger.operator``) is answered with the refusal's text (one
STATUSTEXT, COMMAND_ACK DENIED); any other trigger (the mission's, a failsafe's) that meets a
refusal is a bug in the caller and raises ``ModeMachineError``: nothing is silently ignored.

A transition the table allows still passes the guards, for the operator's triggers only:

- ``modes.check_mode_change``: the medium rules between the families and the position a
  navigating mode needs (its table is in docs/autopilot.md, "Modes and guards");
- the mission's: AUTO / AQUA_AUTO need a mission, and landed in AUTO it must begin with
  NAV_TAKEOFF.

The mission's triggers and the failsafes' skip them (they are always allowed within the
medium's rules, which the table itself keeps: an aquatic trigger from an aerial mode only
where the recovery is meant). ``Trigger.SET_MODE`` goes to the mode asked for (``REQUESTED``);
BRAKE asked for in the water is the aquatic hold (``modes.resolve``).

Then the actions, in this order: the hand-over when the family changes (the controllers off,
guidance of the old family idle), the exit action of the old mode (``EXIT``: a mission
pauses), ``ModeChanged``, and the entry action of the new mode (``ENTRY``: what guidance starts
doing). A switch to the mode the
vehicle is in does nothing (no event, no entry), unless the request was resolved to it (BRAKE
in water while already in AQUA_GUIDED: it stops there all the same).

What each failsafe does, in each medium, is ``failsafes.py``'s table; the modes it switches to
go through here as the ``FS_*`` triggers.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from firmware_sim.autopilot import guidance
from firmware_sim.autopilot.events import INFO, ModeChanged, StatusText
from firmware_sim.autopilot.mission import NAV_TAKEOFF
from firmware_sim.autopilot.modes import AIR, MODES, WATER, Mode, check_mode_change, resolve
from protocols.vocabulary import Medium

if TYPE_CHECKING:
    from firmware_sim.autopilot.autopilot import Autopilot
    from firmware_sim.estimation.estimator import Estimate

__all__ = ["ENTRY", "EXIT", "FAILSAFE_TRIGGERS", "REQUESTED", "TRANSITIONS", "ModeMachine",
           "ModeMachineError", "Refusal", "Trigger", "markdown_table"]


class ModeMachineError(RuntimeError):
    """A trigger that is not the operator's met a refusal in ``TRANSITIONS``: a bug."""


class Trigger(enum.Enum):
    """What asks for a mode change. The value is the cause, as the docs name it."""

    # the operator (MAVLink commands): guarded, a refusal is answered
    SET_MODE = "DO_SET_MODE / SET_MODE"
    LAND = "NAV_LAND"
    RTL = "NAV_RETURN_TO_LAUNCH"
    MISSION_START = "MISSION_START"
    REPOSITION = "DO_REPOSITION (change mode)"
    # the mission executor
    MISSION_STOPPED = "mission stopped"
    MISSION_END = "mission end (under water)"
    # failsafe actions (failsafes.py decides which)
    FS_RTL = "failsafe: RTL"
    FS_LAND = "failsafe: LAND"
    FS_BRAKE = "failsafe: BRAKE"
    FS_ALT_HOLD = "failsafe: ALT_HOLD"
    FS_SURFACE = "failsafe: surface"
    FS_HOLD = "failsafe: hold"
    FS_TAKEOFF = "failsafe: take off"

    @property
    def operator(self) -> bool:
        """Asked for by the operator: guarded, and a refusal is an answer, not a bug."""
        return self in _OPERATOR

    @property
    def failsafe(self) -> bool:
        return self.name.startswith("FS_")


# ModeChanged.reason of the mission's triggers ("gcs" for the operator's, "failsafe: <kind>")
_MISSION_REASONS = {Trigger.MISSION_STOPPED: "mission stopped", Trigger.MISSION_END: "mission end"}
_OPERATOR = frozenset({Trigger.SET_MODE, Trigger.LAND, Trigger.RTL, Trigger.MISSION_START,
                       Trigger.REPOSITION})


@dataclass(frozen=True)
class Refusal:
    """A pair the table does not allow; ``reason``: the operator's STATUSTEXT (<= 50 chars)."""

    reason: str


class _Requested:
    """``REQUESTED``: the mode SET_MODE asked for."""

    def __repr__(self) -> str:
        return "REQUESTED"


REQUESTED = _Requested()
Target = Mode | Refusal | _Requested

_NO_RTL_IN_WATER = Refusal("RTL refused: in water (surface, take off)")
_NO_AIR_ACTION = Refusal("an aerial failsafe action in an aquatic mode")
# By family: the same answer for every mode of the family. The table below is these rows,
# mode by mode (``_row``), so that a mode-specific answer would be one entry in it.
_AIR_ROW: dict[Trigger, Target] = {
    Trigger.SET_MODE: REQUESTED,
    Trigger.LAND: Mode.LAND,
    Trigger.RTL: Mode.RTL,
    Trigger.MISSION_START: Mode.AUTO,
    Trigger.REPOSITION: Mode.GUIDED,
    Trigger.MISSION_STOPPED: Mode.LOITER,
    Trigger.MISSION_END: Refusal("an aerial mission ends holding, in its mode"),
    Trigger.FS_RTL: Mode.RTL,
    Trigger.FS_LAND: Mode.LAND,
    Trigger.FS_BRAKE: Mode.BRAKE,
    Trigger.FS_ALT_HOLD: Mode.ALT_HOLD,
    # an aerial mode in the water (a splashdown in it, its plunge under): the recovery
    Trigger.FS_SURFACE: Mode.AQUA_SURFACE,
    Trigger.FS_HOLD: Refusal("the GCS failsafe holds in an aquatic mode only"),
    # the sinking NiMH's way out, from an aerial mode holding the surface
    Trigger.FS_TAKEOFF: Mode.GUIDED,
}
_WATER_ROW: dict[Trigger, Target] = {
    Trigger.SET_MODE: REQUESTED,
    Trigger.LAND: Refusal("Land refused: in water (AQUA_SURFACE)"),
    Trigger.RTL: _NO_RTL_IN_WATER,
    Trigger.MISSION_START: Mode.AQUA_AUTO,
    Trigger.REPOSITION: Mode.AQUA_GUIDED,
    Trigger.MISSION_STOPPED: Mode.AQUA_DEPTH_HOLD,
    Trigger.MISSION_END: Mode.AQUA_SURFACE,
    Trigger.FS_RTL: _NO_AIR_ACTION,
    Trigger.FS_LAND: _NO_AIR_ACTION,
    Trigger.FS_BRAKE: _NO_AIR_ACTION,
    Trigger.FS_ALT_HOLD: _NO_AIR_ACTION,
    Trigger.FS_SURFACE: Mode.AQUA_SURFACE,
    Trigger.FS_HOLD: Mode.AQUA_DEPTH_HOLD,
    # the sinking NiMH's way out, once surfaced: GUIDED, take off on the LiPo, RTL
    Trigger.FS_TAKEOFF: Mode.GUIDED,
}


def _row(mode: Mode) -> dict[Trigger, Target]:
    return _AIR_ROW if MODES[mode].family == AIR else _WATER_ROW


TRANSITIONS: dict[tuple[Mode, Trigger], Target] = {
    (mode, trigger): target for mode in Mode for trigger, target in _row(mode).items()}

# The mode a failsafe's decision switches to -> its trigger.
FAILSAFE_TRIGGERS: dict[Mode, Trigger] = {
    Mode.RTL: Trigger.FS_RTL, Mode.LAND: Trigger.FS_LAND, Mode.BRAKE: Trigger.FS_BRAKE,
    Mode.ALT_HOLD: Trigger.FS_ALT_HOLD,
    Mode.AQUA_SURFACE: Trigger.FS_SURFACE, Mode.AQUA_DEPTH_HOLD: Trigger.FS_HOLD,
    Mode.GUIDED: Trigger.FS_TAKEOFF,
}


# ---------------------------------------------------------------------- entry and exit actions
def _enter_pilot_air(ap: Autopilot, est: Estimate) -> None:
    ap.pilot.enter_air(est)
    if not ap.air.landed:
        ap.air.phase = guidance.AirPhase.HOLD  # not IDLE: the motors keep running


def _enter_hold(ap: Autopilot, est: Estimate) -> None:
    if not ap.air.landed:
        ap.air.hold(est)
    else:
        ap.air.idle()


def _enter_rtl(ap: Autopilot, est: Estimate) -> None:
    if not ap.air.landed:
        ap.air.rtl(est, ap.rtl_point, ap.setting("rtl_alt"))


def _enter_land(ap: Autopilot, est: Estimate) -> None:
    if not ap.air.landed:
        ap.air.land(est)


def _enter_brake(ap: Autopilot, est: Estimate) -> None:
    ap.air.brake(est)  # landed: motors off


def _enter_auto(ap: Autopilot, est: Estimate) -> None:
    if ap.armed:
        ap.mission.resume(restart=ap.param("MIS_RESTART") == 1)


def _enter_aqua_auto(ap: Autopilot, est: Estimate) -> None:
    ap.water.hold(est)
    _enter_auto(ap, est)


def _enter_pilot_water(ap: Autopilot, est: Estimate) -> None:
    ap.water.pilot(est)
    ap.pilot.enter_water(est)


def _enter_surface(ap: Autopilot, est: Estimate) -> None:
    if est.depth_m < guidance.SURFACE_HOLD_DEPTH_M and ap.medium != Medium.SUBMERGED:
        ap.water.float_()
    else:
        ap.water.surface(est)


def _enter_aqua_guided(ap: Autopilot, est: Estimate) -> None:
    ap.water.hold(est)


Action = Callable[["Autopilot", "Estimate"], None]

# What a mode starts doing when entered (and when the vehicle arms in it).
ENTRY: dict[Mode, Action] = {
    Mode.STABILIZE: _enter_pilot_air,
    Mode.ALT_HOLD: _enter_pilot_air,
    Mode.AUTO: _enter_auto,
    Mode.GUIDED: _enter_hold,
    Mode.LOITER: _enter_hold,
    Mode.RTL: _enter_rtl,
    Mode.LAND: _enter_land,
    Mode.BRAKE: _enter_brake,
    Mode.AQUA_MANUAL: _enter_pilot_water,
    Mode.AQUA_DEPTH_HOLD: _enter_pilot_water,
    Mode.AQUA_AUTO: _enter_aqua_auto,
    Mode.AQUA_SURFACE: _enter_surface,
    Mode.AQUA_GUIDED: _enter_aqua_guided,
}


def _pause_mission(ap: Autopilot) -> None:
    ap.mission.pause()


# What leaving a mode stops.
EXIT: dict[Mode, Callable[[Autopilot], None]] = {
    Mode.AUTO: _pause_mission,
    Mode.AQUA_AUTO: _pause_mission,
}


def _enter_family(ap: Autopilot, family: str) -> None:
    """The hand-over between the aerial and the aquatic systems."""
    ap.drive_off()
    if family == WATER:
        if not ap.air.landed:  # (a forced switch from a flying state)
            ap.air.set_landed(on_water=True)
        ap.air.idle()
    else:
        ap.water.float_()


# ---------------------------------------------------------------------- the machine
class ModeMachine:
    """The current mode and the only way to change it (module docstring)."""

    def __init__(self, ap: Autopilot, mode: Mode = Mode.STABILIZE) -> None:
        self.ap = ap
        self.mode = mode

    def target(self, trigger: Trigger, requested: Mode | None = None) -> Mode | Refusal:
        """Where ``trigger`` leads from the current mode (``requested``: SET_MODE's mode)."""
        target = TRANSITIONS[(self.mode, trigger)]
        if isinstance(target, _Requested):
            if requested is None:
                raise ModeMachineError(f"{trigger.name} needs the requested mode")
            return Mode(requested)
        return target

    def fire(self, trigger: Trigger, requested: Mode | None = None, kind: str = ""
             ) -> str | None:
        """Change mode on ``trigger``: None when done (or nothing to do), else the operator's
        refusal. ``kind``: the failsafe's, for ModeChanged's reason ("failsafe: gcs")."""
        target = self.target(trigger, requested)
        if isinstance(target, Refusal):
            if trigger.operator:
                return target.reason
            raise ModeMachineError(f"{trigger.name} in {self.mode.name}: {target.reason}")
        if trigger.failsafe:
            reason = f"failsafe: {kind}"
        else:
            reason = "gcs" if trigger.operator else _MISSION_REASONS[trigger]
        return self._switch(target, reason, forced=not trigger.operator)

    def _switch(self, requested: Mode, reason: str, forced: bool) -> str | None:
        ap = self.ap
        old = self.mode
        new = resolve(old, requested, ap.medium, position_ok=ap.position_ok())
        if not reason.startswith("failsafe"):
            ap.failsafes.pilot_took_over()
        if not forced:
            est = ap.est
            why = check_mode_change(old, int(new), ap.medium, position_ok=ap.position_ok(),
                                    depth_m=est.depth_m if est else 0.0) or \
                self._mission_guard(new)
            if why:
                return why
        if new != requested:
            ap.emit(StatusText(INFO, f"{requested.name} in water: {new.name} holds here"))
        if new == old:
            if new != requested:  # already in the aquatic hold's mode: stop here all the same
                self.enter(new)
            return None
        if MODES[old].family != MODES[new].family:
            _enter_family(ap, MODES[new].family)
        leave = EXIT.get(old)
        if leave is not None:
            leave(ap)
        self.mode = new
        ap.emit(ModeChanged(int(old), int(new), reason))
        self.enter(new)
        return None

    def enter(self, mode: Mode) -> None:
        """The entry action of ``mode`` (also when the vehicle arms in it)."""
        est = self.ap.est
        if est is not None:
            ENTRY[mode](self.ap, est)

    def _mission_guard(self, new: Mode) -> str | None:
        if new not in (Mode.AUTO, Mode.AQUA_AUTO):
            return None
        ap = self.ap
        if not ap.mission.has_items:
            return f"{new.name} refused: no mission"
        if new == Mode.AUTO and ap.armed and ap.air.landed:
            item = ap.next_nav(ap.restart_seq())
            if item is not None and item.command != NAV_TAKEOFF:
                return "AUTO refused: landed, needs NAV_TAKEOFF"
        return None


def _cell(target: Target, trigger: Trigger, family: str) -> str:
    if isinstance(target, Refusal):
        if trigger.operator:
            return f"DENIED `{target.reason}`"
        return f"error ({target.reason})"
    if isinstance(target, _Requested):  # ``modes.resolve``
        where = "in the water" if family == WATER else "under water"
        return f"the mode asked for (BRAKE {where}: the aquatic hold)"
    return target.name


def markdown_table() -> str:
    """``TRANSITIONS`` as docs/autopilot.md shows it: a row per trigger, a column per family
    (every mode of a family answers alike; a test keeps the doc equal to this)."""
    air = next(m for m in Mode if MODES[m].family == AIR)
    water = next(m for m in Mode if MODES[m].family == WATER)
    for mode in Mode:  # the table by family is the table mode by mode
        ref = air if MODES[mode].family == AIR else water
        if any(TRANSITIONS[(mode, t)] != TRANSITIONS[(ref, t)] for t in Trigger):
            raise ModeMachineError(f"{mode.name} answers unlike its family: add it a row")
    lines = ["| trigger | guarded | from an aerial mode | from an aquatic mode |",
             "| --- | --- | --- | --- |"]
    for t in Trigger:
        lines.append(f"| {t.value} | {'yes' if t.operator else 'no'} | "
                     f"{_cell(TRANSITIONS[(air, t)], t, AIR)} | "
                     f"{_cell(TRANSITIONS[(water, t)], t, WATER)} |")
    return "\n".join(lines)
