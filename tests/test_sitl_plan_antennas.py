"""``amphib-sitl --world PLAN`` puts the radio links' ground antennas where the plan's
``[[antennas]]`` say, as ``missions.predict`` does: the black-box search's boat antennas near
the datum, 124 m out at sea.

In process (the ``Sitl`` class, the vehicle placed by hand rather than flown 124 m): near the
boat the 2.4 GHz link is live, where with the default antenna at home it is out of range; and
at the plan's own points the SITL's link geometry, antenna and margins are the prediction's.
End to end (a SITL subprocess): RADIO_STATUS, the zenoh link state and ``amphib-link status``
report the boat's 40 MHz antenna and the same numbers.
"""

from __future__ import annotations

import json
import math
import socket
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink import mavutil

import missions
from firmware_sim.cli import _run_config, build_parser
from firmware_sim.sitl.udp import Address
from firmware_sim.sitl.vehicle import Sitl, SitlConfig, build_sitl
from firmware_sim.testing import SitlProcess
from firmware_sim.vehicle.state import POS, QUAT, RATE, VEL
from link_models import cli as link_cli
from link_models.bands import band as get_band
from link_models.budget import DIRECTIONS, GroundAntenna, LinkGeometry, antenna_position_ned
from link_models.radio_status import sik_units
from missions import predict as mp
from missions.sitl_world import plan_antennas

PLAN = Path(__file__).resolve().parents[1] / "missions" / "plans" / "blackbox_search.toml"
BOAT = GroundAntenna(115.0, 35.0, 1.0)
SHORE = GroundAntenna(0.0, 0.0, 1.5)
DATUM_AIR = (120.0, 30.0, -3.0)  # 3 m over the datum, where the fly-out lands
LEVEL = (1.0, 0.0, 0.0, 0.0)


def _config(*extra: str) -> SitlConfig:
    return _run_config(build_parser().parse_args(
        ["--world", str(PLAN), "--param", "lipo_capacity_mah=2000", "--no-zenoh", *extra]))


def _sinks() -> dict[str, socket.socket]:
    out = {}
    for link in ("2g4", "40m", "wired"):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        out[link] = s
    return out


def _messages(sock: socket.socket) -> list:
    mav = mavutil.mavlink.MAVLink(None)
    mav.robust_parsing = True
    out = []
    while True:
        try:
            data = sock.recv(65535)
        except BlockingIOError:
            return out
        out.extend(m for m in (mav.parse_buffer(data) or []) if m.get_type() != "BAD_DATA")


@pytest.fixture
def sinks() -> Iterator[dict[str, socket.socket]]:
    s = _sinks()
    yield s
    for sock in s.values():
        sock.close()


def _sitl(config: SitlConfig, sinks: dict[str, socket.socket]) -> Sitl:
    return build_sitl(replace(config, outs={k: Address("127.0.0.1", s.getsockname()[1])
                                      for k, s in sinks.items()}))


def _hold(sitl: Sitl, com_ned: tuple[float, float, float], seconds: float) -> None:
    """Step the SITL with the vehicle held still, level, with its centre of mass at
    ``com_ned`` (put back before every step: a teleport, not a flight)."""
    for _ in range(max(1, round(seconds * 400))):
        state = sitl.sim.state  # each step makes a new array
        state[POS:POS + 3] = com_ned
        state[QUAT:QUAT + 4] = LEVEL
        state[VEL:VEL + 3] = 0.0
        state[RATE:RATE + 3] = 0.0
        sitl.step()


def test_the_world_option_takes_the_plans_antennas() -> None:
    config = _config()
    assert config.antennas == {"2g4": (SHORE, BOAT), "40m": (BOAT,)}
    assert plan_antennas(missions.load(PLAN)) == config.antennas
    # Without --world: the default, one antenna per band at home.
    assert _run_config(build_parser().parse_args(["--no-zenoh"])).antennas == {}
    # A plan without [[antennas]]: its effective ones, one per band at home, 1.5 m up.
    plan = replace(missions.load(PLAN), antennas=())
    assert plan_antennas(plan) == {"2g4": (SHORE,), "40m": (SHORE,)}


