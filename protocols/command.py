"""The MAVLink command protocol, sans-IO: COMMAND_LONG / COMMAND_INT answered by COMMAND_ACK.

Two cores, one per side, in the style of h11:

- ``CommandServer`` (vehicle): decodes and normalises each command addressed to us into a
  ``CommandRequest``, asks the vehicle's handler for a ``CommandOutcome``, and answers a
  ``COMMAND_ACK`` addressed to the requester (MAVSDK drops replies addressed to anyone else),
  preceded by a ``STATUSTEXT`` when the outcome gives a reason. Resends are recognised and
  answered from a cache so the handler never runs twice for one command (arming twice is
  harmless, a second takeoff or a second "start mission" is not).
- ``CommandClient`` (ground): sends a command, resends on silence with ``confirmation``
  incremented, waits longer while the vehicle reports ``MAV_RESULT_IN_PROGRESS``, and turns the
  final ACK, with the vehicle's ``STATUSTEXT`` explanation, into a ``CommandResult``.

Neither core reads a clock or touches a socket: every entry point takes ``now`` (seconds, any
monotonic origin, supplied by the caller) and returns the pymavlink messages to send. Who sends
them (our system and component ids) is the encoder's business, in the adapter.

Timeouts (``AdaptiveTimeout``): until a round trip has been measured the client waits 1.5 s for
an ACK, then resends, 3 times (4 attempts, 6 s in all). The peers bracket that choice: MAVSDK
waits 0.5 s, which is right on a cable but fires spurious resends on our 40 MHz aquatic radio,
whose narrow channel and retries give round trips of several hundred milliseconds; QGC waits
3 s, which makes every lost frame on a healthy link cost 3 s. 1.5 s is also the mission
protocol's default in the spec, so one number governs both protocols until ``set_round_trip``
reports a measurement; from then on the timeout follows RFC 6298 (smoothed RTT plus four
deviations) plus a margin for the vehicle's loop, clamped to [0.25 s, 3 s]: never more
patient than QGC, never so eager that a cable's sub-millisecond RTT gives a timeout shorter
than one vehicle scheduling slip.
"""

from __future__ import annotations

import enum
import logging
import math
import struct
import unicodedata
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from protocols.base import LocalProtocolError, Peer, RemoteProtocolError, mavlink
from protocols.state import TransitionTable

__all__ = [
    "DEFAULT_RETRIES",
    "DEFAULT_TIMEOUT_S",
    "PROGRESS_TIMEOUT_S",
    "REPEAT_WINDOW_S",
    "STATUSTEXT_LEN",
    "AdaptiveTimeout",
    "CommandClient",
    "CommandOutcome",
    "CommandRefusedError",
    "CommandRequest",
    "CommandResult",
    "CommandServer",
    "CommandTimeoutError",
    "StatusTextWatch",
    "clean_statustext",
    "mav_cmd_name",
    "mav_result_name",
    "statustext_message",
    "statustext_of",
]

log = logging.getLogger(__name__)

DEFAULT_TIMEOUT_S = 1.5
"""ACK timeout before any round trip is known (s); see the module docstring for why."""
MIN_TIMEOUT_S = 0.25
"""Floor of the adaptive timeout (s): one vehicle loop hiccup must not trigger a resend."""
MAX_TIMEOUT_S = 3.0
"""Ceiling of the adaptive timeout (s): QGroundControl's fixed value, the most patient peer."""
DEFAULT_RETRIES = 3
"""Resends after the first attempt (QGC and MAVSDK both use 3)."""
PROGRESS_TIMEOUT_S = 10.0
"""How long the client waits after the latest IN_PROGRESS ACK for another ACK (s)."""
REPEAT_WINDOW_S = 3.0
"""How long after its latest ACK the server recognises a resend of a finished command (s).

It must cover the client's whole retry span between two attempts (one timeout, at most 3 s);
longer would risk treating a deliberate second command as a resend."""

MAX_SERVED = 256
"""How many (sender, command) answers the server remembers for resends. Bounded, and expired
oldest first: a flood of commands from made-up senders must cost neither memory nor a scan of
every entry per command (which once slowed a flooded vehicle to a crawl)."""

STATUSTEXT_LEN = 50
"""STATUSTEXT.text is char[50]: NUL-terminated only when shorter."""

_FLT_MAX = 3.4028234663852886e38
_INT32 = (-(2**31), 2**31 - 1)

# MAV_RESULT values this pymavlink may lack in its enum table (CANCELLED is absent from some
# dialect builds, and value 9 is ENUM_END in older ones).
_RESULT_FALLBACK_NAMES = {
    6: "MAV_RESULT_CANCELLED",
    9: "MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME",
}
_FINAL_RESULTS = frozenset({0, 1, 2, 3, 4, 6, 7, 8, 9})
_KNOWN_RESULTS = _FINAL_RESULTS | {mavlink.MAV_RESULT_IN_PROGRESS}

# What the error string says for each refusal.
_RESULT_VERBS = {
    1: "temporarily rejected",
    2: "denied",
    3: "unsupported",
    4: "failed",
    6: "cancelled",
    7: "refused: send it as COMMAND_LONG",
    8: "refused: send it as COMMAND_INT",
    9: "refused: unsupported frame",
}

