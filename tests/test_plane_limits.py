"""Hostile fault requests, sans-IO: the bounded JSON parser, the fault request parser and the
fault bounds on a channel (issue 12). Each found-by-a-hostile-test case is kept as it was
found: a kilobyte of ``[`` (a RecursionError ended the SITL), a 1e300 s latency and a 1e-300 b/s
bandwidth (the link dead for good, link state still up), 10,240 far-future faults (61 MB, the
SITL at 0.0x). Plus a seeded fuzz of the parser and the channel behind it."""

from __future__ import annotations

import json
import math
import random

import pytest
from plane_fuzz import fuzz_payloads

from firmware_sim.sitl.fault_requests import (
    MAX_REQUEST_BYTES,
    MAX_REQUEST_DEPTH,
    LocalFaultClient,
    apply_request,
    parse_request,
)
from link_models.bands import band
from link_models.channel import LINK_LOST_DELAY_S, BandChannel
from link_models.faults import (
    MAX_AFTERMATH_S,
    MAX_EXTRA_LATENCY_S,
    MAX_FAULTS_PER_CHANNEL,
    MAX_LEAD_S,
    FaultError,
    fold,
    make_fault,
    min_bit_rate_bps,
)
from link_models.plane_json import PayloadError, loads_bounded, nesting_depth
from link_models.zenoh_session import FaultRefusedError

FRAME = bytes(40)


def _request(body: object) -> bytes:
    return json.dumps(body).encode()


def _refused(channel: BandChannel, payload: bytes, now: float, reason: str) -> None:
    """The request is refused with ``reason`` on one line and changes nothing."""
    before = channel.faults.items()
    with pytest.raises(FaultError) as err:
        apply_request(channel, parse_request(payload), now)
    message = str(err.value)
    assert reason in message and "\n" not in message, message
    assert channel.faults.items() == before


# -- the bounded parser ----------------------------------------------------------------------
@pytest.mark.parametrize("n", [1_000, 100_000])
def test_deep_nesting_is_refused_without_recursing(n: int) -> None:
    for text in ("[" * n, "{\"a\":" * n, "[" * n + "]" * n):
        with pytest.raises(PayloadError, match="nests more than 4"):
            loads_bounded(text, max_bytes=10**6, max_depth=4)
    assert nesting_depth("[" * n, 4) == 5  # stops counting once past the limit


def test_brackets_inside_strings_do_not_count() -> None:
    text = json.dumps({"op": "[[[[[[{{{{{{", "x": ["\\\"[[[["]})
    assert nesting_depth(text, 4) == 2
    assert loads_bounded(text, max_bytes=1000, max_depth=2)["op"] == "[[[[[[{{{{{{"


@pytest.mark.parametrize(("payload", "reason"), [
    (b"x" * 2000, "2000 bytes (at most 1000)"),
    (b'{"a": NaN}', "NaN is not a number here"),
    (b'{"a": -Infinity}', "-Infinity is not a number here"),
    (b'{"a": ' + b"9" * 500 + b"}", "an integer of 500 digits"),
    (b'{"op": "list", "op": "clear"}', "field 'op' given twice"),
    (b'{"op": "\xff"}', "not UTF-8"),
    (b'{"op": "inject", "fault": {"kind": ', "not JSON"),
    (b"\x00\x01\x02", "not JSON"),
])
def test_what_the_parser_refuses(payload: bytes, reason: str) -> None:
    with pytest.raises(PayloadError) as err:
        loads_bounded(payload, max_bytes=1000, max_depth=4)
    assert reason in str(err.value) and "\n" not in str(err.value)


# -- the request parser ----------------------------------------------------------------------
def test_a_kilobyte_of_brackets_is_one_line_of_refusal() -> None:
    ch = BandChannel("2g4", 1)
    _refused(ch, b"[" * 1000, 0.0, f"nests more than {MAX_REQUEST_DEPTH} levels")
    _refused(ch, b"x" * (MAX_REQUEST_BYTES + 1), 0.0, f"at most {MAX_REQUEST_BYTES}")


def test_the_deepest_and_the_largest_valid_requests_pass() -> None:
    full = {"kind": "degrade", "direction": "both", "duration_s": 86_399.123456789,
            "extra_loss_db": 199.123456789, "loss_probability": 0.123456789012,
            "extra_latency_s": 9.87654321, "burst_p": 0.1234567890123, "burst_r": 0.98765432}
    body = {"op": "schedule", "schedule": [{"after_s": 3599.99999999, "fault": full}
                                           for _ in range(MAX_FAULTS_PER_CHANNEL)]}
    payload = json.dumps(body, indent=2).encode()
    assert len(payload) < MAX_REQUEST_BYTES
    ch = BandChannel("40m", 1)
    reply = apply_request(ch, parse_request(payload), 0.0)
    assert len(reply["pending"]) == MAX_FAULTS_PER_CHANNEL


