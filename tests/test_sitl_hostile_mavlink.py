"""Hostile MAVLink: nothing a sender without the key (or, unsigned, without manners) sends may
crash the vehicle, starve its ground station or fill its log.

Each test is the regression test of one finding:

- a truncated datagram destroyed the next sender's valid frame (one decoder was shared by
  every sender and across datagrams), on the vehicle and on the ground station;
- any datagram, a single byte even, made its sender a telemetry peer and evicted a ground
  station; a udpin ground station answered whoever sent it anything;
- SET_MESSAGE_INTERVAL took 1 µs from anyone (the 40 MHz link chokes) and REQUEST_DATA_STREAM
  any rate;
- every refused command was a log line (220 kB/s of stderr under a flood);
- one MISSION_COUNT 65535 from anyone made a real upload DENIED for 8 s, and a stalled upload
  from a sender that never beat locked ground stations out; anyone's MISSION_ message steered
  the upload's re-requests to its own link;
- a flood of PARAM_REQUEST_LIST restarted a paced list for good; a flood of commands from
  made-up senders grew the command cache (and its scan per command) without bound;
- and, over UDP against a real SITL, a flood of mixed hostile frames from many ports: the
  ground station's parameter list and commands are still answered and stderr stays small.

The vehicle's core (``Sitl``) runs in this process on simulated time where that suffices,
with in-memory ports that carry each datagram's sender, and the radio seams passed through.
"""

from __future__ import annotations

import asyncio
import math
import random
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from pymavlink import mavutil

from firmware_sim.autopilot.failsafe import MAX_GCS_SOURCES, GcsMonitor
from firmware_sim.autopilot.param_store import ParamSpec, ParamTable
from firmware_sim.sitl.link_seam import PassThrough
from firmware_sim.sitl.peers import MAX_PEERS
from firmware_sim.sitl.udp import Address
from firmware_sim.sitl.vehicle import MISSION_MAX_ITEMS, Sitl, SitlConfig, build_sitl
from firmware_sim.testing import MemoryPort, SitlProcess, free_udp_port
from gcs.station import GroundStation
from gcs.transport import MemoryPipe
from protocols.base import Peer, mavlink
from protocols.command import MAX_SERVED, CommandOutcome, CommandServer, statustext_of
from protocols.framing import decode_datagram, new_parser
from protocols.mission import MissionClient, MissionItem, MissionServer
from protocols.params import ParamServer
from protocols.vocabulary import LINKS

M = mavlink
GCS = ("127.0.0.1", 40000)
HOSTILE = ("127.0.0.1", 40001)
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def pack(msg, system: int = 255, component: int = 190) -> bytes:
    return bytes(msg.pack(M.MAVLink(None, srcSystem=system, srcComponent=component)))


def gcs_heartbeat() -> mavlink.MAVLink_message:
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def command(cmd: int = 31999, *params: float) -> mavlink.MAVLink_message:
    return M.MAVLink_command_long_message(1, 1, cmd, 0, *[*params, *[0.0] * (7 - len(params))])


def mission(n: int) -> list[MissionItem]:
    return [MissionItem(i, REL, M.MAV_CMD_NAV_WAYPOINT, x=517463000 - 100 * i, y=-12585000,
                        z=5.0) for i in range(n)]


def Port(name: str) -> MemoryPort:  # noqa: N802 - a class's stand-in
    """The vehicle's end of an in-memory link, whose ground station is GCS."""
    return MemoryPort(name, GCS)


class Vehicle:
    """``Sitl`` in this process, its radios passed through, its log kept."""

    def __init__(self, **config: object) -> None:
        self.ports = {link: Port(link) for link in LINKS}
        self.log: list[str] = []
        self.sitl = Sitl(SitlConfig(**config), self.ports, log=self.log.append,  # type: ignore
                         seams={"2g4": PassThrough(), "40m": PassThrough()})
        self._parser = new_parser()

    @property
    def now(self) -> float:
        return self.sitl.time_s

    def send(self, link: str, msg, system: int = 255, component: int = 190,
             addr: tuple[str, int] = GCS) -> None:
        self.ports[link].inbox.append((pack(msg, system, component), addr))

    def run(self, seconds: float, each: Callable[[], None] | None = None) -> None:
        """Step ``seconds``; ``each`` is called every 10 ms (before the step)."""
        for _ in range(max(1, round(seconds * 100))):
            if each is not None:
                each()
            for _ in range(4):
                self.sitl.step()

    def received(self, link: str) -> list:
        port = self.ports[link]
        out = []
        for data in port.sent:
            out += decode_datagram(data, self._parser).messages
        port.sent.clear()
        return out


