"""MAVLink 2 signing end to end: nothing unsigned or replayed flies the vehicle, and the real
ground station is never locked out.

- The check itself (``protocols.signing``): the signature first, then the timestamp; a forged
  frame with a far-future timestamp leaves the stream as it was (pymavlink's own check, which
  stores the timestamp first, is locked by it: shown for contrast); replays, old timestamps,
  stale new streams, wrong keys and unsigned frames are refused; RADIO_STATUS passes unsigned.
- The vehicle's core (``Sitl``) in this process, its ports in memory: one stream table for all
  three links (a forced arm captured on wired and sent to 2g4 is a replay), its outgoing
  timestamps from its clock and never behind the wall clock, and never backwards across a
  restart with a state directory.
- Our ground station against a signed vehicle, in lockstep: parameters, a command and a mission
  upload work, with a station clock minutes behind the vehicle's too; an unsigned station is
  not obeyed and a station with the wrong key hears nothing; a restarted vehicle is still
  heard.
- A real SITL subprocess with ``--signing-key``: pymavlink's own signing (``setup_signing``)
  accepts its frames and is obeyed; after a forged future-timestamp frame on every port, our
  ground station reads a parameter, runs a command and uploads a mission.
"""

from __future__ import annotations

import asyncio
import socket
import time
from collections import Counter
from pathlib import Path

import pytest
from pymavlink import mavutil

from firmware_sim.sitl.link_seam import PassThrough
from firmware_sim.sitl.persistence import StateDir
from firmware_sim.sitl.vehicle import Sitl, SitlConfig
from firmware_sim.testing import MemoryPort, SitlProcess
from gcs import lockstep
from gcs.errors import GcsError
from gcs.station import GroundStation
from protocols.base import mavlink
from protocols.mission import MissionItem
from protocols.signing import (
    NEW_STREAM_WINDOW,
    TIMESTAMP_MAX,
    UNITS_PER_S,
    SigningClock,
    SigningKeyError,
    StreamTable,
    Verdict,
    load_key_file,
    parse_key,
    sign_with,
    signed_timestamp,
    timestamp_from_unix_us,
)
from protocols.vocabulary import LINKS

M = mavlink
KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
EPOCH_US = 1_750_000_000_000_000  # a UNIX time in 2025, in µs
NOW = timestamp_from_unix_us(EPOCH_US)
FORCE = 21196.0


def frame(msg, *, key: bytes | None = KEY, link_id: int = 0, stamp: int = NOW,
          system: int = 255, component: int = 190) -> bytes:
    """``msg`` packed by ``system``/``component``, signed with ``key`` at ``stamp``."""
    enc = M.MAVLink(None, srcSystem=system, srcComponent=component)
    if key is not None:
        sign_with(enc, key, link_id)
        enc.signing.timestamp = stamp
    return bytes(msg.pack(enc))


def command(cmd: int = 31999, *params: float) -> mavlink.MAVLink_message:
    values = [*params, *[0.0] * (7 - len(params))]
    return M.MAVLink_command_long_message(1, 1, cmd, 0, *values)


def heartbeat() -> mavlink.MAVLink_message:
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def forged() -> bytes:
    """What the hostile test sent: the GCS's stream (link 0, 255/190), the largest timestamp,
    and a signature made without the key."""
    return frame(command(), key=OTHER_KEY, stamp=TIMESTAMP_MAX)


# -- the check itself ------------------------------------------------------------------------

def test_a_forged_future_timestamp_leaves_the_stream_as_it_was():
    table = StreamTable(KEY, SigningClock(NOW))
    assert table.check(frame(command(), stamp=NOW + 1)) is Verdict.SIGNED
    assert table.check(forged()) is Verdict.BAD_SIGNATURE
    assert table.last_timestamp(0, 255, 190) == NOW + 1  # untouched by the forgery
    assert table.check(frame(command(), stamp=NOW + 2)) is Verdict.SIGNED
    assert table.clock.timestamp == NOW + 2


def test_pymavlinks_own_check_is_locked_by_the_same_forgery():
    # Why we do not let pymavlink judge: it keeps the timestamp before comparing signatures.
    mav = M.MAVLink(None)
    mav.signing.secret_key = KEY
    mav.signing.timestamp = NOW
    assert mav.parse_buffer(frame(command(), stamp=NOW + 1))
    with pytest.raises(M.MAVError):
        mav.parse_buffer(forged())
    with pytest.raises(M.MAVError):  # the real sender's next frame: refused, for good
        mav.parse_buffer(frame(command(), stamp=NOW + 2))


