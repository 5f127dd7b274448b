"""The ground station flies plans end to end against a real SITL over real UDP.

Radio-only ground stations (2g4 and 40m, no wired link) see only what the link models let
through, as a ground station in the field does.
"""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from pathlib import Path

import pytest

import missions
from firmware_sim.testing import SitlProcess, free_udp_port
from gcs import GroundStation, Sequencer, SequencerEvent, fly

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "missions" / "plans" / "smoke.toml"
# The API tests fly at 5x; FS_GCS_TIMEOUT counts simulated seconds, so the ground station's
# heartbeat comes once per simulated second. (The CLI and the example run at 3x, 1 Hz.)
FAST = 5.0
HB_S = 1.0 / FAST


def radio_links(sitl: SitlProcess, names: tuple[str, ...] = ("2g4", "40m")) -> dict[str, str]:
    return {n: f"udpin:127.0.0.1:{sitl.ground_port(n)}" for n in names}


def test_smoke_plan_over_the_radios_fails_over_to_40m_when_2g4_dives(tmp_path: Path) -> None:
    plan = missions.load(SMOKE)
    seen: dict[str, object] = {}

    async def run() -> object:
        async with GroundStation(radio_links(sitl), heartbeat_interval_s=HB_S) as gs:
            vehicle = await gs.wait_vehicle()
            reads: list[asyncio.Task[float]] = []

            def on_event(event: SequencerEvent) -> None:
                if event.kind == "link" and event.data.get("band") == "2g4" and \
                        not event.data["up"] and "best" not in seen:
                    # 2.4 GHz just died under water: what goes out now must use 40 MHz.
                    seen["best"] = gs.best_link(vehicle.sysid)
                    seen["medium"] = vehicle.state.medium_name
                    reads.append(asyncio.ensure_future(vehicle.read_param("BATT_CAPACITY")))

            summary = await Sequencer(gs, vehicle, plan, on_event=on_event).run()
            seen["read"] = await reads[0] if reads else None
            return summary

    with SitlProcess(tmp_path, speedup=FAST) as sitl:
        summary = asyncio.run(run())
    assert summary.ok, summary.lines()
    assert [p.ok for p in summary.phases] == [True, True, True]
    dip = summary.phases[1]
    assert dip.medium == "aquatic" and [d["band"] for d in dip.dark] == ["2g4"]
    assert 2.0 < dip.dark[0]["sim_duration_s"] < 30.0
    assert seen["best"] == "40m" and seen["medium"] == "SUBMERGED"
    assert seen["read"] == 400.0  # answered over 40 MHz while 2.4 GHz was dark
    # Every phase's mission items were reached, and loss is now counted from sequence numbers.
    assert all(len(set(p.reached)) >= 2 for p in summary.phases)
    assert summary.links["2g4"]["lost"] > 0


def test_blackout_of_both_radios_under_water_is_waited_out(tmp_path: Path) -> None:
    from link_models.zenoh_session import FaultClient, fault_key

    plan = missions.load(SMOKE)
    with SitlProcess(tmp_path, speedup=FAST) as sitl:
        session = sitl.open_zenoh()
        try:
            faults = FaultClient(session, sitl.sysid)

            async def run() -> object:
                async with GroundStation(radio_links(sitl), heartbeat_interval_s=HB_S) as gs:
                    vehicle = await gs.wait_vehicle()
                    loop = asyncio.get_running_loop()
                    cut: list[asyncio.Future[object]] = []

                    def on_event(event: SequencerEvent) -> None:
                        if event.kind == "item" and event.phase == 1 and not cut:
                            for band in ("2g4", "40m"):
                                cut.append(loop.run_in_executor(None, lambda b=band: faults.inject(
                                    b, {"kind": "blackout", "duration_s": 12.0})))

                    summary = await Sequencer(gs, vehicle, plan, on_event=on_event).run()
                    for f in cut:
                        await f
                    return summary

            summary = asyncio.run(run())
        finally:
            session.close()
    assert fault_key(1, "40m") == "amphib/1/link/40m/fault"
    assert summary.ok, summary.lines()
    dip = summary.phases[1]
    bands = {d["band"] for d in dip.dark}
    assert bands == {"2g4", "40m"}, dip.dark
    # A 12 s (simulated) blackout, seen from the last message before to the first after.
    dark_40m = max(d["sim_duration_s"] for d in dip.dark if d["band"] == "40m")
    # Wall time times the speedup measured from the vehicle's clock: a loaded machine that
    # slows the SITL makes this coarse.
    assert 7.0 < dark_40m < 20.0, dip.dark