def of_type(msgs: list, kind: str) -> list:
    return [m for m in msgs if m.get_type() == kind]


# -- decoding: one datagram, one fresh parse ------------------------------------------------

def test_a_truncated_datagram_never_destroys_the_next_senders_frame():
    v = Vehicle()
    v.run(0.1)
    cut = pack(command(400, 1.0), system=9)[:10]
    got = 0
    for _ in range(10):
        v.received("wired")
        v.ports["wired"].inbox.append((cut, HOSTILE))
        v.send("wired", command())
        v.run(0.02)
        got += len([a for a in of_type(v.received("wired"), "COMMAND_ACK") if a.command == 31999])
    assert got == 10
    # Junk in front of a frame, in the same datagram, does not hide it either.
    v.ports["wired"].inbox.append((b"\x00\xfd\x09junk" + pack(command()), GCS))
    v.run(0.02)
    assert of_type(v.received("wired"), "COMMAND_ACK")


def test_the_ground_station_parses_each_datagram_afresh():
    vehicle_hb = pack(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR,
                                                  M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0, 3),
                      system=1, component=1)

    async def main() -> int:
        pipe = MemoryPipe()
        async with GroundStation({"wired": "memory:wired"},
                                 transports={"wired": pipe.transport}) as gs:
            pipe.to_ground(vehicle_hb[:10])  # a truncated frame from someone
            pipe.to_ground(vehicle_hb)
            vehicle = await gs.wait_vehicle(timeout_s=2.0)
            return vehicle.sysid

    assert asyncio.run(main()) == 1


def test_a_udpin_ground_station_answers_only_a_sender_of_valid_mavlink():
    port = free_udp_port()
    vehicle_hb = pack(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR,
                                                  M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0, 3),
                      system=1, component=1)

    async def main() -> tuple:
        async with GroundStation({"wired": f"udpin:127.0.0.1:{port}"}) as gs:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle, \
                    socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stray:
                vehicle.bind(("127.0.0.1", 0))
                stray.bind(("127.0.0.1", 0))
                vehicle.sendto(vehicle_hb, ("127.0.0.1", port))
                await gs.wait_vehicle(timeout_s=2.0)
                stray.sendto(b"\xfd", ("127.0.0.1", port))
                await asyncio.sleep(0.2)
                transport = gs.links["wired"].transport
                return transport.peer, vehicle.getsockname()  # type: ignore[union-attr]

    peer, vehicle_addr = asyncio.run(main())
    assert peer == vehicle_addr


# -- peers ------------------------------------------------------------------------------------

def test_stray_senders_never_evict_a_ground_station(tmp_path: Path):
    sink = free_udp_port()
    config = SitlConfig(outs={link: Address("127.0.0.1", sink) for link in LINKS},
                        zenoh=False, speedup=math.inf)
    sitl = build_sitl(config, seams={"2g4": PassThrough(), "40m": PassThrough()})
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(1 + 8 + 12)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
        gcs, strays, talkers = socks[0], socks[1:9], socks[9:]
        wired = sitl.endpoints["wired"].port.local_address
        where = (wired.host, wired.port)

        def count(s: socket.socket) -> int:
            n = 0
            while True:
                try:
                    s.recv(65535)
                except BlockingIOError:
                    return n
                n += 1

        def beat() -> None:
            if sitl.time_s % 1.0 < 0.01:
                gcs.sendto(pack(gcs_heartbeat()), where)  # a udpout-style ground station

        def step(seconds: float) -> None:
            for _ in range(round(seconds * 100)):
                beat()
                for _ in range(4):
                    sitl.step()

        step(3.0)
        before = count(gcs)
        for s in strays:
            s.sendto(b"\xfd", where)  # a byte: not MAVLink
        for i, s in enumerate(talkers):  # valid frames, but no ground station's heartbeat
            s.sendto(pack(M.MAVLink_param_request_read_message(1, 1, b"", 0), system=20 + i),
                     where)
        step(3.0)
        after = count(gcs)
        assert before > 100 and after > 0.8 * before, (before, after)
        assert all(count(s) == 0 for s in strays)
        peers = sitl.endpoints["wired"].peers
        assert len(peers.addresses) <= MAX_PEERS and gcs.getsockname() in peers.addresses
    finally:
        for s in socks:
            s.close()
        sitl.close()


