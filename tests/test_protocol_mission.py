"""The mission protocol cores: client against server over a real MAVLink 2 memory link,
clean and lossy, plus the server's and the validator's rules one by one."""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocols.base import LocalProtocolError, Peer, mavlink
from protocols.mission import (
    DEFAULT_COMMANDS,
    MissionCleared,
    MissionClient,
    MissionItem,
    MissionRejectedError,
    MissionReplaced,
    MissionServer,
    MissionTimeoutError,
    MissionTimeouts,
    Operation,
    TransferResult,
    UploadFailed,
    validate_item,
)
from protocols.testing import MemoryLink, MockClock

GCS = (255, 190)
VEHICLE = (1, 1)
REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
NAN = math.nan

Msg = mavlink.MAVLink_message


def waypoints(n: int, *, lat0: int = 473977419, z: float = 10.0) -> list[MissionItem]:
    """n waypoints on a line (item 0 stands for home), with a NaN yaw as QGC sends."""
    return [
        MissionItem(
            seq=i,
            frame=REL,
            command=mavlink.MAV_CMD_NAV_WAYPOINT,
            param1=float(i % 3),
            param2=2.5,
            param4=NAN,
            x=lat0 + 1000 * i,
            y=85455938 - 700 * i,
            z=z - 0.25 * i,  # goes negative: the aquatic legs are below the surface
        )
        for i in range(n)
    ]


OLD = tuple(waypoints(3, lat0=-338688000))


# ---------------------------------------------------------------------------------------------
# A test bench: client on side a, server on side b, and an optionally unkind channel between.


@dataclass
class Chaos:
    """Drops, duplicates and delays (hence reorders) frames in one direction, seeded."""

    rng: random.Random
    drop: float = 0.0
    duplicate: float = 0.0
    late: float = 0.0
    held: list[bytes] = field(default_factory=list)
    pattern: Sequence[bool] | None = None  # if set, drop frame i when pattern[i % len]
    sent: int = 0

    def apply(self, queue: deque[bytes]) -> None:
        fresh, queue_out, held_next = list(queue), [], []
        queue.clear()
        for frame in fresh:
            self.sent += 1
            if self.pattern is not None:
                if self.pattern[(self.sent - 1) % len(self.pattern)]:
                    continue
            elif self.rng.random() < self.drop:
                continue
            copies = 2 if self.rng.random() < self.duplicate else 1
            for _ in range(copies):
                (held_next if self.rng.random() < self.late else queue_out).append(frame)
        # What was held last time arrives after this round's fresh frames: reordering.
        queue.extend(queue_out + self.held)
        self.held = held_next


class Bench:
    def __init__(
        self,
        server: MissionServer | None = None,
        client: MissionClient | None = None,
        up: Chaos | None = None,
        down: Chaos | None = None,
        step_s: float = 0.02,
        check: Callable[[MissionServer], None] | None = None,
    ) -> None:
        self.link = MemoryLink(a=GCS, b=VEHICLE)
        self.clock = MockClock()
        self.server = server if server is not None else MissionServer(*VEHICLE, items=OLD)
        self.client = client if client is not None else MissionClient(Peer(*VEHICLE), Peer(*GCS))
        self.up, self.down = up, down
        self.step_s = step_s
        self.check = check
        self.to_vehicle: list[Msg] = []  # every message the server received
        self.to_gcs: list[Msg] = []  # every message the client received

    def step(self) -> None:
        now = self.clock.now
        if self.up is not None:
            self.up.apply(self.link.pending_to_b)
        for msg in self.link.receive_at_b():
            self.to_vehicle.append(msg)
            self.link.send_from_b(self.server.receive(msg, now))
            if self.check is not None:
                self.check(self.server)
        self.link.send_from_b(self.server.tick(now))
        if self.check is not None:
            self.check(self.server)
        if self.down is not None:
            self.down.apply(self.link.pending_to_a)
        for msg in self.link.receive_at_a():
            self.to_gcs.append(msg)
            self.link.send_from_a(self.client.receive(msg, now))
        self.link.send_from_a(self.client.tick(now))
        self.clock.advance(self.step_s)

    def run(self, first: Iterable[Msg], limit_s: float = 600.0) -> TransferResult:
        self.link.send_from_a(first)
        end = self.clock.now + limit_s
        while self.client.result is None:
            assert self.clock.now < end, "the client never finished"
            self.step()
        return self.client.result

    def settle(self, seconds: float) -> None:
        """Keep both sides running (late frames, server timers) with no operation started."""
        end = self.clock.now + seconds
        while self.clock.now < end:
            self.step()

    def upload(self, items: Sequence[MissionItem], **kw: object) -> TransferResult:
        return self.run(self.client.start_upload(items, self.clock.now, **kw))  # type: ignore[arg-type]

    def download(self, **kw: object) -> TransferResult:
        return self.run(self.client.start_download(self.clock.now, **kw))  # type: ignore[arg-type]