def test_resume_after_the_ground_station_restarts(tmp_path: Path) -> None:
    plan = missions.load(SMOKE)

    async def first_run() -> None:
        async with GroundStation(radio_links(sitl, ("2g4", "40m", "wired")),
                                 heartbeat_interval_s=HB_S) as gs:
            vehicle = await gs.wait_vehicle()
            stop = asyncio.Event()

            def on_event(event: SequencerEvent) -> None:
                if event.kind == "item" and event.phase == 1:
                    stop.set()  # the ground station "crashes" mid-dive

            task = asyncio.ensure_future(Sequencer(gs, vehicle, plan, on_event=on_event).run())
            await asyncio.wait_for(stop.wait(), 60)
            task.cancel()
            with pytest.raises(asyncio.CancelledError):
                await task

    async def second_run() -> object:
        async with GroundStation(radio_links(sitl, ("2g4", "40m", "wired")),
                                 heartbeat_interval_s=HB_S) as gs:
            return await fly(gs, plan, resume=True)

    with SitlProcess(tmp_path, speedup=FAST) as sitl:
        asyncio.run(first_run())
        summary = asyncio.run(second_run())
    assert summary.ok, summary.lines()
    assert [p.name for p in summary.phases] == ["dip", "hop-home"]


def test_a_vehicle_restart_mid_mission_is_a_clear_failure(tmp_path: Path) -> None:
    plan = missions.load(SMOKE)
    first = SitlProcess(tmp_path, speedup=FAST).start()
    links = radio_links(first, ("2g4", "40m", "wired"))
    same_ports = tuple(a for n, p in first.ports.items() for a in ("--out", f"{n}=127.0.0.1:{p}"))
    restarted: list[SitlProcess] = []

    async def run() -> object:
        async with GroundStation(links, heartbeat_interval_s=HB_S) as gs:
            vehicle = await gs.wait_vehicle()

            def on_event(event: SequencerEvent) -> None:
                if event.kind == "item" and event.data.get("seq") == 2 and not restarted:
                    first.stop()
                    restarted.append(SitlProcess(tmp_path, speedup=FAST,
                                                 extra_args=same_ports).start())

            return await Sequencer(gs, vehicle, plan, on_event=on_event).run()

    try:
        summary = asyncio.run(asyncio.wait_for(run(), 90))
    finally:
        first.stop()
        for s in restarted:
            s.stop()
    assert not summary.ok
    assert "restarted mid-mission" in str(summary.reason)


def test_cli_fly_writes_tlogs_plot_and_summary(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with SitlProcess(tmp_path / "state", speedup=FAST) as sitl:
        args = [sys.executable, "-m", "gcs", "fly", str(SMOKE), "--out", str(out), "--no-zenoh",
                "--heartbeat-hz", str(FAST)]
        for name, url in radio_links(sitl).items():
            args += ["--connect", f"{name}={url}"]
        done = subprocess.run(args, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "item 2 of 3" in done.stdout and "completed" in done.stdout
    assert "2g4 lost (expected under water)" in done.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] and [p["name"] for p in summary["phases"]] == \
        ["hop-out", "dip", "hop-home"]
    for name in ("2g4", "40m"):
        assert (out / f"{name}.tlog").stat().st_size > 10_000
    assert (out / "flight.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _gcs(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


@pytest.mark.parametrize(("args", "code", "says"), [
    (("fly", "no/such/plan.toml", "--no-zenoh"), 1, "no/such/plan.toml: no such file"),
    (("fly", str(SMOKE), "--connect", "2g4=udpout:127.0.0.1"), 2, "expected udpout:HOST:PORT"),
    (("fly", str(SMOKE), "--links", "3g"), 2, "unknown link '3g'"),
    (("fly", str(SMOKE), "--heartbeat-hz", "0"), 2, "--heartbeat-hz 0: must be above 0"),
    (("upload", "x.kml"), 1, "x.kml: no such file"),
    (("download", "mission.txt"), 1, "mission.txt"),
    (("frobnicate",), 2, "invalid choice"),
])
def test_cli_mistakes_are_one_line(args: tuple[str, ...], code: int, says: str) -> None:
    done = _gcs(*args)
    assert done.returncode == code, done.stderr
    assert says in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "Traceback" not in done.stderr


def test_cli_invalid_plan_and_missing_vehicle(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(SMOKE.read_text().replace('alt_m = 1.5', 'alt_m = "high"', 1))
    done = _gcs("fly", str(bad), "--no-zenoh")
    assert done.returncode == 1 and "bad.toml" in done.stderr and "alt_m" in done.stderr
    assert "Traceback" not in done.stderr
    port = free_udp_port()
    done = _gcs("status", "--connect", f"wired=udpin:127.0.0.1:{port}", "--timeout", "1")
    assert done.returncode == 1
    assert "no heartbeat from any vehicle within 1 s" in done.stderr, done.stderr


def test_example_script_flies_the_smoke_plan(tmp_path: Path) -> None:
    with SitlProcess(tmp_path, speedup=3) as sitl:
        args = [sys.executable, str(ROOT / "examples" / "fly_plan.py"), str(SMOKE)]
        args += [f"{n}={u}" for n, u in radio_links(sitl).items()]
        done = subprocess.run(args, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "smoke: 3 phases" in done.stdout and "completed" in done.stdout
