"""The ground side of the mission protocol (mavlink.io/en/services/mission.html), sans-IO.

``MissionClient`` runs one operation at a time against one vehicle (upload, download, clear,
set current), each started by a ``start_*`` call that returns the first messages to send.
Its rules are one ``TransitionTable`` (``_CLIENT_TABLE``), complete over the mission messages a
vehicle can send, stray ones included.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum

from protocols.base import LocalProtocolError, Peer, mavlink
from protocols.mission_items import (
    ACCEPTED,
    CANCELLED,
    MISSION,
    InvalidItemError,
    MissionItem,
    MissionRejectedError,
    MissionTimeoutError,
    MissionTransferError,
    Msg,
)
from protocols.mission_items import ack_message as _ack
from protocols.mission_items import result_name as _result_name
from protocols.state import Rule, TransitionTable

__all__ = [
    "MAX_REPEATED_REQUESTS",
    "SPEC_ACK_TIMEOUT_S",
    "SPEC_ITEM_TIMEOUT_S",
    "SPEC_RETRIES",
    "MissionClient",
    "MissionTimeouts",
    "Operation",
    "TransferResult",
]

# What the spec and the ground stations (QGC, MAVSDK) use.
SPEC_ACK_TIMEOUT_S = 1.5  # spec default and QGC's ack timeout
SPEC_ITEM_TIMEOUT_S = 0.25  # spec per-item timeout and QGC's retry timeout
SPEC_RETRIES = 5  # spec, QGC and MAVSDK
# Requests an uploading client answers without the vehicle asking for anything new before it
# concludes the vehicle is stuck (a vehicle asking for item 0 forever would otherwise keep the
# upload alive forever). A healthy vehicle re-requests about once a second and gives up after
# 8 s, so even a lossy, duplicating link stays far below this.
MAX_REPEATED_REQUESTS = 24


# ---------------------------------------------------------------------------------------------
# Client


class Operation(Enum):
    """What a MissionClient is doing."""

    UPLOAD = "upload"
    DOWNLOAD = "download"
    CLEAR = "clear"
    SET_CURRENT = "set_current"


@dataclass(frozen=True)
class TransferResult:
    """How a client operation ended.

    ``result`` is the MAV_MISSION_RESULT (the vehicle's, or OPERATION_CANCELLED for a timeout
    or a local cancel); ``items`` the downloaded mission (None for other operations);
    ``reason`` the MissionTransferError for a remote failure (None on success or local
    cancel).
    """

    operation: Operation
    ok: bool
    result: int
    mission_type: int = MISSION
    items: tuple[MissionItem, ...] | None = None
    reason: MissionTransferError | None = None


@dataclass(frozen=True)
class MissionTimeouts:
    """Client timeouts (s) and retries.

    ack_s: waiting for a MISSION_COUNT, MISSION_REQUEST, MISSION_ACK or MISSION_CURRENT (spec
    default and QGC: 1.5 s). item_s: waiting for a requested item in a download (spec and QGC:
    0.25 s). retries: resends before giving up (spec, QGC, MAVSDK: 5).
    """

    ack_s: float = SPEC_ACK_TIMEOUT_S
    item_s: float = SPEC_ITEM_TIMEOUT_S
    retries: int = SPEC_RETRIES


class _St(Enum):
    """Client state."""

    IDLE = "idle"
    UPLOAD = "upload"  # COUNT sent; answering requests until the MISSION_ACK
    DOWNLOAD_COUNT = "download_count"  # REQUEST_LIST sent; waiting for MISSION_COUNT
    DOWNLOAD_ITEMS = "download_items"  # requesting items
    CLEAR = "clear"  # CLEAR_ALL sent; waiting for MISSION_ACK
    SET_CURRENT = "set_current"  # SET_CURRENT sent; waiting for MISSION_CURRENT


_OP_OF = {
    _St.UPLOAD: Operation.UPLOAD,
    _St.DOWNLOAD_COUNT: Operation.DOWNLOAD,
    _St.DOWNLOAD_ITEMS: Operation.DOWNLOAD,
    _St.CLEAR: Operation.CLEAR,
    _St.SET_CURRENT: Operation.SET_CURRENT,
}


class MissionClient:
    """The ground side of the mission protocol, talking to one vehicle ``target``.

    ``own``, if given, is this ground station's system/component: messages addressed to
    someone else are dropped (as MAVSDK does). ``download_window`` is how many item requests
    may be in flight in a download (1 as the spec, QGC and MAVSDK; MAVProxy uses 5);
    ``upload_window`` how many items answer one request in an upload (1 as the spec: the item
    asked for; n: also the n - 1 after it).
    """

    def __init__(
        self,
        target: Peer,
        own: Peer | None = None,
        *,
        timeouts: MissionTimeouts | None = None,
        download_window: int = 1,
        upload_window: int = 1,
    ) -> None:
        if download_window < 1 or upload_window < 1:
            raise LocalProtocolError("download_window and upload_window must be at least 1")
        self.upload_window = upload_window
        self.target = target
        self.own = own
        self.timeouts = timeouts if timeouts is not None else MissionTimeouts()
        self.download_window = download_window
        self._rtt_s = 0.0
        self._state = _St.IDLE
        self._result: TransferResult | None = None
        self._mission_type = MISSION
        self._deadline = math.inf
        self._retries = 0
        # upload
        self._items: tuple[MissionItem, ...] = ()
        self._highest_legacy = False  # the highest item went out as a legacy MISSION_ITEM
        self._highest_sent = -1
        self._last_out = False  # the last item has gone out (asked for, or sent ahead)
        self._repeats = 0  # requests since the vehicle last asked for a new item
        # download
        self._got: list[MissionItem | None] = []
        self._in_flight: dict[int, tuple[float, int]] = {}  # seq -> (sent at s, sends)
        self._next = 0
        # set current
        self._seq = 0

    # -- state -----------------------------------------------------------------------------

    @property
    def result(self) -> TransferResult | None:
        """None while an operation runs (or before the first); then how it ended."""
        return self._result

    @property
    def busy(self) -> bool:
        return self._state is not _St.IDLE

    @property
    def progress(self) -> tuple[int, int]:
        """(items done, items in all) of the running upload or download."""
        if self._state is _St.UPLOAD:
            return (self._highest_sent + 1, len(self._items))
        if self._state is _St.DOWNLOAD_ITEMS:
            return (sum(i is not None for i in self._got), len(self._got))
        return (0, 0)

    def set_round_trip(self, rtt_s: float) -> None:
        """Tell the client the link's round trip (s); timeouts become max(default, 4·rtt),
        so a slow 40 MHz link does not time out on every item."""
        if not (math.isfinite(rtt_s) and rtt_s >= 0):
            raise LocalProtocolError(f"round trip must be a finite >= 0 s, not {rtt_s}")
        self._rtt_s = rtt_s

    @property
    def ack_timeout_s(self) -> float:
        return max(self.timeouts.ack_s, 4 * self._rtt_s)

    @property
    def item_timeout_s(self) -> float:
        return max(self.timeouts.item_s, 4 * self._rtt_s)

    # -- operations ------------------------------------------------------------------------

    def start_upload(
        self, items: Sequence[MissionItem], now: float, mission_type: int = MISSION
    ) -> list[Msg]:
        """Begin uploading ``items`` (seq 0..n-1, in order; an empty list clears)."""
        for i, item in enumerate(items):
            if item.seq != i:
                raise LocalProtocolError(f"item {i} has seq {item.seq}; renumber the items")
            if item.mission_type != mission_type:
                raise LocalProtocolError(f"item {i} has mission_type {item.mission_type}")
        if len(items) > 0xFFFF:
            raise LocalProtocolError(f"{len(items)} items do not fit MISSION_COUNT")
        self._begin(_St.UPLOAD, mission_type, now)
        self._items = tuple(items)
        self._highest_legacy = False
        self._highest_sent = -1
        self._last_out = not items  # an empty upload (a clear) is answered at once
        self._repeats = 0
        return [self._count_message()]

    def start_download(self, now: float, mission_type: int = MISSION) -> list[Msg]:
        """Begin downloading the vehicle's mission."""
        self._begin(_St.DOWNLOAD_COUNT, mission_type, now)
        self._got = []
        self._in_flight = {}
        self._next = 0
        return [self._request_list_message()]

    def start_clear(self, now: float, mission_type: int = MISSION) -> list[Msg]:
        """Begin clearing the vehicle's mission."""
        self._begin(_St.CLEAR, mission_type, now)
        return [self._clear_message()]

    def start_set_current(self, seq: int, now: float) -> list[Msg]:
        """Ask the vehicle to make item ``seq`` current; done when its MISSION_CURRENT says so."""
        if not 0 <= seq <= 0xFFFF:
            raise LocalProtocolError(f"seq {seq} does not fit MISSION_SET_CURRENT")
        self._begin(_St.SET_CURRENT, MISSION, now)
        self._seq = seq
        return [self._set_current_message()]

    def cancel(self, now: float) -> list[Msg]:
        """Abandon the running operation (result: not ok, OPERATION_CANCELLED, no reason)."""
        if self._state is _St.IDLE:
            return []
        out = self._cancel_messages()
        self._finish(False, CANCELLED)
        return out

    # -- input -----------------------------------------------------------------------------

    def receive(self, msg: Msg, now: float) -> list[Msg]:
        """Handle one decoded message at ``now`` (s); return what to send.

        Messages of other protocols, from other systems, or about another mission type are
        not part of this conversation; every mission message from the target is a row of
        ``_CLIENT_TABLE``, the stray ones an explicit ignore."""
        kind = msg.get_type()
        if kind not in _CLIENT_KINDS or not self._from_target(msg):
            return []
        if getattr(msg, "mission_type", self._mission_type) != self._mission_type:
            return []
        return self._dispatch(kind, msg, now)

    def tick(self, now: float) -> list[Msg]:
        """Advance timers to ``now`` (s): resend, or give up after the retries."""
        if self._state is _St.IDLE:
            return []
        if self._state is _St.DOWNLOAD_ITEMS:
            return self._tick_items(now)
        if now < self._deadline:
            return []
        if self._retries >= self.timeouts.retries:
            return self._dispatch(GIVE_UP, None, now)
        self._retries += 1
        self._deadline = now + self.ack_timeout_s
        return self._dispatch(TIMEOUT, None, now)

    # -- helpers ---------------------------------------------------------------------------

    def _dispatch(self, event: str, msg: Msg | None, now: float) -> list[Msg]:
        state = self._state
        rule = _CLIENT_TABLE.lookup(state, event)
        out = rule.action(self, msg, now)
        rule.check(_CLIENT_TABLE, state, event, self._state)
        return out

    def _begin(self, state: _St, mission_type: int, now: float) -> None:
        if self._state is not _St.IDLE:
            raise LocalProtocolError(
                f"a mission {_OP_OF[self._state].value} is running; wait for its result"
            )
        self._state = state
        self._mission_type = mission_type
        self._result = None
        self._retries = 0
        self._deadline = now + self.ack_timeout_s

    def _from_target(self, msg: Msg) -> bool:
        if msg.get_srcSystem() != self.target.system:
            return False
        if self.target.component not in (0, msg.get_srcComponent()):
            return False
        if self.own is not None and hasattr(msg, "target_system"):
            if msg.target_system not in (0, self.own.system):
                return False
            if msg.target_component not in (0, self.own.component):
                return False
        return True

    def _finish(
        self,
        ok: bool,
        result: int,
        items: tuple[MissionItem, ...] | None = None,
        reason: MissionTransferError | None = None,
    ) -> None:
        self._result = TransferResult(
            _OP_OF[self._state], ok, result, self._mission_type, items, reason
        )
        self._state = _St.IDLE
        self._deadline = math.inf
        self._in_flight = {}

    def _waiting_for(self) -> str:
        if self._state is _St.UPLOAD:
            return (
                "MISSION_ACK" if self._last_out else "MISSION_REQUEST"
            )  # fmt: skip
        return {
            _St.DOWNLOAD_COUNT: "MISSION_COUNT",
            _St.CLEAR: "MISSION_ACK",
            _St.SET_CURRENT: "MISSION_CURRENT",
        }[self._state]

    def _time_out(self, waiting_for: str) -> list[Msg]:
        out = self._cancel_messages()
        why = f"timed out waiting for {waiting_for} after {self.timeouts.retries} retries"
        self._finish(False, CANCELLED, reason=MissionTimeoutError(why, CANCELLED))
        return out

    def _cancel_messages(self) -> list[Msg]:
        # The spec's way to cancel a transfer: tell the vehicle, so it need not wait 8 s.
        if self._state in (_St.UPLOAD, _St.DOWNLOAD_ITEMS):
            return [_ack(self.target, CANCELLED, self._mission_type)]
        return []

    def _count_message(self) -> Msg:
        t = self.target
        return mavlink.MAVLink_mission_count_message(
            t.system, t.component, len(self._items), self._mission_type
        )

    def _request_list_message(self) -> Msg:
        t = self.target
        return mavlink.MAVLink_mission_request_list_message(
            t.system, t.component, self._mission_type
        )

    def _clear_message(self) -> Msg:
        t = self.target
        return mavlink.MAVLink_mission_clear_all_message(t.system, t.component, self._mission_type)

    def _set_current_message(self) -> Msg:
        t = self.target
        return mavlink.MAVLink_mission_set_current_message(t.system, t.component, self._seq)

    def _request_item(self, seq: int, now: float) -> Msg:
        _, sends = self._in_flight.get(seq, (now, 0))
        self._in_flight[seq] = (now, sends + 1)
        t = self.target
        return mavlink.MAVLink_mission_request_int_message(
            t.system, t.component, seq, self._mission_type
        )

    def _fill_window(self, now: float) -> list[Msg]:
        out: list[Msg] = []
        while len(self._in_flight) < self.download_window and self._next < len(self._got):
            if self._got[self._next] is None and self._next not in self._in_flight:
                out.append(self._request_item(self._next, now))
            self._next += 1
        return out

    def _tick_items(self, now: float) -> list[Msg]:
        out: list[Msg] = []
        timeout = self.item_timeout_s
        for seq, (sent_at, sends) in sorted(self._in_flight.items()):
            if now - sent_at < timeout:
                continue
            if sends > self.timeouts.retries:
                return self._time_out(f"MISSION_ITEM_INT {seq}")
            out.append(self._request_item(seq, now))  # re-request the gap
        return out

    # -- transitions (see _CLIENT_TABLE) -------------------------------------------------------

    def _ignore(self, msg: Msg | None, now: float) -> list[Msg]:
        # Listed in the table for each stray message a vehicle may send: a late duplicate, an
        # answer to an operation that ended, a streamed MISSION_CURRENT.
        return []

    def _u_request(self, msg: Msg, now: float) -> list[Msg]:
        seq = msg.seq
        if not 0 <= seq < len(self._items):
            return []  # not an item we have: a stale or corrupt request
        legacy = msg.get_type() == "MISSION_REQUEST"
        if seq > self._highest_sent:
            self._repeats = 0
        else:
            self._repeats += 1
            if self._repeats > MAX_REPEATED_REQUESTS:
                why = (f"vehicle asked {self._repeats} times for items already sent (item "
                       f"{seq}, after item {self._highest_sent}) without asking for a new one")
                out = self._cancel_messages()
                self._finish(False, CANCELLED, reason=MissionTransferError(why, CANCELLED))
                return out
        if seq >= self._highest_sent:
            self._highest_sent = seq
            self._highest_legacy = legacy
        self._retries = 0
        self._deadline = now + self.ack_timeout_s
        # With an upload window of n, the n - 1 items after the one asked for go too: the
        # vehicle has the next before it asks, so a lost request costs nothing, and a lossy
        # link moves at one-way latency rather than a round trip per item. The vehicle
        # ignores what it already has (ArduPilot answers INVALID_SEQUENCE, a nudge here).
        last = min(seq + self.upload_window, len(self._items)) - 1
        self._last_out = self._last_out or last == len(self._items) - 1
        return [self._items[j].to_message(self.target, legacy=legacy)
                for j in range(seq, last + 1)]

    def _u_ack(self, msg: Msg, now: float) -> list[Msg]:
        if msg.type == ACCEPTED:
            # Accept only once the last item has gone out: an earlier ACCEPTED is a stale
            # duplicate from a previous transfer (this dialect has no opaque_id to tell).
            if not self._last_out:
                return []
            self._finish(True, ACCEPTED)
        elif msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
            # ArduPilot answers an item out of sequence so and keeps the transfer open (it then
            # asks again for the one it expects): a nudge, not a refusal.
            return []
        elif msg.type == CANCELLED:
            # ArduPilot (and our server) cancel an upload only when they give up waiting.
            why = "vehicle timed out waiting for an item and cancelled the upload"
            self._finish(False, CANCELLED, reason=MissionTimeoutError(why, CANCELLED))
        else:
            why = f"vehicle refused the upload: {_result_name(msg.type)}"
            self._finish(False, msg.type, reason=MissionRejectedError(why, msg.type))
        return []

    def _u_timeout(self, msg: None, now: float) -> list[Msg]:
        if self._highest_sent < 0:
            return [self._count_message()]  # the COUNT (or the first request) was lost
        # Our item, or the vehicle's next request or ACK, was lost. Resend the highest item
        # asked for (not the last: a late duplicate request may have been answered since),
        # and the one after it: if what was lost is the vehicle's request for that next
        # item, it arrives now instead of after the vehicle's own re-request; if our item was
        # lost, the one ahead makes the vehicle ask again at once (ours re-requests, ArduPilot
        # answers INVALID_SEQUENCE and asks again). If it already has everything, it repeats
        # its ACK.
        seq = self._highest_sent
        out = [self._items[seq].to_message(self.target, legacy=self._highest_legacy)]
        if seq + 1 < len(self._items):
            out.append(self._items[seq + 1].to_message(self.target, legacy=self._highest_legacy))
            self._last_out = self._last_out or seq + 1 == len(self._items) - 1
        return out

    def _d_count(self, msg: Msg, now: float) -> list[Msg]:
        count = msg.count
        if count == 0:
            self._finish(True, ACCEPTED, items=())
            return [_ack(self.target, ACCEPTED, self._mission_type)]
        self._state = _St.DOWNLOAD_ITEMS
        self._got = [None] * count
        self._next = 0
        return self._fill_window(now)

    def _d_count_again(self, msg: Msg, now: float) -> list[Msg]:
        # The same count again answers a resent MISSION_REQUEST_LIST. Another count means the
        # vehicle's mission changed under us: what we have is part of a mission it no longer
        # holds, and carrying on would return a mix of two missions.
        if msg.count == len(self._got):
            return []
        why = (f"vehicle changed its mission count mid-download ({len(self._got)}, then "
               f"{msg.count}); download again")
        out = self._cancel_messages()
        self._finish(False, mavlink.MAV_MISSION_ERROR, reason=MissionTransferError(
            why, mavlink.MAV_MISSION_ERROR))
        return out

    def _d_item(self, msg: Msg, now: float) -> list[Msg]:
        try:
            item = MissionItem.from_message(msg)
        except InvalidItemError:
            return []  # unusable; the request times out and is sent again
        seq = item.seq
        if not 0 <= seq < len(self._got) or self._got[seq] is not None:
            return []  # duplicate or not ours
        self._got[seq] = item
        self._in_flight.pop(seq, None)
        if all(i is not None for i in self._got):
            items = tuple(i for i in self._got if i is not None)
            self._finish(True, ACCEPTED, items=items)
            return [_ack(self.target, ACCEPTED, self._mission_type)]
        return self._fill_window(now)

    def _nack(self, msg: Msg, now: float) -> list[Msg]:
        # For download, clear and set-current: an error ACK ends it; an ACCEPTED one is the
        # answer only to a clear (else it is stale and ignored).
        if msg.type == ACCEPTED:
            if self._state is _St.CLEAR:
                self._finish(True, ACCEPTED)
            return []
        why = f"vehicle refused the {_OP_OF[self._state].value}: {_result_name(msg.type)}"
        self._finish(False, msg.type, reason=MissionRejectedError(why, msg.type))
        return []

    def _c_current(self, msg: Msg, now: float) -> list[Msg]:
        if msg.seq == self._seq:
            self._finish(True, ACCEPTED)
        return []  # a streamed MISSION_CURRENT from before our request: keep waiting

    def _give_up(self, msg: None, now: float) -> list[Msg]:
        return self._time_out(self._waiting_for())

    def _resend_list(self, msg: None, now: float) -> list[Msg]:
        return [self._request_list_message()]

    def _resend_clear(self, msg: None, now: float) -> list[Msg]:
        return [self._clear_message()]

    def _resend_set_current(self, msg: None, now: float) -> list[Msg]:
        return [self._set_current_message()]


