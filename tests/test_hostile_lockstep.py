"""A mission flown through a flood of hostile MAVLink on all three ports, in lockstep (seeded:
the same flood and the same flight every run). The flood is frames the vehicle must refuse or
ignore (``protocols.hostile``), most of them broken on the way, from nine senders, the ground
station's own address among them. The plan must fly to its end, and afterwards the vehicle
must still answer parameters, commands and missions, all while the flood goes on."""

from __future__ import annotations

import asyncio
import random

import pytest

import missions
from gcs import lockstep
from gcs.sequencer import fly
from gcs.vehicle import same_mission
from protocols.base import mavlink
from protocols.hostile import mutate, refusable_frames

M = mavlink
RATE_PER_PORT = 1000  # datagrams per simulated second on each of the three ports
LINKS = ("2g4", "40m", "wired")


async def _flood(ls: lockstep.Lockstep, rng: random.Random, sysid: int, sent: list[int]
                 ) -> None:
    pool = refusable_frames(rng, sysid=sysid, sender=(250, 191))  # not the GCS (255, 190)
    senders = [("127.0.0.1", 40_000 + k) for k in range(8)] + [ls.GROUND_ADDRESS]
    per_tick = RATE_PER_PORT // 100
    while True:
        for link in LINKS:
            for _ in range(per_tick):
                frame = rng.choice(pool)
                data = frame if rng.random() < 0.2 else mutate(frame, rng)
                ls.inject(link, data, rng.choice(senders))
                sent[0] += 1
        await asyncio.sleep(0.01)


@pytest.mark.timeout(180)
def test_the_smoke_plan_flies_through_a_flood_and_the_vehicle_still_answers():
    plan = missions.load_ready("smoke")
    config = lockstep.config_for_plan(plan, seed=4)
    log: list[str] = []

    async def main(ls: lockstep.Lockstep):
        sent = [0]
        flood = asyncio.create_task(_flood(ls, random.Random(2026), config.sysid, sent))
        try:
            summary = await fly(ls.station, plan, sysid=config.sysid)
            assert summary.ok, summary.lines()
            vehicle = await ls.station.wait_vehicle(config.sysid)
            params = await vehicle.fetch_params()
            assert len(params) == len(ls.sitl.param_table.as_dict())
            assert await vehicle.set_param("RTL_ALT", 800.0) == 800.0
            ack = await vehicle.command(M.MAV_CMD_REQUEST_MESSAGE,
                                        [M.MAVLINK_MSG_ID_AUTOPILOT_VERSION])
            assert ack.result == M.MAV_RESULT_ACCEPTED
            last = missions.to_missions(plan)[-1].items
            assert same_mission(await vehicle.download_mission(), last)
            await vehicle.upload_mission(missions.to_missions(plan)[0].items)
        finally:
            flood.cancel()
        return sent[0]

    sent = lockstep.run(main, config, links=LINKS, vehicle_log=log.append)
    assert sent > 50_000
    assert not [ln for ln in log if "internal error" in ln or "Traceback" in ln], log[-20:]
