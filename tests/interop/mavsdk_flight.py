"""MAVSDK-Python 4.x flies the SITL: connect, arm, take off, go to a point, upload a 10-item
mission, start it, follow its progress to the end, land. Run by tests/test_sitl_interop.py as
its own process (MAVSDK owns threads and an event loop):

    python tests/interop/mavsdk_flight.py udpin://127.0.0.1:PORT [hover]

Prints one line per step; exits 0 when every step succeeded. With ``hover`` it stops after the
takeoff, prints "hovering" and waits to be killed (a ground station that dies).
"""

from __future__ import annotations

import asyncio
import math
import sys

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.mission_raw import MissionItem
from mavsdk_client import autopilot, first, run_script

NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND = 16, 22, 21
FRAME_REL_ALT_INT = 6
M_PER_DEG = 111_111.0




async def fly(url: str, hover: bool = False) -> None:
    async with autopilot(url) as system:
        print("connected", flush=True)
        action, mission, telemetry = ActionAsync(system), MissionRawAsync(system), \
            TelemetryAsync(system)
        home = await first(telemetry.subscribe_position(), lambda p: p.latitude_deg != 0, 30)
        await first(telemetry.subscribe_health(), lambda h: h.is_global_position_ok, 60)
        await action.set_takeoff_altitude(5.0)
        await action.arm()
        print("armed", flush=True)
        await action.takeoff()
        await first(telemetry.subscribe_position(), lambda p: p.relative_altitude_m > 4.5, 60)
        print("took off", flush=True)
        if hover:
            print("hovering", flush=True)
            await asyncio.sleep(3600.0)
        lat = home.latitude_deg - 4.0 / M_PER_DEG
        await action.goto_location(lat, home.longitude_deg, home.absolute_altitude_m + 5.0,
                                   0.0)
        await first(telemetry.subscribe_position(),
                    lambda p: abs(p.latitude_deg - lat) * M_PER_DEG < 1.0, 60)
        print("reached the point", flush=True)

        deg_e = 1.0 / (M_PER_DEG * math.cos(math.radians(home.latitude_deg)))
        legs = [(-4, 0, 5), (-6, 3, 5), (-8, 3, 6), (-8, -3, 6), (-6, -3, 5), (-4, 0, 5),
                (-2, 0, 4)]
        rows = [(NAV_WAYPOINT, 0, 0, 0), (NAV_TAKEOFF, 0, 0, 5)]
        rows += [(NAV_WAYPOINT, n, e, alt) for n, e, alt in legs]
        rows.append((NAV_LAND, -1, 0, 0))
        items = [MissionItem(seq, FRAME_REL_ALT_INT, cmd, 1 if seq == 0 else 0, 1, 0.0,
                             1.0 if cmd == NAV_WAYPOINT else 0.0, 0.0, float("nan"),
                             round((home.latitude_deg + n / M_PER_DEG) * 1e7),
                             round((home.longitude_deg + e * deg_e) * 1e7), float(alt), 0)
                 for seq, (cmd, n, e, alt) in enumerate(rows)]
        assert len(items) == 10
        await mission.upload_mission(items)
        print(f"uploaded {len(items)} items", flush=True)
        await mission.start_mission()
        print("started", flush=True)
        await first(mission.subscribe_mission_progress(),
                    lambda m: m.total > 0 and m.current >= m.total - 1, 300)
        await first(telemetry.subscribe_in_air(), lambda flying: not flying, 120)
        print("landed", flush=True)


def main() -> int:
    return run_script(fly(sys.argv[1], hover=sys.argv[2:3] == ["hover"]))


if __name__ == "__main__":
    sys.exit(main())
