"""Tlogs in MAVProxy's format: written frame by frame, read back by our reader and by
pymavlink's own ``mavlogdump.py``, buffered with a flush at least once a second, and never
raising when the disk fills mid-flight."""

from __future__ import annotations

import errno
import json
import logging
import os
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from firmware_sim.testing import SitlProcess
from gcs.tlog import TlogFormatError, TlogWriter, read_tlog, split_frames
from protocols.base import mavlink as m

MAVLOGDUMP = Path(sys.executable).with_name("mavlogdump.py")
T0_US = 1_700_000_000_000_000  # 2023-11-14, a plausible UNIX time in µs


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _frames(n: int, sysid: int = 1) -> list[bytes]:
    mav = m.MAVLink(None, srcSystem=sysid, srcComponent=1)
    out = []
    for i in range(n):
        msg = m.MAVLink_global_position_int_message(i * 100, 517_000_000 + i, -12_000_000,
                                                    50_000, i * 10, 0, 0, 0, 0)
        out.append(bytes(msg.pack(mav)))
    return out


def test_records_are_a_big_endian_microsecond_stamp_then_the_frame(tmp_path):
    frames = _frames(3)
    path = tmp_path / "wired.tlog"
    with TlogWriter(path) as log:
        for i, f in enumerate(frames):
            log.write(f, T0_US + i * 1000)
    data = path.read_bytes()
    assert len(data) == sum(8 + len(f) for f in frames)
    assert struct.unpack(">Q", data[:8])[0] == T0_US
    assert data[8:8 + len(frames[0])] == frames[0]
    got = list(read_tlog(path))
    assert [round(t * 1e6) for t, _ in got] == [T0_US, T0_US + 1000, T0_US + 2000]
    assert [msg.relative_alt for _, msg in got] == [0, 10, 20]
    assert all(msg._timestamp == t for t, msg in got)


