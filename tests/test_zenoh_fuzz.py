"""A seeded fuzz of everything the SITL declares on zenoh (issue 12), against a real SITL
subprocess: its one queryable, ``amphib/<sysid>/link/*/fault``, by every key that reaches it
(each band, an unknown band, patterns, selector parameters), with random bytes, deep
nesting, huge numbers, wrong types and truncated JSON; puts of the same on the keys it
publishes (it subscribes to none, so they must reach nothing); an oversized payload and a
flood. Every refusal is one line; afterwards the SITL still publishes truth and link state,
its links carry traffic, and it flies."""

from __future__ import annotations

import json
import random
import threading
import time
from collections.abc import Iterator

import pytest
import zenoh
from plane_fuzz import fuzz_payloads
from pymavlink import mavutil

from firmware_sim.sitl import zenoh_plane
from firmware_sim.sitl.fault_requests import MAX_REQUEST_BYTES
from firmware_sim.sitl.zenoh_plane import MAX_QUEUED_QUERIES, MAX_REASON_CHARS, ZenohPlane
from firmware_sim.testing import SitlProcess, free_tcp_port
from link_models.channel import BandChannel
from link_models.zenoh_session import (
    FaultClient,
    alive_key,
    fault_key,
    gcs_state_key,
    link_state_key,
    open_session,
    truth_key,
    wait_for_peer,
)

M = mavutil.mavlink
SPEEDUP = 5.0
SYSID = 1


@pytest.fixture(scope="module")
def sitl(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SitlProcess]:
    with SitlProcess(tmp_path_factory.mktemp("fuzz"), speedup=SPEEDUP, sysid=SYSID) as proc:
        yield proc


@pytest.fixture(scope="module")
def session(sitl: SitlProcess) -> Iterator[zenoh.Session]:
    s = sitl.open_zenoh()
    FaultClient(s, SYSID).list("2g4")  # asks until the queryable's declaration has arrived
    yield s
    s.close()


def _bodies(session: zenoh.Session, key: str, payload: bytes | None,
            timeout: float = 5.0) -> list[dict]:
    out = []
    for reply in session.get(key, payload=payload, timeout=timeout):
        sample = reply.ok if reply.ok is not None else reply.err
        body = json.loads(sample.payload.to_string())
        assert isinstance(body, dict)
        if reply.ok is None:
            error = body["error"]
            assert "\n" not in error and len(error) <= MAX_REASON_CHARS, error
        out.append(body)
    return out


def _alive(sitl: SitlProcess) -> None:
    assert sitl.proc is not None and sitl.proc.poll() is None, sitl.log_lines[-5:]


def test_a_kilobyte_of_brackets_is_refused_in_one_line(sitl: SitlProcess,
                                                       session: zenoh.Session) -> None:
    (body,) = _bodies(session, fault_key(SYSID, "2g4"), b"[" * 1000)
    assert body["ok"] is False and "nests more than 4 levels" in body["error"]
    (body,) = _bodies(session, fault_key(SYSID, "2g4"), b"x" * (MAX_REQUEST_BYTES + 1))
    assert f"at most {MAX_REQUEST_BYTES}" in body["error"]
    _alive(sitl)


def _keys(rng: random.Random) -> str:
    """A key that reaches the queryable, or nearly does, perhaps with selector parameters."""
    key = rng.choice([fault_key(SYSID, "2g4"), fault_key(SYSID, "40m"), fault_key(SYSID, "5g"),
                      f"amphib/{SYSID}/link/*/fault", "amphib/*/link/*/fault",
                      f"amphib/{SYSID}/**", f"amphib/{SYSID}/link/$*/fault"])
    if rng.random() < 0.3:
        alphabet = "abcdefghijklmnopqrstuvwxyz0123456789_-.=é"
        params = [f"{rng.choice(['op', 'kind', 'id', 'direction', 'x' * 80])}="
                  f"{''.join(rng.choice(alphabet) for _ in range(rng.randrange(90)))}"
                  for _ in range(rng.randrange(1, 12))]
        key += "?" + ";".join(params)
    return key


