"""The parameter protocol cores: the typed table, and a ParamClient and ParamServer talking over a
MemoryLink (frames really encoded and decoded), with a MockClock and seeded frame loss."""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Callable

import pytest

from firmware_sim.autopilot.param_store import ParamSpec, ParamTable
from protocols.base import LocalProtocolError, Peer, RemoteProtocolError, mavlink
from protocols.params import (
    ParamChanged,
    ParamClient,
    ParamFetchIncompleteError,
    ParamFetchResult,
    ParamReadResult,
    ParamRefusedError,
    ParamServer,
    ParamTimeoutError,
    ParamWriteResult,
    decode_param_id,
    encode_param_id,
    f32,
    same_f32,
)
from protocols.testing import MemoryLink, MockClock

GCS = (255, 190)
VEHICLE = (1, 1)
INT32 = mavlink.MAV_PARAM_TYPE_INT32
UINT8 = mavlink.MAV_PARAM_TYPE_UINT8
INT16 = mavlink.MAV_PARAM_TYPE_INT16
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32

Drop = Callable[[bytes], bool]


def small_table() -> ParamTable:
    return ParamTable(
        [
            ParamSpec("FS_GCS_ENABLE", 1, UINT8, 0, 5, "GCS failsafe action"),
            ParamSpec("FS_GCS_TIMEOUT", 5.0, REAL32, 2.0, 120.0, "GCS failsafe timeout", "s"),
            ParamSpec("ARMING_CHECK", 1, INT32, 0, 3, "Pre-arm checks"),
            ParamSpec("AQUA_DEPTH_MAX_M", 2.5, REAL32, 0.0, 10.0, "Deepest dive", "m"),  # 16 chars
            ParamSpec("SYSID_THISMAV", 1, UINT8, 1, 255, "MAVLink system id"),
        ]
    )


def big_table(n: int = 150) -> ParamTable:
    types = [REAL32, INT32, UINT8, INT16]
    specs = []
    for i in range(n):
        t = types[i % 4]
        default = (i * 0.37 - 20.0) if t == REAL32 else float(i % 100)
        name = f"P{i:03d}_" + "ABCDEFGHIJKL"[: (i % 12)] if i % 7 else f"LONG_NAME_{i:06d}"
        specs.append(ParamSpec(name[:16], default, t, -1000, 1000, f"parameter {i}"))
    return ParamTable(specs)


class Rig:
    """A ground ParamClient and a vehicle ParamServer joined by a MemoryLink."""

    def __init__(
        self,
        table: ParamTable,
        *,
        drop_up: Drop | None = None,
        drop_down: Drop | None = None,
        max_per_tick: int | None = None,
        **client_kwargs: object,
    ) -> None:
        self.clock = MockClock()
        self.link = MemoryLink(a=GCS, b=VEHICLE)
        self.table = table
        self.server = ParamServer(table, *VEHICLE, max_per_tick=max_per_tick)
        self.client = ParamClient(*GCS, Peer(*VEHICLE), **client_kwargs)  # type: ignore[arg-type]
        self.drop_up = drop_up or (lambda frame: False)
        self.drop_down = drop_down or (lambda frame: False)
        self.at_vehicle: list[mavlink.MAVLink_message] = []
        self.at_ground: list[mavlink.MAVLink_message] = []

    @property
    def now(self) -> float:
        return self.clock.now

    def send(self, msgs: list[mavlink.MAVLink_message]) -> None:
        self.link.send_from_a(msgs)

    @staticmethod
    def _filter(queue: deque[bytes], drop: Drop) -> None:
        kept = [f for f in queue if not drop(f)]
        queue.clear()
        queue.extend(kept)

    def pump(self) -> None:
        for _ in range(3):
            self._filter(self.link.pending_to_b, self.drop_up)
            for msg in self.link.receive_at_b():
                self.at_vehicle.append(msg)
                self.link.send_from_b(self.server.receive(msg, self.now))
            self._filter(self.link.pending_to_a, self.drop_down)
            for msg in self.link.receive_at_a():
                self.at_ground.append(msg)
                self.send(self.client.receive(msg, self.now))

    def busy(self) -> bool:
        c = self.client
        return c.fetching or bool(c._reads) or bool(c._writes)

    def run(self, dt: float = 1 / 64, limit: float = 300.0) -> list[object]:
        """Step a 64 Hz loop until the client is idle; return its results."""
        self.pump()
        while self.busy() and self.now < limit:
            self.clock.advance(dt)
            self.link.send_from_b(self.server.tick(self.now))
            self.send(self.client.tick(self.now))
            self.pump()
        return self.client.take_events()  # type: ignore[return-value]

    def sent(self, kind: str) -> list[mavlink.MAVLink_message]:
        return [m for m in self.at_vehicle if m.get_type() == kind]


