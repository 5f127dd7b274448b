"""The mission executor: runs the uploaded MissionItems in AUTO (air) and AQUA_AUTO (water).

ArduPilot's conventions (DESIGN.md §4): item 0 is home and is never flown; MISSION_CURRENT
names the navigation item being flown (DO_ items run at once between them); an item is
"reached" (MISSION_ITEM_REACHED, and "Reached command #N") when it completes, after its hold
or loiter time. Positions are in MAV_FRAME_GLOBAL(_INT) (z AMSL) or
MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT) (z above home, negative under water); latitude and
longitude both 0 mean "here".

Items, and what they mean in AUTO (air) / AQUA_AUTO (water) (table in docs/autopilot.md):

- NAV_TAKEOFF (z): climb to z from the ground or the water surface / cannot be flown;
- NAV_WAYPOINT (p1 hold s, p2 radius m): fly there, z < 0 cannot be flown / swim there at
  depth -z, z > 0 cannot be flown, z = 0 on the surface;
- NAV_LOITER_TIME (p1 s): hold there / hold position and depth (the inspection);
- NAV_LAND: land there, on ground or on water (splashdown, float) / cannot be flown;
- NAV_RETURN_TO_LAUNCH: climb to RTL_ALT, fly home, land / cannot be flown;
- NAV_DELAY (p1 s): hold;
- DO_CHANGE_SPEED (p1 kind, p2 m/s): 0/1 horizontal, 2 climb, 3 descent / 0/1 surge, 2
  rise, 3 dive;
- DO_JUMP (p1 seq, p2 repeats, -1 forever).

An item the medium cannot fly, an unsupported navigation command or frame, or a bad DO_JUMP
target stops the mission with a STATUSTEXT naming the item and why (at most 50 characters,
e.g. "Item 3 NAV_TAKEOFF can't fly under water: stopped"); the autopilot then holds (LOITER in
air, AQUA_DEPTH_HOLD in water, floating at the surface). Unsupported DO_/CONDITION_ items are
skipped with a warning. While the GCS failsafe lets an aquatic mission finish (FS_AQUA_GCS 0),
DO_JUMPs that repeat forever are not followed, so the mission does end.
"""

from __future__ import annotations

from typing import Protocol

from firmware_sim.autopilot import events as ev
from firmware_sim.autopilot.medium import Medium
from firmware_sim.autopilot.modes import WATER
from protocols.base import mavlink
from protocols.mission import MissionItem

M = mavlink
NAV_WAYPOINT = M.MAV_CMD_NAV_WAYPOINT
NAV_LOITER_TIME = M.MAV_CMD_NAV_LOITER_TIME
NAV_RETURN_TO_LAUNCH = M.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_LAND = M.MAV_CMD_NAV_LAND
NAV_TAKEOFF = M.MAV_CMD_NAV_TAKEOFF
NAV_DELAY = M.MAV_CMD_NAV_DELAY
DO_CHANGE_SPEED = M.MAV_CMD_DO_CHANGE_SPEED
DO_JUMP = M.MAV_CMD_DO_JUMP

NAV_COMMANDS = frozenset({NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND,
                          NAV_TAKEOFF, NAV_DELAY})
