"""The MAVLink parameter protocol, sans-IO: a typed table, the vehicle server, the ground client.

- ``ParamStore``: what the server needs of the vehicle's parameter store (the vehicle keeps
  its own, ``firmware_sim.autopilot.param_store.ParamTable``), and ``ParamSetResult``, what
  the store's ``set`` answers. No I/O: persistence is the vehicle's, which takes the
  ``ParamChanged`` events the server reports.
- ``ParamServer`` (vehicle): PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET addressed to
  us, answered with PARAM_VALUE (and a STATUSTEXT explaining a refused set). A list can be
  paced, a few values per ``tick``, so a slow radio is not flooded.
- ``ParamClient`` (ground): fetch everything (list, then re-request the gaps one by one),
  read one, set one with verification of the echoed value; retries on silence.

Values travel as the float ``param_value`` whatever their type: integer types are cast, not
byte-packed (ArduPilot's convention, MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT). So an integer
parameter is exact only up to 2**24, and the table refuses values that would not survive the
trip. ``param_id`` is char[16]: NUL-padded when shorter, with no terminator at exactly 16
characters; ``decode_param_id`` handles both, and ``str`` or ``bytes`` from pymavlink.

Entry points take ``now`` (seconds from the caller's clock) and return messages to send.

Client timing (seconds), with its reasons:

- ``timeout`` (an ``AdaptiveTimeout``, 1.5 s until ``set_round_trip``): per request, as for
  commands; a read or set is retried ``retries`` (3) times.
- ``quiet_timeout`` (default: the current timeout): silence after the last PARAM_VALUE that
  ends the streamed list, after which the gaps are re-requested by index. Even a paced
  server sends several values a second, so this long a silence means the stream is over.
- gap re-requests: at most ``window`` (10) in flight, each index at most ``max_rounds`` (20)
  times. The window keeps a slow link from being flooded (QGC also asks for missing
  parameters ten at a time). The per-index budget only matters on a link that is bad but
  alive (a dead one is caught by ``stall_requests``), so it is generous: a request succeeds
  only if both it and its answer get through, 49 % of the time at 30 % loss each way; 10
  tries would still leave about 5 % of 150-parameter fetches one parameter short, 20 leave
  about 1 in 10 000.
- ``stall_requests`` (default 3 x window, 30): give up when that many gap requests in a row
  went unanswered. At 30 % loss each way that happens by chance with probability 0.51**30,
  about 2e-9, while a dead link is recognised after three timeouts (4.5 s).
"""

from __future__ import annotations

import enum
import logging
import math
import struct
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

from protocols.base import LocalProtocolError, Peer, RemoteProtocolError, mavlink
from protocols.command import (
    DEFAULT_RETRIES,
    MAX_TIMEOUT_S,
    MIN_TIMEOUT_S,
    AdaptiveTimeout,
    StatusTextWatch,
    statustext_message,
)
from protocols.state import TransitionTable

__all__ = [
    "INT_PARAM_RANGES",
    "MAX_PARAMS",
    "PARAM_ID_LEN",
    "ParamChanged",
    "ParamClient",
    "ParamFetchIncompleteError",
    "ParamFetchResult",
    "ParamReadResult",
    "ParamRefusedError",
    "ParamServer",
    "ParamSetResult",
    "ParamStore",
    "ParamTimeoutError",
    "ParamWriteResult",
    "decode_param_id",
    "encode_param_id",
    "f32",
    "fits_f32",
    "from_wire",
    "param_type_name",
    "same_f32",
    "to_wire",
]

log = logging.getLogger(__name__)

PARAM_ID_LEN = 16
"""param_id is char[16]."""
_INDEX_NONE = 65535  # PARAM_VALUE.param_index when the vehicle does not say (uint16 -1)
MAX_PARAMS = 32767
"""The most parameters a vehicle can serve: PARAM_REQUEST_READ.param_index is an int16."""

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT_PARAM_RANGES: dict[int, tuple[int, int]] = {
    mavlink.MAV_PARAM_TYPE_UINT8: (0, 2**8 - 1),
    mavlink.MAV_PARAM_TYPE_INT8: (-(2**7), 2**7 - 1),
    mavlink.MAV_PARAM_TYPE_UINT16: (0, 2**16 - 1),
    mavlink.MAV_PARAM_TYPE_INT16: (-(2**15), 2**15 - 1),
    mavlink.MAV_PARAM_TYPE_UINT32: (0, 2**32 - 1),
    mavlink.MAV_PARAM_TYPE_INT32: (-(2**31), 2**31 - 1),
}
"""The integer MAV_PARAM_TYPEs that travel as one float, and their ranges (64-bit types cannot
and are not offered)."""


