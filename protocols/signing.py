"""MAVLink 2 message signing (mavlink.io, guide/message_signing), sans-IO: frame bytes in, a
verdict out; our own outgoing timestamp kept apart.

A signed frame ends in 13 bytes: the sender's link id, a 48-bit timestamp (10 µs units since
2015-01-01 00:00 UTC) and the first 48 bits of SHA-256(secret key + the frame up to and
including the timestamp). A receiver keeps the last timestamp of every stream, a stream being
(link id, system, component) of the sender, and refuses a frame whose timestamp is not newer
(a replay), or, for a stream it has not seen, more than a minute behind its own timestamp.

Order matters, and is where pymavlink's ``check_signature`` goes wrong: it stores the stream's
timestamp before it compares the signature, so one forged frame with a timestamp of 2^48 - 1
locks the real sender's stream for good. Here the signature is checked first; only a frame
that carries a good signature may touch the stream table or our own timestamp.

``StreamTable`` is one receiver's table. A vehicle with several links keeps ONE for all of
them (as ArduPilot shares its ``signing_streams`` between channels): a signed frame captured
on one link and sent again on another belongs to the same stream and is refused there too.

``SigningClock`` is our own timestamp: at least our clock (``advance_to``), one more for every
frame we sign (``next``), raised to the newest timestamp accepted from a peer, never backwards.
"""

from __future__ import annotations

import hashlib
import hmac
from collections import OrderedDict
from collections.abc import Collection
from enum import Enum
from pathlib import Path

from protocols.base import mavlink

KEY_BYTES = 32
SIGNATURE_BLOCK_LEN = 13  # link id (1), timestamp (6), signature (6)
MAVLINK_EPOCH_UNIX_S = 1_420_070_400  # 2015-01-01 00:00:00 UTC
TIMESTAMP_MAX = (1 << 48) - 1
UNITS_PER_S = 100_000  # the timestamp counts 10 µs units
# A stream we have not seen is accepted if its timestamp is at most a minute behind ours.
NEW_STREAM_WINDOW = 60 * UNITS_PER_S
# The spec lets a receiver take RADIO_STATUS unsigned: a SiK radio injects its own status into
# the stream and cannot sign it (ArduPilot's accept list: RADIO_STATUS and the old RADIO).
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_RADIO})
MAX_STREAMS = 256  # only frames with a good signature make one: key holders

_MARKER_V1, _MARKER_V2 = 0xFE, 0xFD
_IFLAG_SIGNED = 0x01


class SigningKeyError(ValueError):
    """A signing key that cannot be used; the message says why, in one line."""


def parse_key(text: str, what: str = "signing key") -> bytes:
    """A 32-byte key from 64 hexadecimal digits (surrounding blanks ignored)."""
    digits = text.strip()
    if len(digits) != 2 * KEY_BYTES:
        raise SigningKeyError(f"{what}: must be {2 * KEY_BYTES} hexadecimal digits "
                              f"({KEY_BYTES} bytes), got {len(digits)} characters")
    try:
        return bytes.fromhex(digits)
    except ValueError:
        raise SigningKeyError(f"{what}: must be {2 * KEY_BYTES} hexadecimal digits "
                              f"({KEY_BYTES} bytes); it is not hexadecimal") from None


def load_key_file(path: str | Path, what: str = "signing key file") -> bytes:
    """The key in a file: 64 hexadecimal digits (a trailing newline is fine)."""
    try:
        text = Path(path).read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else "not text"
        raise SigningKeyError(f"{what} {path}: cannot be read ({why})") from None
    return parse_key(text, f"{what} {path}")


