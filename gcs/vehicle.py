"""One vehicle as the ground station drives it: async commands, parameters and missions.

The protocol logic is the sans-IO clients of ``protocols`` (the same cores the SITL's servers
and the tests use); this module only feeds them messages and time, sends what they return on
the vehicle's best live link, and turns their results into awaited values. A refusal or a
timeout raises ``GcsError`` with the command's name, the MAV_RESULT and the vehicle's
STATUSTEXT, e.g. ``MAV_CMD_DO_SET_MODE denied: AQUA_AUTO refused: not floating (flying)``.

Long transfers report how far they are: ``upload_mission``, ``download_mission`` and
``fetch_params`` take an optional ``progress`` callback, a ``ProgressCallback`` called as
``progress(stage, done, total)`` whenever the count moves: ``stage`` names the transfer
("mission upload", "mission verify", "mission download", "fence upload", "parameters"),
``done`` the items (or parameters) sent or received so far, and ``total`` how many there are
(None until the vehicle has said, as a download learns it from MISSION_COUNT). The last call
of a transfer that succeeded has ``done == total``.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Sequence
from typing import Protocol

from gcs.errors import GcsError, ProtocolError, TimedOutError, from_protocol
from gcs.state import VehicleState
from protocols.base import Peer, mavlink
from protocols.command import CommandClient, CommandResult, StatusTextWatch
from protocols.mission import (
    MissionClient,
    MissionItem,
    MissionTimeoutError,
    MissionTimeouts,
    TransferResult,
)
from protocols.modes import Mode, parse_mode
from protocols.params import (
    ParamClient,
    ParamFetchResult,
    ParamReadResult,
    ParamResult,
    ParamWriteResult,
)
from protocols.vocabulary import FORCE_MAGIC

M = mavlink
# Resends per mission message before giving up. The spec's 5 lose one item in 500 at 20 %
# loss each way (0.36^6), so a 200-item transfer would fail a third of the time; with 15 a
# transfer fails only when the link is really gone, which NO_LINK_S tells sooner.
MISSION_RETRIES = 15
# The nudge after silence in an upload (and the wait for a COUNT or an ACK): half a second,
# or 4 round trips on a slow link, where the spec's 1.5 s idles a lossy radio.
MISSION_ACK_S = 0.5
NO_LINK_S = 10.0  # a transfer with no live link for this long is cancelled
UPLOAD_ATTEMPTS = 3  # whole transfers, when the vehicle gave up waiting on a lossy link
BYTEWISE_AUTOPILOTS = frozenset({M.MAV_AUTOPILOT_PX4, M.MAV_AUTOPILOT_GENERIC})


#: ``progress(stage, done, total)``: see the module docstring.
ProgressCallback = Callable[[str, int, int | None], None]

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
_LIST_NAMES = {mavlink.MAV_MISSION_TYPE_FENCE: "fence", mavlink.MAV_MISSION_TYPE_RALLY: "rally"}


def same_mission(a: Sequence[MissionItem], b: Sequence[MissionItem]) -> bool:
    """Same mission, to the precision MISSION_ITEM_INT carries (floats compared as float32)."""
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        for name in MissionItem.__dataclass_fields__:
            u, v = getattr(x, name), getattr(y, name)
            if isinstance(u, float) or isinstance(v, float):
                if not (math.isclose(float(u), float(v), rel_tol=1e-6, abs_tol=1e-6)
                        or (math.isnan(u) and math.isnan(v))):
                    return False
            elif u != v:
                return False
    return True


class _Tap:
    """A transfer's progress, read from its protocol core after every message and tick and
    handed to the callback when it has moved."""

    def __init__(self, stage: str, callback: ProgressCallback,
                 read: Callable[[], tuple[int, int | None] | None]) -> None:
        self.stage, self.callback, self.read = stage, callback, read
        self.last: tuple[int, int | None] | None = None

    def poll(self) -> None:
        now = self.read()
        if now is not None and now != self.last:
            self.last = now
            self.callback(self.stage, *now)

    def finish(self, done: int) -> None:
        if self.last != (done, done):
            self.last = (done, done)
            self.callback(self.stage, done, done)


class VehicleLink(Protocol):
    """What a ``Vehicle`` needs of the ground station that heard it (``GroundStation`` is
    one): our own ids, the station's clock, and sending on the vehicle's best live link."""

    sysid: int
    compid: int

    def now(self) -> float:
        """Station seconds (simulated seconds against a sped-up SITL)."""
        ...

    async def sleep(self, seconds: float) -> None:
        """Sleep ``seconds`` of station time."""
        ...

    def send(self, msg: mavlink.MAVLink_message, *, sysid: int | None = None,
             link: str | None = None) -> str | None:
        """Send on ``sysid``'s best live link; returns the link used."""
        ...

    def any_link_up(self, sysid: int) -> bool:
        ...

    def round_trip_s(self, sysid: int) -> float | None:
        ...


