"""The real ground station against the simulated vehicle over a lossy radio, in lockstep.

The ground station holds only the 2g4 link; on the vehicle's 2g4 channel sit
``link_models.faults`` in both directions: a ``degrade`` of 0, 10 or 30 % independent loss per
datagram, a ``duplicate`` of 10 % of the datagrams and a ``reorder`` holding 10 % back by
60 ms; the air rate is raised to 20 Mb/s so that the radio's own bit rate and buffer do not
add losses of their own (the vehicle sits at home, next to the ground antenna, where the
band's modelled loss is negligible). In lockstep the whole exchange runs on simulated time,
so the protocols' timeouts are waited out at no cost and every run is the same.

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

import math

import pytest

from firmware_sim.sitl.vehicle import SitlConfig
from gcs import lockstep
from gcs.errors import GcsError
from gcs.vehicle import Vehicle, same_mission
from link_models.faults import make_fault
from protocols.base import mavlink
from protocols.command import CommandTimeoutError
from protocols.mission import MissionItem, MissionTimeouts

M = mavlink
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
PATIENT = MissionTimeouts(retries=12)


def lossy(ls: lockstep.Lockstep, loss: float) -> None:
    """The faults on the 2g4 channel, both ways (see the module docstring)."""
    faults = [make_fault("bandwidth", bit_rate_bps=20e6), make_fault("duplicate", probability=0.1),
              make_fault("reorder", probability=0.1, delay_s=0.06)]
    if loss > 0:
        faults.append(make_fault("degrade", loss_probability=loss))
    ls.faults.inject("2g4", *faults)


async def connect(ls: lockstep.Lockstep, loss: float) -> Vehicle:
    vehicle = await ls.station.wait_vehicle(1, timeout_s=20.0)
    lossy(ls, loss)
    return vehicle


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
def test_verified_upload_and_download_are_exact_at_each_loss(loss: float, n: int) -> None:
    items = plan(n, salt=int(loss * 10))

    async def main(ls: lockstep.Lockstep) -> list[MissionItem]:
        vehicle = await connect(ls, loss)
        if loss > 0:
            vehicle.mission.timeouts = PATIENT
        await vehicle.upload_mission(items, verify=True)
        got = await vehicle.download_mission()
        channel = ls.sitl.channels["2g4"]
        # The faults really acted on this traffic, and only they did.
        for s in channel.stats("up"), channel.stats("down"):
            assert s.duplicated > 0 and s.reordered > 0 and s.dropped_queue == 0, s
            if loss > 0:
                assert abs(s.lost_fault / s.offered - loss) < 0.1, s
        return got

    got = lockstep.run(main, SitlConfig(seed=7 + int(loss * 100)), links=("2g4",),
                       max_sim_s=600.0)
    assert got == items  # MissionItem equality: every field, NaN == NaN
    assert same_mission(got, items)


def test_commands_over_the_30_percent_link_are_retried_and_accepted() -> None:
    async def main(ls: lockstep.Lockstep) -> list:
        vehicle = await connect(ls, 0.3)
        return [await vehicle.command(M.MAV_CMD_REQUEST_MESSAGE,
                                      (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,), check=False)
                for _ in range(16)]

    results = lockstep.run(main, SitlConfig(seed=31), links=("2g4",), max_sim_s=600.0)
    ok = [r for r in results if r.ok]
    assert any(r.attempts > 1 for r in ok), [(r.result_name, r.attempts) for r in results]
    assert len(ok) >= len(results) // 2
    for r in results:
        assert 1 <= r.attempts <= 4
        if not r.ok:  # out of attempts: a clear timeout, never a wrong verdict
            assert isinstance(r.reason, CommandTimeoutError), r
            assert r.error is not None and r.error.startswith(
                "MAV_CMD_REQUEST_MESSAGE: no COMMAND_ACK after 4 attempts"), r.error


def test_parameter_fetch_over_the_30_percent_link_gets_every_parameter() -> None:
    async def fetch(ls: lockstep.Lockstep, loss: float | None) -> dict[str, float]:
        if loss is None:  # the reference: the wired link, no channel
            vehicle = await ls.station.wait_vehicle(1)
        else:
            vehicle = await connect(ls, loss)
        try:
            values = await vehicle.fetch_params()
        except GcsError as exc:
            pytest.fail(f"fetch failed: {exc}")
        if loss is not None:
            assert ls.sitl.channels["2g4"].stats("down").lost > 0
        return values

    wired = lockstep.run(lambda ls: fetch(ls, None), SitlConfig(seed=5), links=("wired",))
    assert len(wired) > 20
    lossy_values = lockstep.run(lambda ls: fetch(ls, 0.3), SitlConfig(seed=5), links=("2g4",),
                                max_sim_s=600.0)
    assert len(lossy_values) == len(wired)
    assert lossy_values == wired