def test_replays_old_and_stale_timestamps_wrong_keys_and_unsigned_frames_are_refused():
    table = StreamTable(KEY, SigningClock(NOW))
    first = frame(command(), stamp=NOW)
    assert table.check(first) is Verdict.SIGNED
    assert table.check(first) is Verdict.REPLAYED
    assert table.check(frame(heartbeat(), stamp=NOW - 1)) is Verdict.REPLAYED  # older
    # A stream not seen before: at most a minute behind our timestamp.
    assert table.check(frame(command(), link_id=1, stamp=NOW - NEW_STREAM_WINDOW - 1)) \
        is Verdict.STALE
    assert table.check(frame(command(), link_id=1, stamp=NOW - NEW_STREAM_WINDOW + 1)) \
        is Verdict.SIGNED
    assert table.check(frame(command(), key=OTHER_KEY, stamp=NOW + 9)) is Verdict.BAD_SIGNATURE
    assert table.check(frame(command(), key=None)) is Verdict.UNSIGNED
    radio = M.MAVLink_radio_status_message(200, 190, 100, 40, 40, 0, 0)
    assert table.check(frame(radio, key=None, system=51, component=68)) \
        is Verdict.ALLOWED_UNSIGNED
    assert table.check(b"\xfd\x01") is Verdict.MALFORMED
    # A look ahead changes nothing.
    ahead = frame(command(), stamp=NOW + 50)
    assert table.check(ahead, commit=False) is Verdict.SIGNED
    assert table.check(ahead) is Verdict.SIGNED


def test_our_clock_never_goes_backwards_and_counts_every_frame():
    clock = SigningClock(100)
    clock.advance_to(50)
    assert clock.timestamp == 100
    assert [clock.next(), clock.next()] == [101, 102]
    clock.advance_to(TIMESTAMP_MAX + 10)
    assert clock.next() == TIMESTAMP_MAX  # 48 bits: held there, never wrapped
    assert timestamp_from_unix_us(1_420_070_400_000_000 + 10) == 1


def test_keys_are_64_hex_digits_and_a_bad_one_is_one_clear_line(tmp_path):
    assert parse_key(KEY.hex().upper() + "\n") == KEY
    for text, why in (("abc", "got 3 characters"), ("zz" * 32, "not hexadecimal")):
        with pytest.raises(SigningKeyError, match=why):
            parse_key(text, "--signing-key")
    good = tmp_path / "key"
    good.write_text(KEY.hex() + "\n")
    assert load_key_file(good) == KEY
    with pytest.raises(SigningKeyError, match="cannot be read"):
        load_key_file(tmp_path / "missing")


# -- the vehicle's core, in this process -----------------------------------------------------

Port = MemoryPort


def signed_vehicle(state_dir: StateDir | None = None, epoch_us: int = EPOCH_US
                   ) -> tuple[Sitl, dict[str, Port]]:
    ports = {link: Port(link) for link in LINKS}
    sitl = Sitl(SitlConfig(signing_key=KEY), ports, wall_epoch_us=epoch_us, state_dir=state_dir,
                seams={"2g4": PassThrough(), "40m": PassThrough()})
    return sitl, ports


def run(sitl: Sitl, seconds: float) -> None:
    for _ in range(round(seconds * 400)):
        sitl.step()


def acks(port: Port) -> list:
    out = []
    for data in port.sent:
        out += [m for m in M.MAVLink(None).parse_buffer(data) or []
                if m.get_type() == "COMMAND_ACK"]
    port.sent.clear()
    return out


def test_a_forced_arm_captured_on_one_link_is_a_replay_on_every_other():
    sitl, ports = signed_vehicle()
    run(sitl, 0.1)
    arm = frame(command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, FORCE), stamp=sitl.signing_clock
                .timestamp)
    ports["wired"].inbox.append(arm)
    run(sitl, 0.05)
    assert sitl.autopilot.armed
    ports["wired"].inbox.append(frame(command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE),
                                      stamp=sitl.signing_clock.timestamp + 5))
    run(sitl, 0.05)
    assert not sitl.autopilot.armed
    for link in ("2g4", "40m", "wired"):
        ports[link].inbox.append(arm)
        run(sitl, 0.05)
        assert not sitl.autopilot.armed, link
        assert sitl.endpoints[link].refused[Verdict.REPLAYED] == 1


