"""Ground-station pieces on their own: connection strings, link health, deduplication, state."""

from __future__ import annotations

import asyncio
import contextlib
import socket

import pytest

from firmware_sim.testing import free_udp_port
from gcs.link import LINK_TIMEOUT_S, LinkMonitor, best_link
from gcs.state import VehicleState
from gcs.station import TICK_S, GroundStation
from gcs.transport import ConnectionStringError, Endpoint, MemoryPipe, parse_connection
from gcs.virtual_time import run_virtual
from protocols.base import encode, mavlink

M = mavlink


def _vehicle(sysid: int = 1) -> mavlink.MAVLink:
    return M.MAVLink(None, srcSystem=sysid, srcComponent=1)


def _decode(frames: list[bytes]) -> list[mavlink.MAVLink_message]:
    dec = M.MAVLink(None)
    out = []
    for f in frames:
        out += dec.parse_buffer(f) or []
    return out


def _heartbeat() -> mavlink.MAVLink_message:
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                       M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3, 4, 3)


@pytest.mark.parametrize(("text", "endpoint"), [
    ("udpin:127.0.0.1:14550", Endpoint("udpin", "127.0.0.1", 14550)),
    ("udp:0.0.0.0:14540", Endpoint("udpin", "0.0.0.0", 14540)),
    ("udpout:localhost:14551", Endpoint("udpout", "localhost", 14551)),
    ("tcp:127.0.0.1:5760", Endpoint("tcp", "127.0.0.1", 5760)),
])
def test_connection_strings(text: str, endpoint: Endpoint) -> None:
    assert parse_connection(text) == endpoint


@pytest.mark.parametrize(("text", "says"), [
    ("serial:/dev/ttyUSB0", "expected udpin:HOST:PORT"),
    ("udpin:14550", "expected udpin:HOST:PORT"),
    ("udpout:127.0.0.1:port", "port 'port' is not a number"),
    ("udpout:127.0.0.1:70000", "port 70000 is out of range"),
])
def test_bad_connection_strings_say_what(text: str, says: str) -> None:
    with pytest.raises(ConnectionStringError, match=says):
        parse_connection(text)


def test_loss_is_counted_from_sequence_gaps_and_radio_status_is_no_sign_of_life() -> None:
    enc = _vehicle()
    frames = [encode(_heartbeat(), enc) for _ in range(100)]
    kept = frames[:20] + frames[50:]  # 30 lost in the middle
    mon = LinkMonitor("2g4")
    for i, msg in enumerate(_decode(kept)):
        mon.observe(msg, i * 0.01)
    assert (mon.received, mon.lost) == (70, 30)
    assert mon.loss_pct(1.0) == pytest.approx(30.0)
    # A SiK radio's own RADIO_STATUS keeps coming after the vehicle went silent: still down.
    sik = M.MAVLink(None, srcSystem=51, srcComponent=68)
    status = _decode([encode(M.MAVLink_radio_status_message(200, 180, 0, 40, 35, 0, 0), sik)])
    t_last = 0.69
    assert mon.is_up(t_last + LINK_TIMEOUT_S - 0.01, 1)
    mon.observe(status[0], t_last + LINK_TIMEOUT_S + 0.05)
    assert not mon.is_up(t_last + LINK_TIMEOUT_S + 0.05, 1)
    assert (mon.rssi, mon.remrssi) == (200, 180)


def test_timesync_round_trip_and_answers() -> None:
    mon = LinkMonitor("40m")
    request = mon.due_timesync(10.0)
    assert request is not None and request.tc1 == 0 and mon.due_timesync(10.5) is None
    answer = _decode([encode(M.MAVLink_timesync_message(123_000, request.ts1), _vehicle())])
    assert mon.observe(answer[0], 10.2) == []
    assert mon.rtt_s == pytest.approx(0.2)
    asked = _decode([encode(M.MAVLink_timesync_message(0, 777), _vehicle())])
    reply = mon.observe(asked[0], 11.0)
    assert len(reply) == 1 and reply[0].ts1 == 777 and reply[0].tc1 == 11_000_000_000


