"""The packet channel: statistics, queueing, order, seeding, faults, RADIO_STATUS, state."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from firmware_sim.sitl.link_seam import LinkSeam
from firmware_sim.sitl.streams import PROFILES, StreamSchedule
from link_models import calibration as cal
from link_models.bands import BAND_2G4, BAND_40M, Band, GilbertElliott
from link_models.budget import LinkGeometry
from link_models.channel import BandChannel, make_channels
from link_models.faults import Degrade, FaultError, blackout, corrupt, fault_from_dict, make_fault
from link_models.radio_status import SIK_COMPONENT_ID, SIK_SYSTEM_ID, sik_to_dbm, sik_units
from protocols.base import mavlink

NO_BURSTS = GilbertElliott(p=0.0, r=1.0)
CLOSE = LinkGeometry.at(10.0, height_m=5.0)


def _quiet(b: Band, **kw) -> Band:
    """The band without its burst chain (and with any other overrides)."""
    return replace(b, bursts=NO_BURSTS, **kw)


def _frame(i: int, n: int = 40) -> bytes:
    return i.to_bytes(4, "big") + bytes(n - 4)


def _run(ch: BandChannel, count: int, spacing_s: float, direction: str = "down",
         n: int = 40, t0: float = 0.0) -> list[tuple[int, float]]:
    """Send ``count`` numbered frames; returns (number, delivery time) of what arrived."""
    send = ch.downlink if direction == "down" else ch.uplink
    got: list[tuple[int, float]] = []
    t = t0
    for i in range(count):
        t = t0 + i * spacing_s
        send(_frame(i, n), t)
        down, up = ch.tick(t)
        got.extend((int.from_bytes(f[:4], "big"), t) for f in (down if direction == "down"
                                                               else up))
    t += 10.0
    down, up = ch.tick(t)
    got.extend((int.from_bytes(f[:4], "big"), t) for f in (down if direction == "down" else up))
    return got


def test_it_is_a_link_seam() -> None:
    ch: LinkSeam = BandChannel("2g4", 1)
    assert ch.downlink(b"\xfd" + bytes(20), 0.0) == []
    assert ch.tick(1.0)[0] == [b"\xfd" + bytes(20)]


# --- statistics -----------------------------------------------------------------------------

@pytest.mark.parametrize("target", [0.05, 0.3, 0.7])
def test_loss_rate_is_the_budget_per_within_its_binomial_interval(target: float) -> None:
    b = _quiet(BAND_2G4)
    dist = cal.range_at_per(b, target, height_m=5.0, direction="down")
    ch = BandChannel(b, np.random.default_rng(11), geometry=LinkGeometry.at(dist, height_m=5.0))
    per = ch.budget("down").per
    assert per == pytest.approx(target, abs=1e-3)
    n = 20_000
    got = _run(ch, n, 0.01)
    p_hat = 1.0 - len(got) / n
    half = 3.29 * math.sqrt(per * (1 - per) / n)  # 99.9 % interval
    assert abs(p_hat - per) < half
    s = ch.stats("down")
    assert s.lost_channel == n - len(got) and s.offered == n and s.delivered == len(got)
    assert s.rx_errors == s.lost_channel  # heard, but failed the CRC


def test_gilbert_elliott_loss_rate_and_mean_burst() -> None:
    ge = GilbertElliott(p=0.05, r=0.25)
    ch = BandChannel(replace(BAND_2G4, bursts=ge), np.random.default_rng(5), geometry=CLOSE)
    assert ch.budget("down").per < 1e-9
    n = 100_000
    got = {i for i, _ in _run(ch, n, 0.005)}
    lost = np.array([i not in got for i in range(n)])
    # Markov-correlated losses: the variance grows by (1 + λ)/(1 − λ), λ = 1 − p − r.
    lam = 1 - ge.p - ge.r
    sd = math.sqrt(ge.bad_fraction * (1 - ge.bad_fraction) / n * (1 + lam) / (1 - lam))
    assert abs(lost.mean() - ge.bad_fraction) < 3.29 * sd
    edges = np.diff(np.concatenate(([0], lost.astype(int), [0])))
    bursts = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    se = math.sqrt(1 - ge.r) / ge.r / math.sqrt(len(bursts))
    assert abs(bursts.mean() - ge.mean_burst_packets) < 3.29 * se
    assert ch.stats("down").lost_burst == lost.sum()


def test_latency_is_airtime_plus_fixed_plus_exponential_jitter() -> None:
    b = _quiet(BAND_2G4)
    ch = BandChannel(b, np.random.default_rng(3), geometry=CLOSE)
    airtime = b.airtime_s(40)
    lat = []
    t = 0.0
    for i in range(5000):
        t = i * 0.05
        ch.downlink(_frame(i), t)
        lat.append(ch.next_delivery_s("down") - t)
        assert len(ch.tick(t + 0.049)[0]) == 1
    jitter = np.array(lat) - airtime - b.latency_s
    assert jitter.min() >= 0.0
    assert jitter.mean() == pytest.approx(b.jitter_s, rel=0.05)
    assert stats.kstest(jitter, "expon", args=(0.0, b.jitter_s)).pvalue > 1e-3


def test_delivery_is_in_order_despite_jitter() -> None:
    # Spacing below the jitter: later frames would overtake, but the channel keeps order.
    ch = BandChannel(_quiet(BAND_2G4, jitter_s=5e-3), np.random.default_rng(2), geometry=CLOSE)
    got = [i for i, _ in _run(ch, 3000, 0.001)]
    assert got == sorted(got) and len(got) == 3000


def test_the_same_seed_gives_the_same_losses() -> None:
    far = LinkGeometry.at(80.0, height_m=5.0)
    runs = [[i for i, _ in _run(BandChannel("2g4", np.random.default_rng(s), geometry=far),
                                3000, 0.01)] for s in (42, 42, 43)]
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]
    # An int seed works too, and channels made together do not share draws.
    a, b = make_channels(9)["2g4"], make_channels(9)["2g4"]
    for ch in (a, b):
        ch.update_geometry(far)
    assert [i for i, _ in _run(a, 500, 0.01)] == [i for i, _ in _run(b, 500, 0.01)]


# --- serialisation and the queue --------------------------------------------------------------

def test_serialisation_at_the_bit_rate_and_a_bounded_queue() -> None:
    b = _quiet(BAND_40M)
    ch = BandChannel(b, np.random.default_rng(1), geometry=LinkGeometry.at(5.0, height_m=1.0))
    # Offer ~5x what the air carries: 100-byte datagrams every 20 ms for 20 s.
    n, spacing, size = 1000, 0.02, 100
    peak = 0
    lowest_txbuf = 100
    for i in range(n):
        ch.downlink(_frame(i, size), i * spacing)
        peak = max(peak, ch.queue_bytes("down"))
        lowest_txbuf = min(lowest_txbuf, ch.radio_status("vehicle").txbuf)
        ch.tick(i * spacing)
    assert peak <= b.queue_bytes
    # The vehicle radio's txbuf reported how full its buffer was.
    assert lowest_txbuf < 15
    s = ch.stats("down")
    assert s.dropped_queue > 0.6 * n
    ch.tick(1e3)
    s = ch.stats("down")
    carried = s.delivered * b.airtime_s(size)
    assert carried == pytest.approx(n * spacing, rel=0.05)  # the air was busy all along
    assert s.offered == s.delivered + s.dropped_queue + s.lost
    assert ch.radio_status("vehicle").txbuf == 100  # drained


def test_half_duplex_directions_share_the_air() -> None:
    b = _quiet(BAND_40M, jitter_s=0.0)
    ch = BandChannel(b, 1, geometry=LinkGeometry.at(5.0, height_m=1.0))
    ch.uplink(bytes(200), 0.0)
    ch.downlink(bytes(40), 0.0)
    t_down = ch.next_delivery_s("down")
    assert t_down == pytest.approx(b.airtime_s(200) + b.airtime_s(40) + b.latency_s)


def test_default_40m_telemetry_fits() -> None:
    """The SITL's thinned 40 MHz streams, at their largest frames, plus RADIO_STATUS and the
    ground's heartbeat, go through at the design point without a queue drop."""
    ch = BandChannel("40m", np.random.default_rng(4),
                     geometry=LinkGeometry.at(cal.DESIGN_40M.distance_m,
                                              depth_m=cal.DESIGN_40M.depth_m))
    size = {m: mavlink.mavlink_map[m].unpacker.size + 12 for m in PROFILES["40m"]}
    copies = {mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 2}  # one per battery
    radio_status = mavlink.MAVLink_radio_status_message.unpacker.size + 12
    heartbeat = mavlink.MAVLink_heartbeat_message.unpacker.size + 12
    schedule = StreamSchedule("40m")
    peak_queue = 0
    t = 0.0
    duration = 300.0
    for k in range(int(duration * 100)):  # the SITL services its links at 100 Hz
        t = k / 100.0
        for msg_id in schedule.due(t):
            for _ in range(copies.get(msg_id, 1)):
                ch.downlink(bytes(size[msg_id]), t)
        if k % 100 == 0:
            ch.downlink(bytes(radio_status), t)
            ch.uplink(bytes(heartbeat), t)
        peak_queue = max(peak_queue, ch.queue_bytes("down"))
        ch.tick(t)
    down, up = ch.stats("down"), ch.stats("up")
    assert down.dropped_queue == 0 and up.dropped_queue == 0
    utilisation = (down.airtime_s + up.airtime_s) / duration
    assert utilisation < 0.5
    assert peak_queue < 0.6 * BAND_40M.queue_bytes
    assert ch.radio_status("vehicle").txbuf > 50


