"""QGC WPL 110 and QGroundControl .plan files: our writer and reader, pymavlink's
MAVWPLoader (MAVProxy's `wp load`) both ways, and every bad-input message."""

from __future__ import annotations

import json
import math
import types
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink import mavwp

from missions import (
    PlanError,
    convert,
    dumps_qgc_plan,
    dumps_wpl,
    load,
    load_ready,
    loads_qgc_plan,
    loads_wpl,
    mission_items,
    ready_plans,
    save,
    to_missions,
)
from missions.files import format_of, loads
from missions.wpl import memory_frame
from protocols.base import mavlink as mav
from protocols.mission import MissionItem


def _bridge_items() -> list[tuple[MissionItem, ...]]:
    return [m.items for m in to_missions(load_ready("bridge_inspection"))]


def _from_loader(loader: mavwp.MAVWPLoader) -> tuple[MissionItem, ...]:
    items = (MissionItem.from_message(loader.wp(i)) for i in range(loader.count()))
    return tuple(replace(i, frame=memory_frame(i.frame)) for i in items)


# -- QGC WPL 110 --------------------------------------------------------------------------------


def test_wpl_text_is_what_mavproxy_writes() -> None:
    items = _bridge_items()[1]
    text = dumps_wpl(items)
    lines = text.splitlines()
    assert lines[0] == "QGC WPL 110"
    assert lines[1].split("\t") == ["0", "0", "0", "16", "0", "0", "0", "0", "51.74630000",
                                    "-1.25850000", "56", "1"]
    fields = lines[3].split("\t")
    assert len(fields) == 12
    assert fields[2] == "3"  # relative altitude, as MAVProxy and QGroundControl write it
    assert fields[10] == "-2.5"  # under water: negative altitude
    assert float(fields[8]) == pytest.approx(items[2].x / 1e7, abs=1e-9)  # degrees, a float


def test_wpl_round_trips_through_our_reader() -> None:
    for items in _bridge_items():
        again, lines = loads_wpl(dumps_wpl(items))
        assert again == items
        assert lines == tuple(range(2, len(items) + 2))


def test_mavwploader_reads_what_we_write(tmp_path: Path) -> None:
    for k, items in enumerate(_bridge_items()):
        path = tmp_path / f"p{k}.waypoints"
        path.write_text(dumps_wpl(items))
        loader = mavwp.MAVWPLoader()
        assert loader.load(str(path)) == len(items)
        assert _from_loader(loader) == items


def test_we_read_what_mavwploader_writes(tmp_path: Path) -> None:
    for k, items in enumerate(_bridge_items()):
        loader = mavwp.MAVWPLoader()
        for item in items:  # MAVWPLoader holds float MISSION_ITEMs (x/y in degrees)
            loader.add(item.to_message(types.SimpleNamespace(system=1, component=1),
                                       legacy=True))
        path = tmp_path / f"p{k}.waypoints"
        loader.save(str(path))
        again, _ = loads_wpl(path.read_text())
        assert len(again) == len(items)
        for a, b in zip(again, items, strict=True):
            # MAVWPLoader writes %f: 6 decimals, so latitude/longitude to 1e-6 degrees
            assert abs(a.x - b.x) <= 5 and abs(a.y - b.y) <= 5
            assert replace(a, x=b.x, y=b.y, frame=b.frame) == b
            assert memory_frame(a.frame) == b.frame


def test_mavproxy_wp_load_takes_our_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                         ) -> None:
    # MAVProxy's `wp load FILE` is MissionItemProtocolModule.load_waypoints with the wp
    # module's loader class; run it with the upload stubbed out.
    from MAVProxy.modules import mavproxy_wp
    from MAVProxy.modules.lib import mission_item_protocol

    items = _bridge_items()[1]
    path = tmp_path / "dive.waypoints"
    path.write_text(dumps_wpl(items))
    uploads: list[int] = []
    module = types.SimpleNamespace(
        wploader=mavproxy_wp.WPModule.loader_class(None)(), target_system=1,
        target_component=1, itemstype=lambda: "waypoints",
        send_all_waypoints=lambda: uploads.append(module.wploader.count()))
    mission_item_protocol.MissionItemProtocolModule.load_waypoints(module, str(path))
    assert f"Loaded {len(items)} waypoints from {path}" in capsys.readouterr().out
    assert uploads == [len(items)]
    assert _from_loader(module.wploader) == items


