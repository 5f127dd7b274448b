"""``amphib-gcs`` keeps the project's command-line conventions (``protocols.console``): exit
0/1/2, one line on stderr for every mistake, ``--version``, ``-v``/``-q``, ready plans by name,
and ``fly --json`` as JSON lines streamed while it flies, the summary last."""

from __future__ import annotations

import contextlib
import io
import json
import logging
import subprocess
import sys
from pathlib import Path

import pytest

from firmware_sim.testing import free_udp_port
from gcs.cli import main

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "missions" / "plans" / "smoke.toml"


def _gcs(*args: str, cwd: Path = ROOT, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)




def _nobody() -> list[str]:
    """A link on a free port where no vehicle is: waiting for one fails (exit 1)."""
    return ["--connect", f"wired=udpin:127.0.0.1:{free_udp_port()}", "--timeout", "0.5"]


def _bad_plan(tmp: Path) -> Path:
    bad = tmp / "bad.toml"
    bad.write_text(SMOKE.read_text().replace("alt_m = 1.0", 'alt_m = "high"', 1))
    return bad


# (arguments, the code, what stderr says); "{bad}" is an invalid plan, "{tmp}" a directory.
MISTAKES = [
    ((), 2, "no command given"),
    (("frobnicate",), 2, "invalid choice: 'frobnicate'"),
    (("fly",), 2, "the following arguments are required: plan"),
    (("fly", "nope"), 2, "nope: no such file, and no ready plan of that name (there are: "),
    (("fly", "{bad}", "--no-zenoh"), 2, "alt_m"),
    (("fly", "{bad}", "--lockstep"), 2, "alt_m"),
    (("fly", "smoke", "--home-tolerance", "-1"), 2, "--home-tolerance -1: must be 0 m or more"),
    (("fly", "smoke", "--no-zenoh", "--links", "3g"), 2, "unknown link '3g'"),
    (("check", "nope.toml"), 2, "nope.toml: no such file"),
    (("check", "{bad}"), 2, "alt_m"),
    (("upload", "nope"), 2, "nope: no such file, and no ready plan"),
    (("upload", "x.kml"), 2, "x.kml: no such file"),
    (("upload", "{bad}"), 2, "alt_m"),
    (("upload", "smoke", "--phase", "7"), 2, "no phase 7 (the plan has 3: 0..2)"),
    (("download", "mission.kml"), 2, "unknown file type '.kml'"),
    (("download", "{tmp}/no/such/dir/m.waypoints"), 2, "no such directory"),
    (("params", "--timeout", "x"), 2, "argument --timeout: invalid float value: 'x'"),
    (("status", "--listen", "x"), 2, "argument --listen: invalid float value: 'x'"),
    (("plot",), 2, "the following arguments are required: TLOG"),
    (("plot", "{tmp}/none.tlog"), 2, "none.tlog"),
    (("upload", "smoke", "*nobody"), 1, "no heartbeat from any vehicle within 0.5 s"),
    (("download", "{tmp}/m.waypoints", "*nobody"), 1, "no heartbeat from any vehicle"),
    (("params", "*nobody"), 1, "no heartbeat from any vehicle"),
    (("status", "*nobody"), 1, "no heartbeat from any vehicle"),
    (("fly", "smoke", "--no-zenoh", "*nobody"), 1, "no heartbeat from any vehicle"),
]


@pytest.mark.parametrize(("args", "code", "says"), MISTAKES,
                         ids=[" ".join(a) or "(none)" for a, _c, _s in MISTAKES])