# Frames whose COMMAND_INT x/y are degrees * 1e7; other frames carry metres * 1e4.
_GLOBAL_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)


# --- names and STATUSTEXT helpers (shared with the parameter protocol) ---------------------


def mav_result_name(result: int) -> str:
    """``MAV_RESULT_DENIED`` for 2; a readable fallback for values the dialect does not know."""
    entry = mavlink.enums["MAV_RESULT"].get(result)
    if result in _RESULT_FALLBACK_NAMES:
        return _RESULT_FALLBACK_NAMES[result]
    if entry is not None and not entry.name.endswith("ENUM_END"):
        return str(entry.name)
    return f"MAV_RESULT_{result}"


def mav_cmd_name(command: int) -> str:
    """``MAV_CMD_COMPONENT_ARM_DISARM`` for 400; ``MAV_CMD_31999`` for an unknown id."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    if entry is not None and not entry.name.endswith("ENUM_END"):
        return str(entry.name)
    return f"MAV_CMD_{command}"


def clean_statustext(text: str, limit: int = STATUSTEXT_LEN) -> str:
    """``text`` made fit for STATUSTEXT: printable ASCII, at most ``limit`` characters.

    pymavlink decodes char fields as ASCII with replacement, so UTF-8 would arrive mangled:
    accents are dropped to their base letter and anything else becomes '?'. A text too long is
    cut at a word boundary when one is near the end and marked with '...', so a reader never
    sees half a word presented as the whole message.
    """
    chars: list[str] = []
    for ch in unicodedata.normalize("NFKD", text):
        if unicodedata.combining(ch):
            continue
        if ch.isspace():
            ch = " "
        elif not (" " <= ch <= "~"):
            ch = "?"
        chars.append(ch)
    flat = " ".join("".join(chars).split())
    if len(flat) <= limit:
        return flat
    cut = flat[: limit - 3]
    space = cut.rfind(" ")
    # Unless the cut already falls between words, back up to a word boundary near the end.
    if flat[limit - 3] != " " and space >= (limit * 2) // 3:
        cut = cut[:space]
    return cut.rstrip(" ,;:-") + "..."


def statustext_message(text: str, severity: int) -> mavlink.MAVLink_statustext_message:
    """A single-chunk STATUSTEXT (``id`` 0) carrying ``text`` cleaned to 50 ASCII characters."""
    return mavlink.MAVLink_statustext_message(severity, clean_statustext(text).encode("ascii"))


def statustext_chunks(text: str, severity: int, text_id: int
                      ) -> list[mavlink.MAVLink_statustext_message]:
    """``text`` as MAVLink 2 STATUSTEXT chunks (``id`` ``text_id``, 1..65535; ``chunk_seq``
    0, 1, ...), so a reason longer than 50 characters arrives whole; a text that fits is one
    message with ``id`` 0, as ``statustext_message`` sends it."""
    clean = clean_statustext(text, limit=STATUSTEXT_LEN * 20)
    if len(clean) <= STATUSTEXT_LEN:
        return [statustext_message(clean, severity)]
    parts = [clean[i:i + STATUSTEXT_LEN] for i in range(0, len(clean), STATUSTEXT_LEN)]
    return [mavlink.MAVLink_statustext_message(severity, part.encode("ascii"), text_id, seq)
            for seq, part in enumerate(parts)]


def statustext_of(msg: mavlink.MAVLink_message) -> str:
    """The text of a received STATUSTEXT, whether this pymavlink gives ``str`` or ``bytes``."""
    raw = msg.text
    if isinstance(raw, bytes | bytearray):
        raw = bytes(raw).split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


class StatusTextWatch:
    """The vehicle's STATUSTEXTs seen while an operation runs, to explain its result.

    The explanation is the latest text of severity WARNING or worse, or failing that the latest
    text of any severity: a routine INFO line arriving between a refusal's warning and its ACK
    must not hide the warning. Multi-chunk texts (MAVLink 2 ``id`` != 0) are joined as their
    chunks arrive, so a lost final chunk still leaves the text so far.
    """

    __slots__ = ("_chunks", "_latest", "_latest_warning")

    def __init__(self) -> None:
        self._latest: str | None = None
        self._latest_warning: str | None = None
        self._chunks: dict[int, tuple[int, str]] = {}  # id -> (next chunk_seq, text so far)

    def add(self, msg: mavlink.MAVLink_message) -> None:
        """Record a STATUSTEXT (the caller has checked it came from the vehicle)."""
        text = statustext_of(msg)
        text_id = getattr(msg, "id", 0) or 0
        if text_id:
            seq = getattr(msg, "chunk_seq", 0) or 0
            expected, sofar = self._chunks.get(text_id, (0, ""))
            if seq == 0:
                sofar = text
            elif seq == expected:
                sofar += text
            else:  # a gap: keep what we have rather than splice unrelated pieces
                return
            self._chunks[text_id] = (seq + 1, sofar)
            if len(self._chunks) > 8:  # bounded: forget the oldest message ids
                self._chunks.pop(next(iter(self._chunks)))
            text = sofar
        self._latest = text
        if msg.severity <= mavlink.MAV_SEVERITY_WARNING:
            self._latest_warning = text

    @property
    def reason(self) -> str | None:
        """The text that best explains the outcome, or None if the vehicle said nothing."""
        return self._latest_warning if self._latest_warning is not None else self._latest


class AdaptiveTimeout:
    """A retransmission timeout (s) that follows measured round trips, after RFC 6298.

    Before any sample the timeout is ``initial``. Each ``observe(rtt)`` updates the smoothed
    round trip and its deviation (gains 1/8 and 1/4); the timeout is then
    ``srtt + 4·rttvar + margin`` clamped to [``minimum``, ``maximum``]. ``margin`` (s) stands for
    the vehicle's processing time, which the link-level RTT does not include.
    """

    def __init__(
        self,
        initial: float = DEFAULT_TIMEOUT_S,
        *,
        minimum: float = MIN_TIMEOUT_S,
        maximum: float = MAX_TIMEOUT_S,
        margin: float = 0.1,
    ) -> None:
        if not (0.0 < minimum <= maximum and math.isfinite(maximum)):
            raise LocalProtocolError(
                f"timeout bounds must be 0 < min <= max, got {minimum}, {maximum}"
            )
        if not (math.isfinite(initial) and initial > 0.0):
            raise LocalProtocolError(f"initial timeout must be a positive number, got {initial}")
        if not (math.isfinite(margin) and margin >= 0.0):
            raise LocalProtocolError(f"timeout margin must be >= 0, got {margin}")
        self.minimum = minimum
        self.maximum = maximum
        self.margin = margin
        self._value = initial
        self._srtt: float | None = None
        self._rttvar = 0.0

    @property
    def value(self) -> float:
        """The current timeout (s)."""
        return self._value

    @property
    def smoothed_rtt(self) -> float | None:
        """The smoothed round trip (s), or None before the first sample."""
        return self._srtt

    def observe(self, rtt: float) -> float:
        """Take one round-trip sample (s) and return the new timeout (s)."""
        if not (math.isfinite(rtt) and rtt >= 0.0):
            raise LocalProtocolError(f"round trip must be a finite time >= 0 s, got {rtt}")
        if self._srtt is None:
            self._srtt, self._rttvar = rtt, rtt / 2.0
        else:
            self._rttvar = 0.75 * self._rttvar + 0.25 * abs(self._srtt - rtt)
            self._srtt = 0.875 * self._srtt + 0.125 * rtt
        raw = self._srtt + 4.0 * self._rttvar + self.margin
        self._value = min(self.maximum, max(self.minimum, raw))
        return self._value


# --- requests and outcomes ---------------------------------------------------------------


@dataclass(frozen=True)
class CommandRequest:
    """A command as the vehicle's handler sees it, whichever message carried it.

    ``params`` are params 1-7 as floats. For COMMAND_INT, params 5 and 6 are the wire's
    integers ``x`` and ``y`` as floats (exact: an int32 fits a double) and param 7 is ``z``;
    ``x``, ``y`` and ``frame`` are also given as such (None for COMMAND_LONG, whose frame is
    implied by the command). ``position()`` gives params 5 and 6 unscaled for both forms.
    ``confirmation`` is 0 for COMMAND_INT, which has no such field.
    """

    command: int
    params: tuple[float, float, float, float, float, float, float]
    sender: Peer
    target: Peer
    confirmation: int = 0
    is_int: bool = False
    frame: int | None = None
    x: int | None = None
    y: int | None = None
    current: int = 0
    autocontinue: int = 0

    @classmethod
    def from_message(cls, msg: mavlink.MAVLink_message) -> CommandRequest:
        """Normalise a received COMMAND_LONG or COMMAND_INT."""
        sender = Peer.of(msg)
        target = Peer(msg.target_system, msg.target_component)
        if msg.get_type() == "COMMAND_INT":
            params = (
                float(msg.param1),
                float(msg.param2),
                float(msg.param3),
                float(msg.param4),
                float(msg.x),
                float(msg.y),
                float(msg.z),
            )
            return cls(
                command=msg.command,
                params=params,
                sender=sender,
                target=target,
                is_int=True,
                frame=msg.frame,
                x=msg.x,
                y=msg.y,
                current=msg.current,
                autocontinue=msg.autocontinue,
            )
        params = (
            float(msg.param1),
            float(msg.param2),
            float(msg.param3),
            float(msg.param4),
            float(msg.param5),
            float(msg.param6),
            float(msg.param7),
        )
        return cls(
            command=msg.command,
            params=params,
            sender=sender,
            target=target,
            confirmation=msg.confirmation,
        )

    @property
    def name(self) -> str:
        """The command's MAV_CMD name."""
        return mav_cmd_name(self.command)

    def param(self, n: int) -> float:
        """Param ``n`` counted from 1, as in the MAV_CMD tables."""
        if not 1 <= n <= 7:
            raise LocalProtocolError(f"command params are numbered 1-7, not {n}")
        return self.params[n - 1]

    def position(self) -> tuple[float, float]:
        """Params 5 and 6 unscaled: degrees (global frames) or metres (local frames).

        COMMAND_LONG carries them as floats already; COMMAND_INT as degrees·1e7 in global
        frames and metres·1e4 in local ones.
        """
        if not self.is_int:
            return self.params[4], self.params[5]
        scale = 1e7 if self.frame in _GLOBAL_FRAMES else 1e4
        return (self.x or 0) / scale, (self.y or 0) / scale

    def key(self) -> tuple[object, ...]:
        """What makes two receptions the same command: bit-exact params (so NaN equals NaN)."""
        if self.is_int:
            floats = struct.pack("<5f", *self.params[:4], self.params[6])
            return (True, self.command, self.frame, self.x, self.y, floats)
        return (False, self.command, struct.pack("<7f", *self.params))


