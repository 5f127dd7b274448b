"""Relay speed: ``amphib-link relay``'s UDP adapter and core on real loopback sockets.

Method: the relay (``RelayCore`` in a ``UdpRelay``, as the command line runs it) runs in its own
process (spawned); this process is the vehicle (it sends real MAVLink 2 frames to the relay's
vehicle port: ATTITUDE, with a GLOBAL_POSITION_INT every 20th, the vehicle 3 m north of home
and 2 m up) and the ground station (it listens where the relay's ``udpout`` ground side sends).

- ``relay_forwarded_datagrams_per_s``: the vehicle keeps at most 256 datagrams in flight
  (a window, so the kernel never drops) and the rate the ground receives is reported over
  2 s, after 0.3 s of warm-up. Every datagram goes through the whole per-packet model (queue,
  air time, Gilbert-Elliott, PER, latency and jitter). The real 2g4 band could not carry that
  much by physics (1 Mb/s with a 130 µs gap per air packet: about 1,370 ATTITUDE frames/s), so
  this case runs the 2g4 model with a 100 Mb/s air rate, no gap and a 1 MB buffer: the relay,
  not the modelled radio, is then the limit. On a shared 2-core machine the rate swings with
  the load, so ``relay_cpu_us_per_datagram`` also gives the relay process's CPU time (user +
  system, from /proc) per forwarded datagram over the same window: 1e6 over it is the rate
  with a core to itself.
- ``relay_added_latency_ms_median``: the real 2g4 band with its jitter set to 0, one frame
  every 2 ms for 2 s; each frame's time from the vehicle's ``sendto`` to the ground's
  ``recvfrom`` minus the modelled delay (its air time + the band's 2 ms latency), median.
  This includes both loopback hops (vehicle → relay → ground) and the relay's timer; for
  comparison ``loopback_one_way_us_median`` is one direct hop between two sockets.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import socket
import statistics
import time
from dataclasses import replace
from typing import Any

TARGET_DATAGRAMS_PER_S = 20_000.0
TARGET_ADDED_LATENCY_MS = 0.3
WINDOW = 256
THROUGHPUT_S = 2.0
WARMUP_S = 0.3
LATENCY_S = 2.0
LATENCY_PERIOD_S = 0.002


def _band(kind: str) -> Any:
    from link_models.bands import band

    b = band("2g4")
    if kind == "fast":
        return replace(b, bit_rate_bps=1e8, packet_gap_s=0.0, queue_bytes=1 << 20)
    return replace(b, jitter_s=0.0)


def _serve(kind: str, ground_port: int, conn: Any) -> None:  # in the spawned process
    from link_models.relay import RelayCore
    from link_models.relay_udp import UdpRelay
    from world.geo import DEFAULT_HOME

    core = RelayCore(_band(kind), 1, home=(DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg))
    with UdpRelay(core, "udpin:127.0.0.1:0", f"udpout:127.0.0.1:{ground_port}") as relay:
        conn.send(relay.vehicle_address[1])
        relay.run(120.0)


class _Relay:
    def __init__(self, kind: str, ground_port: int) -> None:
        ctx = mp.get_context("spawn")
        parent, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(kind, ground_port, child), daemon=True)
        self.proc.start()
        if not parent.poll(60.0):
            self.proc.kill()
            raise RuntimeError("the relay process did not start")
        self.address = ("127.0.0.1", int(parent.recv()))

    def close(self) -> None:
        self.proc.terminate()
        self.proc.join(10)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(10)


def _frames(n: int) -> list[bytes]:
    from protocols.base import mavlink
    from world.geo import DEFAULT_HOME

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    lat, lon, _ = DEFAULT_HOME.ned_to_geodetic(3.0, 0.0, 0.0)
    out = []
    for i in range(n):
        if i % 20 == 0:
            msg = mav.global_position_int_encode(i, round(lat * 1e7), round(lon * 1e7), 58000,
                                                 2000, 0, 0, 0, 0)
        else:
            msg = mav.attitude_encode(i, 0.01, -0.02, 1.0, 0.001, 0.002, 0.003)
        out.append(bytes(msg.pack(mav)))
    return out


def _socket(timeout: float | None) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    s.bind(("127.0.0.1", 0))
    s.settimeout(timeout)
    return s


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` (Linux /proc; nan elsewhere)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return math.nan
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _throughput() -> tuple[float, float]:
    ground, vehicle = _socket(0.005), _socket(None)
    relay = _Relay("fast", ground.getsockname()[1])
    try:
        frames = _frames(1000)
        send, recv = vehicle.sendto, ground.recv
        dest = relay.address
        sent = received = 0
        counted = 0
        t_start = time.perf_counter()
        t_count = t_start + WARMUP_S
        t_end = t_count + THROUGHPUT_S
        i = 0
        cpu0 = None
        pid = relay.proc.pid
        assert pid is not None
        while True:
            now = time.perf_counter()
            if now >= t_end:
                break
            if cpu0 is None and now >= t_count:
                cpu0 = _cpu_s(pid)
            while sent - received < WINDOW:
                send(frames[i], dest)
                i = (i + 1) % len(frames)
                sent += 1
            try:
                recv(2048)
                received += 1
                if now >= t_count:
                    counted += 1
            except TimeoutError:
                received = sent  # the rest were lost on the modelled link: forgive them
        cpu = _cpu_s(pid) - (math.nan if cpu0 is None else cpu0)
        return counted / THROUGHPUT_S, cpu / max(counted, 1) * 1e6
    finally:
        relay.close()
        ground.close()
        vehicle.close()


def _added_latency_ms() -> float:
    from link_models.bands import band

    ground, vehicle = _socket(LATENCY_PERIOD_S), _socket(None)
    relay = _Relay("quiet", ground.getsockname()[1])
    try:
        frames = _frames(int(LATENCY_S / LATENCY_PERIOD_S) + 1)
        b = band("2g4")
        sent_at: dict[int, float] = {}
        delays: list[float] = []
        dest = relay.address
        vehicle.sendto(frames[0], dest)  # the position first
        time.sleep(0.1)
        t_next = time.perf_counter()
        for k, frame in enumerate(frames[1:], start=1):
            while True:  # receive until it is time to send the next one
                wait = t_next - time.perf_counter()
                if wait <= 0.0:
                    break
                ground.settimeout(wait)
                try:
                    data = ground.recv(2048)
                except TimeoutError:
                    continue
                t = time.perf_counter()
                seq = int.from_bytes(data[10:14], "little")
                if seq in sent_at:
                    modelled = b.airtime_s(len(data)) + b.latency_s
                    delays.append(t - sent_at.pop(seq) - modelled)
            sent_at[k] = time.perf_counter()
            vehicle.sendto(frame, dest)
            t_next += LATENCY_PERIOD_S
        return statistics.median(delays) * 1e3
    finally:
        relay.close()
        ground.close()
        vehicle.close()


def _loopback_us() -> float:
    a, b = _socket(None), _socket(1.0)
    try:
        dest = b.getsockname()
        out = []
        for _ in range(1000):
            t = time.perf_counter()
            a.sendto(b"x" * 40, dest)
            b.recv(2048)
            out.append(time.perf_counter() - t)
            time.sleep(0.0005)
        return statistics.median(out) * 1e6
    finally:
        a.close()
        b.close()


def run() -> dict[str, dict]:
    rate, cpu_us = _throughput()
    latency = _added_latency_ms()
    loop = _loopback_us()
    return {
        "relay_forwarded_datagrams_per_s": {"value": round(rate, -1), "unit": "datagrams/s",
                                            "target": TARGET_DATAGRAMS_PER_S, "peer": None},
        "relay_cpu_us_per_datagram": {"value": round(cpu_us, 1), "unit": "us",
                                      "target": None, "peer": None},
        "relay_added_latency_ms_median": {"value": round(latency, 3), "unit": "ms",
                                          "target": TARGET_ADDED_LATENCY_MS, "peer": None},
        "loopback_one_way_us_median": {"value": round(loop, 1), "unit": "us", "target": None,
                                       "peer": None},
    }


if __name__ == "__main__":
    for k, v in run().items():
        print(f"{k:40} {v['value']:>10} {v['unit']}")
