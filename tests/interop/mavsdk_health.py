"""MAVSDK-Python 4.x against the SITL, the calls that depend on ArduPilot's status reporting:
``health.is_armable``, a mission flown to the end (``is_mission_finished()``), ``arm()`` after
a landing (MAVSDK switches to BRAKE first), ``hold()`` pausing a mission in flight (BRAKE) and
``arm()`` after an RTL. Run by tests/test_sitl_health.py as its own process:

    python tests/interop/mavsdk_health.py udpin://127.0.0.1:PORT

Prints one line per step; exits 0 when every step succeeded.
"""

from __future__ import annotations

import asyncio
import math
import sys

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.mission_raw import MissionItem
from mavsdk.plugins.telemetry import FlightMode
from mavsdk_client import autopilot, first, run_script, until

NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND = 16, 22, 21
FRAME_REL_ALT_INT = 6
M_PER_DEG = 111_111.0






def mission(home, south_m: float) -> list[MissionItem]:
    """Home, take off to 3 m, a waypoint ``south_m`` south (over land: the river is north),
    land there."""
    rows = [(NAV_WAYPOINT, 0, 0), (NAV_TAKEOFF, 0, 3), (NAV_WAYPOINT, -south_m, 3),
            (NAV_LAND, -south_m, 0)]
    return [MissionItem(seq, FRAME_REL_ALT_INT, cmd, 1 if seq == 0 else 0, 1, 0.0,
                        1.0 if cmd == NAV_WAYPOINT else 0.0, 0.0, float("nan"),
                        round((home.latitude_deg + n / M_PER_DEG) * 1e7),
                        round(home.longitude_deg * 1e7), float(alt), 0)
            for seq, (cmd, n, alt) in enumerate(rows)]


def horizontal_speed(v) -> float:
    return math.hypot(v.north_m_s, v.east_m_s)


async def landed_and_disarmed(telemetry: TelemetryAsync) -> None:
    await first(telemetry.subscribe_in_air(), lambda flying: not flying, 120)
    await first(telemetry.subscribe_armed(), lambda armed: not armed, 60)


async def run(url: str) -> None:
    async with autopilot(url) as system:
        action, missions, telemetry = ActionAsync(system), MissionRawAsync(system), \
            TelemetryAsync(system)
        home = await first(telemetry.subscribe_position(), lambda p: p.latitude_deg != 0, 30)
        await first(telemetry.subscribe_health(), lambda h: h.is_armable, 60)
        print("armable", flush=True)

        await missions.upload_mission(mission(home, 4.0))
        await action.arm()
        await missions.start_mission()
        await first(telemetry.subscribe_in_air(), lambda flying: flying, 60)
        await until(missions.is_mission_finished, 120, "saw the mission finished")
        await landed_and_disarmed(telemetry)
        print("mission finished", flush=True)

        await missions.upload_mission(mission(home, 40.0))  # a long leg, to pause on
        await action.arm()  # in AUTO, which cannot arm: MAVSDK switches to BRAKE first
        await first(telemetry.subscribe_armed(), lambda armed: armed, 10)
        print("armed after the landing", flush=True)

        await missions.start_mission()
        await first(telemetry.subscribe_velocity_ned(), lambda v: horizontal_speed(v) > 1.5, 60)
        await action.hold()
        await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 10)
        await first(telemetry.subscribe_velocity_ned(), lambda v: horizontal_speed(v) < 0.2, 30)
        stopped = await first(telemetry.subscribe_position(), lambda p: True, 10)
        await asyncio.sleep(1.0)  # about 10 s of the vehicle's time at 10x
        held = await first(telemetry.subscribe_position(), lambda p: True, 10)
        drift = math.hypot((held.latitude_deg - stopped.latitude_deg) * M_PER_DEG,
                           (held.longitude_deg - stopped.longitude_deg) * M_PER_DEG
                           * math.cos(math.radians(home.latitude_deg)))
        if drift > 1.0 or abs(held.relative_altitude_m - stopped.relative_altitude_m) > 0.5:
            raise RuntimeError(f"hold() did not hold: drifted {drift:.2f} m, from "
                               f"{stopped.relative_altitude_m:.2f} to "
                               f"{held.relative_altitude_m:.2f} m up")
        if (home.latitude_deg - held.latitude_deg) * M_PER_DEG > 35.0:
            raise RuntimeError("hold() did not stop the mission")
        print("held", flush=True)

        await action.return_to_launch()
        await landed_and_disarmed(telemetry)
        await action.arm()  # in RTL, which cannot arm: BRAKE first again
        await first(telemetry.subscribe_armed(), lambda armed: armed, 10)
        await action.disarm()
        print("armed after the RTL", flush=True)


def main() -> int:
    return run_script(run(sys.argv[1]))


if __name__ == "__main__":
    sys.exit(main())