def test_best_link_prefers_wired_then_2g4_then_40m_then_the_last_heard() -> None:
    mons = {n: LinkMonitor(n) for n in ("40m", "2g4", "wired")}
    assert best_link(mons, 0.0, 1) is None
    hb = _decode([encode(_heartbeat(), _vehicle())])[0]
    for n in mons:
        mons[n].observe(hb, 1.0)
    assert best_link(mons, 1.5, 1) == "wired"
    mons["wired"].last_heard[1] = -10.0
    assert best_link(mons, 1.5, 1) == "2g4"
    mons["2g4"].last_heard[1] = -5.0
    assert best_link(mons, 1.5, 1) == "40m"
    assert best_link(mons, 100.0, 1) == "40m"  # none live: the one heard last


def test_vehicle_state_ignores_other_ground_stations_and_sees_a_restart() -> None:
    state = VehicleState(1)
    gcs = M.MAVLink(None, srcSystem=1, srcComponent=190)
    other = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    for msg in _decode([encode(other, gcs), encode(_heartbeat(), _vehicle())]):
        state.update(msg, 0.0)
    assert state.mode_name == "AUTO"
    enc = _vehicle()
    for boot_ms in (5000, 9000, 1200):
        gpi = M.MAVLink_global_position_int_message(boot_ms, 517463000, -12585000, 54_500,
                                                    -1500, 0, 0, 0, 9000)
        state.update(_decode([encode(gpi, enc)])[0], 0.0)
    assert state.reboots == 1 and state.relative_alt_m == -1.5
    medium = M.MAVLink_named_value_int_message(0, b"MEDIUM", 2)
    state.update(_decode([encode(medium, enc)])[0], 0.0)
    assert state.medium_name == "SUBMERGED" and state.depth_m == 1.5


def _memory_station(names: tuple[str, ...], **options: object
                    ) -> tuple[GroundStation, dict[str, MemoryPipe]]:
    pipes = {n: MemoryPipe() for n in names}
    return GroundStation({n: f"memory:{n}" for n in names},
                         transports={n: p.transport for n, p in pipes.items()},
                         **options), pipes  # type: ignore[arg-type]


def test_a_message_on_two_links_is_handled_once_and_loss_is_declared_in_time() -> None:
    async def run() -> tuple[int, int, list[tuple[str, bool, float]]]:
        loop = asyncio.get_running_loop()
        station, pipes = _memory_station(("2g4", "40m"))
        changes: list[tuple[str, bool, float]] = []
        texts: list[str] = []
        async with station as gs:
            gs.on_link_change(lambda sysid, link, up: changes.append((link, up, loop.time())))
            gs.on_message(lambda link, msg: texts.append(msg.get_type()))
            encs = {n: _vehicle() for n in pipes}  # one encoder per radio, as the SITL has
            text = M.MAVLink_statustext_message(6, b"Splashdown: floating")
            for n, pipe in pipes.items():
                pipe.to_ground(encode(_heartbeat(), encs[n]))
                pipe.to_ground(encode(text, encs[n]))
            # The same text again on one link a moment later: a real repeat, kept.
            await asyncio.sleep(0.1)
            pipes["2g4"].to_ground(encode(text, encs["2g4"]))
            await asyncio.sleep(0)  # delivered
            # 40m keeps talking; 2g4 falls silent now.
            t_silent = loop.time()
            for _ in range(40):
                await asyncio.sleep(0.05)
                pipes["40m"].to_ground(encode(_heartbeat(), encs["40m"]))
            return texts.count("STATUSTEXT"), gs.duplicates, [
                (lk, up, t - t_silent) for lk, up, t in changes]

    n_texts, duplicates, changes = run_virtual(run)
    assert n_texts == 2 and duplicates >= 2
    downs = [(lk, t) for lk, up, t in changes if not up]
    assert [lk for lk, _ in downs] == ["2g4"]
    # Declared at the first tick (20 ms) past the timeout, on the station's clock.
    assert LINK_TIMEOUT_S < downs[0][1] <= LINK_TIMEOUT_S + TICK_S + 1e-9