def lossy(seed: int, p: float) -> Drop:
    rng = random.Random(seed)
    return lambda frame: rng.random() < p


# --- the table -----------------------------------------------------------------------------


def test_table_basics() -> None:
    t = small_table()
    assert len(t) == 5
    assert list(t) == [
        "FS_GCS_ENABLE",
        "FS_GCS_TIMEOUT",
        "ARMING_CHECK",
        "AQUA_DEPTH_MAX_M",
        "SYSID_THISMAV",
    ]
    assert t.index_of("ARMING_CHECK") == 2 and t.name_at(2) == "ARMING_CHECK"
    assert t["FS_GCS_TIMEOUT"] == 5.0 and t.type_of("ARMING_CHECK") == INT32
    assert "NOPE" not in t and t.get("NOPE") is None
    assert t.spec("FS_GCS_TIMEOUT").units == "s"
    with pytest.raises(KeyError):
        t.index_of("NOPE")
    with pytest.raises(IndexError):
        t.name_at(5)


def test_table_set_accepts_and_rounds_to_float32() -> None:
    t = small_table()
    r = t.set("FS_GCS_TIMEOUT", 0.1 + 3)
    assert r.accepted and r.changed and r.previous == 5.0
    assert r.value == f32(3.1) and t["FS_GCS_TIMEOUT"] == f32(3.1)
    assert t.set("ARMING_CHECK", 3).value == 3.0
    same = t.set("ARMING_CHECK", 3.0)
    assert same.accepted and not same.changed


@pytest.mark.parametrize(
    ("name", "value", "words"),
    [
        ("NOPE", 1.0, "NOPE: unknown parameter"),
        ("FS_GCS_TIMEOUT", math.nan, "FS_GCS_TIMEOUT: nan is not a finite number"),
        ("FS_GCS_TIMEOUT", math.inf, "FS_GCS_TIMEOUT: inf is not a finite number"),
        ("FS_GCS_TIMEOUT", 1.0, "FS_GCS_TIMEOUT: 1 out of range 2..120"),
        ("FS_GCS_TIMEOUT", 1e39, "FS_GCS_TIMEOUT: 1e+39 does not fit a float32"),
        ("ARMING_CHECK", 1.5, "ARMING_CHECK: 1.5 is not an integer (INT32)"),
        ("ARMING_CHECK", 4, "ARMING_CHECK: 4 out of range 0..3"),
        ("FS_GCS_ENABLE", 300, "FS_GCS_ENABLE: 300 outside UINT8 range 0..255"),
        ("FS_GCS_ENABLE", -1, "FS_GCS_ENABLE: -1 outside UINT8 range 0..255"),
    ],
)
def test_table_refusals_keep_value_and_say_why(name: str, value: float, words: str) -> None:
    t = small_table()
    before = t.as_dict()
    r = t.set(name, value)
    assert not r.accepted and not r.changed
    assert r.reason == words
    assert t.as_dict() == before
    if name in t:
        assert r.value == before[name]


def test_table_integer_exactness_in_float_transport() -> None:
    t = ParamTable([ParamSpec("BIG_COUNTER", 0, INT32)])
    assert t.set("BIG_COUNTER", 2**24).accepted
    assert t.set("BIG_COUNTER", 2**24 + 2).accepted  # even: exact as a float32
    r = t.set("BIG_COUNTER", 2**24 + 1)
    assert not r.accepted and "not exact as a float32" in (r.reason or "")


def test_table_definition_errors() -> None:
    bad = [
        [ParamSpec("lower_case", 0)],
        [ParamSpec("SEVENTEEN_CHARS_X", 0)],
        [ParamSpec("", 0)],
        [ParamSpec("DUP", 0), ParamSpec("DUP", 1)],
        [ParamSpec("BIG", 0, mavlink.MAV_PARAM_TYPE_INT64)],
        [ParamSpec("OUT", 5, REAL32, 0, 1)],
        [ParamSpec("FRAC", 0.5, INT32)],
        [ParamSpec("RANGE", 0, REAL32, 1, -1)],
    ]
    for specs in bad:
        with pytest.raises(LocalProtocolError):
            ParamTable(specs)
    with pytest.raises(LocalProtocolError):
        small_table().set("ARMING_CHECK", "1")  # type: ignore[arg-type]


