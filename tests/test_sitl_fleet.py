"""``amphib-sitl --fleet N``: several vehicles in one process, each on its own instance's
ports, with real processes and real UDP on 127.0.0.1 (docs/sitl.md, Fleets)."""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from firmware_sim.sitl import ready_file
from firmware_sim.sitl.claims import Claims
from firmware_sim.sitl.fleet import build_fleet, fleet_configs
from firmware_sim.sitl.run import fleet_readiness, run_fleet
from firmware_sim.sitl.udp import Address
from firmware_sim.sitl.vehicle import SitlConfig
from firmware_sim.testing import FleetProcess, free_instances
from link_models.zenoh_session import fault_key, instance_endpoint, open_session, wait_for_peer
from protocols.modes import Mode
from protocols.vocabulary import LINKS, ground_port


def _sitl(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "firmware_sim", *args], capture_output=True,
                          text=True, timeout=timeout)


def test_a_fleet_of_three_is_three_vehicles_each_on_its_own_ports(tmp_path: Path) -> None:
    from gcs import GroundStation

    with FleetProcess(tmp_path, 3, speedup=2.0) as fleet:
        first = fleet.instance
        vehicles = fleet.vehicles
        assert [(v.instance, v.sysid) for v in vehicles] == \
            [(first + k, first + 1 + k) for k in range(3)]
        assert fleet.readiness is not None and fleet.readiness.sysid == first + 1  # vehicle 0
        for k, v in enumerate(vehicles):
            assert v.ground == {link: ("127.0.0.1", ground_port(link, first + k))
                                for link in LINKS}
            assert v.zenoh is not None and v.zenoh[0] == instance_endpoint(first + k)
            assert (tmp_path / f"instance-{first + k}").is_dir()
        assert len({addr for v in vehicles for addr in v.vehicle.values()}) == 9

        async def main() -> dict[int, tuple[str, bool]]:
            stations = [GroundStation(fleet.links(k)) for k in range(3)]
            for gs in stations:
                await gs.start()
            try:
                crafts = [await gs.wait_vehicle(fleet.sysid(k), timeout_s=30.0)
                          for k, gs in enumerate(stations)]
                await stations[0].sleep(3.0)  # the estimator settles, the GPS gets its fix
                for k, gs in enumerate(stations):
                    # Each instance's ports carry its own vehicle only, on every link.
                    assert set(gs.vehicles) == {fleet.sysid(k)}, (k, set(gs.vehicles))
                    states = gs.link_states(fleet.sysid(k))
                    assert all(states[link].up for link in LINKS), states
                before = [(c.state.mode_name, c.state.armed) for c in crafts]
                target = crafts[1]
                await target.set_mode(Mode.GUIDED)
                await target.arm()
                await target.takeoff(5.0)
                await target.wait_for(lambda s: (s.relative_alt_m or 0.0) > 2.0, 30.0,
                                      "vehicle 1 to climb past 2 m")
                await stations[0].sleep(1.0)
                for k in (0, 2):
                    assert (crafts[k].state.mode_name, crafts[k].state.armed) == before[k]
                    assert abs(crafts[k].state.relative_alt_m or 0.0) < 0.5
                return {k: (c.state.mode_name, c.state.armed) for k, c in enumerate(crafts)}
            finally:
                for gs in stations:
                    await gs.close()

        after = asyncio.run(main())
        assert after[1] == ("GUIDED", True)
        assert not after[0][1] and not after[2][1]

        # The shared plane: vehicle 2's own instance endpoint answers for vehicle 2.
        session = open_session(connect=[instance_endpoint(first + 2)])
        try:
            assert wait_for_peer(session, 15.0)
            replies = list(session.get(fault_key(fleet.sysid(2), "40m"), timeout=10.0))
            bodies = [json.loads(r.ok.payload.to_bytes()) for r in replies if r.ok is not None]
            assert [b["sysid"] for b in bodies] == [fleet.sysid(2)], replies
        finally:
            session.close()  # type: ignore[no-untyped-call]  # zenoh's stub: unannotated
    assert fleet.proc is not None and fleet.proc.returncode == 0, fleet.log_lines
    # The log names each vehicle's endpoints, as the single SITL's first line does.
    for k in range(3):
        assert any(line.startswith(f"amphib-sitl: sysid {fleet.sysid(k)}, speedup 2x: 2g4 ")
                   and f"-> 127.0.0.1:{ground_port('2g4', first + k)}" in line
                   for line in fleet.log_lines), fleet.log_lines


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_the_fleet_stops_cleanly_on_a_signal(tmp_path: Path, sig: int) -> None:
    fleet = FleetProcess(tmp_path, 3, speedup=1.0, zenoh=False).start()
    try:
        assert fleet.ready_path.exists()
        code = fleet.stop(sig=sig)
    finally:
        fleet.stop()
    assert code == 0, fleet.log_lines
    assert not fleet.ready_path.exists()
    assert fleet.log_lines[-1].startswith("amphib-sitl: stopped at "), fleet.log_lines
    assert not [line for line in fleet.log_lines if "Traceback" in line], fleet.log_lines


