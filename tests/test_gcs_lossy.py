"""The real ground station against a real SITL subprocess through a real lossy UDP relay.

Between the SITL's wired port and the ``GroundStation`` sits ``link_models``' relay
(``RelayCore`` + ``UdpRelay``, in a thread of this process) on the 2g4 band's channel, with
``link_models.faults`` on it in both directions: a ``degrade`` of 0, 10 or 30 % independent
loss per datagram, a ``duplicate`` of 10 % of the datagrams and a ``reorder`` holding 10 % back
by 60 ms; the air rate is raised to 20 Mb/s so that the radio's own bit rate and buffer do not
add losses of their own (the vehicle sits at home, next to the ground antenna, where the
band's modelled loss is negligible).

Asserted: a verified upload of 30-40 items and a separate download give back exactly the
uploaded mission at each loss; over the 30 % link commands are retried (``attempts`` > 1) and
still accepted, and the ones that run out of attempts fail with a clear timeout; a full
parameter fetch over the 30 % link returns every parameter a wired fetch returns, with the
same values.

At 10 % and 30 % loss the mission client gets a patient retry budget (12 instead of the
spec's 5; the same as tests/test_protocol_mission.py does): with 5, an exchange that succeeds
49 % of the time (30 % loss each way) gives up on one item with p = 0.51**6 = 1.8 %, so a
40-item download fails about half the time (see the report in the commit).
"""

from __future__ import annotations

import asyncio
import math
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from firmware_sim.testing import SitlProcess, free_udp_port
from gcs.errors import GcsError
from gcs.station import GroundStation
from gcs.vehicle import Vehicle, same_mission
from link_models.faults import Fault
from link_models.relay import RelayCore
from link_models.relay_udp import UdpRelay
from protocols.base import mavlink
from protocols.command import CommandTimeoutError
from protocols.mission import MissionItem, MissionTimeouts

M = mavlink
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
PATIENT = MissionTimeouts(retries=12)
SPEEDUP = 3.0


@pytest.fixture(scope="module")
def sitl(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SitlProcess]:
    with SitlProcess(tmp_path_factory.mktemp("lossy") / "state", speedup=SPEEDUP,
                     zenoh=False) as proc:
        yield proc


@contextmanager
def lossy_relay(sitl: SitlProcess, loss: float, seed: int) -> Iterator[tuple[int, RelayCore]]:
    """The relay, in a thread, from the SITL's wired port to a fresh ground port (returned)."""
    ground_port = free_udp_port()
    core = RelayCore("2g4", seed)
    faults = [Fault("bandwidth", bit_rate_bps=20e6), Fault("duplicate", probability=0.1),
              Fault("reorder", probability=0.1, delay_s=0.06)]
    if loss > 0:
        faults.append(Fault("degrade", loss_probability=loss))
    core.channel.add_faults(faults, now=0.0)
    relay = UdpRelay(core, f"udpin:127.0.0.1:{sitl.ground_port('wired')}",
                     f"udpout:127.0.0.1:{ground_port}")
    thread = threading.Thread(target=relay.run, name="lossy relay", daemon=True)
    thread.start()
    try:
        yield ground_port, core
    finally:
        relay.stop()
        thread.join(5.0)
        relay.close()


async def connect(gs: GroundStation) -> Vehicle:
    return await gs.wait_vehicle(1, timeout_s=20.0)


def plan(n: int, salt: int) -> list[MissionItem]:
    """Home, a takeoff, waypoints (some below the surface, NaN yaw), a loiter, a speed change
    and a jump: what MISSION_ITEM_INT carries, bit for bit."""
    items = [MissionItem(0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, x=473977419,
                         y=85455938, z=0.0),
             MissionItem(1, REL, M.MAV_CMD_NAV_TAKEOFF, param4=math.nan, z=5.0 + salt)]
    for i in range(2, n):
        if i % 9 == 0:
            items.append(MissionItem(i, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED,
                                     param1=1, param2=2.5 + salt, param3=-1))
        elif i % 11 == 0:
            items.append(MissionItem(i, REL, M.MAV_CMD_NAV_LOITER_TIME, param1=3,
                                     x=473977419 + 37 * i, y=85455938 - 11 * i, z=4.0))
        else:
            items.append(MissionItem(i, REL, M.MAV_CMD_NAV_WAYPOINT, param1=i % 4,
                                     param4=math.nan, x=473977419 + 53 * i + salt,
                                     y=85455938 - 29 * i, z=6.0 - 0.5 * i))
    items.append(MissionItem(n, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_JUMP, param1=2, param2=1))
    return items


