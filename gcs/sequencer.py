"""The amphibious mission sequencer: a plan from ``missions``, flown phase by phase.

For each phase (``missions.to_missions``): upload its mission and verify it; switch to the
phase's mode (AUTO in air, AQUA_AUTO in water; the switch is guarded by the vehicle and retried
over whichever link is up); arm if needed; follow it to the end; for a phase that ends with a
landing, wait until the vehicle is down (on the water, floating, or on the ground).

Dark periods are expected under water: when a band goes silent the sequencer reports it and
keeps waiting; only the phase's deadline (its estimated time times ``margin`` plus ``slack_s``)
ends the wait. Every step has a timeout and retries; a failure takes the abort path (surface if
in water, then RTL) and the run ends with the reason.

Pre-flight, before anything is sent: the plan validates; the vehicle is where the plan starts
(its ``[start]`` position, else its home) within ``home_tolerance_m`` (``HOME_TOLERANCE_M``,
25 m), or with ``resume`` within the plan's reach of its home; the packs are those the plan's
budget assumed. A refusal raises ``PreflightError`` inside ``run``, which ends the run with a
summary whose ``refused`` is true and nothing sent to the vehicle.

Every time here is the station's clock (``GroundStation.now``): simulated seconds against a
SITL at any speedup or in lockstep, wall seconds against a real vehicle. Events are
``SequencerEvent`` values: each is logged as one line, handed to ``on_event`` and published on
``amphib/gcs/<sysid>/state`` by whoever listens (the CLI does). ``time_s`` is station seconds
since the start; ``sim_s`` is the vehicle's own clock (time_boot_ms).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import missions
from gcs.errors import GcsError, RefusedError, TimedOutError, from_protocol
from gcs.station import GroundStation
from gcs.vehicle import ProgressCallback, Vehicle, same_mission
from gcs.whereabouts import describe_offset, distance_m, format_distance
from missions import Domain, PhaseMission, Plan
from missions.fence import fence_items, fence_params, rally_items
from protocols.base import mavlink
from protocols.command import statustext_of
from protocols.modes import Mode
from protocols.vocabulary import Medium

M = mavlink
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
# How far the vehicle may be from where the plan starts. An M8 receiver's error is 2 m CEP
# (5 m at worst after a cold start), a home read off a map or a phone is good to about 10 m;
# 25 m allows both, and is still less than the length of a river bank: a vehicle farther off
# than this would fly its first leg from somewhere the plan's budget and links never saw.
HOME_TOLERANCE_M = 25.0
POSITION_WAIT_S = 10.0  # for a first position from the vehicle


class PreflightError(GcsError):
    """The plan does not fit this vehicle as it is (where it is, its packs) or is invalid:
    refused before anything was sent. The command line exits 2 for it (the input is wrong)."""


def _like(last: GcsError | None, message: str) -> GcsError:
    """``message`` as an error of the same kind as ``last`` (the final try's), so a mode
    switch the vehicle kept refusing is still a refusal."""
    if isinstance(last, RefusedError):
        return RefusedError(message, last.vehicle_says)
    return type(last)(message) if last is not None else GcsError(message)


@dataclass(frozen=True)
class SequencerEvent:
    """One thing that happened. ``kind``: start, phase, step, item, link, vehicle (a warning
    or worse the vehicle said: a failsafe, a refusal), done, abort, error, warning. ``phase``
    is the phase index (None outside phases). ``time_s``: station seconds since the run
    started; ``sim_s``: the vehicle's clock."""

    time_s: float
    sim_s: float | None
    kind: str
    text: str
    phase: int | None = None
    phase_name: str | None = None
    data: dict[str, Any] = field(default_factory=dict)

    def line(self) -> str:
        where = "" if self.phase is None else f" [{self.phase}:{self.phase_name}]"
        return f"{self.time_s:7.1f} s {self.kind:<7}{where} {self.text}"

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Timeouts:
    """Station seconds: simulated seconds against a SITL (module docstring)."""

    margin: float = 2.0  # a phase may take this many times its estimate ...
    slack_s: float = 60.0  # ... plus this
    settle_s: float = 30.0  # to be down and still after a landing
    surface_s: float = 60.0  # for the abort path's surfacing
    arm_s: float = 30.0  # for pre-arm checks to pass
    mode_attempts: int = 4  # tries of a guarded mode switch
    mode_retry_s: float = 2.0  # wait between them
    links_s: float = 15.0  # for a first link at the start


@dataclass
class PhaseReport:
    index: int
    name: str
    medium: str
    ok: bool = False
    time_s: float = 0.0  # station seconds
    sim_s: float | None = None  # by the vehicle's clock
    estimated_s: float | None = None
    items: int = 0
    reached: list[int] = field(default_factory=list)
    dark: list[dict[str, Any]] = field(default_factory=list)
    error: str | None = None


@dataclass
class FlightSummary:
    plan: str
    sysid: int
    ok: bool
    reason: str | None
    time_s: float  # station seconds: simulated against a SITL
    phases: list[PhaseReport]
    batteries: dict[str, Any]
    links: dict[str, Any]
    events: int
    # True when pre-flight refused the flight (PreflightError): nothing was sent.
    refused: bool = False
    # The station clock the times count: its rate against the event loop at the end ("kind":
    # "station"), or lockstep's simulated time ("kind": "lockstep", its epoch and seed).
    clock: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def lines(self) -> list[str]:
        out = [f"plan {self.plan!r} on vehicle {self.sysid}: "
               f"{'completed' if self.ok else 'FAILED: ' + str(self.reason)} "
               f"in {self.time_s:.1f} s"]
        for p in self.phases:
            sim = "" if p.sim_s is None else f", {p.sim_s:.1f} s simulated"
            est = "" if p.estimated_s is None else f" (estimated {p.estimated_s:.1f} s)"
            dark = "; dark: " + ", ".join(f"{d['band']} {d['duration_s']:.1f} s"
                                          for d in p.dark) if p.dark else ""
            status = "ok" if p.ok else f"failed: {p.error}"
            out.append(f"  phase {p.index} {p.name} ({p.medium}): {status}, {p.time_s:.1f} s"
                       f"{sim}{est}, {len(set(p.reached))}/{p.items} items{dark}")
        for bid, b in self.batteries.items():
            out.append(f"  battery {bid}: {b.get('consumed_mah')} mAh used, "
                       f"{b.get('remaining_pct')} % left")
        for name, s in self.links.items():
            out.append(f"  link {name}: received {s['received']}, lost {s['lost']}")
        return out


EventCallback = Callable[[SequencerEvent], None]


class Sequencer:
    """Flies ``plan`` with ``vehicle`` (see the module docstring)."""

    def __init__(self, station: GroundStation, vehicle: Vehicle, plan: Plan, *,
                 on_event: EventCallback | None = None, timeouts: Timeouts | None = None,
                 log: Callable[[str], None] | None = None,
                 home_tolerance_m: float = HOME_TOLERANCE_M,
                 on_progress: ProgressCallback | None = None) -> None:
        self.station, self.vehicle, self.plan = station, vehicle, plan
        self._on_progress = on_progress  # the transfers' (gcs.vehicle.ProgressCallback)
        self.home_tolerance_m = home_tolerance_m
        self.timeouts = timeouts or Timeouts()
        self._on_event = on_event
        self._log = log
        self.events: list[SequencerEvent] = []
        self._t0 = station.now()
        self._phase: PhaseMission | None = None
        self._reports: list[PhaseReport] = []
        self._dark_since: dict[str, float] = {}
        self._missions: tuple[PhaseMission, ...] = ()
        self._estimates: dict[int, float] = {}
        station.on_link_change(self._link_changed)

    # -- events --

    def _sim_s(self) -> float | None:
        b = self.vehicle.state.boot_ms
        return None if b is None else b / 1e3

    def emit(self, kind: str, text: str, **data: Any) -> SequencerEvent:
        pm = self._phase
        event = SequencerEvent(round(self.station.now() - self._t0, 3), self._sim_s(), kind, text,
                               None if pm is None else pm.index,
                               None if pm is None else pm.name, data)
        self.events.append(event)
        if self._log is not None:
            self._log(event.line())
        if self._on_event is not None:
            self._on_event(event)
        return event

    def _vehicle_said(self, msg: mavlink.MAVLink_message) -> None:
        """The vehicle's STATUSTEXTs of WARNING or worse (failsafes, refusals) as events."""
        if msg.get_type() != "STATUSTEXT" or \
                msg.get_srcComponent() != M.MAV_COMP_ID_AUTOPILOT1 or \
                msg.severity > M.MAV_SEVERITY_WARNING:
            return
        severity = M.enums["MAV_SEVERITY"][msg.severity].name.removeprefix("MAV_SEVERITY_")
        self.emit("vehicle", f"vehicle says: {statustext_of(msg)}", severity=severity)

    def _link_changed(self, sysid: int, link: str, up: bool) -> None:
        if sysid != self.vehicle.sysid:
            return
        now = self.station.now()
        if not up:
            # Dark since the last message heard, not since the loss was declared.
            monitor = self.station.links[link].monitor
            self._dark_since[link] = monitor.last_heard.get(sysid, now)
            expected = self.vehicle.state.medium == Medium.SUBMERGED or (
                self._phase is not None and self._phase.medium is Domain.AQUATIC)
            self.emit("link", f"{link} lost" + (" (expected under water)" if expected else ""),
                      band=link, up=False, expected=expected)
            return
        since = self._dark_since.pop(link, None)
        if since is None:
            return
        dark_s = now - since
        self.emit("link", f"{link} back after {dark_s:.1f} s dark", band=link, up=True,
                  dark_s=round(dark_s, 2))
        if self._reports and self._phase is not None:
            self._reports[-1].dark.append({"band": link, "start_s": round(since - self._t0, 2),
                                           "duration_s": round(dark_s, 2)})

    # -- waiting --

    async def _wait(self, predicate: Callable[[], bool], timeout_s: float, what: str,
                    each: Callable[[], None] | None = None) -> None:
        deadline = self.station.now() + timeout_s
        while not predicate():
            if each is not None:
                each()
            if self.station.now() > deadline:
                s = self.vehicle.state
                raise TimedOutError(f"timed out after {timeout_s:.0f} s waiting for "
                               f"{what} (mode {s.mode_name}, medium {s.medium_name})")
            await self.station.sleep(0.05)

    def _any_link_up(self) -> bool:
        return self.station.any_link_up(self.vehicle.sysid)

    # -- steps --

    async def _mode(self, mode: Mode) -> None:
        """A guarded switch, retried: the vehicle may not yet see itself floating."""
        last: GcsError | None = None
        for attempt in range(1, self.timeouts.mode_attempts + 1):
            if self.vehicle.state.mode == mode:
                return
            try:
                await self.vehicle.set_mode(mode, confirm_s=12.0)
                self.emit("step", f"mode {mode.name}", mode=mode.name)
                return
            except GcsError as exc:
                last = exc
                self.emit("warning", f"mode {mode.name}, try {attempt}: {exc}")
                await self.station.sleep(self.timeouts.mode_retry_s)
        raise _like(last, f"could not switch to {mode.name}: {last}")

    async def _arm(self) -> None:
        """Arm, waiting out pre-arm checks that are not yet passed (the estimator settling,
        as ArduPilot's "PreArm: ..." answers TEMPORARILY_REJECTED) for ``arm_s``."""
        deadline = self.station.now() + self.timeouts.arm_s
        while True:
            result = await self.vehicle.command(M.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0),
                                                check=False)
            if result.ok:
                self.emit("step", "armed")
                return
            if result.result != M.MAV_RESULT_TEMPORARILY_REJECTED or \
                    self.station.now() > deadline:
                raise from_protocol(result.error or "arming failed", result.reason,
                                    vehicle_says=result.statustext)
            await self.station.sleep(1.0)

    async def _upload(self, pm: PhaseMission) -> None:
        await self._wait(self._any_link_up, 120.0, "a live link to upload over")
        for attempt in (1, 2):  # upload_mission restarts a transfer itself; this is for
            try:                # a verification that found something else on the vehicle
                await self.vehicle.upload_mission(pm.items, progress=self._on_progress)
                self.emit("step", f"uploaded {len(pm.items)} items and verified them",
                          items=len(pm.items), link=self.station.best_link(self.vehicle.sysid))
                return
            except GcsError as exc:
                if attempt == 2:
                    raise
                self.emit("warning", f"upload try {attempt}: {exc}")

    async def _follow(self, pm: PhaseMission) -> None:
        """Until the vehicle says the mission is complete (and, if it ends in a landing, is
        down); reports each item as it becomes current."""
        s = self.vehicle.state
        report = self._reports[-1]
        last = len(pm.items) - 1
        # "active": seen ACTIVE, so a COMPLETE is this mission's; "left_at": left its mode
        shown: dict[str, float] = {"seq": -1, "active": 0}
        start_reached = len(s.reached)

        def progress() -> None:
            for seq in s.reached[start_reached:]:
                # Only the plan's items: a phase's DO_CHANGE_SPEED is never "reached".
                if seq not in report.reached and 0 < seq < len(pm.plan_item) and \
                        pm.plan_item[seq] is not None:
                    report.reached.append(seq)
            if s.mission_seq is not None and s.mission_seq != shown["seq"] and \
                    s.mission_total == last and 0 < s.mission_seq <= last:
                shown["seq"] = s.mission_seq
                j = pm.plan_item[s.mission_seq]
                what = "" if j is None else \
                    f" ({missions.model.item_type_name(self.plan.phases[pm.index].items[j])})"
                links = self._link_summary()
                radios = " ".join(f"{n} {'up' if up else 'DOWN'}" for n, up in links.items())
                self.emit("item", f"item {s.mission_seq} of {last}{what}  [{radios}]",
                          seq=s.mission_seq, total=last, links=links)

        target = Mode.AUTO if pm.medium is Domain.AERIAL else Mode.AQUA_AUTO
        reboots = s.reboots

        def complete() -> bool:
            if s.reboots != reboots:
                raise GcsError("the vehicle restarted mid-mission (its boot time went back); "
                               "fly again with --resume once it is ready")
            if last in s.reached[start_reached:]:
                return True
            if s.mission_state == M.MISSION_STATE_ACTIVE:
                shown["active"] = 1
            done = shown["active"] and s.mission_total == last and \
                s.mission_state == M.MISSION_STATE_COMPLETE
            if s.mode is not None and s.mode != target and not done:
                # Give the rest of the telemetry a moment: a restarted vehicle's first
                # HEARTBEAT (STABILIZE) comes before the boot time that says it restarted.
                left = shown.setdefault("left_at", self.station.now())
                if self.station.now() - left > 0.5:
                    said = s.texts[-1][2] if s.texts else "no reason given"
                    raise GcsError(f"the vehicle left {target.name} for {s.mode_name} during "
                                   f"phase {pm.name!r} (last message: {said})")
            else:
                shown.pop("left_at", None)
            return bool(done)

        estimate = self._estimates.get(pm.index, 60.0)
        budget = estimate * self.timeouts.margin + self.timeouts.slack_s
        await self._wait(complete, budget, f"phase {pm.name!r} to complete", progress)
        progress()
        if pm.items[-1].command == M.MAV_CMD_NAV_LAND or \
                pm.items[-1].command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            await self._wait(lambda: s.landed_state == M.MAV_LANDED_STATE_ON_GROUND and
                             s.medium in (Medium.SURFACE, Medium.GROUND), self.timeouts.settle_s,
                             "the vehicle to be down")
        elif pm.medium is Domain.AQUATIC:
            await self._wait(lambda: s.medium == Medium.SURFACE, self.timeouts.surface_s,
                             "the vehicle to float at the surface")

    def _link_summary(self) -> dict[str, bool]:
        return {n: st.up for n, st in self.station.link_states(self.vehicle.sysid).items()}

    async def _fly_phase(self, pm: PhaseMission, resume_seq: int | None = None) -> None:
        s = self.vehicle.state
        self._phase = pm
        report = PhaseReport(pm.index, pm.name, pm.medium.value,
                             items=sum(j is not None for j in pm.plan_item),
                             estimated_s=self._estimates.get(pm.index))
        self._reports.append(report)
        t0 = self.station.now()
        if self._sim_s() is None:
            await self._wait(lambda: self._sim_s() is not None, 10.0, "telemetry")
        sim0 = self._sim_s()
        self.emit("phase", f"{pm.medium.value} phase {pm.name!r}: {len(pm.items) - 1} items",
                  medium=pm.medium.value)
        try:
            if resume_seq is None:
                await self._upload(pm)
            target = Mode.AUTO if pm.medium is Domain.AERIAL else Mode.AQUA_AUTO
            if pm.medium is Domain.AQUATIC and s.medium not in (Medium.SURFACE, Medium.SUBMERGED):
                raise GcsError(f"an aquatic phase needs the vehicle in the water, but it is "
                               f"{s.medium_name}")
            if resume_seq is None and s.mode == target:
                # Already in the mode with a new mission: leave and re-enter to start it.
                holder = Mode.LOITER if target is Mode.AUTO else Mode.AQUA_DEPTH_HOLD
                await self._mode(holder)
            await self._mode(target)
            if not s.armed:
                await self._arm()
            await self._follow(pm)
            report.ok = True
        except GcsError as exc:
            report.error = str(exc)
            raise
        finally:
            report.time_s = round(self.station.now() - t0, 2)
            sim1 = self._sim_s()
            if sim0 is not None and sim1 is not None:
                report.sim_s = round(sim1 - sim0, 2)
        self.emit("phase", f"phase {pm.name!r} done in {report.time_s:.1f} s", ok=True)

    async def _abort(self, why: str) -> None:
        """Bring the vehicle somewhere safe: surface if in water, then RTL."""
        s = self.vehicle.state
        self.emit("abort", f"aborting: {why}")
        try:
            if s.medium == Medium.SUBMERGED or s.aquatic_mode:
                await self._mode(Mode.AQUA_SURFACE)
                await self._wait(lambda: s.medium == Medium.SURFACE, self.timeouts.surface_s,
                                 "the vehicle to surface")
                self.emit("step", "surfaced")
            if s.medium in (Medium.AIR,) or (s.medium == Medium.SURFACE and s.armed):
                await self._mode(Mode.RTL)
                self.emit("step", "RTL")
        except GcsError as exc:
            self.emit("error", f"abort path incomplete: {exc}")

    # -- the run --

    def preflight(self) -> None:
        """Checks before anything is sent: the plan is valid and within the batteries."""
        report = missions.check(self.plan)
        for issue in report.warnings:
            self.emit("warning", str(issue))
        if not report.ok:
            raise PreflightError("the plan does not validate: " + "; ".join(str(i) for i in
                                                                        report.errors))
        assert report.estimate is not None
        self._estimates = {p.index: p.duration_s for p in report.estimate.phases}
        self._missions = missions.to_missions(self.plan)

    async def check_vehicle(self) -> None:
        """The packs the vehicle reports (BATT_CAPACITY, BATT2_CAPACITY) are at least those
        the plan's battery budget assumed, and it holds enough charge for the plan."""
        pv = self.plan.vehicles[0] if self.plan.vehicles else None
        if pv is None:
            return
        for param, need, what in (("BATT_CAPACITY", pv.aerial_battery_mah, "aerial"),
                                  ("BATT2_CAPACITY", pv.aquatic_battery_mah, "aquatic")):
            have = await self.vehicle.read_param(param)
            if have + 0.5 < need:
                raise PreflightError(f"the plan's budget assumes a {need:g} mAh {what} pack, but "
                               f"vehicle {self.vehicle.sysid} has {have:g} mAh ({param})")
        self.emit("step", "pre-flight: plan valid, batteries as the plan assumes, links up",
                  links=self._link_summary())

    def _start_point(self) -> tuple[float, float, str]:
        """(lat, lon, what) of where the plan has the vehicle start."""
        plan = self.plan
        if plan.start_position is not None:
            n, e = missions.model.resolve(plan.home, plan.start_position)
            if (n, e) != (0.0, 0.0):
                lat, lon = missions.model.to_latlon(plan.home, plan.start_position)
                return lat, lon, "the plan's start position"
        return plan.home.lat_deg, plan.home.lon_deg, "the plan's home"

    def _reach_m(self) -> float:
        """How far from home the plan's missions go (the farthest positioned item)."""
        home = self.plan.home
        reach = 0.0
        for pm in self._missions:
            for item in pm.items:
                if item.x == 0 and item.y == 0:  # a command without a position
                    continue
                reach = max(reach, distance_m(home.lat_deg, home.lon_deg, item.lat_deg,
                                              item.lon_deg))
        return reach

    async def check_position(self, resume: bool = False) -> None:
        """The vehicle is where the plan starts, within ``home_tolerance_m``; with ``resume``
        (it may be anywhere on the plan's way) within the plan's reach of its home plus that.
        ``PreflightError`` with the distance and the compass direction otherwise."""
        s = self.vehicle.state

        def located() -> bool:
            # ArduPilot sends 0, 0 until it has a position.
            return s.lat_deg is not None and s.lon_deg is not None and \
                (s.lat_deg, s.lon_deg) != (0.0, 0.0)

        await self._wait(located, POSITION_WAIT_S, "a position from the vehicle")
        assert s.lat_deg is not None and s.lon_deg is not None
        home = self.plan.home
        tol = self.home_tolerance_m
        if resume:
            lat, lon, what = home.lat_deg, home.lon_deg, "the plan's home"
            allowed = self._reach_m() + tol
        else:
            lat, lon, what = self._start_point()
            allowed = tol
        d, offset = describe_offset(s.lat_deg, s.lon_deg, lat, lon)
        where = f"{what} ({lat:.6f}, {lon:.6f})"
        here = f"{s.lat_deg:.6f}, {s.lon_deg:.6f}"
        if d > allowed:
            if resume:
                raise PreflightError(
                    f"pre-flight: vehicle {self.vehicle.sysid} is at {here}, {offset} of "
                    f"{where}, but "
                    f"the plan goes no farther than {format_distance(allowed - tol)} from "
                    f"it: this is not the vehicle flying this plan")
            raise PreflightError(
                f"pre-flight: vehicle {self.vehicle.sysid} is at {here}, {offset} of {where}; "
                "it must "
                f"be within {format_distance(tol)} to fly this plan (move the vehicle there, "
                "or give the plan the vehicle's home)")
        self.emit("step", f"pre-flight: the vehicle is {offset} of {what}",
                  distance_m=round(d, 2), allowed_m=round(allowed, 2))

    async def send_fence(self) -> None:
        """The plan's geofence and rally points, as a QGroundControl plan upload sends them:
        the FENCE_* parameters, the fence and rally lists (an empty one clears what was
        there), then FENCE_ENABLE. A plan with neither leaves the vehicle's as they are (set
        with MAVProxy, say)."""
        plan = self.plan
        if plan.fence is None and not plan.rally:
            return
        params = fence_params(plan)
        enable = params.pop("FENCE_ENABLE")
        try:
            for name, value in params.items():
                await self.vehicle.set_param(name, value)
            await self.vehicle.upload_mission(fence_items(plan), mission_type=FENCE,
                                              progress=self._on_progress)
            await self.vehicle.upload_mission(rally_items(plan), mission_type=RALLY,
                                              progress=self._on_progress)
            await self.vehicle.set_param("FENCE_ENABLE", enable)
        except GcsError as exc:
            raise GcsError(f"the plan's fence and rally points: {exc}") from exc
        zones = len(plan.fence.zones) if plan.fence is not None else 0
        self.emit("step", f"pre-flight: fence sent ({zones} zones, "
                  f"{'enabled' if enable else 'off'}), {len(plan.rally)} rally points")

    async def _resume_point(self) -> tuple[int, int | None]:
        """(phase index, None) to start fresh, or the phase whose mission the vehicle holds
        and is flying, with its current seq."""
        held = await self.vehicle.download_mission()
        s = self.vehicle.state
        await self._wait(lambda: s.mission_state is not None and s.mode is not None, 10.0,
                         "the vehicle's MISSION_CURRENT and HEARTBEAT")
        for pm in self._missions:
            if same_mission(held, pm.items):
                done = s.mission_state == M.MISSION_STATE_COMPLETE
                if done:
                    self.emit("step", f"resume: phase {pm.name!r} already complete")
                    return pm.index + 1, None
                self.emit("step", f"resume: the vehicle is flying phase {pm.name!r} at item "
                          f"{s.mission_seq}")
                return pm.index, s.mission_seq or 0
        raise GcsError("cannot resume: the vehicle's mission matches no phase of this plan")

    async def run(self, *, resume: bool = False) -> FlightSummary:
        self._t0 = self.station.now()
        self.vehicle.on_message(self._vehicle_said)
        try:
            return await self._run(resume)
        finally:
            self.vehicle.off_message(self._vehicle_said)

    async def _run(self, resume: bool) -> FlightSummary:
        reason: str | None = None
        try:
            try:
                self.preflight()
                await self._wait(self._any_link_up, self.timeouts.links_s, "a live link")
                self.emit("start", f"flying plan {self.plan.metadata.name!r}: "
                          f"{len(self._missions)} phases", links=self._link_summary())
                await self.check_position(resume)
                if not resume:
                    await self.check_vehicle()
            except PreflightError as exc:  # nothing sent: nothing to abort
                self.emit("error", str(exc), refused=True)
                return self.summary(str(exc), refused=True)
            if not resume:
                await self.send_fence()
            first, seq = (await self._resume_point()) if resume else (0, None)
            for pm in self._missions[first:]:
                await self._fly_phase(pm, resume_seq=seq if pm.index == first else None)
            self._phase = None
            self.emit("done", "every phase succeeded")
        except GcsError as exc:
            reason = str(exc)
            self.emit("error", reason)
            await self._abort(reason)
        return self.summary(reason)

    def summary(self, reason: str | None, refused: bool = False) -> FlightSummary:
        s = self.vehicle.state
        return FlightSummary(
            plan=self.plan.metadata.name, sysid=self.vehicle.sysid, ok=reason is None,
            reason=reason, time_s=round(self.station.now() - self._t0, 2),
            phases=list(self._reports),
            batteries={str(i): {"consumed_mah": b.consumed_mah,
                                "remaining_pct": b.remaining_pct, "voltage_v": b.voltage_v}
                       for i, b in sorted(s.batteries.items())},
            links={n: st.as_dict() for n, st in
                   self.station.link_states(self.vehicle.sysid).items()},
            events=len(self.events), refused=refused,
            clock={"kind": "station", "rate": round(self.station.clock.rate, 3)})


async def fly(station: GroundStation, plan: Plan, *, sysid: int | None = None,
              on_event: EventCallback | None = None, resume: bool = False,
              timeouts: Timeouts | None = None,
              log: Callable[[str], None] | None = None,
              home_tolerance_m: float = HOME_TOLERANCE_M,
              on_progress: ProgressCallback | None = None) -> FlightSummary:
    """Wait for the vehicle and fly ``plan`` with it (the whole job in one call);
    ``on_progress`` gets the uploads' progress (``gcs.vehicle.ProgressCallback``)."""
    vehicle = await station.wait_vehicle(sysid)
    return await Sequencer(station, vehicle, plan, on_event=on_event, timeouts=timeouts,
                           log=log, home_tolerance_m=home_tolerance_m,
                           on_progress=on_progress).run(resume=resume)

