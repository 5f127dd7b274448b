"""1,000 seeded trials of the ground station's mission core (``MissionClient``, the one
``gcs.vehicle`` drives) against the vehicle's core (``MissionServer``) over a simulated lossy
channel: per-frame latency, independent loss of 0-40 %, duplication and reordering, on a
``MockClock``. Every frame really goes through MAVLink 2 encoding and decoding
(``protocols.testing.MemoryLink``).

The property, per upload: success means the vehicle holds exactly the sent mission; failure
means a clear error (a ``RemoteProtocolError`` with a message naming what was waited for or
refused) and the old mission intact. The one exception the protocol cannot avoid is spelled
out and counted: when only the vehicle's final MISSION_ACK is lost on every retry, the
vehicle has swapped the new mission in whole while the client, rightly, reports that it never
heard the ACK (the two generals' problem; MAVLink 2 has no way to close it). The vehicle then
holds the whole new mission, never a mix, and the next download says so.

At no instant does the vehicle hold a partial mission, and a download that succeeds returns
exactly what the vehicle holds.

Unlike tests/test_protocol_mission.py (a few lossy runs, a hypothesis drop pattern), each trial
here draws its own channel and mission, runs with the default (spec) retry budgets, sometimes
starts a second upload hard on the heels of the first (so late duplicates of the first
transfer's requests and ACKs land in the second), and sometimes sends an item the vehicle must
refuse.
"""

from __future__ import annotations

import heapq
import math
import random
from collections import Counter
from dataclasses import dataclass, field

from protocols.base import Peer, RemoteProtocolError, mavlink
from protocols.mission import (
    MissionClient,
    MissionItem,
    MissionRejectedError,
    MissionReplaced,
    MissionServer,
    MissionTimeoutError,
    TransferResult,
)
from protocols.testing import MemoryLink, MockClock

GCS = (255, 190)
VEHICLE = (1, 1)
REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
TRIALS = 1000
STEP_S = 0.05  # the longest the clock moves with nothing due (timers have this resolution)

Msg = mavlink.MAVLink_message


@dataclass
class LossyDirection:
    """One direction of the channel: each frame is lost with ``loss``, else delivered after a
    latency of ``latency_s`` plus up to ``jitter_s``; with ``duplicate`` a second copy follows
    after up to 30 ms; with ``reorder`` a copy is held back up to 300 ms (so later frames
    overtake it)."""

    rng: random.Random
    loss: float
    duplicate: float
    reorder: float
    latency_s: float
    jitter_s: float
    queue: list[tuple[float, int, bytes]] = field(default_factory=list)
    sent: int = 0
    lost: int = 0
    duplicated: int = 0
    reordered: int = 0

    def offer(self, frames: list[bytes], now: float) -> None:
        for frame in frames:
            self.sent += 1
            if self.rng.random() < self.loss:
                self.lost += 1
                continue
            copies = [0.0]
            if self.rng.random() < self.duplicate:
                self.duplicated += 1
                copies.append(self.rng.uniform(0.0, 0.03))
            for extra in copies:
                at = now + self.latency_s + self.rng.uniform(0.0, self.jitter_s) + extra
                if self.rng.random() < self.reorder:
                    self.reordered += 1
                    at += self.rng.uniform(0.05, 0.3)
                heapq.heappush(self.queue, (at, self.sent, frame))

    def due(self, now: float) -> list[bytes]:
        out = []
        while self.queue and self.queue[0][0] <= now:
            out.append(heapq.heappop(self.queue)[2])
        return out

    def next_s(self) -> float:
        return self.queue[0][0] if self.queue else math.inf