# --- faults -----------------------------------------------------------------------------------

def test_blackout_one_direction_for_its_window() -> None:
    ch = BandChannel(_quiet(BAND_2G4), 1, geometry=CLOSE)
    fid = ch.add_fault(make_fault("blackout", "down", start_s=1.0, duration_s=2.0))
    assert fid == 1 and ch.active_faults(0.5) == [] and len(ch.active_faults(1.5)) == 1
    down_times, up_times = [], []
    for i in range(400):
        t = i * 0.01
        ch.downlink(_frame(i), t)
        ch.uplink(_frame(i), t)
        d, u = ch.tick(t + 0.0099)
        down_times += [int.from_bytes(f[:4], "big") * 0.01 for f in d]
        up_times += [int.from_bytes(f[:4], "big") * 0.01 for f in u]
    assert not any(1.0 <= x < 3.0 for x in down_times)
    assert any(x >= 3.0 for x in down_times) and any(x < 1.0 for x in down_times)
    assert len(up_times) == 400  # the other way was untouched
    assert ch.stats("down").lost_fault == 200
    assert ch.stats("down").rx_errors == 0  # nothing was heard


def test_blackout_context_manager_on_a_registry() -> None:
    channels = make_channels(3, geometry=CLOSE)
    ch = channels["2g4"]
    ch.tick(10.0)
    with blackout(channels, "2g4", seconds=5) as fid:
        (f,) = ch.active_faults()
        assert f.start_s == 10.0 and f.end_s == 15.0 and f.kind == "blackout"
        assert not ch.is_up("down") and not ch.is_up("up")
        assert channels["40m"].active_faults() == []
        assert isinstance(fid, int)
        state = ch.link_state()
        assert state["down"]["up"] is False
    assert ch.active_faults() == [] and ch.is_up("down")
    with pytest.raises(FaultError, match="name the band"), blackout(channels, seconds=1):
        pass