def kinds(msgs: Iterable[Msg]) -> list[str]:
    return [m.get_type() for m in msgs]


# ---------------------------------------------------------------------------------------------
# Clean link


@pytest.mark.parametrize("n", [1, 10, 300])
@pytest.mark.parametrize("window", [1, 5])
def test_upload_then_download_round_trips_exactly(n: int, window: int) -> None:
    bench = Bench(client=MissionClient(Peer(*VEHICLE), Peer(*GCS), download_window=window))
    items = waypoints(n)
    up = bench.upload(items)
    assert up == TransferResult(Operation.UPLOAD, True, mavlink.MAV_MISSION_ACCEPTED)
    assert bench.server.items == tuple(items)
    assert bench.server.take_events() == [MissionReplaced(tuple(items), Peer(*GCS))]
    down = bench.download()
    assert down.ok and down.operation is Operation.DOWNLOAD
    assert down.items == tuple(items)
    # The client ends a download with MISSION_ACK, and asks with MISSION_REQUEST_INT only.
    bench.settle(0.1)
    assert kinds(bench.to_vehicle)[-1] == "MISSION_ACK"
    assert "MISSION_REQUEST" not in kinds(bench.to_vehicle)


def test_items_survive_the_wire_bit_for_bit() -> None:
    item = MissionItem(7, REL, 16, 1, 0, 0.1, -2.5, 3.0, NAN, 900000000, -1800000000, -1.5)
    link = MemoryLink()
    link.send_from_a([item.to_message(Peer(1, 1))])
    (msg,) = link.receive_at_b()
    assert msg.get_type() == "MISSION_ITEM_INT"
    assert MissionItem.from_message(msg) == item
    assert item.param1 != 0.1 and abs(item.param1 - 0.1) < 1e-8  # rounded to float32 at once


def test_clear() -> None:
    bench = Bench()
    result = bench.run(bench.client.start_clear(bench.clock.now))
    assert result.ok and result.operation is Operation.CLEAR
    assert bench.server.items == ()
    assert bench.server.take_events() == [MissionCleared(Peer(*GCS))]
    assert bench.download().items == ()


def test_upload_of_nothing_clears() -> None:
    bench = Bench()
    assert bench.upload([]).ok
    assert bench.server.items == ()
    assert bench.server.take_events() == [MissionCleared(Peer(*GCS))]


def test_set_current() -> None:
    bench = Bench()
    result = bench.run(bench.client.start_set_current(2, bench.clock.now))
    assert result.ok and result.operation is Operation.SET_CURRENT
    assert bench.server.current == 2
    current = [m for m in bench.to_gcs if m.get_type() == "MISSION_CURRENT"][-1]
    assert (current.seq, current.total) == (2, len(OLD) - 1)  # total leaves out home
    bad = bench.run(bench.client.start_set_current(9, bench.clock.now))
    assert not bad.ok and bad.result == mavlink.MAV_MISSION_INVALID_SEQUENCE
    assert isinstance(bad.reason, MissionRejectedError)
    assert bench.server.current == 2


def test_server_set_current_api() -> None:
    server = MissionServer(items=OLD)
    assert server.current == 0
    assert server.set_current(1) and server.current == 1
    assert not server.set_current(3) and server.current == 1
    msg = server.current_message()
    assert msg.get_type() == "MISSION_CURRENT" and msg.seq == 1
    assert MissionServer().current_message().total == 0xFFFF  # no mission
    assert server.take_events()[-1].seq == 1


@pytest.mark.parametrize(
    "mission_type", [mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_RALLY]
)
def test_fence_and_rally_are_unsupported(mission_type: int) -> None:
    bench = Bench()
    fence = [replace(i, mission_type=mission_type) for i in waypoints(2)]
    for result in (
        bench.upload(fence, mission_type=mission_type),
        bench.download(mission_type=mission_type),
        bench.run(bench.client.start_clear(bench.clock.now, mission_type=mission_type)),
    ):
        assert not result.ok
        assert result.result == mavlink.MAV_MISSION_UNSUPPORTED
        assert result.mission_type == mission_type
    acks = [m for m in bench.to_gcs if m.get_type() == "MISSION_ACK"]
    assert acks and all(a.mission_type == mission_type for a in acks)
    assert bench.server.items == OLD