# -- stream rates -----------------------------------------------------------------------------

def test_stream_intervals_have_a_floor_per_link():
    v = Vehicle()
    v.run(0.1)
    interval = M.MAV_CMD_SET_MESSAGE_INTERVAL
    v.send("40m", command(interval, M.MAVLINK_MSG_ID_ATTITUDE, 1.0))
    v.send("wired", command(interval, M.MAVLINK_MSG_ID_ATTITUDE, 1.0))
    v.run(0.05)
    for link, shortest in (("40m", "0.537 s"), ("wired", "0.02 s")):
        got = v.received(link)
        (ack,) = [a for a in of_type(got, "COMMAND_ACK") if a.command == interval]
        assert ack.result == M.MAV_RESULT_DENIED, link
        assert any(f"ATTITUDE on {link}: {shortest} at least" in statustext_of(t)
                   for t in of_type(got, "STATUSTEXT")), link
    v.send("40m", command(interval, M.MAVLINK_MSG_ID_ATTITUDE, 600_000.0))
    v.run(0.05)
    (ack,) = [a for a in of_type(v.received("40m"), "COMMAND_ACK") if a.command == interval]
    assert ack.result == M.MAV_RESULT_ACCEPTED
    # REQUEST_DATA_STREAM has no ACK: the message keeps its rate, a STATUSTEXT says why.
    v.send("40m", M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_EXTRA1, 50, 1))
    v.run(0.05)
    assert v.sitl.endpoints["40m"].streams.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) == 0.6
    assert any("stream rate: ATTITUDE on 40m" in statustext_of(t)
               for t in of_type(v.received("40m"), "STATUSTEXT"))


# -- log and work bounded under a flood --------------------------------------------------------

def test_a_flood_of_refused_commands_costs_a_few_log_lines():
    v = Vehicle()
    v.run(0.1)
    rng = random.Random(5)
    sent = 0

    def flood() -> None:
        nonlocal sent
        for _ in range(50):  # 5,000 a second, each from a made-up sender
            sent += 1
            v.send("wired", command(rng.randrange(40000, 60000)), system=rng.randrange(1, 250),
                   component=rng.randrange(256), addr=HOSTILE)

    v.run(2.0, flood)
    acks = of_type(v.received("wired"), "COMMAND_ACK")
    assert sent == 10_000 and len(acks) == sent  # every one answered, as the protocol says
    refusals = [line for line in v.log if "refused" in line or "not logged" in line]
    assert len(refusals) <= 20, len(refusals)
    assert any("more refusals in" in line for line in v.log)
    # The real ground station is answered in the middle of it.
    v.send("wired", command())
    v.run(0.02, flood)
    assert [a for a in of_type(v.received("wired"), "COMMAND_ACK")
            if a.command == 31999 and a.target_system == 255]


def test_the_command_cache_is_bounded_under_made_up_senders():
    # (what it costs per command is measured in make bench: hostile_command_cache_*)
    server = CommandServer(1, 1, lambda req: CommandOutcome.denied("no"))
    for i in range(20_000):
        msg = M.MAVLink_command_long_message(1, 1, 31999, 0, *[0.0] * 7)
        msg._header.srcSystem, msg._header.srcComponent = i % 250 + 1, i // 250
        server.receive(msg, i * 1e-4)  # 20,000 inside the 3 s resend window
    assert len(server._served) <= MAX_SERVED


