"""Hostile input: how much of a flood each port takes while the vehicle keeps answering.

Method: a real SITL subprocess at real time (``SitlProcess``, no zenoh). A pymavlink ground
station on the wired link sends COMMAND_LONG REQUEST_MESSAGE(AUTOPILOT_VERSION) every 0.1 s
and times each COMMAND_ACK. For each port in turn (2g4, 40m, wired), one sender floods it for
FLOOD_S with ``protocols.hostile`` traffic (frames the vehicle must refuse, four in five
broken on the way), as fast as one Python socket can send them, from eight source ports.

- ``hostile_<port>_datagrams_per_s``: the flood rate the port took (sent over FLOOD_S) with
  the vehicle alive and every command of the window answered (0 if not). The vehicle reads
  at most 256 datagrams per port at each 100 Hz service of its links (25,600/s per port at
  real time); the kernel drops what its socket buffer cannot hold, as it would for
  ArduPilot, so past that rate a flood costs the vehicle nothing more.
- ``hostile_<port>_worst_command_rtt_ms``: the worst round trip of the ground station's
  commands during that flood (a command unanswered in 1 s counts as 1000 ms, and is reported
  in ``unanswered``). Commands go over the wired link, so the radio ports' floods are what
  the vehicle's own loop feels, not the radio's bandwidth.
"""

from __future__ import annotations

import random
import socket
import tempfile
import threading
import time
from pathlib import Path

from pymavlink import mavutil

FLOOD_S = 4.0
COMMAND_PERIOD_S = 0.1
TARGET_RTT_MS = 250.0
M = mavutil.mavlink


class _Commands(threading.Thread):
    """The ground station's commands on the wired link, and their round trips (ms)."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                               source_component=190)
        self.rtts: list[float] = []
        self.unanswered = 0
        self.running = threading.Event()
        self.stop = threading.Event()

    def run(self) -> None:
        self.conn.wait_heartbeat(timeout=30)
        last_beat = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if now - last_beat >= 1.0:
                self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                last_beat = now
            if not self.running.is_set():
                time.sleep(0.05)
                continue
            sent = time.monotonic()
            self.conn.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
            ack = None
            while ack is None and time.monotonic() - sent < 1.0:
                msg = self.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
                if msg is not None and msg.command == M.MAV_CMD_REQUEST_MESSAGE:
                    ack = msg
            if ack is None:
                self.unanswered += 1
                self.rtts.append(1000.0)
            else:
                self.rtts.append(1e3 * (time.monotonic() - sent))
            time.sleep(max(0.0, COMMAND_PERIOD_S - (time.monotonic() - sent)))

    def window(self) -> tuple[list[float], int]:
        rtts, missed = self.rtts, self.unanswered
        self.rtts, self.unanswered = [], 0
        return rtts, missed


def _flood(addr: tuple[str, int], seconds: float, seed: int) -> int:
    from protocols.hostile import mutate, refusable_frames

    rng = random.Random(seed)
    pool = refusable_frames(rng, sender=(250, 191))
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(8)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
    datagrams = [f if rng.random() < 0.2 else mutate(f, rng) for f in pool * 8]
    sent, k = 0, 0
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            for _ in range(64):
                try:
                    socks[k % 8].sendto(datagrams[k % len(datagrams)], addr)
                    sent += 1
                except BlockingIOError:
                    pass
                k += 1
    finally:
        for s in socks:
            s.close()
    return sent


def _command_cache_rate(count: int = 20_000) -> float:
    from protocols.command import CommandOutcome, CommandServer

    server = CommandServer(1, 1, lambda req: CommandOutcome.denied("no"))
    frames = []
    for i in range(count):
        msg = M.MAVLink_command_long_message(1, 1, 31999, 0, *[0.0] * 7)
        msg._header.srcSystem, msg._header.srcComponent = i % 250 + 1, i // 250
        frames.append(msg)
    start = time.perf_counter()
    for i, msg in enumerate(frames):
        server.receive(msg, i * 1e-4)  # all inside the 3 s resend window
    return count / (time.perf_counter() - start)


def run() -> dict[str, dict]:
    from firmware_sim.testing import SitlProcess

    results: dict[str, dict] = {
        "hostile_command_cache_commands_per_s": {
            "value": round(_command_cache_rate(), -2), "unit": "commands/s", "target": None,
            "peer": None, "senders": 20_000}}
    with tempfile.TemporaryDirectory() as tmp, \
            SitlProcess(Path(tmp) / "state", speedup=1.0, zenoh=False) as sitl:
        gcs = _Commands(sitl.ground_port("wired"))
        gcs.start()
        time.sleep(2.0)
        gcs.running.set()
        time.sleep(1.0)
        calm, _ = gcs.window()
        for seed, link in enumerate(("2g4", "40m", "wired")):
            sent = _flood(sitl.vehicle_address(link), FLOOD_S, seed)
            time.sleep(0.5)  # commands sent during the flood are answered or time out
            rtts, missed = gcs.window()
            alive = sitl.proc is not None and sitl.proc.poll() is None
            results[f"hostile_{link}_datagrams_per_s"] = {
                "value": round(sent / FLOOD_S, -1) if alive and not missed else 0.0,
                "unit": "datagrams/s", "target": None, "peer": None,
                "offered": round(sent / FLOOD_S, -1), "vehicle_alive": alive}
            results[f"hostile_{link}_worst_command_rtt_ms"] = {
                "value": round(max(rtts, default=1000.0), 1), "unit": "ms",
                "better": "lower", "target": TARGET_RTT_MS, "peer": None,
                "commands": len(rtts), "unanswered": missed,
                "calm_median_ms": round(sorted(calm)[len(calm) // 2], 1) if calm else None}
        gcs.stop.set()
        gcs.join(5)
        gcs.conn.close()
    return results


if __name__ == "__main__":
    for k, v in run().items():
        print(f"{k:40} {v['value']:>10} {v['unit']}  {v}")