def test_near_the_boat_2g4_is_live_where_the_home_antenna_is_out_of_range(sinks) -> None:
    config = _config()
    for antennas, expect_up in ((config.antennas, True), ({}, False)):
        sitl = _sitl(replace(config, antennas=antennas), sinks)
        try:
            _hold(sitl, DATUM_AIR, 0.5)
            for s in sinks.values():
                _messages(s)  # what went out before the vehicle was over the datum
            _hold(sitl, DATUM_AIR, 3.0)
            ch = sitl.channels["2g4"]
            assert ch.ground == (BOAT if expect_up else GroundAntenna())
            assert ch.ground_index == (1 if expect_up else 0)
            assert all(ch.is_up(d) for d in DIRECTIONS) is expect_up
            assert ch.grounds == (antennas.get("2g4") or (GroundAntenna(),))
            got = _messages(sinks["2g4"])
            status = [m for m in got if m.get_type() == "RADIO_STATUS"]
            telemetry = [m for m in got if m.get_type() != "RADIO_STATUS"]
            assert 2 <= len(status) <= 4  # the ground radio's own, 1 Hz, link or not
            if expect_up:
                assert len(telemetry) > 20, len(telemetry)
                margin = min(ch.budget(d).margin_db for d in DIRECTIONS)
                assert margin > 10.0  # the boat is 7 m away
                state = ch.link_state()
                assert state["ground"] == {"index": 1, "of": 2, "north_m": 115.0,
                                           "east_m": 35.0, "height_m": 1.0,
                                           "horizontal_m": pytest.approx(7.07, abs=0.01)}
                # RADIO_STATUS and the link state tell the same story.
                assert status[-1].rssi == sik_units(ch.budget("down").rssi_dbm)
                assert status[-1].remrssi == sik_units(ch.budget("up").rssi_dbm)
                assert abs(status[-1].rssi - sik_units(state["down"]["rssi_dbm"])) <= 1
            else:
                assert telemetry == []  # 124 m from home: nothing gets through
                assert ch.budget("down").margin_db < 0.0
        finally:
            sitl.close()


def _predicted_points(plan: missions.Plan) -> list[tuple[float, float, float]]:
    """The prediction's sample points clear of the ground and the surface (in the air, or
    dived), as the centre of mass it puts the vehicle at there: at the point's height or
    depth (``missions.predict``)."""
    return [(s.point.north_m, s.point.east_m, -s.point.up_m)
            for leg in mp.predict(plan).legs for s in leg.samples
            if s.point.up_m > 1.0 or s.point.up_m < -0.5]