def test_every_command_says_a_mistake_in_one_line_with_the_right_code(
        tmp_path: Path, args: tuple[str, ...], code: int, says: str,
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    # In this process (main(argv), as the entry point calls it): a process per case cost a
    # second of imports each; test_the_entry_point_is_the_same_main runs the real one.
    argv: list[str] = []
    for a in args:
        if a == "*nobody":
            argv += _nobody()
        else:
            argv.append(a.replace("{bad}", str(_bad_plan(tmp_path))).replace("{tmp}",
                                                                              str(tmp_path)))
    monkeypatch.chdir(tmp_path)
    returned = main(argv)
    out, err = capsys.readouterr()
    assert returned == code, (returned, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], err
    assert "Traceback" not in err
    # Ours name the program; a plan's problems name the file and line (FILE:LINE: ...).
    assert lines[0].startswith(("amphib-gcs", str(tmp_path))), lines[0]


def test_the_entry_point_is_the_same_main(tmp_path: Path) -> None:
    # a mistake through the real command (python -m gcs), as a user's shell sees it
    done = _gcs("fly", "no/such/plan.toml", cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done
    assert done.stderr.startswith("amphib-gcs: no/such/plan.toml: no such file"), done.stderr


def test_version_and_help() -> None:
    done = _gcs("--version")
    assert done.returncode == 0 and done.stdout.startswith("amphib-gcs "), done
    helped = _gcs("fly", "--help")
    assert helped.returncode == 0 and "--home-tolerance" in helped.stdout
    assert "-v, --verbose" in helped.stdout and "-q, --quiet" in helped.stdout


@pytest.fixture(scope="module")
def quiet_fly_of_mine(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, str, str]:
    """``amphib-gcs fly smoke.toml --lockstep -q`` (main(argv) in this process) from a directory
    holding a smoke.toml of its own, whose plan is named 'mine': (exit code, stdout, stderr).
    One flight, read by two tests."""
    where = tmp_path_factory.mktemp("mine")
    (where / "smoke.toml").write_text(SMOKE.read_text().replace('name = "smoke"',
                                                                'name = "mine"', 1))
    out, err = io.StringIO(), io.StringIO()
    root = logging.getLogger()
    saved = (list(root.handlers), root.level)
    try:
        with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(out), \
                contextlib.redirect_stderr(err):
            mp.chdir(where)
            code = main(["fly", "smoke.toml", "--lockstep", "-q"])
    finally:
        root.handlers[:], root.level = saved
    return code, out.getvalue(), err.getvalue()


def test_ready_plans_by_name(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                             monkeypatch: pytest.MonkeyPatch,
                             quiet_fly_of_mine: tuple[int, str, str]) -> None:
    monkeypatch.chdir(tmp_path)  # main(argv) in this process, from there
    assert main(["check", "smoke", "--json"]) == 0, capsys.readouterr().err
    by_name = capsys.readouterr().out
    assert main(["check", str(SMOKE), "--json"]) == 0
    assert json.loads(by_name) == json.loads(capsys.readouterr().out)
    # A file of that name in the working directory wins over the ready plan.
    code, out, err = quiet_fly_of_mine
    assert code == 0 and "plan 'mine'" in out, err


def test_fly_json_streams_one_event_a_line_and_the_summary_last(tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "gcs", "fly", "smoke", "--lockstep",
                             "--json", "-v", "--out", str(tmp_path / "out")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path)
    try:
        assert proc.stdout is not None
        first = json.loads(proc.stdout.readline())
        # The first event is out while the flight (seconds of work) is still going on.
        still_running = proc.poll() is None
        rest, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert still_running
    assert first["type"] == "event" and first["kind"] == "start"
    lines = [first, *(json.loads(line) for line in rest.splitlines())]
    events, summary = lines[:-1], lines[-1]
    assert summary["type"] == "summary" and summary["ok"] and summary["plan"] == "smoke"
    assert summary["events"] == len(events) and all(e["type"] == "event" for e in events)
    stamps = [e["time_s"] for e in events]
    assert stamps == sorted(stamps) and stamps[-1] <= summary["time_s"]
    kinds = [e["kind"] for e in events]
    assert kinds.count("phase") == 6 and "item" in kinds and kinds[-1] == "done"
    assert any(e["kind"] == "link" and e["data"]["band"] == "2g4" for e in events)
    assert any(e["text"].startswith("pre-flight: the vehicle is") for e in events)
    # The summary file is the same object, and -v logs the lockstep clock on stderr.
    saved = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert saved == {k: v for k, v in summary.items() if k != "type"}
    assert "amphib-gcs: INFO: lockstep, seed 0:" in err


def test_quiet_fly_prints_the_summary_only(quiet_fly_of_mine: tuple[int, str, str]) -> None:
    # the fly of quiet_fly_of_mine: -q leaves the summary only, nothing on stderr
    code, out, err = quiet_fly_of_mine
    assert code == 0, err
    assert out.startswith("plan 'mine' on vehicle 1: completed")
    assert " s step " not in out and err == ""


def test_a_plan_that_does_not_fit_the_vehicle_is_refused_with_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    # The vehicle's aerial pack is smaller than the one the plan's budget assumed: pre-flight
    # refuses before anything is sent; the summary says so, and the one line on stderr.
    monkeypatch.chdir(tmp_path)  # main(argv) in this process, from there
    out = tmp_path / "out"
    code = main(["fly", "smoke", "--lockstep", "--param", "lipo_capacity_mah=300", "--out",
                 str(out)])
    stdout, stderr = capsys.readouterr()
    assert code == 2, stdout + stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "assumes a 400 mAh aerial pack" in lines[0], stderr
    assert "has 300 mAh (BATT_CAPACITY)" in lines[0] and "Traceback" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["refused"] and not summary["ok"] and summary["phases"] == []
    assert "uploaded" not in stdout


def test_main_in_process_logs_to_the_stderr_of_the_moment(capsys: pytest.CaptureFixture[str]
                                                          ) -> None:
    import io
    import logging

    from gcs.cli import main

    real = sys.stderr
    first = io.StringIO()
    sys.stderr = first
    try:
        assert main(["-v", "check", "nope"]) == 2  # configures logging while stderr is `first`
        later = io.StringIO()
        sys.stderr = later
        first.close()  # gone, as a finished test's capture is
        logging.getLogger("amphib-gcs").warning("after main")
    finally:
        sys.stderr = real
    assert later.getvalue() == "amphib-gcs: WARNING: after main\n"
    logging.getLogger().setLevel(logging.WARNING)
