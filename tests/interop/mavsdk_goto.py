"""MAVSDK-Python 4.x flies a goto in AMSL: connect, arm, take off to 3 m, then
``goto_location(lat, lon, home AMSL + 6, 0)`` (MAVSDK sends DO_REPOSITION as COMMAND_INT in
MAV_FRAME_GLOBAL), and report the height above home it settles at. Run by
tests/test_guided_mavsdk.py as its own process (MAVSDK owns threads and an event loop):

    python tests/interop/mavsdk_goto.py udpin://127.0.0.1:PORT

Prints one line per step, the last ``settled <relative altitude m> <AMSL m> <home AMSL m>
<highest relative altitude on the way m>``; exits 0 when every step succeeded.
"""

from __future__ import annotations

import asyncio
import sys

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk_client import autopilot, first, run_script

M_PER_DEG = 111_111.0
ABOVE_HOME_M = 6.0




async def fly(url: str) -> None:
    async with autopilot(url) as system:
        print("connected", flush=True)
        action, telemetry = ActionAsync(system), TelemetryAsync(system)
        await first(telemetry.subscribe_health(), lambda h: h.is_global_position_ok, 60)
        home = await first(telemetry.subscribe_home(), lambda h: h.latitude_deg != 0, 30)
        await action.set_takeoff_altitude(3.0)
        await action.arm()
        await action.takeoff()
        await first(telemetry.subscribe_position(), lambda p: p.relative_altitude_m > 2.5, 60)
        print("took off", flush=True)
        lat = home.latitude_deg + 4.0 / M_PER_DEG
        await action.goto_location(lat, home.longitude_deg,
                                   home.absolute_altitude_m + ABOVE_HOME_M, 0.0)
        highest = 0.0

        def there(p) -> bool:
            nonlocal highest
            highest = max(highest, p.relative_altitude_m)
            return abs(p.latitude_deg - lat) * M_PER_DEG < 1.0 and \
                abs(p.relative_altitude_m - ABOVE_HOME_M) < 0.5

        await first(telemetry.subscribe_position(), there, 60)
        print("reached the point", flush=True)
        await asyncio.sleep(1.0)  # a few seconds of the vehicle's time at 10x: settled
        pos = await first(telemetry.subscribe_position(), lambda p: True, 10)
        print(f"settled {pos.relative_altitude_m:.2f} {pos.absolute_altitude_m:.2f} "
              f"{home.absolute_altitude_m:.2f} {highest:.2f}", flush=True)


def main() -> int:
    return run_script(fly(sys.argv[1]))


if __name__ == "__main__":
    sys.exit(main())