# The client's own events: the ack timeout passed with retries left (TIMEOUT) or none
# (GIVE_UP). DOWNLOAD_ITEMS has per-item timers instead, and neither row.
TIMEOUT = "TIMEOUT"
GIVE_UP = "GIVE_UP"

# The mission messages a vehicle sends a ground station: the events off the wire, each listed
# in every state.
_CLIENT_KINDS = frozenset({
    "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT",
    "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_CURRENT",
})

_ClientAction = Callable[[MissionClient, Msg | None, float], list[Msg]]
_C = MissionClient
_R = Rule.of


def _ignore(state: _St, *kinds: str) -> dict[str, Rule[_St, _ClientAction]]:
    """Rows that deliberately do nothing with ``kinds`` in ``state``."""
    return {kind: _R(_C._ignore, state) for kind in kinds}


_IDLE, _UPLOAD, _COUNT, _ITEMS = _St.IDLE, _St.UPLOAD, _St.DOWNLOAD_COUNT, _St.DOWNLOAD_ITEMS
_CLEAR, _SET = _St.CLEAR, _St.SET_CURRENT

#: The client's state machine: (state, message type or TIMEOUT) -> the action and the states it
#: may leave the client in. Every mission message is listed in every state (``_CLIENT_KINDS``,
#: checked by the tests), the stray ones as an explicit ignore.
_CLIENT_TABLE: TransitionTable[_St, str, Rule[_St, _ClientAction]] = TransitionTable(
    "mission client", {
        # Nothing running: whatever comes is late, for an operation that ended.
        _IDLE: _ignore(_IDLE, *sorted(_CLIENT_KINDS)),
        _UPLOAD: {
            "MISSION_REQUEST_INT": _R(_C._u_request, _UPLOAD, _IDLE),  # IDLE: stuck vehicle
            "MISSION_REQUEST": _R(_C._u_request, _UPLOAD, _IDLE),
            "MISSION_ACK": _R(_C._u_ack, _UPLOAD, _IDLE),  # UPLOAD: a stale ACK, or a nudge
            TIMEOUT: _R(_C._u_timeout, _UPLOAD),
            GIVE_UP: _R(_C._give_up, _IDLE),
            **_ignore(_UPLOAD, "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM",
                      "MISSION_CURRENT"),
        },
        _COUNT: {
            "MISSION_COUNT": _R(_C._d_count, _ITEMS, _IDLE),  # IDLE: an empty mission
            "MISSION_ACK": _R(_C._nack, _COUNT, _IDLE),  # COUNT: a stale ACCEPTED
            TIMEOUT: _R(_C._resend_list, _COUNT),
            GIVE_UP: _R(_C._give_up, _IDLE),
            **_ignore(_COUNT, "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ITEM_INT",
                      "MISSION_ITEM", "MISSION_CURRENT"),
        },
        _ITEMS: {
            "MISSION_COUNT": _R(_C._d_count_again, _ITEMS, _IDLE),  # IDLE: the count changed
            "MISSION_ITEM_INT": _R(_C._d_item, _ITEMS, _IDLE),  # duplicates ignored inside
            "MISSION_ITEM": _R(_C._d_item, _ITEMS, _IDLE),
            "MISSION_ACK": _R(_C._nack, _ITEMS, _IDLE),
            **_ignore(_ITEMS, "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CURRENT"),
        },
        _CLEAR: {
            "MISSION_ACK": _R(_C._nack, _IDLE),
            TIMEOUT: _R(_C._resend_clear, _CLEAR),
            GIVE_UP: _R(_C._give_up, _IDLE),
            **_ignore(_CLEAR, "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_COUNT",
                      "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_CURRENT"),
        },
        _SET: {
            "MISSION_CURRENT": _R(_C._c_current, _SET, _IDLE),  # SET: streamed, from before
            "MISSION_ACK": _R(_C._nack, _SET, _IDLE),  # SET: a stale ACCEPTED
            TIMEOUT: _R(_C._resend_set_current, _SET),
            GIVE_UP: _R(_C._give_up, _IDLE),
            **_ignore(_SET, "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_COUNT",
                      "MISSION_ITEM_INT", "MISSION_ITEM"),
        },
    })