def test_corruption_is_rejected_by_the_mavlink_crc() -> None:
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = [bytes(mavlink.MAVLink_attitude_message(i, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03)
                    .pack(enc)) for i in range(300)]
    ch = BandChannel(_quiet(BAND_2G4), 8, geometry=CLOSE)
    ch.add_fault(make_fault("corrupt", bit_flips=3))

    def decoded(datagrams: list[bytes]) -> int:
        good = 0
        for d in datagrams:
            dec = mavlink.MAVLink(None)
            dec.robust_parsing = True
            good += sum(m.get_type() == "ATTITUDE" for m in dec.parse_buffer(d) or [])
        return good

    out = []
    for i, f in enumerate(frames):
        ch.downlink(f, i * 0.01)
        out += ch.tick(i * 0.01 + 0.009)[0]
    assert len(out) == 300 and all(o != f for o, f in zip(out, frames, strict=True))
    assert decoded(out) == 0
    assert decoded(frames) == 300
    assert ch.stats("down").corrupted == 300


def test_duplicates_and_reordering_on_demand() -> None:
    ch = BandChannel(_quiet(BAND_2G4), 6, geometry=CLOSE)
    ch.add_fault(make_fault("duplicate", "down"))
    got = [i for i, _ in _run(ch, 200, 0.01)]
    assert len(got) == 400 and got == sorted(got)
    assert ch.stats("down").duplicated == 200

    ch = BandChannel(_quiet(BAND_2G4), 6, geometry=CLOSE)
    with corrupt(ch, probability=0.5, direction="up"):
        pass  # added and removed: nothing left behind
    assert ch.active_faults() == []
    ch.add_fault(make_fault("reorder", probability=0.3, delay_s=0.05))
    got = [i for i, _ in _run(ch, 1000, 0.01)]
    assert sorted(got) == list(range(1000))
    assert got != sorted(got)
    assert ch.stats("down").reordered == pytest.approx(300, abs=60)


