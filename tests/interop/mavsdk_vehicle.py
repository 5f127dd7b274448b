"""MAVSDK-Python 4.x as a vehicle nobody here wrote: an autopilot component (system 1,
component 1, heartbeats from MAVSDK itself) whose parameters are MAVSDK's param_server and
whose mission is MAVSDK's mission_raw_server. Run by tests/test_gcs_mavsdk_server.py as its own
process (MAVSDK owns threads and an event loop):

    python tests/interop/mavsdk_vehicle.py udpout://127.0.0.1:PORT

Prints one JSON object per line on stdout: ``{"ready": ...}`` once the parameters are provided,
``{"mission": [...]}`` for every mission MAVSDK reports as uploaded (its items, field by
field), ``{"clear": type}`` for every MISSION_CLEAR_ALL. Runs until stdin closes.
"""

from __future__ import annotations

import asyncio
import json
import sys
from typing import Any

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.mission_raw_server import MissionRawServerAsync
from mavsdk.asyncio.plugins.param_server import ParamServerAsync

INT_PARAMS = {"SYSID_THISMAV": 1, "AMPH_DIVE_MAX": 3, "WPNAV_RADIUS": 200, "RTL_ALT": 1500,
              "BATT_CAPACITY": 5200, "FS_GCS_ENABLE": 1}
FLOAT_PARAMS = {"WPNAV_SPEED": 5.5, "AMPH_SUB_DEPTH": -1.5, "BATT_LOW_VOLT": 14.2,
                "ANGLE_MAX_DEG": 30.0, "PILOT_SPEED_UP": 2.5}


def say(**kw: Any) -> None:
    print(json.dumps(kw), flush=True)


def item_fields(item: Any) -> dict[str, Any]:
    names = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2",
             "param3", "param4", "x", "y", "z", "mission_type")
    out = {}
    for n in names:
        v = getattr(item, n)
        out[n] = None if isinstance(v, float) and v != v else v  # NaN is not JSON
    return out


async def watch_missions(server: MissionRawServerAsync) -> None:
    async for result, plan in server.subscribe_incoming_mission():
        say(mission=[item_fields(i) for i in plan.mission_items], result=str(result))


async def watch_clear(server: MissionRawServerAsync) -> None:
    async for mission_type in server.subscribe_clear_all():
        say(clear=mission_type)


async def main(url: str) -> None:
    config = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(url)
        component = await mavsdk.server_component()
        params = ParamServerAsync(component)
        for name, value in INT_PARAMS.items():
            await params.provide_param_int(name, value)
        for name, fvalue in FLOAT_PARAMS.items():
            await params.provide_param_float(name, fvalue)
        missions = MissionRawServerAsync(component)
        tasks = [asyncio.create_task(watch_missions(missions)),
                 asyncio.create_task(watch_clear(missions))]
        say(ready=True, ints=INT_PARAMS, floats=FLOAT_PARAMS)
        loop = asyncio.get_running_loop()
        await loop.run_in_executor(None, sys.stdin.read)  # until the test closes our stdin
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)


if __name__ == "__main__":
    asyncio.run(main(sys.argv[1]))