@dataclass(frozen=True)
class CommandOutcome:
    """The vehicle's verdict on one command.

    ``result`` is a MAV_RESULT. ``progress`` (percent 0-100, or 255 for unknown) goes with
    IN_PROGRESS. ``reason``, when given, is sent as a STATUSTEXT before the ACK (WARNING for a
    refusal, INFO otherwise), so ground stations show why. ``result_param2`` is the ACK's
    command-specific detail field.
    """

    result: int
    progress: int | None = None
    reason: str | None = None
    result_param2: int = 0

    @classmethod
    def accepted(cls, reason: str | None = None) -> CommandOutcome:
        return cls(mavlink.MAV_RESULT_ACCEPTED, reason=reason)

    @classmethod
    def denied(cls, reason: str | None = None) -> CommandOutcome:
        return cls(mavlink.MAV_RESULT_DENIED, reason=reason)

    @classmethod
    def temporarily_rejected(cls, reason: str | None = None) -> CommandOutcome:
        return cls(mavlink.MAV_RESULT_TEMPORARILY_REJECTED, reason=reason)

    @classmethod
    def unsupported(cls, reason: str | None = None) -> CommandOutcome:
        return cls(mavlink.MAV_RESULT_UNSUPPORTED, reason=reason)

    @classmethod
    def failed(cls, reason: str | None = None) -> CommandOutcome:
        return cls(mavlink.MAV_RESULT_FAILED, reason=reason)

    @classmethod
    def in_progress(cls, progress: int = 0, reason: str | None = None) -> CommandOutcome:
        return cls(mavlink.MAV_RESULT_IN_PROGRESS, progress=progress, reason=reason)