def test_degrade_and_bandwidth_faults() -> None:
    b = _quiet(BAND_2G4)
    g = LinkGeometry.at(60.0, height_m=5.0)
    ch = BandChannel(b, 1, geometry=g)
    base = ch.budget("down").per
    ch.add_fault(make_fault("degrade", "down", extra_loss_db=3.0))
    assert ch.budget("down").per > base
    assert ch.budget("down").per == pytest.approx(
        ch.budget("down", extra_loss_db=3.0).per)
    assert ch.budget("up").per == pytest.approx(base)
    ch.clear_faults()
    ch.add_fault(make_fault("bandwidth", bit_rate_bps=2500.0))  # at least the 2g4 floor
    ch.downlink(bytes(40), 0.0)
    expect = (8 * 40 + 2 * b.frame_overhead_bits) / 2500.0 + 2 * b.packet_gap_s
    assert ch.next_delivery_s("down") >= expect + b.latency_s
    assert len(ch.tick(0.9)[0]) == 1
    ch.clear_faults()
    ch.add_fault(make_fault("degrade", loss_probability=1.0, start_s=1.0, duration_s=1.0))
    assert _run(ch, 50, 0.01, t0=1.0) == []
    assert ch.stats("down").lost_fault == 50
    # After it ends, traffic flows again.
    assert len(_run(ch, 50, 0.01, t0=20.0)) == 50


