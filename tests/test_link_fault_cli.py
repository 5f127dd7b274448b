"""``amphib-link fault`` and ``amphib-link status`` against a real SITL over zenoh: inject, see
it in status (and in the counters), clear; refusals, a missing SITL and usage mistakes are one
line and a non-zero exit. The commands run as ``main(argv)`` in this process (as the entry
point calls it; a process each cost a second of imports), one through the real command."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest

from firmware_sim.testing import SitlProcess
from link_models.cli import main
from link_models.zenoh_session import ZENOH_BASE_PORT
from protocols.testing import run_main


@pytest.fixture(scope="module")
def sitl(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SitlProcess]:
    with SitlProcess(tmp_path_factory.mktemp("cli"), speedup=5.0, sysid=3) as proc:
        yield proc




def link(*args: str) -> subprocess.CompletedProcess[str]:
    """``amphib-link ARGS`` in this process (``protocols.testing.run_main``)."""
    return run_main(main, "amphib-link", *args)


def at(sitl: SitlProcess) -> list[str]:
    return ["--zenoh-connect", sitl.zenoh_endpoint, "--sysid", str(sitl.sysid)]


def status(sitl: SitlProcess) -> dict[str, dict]:
    r = link("status", *at(sitl), "--json")
    assert r.returncode == 0, r.stderr
    return {x["band"]: x for x in json.loads(r.stdout)}


def one_line_error(r: subprocess.CompletedProcess[str], code: int, text: str) -> None:
    assert r.returncode == code, (r.stdout, r.stderr)
    err = r.stderr.strip()
    assert text in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_the_entry_point_is_the_same_main(sitl: SitlProcess) -> None:
    # status through the real command (python -m link_models), as a user's shell runs it
    r = subprocess.run([sys.executable, "-m", "link_models", "status", *at(sitl), "--json"],
                       capture_output=True, text=True, timeout=60, check=False)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    reply = json.loads(r.stdout)
    assert sorted(x["band"] for x in reply) == ["2g4", "40m"]
    assert all(x["sysid"] == sitl.sysid for x in reply)


def test_fault_then_status_then_clear(sitl: SitlProcess) -> None:
    r = link("fault", *at(sitl), "--band", "2g4", "blackout", "--duration", "60",
             "--direction", "down")
    assert r.returncode == 0, r.stderr
    assert "added #" in r.stdout and "blackout (down)" in r.stdout
    before = status(sitl)["2g4"]["link"]["down"]["counters"]["lost_fault"]
    time.sleep(0.3)
    s = status(sitl)
    (active,) = s["2g4"]["active"]
    assert (active["kind"], active["direction"], active["duration_s"]) == ("blackout", "down", 60)
    down = s["2g4"]["link"]["down"]
    assert down["up"] is False and down["counters"]["lost_fault"] > before
    assert s["2g4"]["link"]["up"]["up"] is True and s["40m"]["active"] == []
    text = link("status", *at(sitl))
    assert text.returncode == 0, text.stderr
    assert f"sysid {sitl.sysid} 2g4" in text.stdout and "DOWN" in text.stdout
    assert "active: #" in text.stdout and "RSSI" in text.stdout and "SNR" in text.stdout

    r = link("fault", *at(sitl), "--band", "2g4", "clear")
    assert r.returncode == 0, r.stderr
    assert "cleared 1" in r.stdout and "no faults" in r.stdout
    assert status(sitl)["2g4"]["active"] == []


@pytest.mark.parametrize(("args", "kind", "field", "value"), [
    (["degrade", "--extra-loss-db", "12", "--extra-latency", "0.05"], "degrade",
     "extra_loss_db", 12.0),
    (["corrupt", "--probability", "0.5", "--bit-flips", "2"], "corrupt", "bit_flips", 2),
    (["duplicate", "--delay", "0.01"], "duplicate", "delay_s", 0.01),
    (["reorder", "--probability", "0.3", "--delay", "0.2"], "reorder", "delay_s", 0.2),
    (["bandwidth", "--bit-rate", "2400"], "bandwidth", "bit_rate_bps", 2400.0),
    (["blackout", "--after", "30", "--duration", "1"], "blackout", "duration_s", 1.0),
])
def test_every_kind_through_the_cli(sitl: SitlProcess, args: list[str], kind: str,
                                    field: str, value: object) -> None:
    r = link("fault", *at(sitl), "--band", "40m", *args, "--json")
    assert r.returncode == 0, r.stderr
    reply = json.loads(r.stdout)
    (fault,) = reply["pending"] if "--after" in args else reply["active"]
    assert fault["kind"] == kind and fault[field] == value
    assert link("fault", *at(sitl), "--band", "40m", "clear", "--kind", kind).returncode == 0
    assert status(sitl)["40m"]["active"] == status(sitl)["40m"]["pending"] == []


def test_refusals_are_one_line_and_exit_1(sitl: SitlProcess) -> None:
    one_line_error(link("fault", *at(sitl), "--band", "2g4", "clear", "--id", "999"), 1,
                   "refused by sysid 3: no fault with id 999")
    one_line_error(link("fault", "--zenoh-connect", sitl.zenoh_endpoint, "--sysid", "77",
                        "--band", "2g4", "blackout"), 1, "no SITL with sysid 77 answered")


def test_a_missing_sitl_is_one_line_and_exit_1() -> None:
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = link("status", "--zenoh-connect", f"tcp/127.0.0.1:{port}", "--timeout", "1")
    one_line_error(r, 1, "no SITL answered at tcp/127.0.0.1:")
    one_line_error(link("fault", "--zenoh-connect", f"tcp/127.0.0.1:{port}", "--band", "2g4",
                        "blackout", "--timeout", "1"), 1, "no SITL answered")


@pytest.mark.parametrize(("args", "reason"), [
    (["fault", "--band", "5g", "blackout"], "invalid choice: '5g'"),
    (["fault", "--band", "2g4", "sunspots"], "invalid choice: 'sunspots'"),
    (["fault", "--band", "2g4", "blackout", "--duration", "-2"], "duration_s must be > 0"),
    (["fault", "--band", "2g4", "corrupt", "--bit-rate", "10"], "does not apply"),
    (["fault", "--band", "2g4", "clear", "--duration", "3"], "clear takes"),
    (["fault", "--band", "2g4", "blackout", "--id", "3"], "go with KIND clear"),
    (["fault", "--band", "2g4", "blackout", "--after", "-1"], "--after must be within 0..3600 s"),
    (["status", "--instance", "500"], "--instance must be within 0..99"),
    (["status", "--zenoh-connect", "nowhere"], "expected a zenoh endpoint"),
])
def test_usage_mistakes_are_one_line_and_exit_2(args: list[str], reason: str) -> None:
    one_line_error(link(*args), 2, reason)


def _free_instance() -> int:
    for instance in range(40, 100):
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", ZENOH_BASE_PORT + instance))
            except OSError:
                continue
            return instance
    raise RuntimeError("no free instance port")


def test_instance_addresses_the_default_endpoint(tmp_path) -> None:
    instance = _free_instance()
    proc = SitlProcess(tmp_path / "s", speedup=5.0, sysid=1 + instance)
    i = proc.args.index("--zenoh-listen")
    del proc.args[i:i + 2]  # listen where instance I does by default
    proc.args += ["--instance", str(instance)]
    with proc:
        deadline = time.monotonic() + 10.0  # logged just after the endpoints line
        while not any(f"listening on tcp/127.0.0.1:{ZENOH_BASE_PORT + instance}" in line
                      for line in proc.log_lines):
            assert time.monotonic() < deadline, proc.log_lines
            time.sleep(0.02)
        r = link("fault", "--instance", str(instance), "--band", "40m", "degrade",
                 "--loss-probability", "0.5")  # sysid defaults to 1 + instance
        assert r.returncode == 0, r.stderr
        r = link("status", "--instance", str(instance), "--json")
        assert r.returncode == 0, r.stderr
        (s40,) = [x for x in json.loads(r.stdout) if x["band"] == "40m"]
        assert s40["sysid"] == 1 + instance and s40["active"][0]["loss_probability"] == 0.5