def _severity_for(result: int) -> int:
    # A refusal is something the operator must act on; an accepted command's remark is news.
    if result in (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS):
        return int(mavlink.MAV_SEVERITY_INFO)
    return int(mavlink.MAV_SEVERITY_WARNING)


def _sane_outcome(outcome: object) -> CommandOutcome | None:
    """The outcome if it can be put on the wire as given, else None (a handler bug)."""
    if not isinstance(outcome, CommandOutcome):
        return None
    if not isinstance(outcome.result, int) or outcome.result not in _KNOWN_RESULTS:
        return None
    if outcome.progress is not None and not (
        isinstance(outcome.progress, int)
        and (0 <= outcome.progress <= 100 or outcome.progress == 255)
    ):
        return None
    if (
        not isinstance(outcome.result_param2, int)
        or not _INT32[0] <= outcome.result_param2 <= _INT32[1]
    ):
        return None
    if outcome.reason is not None and not isinstance(outcome.reason, str):
        return None
    return outcome


# --- vehicle side --------------------------------------------------------------------------


CommandHandler = Callable[[CommandRequest], CommandOutcome]


@dataclass
class _Served:
    """The server's memory of one (sender, command id): what it last answered, and when."""

    request: CommandRequest
    key: tuple[object, ...]
    outcome: CommandOutcome
    answered_at: float  # s, when the latest ACK for it went out


_RunKey = tuple[Peer, int, tuple[object, ...]]  # sender, command id, CommandRequest.key()


def _run_key(request: CommandRequest) -> _RunKey:
    return (request.sender, request.command, request.key())


