"""The ground station flies plans end to end: in lockstep (the vehicle, both radio channels and
the ground station on one simulated clock, the same flight every run), and once against a real
SITL process over real UDP at 10x with no extra option (its clock follows the vehicle's).

Radio-only ground stations (2g4 and 40m, no wired link) see only what the link models let
through, as a ground station in the field does.
"""

from __future__ import annotations

import asyncio
import logging
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

import missions
from firmware_sim.testing import SitlProcess, free_udp_port
from gcs import Sequencer, SequencerEvent, fly, lockstep
from gcs.cli import main as gcs_main

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "missions" / "plans" / "smoke.toml"
RADIOS = ("2g4", "40m")


def test_smoke_plan_over_the_radios_fails_over_to_40m_when_2g4_dives() -> None:
    plan = missions.load(SMOKE)
    seen: dict[str, object] = {}

    async def main(ls: lockstep.Lockstep) -> object:
        gs = ls.station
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

    summary = lockstep.run(main, lockstep.config_for_plan(plan, seed=1), links=RADIOS)
    assert summary.ok, summary.lines()
    assert [p.ok for p in summary.phases] == [True, True, True]
    dip = summary.phases[1]
    assert dip.medium == "aquatic" and [d["band"] for d in dip.dark] == ["2g4"]
    assert 2.0 < dip.dark[0]["duration_s"] < 30.0
    assert seen["best"] == "40m" and seen["medium"] == "SUBMERGED"
    assert seen["read"] == 400.0  # answered over 40 MHz while 2.4 GHz was dark
    # Every phase's mission items were reached, and loss is now counted from sequence numbers.
    assert all(len(set(p.reached)) >= 2 for p in summary.phases)
    assert summary.links["2g4"]["lost"] > 0


def test_blackout_of_both_radios_under_water_is_waited_out() -> None:
    plan = missions.load(SMOKE)

    async def main(ls: lockstep.Lockstep) -> object:
        vehicle = await ls.station.wait_vehicle()
        cut: list[object] = []

        def on_event(event: SequencerEvent) -> None:
            if event.kind == "item" and event.phase == 1 and not cut:
                for band in RADIOS:
                    cut.append(ls.faults.blackout(band, seconds=12.0))

        return await Sequencer(ls.station, vehicle, plan, on_event=on_event).run()

    summary = lockstep.run(main, lockstep.config_for_plan(plan, seed=2), links=RADIOS)
    assert summary.ok, summary.lines()
    dip = summary.phases[1]
    bands = {d["band"] for d in dip.dark}
    assert bands == {"2g4", "40m"}, dip.dark
    # A 12 s blackout of simulated time, seen from the last message before it to the first
    # after (frames already in the air when it began still land): on one clock, the ground
    # station measures it to within a message interval.
    dark_40m = max(d["duration_s"] for d in dip.dark if d["band"] == "40m")
    assert 11.5 <= dark_40m < 14.0, dip.dark


def test_resume_after_the_ground_station_restarts() -> None:
    plan = missions.load(SMOKE)

    async def main(ls: lockstep.Lockstep) -> object:
        first = ls.station
        vehicle = await first.wait_vehicle()
        stop = asyncio.Event()

        def on_event(event: SequencerEvent) -> None:
            if event.kind == "item" and event.phase == 1:
                stop.set()  # the ground station "crashes" mid-dive

        task = asyncio.ensure_future(Sequencer(first, vehicle, plan, on_event=on_event).run())
        await stop.wait()
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        await first.close()
        async with ls.new_station() as second:
            return await fly(second, plan, resume=True)

    summary = lockstep.run(main, lockstep.config_for_plan(plan, seed=3))
    assert summary.ok, summary.lines()
    assert [p.name for p in summary.phases] == ["dip", "hop-home"]


def test_a_vehicle_restart_mid_mission_is_a_clear_failure(tmp_path: Path) -> None:
    plan = missions.load(SMOKE)
    config = lockstep.config_for_plan(plan, seed=4)

    async def main(ls: lockstep.Lockstep) -> object:
        vehicle = await ls.station.wait_vehicle()

        def on_event(event: SequencerEvent) -> None:
            if event.kind == "item" and event.data.get("seq") == 2 and not ls.restarts:
                ls.restart_vehicle()

        return await Sequencer(ls.station, vehicle, plan, on_event=on_event).run()

    from dataclasses import replace
    summary = lockstep.run(main, replace(config, state_dir=tmp_path / "state"))
    assert not summary.ok
    assert "restarted mid-mission" in str(summary.reason)


