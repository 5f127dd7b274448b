"""``amphib-link budget`` (and the commands not built yet)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from link_models.cli import main


def test_budget_prints_the_budget_line_by_line(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["budget", "--band", "40m", "--water", "fresh", "--depth", "2", "--distance",
               "10"])
    out = capsys.readouterr().out
    assert rc == 0
    for label in ("transmit power", "spreading loss (Friis)", "interface loss (air to water)",
                  "water attenuation", "received power", "noise floor", "SNR", "margin",
                  "packet error rate", "downlink (vehicle to ground)",
                  "uplink (ground to vehicle)"):
        assert label in out
    assert "40.68 MHz" in out and "2 m deep" in out


def test_budget_json_matches_the_api(capsys: pytest.CaptureFixture[str]) -> None:
    from link_models.budget import LinkGeometry, link_budget
    from link_models.media import medium

    assert main(["budget", "--band", "2g4", "--height", "5", "--distance", "80",
                 "--direction", "down", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    (b,) = data["budgets"]
    expect = link_budget("2g4", LinkGeometry.at(80.0, height_m=5.0), medium("fresh"), "down")
    assert b["per"] == pytest.approx(expect.per)
    assert 0.4 < b["per"] < 0.6  # the calibration point


@pytest.mark.parametrize(("argv", "reason"), [
    (["budget", "--band", "5g"], "unknown band '5g'"),
    (["budget", "--band", "40m", "--water", "lava"], "unknown water type 'lava'"),
    (["budget", "--band", "40m", "--depth", "-1"], "--depth must be >= 0"),
    (["budget", "--band", "40m", "--depth", "1", "--height", "1"], "not allowed with"),
    (["budget", "--band", "40m", "--distance", "x"], "not a number"),
    (["budget"], "--band"),
    (["budget", "--band", "40m", "--temperature", "90"], "temperature"),
    (["budget", "--band", "40m", "--ground-height", "0"], "height must be > 0"),
])
def test_mistakes_are_one_line_and_exit_2(argv: list[str], reason: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert reason in err
    assert len(err.splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize(("command", "missing"), [("fault", "--band, KIND"),
                                                  ("relay", "--band, --vehicle, --ground")])
def test_other_commands_say_what_is_missing(command: str, missing: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    assert main([command, "--sysid", "1"]) == 2
    err = capsys.readouterr().err
    assert f"the following arguments are required: {missing}" in err
    assert len(err.strip().splitlines()) == 1


def test_python_dash_m() -> None:
    r = subprocess.run([sys.executable, "-m", "link_models", "budget", "--band", "2g4",
                        "--depth", "0.05", "--distance", "5", "--water", "sea"],
                       capture_output=True, text=True, timeout=60, check=False)
    assert r.returncode == 0, r.stderr
    assert "sea water" in r.stdout
