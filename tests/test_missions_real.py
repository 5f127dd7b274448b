"""Mission files as the ecosystem writes them (tests/data/missions_real/, README there): every
one converts to .plan, .toml and back to WPL with every item's command, frame, parameters and
position kept, and validates to either a valid plan or one located line per problem.

Before this (issue 13) none of the 19 converted (each was refused at its first command the
plan format had no item for, or for a gap in its numbering, or for the battery), and none
validated; now all convert, and with a 5 Ah aerial pack 9 validate (the others ask for what
this vehicle cannot do: terrain frames, 50 m depths, 13 m/s, no takeoff), pinned below.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from missions import VehicleOptions, convert_file, mission_items, read
from missions.__main__ import main
from protocols.mission import MissionItem

DATA = Path(__file__).parent / "data" / "missions_real"
FILES = sorted(p for p in DATA.iterdir() if p.suffix in (".txt", ".waypoints", ".mission",
                                                           ".plan"))
PACK = VehicleOptions(all_aerial_mah=5000.0)
VALID_WITH_5_AH = {
    "copter_avc_holds_speed.txt", "copter_loiter_turns.txt", "copter_nav_delay.txt",
    "copter_takeoff_yaw_rtl.txt", "mavproxy_saved_square.waypoints",
    "mission_planner_hop_crlf.waypoints", "qgc_old_layout_v1_sections.plan",
    "qgc_px4_square.plan", "survey_camera.mission"}


def _same(a: tuple[MissionItem, ...], b: tuple[MissionItem, ...]) -> None:
    """The same mission: every item after home exactly (its current flag aside), and home's
    position and altitude."""
    assert len(a) == len(b)
    assert (a[0].x, a[0].y, a[0].z) == (b[0].x, b[0].y, b[0].z)
    for x, y in zip(a[1:], b[1:], strict=True):
        assert replace(x, current=0) == replace(y, current=0)


def test_there_are_enough_files_of_every_kind() -> None:
    names = [p.name for p in FILES]
    assert len(names) >= 12
    assert {p.suffix for p in FILES} == {".txt", ".waypoints", ".mission", ".plan"}
    assert (DATA / "README.md").is_file()


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_every_file_converts_and_comes_back(path: Path, tmp_path: Path) -> None:
    original = mission_items(path)
    first = convert_file(path, tmp_path / "a.plan")
    assert first.written == (tmp_path / "a.plan",)
    _same(mission_items(tmp_path / "a.plan"), original)
    convert_file(tmp_path / "a.plan", tmp_path / "a.toml")
    convert_file(tmp_path / "a.toml", tmp_path / "a.txt")
    _same(mission_items(tmp_path / "a.txt"), original)
    # and straight to TOML, with north/east positions
    convert_file(path, tmp_path / "b.toml", local=True)
    convert_file(tmp_path / "b.toml", tmp_path / "b.waypoints")
    _same(mission_items(tmp_path / "b.waypoints"), original)


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_every_file_validates_or_says_each_problem_once(path: Path) -> None:
    report = read(path, vehicle=PACK)
    assert report.ok == (path.name in VALID_WITH_5_AH), report.errors
    items = len(mission_items(path))
    # one problem per real problem: never more errors than the items could each have a
    # couple of, and each located in the file (a line or an item)
    assert len(report.errors) <= 2 * items
    for issue in report.issues:
        assert issue.source == str(path)
        assert issue.line is not None or issue.path, issue
        assert "\n" not in str(issue)
    keys = [(i.line, i.path, i.message) for i in report.issues]
    assert len(keys) == len(set(keys)), "a problem said twice"


def test_the_command_line_on_every_file(tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    valid = 0
    for path in FILES:
        code = main(["validate", str(path), "--aerial-mah", "5000"])
        out, err = capsys.readouterr()
        assert code in (0, 2), err
        valid += code == 0
        target = tmp_path / f"{path.stem}.plan"
        assert main(["convert", str(path), str(target)]) == 0
        out, err = capsys.readouterr()
        assert out == f"wrote {target}\n"
        assert all(": warning: " in line for line in err.splitlines()), err
    assert valid == len(VALID_WITH_5_AH)
    # as a process: the same, never a traceback
    for name in ("sub_dive_mission.txt", "qgc_arducopter_altitude_modes.plan"):
        run = subprocess.run([sys.executable, "-m", "missions", "validate", str(DATA / name)],
                             capture_output=True, text=True, timeout=120, check=False)
        assert run.returncode == 2 and run.stdout == ""
        assert "Traceback" not in run.stderr and run.stderr.count("\n") >= 2


def test_what_the_files_are_read_as() -> None:
    gap = read(DATA / "copter_loop_numbering_gap.txt")
    said = [str(w) for w in gap.warnings if "numbered" in w.message]
    assert said == [f"{DATA / 'copter_loop_numbering_gap.txt'}:5: warning: the items are not "
                    "numbered 0, 1, 2, ... in file order (INDEX 4 where 3 was next): they are "
                    "numbered in file order, as MAVProxy and ArduPilot's tools read them"]
    crlf = read(DATA / "mission_planner_hop_crlf.waypoints", vehicle=PACK)
    assert [w.message for w in crlf.warnings] == [
        "the file has Windows (CRLF) line ends: read as usual (files written here end lines "
        "with LF)"]
    sub = read(DATA / "sub_dive_mission.txt")
    assert sub.plan.phases[0].medium.value == "aquatic"  # its NAV_LAND does not make it aerial
    jump = read(DATA / "plane_takeoff_pitch_jump.txt", vehicle=PACK)
    loops = [leg for leg in jump.estimate.phases[0].legs if leg.kind == "jump"]
    assert len(loops) == 1 and loops[0].duration_s > 1000  # twice round the 2 km box


def test_a_speed_the_firmware_caps_is_a_warning_not_a_refusal() -> None:
    # ArduPilot's autotest asks for 4-16 m/s; the vehicle flies the mission at its 3 m/s
    # WPNAV_SPEED cap, so validate says so and passes it (with a pack big enough for it)
    path = DATA / "copter_change_speed.txt"
    report = read(path, vehicle=VehicleOptions(all_aerial_mah=10_000.0))
    assert report.ok, report.errors
    capped = [w for w in report.warnings if "the firmware caps it to 3 m/s" in w.message]
    assert len(capped) == 4 and all(w.line is not None for w in capped)
