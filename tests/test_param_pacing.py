"""A full parameter download over the 40 MHz radio: the SITL paces its PARAM_VALUE stream by
the radio's free transmit buffer (as SiK flow control paces MAVProxy and ArduPilot), so every
parameter arrives and the bounded queue drops nothing."""

from __future__ import annotations

import socket

from firmware_sim.sitl.udp import Address
from firmware_sim.sitl.vehicle import PARAM_QUEUE_SHARE, SitlConfig, build_sitl
from protocols.base import mavlink as m


def test_a_param_list_over_40m_arrives_whole_with_no_queue_drop() -> None:
    sinks = {}
    for link in ("2g4", "40m", "wired"):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        sinks[link] = s
    sitl = build_sitl(SitlConfig(outs={k: Address("127.0.0.1", s.getsockname()[1])
                                 for k, s in sinks.items()}))
    try:
        for _ in range(400):
            sitl.step()
        ground = m.MAVLink(None, srcSystem=255, srcComponent=190)
        vehicle = sitl.endpoints["40m"].port.local_address
        sinks["40m"].sendto(bytes(m.MAVLink_param_request_list_message(1, 1).pack(ground)),
                            (vehicle.host, vehicle.port))
        channel = sitl.channels["40m"]
        decoder = m.MAVLink(None)
        seen: set[int] = set()
        count = None
        peak = 0
        retried: set[int] = set()
        list_done_s: float | None = None
        last_new_s = 0.0
        for i in range(400 * 30):  # 30 s simulated at most
            sitl.step()
            peak = max(peak, channel.queue_bytes("down"))
            if i % 40:
                continue
            while True:
                try:
                    data = sinks["40m"].recv(65535)
                except BlockingIOError:
                    break
                for msg in decoder.parse_buffer(data) or []:
                    if msg.get_type() == "PARAM_VALUE":
                        if msg.param_index not in seen:
                            last_new_s = sitl.time_s
                        seen.add(msg.param_index)
                        count = msg.param_count
            if count is not None and len(seen) == count:
                break
            server = sitl.param_servers["40m"]
            if count is not None and not server.streaming and sitl.time_s - last_new_s > 1.0:
                # As a ground station does: ask again for what the channel lost on the way
                # (bit errors, not the queue: that is checked below).
                if list_done_s is None:
                    list_done_s = last_new_s
                for index in sorted(set(range(count)) - seen - retried):
                    retried.add(index)
                    sinks["40m"].sendto(bytes(m.MAVLink_param_request_read_message(
                        1, 1, b"", index).pack(ground)), (vehicle.host, vehicle.port))
        stats = channel.stats("down")
        assert count is not None and count >= 40
        # All at once (37-byte frames) would not fit in the 1024-byte buffer: pacing is needed.
        assert 37 * count > channel.band.queue_bytes
        assert seen == set(range(count)), f"{len(seen)} of {count} by {sitl.time_s:.1f} s"
        assert stats.dropped_queue == 0
        assert peak <= channel.band.queue_bytes
        assert len(retried) <= stats.lost  # only what the channel lost was asked again
        # 9.6 kb/s: the list takes about 2.3 s, not one 10 ms tick.
        done = list_done_s if list_done_s is not None else last_new_s
        assert 1.0 + 1.0 < done < 1.0 + 10.0
        assert PARAM_QUEUE_SHARE < 1.0
    finally:
        sitl.close()
        for s in sinks.values():
            s.close()