@pytest.mark.parametrize(("args", "says"), [
    (["--fleet", "0"], "--fleet 0: must be 1 or more"),
    (["--fleet", "-2"], "--fleet -2: must be 1 or more"),
    (["--fleet", "three"], "argument --fleet: invalid int value: 'three'"),
    (["--fleet", "3", "--instance", "98"],
     "--fleet 3 from --instance 98: vehicle 2 would be instance 100; instances are 0-99"),
    (["--fleet", "2", "--instance", "99"],
     "--fleet 2 from --instance 99: vehicle 1 would be instance 100; instances are 0-99"),
    (["--fleet", "4", "--sysid", "252"],
     "--fleet 4 from sysid 252: vehicle 3 would be sysid 255; sysids are 1-254"),
    (["--fleet", "2", "--out", "wired=127.0.0.1:14540"],
     "--out: cannot be combined with --fleet 2 (each vehicle's ports come from its instance)"),
])
def test_a_fleet_that_cannot_be_is_one_line(tmp_path: Path, args: list[str],
                                            says: str) -> None:
    done = _sitl(*args, "--no-zenoh", "--state-dir", str(tmp_path / "sd"), "--duration", "1")
    assert done.returncode == 2, done.stderr
    assert done.stderr == f"amphib-sitl: error: {says}\n"
    assert not (tmp_path / "sd").exists()  # nothing opened


def test_a_busy_instance_anywhere_in_the_fleet_stops_it_before_anything_opens(
        tmp_path: Path) -> None:
    first = free_instances(3)
    busy = first + 1  # another SITL already sends as that instance's vehicle
    held = Claims.take(1 + busy, ((link, Address("127.0.0.1", ground_port(link, busy)))
                                  for link in LINKS))
    try:
        done = _sitl("--fleet", "3", "--instance", str(first), "--no-zenoh", "--state-dir",
                     str(tmp_path / "sd"), "--ready-file", str(tmp_path / "ready.json"))
    finally:
        held.release()
    assert done.returncode == 2, done.stderr
    assert done.stderr == (
        f"amphib-sitl: error: instance {busy} is busy: another SITL already sends as sysid "
        f"{1 + busy} to 127.0.0.1:{ground_port('2g4', busy)} (2g4); start this one with "
        "another --instance (or --sysid)\n")
    assert not (tmp_path / "sd").exists() and not (tmp_path / "ready.json").exists()


def test_the_python_api_runs_a_fleet_on_one_clock(tmp_path: Path) -> None:
    first = free_instances(2)
    config = SitlConfig(instance=first, sysid=1 + first, speedup=float("inf"), zenoh=False,
                        state_dir=tmp_path)
    assert [(c.instance, c.sysid, c.state_dir) for c in fleet_configs(config, 2)] == [
        (first + k, first + 1 + k, tmp_path / f"instance-{first + k}") for k in range(2)]
    lines: list[str] = []
    sitls = build_fleet(config, 2, log=lines.append)
    # The ready file's fleet field reads back as written; the first vehicle's fields stay
    # where a single vehicle's are.
    said = ready_file.Readiness.from_json(fleet_readiness(sitls, None, True).to_json())
    assert said.fleet is not None and [v.sysid for v in said.fleet] == [1 + first, 2 + first]
    assert (said.sysid, said.instance, said.vehicle) == \
        (said.fleet[0].sysid, said.fleet[0].instance, said.fleet[0].vehicle)
    assert "fleet" not in json.loads(fleet_readiness(sitls, None, False).to_json())
    ready = tmp_path / "ready.json"
    assert run_fleet(sitls, 0.5, log=lines.append, warn=lines.append, ready=ready) == 0
    assert [s.time_s for s in sitls] == [sitls[0].time_s] * 2 and sitls[0].time_s >= 0.5
    assert not ready.exists()
    # Closed: their claims are free again.
    for s in sitls:
        Claims.take(s.config.sysid, ((link, s.config.ground_address(link))
                                     for link in LINKS)).release()
