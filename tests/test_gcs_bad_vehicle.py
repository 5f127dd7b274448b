"""A vehicle that answers nonsense gets a clean protocol error from the ground station, never a
hang (issue 6, "Bad input").

The vehicle is a script in this test, at the far end of an in-memory datagram pipe
(``gcs.transport.MemoryPipe``), sending real MAVLink 2 frames (the project's pymavlink
dialect) to a real ``GroundStation``, all on a virtual-time event loop, so that the protocols'
timeouts are waited out at no cost and the same every run. It heartbeats as an ArduPilot
autopilot, so the station discovers it, and answers the mission and command protocols wrongly
on purpose: item sequence numbers that do not match the request, a
MISSION_COUNT that changes mid-download, items and ACKs for another mission type, requests for
items already sent (forever) or for items that do not exist, COMMAND_ACKs for another command.
Each ``Vehicle`` call must raise ``GcsError`` with a one-line message saying what went wrong,
within the protocol's own timeouts (in the station's seconds); ``asyncio.wait_for`` with a
generous bound proves that it does not hang.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator, Callable

import pytest

from gcs.errors import GcsError, ProtocolError, RefusedError, TimedOutError
from gcs.station import GroundStation
from gcs.transport import MemoryPipe
from gcs.vehicle import Vehicle
from gcs.virtual_time import run_virtual
from protocols.base import Peer, mavlink
from protocols.mission import MissionItem, MissionTimeouts

M = mavlink
Msg = mavlink.MAVLink_message
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
FENCE = M.MAV_MISSION_TYPE_FENCE
_GCS = Peer(255, 190)  # the ground station (system 255, MAV_COMP_ID_MISSIONPLANNER)
NO_HANG_S = 25.0  # far beyond every protocol timeout; reaching it is a hang

Script = Callable[["FakeVehicle", Msg], list[Msg]]


def mission(n: int) -> list[MissionItem]:
    return [MissionItem(i, REL, M.MAV_CMD_NAV_WAYPOINT, param4=math.nan, x=473977419 + 100 * i,
                        y=85455938, z=10.0) for i in range(n)]


class FakeVehicle:
    """System 1, component 1, at the far end of ``pipe``. ``script(vehicle, msg)`` answers
    each message from the ground (HEARTBEAT, TIMESYNC and the like included; return [] to
    ignore)."""

    def __init__(self, pipe: MemoryPipe, script: Script) -> None:
        self.pipe = pipe
        self.script = script
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.received: list[Msg] = []
        self.state: dict[str, int] = {}
        pipe.on_ground_data = self.datagram_received

    def datagram_received(self, data: bytes) -> None:
        for msg in self.parser.parse_buffer(data) or []:
            if msg.get_type() == "BAD_DATA":
                continue
            self.received.append(msg)
            self.send(self.script(self, msg))

    def send(self, msgs: list[Msg]) -> None:
        for msg in msgs:
            self.pipe.to_ground(msg.pack(self.mav))

    def of_kind(self, kind: str) -> list[Msg]:
        return [m for m in self.received if m.get_type() == kind]

    async def heartbeat(self) -> None:
        while True:
            self.send([M.MAVLink_heartbeat_message(
                M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, M.MAV_STATE_STANDBY, 3)])
            await asyncio.sleep(0.2)


@contextlib.asynccontextmanager
async def bad_vehicle(script: Script, ack_s: float | None = None
                      ) -> AsyncIterator[tuple[Vehicle, FakeVehicle]]:
    """A ground station and the scripted vehicle it discovered. The mission client gets the
    spec's 5 retries and one transfer per upload (the ground station uses more, for lossy
    radios) so that the tests that wait them out stay short; ``ack_s`` shortens its ack
    timeout (1.5 s) too. The logic is the same."""
    pipe = MemoryPipe()
    async with GroundStation({"wired": "memory:fake"}, transports={"wired": pipe.transport}
                             ) as gs:
        fake = FakeVehicle(pipe, script)
        beat = asyncio.create_task(fake.heartbeat())
        try:
            vehicle = await gs.wait_vehicle(1, timeout_s=5.0)
            vehicle.mission.timeouts = MissionTimeouts(retries=5) if ack_s is None else \
                MissionTimeouts(ack_s=ack_s, retries=5)
            vehicle.upload_attempts = 1  # one transfer: the nonsense, not our persistence
            yield vehicle, fake
        finally:
            beat.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await beat


async def expect_error(call: Callable[[], object], within_s: float,
                       kind: type[GcsError]) -> str:
    """Await ``call()``: it must raise the GcsError ``kind`` (a refusal, a time-out, a
    protocol error: ``gcs.errors``), with a one-line message, within ``within_s`` (the
    protocol's own bound, in virtual seconds); NO_HANG_S more than that would be a hang."""
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    with pytest.raises(GcsError) as info:
        await asyncio.wait_for(call(), NO_HANG_S)  # type: ignore[arg-type]
    elapsed = loop.time() - t0
    message = str(info.value)
    assert type(info.value) is kind, f"{type(info.value).__name__}, not {kind.__name__}: {message}"
    assert message and "\n" not in message
    assert elapsed < within_s, f"took {elapsed:.1f} s: {message}"
    return message


def answer_list(count: int) -> Script:
    """Answer MISSION_REQUEST_LIST with a MISSION_COUNT of ``count`` (and nothing else)."""
    def script(v: FakeVehicle, msg: Msg) -> list[Msg]:
        if msg.get_type() == "MISSION_REQUEST_LIST":
            return [M.MAVLink_mission_count_message(255, 190, count, msg.mission_type)]
        return []
    return script


# -- downloads ------------------------------------------------------------------------------


def test_download_items_with_wrong_sequence_numbers_time_out_cleanly() -> None:
    # Every request is answered with an item numbered 100 past what was asked for (nothing
    # the mission has), then with item 0 again: items 1-4 never come.
    def script(v: FakeVehicle, msg: Msg) -> list[Msg]:
        if msg.get_type() == "MISSION_REQUEST_INT":
            shifted = MissionItem(msg.seq + 100, REL, M.MAV_CMD_NAV_WAYPOINT, x=1, y=2, z=3)
            return [shifted.to_message(_GCS), mission(1)[0].to_message(_GCS)]
        return answer_list(5)(v, msg)

    async def main() -> None:
        async with bad_vehicle(script) as (vehicle, fake):
            message = await expect_error(vehicle.download_mission, 6.0, TimedOutError)
            assert message.startswith("vehicle 1: mission download failed: timed out waiting "
                                      "for MISSION_ITEM_INT "), message
            # It asked for the gaps again, and then told the vehicle it gave up.
            assert len(fake.of_kind("MISSION_REQUEST_INT")) > 5
            await asyncio.sleep(0.2)  # the cancel is a datagram still on its way to the fake
            assert fake.of_kind("MISSION_ACK")[-1].type == M.MAV_MISSION_OPERATION_CANCELLED
    run_virtual(main)


def test_a_mission_count_that_changes_mid_download_is_an_error_not_a_mixed_mission() -> None:
    # The vehicle says 5 items, serves two, then says 8 (its mission changed) and serves the
    # rest of another mission.
    def script(v: FakeVehicle, msg: Msg) -> list[Msg]:
        if msg.get_type() == "MISSION_REQUEST_INT":
            served = v.state["served"] = v.state.get("served", 0) + 1
            if served <= 2:
                return [mission(5)[msg.seq].to_message(_GCS)]
            other = MissionItem(msg.seq, REL, M.MAV_CMD_NAV_LOITER_TIME, param1=9, x=1, y=2)
            return [M.MAVLink_mission_count_message(255, 190, 8, 0), other.to_message(_GCS)]
        return answer_list(5)(v, msg)

    async def main() -> None:
        async with bad_vehicle(script) as (vehicle, _):
            message = await expect_error(vehicle.download_mission, 2.0, ProtocolError)
            assert message == ("vehicle 1: mission download failed: vehicle changed its mission "
                               "count mid-download (5, then 8); download again"), message
    run_virtual(main)


def test_download_items_for_another_mission_type_are_not_taken() -> None:
    def script(v: FakeVehicle, msg: Msg) -> list[Msg]:
        if msg.get_type() == "MISSION_REQUEST_INT":
            fence = MissionItem(msg.seq, REL, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                param1=3, x=1, y=2, mission_type=FENCE)
            return [fence.to_message(_GCS)]
        return answer_list(3)(v, msg)

    async def main() -> None:
        async with bad_vehicle(script) as (vehicle, _):
            message = await expect_error(vehicle.download_mission, 6.0, TimedOutError)
            assert message.startswith("vehicle 1: mission download failed: timed out waiting "
                                      "for MISSION_ITEM_INT 0 after 5 retries"), message
    run_virtual(main)


def test_a_count_for_another_mission_type_is_not_taken() -> None:
    def script(v: FakeVehicle, msg: Msg) -> list[Msg]:
        if msg.get_type() == "MISSION_REQUEST_LIST":
            return [M.MAVLink_mission_count_message(255, 190, 4, FENCE)]
        return []

    async def main() -> None:
        async with bad_vehicle(script, ack_s=0.4) as (vehicle, fake):
            message = await expect_error(vehicle.download_mission, 5.0, TimedOutError)
            assert message == ("vehicle 1: mission download failed: timed out waiting for "
                               "MISSION_COUNT after 5 retries"), message
            assert len(fake.of_kind("MISSION_REQUEST_LIST")) == 6  # the first and 5 resends
            assert not fake.of_kind("MISSION_REQUEST_INT")
    run_virtual(main)


# -- uploads --------------------------------------------------------------------------------


def test_a_vehicle_asking_for_item_zero_forever_does_not_keep_the_upload_alive() -> None:
    # Every item (and the COUNT) is answered with a request for item 0: the vehicle never
    # makes progress, but it is not silent either, so no timeout would ever fire.
    def script(v: FakeVehicle, msg: Msg) -> list[Msg]:
        if msg.get_type() in ("MISSION_COUNT", "MISSION_ITEM_INT"):
            return [M.MAVLink_mission_request_int_message(255, 190, 0, 0)]
        return []

    async def main() -> None:
        async with bad_vehicle(script) as (vehicle, fake):
            message = await expect_error(lambda: vehicle.upload_mission(mission(4)), 5.0,
                                         ProtocolError)
            assert message.startswith("vehicle 1: mission upload failed: vehicle asked 25 times "
                                      "for items already sent (item 0, after item 0)"), message
            await asyncio.sleep(0.2)  # the cancel is a datagram still on its way to the fake
            assert fake.of_kind("MISSION_ACK")[-1].type == M.MAV_MISSION_OPERATION_CANCELLED
    run_virtual(main)


def test_requests_for_items_that_do_not_exist_time_out_cleanly() -> None:
    def script(v: FakeVehicle, msg: Msg) -> list[Msg]:
        if msg.get_type() == "MISSION_COUNT":
            return [M.MAVLink_mission_request_int_message(255, 190, msg.count + 7, 0)]
        return []

    async def main() -> None:
        async with bad_vehicle(script, ack_s=0.4) as (vehicle, fake):
            message = await expect_error(lambda: vehicle.upload_mission(mission(3)), 5.0,
                                         TimedOutError)
            assert message == ("vehicle 1: mission upload failed: timed out waiting for "
                               "MISSION_REQUEST after 5 retries"), message
            assert not fake.of_kind("MISSION_ITEM_INT")  # nothing was invented for seq 10
            assert len(fake.of_kind("MISSION_COUNT")) == 6
    run_virtual(main)


def test_an_upload_acked_for_another_mission_type_is_not_done() -> None:
    # Items requested correctly, but the final ACCEPTED is for the fence: the mission upload
    # has not been confirmed, and the station must not say it was.
    def script(v: FakeVehicle, msg: Msg) -> list[Msg]:
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            v.state["count"] = msg.count
            return [M.MAVLink_mission_request_int_message(255, 190, 0, 0)]
        if kind == "MISSION_ITEM_INT":
            if msg.seq + 1 < v.state["count"]:
                return [M.MAVLink_mission_request_int_message(255, 190, msg.seq + 1, 0)]
            return [M.MAVLink_mission_ack_message(255, 190, M.MAV_MISSION_ACCEPTED, FENCE)]
        return []

    async def main() -> None:
        async with bad_vehicle(script, ack_s=0.4) as (vehicle, _):
            message = await expect_error(lambda: vehicle.upload_mission(mission(3)), 5.0,
                                         TimedOutError)
            assert message == ("vehicle 1: mission upload failed: timed out waiting for "
                               "MISSION_ACK after 5 retries"), message
    run_virtual(main)


def test_an_upload_refused_mid_transfer_says_why_at_once() -> None:
    def script(v: FakeVehicle, msg: Msg) -> list[Msg]:
        if msg.get_type() == "MISSION_COUNT":
            return [M.MAVLink_mission_request_int_message(255, 190, 0, 0)]
        if msg.get_type() == "MISSION_ITEM_INT":
            return [M.MAVLink_mission_ack_message(255, 190, M.MAV_MISSION_NO_SPACE, 0)]
        return []

    async def main() -> None:
        async with bad_vehicle(script) as (vehicle, _):
            message = await expect_error(lambda: vehicle.upload_mission(mission(3)), 2.0,
                                         RefusedError)
            assert message == ("vehicle 1: mission upload failed: vehicle refused the upload: "
                               "MAV_MISSION_NO_SPACE"), message
    run_virtual(main)


def test_a_set_current_answered_with_another_item_times_out_cleanly() -> None:
    def script(v: FakeVehicle, msg: Msg) -> list[Msg]:
        if msg.get_type() == "MISSION_SET_CURRENT":
            return [M.MAVLink_mission_current_message(msg.seq + 1, 9, 0, 0)]
        return []

    async def main() -> None:
        async with bad_vehicle(script, ack_s=0.4) as (vehicle, _):
            message = await expect_error(lambda: vehicle.set_current(2), 5.0, TimedOutError)
            assert message == ("vehicle 1: mission set current failed: timed out waiting for "
                               "MISSION_CURRENT after 5 retries"), message
    run_virtual(main)


# -- commands -------------------------------------------------------------------------------


def test_command_acks_for_another_command_do_not_answer_ours() -> None:
    # Every COMMAND_LONG is answered ACCEPTED, but for MAV_CMD_DO_SET_MODE.
    def script(v: FakeVehicle, msg: Msg) -> list[Msg]:
        if msg.get_type() == "COMMAND_LONG":
            return [M.MAVLink_command_ack_message(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_ACCEPTED,
                                                  0, 0, 255, 190)]
        return []

    async def main() -> None:
        async with bad_vehicle(script) as (vehicle, fake):
            message = await expect_error(vehicle.arm, 10.0, TimedOutError)
            assert message.startswith("MAV_CMD_COMPONENT_ARM_DISARM: no COMMAND_ACK after 4 "
                                      "attempts over "), message
            sent = fake.of_kind("COMMAND_LONG")
            assert [m.confirmation for m in sent] == [0, 1, 2, 3]
            assert vehicle.commands.ignored_acks == 4
    run_virtual(main)


def test_a_command_ack_for_another_ground_station_is_not_ours() -> None:
    def script(v: FakeVehicle, msg: Msg) -> list[Msg]:
        if msg.get_type() == "COMMAND_LONG":
            return [M.MAVLink_command_ack_message(msg.command, M.MAV_RESULT_ACCEPTED, 0, 0,
                                                  254, 190)]
        return []

    async def main() -> None:
        async with bad_vehicle(script) as (vehicle, _):
            message = await expect_error(
                lambda: vehicle.command(M.MAV_CMD_DO_SET_HOME, (1,)), 10.0, TimedOutError)
            assert message.startswith("MAV_CMD_DO_SET_HOME: no COMMAND_ACK after 4 attempts"), \
                message
    run_virtual(main)


def test_an_upload_the_vehicle_gave_up_on_is_started_again() -> None:
    # The vehicle cancels the first transfer (as it does when it times out waiting for an
    # item on a lossy link); the ground station starts the upload over and it completes.
    def script(v: FakeVehicle, msg: Msg) -> list[Msg]:
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            v.state["counts"] = v.state.get("counts", 0) + 1
            v.state["n"] = msg.count
            if v.state["counts"] == 1:
                return [M.MAVLink_mission_ack_message(255, 190, M.MAV_MISSION_OPERATION_CANCELLED,
                                                      0)]
            return [M.MAVLink_mission_request_int_message(255, 190, 0, 0)]
        if kind == "MISSION_ITEM_INT" and v.state.get("counts", 0) >= 2:
            if msg.seq == v.state["n"] - 1:
                return [M.MAVLink_mission_ack_message(255, 190, M.MAV_MISSION_ACCEPTED, 0)]
            return [M.MAVLink_mission_request_int_message(255, 190, msg.seq + 1, 0)]
        return []

    async def main() -> int:
        async with bad_vehicle(script) as (vehicle, fake):
            vehicle.upload_attempts = 3
            await asyncio.wait_for(vehicle.upload_mission(mission(4), verify=False), 10.0)
            return len(fake.of_kind("MISSION_COUNT"))
    assert run_virtual(main) == 2