def test_a_transfer_with_no_live_link_is_cancelled_with_the_reason(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import gcs.vehicle
    from gcs.errors import GcsError
    from protocols.mission import MissionItem

    monkeypatch.setattr(gcs.vehicle, "NO_LINK_S", 1.0)

    async def run() -> tuple[str, float]:
        loop = asyncio.get_running_loop()
        station, pipes = _memory_station(("2g4",))
        async with station as gs:
            pipes["2g4"].to_ground(encode(_heartbeat(), _vehicle()))
            vehicle = await gs.wait_vehicle(1, 5.0)
            t0 = loop.time()  # the vehicle never answers again: it dived
            with pytest.raises(GcsError) as err:
                await vehicle.upload_mission([MissionItem(0, 0, 16)])
            return str(err.value), loop.time() - t0

    message, took = run_virtual(run)
    assert message == ("vehicle 1: mission upload failed: no live link to vehicle 1 for 1 s")
    # The link is lost after LINK_TIMEOUT_S of silence, the transfer NO_LINK_S after that.
    assert LINK_TIMEOUT_S + 1.0 <= took <= LINK_TIMEOUT_S + 1.0 + 2 * TICK_S + 1e-9


def test_a_cancelled_transfer_leaves_the_client_ready_for_the_next() -> None:
    from protocols.mission import MissionItem

    port = free_udp_port()

    async def run() -> bool:
        async with GroundStation({"wired": f"udpin:127.0.0.1:{port}"}) as gs:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.bind(("127.0.0.1", 0))
                s.sendto(encode(_heartbeat(), _vehicle()), ("127.0.0.1", port))
                vehicle = await gs.wait_vehicle(1, 5.0)
                with pytest.raises(asyncio.TimeoutError):
                    await asyncio.wait_for(vehicle.upload_mission([MissionItem(0, 0, 16)]), 0.3)
                return vehicle.mission.busy

    assert asyncio.run(run()) is False


def test_a_tcp_link_finds_the_vehicle_and_carries_commands_back() -> None:
    # tcp:HOST:PORT as MAVProxy and QGC use for ArduPilot's SITL serial port over TCP.
    async def run() -> tuple[int, list[str]]:
        got: list[str] = []
        enc = _vehicle()
        dec = M.MAVLink(None)
        stop = asyncio.Event()
        served: list[asyncio.Task[None]] = []

        async def talk(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            try:
                while not stop.is_set():
                    writer.write(encode(_heartbeat(), enc))
                    await writer.drain()
                    try:
                        data = await asyncio.wait_for(reader.read(4096), 0.05)
                    except TimeoutError:
                        continue
                    got.extend(m.get_type() for m in dec.parse_buffer(data) or [])
            except ConnectionError:
                pass
            finally:
                writer.close()
                with contextlib.suppress(ConnectionError):
                    await writer.wait_closed()

        async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            task = asyncio.current_task()
            assert task is not None
            served.append(task)
            await talk(reader, writer)

        server = await asyncio.start_server(serve, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        async with server:
            async with GroundStation({"wired": f"tcp:127.0.0.1:{port}"},
                                     heartbeat_interval_s=0.2) as gs:
                vehicle = await gs.wait_vehicle(1, 5.0)
                gs.send(M.MAVLink_command_long_message(1, 1, 511, 0, 33, 0, 0, 0, 0, 0, 0),
                        sysid=vehicle.sysid)
                await asyncio.sleep(0.3)  # our next heartbeat, on the connected socket
                stop.set()
                await asyncio.gather(*served)
            return vehicle.sysid, got

    sysid, got = asyncio.run(run())
    assert sysid == 1 and "HEARTBEAT" in got and "COMMAND_LONG" in got
