"""The geofence and rally points of a plan: the TOML form and its errors, the planning check,
QGroundControl .plan import and export, the MAVLink fence and rally lists and the FENCE_*
parameters, and the summaries ``missions validate`` and ``amphib-gcs check`` print."""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from missions import (
    NE,
    Domain,
    Fence,
    FenceAction,
    FenceCircle,
    FencePolygon,
    LatLon,
    Metadata,
    Phase,
    Plan,
    PlanError,
    RallyPoint,
    Takeoff,
    check,
    dumps_qgc_plan,
    dumps_toml,
    fence_from_items,
    fence_items,
    fence_params,
    load,
    loads_qgc_document,
    loads_toml,
    rally_from_items,
    rally_items,
    save,
    validate,
)
from missions.__main__ import main
from missions.fence import clearance_m, polygon_problem
from missions.predict import check_main
from missions.tomlio import parse_document
from protocols.base import mavlink as mav
from protocols.mission import FENCE as FENCE_LIST
from protocols.mission import RALLY as RALLY_LIST
from protocols.mission import MissionItem
from world.geo import DEFAULT_HOME

# A valid plan with a fence and a rally point; tests change one thing and expect one problem.
BASE = """\
[metadata]
name = "t"

[home]
lat_deg = 51.7463
lon_deg = -1.2585
alt_m = 56.0

[fence]
max_alt_m = 8.0
max_depth_m = 2.0
action = 1
margin_m = 1.0

[[fence.polygon]]
kind = "inclusion"
points = [
  { north_m = -5.0, east_m = -5.0 },
  { north_m = 20.0, east_m = -5.0 },
  { north_m = 20.0, east_m = 10.0 },
  { north_m = -5.0, east_m = 10.0 },
]

[[fence.circle]]
kind = "exclusion"
center = { north_m = 12.0, east_m = 5.0 }
radius_m = 1.5

[[rally]]
north_m = 2.0
east_m = 0.0
alt_m = 5.0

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

POLYGON = FencePolygon(True, (NE(-5.0, -5.0), NE(20.0, -5.0), NE(20.0, 10.0), NE(-5.0, 10.0)))
CIRCLE = FenceCircle(False, NE(12.0, 5.0), 1.5)
FENCE = Fence((POLYGON,), (CIRCLE,), 8.0, 2.0, 1, 1.0)


def _one(text: str) -> str:
    with pytest.raises(PlanError) as info:
        loads_toml(text, "t.toml")
    problems = [str(i) for i in info.value.issues if i.is_error]
    assert len(problems) == 1, problems
    return problems[0]


# -- the TOML form ------------------------------------------------------------------------------


def test_base_reads_the_fence_and_the_rally_point() -> None:
    report = loads_toml(BASE, "t.toml")
    assert report.ok and not report.warnings
    assert report.plan.fence == FENCE
    assert report.plan.rally == (RallyPoint(NE(2.0, 0.0), 5.0),)


def test_fence_and_rally_round_trip_exactly() -> None:
    plan = loads_toml(BASE).plan
    text = dumps_toml(plan)
    assert "[[fence.polygon]]" in text and "[[fence.circle]]" in text and "[[rally]]" in text
    assert loads_toml(text).plan == plan
    # positions stay as written, latitude/longitude and north/east mixed
    mixed = replace(plan, fence=replace(FENCE, polygons=(replace(POLYGON, points=(
        LatLon(51.74625, -1.25857), *POLYGON.points[1:])),), action=FenceAction.ALWAYS_LAND),
        rally=(RallyPoint(LatLon(51.74632, -1.2585), 3.0),))
    again = loads_toml(dumps_toml(mixed)).plan
    assert again == mixed and again.fence is not None and again.fence.action == 2


def test_plans_without_a_fence_read_as_before() -> None:
    start = BASE.index("[fence]")
    text = BASE[:start] + BASE[BASE.index("[[phases]]"):]
    plan = loads_toml(text).plan
    assert plan.fence is None and plan.rally == ()
    assert "fence" not in dumps_toml(plan) and "rally" not in dumps_toml(plan)


def test_a_fence_of_limits_alone_and_the_defaults() -> None:
    start = BASE.index("[fence]")
    text = (BASE[:start] + "[fence]\nmax_alt_m = 8.0\n\n" + BASE[BASE.index("[[phases]]"):])
    fence = loads_toml(text).plan.fence
    assert fence == Fence(max_alt_m=8.0, action=1, margin_m=2.0)  # ArduCopter's defaults


def test_fence_positions_are_range_checked_at_their_line() -> None:
    plan, issues = parse_document(tomllib.loads(BASE))
    assert plan is not None and not issues
    text = BASE.replace("{ north_m = 20.0, east_m = 10.0 }", "{ north_m = 20.0, east_m = 2e4 }")
    assert _one(text).startswith("t.toml:20: fence.polygon[0].points[2]: east_m = 20000 m is "
                                 "out of range")


@pytest.mark.parametrize(("old", "new", "message"), [
    ("margin_m = 1.0", "margin_m = 1.0\nmargn = 3",
     "t.toml:14: fence: unknown key 'margn' in fence (did you mean 'margin'?)"),
    ("radius_m = 1.5", "radius_m = 1.5\nsize = 2",
     "t.toml:28: fence.circle[0]: unknown key 'size' in fence.circle"),
    ('  { north_m = 20.0, east_m = 10.0 },\n  { north_m = -5.0, east_m = 10.0 },\n', "",
     "t.toml:17: fence.polygon[0]: points must be an array of at least 3 positions (the "
     "polygon's corners, in order), got 2 points"),
    ("{ north_m = 20.0, east_m = 10.0 },\n  { north_m = -5.0, east_m = 10.0 },",
     "{ north_m = -5.0, east_m = 10.0 },\n  { north_m = 20.0, east_m = 10.0 },",
     "t.toml:21: fence.polygon[0].points[3]: the edge from points[3] crosses the edge from "
     "points[1]: a self-intersecting polygon has no clear inside"),
    ("{ north_m = 20.0, east_m = -5.0 },\n  { north_m = 20.0, east_m = 10.0 },",
     "{ north_m = 20.0, east_m = -5.0 },\n  { north_m = 20.0, east_m = -5.0 },",
     "t.toml:20: fence.polygon[0].points[2]: points[2] is the same as points[1]"),
    ("radius_m = 1.5", "radius_m = 0.0",
     "t.toml:27: fence.circle[0]: radius_m = 0 m is out of range: must be above 0"),
    ("radius_m = 1.5", "radius_m = -2.0",
     "t.toml:27: fence.circle[0]: radius_m = -2 m is out of range: must be above 0"),
    ('kind = "exclusion"', 'kind = "exclude"',
     "t.toml:25: fence.circle[0]: kind = 'exclude' is not one of 'inclusion', 'exclusion' "
     "(did you mean 'exclusion'?)"),
    ('kind = "exclusion"\n', "",
     "t.toml:24: fence.circle[0]: missing 'kind' (one of 'inclusion', 'exclusion')"),
    ("action = 1", "action = 6",
     "t.toml:12: fence: action = 6 is out of range: must be within 0..5 (ArduPilot's "
     "FENCE_ACTION: 0 report only, 1 RTL or LAND"),
    ("action = 1", 'action = "rtl"', "t.toml:12: fence: action must be a whole number"),
    ("margin_m = 1.0", "margin_m = -1.0",
     "t.toml:13: fence: margin_m = -1 m is out of range: must be within 0..1000 m"),
    ("max_alt_m = 8.0", "max_alt_m = 0.0",
     "t.toml:10: fence: max_alt_m = 0 m is out of range: must be above 0"),
    ("max_depth_m = 2.0", "max_depth_m = -1.0",
     "t.toml:11: fence: max_depth_m = -1 m is out of range: must be above 0"),
    ("{ north_m = 20.0, east_m = -5.0 }", "{ north_m = 20.0 }",
     "t.toml:19: fence.polygon[0].points[1]: north_m without east_m: a position needs both"),
    ("{ north_m = 20.0, east_m = -5.0 }", "[20.0, -5.0]",
     "t.toml:19: fence.polygon[0].points[1]: points[] must be a position table"),
    ("center = { north_m = 12.0, east_m = 5.0 }\n", "",
     "t.toml:24: fence.circle[0]: missing 'center'"),
    ("east_m = 0.0\nalt_m = 5.0", "east_m = 0.0",
     "t.toml:29: rally[0]: missing 'alt_m' (length in m)"),
    ("east_m = 0.0\nalt_m = 5.0", "east_m = 0.0\nalt_m = -1.0",
     "t.toml:32: rally[0]: alt_m = -1 m is out of range: must be within 0..10000 m"),
    ("[[rally]]\nnorth_m = 2.0\n", "[[rally]]\n",
     "t.toml:29: rally[0]: east_m without north_m: a position needs both"),
])
def test_bad_fence_input_is_one_located_line(old: str, new: str, message: str) -> None:
    assert old in BASE
    problem = _one(BASE.replace(old, new, 1))
    assert problem.startswith(message), problem
    assert "\n" not in problem


def test_an_empty_fence_is_refused() -> None:
    start, end = BASE.index("[fence]"), BASE.index("[[rally]]")
    problem = _one(BASE[:start] + "[fence]\naction = 1\n\n" + BASE[end:])
    assert problem.startswith("t.toml:9: fence: the fence has nothing to enforce")


def test_a_bad_fence_is_reported_with_every_other_problem_and_nothing_is_half_read() -> None:
    text = BASE.replace("radius_m = 1.5", "radius_m = 0.0").replace(
        '{ type = "dive", depth_m = 0.5 }', '{ type = "dive", depth_m = "deep" }')
    with pytest.raises(PlanError) as info:
        loads_toml(text, "t.toml")
    paths = [i.path for i in info.value.errors]
    assert ("fence", "circle", 0) in paths and ("phases", 1, "items", 0) in paths


# -- the planning check -------------------------------------------------------------------------


@pytest.mark.parametrize(("old", "new", "message"), [
    ('{ type = "land", north_m = 6.0, east_m = 0.0 }',
     '{ type = "land", north_m = 6.0, east_m = -6.0 }',
     "t.toml:39: phases[0].items[1]: this land (6.0 m N, -6.0 m E of home) is outside the "
     "inclusion polygon fence.polygon[0]: the vehicle would breach the fence there (action 1: "
     "RTL or LAND in the air, surface in the water)"),
    ('{ type = "land", north_m = 6.0, east_m = 0.0 }',
     '{ type = "land", north_m = 6.0, east_m = -4.5 }',
     "t.toml:39: phases[0].items[1]: this land (6.0 m N, -4.5 m E of home) is only 0.50 m "
     "from the edge of the inclusion polygon fence.polygon[0], within the fence's 1 m margin "
     "(margin_m): items keep that far inside so that a GPS error or an overshoot does not "
     "breach the fence"),
    ('{ type = "land", north_m = 6.0, east_m = 0.0 }',
     '{ type = "land", north_m = 12.0, east_m = 5.5 }',
     "t.toml:39: phases[0].items[1]: this land (12.0 m N, 5.5 m E of home) is inside the "
     "exclusion circle fence.circle[0]"),
    ('{ type = "takeoff", alt_m = 1.5 },\n  { type = "land", north_m = 6.0',
     '{ type = "takeoff", alt_m = 9.0 },\n  { type = "land", north_m = 6.0',
     "t.toml:38: phases[0].items[0]: altitude 9 m is above the fence's 8 m ceiling "
     "(fence.max_alt_m): the vehicle would breach the fence there"),
    ('{ type = "dive", depth_m = 0.5 }', '{ type = "dive", depth_m = 2.5 }',
     "t.toml:46: phases[1].items[0]: depth 2.5 m is below the fence's 2 m floor "
     "(fence.max_depth_m): the vehicle would breach the fence there (action 1"),
    ("north_m = 2.0\neast_m = 0.0\nalt_m = 5.0", "north_m = 2.0\neast_m = -8.0\nalt_m = 5.0",
     "t.toml:30: rally[0]: this rally point (2.0 m N, -8.0 m E of home) is outside the "
     "inclusion polygon fence.polygon[0]: RTL would fly into a breach"),
    ("north_m = 2.0\neast_m = 0.0\nalt_m = 5.0", "north_m = 2.0\neast_m = 0.0\nalt_m = 9.0",
     "t.toml:32: rally[0]: rally altitude 9 m is above the fence's 8 m ceiling"),
    ("center = { north_m = 12.0, east_m = 5.0 }\nradius_m = 1.5",
     "center = { north_m = 3.0, east_m = 0.0 }\nradius_m = 0.8",
     "t.toml:39: phases[0].items[1]: the way to this land crosses the edge of the exclusion "
     "circle fence.circle[0] at (2.2 m N, 0.0 m E of home): the vehicle goes straight between "
     "items, so it would breach the fence; add a waypoint to go round"),
    ('kind = "exclusion"\ncenter = { north_m = 12.0, east_m = 5.0 }\nradius_m = 1.5',
     'kind = "inclusion"\ncenter = { north_m = 12.0, east_m = 5.0 }\nradius_m = 0.5',
     "t.toml:27: fence.circle[0]: an inclusion circle of radius 0.5 m within the fence's 1 m "
     "margin leaves no room inside"),
])
def test_the_check_keeps_the_plan_inside_the_fence(old: str, new: str, message: str) -> None:
    assert old in BASE
    with pytest.raises(PlanError) as info:
        loads_toml(BASE.replace(old, new, 1), "t.toml")
    problems = [str(i) for i in info.value.errors]
    assert any(p.startswith(message) for p in problems), problems


def test_home_outside_the_fence() -> None:
    text = BASE.replace("north_m = -5.0, east_m = -5.0", "north_m = 1.0, east_m = -5.0").replace(
        "north_m = -5.0, east_m = 10.0", "north_m = 1.0, east_m = 10.0")
    with pytest.raises(PlanError) as info:
        loads_toml(text, "t.toml")
    problems = [str(i) for i in info.value.errors]
    assert problems[0] == ("t.toml:15: fence.polygon[0]: home is outside the inclusion polygon "
                           "fence.polygon[0]: the vehicle starts there, and ArduCopter will "
                           "not arm outside its fence")


def test_a_start_inside_an_exclusion_zone() -> None:
    plan = loads_toml(BASE).plan
    bad = replace(plan, fence=replace(FENCE, circles=(FenceCircle(False, NE(0.5, 0.0), 1.0),)))
    messages = [str(i) for i in check(bad).errors]
    assert "fence.circle[0]: home is inside the exclusion circle fence.circle[0]: the vehicle " \
           "starts there, and ArduCopter will not arm outside its fence" in messages


def test_code_built_fences_get_the_same_rules() -> None:
    plan = loads_toml(BASE).plan
    bad = replace(plan, fence=Fence(
        (FencePolygon(True, POLYGON.points[:2]), FencePolygon(False, (NE(0, 0),) * 3)),
        (FenceCircle(False, NE(12, 5), float("nan")),), None, -1.0, 9, float("nan")))
    messages = {str(i) for i in check(bad).errors}
    assert messages >= {
        "fence: action = 9 is not a FENCE_ACTION: one of ArduPilot's 0..5 (0 report only, 1 "
        "RTL or LAND, 2 always LAND, 3 SmartRTL or RTL or LAND, 4 BRAKE or LAND, 5 SmartRTL or "
        "LAND)",
        "fence: margin_m = nan must be 0 m or more",
        "fence: max_depth_m = -1 must be a positive number of metres",
        "fence.polygon[0]: a polygon needs at least 3 points, this one has 2",
        "fence.polygon[1].points[0]: points[0] is the same as points[2]",
        "fence.circle[0]: radius_m = nan must be a positive number of metres",
    }, messages
    # a broken fence does not stop the other rules: the battery estimate still runs
    assert check(bad).estimate is not None


def test_polygon_rules() -> None:
    assert polygon_problem([(0, 0), (0, 1), (1, 1), (1, 0)]) is None
    assert polygon_problem([(0, 0), (1, 1), (2, 2)]) == (
        None, "the points are all on one line: the polygon encloses no area")
    assert polygon_problem([(0, 0), (1, 0)] * 130)[1].startswith(
        "a polygon has at most 255 points")
    vertex, why = polygon_problem([(0, 0), (2, 2), (2, 0), (0, 2)])
    assert vertex == 2 and "crosses the edge from points[0]" in why
    # a concave polygon is fine; its notch is outside
    u = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (5.0, 10.0), (5.0, 2.0), (0.0, 2.0)]
    assert polygon_problem(u) is None
    fence = Fence((FencePolygon(True, tuple(NE(n, e) for n, e in u)),))
    clear, _ = clearance_m(fence, DEFAULT_HOME, [(1.0, 1.0), (2.0, 5.0), (8.0, 5.0)])
    assert clear[0] == pytest.approx(1.0) and clear[1] < 0 and clear[2] == pytest.approx(2.0)


# -- QGroundControl .plan -----------------------------------------------------------------------

# A .plan file as QGroundControl saves it (4-space indents, sorted keys): a take-off and a
# landing on the river, an inclusion polygon, an exclusion circle, a breach return point
# (ArduPlane's) and two rally points.
QGC_PLAN = """\
{
    "fileType": "Plan",
    "geoFence": {
        "breachReturn": [
            51.7463,
            -1.2585,
            10
        ],
        "circles": [
            {
                "circle": {
                    "center": [
                        51.74645,
                        -1.2584
                    ],
                    "radius": 2.5
                },
                "inclusion": false,
                "version": 1
            }
        ],
        "polygons": [
            {
                "inclusion": true,
                "polygon": [
                    [
                        51.74625,
                        -1.25865
                    ],
                    [
                        51.7465,
                        -1.25865
                    ],
                    [
                        51.7465,
                        -1.25835
                    ],
                    [
                        51.74625,
                        -1.25835
                    ]
                ],
                "version": 1
            }
        ],
        "version": 2
    },
    "groundStation": "QGroundControl",
    "mission": {
        "cruiseSpeed": 3,
        "firmwareType": 3,
        "globalPlanAltitudeMode": 1,
        "hoverSpeed": 3,
        "items": [
            {
                "AMSLAltAboveTerrain": null,
                "Altitude": 2,
                "AltitudeMode": 1,
                "autoContinue": true,
                "command": 22,
                "doJumpId": 1,
                "frame": 3,
                "params": [
                    0,
                    0,
                    0,
                    null,
                    51.7463,
                    -1.2585,
                    2
                ],
                "type": "SimpleItem"
            },
            {
                "AMSLAltAboveTerrain": null,
                "Altitude": 0,
                "AltitudeMode": 1,
                "autoContinue": true,
                "command": 21,
                "doJumpId": 2,
                "frame": 3,
                "params": [
                    0,
                    0,
                    0,
                    null,
                    51.74635,
                    -1.2585,
                    0
                ],
                "type": "SimpleItem"
            }
        ],
        "plannedHomePosition": [
            51.7463,
            -1.2585,
            56
        ],
        "vehicleType": 2,
        "version": 2
    },
    "rallyPoints": {
        "points": [
            [
                51.74632,
                -1.2585,
                10
            ],
            [
                51.7464,
                -1.2586,
                15
            ]
        ],
        "version": 2
    },
    "version": 1
}
"""


def test_plan_import_reads_the_fence_and_rally_points_as_qgroundcontrol_writes_them(
        tmp_path: Path) -> None:
    path = tmp_path / "qgc.plan"
    path.write_text(QGC_PLAN)
    plan = validate(path).plan
    assert plan.fence == Fence(
        (FencePolygon(True, (LatLon(51.74625, -1.25865), LatLon(51.7465, -1.25865),
                             LatLon(51.7465, -1.25835), LatLon(51.74625, -1.25835))),),
        (FenceCircle(False, LatLon(51.74645, -1.2584), 2.5),),
        None, None, 1, 2.0)  # not in a .plan: no limits, ArduCopter's action and margin
    assert plan.rally == (RallyPoint(LatLon(51.74632, -1.2585), 10.0),
                          RallyPoint(LatLon(51.7464, -1.2586), 15.0))
    # and back: the same geoFence (less the return point) and rallyPoints
    out = tmp_path / "again.plan"
    save(plan, out)
    doc, src = json.loads(out.read_text()), json.loads(QGC_PLAN)
    del src["geoFence"]["breachReturn"]
    assert doc["geoFence"] == src["geoFence"]
    assert doc["rallyPoints"] == src["rallyPoints"]
    again = load(out)  # named after its file: the phase's name differs
    assert again.fence == plan.fence and again.rally == plan.rally
    assert again.phases[0].items == plan.phases[0].items


def test_plan_import_local_positions_and_rally_version_3() -> None:
    doc = json.loads(QGC_PLAN)
    doc["rallyPoints"] = {"points": [
        {"coordinate": [51.74632, -1.2585, 10], "frame": 3},
        {"coordinate": [51.7464, -1.2586, 71], "frame": 0}], "version": 3}
    got = loads_qgc_document(json.dumps(doc), "f", local=True)
    # north/east rounded to the coarsest step that gives the same degE7 back
    assert got.rally == (RallyPoint(NE(2.23, 0.0), 10.0), RallyPoint(NE(11.13, -6.91), 15.0))
    assert got.fence is not None and got.fence.circles[0].center == NE(16.69, 6.91)


def test_toml_to_plan_to_toml_keeps_the_fence_zones_and_rally(tmp_path: Path) -> None:
    plan = loads_toml(BASE).plan
    one = replace(plan, phases=plan.phases[:1], rally=(*plan.rally, RallyPoint(
        LatLon(51.74632, -1.2585), 4.0)))
    save(one, tmp_path / "one.plan")
    back = validate(tmp_path / "one.plan", local=True).plan
    assert back.fence == replace(FENCE, max_alt_m=None, max_depth_m=None, margin_m=2.0)
    assert back.rally == (plan.rally[0], RallyPoint(NE(2.23, 0.0), 4.0))
    latlon = validate(tmp_path / "one.plan").plan
    assert latlon.rally[1] == one.rally[1]  # latitude/longitude come back exactly


def _geofence(**change: object) -> str:
    doc = json.loads(QGC_PLAN)
    doc["geoFence"].update(change)
    return json.dumps(doc)


@pytest.mark.parametrize(("text", "message"), [
    (_geofence(version=1), "f: geoFence.version: geoFence version 1 is the old format, which "
                           "QGroundControl itself ignores"),
    (_geofence(polygons=[{"inclusion": True, "polygon": [[51.7, -1.2]] * 3, "version": 2}]),
     "f: geoFence.polygons[0].version: fence polygon version 2 is not supported (expected 1)"),
    (_geofence(polygons=[{"inclusion": "yes", "polygon": [], "version": 1}]),
     "f: geoFence.polygons[0].inclusion: inclusion must be true or false, got 'yes'"),
    (_geofence(polygons=[{"inclusion": True, "polygon": [[51.7, -1.2], [51.7], [1, 2]],
                          "version": 1}]),
     "f: geoFence.polygons[0].polygon[1]: a point must be [lat, lon] numbers, got [51.7]"),
    (_geofence(polygons=[{"inclusion": True, "polygon": [[95, -1.2], [51.7, 1], [1, 2]],
                          "version": 1}]),
     "f: geoFence.polygons[0].polygon[0]: latitude 95, longitude -1.2 is out of range"),
    (_geofence(circles=[{"circle": {"center": [51.7463, -1.2585], "radius": 50},
                         "homeCentered": True, "inclusion": True, "version": 2}]),
     "f: geoFence.circles[0]: a home-centred circle has no plan equivalent"),
    (_geofence(circles=[{"circle": {"center": [51.7463, -1.2585]}, "inclusion": False}]),
     "f: geoFence.circles[0].circle.radius: radius must be a number of metres, got None"),
    (QGC_PLAN.replace('"version": 2\n    },\n    "version": 1',
                      '"version": 1\n    },\n    "version": 1'),
     "f: rallyPoints.version: rallyPoints version 1 is the old format"),
])
def test_plan_fence_bad_input(text: str, message: str) -> None:
    with pytest.raises(PlanError) as info:
        loads_qgc_document(text, "f")
    assert str(info.value.issues[0]).startswith(message), str(info.value)


def test_plan_fence_problems_found_by_the_check_point_into_the_json(tmp_path: Path) -> None:
    doc = json.loads(QGC_PLAN)
    doc["geoFence"]["polygons"][0]["polygon"] = doc["geoFence"]["polygons"][0]["polygon"][:2]
    doc["geoFence"]["circles"][0]["circle"]["radius"] = -1
    doc["rallyPoints"]["points"][1][1] = -1.2595
    path = tmp_path / "bad.plan"
    path.write_text(json.dumps(doc))
    with pytest.raises(PlanError) as info:
        validate(path)
    assert [str(i) for i in info.value.errors] == [
        f"{path}: geoFence.polygons[0]: a polygon needs at least 3 points, this one has 2",
        f"{path}: geoFence.circles[0]: radius_m = -1 must be a positive number of metres",
    ]
    doc["geoFence"] = json.loads(QGC_PLAN)["geoFence"]
    path.write_text(json.dumps(doc))
    with pytest.raises(PlanError) as info:
        validate(path)
    (problem,) = [str(i) for i in info.value.errors]
    assert problem.startswith(f"{path}: rallyPoints.points[1]: this rally point (11.1 m N, "
                              "-69.1 m E of home) is outside the inclusion polygon")


def test_dumps_qgc_plan_without_a_fence_writes_qgroundcontrols_empty_sections() -> None:
    items = (MissionItem(seq=0, frame=0, command=16, x=517463000, y=-12585000, z=56.0),)
    doc = json.loads(dumps_qgc_plan(items))
    assert doc["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert doc["rallyPoints"] == {"points": [], "version": 2}


# -- MAVLink ------------------------------------------------------------------------------------


def _plan(fence: Fence | None = FENCE, rally: tuple[RallyPoint, ...] = ()) -> Plan:
    return Plan(Metadata("m"), (Phase("p", Domain.AERIAL, (Takeoff(alt_m=1.0),)),),
                fence=fence, rally=rally)


def test_fence_items_are_what_ardupilot_stores() -> None:
    home = DEFAULT_HOME
    items = fence_items(_plan())
    assert [i.seq for i in items] == list(range(5))  # no home item: seq 0 is the first vertex
    assert {i.mission_type for i in items} == {FENCE_LIST}
    assert {i.frame for i in items} == {mav.MAV_FRAME_GLOBAL_INT}
    vertices, circle = items[:4], items[4]
    assert {v.command for v in vertices} == {mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION}
    assert {(v.param1, v.param2, v.z) for v in vertices} == {(4.0, 0.0, 0.0)}
    lat, lon, _ = home.ned_to_geodetic(-5.0, -5.0, 0.0)
    assert (vertices[0].x, vertices[0].y) == (round(lat * 1e7), round(lon * 1e7))
    assert circle.command == mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION and circle.param1 == 1.5
    assert fence_items(_plan(None)) == ()
    # and back: the zones exactly, the limits from the parameters
    again = fence_from_items(items, home, fence_params(_plan()), local=True)
    assert again == FENCE
    assert fence_from_items(items, home, local=True) == replace(
        FENCE, max_alt_m=None, max_depth_m=None, margin_m=2.0)
    assert fence_from_items((), home) is None


def test_rally_items_are_what_ardupilot_stores() -> None:
    rally = (RallyPoint(NE(2.0, 0.0), 5.0), RallyPoint(LatLon(51.7464, -1.2586), 7.5))
    items = rally_items(_plan(rally=rally))
    assert [(i.seq, i.mission_type, i.command, i.frame, i.z) for i in items] == [
        (0, RALLY_LIST, mav.MAV_CMD_NAV_RALLY_POINT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 5.0),
        (1, RALLY_LIST, mav.MAV_CMD_NAV_RALLY_POINT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 7.5)]
    assert (items[1].x, items[1].y) == (517464000, -12586000)
    assert rally_from_items(items, DEFAULT_HOME) == (
        RallyPoint(LatLon(items[0].x / 1e7, items[0].y / 1e7), 5.0), rally[1])
    assert rally_from_items(items, DEFAULT_HOME, local=True)[0] == rally[0]
    # ArduPilot's download frame (relative, not _INT) reads the same
    legacy = tuple(replace(i, frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT) for i in items)
    assert rally_from_items(legacy, DEFAULT_HOME) == rally_from_items(items, DEFAULT_HOME)


def test_fence_params() -> None:
    assert fence_params(_plan(None)) == {"FENCE_ENABLE": 0.0}
    assert fence_params(_plan()) == {
        "FENCE_ACTION": 1.0, "FENCE_ALT_MAX": 8.0, "FENCE_DEPTH_MAX": 2.0, "FENCE_ENABLE": 1.0,
        "FENCE_MARGIN": 1.0, "FENCE_TYPE": 1.0 + 4.0 + 16.0}
    zones_only = fence_params(_plan(replace(FENCE, max_alt_m=None, max_depth_m=None)))
    assert zones_only["FENCE_TYPE"] == 4.0 and "FENCE_ALT_MAX" not in zones_only
    alt_only = fence_params(_plan(Fence(max_alt_m=10.0, action=0, margin_m=0.5)))
    assert alt_only == {"FENCE_ACTION": 0.0, "FENCE_ALT_MAX": 10.0, "FENCE_ENABLE": 1.0,
                        "FENCE_MARGIN": 0.5, "FENCE_TYPE": 1.0}
    assert fence_from_items((), DEFAULT_HOME, alt_only) == Fence(max_alt_m=10.0, action=0,
                                                                 margin_m=0.5)


def _vertex(seq: int, count: float, command: int = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            **kw: object) -> MissionItem:
    fields: dict[str, object] = dict(seq=seq, frame=mav.MAV_FRAME_GLOBAL, command=command,
                                     param1=count, x=517463000 + seq * 100, y=-12585000 + (
                                         seq % 2) * 100, mission_type=FENCE_LIST)
    fields.update(kw)
    return MissionItem(**fields)  # type: ignore[arg-type]


@pytest.mark.parametrize(("items", "message"), [
    ([_vertex(0, 3), _vertex(1, 4), _vertex(2, 3)],
     "items[1]: this vertex says 4 vertices, but the polygon it is in (from seq 0) says 3 "
     "inclusion vertices and has only 1 so far"),
    ([_vertex(0, 3), _vertex(1, 3), _vertex(2, 3, mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)],
     "items[2]: this vertex is of the other kind, but the polygon it is in (from seq 0)"),
    ([_vertex(0, 2), _vertex(1, 2)],
     "items[0]: vertex count (param1) 2: a polygon has 3 to 255 vertices"),
    ([_vertex(0, 4), _vertex(1, 4), _vertex(2, 4)],
     "items[2]: the list ends inside the polygon that starts at seq 0: it says 4 vertices and "
     "has 3"),
    ([_vertex(0, 3), _vertex(1, 3), _vertex(2, 0.0, mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION)],
     "items[2]: a circle inside the polygon that starts at seq 0"),
    ([_vertex(0, -5.0, mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)],
     "items[0]: circle radius -5 m: a circle's radius (param1) must be a positive number"),
    ([_vertex(0, 3, frame=mav.MAV_FRAME_LOCAL_NED)],
     "items[0]: MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION (5001) in MAV_FRAME_LOCAL_NED: fence "
     "points are latitude and longitude"),
    ([_vertex(0, 3, mission_type=0)], "items[0]: a mission_type 0 item in a fence list"),
    ([_vertex(1, 3)], "items[0]: seq 1 at position 0: a fence list runs from seq 0 in order"),
    # MAV_CMD_NAV_FENCE_HOME_CIRCLE_INCLUSION, newer than the installed dialect
    ([_vertex(0, 50.0, 5005)], "items[0]: command 5005 has no plan equivalent"),
    ([_vertex(0, 3, x=91 * 10**7)], "items[0]: latitude 91, longitude -1.2585 is out of range"),
])
def test_malformed_fence_lists_are_refused_with_the_items_seq(items: list[MissionItem],
                                                              message: str) -> None:
    with pytest.raises(PlanError) as info:
        fence_from_items(items, DEFAULT_HOME)
    assert str(info.value.issues[0]).startswith(message), str(info.value)


def test_fence_lists_as_qgroundcontrol_and_ardupilot_send_them() -> None:
    # QGroundControl uploads MAV_FRAME_GLOBAL vertices, autocontinue 0; ArduPilot keeps a
    # return point (ArduPlane's) that ArduCopter ignores; the inclusion group is ignored too
    items = [_vertex(0, 0.0, mav.MAV_CMD_NAV_FENCE_RETURN_POINT),
             *(_vertex(k, 3, param2=1.0) for k in (1, 2, 3))]
    fence = fence_from_items(items, DEFAULT_HOME)
    assert fence is not None and len(fence.polygons) == 1 and len(fence.polygons[0].points) == 3
    with pytest.raises(PlanError, match=r"params.FENCE_ACTION: FENCE_ACTION = 7 is not one of"):
        fence_from_items(items, DEFAULT_HOME, {"FENCE_ACTION": 7.0})


@pytest.mark.parametrize(("change", "message"), [
    (dict(command=mav.MAV_CMD_NAV_WAYPOINT), "MAV_CMD_NAV_WAYPOINT (16) in a rally list"),
    (dict(frame=mav.MAV_FRAME_GLOBAL), "a rally point in MAV_FRAME_GLOBAL: ArduPilot takes"),
    (dict(z=-2.0), "rally altitude -2 m: a rally point is 0 to 10000 m above the surface"),
    (dict(mission_type=FENCE_LIST), "a mission_type 1 item in a rally list"),
    (dict(y=-181 * 10**7), "latitude 51.7463, longitude -181 is out of range"),
])
def test_malformed_rally_lists_are_refused(change: dict[str, object], message: str) -> None:
    (good,) = rally_items(_plan(rally=(RallyPoint(NE(1.0, 1.0), 5.0),)))
    with pytest.raises(PlanError) as info:
        rally_from_items([replace(good, **change)], DEFAULT_HOME)  # type: ignore[arg-type]
    assert str(info.value.issues[0]).startswith(f"items[0]: {message}"), str(info.value)


# -- properties ---------------------------------------------------------------------------------

SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def convex_polygons(draw: st.DrawFn) -> FencePolygon:
    """A convex polygon about home: corners at increasing angles, as degE7 points."""
    count = draw(st.integers(3, 12))
    angles = sorted(draw(st.lists(st.floats(0, 6.28), min_size=count, max_size=count,
                                  unique=True)))
    radius = draw(st.floats(5, 500))
    corners = []
    for a in angles:
        lat, lon, _ = DEFAULT_HOME.ned_to_geodetic(radius * math.cos(a), radius * math.sin(a),
                                                   0.0)
        corners.append(LatLon(round(lat * 1e7) / 1e7, round(lon * 1e7) / 1e7))
    return FencePolygon(draw(st.booleans()), tuple(corners))


circles = st.builds(lambda inc, dn, de, r: FenceCircle(inc, LatLon(
    round((DEFAULT_HOME.lat_deg + dn) * 1e7) / 1e7, round((DEFAULT_HOME.lon_deg + de) * 1e7) / 1e7),
    r), st.booleans(), st.floats(-1e-3, 1e-3), st.floats(-1e-3, 1e-3),
    st.floats(0.125, 1000, width=32))
fences = st.builds(Fence, st.lists(convex_polygons(), max_size=3).map(tuple),
                   st.lists(circles, max_size=3).map(tuple),
                   st.one_of(st.none(), st.floats(0.5, 100, width=32)),
                   st.one_of(st.none(), st.floats(0.125, 50, width=32)),
                   st.integers(0, 5), st.floats(0, 20, width=32)).filter(
    lambda f: bool(f.zones) or f.max_alt_m is not None or f.max_depth_m is not None)


@SETTINGS
@given(fences)
def test_fence_items_and_params_invert(fence: Fence) -> None:
    plan = _plan(fence)
    items = fence_items(plan)
    assert all(MissionItem.from_message(i.to_message(type("T", (), {
        "system": 1, "component": 1})())) == i for i in items)
    assert fence_from_items(items, DEFAULT_HOME, fence_params(plan)) == fence


@SETTINGS
@given(fences)
def test_fence_toml_form_round_trips(fence: Fence) -> None:
    plan = replace(loads_toml(BASE).plan, fence=fence)
    again, issues = parse_document(tomllib.loads(dumps_toml(plan)))
    assert not [i for i in issues if i.is_error], issues
    assert again == plan


# -- the summaries ------------------------------------------------------------------------------


def test_validate_prints_the_fence_and_rally(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "t.toml"
    path.write_text(BASE)
    assert main(["validate", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[3] == (
        "  fence: 1 inclusion polygon (4 points), 1 exclusion circle (radius 1.5 m), max alt "
        "8 m, max depth 2 m, action 1 (RTL or LAND; in water: surface), margin 1 m; closest "
        "approach 5.0 m inside fence.polygon[0]'s edge at N 0.0 E 0.0, on the way to "
        "phases[0].items[0]; highest 1.5 m of 8 m; deepest 0.5 m of 2 m")
    assert lines[4] == "  rally: 1 point: N 2.0 E 0.0 at 5 m"


def test_check_prints_the_fence_and_its_closest_approach(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "t.toml"
    # the land moves 0.5 m west of the margin's 1 m: 1.5 m from the polygon's west edge
    path.write_text(BASE.replace('{ type = "land", north_m = 6.0, east_m = 0.0 }',
                                 '{ type = "land", north_m = 6.0, east_m = -3.5 }'))
    assert check_main(str(path), False) == 0
    out = capsys.readouterr().out
    assert "closest approach 1.5 m inside fence.polygon[0]'s edge at N 6.0 E -3.5, on the " \
           "way to phases[0].items[1]" in out
    assert check_main(str(path), True) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["fence"] == {"clearance_m": 1.5, "north_m": 6.0, "east_m": -3.5, "phase": 0,
                            "item": 1, "zone": "fence.polygon[0]", "highest_m": 1.5,
                            "deepest_m": 0.5}
    assert doc["fence_summary"][1] == "rally: 1 point: N 2.0 E 0.0 at 5 m"


def test_the_documented_fence_validates() -> None:
    doc = (Path(__file__).resolve().parents[1] / "docs" / "missions.md").read_text()
    block = doc.split("## Geofence and rally points", 1)[1].split("```toml\n", 1)[1]
    block = block.split("```", 1)[0]
    text = BASE[:BASE.index("[fence]")] + block + "\n" + BASE[BASE.index("[[phases]]"):]
    report = loads_toml(text, "docs/missions.md")
    assert report.ok and not report.warnings
    fence = report.plan.fence
    assert fence is not None and fence.action == FenceAction.RTL_OR_LAND
    assert [len(p.points) for p in fence.polygons] == [4] and len(fence.circles) == 1


def test_the_estimate_flies_an_rtl_to_the_nearest_rally_point_as_the_vehicle_does():
    from missions import ReturnToLaunch, Waypoint
    from missions import estimate as estimate_plan

    def plan(rally: tuple[RallyPoint, ...]) -> Plan:
        items = (Takeoff(alt_m=5.0), Waypoint(position=NE(-30.0, 0.0), alt_m=5.0),
                 ReturnToLaunch())
        return Plan(Metadata("rtl"), (Phase("air", Domain.AERIAL, items),), rally=rally)

    home_only = estimate_plan(plan(())).phases[0].legs[-1].end
    near = estimate_plan(plan((RallyPoint(NE(-25.0, 0.0), 5.0),))).phases[0].legs[-1].end
    far = estimate_plan(plan((RallyPoint(NE(40.0, 0.0), 5.0),))).phases[0].legs[-1].end
    assert (home_only.north_m, home_only.east_m) == (0.0, 0.0)
    assert (near.north_m, near.east_m) == (-25.0, 0.0)  # nearer than home: lands there
    assert (far.north_m, far.east_m) == (0.0, 0.0)  # home is nearer
