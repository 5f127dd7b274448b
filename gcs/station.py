"""The ground station: named links to one or more vehicles, and what flows over them (asyncio).

    async with GroundStation.for_instance(0) as gs:     # 2g4, 40m and wired of instance 0
        vehicle = await gs.wait_vehicle()
        await vehicle.set_mode("GUIDED"); await vehicle.arm(); await vehicle.takeoff(3.0)

Every link is a transport (``gcs.transport``), a MAVLink parser and encoder of its own, a
``LinkMonitor`` and optionally a tlog. We send HEARTBEAT (type GCS) at 1 Hz on every link and
TIMESYNC once a second to measure each link's round trip. A message that arrives on several
links is handled once (the vehicle sends its events on every link); every copy still counts as
life for its own link. Each vehicle, discovered by its system id, gets a ``Vehicle`` handle
whose protocol clients (``protocols``) send on the best live link at the moment of sending, so
a command goes out on 40 MHz the moment 2.4 GHz dies.

Every timer runs on the station's clock (``gcs.clock.StationClock``): wall time against a
real vehicle, simulated time against a sped-up SITL (the clock learns the vehicle's rate from
its ``time_boot_ms``), so the heartbeat, the link-loss timeout and the protocol retries count
the same seconds as the vehicle. Tlog stamps are UNIX microseconds from ``stamp_us`` (the wall
clock, unless lockstep gives simulated time on a fixed epoch).

Receiving. Each datagram is parsed on its own, from a fresh state (``protocols.framing``): a
truncated frame in one never eats the start of the next; a TCP link is a byte stream and keeps
its decoder. With ``signing_key`` every frame we send is signed, its timestamp from the
station's ``stamp_us`` clock (the wall clock; lockstep's simulated one on its epoch) and never
behind the newest timestamp accepted from the vehicle, and every frame received must carry a
good signature and a fresh timestamp (``protocols.signing``; one table for all links) or be a
RADIO_STATUS, which a SiK radio injects unsigned. A ``udpin`` link answers the sender of the
last datagram that held an accepted frame, not of any datagram.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

from gcs.clock import StationClock
from gcs.errors import GcsError, NoLinkError
from gcs.link import LinkMonitor, LinkState, best_link
from gcs.state import REBOOT_BACK_MS
from gcs.tlog import TlogWriter, wall_stamp_us
from gcs.transport import Transport, make_transport
from gcs.vehicle import Vehicle
from protocols.base import encode, mavlink
from protocols.command import statustext_message
from protocols.framing import Decoded, StreamDecoder, decode_datagram, new_parser
from protocols.signing import SigningClock, StreamTable, sign_with, timestamp_from_unix_us
from protocols.vocabulary import LINKS, ground_port

M = mavlink
GCS_SYSID = 255
GCS_COMPID = M.MAV_COMP_ID_MISSIONPLANNER  # 190, as MAVProxy and QGroundControl use
HEARTBEAT_INTERVAL_S = 1.0
# The timers' resolution: heartbeats, TIMESYNC, link expiry and the protocol clients' retries
# are looked at every tick (0.05 s: loss is still declared within 1.45 s; the clients' shortest
# timeout is 0.25 s).
TICK_S = 0.05
DEDUP_WINDOW_S = 0.5
LINK_ORDER = ("wired", "2g4", "40m")
# A link whose newest vehicle time is this far behind another's is delivering the past.
STALE_LINK_MS = 1500

MessageCallback = Callable[[str, mavlink.MAVLink_message], None]
LinkCallback = Callable[[int, str, bool], None]


def instance_links(instance: int = 0, links: Iterable[str] = LINKS,
                   host: str = "127.0.0.1") -> dict[str, str]:
    """Connection strings for SITL instance ``I``'s ground ports (docs/design.md, Ports)."""
    out = {}
    for name in links:
        if name not in LINKS:
            raise GcsError(f"unknown link {name!r}; links are 2g4, 40m and wired")
        out[name] = f"udpin:{host}:{ground_port(name, instance)}"
    return out


@dataclass
class _Link:
    name: str
    url: str
    transport: Transport
    parser: mavlink.MAVLink
    encoder: mavlink.MAVLink
    monitor: LinkMonitor
    tlog: TlogWriter | None = None
    sent: int = 0
    stream: StreamDecoder | None = None  # a byte stream's decoder (TCP); None: datagrams
    rejected: int = 0  # frames dropped: broken, or refused by signing


