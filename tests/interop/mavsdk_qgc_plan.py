"""MAVSDK-Python 4.x imports a QGroundControl .plan (mission, geofence and rally points),
uploads all three, flies the mission to the end and sees it finished. Run by
tests/test_sitl_mission_commands.py as its own process:

    python tests/interop/mavsdk_qgc_plan.py udpin://127.0.0.1:PORT PLAN

Prints one line per step; exits 0 when every step succeeded.
"""

from __future__ import annotations

import sys

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk_client import autopilot, first, run_script, until


async def run(url: str, plan: str) -> None:
    async with autopilot(url) as system:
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
    return run_script(run(sys.argv[1], sys.argv[2]))


if __name__ == "__main__":
    sys.exit(main())