def test_clear_all_types() -> None:
    server = MissionServer(items=OLD)
    link = MemoryLink()
    link.send_from_a(
        [mavlink.MAVLink_mission_clear_all_message(1, 1, mavlink.MAV_MISSION_TYPE_ALL)]
    )
    (reply,) = server.receive(link.receive_at_b()[0], 0.0)
    assert reply.get_type() == "MISSION_ACK" and reply.type == mavlink.MAV_MISSION_ACCEPTED
    assert reply.mission_type == mavlink.MAV_MISSION_TYPE_ALL
    assert server.items == ()


# ---------------------------------------------------------------------------------------------
# Lossy links

# The spec's budgets (5 retries; ArduPilot's 8 s) are for occasional loss. At 30 % loss each
# way an exchange succeeds 49 % of the time, so one item exhausts 6 tries with p = 0.51**6 =
# 1.8 % and a 40-item mission would usually fail: these runs use a patient profile instead,
# which is what the ground station does on a known-bad link. The property test below runs the
# default budgets and checks the failure mode instead.
PATIENT_CLIENT = MissionTimeouts(retries=25)
PATIENT_GIVE_UP_S = 40.0


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("window", [1, 5])
def test_lossy_link_still_transfers_exactly(seed: int, window: int) -> None:
    rng = random.Random(seed)
    server = MissionServer(*VEHICLE, items=OLD, give_up_s=PATIENT_GIVE_UP_S)
    client = MissionClient(
        Peer(*VEHICLE), Peer(*GCS), timeouts=PATIENT_CLIENT, download_window=window
    )
    items = waypoints(40)

    def never_partial(s: MissionServer) -> None:
        assert s.items in (OLD, tuple(items))

    bench = Bench(
        server,
        client,
        up=Chaos(rng, drop=0.3, duplicate=0.1, late=0.1),
        down=Chaos(rng, drop=0.3, duplicate=0.1, late=0.1),
        step_s=0.05,
        check=never_partial,
    )
    up = bench.upload(items)
    assert up.ok, up
    assert server.items == tuple(items)
    bench.settle(2.0)  # late duplicates of the upload drain away
    down = bench.download()
    assert down.ok, down
    assert down.items == tuple(items)
    # The link really was lossy and the cores really did retransmit.
    requests = kinds(bench.to_vehicle).count("MISSION_REQUEST_INT") + kinds(bench.to_gcs).count(
        "MISSION_REQUEST_INT"
    )
    assert requests > 80 + 10


item_strategy = st.builds(
    lambda seq, lat, lon, z, hold: MissionItem(
        seq, REL, mavlink.MAV_CMD_NAV_WAYPOINT, param1=hold, param4=NAN, x=lat, y=lon, z=z
    ),
    st.just(0),
    st.integers(-900000000, 900000000),
    st.integers(-1800000000, 1800000000),
    st.floats(-50, 120, width=32),
    st.floats(0, 60, width=32),
)


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
@given(
    items=st.lists(item_strategy, max_size=8),
    drops_up=st.lists(st.booleans(), min_size=1, max_size=24),
    drops_down=st.lists(st.booleans(), min_size=1, max_size=24),
    seed=st.integers(0, 2**16),
)
def test_property_transfer_is_exact_or_times_out_and_never_partial(
    items: list[MissionItem], drops_up: list[bool], drops_down: list[bool], seed: int
) -> None:
    new = tuple(replace(item, seq=i) for i, item in enumerate(items))
    seen: list[tuple[MissionItem, ...]] = []

    def never_partial(s: MissionServer) -> None:
        assert s.items in (OLD, new)
        seen.append(s.items)

    rng = random.Random(seed)
    bench = Bench(
        up=Chaos(rng, pattern=drops_up, duplicate=0.05),
        down=Chaos(rng, pattern=drops_down, duplicate=0.05),
        step_s=0.1,
        check=never_partial,
    )
    up = bench.upload(new)
    if up.ok:
        assert bench.server.items == new
    else:
        assert isinstance(up.reason, MissionTimeoutError), up
        assert "timed out" in str(up.reason)
    bench.settle(10.0)  # past the server's 8 s give-up
    assert not bench.server.busy
    assert bench.server.items in (OLD, new)
    down = bench.download()
    if down.ok:
        assert down.items == bench.server.items
    else:
        assert isinstance(down.reason, MissionTimeoutError), down


# ---------------------------------------------------------------------------------------------
# The server, message by message