def test_table_load_reports_refusals() -> None:
    t = small_table()
    refused = t.load({"ARMING_CHECK": 2, "FS_GCS_ENABLE": 9, "GONE": 1})
    assert t["ARMING_CHECK"] == 2
    assert [r.name for r in refused] == ["FS_GCS_ENABLE", "GONE"]


# --- param_id encoding ---------------------------------------------------------------------


def test_param_id_decoding_handles_str_bytes_and_padding() -> None:
    assert decode_param_id(b"ARMING_CHECK\x00\x00\x00\x00") == "ARMING_CHECK"
    assert decode_param_id(b"AQUA_DEPTH_MAX_M") == "AQUA_DEPTH_MAX_M"  # 16: no terminator
    assert decode_param_id("ARMING_CHECK\x00\x00") == "ARMING_CHECK"
    assert decode_param_id(bytearray(b"X\x00junk")) == "X"
    assert decode_param_id("AQUA_DEPTH_MAX_M") == "AQUA_DEPTH_MAX_M"
    assert encode_param_id("AQUA_DEPTH_MAX_M") == b"AQUA_DEPTH_MAX_M"
    for bad in ["", "X" * 17, "DÉPTH", "A\x00B"]:
        with pytest.raises(LocalProtocolError):
            encode_param_id(bad)


def test_sixteen_char_names_over_the_wire() -> None:
    rig = Rig(small_table())
    rig.send(rig.client.start_read("AQUA_DEPTH_MAX_M", rig.now))
    (read,) = rig.run()
    assert isinstance(read, ParamReadResult) and read.ok
    assert (read.name, read.value, read.index) == ("AQUA_DEPTH_MAX_M", 2.5, 3)
    (req,) = rig.sent("PARAM_REQUEST_READ")
    assert decode_param_id(req.param_id) == "AQUA_DEPTH_MAX_M"
    rig.send(rig.client.start_set("AQUA_DEPTH_MAX_M", 4.0, rig.now))
    (write,) = rig.run()
    assert isinstance(write, ParamWriteResult) and write.ok
    assert rig.table["AQUA_DEPTH_MAX_M"] == 4.0


def test_same_f32() -> None:
    assert same_f32(0.1, f32(0.1)) and not same_f32(0.1, 0.1000001)
    assert same_f32(math.nan, math.nan) and not same_f32(math.nan, 1.0)


# --- fetch all -----------------------------------------------------------------------------


def test_fetch_all_clean_link() -> None:
    table = big_table()
    rig = Rig(table)
    rig.send(rig.client.start_fetch_all(rig.now))
    (result,) = rig.run()
    assert isinstance(result, ParamFetchResult) and result.ok and result.error is None
    assert result.values == table.as_dict()
    assert list(result.values) == list(table)  # index order
    assert result.types == {n: table.type_of(n) for n in table}
    assert result.count == 150 and result.missing == () and result.re_requests == 0
    assert len(rig.sent("PARAM_REQUEST_LIST")) == 1


def test_fetch_all_over_30_percent_loss_completes_exactly_via_gap_rerequests() -> None:
    table = big_table(150)
    rig = Rig(table, drop_up=lossy(1, 0.3), drop_down=lossy(2, 0.3), max_per_tick=4)
    rig.send(rig.client.start_fetch_all(rig.now))
    results = rig.run()
    (result,) = results
    assert isinstance(result, ParamFetchResult)
    assert result.ok, result.error
    assert result.values == table.as_dict()  # exactly: same floats, nothing missing
    assert result.types == {n: table.type_of(n) for n in table}
    assert result.re_requests >= 30  # about 45 lost in the stream, some requests lost too
    by_index = [m for m in rig.sent("PARAM_REQUEST_READ") if m.param_index >= 0]
    assert len(by_index) >= 1 and all(m.param_id == "" for m in by_index)
    assert rig.client.values == table.as_dict()


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_fetch_all_lossy_other_seeds_unpaced(seed: int) -> None:
    table = big_table(150)
    rig = Rig(table, drop_up=lossy(seed, 0.3), drop_down=lossy(seed + 100, 0.3))
    rig.send(rig.client.start_fetch_all(rig.now))
    (result,) = rig.run()
    assert isinstance(result, ParamFetchResult) and result.ok, result
    assert result.values == table.as_dict()