DO_COMMANDS = frozenset({DO_CHANGE_SPEED, DO_JUMP})
SUPPORTED_COMMANDS = NAV_COMMANDS | DO_COMMANDS
RELATIVE_FRAMES = frozenset({M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                             M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
AMSL_FRAMES = frozenset({M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT})
_MAX_STEPS_PER_TICK = 64

SHORT_NAMES = {NAV_WAYPOINT: "NAV_WAYPOINT", NAV_LOITER_TIME: "NAV_LOITER_TIME",
               NAV_RETURN_TO_LAUNCH: "NAV_RTL", NAV_LAND: "NAV_LAND",
               NAV_TAKEOFF: "NAV_TAKEOFF", NAV_DELAY: "NAV_DELAY",
               DO_CHANGE_SPEED: "DO_CHANGE_SPEED", DO_JUMP: "DO_JUMP"}


def command_name(command: int) -> str:
    name = SHORT_NAMES.get(command)
    if name is not None:
        return name
    entry = M.enums["MAV_CMD"].get(command)
    if entry is not None and not entry.name.endswith("ENUM_END"):
        return entry.name.removeprefix("MAV_CMD_")
    return f"CMD_{command}"


def fit(text: str, limit: int = 50) -> str:
    """``text`` in one STATUSTEXT (50 characters): drop "NAV_"/"DO_" prefixes, then cut."""
    if len(text) > limit:
        text = text.replace("NAV_", "").replace("DO_", "")
    if len(text) > limit:
        text = text[:limit - 3] + "..."
    return text


class MissionHost(Protocol):
    """What the executor needs from the autopilot."""

    now: float
    est: object
    medium: Medium
    air: object  # guidance.AirNav
    water: object  # guidance.WaterNav
    finite_jumps_only: bool

    @property
    def family(self) -> str: ...
    def item_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]: ...
    def home_alt_amsl(self) -> float: ...
    @property
    def home_ned(self) -> tuple[float, float]: ...  # a property, as Autopilot's
    def setting(self, name: str) -> float: ...
    def mission_takeoff(self, alt_m: float) -> str | None: ...
    def change_speed_kind(self, kind: float, speed_m_s: float) -> str | None: ...
    def emit(self, event) -> None: ...
    def mission_stopped(self, text: str) -> None: ...
    def mission_finished(self) -> None: ...


class UnflyableError(Exception):
    """An item the vehicle cannot fly here and now; the message is the STATUSTEXT."""


class MissionExecutor:
    """The items, the current item, DO_JUMP counters and the state of the item being flown."""

    def __init__(self) -> None:
        self.items: list[MissionItem] = []
        self.current = 0
        self.running = False
        self.complete = False
        self.started = False
        self.last_seq: int | None = None
        self._jumps: dict[int, int] = {}
        self._begun = False
        self._arrived_at: float | None = None
        self._t0 = 0.0
        self._reported = -1
        self._hold_s = 0.0
        self._radius = 1.0
        self._point: tuple[float, float, float] | None = None

    # -- loading and control ------------------------------------------------------------
    @property
    def total(self) -> int:
        return len(self.items)

    @property
    def has_items(self) -> bool:
        """Anything to fly beyond home."""
        return len(self.items) > 1

    @property
    def state(self) -> int:
        """MISSION_STATE for MISSION_CURRENT."""
        if not self.has_items:
            return M.MISSION_STATE_NO_MISSION
        if self.complete:
            return M.MISSION_STATE_COMPLETE
        if self.running:
            return M.MISSION_STATE_ACTIVE
        if self.started:
            return M.MISSION_STATE_PAUSED
        return M.MISSION_STATE_NOT_STARTED

    def load(self, items: list[MissionItem]) -> None:
        """Replace the mission (items in seq order 0..n-1; item 0 is home)."""
        for i, it in enumerate(items):
            if it.seq != i:
                raise ValueError(f"mission item {i} has seq {it.seq}: items must be 0..n-1")
        self.items = list(items)
        self.current = 1 if len(items) > 1 else 0
        self.running = self.complete = self.started = False
        self.last_seq = None
        self._jumps.clear()
        self._begun = False
        self._reported = -1

    def start(self, first: int | None = None, last: int | None = None) -> None:
        """Run from ``first`` (default 1) to ``last`` (default the end)."""
        self.current = max(1, first if first is not None else 1)
        self.last_seq = last
        self._jumps.clear()
        self.running = True
        self.started = True
        self.complete = False
        self._begun = False

    def resume(self, restart: bool = False) -> None:
        """Entering AUTO/AQUA_AUTO: resume at the current item (re-begun), or restart at 1 if
        ``restart`` or the mission had completed."""
        if restart or self.complete:
            self.start(None, None)
            return
        if not self.started:  # selected but never run: from the chosen item
            self.start(self.current if self.current >= 1 else None, self.last_seq)
            return
        self.running = True
        self._begun = False

    def pause(self) -> None:
        self.running = False
        self._begun = False

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.items):
            return False
        self.current = max(1, seq)
        self.complete = False
        self._begun = False
        return True

    # -- the tick -----------------------------------------------------------------------
    def update(self, host: MissionHost) -> None:
        if not self.running:
            return
        for _ in range(_MAX_STEPS_PER_TICK):
            if self.current >= len(self.items):
                self._finish(host)
                return
            item = self.items[self.current]
            cmd = item.command
            if cmd in DO_COMMANDS or cmd not in NAV_COMMANDS:
                if not self._do(host, item):
                    return
                continue
            if self._reported != self.current:
                self._reported = self.current
                host.emit(ev.CurrentChanged(self.current))
            if not self._begun:
                try:
                    self._begin(host, item)
                except UnflyableError as exc:
                    self._stop(host, str(exc))
                    return
                self._begun = True
            if not self._verify(host, item):
                return
            host.emit(ev.ItemReached(item.seq))
            host.emit(ev.StatusText(ev.INFO, f"Reached command #{item.seq}"))
            self._advance(host, item.seq)
            return  # at most one navigation item completes per tick
        self._stop(host, "Mission DO_JUMPs loop with no nav item: stopped")

    def _advance(self, host: MissionHost, seq: int) -> bool:
        if self.last_seq is not None and seq >= self.last_seq:
            self._finish(host)
            return False
        self.current = seq + 1
        self._begun = False
        return True

    def _finish(self, host: MissionHost) -> None:
        self.running = False
        self.complete = True
        self._begun = False
        if self.items:
            self.current = min(self.current, len(self.items) - 1)
        host.emit(ev.MissionFinished())
        host.emit(ev.StatusText(ev.INFO, "Mission complete"))
        host.mission_finished()

    def _stop(self, host: MissionHost, text: str) -> None:
        self.running = False
        self._begun = False
        host.emit(ev.StatusText(ev.WARNING, text))
        host.mission_stopped(text)

    def _do(self, host: MissionHost, item: MissionItem) -> bool:
        """Run a DO_ item (or skip an unsupported one); False if the mission stopped."""
        seq, cmd = item.seq, item.command
        if cmd == DO_CHANGE_SPEED:
            # Checked as the command is: a refusal or a cap is reported, the mission goes on.
            note = host.change_speed_kind(float(item.param1), float(item.param2))
            if note:
                host.emit(ev.StatusText(ev.WARNING, fit(f"Item {seq} {note}")))
            return self._advance(host, seq)
        if cmd == DO_JUMP:
            target, repeat = int(item.param1), int(item.param2)
            if not 1 <= target < len(self.items) or target == seq:
                self._stop(host, fit(f"Item {seq} DO_JUMP: no item {target}; stopped"))
                return False
            left = self._jumps.get(seq, repeat)
            if left < 0 and not host.finite_jumps_only:
                jump = True
            elif left > 0:
                jump = True
                self._jumps[seq] = left - 1
            else:
                jump = False
            if jump:
                self.current = target
                self._begun = False
                return True
            self._jumps.pop(seq, None)  # exhausted: reset, as when the mission restarts
            return self._advance(host, seq)
        if not (16 <= cmd < 112):  # DO_ and CONDITION_ items are skipped, NAV_ ones stop
            host.emit(ev.StatusText(ev.WARNING,
                                    fit(f"Item {seq} {command_name(cmd)} unsupported: skipped")))
            return self._advance(host, seq)
        self._stop(host, fit(f"Item {seq} {command_name(cmd)} unsupported: stopped"))
        return False

    # -- navigation items ---------------------------------------------------------------
    def _position(self, host: MissionHost, item: MissionItem
                  ) -> tuple[float | None, float | None, float]:
        """(north, east, altitude above home) of the item; north/east None for "here"."""
        if item.frame in RELATIVE_FRAMES:
            alt = float(item.z)
        elif item.frame in AMSL_FRAMES:
            alt = float(item.z) - host.home_alt_amsl()
        else:
            raise UnflyableError(fit(f"Item {item.seq} {command_name(item.command)}: frame "
                                f"{item.frame} unsupported; stopped"))
        if item.x == 0 and item.y == 0:
            return None, None, alt
        n, e = host.item_ned(item.lat_deg, item.lon_deg)
        return n, e, alt

    def _begin(self, host: MissionHost, item: MissionItem) -> None:
        self._t0 = host.now
        self._arrived_at = None
        self._hold_s = max(0.0, float(item.param1)) if item.command in (
            NAV_WAYPOINT, NAV_LOITER_TIME, NAV_DELAY) else 0.0
        if host.family == WATER:
            self._begin_water(host, item)
        else:
            self._begin_air(host, item)

    def _cannot(self, item: MissionItem, why: str) -> UnflyableError:
        return UnflyableError(fit(f"Item {item.seq} {command_name(item.command)} {why}: stopped"))

    def _begin_air(self, host: MissionHost, item: MissionItem) -> None:
        cmd, est, air = item.command, host.est, host.air
        if host.medium == Medium.SUBMERGED:
            raise self._cannot(item, "can't fly under water")
        if cmd == NAV_DELAY:
            if not air.landed:
                air.hold(est)
            return
        if cmd == NAV_RETURN_TO_LAUNCH:
            air.rtl(est, host.home_ned, host.setting("rtl_alt"))
            return
        n, e, alt = self._position(host, item)
        pn, pe, _ = est.position_ned_m
        if cmd == NAV_LAND:
            air.land(est, None if n is None else (n, e))
            return
        if cmd == NAV_TAKEOFF:
            if alt <= 0.0:
                raise self._cannot(item, "alt must be > 0")
            if air.landed:
                reason = host.mission_takeoff(alt)
                if reason:
                    raise UnflyableError(fit(f"Item {item.seq} NAV_TAKEOFF: {reason}; stopped"))
                self._point = None
            elif alt > est.altitude_m + 0.3:
                air.goto(est, pn, pe, alt)
                self._point = (pn, pe, alt)
            else:
                self._point = None
                air.hold(est)
            return
        # NAV_WAYPOINT, NAV_LOITER_TIME
        if alt < 0.0:
            raise self._cannot(item, "z<0 needs AQUA_AUTO")
        if air.landed:
            raise self._cannot(item, "needs takeoff first")
        if n is None:
            n, e = (air.hold_point[0], air.hold_point[1]) if air.phase == "hold" else (pn, pe)
        if cmd == NAV_LOITER_TIME and alt == 0.0:
            alt = est.altitude_m
        r = float(item.param2) if cmd == NAV_WAYPOINT and item.param2 > 0 else \
            host.setting("wp_radius")
        self._radius = r
        air.goto(est, n, e, alt)

    def _begin_water(self, host: MissionHost, item: MissionItem) -> None:
        cmd, est, water = item.command, host.est, host.water
        if cmd in (NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH):
            where = "under water" if host.medium == Medium.SUBMERGED else "in AQUA_AUTO"
            raise self._cannot(item, f"can't fly {where}")
        if cmd == NAV_DELAY:
            water.hold(est)
            return
        n, e, alt = self._position(host, item)
        if alt > 0.0:
            raise self._cannot(item, "z>0 needs AUTO")
        depth = -alt
        limit = host.setting("depth_max")
        if limit > 0.0 and depth > limit:
            raise self._cannot(item, "below AQUA_DEPTH_MAX")
        if n is None:
            n, e, _ = est.position_ned_m
        r = float(item.param2) if cmd == NAV_WAYPOINT and item.param2 > 0 else \
            host.setting("aqua_radius")
        self._radius = r
        self._point = (n, e, depth)
        water.goto(est, n, e, depth, radius=r)

    def _verify(self, host: MissionHost, item: MissionItem) -> bool:
        cmd, est, now = item.command, host.est, host.now
        if cmd == NAV_DELAY:
            return now - self._t0 >= self._hold_s
        if host.family == WATER:
            if self._arrived_at is None:
                if not host.water.arrived(est, self._radius, host.setting("aqua_depth_tol")):
                    return False
                self._arrived_at = now
                if self._hold_s > 0.0:
                    host.water.hold(est, self._point)
            return now - self._arrived_at >= self._hold_s
        air = host.air
        if cmd in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
            return air.landed
        if cmd == NAV_TAKEOFF:
            if self._point is None:
                return not air.landed and air.phase == "hold"
            return air.arrived(est, 1.0)
        if self._arrived_at is None:
            if not air.arrived(est, self._radius):
                return False
            self._arrived_at = now
        return now - self._arrived_at >= self._hold_s