class GroundStation:
    """See the module docstring. ``links`` maps a link name to a connection string."""

    def __init__(self, links: Mapping[str, str], *, sysid: int = GCS_SYSID,
                 compid: int = GCS_COMPID, tlog_dir: Path | str | None = None,
                 link_timeout_s: float | None = None, signing_key: bytes | None = None,
                 heartbeat_interval_s: float = HEARTBEAT_INTERVAL_S,
                 clock: StationClock | None = None,
                 stamp_us: Callable[[], int] = wall_stamp_us,
                 transports: Mapping[str, Callable[[Callable[[bytes], None]], Transport]]
                 | None = None) -> None:
        if not links:
            raise GcsError("a ground station needs at least one link")
        if not 1 <= sysid <= 255:
            raise GcsError(f"ground station system id {sysid} is not 1-255")
        if signing_key is not None and len(signing_key) != 32:
            raise GcsError(f"signing key: must be 32 bytes, got {len(signing_key)}")
        self.sysid, self.compid = sysid, compid
        self.tlog_dir = None if tlog_dir is None else Path(tlog_dir)
        self.signing_key = signing_key
        self.clock = clock if clock is not None else StationClock()
        self._stamp_us = stamp_us
        # Our signing timestamp follows stamp_us; one table judges every link's frames.
        self.signing_clock = SigningClock(timestamp_from_unix_us(stamp_us()))
        self.signing: StreamTable | None = None if signing_key is None else \
            StreamTable(signing_key, self.signing_clock)
        # Transports by link name, made from the connection string unless given (lockstep's
        # in-memory links): each factory takes the on_data callback.
        self._transports = dict(transports or {})
        self._link_timeout_s = link_timeout_s
        # 1 Hz as every GCS, of station time: simulated seconds against a sped-up SITL.
        self.heartbeat_interval_s = heartbeat_interval_s
        self._urls = dict(links)
        self.links: dict[str, _Link] = {}
        self.vehicles: dict[int, Vehicle] = {}
        self._seen: dict[tuple[Any, ...], tuple[float, str]] = {}
        # The newest time_boot_ms heard on each (vehicle, link): how current each link is.
        self._link_boot_ms: dict[int, dict[str, int]] = {}
        self._message_callbacks: list[MessageCallback] = []
        self._link_callbacks: list[LinkCallback] = []
        self._link_up: dict[tuple[int, str], bool] = {}
        self._new_vehicle = asyncio.Event()
        self._tasks: list[asyncio.Task[None]] = []
        self._next_heartbeat = 0.0
        self.duplicates = 0

    @classmethod
    def for_instance(cls, instance: int = 0, links: Iterable[str] = ("2g4", "40m", "wired"),
                     **kwargs: Any) -> GroundStation:
        return cls(instance_links(instance, links), **kwargs)

    # -- lifetime --

    def now(self) -> float:
        """Station seconds (``clock``): simulated seconds against a sped-up SITL."""
        return self.clock.now()

    async def sleep(self, seconds: float) -> None:
        """Sleep ``seconds`` of station time."""
        await self.clock.sleep(seconds)

    async def start(self) -> GroundStation:
        for name, url in self._urls.items():
            parser = new_parser()
            encoder = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
            if self.signing_key is not None:
                sign_with(encoder, self.signing_key, len(self.links))
            monitor = LinkMonitor(name, self.sysid,
                                  **({} if self._link_timeout_s is None
                                     else {"timeout_s": self._link_timeout_s}))
            on_data = functools.partial(self._on_data, name)
            factory = self._transports.get(name)
            transport = factory(on_data) if factory is not None else make_transport(url, on_data)
            link = _Link(name, url, transport, parser, encoder, monitor)
            if not getattr(transport, "datagrams", True):
                link.stream = StreamDecoder(self.signing)
            if self.tlog_dir is not None:
                from gcs.tlog import TlogWriter
                self.tlog_dir.mkdir(parents=True, exist_ok=True)
                link.tlog = TlogWriter(self.tlog_dir / f"{name}.tlog")
            self.links[name] = link
        try:
            for link in self.links.values():
                await link.transport.open()
        except Exception:
            await self.close()
            raise
        self._tasks.append(asyncio.create_task(self._ticker(), name="gcs ticker"))
        return self

    async def close(self) -> None:
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._tasks.clear()
        for link in self.links.values():
            await link.transport.close()
            if link.tlog is not None:
                link.tlog.close()
                link.tlog = None

    async def __aenter__(self) -> GroundStation:
        return await self.start()

    async def __aexit__(self, exc_type: type[BaseException] | None,
                        exc: BaseException | None, tb: TracebackType | None) -> None:
        await self.close()

    # -- discovery and state --

    async def wait_vehicle(self, sysid: int | None = None, timeout_s: float = 15.0) -> Vehicle:
        """The vehicle with ``sysid`` (or the first one heard), once its HEARTBEAT arrives."""
        deadline = self.now() + timeout_s
        while True:
            if sysid is None and self.vehicles:
                return next(iter(self.vehicles.values()))
            if sysid is not None and sysid in self.vehicles:
                return self.vehicles[sysid]
            left = deadline - self.now()
            if left <= 1e-9:  # not 0: a float remainder would spin a virtual-time loop
                who = "any vehicle" if sysid is None else f"vehicle {sysid}"
                where = ", ".join(f"{n} {lk.url}" for n, lk in self.links.items())
                raise NoLinkError(f"no heartbeat from {who} within {timeout_s:g} s on {where}")
            self._new_vehicle.clear()
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._new_vehicle.wait(),
                                       self.clock.to_wall_s(min(left, 0.5)))

    def link_states(self, sysid: int | None = None) -> dict[str, LinkState]:
        now = self.now()
        return {n: lk.monitor.state(now, sysid) for n, lk in self.links.items()}

    def any_link_up(self, sysid: int) -> bool:
        now = self.now()
        return any(lk.monitor.is_up(now, sysid) for lk in self.links.values())

    def best_link(self, sysid: int) -> str | None:
        return best_link({n: lk.monitor for n, lk in self.links.items()}, self.now(), sysid,
                         LINK_ORDER)

    def on_message(self, callback: MessageCallback) -> None:
        """Call ``callback(link, msg)`` for every message after deduplication."""
        self._message_callbacks.append(callback)

    def on_link_change(self, callback: LinkCallback) -> None:
        """Call ``callback(sysid, link, up)`` when a vehicle's link goes up or down."""
        self._link_callbacks.append(callback)

    # -- sending --

    def send(self, msg: mavlink.MAVLink_message, *, sysid: int | None = None,
             link: str | None = None) -> str | None:
        """Send on ``link``, else on ``sysid``'s best live link, else on every link.
        Returns the link used (None: all)."""
        if link is None and sysid is not None:
            link = self.best_link(sysid)
        targets = [self.links[link]] if link is not None else list(self.links.values())
        for lk in targets:
            self._send_on(lk, msg)
        return link

    def note(self, text: str) -> None:
        """Write a STATUSTEXT (``text``, at most 50 characters) from the ground station into
        every link's tlog, without sending it: what a reader of the tlog should know, e.g.
        lockstep's time base."""
        if len(text) > 50:
            raise ValueError(f"a note is one STATUSTEXT, at most 50 characters: {text!r}")
        enc = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        frame = encode(statustext_message(text, M.MAV_SEVERITY_INFO), enc)
        for lk in self.links.values():
            if lk.tlog is not None:
                lk.tlog.write(frame, self._stamp_us())

    def _send_on(self, lk: _Link, msg: mavlink.MAVLink_message) -> None:
        if self.signing is not None:
            self.signing_clock.advance_to(timestamp_from_unix_us(self._stamp_us()))
            lk.encoder.signing.timestamp = self.signing_clock.next()
        frame = encode(msg, lk.encoder)
        if lk.transport.send(frame):
            lk.sent += 1
            if lk.tlog is not None:
                lk.tlog.write(frame, self._stamp_us())

    # -- receiving --

    def _decode(self, lk: _Link, data: bytes) -> Decoded:
        if lk.stream is not None:
            return lk.stream.feed(data)
        decoded = decode_datagram(data, lk.parser, self.signing)
        allowed = self.signing.allow_unsigned if self.signing is not None else frozenset()
        if any(m.get_msgId() not in allowed for m in decoded.messages):
            # Valid MAVLink (signed, with signing on; a RADIO_STATUS, which may come
            # unsigned, proves nothing): only now is its sender our peer.
            adopt = getattr(lk.transport, "adopt_sender", None)
            if adopt is not None:
                adopt()
        return decoded

    def _on_data(self, name: str, data: bytes) -> None:
        lk = self.links[name]
        now = self.now()
        decoded = self._decode(lk, data)
        lk.rejected += decoded.rejected
        for msg in decoded.messages:
            if lk.tlog is not None:
                lk.tlog.write(bytes(msg.get_msgbuf()), self._stamp_us())
            boot_ms = getattr(msg, "time_boot_ms", None)
            if boot_ms is not None and msg.get_srcComponent() == M.MAV_COMP_ID_AUTOPILOT1:
                self.clock.observe(msg.get_srcSystem(), boot_ms / 1e3)
                now = self.now()
                self._note_link_boot(msg.get_srcSystem(), name, int(boot_ms))
            for reply in lk.monitor.observe(msg, now):
                self._send_on(lk, reply)
            self._update_link_flag(msg.get_srcSystem(), name, True)
            if self._duplicate(name, msg, now):
                self.duplicates += 1
                continue
            self._dispatch(name, msg, now)

    def _duplicate(self, name: str, msg: mavlink.MAVLink_message, now: float) -> bool:
        # The same message from the same sender on another link within the window. Copies on
        # the same link pass: the vehicle may legitimately repeat itself (re-requests).
        key = (msg.get_srcSystem(), msg.get_srcComponent(), msg.get_msgId(),
               bytes(msg.get_payload() or b""))
        seen = self._seen.get(key)
        self._seen[key] = (now, name) if seen is None or seen[1] == name or \
            now - seen[0] > DEDUP_WINDOW_S else seen
        return seen is not None and seen[1] != name and now - seen[0] <= DEDUP_WINDOW_S

    def _dispatch(self, name: str, msg: mavlink.MAVLink_message, now: float) -> None:
        sysid = msg.get_srcSystem()
        vehicle = self.vehicles.get(sysid)
        if vehicle is None:
            if msg.get_type() != "HEARTBEAT" or msg.type == M.MAV_TYPE_GCS or \
                    msg.get_srcComponent() != M.MAV_COMP_ID_AUTOPILOT1:
                return
            vehicle = self.vehicles[sysid] = Vehicle(self, sysid)
            self._new_vehicle.set()
        vehicle.receive(msg, now, primary=self._link_current(sysid, name))
        for callback in self._message_callbacks:
            callback(name, msg)

    def _note_link_boot(self, sysid: int, name: str, boot_ms: int) -> None:
        links = self._link_boot_ms.setdefault(sysid, {})
        if links and max(links.values()) - boot_ms > REBOOT_BACK_MS:
            links.clear()  # the vehicle restarted: the old boot's times mean nothing now
        links[name] = boot_ms

    def _link_current(self, sysid: int, name: str) -> bool:
        """Whether ``name`` carries the vehicle's present: its newest time_boot_ms is within
        STALE_LINK_MS of the newest on any link. A radio whose queue holds seconds of old
        frames is not, and its untimed messages (HEARTBEAT, MISSION_CURRENT...) would turn
        the vehicle's state back; a link that dies leaves the others current at once."""
        links = self._link_boot_ms.get(sysid)
        mine = None if links is None else links.get(name)
        if links is None or mine is None:
            return True
        return max(links.values()) - mine <= STALE_LINK_MS

    def _update_link_flag(self, sysid: int, name: str, up: bool) -> None:
        key = (sysid, name)
        if self._link_up.get(key) == up or sysid == self.sysid:
            return
        self._link_up[key] = up
        if sysid in self.vehicles or up:
            for callback in self._link_callbacks:
                callback(sysid, name, up)

    # -- timers --

    async def _ticker(self) -> None:
        while True:
            now = self.now()
            if now >= self._next_heartbeat:
                self._next_heartbeat = now + self.heartbeat_interval_s
                hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                                 M.MAV_STATE_ACTIVE, 3)
                for lk in self.links.values():
                    self._send_on(lk, hb)
            for lk in self.links.values():
                sync = lk.monitor.due_timesync(now)
                if sync is not None and lk.monitor.last_heard:
                    self._send_on(lk, sync)
                for sysid in list(lk.monitor.last_heard):
                    if not lk.monitor.is_up(now, sysid):
                        self._update_link_flag(sysid, lk.name, False)
            self._expire_seen(now)
            for vehicle in list(self.vehicles.values()):
                vehicle.tick(now)
            for lk in self.links.values():
                if lk.tlog is not None:
                    lk.tlog.flush_if_due()
            await self.clock.sleep(TICK_S)

    def _expire_seen(self, now: float) -> None:
        if len(self._seen) < 2048:
            return
        self._seen = {k: v for k, v in self._seen.items() if now - v[0] <= DEDUP_WINDOW_S}

    def round_trip_s(self, sysid: int) -> float | None:
        name = self.best_link(sysid)
        return None if name is None else self.links[name].monitor.rtt_s