@pytest.mark.parametrize(("params", "reason"), [
    ({f"p{i}": "x" for i in range(9)}, "at most 8 selector parameters"),
    ({"op": "clear", "kind": "x" * 65}, "at most 64 characters"),
    ({"op": "clear", "id": "1e9"}, "a fault id is an integer"),
    ({"op": "clear", "id": "9" * 13}, "a fault id is an integer"),
    ({"op": "inject"}, "needs the faults as a JSON payload"),
])
def test_selector_parameters_are_bounded(params: dict[str, str], reason: str) -> None:
    with pytest.raises(FaultError, match=reason):
        parse_request(b"", params)


# -- the fault bounds --------------------------------------------------------------------------
@pytest.mark.parametrize(("band_name", "fault", "reason"), [
    ("2g4", {"kind": "degrade", "direction": "down", "extra_latency_s": 1e300, "duration_s": 1},
     "extra_latency_s must be within 0..10 s"),
    ("40m", {"kind": "bandwidth", "bit_rate_bps": 1e-300, "duration_s": 1},
     "bit_rate_bps must be at least 857 b/s on 40m"),
    ("2g4", {"kind": "bandwidth", "bit_rate_bps": 2000}, "at least 2108 b/s on 2g4"),
    ("2g4", {"kind": "bandwidth", "bit_rate_bps": 1e12}, "at most 1e+09 b/s"),
    ("2g4", {"kind": "degrade", "extra_loss_db": 1e300}, "extra_loss_db must be within 0..200"),
    ("2g4", {"kind": "duplicate", "delay_s": 1e300}, "delay_s must be within 0..10 s"),
    ("2g4", {"kind": "reorder", "delay_s": 11}, "delay_s must be within 0..10 s"),
    ("2g4", {"kind": "blackout", "duration_s": 1e300}, "duration_s must be at most 86400 s"),
    ("2g4", {"kind": "blackout", "start_s": -1e300}, "start_s must be >= 0 s"),
    ("2g4", {"kind": "blackout", "start_s": 1e300}, "more than 3600 s after now"),
    ("2g4", {"kind": "blackout", "start_s": 1e308, "duration_s": 1e4}, "more than 3600 s"),
    ("2g4", {"kind": "corrupt", "bit_flips": 10**18}, "bit_flips must be an integer"),
    ("2g4", {"kind": ["blackout"]}, "unknown fault kind"),
    ("2g4", {"kind": "blackout", "direction": {"up": 1}}, "unknown direction"),
    ("2g4", {"kind": "degrade", "loss_probability": "0.5"}, "must be a finite number"),
    ("2g4", {"kind": "degrade", "loss_probability": True}, "must be a finite number"),
])
def test_absurd_but_finite_faults_are_refused(band_name: str, fault: dict,
                                              reason: str) -> None:
    ch = BandChannel(band_name, 1)
    _refused(ch, _request({"op": "inject", "fault": fault}), 5.0, reason)
    _refused(ch, _request({"op": "inject", "faults": [{"kind": "blackout"}, fault]}), 5.0,
             reason)  # all or nothing: the good one is not added either


def test_a_schedule_may_not_reach_past_an_hour() -> None:
    ch = BandChannel("2g4", 1)
    _refused(ch, _request({"op": "schedule", "schedule": [
        {"after_s": MAX_LEAD_S + 1, "fault": {"kind": "blackout"}}]}), 0.0,
        "after_s must be at most 3600 s")


def test_pending_faults_are_capped_per_link() -> None:
    ch = BandChannel("2g4", 1)
    far = {"kind": "blackout", "duration_s": 1.0}
    for i in range(MAX_FAULTS_PER_CHANNEL):
        apply_request(ch, parse_request(_request(
            {"op": "schedule", "schedule": [{"after_s": 100.0 + i, "fault": far}]})), 0.0)
    _refused(ch, _request({"op": "inject", "fault": far}), 0.0,
             f"a link holds at most {MAX_FAULTS_PER_CHANNEL} faults")
    # The found case: 10,240 far-future faults, 160 requests of 64. None gets in now.
    for _ in range(160):
        with pytest.raises(FaultError):
            apply_request(ch, parse_request(_request({"op": "schedule", "schedule": [
                {"after_s": 3000.0, "fault": far}] * MAX_FAULTS_PER_CHANNEL})), 0.0)
    assert len(ch.faults.items()) == MAX_FAULTS_PER_CHANNEL
    # Ended ones no longer count: the link takes faults again.
    apply_request(ch, parse_request(_request({"op": "inject", "fault": far})), 200.0)


