"""The mission executor: runs the uploaded MissionItems in AUTO (air) and AQUA_AUTO (water).

ArduPilot's conventions: item 0 is home and is never flown; MISSION_CURRENT names the
navigation item being flown; an item is "reached" (MISSION_ITEM_REACHED, and "Reached command
#N") when it completes, after its hold or loiter time. Positions are in MAV_FRAME_GLOBAL(_INT)
(z AMSL) or MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT) (z above home, negative under water); latitude
and longitude both 0 mean "here".

DO_ and CONDITION_ items run as ArduPilot's AP_Mission runs them: when a navigation item
completes, the DO_ items up to the next navigation item run at once, until a CONDITION_ item;
that condition is then watched while the next navigation item is flown, and the DO_ items
after it run when it is met. If the navigation item completes first, the rest are dropped.

The table of every command, in air and in water, is in docs/autopilot.md. In short:

- NAV_TAKEOFF, NAV_WAYPOINT / NAV_SPLINE_WAYPOINT (flown as straight legs), NAV_LOITER_TIME,
  NAV_LOITER_UNLIM, NAV_LOITER_TURNS (a circle of chords), NAV_LAND, NAV_RETURN_TO_LAUNCH,
  NAV_DELAY; in water the same positions are swum at depth -z;
- DO_JUMP, DO_CHANGE_SPEED, DO_SET_HOME, DO_SET_ROI / DO_SET_ROI_LOCATION / DO_SET_ROI_NONE
  (the vehicle faces it), DO_LAND_START (a marker), DO_SET_SERVO / DO_SET_RELAY and their
  REPEAT_ forms and DO_DIGICAM_CONTROL / DO_SET_CAM_TRIGG_DIST (payload events, logged),
  DO_FENCE_ENABLE;
- CONDITION_DELAY, CONDITION_DISTANCE, CONDITION_YAW.

Any other command is skipped with a STATUSTEXT naming its seq and command, as ArduPilot skips
what it cannot run. A handled item that cannot be flown here and now (NAV_TAKEOFF under water,
a waypoint above the surface in AQUA_AUTO, a DO_JUMP to nowhere) stops the mission with a
STATUSTEXT naming the item and why (at most 50 characters, e.g. "Item 3 NAV_TAKEOFF can't fly
under water: stopped"); the autopilot then holds (LOITER in air, AQUA_DEPTH_HOLD in water,
floating at the surface). While the GCS failsafe lets an aquatic mission finish (FS_AQUA_GCS
0), DO_JUMPs that repeat forever are not followed, so the mission does end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from firmware_sim.autopilot import events as ev
from firmware_sim.autopilot.guidance import A_HOLD, AirNav, WaterNav
from firmware_sim.autopilot.modes import WATER
from protocols.base import mavlink
from protocols.mission import DIALECT_COMMANDS, MissionItem
from protocols.mission import command_name as dialect_command_name
from protocols.vocabulary import Medium, is_nav
from world.geo import wrap_pi

if TYPE_CHECKING:
    from firmware_sim.estimation.estimator import Estimate

M = mavlink
NAV_WAYPOINT = M.MAV_CMD_NAV_WAYPOINT
NAV_SPLINE_WAYPOINT = M.MAV_CMD_NAV_SPLINE_WAYPOINT
NAV_LOITER_UNLIM = M.MAV_CMD_NAV_LOITER_UNLIM
NAV_LOITER_TURNS = M.MAV_CMD_NAV_LOITER_TURNS
NAV_LOITER_TIME = M.MAV_CMD_NAV_LOITER_TIME
NAV_RETURN_TO_LAUNCH = M.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_LAND = M.MAV_CMD_NAV_LAND
NAV_TAKEOFF = M.MAV_CMD_NAV_TAKEOFF
NAV_DELAY = M.MAV_CMD_NAV_DELAY
DO_CHANGE_SPEED = M.MAV_CMD_DO_CHANGE_SPEED
DO_JUMP = M.MAV_CMD_DO_JUMP
CONDITION_DELAY = M.MAV_CMD_CONDITION_DELAY
CONDITION_DISTANCE = M.MAV_CMD_CONDITION_DISTANCE
CONDITION_YAW = M.MAV_CMD_CONDITION_YAW

#: The navigation commands this executor flies.
NAV_COMMANDS = frozenset({NAV_WAYPOINT, NAV_SPLINE_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS,
                          NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF,
                          NAV_DELAY})
#: The DO_ commands it runs (DO_JUMP is followed while looking for the next item).
DO_COMMANDS = frozenset({
    DO_CHANGE_SPEED, DO_JUMP, M.MAV_CMD_DO_SET_HOME, M.MAV_CMD_DO_SET_ROI,
    M.MAV_CMD_DO_SET_ROI_LOCATION, M.MAV_CMD_DO_SET_ROI_NONE, M.MAV_CMD_DO_LAND_START,
    M.MAV_CMD_DO_SET_SERVO, M.MAV_CMD_DO_SET_RELAY, M.MAV_CMD_DO_REPEAT_SERVO,
    M.MAV_CMD_DO_REPEAT_RELAY, M.MAV_CMD_DO_DIGICAM_CONTROL, M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    M.MAV_CMD_DO_FENCE_ENABLE})
#: The CONDITION_ commands it watches.
CONDITION_COMMANDS = frozenset({CONDITION_DELAY, CONDITION_DISTANCE, CONDITION_YAW})
SUPPORTED_COMMANDS = NAV_COMMANDS | DO_COMMANDS | CONDITION_COMMANDS
#: What the vehicle stores at upload: every command of the dialect (the rest are skipped in
#: flight, with a message, as ArduPilot does), checked by protocols.mission.item_problem.
UPLOAD_COMMANDS = DIALECT_COMMANDS
#: How many items the vehicle stores in each list (the mission with its home item, the fence,
#: the rally points): an upload of more is refused with MAV_MISSION_NO_SPACE, a saved list of
#: more is refused at start, and ``missions`` refuses a plan whose phase needs more. MAVLink's
#: count would allow 65 535; a flight controller's storage holds far fewer (ArduPilot about
#: 700 items on a Pixhawk-class board, PX4 500 in RAM), and this vehicle's 30 s of flight and
#: 10 minutes of swimming use a few dozen.
MISSION_MAX_ITEMS = 700
RELATIVE_FRAMES = frozenset({M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                             M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
AMSL_FRAMES = frozenset({M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT})
_MAX_STEPS_PER_TICK = 64
DEFAULT_CIRCLE_RADIUS_M = 5.0  # ArduCopter's CIRCLE_RADIUS default, for LOITER_TURNS radius 0
CHORD_PASS_RADIUS_M = 1.5  # a chord point of a LOITER_TURNS circle counts as passed within
DEFAULT_YAW_RATE_DEG_S = 45.0  # CONDITION_YAW with rate 0
YAW_REACHED_DEG = 2.0  # CONDITION_YAW is met within this (ArduCopter's test)

SHORT_NAMES = {NAV_RETURN_TO_LAUNCH: "NAV_RTL"}


def command_name(command: int) -> str:
    """The name a STATUSTEXT uses: the dialect's (``protocols.mission.command_name``), NAV_RTL
    for short, CMD_<n> for a number the dialect does not define."""
    name = SHORT_NAMES.get(command)
    if name is not None:
        return name
    if command in DIALECT_COMMANDS:
        return dialect_command_name(command)
    return f"CMD_{command}"


def fit(text: str, limit: int = 50) -> str:
    """``text`` in one STATUSTEXT (50 characters): drop "NAV_"/"DO_" prefixes, then cut."""
    if len(text) > limit:
        text = text.replace("NAV_", "").replace("DO_", "").replace("CONDITION_", "")
    if len(text) > limit:
        text = text[:limit - 3] + "..."
    return text


class MissionHost(Protocol):
    """What the executor needs from the autopilot (it reads these, never sets them)."""

    @property
    def now(self) -> float: ...
    @property
    def est(self) -> Estimate | None: ...
    @property
    def medium(self) -> Medium: ...
    @property
    def air(self) -> AirNav: ...
    @property
    def water(self) -> WaterNav: ...
    @property
    def finite_jumps_only(self) -> bool: ...
    @property
    def family(self) -> str: ...
    def item_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]: ...
    def home_alt_amsl(self) -> float: ...
    @property
    def home_ned(self) -> tuple[float, float]: ...  # a property, as Autopilot's
    @property
    def rtl_point(self) -> tuple[float, float]: ...  # home, or the nearest rally point
    def setting(self, name: str) -> float: ...
    def mission_takeoff(self, alt_m: float) -> str | None: ...
    def change_speed_kind(self, kind: float, speed_m_s: float) -> str | None: ...
    def set_home_ne(self, north_m: float, east_m: float) -> None: ...
    def fence_enable(self, setting: int) -> None: ...
    def emit(self, event: ev.Event) -> None: ...
    def mission_stopped(self, text: str) -> None: ...
    def mission_finished(self) -> None: ...


def _estimate(host: MissionHost) -> Estimate:
    """The host's estimate: the executor is stepped by the autopilot's outer loop, which runs
    on an estimate, so None here is a bug."""
    est = host.est
    if est is None:
        raise RuntimeError("the mission executor ran before the first estimate")
    return est


class UnflyableError(Exception):
    """An item the vehicle cannot fly here and now; the message is the STATUSTEXT."""


@dataclass
class _Condition:
    """A CONDITION_ item being watched, and when it began (s)."""

    item: MissionItem
    since: float
    yaw_target: float | None = None  # CONDITION_YAW's heading (rad)
    yaw_rate: float = 0.0  # rad/s
    yaw_dir: int = 0  # -1 counter-clockwise, 1 clockwise, 0 the shorter way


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
        # The DO_/CONDITION_ items waiting on a condition while the current nav item flies.
        self._waiting: list[MissionItem] = []
        self._condition: _Condition | None = None
        self._circle: list[tuple[float, float]] = []  # LOITER_TURNS chord points still to pass
        self.roi_ne: tuple[float, float] | None = None
        self._yaw_hold: float | None = None  # a heading CONDITION_YAW left in force (rad)
        self._trigger_m = 0.0  # DO_SET_CAM_TRIGG_DIST spacing (0: off)
        self._trigger_from: tuple[float, float] | None = None
        self.images = 0  # camera triggers so far
        self._last_steer: float | None = None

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
            return int(M.MISSION_STATE_NO_MISSION)
        if self.complete:
            return int(M.MISSION_STATE_COMPLETE)
        if self.running:
            return int(M.MISSION_STATE_ACTIVE)
        if self.started:
            return int(M.MISSION_STATE_PAUSED)
        return int(M.MISSION_STATE_NOT_STARTED)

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
        self._drop_waiting()
        self._end_payload()

    def start(self, first: int | None = None, last: int | None = None) -> None:
        """Run from ``first`` (default 1) to ``last`` (default the end)."""
        self.current = max(1, first if first is not None else 1)
        self.last_seq = last
        self._jumps.clear()
        self.running = True
        self.started = True
        self.complete = False
        self._begun = False
        self._drop_waiting()
        self._end_payload()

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
        """Leaving AUTO: the item is re-begun on resume; ROI and camera spacing end, as
        ArduCopter ends them outside AUTO."""
        self.running = False
        self._begun = False
        self._drop_waiting()
        self.roi_ne = None
        self._yaw_hold = None
        self._trigger_m = 0.0

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.items):
            return False
        self.current = max(1, seq)
        self.complete = False
        self._begun = False
        self._drop_waiting()
        return True

    def _drop_waiting(self) -> None:
        self._waiting = []
        self._condition = None

    def _end_payload(self) -> None:
        self.roi_ne = None
        self._yaw_hold = None
        self._trigger_m = 0.0
        self._trigger_from = None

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
            if not is_nav(cmd) or cmd not in NAV_COMMANDS:
                if not self._between(host, item):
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
            self._watch(host)
            self._steer(host)
            if not self._verify(host, item):
                return
            self._drop_waiting()  # ArduPilot drops what still waits when the nav item ends
            host.emit(ev.ItemReached(item.seq))
            host.emit(ev.StatusText(ev.INFO, f"Reached command #{item.seq}"))
            self._advance(host, item.seq)
            return  # at most one navigation item completes per tick
        self._stop(host, "Mission DO_JUMPs loop with no nav item: stopped")

    def _between(self, host: MissionHost, item: MissionItem) -> bool:
        """An item between navigation items: run, defer behind a condition, or skip it.
        False if the mission stopped."""
        seq, cmd = item.seq, item.command
        if cmd == DO_JUMP:
            return self._jump(host, item)
        if is_nav(cmd):  # a navigation command this vehicle does not fly
            host.emit(ev.StatusText(ev.WARNING,
                                    fit(f"Item {seq} {command_name(cmd)} unsupported: skipped")))
            return self._advance(host, seq)
        if self._condition is not None or cmd in CONDITION_COMMANDS:
            if self._condition is None:
                self._condition = self._new_condition(host, item)
            else:
                self._waiting.append(item)
            return self._advance(host, seq)
        self._run(host, item)
        return self._advance(host, seq)

    def _jump(self, host: MissionHost, item: MissionItem) -> bool:
        seq = item.seq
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
        self._drop_waiting()
        self._end_payload()
        if self.items:
            self.current = min(self.current, len(self.items) - 1)
        host.emit(ev.MissionFinished())
        host.emit(ev.StatusText(ev.INFO, "Mission complete"))
        host.mission_finished()

    def _stop(self, host: MissionHost, text: str) -> None:
        self.running = False
        self._begun = False
        self._drop_waiting()
        host.emit(ev.StatusText(ev.WARNING, text))
        host.mission_stopped(text)

    # -- DO_ items ----------------------------------------------------------------------
    def _run(self, host: MissionHost, item: MissionItem) -> None:
        """Run one DO_ item now (DO_JUMP aside); unsupported ones are skipped with a word."""
        seq, cmd = item.seq, item.command
        p1, p2 = float(item.param1), float(item.param2)
        if cmd == DO_CHANGE_SPEED:
            # Checked as the command is: a refusal or a cap is reported, the mission goes on.
            note = host.change_speed_kind(p1, p2)
            if note:
                host.emit(ev.StatusText(ev.WARNING, fit(f"Item {seq} {note}")))
        elif cmd == M.MAV_CMD_DO_SET_HOME:
            if p1 == 1 or (item.x == 0 and item.y == 0):
                n, e, _ = _estimate(host).position_ned_m
            else:
                n, e = host.item_ned(item.lat_deg, item.lon_deg)
            host.set_home_ne(n, e)
            host.emit(ev.StatusText(ev.INFO, fit(f"Item {seq} home set")))
        elif cmd in (M.MAV_CMD_DO_SET_ROI, M.MAV_CMD_DO_SET_ROI_LOCATION,
                     M.MAV_CMD_DO_SET_ROI_NONE):
            self._roi(host, item)
        elif cmd == M.MAV_CMD_DO_LAND_START:
            pass  # a marker: where a landing sequence begins
        elif cmd == M.MAV_CMD_DO_FENCE_ENABLE:
            host.fence_enable(int(p1))
        elif cmd == M.MAV_CMD_DO_SET_SERVO:
            self._payload(host, seq, "servo", f"servo {int(p1)} = {int(p2)} us")
        elif cmd == M.MAV_CMD_DO_REPEAT_SERVO:
            self._payload(host, seq, "servo", f"servo {int(p1)} = {int(p2)} us x{int(item.param3)}")
        elif cmd == M.MAV_CMD_DO_SET_RELAY:
            state = {0: "off", 1: "on", 2: "toggled"}.get(int(p2), str(int(p2)))
            self._payload(host, seq, "relay", f"relay {int(p1)} {state}")
        elif cmd == M.MAV_CMD_DO_REPEAT_RELAY:
            self._payload(host, seq, "relay", f"relay {int(p1)} toggled x{int(p2)}")
        elif cmd == M.MAV_CMD_DO_DIGICAM_CONTROL:
            if item.x != 0:  # param5: shoot
                self._trigger(host, seq)
        elif cmd == M.MAV_CMD_DO_SET_CAM_TRIGG_DIST:
            self._trigger_m = max(0.0, p1)
            n, e, _ = _estimate(host).position_ned_m
            self._trigger_from = (n, e)
            if self._trigger_m > 0.0 and item.param3 == 1:
                self._trigger(host, seq)
            what = f"camera every {self._trigger_m:g} m" if self._trigger_m > 0 else "camera off"
            host.emit(ev.StatusText(ev.INFO, fit(f"Item {seq} {what}")))
        else:
            host.emit(ev.StatusText(ev.WARNING,
                                    fit(f"Item {seq} {command_name(cmd)} unsupported: skipped")))

    def _payload(self, host: MissionHost, seq: int, kind: str, detail: str) -> None:
        host.emit(ev.PayloadAction(seq, kind, detail))
        host.emit(ev.StatusText(ev.INFO, fit(f"Item {seq} {detail}")))

    def _trigger(self, host: MissionHost, seq: int) -> None:
        self.images += 1
        est = _estimate(host)
        n, e, _ = est.position_ned_m
        host.emit(ev.CameraTriggered(seq, self.images, n, e, est.altitude_m))

    def _roi(self, host: MissionHost, item: MissionItem) -> None:
        cmd = item.command
        if cmd == M.MAV_CMD_DO_SET_ROI and int(item.param1) not in (0, 3):
            host.emit(ev.StatusText(ev.WARNING, fit(
                f"Item {item.seq} SET_ROI mode {int(item.param1)} unsupported: skipped")))
            return
        if cmd == M.MAV_CMD_DO_SET_ROI_NONE or (item.x == 0 and item.y == 0):
            self.roi_ne = None  # ArduPilot: an ROI at 0, 0 cancels it
            return
        self.roi_ne = host.item_ned(item.lat_deg, item.lon_deg)
        self._yaw_hold = None

    # -- CONDITION_ items ---------------------------------------------------------------
    def _new_condition(self, host: MissionHost, item: MissionItem) -> _Condition:
        cond = _Condition(item, host.now)
        if item.command == CONDITION_YAW:
            angle = math.radians(float(item.param1))
            rate = float(item.param2) if item.param2 > 0 else DEFAULT_YAW_RATE_DEG_S
            cond.yaw_rate = math.radians(rate)
            cond.yaw_dir = int(item.param3)
            if item.param4 == 1:  # relative: the direction says which way (0 is clockwise)
                way = -1 if cond.yaw_dir == -1 else 1
                cond.yaw_target = wrap_pi(self._yaw_now(host) + way * abs(angle))
                cond.yaw_dir = way
            else:
                cond.yaw_target = wrap_pi(angle)
            self.roi_ne = None
        return cond

    def _yaw_now(self, host: MissionHost) -> float:
        if host.family == WATER:
            return float(host.water.heading)
        return float(host.air.yaw)

    def _watch(self, host: MissionHost) -> None:
        """Check the condition in force; when it is met, run what waited behind it."""
        while self._condition is not None and self._met(host, self._condition):
            self._condition = None
            waiting, self._waiting = self._waiting, []
            for i, item in enumerate(waiting):
                if item.command in CONDITION_COMMANDS:
                    self._condition = self._new_condition(host, item)
                    self._waiting = waiting[i + 1:]
                    break
                self._run(host, item)

    def _met(self, host: MissionHost, cond: _Condition) -> bool:
        cmd, p1 = cond.item.command, float(cond.item.param1)
        if cmd == CONDITION_DELAY:
            return host.now - cond.since >= p1
        if cmd == CONDITION_DISTANCE:
            target = self._target_ne()
            if target is None:
                return True
            n, e, _ = _estimate(host).position_ned_m
            return math.hypot(target[0] - n, target[1] - e) <= p1
        assert cond.yaw_target is not None
        if abs(wrap_pi(self._yaw_now(host) - cond.yaw_target)) > 1e-6:
            return False  # still turning the setpoint
        yaw = _estimate(host).euler_rad[2]
        if abs(math.degrees(wrap_pi(yaw - cond.yaw_target))) <= YAW_REACHED_DEG:
            self._yaw_hold = cond.yaw_target
            return True
        return False

    def _target_ne(self) -> tuple[float, float] | None:
        if self._point is None:
            return None
        return self._point[0], self._point[1]

    # -- heading: CONDITION_YAW's turn, the ROI, and the camera spacing -----------------
    def _steer(self, host: MissionHost) -> None:
        est = _estimate(host)
        water = host.family == WATER
        cond = self._condition
        last, self._last_steer = self._last_steer, host.now
        dt = 0.02 if last is None else min(max(host.now - last, 0.0), 0.1)
        if cond is not None and cond.yaw_target is not None:
            now_yaw = self._yaw_now(host)
            err = wrap_pi(cond.yaw_target - now_yaw)
            if cond.yaw_dir and err * cond.yaw_dir < 0 and abs(err) > 1e-6:
                err += cond.yaw_dir * 2 * math.pi  # the long way round, as asked
            step = cond.yaw_rate * dt
            self._face(host, cond.yaw_target if abs(err) <= step else
                       wrap_pi(now_yaw + math.copysign(step, err)), water)
        elif self.roi_ne is not None:
            n, e, _ = est.position_ned_m
            dn, de = self.roi_ne[0] - n, self.roi_ne[1] - e
            if math.hypot(dn, de) > 1.0:
                self._face(host, math.atan2(de, dn), water)
        elif self._yaw_hold is not None:
            self._face(host, self._yaw_hold, water)
        if self._trigger_m > 0.0 and self._trigger_from is not None:
            n, e, _ = est.position_ned_m
            if math.hypot(n - self._trigger_from[0], e - self._trigger_from[1]) >= \
                    self._trigger_m:
                self._trigger_from = (n, e)
                self._trigger(host, self.current)

    @staticmethod
    def _face(host: MissionHost, yaw: float, water: bool) -> None:
        if water:
            host.water.face(yaw)
        else:
            host.air.yaw = yaw

    # -- navigation items ---------------------------------------------------------------
    def _position(self, host: MissionHost, item: MissionItem
                  ) -> tuple[tuple[float, float] | None, float]:
        """((north, east), altitude above home) of the item; (north, east) None for "here"."""
        if item.frame in RELATIVE_FRAMES:
            alt = float(item.z)
        elif item.frame in AMSL_FRAMES:
            alt = float(item.z) - host.home_alt_amsl()
        else:
            raise UnflyableError(fit(f"Item {item.seq} {command_name(item.command)}: frame "
                                f"{item.frame} unsupported; stopped"))
        if item.x == 0 and item.y == 0:
            return None, alt
        return host.item_ned(item.lat_deg, item.lon_deg), alt

    def _begin(self, host: MissionHost, item: MissionItem) -> None:
        self._t0 = host.now
        self._arrived_at = None
        self._circle = []
        self._point = None
        cmd = item.command
        self._hold_s = max(0.0, float(item.param1)) if cmd in (
            NAV_WAYPOINT, NAV_SPLINE_WAYPOINT, NAV_LOITER_TIME, NAV_DELAY) else 0.0
        if cmd == NAV_LOITER_UNLIM:
            self._hold_s = math.inf
        if cmd == NAV_DELAY and item.param1 < 0:
            raise self._cannot(item, "time of day unsupported")
        if host.family == WATER:
            self._begin_water(host, item)
        else:
            self._begin_air(host, item)

    def _cannot(self, item: MissionItem, why: str) -> UnflyableError:
        return UnflyableError(fit(f"Item {item.seq} {command_name(item.command)} {why}: stopped"))

    def _circle_points(self, item: MissionItem, centre: tuple[float, float],
                       here: tuple[float, float]) -> list[tuple[float, float]]:
        """LOITER_TURNS as chords: from the circle's point nearest ``here``, round ``param1``
        turns (clockwise seen from above; a negative radius turns the other way)."""
        r = float(item.param3)
        turns = float(item.param1)
        radius = abs(r) if abs(r) >= 1.0 else DEFAULT_CIRCLE_RADIUS_M
        way = -1.0 if r < 0 else 1.0
        per_turn = min(36, max(8, math.ceil(2 * math.pi * radius / 3.0)))
        start = math.atan2(here[1] - centre[1], here[0] - centre[0])
        count = max(1, round(turns * per_turn))
        return [(centre[0] + radius * math.cos(start + way * 2 * math.pi * k / per_turn),
                 centre[1] + radius * math.sin(start + way * 2 * math.pi * k / per_turn))
                for k in range(count + 1)]

    def _begin_air(self, host: MissionHost, item: MissionItem) -> None:
        cmd, est, air = item.command, _estimate(host), host.air
        if host.medium == Medium.SUBMERGED:
            raise self._cannot(item, "can't fly under water")
        if cmd == NAV_DELAY:
            if not air.landed:
                air.hold(est)
            return
        if cmd == NAV_RETURN_TO_LAUNCH:
            air.rtl(est, host.rtl_point, host.setting("rtl_alt"))
            return
        ne, alt = self._position(host, item)
        pn, pe, _ = est.position_ned_m
        if cmd == NAV_LAND:
            air.land(est, ne)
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
        # NAV_WAYPOINT, NAV_SPLINE_WAYPOINT, NAV_LOITER_TIME / _UNLIM / _TURNS
        if alt < 0.0:
            raise self._cannot(item, "z<0 needs AQUA_AUTO")
        if air.landed:
            raise self._cannot(item, "needs takeoff first")
        if ne is None:
            held = air.phase == A_HOLD
            ne = (air.hold_point[0], air.hold_point[1]) if held else (pn, pe)
        n, e = ne
        if cmd in (NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_LOITER_TURNS) and alt == 0.0:
            alt = est.altitude_m
        r = float(item.param2) if cmd == NAV_WAYPOINT and item.param2 > 0 else \
            host.setting("wp_radius")
        self._radius = r
        self._point = (n, e, alt)
        if cmd == NAV_LOITER_TURNS:
            self._circle = self._circle_points(item, (n, e), (pn, pe))
            self._radius = CHORD_PASS_RADIUS_M
            n, e = self._circle.pop(0)
        air.goto(est, n, e, alt)

    def _begin_water(self, host: MissionHost, item: MissionItem) -> None:
        cmd, est, water = item.command, _estimate(host), host.water
        if cmd in (NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH):
            where = "under water" if host.medium == Medium.SUBMERGED else "in AQUA_AUTO"
            raise self._cannot(item, f"can't fly {where}")
        if cmd == NAV_DELAY:
            water.hold(est)
            return
        ne, alt = self._position(host, item)
        if alt > 0.0:
            raise self._cannot(item, "z>0 needs AUTO")
        depth = -alt
        limit = host.setting("depth_max")
        if limit > 0.0 and depth > limit:
            raise self._cannot(item, "below AQUA_DEPTH_MAX")
        pn, pe, _ = est.position_ned_m
        n, e = (pn, pe) if ne is None else ne
        r = float(item.param2) if cmd == NAV_WAYPOINT and item.param2 > 0 else \
            host.setting("aqua_radius")
        self._radius = r
        self._point = (n, e, depth)
        if cmd == NAV_LOITER_TURNS:
            self._circle = self._circle_points(item, (n, e), (pn, pe))
            self._radius = CHORD_PASS_RADIUS_M
            n, e = self._circle.pop(0)
        water.goto(est, n, e, depth, radius=self._radius)

    def _next_chord(self, host: MissionHost) -> bool:
        """Passing a LOITER_TURNS chord point: head for the next; False when none is left."""
        if not self._circle:
            return False
        n, e = self._circle.pop(0)
        assert self._point is not None
        if host.family == WATER:
            host.water.goto(_estimate(host), n, e, self._point[2], radius=self._radius)
        else:
            host.air.goto(_estimate(host), n, e, self._point[2])
        return True

    def _verify(self, host: MissionHost, item: MissionItem) -> bool:
        cmd, est, now = item.command, _estimate(host), host.now
        if cmd == NAV_DELAY:
            return now - self._t0 >= self._hold_s
        if host.family == WATER:
            if self._arrived_at is None:
                if not host.water.arrived(est, self._radius, host.setting("aqua_depth_tol")):
                    return False
                if self._next_chord(host):
                    return False
                self._arrived_at = now
                if self._hold_s > 0.0:
                    host.water.hold(est, None if cmd == NAV_LOITER_TURNS else self._point)
            return now - self._arrived_at >= self._hold_s
        air = host.air
        if cmd in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
            return air.landed
        if cmd == NAV_TAKEOFF:
            if self._point is None:
                return not air.landed and air.phase == A_HOLD
            return air.arrived(est, 1.0)
        if self._arrived_at is None:
            if not air.arrived(est, self._radius):
                return False
            if self._next_chord(host):
                return False
            self._arrived_at = now
        return now - self._arrived_at >= self._hold_s