def test_a_forged_frame_on_every_link_locks_nobody_out():
    sitl, ports = signed_vehicle()
    run(sitl, 0.1)
    for port in ports.values():
        port.inbox.append(forged())
    run(sitl, 0.05)
    stamp = sitl.signing_clock.timestamp
    assert stamp < TIMESTAMP_MAX - UNITS_PER_S  # our clock did not jump with it
    for i, (link, port) in enumerate(ports.items()):
        acks(port)
        port.inbox.append(frame(command(), stamp=stamp + i + 1))
        run(sitl, 0.05)
        got = acks(port)
        assert [a.result for a in got] == [M.MAV_RESULT_UNSUPPORTED], link
        assert sitl.endpoints[link].refused[Verdict.BAD_SIGNATURE] == 1


def test_unsigned_commands_are_refused_but_radio_status_passes():
    sitl, ports = signed_vehicle()
    run(sitl, 0.1)
    wired = ports["wired"]
    wired.inbox.append(frame(command(), key=None))
    wired.inbox.append(frame(M.MAVLink_radio_status_message(200, 190, 100, 40, 40, 0, 0),
                             key=None, system=51, component=68))
    run(sitl, 0.05)
    assert acks(wired) == []
    refused = sitl.endpoints["wired"].refused
    assert refused[Verdict.UNSIGNED] == 1 and sum(refused.values()) == 1


def test_only_a_signed_frame_makes_its_sender_a_peer():
    sitl, ports = signed_vehicle()
    run(sitl, 0.1)
    stamp = sitl.signing_clock.timestamp
    radio = M.MAVLink_radio_status_message(200, 190, 100, 40, 40, 0, 0)
    strangers = {("127.0.0.1", 50001): frame(heartbeat(), key=None),
                 ("127.0.0.1", 50002): frame(heartbeat(), key=OTHER_KEY, stamp=stamp + 1),
                 ("127.0.0.1", 50003): frame(radio, key=None, system=51, component=68),
                 ("127.0.0.1", 50004): b"\xfd"}
    signed = ("127.0.0.1", 50005)
    for link in ("wired", "2g4"):  # a radio judges the sender before the air
        for addr, data in strangers.items():
            ports[link].inbox.append((data, addr))
        ports[link].inbox.append((frame(heartbeat(), stamp=stamp + 2), signed))
        run(sitl, 0.05)
        assert sitl.endpoints[link].peers.addresses == [signed], link
        stamp += 10


def _stamps(ports: dict[str, Port]) -> list[int]:
    out = []
    for port in ports.values():
        for data in port.sent:
            for msg in M.MAVLink(None).parse_buffer(data) or []:
                out.append(signed_timestamp(bytes(msg.get_msgbuf()))[1])
        port.sent.clear()
    return out


def test_the_vehicles_timestamps_follow_its_clock_and_never_trail_the_wall():
    sitl, ports = signed_vehicle()
    run(sitl, 5.0)
    stamps = _stamps(ports)
    assert len(stamps) > 200
    # Simulated time on its wall epoch: 5 s on, not 10 µs per frame (the old counter).
    assert max(stamps) >= timestamp_from_unix_us(EPOCH_US + 4_900_000)
    # A wall clock ahead of simulated time (a slow machine, a speedup below 1) is a floor.
    sitl.observe_wall_clock(EPOCH_US + 100_000_000)
    run(sitl, 0.1)
    assert min(_stamps(ports)) >= timestamp_from_unix_us(EPOCH_US + 100_000_000)


def test_timestamps_never_go_backwards_across_a_restart_with_a_state_dir(tmp_path):
    state = StateDir(tmp_path / "state")
    sitl, ports = signed_vehicle(state)
    run(sitl, 2.0)
    last = max(_stamps(ports))
    sitl.close()
    # The next boot's clock says an hour earlier (a sped-up run had raced ahead of the wall).
    again, ports = signed_vehicle(StateDir(tmp_path / "state"), EPOCH_US - 3_600_000_000)
    run(again, 0.1)
    assert min(_stamps(ports)) > last
    again.close()