class Peer2:
    """A hand-driven peer: encodes what we write, decodes what the server answers."""

    def __init__(self, server: MissionServer, ids: tuple[int, int] = GCS) -> None:
        self.server = server
        self.link = MemoryLink(a=ids, b=VEHICLE)
        self.ids = ids

    def send(self, msg: Msg, now: float = 0.0) -> list[Msg]:
        self.link.send_from_a([msg])
        out: list[Msg] = []
        for m in self.link.receive_at_b():
            out += self.server.receive(m, now)
        self.link.send_from_b(out)
        return self.link.receive_at_a()

    def tick(self, now: float) -> list[Msg]:
        self.link.send_from_b(self.server.tick(now))
        return self.link.receive_at_a()

    def count(self, n: int, now: float = 0.0) -> list[Msg]:
        return self.send(mavlink.MAVLink_mission_count_message(1, 1, n, 0), now)

    def item(self, item: MissionItem, now: float = 0.0, legacy: bool = False) -> list[Msg]:
        return self.send(item.to_message(Peer(1, 1), legacy=legacy), now)


def only(msgs: list[Msg], kind: str) -> Msg:
    assert kinds(msgs) == [kind], kinds(msgs)
    return msgs[0]


def test_upload_is_driven_by_the_server_and_replies_go_to_the_requester() -> None:
    server = MissionServer(items=OLD)
    peer = Peer2(server, ids=(42, 77))
    items = waypoints(3)
    req = only(peer.count(3), "MISSION_REQUEST_INT")
    assert (req.seq, req.target_system, req.target_component) == (0, 42, 77)
    for i, item in enumerate(items[:-1]):
        req = only(peer.item(item), "MISSION_REQUEST_INT")
        assert (req.seq, req.target_system, req.target_component) == (i + 1, 42, 77)
    ack = only(peer.item(items[-1]), "MISSION_ACK")
    assert (ack.type, ack.target_system, ack.target_component) == (0, 42, 77)
    count = only(peer.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0)), "MISSION_COUNT")
    assert (count.count, count.target_system, count.target_component) == (3, 42, 77)
    got = only(
        peer.send(mavlink.MAVLink_mission_request_int_message(1, 1, 2, 0)), "MISSION_ITEM_INT"
    )
    assert (got.target_system, got.target_component) == (42, 77)
    nack = only(peer.send(mavlink.MAVLink_mission_request_int_message(1, 1, 3, 0)), "MISSION_ACK")
    assert nack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    assert (nack.target_system, nack.target_component) == (42, 77)


def test_messages_for_another_vehicle_are_ignored() -> None:
    peer = Peer2(MissionServer(items=OLD))
    assert peer.send(mavlink.MAVLink_mission_request_list_message(2, 1, 0)) == []
    assert peer.send(mavlink.MAVLink_mission_count_message(1, 5, 3, 0)) == []
    assert len(peer.send(mavlink.MAVLink_mission_request_list_message(0, 0, 0))) == 1


def test_duplicates_ignored_out_of_order_rerequested() -> None:
    server = MissionServer(items=OLD)
    peer = Peer2(server)
    items = waypoints(4)
    peer.count(4)
    assert only(peer.item(items[0]), "MISSION_REQUEST_INT").seq == 1
    assert peer.item(items[0]) == []  # duplicate
    assert only(peer.item(items[2]), "MISSION_REQUEST_INT").seq == 1  # ahead: ask again
    for item in items[1:3]:
        peer.item(item)
    only(peer.item(items[3]), "MISSION_ACK")
    assert server.items == tuple(items)


def test_repeated_final_item_gets_the_ack_again() -> None:
    server = MissionServer(items=OLD)
    peer = Peer2(server)
    items = waypoints(2)
    peer.count(2)
    peer.item(items[0])
    assert only(peer.item(items[1]), "MISSION_ACK").type == 0
    assert len(server.take_events()) == 1
    assert only(peer.item(items[1]), "MISSION_ACK").type == 0  # our ACK was lost
    assert server.take_events() == []  # not replaced twice
    assert peer.item(items[0]) == []  # anything else is stale


