"""``amphib-gcs`` upload, download, status and check against a real SITL; the ground
station's state on zenoh; two vehicles flown at once. ``main(argv)`` in this process (as the
entry point calls it) for the short commands, the real command for ``fly``."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import threading
from pathlib import Path

import missions
from firmware_sim.testing import SitlProcess
from gcs import GroundStation, fly
from gcs.cli import main
from protocols.testing import run_main

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "missions" / "plans" / "smoke.toml"


def _gcs(*args: str, timeout: float = 90) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)




def _main(*args: str) -> subprocess.CompletedProcess[str]:
    """``amphib-gcs ARGS`` in this process (``protocols.testing.run_main``)."""
    return run_main(main, "amphib-gcs", *args)


def _connect(sitl: SitlProcess, names: tuple[str, ...] = ("wired",)) -> list[str]:
    out = []
    for n in names:
        out += ["--connect", f"{n}=udpin:127.0.0.1:{sitl.ground_port(n)}"]
    return out


def test_upload_download_and_status(tmp_path: Path) -> None:
    with SitlProcess(tmp_path / "state", speedup=4, zenoh=False) as sitl:
        up = _main("upload", str(SMOKE), "--phase", "1", *_connect(sitl, ("2g4",)))
        assert up.returncode == 0, up.stderr
        assert "uploaded 4 items to vehicle 1 and verified them" in up.stdout
        wpl = tmp_path / "held.waypoints"
        down = _main("download", str(wpl), *_connect(sitl, ("40m",)))
        assert down.returncode == 0, down.stderr
        held = missions.mission_items(wpl)
        assert held == missions.to_missions(missions.load(SMOKE))[1].items
        # The .plan written by download goes back up as it came.
        qgc = tmp_path / "held.plan"
        assert _main("download", str(qgc), *_connect(sitl)).returncode == 0
        assert _main("upload", str(qgc), *_connect(sitl)).returncode == 0
        status = _main("status", "--json", "--listen", "1", *_connect(sitl, ("wired", "2g4")))
        assert status.returncode == 0, status.stderr
        data = json.loads(status.stdout)
        assert data["vehicle"]["sysid"] == 1 and data["vehicle"]["medium"] == "GROUND"
        assert data["links"]["wired"]["up"] and data["links"]["2g4"]["up"]
        text = _main("status", "--listen", "0.5", *_connect(sitl))
        assert text.returncode == 0 and "vehicle 1: STABILIZE, disarmed, GROUND" in text.stdout


def test_check_predicts_the_links_without_a_vehicle() -> None:
    done = _main("check", str(ROOT / "missions" / "plans" / "bridge_inspection.toml"), "--json")
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert [p["medium"] for p in data["phases"]] == ["aerial", "aquatic", "aerial"]
    dark = [d for d in data["dark_periods"] if d["band"] == "2g4"]
    assert dark and all(d["duration_s"] > 0 for d in dark)
    text = _main("check", str(SMOKE))
    assert text.returncode == 0 and "2g4" in text.stdout
    missing = _main("check", "nope.toml")
    assert missing.returncode != 0 and "nope.toml" in missing.stderr
    assert "Traceback" not in missing.stderr


def test_fly_publishes_the_ground_station_state_on_zenoh(tmp_path: Path) -> None:
    from link_models.zenoh_session import gcs_state_key

    with SitlProcess(tmp_path / "state", speedup=10) as sitl:
        session = sitl.open_zenoh()
        states: list[dict] = []
        lock = threading.Lock()

        def got(sample: object) -> None:
            with lock:
                states.append(json.loads(sample.payload.to_string()))  # type: ignore[attr-defined]

        sub = session.declare_subscriber(gcs_state_key(1), got)
        try:
            done = _gcs("fly", str(SMOKE), "--zenoh-connect", sitl.zenoh_endpoint,
                        *_connect(sitl, ("2g4", "40m")), timeout=120)
        finally:
            sub.undeclare()
            session.close()
    assert done.returncode == 0, done.stdout + done.stderr
    kinds = [s["event"]["kind"] for s in states]
    assert kinds[0] == "start" and kinds[-1] == "done" and "item" in kinds
    mid = next(s for s in states if s["event"]["kind"] == "item")
    assert set(mid["links"]) == {"2g4", "40m"} and mid["vehicle"]["sysid"] == 1


def test_two_vehicles_fly_at_once(tmp_path: Path) -> None:
    plan = missions.load(SMOKE)

    async def both(a: SitlProcess, b: SitlProcess) -> list[object]:
        async def one(sitl: SitlProcess) -> object:
            links = {n: f"udpin:127.0.0.1:{sitl.ground_port(n)}" for n in ("2g4", "40m")}
            async with GroundStation(links) as gs:
                return await fly(gs, plan, sysid=sitl.sysid)
        return list(await asyncio.gather(one(a), one(b)))

    # Each ground station's clock follows its own vehicle at 10x.
    with SitlProcess(tmp_path / "a", speedup=10, sysid=1, zenoh=False) as a, \
            SitlProcess(tmp_path / "b", speedup=10, sysid=2, seed=5, zenoh=False) as b:
        summaries = asyncio.run(both(a, b))
    assert [s.sysid for s in summaries] == [1, 2]  # type: ignore[attr-defined]
    assert all(s.ok for s in summaries), [s.lines() for s in summaries]  # type: ignore[attr-defined]
