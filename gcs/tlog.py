"""Telemetry logs in MAVProxy's ``.tlog`` format: write them as frames come and go, read them back.

A tlog is a plain concatenation of records, each an 8-byte big-endian unsigned UNIX time in
microseconds followed by one raw MAVLink frame (v1 or v2, signature included), exactly as
MAVProxy writes them; pymavlink's ``mavlogdump.py``, MAVExplorer and MAVProxy's replay read it.
The ground station keeps one tlog per link (``2g4.tlog``, ``40m.tlog``, ``wired.tlog``) holding
everything received on that link and everything sent on it.

    with TlogWriter(out_dir / "wired.tlog") as log:
        for frame in split_frames(datagram, parser):   # a UDP datagram may hold several frames
            log.write(frame, time.time_ns() // 1000)

    for t_s, msg in read_tlog(out_dir / "wired.tlog"):
        ...

Writing policy (``TlogWriter``):

- One frame per ``write`` call: a datagram carrying several frames is split first
  (``split_frames``), since each record has its own timestamp and readers expect one frame
  after each.
- Timestamps never go backwards in a file: a ``time_us`` earlier than the previous record's
  (the wall clock stepped back) is written as the previous one.
- Buffered in memory, handed to the operating system when the buffer passes 64 KiB, when a
  write comes ``flush_interval_s`` (1 s) or more after the last flush, on ``flush_if_due`` (call it
  from a timer so a silent link's last frames still reach the disk) and on ``close``. The
  ground station's own 1 Hz HEARTBEAT is written to every link's tlog, so a running ground
  station writes, and so flushes, at least once a second anyway.
- A full disk (or any ``OSError``) mid-flight never raises out of ``write``, ``flush`` or
  ``close``: it is logged once as a warning on the ``gcs.tlog`` logger, the frames that could
  not be stored are dropped and counted (``dropped_frames``), the file is cut back to its last
  complete record so it stays readable, and writing is retried at the next flush; when it
  succeeds again an info line says how many frames were lost. Only opening the file (before the
  flight) raises ``OSError``, so a bad ``--out`` directory is reported up front.
- Programming errors (an empty frame, a negative time, writing after ``close``) raise
  ``ValueError``.
- Not thread-safe: a writer has one owner (the ground station's event loop).
"""

from __future__ import annotations

import io
import logging
import struct
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import TracebackType

from protocols.base import mavlink

__all__ = ["TlogFormatError", "TlogWriter", "read_tlog", "split_frames", "wall_stamp_us"]

log = logging.getLogger("gcs.tlog")

_STAMP = struct.Struct(">Q")
_MAGIC_V1 = 0xFE
_MAGIC_V2 = 0xFD
_SIGNATURE_LEN = 13
_RESYNC_WINDOW_S = 3 * 24 * 3600.0  # as pymavlink: a timestamp this far off is not one


def wall_stamp_us() -> int:
    """Now, in UNIX microseconds: the stamp MAVProxy gives each record."""
    return time.time_ns() // 1000


class TlogFormatError(ValueError):
    """The file is not a tlog (its first record is not a timestamp and a MAVLink frame)."""


def split_frames(datagram: bytes, parser: mavlink.MAVLink | None = None) -> list[bytes]:
    """The MAVLink frames in one datagram, as raw bytes (signature included), in order.

    Bytes that are not a valid frame (bad CRC, truncated, noise) are left out. Pass a parser
    (``mavlink.MAVLink(None)``) to reuse; any partial frame it holds is discarded first, so a
    datagram is always split on its own.
    """
    p = parser if parser is not None else _new_parser()
    p.buf = bytearray()
    p.buf_index = 0
    p.expected_length = mavlink.HEADER_LEN_V1 + 2  # what a fresh parser expects (pymavlink)
    p.have_prefix_error = False
    msgs = p.parse_buffer(datagram) or []
    return [bytes(m.get_msgbuf()) for m in msgs if m.get_type() != "BAD_DATA"]


def _new_parser() -> mavlink.MAVLink:
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    return p