def timestamp_from_unix_us(unix_us: int) -> int:
    """The signing timestamp (10 µs units since 2015-01-01) of a UNIX time in µs."""
    return min(TIMESTAMP_MAX, max(0, (unix_us - MAVLINK_EPOCH_UNIX_S * 1_000_000) // 10))


def signature(key: bytes, signed_part: bytes) -> bytes:
    """The 6-byte signature of a frame: ``signed_part`` is the frame without those 6 bytes
    (header, payload, CRC, link id and timestamp)."""
    return hashlib.sha256(key + signed_part).digest()[:6]


class Verdict(Enum):
    """What a receiver makes of one frame."""

    SIGNED = "signed"  # a good signature and a fresh timestamp
    ALLOWED_UNSIGNED = "allowed unsigned"  # not (well) signed, but of a kind allowed so
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad signature"
    REPLAYED = "replayed"  # not newer than the stream's last timestamp
    STALE = "stale"  # a new stream more than a minute behind our timestamp
    MALFORMED = "malformed"  # too short to be a frame

    @property
    def accepted(self) -> bool:
        return self in (Verdict.SIGNED, Verdict.ALLOWED_UNSIGNED)


def frame_fields(frame: bytes) -> tuple[int, int, int, bool] | None:
    """(message id, system, component, signed) of a frame's header; None if too short."""
    if len(frame) >= 12 and frame[0] == _MARKER_V2:
        msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
        signed = bool(frame[2] & _IFLAG_SIGNED)
        if signed and len(frame) < 12 + SIGNATURE_BLOCK_LEN:
            return None
        return msg_id, frame[5], frame[6], signed
    if len(frame) >= 8 and frame[0] == _MARKER_V1:
        return frame[5], frame[3], frame[4], False  # MAVLink 1 cannot be signed
    return None


def signed_timestamp(frame: bytes) -> tuple[int, int]:
    """(link id, timestamp) of a signed frame's trailer."""
    block = frame[-SIGNATURE_BLOCK_LEN:]
    return block[0], int.from_bytes(block[1:7], "little")


class SigningClock:
    """Our outgoing timestamp (see the module docstring)."""

    def __init__(self, timestamp: int = 0) -> None:
        self.timestamp = min(TIMESTAMP_MAX, max(0, int(timestamp)))

    def advance_to(self, timestamp: int) -> None:
        """At least ``timestamp`` from now on (our clock, a stored value, a peer's)."""
        if timestamp > self.timestamp:
            self.timestamp = min(TIMESTAMP_MAX, int(timestamp))

    def next(self) -> int:
        """The timestamp of the next frame we sign: one more than the last."""
        self.timestamp = min(TIMESTAMP_MAX, self.timestamp + 1)
        return self.timestamp


class StreamTable:
    """One receiver's check of signed frames (see the module docstring). ``clock`` is our own
    timestamp, which the one-minute rule for new streams compares with, and which an accepted
    frame raises. ``allow_unsigned``: message ids taken without a (good) signature."""

    def __init__(self, key: bytes, clock: SigningClock, *,
                 allow_unsigned: Collection[int] = UNSIGNED_ALLOWED,
                 max_streams: int = MAX_STREAMS) -> None:
        if len(key) != KEY_BYTES:
            raise SigningKeyError(f"signing key: must be {KEY_BYTES} bytes, got {len(key)}")
        self.key = bytes(key)
        self.clock = clock
        self.allow_unsigned = frozenset(allow_unsigned)
        self.max_streams = max_streams
        self._last: OrderedDict[tuple[int, int, int], int] = OrderedDict()
        self.counts: dict[Verdict, int] = {v: 0 for v in Verdict}

    def last_timestamp(self, link_id: int, system: int, component: int) -> int | None:
        """The newest timestamp accepted on that stream (None: never seen)."""
        return self._last.get((link_id, system, component))

    def check(self, frame: bytes, *, commit: bool = True) -> Verdict:
        """The verdict on one whole frame (its CRC already checked). With ``commit`` an
        accepted signed frame becomes its stream's newest; without, nothing changes (a look
        ahead: would it be accepted now?)."""
        verdict = self._judge(frame, commit)
        if commit:
            self.counts[verdict] += 1
        return verdict

    def _judge(self, frame: bytes, commit: bool) -> Verdict:
        fields = frame_fields(frame)
        if fields is None:
            return Verdict.MALFORMED
        msg_id, system, component, signed = fields
        good = signed and hmac.compare_digest(
            signature(self.key, frame[:-6]), frame[-6:])
        if not good:
            # As the C library and ArduPilot: an allowed kind passes badly signed too.
            if msg_id in self.allow_unsigned:
                return Verdict.ALLOWED_UNSIGNED
            return Verdict.BAD_SIGNATURE if signed else Verdict.UNSIGNED
        # The signature is good: only now may the timestamp be looked at, and kept.
        link_id, stamp = signed_timestamp(frame)
        stream = (link_id, system, component)
        last = self._last.get(stream)
        if last is not None:
            if stamp <= last:
                return Verdict.REPLAYED
        elif stamp + NEW_STREAM_WINDOW < self.clock.timestamp:
            return Verdict.STALE
        if commit:
            self._last[stream] = stamp
            self._last.move_to_end(stream)
            while len(self._last) > self.max_streams:
                self._last.popitem(last=False)
            self.clock.advance_to(stamp)
        return Verdict.SIGNED


def sign_with(mav: mavlink.MAVLink, key: bytes, link_id: int) -> None:
    """Make ``mav`` (a pymavlink encoder) sign what it packs, with ``key`` on ``link_id``;
    set ``mav.signing.timestamp`` from a ``SigningClock`` before each pack. Its decoding side
    is never used for checks: pymavlink's would store before it compares."""
    mav.signing.secret_key = bytes(key)
    mav.signing.link_id = link_id
    mav.signing.sign_outgoing = True
