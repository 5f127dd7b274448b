"""The SITL's zenoh simulation plane end to end: a real SITL subprocess, real zenoh sessions,
real UDP. Truth against GLOBAL_POSITION_INT, link state, liveliness, and every fault path of
the queryable (a 2g4 blackout really silences the 2g4 ground port), and bad requests refused
with nothing half-applied."""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Iterator

import pytest
import zenoh
from pymavlink import mavutil

from firmware_sim.testing import SitlProcess
from link_models.zenoh_session import (
    FaultClient,
    FaultRefusedError,
    alive_key,
    fault_key,
    link_state_key,
    truth_key,
)

M = mavutil.mavlink
SPEEDUP = 5.0


@pytest.fixture(scope="module")
def sitl(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SitlProcess]:
    with SitlProcess(tmp_path_factory.mktemp("plane"), speedup=SPEEDUP) as proc:
        yield proc


@pytest.fixture(scope="module")
def session(sitl: SitlProcess) -> Iterator[zenoh.Session]:
    s = sitl.open_zenoh()
    yield s
    s.close()


@pytest.fixture
def faults(sitl: SitlProcess, session: zenoh.Session) -> Iterator[FaultClient]:
    client = FaultClient(session, sitl.sysid)
    for band in ("2g4", "40m"):
        client.clear(band)
    yield client
    for band in ("2g4", "40m"):
        client.clear(band)