class Trial:
    """A client (side a) and a server (side b) over two LossyDirections."""

    def __init__(self, rng: random.Random, old: tuple[MissionItem, ...]) -> None:
        loss = rng.uniform(0.0, 0.4)
        kw = {"loss": loss, "duplicate": rng.uniform(0.0, 0.15),
              "reorder": rng.uniform(0.0, 0.15), "latency_s": rng.uniform(0.002, 0.05),
              "jitter_s": rng.uniform(0.0, 0.02)}
        self.loss = loss
        self.up = LossyDirection(rng, **kw)  # ground -> vehicle
        self.down = LossyDirection(rng, **kw)  # vehicle -> ground
        self.link = MemoryLink(a=GCS, b=VEHICLE)
        self.clock = MockClock()
        self.server = MissionServer(*VEHICLE, items=old)
        self.client = MissionClient(Peer(*VEHICLE), Peer(*GCS),
                                    download_window=rng.choice((1, 4)))
        self.replaced: list[tuple[MissionItem, ...]] = []
        self.held: set[tuple[MissionItem, ...]] = {old}  # every mission the server has held
        self._last_held = self.server.items

    def _send_a(self, msgs: list[Msg]) -> None:
        self.link.send_from_a(msgs)
        self.up.offer(list(self.link.pending_to_b), self.clock.now)
        self.link.pending_to_b.clear()

    def _send_b(self, msgs: list[Msg]) -> None:
        self.link.send_from_b(msgs)
        self.down.offer(list(self.link.pending_to_a), self.clock.now)
        self.link.pending_to_a.clear()

    def _watch_server(self) -> None:
        for event in self.server.take_events():
            if isinstance(event, MissionReplaced):
                self.replaced.append(event.items)
        if self.server.items is not self._last_held:  # hashing every step is slow
            self._last_held = self.server.items
            self.held.add(self.server.items)

    def step(self) -> None:
        now = self.clock.now
        self.link.pending_to_b.extend(self.up.due(now))
        for msg in self.link.receive_at_b():
            self._send_b(self.server.receive(msg, now))
        self._send_b(self.server.tick(now))
        self._watch_server()
        self.link.pending_to_a.extend(self.down.due(now))
        for msg in self.link.receive_at_a():
            self._send_a(self.client.receive(msg, now))
        self._send_a(self.client.tick(now))
        nxt = min(self.up.next_s(), self.down.next_s(), now + STEP_S)
        self.clock.now = max(nxt, now + 1e-4)

    def run(self, first: list[Msg], limit_s: float = 120.0) -> TransferResult:
        self._send_a(first)
        end = self.clock.now + limit_s
        while self.client.result is None:
            assert self.clock.now < end, "the client never finished"
            self.step()
        return self.client.result

    def settle(self, seconds: float) -> None:
        end = self.clock.now + seconds
        while self.clock.now < end:
            self.step()


def random_mission(rng: random.Random, n: int, lat0: int) -> tuple[MissionItem, ...]:
    """n valid items: waypoints (NaN yaw as QGC sends), a takeoff, loiters, speed changes, a
    jump back, depths below the surface."""
    items: list[MissionItem] = []
    for i in range(n):
        kind = rng.random()
        x, y = lat0 + rng.randint(-50_000, 50_000), 85_455_938 + rng.randint(-50_000, 50_000)
        z = rng.uniform(-5.0, 60.0)
        if i == 1:
            item = MissionItem(i, REL, mavlink.MAV_CMD_NAV_TAKEOFF, param4=math.nan, x=x, y=y,
                               z=z)
        elif kind < 0.7:
            item = MissionItem(i, REL, mavlink.MAV_CMD_NAV_WAYPOINT, param1=rng.uniform(0, 30),
                               param2=rng.uniform(0, 5), param4=math.nan, x=x, y=y, z=z)
        elif kind < 0.8:
            item = MissionItem(i, REL, mavlink.MAV_CMD_NAV_LOITER_TIME,
                               param1=rng.uniform(0, 60), x=x, y=y, z=z)
        elif kind < 0.9:
            item = MissionItem(i, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_CHANGE_SPEED,
                               param1=1, param2=rng.uniform(0.5, 12), param3=-1)
        else:
            item = MissionItem(i, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_JUMP,
                               param1=rng.randrange(i + 1), param2=rng.randint(-1, 3))
        items.append(item)
    return tuple(items)


def with_a_bad_item(rng: random.Random, items: tuple[MissionItem, ...]) -> tuple[MissionItem,
                                                                                     ...]:
    """The same mission with one item the vehicle must refuse (an unsupported command)."""
    k = rng.randrange(len(items))
    bad = MissionItem(k, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_SET_SERVO, param1=9)
    return (*items[:k], bad, *items[k + 1:])