def test_rerequest_after_1s_and_give_up_after_8s_keeps_the_old_mission() -> None:
    server = MissionServer(items=OLD)
    peer = Peer2(server)
    items = waypoints(10)
    peer.count(10, now=0.0)
    for i, item in enumerate(items[:5]):  # the client goes away after half the items
        peer.item(item, now=0.125 * i)
    last = 0.5  # times in binary fractions, so the 1 s and 8 s boundaries are exact
    rerequests: list[float] = []
    t = last
    while t < last + 7.875:
        t += 0.125
        out = peer.tick(t)
        rerequests += [t for m in out if m.get_type() == "MISSION_REQUEST_INT" and m.seq == 5]
        assert "MISSION_ACK" not in kinds(out)
    assert server.busy
    assert rerequests == pytest.approx([last + k for k in range(1, 8)])  # every 1.0 s
    ack = only(peer.tick(last + 8.0), "MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert (ack.target_system, ack.target_component) == GCS
    assert server.items == OLD and not server.busy
    (failed,) = server.take_events()
    assert isinstance(failed, UploadFailed) and failed.result == ack.type
    assert isinstance(failed.reason, MissionTimeoutError)
    # The client comes back with its last item: it is told the upload was cancelled.
    assert only(peer.item(items[4], now=20.0), "MISSION_ACK").type == ack.type


def test_interrupted_client_upload_leaves_the_old_mission() -> None:
    bench = Bench()
    items = waypoints(10)
    bench.link.send_from_a(bench.client.start_upload(items, bench.clock.now))
    while not any(m.get_type() == "MISSION_ITEM_INT" and m.seq == 4 for m in bench.to_vehicle):
        bench.step()
    gone_at = bench.clock.now
    cancelled: list[Msg] = []
    while bench.clock.now < gone_at + 9.0:  # the ground station stops answering
        bench.link.pending_to_a.clear()
        bench.link.send_from_b(bench.server.tick(bench.clock.now))
        cancelled += [m for m in bench.link.receive_at_a() if m.get_type() == "MISSION_ACK"]
        bench.clock.advance(0.05)
    assert [m.type for m in cancelled] == [mavlink.MAV_MISSION_OPERATION_CANCELLED]
    assert bench.server.items == OLD
    assert isinstance(bench.server.take_events()[-1], UploadFailed)


def test_same_peer_restarts_and_another_peer_is_denied() -> None:
    server = MissionServer(items=OLD)
    a, b = Peer2(server, ids=GCS), Peer2(server, ids=(250, 1))
    items = waypoints(3)
    a.count(3)
    a.item(items[0])
    deny = only(b.count(2), "MISSION_ACK")
    assert deny.type == mavlink.MAV_MISSION_DENIED
    assert (deny.target_system, deny.target_component) == (250, 1)
    clear_deny = only(b.send(mavlink.MAVLink_mission_clear_all_message(1, 1, 0)), "MISSION_ACK")
    assert clear_deny.type == mavlink.MAV_MISSION_DENIED
    # Another peer may still read, and reads the old mission whole.
    assert (
        only(b.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0)), "MISSION_COUNT").count
        == 3
    )
    assert only(a.count(3), "MISSION_REQUEST_INT").seq == 0  # restart
    for item in items[:-1]:
        a.item(item)
    only(a.item(items[-1]), "MISSION_ACK")
    assert server.items == tuple(items)


def test_second_client_over_its_own_link_is_denied_mid_upload() -> None:
    bench = Bench()
    other = Peer2(bench.server, ids=(250, 1))
    items = waypoints(20)
    bench.link.send_from_a(bench.client.start_upload(items, bench.clock.now))
    for _ in range(5):
        bench.step()
    assert bench.server.busy
    assert only(other.count(5, bench.clock.now), "MISSION_ACK").type == mavlink.MAV_MISSION_DENIED
    assert bench.run([]).ok
    assert bench.server.items == tuple(items)


def test_client_cancel_mid_upload_keeps_the_old_mission() -> None:
    bench = Bench()
    bench.link.send_from_a(bench.client.start_upload(waypoints(10), bench.clock.now))
    for _ in range(4):
        bench.step()
    bench.link.send_from_a(bench.client.cancel(bench.clock.now))
    result = bench.client.result
    assert result is not None and not result.ok and result.reason is None
    bench.settle(0.5)
    assert not bench.server.busy and bench.server.items == OLD
    assert isinstance(bench.server.take_events()[-1], UploadFailed)


def test_legacy_messages_are_answered_in_kind() -> None:
    server = MissionServer(items=OLD)
    peer = Peer2(server)
    legacy = only(peer.send(mavlink.MAVLink_mission_request_message(1, 1, 1, 0)), "MISSION_ITEM")
    assert legacy.x == pytest.approx(OLD[1].x / 1e7, abs=1e-5)  # float32 degrees
    assert (
        only(
            peer.send(mavlink.MAVLink_mission_request_int_message(1, 1, 1, 0)), "MISSION_ITEM_INT"
        ).x
        == OLD[1].x
    )
    # A peer (MAVProxy) answering our MISSION_REQUEST_INT with a MISSION_ITEM.
    items = waypoints(2)
    peer.count(2)
    peer.item(items[0], legacy=True)
    only(peer.item(items[1], legacy=True), "MISSION_ACK")
    for got, sent in zip(server.items, items, strict=True):
        assert abs(got.x - sent.x) <= 50 and abs(got.y - sent.y) <= 50  # float32 on the wire
        assert replace(got, x=sent.x, y=sent.y) == sent


