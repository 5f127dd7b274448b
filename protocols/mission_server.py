"""The vehicle side of the mission protocol (mavlink.io/en/services/mission.html), sans-IO.

``MissionServer`` owns the stored mission (and fence and rally list, if kept), answers
downloads, and drives uploads: it requests each item, re-requests on silence, gives up after a
while. Uploads are staged and replace the list atomically: a peer only ever reads the old
mission or the whole new one, never a mix. Its upload rules are one ``TransitionTable``
(``_SERVER_TABLE``), complete over what a peer can send, stray messages included.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterable
from dataclasses import dataclass, field
from enum import Enum

from protocols.base import LocalProtocolError, Peer, mavlink
from protocols.mission_items import (
    ACCEPTED,
    ALL,
    CANCELLED,
    DEFAULT_COMMANDS,
    DEFAULT_FRAMES,
    FENCE,
    FENCE_COMMANDS,
    MISSION,
    RALLY,
    RALLY_COMMANDS,
    InvalidItemError,
    MissionItem,
    MissionRejectedError,
    MissionTimeoutError,
    MissionTransferError,
    Msg,
    command_name,
    fence_problem,
    item_problem,
)
from protocols.mission_items import ack_message as _ack
from protocols.mission_items import result_name as _result_name
from protocols.state import Rule, TransitionTable
from protocols.vocabulary import CurrentChanged

__all__ = [
    "ARDUPILOT_GIVE_UP_S",
    "ARDUPILOT_REREQUEST_S",
    "ClearRefused",
    "CurrentChanged",
    "MissionCleared",
    "MissionEvent",
    "MissionReplaced",
    "MissionServer",
    "UploadFailed",
]

ARDUPILOT_REREQUEST_S = 1.0  # ArduPilot re-requests an upload item after about 1 s
ARDUPILOT_GIVE_UP_S = 8.0  # ... and cancels the upload after 8 s without progress


# ---------------------------------------------------------------------------------------------
# Server events


@dataclass(frozen=True)
class MissionReplaced:
    """An upload from ``peer`` completed; ``items`` is now the mission, fence or rally list
    (``mission_type``; persist it)."""

    items: tuple[MissionItem, ...]
    peer: Peer
    mission_type: int = MISSION


@dataclass(frozen=True)
class MissionCleared:
    """The mission was cleared (MISSION_CLEAR_ALL, or an upload of 0 items). May repeat when
    the peer retransmits its request. ``mission_type``: which list (a clear of ALL gives one
    event per list)."""

    peer: Peer
    mission_type: int = MISSION


@dataclass(frozen=True)
class UploadFailed:
    """An upload from ``peer`` ended without replacing the mission (the old one stays)."""

    result: int
    reason: MissionTransferError
    peer: Peer
    mission_type: int = MISSION


@dataclass(frozen=True)
class ClearRefused:
    """A MISSION_CLEAR_ALL (or an upload of 0 items) from ``peer`` was refused with
    MAV_MISSION_DENIED: the host had set ``clear_refusal`` to ``reason``."""

    peer: Peer
    reason: str


MissionEvent = MissionReplaced | MissionCleared | UploadFailed | CurrentChanged | ClearRefused


# ---------------------------------------------------------------------------------------------
# Server


class _Up(Enum):
    """Upload state of the server."""

    IDLE = "idle"
    RECEIVING = "receiving"


class _UpEvent(Enum):
    """What an upload-related message (or the upload's timer) is, to the server's table.

    ``_SAME``: from the uploader; ``_OTHER``: from anyone else (while idle, everyone is
    "other" for an item: an item can only belong to an upload that already ended)."""

    COUNT = "MISSION_COUNT while idle"
    CLEAR = "MISSION_CLEAR_ALL while idle"
    ACK = "MISSION_ACK while idle"
    COUNT_SAME = "MISSION_COUNT from the uploader: it restarts"
    COUNT_OTHER = "MISSION_COUNT from another peer"
    COUNT_GCS_OVER_OTHER = "MISSION_COUNT from a ground station, the uploader not being one"
    ITEM_EXPECTED = "the item we asked for"
    ITEM_OLD = "an item we already have"
    ITEM_AHEAD = "an item beyond the one we asked for"
    ITEM_OTHER = "an item from someone not uploading (or of another mission type)"
    ACK_SAME = "MISSION_ACK from the uploader: it cancels"
    ACK_OTHER = "MISSION_ACK from another peer"
    CLEAR_SAME = "MISSION_CLEAR_ALL from the uploader"
    CLEAR_OTHER = "MISSION_CLEAR_ALL from another peer"
    REREQUEST = "no item for rerequest_s"
    GIVE_UP = "no progress for give_up_s"


@dataclass
class _Upload:
    """A staged upload: what has arrived so far, and when we last heard/asked (s)."""

    peer: Peer
    count: int
    items: list[MissionItem] = field(default_factory=list)
    last_progress: float = 0.0
    last_request: float = 0.0
    mission_type: int = MISSION

    @property
    def expected(self) -> int:
        return len(self.items)


@dataclass(frozen=True)
class _Ended:
    """How the last upload ended, to answer a peer that retransmits its final item because our
    MISSION_ACK was lost. ``seq`` None matches any item (after we gave up on the peer)."""

    peer: Peer
    seq: int | None
    result: int
    mission_type: int = MISSION


class MissionServer:
    """The vehicle side of the mission protocol, for one MAVLink system/component.

    Holds the mission (item 0 is home, by ArduPilot convention; the server stores it like any
    other item) and the current item, and, if ``supported_types`` names them, the fence and
    the rally points (no home item in those: ArduPilot's lists start at their first item).
    Requests for a type it does not keep are answered MAV_MISSION_UNSUPPORTED. A fence upload
    must also hold together (``fence_problem``).

    Time ``now`` is float seconds from the caller's clock. ``rerequest_s`` (1.0 s) and
    ``give_up_s`` (8.0 s) are ArduPilot's upload timeouts. ``max_items``: a MISSION_COUNT
    above it is answered MAV_MISSION_NO_SPACE at once, and starts nothing.

    One upload at a time: a MISSION_COUNT from another peer meanwhile is DENIED, unless the
    host's ``ground_station(peer)`` says the newcomer is an established ground station (it
    sends GCS HEARTBEATs) and the uploader is not: the stalled or hostile upload of a sender
    that never said it was a ground station is then cancelled (OPERATION_CANCELLED to it,
    ``UploadFailed``) and the ground station's starts, rather than being locked out for
    ``give_up_s``. ``ground_station`` None: nobody outranks anybody.
    """

    def __init__(
        self,
        system: int = 1,
        component: int = 1,
        supported_commands: Collection[int] = DEFAULT_COMMANDS,
        *,
        supported_frames: Collection[int] = DEFAULT_FRAMES,
        items: Iterable[MissionItem] = (),
        max_items: int = 0xFFFF,
        rerequest_s: float = ARDUPILOT_REREQUEST_S,
        give_up_s: float = ARDUPILOT_GIVE_UP_S,
        supported_types: Collection[int] = (MISSION,),
        fence: Iterable[MissionItem] = (),
        rally: Iterable[MissionItem] = (),
    ) -> None:
        self.system = system
        self.component = component
        self.supported_commands = frozenset(supported_commands)
        self.supported_frames = frozenset(supported_frames)
        self.max_items = max_items
        self.rerequest_s = rerequest_s
        self.give_up_s = give_up_s
        self.supported_types = frozenset(supported_types) | {MISSION}
        self._stored: dict[int, tuple[MissionItem, ...]] = {t: () for t in self.supported_types}
        for mission_type, given in ((MISSION, items), (FENCE, fence), (RALLY, rally)):
            listed = tuple(given)
            if listed and mission_type not in self.supported_types:
                raise LocalProtocolError(f"initial items of unsupported type {mission_type}")
            for i, item in enumerate(listed):
                if item.seq != i or item.mission_type != mission_type:
                    raise LocalProtocolError(f"initial item {i} has seq {item.seq}")
            if mission_type in self._stored:
                self._stored[mission_type] = listed
        self._current = 0
        self._upload: _Upload | None = None
        self._ended: _Ended | None = None
        self._events: list[MissionEvent] = []
        #: Set by the host while the mission must not be cleared (ArduPilot refuses to clear
        #: a running mission): the reason, which the refusal's event carries.
        self.clear_refusal: str | None = None
        #: Set by the host: whether a peer is an established ground station (class docstring).
        self.ground_station: Callable[[Peer], bool] | None = None

    # -- state -----------------------------------------------------------------------------

    @property
    def items(self) -> tuple[MissionItem, ...]:
        """The stored mission (never a partial upload)."""
        return self._stored[MISSION]

    @property
    def _items(self) -> tuple[MissionItem, ...]:
        return self._stored[MISSION]

    def items_of(self, mission_type: int) -> tuple[MissionItem, ...]:
        """The stored mission, fence or rally list (empty for a type not kept)."""
        return self._stored.get(mission_type, ())

    @property
    def current(self) -> int:
        """The current item's seq (0 after a replace or clear)."""
        return self._current

    @property
    def busy(self) -> bool:
        """An upload is in progress."""
        return self._upload is not None

    @property
    def uploader(self) -> Peer | None:
        """Who the upload in progress is from (None: no upload)."""
        return None if self._upload is None else self._upload.peer

    @property
    def _state(self) -> _Up:
        return _Up.IDLE if self._upload is None else _Up.RECEIVING

    def take_events(self) -> list[MissionEvent]:
        """The events since the last call, oldest first (and forget them)."""
        out, self._events = self._events, []
        return out

    def set_current(self, seq: int) -> bool:
        """Make ``seq`` the current item; False (and no change) if there is no such item.

        For MAV_CMD_DO_SET_MISSION_CURRENT in the command layer; MISSION_SET_CURRENT arriving
        in ``receive`` comes here too. Send ``current_message()`` afterwards: the spec wants a
        MISSION_CURRENT in answer whether or not the item changed.
        """
        if not 0 <= seq < len(self._items):
            return False
        if seq != self._current:
            self._current = seq
            self._events.append(CurrentChanged(seq))
        return True

    def current_message(self, mission_state: int | None = None, mission_mode: int = 0) -> Msg:
        """MISSION_CURRENT for the present state. ``total`` excludes item 0 (home), per the
        message definition, and is UINT16_MAX with no mission. The executor knows the mission
        state; without it we say NO_MISSION or UNKNOWN."""
        if mission_state is None:
            mission_state = (
                mavlink.MISSION_STATE_NO_MISSION if not self._items
                else mavlink.MISSION_STATE_UNKNOWN
            )  # fmt: skip
        total = len(self._items) - 1 if self._items else 0xFFFF
        return mavlink.MAVLink_mission_current_message(
            self._current, total, mission_state, mission_mode
        )

    # -- input -----------------------------------------------------------------------------

    def receive(self, msg: Msg, now: float) -> list[Msg]:
        """Handle one decoded message from a peer at time ``now`` (s); return the replies."""
        kind = msg.get_type()
        if kind not in _SERVER_KINDS or not self._addressed_to_us(msg):
            return []
        peer = Peer.of(msg)
        if kind == "MISSION_SET_CURRENT":
            return self._on_set_current(msg, peer)
        mission_type = msg.mission_type
        if mission_type not in self.supported_types:
            if kind == "MISSION_CLEAR_ALL" and mission_type == ALL:
                # "Clear all" of every type: every list this vehicle keeps.
                return self._upload_event(_UpEvent.CLEAR, msg, peer, now)
            if kind == "MISSION_ACK":
                return []  # never answer an ACK: two cores would ping-pong forever
            return [_ack(peer, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)]
        if kind == "MISSION_REQUEST_LIST":
            return [
                mavlink.MAVLink_mission_count_message(
                    peer.system, peer.component, len(self._stored[mission_type]), mission_type
                )
            ]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_request(msg, peer, legacy=(kind == "MISSION_REQUEST"))
        event = {
            "MISSION_COUNT": _UpEvent.COUNT,
            "MISSION_ITEM_INT": _UpEvent.ITEM_OTHER,
            "MISSION_ITEM": _UpEvent.ITEM_OTHER,
            "MISSION_ACK": _UpEvent.ACK,
            "MISSION_CLEAR_ALL": _UpEvent.CLEAR,
        }[kind]
        return self._upload_event(event, msg, peer, now)

    def tick(self, now: float) -> list[Msg]:
        """Advance timers to ``now`` (s): re-request a late item, or give up on the upload."""
        up = self._upload
        if up is None:
            return []
        if now - up.last_progress >= self.give_up_s:
            return self._dispatch(_UpEvent.GIVE_UP, None, up.peer, now)
        if now - up.last_request >= self.rerequest_s:
            return self._dispatch(_UpEvent.REREQUEST, None, up.peer, now)
        return []

    # -- helpers ---------------------------------------------------------------------------

    def _addressed_to_us(self, msg: Msg) -> bool:
        # 0 is broadcast. Every message this core handles carries a target.
        system_ok = msg.target_system in (0, self.system)
        return system_ok and msg.target_component in (0, self.component)

    def _on_request(self, msg: Msg, peer: Peer, legacy: bool) -> list[Msg]:
        # Downloads are stateless on this side: any peer may read at any time, even during an
        # upload (it reads the old mission, whole). The peer's final MISSION_ACK needs no answer.
        stored = self._stored[msg.mission_type]
        if not 0 <= msg.seq < len(stored):
            return [_ack(peer, mavlink.MAV_MISSION_INVALID_SEQUENCE, msg.mission_type)]
        return [stored[msg.seq].to_message(peer, legacy=legacy)]

    def _on_set_current(self, msg: Msg, peer: Peer) -> list[Msg]:
        if self.set_current(msg.seq):
            return [self.current_message()]
        # Not in the spec for this message; our choice so the requester need not time out.
        return [_ack(peer, mavlink.MAV_MISSION_INVALID_SEQUENCE, MISSION)]

    def _upload_event(self, event: _UpEvent, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        """Classify an upload-related message (COUNT, ITEM_OTHER standing for any item, ACK,
        CLEAR) into the table's event for the present state, then dispatch it."""
        up = self._upload
        if event is _UpEvent.ITEM_OTHER:
            if up is None or peer != up.peer or msg.mission_type != up.mission_type:
                event = _UpEvent.ITEM_OTHER
            elif msg.seq == up.expected:
                event = _UpEvent.ITEM_EXPECTED
            elif msg.seq < up.expected:
                event = _UpEvent.ITEM_OLD
            else:
                event = _UpEvent.ITEM_AHEAD
        elif up is not None:
            same = peer == up.peer
            if event is _UpEvent.COUNT:
                event = (_UpEvent.COUNT_SAME if same
                         else _UpEvent.COUNT_GCS_OVER_OTHER if self._outranks(peer, up.peer)
                         else _UpEvent.COUNT_OTHER)
            elif event is _UpEvent.ACK:
                event = _UpEvent.ACK_SAME if same else _UpEvent.ACK_OTHER
            elif event is _UpEvent.CLEAR:
                event = _UpEvent.CLEAR_SAME if same else _UpEvent.CLEAR_OTHER
        return self._dispatch(event, msg, peer, now)

    def _outranks(self, newcomer: Peer, uploader: Peer) -> bool:
        known = self.ground_station
        return known is not None and known(newcomer) and not known(uploader)

    def _dispatch(self, event: _UpEvent, msg: Msg | None, peer: Peer, now: float) -> list[Msg]:
        state = self._state
        rule = _SERVER_TABLE.lookup(state, event)
        out = rule.action(self, msg, peer, now)
        rule.check(_SERVER_TABLE, state, event, self._state)
        return out

    def _request(self, up: _Upload, now: float) -> list[Msg]:
        up.last_request = now
        return [
            mavlink.MAVLink_mission_request_int_message(
                up.peer.system, up.peer.component, up.expected, up.mission_type
            )
        ]

    def _end(self, ended: _Ended | None) -> None:
        self._upload = None
        self._ended = ended

    def _fail(self, peer: Peer, seq: int | None, result: int, why: str,
              mission_type: int = MISSION) -> list[Msg]:
        self._end(_Ended(peer, seq, result, mission_type))
        cls = MissionTimeoutError if result == CANCELLED else MissionRejectedError
        self._events.append(UploadFailed(result, cls(why, result), peer, mission_type))
        return [_ack(peer, result, mission_type)]

    def _clear(self, peer: Peer, mission_type: int) -> None:
        for kept in sorted(self._stored):
            if mission_type in (ALL, kept):
                self._stored[kept] = ()
                if kept == MISSION:
                    self._current = 0
                self._events.append(MissionCleared(peer, kept))

    # -- transitions (see _SERVER_TABLE) ---------------------------------------------------------

    def _t_start(self, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        count = msg.count
        mission_type = msg.mission_type
        if count == 0:
            if self.clear_refusal is not None and mission_type == MISSION:
                return self._refuse_clear(peer, mission_type)
            self._end(None)
            self._clear(peer, mission_type)
            return [_ack(peer, ACCEPTED, mission_type)]
        if count > self.max_items:
            self._end(None)
            why = f"{count} items do not fit ({self.max_items} at most)"
            self._events.append(
                UploadFailed(
                    mavlink.MAV_MISSION_NO_SPACE,
                    MissionRejectedError(why, mavlink.MAV_MISSION_NO_SPACE),
                    peer,
                    mission_type,
                )
            )
            return [_ack(peer, mavlink.MAV_MISSION_NO_SPACE, mission_type)]
        # self._ended stays: another peer's lost final ACK can still be repeated meanwhile.
        self._upload = _Upload(peer, count, last_progress=now, mission_type=mission_type)
        return self._request(self._upload, now)

    def _t_take_over(self, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        # A ground station's upload replaces one from a sender that never said it was one.
        up = self._upload
        assert up is not None
        why = (f"replaced by an upload from ground station {peer.system}/{peer.component} "
               f"after {up.expected} of {up.count} items")
        self._end(_Ended(up.peer, None, CANCELLED, up.mission_type))
        self._events.append(UploadFailed(CANCELLED, MissionRejectedError(why, CANCELLED),
                                         up.peer, up.mission_type))
        return [_ack(up.peer, CANCELLED, up.mission_type), *self._t_start(msg, peer, now)]

    def _t_deny(self, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        # Busy with someone else's upload. Their transfer is not disturbed.
        return [_ack(peer, mavlink.MAV_MISSION_DENIED, msg.mission_type)]

    def _t_item(self, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        up = self._upload
        assert up is not None
        kind = up.mission_type
        what = {FENCE: "fence item", RALLY: "rally point"}.get(kind, "item")
        try:
            item = MissionItem.from_message(msg)
        except InvalidItemError as exc:
            return self._fail(peer, msg.seq, exc.result, f"{what} {msg.seq}: {exc}", kind)
        commands = {FENCE: FENCE_COMMANDS, RALLY: RALLY_COMMANDS}.get(kind,
                                                                     self.supported_commands)
        problem = item_problem(item, commands, self.supported_frames, up.count)
        if problem is not None:
            why = (f"{what} {item.seq} {command_name(item.command)}: {problem.reason} "
                   f"({_result_name(problem.result)})")
            return self._fail(peer, item.seq, problem.result, why, kind)
        up.items.append(item)
        up.last_progress = now
        if up.expected < up.count:
            return self._request(up, now)
        if kind == FENCE:
            broken = fence_problem(up.items)
            if broken is not None:
                return self._fail(peer, item.seq, mavlink.MAV_MISSION_INVALID,
                                  f"fence: {broken} (MAV_MISSION_INVALID)", kind)
        # The last item: swap the whole list in at once.
        self._stored[kind] = tuple(up.items)
        if kind == MISSION:
            self._current = 0
        self._end(_Ended(peer, item.seq, ACCEPTED, kind))
        self._events.append(MissionReplaced(self._stored[kind], peer, kind))
        return [_ack(peer, ACCEPTED, kind)]

    def _t_ignore(self, msg: Msg | None, peer: Peer, now: float) -> list[Msg]:
        # Listed in the table for each stray message a peer may send: nothing to answer.
        return []

    def _t_rerequest(self, msg: Msg | None, peer: Peer, now: float) -> list[Msg]:
        assert self._upload is not None
        return self._request(self._upload, now)

    def _t_give_up(self, msg: Msg | None, peer: Peer, now: float) -> list[Msg]:
        up = self._upload
        assert up is not None
        why = f"no item {up.expected} of {up.count} for {self.give_up_s:g} s"
        # The peer will come back, if at all, with whatever item it sent last: match any.
        return self._fail(peer, None, CANCELLED, why)

    def _t_peer_cancel(self, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        # The uploader sent MISSION_ACK mid-transfer: it is cancelling (spec). No answer.
        up = self._upload
        assert up is not None
        result = msg.type if msg.type != ACCEPTED else CANCELLED
        self._end(None)
        why = f"cancelled by the uploader ({_result_name(msg.type)})"
        self._events.append(UploadFailed(result, MissionRejectedError(why, result), peer,
                                         up.mission_type))
        return []

    def _refuse_clear(self, peer: Peer, mission_type: int) -> list[Msg]:
        assert self.clear_refusal is not None
        self._events.append(ClearRefused(peer, self.clear_refusal))
        return [_ack(peer, mavlink.MAV_MISSION_DENIED, mission_type)]

    def _t_clear(self, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        if self.clear_refusal is not None and msg.mission_type in (MISSION, ALL):
            return self._refuse_clear(peer, msg.mission_type)
        if self._upload is not None:  # the uploader itself clears: its upload is over
            self._upload = None
        self._ended = None
        self._clear(peer, msg.mission_type)
        return [_ack(peer, ACCEPTED, msg.mission_type)]

    def _t_repeat_ack(self, msg: Msg, peer: Peer, now: float) -> list[Msg]:
        # A retransmitted final item: the peer lost our MISSION_ACK. Say it again.
        ended = self._ended
        if ended is not None and ended.peer == peer and ended.seq in (None, msg.seq):
            return [_ack(peer, ended.result, ended.mission_type)]
        return []


_SERVER_KINDS = frozenset(
    {
        "MISSION_COUNT",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "MISSION_ACK",
        "MISSION_CLEAR_ALL",
        "MISSION_REQUEST_LIST",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_SET_CURRENT",
    }
)

_ServerAction = Callable[[MissionServer, Msg | None, Peer, float], list[Msg]]
_IDLE, _RECEIVING = _Up.IDLE, _Up.RECEIVING
_E = _UpEvent
_R = Rule.of

#: The server's upload state machine: (state, event) -> the action and the states it may leave
#: the server in. Every event a peer's message can make in a state is listed, the ones the
#: server deliberately ignores or answers again included (``_SERVER_WIRE_EVENTS``, checked by
#: the tests); REREQUEST and GIVE_UP come from tick() during an upload only.
_SERVER_TABLE: TransitionTable[_Up, _UpEvent, Rule[_Up, _ServerAction]] = TransitionTable(
    "mission server", {
        _IDLE: {
            _E.COUNT: _R(MissionServer._t_start, _IDLE, _RECEIVING),  # empty, too big: IDLE
            _E.CLEAR: _R(MissionServer._t_clear, _IDLE),
            # A retransmitted final item (our MISSION_ACK was lost): re-answer it, else ignore.
            _E.ITEM_OTHER: _R(MissionServer._t_repeat_ack, _IDLE),
            _E.ACK: _R(MissionServer._t_ignore, _IDLE),  # a download's closing ACK, or stray
        },
        _RECEIVING: {
            _E.COUNT_SAME: _R(MissionServer._t_start, _IDLE, _RECEIVING),  # it restarts
            _E.COUNT_OTHER: _R(MissionServer._t_deny, _RECEIVING),
            _E.COUNT_GCS_OVER_OTHER: _R(MissionServer._t_take_over, _IDLE, _RECEIVING),
            _E.ITEM_EXPECTED: _R(MissionServer._t_item, _IDLE, _RECEIVING),  # last or refused
            # A duplicate after a retry (ArduPilot ignores it too).
            _E.ITEM_OLD: _R(MissionServer._t_ignore, _RECEIVING),
            _E.ITEM_AHEAD: _R(MissionServer._t_rerequest, _RECEIVING),  # out of order: ask again
            _E.ITEM_OTHER: _R(MissionServer._t_repeat_ack, _RECEIVING),
            _E.ACK_SAME: _R(MissionServer._t_peer_cancel, _IDLE),
            # Another peer's download closing, or stray: the upload goes on undisturbed.
            _E.ACK_OTHER: _R(MissionServer._t_ignore, _RECEIVING),
            _E.CLEAR_SAME: _R(MissionServer._t_clear, _IDLE, _RECEIVING),  # RECEIVING: refused
            _E.CLEAR_OTHER: _R(MissionServer._t_deny, _RECEIVING),
            _E.REREQUEST: _R(MissionServer._t_rerequest, _RECEIVING),
            _E.GIVE_UP: _R(MissionServer._t_give_up, _IDLE),
        },
    })

# The events a peer's message can make in each state (what _upload_event can return).
_SERVER_WIRE_EVENTS: dict[_Up, frozenset[_UpEvent]] = {
    _IDLE: frozenset({_E.COUNT, _E.CLEAR, _E.ITEM_OTHER, _E.ACK}),
    _RECEIVING: frozenset(set(_UpEvent) - {_E.COUNT, _E.CLEAR, _E.ACK, _E.REREQUEST,
                                             _E.GIVE_UP}),
}
