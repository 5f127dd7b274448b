"""Third-party missions where a plan path is taken: `amphib-gcs check` with the packs stated on
the command line, a plan read by its content whatever its extension, and a mission over its
battery budget still usable as a SITL's world."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from firmware_sim.cli import _plan_world
from gcs.cli import main
from missions.ready import ready_plans

REAL = Path(__file__).parent / "data" / "missions_real"
LOITER = REAL / "copter_loiter_turns.txt"  # ArduCopter autotest style: minutes of flight


def test_check_a_real_mission_needs_its_packs_stated(capsys: pytest.CaptureFixture[str]):
    assert main(["check", str(LOITER)]) == 2
    err = capsys.readouterr().err
    assert "battery budget exceeded" in err and "--aerial-mah" in err
    assert main(["check", str(LOITER), "--aerial-mah", "5000"]) == 0
    out = capsys.readouterr().out
    assert out.strip()  # the prediction's table


def test_check_refuses_a_bad_pack_option_in_one_line(capsys: pytest.CaptureFixture[str]):
    assert main(["check", str(LOITER), "--aerial-mah", "-5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--aerial-mah" in err[0] and "Traceback" not in err[0]


def test_a_plan_named_txt_is_read_as_the_plan_it_is(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]):
    plan = tmp_path / "smoke.txt"
    shutil.copy(ready_plans()["smoke"], plan)
    assert main(["check", str(plan)]) == 0
    err = capsys.readouterr().err
    assert "content is a TOML plan" in err and "read as a TOML plan" in err  # one warning

def test_a_mission_over_its_budget_is_still_a_world():
    world, home, _antennas, why = _plan_world(str(LOITER), None)
    assert why is None and world is not None and home is not None


HOP = REAL / "mission_planner_hop_crlf.waypoints"  # Mission Planner style: CRLF, 37 s of flight


def test_fly_a_third_party_mission_with_its_pack_stated(capsys: pytest.CaptureFixture[str]):
    assert main(["fly", str(HOP), "--lockstep", "--no-zenoh", "-q"]) == 2
    err = capsys.readouterr().err.splitlines()
    # each problem on its own line, located, the warning apart: not one joined line
    assert len(err) == 2
    assert err[0].startswith(f"{HOP}: phases[0]: battery budget exceeded")
    assert err[1].startswith(f"{HOP}:1: warning: the file has Windows (CRLF) line ends")
    assert main(["fly", str(HOP), "--lockstep", "--no-zenoh", "-q", "--aerial-mah", "1500"]) == 0
    assert "completed" in capsys.readouterr().out