# -- our ground station against a signed vehicle, in lockstep ---------------------------------

MISSION = [MissionItem(i, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                       x=517463000 - 100 * i, y=-12585000, z=5.0) for i in range(3)]


async def _exercise(gs: GroundStation) -> dict:
    vehicle = await gs.wait_vehicle(timeout_s=10.0)
    capacity = await vehicle.read_param("BATT_CAPACITY")
    ack = await vehicle.command(M.MAV_CMD_REQUEST_MESSAGE,
                                (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,))
    await vehicle.upload_mission(MISSION)
    assert gs.signing is not None
    return {"capacity": capacity, "ack": ack.result, "signed": gs.signing.counts[Verdict.SIGNED],
            "refused": {v: n for v, n in gs.signing.counts.items() if n and not v.accepted}}


def test_a_signing_station_reads_commands_and_uploads_even_with_its_clock_behind():
    async def main(ls: lockstep.Lockstep) -> list[dict]:
        out = [await _exercise(ls.station)]
        await ls.station.close()
        loop = asyncio.get_running_loop()
        # A station whose clock is five minutes behind the vehicle's: its first frames are a
        # stale new stream; once it has heard the vehicle it signs from the vehicle's time.
        late = ls.new_station(stamp_us=lambda: lockstep.LOCKSTEP_EPOCH_US - 300_000_000
                              + round(loop.time() * 1e6))
        async with late:
            out.append(await _exercise(late))
        # The vehicle did refuse the late station's first frames (older than the streams of
        # the station before it, which had the same links and ids).
        out.append(sum((ep.refused for ep in ls.sitl.endpoints.values()), Counter()))
        return out

    config = SitlConfig(signing_key=KEY)
    *stations, vehicle_refused = lockstep.run(main, config, links=("2g4", "wired"),
                                              max_sim_s=120.0)
    for seen in stations:
        assert seen["capacity"] > 0 and seen["ack"] == M.MAV_RESULT_ACCEPTED
        assert seen["signed"] > 20 and not seen["refused"], seen
    assert vehicle_refused[Verdict.REPLAYED] > 0, vehicle_refused


def test_an_unsigned_station_is_not_obeyed_and_a_wrong_key_hears_nothing():
    async def main(ls: lockstep.Lockstep) -> list[str]:
        errors = []
        vehicle = await ls.station.wait_vehicle(timeout_s=10.0)  # it hears, unchecked
        with pytest.raises(GcsError) as refused:
            await vehicle.read_param("BATT_CAPACITY")
        errors.append(str(refused.value))
        await ls.station.close()
        async with ls.new_station(signing_key=OTHER_KEY) as wrong:
            with pytest.raises(GcsError) as deaf:
                await wrong.wait_vehicle(timeout_s=5.0)
            errors.append(str(deaf.value))
            assert wrong.signing is not None
            assert wrong.signing.counts[Verdict.BAD_SIGNATURE] > 10
        return errors

    errors = lockstep.run(main, SitlConfig(signing_key=KEY), links=("wired",),
                          station_options={"signing_key": None}, max_sim_s=120.0)
    assert "reading BATT_CAPACITY failed" in errors[0]
    assert "no heartbeat" in errors[1]


def test_a_restarted_vehicle_is_still_heard_by_a_signing_station():
    async def main(ls: lockstep.Lockstep) -> float:
        vehicle = await ls.station.wait_vehicle(timeout_s=10.0)
        await ls.station.sleep(20.0)
        ls.restart_vehicle()  # no state directory: it boots at 0 s
        await ls.station.sleep(2.0)
        return await vehicle.read_param("BATT_CAPACITY")

    assert lockstep.run(main, SitlConfig(signing_key=KEY), links=("wired",),
                        max_sim_s=120.0) > 0


# -- a real SITL subprocess --------------------------------------------------------------------