def test_fetch_all_paced_server_sends_at_most_k_per_tick() -> None:
    table = big_table(40)
    server = ParamServer(table, *VEHICLE, max_per_tick=3)
    link = MemoryLink(a=GCS, b=VEHICLE)
    link.send_from_a([mavlink.MAVLink_param_request_list_message(1, 1)])
    (req,) = link.receive_at_b()
    assert server.receive(req, 0.0) == []
    sizes = []
    while server.streaming:
        sizes.append(len(server.tick(0.0)))
    assert sizes == [3] * 13 + [1]
    assert server.tick(0.0) == []


def test_fetch_all_total_loss_fails_with_reason() -> None:
    rig = Rig(small_table(), drop_up=lambda frame: True)
    rig.send(rig.client.start_fetch_all(rig.now))
    (result,) = rig.run()
    assert isinstance(result, ParamFetchResult) and not result.ok
    assert isinstance(result.reason, ParamFetchIncompleteError)
    assert isinstance(result.reason, RemoteProtocolError)
    assert "no PARAM_VALUE answered PARAM_REQUEST_LIST after 4 attempts" in (result.error or "")
    assert result.elapsed == pytest.approx(6.0)


def test_fetch_all_reports_how_many_are_missing() -> None:
    table = big_table(50)
    unreachable = {7, 30}

    def drop_down(frame: bytes) -> bool:
        link = MemoryLink()
        msgs = link._dec_a.parse_buffer(frame) or []
        return any(m.get_type() == "PARAM_VALUE" and m.param_index in unreachable for m in msgs)

    rig = Rig(table, drop_down=drop_down, max_rounds=5)
    rig.send(rig.client.start_fetch_all(rig.now))
    (result,) = rig.run()
    assert isinstance(result, ParamFetchResult) and not result.ok
    assert result.missing == (7, 30)
    assert result.error == (
        "parameter list incomplete: 2 of 50 missing (indices 7, 30); each was requested 5 times"
    )
    assert len(result.values) == 48
    asked = [m.param_index for m in rig.sent("PARAM_REQUEST_READ")]
    assert sorted(asked) == [7] * 5 + [30] * 5  # each missing index: max_rounds requests


def test_fetch_all_dead_link_after_stream_stalls_quickly() -> None:
    table = big_table(150)
    frames_down = 0

    def drop_down(frame: bytes) -> bool:
        nonlocal frames_down
        frames_down += 1
        return frames_down > 100  # the link dies during the stream

    rig = Rig(table, drop_down=drop_down)
    rig.send(rig.client.start_fetch_all(rig.now))
    (result,) = rig.run()
    assert isinstance(result, ParamFetchResult) and not result.ok
    assert "50 of 150 missing" in (result.error or "")
    assert "30 requests in a row went unanswered" in (result.error or "")
    assert result.elapsed < 1.5 + 3 * 1.5 + 0.1


def test_second_fetch_while_running_is_local_error() -> None:
    client = ParamClient(*GCS, Peer(*VEHICLE))
    client.start_fetch_all(0.0)
    with pytest.raises(LocalProtocolError):
        client.start_fetch_all(0.1)


# --- read ----------------------------------------------------------------------------------


def test_read_by_name_and_by_index() -> None:
    rig = Rig(small_table())
    rig.send(rig.client.start_read("FS_GCS_TIMEOUT", rig.now))
    rig.send(rig.client.start_read(2, rig.now))
    results = rig.run()
    by_request = {r.request: r for r in results if isinstance(r, ParamReadResult)}
    assert by_request["FS_GCS_TIMEOUT"].value == 5.0
    assert by_request["FS_GCS_TIMEOUT"].index == 1
    assert (by_request[2].name, by_request[2].value, by_request[2].param_type) == (
        "ARMING_CHECK",
        1.0,
        INT32,
    )
    reqs = rig.sent("PARAM_REQUEST_READ")
    assert sorted(m.param_index for m in reqs) == [-1, 2]