@pytest.mark.timeout(300)
def test_fuzzed_queries_and_puts_then_the_sitl_still_flies(sitl: SitlProcess,
                                                           session: zenoh.Session) -> None:
    rng = random.Random(1212)
    answered = refused = 0
    for payload in fuzz_payloads(rng, 400):
        key = _keys(rng)
        use_payload = payload if rng.random() < 0.9 else None
        try:
            bodies = _bodies(session, key, use_payload)
        except zenoh.ZError:  # a selector zenoh itself will not send: fine
            continue
        for body in bodies:
            answered += body.get("ok") is not False
            refused += body.get("ok") is False
        if rng.random() < 0.3:  # the SITL publishes these keys and subscribes to none
            put_key = rng.choice([truth_key(SYSID), link_state_key(SYSID, "2g4"),
                                  alive_key(SYSID), gcs_state_key(SYSID),
                                  fault_key(SYSID, "40m")])
            session.put(put_key, payload)
    assert answered > 20 and refused > 200, (answered, refused)
    _alive(sitl)
    _flood(session)
    _alive(sitl)
    _recovers_and_flies(sitl, session)
    assert not any("Traceback" in line or "internal error" in line
                   for line in sitl.log_lines), sitl.log_lines[-10:]


def _flood(session: zenoh.Session) -> None:
    """300 queries at once: each is answered or refused (busy), none is lost for good."""
    done = threading.Event()
    lock = threading.Lock()
    counts = {"ok": 0, "busy": 0, "other": 0, "finished": 0}

    def on_reply(reply: zenoh.Reply) -> None:
        with lock:
            if reply.ok is not None:
                counts["ok"] += 1
            else:
                text = reply.err.payload.to_string()
                counts["busy" if "busy" in text else "other"] += 1

    def finished() -> None:
        with lock:
            counts["finished"] += 1
            if counts["finished"] == 300:
                done.set()

    for i in range(300):
        session.get(fault_key(SYSID, "2g4" if i % 2 else "40m"),
                    zenoh.handlers.Callback(on_reply, finished),
                    payload=json.dumps({"op": "list"}), timeout=10.0)
    assert done.wait(30.0), counts
    assert counts["ok"] + counts["busy"] == 300 and counts["ok"] >= 64, counts


def _recovers_and_flies(sitl: SitlProcess, session: zenoh.Session) -> None:
    faults = FaultClient(session, SYSID)
    for band in ("2g4", "40m"):
        faults.clear(band)
    time.sleep(25.0 / SPEEDUP)  # what the fuzz left in flight lands (the aftermath bound)
    for band in ("2g4", "40m"):
        before = faults.list(band)["link"]["down"]["counters"]["delivered"]
        time.sleep(0.3)
        state = faults.list(band)
        assert state["active"] == [] and state["pending"] == [], state
        link = state["link"]
        assert link["down"]["up"] is True and link["up"]["up"] is True, link
        assert link["down"]["counters"]["delivered"] > before  # traffic flows
    truths = _truths(session, 3)
    assert truths[-1]["time_s"] > truths[0]["time_s"]
    _take_off(sitl)
    assert _truths(session, 1)[-1]["position"]["down_m"] < -3.0  # the truth says: flying


def _truths(session: zenoh.Session, n: int) -> list[dict]:
    got: list[dict] = []
    enough = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        got.append(json.loads(sample.payload.to_string()))
        if len(got) >= n:
            enough.set()

    sub = session.declare_subscriber(truth_key(SYSID), on_sample)
    try:
        assert enough.wait(10.0), got
    finally:
        sub.undeclare()
    return got