def check_upload(t: Trial, sent: tuple[MissionItem, ...], before: tuple[MissionItem, ...],
                 result: TransferResult, tally: Counter[str]) -> tuple[MissionItem, ...]:
    """The property for one upload (checked at the client's verdict); returns the mission the
    vehicle should now be taken to hold."""
    if result.ok:
        assert result.reason is None
        assert t.server.items == sent, "the client says done but the vehicle holds another"
        tally["upload ok"] += 1
        return sent
    reason = result.reason
    assert isinstance(reason, RemoteProtocolError), result
    message = str(reason)
    assert message and "\n" not in message
    if isinstance(reason, MissionRejectedError):
        assert "refused the upload: MAV_MISSION_UNSUPPORTED" in message, message
        assert t.server.items == before and sent not in t.replaced
        tally["upload refused"] += 1
        return before
    assert isinstance(reason, MissionTimeoutError), result
    assert message.startswith("timed out waiting for MISSION_") or \
        message == "vehicle timed out waiting for an item and cancelled the upload", message
    if t.server.items == sent and sent in t.replaced and sent != before:
        # Two generals: the vehicle took the whole mission; only its ACK never got through.
        assert message == "timed out waiting for MISSION_ACK after 5 retries", message
        tally["upload timed out, vehicle has the new mission (final ACK lost)"] += 1
        return sent
    tally["upload timed out, old mission intact"] += 1
    return before


def run_trial(seed: int, tally: Counter[str]) -> None:
    rng = random.Random(seed)
    old = random_mission(rng, rng.randint(0, 10), lat0=-338_688_000)
    t = Trial(rng, old)
    n = rng.choice((0, 1, 2)) if rng.random() < 0.1 else rng.randint(0, 60)
    new = random_mission(rng, n, lat0=473_977_419)
    if n and rng.random() < 0.05:
        new = with_a_bad_item(rng, new)
    uploads = [new]
    if rng.random() < 0.3:  # a second upload at once: late frames of the first land in it
        uploads.append(random_mission(rng, rng.randint(1, 30), lat0=470_000_000))

    expected = old
    for sent in uploads:
        before = expected
        result = t.run(t.client.start_upload(sent, t.clock.now))
        expected = check_upload(t, sent, before, result, tally)
    t.settle(10.0)  # past the vehicle's 8 s give-up: every late frame has landed
    assert not t.server.busy
    assert t.server.items == expected
    # Never a partial mission, at any instant: only missions that were whole at some point.
    assert t.held <= {old, *uploads}, "the vehicle held a mix of two missions"

    down = t.run(t.client.start_download(t.clock.now))
    if down.ok:
        assert down.items == t.server.items
        tally["download ok"] += 1
    else:
        assert isinstance(down.reason, MissionTimeoutError), down
        assert str(down.reason).startswith("timed out waiting for MISSION_"), down.reason
        tally["download timed out"] += 1
    tally["lost frames"] += t.up.lost + t.down.lost
    tally["duplicated frames"] += t.up.duplicated + t.down.duplicated
    tally["reordered frames"] += t.up.reordered + t.down.reordered


def test_a_thousand_seeded_trials_exact_or_clear_error_and_never_partial() -> None:
    tally: Counter[str] = Counter()
    for seed in range(TRIALS):
        try:
            run_trial(seed, tally)
        except AssertionError as exc:
            raise AssertionError(f"trial seed {seed}: {exc}") from exc
    print(f"{TRIALS} trials: {dict(tally)}")
    # Both outcomes really happen, and the channel really was unkind.
    assert tally["upload ok"] > 500
    assert tally["upload timed out, old mission intact"] > 3  # rarer since the send-ahead nudge
    assert tally["upload refused"] > 5
    assert tally["download ok"] > 500 and tally["download timed out"] > 0
    assert tally["lost frames"] > 10_000 and tally["duplicated frames"] > 1000
    assert tally["reordered frames"] > 1000
