"""The ground station's errors tell a program what happened without reading the message: the
vehicle said no (with its own words), no answer in time, no vehicle heard (``gcs.errors``).
Against the SITL in lockstep; the protocol errors of a misbehaving vehicle are in
test_gcs_bad_vehicle.py."""

from __future__ import annotations

from firmware_sim.sitl.vehicle import SitlConfig
from gcs import lockstep
from gcs.errors import GcsError, NoLinkError, RefusedError, TimedOutError


def test_each_kind_of_failure_is_its_own_class() -> None:
    async def main(ls: lockstep.Lockstep) -> dict[str, BaseException]:
        vehicle = await ls.station.wait_vehicle()
        await ls.station.sleep(3.0)  # the estimator settled: pre-arm answers are final
        caught: dict[str, BaseException] = {}
        try:
            await vehicle.set_mode("AUTO")  # no mission: refused, and the vehicle says why
        except GcsError as exc:
            caught["mode"] = exc
        try:
            await vehicle.wait_for(lambda s: s.armed, 1.0, "the vehicle to arm")
        except GcsError as exc:
            caught["wait"] = exc
        try:
            await ls.station.wait_vehicle(sysid=9, timeout_s=1.0)
        except GcsError as exc:
            caught["heard"] = exc
        return caught

    caught = lockstep.run(main, SitlConfig())
    mode = caught["mode"]
    assert type(mode) is RefusedError, mode
    assert str(mode) == "MAV_CMD_DO_SET_MODE denied: AUTO refused: no mission"
    assert mode.vehicle_says == "AUTO refused: no mission"  # its STATUSTEXT, as ArduPilot's
    wait = caught["wait"]
    assert type(wait) is TimedOutError and isinstance(wait, TimeoutError)
    assert str(wait).startswith("vehicle 1: timed out after 1 s waiting for the vehicle to arm")
    heard = caught["heard"]
    assert type(heard) is NoLinkError and isinstance(heard, ConnectionError)
    assert str(heard).startswith("no heartbeat from vehicle 9 within 1 s on ")

