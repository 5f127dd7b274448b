"""Property tests over generated plans: the TOML form round-trips, translation to MAVLink and
back gives the same items, every file format round-trips (pymavlink's loader included),
valid-by-construction plans pass the checks, and no malformed text gives anything but a
plan or one PlanError."""

from __future__ import annotations

import tomllib
import types
from dataclasses import replace

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from missions import (
    NE,
    Antenna,
    Band,
    ChangeSpeed,
    Constraints,
    Delay,
    Dive,
    Domain,
    Land,
    LatLon,
    Loiter,
    Metadata,
    Phase,
    Plan,
    PlanError,
    ReturnToLaunch,
    Speeds,
    StartMedium,
    Surface,
    Takeoff,
    Vehicle,
    Waypoint,
    World,
    check,
    dumps_qgc_plan,
    dumps_toml,
    dumps_wpl,
    loads_qgc_plan,
    loads_toml,
    loads_wpl,
    phases_from_missions,
    ready_plans,
    to_missions,
)
from missions.tomlio import parse_document
from missions.tomlscan import key_lines, line_for
from missions.wpl import memory_frame
from protocols.mission import MissionItem
from world.geo import DEFAULT_HOME

SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _num(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


ne = st.builds(NE, _num(-30, 30), _num(-30, 30))
latlon = st.builds(lambda dn, de: LatLon(DEFAULT_HOME.lat_deg + dn, DEFAULT_HOME.lon_deg + de),
                   _num(-2e-4, 2e-4), _num(-3e-4, 3e-4))
position = st.one_of(ne, latlon)
maybe_position = st.one_of(st.none(), position)
note = st.one_of(st.just(""), st.text(max_size=12))
alt, depth, seconds = _num(0.1, 50), _num(0.0, 5), _num(0, 600)


def _speed() -> st.SearchStrategy[ChangeSpeed]:
    return st.one_of(*(st.builds(ChangeSpeed, **{k: _num(0.01, 10)}, note=note)
                       for k in ("speed_m_s", "up_m_s", "down_m_s")))


aerial_item = st.one_of(
    st.builds(Takeoff, alt_m=alt, note=note),
    st.builds(Waypoint, position=position, alt_m=alt, hold_s=_num(0, 60), note=note),
    st.builds(Loiter, time_s=seconds, position=maybe_position,
              alt_m=st.one_of(st.none(), alt), inspect=st.booleans(), note=note),
    st.builds(Land, position=maybe_position, note=note),
    st.builds(ReturnToLaunch, note=note),
    _speed(),
    st.builds(Delay, time_s=seconds, note=note),
)
aquatic_item = st.one_of(
    st.builds(Waypoint, position=position, depth_m=depth, hold_s=_num(0, 60), note=note),
    st.builds(Loiter, time_s=seconds, position=maybe_position,
              depth_m=st.one_of(st.none(), depth), inspect=st.booleans(), note=note),
    st.builds(Dive, depth_m=_num(0.01, 5), position=maybe_position, note=note),
    st.builds(Surface, position=maybe_position, note=note),
    _speed(),
    st.builds(Delay, time_s=seconds, note=note),
)
maybe_speed = st.one_of(st.none(), _num(0.01, 10))
constraints = st.builds(Constraints, st.one_of(st.none(), _num(0.1, 100)),
                        st.one_of(st.none(), _num(0.1, 100)),
                        st.one_of(st.none(), _num(0, 99)))


@st.composite
def plans(draw: st.DrawFn) -> Plan:
    """Plans whose every value is in form (each item fits its phase's medium); they need not
    pass the checks."""
    names = draw(st.lists(st.text(min_size=1, max_size=8).filter(str.strip), min_size=1,
                          max_size=2, unique=True))
    vehicles = tuple(Vehicle(n, i + 1, draw(_num(0.5, 20)), draw(_num(10, 5000)),
                             draw(_num(10, 500))) for i, n in enumerate(names))
    phases = []
    for i in range(draw(st.integers(1, 4))):
        medium = draw(st.sampled_from(Domain))
        items = draw(st.lists(aerial_item if medium is Domain.AERIAL else aquatic_item,
                              min_size=1, max_size=6))
        vehicle = draw(st.sampled_from(names)) if len(names) > 1 else draw(
            st.sampled_from([None, names[0]]))
        phases.append(Phase(f"phase-{i}", medium, tuple(items),
                            Speeds(draw(maybe_speed), draw(maybe_speed), draw(maybe_speed)),
                            draw(constraints), vehicle, draw(note)))
    antennas = tuple(Antenna(f"a{k}", draw(st.sampled_from(Band)), draw(maybe_position),
                             draw(_num(0, 10))) for k in range(draw(st.integers(0, 2))))
    world = World(draw(st.sampled_from(["river", "open_water", "dry_land"])),
                  draw(st.sampled_from(["fresh", "brackish", "sea", "oil"])),
                  draw(st.one_of(st.none(), st.lists(ne, min_size=3, max_size=5).map(tuple))),
                  draw(st.one_of(st.none(), _num(0.5, 50))),
                  draw(st.one_of(st.none(), _num(0.5, 10))),
                  draw(st.one_of(st.none(), st.booleans())))
    return Plan(metadata=Metadata(draw(st.text(min_size=1, max_size=10).filter(str.strip)),
                                  draw(note), draw(note)),
                phases=tuple(phases), vehicles=vehicles, home=DEFAULT_HOME,
                start=draw(st.sampled_from(StartMedium)), start_position=draw(maybe_position),
                world=world, antennas=antennas, constraints=draw(constraints))


@SETTINGS
@given(plans())
def test_toml_form_round_trips_and_every_item_has_its_line(plan: Plan) -> None:
    text = dumps_toml(plan)
    again, issues = parse_document(tomllib.loads(text))
    assert not [i for i in issues if i.is_error], issues
    assert again == plan
    lines = key_lines(text)
    rows = text.split("\n")
    for i, phase in enumerate(plan.phases):
        for j in range(len(phase.items)):
            line = line_for(lines, ("phases", i, "items", j, "type"))
            assert line is not None
            assert rows[line - 1].lstrip().startswith('{ type = "')


@SETTINGS
@given(plans(), st.booleans())
def test_missions_to_plan_and_back_give_the_same_items(plan: Plan, local: bool) -> None:
    missions = to_missions(plan)
    again = phases_from_missions(plan, [m.items for m in missions], local=local)
    assert [m.items for m in to_missions(again)] == [m.items for m in missions]
    for mission in missions:
        assert mission.items[0].seq == 0
        assert len(mission.plan_item) == len(mission.items)


@SETTINGS
@given(plans())
def test_every_file_format_round_trips(plan: Plan) -> None:
    target = types.SimpleNamespace(system=1, component=1)
    for mission in to_missions(plan):
        items = mission.items
        assert loads_wpl(dumps_wpl(items))[0] == items
        assert loads_qgc_plan(dumps_qgc_plan(items)) == items
        # what pymavlink's MAVWPLoader would read from our text, line by line
        from pymavlink import mavwp

        loader = mavwp.MAVWPLoader()
        loader._read_waypoints_v110(dumps_wpl(items).splitlines(keepends=True)[1:])
        back = tuple(replace(m, frame=memory_frame(m.frame)) for m in (
            MissionItem.from_message(loader.wp(k)) for k in range(loader.count())))
        assert back == items
        assert all(MissionItem.from_message(i.to_message(target)) == i for i in items)


@SETTINGS
@given(plans())
def test_check_never_raises_and_locates_everything(plan: Plan) -> None:
    report = check(plan)
    for issue in report.issues:
        assert issue.message
        assert issue.path, issue
    if report.ok:
        assert report.estimate is not None
        assert loads_toml(dumps_toml(plan)).plan == plan


# -- valid by construction ------------------------------------------------------------------------


@st.composite
def valid_plans(draw: st.DrawFn) -> Plan:
    """Plans in open water that keep every rule: afloat at the start, each aquatic phase a dive,
    some waypoints within reach and a surface; each aerial one a takeoff, some waypoints and a
    landing on the water."""
    near = st.builds(NE, _num(-10, 10), _num(-10, 10))
    phases = []
    for i, medium in enumerate(draw(st.lists(st.sampled_from(Domain), min_size=1, max_size=3))):
        if medium is Domain.AQUATIC:
            items: list[object] = [Dive(depth_m=draw(_num(0.1, 2.5)))]
            items += [Waypoint(position=draw(near), depth_m=draw(_num(0.0, 2.5)))
                      for _ in range(draw(st.integers(0, 2)))]
            if draw(st.booleans()):
                items.append(Loiter(time_s=draw(_num(0, 10)), inspect=True))
            items.append(Surface(position=draw(st.one_of(st.none(), near))))
            speeds = Speeds(draw(st.one_of(st.none(), _num(0.2, 0.35))))
        else:
            items = [Takeoff(alt_m=draw(_num(0.5, 5)))]
            items += [Waypoint(position=draw(near), alt_m=draw(_num(0.5, 5)))
                      for _ in range(draw(st.integers(0, 2)))]
            if draw(st.booleans()):
                items.append(ChangeSpeed(speed_m_s=draw(_num(0.5, 3.0))))
            items.append(Land(position=draw(st.one_of(st.none(), near))))
            speeds = Speeds(draw(st.one_of(st.none(), _num(0.5, 3.0))))
        phases.append(Phase(f"p{i}", medium, tuple(items), speeds))  # type: ignore[arg-type]
    return Plan(metadata=Metadata("generated"), phases=tuple(phases),
                vehicles=(Vehicle(aerial_battery_mah=4000.0),), start=StartMedium.FLOATING,
                world=World(preset="open_water", fluid=draw(st.sampled_from(["fresh", "sea"]))))


@SETTINGS
@given(valid_plans())
def test_plans_built_to_the_rules_pass_them(plan: Plan) -> None:
    report = check(plan)
    assert report.ok and not report.warnings, [str(i) for i in report.issues]
    assert loads_toml(dumps_toml(plan)).plan == plan


# -- bad input ------------------------------------------------------------------------------------

_SEEDS = [p.read_text() for p in ready_plans().values()]
_JUNK = ["", "=", "[", "]]", "nan", "-1e9", '"x"', "{", "}", "[[phases]]", "type = 1",
         "items = 3", "alt_m = true", "# c", "\\", "'''", 'depth = "9 furlongs"']


@st.composite
def mangled(draw: st.DrawFn) -> str:
    lines = draw(st.sampled_from(_SEEDS)).splitlines()
    for _ in range(draw(st.integers(1, 3))):
        k = draw(st.integers(0, len(lines) - 1))
        action = draw(st.sampled_from(["drop", "dup", "junk", "cut"]))
        if action == "drop":
            del lines[k]
        elif action == "dup":
            lines.insert(k, lines[k])
        elif action == "junk":
            lines.insert(k, draw(st.sampled_from(_JUNK)))
        else:
            cut = draw(st.integers(0, len(lines[k])))
            lines[k] = lines[k][:cut] + draw(st.sampled_from(_JUNK))
        if not lines:
            lines = [""]
    return "\n".join(lines)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mangled())
def test_malformed_text_gives_a_plan_or_one_plan_error(text: str) -> None:
    try:
        report = loads_toml(text, "m.toml")
    except PlanError as exc:
        assert exc.errors
        for issue in exc.issues:
            assert str(issue).startswith("m.toml")
    else:
        assert report.ok and report.plan.phases  # a whole, valid plan: never a partial one
