"""Files as users bring them (issue 13): formats by content, .txt, numbering gaps and CRLF,
convert against validate, the packs on the command line, jumps, and the exit status of every
``python -m missions`` subcommand on bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from missions import (
    NE,
    Jump,
    Phase,
    PlanError,
    Speeds,
    VehicleOptions,
    Waypoint,
    convert_file,
    dumps_toml,
    dumps_wpl,
    estimate,
    load,
    load_ready,
    loads_toml,
    mission_items,
    read,
    ready_plans,
    save,
    sniff,
    to_missions,
    validate,
)
from missions.__main__ import main
from protocols.base import mavlink as mav
from protocols.mission import MissionItem

HOME = "0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t51.746300\t-1.258500\t56.000000\t1"


def _wpl(*lines: str, crlf: bool = False) -> str:
    text = "QGC WPL 110\n" + "\n".join((HOME, *lines)) + "\n"
    return text.replace("\n", "\r\n") if crlf else text


def _wp(index: int, north_m: float, alt: float = 5.0, command: int = 16,
        p1: float = 0.0, p2: float = 0.0) -> str:
    lat = 51.7463 + north_m / 111_320.0
    return (f"{index}\t0\t3\t{command}\t{p1:f}\t{p2:f}\t0.000000\t0.000000\t{lat:.8f}\t"
            f"-1.25850000\t{alt:f}\t1")


TAKEOFF = "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t5\t1"


# -- formats --------------------------------------------------------------------------------------


def test_a_txt_file_is_read_as_wpl(tmp_path: Path) -> None:
    path = tmp_path / "mission.txt"
    path.write_text(_wpl(TAKEOFF, _wp(2, 6.0), "3\t0\t3\t21\t0\t0\t0\t0\t51.7463\t-1.2585\t0\t1"))
    report = validate(path)
    assert report.ok and not report.warnings
    assert [type(i).__name__ for i in report.plan.phases[0].items] == ["Command", "Waypoint",
                                                                        "Land"]
    assert len(mission_items(path)) == 4
    for ext in (".mission", ".waypoints"):
        other = path.with_suffix(ext)
        other.write_text(path.read_text())
        assert load(other).phases[0].items == report.plan.phases[0].items


def test_a_txt_that_is_not_wpl_is_one_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "notes.txt"
    path.write_text("buy milk\nfly the bridge on Tuesday\n")
    with pytest.raises(PlanError) as info:
        read(path)
    assert str(info.value) == (
        f"{path}:1: not a mission file: a .txt mission is QGC WPL 110 text, as ArduPilot, "
        "MAVProxy and Mission Planner write it (its first line 'QGC WPL 110'), but the first "
        "line is 'buy milk'")
    path.write_text("")
    with pytest.raises(PlanError, match="but the first line is empty"):
        read(path)


def test_content_wins_over_the_extension_with_one_warning(tmp_path: Path) -> None:
    wpl = _wpl(TAKEOFF, _wp(2, 6.0), "3\t0\t3\t21\t0\t0\t0\t0\t51.7463\t-1.2585\t0\t1")
    plan_file = tmp_path / "really-waypoints.plan"
    plan_file.write_text(wpl)
    report = validate(plan_file)
    assert [str(w) for w in report.warnings] == [
        f"{plan_file}:1: warning: the file's content is a QGC WPL 110 waypoints file, not a "
        "QGroundControl plan (JSON) as its extension .plan says: read as a QGC WPL 110 "
        "waypoints file"]
    json_file = tmp_path / "really-plan.waypoints"
    save(report.plan, tmp_path / "x.plan")
    json_file.write_text((tmp_path / "x.plan").read_text())
    assert [w.message.split(":")[0] for w in validate(json_file).warnings] == [
        "the file's content is a QGroundControl plan (JSON), not a QGC WPL 110 waypoints file "
        "as its extension .waypoints says"]
    toml_txt = tmp_path / "smoke.txt"
    toml_txt.write_text(ready_plans()["smoke"].read_text())
    assert load(toml_txt) == load_ready("smoke")
    # an unknown extension with a known content is read without a word
    (tmp_path / "m.json").write_text((tmp_path / "x.plan").read_text())
    assert validate(tmp_path / "m.json").ok
    with pytest.raises(PlanError, match=r"unknown file type '\.kml', and the content is none of"):
        sniff("hello", "m.kml")


def test_an_old_qgroundcontrol_mission_file_says_what_to_do(tmp_path: Path) -> None:
    path = tmp_path / "old.mission"
    path.write_text(json.dumps({"fileType": "Mission", "version": 2, "items": []}))
    with pytest.raises(PlanError) as info:
        read(path)
    assert "a QGroundControl 3 .mission file (fileType 'Mission')" in str(info.value)
    assert "save it as a .plan" in str(info.value)


def test_writing_txt_and_mission_gives_wpl(tmp_path: Path) -> None:
    plan = load_ready("smoke")
    written = save(plan, tmp_path / "s.txt", phase=0)
    assert written[0].read_text().startswith("QGC WPL 110\n")
    assert mission_items(written[0]) == to_missions(plan)[0].items
    (out,) = save(plan, tmp_path / "s.mission", phase=1)
    assert mission_items(out) == to_missions(plan)[1].items


# -- gaps, CRLF: one warning each -----------------------------------------------------------------


def test_a_gap_and_crlf_are_one_warning_each(tmp_path: Path) -> None:
    # Mission Planner on Windows, after an item was deleted by hand: seq 3 is missing, and
    # 40 lines follow the gap (each used to be its own "out of order" error)
    later = [_wp(k + 1, 6.0 + 0.1 * (k % 5), 5.0) for k in range(3, 43)]
    text = _wpl(TAKEOFF, _wp(2, 6.0), *later,
                "44\t0\t3\t21\t0\t0\t0\t0\t51.7463\t-1.2585\t0\t1", crlf=True)
    path = tmp_path / "gap.waypoints"
    path.write_bytes(text.encode())
    report = read(path, vehicle=VehicleOptions(all_aerial_mah=5000.0))
    assert report.ok
    assert [str(w) for w in report.warnings] == [
        f"{path}:1: warning: the file has Windows (CRLF) line ends: read as usual (files "
        "written here end lines with LF)",
        f"{path}:5: warning: the items are not numbered 0, 1, 2, ... in file order (INDEX 4 "
        "where 3 was next; 40 more lines are off): they are numbered in file order, as "
        "MAVProxy and ArduPilot's tools read them"]
    items = mission_items(path)
    assert [i.seq for i in items] == list(range(44))  # as MAVWPLoader numbers them


def test_a_gap_before_a_jump_target_is_said_at_the_jump(tmp_path: Path) -> None:
    jump = "6\t0\t2\t177\t4\t1\t0\t0\t0\t0\t0\t1"
    text = _wpl(TAKEOFF, _wp(2, 6.0), _wp(4, 7.0), _wp(5, 8.0), jump,
                "7\t0\t3\t21\t0\t0\t0\t0\t51.7463\t-1.2585\t0\t1")
    path = tmp_path / "g.waypoints"
    path.write_text(text)
    report = read(path, vehicle=VehicleOptions(all_aerial_mah=5000.0))
    said = [str(w) for w in report.warnings]
    assert said[1] == (f"{path}:7: items[5]: warning: this DO_JUMP goes to seq 4, as MAVProxy "
                       "would upload it, but the item the file numbers 4 is seq 3 now: check "
                       "that it jumps where it should")
    assert len(said) == 2
    # the jump is kept as MAVProxy uploads it: to seq 4
    assert mission_items(path)[5].param1 == 4.0


def test_one_bad_line_is_one_error_however_many_follow() -> None:
    from missions.wpl import read_wpl

    lines = [_wp(k, 5.0) for k in range(1, 300)]
    lines[9] = "10\t0\t3\t16\tzero\t0\t0\t0\t51.7463\t-1.2585\t5\t1"
    with pytest.raises(PlanError) as info:
        read_wpl(_wpl(*lines), "f")
    assert [str(i) for i in info.value.issues] == ["f:12: P1 'zero' is not a number"]


# -- convert against validate ---------------------------------------------------------------------


def _ten_minute_mission(path: Path) -> None:
    # there and back along a 75 m line at 10 m, 4 times: about 10 minutes at 3 m/s
    legs = []
    seq = 2
    for _ in range(4):
        for north in (75.0, 0.0) * 3:
            legs.append(_wp(seq, north, 10.0))
            seq += 1
    legs.append(f"{seq}\t0\t3\t21\t0\t0\t0\t0\t51.7463\t-1.2585\t0\t1")
    path.write_text(_wpl(TAKEOFF, *legs))


def test_a_ten_minute_mission_converts_with_warnings(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "long.txt"
    _ten_minute_mission(src)
    report = read(src)
    air = report.estimate.totals()["vehicle"][0]
    assert 540 < air.time_s < 720
    assert main(["convert", str(src), str(tmp_path / "long.plan")]) == 0
    out, err = capsys.readouterr()
    assert out == f"wrote {tmp_path / 'long.plan'}\n"
    lines = err.splitlines()
    assert lines[0].startswith(f"{src}: phases[0]: warning: battery budget exceeded by the "
                               "end of this phase: the aerial pack (400 mAh)")
    assert "--aerial-mah" in lines[0]
    assert all(": warning: " in line for line in lines)
    assert mission_items(tmp_path / "long.plan")[1:] == mission_items(src)[1:]
    # validate is where it is an error, and a big enough pack makes it valid
    assert main(["validate", str(src)]) == 2
    _, err = capsys.readouterr()
    assert err.splitlines()[0].startswith(f"{src}: phases[0]: battery budget exceeded")
    assert main(["validate", str(src), "--aerial-mah", "10000"]) == 0
    out, _ = capsys.readouterr()
    assert "(10000 mAh pack;" in out


def test_our_own_exports_convert_back(tmp_path: Path) -> None:
    # the black-box plan's phases as .waypoints: each phase alone is far beyond the default
    # 400 mAh pack, and converting each back to .plan still works
    (first, *rest) = convert_file(ready_plans()["blackbox_search"], tmp_path / "b.waypoints"
                                  ).written
    for path in (first, *rest):
        done = convert_file(path, path.with_suffix(".plan"))
        assert mission_items(done.written[0]) == mission_items(path)
    assert any("battery budget" in i.message for i in read(first).errors)


def test_structural_problems_stay_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.waypoints"
    bad.write_text(_wpl("1\t0\t3\t16\t0\t0\t0\t0\tnorth\t-1.2585\t5\t1"))
    with pytest.raises(PlanError, match="X 'north' is not a number"):
        convert_file(bad, tmp_path / "out.plan")
    assert not (tmp_path / "out.plan").exists()
    home = tmp_path / "home.waypoints"
    home.write_text("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t91\t0\t0\t1\n")
    with pytest.raises(PlanError):
        convert_file(home, tmp_path / "out.plan")
    plan = tmp_path / "ghost.toml"
    plan.write_text(ready_plans()["smoke"].read_text().replace(
        'name = "hop-out"', 'name = "hop-out"\nvehicle = "ghost"'))
    with pytest.raises(PlanError, match="cannot translate the plan to MAVLink"):
        convert_file(plan, tmp_path / "out.plan")


# -- the packs ------------------------------------------------------------------------------------


def test_pack_options_and_the_vehicle_file(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "long.txt"
    _ten_minute_mission(src)
    vehicle = tmp_path / "vehicle.toml"
    vehicle.write_text('[vehicle]\nname = "big"\naerial_battery = "12 Ah"\n'
                       "aquatic_battery_mah = 300\n")
    assert main(["validate", str(src), "--vehicle", str(vehicle)]) == 0
    out, _ = capsys.readouterr()
    assert out.splitlines()[1].startswith("  big: in the air ")
    assert "(12000 mAh pack;" in out and "(300 mAh pack;" in out
    # the options apply after the file
    assert main(["validate", str(src), "--vehicle", str(vehicle), "--aerial-mah", "400"]) == 2
    capsys.readouterr()
    # a plan's own vehicle: the keys given replace its
    report = validate(ready_plans()["bridge_inspection"],
                      vehicle=VehicleOptions(aerial_battery_mah=1000.0))
    assert report.plan.vehicles[0].name == "amphib"
    assert report.plan.vehicles[0].aerial_battery_mah == 1000.0
    assert report.plan.vehicles[0].aquatic_battery_mah == 120.0


def test_a_bad_vehicle_file_is_one_line_per_problem(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    vehicle = tmp_path / "v.toml"
    vehicle.write_text('[vehicle]\naerial_battery_mah = -3\nwings = 2\n')
    assert main(["validate", "smoke", "--vehicle", str(vehicle)]) == 2
    _, err = capsys.readouterr()
    assert err.splitlines() == [
        f"{vehicle}:2: vehicle: aerial_battery_mah = -3 mAh is out of range: must be above 0 "
        "and at most 100000 mAh",
        f"{vehicle}:3: vehicle: unknown key 'wings' in vehicle: the format has no such key, and "
        "ignoring it could silently change the plan"]
    assert main(["validate", "smoke", "--vehicle", str(tmp_path / "none.toml")]) == 2
    assert "cannot read the vehicle file" in capsys.readouterr().err
    assert _status(["validate", "smoke", "--aerial-mah", "-1"]) == 2
    assert "a pack's capacity is a positive number" in capsys.readouterr().err


def test_a_vehicle_file_must_name_one_of_several(tmp_path: Path) -> None:
    text = ready_plans()["smoke"].read_text().replace("[vehicle]", "[[vehicles]]")
    text = text.replace("[home]", '[[vehicles]]\nname = "two"\nsysid = 2\n\n[home]')
    for phase in ("hop-out", "dip", "hop-home"):
        text = text.replace(f'name = "{phase}"', f'name = "{phase}"\nvehicle = "amphib"')
    plan = tmp_path / "two.toml"
    plan.write_text(text)
    assert validate(plan).ok
    with pytest.raises(PlanError, match=r"the plan has 2 vehicles .* must name the one"):
        validate(plan, vehicle=VehicleOptions(aerial_battery_mah=900.0))
    named = validate(plan, vehicle=VehicleOptions(name="two", aerial_battery_mah=900.0))
    assert [v.aerial_battery_mah for v in named.plan.vehicles] == [400.0, 900.0]


# -- jumps ----------------------------------------------------------------------------------------


def test_a_jump_keeps_its_target_item_when_the_seqs_move() -> None:
    land = '  { type = "land", north_m = 9.0, east_m = 0.0, note = "on the water, 6 m past'
    text = ready_plans()["smoke"].read_text().replace(
        land, '  { type = "waypoint", north_m = 4.0, east_m = 0.0, alt_m = 1.0 },\n'
              '  { type = "jump", to_item = 0, repeat = 1 },\n' + land, 1)
    assert "jump" in text
    plan = loads_toml(text, "j.toml", strict=False).plan
    hop = plan.phases[0]
    assert hop.items[2] == Jump(to_item=0, repeat=1)
    (first, *_) = to_missions(plan)
    jump = first.items[first.seq_of(2)]
    assert (jump.command, jump.param1, jump.param2) == (mav.MAV_CMD_DO_JUMP, first.seq_of(0),
                                                        1.0)
    # a speed added before the items moves every seq: the jump follows its item
    faster = plan.__class__(**{**plan.__dict__, "phases": (
        Phase(hop.name, hop.medium, hop.items, Speeds(speed_m_s=2.0, up_m_s=1.0)),
        *plan.phases[1:])})
    (moved, *_) = to_missions(faster)
    assert moved.seq_of(0) == first.seq_of(0) + 2
    assert moved.items[moved.seq_of(2)].param1 == moved.seq_of(0)
    # the TOML form keeps the jump, and the estimate flies the loop once more: the takeoff
    # (skipped in the air) and the waypoint again
    assert loads_toml(dumps_toml(plan), strict=False).plan == plan
    legs = estimate(plan).phases[0].legs
    assert legs[2].kind == "jump" and legs[2].duration_s == 0.0  # 4 m back: already there
    again = estimate(replace(plan, phases=(replace(hop, items=(
        hop.items[0], hop.items[1], Waypoint(position=NE(2.0, 0.0), alt_m=1.0),
        Jump(to_item=1, repeat=2), *hop.items[3:])), *plan.phases[1:])))
    loop = again.phases[0].legs[3]
    assert loop.kind == "jump" and len(loop.segments) == 4  # twice more: 4 m N, 2 m N
    assert loop.duration_s > 2 * (again.phases[0].legs[2].duration_s)


def test_qgroundcontrol_jumps_name_their_target_by_do_jump_id(tmp_path: Path) -> None:
    src = tmp_path / "j.waypoints"
    src.write_text(_wpl(TAKEOFF, _wp(2, 6.0), _wp(3, 7.0), "4\t0\t2\t177\t2\t1\t0\t0\t0\t0\t0\t1",
                        "5\t0\t3\t21\t0\t0\t0\t0\t51.7463\t-1.2585\t0\t1"))
    convert_file(src, tmp_path / "j.plan")
    doc = json.loads((tmp_path / "j.plan").read_text())
    # QGroundControl numbers the items' doJumpIds its own way (a survey takes several):
    # renumber them from 10, the jump naming its target's id
    for k, item in enumerate(doc["mission"]["items"]):
        item["doJumpId"] = 10 + k
    doc["mission"]["items"][3]["params"][0] = 11
    (tmp_path / "q.plan").write_text(json.dumps(doc))
    assert mission_items(tmp_path / "q.plan")[4].param1 == 2.0  # seq 2, the item with id 11
    doc["mission"]["items"][3]["params"][0] = 99
    (tmp_path / "q.plan").write_text(json.dumps(doc))
    report = read(tmp_path / "q.plan")
    assert any("goes to doJumpId 99, which no item has" in w.message for w in report.warnings)


# -- the command line -----------------------------------------------------------------------------


def test_exit_status_of_every_subcommand_on_bad_input(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[metadata]\nname = 3\n")
    cases: list[tuple[list[str], int, str]] = [
        ([], 2, "the following arguments are required: COMMAND"),
        (["frobnicate"], 2, "invalid choice: 'frobnicate'"),
        (["validate"], 2, "the following arguments are required: PLAN"),
        (["validate", str(tmp_path / "missing.toml")], 2,
         "there is no such file (a ready plan may be named instead: blackbox_search, "
         "bridge_inspection, pipeline_inspection, smoke)"),
        (["validate", "nosuchplan"], 2, "a ready plan may be named instead"),
        (["validate", str(bad)], 2, "name must be a string"),
        (["validate", "smoke", "--medium", "space"], 2, "invalid choice: 'space'"),
        (["convert", "smoke"], 2, "the following arguments are required: OUT"),
        (["convert", str(bad), str(tmp_path / "o.plan")], 2, "name must be a string"),
        (["convert", "smoke", str(tmp_path / "o.kml")], 2, "unknown file type '.kml'"),
        (["convert", "smoke", str(tmp_path / "o.toml"), "--phase", "1"], 2,
         "a .toml file holds the whole plan"),
        (["convert", "smoke", str(tmp_path / "o.plan"), "--phase", "9"], 2,
         "phase 9 does not exist"),
        (["convert", "smoke", str(tmp_path / "no-dir" / "o.toml")], 1, "cannot write the file"),
        (["plans", "extra"], 2, "unrecognized arguments: extra"),
    ]
    for argv, status, said in cases:
        assert _status(argv) == status, argv
        err = capsys.readouterr().err
        assert said in err, (argv, err)
        assert "Traceback" not in err


def _status(argv: list[str]) -> int:
    """``main``'s exit status, argparse's usage errors (SystemExit) included."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def test_exit_status_as_a_process(tmp_path: Path) -> None:
    def run(*argv: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "missions", *argv], capture_output=True,
                              text=True, timeout=120, check=False)

    version = run("--version")
    assert version.returncode == 0 and version.stdout.startswith("python -m missions ")
    assert run("plans", "x").returncode == 2
    assert run("validate", str(tmp_path / "none.txt")).returncode == 2
    unwritable = run("convert", "smoke", str(tmp_path / "none" / "x.plan"))
    assert unwritable.returncode == 1 and "Traceback" not in unwritable.stderr
    ok = run("validate", "smoke")
    assert ok.returncode == 0 and ok.stdout.startswith(
        f"{ready_plans()['smoke']}: valid: 'smoke'")