class CommandServer:
    """Answers COMMAND_LONG / COMMAND_INT addressed to ``(system, component)``.

    The handler decides every command (including unknown ids and NaN parameters: semantic
    checks are the vehicle's); the server guarantees an answer, addressed to the requester, and
    never raises out of ``receive``. A handler that raises, or returns something that is not a
    well-formed ``CommandOutcome``, yields MAV_RESULT_FAILED with reason "internal error".

    Resends: a COMMAND_LONG with ``confirmation`` > 0 whose sender, command and parameters
    match the latest one from that sender, received within ``repeat_window`` s of our latest
    ACK for it (or while it is still running), is a resend: the cached ACK (and reason) is sent
    again and the handler is not called. COMMAND_INT has no confirmation field, so only an
    identical COMMAND_INT arriving while the first is still running counts as a resend; after
    completion it runs anew (positional commands, the ones sent as COMMAND_INT, are safe to
    repeat, and a stale refusal must not be replayed after the operator fixed its cause).
    Anything else, including confirmation 0, goes to the handler; for a running command that
    is the spec's "update", which the handler may honour or refuse.
    """

    def __init__(
        self,
        system: int,
        component: int,
        handler: CommandHandler,
        *,
        repeat_window: float = REPEAT_WINDOW_S,
    ) -> None:
        if not (1 <= system <= 255 and 0 <= component <= 255):
            raise LocalProtocolError(f"bad server address {system}/{component}")
        if not (math.isfinite(repeat_window) and repeat_window >= 0.0):
            raise LocalProtocolError(f"repeat window must be >= 0 s, got {repeat_window}")
        self.system = system
        self.component = component
        self.handler = handler
        self.repeat_window = repeat_window
        # The latest request per (sender, command id), for recognising resends.
        # Oldest answer first (each answer moves its entry to the end): expiry looks only at
        # the front.
        self._served: OrderedDict[tuple[Peer, int], _Served] = OrderedDict()
        # Every request left IN_PROGRESS, including ones a newer request (an update) replaced
        # in _served: the vehicle may still complete them.
        self._running: dict[_RunKey, CommandRequest] = {}
        self.handled = 0  # handler invocations
        self.repeats = 0  # resends answered from the cache
        self.internal_errors = 0  # handler exceptions or malformed outcomes

    # -- entry points --

    def receive(self, msg: mavlink.MAVLink_message, now: float) -> list[mavlink.MAVLink_message]:
        """Handle one received message (others than COMMAND_LONG/INT are ignored)."""
        if msg.get_type() not in ("COMMAND_LONG", "COMMAND_INT"):
            return []
        if msg.target_system not in (0, self.system) or msg.target_component not in (
            0,
            self.component,
        ):
            return []
        self._expire(now)
        request = CommandRequest.from_message(msg)
        slot = (request.sender, request.command)
        served = self._served.get(slot)
        if served is not None and self._is_resend(request, served):
            self.repeats += 1
            served.answered_at = now
            self._served.move_to_end(slot)
            return self._answer(served.request, served.outcome)
        outcome = self._decide(request)
        if outcome.result == mavlink.MAV_RESULT_IN_PROGRESS:
            self._running[_run_key(request)] = request
        self._served[slot] = _Served(request, request.key(), outcome, now)
        self._served.move_to_end(slot)
        while len(self._served) > MAX_SERVED:
            self._served.popitem(last=False)  # the oldest answer: its resend runs anew
        return self._answer(request, outcome)

    def tick(self, now: float) -> list[mavlink.MAVLink_message]:
        """Forget finished commands older than the repeat window. Sends nothing."""
        self._expire(now)
        return []

    def progress(
        self, request: CommandRequest, progress: int, *, now: float, reason: str | None = None
    ) -> list[mavlink.MAVLink_message]:
        """Report a running command's progress (percent 0-100, or 255 for unknown).

        The vehicle should do so more often than the client's progress timeout (10 s)."""
        if _run_key(request) not in self._running:
            raise LocalProtocolError(f"{request.name} from {request.sender} is not running")
        outcome = _sane_outcome(CommandOutcome.in_progress(progress, reason))
        if outcome is None:
            raise LocalProtocolError(f"progress must be 0-100 or 255, got {progress!r}")
        self._update_cache(request, outcome, now)
        return self._answer(request, outcome)

    def complete(
        self,
        request: CommandRequest,
        result: int,
        reason: str | None = None,
        *,
        now: float,
        result_param2: int = 0,
    ) -> list[mavlink.MAVLink_message]:
        """Finish a command the handler left IN_PROGRESS: the final ACK (and reason).

        The final ACK is cached like an immediate one, so a resend after completion gets it
        again. Completing a request that a newer one from the same sender has replaced (an
        update) still sends its ACK but leaves the newer one's cache entry alone.
        """
        if result not in _FINAL_RESULTS:
            raise LocalProtocolError(f"complete() needs a final MAV_RESULT, got {result!r}")
        outcome = _sane_outcome(CommandOutcome(result, reason=reason, result_param2=result_param2))
        if outcome is None:
            raise LocalProtocolError(f"bad completion {result!r}, {reason!r}, {result_param2!r}")
        if self._running.pop(_run_key(request), None) is None:
            raise LocalProtocolError(
                f"{request.name} from {request.sender} is not running (never was, or completed)"
            )
        self._update_cache(request, outcome, now)
        return self._answer(request, outcome)

    @property
    def running(self) -> list[CommandRequest]:
        """Commands the handler left IN_PROGRESS and the vehicle has not completed."""
        return list(self._running.values())

    # -- internals --

    def _is_resend(self, request: CommandRequest, served: _Served) -> bool:
        if served.key != request.key():
            return False
        if request.is_int:
            return _run_key(request) in self._running
        return request.confirmation > 0

    def _decide(self, request: CommandRequest) -> CommandOutcome:
        self.handled += 1
        try:
            outcome = self.handler(request)
        except Exception:
            # The vehicle layer's bug must not take the link down: answer, log, carry on.
            self.internal_errors += 1
            log.exception("command handler raised on %s from %s", request.name, request.sender)
            return CommandOutcome.failed("internal error")
        sane = _sane_outcome(outcome)
        if sane is None:
            self.internal_errors += 1
            log.error("command handler returned %r for %s; answering FAILED", outcome, request.name)
            return CommandOutcome.failed("internal error")
        return sane

    def _answer(
        self, request: CommandRequest, outcome: CommandOutcome
    ) -> list[mavlink.MAVLink_message]:
        out: list[mavlink.MAVLink_message] = []
        if outcome.reason:
            # Before the ACK, so the client already holds the reason when the result lands.
            out.append(statustext_message(outcome.reason, _severity_for(outcome.result)))
        progress = outcome.progress
        if progress is None:
            progress = 255 if outcome.result == mavlink.MAV_RESULT_IN_PROGRESS else 0
        out.append(
            mavlink.MAVLink_command_ack_message(
                command=request.command,
                result=outcome.result,
                progress=progress,
                result_param2=outcome.result_param2,
                target_system=request.sender.system,
                target_component=request.sender.component,
            )
        )
        return out

    def _update_cache(self, request: CommandRequest, outcome: CommandOutcome, now: float) -> None:
        # Only if it is still the latest from that sender: an update's entry stays the update's.
        served = self._served.get((request.sender, request.command))
        if served is not None and served.key == request.key():
            served.outcome, served.answered_at = outcome, now
            self._served.move_to_end((request.sender, request.command))

    def _expire(self, now: float) -> None:
        # From the front (the oldest answers) until one is fresh; a running command's entry
        # is kept (moved behind) since the vehicle may still complete it.
        for _ in range(len(self._served)):
            slot, s = next(iter(self._served.items()))
            if now - s.answered_at <= self.repeat_window:
                return
            if (slot[0], slot[1], s.key) in self._running:
                self._served.move_to_end(slot)
                continue
            del self._served[slot]


