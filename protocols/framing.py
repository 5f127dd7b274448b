"""From received bytes to MAVLink messages a receiver may act on, sans-IO.

A datagram is parsed on its own, from a fresh state (``decode_datagram``): a datagram that
ends in the middle of a frame leaves nothing behind for the next one, which may come from
someone else. A decoder kept across datagrams (as pymavlink's ``MAVLink.parse_buffer`` is)
lets ten bytes of a truncated COMMAND_LONG swallow the start of the next sender's valid
frame. Inside a datagram a frame that fails (CRC, truncated, unknown id) is skipped by one
byte and the search goes on from the next start marker, so junk in front of a frame does not
hide it. A byte stream (TCP) has no datagram boundaries: ``StreamDecoder`` keeps its state.

With signing on, every frame that passes its CRC then goes to the ``StreamTable``
(``protocols.signing``): only accepted frames come out; the rest are counted by verdict.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

from protocols.base import mavlink
from protocols.signing import SIGNATURE_BLOCK_LEN, StreamTable, Verdict

_MARKER_V1, _MARKER_V2 = 0xFE, 0xFD
_V1_OVERHEAD = 8  # magic, len, seq, sys, comp, msgid, CRC (2)
_V2_OVERHEAD = 12  # magic, len, incompat, compat, seq, sys, comp, msgid (3), CRC (2)


@dataclass
class Decoded:
    """What one datagram (or one chunk of a stream) held: the messages accepted, how many
    frames were broken (junk, CRC, truncated, unknown) and the refused ones by verdict."""

    messages: list[mavlink.MAVLink_message] = field(default_factory=list)
    bad: int = 0
    refused: Counter[Verdict] = field(default_factory=Counter)

    @property
    def rejected(self) -> int:
        return self.bad + sum(self.refused.values())


def new_parser() -> mavlink.MAVLink:
    """A pymavlink object used only to decode single frames: no key, so it never judges a
    signature itself (ours does, in the right order)."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return parser


def _frame_length(data: bytes, i: int) -> int | None:
    """The length of the frame a start marker at ``i`` announces (None: not a marker, or the
    header is cut off)."""
    marker = data[i]
    if marker == _MARKER_V2:
        if len(data) - i < 3:
            return None
        signed = data[i + 2] & 0x01
        return _V2_OVERHEAD + data[i + 1] + (SIGNATURE_BLOCK_LEN if signed else 0)
    if marker == _MARKER_V1:
        if len(data) - i < 2:
            return None
        return _V1_OVERHEAD + data[i + 1]
    return None


def _decode_one(parser: mavlink.MAVLink, frame: bytes) -> mavlink.MAVLink_message | None:
    if frame[0] == _MARKER_V2 and frame[2] & ~0x01:
        return None  # an incompatibility flag we do not know: the spec says drop it
    try:
        msg = parser.decode(bytearray(frame))
    except Exception:  # MAVError, struct.error: a broken frame, whatever pymavlink says
        return None
    if isinstance(msg, mavlink.MAVLink_unknown | mavlink.MAVLink_bad_data):
        return None  # an id without a CRC extra here cannot be checked: not acted on
    return msg


def _next_marker(data: bytes, start: int) -> int:
    v1 = data.find(_MARKER_V1, start)
    v2 = data.find(_MARKER_V2, start)
    found = [i for i in (v1, v2) if i >= 0]
    return min(found) if found else len(data)


def decode_datagram(data: bytes, parser: mavlink.MAVLink, table: StreamTable | None = None,
                    *, commit: bool = True) -> Decoded:
    """Every frame in ``data``, one datagram, parsed from a fresh state (module docstring).
    ``table``: check each frame's signature (None: signing off, every good frame passes);
    ``commit=False`` looks without changing the table."""
    out = Decoded()
    i, n = 0, len(data)
    while i < n:
        if data[i] not in (_MARKER_V1, _MARKER_V2):
            out.bad += 1  # junk up to the next start marker
            i = _next_marker(data, i)
            continue
        length = _frame_length(data, i)
        msg = None
        if length is not None and i + length <= n:
            msg = _decode_one(parser, data[i:i + length])
        if length is None or msg is None:  # msg is None whenever length is
            out.bad += 1
            i = _next_marker(data, i + 1)  # resynchronise inside the datagram
            continue
        i += length
        _judge(out, msg, table, commit)
    return out


def _judge(out: Decoded, msg: mavlink.MAVLink_message, table: StreamTable | None,
           commit: bool) -> None:
    if table is None:
        out.messages.append(msg)
        return
    verdict = table.check(bytes(msg.get_msgbuf()), commit=commit)
    if verdict.accepted:
        out.messages.append(msg)
    else:
        out.refused[verdict] += 1


class StreamDecoder:
    """A byte stream's decoder (TCP): frames may span chunks, so its state is kept."""

    def __init__(self, table: StreamTable | None = None) -> None:
        self.table = table
        self._parser = new_parser()

    def feed(self, data: bytes) -> Decoded:
        out = Decoded()
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:  # robust parsing should not raise; if it does, start afresh
            self._parser = new_parser()
            out.bad += 1
            return out
        for msg in msgs:
            if isinstance(msg, mavlink.MAVLink_bad_data | mavlink.MAVLink_unknown):
                out.bad += 1
            else:
                _judge(out, msg, self.table, True)
        return out