def test_client_answers_a_legacy_request_with_a_legacy_item() -> None:
    client = MissionClient(Peer(*VEHICLE))
    client.start_upload(waypoints(2), 0.0)
    link = MemoryLink(a=VEHICLE, b=GCS)
    link.send_from_a([mavlink.MAVLink_mission_request_message(255, 190, 1, 0)])
    (reply,) = client.receive(link.receive_at_b()[0], 0.1)
    assert reply.get_type() == "MISSION_ITEM" and reply.seq == 1
    assert reply.x == pytest.approx(waypoints(2)[1].x / 1e7)


# ---------------------------------------------------------------------------------------------
# Validation


def wp(**kw: object) -> MissionItem:
    return replace(waypoints(1)[0], **kw)  # type: ignore[arg-type]


M = mavlink
MISSION_FRAME = mavlink.MAV_FRAME_MISSION

INVALID_CASES = [
    ("nan param1", wp(param1=NAN), M.MAV_MISSION_INVALID_PARAM1),
    ("nan param2", wp(param2=NAN), M.MAV_MISSION_INVALID_PARAM2),
    ("nan param3", wp(param3=NAN), M.MAV_MISSION_INVALID_PARAM3),
    (
        "nan param4 of a delay",
        MissionItem(0, MISSION_FRAME, M.MAV_CMD_NAV_DELAY, param4=NAN),
        M.MAV_MISSION_INVALID_PARAM4,
    ),
    ("nan z", wp(z=NAN), M.MAV_MISSION_INVALID_PARAM7),
    ("lat > 90", wp(x=900000001), M.MAV_MISSION_INVALID_PARAM5_X),
    ("lat < -90", wp(x=-910000000), M.MAV_MISSION_INVALID_PARAM5_X),
    ("lon > 180", wp(y=1800000001), M.MAV_MISSION_INVALID_PARAM6_Y),
    ("lon < -180", wp(y=-2000000000), M.MAV_MISSION_INVALID_PARAM6_Y),
    ("unsupported command", wp(command=M.MAV_CMD_DO_SET_SERVO), M.MAV_MISSION_UNSUPPORTED),
    ("local frame", wp(frame=M.MAV_FRAME_LOCAL_NED), M.MAV_MISSION_UNSUPPORTED_FRAME),
    (
        "terrain frame",
        wp(frame=M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT),
        M.MAV_MISSION_UNSUPPORTED_FRAME,
    ),
    (
        "jump past the end",
        MissionItem(0, MISSION_FRAME, M.MAV_CMD_DO_JUMP, param1=7, param2=1),
        M.MAV_MISSION_INVALID_PARAM1,
    ),
]


@pytest.mark.parametrize(
    ("bad", "expected"), [c[1:] for c in INVALID_CASES], ids=[c[0] for c in INVALID_CASES]
)
def test_invalid_item_is_refused_with_its_result_and_the_old_mission_stays(
    bad: MissionItem, expected: int
) -> None:
    items = waypoints(3)
    items[1] = replace(bad, seq=1)
    assert validate_item(items[1], DEFAULT_COMMANDS, count=3) == expected
    bench = Bench()
    result = bench.upload(items)
    assert not result.ok
    assert result.result == expected
    assert isinstance(result.reason, MissionRejectedError)
    assert bench.server.items == OLD
    (failed,) = bench.server.take_events()
    assert isinstance(failed, UploadFailed) and failed.result == expected
    # The vehicle stopped asking after the bad item.
    assert max(m.seq for m in bench.to_gcs if m.get_type() == "MISSION_REQUEST_INT") == 1


VALID_CASES = [
    ("nan yaw on a waypoint", wp(param4=NAN)),
    ("takeoff here (0, 0)", MissionItem(0, REL, M.MAV_CMD_NAV_TAKEOFF, param4=NAN, z=5.0)),
    ("land here", MissionItem(0, REL, M.MAV_CMD_NAV_LAND, param4=NAN)),
    (
        "rtl with empty NaN params",
        MissionItem(0, MISSION_FRAME, 20, 0, 1, NAN, NAN, NAN, NAN, 0, 0, NAN),
    ),
    ("edge of the map", wp(x=-900000000, y=1800000000)),
    ("jump back", MissionItem(0, MISSION_FRAME, M.MAV_CMD_DO_JUMP, param1=1, param2=3)),
    (
        "speed",
        MissionItem(0, MISSION_FRAME, M.MAV_CMD_DO_CHANGE_SPEED, param1=1, param2=2, param3=-1),
    ),
    ("aquatic waypoint", wp(z=-1.5)),
]