def test_wpl_reader_accepts_what_mavwploader_accepts() -> None:
    text = ("QGC WPL 110\n# a comment\n\n0 1 0 16 0 0 0 0 51.7463 -1.2585 56 1\n"
            "1  0  3  22  0  0  0  0  0  0  2.5  1\n")
    items, lines = loads_wpl(text)
    assert [i.command for i in items] == [16, 22]
    assert items[1].frame == mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert lines == (4, 5)


@pytest.mark.parametrize(("text", "message"), [
    ("", "f:1: not a QGC WPL 110 file: the first line is '', expected 'QGC WPL 110'"),
    ("QGC WPL 100\n", "f:1: not a QGC WPL 110 file: the first line is 'QGC WPL 100', expected "
                      "'QGC WPL 110' (QGC WPL 100 files have a different column order"),
    ("QGC WPL 110\n", "f:1: the file has no items: a mission needs at least item 0, home"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t51.7\t-1.2\t56\t1\n",
     "f:2: expected 12 tab-separated fields (INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 X Y Z "
     "AUTOCONTINUE), got 11"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t51.7\t-1.2\tfifty\t1\n",
     "f:2: Z 'fifty' is not a number"),
    ("QGC WPL 110\n0\t0\t0\tx\t0\t0\t0\t0\t51.7\t-1.2\t56\t1\n",
     "f:2: COMMAND 'x' is not a whole number"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t51.7\t-1.2\tinf\t1\n",
     "f:2: Z 'inf' is not a finite number (nan may mark one unused)"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\tnan\t-1.2\t56\t1\n",
     "f:2: X (latitude) nan is not a finite number"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t95.0\t-1.2\t56\t1\n",
     "f:2: latitude 95, longitude -1.2 is out of range (-90..90, -180..180 degrees)"),
])
def test_wpl_bad_input(text: str, message: str) -> None:
    with pytest.raises(PlanError) as info:
        loads_wpl(text, "f")
    assert str(info.value.issues[0]).startswith(message), str(info.value)


def test_every_bad_wpl_line_is_listed() -> None:
    text = ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t51.7\t-1.2\t56\t1\n1\t0\t3\t16\n"
            "2\t0\t3\t16\t0\t0\t0\t0\t51.7\t-1.2\tx\t1\n")
    with pytest.raises(PlanError) as info:
        loads_wpl(text, "f")
    assert [i.line for i in info.value.issues] == [3, 4]


# -- QGroundControl .plan -----------------------------------------------------------------------


