"""Packet-channel speed: the per-packet decision of ``link_models.channel.BandChannel``.

Method: a channel per case is warmed up, then ``downlink()`` is timed with
time.perf_counter over batches of 500 packets (two air times apart, so the queue never fills),
with ``tick()`` every 10 packets as the SITL does; the median over 200 batches of the mean time
per packet is reported in microseconds (lower is better; target ≤ 20 µs). Also: one full
link-budget recomputation (what a geometry change costs, at most every
``refresh_interval_s``).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from link_models.budget import LinkGeometry, link_budget, path_loss
from link_models.channel import BandChannel
from link_models.faults import make_fault
from link_models.media import medium

TARGET_US = 20.0
BATCH = 500
BATCHES = 200


def _per_packet_us(ch: BandChannel, frame: bytes, moving: bool = False) -> float:
    t = 0.0
    times = []
    # Space packets by twice their air time so the queue never fills (a drop is cheaper).
    spacing = 2.0 * ch.band.airtime_s(len(frame))
    for k in range(BATCHES + 5):  # the first five batches warm up
        t0 = time.perf_counter()
        for i in range(BATCH):
            t += spacing
            if moving:
                ch.update_geometry(LinkGeometry((20.0 + 1e-3 * i, 0.0, -5.0)))
            ch.downlink(frame, t)
            if i % 10 == 0:
                ch.tick(t)
        if k >= 5:
            times.append((time.perf_counter() - t0) / BATCH * 1e6)
    return statistics.median(times)


def _budget_us() -> float:
    fresh = medium("fresh")
    g = LinkGeometry.at(30.0, depth_m=2.0)
    times = []
    for _ in range(50):
        t0 = time.perf_counter()
        for _ in range(100):
            p = path_loss("40m", g, fresh)
            link_budget("40m", g, fresh, "down", path=p)
            link_budget("40m", g, fresh, "up", path=p)
        times.append((time.perf_counter() - t0) / 100 * 1e6)
    return statistics.median(times)


def run() -> dict[str, dict]:
    frame = bytes(40)  # ATTITUDE over MAVLink 2
    cases = {
        "link_decision_us_2g4_air": (BandChannel(
            "2g4", np.random.default_rng(1), geometry=LinkGeometry.at(60.0, height_m=5.0)),
            False),
        "link_decision_us_40m_submerged": (BandChannel(
            "40m", np.random.default_rng(1), geometry=LinkGeometry.at(20.0, depth_m=2.0)),
            False),
        "link_decision_us_2g4_moving_vehicle": (BandChannel(
            "2g4", np.random.default_rng(1), geometry=LinkGeometry.at(20.0, height_m=5.0)),
            True),
    }
    faulty = BandChannel("2g4", np.random.default_rng(1),
                         geometry=LinkGeometry.at(60.0, height_m=5.0))
    for f in (make_fault("corrupt", probability=0.1), make_fault("duplicate", probability=0.1),
              make_fault("reorder", probability=0.1), make_fault("degrade", extra_loss_db=1.0)):
        faulty.add_fault(f)
    cases["link_decision_us_2g4_with_faults"] = (faulty, False)
    results: dict[str, dict] = {}
    for name, (ch, moving) in cases.items():
        results[name] = {"value": round(_per_packet_us(ch, frame, moving), 2), "unit": "us",
                         "target": TARGET_US, "peer": None}
    results["link_budget_recompute_us"] = {"value": round(_budget_us(), 1), "unit": "us",
                                           "target": None, "peer": None}
    return results


if __name__ == "__main__":
    for k, v in run().items():
        print(f"{k:40} {v['value']:>8} {v['unit']}")
