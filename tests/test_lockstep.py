"""Lockstep: the vehicle, both radio channels and the ground station on one simulated clock.

The same seed gives the same flight, byte for byte in the tlogs, in this process and in
another (with another hash seed); another seed gives another flight; a program that never
ends is stopped in simulated time; the CLI refuses what lockstep cannot do, in one line.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest

import missions
from firmware_sim.sitl.vehicle import SitlConfig
from gcs import lockstep
from gcs.cli import main as gcs_main
from gcs.tlog import read_tlog

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "missions" / "plans" / "smoke.toml"
FLY = """
import sys
import missions
from gcs import lockstep
summary = lockstep.fly_plan(missions.load(sys.argv[1]), seed=int(sys.argv[2]), out=sys.argv[3])
sys.exit(0 if summary.ok else 1)
"""


def digests(out: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(out.glob("*.tlog"))}


def fly_elsewhere(seed: int, out: Path, hash_seed: str) -> None:
    env = dict(os.environ, PYTHONHASHSEED=hash_seed)
    done = subprocess.run([sys.executable, "-c", FLY, str(SMOKE), str(seed), str(out)],
                          capture_output=True, text=True, timeout=300, cwd=ROOT, env=env)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]


@pytest.mark.timeout(300)
def test_the_same_seed_is_the_same_flight_to_the_byte_and_another_seed_is_not(
        tmp_path: Path) -> None:
    plan = missions.load(SMOKE)
    first = lockstep.fly_plan(plan, seed=4, out=tmp_path / "a")
    assert first.ok, first.lines()
    fly_elsewhere(4, tmp_path / "b", hash_seed="12345")
    assert lockstep.fly_plan(plan, seed=5, out=tmp_path / "c").ok
    a, b, c = (digests(tmp_path / n) for n in "abc")
    assert set(a) == {"2g4.tlog", "40m.tlog", "wired.tlog"}
    assert a == b  # another process, another hash seed: the same bytes
    assert all(a[n] != c[n] for n in a)  # another seed: another flight on every link
    # The stamps are simulated time on the fixed epoch, and the tlog says so first.
    records = list(read_tlog(tmp_path / "a" / "wired.tlog"))
    t0 = records[0][0]
    assert t0 == lockstep.LOCKSTEP_EPOCH_US / 1e6
    notes = [m.text for _, m in records[:3]]
    assert notes == ["lockstep: tlog stamps are simulated time",
                     "simulated 0 s is 2020-01-01T00:00:00Z", "lockstep seed 4"]
    assert records[-1][0] - t0 == pytest.approx(first.time_s, abs=2.0)
    sysclock = [m for _, m in records if m.get_type() == "SYSTEM_TIME"]
    assert sysclock and sysclock[0].time_unix_usec // 1_000_000 == 1_577_836_800
    assert first.clock == {"kind": "lockstep", "epoch": lockstep.LOCKSTEP_EPOCH, "seed": 4}


def test_a_program_that_never_ends_is_stopped_in_simulated_time() -> None:
    async def forever(ls: lockstep.Lockstep) -> None:
        await ls.station.wait_vehicle()
        while True:
            await ls.station.sleep(10.0)

    with pytest.raises(lockstep.LockstepTimeoutError, match="after 30 s of simulated time"):
        lockstep.run(forever, SitlConfig(), max_sim_s=30.0)


def test_what_a_world_offers_a_program() -> None:
    async def main(ls: lockstep.Lockstep) -> dict[str, object]:
        vehicle = await ls.station.wait_vehicle()
        await ls.station.sleep(2.0)
        seen = {"t": ls.time_s, "truth_t": ls.sitl.truth()["time_s"], "sysid": vehicle.sysid}
        async with ls.station:  # the first ground station stops; another takes the links
            pass
        await ls.station.close()
        async with ls.new_station(links=("40m",)) as again:
            v2 = await again.wait_vehicle()
            await again.sleep(1.5)
            seen["again"] = (list(again.links), v2.state.mode_name)
        ls.restart_vehicle()
        await ls.station.sleep(0.0)
        seen["restarted_t"] = ls.sitl.time_s
        return seen

    seen = lockstep.run(main, SitlConfig(sysid=7), links=("2g4",))
    assert seen["sysid"] == 7 and seen["t"] == pytest.approx(seen["truth_t"], abs=0.011)
    assert seen["again"] == (["40m"], "STABILIZE")
    assert seen["restarted_t"] == 0.0


def _gcs(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs", *args], capture_output=True, text=True,
                          timeout=300, cwd=cwd)


@pytest.fixture
def in_process(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Iterator[None]:
    """``amphib-gcs``'s ``main(argv)`` in this process (as the entry point calls it), in
    ``tmp_path``; the root logger it sets up is put back after. The refusals need no process
    of their own: test_cli_lockstep_flies_writes_and_says_its_clock runs the real command."""
    monkeypatch.chdir(tmp_path)
    root = logging.getLogger()
    saved = (list(root.handlers), root.level)
    yield
    root.handlers[:], root.level = saved


def test_cli_lockstep_flies_writes_and_says_its_clock(tmp_path: Path) -> None:
    out = tmp_path / "out"
    done = _gcs("fly", str(SMOKE), "--lockstep", "--seed", "2", "--out", str(out),
                "--links", "2g4,40m", cwd=tmp_path)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert "2g4 lost (expected under water)" in done.stdout and "completed" in done.stdout
    assert "lockstep, seed 2:" in done.stdout and "simulated time from 2020-01-01" in done.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] and summary["clock"]["seed"] == 2
    assert sorted(p.name for p in out.glob("*.tlog")) == ["2g4.tlog", "40m.tlog"]
    assert (out / "flight.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(("args", "says"), [
    (("--seed", "1.5"), "argument --seed: invalid int value: '1.5'"),
    (("--instance", "0"), "--lockstep cannot be combined with --instance"),
    (("--connect", "2g4=udpin:127.0.0.1:14550"), "--lockstep cannot be combined with --connect"),
    (("--zenoh-connect", "tcp/127.0.0.1:7450"), "cannot be combined with --zenoh-connect"),
    (("--resume",), "--lockstep cannot be combined with --resume"),
    (("--links", "3g"), "--links '3g': choose from 2g4, 40m, wired"),
    (("--param", "lipo_capacity_mah=-5"), "lipo_capacity_mah"),
    (("--gps", "galileo"), "--gps 'galileo': choose from"),
])
def test_cli_lockstep_refuses_what_it_cannot_honour_in_one_line(
        tmp_path: Path, args: tuple[str, ...], says: str, in_process: None,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code = gcs_main(["fly", str(SMOKE), "--lockstep", "--out", str(out), *args])
    stdout, stderr = capsys.readouterr()
    assert code == 2, stdout + stderr
    assert says in stderr and len(stderr.strip().splitlines()) == 1, stderr
    assert "Traceback" not in stderr and stdout == ""
    assert not out.exists()  # nothing started


def test_cli_lockstep_refuses_a_plan_it_cannot_fly(tmp_path: Path, in_process: None,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    away = tmp_path / "away.toml"
    away.write_text(SMOKE.read_text().replace('[start]\n', '[start]\nnorth_m = -2.0\n'
                                              'east_m = 0.0\n', 1))
    broken = tmp_path / "broken.toml"
    broken.write_text(SMOKE.read_text().replace("alt_m = 1.0", 'alt_m = "high"', 1))
    for plan, says in ((tmp_path / "nope.toml", "nope.toml: no such file"),
                       (broken, "alt_m"),
                       (away, "lockstep starts the vehicle at home")):
        code = gcs_main(["fly", str(plan), "--lockstep"])
        stdout, stderr = capsys.readouterr()
        assert code == 2, (plan, stdout, stderr)
        assert says in stderr and len(stderr.strip().splitlines()) == 1, stderr
        assert stdout == "" and "Traceback" not in stderr
    one = missions.load(SMOKE)
    two = replace(one, vehicles=(*one.vehicles, replace(one.vehicles[0], sysid=2)))
    with pytest.raises(lockstep.LockstepError, match="lockstep flies one vehicle"):
        lockstep.config_for_plan(two)