# --- encoding helpers ----------------------------------------------------------------------

_BYTEWISE_FORMATS = {
    mavlink.MAV_PARAM_TYPE_UINT8: "<B3x", mavlink.MAV_PARAM_TYPE_INT8: "<b3x",
    mavlink.MAV_PARAM_TYPE_UINT16: "<H2x", mavlink.MAV_PARAM_TYPE_INT16: "<h2x",
    mavlink.MAV_PARAM_TYPE_UINT32: "<I", mavlink.MAV_PARAM_TYPE_INT32: "<i",
}


def from_wire(value: float, param_type: int, bytewise: bool) -> float:
    """A PARAM_VALUE's ``param_value`` as the number it stands for.

    ArduPilot casts integers to float (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST); PX4 and
    MAVSDK's param_server put the integer's bytes in the float's
    (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE): read as a float, 1 is then 1.4e-45."""
    fmt = _BYTEWISE_FORMATS.get(param_type)
    if not bytewise or fmt is None:
        return value
    return float(struct.unpack(fmt, struct.pack("<f", value))[0])


def to_wire(value: float, param_type: int, bytewise: bool) -> float:
    """The ``param_value`` to send for ``value`` (the inverse of ``from_wire``)."""
    fmt = _BYTEWISE_FORMATS.get(param_type)
    if not bytewise or fmt is None or not math.isfinite(value) or value != int(value):
        return value
    lo, hi = INT_PARAM_RANGES[param_type]
    if not lo <= value <= hi:
        return value  # out of range: sent as it is, for the vehicle to refuse
    return float(struct.unpack("<f", struct.pack(fmt, int(value)))[0])


def f32(value: float) -> float:
    """``value`` rounded to the nearest float32 (what it becomes on the wire).

    Finite values beyond float32's range become ±inf, as a C cast would."""
    try:
        return float(struct.unpack("<f", struct.pack("<f", value))[0])
    except OverflowError:
        return math.copysign(math.inf, value)


def same_f32(a: float, b: float) -> bool:
    """Equal to float32 precision (NaN matches NaN: both are "not a number" on the wire)."""
    fa, fb = f32(a), f32(b)
    return fa == fb or (math.isnan(fa) and math.isnan(fb))


def fits_f32(value: float) -> bool:
    """Within float32's range (or not finite): sendable as a ``param_value``."""
    return not math.isfinite(value) or abs(value) <= 3.4028234663852886e38


def decode_param_id(raw: str | bytes | bytearray) -> str:
    """A received param_id as a name: cut at the first NUL, at most 16 characters.

    Some pymavlink versions give ``bytes``, some ``str`` with the padding still on it."""
    if isinstance(raw, bytes | bytearray):
        raw = bytes(raw).split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0][:PARAM_ID_LEN]


def encode_param_id(name: str) -> bytes:
    """A name as param_id bytes (pymavlink NUL-pads them to 16)."""
    if not isinstance(name, str) or not 1 <= len(name) <= PARAM_ID_LEN:
        raise LocalProtocolError(f"a parameter name has 1-16 characters, got {name!r}")
    if not name.isascii() or "\x00" in name or not name.isprintable():
        raise LocalProtocolError(f"a parameter name is printable ASCII, got {name!r}")
    return name.encode("ascii")


def param_type_name(param_type: int) -> str:
    """``INT32`` for MAV_PARAM_TYPE_INT32."""
    entry = mavlink.enums["MAV_PARAM_TYPE"].get(param_type)
    if entry is None or entry.name.endswith("ENUM_END"):
        return f"type {param_type}"
    return str(entry.name).removeprefix("MAV_PARAM_TYPE_")


def _fmt(value: float) -> str:
    return f"{value:g}"


# --- the store's contract ------------------------------------------------------------------


@dataclass(frozen=True)
class ParamSetResult:
    """What a ``ParamStore``'s ``set`` did.

    ``value`` is what the table holds afterwards: the new value (rounded to float32) if
    accepted, the unchanged one if refused, None for an unknown name. ``reason`` says why a
    set was refused, in words fit for an operator."""

    name: str
    accepted: bool
    value: float | None
    previous: float | None
    reason: str | None = None

    @property
    def changed(self) -> bool:
        """Accepted and different from before (the only case worth persisting)."""
        return (
            self.accepted
            and self.value is not None
            and self.previous is not None
            and not same_f32(self.value, self.previous)
        )