def test_read_unknown_gets_no_answer_and_is_counted() -> None:
    rig = Rig(small_table())
    rig.send(rig.client.start_read("NOT_THERE", rig.now))
    rig.send(rig.client.start_read(99, rig.now))
    results = rig.run()
    assert len(results) == 2 and all(isinstance(r, ParamReadResult) for r in results)
    assert all(isinstance(r.reason, ParamTimeoutError) for r in results)  # type: ignore[union-attr]
    errors = sorted(r.error for r in results)  # type: ignore[union-attr]
    assert errors == [
        "no PARAM_VALUE for NOT_THERE after 4 attempts",
        "no PARAM_VALUE for index 99 after 4 attempts",
    ]
    assert rig.server.unknown_requests == 8
    assert rig.at_ground == []


def test_read_retries_on_loss() -> None:
    lost = iter([True, True, False])
    rig = Rig(small_table(), drop_up=lambda frame: next(lost, False))
    rig.send(rig.client.start_read("ARMING_CHECK", rig.now))
    (r,) = rig.run()
    assert isinstance(r, ParamReadResult) and r.ok and r.attempts == 3


# --- set -----------------------------------------------------------------------------------


def test_set_with_verification_and_change_event() -> None:
    rig = Rig(small_table())
    rig.send(rig.client.start_set("FS_GCS_TIMEOUT", 7.3, rig.now))
    (w,) = rig.run()
    assert isinstance(w, ParamWriteResult) and w.ok and w.error is None
    assert w.value == f32(7.3) and rig.table["FS_GCS_TIMEOUT"] == f32(7.3)
    assert rig.server.take_events() == [ParamChanged("FS_GCS_TIMEOUT", f32(7.3), 5.0, 1)]
    assert rig.server.take_events() == []
    assert rig.client.values["FS_GCS_TIMEOUT"] == f32(7.3)


def test_set_same_value_acknowledged_without_event() -> None:
    rig = Rig(small_table())
    rig.send(rig.client.start_set("ARMING_CHECK", 1, rig.now))
    (w,) = rig.run()
    assert isinstance(w, ParamWriteResult) and w.ok
    assert rig.server.take_events() == []


@pytest.mark.parametrize(
    ("name", "value", "reason"),
    [
        ("FS_GCS_TIMEOUT", 500.0, "FS_GCS_TIMEOUT: 500 out of range 2..120"),
        ("FS_GCS_TIMEOUT", math.nan, "FS_GCS_TIMEOUT: nan is not a finite number"),
        ("ARMING_CHECK", 1.5, "ARMING_CHECK: 1.5 is not an integer (INT32)"),
        ("FS_GCS_ENABLE", 256, "FS_GCS_ENABLE: 256 outside UINT8 range 0..255"),
    ],
)
def test_refused_set_keeps_old_value_and_carries_reason(
    name: str, value: float, reason: str
) -> None:
    rig = Rig(small_table())
    old = rig.table[name]
    rig.send(rig.client.start_set(name, value, rig.now))
    (w,) = rig.run()
    assert isinstance(w, ParamWriteResult) and not w.ok
    assert isinstance(w.reason, ParamRefusedError)
    assert w.value == old and rig.table[name] == old
    assert w.statustext == reason
    assert w.error == f"{name}={value:g} refused, vehicle kept {old:g}: {reason}"
    assert rig.server.take_events() == [] and rig.server.refused_sets == 1
    texts = [m for m in rig.at_ground if m.get_type() == "STATUSTEXT"]
    assert texts[0].severity == mavlink.MAV_SEVERITY_WARNING


def test_set_unknown_name_times_out_with_vehicle_reason() -> None:
    rig = Rig(small_table())
    rig.send(rig.client.start_set("NO_SUCH_PARAM", 1.0, rig.now))
    (w,) = rig.run()
    assert isinstance(w, ParamWriteResult) and isinstance(w.reason, ParamTimeoutError)
    assert w.value is None
    assert w.error == (
        "NO_SUCH_PARAM=1: no PARAM_VALUE echo after 4 attempts "
        "(vehicle said: NO_SUCH_PARAM: unknown parameter)"
    )


