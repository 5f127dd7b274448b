"""``gcs.plot``: a flight (GUIDED takeoff, LAND) flown in lockstep and recorded by the ground
station into tlogs on the wired and 2g4 links, its series extracted (altitude rise, modes,
media, link health) and drawn to a PNG; ``amphib-gcs plot``'s user errors are one line each."""

from __future__ import annotations

import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from firmware_sim.sitl.vehicle import SitlConfig
from gcs import lockstep
from gcs.plot import (
    LINK_LOSS_S,
    FlightSeries,
    LinkSeries,
    Span,
    extract_series,
    plot_flight,
    plot_main,
    plot_series,
)
from gcs.tlog import TlogWriter
from protocols.base import mavlink as m

LINKS = ("wired", "2g4")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> dict[str, Path]:
    """A short flight in lockstep, recorded by the ground station on the wired and 2g4 links:
    standing, GUIDED, armed, takeoff to 4 m, LAND, landed."""
    out = tmp_path_factory.mktemp("flight")

    async def main(ls: lockstep.Lockstep) -> None:
        v = await ls.station.wait_vehicle()
        await v.wait_for(lambda s: (s.gps_fix or 0) >= 3, 30.0, "a 3D fix")
        await v.set_mode("GUIDED")
        for _ in range(20):  # TEMPORARILY_REJECTED while the estimator settles
            result = await v.command(m.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0), check=False)
            if result.result != m.MAV_RESULT_TEMPORARILY_REJECTED:
                break
            await ls.station.sleep(0.5)
        assert result.ok, result.error
        await v.takeoff(4.0)
        await v.wait_for(lambda s: (s.relative_alt_m or 0.0) > 3.5, 30.0, "4 m up")
        await v.land()
        await v.wait_for(lambda s: s.landed_state == m.MAV_LANDED_STATE_ON_GROUND, 30.0,
                         "the landing")
        await ls.station.sleep(1.5)

    lockstep.run(main, SitlConfig(vehicle_params={"lipo_capacity_mah": "3000"}), links=LINKS,
                 tlog_dir=out)
    return {link: out / f"{link}.tlog" for link in LINKS}


def test_series_of_a_flight(flight):
    s = extract_series(flight)
    assert s.sysid == 1
    assert set(s.links) == set(LINKS)
    assert s.altitude_times_s.size > 20 and np.all(np.diff(s.altitude_times_s) >= 0)
    assert s.altitude_m[0] < 0.5 and s.altitude_m.max() > 3.5  # the rise
    assert s.altitude_m[-1] < 0.5  # and the landing
    t_top = s.altitude_times_s[np.argmax(s.altitude_m)]
    assert s.mode_names == ["STABILIZE", "GUIDED", "LAND"]
    guided = next(sp for sp in s.modes if sp.name == "GUIDED")
    assert guided.start_s < t_top
    assert s.medium_names == ["GROUND", "AIR", "GROUND"]
    air = next(sp for sp in s.media if sp.name == "AIR")
    assert air.start_s < t_top < air.end_s
    assert all(sp.value == 4 for sp in s.modes if sp.name == "GUIDED")
    # The GCS's own heartbeats (system 255) are in the tlogs but not in the modes.
    assert s.lat_deg.size == s.lon_deg.size == s.track_medium.size > 20
    assert set(s.track_medium.tolist()) <= {0, 3}
    wired, radio = s.links["wired"], s.links["2g4"]
    _, wired_rate = wired.rate(s.duration_s)
    _, radio_rate = radio.rate(s.duration_s)
    assert np.median(wired_rate[1:-1]) > np.median(radio_rate[1:-1]) > 5
    assert radio.rssi.size >= 3 and wired.rssi.size == 0  # only the radio reports RSSI
    assert wired.dark_periods == [] and radio.dark_periods == []


def test_plot_of_a_flight(flight, tmp_path):
    out = tmp_path / "flight.png"
    plot_flight(flight, out)
    _check_png(out)
    out2 = tmp_path / "from-list.png"
    plot_flight(list(flight.values()), out2)  # names from the stems
    _check_png(out2)


def _check_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    width, height = struct.unpack(">II", data[16:24])  # the IHDR chunk
    assert (width, height) == (1500, 1000)
    assert 30_000 < len(data) < 3_000_000