def test_quiet_and_verbose(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "long.txt"
    _ten_minute_mission(src)
    assert main(["-q", "convert", str(src), str(tmp_path / "a.plan")]) == 0
    out, err = capsys.readouterr()
    assert err == "" and out == f"wrote {tmp_path / 'a.plan'}\n"
    assert main(["-qq", "convert", str(src), str(tmp_path / "a.plan")]) == 0
    assert capsys.readouterr() == ("", "")
    assert main(["-v", "convert", str(src), str(tmp_path / "a.plan")]) == 0
    err = capsys.readouterr().err
    assert "missions: INFO:" in err and "planning error(s)" in err
    assert main(["-q", "validate", "pipeline_inspection"]) == 0
    out, err = capsys.readouterr()
    assert err == "" and out.startswith(f"{ready_plans()['pipeline_inspection']}: valid")


def test_wpl_written_here_reads_in_mavwploader(tmp_path: Path) -> None:
    from pymavlink import mavwp

    items = mission_items(Path(__file__).parent / "data" / "missions_real" /
                          "copter_spline_jump.txt")
    path = tmp_path / "m.txt"
    path.write_text(dumps_wpl(items))
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(items)
    assert [MissionItem.from_message(loader.wp(k)).command for k in range(len(items))] == [
        i.command for i in items]