def test_mavlink1_frames_and_unknown_ids_keep_the_reader_in_step(tmp_path):
    v1 = m.MAVLink(None, srcSystem=1, srcComponent=1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    hb = m.MAVLink_heartbeat_message(2, 3, 0, 4, 3, 3)
    frame_v1 = bytes(hb.pack(v1, force_mavlink1=True))
    assert frame_v1[0] == 0xFE
    # A MAVLink 2 frame with a message id the dialect does not know (CRC unknowable).
    unknown = bytes([0xFD, 2, 0, 0, 7, 1, 1, 0x39, 0x30, 0x00, 0xAA, 0xBB, 0x12, 0x34])
    path = tmp_path / "x.tlog"
    with TlogWriter(path) as log:
        log.write(frame_v1, T0_US)
        log.write(unknown, T0_US + 1)
        log.write(_frames(1)[0], T0_US + 2)
    kinds = [msg.get_type() for _, msg in read_tlog(path)]
    assert kinds[0] == "HEARTBEAT" and kinds[2] == "GLOBAL_POSITION_INT" and len(kinds) == 3


def test_time_never_goes_backwards_in_a_file(tmp_path):
    path = tmp_path / "x.tlog"
    with TlogWriter(path) as log:
        for t in (T0_US + 500, T0_US, T0_US + 900):  # the wall clock stepped back once
            log.write(_frames(1)[0], t)
    assert [round(t * 1e6) for t, _ in read_tlog(path)] == [T0_US + 500] * 2 + [T0_US + 900]


def test_bad_calls_raise(tmp_path):
    log = TlogWriter(tmp_path / "x.tlog")
    with pytest.raises(ValueError, match="empty"):
        log.write(b"", T0_US)
    with pytest.raises(ValueError, match="negative"):
        log.write(_frames(1)[0], -1)
    log.close()
    log.close()  # twice is harmless
    with pytest.raises(ValueError, match="closed"):
        log.write(_frames(1)[0], T0_US)
    with pytest.raises(OSError):
        TlogWriter(tmp_path / "no-such-dir" / "x.tlog")  # before the flight: reported


def test_buffered_and_flushed_at_least_once_a_second(tmp_path):
    clock = FakeClock()
    path = tmp_path / "x.tlog"
    log = TlogWriter(path, clock=clock)
    f = _frames(1)[0]
    log.write(f, T0_US)
    clock.t = 0.5
    log.write(f, T0_US + 500_000)
    assert path.stat().st_size == 0  # buffered
    clock.t = 1.0
    log.write(f, T0_US + 1_000_000)  # a second since the last flush: out it goes
    assert path.stat().st_size == 3 * (8 + len(f))
    log.write(f, T0_US + 1_100_000)
    clock.t = 1.5
    log.flush_if_due()
    assert path.stat().st_size == 3 * (8 + len(f))  # not due yet
    clock.t = 2.0
    log.flush_if_due()  # a silent link's last frame still reaches the disk
    assert path.stat().st_size == 4 * (8 + len(f))
    for _ in range(TlogWriter.BUFFER_LIMIT_BYTES // len(f) + 1):  # a full buffer goes at once
        log.write(f, T0_US + 2_000_000)
    assert path.stat().st_size > TlogWriter.BUFFER_LIMIT_BYTES
    log.write(f, T0_US + 2_000_000)
    log.close()
    assert len(list(read_tlog(path))) == log.frames_written
    assert log.dropped_frames == 0


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_full_disk_logs_a_warning_and_never_raises(caplog):
    caplog.set_level(logging.WARNING, logger="gcs.tlog")
    clock = FakeClock()
    log = TlogWriter("/dev/full", clock=clock)  # every write: ENOSPC
    for i in range(5):
        clock.t = float(i)
        log.write(_frames(1)[0], T0_US + i)
    log.close()
    assert log.dropped_frames == 5 and log.frames_written == 0
    warnings = [r for r in caplog.records if r.name == "gcs.tlog"]
    assert len(warnings) == 1 and "cannot write" in warnings[0].getMessage()


class _FailingOnce:
    """A file whose second write stores half its data and then fails as a full disk does."""

    def __init__(self, real) -> None:
        self.real, self.calls = real, 0

    def write(self, data) -> int:
        self.calls += 1
        if self.calls == 2:
            self.real.write(bytes(data[:len(data) // 2]))
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self.real.write(data)

    def __getattr__(self, name: str):
        return getattr(self.real, name)


def test_after_a_failed_write_the_file_stays_readable_and_writing_resumes(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="gcs.tlog")
    path = tmp_path / "x.tlog"
    log = TlogWriter(path)
    log._file = _FailingOnce(log._file)  # type: ignore[assignment]
    frames = _frames(6)
    for i, f in enumerate(frames):
        log.write(f, T0_US + i)
        log.flush()
        if i == 1:  # the failed write left half a record behind: it was cut off
            assert [msg.time_boot_ms for _, msg in read_tlog(path)] == [0]
    log.close()
    assert (log.frames_written, log.dropped_frames) == (5, 1)
    assert [msg.time_boot_ms for _, msg in read_tlog(path)] == [0, 200, 300, 400, 500]
    messages = [r.getMessage() for r in caplog.records if r.name == "gcs.tlog"]
    assert any("cannot write" in s for s in messages)
    assert any("writing again; 1 frames were lost" in s for s in messages)


def test_a_corrupt_record_is_skipped_and_reading_resynchronises(tmp_path):
    path = tmp_path / "x.tlog"
    frames = _frames(4)
    with TlogWriter(path) as log:
        for i, f in enumerate(frames):
            log.write(f, T0_US + i)
    data = bytearray(path.read_bytes())
    rec = 8 + len(frames[0])
    data[rec + 8 + 12] ^= 0xFF  # a payload byte of the second record: its CRC fails
    path.write_bytes(bytes(data[:rec]) + b"\x00garbage" + bytes(data[rec:]) + b"\x01\x02")
    assert [msg.time_boot_ms for _, msg in read_tlog(path)] == [0, 200, 300]


def test_not_a_tlog_and_empty(tmp_path):
    text = tmp_path / "notes.tlog"
    text.write_text("this is not a telemetry log, just some words\n")
    with pytest.raises(TlogFormatError, match="not a tlog"):
        list(read_tlog(text))
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    assert list(read_tlog(empty)) == []


def test_split_frames_takes_a_datagram_apart():
    frames = _frames(3)
    parser = m.MAVLink(None)
    assert split_frames(b"".join(frames), parser) == frames
    assert split_frames(frames[0] + b"\x55noise" + frames[1]) == frames[:2]
    assert split_frames(frames[2][:-3], parser) == []  # a cut-off frame
    assert split_frames(frames[1], parser) == [frames[1]]  # ... is not carried over


def test_a_tlog_of_real_sitl_traffic_reads_back_in_mavlogdump(tmp_path):
    path = tmp_path / "wired.tlog"
    sent = 0
    with SitlProcess(tmp_path / "state", speedup=5.0) as sitl, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock, TlogWriter(path) as log:
        sock.bind(("127.0.0.1", sitl.ground_port("wired")))
        sock.settimeout(0.2)
        vehicle = sitl.vehicle_address("wired")
        gcs = m.MAVLink(None, srcSystem=255, srcComponent=190)
        parser = m.MAVLink(None)
        deadline, next_beat = time.monotonic() + 3.0, 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_beat:  # our own frames go into the tlog too
                beat = m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID,
                                                   0, 0, 0, 3)
                frame = bytes(beat.pack(gcs))
                sock.sendto(frame, vehicle)
                log.write(frame, time.time_ns() // 1000)
                sent += 1
                next_beat = time.monotonic() + 0.5
            try:
                datagram = sock.recv(65535)
            except TimeoutError:
                continue
            now_us = time.time_ns() // 1000
            for frame in split_frames(datagram, parser):
                log.write(frame, now_us)
    ours = list(read_tlog(path))
    assert len(ours) == log.frames_written > 100 and log.dropped_frames == 0

    out = subprocess.run([sys.executable, str(MAVLOGDUMP), "--format", "json", "--show-source",
                          str(path)],
                         capture_output=True, text=True, timeout=60, check=True)
    rows = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    assert len(rows) == len(ours)
    kinds = {r["meta"]["type"] for r in rows}
    assert kinds >= {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS",
                     "NAMED_VALUE_INT", "BATTERY_STATUS"}, kinds
    assert "BAD_DATA" not in kinds
    stamps = [r["meta"]["timestamp"] for r in rows]
    assert stamps == sorted(stamps)
    assert 1.5 < stamps[-1] - stamps[0] < 10.0
    assert abs(stamps[0] - time.time()) < 120  # UNIX seconds
    assert [round(t, 3) for t, _ in ours] == [round(s, 3) for s in stamps]
    hb = [r for r in rows if r["meta"]["type"] == "HEARTBEAT"]
    assert sum(r["meta"]["srcSystem"] == 255 for r in hb) == sent  # what we sent
    assert any(r["meta"]["srcSystem"] == 1 and r["data"]["type"] == m.MAV_TYPE_QUADROTOR
               for r in hb)