class Vehicle:
    """A vehicle the ground station has heard (see the module docstring). The station hands
    it every (deduplicated) message with ``receive`` and calls ``tick`` on its timer."""

    def __init__(self, station: VehicleLink, sysid: int) -> None:
        self.station = station
        self.sysid = sysid
        self.state = VehicleState(sysid)
        target = Peer(sysid, M.MAV_COMP_ID_AUTOPILOT1)
        own = (station.sysid, station.compid)
        self.commands = CommandClient(*own, target)
        self.params = ParamClient(*own, target)
        self.mission = MissionClient(target, Peer(*own), download_window=4, upload_window=2,
                                     timeouts=MissionTimeouts(ack_s=MISSION_ACK_S,
                                                              retries=MISSION_RETRIES))
        self._no_link_since: float | None = None
        self._no_link_reason: str | None = None
        self.upload_attempts = UPLOAD_ATTEMPTS
        self._command_waiters: dict[int, asyncio.Future[CommandResult]] = {}
        self._param_waiters: list[tuple[Callable[[ParamResult], bool],
                                        asyncio.Future[ParamResult]]] = []
        self._mission_waiter: asyncio.Future[TransferResult] | None = None
        self._mission_lock = asyncio.Lock()
        self._mission_texts: StatusTextWatch | None = None  # while a transfer runs
        self._listeners: list[Callable[[mavlink.MAVLink_message], None]] = []
        self._taps: list[_Tap] = []  # progress of the transfers running

    # -- plumbing --

    def _send(self, msgs: Sequence[mavlink.MAVLink_message]) -> None:
        for msg in msgs:
            self.station.send(msg, sysid=self.sysid)

    def receive(self, msg: mavlink.MAVLink_message, now: float, primary: bool = True) -> None:
        """A message from the vehicle; ``primary``: on a link that carries the vehicle's
        present (the state is read from those, ``VehicleState.update``)."""
        self.state.update(msg, now, primary)
        if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == M.MAV_COMP_ID_AUTOPILOT1:
            # PX4 and MAVSDK's servers send integer parameters byte-wise, ArduPilot C-cast.
            self.params.bytewise = msg.autopilot in BYTEWISE_AUTOPILOTS
        self._send(self.commands.receive(msg, now))
        self._send(self.params.receive(msg, now))
        self._send(self.mission.receive(msg, now))
        if self._mission_texts is not None and msg.get_type() == "STATUSTEXT" and \
                msg.get_srcComponent() == M.MAV_COMP_ID_AUTOPILOT1:
            self._mission_texts.add(msg)
        for listener in list(self._listeners):
            listener(msg)
        self._collect()

    def tick(self, now: float) -> None:
        rtt = self.station.round_trip_s(self.sysid)
        if rtt is not None:
            self.commands.set_round_trip(rtt)
            self.params.set_round_trip(rtt)
            self.mission.set_round_trip(rtt)
        self._send(self.commands.tick(now))
        self._send(self.params.tick(now))
        self._send(self.mission.tick(now))
        self._watch_links(now)
        self._collect()

    def _watch_links(self, now: float) -> None:
        """Cancel a mission transfer that has had no live link for NO_LINK_S."""
        if self.station.any_link_up(self.sysid):
            self._no_link_since = None
            return
        if self._no_link_since is None:
            self._no_link_since = now
        elif self.mission.busy and now - self._no_link_since >= NO_LINK_S:
            self._send(self.mission.cancel(now))
            self._no_link_reason = f"no live link to vehicle {self.sysid} for {NO_LINK_S:g} s"

    def _collect(self) -> None:
        for tap in list(self._taps):
            tap.poll()
        for result in self.commands.take_events():
            fut = self._command_waiters.pop(result.command, None)
            if fut is not None and not fut.done():
                fut.set_result(result)
        for presult in self.params.take_events():
            for i, (match, pfut) in enumerate(self._param_waiters):
                if match(presult) and not pfut.done():
                    pfut.set_result(presult)
                    del self._param_waiters[i]
                    break
        w = self._mission_waiter
        if w is not None and not self.mission.busy and self.mission.result is not None \
                and not w.done():
            w.set_result(self.mission.result)
            self._mission_waiter = None

    def on_message(self, callback: Callable[[mavlink.MAVLink_message], None]) -> None:
        """Call ``callback(msg)`` for every (deduplicated) message from this vehicle."""
        self._listeners.append(callback)

    def off_message(self, callback: Callable[[mavlink.MAVLink_message], None]) -> None:
        """Stop calling ``callback`` (given to ``on_message``); no error if it was not."""
        if callback in self._listeners:
            self._listeners.remove(callback)

    # -- commands --

    async def command(self, command: int, params: Sequence[float] = (), *,
                      check: bool = True, use_int: bool = False,
                      frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) -> CommandResult:
        """Send a command and wait for its final ACK (retries and IN_PROGRESS handled by the
        core). ``check``: raise GcsError unless ACCEPTED."""
        if self.commands.in_flight(command):
            raise GcsError(f"{mavlink.enums['MAV_CMD'][command].name} is already in flight")
        fut: asyncio.Future[CommandResult] = asyncio.get_running_loop().create_future()
        self._command_waiters[command] = fut
        self._send(self.commands.start(command, params, self.station.now(), use_int=use_int,
                                       frame=frame))
        result = await fut
        if check and not result.ok:
            raise from_protocol(result.error or f"{result.command_name} failed", result.reason,
                                vehicle_says=result.statustext)
        return result

    async def arm(self, force: bool = False) -> None:
        await self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, (1, FORCE_MAGIC if force else 0))

    async def disarm(self, force: bool = False) -> None:
        await self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, (0, FORCE_MAGIC if force else 0))

    async def set_mode(self, mode: str | int, *, confirm_s: float = 5.0) -> None:
        """DO_SET_MODE with the custom mode; waits until a HEARTBEAT shows it (``confirm_s``)."""
        try:
            wanted = parse_mode(mode)
        except ValueError as exc:
            raise GcsError(str(exc)) from None
        await self.command(M.MAV_CMD_DO_SET_MODE,
                           (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(wanted)))
        if confirm_s > 0:
            await self.wait_for(lambda s: s.mode == wanted, confirm_s,
                                f"the heartbeat to show {wanted.name}")

    async def takeoff(self, alt_m: float) -> None:
        await self.command(M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, alt_m))

    async def land(self) -> None:
        await self.set_mode(Mode.LAND)

    async def rtl(self) -> None:
        await self.set_mode(Mode.RTL)

    async def mission_start(self, first: int = 0, last: int = 0) -> None:
        await self.command(M.MAV_CMD_MISSION_START, (first, last))

    async def wait_for(self, predicate: Callable[[VehicleState], bool], timeout_s: float,
                       what: str) -> None:
        """Wait until ``predicate(state)``; GcsError naming ``what`` after ``timeout_s``."""
        deadline = self.station.now() + timeout_s
        while not predicate(self.state):
            if self.station.now() >= deadline:
                raise TimedOutError(f"vehicle {self.sysid}: timed out after {timeout_s:g} s "
                                    f"waiting for {what} (mode {self.state.mode_name}, medium "
                                    f"{self.state.medium_name})")
            await self.station.sleep(0.02)

    # -- parameters --

    async def _param_op(self, msgs: list[mavlink.MAVLink_message],
                        match: Callable[[ParamResult], bool]) -> ParamResult:
        fut: asyncio.Future[ParamResult] = asyncio.get_running_loop().create_future()
        self._param_waiters.append((match, fut))
        self._send(msgs)
        return await fut

    async def fetch_params(self, *, progress: ProgressCallback | None = None
                           ) -> dict[str, float]:
        """Every parameter (gaps re-requested by index); ``progress`` as the module says,
        stage "parameters"."""
        tap = None if progress is None else _Tap("parameters", progress, self._fetch_count)
        if tap is not None:
            self._taps.append(tap)
        try:
            result = await self._param_op(self.params.start_fetch_all(self.station.now()),
                                          lambda r: isinstance(r, ParamFetchResult))
        finally:
            if tap is not None:
                self._taps.remove(tap)
        if tap is not None and result.ok:
            assert isinstance(result, ParamFetchResult)
            tap.finish(len(result.values))
        if not result.ok:
            raise from_protocol(f"vehicle {self.sysid}: parameter fetch failed: {result.error}",
                                result.reason)
        assert isinstance(result, ParamFetchResult)
        return dict(result.values)

    def _fetch_count(self) -> tuple[int, int | None] | None:
        return self.params.fetch_progress() if self.params.fetching else None

    async def read_param(self, name: str) -> float:
        result = await self._param_op(
            self.params.start_read(name, self.station.now()),
            lambda r: isinstance(r, ParamReadResult) and r.request == name)
        if not result.ok:
            raise from_protocol(f"vehicle {self.sysid}: reading {name} failed: {result.error}",
                                result.reason)
        assert isinstance(result, ParamReadResult) and result.value is not None
        return result.value

    async def set_param(self, name: str, value: float) -> float:
        """Set and verify by the echo; returns the value the vehicle now holds."""
        result = await self._param_op(
            self.params.start_set(name, value, self.station.now()),
            lambda r: isinstance(r, ParamWriteResult) and r.name == name)
        if not result.ok:
            raise from_protocol(f"vehicle {self.sysid}: setting {name} failed: {result.error}",
                                result.reason, vehicle_says=getattr(result, "statustext", None))
        assert isinstance(result, ParamWriteResult) and result.value is not None
        return result.value

    # -- missions --

    def _transfer_count(self) -> tuple[int, int | None] | None:
        done, total = self.mission.progress
        if not self.mission.busy or (done, total) == (0, 0):
            return None  # not started, or a download that has not had its COUNT yet
        return done, total

    async def _mission_op(self, start: Callable[[float], list[mavlink.MAVLink_message]],
                          what: str, progress: ProgressCallback | None = None,
                          stage: str = "", count: int | None = None) -> TransferResult:
        """Run one transfer; ``progress`` (with ``stage``) as the module docstring says, its
        last call at ``count`` items (an upload's) or the items downloaded."""
        async with self._mission_lock:
            tap = None if progress is None else _Tap(stage, progress, self._transfer_count)
            if tap is not None:
                self._taps.append(tap)
            try:
                result = await self._mission_transfer(start, what)
            finally:
                if tap is not None:
                    self._taps.remove(tap)
            if tap is not None:
                tap.finish(len(result.items) if result.items is not None else count or 0)
            return result

    async def _mission_transfer(self, start: Callable[[float], list[mavlink.MAVLink_message]],
                                what: str) -> TransferResult:
        """The body of ``_mission_op``, under its lock."""
        self._no_link_reason = None
        fut: asyncio.Future[TransferResult] = asyncio.get_running_loop().create_future()
        self._mission_waiter = fut
        texts = self._mission_texts = StatusTextWatch()
        self._send(start(self.station.now()))
        try:
            result = await fut
        except asyncio.CancelledError:
            # The caller gave up (a timeout around us): end the transfer, so the next
            # operation can start, and tell the vehicle as the spec asks.
            self._mission_waiter = None
            self._send(self.mission.cancel(self.station.now()))
            raise
        finally:
            self._mission_texts = None
        if not result.ok:
            why = result.reason or self._no_link_reason or "cancelled"
            said = texts.reason  # the vehicle names the item and why, as ArduPilot does
            if said and result.reason is not None and said not in str(why):
                why = f"{why} ({said})"
            raise from_protocol(f"vehicle {self.sysid}: {what} failed: {why}", result.reason,
                                vehicle_says=said,
                                no_link=result.reason is None and self._no_link_reason is not None)
        return result

    async def upload_mission(self, items: Sequence[MissionItem], *, verify: bool = True,
                             mission_type: int = MISSION,
                             progress: ProgressCallback | None = None) -> None:
        """Upload; with ``verify``, download it again and check the vehicle holds exactly it.
        ``mission_type``: the mission, or the fence or rally list (MAV_MISSION_TYPE_*).
        ``progress``: stages "<list> upload" then "<list> verify" (module docstring)."""
        items = list(items)
        what = _LIST_NAMES.get(mission_type, "mission")
        for attempt in range(1, self.upload_attempts + 1):
            try:
                await self._mission_op(
                    lambda now: self.mission.start_upload(items, now, mission_type),
                    f"{what} upload", progress, f"{what} upload", len(items))
                break
            except GcsError:
                # A vehicle that gave up waiting (it cancels after its own retries) or our
                # timeout on a live link: start the transfer again. A refusal, or no link
                # at all, is final.
                result = self.mission.result
                gave_up = result is not None and isinstance(result.reason, MissionTimeoutError)
                if attempt == self.upload_attempts or not gave_up or \
                        not self.station.any_link_up(self.sysid):
                    raise
        if verify:
            held = await self._download(mission_type, progress, f"{what} verify")
            if not same_mission(held, items):
                raise ProtocolError(f"vehicle {self.sysid}: {what} verification failed: the "
                               f"vehicle holds {len(held)} items that differ from the "
                               f"{len(items)} sent")

    async def download_mission(self, mission_type: int = MISSION, *,
                               progress: ProgressCallback | None = None) -> list[MissionItem]:
        """The list the vehicle holds; ``progress``: stage "<list> download"."""
        what = _LIST_NAMES.get(mission_type, "mission")
        return await self._download(mission_type, progress, f"{what} download")

    async def _download(self, mission_type: int, progress: ProgressCallback | None,
                        stage: str) -> list[MissionItem]:
        what = _LIST_NAMES.get(mission_type, "mission")
        result = await self._mission_op(
            lambda now: self.mission.start_download(now, mission_type), f"{what} download",
            progress, stage)
        return list(result.items or ())

    async def clear_mission(self) -> None:
        await self._mission_op(self.mission.start_clear, "mission clear")

    async def set_current(self, seq: int) -> None:
        await self._mission_op(lambda now: self.mission.start_set_current(seq, now),
                               "mission set current")