def test_set_retries_when_set_or_echo_lost() -> None:
    drops = iter([True, False])  # the first PARAM_SET is lost
    echo_drops = iter([True, False])  # then the first echo
    rig = Rig(
        small_table(),
        drop_up=lambda frame: next(drops, False),
        drop_down=lambda frame: next(echo_drops, False),
    )
    rig.send(rig.client.start_set("ARMING_CHECK", 2, rig.now))
    (w,) = rig.run()
    assert isinstance(w, ParamWriteResult) and w.ok and w.attempts == 3
    assert rig.table["ARMING_CHECK"] == 2.0
    assert len(rig.server.take_events()) == 1  # applied once; the resend is a no-op


def test_client_local_errors() -> None:
    client = ParamClient(*GCS, Peer(*VEHICLE))
    client.start_set("ARMING_CHECK", 1, 0.0)
    with pytest.raises(LocalProtocolError):
        client.start_set("ARMING_CHECK", 2, 0.0)
    with pytest.raises(LocalProtocolError):
        client.start_set("FS_GCS_TIMEOUT", 1e39, 0.0)
    with pytest.raises(LocalProtocolError):
        client.start_set("X" * 17, 1, 0.0)
    client.start_read(3, 0.0)
    with pytest.raises(LocalProtocolError):
        client.start_read(3, 0.0)
    with pytest.raises(LocalProtocolError):
        client.start_read(40000, 0.0)


def test_vehicle_side_change_broadcasts_and_emits_event() -> None:
    server = ParamServer(small_table(), *VEHICLE)
    result, msgs = server.set("ARMING_CHECK", 0)
    assert result.changed
    (pv,) = msgs
    assert (pv.param_id, pv.param_value, pv.param_index, pv.param_count) == (
        "ARMING_CHECK",
        0.0,
        2,
        5,
    )
    assert server.take_events() == [ParamChanged("ARMING_CHECK", 0.0, 1.0, 2)]
    result, msgs = server.set("ARMING_CHECK", 9)
    assert not result.accepted and msgs == []


def test_requests_not_addressed_to_us_are_ignored() -> None:
    table = small_table()
    server = ParamServer(table, *VEHICLE)
    link = MemoryLink(a=GCS, b=VEHICLE)
    msgs = [
        mavlink.MAVLink_param_request_list_message(2, 1),
        mavlink.MAVLink_param_request_read_message(1, 5, b"ARMING_CHECK", -1),
        mavlink.MAVLink_param_set_message(2, 0, b"ARMING_CHECK", 2.0, INT32),
    ]
    link.send_from_a(msgs)
    for msg in link.receive_at_b():
        assert server.receive(msg, 0.0) == []
    assert table["ARMING_CHECK"] == 1.0
    link.send_from_a([mavlink.MAVLink_param_request_list_message(0, 0)])  # broadcast
    assert len(server.receive(link.receive_at_b()[0], 0.0)) == len(table)


def test_client_ignores_values_from_other_systems() -> None:
    client = ParamClient(*GCS, Peer(*VEHICLE))
    client.start_read("ARMING_CHECK", 0.0)
    link = MemoryLink(a=(2, 1), b=GCS)
    link.send_from_a([mavlink.MAVLink_param_value_message(b"ARMING_CHECK", 3.0, INT32, 5, 2)])
    client.receive(link.receive_at_b()[0], 0.1)
    assert client.take_events() == [] and client.values == {}


@pytest.mark.parametrize("ptype", [mavlink.MAV_PARAM_TYPE_UINT8, mavlink.MAV_PARAM_TYPE_INT8,
                                   mavlink.MAV_PARAM_TYPE_UINT16, mavlink.MAV_PARAM_TYPE_INT16,
                                   mavlink.MAV_PARAM_TYPE_INT32])
def test_bytewise_integers_round_trip_and_c_cast_is_left_alone(ptype: int) -> None:
    from protocols.params import INT_PARAM_RANGES, from_wire, to_wire
    lo, hi = INT_PARAM_RANGES[ptype]
    for v in (lo, -1 if lo < 0 else 0, 1, 77, hi):
        wire = to_wire(float(v), ptype, True)
        assert from_wire(wire, ptype, True) == v
        assert to_wire(float(v), ptype, False) == v == from_wire(float(v), ptype, False)
    # As PX4 sends it, the integer 1 read as a float is a denormal, not 1.
    assert 0 < to_wire(1.0, mavlink.MAV_PARAM_TYPE_INT32, True) < 1e-44
    assert to_wire(2.5, mavlink.MAV_PARAM_TYPE_REAL32, True) == 2.5