def test_pymavlink_signing_and_our_station_against_a_signed_sitl(tmp_path: Path):
    args = ("--signing-key", KEY.hex())
    with SitlProcess(tmp_path / "state", speedup=5.0, zenoh=False, extra_args=args) as sitl:
        # pymavlink's own signing is the other side: it checks our signatures and timestamps.
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{sitl.ground_port('2g4')}",
                                          source_system=255, source_component=191)
        # mavutil makes a new MAVLink 2 parser on the first MAVLink 2 frame, forgetting any
        # signing set up before: set it up once that has happened, as MAVProxy does.
        assert conn.wait_heartbeat(timeout=30) is not None
        conn.setup_signing(KEY, sign_outgoing=True, link_id=7)
        assert conn.wait_heartbeat(timeout=10) is not None
        ack = None
        deadline = time.monotonic() + 10
        while ack is None and time.monotonic() < deadline:
            conn.mav.command_long_send(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0)
            ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=1)
        assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED
        assert conn.mav.signing.goodsig_count > 0 and conn.mav.signing.badsig_count == 0
        conn.close()
        # The forgery of the hostile test on every port, then our ground station.
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for link in LINKS:
                s.sendto(forged(), sitl.vehicle_address(link))

        async def station() -> dict:
            async with GroundStation(sitl.links(), signing_key=KEY) as gs:
                return await _exercise(gs)

        seen = asyncio.run(station())
        # Over UDP too: a signed command is obeyed once; sent again to another port, with an
        # older timestamp, or signed with another key, it is not.
        replies = _raw_commands(sitl)
        time.sleep(0.5)  # the refusal lines come once the vehicle has seen them
    assert seen["capacity"] > 0 and seen["ack"] == M.MAV_RESULT_ACCEPTED, seen
    assert not seen["refused"], seen
    assert replies == {"first": 1, "replayed on 2g4": 0, "older": 0, "wrong key": 0}, replies
    log = "\n".join(sitl.log_lines)
    assert "wired: frames refused by signing (bad signature 1" in log, log
    assert "2g4: frames refused by signing (bad signature 1, replayed 1" in log, log


def _raw_commands(sitl: SitlProcess) -> dict[str, int]:
    """ACKs a plain socket gets for signed commands of a stream of its own (link 9, 200/1)."""
    ahead = timestamp_from_unix_us(time.time_ns() // 1000) + 600 * UNITS_PER_S
    first = frame(command(), link_id=9, system=200, component=1, stamp=ahead)
    sends = {"first": [(first, "wired")], "replayed on 2g4": [(first, "2g4")],
             "older": [(frame(command(), link_id=9, system=200, component=1,
                              stamp=ahead - 5), "wired")],
             "wrong key": [(frame(command(), key=OTHER_KEY, link_id=9, system=200,
                                  component=1, stamp=ahead + 5), "wired")]}
    out = {}
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        s.settimeout(0.1)
        for what, datagrams in sends.items():
            for data, link in datagrams:
                s.sendto(data, sitl.vehicle_address(link))
            got, end = 0, time.monotonic() + 1.0
            while time.monotonic() < end:
                try:
                    data = s.recv(65535)
                except TimeoutError:
                    continue
                got += sum(1 for m in M.MAVLink(None).parse_buffer(data) or []
                           if m.get_type() == "COMMAND_ACK" and m.target_system == 200)
            out[what] = got
    return out


def test_a_bad_key_on_either_command_line_is_one_clear_line(tmp_path: Path, capsys):
    from firmware_sim.cli import UsageError, config_from_argv
    from gcs.cli import main as gcs_main

    key_file = tmp_path / "key"
    key_file.write_text(KEY.hex() + "\n")
    assert config_from_argv(["--signing-key-file", str(key_file)]).signing_key == KEY
    for argv, why in ((["--signing-key", "abc"], "got 3 characters"),
                      (["--signing-key", "g" * 64], "not hexadecimal"),
                      (["--signing-key-file", str(tmp_path / "none")], "cannot be read")):
        with pytest.raises(UsageError) as exc:
            config_from_argv(argv)
        assert len(exc.value.lines) == 1 and why in exc.value.lines[0], exc.value.lines
        code = gcs_main(["status", "--connect", "wired=udpin:127.0.0.1:0", *argv])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and why in err[0], err


def test_a_damaged_signing_timestamp_file_is_one_clear_line(tmp_path: Path):
    from firmware_sim.sitl.persistence import StateDirError

    root = tmp_path / "state"
    root.mkdir()
    (root / "signing.json").write_text("{not json")
    with pytest.raises(StateDirError, match=r"signing\.json: not a saved signing timestamp"):
        signed_vehicle(StateDir(root))
