"""Hostile state directories (docs/security.md, "Files"): every field of every file with every
wrong type, truncations, random byte damage, non-UTF-8, duplicate keys, deep nesting and huge
values. Each either starts (parameters: a bad value skipped with a line) or refuses the start
with one line naming the file, never a traceback, and a refused start applies nothing.

Seeded and in-process: ``restore_state`` is what ``Sitl.__init__`` runs on the directory; a few
cases also go through ``amphib-sitl`` itself to see the one line it prints."""

from __future__ import annotations

import json
import math
import random
from pathlib import Path
from typing import Any

import pytest

from firmware_sim import cli
from firmware_sim.autopilot.mission import MISSION_MAX_ITEMS, UPLOAD_COMMANDS
from firmware_sim.autopilot.param_store import ParamTable
from firmware_sim.autopilot.params import autopilot_param_specs
from firmware_sim.sitl.persistence import (
    FENCE_FILE,
    MISSION_FILE,
    PARAMS_FILE,
    RALLY_FILE,
    StateDir,
    StateDirError,
    items_from_rows,
)
from firmware_sim.sitl.vehicle import _mission_to_dicts, restore_state
from firmware_sim.testing import free_udp_port
from protocols.base import mavlink
from protocols.mission import FENCE, MISSION, RALLY, MissionItem, fence_problem, item_problem

M = mavlink
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
LAT, LON = 517463000, -12585000
FILES = (PARAMS_FILE, MISSION_FILE, FENCE_FILE, RALLY_FILE)
INT_FIELDS = ("seq", "frame", "command", "current", "autocontinue", "x", "y", "mission_type")
FLOAT_FIELDS = ("param1", "param2", "param3", "param4", "z")
# What a hostile or broken writer might put anywhere: the wrong JSON types, NaN and the
# infinities, values past every range, fractions where whole numbers belong.
WRONG: tuple[Any, ...] = ("5", "", None, [], [1.0], {}, {"a": 1}, True, False, 1.5, -0.5,
                          math.nan, math.inf, -math.inf, 1e30, -1e30, 1e308, 2**31, -2**31 - 1,
                          2**64, 10**400, 9999, -1, 65536, -1e6)


def _mission() -> list[MissionItem]:
    return [MissionItem(0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, x=LAT, y=LON, z=56.0),
            MissionItem(1, REL, M.MAV_CMD_NAV_TAKEOFF, x=LAT, y=LON, z=3.0),
            MissionItem(2, REL, M.MAV_CMD_NAV_WAYPOINT, param4=math.nan, x=LAT + 900, y=LON,
                        z=3.0),
            MissionItem(3, REL, M.MAV_CMD_NAV_LAND, x=LAT, y=LON)]


def _fence() -> list[MissionItem]:
    corners = [(LAT - 400, LON - 600), (LAT + 2000, LON - 600), (LAT + 2000, LON + 3700),
               (LAT - 400, LON + 3700)]
    vertices = [MissionItem(i, REL, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, param1=4,
                            x=x, y=y, mission_type=FENCE) for i, (x, y) in enumerate(corners)]
    return [*vertices, MissionItem(4, REL, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, param1=3.0,
                                   x=LAT + 900, y=LON + 1500, mission_type=FENCE)]


def _rally() -> list[MissionItem]:
    return [MissionItem(0, REL, M.MAV_CMD_NAV_RALLY_POINT, x=LAT, y=LON + 1400, z=3.0,
                        mission_type=RALLY)]


PARAMS = {"WPNAV_SPEED": 250.0, "RTL_ALT": 500.0, "LAND_SPEED": 60.0, "DISARM_DELAY": 5.0,
          "BATT_LOW_MAH": 160.0, "SYSID_THISMAV": 7.0}


@pytest.fixture()
def good(tmp_path: Path) -> Path:
    """A state directory as the vehicle writes it: parameters, mission, fence, rally."""
    root = tmp_path / "state"
    sd = StateDir(root)
    sd.save_params(PARAMS)
    sd.save_mission(_mission_to_dicts(tuple(_mission())))
    sd.save_fence(_mission_to_dicts(tuple(_fence())))
    sd.save_rally(_mission_to_dicts(tuple(_rally())))
    sd.close()
    assert sd.take_errors() == []
    return root


