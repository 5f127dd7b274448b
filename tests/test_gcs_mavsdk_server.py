"""The ground station against a vehicle nobody here wrote: MAVSDK-Python 4.x's server plugins
(``tests/interop/mavsdk_vehicle.py``: an AUTOPILOT component whose parameters are param_server's
and whose mission is mission_raw_server's) in its own process, over real UDP.

What MAVSDK 4.1's servers do, as found here:

- Heartbeat: MAVSDK sends it itself for the autopilot component (system 1, component 1),
  MAV_TYPE_GENERIC / MAV_AUTOPILOT_GENERIC; the station discovers the vehicle by it.
- mission_raw_server: accepts uploads (MISSION_COUNT, item requests, MISSION_ACK ACCEPTED) and
  reports each whole mission to its subscriber; answers downloads (MISSION_REQUEST_LIST and
  MISSION_REQUEST_INT) with the mission it holds; answers MISSION_SET_CURRENT with
  MISSION_CURRENT and MISSION_CLEAR_ALL with an ACK (and a clear_all event).
- param_server: answers PARAM_REQUEST_LIST with every parameter and PARAM_REQUEST_READ by
  name. Float parameters come through exactly. Integer parameters are sent byte-wise (the
  int32's bits in ``param_value``, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE, as PX4 does),
  where ArduPilot casts them (read C-cast, the integer 1 would be 1.4e-45). The ground station
  decodes byte-wise for PX4 and generic autopilots (MAVSDK's heartbeat says GENERIC), so the
  integers come out as provided, and a set of an integer is sent and verified byte-wise.
"""

from __future__ import annotations

import asyncio
import json
import math
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from queue import Empty, Queue
from typing import Any

import pytest

from firmware_sim.testing import free_udp_port
from gcs.station import GroundStation
from gcs.vehicle import Vehicle
from protocols.base import mavlink
from protocols.mission import MissionItem

M = mavlink
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
SCRIPT = Path(__file__).parent / "interop" / "mavsdk_vehicle.py"


class MavsdkVehicle:
    """The script as a subprocess; its JSON lines arrive on ``lines``."""

    def __init__(self, port: int) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, str(SCRIPT), f"udpout://127.0.0.1:{port}"], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: Queue[dict[str, Any]] = Queue()
        self.stderr: list[str] = []
        self._readers = [threading.Thread(target=self._read, daemon=True),
                         threading.Thread(target=self._read_err, daemon=True)]
        for reader in self._readers:
            reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.startswith("{"):
                self.lines.put(json.loads(line))

    def _read_err(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr.append(line.rstrip())

    def next(self, key: str, timeout_s: float) -> dict[str, Any]:
        while True:
            try:
                line = self.lines.get(timeout=timeout_s)
            except Empty:
                raise AssertionError(f"MAVSDK vehicle said no {key!r} within {timeout_s} s: "
                                     + " | ".join(self.stderr[-10:])) from None
            if key in line:
                return line

    def stop(self) -> int:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        try:
            code = self.proc.wait(15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait(5)
        for reader in self._readers:
            reader.join(5)
        for stream in (self.proc.stdout, self.proc.stderr):
            if stream is not None:
                stream.close()
        return code


@pytest.fixture
def mavsdk_vehicle() -> Iterator[tuple[MavsdkVehicle, int, dict[str, Any]]]:
    port = free_udp_port()
    vehicle = MavsdkVehicle(port)
    try:
        ready = vehicle.next("ready", 30.0)
        yield vehicle, port, ready
    finally:
        code = vehicle.stop()
    assert code == 0, vehicle.stderr[-10:]


async def connect(gs: GroundStation) -> Vehicle:
    vehicle = await gs.wait_vehicle(1, timeout_s=15.0)
    assert vehicle.state is not None
    return vehicle


def plan(n: int) -> list[MissionItem]:
    items = [MissionItem(0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, x=473977419, y=85455938),
             MissionItem(1, REL, M.MAV_CMD_NAV_TAKEOFF, param4=math.nan, z=5.0)]
    items += [MissionItem(i, REL, M.MAV_CMD_NAV_WAYPOINT, param1=i % 3, param2=1.5,
                          param4=math.nan, x=473977419 + 97 * i, y=85455938 - 31 * i,
                          z=8.0 - 0.75 * i) for i in range(2, n - 1)]
    items.append(MissionItem(n - 1, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_JUMP, param1=2,
                             param2=1))
    return items


def as_reported(item: MissionItem) -> dict[str, Any]:
    """An item as the MAVSDK script prints what mission_raw_server received (NaN as None)."""
    out: dict[str, Any] = {}
    for name in MissionItem.__dataclass_fields__:
        v = getattr(item, name)
        out[name] = None if isinstance(v, float) and math.isnan(v) else v
    return out


def test_mission_upload_download_set_current_and_clear_against_mavsdk(mavsdk_vehicle) -> None:
    proc, port, _ = mavsdk_vehicle
    items = plan(30)

    async def main() -> list[MissionItem]:
        async with GroundStation({"wired": f"udpin:127.0.0.1:{port}"}) as gs:
            vehicle = await connect(gs)
            # Verified: the station downloads it back from MAVSDK and compares.
            await asyncio.wait_for(vehicle.upload_mission(items, verify=True), 30.0)
            got = await asyncio.wait_for(vehicle.download_mission(), 20.0)
            await asyncio.wait_for(vehicle.set_current(3), 10.0)
            await asyncio.wait_for(vehicle.clear_mission(), 10.0)
            after = await asyncio.wait_for(vehicle.download_mission(), 20.0)
            assert after == []
            return got

    got = asyncio.run(main())
    assert got == items
    # And MAVSDK's own subscriber saw exactly the items we sent.
    reported = proc.next("mission", 10.0)
    assert reported["mission"] == [as_reported(i) for i in items]
    assert proc.next("clear", 10.0)["clear"] == 0  # MAV_MISSION_TYPE_MISSION


def test_parameters_from_mavsdk_param_server(mavsdk_vehicle) -> None:
    _, port, ready = mavsdk_vehicle
    ints: dict[str, int] = ready["ints"]
    floats: dict[str, float] = ready["floats"]

    async def main() -> tuple[dict[str, float], float, float]:
        async with GroundStation({"wired": f"udpin:127.0.0.1:{port}"}) as gs:
            vehicle = await connect(gs)
            every = await asyncio.wait_for(vehicle.fetch_params(), 20.0)
            speed = await asyncio.wait_for(vehicle.read_param("WPNAV_SPEED"), 10.0)
            radius = await asyncio.wait_for(vehicle.read_param("WPNAV_RADIUS"), 10.0)
            return every, speed, radius

    every, speed, radius = asyncio.run(main())
    assert set(every) == set(ints) | set(floats)
    for name, value in floats.items():
        assert every[name] == pytest.approx(value, rel=1e-7), name
    assert speed == floats["WPNAV_SPEED"]
    # Integers arrive byte-wise and are decoded so: the values MAVSDK was given.
    for name, value in ints.items():
        assert every[name] == value, (name, every[name])
    assert radius == ints["WPNAV_RADIUS"]