class ParamStore(Protocol):
    """What ``ParamServer`` needs of the vehicle's parameter store (the vehicle's
    ``firmware_sim.autopilot.param_store.ParamTable``): the parameters in a fixed order (the
    protocol's indices), each with a MAV_PARAM_TYPE, and a ``set`` that validates."""

    def __len__(self) -> int: ...

    def __contains__(self, name: object) -> bool: ...

    def __getitem__(self, name: str) -> float: ...

    def index_of(self, name: str) -> int: ...

    def name_at(self, index: int) -> str: ...

    def type_of(self, name: str) -> int: ...

    def set(self, name: str, value: float) -> ParamSetResult: ...


# --- vehicle side --------------------------------------------------------------------------


@dataclass(frozen=True)
class ParamChanged:
    """A parameter took a new value (through PARAM_SET or ``ParamServer.set``): persist it."""

    name: str
    value: float
    previous: float
    index: int


def _addressed(msg: mavlink.MAVLink_message, system: int, component: int) -> bool:
    return msg.target_system in (0, system) and msg.target_component in (0, component)


class ParamServer:
    """Serves a ``ParamStore`` as ``(system, component)``.

    ``max_per_tick`` paces PARAM_REQUEST_LIST: None (the default, right for the wired link)
    answers the whole list from ``receive``; a number K streams at most K values per ``tick``
    (on a radio ticked at 50 Hz, K = 1 is 50 values/s, under 2 kB/s of the link). A list
    request while a stream is under way does not restart it (a flood of requests would then
    starve everyone of every value past the first few): the stream goes on and then sends
    again the values it had sent before the request, so every requester gets them all, and
    any number of requests cost one list at a time (PARAM_VALUE has no target: one stream
    serves every ground station). Reads and sets are always answered at once.

    Unknown names in PARAM_REQUEST_READ get no answer (the spec has no negative answer; the
    client times out) and are counted in ``unknown_requests``; in PARAM_SET they get a
    STATUSTEXT. Refused sets are answered with the unchanged value, which is how MAVLink says
    "refused", preceded by a STATUSTEXT with the reason. The PARAM_SET's declared type is not
    checked: ground stations disagree about it (MAVProxy may say REAL32 for anything it has not
    fetched), and the table's own type is what validates the value.
    """

    def __init__(
        self,
        table: ParamStore,
        system: int,
        component: int,
        *,
        max_per_tick: int | None = None,
    ) -> None:
        if not (1 <= system <= 255 and 0 <= component <= 255):
            raise LocalProtocolError(f"bad server address {system}/{component}")
        if max_per_tick is not None and max_per_tick < 1:
            raise LocalProtocolError(f"max_per_tick must be >= 1 or None, got {max_per_tick}")
        self.table = table
        self.system = system
        self.component = component
        self.max_per_tick = max_per_tick
        self._stream: deque[int] = deque()
        self._events: list[ParamChanged] = []
        self.unknown_requests = 0  # reads of names or indices we do not have
        self.refused_sets = 0

    def receive(self, msg: mavlink.MAVLink_message, now: float) -> list[mavlink.MAVLink_message]:
        """Handle one received message; others than the three requests are ignored."""
        kind = msg.get_type()
        if kind not in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            return []
        if not _addressed(msg, self.system, self.component):
            return []
        if kind == "PARAM_REQUEST_LIST":
            return self._on_list()
        if kind == "PARAM_REQUEST_READ":
            return self._on_read(msg)
        return self._on_set(msg)

    def tick(self, now: float, limit: int | None = None) -> list[mavlink.MAVLink_message]:
        """The next values of a paced list stream: at most ``max_per_tick``, and at most
        ``limit`` if given (a radio's flow control: what its transmit buffer has room for)."""
        out: list[mavlink.MAVLink_message] = []
        cap = self.max_per_tick
        if limit is not None:
            cap = max(0, limit) if cap is None else min(cap, max(0, limit))
        while self._stream and (cap is None or len(out) < cap):
            out.append(self.value_message_at(self._stream.popleft()))
        return out

    @property
    def streaming(self) -> bool:
        """True while a paced list stream has values left to send."""
        return bool(self._stream)

    def set(self, name: str, value: float) -> tuple[ParamSetResult, list[mavlink.MAVLink_message]]:
        """A change made on the vehicle (tuning, a mode that sets a parameter): validated
        like a PARAM_SET; if it changed anything, an event and the PARAM_VALUE to broadcast
        so every ground station sees it, as the spec asks."""
        result = self.table.set(name, value)
        if not result.changed:
            return result, []
        self._changed(result)
        return result, [self.value_message(name)]

    def take_events(self) -> list[ParamChanged]:
        """Changes since the last call, oldest first."""
        out, self._events = self._events, []
        return out

    def value_message(self, name: str) -> mavlink.MAVLink_param_value_message:
        """The PARAM_VALUE for ``name`` (KeyError if unknown)."""
        return self.value_message_at(self.table.index_of(name))

    def value_message_at(self, index: int) -> mavlink.MAVLink_param_value_message:
        """The PARAM_VALUE for protocol index ``index``."""
        name = self.table.name_at(index)
        return mavlink.MAVLink_param_value_message(
            param_id=encode_param_id(name),
            param_value=self.table[name],
            param_type=self.table.type_of(name),
            param_count=len(self.table),
            param_index=index,
        )

    # -- internals --

    def _on_list(self) -> list[mavlink.MAVLink_message]:
        if self.max_per_tick is None:
            self._stream = deque(range(len(self.table)))
            return self.tick(0.0)
        pending = set(self._stream)
        self._stream.extend(i for i in range(len(self.table)) if i not in pending)
        return []

    def _on_read(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        index = msg.param_index
        if index >= 0:  # by index; the name is ignored, as the spec says
            if index < len(self.table):
                return [self.value_message_at(index)]
            self.unknown_requests += 1
            log.info("PARAM_REQUEST_READ for index %d of %d", index, len(self.table))
            return []
        name = decode_param_id(msg.param_id)
        if name in self.table:
            return [self.value_message(name)]
        self.unknown_requests += 1
        log.info("PARAM_REQUEST_READ for unknown parameter %r", name)
        return []

    def _on_set(self, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        name = decode_param_id(msg.param_id)
        result = self.table.set(name, float(msg.param_value))
        if not result.accepted:
            self.refused_sets += 1
            log.info("PARAM_SET refused: %s", result.reason)
            out = [statustext_message(result.reason or "refused", mavlink.MAV_SEVERITY_WARNING)]
            if name in self.table:  # the unchanged value is the refusal
                out.append(self.value_message(name))
            return out
        if result.changed:
            self._changed(result)
        # Answered even when unchanged: the echo is the client's acknowledgement.
        return [self.value_message(name)]

    def _changed(self, result: ParamSetResult) -> None:
        assert result.value is not None and result.previous is not None
        index = self.table.index_of(result.name)
        self._events.append(ParamChanged(result.name, result.value, result.previous, index))


# --- ground side ---------------------------------------------------------------------------


class ParamTimeoutError(RemoteProtocolError):
    """No PARAM_VALUE answered a read or a set after every retry."""


class ParamRefusedError(RemoteProtocolError):
    """The vehicle echoed a value other than the one we set: it refused the set."""

    def __init__(self, name: str, requested: float, held: float, statustext: str | None) -> None:
        self.name = name
        self.requested = requested
        self.held = held
        self.statustext = statustext
        text = f"{name}={_fmt(requested)} refused, vehicle kept {_fmt(held)}"
        super().__init__(f"{text}: {statustext}" if statustext else text)


class ParamFetchIncompleteError(RemoteProtocolError):
    """The full list could not be collected."""

    def __init__(self, missing: tuple[int, ...], count: int | None, detail: str) -> None:
        self.missing = missing
        self.count = count
        super().__init__(detail)


class _Outcome:
    """``ok`` and ``error`` of a client result: it failed exactly when it has a ``reason``
    (for a write: the echo did not match what was set, to float32 precision)."""

    reason: RemoteProtocolError | None

    @property
    def ok(self) -> bool:
        return self.reason is None

    @property
    def error(self) -> str | None:
        return None if self.reason is None else str(self.reason)


@dataclass(frozen=True)
class ParamFetchResult(_Outcome):
    """The outcome of ``start_fetch_all``.

    ``values`` and ``types`` are in index order; on failure they hold what did arrive, and
    ``missing`` the indices that did not (empty when ``count`` is None: nothing arrived).
    ``re_requests`` counts PARAM_REQUEST_READs sent for gaps; ``elapsed`` is in seconds."""

    values: dict[str, float]
    types: dict[str, int]
    count: int | None
    missing: tuple[int, ...]
    re_requests: int
    elapsed: float
    reason: RemoteProtocolError | None = field(default=None, compare=False)


@dataclass(frozen=True)
class ParamReadResult(_Outcome):
    """The outcome of ``start_read``: ``request`` is the name or index asked for."""

    request: str | int
    name: str | None
    value: float | None
    param_type: int | None
    index: int | None
    attempts: int
    reason: RemoteProtocolError | None = field(default=None, compare=False)


@dataclass(frozen=True)
class ParamWriteResult(_Outcome):
    """The outcome of ``start_set``: ``value`` is what the vehicle echoed (None: no echo)."""

    name: str
    requested: float
    value: float | None
    statustext: str | None
    attempts: int
    reason: RemoteProtocolError | None = field(default=None, compare=False)


ParamResult = ParamFetchResult | ParamReadResult | ParamWriteResult


class _Phase(enum.Enum):
    LISTING = "waiting for the first PARAM_VALUE"
    STREAMING = "receiving the list"
    GAP_FILL = "re-requesting missing indices"
    DONE = "done"


class _FetchEvent(enum.Enum):
    VALUE = "a PARAM_VALUE arrived"
    COMPLETE = "every index is in"
    LIST_TIMEOUT_RESEND = "no answer, retries left"
    LIST_TIMEOUT_GIVE_UP = "no answer, no retries left"
    QUIET = "the stream went quiet with gaps"
    STALLED = "too many requests unanswered in a row, or every gap out of tries"


# A fetch's phases. Both wire events (VALUE, COMPLETE) are listed in every phase before DONE;
# the rest are our own timers. After DONE there is no fetch: a PARAM_VALUE then only updates
# ``values``.
_FETCH_TRANSITIONS: TransitionTable[_Phase, _FetchEvent, _Phase] = TransitionTable(
    "parameter fetch", {
        _Phase.LISTING: {
            _FetchEvent.VALUE: _Phase.STREAMING,
            _FetchEvent.COMPLETE: _Phase.DONE,
            _FetchEvent.LIST_TIMEOUT_RESEND: _Phase.LISTING,
            _FetchEvent.LIST_TIMEOUT_GIVE_UP: _Phase.DONE,
        },
        _Phase.STREAMING: {
            _FetchEvent.VALUE: _Phase.STREAMING,
            _FetchEvent.COMPLETE: _Phase.DONE,
            _FetchEvent.QUIET: _Phase.GAP_FILL,
        },
        _Phase.GAP_FILL: {
            _FetchEvent.VALUE: _Phase.GAP_FILL,
            _FetchEvent.COMPLETE: _Phase.DONE,
            _FetchEvent.STALLED: _Phase.DONE,
        },
    })
_FETCH_WIRE_EVENTS = (_FetchEvent.VALUE, _FetchEvent.COMPLETE)


@dataclass
class _Fetch:
    started: float
    deadline: float  # LISTING: resend; STREAMING: quiet
    phase: _Phase = _Phase.LISTING
    list_attempts: int = 1
    count: int | None = None
    got: dict[int, tuple[str, float, int]] = field(default_factory=dict)  # index -> entry
    queue: deque[int] = field(default_factory=deque)
    outstanding: dict[int, float] = field(default_factory=dict)  # index -> its deadline
    tries: dict[int, int] = field(default_factory=dict)
    re_requests: int = 0
    unanswered_run: int = 0  # gap requests in a row that timed out

    def step(self, event: _FetchEvent) -> None:
        self.phase = _FETCH_TRANSITIONS.lookup(self.phase, event)

    def missing(self) -> list[int]:
        if self.count is None:
            return []
        return [i for i in range(self.count) if i not in self.got]


@dataclass
class _Single:
    """A read or a set awaiting its PARAM_VALUE."""

    message: mavlink.MAVLink_message
    deadline: float
    attempts: int = 1
    requested: float = 0.0  # sets only
    texts: StatusTextWatch = field(default_factory=StatusTextWatch)


class ParamClient:
    """Reads and writes ``target``'s parameters over a lossy link.

    ``(system, component)`` is our own address. PARAM_VALUE carries no target, so unlike
    COMMAND_ACK it cannot be filtered on it: replies are recognised by their source. One fetch
    at a time; one read per name or index and one set per name at a time (LocalProtocolError
    otherwise). Every PARAM_VALUE from the target, solicited or not, updates ``values`` and
    ``types``.

    A set is verified by its echo: the vehicle answers PARAM_VALUE with the value it now holds,
    and a mismatch (to float32 precision) is a refusal, explained by the vehicle's STATUSTEXT
    when one came. Caveat, as in every ground station: a PARAM_VALUE for the same name still
    in flight from an earlier list can be taken for the echo; don't set while fetching.

    Timing: see the module docstring.
    """

    def __init__(
        self,
        system: int,
        component: int,
        target: Peer,
        *,
        timeout: AdaptiveTimeout | float | None = None,
        retries: int = DEFAULT_RETRIES,
        quiet_timeout: float | None = None,
        stall_requests: int | None = None,
        window: int = 10,
        max_rounds: int = 20,
    ) -> None:
        if not (1 <= system <= 255 and 0 <= component <= 255):
            raise LocalProtocolError(f"bad client address {system}/{component}")
        if not (1 <= target.system <= 255 and 0 <= target.component <= 255):
            raise LocalProtocolError(f"parameters need one target system, got {target}")
        if retries < 0 or window < 1 or max_rounds < 1:
            raise LocalProtocolError("need retries >= 0, window >= 1, max_rounds >= 1")
        if quiet_timeout is not None and not (math.isfinite(quiet_timeout) and quiet_timeout > 0):
            raise LocalProtocolError(f"quiet_timeout must be > 0 s, got {quiet_timeout}")
        if stall_requests is not None and stall_requests < 1:
            raise LocalProtocolError(f"stall_requests must be >= 1, got {stall_requests}")
        self.system = system
        self.component = component
        self.target = target
        if isinstance(timeout, AdaptiveTimeout):
            self.timeout = timeout
        elif timeout is None:
            self.timeout = AdaptiveTimeout()
        else:
            self.timeout = AdaptiveTimeout(
                timeout, minimum=min(timeout, MIN_TIMEOUT_S), maximum=max(timeout, MAX_TIMEOUT_S)
            )
        self.retries = retries
        self._quiet_timeout = quiet_timeout
        self.stall_requests = 3 * window if stall_requests is None else stall_requests
        self.window = window
        self.max_rounds = max_rounds
        self.values: dict[str, float] = {}
        self.types: dict[str, int] = {}
        self.count: int | None = None
        # PX4-style integer encoding (see ``from_wire``); the ground station sets it from the
        # vehicle's HEARTBEAT (autopilot type) or AUTOPILOT_VERSION capabilities.
        self.bytewise = False
        self._fetch: _Fetch | None = None
        self._reads: dict[str | int, _Single] = {}
        self._writes: dict[str, _Single] = {}
        self._results: list[ParamResult] = []

    # -- timing --

    @property
    def quiet_timeout(self) -> float:
        """Silence (s) that ends a list stream."""
        return self.timeout.value if self._quiet_timeout is None else self._quiet_timeout

    def set_round_trip(self, rtt: float) -> float:
        """Feed a measured link round trip (s); returns the new request timeout (s)."""
        return self.timeout.observe(rtt)

    # -- starting --

    def start_fetch_all(self, now: float) -> list[mavlink.MAVLink_message]:
        """Ask for the whole list; the result comes as a ``ParamFetchResult``."""
        if self._fetch is not None:
            raise LocalProtocolError("a parameter fetch is already running")
        self._fetch = _Fetch(started=now, deadline=now + self.timeout.value)
        return [self._list_request()]

    def start_read(self, name_or_index: str | int, now: float) -> list[mavlink.MAVLink_message]:
        """Read one parameter by name, or by index when given an int."""
        if name_or_index in self._reads:
            raise LocalProtocolError(f"a read of {name_or_index!r} is already running")
        tgt = self.target
        if isinstance(name_or_index, bool) or not isinstance(name_or_index, str | int):
            raise LocalProtocolError(f"read by name or index, got {name_or_index!r}")
        if isinstance(name_or_index, int):
            if not 0 <= name_or_index <= MAX_PARAMS:
                raise LocalProtocolError(f"index must be 0-{MAX_PARAMS}, got {name_or_index}")
            msg = mavlink.MAVLink_param_request_read_message(
                tgt.system, tgt.component, b"", name_or_index
            )
        else:
            msg = mavlink.MAVLink_param_request_read_message(
                tgt.system, tgt.component, encode_param_id(name_or_index), -1
            )
        self._reads[name_or_index] = _Single(msg, now + self.timeout.value)
        return [msg]

    def start_set(
        self, name: str, value: float, now: float, *, param_type: int | None = None
    ) -> list[mavlink.MAVLink_message]:
        """Set ``name`` to ``value`` and verify the echo.

        ``param_type`` defaults to the type last seen for ``name``, else REAL32. NaN and inf
        can be sent (the vehicle will refuse them); a finite value beyond float32 cannot."""
        if name in self._writes:
            raise LocalProtocolError(f"a set of {name} is already running")
        value = float(value)
        if not fits_f32(value):
            raise LocalProtocolError(f"{name}: {value} does not fit a float32")
        ptype = self.types.get(name, REAL32) if param_type is None else param_type
        if not 1 <= ptype <= 10:
            raise LocalProtocolError(f"{name}: bad MAV_PARAM_TYPE {ptype}")
        tgt = self.target
        msg = mavlink.MAVLink_param_set_message(
            tgt.system, tgt.component, encode_param_id(name),
            to_wire(value, ptype, self.bytewise), ptype
        )
        self._writes[name] = _Single(msg, now + self.timeout.value, requested=value)
        return [msg]

    # -- running --

    def receive(self, msg: mavlink.MAVLink_message, now: float) -> list[mavlink.MAVLink_message]:
        """Take PARAM_VALUE and STATUSTEXT from the target; returns gap re-requests, if any."""
        kind = msg.get_type()
        if kind not in ("PARAM_VALUE", "STATUSTEXT") or not self._from_target(msg):
            return []
        if kind == "STATUSTEXT":
            for op in (*self._reads.values(), *self._writes.values()):
                op.texts.add(msg)
            return []
        name = decode_param_id(msg.param_id)
        ptype, count, index = msg.param_type, msg.param_count, None
        value = from_wire(float(msg.param_value), ptype, self.bytewise)
        self.values[name] = value
        self.types[name] = ptype
        self.count = count
        if msg.param_index != _INDEX_NONE and msg.param_index < count:
            index = msg.param_index
        out: list[mavlink.MAVLink_message] = []
        if self._fetch is not None:
            out += self._fetch_value(name, value, ptype, count, index, now)
        self._match_read(name, value, ptype, index)
        self._match_write(name, value)
        return out

    def tick(self, now: float) -> list[mavlink.MAVLink_message]:
        """Resends and gap re-requests that fell due; gives up where retries ran out."""
        out: list[mavlink.MAVLink_message] = []
        if self._fetch is not None:
            out += self._fetch_tick(now)
        # A read or a set is idempotent: a resend is the same message again.
        for key, op in list(self._reads.items()):
            if now < op.deadline:
                continue
            if op.attempts <= self.retries:
                out.append(self._resend(op, now))
            else:
                self._read_timeout(key, op)
        for name, op in list(self._writes.items()):
            if now < op.deadline:
                continue
            if op.attempts <= self.retries:
                out.append(self._resend(op, now))
            else:
                self._write_timeout(name, op)
        return out

    def take_events(self) -> list[ParamResult]:
        """Results finished since the last call, oldest first."""
        out, self._results = self._results, []
        return out

    @property
    def fetching(self) -> bool:
        return self._fetch is not None

    def fetch_progress(self) -> tuple[int, int | None]:
        """(received, count) of the running fetch; count None until the first value."""
        f = self._fetch
        return (0, None) if f is None else (len(f.got), f.count)

    def next_deadline(self) -> float | None:
        """When ``tick`` next has work (s)."""
        times = [op.deadline for op in (*self._reads.values(), *self._writes.values())]
        f = self._fetch
        if f is not None:
            if f.phase in (_Phase.LISTING, _Phase.STREAMING):
                times.append(f.deadline)
            times += f.outstanding.values()
        return min(times, default=None)

    # -- fetch internals --

    def _list_request(self) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_param_request_list_message(self.target.system, self.target.component)

    def _fetch_value(
        self, name: str, value: float, ptype: int, count: int, index: int | None, now: float
    ) -> list[mavlink.MAVLink_message]:
        f = self._fetch
        assert f is not None
        if f.count != count:
            # First value, or the vehicle's table changed size: adopt the new count.
            f.count = count
            for i in [i for i in f.got if i >= count]:
                del f.got[i]
        if index is None:  # an echo without an index: place it by name if we know it
            index = next((i for i, e in f.got.items() if e[0] == name), None)
            if index is None:
                return []
        if index not in f.got:
            f.unanswered_run = 0
        f.got[index] = (name, value, ptype)
        f.outstanding.pop(index, None)
        if len(f.got) >= count:
            f.step(_FetchEvent.COMPLETE)
            self._finish_fetch(now, None)
            return []
        f.step(_FetchEvent.VALUE)
        if f.phase is _Phase.STREAMING:
            f.deadline = now + self.quiet_timeout
            return []
        return self._fill_window(now)  # GAP_FILL: an answer frees a slot

    def _fetch_tick(self, now: float) -> list[mavlink.MAVLink_message]:
        f = self._fetch
        assert f is not None
        if f.phase is _Phase.LISTING:
            if now < f.deadline:
                return []
            if f.list_attempts <= self.retries:
                f.step(_FetchEvent.LIST_TIMEOUT_RESEND)
                f.list_attempts += 1
                f.deadline = now + self.timeout.value
                return [self._list_request()]
            f.step(_FetchEvent.LIST_TIMEOUT_GIVE_UP)
            self._finish_fetch(
                now,
                ParamFetchIncompleteError(
                    (),
                    None,
                    f"no PARAM_VALUE answered PARAM_REQUEST_LIST after {f.list_attempts} "
                    f"attempts over {now - f.started:.1f} s",
                ),
            )
            return []
        if f.phase is _Phase.STREAMING:
            if now < f.deadline:
                return []
            f.step(_FetchEvent.QUIET)
            f.queue = deque(f.missing())
            return self._fill_window(now)
        # GAP_FILL: expired requests go back in the queue while they have tries left.
        for index, deadline in list(f.outstanding.items()):
            if now >= deadline:
                del f.outstanding[index]
                f.unanswered_run += 1
                if f.tries.get(index, 0) < self.max_rounds:
                    f.queue.append(index)
        if f.unanswered_run >= self.stall_requests:
            f.step(_FetchEvent.STALLED)
            self._fail_incomplete(now, f"{f.unanswered_run} requests in a row went unanswered")
            return []
        out = self._fill_window(now)
        if not f.outstanding and not f.queue:
            f.step(_FetchEvent.STALLED)
            self._fail_incomplete(now, f"each was requested {self.max_rounds} times")
        return out

    def _fill_window(self, now: float) -> list[mavlink.MAVLink_message]:
        f = self._fetch
        assert f is not None
        out: list[mavlink.MAVLink_message] = []
        tgt = self.target
        while f.queue and len(f.outstanding) < self.window:
            index = f.queue.popleft()
            if index in f.got or index in f.outstanding:
                continue
            f.tries[index] = f.tries.get(index, 0) + 1
            f.outstanding[index] = now + self.timeout.value
            f.re_requests += 1
            out.append(
                mavlink.MAVLink_param_request_read_message(tgt.system, tgt.component, b"", index)
            )
        return out

    def _fail_incomplete(self, now: float, why: str) -> None:
        f = self._fetch
        assert f is not None
        missing = tuple(f.missing())
        shown = ", ".join(str(i) for i in missing[:10]) + (", ..." if len(missing) > 10 else "")
        detail = (
            f"parameter list incomplete: {len(missing)} of {f.count} missing "
            f"(indices {shown}); {why}"
        )
        self._finish_fetch(now, ParamFetchIncompleteError(missing, f.count, detail))

    def _finish_fetch(self, now: float, reason: RemoteProtocolError | None) -> None:
        f = self._fetch
        assert f is not None
        ordered = [f.got[i] for i in sorted(f.got)]
        self._results.append(
            ParamFetchResult(
                values={n: v for n, v, _ in ordered},
                types={n: t for n, _, t in ordered},
                count=f.count,
                missing=tuple(f.missing()),
                re_requests=f.re_requests,
                elapsed=now - f.started,
                reason=reason,
            )
        )
        self._fetch = None

    # -- read / set internals --

    def _match_read(self, name: str, value: float, ptype: int, index: int | None) -> None:
        for key in (name, index):
            if key is None:
                continue
            op = self._reads.pop(key, None)
            if op is not None:
                self._results.append(ParamReadResult(key, name, value, ptype, index, op.attempts))

    def _match_write(self, name: str, value: float) -> None:
        op = self._writes.pop(name, None)
        if op is None:
            return
        reason: RemoteProtocolError | None = None
        if not same_f32(value, op.requested):
            reason = ParamRefusedError(name, op.requested, value, op.texts.reason)
        self._results.append(
            ParamWriteResult(name, op.requested, value, op.texts.reason, op.attempts, reason)
        )

    def _resend(self, op: _Single, now: float) -> mavlink.MAVLink_message:
        op.attempts += 1
        op.deadline = now + self.timeout.value
        return op.message

    def _read_timeout(self, key: str | int, op: _Single) -> None:
        del self._reads[key]
        what = f"index {key}" if isinstance(key, int) else key
        said = op.texts.reason
        text = f"no PARAM_VALUE for {what} after {op.attempts} attempts"
        reason = ParamTimeoutError(f"{text} (vehicle said: {said})" if said else text)
        self._results.append(ParamReadResult(key, None, None, None, None, op.attempts, reason))

    def _write_timeout(self, name: str, op: _Single) -> None:
        del self._writes[name]
        said = op.texts.reason
        text = f"{name}={_fmt(op.requested)}: no PARAM_VALUE echo after {op.attempts} attempts"
        reason = ParamTimeoutError(f"{text} (vehicle said: {said})" if said else text)
        self._results.append(ParamWriteResult(name, op.requested, None, said, op.attempts, reason))

    def _from_target(self, msg: mavlink.MAVLink_message) -> bool:
        if msg.get_srcSystem() != self.target.system:
            return False
        return self.target.component == 0 or msg.get_srcComponent() == self.target.component