class TlogWriter:
    """Append MAVLink frames with their times to a tlog; see the module's writing policy."""

    BUFFER_LIMIT_BYTES = 64 * 1024

    def __init__(self, path: Path | str, *, flush_interval_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.path = Path(path)
        self.flush_interval_s = flush_interval_s
        self._clock = clock
        # Unbuffered: this class does its own buffering and must know exactly what reached the
        # OS, to cut a half-written record off after a failed write.
        self._file: io.RawIOBase = open(self.path, "wb", buffering=0)  # noqa: SIM115
        self._buf = bytearray()
        self._buf_frames = 0
        self._good_bytes = 0  # bytes of complete records on disk
        self._last_flush = clock()
        self._last_time_us = 0
        self._failing = False
        self._lost_in_episode = 0
        self.frames_written = 0  # frames handed to the OS
        self.dropped_frames = 0  # frames lost to write errors
        self.closed = False

    def write(self, frame: bytes, time_us: int) -> None:
        """Log one MAVLink frame (exactly one: see ``split_frames``) at ``time_us`` µs since the
        UNIX epoch."""
        if self.closed:
            raise ValueError(f"tlog {self.path} is closed")
        if not frame:
            raise ValueError("empty frame")
        if time_us < 0:
            raise ValueError(f"negative time {time_us} us")
        stamp = max(int(time_us), self._last_time_us)
        self._last_time_us = stamp
        self._buf += _STAMP.pack(stamp)
        self._buf += frame
        self._buf_frames += 1
        if (len(self._buf) >= self.BUFFER_LIMIT_BYTES
                or self._clock() - self._last_flush >= self.flush_interval_s):
            self.flush()

    def flush_if_due(self) -> None:
        """Flush if the last flush is ``flush_interval_s`` old (call from a timer)."""
        if not self.closed and self._clock() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Hand the buffered records to the operating system; never raises ``OSError``."""
        self._last_flush = self._clock()
        if self.closed or not self._buf:
            return
        data, frames = self._buf, self._buf_frames
        self._buf, self._buf_frames = bytearray(), 0
        try:
            view = memoryview(data)
            while view:
                n = self._file.write(view)
                if n is None:  # pragma: no cover - only non-blocking files do this
                    continue
                view = view[n:]
        except OSError as exc:
            self._write_failed(exc, frames)
            return
        self._good_bytes += len(data)
        self.frames_written += frames
        if self._failing:
            log.info("tlog %s: writing again; %d frames were lost", self.path,
                     self._lost_in_episode)
            self._failing = False
            self._lost_in_episode = 0

    def _write_failed(self, exc: OSError, frames: int) -> None:
        self.dropped_frames += frames
        self._lost_in_episode += frames
        if not self._failing:
            log.warning("tlog %s: cannot write (%s); dropping frames and retrying every %.0f s",
                        self.path, exc.strerror or exc, self.flush_interval_s)
            self._failing = True
        try:  # cut a partly written record off, so the file stays a readable tlog
            self._file.truncate(self._good_bytes)
            self._file.seek(self._good_bytes)
        except OSError:
            pass

    def close(self) -> None:
        """Flush and close; never raises ``OSError``. Closing twice is harmless."""
        if self.closed:
            return
        self.flush()
        self.closed = True
        try:
            self._file.close()
        except OSError as exc:
            log.warning("tlog %s: close failed (%s)", self.path, exc.strerror or exc)

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def _frame_length(data: bytes | bytearray, at: int) -> int | None:
    """The length of the frame starting at ``data[at]`` from its header, or None if the byte
    there is no MAVLink magic or the header is cut off."""
    if at + 3 > len(data):
        return None
    magic = data[at]
    if magic == _MAGIC_V2:
        signed = data[at + 2] & mavlink.MAVLINK_IFLAG_SIGNED
        return 12 + data[at + 1] + (_SIGNATURE_LEN if signed else 0)
    if magic == _MAGIC_V1:
        return 8 + data[at + 1]
    return None


def read_tlog(path: Path | str) -> Iterator[tuple[float, mavlink.MAVLink_message]]:
    """Every message of a tlog as ``(time_s, message)``, in file order; ``time_s`` is UNIX
    seconds, also set as the message's ``_timestamp`` (as pymavlink's log reader does).

    Frames are decoded by pymavlink's parser (the ardupilotmega dialect, MAVLink 1 and 2; a
    message id it does not know comes out as ``MAVLink_unknown``). A corrupt record is skipped
    by scanning forward, as pymavlink does, for a timestamp within three days of the last good
    one followed by a frame that decodes; a record cut off at the end (a crash mid-write) is
    left out. Raises ``OSError`` if the file cannot be read and ``TlogFormatError`` if its first
    record is not a timestamp followed by a valid frame. Empty files yield nothing.
    """
    data = Path(path).read_bytes()
    parser = _new_parser()
    at, last_t, first = 0, None, True
    while at + 8 < len(data):
        got = _record_at(parser, data, at, last_t)
        if got is None:
            if first:
                raise TlogFormatError(f"{path} is not a tlog (no MAVLink frame after the first "
                                      "8-byte timestamp)")
            at += 1  # resynchronise
            continue
        first = False
        t_s, msg, at = got
        last_t = t_s
        msg._timestamp = t_s
        yield t_s, msg


def _record_at(parser: mavlink.MAVLink, data: bytes, at: int,
               last_t: float | None) -> tuple[float, mavlink.MAVLink_message, int] | None:
    t_s = _STAMP.unpack_from(data, at)[0] * 1e-6
    if last_t is not None and abs(t_s - last_t) > _RESYNC_WINDOW_S:
        return None
    n = _frame_length(data, at + 8)
    end = at + 8 + (n or 0)
    if n is None or end > len(data):
        return None
    try:
        msg = parser.decode(bytearray(data[at + 8:end]))
    except (mavlink.MAVError, struct.error, IndexError):
        return None
    return t_s, msg, end

