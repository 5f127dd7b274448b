"""The vehicle's state directory is written off its main loop (docs/sitl.md): a mission upload
is acknowledged while the disk is still busy, what was queued is on disk when the vehicle
stops and there when it starts again, and a failed write is reported, not a crash."""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import pytest

from firmware_sim.sitl import persistence
from firmware_sim.sitl.persistence import MISSION_FILE, PARAMS_FILE, StateDir
from firmware_sim.sitl.vehicle import SitlConfig
from gcs import lockstep
from protocols.base import mavlink
from protocols.mission import MissionItem

M = mavlink
ITEMS = [MissionItem(i, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                     x=517463000 - 100 * i, y=-12585000, z=5.0 + i) for i in range(4)]


def saved(root: Path, name: str) -> Any:
    return json.loads((root / name).read_text())["data"]


def test_an_upload_is_acknowledged_while_the_disk_is_busy_and_kept_across_a_restart(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    disk_free = threading.Event()
    real_write = persistence.atomic_write_json

    def slow_disk(path: Path, doc: Any) -> None:
        assert disk_free.wait(60.0), "the test never freed the disk"
        real_write(path, doc)

    monkeypatch.setattr(persistence, "atomic_write_json", slow_disk)
    state = tmp_path / "state"

    async def main(ls: lockstep.Lockstep) -> list[MissionItem]:
        v = await ls.station.wait_vehicle()
        await v.upload_mission(ITEMS)  # the MISSION_ACK came, and the download matched
        assert not (state / MISSION_FILE).exists()  # the write is still waiting on the disk
        await ls.station.sleep(5.0)  # the vehicle flies on meanwhile
        disk_free.set()
        assert ls.sitl.state_dir is not None and ls.sitl.state_dir.flush(30.0)
        assert [d["z"] for d in saved(state, MISSION_FILE)] == [5.0, 6.0, 7.0, 8.0]
        ls.restart_vehicle()  # a new vehicle, booting from what the directory kept
        await ls.station.sleep(3.0)
        return await v.download_mission()

    back = lockstep.run(main, SitlConfig(seed=2, state_dir=state, wipe=True))
    assert [(i.seq, i.command, i.x, i.z) for i in back] == \
        [(i.seq, i.command, i.x, i.z) for i in ITEMS]


def test_a_failed_write_is_logged_and_told_to_the_ground_station(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def full_disk(path: Path, doc: Any) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(persistence, "atomic_write_json", full_disk)
    lines: list[str] = []

    async def main(ls: lockstep.Lockstep) -> list[str]:
        ls.sitl.log = lines.append
        v = await ls.station.wait_vehicle()
        await v.upload_mission(ITEMS)  # held in memory all the same
        await v.wait_for(lambda s: any("save failed" in t for _, _, t in s.texts), 10.0,
                         "the failure told")
        return [t for _, _, t in v.state.texts]

    texts = lockstep.run(main, SitlConfig(seed=2, state_dir=tmp_path / "state"))
    assert "state dir: a save failed" in texts
    assert any(line.endswith(f"{MISSION_FILE}: not saved (No space left on device)")
               for line in lines), lines


def test_saves_are_queued_newest_first_written_and_flushed_on_close(tmp_path: Path) -> None:
    taken, gate = threading.Event(), threading.Event()
    written: list[tuple[str, Any]] = []

    def gated(path: Path, doc: Any) -> None:
        taken.set()
        gate.wait(30.0)
        written.append((path.name, doc["data"]))

    state = StateDir(tmp_path, write=gated)
    state.save_params({"A": 1.0})
    assert taken.wait(30.0)  # the writer has this one and waits on the gate
    assert not state.flush(timeout_s=0.01)
    state.save_mission([{"seq": 0}])
    state.save_params({"A": 2.0})
    state.save_params({"A": 3.0})  # replaces the queued {"A": 2.0}
    gate.set()
    state.close()
    assert written[0] == (PARAMS_FILE, {"A": 1.0})
    assert sorted(written[1:]) == [(MISSION_FILE, [{"seq": 0}]), (PARAMS_FILE, {"A": 3.0})]
    assert state.take_errors() == []
    with pytest.raises(RuntimeError, match="after close"):
        state.save_params({"A": 4.0})


def test_the_default_write_is_atomic_json_with_a_version(tmp_path: Path) -> None:
    state = StateDir(tmp_path)
    state.save_mission([{"seq": 0, "z": 5.0}])
    state.close()
    assert json.loads((tmp_path / MISSION_FILE).read_text()) == {
        "version": persistence.FORMAT_VERSION, "data": [{"seq": 0, "z": 5.0}]}
    assert StateDir(tmp_path).load_mission() == [{"seq": 0, "z": 5.0}]
    assert [p.name for p in tmp_path.iterdir()] == [MISSION_FILE]  # no temporary file left