def _start(root: Path) -> tuple[Any, ParamTable, list[str]]:
    """What the vehicle does with ``root`` at start: the lists, the table, the log lines. A
    refusal comes back as the StateDirError (anything else escapes and fails the test)."""
    table = ParamTable(autopilot_param_specs())
    log: list[str] = []
    try:
        return restore_state(StateDir(root), table, log.append), table, log
    except StateDirError as exc:
        return exc, table, log


DEFAULTS = ParamTable(autopilot_param_specs()).as_dict()


def _defaults() -> dict[str, float]:
    return DEFAULTS


def _assert_refused_cleanly(result: Any, table: ParamTable, name: str) -> None:
    """One line, naming the file and the way out; and nothing applied."""
    text = str(result)
    assert "\n" not in text and len(text) < 400, text
    assert name in text and text.endswith("remove it or use --wipe"), text
    assert table.as_dict() == _defaults()  # no parameter was applied before the refusal


def _assert_valid_lists(lists: Any) -> None:
    """What did load is what an upload would have accepted."""
    mission, fence, rally = lists
    for items, kind, commands in ((mission, MISSION, UPLOAD_COMMANDS), (fence, FENCE, None),
                                  (rally, RALLY, None)):
        assert [i.seq for i in items] == list(range(len(items)))
        assert all(i.mission_type == kind for i in items)
        if commands is not None:
            assert all(item_problem(i, commands, count=len(items)) is None for i in items)
    assert fence_problem(fence) is None


def _check(root: Path, name: str) -> Any:
    result, table, log = _start(root)
    if isinstance(result, StateDirError):
        _assert_refused_cleanly(result, table, name)
    else:
        _assert_valid_lists(result)
        assert all("\n" not in line and len(line) < 300 for line in log), log
    return result


def _rewrite(root: Path, name: str, data: Any) -> None:
    (root / name).write_text(json.dumps({"version": 1, "data": data}), encoding="utf-8")


def _rows(root: Path, name: str) -> list[dict[str, Any]]:
    return json.loads((root / name).read_text())["data"]


# -- the good directory ------------------------------------------------------------------------


def test_a_good_directory_starts_with_everything(good: Path) -> None:
    result, table, log = _start(good)
    assert not isinstance(result, StateDirError), result
    mission, fence, rally = result
    assert mission == _mission() and fence == _fence() and rally == _rally()
    assert table["RTL_ALT"] == 500.0 and table["BATT_LOW_MAH"] == 160.0
    assert table["SYSID_THISMAV"] == 1.0  # the command line's --sysid wins over the file
    assert log == []


# -- every field of every item, every wrong value ----------------------------------------------


KINDS = {MISSION_FILE: MISSION, FENCE_FILE: FENCE, RALLY_FILE: RALLY}


@pytest.mark.parametrize("name", [MISSION_FILE, FENCE_FILE, RALLY_FILE])
def test_every_field_of_every_item_with_every_wrong_value(good: Path, name: str) -> None:
    # The list check itself (what load_items runs on the parsed file), on the JSON as the
    # file would hold it: thousands of cases in well under a second.
    rows = _rows(good, name)
    path = good / name
    refused = 0
    for index in range(len(rows)):
        for field in (*INT_FIELDS, *FLOAT_FIELDS):
            for value in WRONG:
                damaged = [dict(r) for r in rows]
                damaged[index][field] = value
                parsed = json.loads(json.dumps(damaged))
                try:
                    items = items_from_rows(path, parsed, KINDS[name], UPLOAD_COMMANDS,
                                            MISSION_MAX_ITEMS)
                except StateDirError as exc:
                    refused += 1
                    text = str(exc)
                    assert "\n" not in text and len(text) < 400, text
                    assert text.startswith(f"{path}: ") and text.endswith("use --wipe"), text
                else:
                    _assert_valid_lists((items, [], []) if name == MISSION_FILE else
                                        ([], items, []) if name == FENCE_FILE else
                                        ([], [], items))
    assert refused > 0.6 * len(rows) * 13 * len(WRONG)  # most are refused, none crash
    # and a sample through the whole start, from the file
    rng = random.Random(name)
    for _ in range(60):
        damaged = [dict(r) for r in rows]
        damaged[rng.randrange(len(rows))][rng.choice((*INT_FIELDS, *FLOAT_FIELDS))] = \
            rng.choice(WRONG)
        _rewrite(good, name, damaged)
        _check(good, name)