def test_plan_json_is_what_qgroundcontrol_opens() -> None:
    items = _bridge_items()[0]
    doc = json.loads(dumps_qgc_plan(items, cruise_speed_m_s=3.0, hover_speed_m_s=3.0))
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    assert doc["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert doc["rallyPoints"] == {"points": [], "version": 2}
    mission = doc["mission"]
    assert mission["version"] == 2
    assert mission["firmwareType"] == mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert mission["vehicleType"] == mav.MAV_TYPE_QUADROTOR
    assert mission["plannedHomePosition"] == [51.7463, -1.2585, 56.0]
    assert len(mission["items"]) == len(items) - 1  # home is plannedHomePosition
    for k, entry in enumerate(mission["items"], start=1):
        assert entry["type"] == "SimpleItem"
        assert entry["doJumpId"] == k
        assert isinstance(entry["autoContinue"], bool)
        assert len(entry["params"]) == 7
        assert {"command", "frame", "params", "autoContinue"} <= set(entry)
    takeoff = next(e for e in mission["items"] if e["command"] == mav.MAV_CMD_NAV_TAKEOFF)
    assert takeoff["frame"] == mav.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert (takeoff["AltitudeMode"], takeoff["Altitude"], takeoff["AMSLAltAboveTerrain"]) == (
        1, 1.5, None)
    speed = next(e for e in mission["items"] if e["command"] == mav.MAV_CMD_DO_CHANGE_SPEED)
    assert "Altitude" not in speed and speed["frame"] == mav.MAV_FRAME_MISSION


def test_plan_json_round_trips_and_keeps_nan_as_null() -> None:
    for items in _bridge_items():
        assert loads_qgc_plan(dumps_qgc_plan(items)) == items
    items = _bridge_items()[0]
    with_nan = (*items[:2], replace(items[2], param4=math.nan), *items[3:])
    text = dumps_qgc_plan(with_nan)
    assert json.loads(text)["mission"]["items"][1]["params"][3] is None
    assert loads_qgc_plan(text) == with_nan


def _doc(**mission: object) -> str:
    base = json.loads(dumps_qgc_plan(_bridge_items()[2]))
    base["mission"].update(mission)
    return json.dumps(base)


@pytest.mark.parametrize(("text", "message"), [
    ("{", "f:1: not valid JSON: Expecting property name enclosed in double quotes"),
    ("[]", "f: a .plan file is a JSON object"),
    (json.dumps({"fileType": "Mission", "version": 1, "mission": {}}),
     "f: fileType: a QGroundControl 3 .mission file (fileType 'Mission'), the format before "
     ".plan: open it in QGroundControl and save it as a .plan"),
    (json.dumps({**json.loads(_doc()), "geoFence": {"version": 1, "polygon": [[1, 2]]}}),
     "f: geoFence.version: geoFence version 1 is the old format"),
    (_doc(version=3), "f: mission.version: mission.version 3 is not supported (expected 2)"),
    (_doc(plannedHomePosition=[51.7]), "f: mission.plannedHomePosition: plannedHomePosition "
                                       "must be [lat, lon, alt] numbers, got [51.7]"),
    (_doc(items=[{"type": "ComplexItem", "complexItemType": "survey"}]),
     "f: mission.items[0]: a ComplexItem (survey) has no equivalent here: in QGroundControl, "
     "convert it to simple items first"),
    (_doc(items=[{"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True,
                  "params": [0, 0, 0]}]),
     "f: mission.items[0].params: params must be 7 numbers (or null), got [0, 0, 0]"),
    (_doc(items=[{"type": "SimpleItem", "command": "16", "frame": 3, "autoContinue": True,
                  "params": [0] * 7}]),
     "f: mission.items[0].command: command must be a whole number, got '16'"),
    (_doc(items=[{"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True,
                  "params": [0, 0, 0, 0, None, 1.0, 2.0]}]),
     "f: mission.items[0].params: latitude nan, longitude 1.0: a position must be finite"),
])
def test_plan_json_bad_input(text: str, message: str) -> None:
    with pytest.raises(PlanError) as info:
        loads_qgc_plan(text, "f")
    assert str(info.value.issues[0]).startswith(message), str(info.value)


# -- files and conversion -----------------------------------------------------------------------


def test_convert_a_plan_to_one_file_per_phase_and_back(tmp_path: Path) -> None:
    plan = load_ready("bridge_inspection")
    for ext in (".waypoints", ".plan"):
        written = convert(ready_plans()["bridge_inspection"],
                          tmp_path / f"bridge{ext}")
        assert [p.name for p in written] == [
            f"bridge.phase0-fly-and-inspect{ext}", f"bridge.phase1-dive-along-pier{ext}",
            f"bridge.phase2-return{ext}"]
        for path, mission in zip(written, to_missions(plan), strict=True):
            assert mission_items(path) == mission.items
            # and each converts on to a one-phase plan that flies the same items
            toml = tmp_path / f"{path.stem}.toml"
            convert(path, toml, local=True)
            assert to_missions(load(toml))[0].items == mission.items


def test_wpl_to_plan_json_and_back(tmp_path: Path) -> None:
    items = _bridge_items()[1]
    src = tmp_path / "dive.waypoints"
    src.write_text(dumps_wpl(items))
    convert(src, tmp_path / "dive.plan")
    convert(tmp_path / "dive.plan", tmp_path / "again.waypoints")
    assert mission_items(tmp_path / "again.waypoints") == items


def test_save_picks_one_phase_and_refuses_invalid_plans(tmp_path: Path) -> None:
    plan = load_ready("smoke")
    (path,) = save(plan, tmp_path / "one.waypoints", phase=1)
    assert mission_items(path) == to_missions(plan)[1].items
    with pytest.raises(PlanError, match="phase 5 does not exist"):
        save(plan, tmp_path / "x.plan", phase=5)
    broken = replace(plan, phases=plan.phases[1:])
    with pytest.raises(PlanError, match="an aquatic phase must follow a landing on water"):
        save(broken, tmp_path / "broken.toml")
    assert not (tmp_path / "broken.toml").exists()


def test_unknown_extension_and_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(PlanError) as info:
        format_of("plan.kml")
    assert str(info.value) == ("plan.kml: unknown file type '.kml': the format is chosen by "
                               "the extension, one of .toml, .waypoints, .txt, .mission, .plan")
    assert [format_of(f"m{ext}") for ext in (".txt", ".mission", ".waypoints", ".TXT")] == [
        "wpl"] * 4
    with pytest.raises(PlanError) as info:
        load(tmp_path / "missing.toml")
    assert str(info.value) == (f"{tmp_path / 'missing.toml'}: cannot read the file: there is "
                               "no such file (a ready plan may be named instead: "
                               "blackbox_search, bridge_inspection, pipeline_inspection, smoke)")
    binary = tmp_path / "b.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(PlanError, match="not UTF-8 text"):
        load(binary)


def test_mission_file_problems_point_at_their_lines() -> None:
    # an aquatic mission going deeper than the vehicle can, and a jump
    text = ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t51.7463\t-1.2585\t56\t1\n"
            "1\t0\t3\t16\t0\t0\t0\t0\t51.7464\t-1.2585\t-1\t1\n"
            "2\t0\t3\t16\t0\t0\t0\t0\t51.7464\t-1.2585\t-3.5\t1\n"
            "3\t0\t3\t16\t0\t0\t0\t0\t51.7464\t-1.2585\t0\t1\n")
    with pytest.raises(PlanError) as info:
        loads(text, "wpl", source="d.waypoints")
    assert [str(i) for i in info.value.errors] == [
        "d.waypoints:4: items[2]: depth 3.5 m is beyond the vehicle's 3 m limit (its "
        "max_depth_m: deeper, the firmware's AQUA_DEPTH_MAX failsafe surfaces it)"]
    # a jump to itself: the vehicle stops the mission there
    jump = text.replace("2\t0\t3\t16\t0\t0\t0\t0\t51.7464\t-1.2585\t-3.5\t1",
                        "2\t0\t2\t177\t2\t2\t0\t0\t0\t0\t0\t1")
    with pytest.raises(PlanError) as info:
        loads(jump, "wpl", source="d.waypoints")
    assert [str(i) for i in info.value.errors] == [
        "d.waypoints:4: items[2]: a jump to items[1]: the phase's items are 0..2, and a jump "
        "cannot go to itself; the vehicle stops the mission here"]
    plan_json = dumps_qgc_plan(mission_items_from_text(text))
    with pytest.raises(PlanError) as info:
        loads(plan_json, "qgc", source="d.plan")
    assert str(info.value.errors[0]).startswith("d.plan: mission.items[1]: depth 3.5 m is "
                                                "beyond the vehicle's 3 m limit")


def mission_items_from_text(text: str) -> tuple[MissionItem, ...]:
    return loads_wpl(text)[0]