@pytest.mark.parametrize(("loss", "n"), [(0.0, 40), (0.1, 40), (0.3, 30)])
def test_verified_upload_and_download_are_exact_at_each_loss(sitl: SitlProcess, loss: float,
                                                             n: int) -> None:
    items = plan(n, salt=int(loss * 10))

    async def main() -> list[MissionItem]:
        with lossy_relay(sitl, loss, seed=7 + int(loss * 100)) as (port, core):
            async with GroundStation({"wired": f"udpin:127.0.0.1:{port}"}) as gs:
                vehicle = await connect(gs)
                if loss > 0:
                    vehicle.mission.timeouts = PATIENT
                await asyncio.wait_for(vehicle.upload_mission(items, verify=True), 90.0)
                got = await asyncio.wait_for(vehicle.download_mission(), 30.0)
            stats = core.channel.stats("up"), core.channel.stats("down")
        # The faults really acted on this traffic, and only they did.
        for s in stats:
            assert s.duplicated > 0 and s.reordered > 0 and s.dropped_queue == 0, s
            if loss > 0:
                assert abs(s.lost_fault / s.offered - loss) < 0.1, s
        return got

    got = asyncio.run(main())
    assert got == items  # MissionItem equality: every field, NaN == NaN
    assert same_mission(got, items)


def test_commands_over_the_30_percent_link_are_retried_and_accepted(sitl: SitlProcess) -> None:
    async def main() -> list:
        with lossy_relay(sitl, 0.3, seed=31) as (port, _):
            async with GroundStation({"wired": f"udpin:127.0.0.1:{port}"}) as gs:
                vehicle = await connect(gs)
                results = []
                for _ in range(16):
                    results.append(await asyncio.wait_for(vehicle.command(
                        M.MAV_CMD_REQUEST_MESSAGE, (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,),
                        check=False), 15.0))
                return results

    results = asyncio.run(main())
    ok = [r for r in results if r.ok]
    assert any(r.attempts > 1 for r in ok), [(r.result_name, r.attempts) for r in results]
    assert len(ok) >= len(results) // 2
    for r in results:
        assert 1 <= r.attempts <= 4
        if not r.ok:  # out of attempts: a clear timeout, never a wrong verdict
            assert isinstance(r.reason, CommandTimeoutError), r
            assert r.error is not None and r.error.startswith(
                "MAV_CMD_REQUEST_MESSAGE: no COMMAND_ACK after 4 attempts"), r.error


def test_parameter_fetch_over_the_30_percent_link_gets_every_parameter(sitl: SitlProcess
                                                                       ) -> None:
    async def fetch(port: int) -> dict[str, float]:
        async with GroundStation({"wired": f"udpin:127.0.0.1:{port}"}) as gs:
            vehicle = await connect(gs)
            try:
                return await asyncio.wait_for(vehicle.fetch_params(), 60.0)
            except GcsError as exc:
                pytest.fail(f"fetch on port {port} failed: {exc}")

    # The reference: the SITL's wired port itself, no relay (bound while nothing else is).
    wired = asyncio.run(fetch(sitl.ground_port("wired")))
    assert len(wired) > 20
    with lossy_relay(sitl, 0.3, seed=5) as (port, core):
        lossy = asyncio.run(fetch(port))
        assert core.channel.stats("down").lost > 0
    assert len(lossy) == len(wired)
    assert lossy == wired