def test_fault_validation_refuses_with_the_reason_and_changes_nothing() -> None:
    ch = BandChannel("2g4", 1)
    ch.add_fault(make_fault("blackout", duration_s=100.0))
    before = ch.faults.items()
    bad = [
        (lambda: make_fault("jam"), "unknown fault kind 'jam'"),
        (lambda: make_fault("blackout", duration_s=-1.0), "duration_s must be > 0"),
        (lambda: make_fault("blackout", direction="sideways"), "unknown direction"),
        (lambda: make_fault("blackout", extra_loss_db=3.0), "does not apply to a blackout"),
        (lambda: make_fault("corrupt", probability=1.5), "probability must be within"),
        (lambda: make_fault("corrupt", bit_flips=0), "bit_flips"),
        (lambda: make_fault("degrade"), "needs extra_loss_db"),
        (lambda: make_fault("degrade", burst_p=0.1), "go together"),
        (lambda: make_fault("bandwidth"), "needs bit_rate_bps"),
        (lambda: make_fault("bandwidth", bit_rate_bps=-5.0), "bit_rate_bps must be > 0"),
        (lambda: make_fault("reorder", delay_s=0.0), "delay_s must be > 0"),
        (lambda: fault_from_dict({"kind": "blackout", "seconds": 5}), "unknown fault field"),
        (lambda: fault_from_dict({"direction": "up"}), "needs a kind"),
        (lambda: make_fault("blackout", start_s=math.inf), "finite"),
        (lambda: ch.add_fault(make_fault("blackout", start_s=0.0, duration_s=1.0), now=5.0),
         "ended"),
        (lambda: ch.clear_faults(kind="jam"), "unknown fault kind"),
    ]
    for make, reason in bad:
        with pytest.raises(FaultError, match=reason):
            make()
    assert ch.faults.items() == before


def test_fault_round_trips_as_data() -> None:
    f = make_fault("degrade", "up", start_s=2.0, duration_s=3.0, extra_loss_db=6.0,
                   burst_p=0.1, burst_r=0.5)
    assert f == Degrade(direction="up", start_s=2.0, duration_s=3.0, extra_loss_db=6.0,
                        burst_p=0.1, burst_r=0.5)  # the kind is the type
    assert fault_from_dict(json.loads(json.dumps(f.to_dict()))) == f
    assert make_fault("reorder").probability == 0.5  # kind defaults are filled in
    assert fault_from_dict({"kind": "corrupt", "bit_flips": 2.0}).bit_flips == 2


def test_clear_faults_by_kind_and_direction() -> None:
    ch = BandChannel("40m", 1)
    ch.add_fault(make_fault("blackout", "up"))
    ch.add_fault(make_fault("corrupt", "down"))
    ch.add_fault(make_fault("duplicate", "both"))
    assert ch.clear_faults(kind="corrupt") == 1
    assert ch.clear_faults(direction="up") == 2  # the up one and the both one
    assert ch.faults.items() == []


# --- RADIO_STATUS and link state ----------------------------------------------------------

def test_sik_units() -> None:
    assert sik_units(-127.0) == 0 and sik_units(10.0) == 254
    assert sik_units(-60.0) == round(67 * 1.9)
    assert sik_to_dbm(sik_units(-80.0)) == pytest.approx(-80.0, abs=0.3)
    assert (SIK_SYSTEM_ID, SIK_COMPONENT_ID) == (51, 68)


def test_radio_status_follows_the_model() -> None:
    near = BandChannel("2g4", 1, geometry=LinkGeometry.at(5.0, height_m=5.0))
    far = BandChannel("2g4", 1, geometry=LinkGeometry.at(75.0, height_m=5.0))
    rn, rf_ = near.radio_status("ground"), far.radio_status("ground")
    assert rn.rssi > rf_.rssi
    assert rn.noise == rf_.noise == sik_units(near.budget("down").noise_dbm)
    assert rn.rssi == sik_units(near.budget("down").rssi_dbm)
    assert rn.remrssi == sik_units(near.budget("up").rssi_dbm)
    assert rn.fixed == 0 and rn.txbuf == 100
    _run(far, 500, 0.01)
    assert far.radio_status("ground").rxerrors == far.stats("down").rx_errors > 0
    # A blackout leaves only noise in the receiver.
    near.add_fault(make_fault("blackout"))
    assert near.radio_status("vehicle").rssi == sik_units(near.budget("up").noise_dbm)
    msg = rn.to_message()
    enc = mavlink.MAVLink(None, srcSystem=SIK_SYSTEM_ID, srcComponent=SIK_COMPONENT_ID)
    dec = mavlink.MAVLink(None)
    (back,) = dec.parse_buffer(bytes(msg.pack(enc)))
    assert back.get_type() == "RADIO_STATUS" and back.rssi == rn.rssi
    assert back.txbuf == rn.txbuf and back.remnoise == rn.remnoise