@pytest.mark.parametrize("name", [MISSION_FILE, FENCE_FILE, RALLY_FILE])
def test_missing_extra_and_renamed_fields(good: Path, name: str) -> None:
    rows = _rows(good, name)
    for field in rows[0]:
        damaged = [dict(r) for r in rows]
        del damaged[-1][field]
        _rewrite(good, name, damaged)
        assert f"has no {field}" in str(_check(good, name))
        damaged = [dict(r) for r in rows]
        damaged[0][field + "_x"] = damaged[0][field]
        _rewrite(good, name, damaged)
        assert "unknown field" in str(_check(good, name))
    for row in ([], 5, "item", None, [1, 2, 3]):
        _rewrite(good, name, [*rows[:-1], row])
        assert isinstance(_check(good, name), StateDirError)


def test_the_hostile_test_s_items_are_refused_with_the_item_and_why(good: Path) -> None:
    rows = _rows(good, MISSION_FILE)
    cases = [({"z": math.nan}, "item 2 NAV_WAYPOINT: z is NaN"),
             ({"z": 1e30}, "item 2 NAV_WAYPOINT: altitude 1e+30 m is beyond ±83000 m"),
             ({"z": -1e6}, "item 2 NAV_WAYPOINT: altitude -1e+06 m is beyond ±83000 m"),
             ({"command": 9999}, "item 2 command 9999: no such MAV_CMD"),
             ({"x": 47.39}, "item 2 x = 47.39 is not a whole number"),
             ({"x": 2**31}, "item 2 x = 2147483648 is outside -2147483648..2147483647"),
             ({"seq": 3}, "item 2 has seq 3: the items are numbered 0, 1, 2, ... in order"),
             ({"mission_type": FENCE}, "item 2 has mission_type 1, not 0")]
    for change, why in cases:
        damaged = [dict(r) for r in rows]
        damaged[2].update(change)
        _rewrite(good, MISSION_FILE, damaged)
        text = str(_check(good, MISSION_FILE))
        assert f"{MISSION_FILE}: {why}" in text, text
    _rewrite(good, MISSION_FILE, [rows[0], rows[2]])  # a gap
    assert "item 1 has seq 2" in str(_check(good, MISSION_FILE))


def test_a_fence_that_does_not_hold_together_and_too_many_items(good: Path) -> None:
    rows = _rows(good, FENCE_FILE)
    _rewrite(good, FENCE_FILE, [{**r, "seq": i} for i, r in enumerate(rows[1:])])  # 3 of 4
    assert "starts a polygon of 4 vertices" in str(_check(good, FENCE_FILE))
    _rewrite(good, FENCE_FILE, rows)
    rows = _rows(good, RALLY_FILE)
    many = [{**rows[0], "seq": i} for i in range(MISSION_MAX_ITEMS + 1)]
    _rewrite(good, RALLY_FILE, many)
    assert f"more than the vehicle stores ({MISSION_MAX_ITEMS})" in str(_check(good, RALLY_FILE))
    _rewrite(good, MISSION_FILE, [{**_rows(good, MISSION_FILE)[0], "seq": 0, "command": 178}])
    # an item kind of the wrong list is refused as an upload would be
    _rewrite(good, RALLY_FILE, _rows(good, MISSION_FILE))
    assert isinstance(_check(good, RALLY_FILE), StateDirError)


# -- parameters: a bad value is skipped with a line, the rest applied ----------------------------


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        return float(value)
    except OverflowError:
        return None


def test_every_parameter_with_wrong_values(good: Path) -> None:
    rng = random.Random(12)
    for spec in autopilot_param_specs():
        name = spec.name
        for value in rng.sample(WRONG, 4):
            _rewrite(good, PARAMS_FILE, {**PARAMS, name: value})
            result, table, log = _start(good)
            assert not isinstance(result, StateDirError), result
            number = _number(value)
            fits = number is not None and ParamTable(autopilot_param_specs()).check(
                name, number).accepted
            if name == "SYSID_THISMAV":
                assert table[name] == 1.0
            elif fits:
                assert table[name] != DEFAULTS[name] or number == DEFAULTS[name]
            else:  # skipped, and said so
                assert table[name] == DEFAULTS[name], (name, value)
                assert any(name in line and "ignored" in line for line in log), (name, log)
            for other, good_value in PARAMS.items():  # the good values alongside still apply
                if other not in (name, "SYSID_THISMAV"):
                    assert table[other] == good_value, (name, other)
            assert all("\n" not in line and len(line) < 300 for line in log), log


