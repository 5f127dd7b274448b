"""The GCS failsafe in a sped-up SITL (docs/time.md): each ground station may be silent for
FS_GCS_TIMEOUT of its own heartbeat periods, or FS_GCS_TIMEOUT simulated seconds if longer;
the vehicle's mission upload timers (re-request, give-up) stretch by the same factor for the
uploader."""

from __future__ import annotations

import asyncio

import pytest

from firmware_sim.autopilot.failsafe import GcsMonitor
from firmware_sim.sitl.vehicle import SitlConfig
from gcs import lockstep
from protocols.base import mavlink
from protocols.mission import ARDUPILOT_GIVE_UP_S, ARDUPILOT_REREQUEST_S, MissionItem
from protocols.modes import Mode

M = mavlink
FS = 5.0  # FS_GCS_TIMEOUT's default
WALL_CLIENT = ("wired", 245, 190)  # MAVSDK's ids, beating at 1 Hz of wall time
OURS = ("2g4", 255, 190)


def beat(m: GcsMonitor, source: tuple[str, int, int], times: range | list[float]) -> None:
    for t in times:
        m.heartbeat(source[0], float(t), source[1], source[2])


def test_a_client_on_wall_time_at_10x_is_lost_after_five_of_its_periods() -> None:
    m = GcsMonitor(scale_by_period=True, assumed_period_s=10.0)
    beat(m, WALL_CLIENT, range(0, 41, 10))
    assert m.period_s(WALL_CLIENT) == 10.0 and m.time_scale(WALL_CLIENT) == 10.0
    assert not m.lost(40.0 + 49.9, FS) and m.lost(40.0 + 50.0, FS)
    # A lost heartbeat lengthens one interval, not the period: still 50 s.
    beat(m, WALL_CLIENT, [60.0, 70.0])
    assert m.period_s(WALL_CLIENT) == 10.0 and not m.lost(119.9, FS) and m.lost(120.0, FS)


def test_a_client_on_simulated_time_keeps_fs_gcs_timeout_and_real_time_is_ardupilot() -> None:
    sped = GcsMonitor(scale_by_period=True, assumed_period_s=10.0)
    beat(sped, OURS, range(0, 11))
    assert sped.time_scale(OURS) == 1.0
    assert not sped.lost(14.9, FS) and sped.lost(15.0, FS)
    real = GcsMonitor()  # --speedup 1: FS_GCS_TIMEOUT whatever the client's period
    beat(real, WALL_CLIENT, range(0, 41, 10))
    assert real.time_scale(WALL_CLIENT) == 1.0 and real.lost(45.0, FS)


def test_every_ground_station_must_be_silent_past_its_own_limit() -> None:
    m = GcsMonitor(scale_by_period=True, assumed_period_s=10.0)
    assert not m.lost(1000.0, FS)  # never heard: never lost
    beat(m, WALL_CLIENT, [0.0])  # one heartbeat: the speedup is assumed as its period
    assert not m.lost(49.0, FS) and m.lost(50.0, FS)
    beat(m, OURS, range(0, 31))
    assert not m.lost(34.0, FS)  # ours is still within 5 s, the other long past its limit
    assert m.lost(50.0, FS)  # both past


def test_in_lockstep_a_slow_beating_station_flies_on_and_is_lost_when_it_stops() -> None:
    # A ground station beating every 10 simulated seconds (what a 1 Hz client is at 10x):
    # no failsafe in a minute of hover, its upload timers stretched, and RTL once it stops.
    async def main(ls: lockstep.Lockstep) -> dict[str, float]:
        gs = ls.station
        v = await gs.wait_vehicle()
        await v.wait_for(lambda s: (s.gps_fix or 0) >= 3, 60.0, "a fix")
        await gs.sleep(25.0)  # three heartbeats: the period is measured
        await v.set_mode("GUIDED")
        for _ in range(30):  # TEMPORARILY_REJECTED while the estimator settles
            armed = await v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0), check=False)
            if armed.result != M.MAV_RESULT_TEMPORARILY_REJECTED:
                break
            await gs.sleep(1.0)
        assert armed.ok, armed.error
        await v.takeoff(5.0)
        await v.wait_for(lambda s: (s.relative_alt_m or 0.0) > 4.0, 60.0, "5 m up")
        await gs.sleep(60.0)
        seen = {"mode_after_hover": float(v.state.mode or -1)}
        items = [MissionItem(i, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                             x=517463000 - 100 * i, y=-12585000, z=5.0) for i in range(3)]
        await v.upload_mission(items)
        seen["give_up_s"] = ls.sitl.mission.give_up_s
        seen["rerequest_s"] = ls.sitl.mission.rerequest_s
        await gs.close()  # it falls silent
        silent_at = ls.time_s
        while ls.sitl.autopilot.mode != Mode.RTL and ls.time_s < silent_at + 200.0:
            await asyncio.sleep(0.5)  # the loop's clock: simulated seconds
        seen["rtl_after_s"] = ls.time_s - silent_at
        return seen

    config = SitlConfig(seed=3, vehicle_params={"lipo_capacity_mah": "5000"})
    seen = lockstep.run(main, config, links=("2g4", "wired"), heartbeat_interval_s=10.0)
    assert seen["mode_after_hover"] == float(Mode.GUIDED)
    # Its heartbeats come every 10 s, on the station's 50 ms tick.
    assert seen["give_up_s"] == pytest.approx(ARDUPILOT_GIVE_UP_S * 10.0, rel=0.01)
    assert seen["rerequest_s"] == pytest.approx(ARDUPILOT_REREQUEST_S * 10.0, rel=0.01)
    # Its last heartbeat came at most a period before it stopped: lost 40-50 s later.
    assert 40.0 <= seen["rtl_after_s"] <= 51.0, seen
