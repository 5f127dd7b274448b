"""``amphib-link`` keeps the project's command-line conventions (``protocols.console``): 0 done,
1 the operation failed, 2 a usage mistake or bad input, each one line on stderr; ``--version``
and ``-v``/``-q`` on every command."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from firmware_sim.testing import free_tcp_port, free_udp_port
from link_models.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _link(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "link_models", *args], capture_output=True,
                          text=True, timeout=60, cwd=ROOT)


def _nowhere() -> list[str]:
    """A zenoh endpoint on a free loopback port: nothing answers there."""
    return ["--zenoh-connect", f"tcp/127.0.0.1:{free_tcp_port()}", "--timeout", "0.5"]




MISTAKES = [
    ((), 2, "amphib-link: no command given"),
    (("transmogrify",), 2, "invalid choice: 'transmogrify'"),
    (("budget",), 2, "the following arguments are required: --band"),
    (("budget", "--band", "5g"), 2, "--band: unknown band '5g'"),
    (("budget", "--band", "2g4", "--depth", "-1"), 2, "--depth must be >= 0 m"),
    (("budget", "--band", "2g4", "--distance", "nan"), 2, "is not a finite number"),
    (("relay", "--band", "2g4", "--vehicle", "x", "--ground", "y"), 2, "--vehicle 'x'"),
    (("relay", "--band", "2g4"), 2, "the following arguments are required: --vehicle"),
    (("fault", "--band", "2g4", "nuke"), 2, "argument KIND: invalid choice: 'nuke'"),
    (("fault", "--band", "2g4", "degrade", "--probability", "2"), 2, "probability"),
    (("status", "--instance", "-1"), 2, "--instance must be within 0..99"),
    (("status", "--zenoh-connect", "nonsense"), 2, "expected a zenoh endpoint"),
    (("fault", "--band", "2g4", "blackout", "*nowhere"), 1, "no SITL answered at tcp/127.0.0.1"),
    (("status", "*nowhere"), 1, "no SITL answered at tcp/127.0.0.1"),
]


@pytest.mark.parametrize(("args", "code", "says"), MISTAKES,
                         ids=[" ".join(a) or "(none)" for a, _c, _s in MISTAKES])
def test_every_command_says_a_mistake_in_one_line_with_the_right_code(
        args: tuple[str, ...], code: int, says: str,
        capsys: pytest.CaptureFixture[str]) -> None:
    # In this process (main(argv), as the entry point calls it): a process per case cost a
    # second of imports each; test_the_entry_point_is_the_same_main runs the real one.
    argv: list[str] = []
    for a in args:
        argv += _nowhere() if a == "*nowhere" else [a]
    returned = main(argv)
    out, err = capsys.readouterr()
    assert returned == code, (returned, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], err
    assert lines[0].startswith("amphib-link") and "Traceback" not in err
    assert out == ""


def test_the_entry_point_is_the_same_main() -> None:
    # a mistake through the real command (python -m link_models), as a user's shell sees it
    done = _link("budget", "--band", "5g")
    assert done.returncode == 2 and done.stdout == "", done
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr, done.stderr
    assert done.stderr.startswith("amphib-link") and "--band: unknown band '5g'" in done.stderr


def test_version_and_the_standard_options_on_every_command(
        capsys: pytest.CaptureFixture[str]) -> None:
    done = _link("--version")
    assert done.returncode == 0 and done.stdout.startswith("amphib-link "), done
    for command in ("budget", "relay", "fault", "status"):
        with pytest.raises(SystemExit) as exited:  # argparse's --help: printed, then exit 0
            main([command, "--help"])
        assert exited.value.code == 0, command
        helped = capsys.readouterr().out
        assert "-v, --verbose" in helped and "-q, --quiet" in helped, command


def test_budget_succeeds_with_v_or_q_before_or_after_the_command(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["budget", "--band", "40m", "--json"]) == 0
    plain = capsys.readouterr().out
    for args in (("-q", "budget", "--band", "40m", "--json"),
                 ("budget", "--band", "40m", "--json", "-v")):
        assert main(list(args)) == 0, args
        assert json.loads(capsys.readouterr().out) == json.loads(plain)


def test_relay_on_a_port_in_use_is_an_input_mistake(capsys: pytest.CaptureFixture[str]) -> None:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        code = main(["relay", "--band", "2g4", "--vehicle", f"udpin:127.0.0.1:{port}",
                     "--ground", f"udpout:127.0.0.1:{free_udp_port()}"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