def test_the_sitl_link_geometry_is_the_predictions(sinks) -> None:
    plan = missions.load(PLAN)
    radios, _ = mp._radios(plan, tuple(mp.BANDS))
    by_band = {r.band: r for r in radios}
    points = _predicted_points(plan)
    # A spread along the plan: the fly-out, the dives, the return.
    picked = points[:: max(1, len(points) // 12)]
    assert len(picked) >= 8 and any(c[2] > 0.0 for c in picked)
    serving: set[int] = set()
    ups: set[bool] = set()
    sitl = _sitl(_config(), sinks)
    try:
        for com in picked:
            _hold(sitl, com, 0.03)
            state = sitl.sim.state
            for band, ch in sitl.channels.items():
                radio = by_band[band]
                assert ch.grounds == radio.ground  # the same antennas, in the same order
                offset = get_band(band).antenna_offset_body_m
                # The SITL's geometry is the vehicle's true pose (one step after it was put
                # at the point) ...
                assert ch.geometry == LinkGeometry(antenna_position_ned(
                    state[POS:POS + 3], state[QUAT:QUAT + 4], offset), ch.geometry.submerged)
                # ... which is where the prediction puts the antenna, to a fraction of a mm.
                predicted = LinkGeometry(antenna_position_ned(com, mp._LEVEL, offset))
                assert ch.geometry.in_water == predicted.in_water
                assert math.dist(ch.geometry.antenna_ned_m, predicted.antenna_ned_m) < 1e-3
                # The antenna serving and the margin are the prediction's best.
                margin, up = radio.evaluate(com)
                assert margin is not None
                sitl_margin = min(ch.budget(d).margin_db for d in DIRECTIONS)
                assert sitl_margin == pytest.approx(margin, abs=0.02), (band, com)
                assert all(ch.is_up(d) for d in DIRECTIONS) == up or abs(margin) < 0.5
                if band == "2g4":
                    serving.add(ch.ground_index)
                    ups.add(up)
    finally:
        sitl.close()
    assert serving == {0, 1}  # the shore antenna near home, the boat's out at sea
    assert ups == {True, False}  # 2.4 GHz dark at depth


@pytest.mark.timeout(60)
def test_radio_status_link_state_and_amphib_link_status_agree(tmp_path: Path, capsys) -> None:
    """The vehicle on the beach at home; the 40 MHz ground antenna is the boat's, 120 m off."""
    with SitlProcess(tmp_path, speedup=5.0,
                     extra_args=("--world", str(PLAN), "--param", "lipo_capacity_mah=2000")
                     ) as sitl:
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{sitl.ground_port('40m')}")
        try:
            msgs = []
            for _ in range(3):  # past the first, sent before the vehicle settled
                m = conn.recv_match(type="RADIO_STATUS", blocking=True, timeout=10)
                assert m is not None
                msgs.append(m)
        finally:
            conn.close()
        code = link_cli.main(["status", "--zenoh-connect", sitl.zenoh_endpoint,
                              "--sysid", str(sitl.sysid), "--json", "--timeout", "5"])
        out = capsys.readouterr().out
        assert code == 0, out
        replies = {r["band"]: r for r in json.loads(out)}
        code = link_cli.main(["status", "--zenoh-connect", sitl.zenoh_endpoint,
                              "--sysid", str(sitl.sysid)])
        text = capsys.readouterr().out
        assert code == 0 and "40m" in text
    link = replies["40m"]["link"]
    assert link["ground"]["index"] == 0 and link["ground"]["of"] == 1
    assert (link["ground"]["north_m"], link["ground"]["east_m"],
            link["ground"]["height_m"]) == (115.0, 35.0, 1.0)
    n, e, _ = link["geometry"]["antenna_ned_m"]
    assert link["ground"]["horizontal_m"] == pytest.approx(math.hypot(115.0 - n, 35.0 - e),
                                                           abs=0.01)
    assert 118.0 < link["ground"]["horizontal_m"] < 123.0
    assert replies["2g4"]["link"]["ground"] == pytest.approx(
        {"index": 0, "of": 2, "north_m": 0.0, "east_m": 0.0, "height_m": 1.5,
         "horizontal_m": replies["2g4"]["link"]["ground"]["horizontal_m"]})
    assert replies["2g4"]["link"]["ground"]["horizontal_m"] < 1.0
    # RADIO_STATUS from the ground radio: its rssi is the downlink's, remrssi the uplink's, as
    # the link state reports them (the vehicle stands still: the numbers hold).
    last = msgs[-1]
    assert abs(last.rssi - sik_units(link["down"]["rssi_dbm"])) <= 1
    assert abs(last.remrssi - sik_units(link["up"]["rssi_dbm"])) <= 1
    assert abs(last.noise - sik_units(link["down"]["noise_dbm"])) <= 1
    # ... and they are the boat's, 120 m off, not a home antenna's beside the vehicle.
    from link_models.channel import BandChannel

    geometry = LinkGeometry(tuple(link["geometry"]["antenna_ned_m"]),
                            link["geometry"]["in_water"])
    boat = BandChannel("40m", 0, water="sea", ground=BOAT, geometry=geometry)
    home = BandChannel("40m", 0, water="sea", geometry=geometry)
    assert link["down"]["rssi_dbm"] == pytest.approx(boat.budget("down").rssi_dbm, abs=0.01)
    assert home.budget("down").rssi_dbm > boat.budget("down").rssi_dbm + 20.0