def test_parameter_files_that_are_not_a_table(good: Path) -> None:
    for data in ([], "x", 5, None, [["RTL_ALT", 500]]):
        _rewrite(good, PARAMS_FILE, data)
        assert f"{PARAMS_FILE}: not a version-1 state file" in str(_check(good, PARAMS_FILE))
    _rewrite(good, PARAMS_FILE, {"x" * 100_000: 1.0, "RTL_ALT": 600.0})
    _, table, log = _start(good)
    assert table["RTL_ALT"] == 600.0 and len(log) == 1 and len(log[0]) < 300


# -- the bytes themselves -------------------------------------------------------------------------


@pytest.mark.parametrize("name", FILES)
def test_truncated_at_every_byte(good: Path, name: str) -> None:
    whole = (good / name).read_bytes()
    offsets = range(len(whole)) if len(whole) <= 800 else sorted(
        random.Random(len(whole)).sample(range(len(whole)), 800))
    for cut in offsets:
        (good / name).write_bytes(whole[:cut])
        _check(good, name)


@pytest.mark.parametrize("name", FILES)
def test_random_byte_damage(good: Path, name: str) -> None:
    whole = (good / name).read_bytes()
    rng = random.Random(name)
    for _ in range(300):
        data = bytearray(whole)
        for _ in range(rng.randint(1, 4)):
            at = rng.randrange(len(data))
            op = rng.randrange(3)
            if op == 0:
                data[at] = rng.randrange(256)  # non-UTF-8 bytes among them
            elif op == 1:
                data.insert(at, rng.choice(b'{}[]",:0123456789.eE-+nNaIf \xff\xc3'))
            else:
                del data[at]
        (good / name).write_bytes(bytes(data))
        _check(good, name)


@pytest.mark.parametrize("name", FILES)
def test_unreadable_documents(good: Path, name: str) -> None:
    cases = {
        b"\xff\xfe{}": "not UTF-8 text",
        b'{"version": 1, "version": 1, "data": []}': "the key 'version' is given twice",
        b"[" * 100_000 + b"]" * 100_000: "nested more than",
        b'{"version": 1, "data": [' + b"7" * 5000 + b"]}": "a number too long",
        b'{"version": 1, "data": NaN}': "not a version-1 state file",
        b'{"version": true, "data": []}': "not a version-1 state file",
        b'{"version": 2, "data": []}': "not a version-1 state file",
        b"": "not JSON",
    }
    for raw, why in cases.items():
        (good / name).write_bytes(raw)
        text = str(_check(good, name))
        assert why in text, (raw[:40], text)
    with open(good / name, "wb") as f:
        f.truncate(5 * 1024 * 1024)  # past anything the vehicle writes
    assert "more than a state file holds" in str(_check(good, name))
    (good / name).unlink()
    (good / name).mkdir()  # not a file at all
    assert "cannot be read" in str(_check(good, name))


# -- through amphib-sitl -------------------------------------------------------------------------

# Ground ports of this file's own (nobody listens; the vehicle only sends there): two SITLs as
# the same vehicle to the same ground ports refuse to start, and other tests run beside these.
_OWN_PORTS = [a for link in ("2g4", "40m", "wired")
              for a in ("--out", f"{link}=127.0.0.1:{free_udp_port()}")]


def test_amphib_sitl_says_one_line_and_exits_2(good: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    rows = _rows(good, MISSION_FILE)
    rows[2]["z"] = math.nan
    _rewrite(good, MISSION_FILE, rows)
    code = cli.main(["--state-dir", str(good), *_OWN_PORTS, "--no-zenoh", "--speedup", "max",
                     "--duration", "0.05"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert err.splitlines() == [f"amphib-sitl: error: {good / MISSION_FILE}: item 2 "
                                "NAV_WAYPOINT: z is NaN; remove it or use --wipe"]


def test_amphib_sitl_starts_past_a_bad_parameter_and_says_so(
        good: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _rewrite(good, PARAMS_FILE, {**PARAMS, "RTL_ALT": "high"})
    code = cli.main(["--state-dir", str(good), *_OWN_PORTS, "--no-zenoh", "--speedup", "max",
                     "--duration", "0.05"])
    err = capsys.readouterr().err
    assert code == 0 and "Traceback" not in err
    assert "amphib-sitl: saved parameter 'RTL_ALT' ignored: 'high' is not a number" in \
        err.splitlines()