# --- ground side ---------------------------------------------------------------------------


class CommandRefusedError(RemoteProtocolError):
    """The vehicle answered with a result other than ACCEPTED."""

    def __init__(self, command: int, result: int, statustext: str | None) -> None:
        self.command = command
        self.result = result
        self.statustext = statustext
        verb = _RESULT_VERBS.get(result, f"answered {mav_result_name(result)}")
        text = f"{mav_cmd_name(command)} {verb}"
        super().__init__(f"{text}: {statustext}" if statustext else text)


class CommandTimeoutError(RemoteProtocolError):
    """No final COMMAND_ACK arrived: after every retry, or after IN_PROGRESS went silent."""

    def __init__(self, command: int, detail: str, statustext: str | None) -> None:
        self.command = command
        self.statustext = statustext
        text = f"{mav_cmd_name(command)}: {detail}"
        super().__init__(f"{text} (vehicle said: {statustext})" if statustext else text)


@dataclass(frozen=True)
class CommandResult:
    """How one command ended, on the ground side.

    ``result`` is the final MAV_RESULT, or None when no final ACK came (``result_name`` is then
    "TIMEOUT"). ``statustext`` is the vehicle's explanation (see ``StatusTextWatch``) received
    between the first send and the end. ``attempts`` counts sends; ``elapsed`` is seconds from
    the first send to the end. ``reason`` is the RemoteProtocolError for anything but ACCEPTED.
    """

    command: int
    result: int | None
    result_name: str
    statustext: str | None
    progress: int | None
    result_param2: int
    attempts: int
    elapsed: float
    reason: RemoteProtocolError | None = field(default=None, compare=False)

    @property
    def command_name(self) -> str:
        return mav_cmd_name(self.command)

    @property
    def ok(self) -> bool:
        """True when the vehicle accepted (and, for a long command, completed) it."""
        return bool(self.result == mavlink.MAV_RESULT_ACCEPTED)

    @property
    def error(self) -> str | None:
        """One clear line for the operator, e.g. "MAV_CMD_COMPONENT_ARM_DISARM denied: ...".

        None when accepted."""
        return None if self.reason is None else str(self.reason)


class _State(enum.Enum):
    AWAITING_ACK = "awaiting ack"  # sent; resend on timeout
    IN_PROGRESS = "in progress"  # the vehicle said it is working; no resends, longer wait
    DONE = "done"


class _Event(enum.Enum):
    ACK_IN_PROGRESS = "ack in progress"
    ACK_FINAL = "ack final"
    TIMEOUT_RESEND = "timeout, retries left"
    TIMEOUT_GIVE_UP = "timeout, no retries left"


# Every legal transition of one in-flight command. DONE is also the state of a command id with
# nothing in flight: an ACK for it (a duplicate, or the late answer to a command we gave up on)
# is listed as an explicit no-op, counted in ``ignored_acks``.
_TRANSITIONS: TransitionTable[_State, _Event, _State] = TransitionTable("command client", {
    _State.AWAITING_ACK: {
        _Event.ACK_IN_PROGRESS: _State.IN_PROGRESS,
        _Event.ACK_FINAL: _State.DONE,
        _Event.TIMEOUT_RESEND: _State.AWAITING_ACK,
        _Event.TIMEOUT_GIVE_UP: _State.DONE,
    },
    _State.IN_PROGRESS: {
        _Event.ACK_IN_PROGRESS: _State.IN_PROGRESS,
        _Event.ACK_FINAL: _State.DONE,
        # The spec has no resend once the vehicle confirmed receipt: silence then is a failure.
        _Event.TIMEOUT_GIVE_UP: _State.DONE,
    },
    _State.DONE: {
        _Event.ACK_IN_PROGRESS: _State.DONE,  # ignore
        _Event.ACK_FINAL: _State.DONE,  # ignore
    },
})
# The events a peer's message makes (the others are our own timers): every state lists them.
_WIRE_EVENTS = (_Event.ACK_IN_PROGRESS, _Event.ACK_FINAL)


@dataclass
class _InFlight:
    command: int
    build: Callable[[int], mavlink.MAVLink_message]  # confirmation -> message
    started: float
    deadline: float
    state: _State = _State.AWAITING_ACK
    attempts: int = 1
    progress: int | None = None
    texts: StatusTextWatch = field(default_factory=StatusTextWatch)

    def step(self, event: _Event) -> None:
        self.state = _TRANSITIONS.lookup(self.state, event)


