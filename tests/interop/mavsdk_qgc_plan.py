"""MAVSDK-Python 4.x imports a QGroundControl .plan (mission, geofence and rally points),
uploads all three, flies the mission to the end and sees it finished. Run by
tests/test_sitl_mission_commands.py as its own process:

    python tests/interop/mavsdk_qgc_plan.py udpin://127.0.0.1:PORT PLAN

Prints one line per step; exits 0 when every step succeeded.
"""

from __future__ import annotations

import asyncio
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync


async def first(gen, cond, timeout: float):
    async def scan():
        async for value in gen:
            if cond(value):
                return value
        return None
    return await asyncio.wait_for(scan(), timeout)


async def until(check, timeout: float, what: str) -> None:
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while not await check():
        if loop.time() > deadline:
            raise TimeoutError(f"never {what}")
        await asyncio.sleep(0.2)


async def run(url: str, plan: str) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(30.0)
        if system is None:
            raise RuntimeError("no autopilot within 30 s")
        action, missions, telemetry = ActionAsync(system), MissionRawAsync(system), \
            TelemetryAsync(system)
        data = await missions.import_qgroundcontrol_mission(plan)
        print(f"imported {len(data.mission_items)} mission items, "
              f"{len(data.geofence_items)} fence items, {len(data.rally_items)} rally points",
              flush=True)
        await first(telemetry.subscribe_health(), lambda h: h.is_armable, 60)
        await missions.upload_mission(data.mission_items)
        await missions.upload_geofence(data.geofence_items)
        await missions.upload_rally_points(data.rally_items)
        print("uploaded", flush=True)
        await action.arm()
        await missions.start_mission()
        await first(telemetry.subscribe_in_air(), lambda flying: flying, 60)
        await until(missions.is_mission_finished, 180, "saw the mission finished")
        await first(telemetry.subscribe_in_air(), lambda flying: not flying, 120)
        print("mission finished", flush=True)


def main() -> int:
    try:
        asyncio.run(run(sys.argv[1], sys.argv[2]))
    except Exception as exc:  # report the step that failed, as a script does
        print(f"failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