def test_link_state_is_json_and_tracks_the_vehicle() -> None:
    ch = BandChannel("2g4", 1)
    ch.update_geometry(LinkGeometry.at(20.0, height_m=3.0), now=1.0)
    state = ch.link_state()
    json.dumps(state)
    assert state["down"]["up"] and state["up"]["up"]
    assert set(state["down"]) >= {"rssi_dbm", "snr_db", "per", "counters", "up", "noise_dbm"}
    ch.update_geometry(LinkGeometry.at(20.0, depth_m=0.2), now=2.0)
    assert not ch.link_state()["down"]["up"]
    assert ch.link_state()["geometry"]["in_water"]


def test_geometry_from_a_callable_and_from_the_pose() -> None:
    where = {"g": CLOSE}
    ch = BandChannel("2g4", 1, geometry_fn=lambda now: where["g"], refresh_interval_s=0.0)
    ch.downlink(bytes(40), 0.0)
    assert ch.budget("down").per < 1e-6
    where["g"] = LinkGeometry.at(20.0, depth_m=0.5)
    ch.downlink(bytes(40), 0.1)
    assert ch.budget("down").per == 1.0
    ch2 = BandChannel("2g4", 1)
    ch2.update_pose((30.0, 0.0, -0.02), (1.0, 0.0, 0.0, 0.0), None, now=0.5)
    assert ch2.geometry.antenna_ned_m == pytest.approx((30.0, 0.0, -0.10))
    assert not ch2.geometry.in_water


def test_time_may_not_run_backwards() -> None:
    ch = BandChannel("2g4", 1)
    ch.tick(5.0)
    with pytest.raises(ValueError, match="backwards"):
        ch.downlink(bytes(10), 4.0)


def test_radios_inject_their_radio_status_like_sik() -> None:
    ch = BandChannel("2g4", 1, geometry=CLOSE, radio_status_interval_s=1.0)
    ch.add_fault(make_fault("blackout"))  # a dead link: the local radio still reports
    frames = {"ground": [], "vehicle": []}
    for k in range(301):
        down, up = ch.tick(k * 0.01)
        frames["ground"] += down
        frames["vehicle"] += up
    for side in ("ground", "vehicle"):
        assert len(frames[side]) == 4  # at 0, 1, 2 and 3 s
        dec = mavlink.MAVLink(None)
        (msg,) = dec.parse_buffer(frames[side][0])
        assert msg.get_type() == "RADIO_STATUS"
        assert (msg.get_srcSystem(), msg.get_srcComponent()) == (SIK_SYSTEM_ID,
                                                                 SIK_COMPONENT_ID)
        assert msg.rssi == ch.radio_status(side).rssi
    with pytest.raises(ValueError, match="radio_status_interval_s"):
        BandChannel("2g4", 1, radio_status_interval_s=0.0)


def test_add_faults_is_all_or_none() -> None:
    ch = BandChannel("40m", 1)
    ch.tick(10.0)
    with pytest.raises(FaultError, match="ended"):
        ch.add_faults([make_fault("blackout", duration_s=1.0),
                       make_fault("corrupt", start_s=0.0, duration_s=2.0)])
    assert ch.faults.items() == []
    ids = ch.add_faults([make_fault("blackout", duration_s=1.0), make_fault("duplicate", "up")])
    assert len(ids) == 2 and len(ch.active_faults()) == 2