class Ground:
    """A ground port: counts the vehicle's MAVLink (not the local radio's RADIO_STATUS)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.mav = M.MAVLink(None)
        self.mav.robust_parsing = True
        self.vehicle = 0
        self.radio_status = 0
        self.last: dict[str, object] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65535)
            except (TimeoutError, OSError):
                continue
            for msg in self.mav.parse_buffer(data) or []:
                kind = msg.get_type()
                if kind == "BAD_DATA":
                    continue
                if kind == "RADIO_STATUS":
                    self.radio_status += 1
                else:
                    self.vehicle += 1
                    self.last[kind] = msg

    def count_over(self, seconds: float) -> int:
        start = self.vehicle
        time.sleep(seconds)
        return self.vehicle - start

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


@pytest.fixture
def ground_2g4(sitl: SitlProcess) -> Iterator[Ground]:
    g = Ground(sitl.ground_port("2g4"))
    yield g
    g.close()


def _samples(session: zenoh.Session, key: str, n: int, timeout_s: float = 10.0) -> list[dict]:
    got: list[dict] = []
    done = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        got.append(json.loads(sample.payload.to_string()))
        if len(got) >= n:
            done.set()

    sub = session.declare_subscriber(key, on_sample)
    try:
        assert done.wait(timeout_s), f"only {len(got)} samples on {key}"
    finally:
        sub.undeclare()
    return got


def test_truth_agrees_with_global_position_int(sitl: SitlProcess,
                                                session: zenoh.Session) -> None:
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{sitl.ground_port('wired')}")
    try:
        gpi = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=10)
        medium = conn.recv_match(type="NAMED_VALUE_INT", condition="NAMED_VALUE_INT.name=='MEDIUM'",
                                 blocking=True, timeout=10)
        truths = _samples(session, truth_key(sitl.sysid), 3)
    finally:
        conn.close()
    assert gpi is not None and medium is not None
    t = truths[-1]
    assert t["sysid"] == sitl.sysid
    times = [x["time_s"] for x in truths]
    assert times == sorted(times) and 0.05 <= times[1] - times[0] <= 0.15  # 10 Hz simulated
    pos = t["position"]
    # The estimate (GLOBAL_POSITION_INT) sits on the truth within GPS-grade error.
    assert pos["lat_deg"] == pytest.approx(gpi.lat / 1e7, abs=2e-5)
    assert pos["lon_deg"] == pytest.approx(gpi.lon / 1e7, abs=3e-5)
    assert pos["alt_amsl_m"] == pytest.approx(gpi.alt / 1000.0, abs=1.5)
    assert -pos["down_m"] == pytest.approx(gpi.relative_alt / 1000.0, abs=1.5)
    # Standing at home: on the ground, hull above the water, and the autopilot agrees.
    assert (t["medium"], t["medium_name"]) == (3, "ground") and medium.value == 3
    assert t["depth_m"] < 0.0
    assert [b["name"] for b in t["batteries"]] == ["aerial", "aquatic"]
    assert all(3.0 < b["voltage_v"] < 4.5 for b in t["batteries"])
    assert set(t["attitude"]) >= {"roll_deg", "pitch_deg", "yaw_deg"}
    assert len(t["velocity_ned_m_s"]) == 3


def test_link_state_is_published_per_band_and_direction(sitl: SitlProcess,
                                                        session: zenoh.Session) -> None:
    for band in ("2g4", "40m"):
        states = _samples(session, link_state_key(sitl.sysid, band), 2)
        s = states[-1]
        assert s["band"] == band and s["sysid"] == sitl.sysid
        assert 0.3 <= states[1]["time_s"] - states[0]["time_s"] <= 0.7  # 2 Hz simulated
        for d in ("down", "up"):
            assert s[d]["up"] is True
            assert {"rssi_dbm", "snr_db", "per", "counters", "faults"} <= set(s[d])
        assert s["down"]["counters"]["delivered"] > 0


def test_a_2g4_blackout_silences_the_2g4_ground_port_until_it_ends(
        faults: FaultClient, ground_2g4: Ground) -> None:
    assert ground_2g4.count_over(0.4) > 5  # telemetry flows
    reply = faults.inject("2g4", {"kind": "blackout", "duration_s": 4.0})  # 0.8 s wall at 5x
    assert [f["kind"] for f in reply["active"]] == ["blackout"]
    assert reply["active"][0]["end_s"] == pytest.approx(reply["time_s"] + 4.0)
    time.sleep(0.05)  # what was already in the air lands
    assert ground_2g4.count_over(0.5) == 0
    radio = ground_2g4.radio_status
    end = reply["active"][0]["end_s"]
    while faults.list("2g4")["time_s"] < end:  # simulated time, however loaded the machine
        time.sleep(0.05)
    assert ground_2g4.count_over(0.4) > 5
    assert ground_2g4.radio_status >= radio  # the ground radio kept reporting throughout
    assert faults.list("2g4")["active"] == []


def test_a_blackout_until_cleared_and_the_clear(faults: FaultClient,
                                                ground_2g4: Ground) -> None:
    faults.inject("2g4", {"kind": "blackout", "direction": "down"})
    time.sleep(0.05)
    assert ground_2g4.count_over(0.4) == 0
    assert faults.list("40m")["link"]["down"]["up"] is True  # the other band is untouched
    reply = faults.clear("2g4")
    assert reply["removed"] == 1 and reply["active"] == []
    assert ground_2g4.count_over(0.4) > 5


@pytest.mark.parametrize(("fault", "counter"), [
    ({"kind": "degrade", "loss_probability": 1.0}, "lost_fault"),
    ({"kind": "corrupt", "probability": 1.0, "bit_flips": 3}, "corrupted"),
    ({"kind": "duplicate", "probability": 1.0}, "duplicated"),
    ({"kind": "reorder", "probability": 0.5, "delay_s": 0.05}, "reordered"),
])
def test_each_fault_kind_acts_on_the_channel(faults: FaultClient, fault: dict,
                                             counter: str) -> None:
    before = faults.list("2g4")["link"]["down"]["counters"][counter]
    reply = faults.inject("2g4", {**fault, "direction": "down", "duration_s": 2.0})
    (active,) = reply["active"]
    assert {k: active[k] for k in fault} == fault
    time.sleep(0.3)
    after = faults.list("2g4")["link"]["down"]["counters"][counter]
    assert after > before


def test_a_bandwidth_cap_fills_the_radio_queue(faults: FaultClient) -> None:
    faults.inject("2g4", {"kind": "bandwidth", "bit_rate_bps": 2200.0, "direction": "down"})
    time.sleep(0.4)
    link = faults.list("2g4")["link"]["down"]
    assert link["queue_bytes"] > 200  # at 2.2 kb/s (the floor) the telemetry piles up
    assert [f["kind"] for f in link["faults"]] == ["bandwidth"]


def test_a_schedule_runs_in_simulated_time(faults: FaultClient) -> None:
    reply = faults.schedule("40m", [(1.0, {"kind": "blackout", "duration_s": 2.0}),
                                    (3.5, {"kind": "degrade", "extra_loss_db": 6.0,
                                           "duration_s": 2.0})])
    assert reply["active"] == [] and [f["kind"] for f in reply["pending"]] == \
        ["blackout", "degrade"]
    t0 = reply["time_s"]
    assert reply["pending"][0]["start_s"] == pytest.approx(t0 + 1.0)

    def wait_until(sim_t: float) -> dict:
        while True:
            now = faults.list("40m")
            if now["time_s"] >= sim_t:
                return now
            time.sleep(0.02)

    during = wait_until(t0 + 1.5)
    assert [f["kind"] for f in during["active"]] == ["blackout"], during["time_s"] - t0
    assert during["link"]["down"]["up"] is False
    during = wait_until(t0 + 4.0)
    assert [f["kind"] for f in during["active"]] == ["degrade"], during["time_s"] - t0
    late = wait_until(t0 + 5.6)
    assert late["active"] == [] and late["pending"] == []


def test_clear_by_kind_direction_and_id(faults: FaultClient) -> None:
    added = faults.inject("40m", {"kind": "blackout", "direction": "up"},
                          {"kind": "degrade", "extra_loss_db": 3.0},
                          {"kind": "corrupt", "direction": "down"})["added"]
    assert len(added) == 3
    assert faults.clear("40m", kind="degrade")["removed"] == 1
    reply = faults.clear("40m", direction="up")
    assert reply["removed"] == 1 and [f["kind"] for f in reply["active"]] == ["corrupt"]
    with pytest.raises(FaultRefusedError, match="no fault with id 999"):
        faults.clear("40m", ids=[added[2], 999])  # all or nothing
    reply = faults.clear("40m", ids=[added[2]])
    assert reply["removed"] == 1 and reply["active"] == []


def test_selector_parameters_and_the_bare_forms(sitl: SitlProcess, session: zenoh.Session,
                                                faults: FaultClient) -> None:
    key = fault_key(sitl.sysid, "2g4")
    (r,) = faults.query(key, {"kind": "blackout", "duration_s": 30})  # a bare fault: inject
    assert r["ok"] and r["op"] == "inject"
    (r,) = faults.query(key, [{"kind": "duplicate"}, {"kind": "reorder"}])  # a bare list
    assert r["ok"] and len(r["active"]) == 3
    (r,) = faults.query(f"{key}?op=clear;kind=blackout")
    assert r["ok"] and r["removed"] == 1 and len(r["active"]) == 2
    (r,) = faults.query(key)  # no payload: list
    assert r["op"] == "list" and "link" in r
    both = faults.query(f"amphib/{sitl.sysid}/link/*/fault", {"op": "list"})
    assert sorted(x["band"] for x in both) == ["2g4", "40m"]


@pytest.mark.parametrize(("body", "reason"), [
    ({"op": "inject", "faults": [{"kind": "blackout"}, {"kind": "degrade"}]},
     "a degrade fault needs"),
    ({"op": "inject", "fault": {"kind": "blackout", "duration_s": -1}}, "duration_s must be > 0"),
    ({"op": "inject", "fault": {"kind": "blackout", "seconds": 3}}, "unknown fault field"),
    ({"op": "inject", "fault": {"kind": "sunspots"}}, "unknown fault kind"),
    ({"op": "inject", "fault": {"kind": "blackout", "direction": "sideways"}},
     "unknown direction"),
    ({"op": "inject", "fault": {"kind": "corrupt", "bit_rate_bps": 10}}, "does not apply"),
    ({"op": "inject", "fault": {"kind": "blackout", "start_s": 0.0, "duration_s": 0.01}},
     "before now"),
    ({"op": "schedule", "schedule": [{"after_s": -2, "fault": {"kind": "blackout"}}]},
     "after_s must be a number >= 0"),
    ({"op": "detonate"}, "unknown op"),
    ({"op": "clear", "kind": "blackout", "id": 1}, "not both"),
    ({"op": "list", "fault": {}}, "do(es) not belong"),
    ("not an object", "must be a JSON object or list"),
])
def test_bad_requests_are_refused_with_the_reason_and_change_nothing(
        faults: FaultClient, body: object, reason: str) -> None:
    faults.inject("2g4", {"kind": "duplicate"})
    with pytest.raises(FaultRefusedError) as err:
        faults.request("2g4", body)
    assert reason in err.value.reason
    assert err.value.reply["ok"] is False
    assert [f["kind"] for f in faults.list("2g4")["active"]] == ["duplicate"]


def test_malformed_json_unknown_band_and_patterns_are_refused(
        sitl: SitlProcess, session: zenoh.Session, faults: FaultClient) -> None:
    (r,) = [json.loads((x.err or x.ok).payload.to_string()) for x in
            session.get(fault_key(sitl.sysid, "2g4"), payload="{not json", timeout=5)]
    assert r["ok"] is False and "not JSON" in r["error"]
    with pytest.raises(FaultRefusedError, match="unknown band '5g'"):
        faults.request("5g", {"op": "inject", "fault": {"kind": "blackout"}})
    (r,) = faults.query(f"amphib/{sitl.sysid}/link/*/fault",
                        {"op": "inject", "fault": {"kind": "blackout"}})
    assert r["ok"] is False and "needs one band" in r["error"]
    assert faults.list("2g4")["active"] == [] and faults.list("40m")["active"] == []


def test_the_liveliness_token_lives_and_dies_with_the_sitl(tmp_path) -> None:
    proc = SitlProcess(tmp_path / "s", speedup=2.0, sysid=42).start()
    session = proc.open_zenoh()
    try:
        events: list[tuple[str, str]] = []
        seen, gone = threading.Event(), threading.Event()

        def on_change(sample: zenoh.Sample) -> None:
            events.append((str(sample.key_expr), str(sample.kind)))
            (gone if sample.kind == zenoh.SampleKind.DELETE else seen).set()

        sub = session.liveliness().declare_subscriber(alive_key(42), on_change, history=True)
        assert seen.wait(5.0), events
        # A query may reach the router before the token's declaration has spread: ask again.
        alive: list[str] = []
        for _ in range(20):
            alive = [str(r.ok.key_expr) for r in session.liveliness().get("amphib/*/alive",
                                                                           timeout=5) if r.ok]
            if alive:
                break
            time.sleep(0.1)
        assert alive == [alive_key(42)]
        proc.proc.kill()  # no clean shutdown: the token must still go
        assert gone.wait(10.0), events
        assert [r for r in session.liveliness().get("amphib/*/alive", timeout=1) if r.ok] == []
        sub.undeclare()
    finally:
        session.close()
        proc.stop()