def _take_off(sitl: SitlProcess) -> None:
    """GUIDED, arm, take off to 5 m over the wired link, with pymavlink alone."""
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{sitl.ground_port('wired')}",
                                      source_system=255, source_component=190)
    try:
        assert conn.wait_heartbeat(timeout=30) is not None
        last_beat = 0.0

        def wait(kind: str, cond, timeout: float = 30.0):
            nonlocal last_beat
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                if time.monotonic() - last_beat > 1.0:
                    conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                    last_beat = time.monotonic()
                msg = conn.recv_match(type=kind, blocking=True, timeout=0.5)
                if msg is not None and cond(msg):
                    return msg
            raise AssertionError(f"no {kind} as expected within {timeout} s")

        def command(cmd: int, *params: float) -> None:
            p = list(params) + [0.0] * (7 - len(params))
            for attempt in range(5):
                conn.mav.command_long_send(SYSID, 1, cmd, attempt, *p)
                try:
                    ack = wait("COMMAND_ACK", lambda m: m.command == cmd, 3.0)
                except AssertionError:
                    continue
                assert ack.result == M.MAV_RESULT_ACCEPTED, (cmd, ack.result)
                return
            raise AssertionError(f"command {cmd}: no COMMAND_ACK")

        wait("GPS_RAW_INT", lambda m: m.fix_type >= 3, 60.0)
        command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)  # GUIDED
        command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)
        wait("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 4000, 60.0)
    finally:
        conn.close()


# -- the plane in this process: the queue bound and a bug in a handler -----------------------
class _FakeSitl:
    """What ``ZenohPlane`` reads of a ``Sitl``: its sysid, channels, truth and log."""

    def __init__(self) -> None:
        self.config = type("Config", (), {"sysid": 7})()
        self.channels = {"2g4": BandChannel("2g4", 1), "40m": BandChannel("40m", 2)}
        self.lines: list[str] = []

    def truth(self) -> dict:
        return {"time_s": 0.0}

    def log(self, line: str) -> None:
        self.lines.append(line)


@pytest.fixture
def plane() -> Iterator[tuple[ZenohPlane, zenoh.Session, _FakeSitl]]:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    fake = _FakeSitl()
    p = ZenohPlane.open(fake, [endpoint])
    client = open_session(connect=[endpoint])
    assert wait_for_peer(client, 5.0)
    yield p, client, fake
    client.close()
    p.close()


def _ask(client: zenoh.Session, n: int, timeout: float) -> tuple[list[str], threading.Event]:
    errors: list[str] = []
    finished = [0]
    done = threading.Event()
    lock = threading.Lock()

    def on_reply(reply: zenoh.Reply) -> None:
        if reply.err is not None:
            with lock:
                errors.append(json.loads(reply.err.payload.to_string())["error"])

    def on_end() -> None:
        with lock:
            finished[0] += 1
            if finished[0] == n:
                done.set()

    for _ in range(n):
        client.get(fault_key(7, "2g4"), zenoh.handlers.Callback(on_reply, on_end),
                   payload=b'{"op": "list"}', timeout=timeout)
    return errors, done


def _warm_up(p: ZenohPlane, client: zenoh.Session) -> None:
    """Ask until one query is answered: the queryable's declaration has reached the client."""
    for _ in range(100):
        _, done = _ask(client, 1, timeout=0.5)
        while not done.is_set():
            p.service(0.0)
            time.sleep(0.005)
        if p.answered:
            return
        time.sleep(0.02)
    raise AssertionError("the plane's queryable never answered")


def test_a_flood_is_refused_busy_beyond_the_queue(plane) -> None:
    p, client, _ = plane
    _warm_up(p, client)
    errors, done = _ask(client, MAX_QUEUED_QUERIES + 40, timeout=10.0)
    deadline = time.monotonic() + 5.0
    while len(errors) < 40 and time.monotonic() < deadline:  # nobody services meanwhile
        time.sleep(0.01)
    assert len(errors) == 40 and all(e.startswith("busy:") for e in errors), errors[:3]
    for step in range(1, 100):  # the simulation loop drains the rest, 16 a call
        p.service(step * 0.01)
        if done.wait(0.01):
            break
    assert done.is_set() and p.answered == 1 + MAX_QUEUED_QUERIES and len(errors) == 40


def test_a_bug_in_a_handler_is_logged_and_refused_not_raised(plane, monkeypatch) -> None:
    p, client, fake = plane

    def broken(*_args: object, **_kw: object) -> dict:
        raise RuntimeError("a bug\nover two lines")

    _warm_up(p, client)
    monkeypatch.setattr(zenoh_plane, "apply_request", broken)
    errors, done = _ask(client, 1, timeout=5.0)
    while not done.is_set():
        p.service(0.0)  # must not raise
        time.sleep(0.01)
    assert errors == ["internal error; nothing applied"]
    assert fake.lines == ["internal error answering a fault request: RuntimeError: a bug "
                          "over two lines"]