def test_latencies_add_only_up_to_the_bound() -> None:
    faults = [make_fault("degrade", extra_latency_s=MAX_EXTRA_LATENCY_S, start_s=0.0)] * 64
    assert fold(faults, "down").extra_latency_s == MAX_EXTRA_LATENCY_S


# -- after a fault: the link works again, and its state says so ------------------------------
def _flows(ch: BandChannel, t0: float, n: int = 20, dt: float = 0.05) -> int:
    """Frames offered from ``t0`` that arrive within a second of being sent."""
    got = 0
    for i in range(n):
        t = t0 + i * dt
        ch.downlink(FRAME, t)
        got += len(ch.tick(t)[0])
    got += len(ch.tick(t0 + n * dt + 1.0)[0])
    return got


@pytest.mark.parametrize("band_name", ["2g4", "40m"])
@pytest.mark.parametrize("ending", ["expires", "cleared"])
def test_the_worst_allowed_faults_leave_a_working_link(band_name: str, ending: str) -> None:
    b = band(band_name)
    ch = BandChannel(b, 3)
    worst = [make_fault("degrade", extra_latency_s=MAX_EXTRA_LATENCY_S, duration_s=1.0),
             make_fault("bandwidth", bit_rate_bps=math.ceil(min_bit_rate_bps(b)), duration_s=1.0),
             make_fault("duplicate", delay_s=MAX_EXTRA_LATENCY_S, duration_s=1.0)]
    ch.add_faults(worst, 0.0)
    t = 0.0
    while t < 1.0:  # fill the radio's buffer at the low rate while it lasts
        ch.downlink(bytes(200), t)
        ch.tick(t)
        t += 0.01
    if ending == "cleared":
        assert ch.clear_faults() == 3
    state = ch.link_state(1.0)["down"]
    assert state["up"] is False and state["delay_s"] > LINK_LOST_DELAY_S  # honest meanwhile
    after = 1.0 + 2 * MAX_AFTERMATH_S + 1.0  # queue drained, the frames in flight delivered
    ch.tick(after)
    state = ch.link_state(after)["down"]
    assert state["up"] is True and state["delay_s"] < 0.2, state
    assert _flows(ch, after) >= 15  # the band's own losses aside, traffic flows


def test_the_found_faults_cannot_kill_a_link_any_more() -> None:
    for band_name, fault in (("2g4", {"kind": "degrade", "direction": "down",
                                      "extra_latency_s": 1e300, "duration_s": 1}),
                             ("40m", {"kind": "bandwidth", "bit_rate_bps": 1e-300,
                                      "duration_s": 1})):
        ch = BandChannel(band_name, 5)
        with pytest.raises(FaultError):
            apply_request(ch, parse_request(_request(fault)), 0.0)
        assert ch.link_state(0.0)["down"]["up"] is True
        assert _flows(ch, 0.0) >= 15


# -- a seeded fuzz of the parser and the channel behind it ----------------------------------
def test_fuzzed_requests_only_ever_refuse_and_the_link_survives() -> None:
    rng = random.Random(12)
    ch = BandChannel("2g4", 12)
    client = LocalFaultClient({"2g4": ch}, lambda: now, sysid=1)
    now = 0.0
    applied = refused = 0
    for payload in fuzz_payloads(rng, 3000):
        now += 0.01
        ch.downlink(FRAME, now)
        ch.tick(now)
        try:
            apply_request(ch, parse_request(payload), now)
            applied += 1
        except FaultError as exc:
            assert "\n" not in str(exc)
            refused += 1
        assert len(ch.faults.items()) <= MAX_FAULTS_PER_CHANNEL
    assert applied > 200 and refused > 1000
    client.clear("2g4")
    later = now + 2 * MAX_AFTERMATH_S
    ch.tick(later)
    assert ch.link_state(later)["down"]["up"] and _flows(ch, later) >= 15
    with pytest.raises(FaultRefusedError, match="NaN"):
        client.request("2g4", {"op": "inject", "fault": {"kind": "degrade",
                                                         "extra_loss_db": math.nan}})