def test_plot_main_writes_the_png(flight, tmp_path, capsys):
    out = tmp_path / "cli.png"
    assert plot_main([str(p) for p in flight.values()] + ["-o", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"amphib-gcs plot: wrote {out}"
    _check_png(out)


def _synthetic(dark: list[tuple[float, float]]) -> FlightSeries:
    t = np.linspace(0, 60, 121)
    alt = np.where(t < 30, t / 3, 10 - (t - 30))  # up, then down below the surface
    heard = np.concatenate([t[t < 20], t[t > 40]])
    return FlightSeries(
        t0_unix_s=1.7e9, duration_s=60.0, sysid=1,
        links={"2g4": LinkSeries("2g4", heard, t[::2], np.full(61, 200.0), dark),
               "40m": LinkSeries("40m", t, np.empty(0), np.empty(0), [])},
        altitude_times_s=t, altitude_m=alt, lat_deg=51.7 + t * 1e-6, lon_deg=-1.25 + t * 1e-6,
        track_medium=np.where(alt > 0.5, 0, np.where(alt < -0.2, 2, 1)),
        modes=[Span(0, 30, 4, "GUIDED"), Span(30, 60, 101, "AQUA_DEPTH_HOLD")],
        media=[Span(0, 29, 0, "AIR"), Span(29, 41, 1, "SURFACE"), Span(41, 60, 2, "SUBMERGED")])


def test_a_dive_draws_without_a_warning(tmp_path):
    """Every medium, a dark period, a link without RSSI: drawn, and matplotlib stays quiet
    (warnings are errors in this suite)."""
    out = tmp_path / "dive.png"
    plot_series(_synthetic([(20.0, 40.0)]), out)
    _check_png(out)


def test_dark_periods_are_gaps_longer_than_the_link_loss_time(tmp_path):
    """Only what the vehicle sends lights a link, and only its autopilot's HEARTBEAT
    (component 1) gives the mode."""
    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = bytes(m.MAVLink_heartbeat_message(2, 3, 0, 4, 3, 3).pack(mav))
    t0 = 1_700_000_000_000_000
    gaps = [0.0, 0.5, 1.0, 1.5 + LINK_LOSS_S, 2.0 + LINK_LOSS_S, 10.0]
    gcs_hb = bytes(m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, 8, 0, 0, 0, 3).pack(
        m.MAVLink(None, srcSystem=255, srcComponent=190)))
    camera_hb = bytes(m.MAVLink_heartbeat_message(m.MAV_TYPE_CAMERA, 8, 0, 3, 0, 3).pack(
        m.MAVLink(None, srcSystem=1, srcComponent=100)))
    with TlogWriter(tmp_path / "2g4.tlog") as log:
        for g in gaps:
            if g == 10.0:
                log.write(camera_hb, t0 + 9_000_000)  # the vehicle's camera: heard, no mode
            log.write(hb, t0 + round(g * 1e6))
            log.write(gcs_hb, t0 + round(g * 1e6))  # ours: no sign of the vehicle, no mode
    with TlogWriter(tmp_path / "40m.tlog") as log:  # a link that never heard the vehicle
        log.write(bytes(m.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(
            m.MAVLink(None, srcSystem=255, srcComponent=190))), t0)
    s = extract_series([tmp_path / "2g4.tlog", tmp_path / "40m.tlog"])
    assert s.sysid == 1
    assert s.links["2g4"].dark_periods == [(1.0, 1.5 + LINK_LOSS_S), (2.0 + LINK_LOSS_S, 9.0)]
    assert s.links["40m"].dark_periods == [(0.0, 10.0)]
    assert s.mode_names == ["GUIDED"] and s.modes[0].end_s == 10.0
    t, rate = s.links["2g4"].rate(s.duration_s)
    assert list(t) == list(range(10)) and rate.sum() == len(gaps) + 1


def test_plot_main_errors_are_one_line(tmp_path, capsys, monkeypatch):
    good = tmp_path / "wired.tlog"
    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    with TlogWriter(good) as log:
        log.write(bytes(m.MAVLink_heartbeat_message(2, 3, 0, 4, 3, 3).pack(mav)),
                  1_700_000_000_000_000)
    text = tmp_path / "notes.tlog"
    text.write_text("not a tlog at all, just words\n")
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    cases = [  # the user's input is wrong: 2; the plot could not be written: 1
        ([str(tmp_path / "missing.tlog")], "no such file", 2),
        ([str(text)], "is not a tlog", 2),
        ([str(empty)], "no MAVLink messages", 2),
        ([str(tmp_path)], "not a file", 2),
        ([str(good), "-o", str(tmp_path / "no-dir" / "x.png")], "cannot write", 1),
        ([], "the following arguments are required: TLOG", 2),
    ]
    for argv, words, code in cases:
        assert plot_main(argv) == code, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("amphib-gcs plot: ") and words in err, err

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # the plot extra not installed
    assert plot_main([str(good), "-o", str(tmp_path / "x.png")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "matplotlib is not installed" in err
    assert not (tmp_path / "x.png").exists()