@pytest.mark.parametrize("item", [c[1] for c in VALID_CASES], ids=[c[0] for c in VALID_CASES])
def test_valid_items(item: MissionItem) -> None:
    assert validate_item(item, DEFAULT_COMMANDS, count=3) == mavlink.MAV_MISSION_ACCEPTED


def test_legacy_nan_latitude_is_refused_as_param5() -> None:
    server = MissionServer(items=OLD)
    peer = Peer2(server)
    peer.count(1)
    bad = mavlink.MAVLink_mission_item_message(1, 1, 0, REL, 16, 0, 1, 0, 0, 0, 0, NAN, 8.5, 10, 0)
    ack = only(peer.send(bad), "MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_INVALID_PARAM5_X
    assert server.items == OLD


def test_mission_item_rejects_values_the_wire_cannot_carry() -> None:
    with pytest.raises(ValueError, match="x"):
        MissionItem(0, REL, 16, x=2**31)
    with pytest.raises(ValueError, match="seq"):
        MissionItem(-1, REL, 16)
    with pytest.raises(ValueError, match="integer"):
        MissionItem(0, REL, 16, x=47.397742)  # degrees where degE7 belong


# ---------------------------------------------------------------------------------------------
# The client's timers and its misuse


def silent_run(
    client: MissionClient, first: list[Msg], step: float = 0.125
) -> tuple[list[float], float, list[Msg], TransferResult]:
    """No vehicle: when does the client resend, when does it give up (and send what), and how
    does it end?"""
    sends: list[float] = []
    t = 0.0
    out: list[Msg] = []
    while client.result is None:
        t += step
        out = client.tick(t)
        if client.result is None and out:
            sends.append(t)
        assert t < 100
    return sends, t, out, client.result


def test_client_upload_times_out_after_five_resends() -> None:
    client = MissionClient(Peer(*VEHICLE))
    first = client.start_upload(waypoints(3), 0.0)
    assert kinds(first) == ["MISSION_COUNT"]
    sends, end, last, result = silent_run(client, first)
    # Five resends of MISSION_COUNT 1.5 s apart; the sixth timeout ends it, telling the
    # vehicle (the spec's cancel) so that it need not wait its 8 s.
    assert sends == [1.5, 3.0, 4.5, 6.0, 7.5] and end == 9.0
    assert only(last, "MISSION_ACK").type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert not result.ok and isinstance(result.reason, MissionTimeoutError)
    assert str(result.reason) == "timed out waiting for MISSION_REQUEST after 5 retries"


def test_round_trip_stretches_the_timeouts() -> None:
    client = MissionClient(Peer(*VEHICLE))
    client.set_round_trip(1.0)  # a slow 40 MHz link
    assert (client.ack_timeout_s, client.item_timeout_s) == (4.0, 4.0)
    sends, end, _, result = silent_run(client, client.start_download(0.0))
    assert sends == [4.0, 8.0, 12.0, 16.0, 20.0] and end == 24.0
    assert str(result.reason) == "timed out waiting for MISSION_COUNT after 5 retries"
    client.set_round_trip(0.1)
    assert (client.ack_timeout_s, client.item_timeout_s) == (1.5, 0.4)
    with pytest.raises(LocalProtocolError):
        client.set_round_trip(-1.0)


def test_download_window_and_item_timeouts() -> None:
    client = MissionClient(Peer(*VEHICLE), download_window=5)
    client.start_download(0.0)
    link = MemoryLink(a=VEHICLE, b=GCS)
    link.send_from_a([mavlink.MAVLink_mission_count_message(255, 190, 8, 0)])
    burst = client.receive(link.receive_at_b()[0], 0.1)
    assert [m.seq for m in burst] == [0, 1, 2, 3, 4]
    # Items 1 and 3 arrive (out of order); each frees a slot for the next missing seq.
    link.send_from_a(
        [waypoints(4)[3].to_message(Peer(255, 190)), waypoints(2)[1].to_message(Peer(255, 190))]
    )
    more = [m for msg in link.receive_at_b() for m in client.receive(msg, 0.2)]
    assert [m.seq for m in more] == [5, 6]
    assert client.progress == (2, 8)
    assert client.tick(0.3) == []
    again = client.tick(0.36)  # 0.25 s after the burst: the gaps 0, 2, 4 are asked again
    assert [m.seq for m in again] == [0, 2, 4]


def test_client_misuse_is_a_local_error() -> None:
    client = MissionClient(Peer(*VEHICLE))
    client.start_download(0.0)
    with pytest.raises(LocalProtocolError, match="download is running"):
        client.start_upload(waypoints(1), 0.0)
    client.cancel(0.0)
    with pytest.raises(LocalProtocolError, match="seq"):
        client.start_upload(waypoints(3)[1:], 0.0)
    assert not client.busy
    with pytest.raises(LocalProtocolError):
        MissionClient(Peer(*VEHICLE), download_window=0)


def test_client_ignores_other_senders_and_other_addressees() -> None:
    client = MissionClient(Peer(*VEHICLE), Peer(*GCS))
    client.start_download(0.0)
    count = mavlink.MAVLink_mission_count_message
    for src, dst in [((2, 1), GCS), (VEHICLE, (254, 190)), (VEHICLE, (255, 1))]:
        link = MemoryLink(a=src, b=GCS)
        link.send_from_a([count(dst[0], dst[1], 1, 0)])
        assert client.receive(link.receive_at_b()[0], 0.1) == []
    link = MemoryLink(a=VEHICLE, b=GCS)
    link.send_from_a([count(*GCS, 1, 0)])
    assert kinds(client.receive(link.receive_at_b()[0], 0.1)) == ["MISSION_REQUEST_INT"]


def test_upload_timeout_resends_the_highest_item_not_a_stale_one() -> None:
    # A late duplicate request for item 1 arrives after item 2 went out, and the vehicle's
    # ACK is lost: resending item 2 is what gets the vehicle to repeat its ACK.
    client = MissionClient(Peer(*VEHICLE))
    client.start_upload(waypoints(3), 0.0)
    link = MemoryLink(a=VEHICLE, b=GCS)
    for t, seq in [(0.1, 0), (0.2, 1), (0.3, 2), (0.4, 1)]:
        link.send_from_a([mavlink.MAVLink_mission_request_int_message(255, 190, seq, 0)])
        (sent,) = client.receive(link.receive_at_b()[0], t)
        assert sent.seq == seq
    assert client.tick(1.8) == []
    assert only(client.tick(1.9), "MISSION_ITEM_INT").seq == 2


def test_a_stale_ack_does_not_finish_an_upload_early() -> None:
    client = MissionClient(Peer(*VEHICLE))
    client.start_upload(waypoints(3), 0.0)
    link = MemoryLink(a=VEHICLE, b=GCS)
    link.send_from_a([mavlink.MAVLink_mission_ack_message(255, 190, 0, 0)])
    assert client.receive(link.receive_at_b()[0], 0.1) == []
    assert client.result is None


# ---------------------------------------------------------------------------------------------
# Interop with pymavlink's own waypoint loader (what MAVProxy uses)

WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t-35.3632621\t149.1652374\t584.090000\t1
1\t0\t3\t22\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t20.000000\t1
2\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-35.3621000\t149.1650000\t20.000000\t1
3\t0\t3\t178\t1.000000\t3.000000\t-1.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1
4\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-35.3622000\t149.1660000\t-1.500000\t1
5\t0\t3\t177\t2.000000\t1.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1
6\t0\t3\t21\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1
"""


def test_mavwp_loader_items_upload_and_come_back(tmp_path: Path) -> None:
    from pymavlink import mavwp

    src = tmp_path / "plan.waypoints"
    src.write_text(WPL)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(src)) == 7
    items = [MissionItem.from_message(loader.wp(i)) for i in range(loader.count())]
    assert items[2].x == -353621000 and items[2].y == 1491650000  # exact from text
    assert items[0].current == 1 and items[4].z == -1.5

    bench = Bench()
    assert bench.upload(items).ok
    down = bench.download()
    assert down.items == tuple(items)

    # And back into MAVWPLoader, as legacy MISSION_ITEMs, to the same file content.
    out = mavwp.MAVWPLoader()
    for item in down.items or ():
        out.add(item.to_message(Peer(0, 0), legacy=True))
    dst = tmp_path / "back.waypoints"
    out.save(str(dst))
    again = mavwp.MAVWPLoader()
    again.load(str(dst))
    for a, b in zip((loader.wp(i) for i in range(7)), (again.wp(i) for i in range(7)), strict=True):
        assert (a.seq, a.frame, a.command, a.current, a.autocontinue) == (
            b.seq, b.frame, b.command, b.current, b.autocontinue,
        )  # fmt: skip
        for name in ("param1", "param2", "param3", "param4", "x", "y", "z"):
            # %f in the file and float32 params: 1e-6 absolute, 1e-7 relative.
            assert getattr(b, name) == pytest.approx(getattr(a, name), rel=1e-7, abs=2e-6)