def test_a_sitl_at_10x_is_flown_with_no_extra_option(tmp_path: Path) -> None:
    # The ground station's clock learns the vehicle's rate from its time_boot_ms: its
    # heartbeat, link timeouts and deadlines count simulated seconds with no flag.
    out = tmp_path / "out"
    with SitlProcess(tmp_path / "state", speedup=10.0, zenoh=False) as sitl:
        args = [sys.executable, "-m", "gcs", "fly", str(SMOKE), "--out", str(out), "--no-zenoh"]
        for name, url in sitl.links(*RADIOS).items():
            args += ["--connect", f"{name}={url}"]
        done = subprocess.run(args, capture_output=True, text=True, timeout=120, cwd=ROOT)
    log = list(sitl.log_lines)  # after the SITL stopped: all its log
    assert done.returncode == 0, done.stdout + done.stderr + "\nSITL:\n" + "\n".join(log)
    assert "item 2 of 3" in done.stdout and "completed" in done.stdout
    assert "2g4 lost (expected under water)" in done.stdout
    # No GCS failsafe while it flew; once it has gone, the landed vehicle disarms on one.
    last_mission = max(i for i, ln in enumerate(log) if "Mission complete" in ln)
    assert not [ln for ln in log[:last_mission] if "Failsafe" in ln], log
    for name in RADIOS:
        assert (out / f"{name}.tlog").stat().st_size > 10_000


@pytest.fixture
def gcs_cli(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
            ) -> Iterator:
    """``amphib-gcs ARGS`` as ``main(argv)`` in this process (as the entry point calls it,
    from the repository): (exit code, stderr). The real command is run by
    test_a_sitl_at_10x_is_flown_with_no_extra_option; the root logger is put back after."""
    monkeypatch.chdir(ROOT)
    root = logging.getLogger()
    saved = (list(root.handlers), root.level)

    def run(*args: str) -> tuple[int, str]:
        code = gcs_main(list(args))
        return code, capsys.readouterr().err

    yield run
    root.handlers[:], root.level = saved


@pytest.mark.parametrize(("args", "code", "says"), [
    (("fly", "no/such/plan.toml", "--no-zenoh"), 2, "no/such/plan.toml: no such file"),
    (("fly", str(SMOKE), "--connect", "2g4=udpout:127.0.0.1"), 2, "expected udpout:HOST:PORT"),
    (("fly", str(SMOKE), "--links", "3g"), 2, "unknown link '3g'"),
    (("fly", str(SMOKE), "--heartbeat-hz", "0"), 2, "--heartbeat-hz 0: must be above 0"),
    (("upload", "x.kml"), 2, "x.kml: no such file"),
    (("download", "mission.kml"), 2, "mission.kml"),
    (("frobnicate",), 2, "invalid choice"),
])
def test_cli_mistakes_are_one_line(args: tuple[str, ...], code: int, says: str,
                                   gcs_cli) -> None:
    returned, err = gcs_cli(*args)
    assert returned == code, err
    assert says in err and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err


def test_cli_invalid_plan_and_missing_vehicle(tmp_path: Path, gcs_cli) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(SMOKE.read_text().replace('alt_m = 1.0', 'alt_m = "high"', 1))
    code, err = gcs_cli("fly", str(bad), "--no-zenoh")
    assert code == 2 and "bad.toml" in err and "alt_m" in err
    assert "Traceback" not in err
    port = free_udp_port()
    code, err = gcs_cli("status", "--connect", f"wired=udpin:127.0.0.1:{port}", "--timeout", "1")
    assert code == 1
    assert "no heartbeat from any vehicle within 1 s" in err, err


def test_example_script_flies_the_smoke_plan(tmp_path: Path) -> None:
    with SitlProcess(tmp_path, speedup=10) as sitl:
        args = [sys.executable, str(ROOT / "examples" / "fly_plan.py"), str(SMOKE)]
        args += [f"{n}={u}" for n, u in sitl.links(*RADIOS).items()]
        done = subprocess.run(args, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "smoke: 3 phases" in done.stdout and "completed" in done.stdout
