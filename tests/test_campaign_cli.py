"""``amphib-gcs campaign``: bad specs exit 2 in one line, a campaign killed mid-way resumes
with every trial exactly once, and a pack too small for the plan fails every trial."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs.campaign.record import TrialRecord
from gcs.campaign.store import RECORDS_FILE, read_records
from gcs.cli import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("argv, words", [
    (["--vary", "bogus=1"], "unknown key 'bogus'"),
    (["--vary", "mass=1.2:0.8"], "above its high end"),
    (["--vary", "aerial_pack=big"], "not a number"),
    (["--vary", "fluid=fresh,lava"], "unknown fluid 'lava'"),
    (["--vary", "mass=1", "--vary", "mass=0.9"], "given twice"),
    (["--vary", "current_speed_m_s=-0.1:0.2"], "must be >= 0"),
    (["--trials", "0"], "--trials 0"),
    (["--workers", "0"], "--workers 0"),
])
def test_bad_requests_are_one_line_exit_2(argv: list[str], words: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    base = ["campaign", "smoke", "--trials", "2", "--out", str(tmp_path / "c")]
    code = main(base + argv)
    err = capsys.readouterr().err
    assert code == 2 and words in err and err.count("\n") == 1, err
    assert not (tmp_path / "c").exists()  # nothing half-applied


def test_fluid_only_where_the_plan_has_water(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["campaign", "pipeline_inspection", "--trials", "1", "--vary", "fluid=fresh",
                 "--out", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert code == 2 and "cannot vary its fluid" in err and err.count("\n") == 1


def test_resume_after_a_kill_runs_every_trial_once(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    # Two trials, one worker: killed once the first is recorded, so the second is flown
    # (or being flown) when the kill comes; the resume flies it, and only it.
    out = tmp_path / "c"
    argv = ["campaign", "smoke", "--trials", "2", "--seed", "3", "--workers", "1",
            "--vary", "current_speed_m_s=0:0.2", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "gcs", *argv], env=env, cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        records = out / RECORDS_FILE
        deadline = time.monotonic() + 120.0  # a bound on a hung child, not a speed check
        while proc.poll() is None and time.monotonic() < deadline:
            if records.exists() and records.read_bytes().count(b"\n") >= 1:
                break
            time.sleep(0.1)
        assert proc.poll() is None, "the campaign ended before it could be killed"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the campaign and its worker, mid-trial
        proc.wait()
    before = read_records(out)
    assert len(before) == 1
    with records.open("ab") as f:  # as if the kill had cut a record's write short
        f.write(b'{"attempt":1,"campaign_seed":3,"trial":')
    # Another seed is another campaign: refused, nothing touched.
    other_seed = [("7" if i == argv.index("--seed") + 1 else x) for i, x in enumerate(argv)]
    assert main([*other_seed, "--resume"]) == 2
    assert "not the same campaign: the seed (was 3)" in capsys.readouterr().err
    assert main([*argv, "--resume"]) == 0
    lines = [json.loads(x) for x in records.read_text().splitlines()]
    assert sorted(x["trial"] for x in lines) == [0, 1]  # each exactly once
    after = {r.trial: r for r in read_records(out)}
    for r in before:  # what the killed run recorded is kept as it was
        assert after[r.trial] == r
    assert main(["campaign", "--replay", str(out), "--trial", "9"]) == 2


def test_a_pack_too_small_fails_every_trial(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    # The smoke plan needs about 210 of its 400 mAh aerial pack's 250 usable: a pack of half
    # its label (200 mAh, BATT_CAPACITY still saying 400) runs flat on the hop home; the
    # autopilot's battery failsafe lands the vehicle before the plan ends.
    out = tmp_path / "small"
    code = main(["campaign", "smoke", "--trials", "2", "--seed", "1", "--workers", "2",
                 "--vary", "aerial_pack=0.5", "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0 and printed.strip(), printed  # the summary, whatever the success rate
    records: list[TrialRecord] = read_records(out)
    assert len(records) == 2
    for r in records:
        assert r.outcome == "failure", r.reason
        assert r.conditions["aerial_pack_factor"] == 0.5
        assert "left AUTO for LAND" in (r.reason or ""), r.reason
        assert r.failed_phase_name is not None and r.failed_phase_name.startswith("hop")
        assert r.energy_used_mah["aerial"] > 0.0
    # The summary as printed, summary.json and report.html beside the records.
    assert "success rate 0.0 % (0 of 2), 95 % Wilson interval 0.0 % to 65.8 %" in printed
    assert "left AUTO for LAND" in printed  # the failures by reason
    assert f"report: {out / 'report.html'}" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trials"] == 2 and summary["successes"] == 0, summary
    html = (out / "report.html").read_text()
    assert "0.0 %" in html and "<img" in html and "http://" not in html


def test_a_worker_whose_campaign_was_killed_ends_its_trial_quietly(tmp_path: Path) -> None:
    # `kill PID` of the campaign alone: its worker flies on to the end of the trial it
    # holds, finds no one to answer, and ends without a traceback.
    out, err = tmp_path / "c", tmp_path / "stderr.txt"
    argv = ["campaign", "smoke", "--trials", "3", "--workers", "1", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with err.open("wb") as stderr:
        proc = subprocess.Popen([sys.executable, "-m", "gcs", *argv], env=env, cwd=ROOT,
                                stdout=subprocess.DEVNULL, stderr=stderr,
                                start_new_session=True)
    try:
        children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
        deadline = time.monotonic() + 120.0  # bounds on a hung child, not speed checks
        records = out / RECORDS_FILE
        while time.monotonic() < deadline and proc.poll() is None and not (
                records.exists() and records.read_bytes().count(b"\n") >= 1):
            time.sleep(0.1)  # one trial recorded: the worker is given the next at once
        time.sleep(1.0)  # and is flying it (a trial flies for seconds), not between two
        workers = [int(p) for p in children.read_text().split()  # not its resource tracker
                   if b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes()]
        assert len(workers) == 1 and proc.poll() is None
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        while time.monotonic() < deadline and _running(workers[0]):
            time.sleep(0.1)
        assert not _running(workers[0]), "the orphaned worker never ended"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert "Traceback" not in err.read_text(), err.read_text()


def _running(pid: int) -> bool:
    """Whether ``pid`` is alive (an ended one not yet reaped by its new parent is not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"