def test_made_up_ground_stations_do_not_grow_the_failsafe_table():
    monitor = GcsMonitor()
    for i in range(1000):
        monitor.heartbeat("wired", i * 0.01, i % 250 + 1, i // 250)
    monitor.heartbeat("wired", 10.5)  # the real one, 255/190
    assert len(monitor.last_by_source) <= MAX_GCS_SOURCES
    assert ("wired", 255, 190) in monitor.last_by_source


def test_a_flood_of_list_requests_does_not_starve_a_paced_list():
    table = ParamTable([ParamSpec(f"P{i}", 0.0) for i in range(40)])
    server = ParamServer(table, 1, 1, max_per_tick=3)
    request = M.MAVLink_param_request_list_message(1, 1)
    seen: set[int] = set()
    for _ in range(200):
        server.receive(request, 0.0)  # one every tick
        seen |= {m.param_index for m in server.tick(0.0)}
    assert seen == set(range(40))


# -- the mission protocol ----------------------------------------------------------------------

def upload(v: Vehicle, link: str, items: list[MissionItem], seconds: float = 3.0,
           system: int = 255, component: int = 190) -> tuple:
    """A MissionClient's upload over ``link``, beating as a ground station; its result."""
    client = MissionClient(Peer(1, 1), Peer(system, component))
    for msg in client.start_upload(items, v.now):
        v.send(link, msg, system, component)
    end = v.now + seconds
    while v.now < end and client.result is None:
        if v.now % 1.0 < 0.01:
            v.send(link, gcs_heartbeat(), system, component)
        v.run(0.01)
        for msg in v.received(link):
            if msg.get_type().startswith("MISSION_") and \
                    getattr(msg, "target_system", None) == system:
                for out in client.receive(msg, v.now):
                    v.send(link, out, system, component)
        for out in client.tick(v.now):
            v.send(link, out, system, component)
    return client.result


def test_an_absurd_mission_count_is_refused_at_once_and_locks_nobody_out():
    v = Vehicle()
    v.send("wired", gcs_heartbeat())
    v.run(0.1)
    v.send("2g4", M.MAVLink_mission_count_message(1, 1, 65535, 0), system=77, addr=HOSTILE)
    v.run(0.05)
    (ack,) = of_type(v.received("2g4"), "MISSION_ACK")
    assert (ack.target_system, ack.type) == (77, M.MAV_MISSION_NO_SPACE)
    assert MISSION_MAX_ITEMS < 65535
    result = upload(v, "wired", mission(3), seconds=1.0)
    assert result is not None and result.ok, result
    assert len(v.sitl.mission.items) == 3


def test_a_ground_station_takes_over_an_upload_from_a_sender_that_never_beat():
    v = Vehicle()
    v.send("wired", gcs_heartbeat())
    v.run(0.1)
    # A sender that never said it is a ground station starts an upload and stalls.
    v.send("2g4", M.MAVLink_mission_count_message(1, 1, 5, 0), system=77, addr=HOSTILE)
    v.run(0.05)
    assert v.sitl.mission.uploader == Peer(77, 190)
    # A MISSION_ message from someone else does not steer the upload's re-requests.
    v.send("40m", M.MAVLink_mission_request_list_message(1, 1, 0), system=78, addr=HOSTILE)
    v.run(1.2)
    assert [m for m in of_type(v.received("2g4"), "MISSION_REQUEST_INT")
            if m.target_system == 77]
    assert not of_type(v.received("40m"), "MISSION_REQUEST_INT")
    result = upload(v, "wired", mission(3), seconds=1.0)
    assert result is not None and result.ok, result
    cancelled = [a for a in of_type(v.received("2g4"), "MISSION_ACK") if a.target_system == 77]
    assert cancelled and cancelled[0].type == M.MAV_MISSION_OPERATION_CANCELLED


def test_between_two_ground_stations_the_first_upload_still_wins():
    server = MissionServer(1, 1, max_items=700)
    server.ground_station = lambda peer: True  # both beat
    first = M.MAVLink_mission_count_message(1, 1, 3, 0)
    first._header.srcSystem, first._header.srcComponent = 255, 190
    second = M.MAVLink_mission_count_message(1, 1, 3, 0)
    second._header.srcSystem, second._header.srcComponent = 254, 190
    server.receive(first, 0.0)
    (ack,) = server.receive(second, 0.1)
    assert ack.get_type() == "MISSION_ACK" and ack.type == M.MAV_MISSION_DENIED
    assert server.uploader == Peer(255, 190)


# -- a real SITL over UDP, flooded ------------------------------------------------------------

def _hostile_pool(rng: random.Random) -> list[bytes]:
    odd = [math.nan, math.inf, -1e38, 0.0, -1.0, 21196.0]
    msgs = []
    for _ in range(100):
        msgs.append(M.MAVLink_command_long_message(rng.choice([0, 1]), rng.choice([0, 1]),
                                                   rng.randrange(65536), rng.randrange(256),
                                                   *[rng.choice(odd) for _ in range(7)]))
        msgs.append(M.MAVLink_mission_count_message(1, 1, rng.randrange(65536), 0))
        msgs.append(M.MAVLink_param_request_list_message(1, 1))
        msgs.append(M.MAVLink_set_mode_message(1, 1, rng.randrange(2**32)))
        msgs.append(M.MAVLink_request_data_stream_message(1, 1, rng.randrange(13),
                                                          rng.randrange(65536), 1))
        msgs.append(M.MAVLink_heartbeat_message(rng.randrange(20), 0, 0, 0, 0, 3))
    frames = [pack(m, rng.randrange(1, 250), rng.randrange(256)) for m in msgs]
    return frames + [f[:rng.randrange(1, len(f))] for f in frames]  # and truncated copies


@pytest.mark.timeout(120)
def test_a_flooded_sitl_still_answers_its_ground_station(tmp_path: Path):
    rng = random.Random(11)
    pool = _hostile_pool(rng)
    with SitlProcess(tmp_path / "state", speedup=1.0, zenoh=False) as sitl:
        where = sitl.vehicle_address("wired")
        # A udpout-style ground station: its own port, beating, talking to the vehicle's.
        conn = mavutil.mavlink_connection(f"udpout:{where[0]}:{where[1]}", source_system=255,
                                          source_component=190)
        conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert conn.wait_heartbeat(timeout=20) is not None
        lines_before = len(sitl.log_lines)
        stop = threading.Event()

        def flood() -> None:  # 5,000 frames a second from 16 ports
            socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(16)]
            start, n = time.monotonic(), 0
            while not stop.is_set():
                socks[n % 16].sendto(rng.choice(pool), where)
                n += 1
                ahead = start + n / 5000 - time.monotonic()
                if ahead > 0:
                    time.sleep(ahead)
            for s in socks:
                s.close()

        thread = threading.Thread(target=flood, daemon=True)
        thread.start()
        try:
            time.sleep(1.0)
            answers: dict = {"params": set(), "acks": 0, "count": -1}
            for _ in range(3):
                conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                conn.mav.param_request_list_send(1, 1)
                # As a ground station does: resend an unanswered command (up to 3 tries, 1 s
                # apart). A flooded socket may drop a datagram when a loaded machine runs the
                # SITL late, and then the kernel drops the real station's as well.
                acks, start = answers["acks"], time.monotonic()
                tries = 0
                while (answers["acks"] == acks and time.monotonic() - start < 4.0) or \
                        time.monotonic() - start < 1.0:
                    if answers["acks"] == acks and tries < 3 and \
                            time.monotonic() - start >= tries * 1.0:
                        conn.mav.command_long_send(1, 1, 31999, tries, 0, 0, 0, 0, 0, 0, 0)
                        tries += 1
                    msg = conn.recv_match(blocking=True, timeout=0.2)
                    if msg is None:
                        continue
                    if msg.get_type() == "PARAM_VALUE":
                        answers["params"].add(msg.param_index)
                        answers["count"] = msg.param_count
                    elif msg.get_type() == "COMMAND_ACK" and msg.command == 31999 and \
                            msg.target_system == 255:
                        answers["acks"] += 1
        finally:
            stop.set()
            thread.join(5)
        flood_lines = len(sitl.log_lines) - lines_before
        assert sitl.proc is not None and sitl.proc.poll() is None
        conn.close()
    assert answers["acks"] >= 3, answers  # every command answered, at most on a resend
    assert len(answers["params"]) == answers["count"], answers  # the whole list
    # About 4 s of flood: a few lines a second, not one per refusal.
    assert flood_lines < 60, sitl.log_lines[-20:]
    assert not any("Traceback" in line or "internal error" in line for line in sitl.log_lines)