class CommandClient:
    """Sends commands to ``target`` and reports how each ended.

    ``(system, component)`` is our own address: ACKs addressed to another ground station are
    not ours. One command per command id may be in flight at a time (the ACK carries only the
    id, so two would be indistinguishable); different ids run concurrently.

    Timing (all seconds): ``timeout`` before a resend (an ``AdaptiveTimeout`` tuned by
    ``set_round_trip``; 1.5 s until then), ``retries`` resends (3), and ``progress_timeout``
    after each IN_PROGRESS ACK (10 s): a long operation (a calibration, a takeoff) keeps the
    command alive by reporting progress more often than that.

    ``start`` returns the first message; ``tick`` the resends that fell due; ``receive`` takes
    COMMAND_ACK and STATUSTEXT from the vehicle. Finished commands are collected by
    ``take_events()``, and ``result(command)`` keeps the latest per id.
    """

    def __init__(
        self,
        system: int,
        component: int,
        target: Peer,
        *,
        timeout: AdaptiveTimeout | float | None = None,
        retries: int = DEFAULT_RETRIES,
        progress_timeout: float = PROGRESS_TIMEOUT_S,
    ) -> None:
        if not (1 <= system <= 255 and 0 <= component <= 255):
            raise LocalProtocolError(f"bad client address {system}/{component}")
        if not (1 <= target.system <= 255 and 0 <= target.component <= 255):
            raise LocalProtocolError(f"commands need one target system, got {target}")
        if retries < 0:
            raise LocalProtocolError(f"retries must be >= 0, got {retries}")
        if not (math.isfinite(progress_timeout) and progress_timeout > 0.0):
            raise LocalProtocolError(f"progress timeout must be > 0 s, got {progress_timeout}")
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
        self.progress_timeout = progress_timeout
        self._in_flight: dict[int, _InFlight] = {}
        self._results: list[CommandResult] = []
        self._latest: dict[int, CommandResult] = {}
        self.ignored_acks = 0  # ACKs for nothing in flight, or not addressed to us

    # -- entry points --

    def start(
        self,
        command: int,
        params: Sequence[float],
        now: float,
        *,
        use_int: bool = False,
        frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        x: int | None = None,
        y: int | None = None,
        current: int = 0,
        autocontinue: int = 0,
    ) -> list[mavlink.MAVLink_message]:
        """Send ``command`` with up to seven ``params`` (missing ones are 0).

        COMMAND_LONG by default. With ``use_int``, COMMAND_INT in ``frame``: params 5 and 6 are
        degrees (global frames, sent as ·1e7) or metres (local frames, ·1e4), unless ``x`` and
        ``y`` give the wire integers directly; NaN is not allowed there (the spec sends
        commands that need NaN in params 5-6 as COMMAND_LONG).

        Raises LocalProtocolError if the same command id is still in flight or a parameter
        cannot be encoded.
        """
        if not 0 <= command <= 65535:
            raise LocalProtocolError(f"command id must be 0-65535, got {command}")
        if command in self._in_flight:
            raise LocalProtocolError(f"{mav_cmd_name(command)} is already in flight")
        values = [float(p) for p in params]
        if len(values) > 7:
            raise LocalProtocolError(f"a command has at most 7 params, got {len(values)}")
        values += [0.0] * (7 - len(values))
        for i, v in enumerate(values, start=1):
            if math.isfinite(v) and abs(v) > _FLT_MAX:
                raise LocalProtocolError(f"param{i} = {v} does not fit a float32")
        tgt = self.target
        build: Callable[[int], mavlink.MAVLink_message]
        if use_int:
            scale = 1e7 if frame in _GLOBAL_FRAMES else 1e4
            xi = _scaled_int(values[4], scale, "param5") if x is None else _int32(x, "x")
            yi = _scaled_int(values[5], scale, "param6") if y is None else _int32(y, "y")
            for what, v in (("frame", frame), ("current", current), ("autocontinue", autocontinue)):
                if not 0 <= v <= 255:
                    raise LocalProtocolError(f"{what} must be 0-255, got {v}")
            p1, p2, p3, p4, _, _, z = values

            def build(_confirmation: int) -> mavlink.MAVLink_message:
                # COMMAND_INT has no confirmation field: resends are identical.
                return mavlink.MAVLink_command_int_message(
                    tgt.system, tgt.component, frame, command, current, autocontinue,
                    p1, p2, p3, p4, xi, yi, z,
                )  # fmt: skip
        else:

            def build(confirmation: int) -> mavlink.MAVLink_message:
                return mavlink.MAVLink_command_long_message(
                    tgt.system, tgt.component, command, confirmation, *values
                )

        first = build(0)  # built before registering, so a bad value leaves no trace
        self._in_flight[command] = _InFlight(command, build, now, now + self.timeout.value)
        self._latest.pop(command, None)
        return [first]

    def receive(self, msg: mavlink.MAVLink_message, now: float) -> list[mavlink.MAVLink_message]:
        """Take a COMMAND_ACK or STATUSTEXT; anything else, or from elsewhere, is ignored."""
        kind = msg.get_type()
        if kind == "STATUSTEXT":
            if msg.get_srcSystem() == self.target.system:
                for waiting in self._in_flight.values():
                    waiting.texts.add(msg)
            return []
        if kind != "COMMAND_ACK":
            return []
        if not self._from_target(msg) or not self._addressed_to_us(msg):
            self.ignored_acks += 1
            return []
        event = (_Event.ACK_IN_PROGRESS if msg.result == mavlink.MAV_RESULT_IN_PROGRESS
                 else _Event.ACK_FINAL)
        pending = self._in_flight.get(msg.command)
        if pending is None:  # a duplicate, or the answer to a command we gave up on
            _TRANSITIONS.lookup(_State.DONE, event)  # listed: ignored
            self.ignored_acks += 1
            return []
        if event is _Event.ACK_IN_PROGRESS:
            pending.step(_Event.ACK_IN_PROGRESS)
            pending.progress = msg.progress
            pending.deadline = now + self.progress_timeout
            return []
        pending.step(_Event.ACK_FINAL)
        reason: RemoteProtocolError | None = None
        if msg.result != mavlink.MAV_RESULT_ACCEPTED:
            reason = CommandRefusedError(msg.command, msg.result, pending.texts.reason)
        self._finish(pending, msg.result, now, reason, pending.progress, msg.result_param2)
        return []

    def tick(self, now: float) -> list[mavlink.MAVLink_message]:
        """Resend what timed out; give up on what ran out of retries. Returns the resends."""
        out: list[mavlink.MAVLink_message] = []
        for pending in list(self._in_flight.values()):
            if now < pending.deadline:
                continue
            if pending.state is _State.IN_PROGRESS:
                pending.step(_Event.TIMEOUT_GIVE_UP)
                pct = "" if pending.progress in (None, 255) else f" ({pending.progress} %)"
                detail = (
                    f"in progress{pct} but no final COMMAND_ACK within "
                    f"{self.progress_timeout:g} s of the last progress report"
                )
                self._give_up(pending, now, detail)
            elif pending.attempts <= self.retries:
                pending.step(_Event.TIMEOUT_RESEND)
                confirmation = min(pending.attempts, 255)
                pending.attempts += 1
                pending.deadline = now + self.timeout.value
                out.append(pending.build(confirmation))
            else:
                pending.step(_Event.TIMEOUT_GIVE_UP)
                detail = (
                    f"no COMMAND_ACK after {pending.attempts} attempts over "
                    f"{now - pending.started:.1f} s"
                )
                self._give_up(pending, now, detail)
        return out

    def set_round_trip(self, rtt: float) -> float:
        """Feed a measured link round trip (s); returns the new ACK timeout (s).

        Applies from the next send; deadlines already armed stand."""
        return self.timeout.observe(rtt)

    def in_flight(self, command: int) -> bool:
        """True while ``command`` awaits its final ACK."""
        return command in self._in_flight

    @property
    def pending(self) -> list[int]:
        """Command ids in flight."""
        return list(self._in_flight)

    def progress(self, command: int) -> int | None:
        """The latest IN_PROGRESS percentage for ``command`` (255: unknown), or None."""
        pending = self._in_flight.get(command)
        return None if pending is None else pending.progress

    def next_deadline(self) -> float | None:
        """When ``tick`` next has work (s), so an adapter can sleep until then."""
        return min((p.deadline for p in self._in_flight.values()), default=None)

    def take_events(self) -> list[CommandResult]:
        """Results finished since the last call, oldest first."""
        out, self._results = self._results, []
        return out

    def result(self, command: int) -> CommandResult | None:
        """The latest result for ``command`` (kept until the same id is started again)."""
        return self._latest.get(command)

    # -- internals --

    def _from_target(self, msg: mavlink.MAVLink_message) -> bool:
        if msg.get_srcSystem() != self.target.system:
            return False
        return self.target.component == 0 or msg.get_srcComponent() == self.target.component

    def _addressed_to_us(self, msg: mavlink.MAVLink_message) -> bool:
        # 0 is a broadcast (and what a MAVLink 1 ACK without target fields decodes to).
        return msg.target_system in (0, self.system) and msg.target_component in (
            0,
            self.component,
        )

    def _give_up(self, pending: _InFlight, now: float, detail: str) -> None:
        reason = CommandTimeoutError(pending.command, detail, pending.texts.reason)
        self._finish(pending, None, now, reason, pending.progress, 0)

    def _finish(
        self,
        pending: _InFlight,
        result: int | None,
        now: float,
        reason: RemoteProtocolError | None,
        progress: int | None,
        result_param2: int,
    ) -> None:
        del self._in_flight[pending.command]
        done = CommandResult(
            command=pending.command,
            result=result,
            result_name="TIMEOUT" if result is None else mav_result_name(result),
            statustext=pending.texts.reason,
            progress=progress,
            result_param2=result_param2,
            attempts=pending.attempts,
            elapsed=now - pending.started,
            reason=reason,
        )
        self._results.append(done)
        self._latest[pending.command] = done


def _int32(value: int, what: str) -> int:
    if not isinstance(value, int) or not _INT32[0] <= value <= _INT32[1]:
        raise LocalProtocolError(f"{what} must be an int32, got {value!r}")
    return value


def _scaled_int(value: float, scale: float, what: str) -> int:
    if not math.isfinite(value):
        raise LocalProtocolError(
            f"{what} = {value} cannot go in COMMAND_INT; send it as COMMAND_LONG"
        )
    return _int32(round(value * scale), f"{what}·{scale:g}")
