"""``amphib-sitl`` keeps the conventions of ``protocols.console``: ``--version``, ``-v``/``-q``,
exit 0/1/2, and every bad input is one line on stderr with exit 2, for the vehicle and for
each subcommand; a second SITL as the same vehicle to the same ground ports refuses to
start (two real processes), with nothing half-started."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil

from firmware_sim import cli
from firmware_sim.testing import SitlProcess, free_udp_port
from protocols.console import EXIT_OK, EXIT_USAGE, version
from protocols.vocabulary import LINKS


def _sitl(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "firmware_sim", *args], capture_output=True,
                          text=True, timeout=timeout)


def _own_ports() -> list[str]:
    """--out on free ground ports: this test's vehicle is nobody else's (parallel tests)."""
    return [a for link in LINKS for a in ("--out", f"{link}=127.0.0.1:{free_udp_port()}")]




def test_version_is_the_distributions() -> None:
    done = _sitl("--version")
    assert done.returncode == EXIT_OK and done.stdout.strip() == f"amphib-sitl {version()}"


BAD = [
    # the vehicle (no COMMAND)
    (["--instance", "100"], "--instance 100: must be 0-99"),
    (["--speedup", "fast"], "--speedup 'fast': must be a number > 0, or max"),
    (["--water", "lava"], "unknown water type 'lava'"),
    (["--world", "no_such_plan"], "--world no_such_plan: no such file, nor a ready plan"),
    (["--home", "91,0,0,0"], "--home"),
    (["--duration", "-1"], "--duration -1.0: must be > 0 s"),
    (["--bind", "wired=127.0.0.1:70000"], "port 70000 is out of range"),
    (["--instance", "two"], "argument --instance: invalid int value: 'two'"),
    (["--frobnicate"], "unrecognized arguments: --frobnicate"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    (["--world", "/"], "--world /: is a directory, nor a ready plan"),
    # the subcommands
    (["model-report", "--param", "mass_kg=-1"], "parameter mass_kg: -1 kg is out of range"),
    (["model-report", "--param", "mass_kg"], "--param 'mass_kg': expected NAME=VALUE"),
    (["model-report", "--json=yes"], "model-report: argument --json: ignored explicit argument"),
    (["control-report", "--water", "lava"], "unknown water type 'lava'"),
    (["control-report", "--param", "nope=1"], "parameter nope: unknown name"),
    (["demo", "--water", "none"], "demo's scenarios are in water"),
    (["demo", "--param", "mass_kg=heavy"], "mass_kg"),
    (["demo", "--bogus"], "unrecognized arguments: --bogus"),
]


@pytest.mark.parametrize(("argv", "says"), BAD, ids=[" ".join(a) for a, _ in BAD])
def test_every_bad_input_is_one_line_and_exit_2(argv: list[str], says: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    # The vehicle's options after a --duration (theirs wins), in case one were taken.
    code = cli.main(["--no-zenoh", "--duration", "1", *argv] if argv[0].startswith("-")
                    else argv)
    out, err = capsys.readouterr()
    assert code == EXIT_USAGE, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("amphib-sitl: error: "), err
    assert says in lines[0], lines[0]
    assert out == "" and "Traceback" not in err


def test_a_bad_input_as_a_process_is_one_line_and_exit_2() -> None:
    # the table above through the real command (python -m firmware_sim), once
    done = _sitl("--water", "lava")
    assert done.returncode == EXIT_USAGE, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr
    assert done.stderr.startswith("amphib-sitl: error: ") and "'lava'" in done.stderr
    assert done.stdout == ""


def test_quiet_runs_silent_and_very_verbose_adds_the_diagnostics() -> None:
    args = [*_own_ports(), "--no-zenoh", "--speedup", "max", "--duration", "0.2"]
    normal, quiet, verbose = _sitl(*args), _sitl("-q", *args), _sitl(*args, "-vv")
    assert normal.returncode == quiet.returncode == verbose.returncode == EXIT_OK
    lines = normal.stderr.splitlines()
    assert lines[0].startswith("amphib-sitl: sysid 1, speedup max: 2g4 127.0.0.1:")
    assert lines[1] == "amphib-sitl: world: fresh water, the nearest waterline is 3 m from home"
    assert lines[-1] == "amphib-sitl: stopped at 0.2 s simulated"
    assert quiet.stderr == ""
    extra = [ln for ln in verbose.stderr.splitlines() if ln not in lines]
    assert any(ln.startswith("amphib-sitl: claimed: sysid 1 to 2g4 127.0.0.1:") for ln in extra)


def test_subcommands_succeed_with_exit_0(capsys: pytest.CaptureFixture[str]) -> None:
    code = cli.main(["model-report", "--json", "-q"])
    out, err = capsys.readouterr()
    assert code == EXIT_OK and "rotor_speeds_rad_s" in json.loads(out)["inputs"], err


# -- one SITL per instance -----------------------------------------------------------------------

def test_a_second_sitl_as_the_same_vehicle_refuses_with_nothing_half_started(
        tmp_path: Path) -> None:
    with SitlProcess(tmp_path / "first", speedup=1.0, zenoh=False) as first:
        outs = [a for link in LINKS for a in ("--out", f"{link}=127.0.0.1:"
                                                     f"{first.ground_port(link)}")]
        second_state = tmp_path / "second"
        second_state.mkdir()
        kept = second_state / "params.json"
        kept.write_text('{"RTL_ALT": 1500.0}\n')
        done = _sitl(*outs, "--state-dir", str(second_state), "--wipe", "--no-zenoh",
                     "--duration", "5")
        assert done.returncode == EXIT_USAGE, done.stderr
        assert done.stderr.strip() == (
            "amphib-sitl: error: instance 0 is busy: another SITL already sends as sysid 1 to "
            f"127.0.0.1:{first.ground_port('2g4')} (2g4); start this one with another "
            "--instance (or --sysid)")
        assert kept.read_text() == '{"RTL_ALT": 1500.0}\n'  # --wipe never ran
        assert sorted(p.name for p in second_state.iterdir()) == ["params.json"]
        # The first is untouched and still the one vehicle a ground station hears there.
        assert first.proc is not None and first.proc.poll() is None
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{first.ground_port('wired')}",
                                          source_system=255, source_component=190)
        try:
            hb = conn.wait_heartbeat(timeout=30)
            assert hb is not None and hb.get_srcSystem() == 1
        finally:
            conn.close()
        # Another vehicle (sysid 2) may share the ground station's ports: several vehicles,
        # one ground station. It starts.
        other = _sitl(*outs, "--sysid", "2", "--no-zenoh", "--speedup", "max",
                      "--duration", "0.2")
        assert other.returncode == EXIT_OK, other.stderr
    # Once the first has gone, the instance is free again.
    again = _sitl(*outs, "--no-zenoh", "--speedup", "max", "--duration", "0.2")
    assert again.returncode == EXIT_OK, again.stderr


def test_the_default_instance_ports_are_claimed_per_instance(tmp_path: Path) -> None:
    # Two real SITLs on --instance 37 (its default ground ports, 14920...): the second says
    # so; one on --instance 38 beside them starts.
    first = subprocess.Popen([sys.executable, "-m", "firmware_sim", "--instance", "37",
                              "--no-zenoh", "--duration", "60"], stderr=subprocess.PIPE,
                             text=True)
    try:
        assert first.stderr is not None
        assert first.stderr.readline().startswith("amphib-sitl: sysid 38, speedup 1x: ")
        done = _sitl("--instance", "37", "--no-zenoh", "--duration", "1")
        assert done.returncode == EXIT_USAGE
        assert done.stderr.strip() == (
            "amphib-sitl: error: instance 37 is busy: another SITL already sends as sysid 38 "
            "to 127.0.0.1:14920 (2g4); start this one with another --instance (or --sysid)")
        beside = _sitl("--instance", "38", "--no-zenoh", "--speedup", "max", "--duration", "0.2")
        assert beside.returncode == EXIT_OK, beside.stderr
    finally:
        first.terminate()
        first.wait(30)
        first.stderr.close()  # type: ignore[union-attr]
