"""The radio endpoints through the link models in a real SITL run: the vehicle flies to the
river, splashes down and dives; the 2.4 GHz link goes dark once its antenna is under water and
comes back at the surface, while the 40 MHz link keeps carrying telemetry at depth."""

from __future__ import annotations

import socket

from firmware_sim.autopilot.modes import Mode
from firmware_sim.scenarios import _item
from firmware_sim.sitl.udp import Address
from firmware_sim.sitl.vehicle import SitlConfig, build_sitl
from protocols.base import mavlink as m
from protocols.vocabulary import Medium


def _count(sock: socket.socket) -> int:
    n = 0
    while True:
        try:
            sock.recv(65535)
        except BlockingIOError:
            return n
        n += 1


def test_2g4_dies_under_water_and_40m_carries_on(tmp_path):
    sinks = {}
    for link in ("2g4", "40m", "wired"):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        sinks[link] = s
    sitl = build_sitl(SitlConfig(outs={k: Address("127.0.0.1", s.getsockname()[1])
                                 for k, s in sinks.items()}))
    ap, home = sitl.autopilot, sitl.home
    try:
        def run(seconds: float, beat: tuple[str, ...] = ("wired",)) -> dict[str, int]:
            counts = dict.fromkeys(sinks, 0)
            for i in range(round(seconds * 400)):
                if i % 400 == 0:
                    for link in beat:
                        ap.gcs_heartbeat(link, sitl.time_s)
                sitl.step()
                if i % 40 == 0:
                    for link, s in sinks.items():
                        counts[link] += _count(s)
            return counts

        ap.set_mission([_item(home, 0, m.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0),
                        _item(home, 1, m.MAV_CMD_NAV_TAKEOFF, z=3.0),
                        _item(home, 2, m.MAV_CMD_NAV_WAYPOINT, 10.0, 0.0, 3.0),
                        _item(home, 3, m.MAV_CMD_NAV_LAND, 10.0, 0.0)])
        run(3.0)
        assert ap.set_mode(Mode.AUTO, sitl.time_s).reason is None
        assert ap.arm(sitl.time_s).reason is None
        run(25.0)
        assert ap.medium == Medium.SURFACE
        floating = run(5.0)
        assert floating["2g4"] > 20 and floating["40m"] > 10  # both links up afloat

        lat, lon, _ = sitl.estimate.geodetic()
        assert ap.set_mode(Mode.AQUA_GUIDED, sitl.time_s).reason is None
        assert ap.reposition(lat, lon, -1.5, sitl.time_s).reason is None
        run(15.0, beat=("wired",))
        assert sitl.sim.state[2] > 1.2  # at depth
        deep = run(10.0, beat=("wired",))
        assert deep["2g4"] <= 12, deep  # only the ground radio's own RADIO_STATUS, 1 Hz
        assert deep["40m"] > 20, deep  # telemetry still arriving over 40 MHz at 1.5 m
        assert deep["wired"] > 200

        assert ap.set_mode(Mode.AQUA_SURFACE, sitl.time_s).reason is None
        run(15.0)
        assert ap.medium == Medium.SURFACE
        back = run(5.0)
        assert back["2g4"] > 20, back
    finally:
        sitl.close()
        for s in sinks.values():
            s.close()
