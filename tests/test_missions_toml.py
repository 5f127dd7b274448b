"""The TOML plan format: reading, writing, units, line numbers, and every form error."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from missions import (
    NE,
    ChangeSpeed,
    Dive,
    Domain,
    Land,
    LatLon,
    Loiter,
    PlanError,
    Surface,
    Takeoff,
    Waypoint,
    dumps_toml,
    load,
    loads_toml,
)
from missions.ready import ready_plans
from missions.tomlio import parse_document
from missions.tomlscan import key_lines, line_for
from missions.units import UNITS, QuantityError, parse_quantity, split_unit_key

# A small valid plan; tests change one thing in it and expect one problem.
BASE = """\
[metadata]
name = "t"

[home]
lat_deg = 51.7463
lon_deg = -1.2585
alt_m = 56.0

[[phases]]
name = "out"
medium = "aerial"
items = [
  { type = "takeoff", alt_m = 1.5 },
  { type = "land", north_m = 6.0, east_m = 0.0 },
]

[[phases]]
name = "dip"
medium = "aquatic"
items = [
  { type = "dive", depth_m = 0.5 },
  { type = "surface" },
]

[[phases]]
name = "back"
medium = "aerial"
items = [
  { type = "takeoff", alt_m = 1.5 },
  { type = "land", north_m = 0.0, east_m = 0.0 },
]
"""


def _problems(text: str) -> list[str]:
    with pytest.raises(PlanError) as info:
        loads_toml(text, "t.toml")
    return [str(i) for i in info.value.issues]


def _one(text: str) -> str:
    problems = [p for p in _problems(text) if "warning:" not in p]
    assert len(problems) == 1, problems
    return problems[0]


def test_base_is_valid() -> None:
    report = loads_toml(BASE, "t.toml")
    plan = report.plan
    assert [p.medium for p in plan.phases] == [Domain.AERIAL, Domain.AQUATIC, Domain.AERIAL]
    assert plan.phases[0].items == (Takeoff(alt_m=1.5), Land(position=NE(6.0, 0.0)))
    assert plan.phases[1].items == (Dive(depth_m=0.5), Surface())
    assert report.ok and not report.warnings


def test_every_ready_plan_round_trips_through_dumps() -> None:
    for path in ready_plans().values():
        plan = load(path)
        again = loads_toml(dumps_toml(plan), "again.toml").plan
        assert again == plan, path.name


def test_units_in_values_are_converted() -> None:
    text = BASE.replace('{ type = "takeoff", alt_m = 1.5 },\n  { type = "land", north_m = 6.0',
                        '{ type = "takeoff", alt = "150 cm" },\n  { type = "land", north = '
                        '"0.006 km"')
    plan = loads_toml(text).plan
    assert plan.phases[0].items[0] == Takeoff(alt_m=1.5)
    assert plan.phases[0].items[1] == Land(position=NE(6.0, 0.0))


def test_speed_units_and_minutes() -> None:
    assert parse_quantity("36 km/h", UNITS["m_s"], unit_in_key=False) == pytest.approx(10.0)
    assert parse_quantity("2 min", UNITS["s"], unit_in_key=False) == 120.0
    assert parse_quantity("1 kn", UNITS["m_s"], unit_in_key=False) == pytest.approx(0.5144,
                                                                                    abs=1e-4)
    assert split_unit_key("max_depth_m") == ("max_depth", "m")
    assert split_unit_key("speed_m_s") == ("speed", "m_s")
    assert split_unit_key("alt_ft") == ("alt", "ft")


@pytest.mark.parametrize(("value", "in_key", "message"), [
    (3, False, "3 has no unit"),
    ("3", False, "'3' has no unit"),
    ("3 kg", False, "'kg' is not a unit of length"),
    ("3 m", True, "the key already gives the unit"),
    (True, True, "got true"),
    (float("nan"), True, "not a finite number"),
    ("three m", False, "cannot read 'three m'"),
])
def test_quantity_errors(value: object, in_key: bool, message: str) -> None:
    with pytest.raises(QuantityError, match=message):
        parse_quantity(value, UNITS["m"], unit_in_key=in_key)


# -- line numbers -------------------------------------------------------------------------------


def test_key_lines_follow_tables_arrays_and_inline_tables() -> None:
    lines = key_lines(BASE)
    assert lines[("metadata",)] == 1
    assert lines[("metadata", "name")] == 2
    assert lines[("home", "alt_m")] == 7
    assert lines[("phases", 0)] == 9
    assert lines[("phases", 1, "items", 1)] == 22
    assert lines[("phases", 2, "items", 1, "north_m")] == 30
    assert line_for(lines, ("phases", 1, "items", 0, "no_such_key")) == 21


def test_key_lines_skip_strings_comments_and_multiline_values() -> None:
    text = '''\
# [not] a = header
title = "a [b] = c # d"   # comment with [x]
doc = """
[fake]
k = 1
"""
lit = 'x = "y"'
arr = [
  1, # one
  [2, 3],
  { k = "v" },
]
[[t]]
a = 1
[t.sub]
b = 2
[[t]]
a = 2
[[t.items]]
c = 3
"quoted key" = 4
dotted.key = 5
'''
    tomllib.loads(text)  # valid TOML
    lines = key_lines(text)
    assert lines[("title",)] == 2
    assert lines[("doc",)] == 3
    assert ("fake",) not in lines
    assert lines[("lit",)] == 7
    assert lines[("arr", 0)] == 9
    assert lines[("arr", 1)] == 10
    assert lines[("arr", 2, "k")] == 11
    assert lines[("t", 0, "a")] == 14
    assert lines[("t", 0, "sub", "b")] == 16
    assert lines[("t", 1, "a")] == 18
    assert lines[("t", 1, "items", 0, "c")] == 20
    assert lines[("t", 1, "items", 0, "quoted key")] == 21
    assert lines[("t", 1, "items", 0, "dotted", "key")] == 22


def test_array_of_tables_items_are_located() -> None:
    text = BASE.replace('''items = [
  { type = "dive", depth_m = 0.5 },
  { type = "surface" },
]''', '''
[[phases.items]]
type = "dive"
depth_m = 0.5

[[phases.items]]
type = "surface"
colour = "blue"''')
    problem = _one(text)
    assert problem.startswith("t.toml:27: phases[1].items[1]: unknown key 'colour'")


# -- form errors, one by one --------------------------------------------------------------------


def test_invalid_toml_is_located() -> None:
    problem = _one(BASE.replace('name = "t"', 'name = "t'))
    assert problem.startswith("t.toml:2: not valid TOML:")


@pytest.mark.parametrize(("old", "new", "expected"), [
    ('name = "t"\n', 'name = "t"\ncolor = 1\n',
     "t.toml:3: metadata: unknown key 'color' in metadata: the format has no such key"),
    ('{ type = "takeoff", alt_m = 1.5 }', '{ type = "takeoff", alt_m = 1.5, altm = 2 }',
     "t.toml:13: phases[0].items[0]: unknown key 'altm' in phases.items (did you mean "
     "'alt_m'?)"),
    ('{ type = "takeoff", alt_m = 1.5 }', '{ type = "takeoff", alt_ft = 5 }',
     "t.toml:13: phases[0].items[0]: alt_ft: 'ft' is not a unit this format writes in a key: "
     "use alt_m (length in m), or alt = \"<number> <unit>\""),
    ('{ type = "takeoff", alt_m = 1.5 }', '{ type = "takeoff", alt = 1.5 }',
     "t.toml:13: phases[0].items[0]: alt: 1.5 has no unit"),
    ('{ type = "takeoff", alt_m = 1.5 }', '{ type = "takeoff", alt = "1.5 s" }',
     "t.toml:13: phases[0].items[0]: alt: 's' is not a unit of length"),
    ('{ type = "takeoff", alt_m = 1.5 }', '{ type = "takeoff", alt_m = 1.5, alt = "2 m" }',
     "phases[0].items[0]: alt_m and alt both given: give one"),
    ('{ type = "takeoff", alt_m = 1.5 }', '{ type = "takeoff" }',
     "t.toml:13: phases[0].items[0]: missing 'alt_m' (length in m)"),
    ('{ type = "takeoff", alt_m = 1.5 }', '{ type = "hover", alt_m = 1.5 }',
     "t.toml:13: phases[0].items[0]: type = 'hover' is not one of 'takeoff'"),
    ('{ type = "takeoff", alt_m = 1.5 }', '{ alt_m = 1.5 }',
     "t.toml:13: phases[0].items[0]: missing 'type'"),
    ('{ type = "land", north_m = 6.0, east_m = 0.0 }', '{ type = "land", north_m = nan, '
     'east_m = 0.0 }', "t.toml:14: phases[0].items[1]: north_m: nan is not a finite number"),
    ('{ type = "land", north_m = 6.0, east_m = 0.0 }', '{ type = "land", north_m = inf, '
     'east_m = 0.0 }', "north_m: inf is not a finite number"),
    ('{ type = "land", north_m = 6.0, east_m = 0.0 }', '{ type = "land", north_m = 6.0 }',
     "t.toml:14: phases[0].items[1]: north_m without east_m: a position needs both"),
    ('{ type = "land", north_m = 6.0, east_m = 0.0 }', '{ type = "land", north_m = 6.0, '
     'east_m = 0.0, lat_deg = 51.0, lon_deg = -1.0 }',
     "give the position either as north_m/east_m or as lat_deg/lon_deg, not both"),
    ('{ type = "land", north_m = 6.0, east_m = 0.0 }', '{ type = "land", lat_deg = 95.0, '
     'lon_deg = -1.0 }', "t.toml:14: phases[0].items[1]: lat_deg = 95 deg is out of range: "
     "must be within -90..90 deg (latitude)"),
    ('{ type = "land", north_m = 6.0, east_m = 0.0 }', '{ type = "land", north_m = 20000.0, '
     'east_m = 0.0 }', "north_m = 20000 m is out of range: must be within -10000..10000 m"),
    ('medium = "aerial"\nitems = [\n  { type = "takeoff"', 'medium = "arial"\nitems = [\n  '
     '{ type = "takeoff"', "t.toml:11: phases[0]: medium = 'arial' is not one of 'aerial', "
     "'aquatic' (did you mean 'aerial'?)"),
    ('{ type = "dive", depth_m = 0.5 }', '{ type = "dive", depth_m = -0.5 }',
     "t.toml:21: phases[1].items[0]: depth_m = -0.5 m is out of range: must be above 0"),
    ('{ type = "dive", depth_m = 0.5 }', '{ type = "dive", depth_m = "deep" }',
     "depth_m: expected a number (the key already gives the unit, m), got the string 'deep'"),
    ('lat_deg = 51.7463', 'lat_deg = 91.0',
     "t.toml:5: home: latitude 91 is out of range (must be within -90..90 degrees)"),
    ('alt_m = 56.0', 'alt_m = 56.0\nmedium = "ground"',
     "t.toml:8: home: unknown key 'medium' in home"),
])
def test_form_errors(old: str, new: str, expected: str) -> None:
    assert old in BASE
    problem = _one(BASE.replace(old, new, 1))
    assert expected in problem, problem


def test_missing_sections_and_empty_phases() -> None:
    assert "missing the [metadata] table" in _one(BASE.replace('[metadata]\nname = "t"\n', ""))
    no_phases = BASE[: BASE.index("[[phases]]")]
    assert "phases: missing 'phases'" in _one(no_phases) or "missing 'phases'" in _one(
        no_phases)
    empty = BASE.replace('''items = [
  { type = "dive", depth_m = 0.5 },
  { type = "surface" },
]''', "items = []")
    assert "phases[1]: a phase needs at least one item" in _one(empty)


def test_vehicle_tables() -> None:
    two = BASE.replace("[home]", '''[[vehicles]]
name = "a"

[[vehicles]]
name = "a"
sysid = 1

[home]''')
    problems = _problems(two)
    assert any("vehicles[1]: name 'a' is also vehicles[0]'s" in p for p in problems)
    assert any("vehicles[1]: sysid 1 is also vehicles[0]'s" in p for p in problems)
    both = BASE.replace("[home]", '[vehicle]\nname = "a"\n\n[[vehicles]]\nname = "b"\n\n[home]')
    assert "give [vehicle] (one vehicle) or [[vehicles]] (several), not both" in _one(both)
    bad_pack = BASE.replace("[home]", "[vehicle]\naerial_battery_mah = 0\n\n[home]")
    assert _one(bad_pack).startswith("t.toml:5: vehicle: aerial_battery_mah = 0 mAh is out of "
                                     "range: must be above 0")


def test_speed_item_changes_one_speed() -> None:
    text = BASE.replace('{ type = "takeoff", alt_m = 1.5 }',
                        '{ type = "speed", speed_m_s = 2.0, up_m_s = 1.0 },\n  '
                        '{ type = "takeoff", alt_m = 1.5 }', 1)
    assert "a speed item changes exactly one speed" in _one(text)
    ok = BASE.replace('{ type = "takeoff", alt_m = 1.5 }',
                      '{ type = "speed", speed_m_s = 2.0 },\n  { type = "takeoff", alt_m = 1.5 }',
                      1)
    assert loads_toml(ok).plan.phases[0].items[0] == ChangeSpeed(speed_m_s=2.0)


def test_every_problem_is_listed_at_once() -> None:
    text = (BASE.replace('name = "t"', 'name = "t"\nx = 1')
            .replace('{ type = "takeoff", alt_m = 1.5 }', '{ type = "takeoff" }', 1)
            .replace('{ type = "dive", depth_m = 0.5 }', '{ type = "dive", depth = 1 }'))
    problems = _problems(text)
    assert len(problems) == 3
    assert [p.split(":")[1] for p in problems] == ["3", "14", "22"]  # in file order


def test_writing_keeps_positions_as_written_and_every_item_kind() -> None:
    text = BASE.replace("[home]", "[vehicle]\naerial_battery_mah = 2000\n\n[home]")
    text = text.replace('{ type = "land", north_m = 0.0, east_m = 0.0 }',
                        '{ type = "waypoint", lat_deg = 51.74631, lon_deg = -1.2585, '
                        'alt_m = 2.0, hold_s = 1.0 },\n  { type = "inspect", time_s = 2.0, '
                        'note = "a \\"quoted\\" note" },\n  { type = "loiter", time_s = 1.0, '
                        'alt_m = 2.5 },\n  { type = "delay", time_s = 1.0 },\n  '
                        '{ type = "speed", down_m_s = 0.5 },\n  { type = "rtl" }')
    plan = loads_toml(text).plan
    items = plan.phases[2].items
    assert items[1] == Waypoint(position=LatLon(51.74631, -1.2585), alt_m=2.0, hold_s=1.0)
    assert items[2] == Loiter(time_s=2.0, inspect=True, note='a "quoted" note')
    again, issues = parse_document(tomllib.loads(dumps_toml(plan)))
    assert again == plan and not issues


def test_load_from_disk_reports_the_file(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_text(BASE.replace('alt_m = 1.5 }', 'alt_m = 1.5, x = 1 }', 1))
    with pytest.raises(PlanError) as info:
        load(path)
    assert str(info.value).startswith(f"{path}:13: phases[0].items[0]: unknown key 'x'")


@pytest.mark.parametrize(("insert", "expected"), [
    ("[metadata]\nname = \"t\"\nformat_version = 2\n",
     "metadata: format_version 2 is not supported (this reader knows version 1)"),
    ("[metadata]\nname = \"  \"\n", "metadata: name is empty"),
    ("[metadata]\nname = 5\n", "metadata: name must be a string, got the number 5"),
    ("[vehicle]\nsysid = 0\n", "vehicle: sysid = 0 is out of range: must be within 1..255 (a "
                               "MAVLink system id; 0 is broadcast)"),
    ("[vehicle]\nsysid = 1.5\n", "vehicle: sysid must be a whole number, got the number 1.5"),
    ("[world]\nfluid = \"honey\"\n", "world: fluid = 'honey' is not one of 'fresh', "
                                      "'brackish', 'sea', 'oil'"),
    ("[world]\nbridge = \"yes\"\n", "world: bridge must be true or false, got the string 'yes'"),
    ("[world]\nwater_polygon_ne_m = [[0, 0], [1, 1]]\n",
     "world: water_polygon_ne_m must be an array of at least 3 [a, b] pairs"),
    ("[world]\nwater_polygon_ne_m = [[0, 0], [1, 1], [2]]\n",
     "world.water_polygon_ne_m[2]: must be a pair of numbers, got [2]"),
    ("[world]\nwater_polygon_deg = [[0, 0], [1, 1], [95, 2]]\n",
     "world.water_polygon_deg[2]: [95, 2] is not a latitude, longitude in range"),
    ("[world]\nwater_polygon_deg = [[0, 0], [1, 1], [2, 2]]\nwater_polygon_ne_m = [[0, 0], "
     "[1, 1], [2, 2]]\n", "give the water region once, as water_polygon_ne_m or "
                          "water_polygon_deg"),
    ("[world]\nwater_depth_m = 0\n", "world: water_depth_m = 0 m is out of range: must be "
                                     "above 0 and at most 11000 m (the deepest ocean is 11 km)"),
    ("[[antennas]]\nname = \"a\"\n", "antennas[0]: missing 'band' (one of '2g4', '40m')"),
    ("[[antennas]]\nband = \"5g8\"\n", "antennas[0]: band = '5g8' is not one of '2g4', '40m'"),
    ("antennas = 3\n", "antennas must be an array of tables, got the number 3"),
    ("antennas = [1]\n", "antennas[0]: must be a table ({ type = ... }), got the number 1"),
    ("[constraints]\nreserve_pct = 100\n", "constraints: reserve_pct = 100 % leaves nothing to "
                                           "fly on: must be below 100 %"),
    ("[constraints]\nreserve = \"120 %\"\n", "constraints: reserve = 120 % is out of range: "
                                             "must be within 0..100 %"),
    ("home = 1\n", "home must be a table, got the number 1"),
    ("[start]\nmedium = \"sky\"\n", "start: medium = 'sky' is not one of 'ground', 'floating'"),
])
def test_more_form_errors(insert: str, expected: str) -> None:
    if insert.startswith("[metadata]"):  # in place of the base's
        text = insert + BASE.replace('[metadata]\nname = "t"\n', "")
    elif insert.startswith("home ="):  # in place of the base's [home] table
        text = insert + BASE[: BASE.index("[home]")] + BASE[BASE.index("[[phases]]"):]
    elif insert.startswith("antennas"):  # a top-level key: before any table
        text = insert + BASE
    else:  # a table: before the phases
        text = BASE.replace("[[phases]]", insert + "\n[[phases]]", 1)
    found = _problems(text)
    assert any(expected in p for p in found), found
