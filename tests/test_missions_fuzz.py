"""Hostile plans (docs/security.md, "Files"): random TOML and JSON structures, mutations of the
ready plans, damaged .waypoints and raw text damage, through ``missions.loads`` (what ``load``,
``validate``, ``python -m missions validate`` and ``amphib-gcs fly`` read with). Each gives a
valid plan or one PlanError whose every problem is one line; never another exception, never a
RecursionError, however deep or long the input. Seeded (hypothesis derandomized) and fast."""

from __future__ import annotations

import json
import math
import random
import tomllib
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import missions
from missions import PlanError, dumps_qgc_plan, dumps_wpl, fence_items, rally_items, to_missions
from missions.limits import MAX_NESTING, MAX_PLAN_BYTES, MISSION_MAX_ITEMS

SETTINGS = settings(max_examples=120, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
READY = {name: path.read_text() for name, path in missions.ready_plans().items()}
SMOKE = READY["smoke"]
# Strings a hostile file might hold where a name or a number belongs.
WEIRD = ["", " ", "\n", "a\nb", "\x00", "\u2028", "²", "٣", "1e999", "nan", "-0", "0x10",
         "inf", "3 furlongs", "5 m", "5 mm", "١٢٣", "🛸", "'", '"', "\\", "x" * 300,
         "[[[[", "{}", "waypoint", "aerial", "aquatic", "takeoff"]


def _assert_outcome(run: Any) -> None:
    """``run()`` gives a report, or a PlanError of one-line problems: nothing else."""
    try:
        report = run()
    except PlanError as exc:
        assert exc.errors
        for issue in exc.issues:
            text = str(issue)
            assert "\n" not in text and "\r" not in text, text
            assert len(text) < 700, text
    else:
        assert report.ok and report.plan.phases


def _toml(text: str) -> Any:
    return lambda: missions.loads(text, "toml", source="f.toml")


# -- generating structures ------------------------------------------------------------------------


scalar = st.one_of(st.booleans(), st.integers(-2**70, 2**70), st.floats(),
                   st.text(max_size=8), st.sampled_from(WEIRD),
                   st.sampled_from([0, 1, -1, 65535, 65536, 2**31, 1e30, -1e6, 0.5]))
structure = st.recursive(scalar, lambda inner: st.one_of(
    st.lists(inner, max_size=4),
    st.dictionaries(st.one_of(st.text(max_size=6), st.sampled_from(WEIRD)), inner, max_size=4)),
    max_leaves=12)


def toml_value(value: Any) -> str:
    """``value`` as an inline TOML value (keys and strings quoted as JSON, which TOML's basic
    strings read; what TOML cannot hold comes out invalid, which is fine here)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(
            value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {toml_value(v)}"
                                for k, v in value.items()) + " }"
    return json.dumps(str(value))


def toml_document(doc: dict[str, Any]) -> str:
    return "\n".join(f"{json.dumps(str(k))} = {toml_value(v)}" for k, v in doc.items()) + "\n"


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


def _set(doc: Any, path: tuple, value: Any) -> Any:
    if not path:
        return value
    node = doc
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return doc


def _delete(doc: Any, path: tuple) -> None:
    node = doc
    for part in path[:-1]:
        node = node[part]
    del node[path[-1]]


def _nest(value: Any, depth: int) -> Any:
    for _ in range(depth):
        value = [value]
    return value


@st.composite
def mutated(draw: st.DrawFn, doc: Any) -> Any:
    """``doc`` (a parsed plan, JSON-like) with a few random changes at random places."""
    doc = json.loads(json.dumps(doc, allow_nan=True))
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        path = draw(st.sampled_from(paths))
        action = draw(st.sampled_from(["replace", "delete", "add", "nest", "grow", "wrap"]))
        try:
            node = doc
            for part in path:
                node = node[part]
        except (KeyError, IndexError, TypeError):
            continue
        if action == "replace":
            doc = _set(doc, path, draw(structure))
        elif action == "delete" and path:
            _delete(doc, path)
        elif action == "add" and isinstance(node, dict):
            node[draw(st.sampled_from(WEIRD))] = draw(structure)
        elif action == "add" and isinstance(node, list):
            node.append(draw(structure))
        elif action == "nest":
            doc = _set(doc, path, _nest(node, draw(st.sampled_from([2, 15, 17, 40, 300]))))
        elif action == "grow" and isinstance(node, list) and node:
            node.extend([node[-1]] * draw(st.sampled_from([2, 50, MISSION_MAX_ITEMS])))
        elif action == "wrap":
            doc = _set(doc, path, {"x": node} if draw(st.booleans()) else [node])
    return doc


# -- TOML -------------------------------------------------------------------------------------


@SETTINGS
@given(st.dictionaries(st.one_of(st.sampled_from(["metadata", "phases", "vehicle", "home",
                                                  "world", "start", "fence", "rally"]),
                                 st.text(max_size=6)), structure, max_size=6))
def test_random_toml_structures(doc: dict[str, Any]) -> None:
    _assert_outcome(_toml(toml_document(doc)))


@SETTINGS
@given(st.sampled_from(sorted(READY)).flatmap(
    lambda name: mutated(tomllib.loads(READY[name]))))
def test_mutations_of_the_ready_plans(doc: Any) -> None:
    if isinstance(doc, dict):
        _assert_outcome(_toml(toml_document(doc)))
        from missions.tomlio import parse_document  # the parsed form, straight in
        parse_document(doc)


@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(READY)), st.lists(st.tuples(
    st.floats(0, 1), st.sampled_from(["cut", "insert", "delete", "dup"]),
    st.sampled_from(["[", "]", "{", "}", '"', "'", "=", ",", "\n", "#", "[[phases]]", "1e999",
                     "nan", "[" * 40, "{a=" * 20, '"""', "\\u0000", "-"])), min_size=1,
    max_size=4))
def test_text_damage_to_the_ready_plans(name: str, edits: list[tuple[float, str, str]]
                                        ) -> None:
    text = READY[name]
    for where, action, junk in edits:
        at = int(where * len(text))
        if action == "cut":
            text = text[:at]
        elif action == "insert":
            text = text[:at] + junk + text[at:]
        elif action == "delete":
            text = text[:at] + text[at + len(junk):]
        else:
            text = text[:at] + text[max(0, at - 200):at] + text[at:]
    _assert_outcome(_toml(text))


VALUES: tuple[Any, ...] = (*WEIRD, True, 0, -1, 2**63, 10**30, 1e308, math.nan, math.inf,
                          -math.inf, [], [[]], {}, {"x": 1}, [1, "a"], "x" * 5000,
                          [0.0] * 300, _nest(0, 15))


def _every_place_every_value(doc: Any, run: Any, seed: int, count: int) -> None:
    """A seeded sample of (place, value) pairs: ``doc`` with the value put at the place."""
    rng = random.Random(seed)
    pairs = [(path, value) for path in _paths(doc) if path for value in VALUES]
    for path, value in rng.sample(pairs, min(count, len(pairs))):
        damaged = _set(json.loads(json.dumps(doc)), path, value)
        _assert_outcome(run(damaged))


def test_every_key_of_a_ready_plan_with_wrong_values() -> None:
    for name in sorted(READY):
        _every_place_every_value(tomllib.loads(READY[name]),
                                 lambda d: _toml(toml_document(d)), seed=len(name), count=250)


def test_deep_and_long_inputs_are_one_line_with_the_path() -> None:
    for depth in (MAX_NESTING, 1_000, 100_000):
        note = "[" * depth + "]" * depth
        text = SMOKE.replace('{ type = "takeoff", alt_m = 1.0 }',
                             f'{{ type = "takeoff", alt_m = 1.0, note = {note} }}', 1)
        with pytest.raises(PlanError) as err:
            missions.loads(text, "toml", source="deep.toml")
        (issue,) = err.value.issues
        line = 1 + next(i for i, ln in enumerate(SMOKE.splitlines()) if "takeoff" in ln)
        assert str(issue).startswith(f"deep.toml:{line}: phases[0].items[0].note: "), issue
        assert "nest more than 16 deep" in str(issue) or "note must be a string" in str(issue)
    inline = "{a = " * 5_000 + "1" + "}" * 5_000
    with pytest.raises(PlanError) as err:
        missions.loads(SMOKE + f"\nx = {inline}\n", "toml", source="deep.toml")
    assert len(err.value.issues) == 1 and "nest more than" in str(err.value)
    with pytest.raises(PlanError, match="more than a plan can be"):
        missions.loads(SMOKE + "#" * MAX_PLAN_BYTES, "toml")
    with pytest.raises(PlanError, match="a number too long"):
        missions.loads(SMOKE + "\nx = " + "9" * 5000 + "\n", "toml")


def test_a_phase_longer_than_the_vehicle_stores_is_refused_at_validate() -> None:
    n = MISSION_MAX_ITEMS + 1
    wps = "\n".join('  { type = "waypoint", north_m = 0.0, east_m = 0.0, alt_m = 1.0 },'
                    for _ in range(n))
    head = SMOKE.split("[[phases]]")[0]
    text = (head + '[[phases]]\nname = "long"\nmedium = "aerial"\nitems = [\n'
            '  { type = "takeoff", alt_m = 1.0 },\n' + wps + "\n]\n")
    with pytest.raises(PlanError) as err:
        missions.loads(text, "toml", source="long.toml")
    (issue,) = err.value.issues
    assert f"{n + 1} items: a phase is one MAVLink mission, and the vehicle stores at most " \
           f"{MISSION_MAX_ITEMS}" in str(issue)
    # a plan built in code says the same (home and the speed items count too)
    plan = missions.load_ready("smoke")
    phase = plan.phases[0]
    long = missions.Plan(plan.metadata, (type(phase)(
        phase.name, phase.medium, phase.items[:1] * MISSION_MAX_ITEMS),), plan.vehicles,
        plan.home)
    (problem,) = missions.check(long).errors
    assert f"the phase is {MISSION_MAX_ITEMS + 1} MAVLink items" in str(problem)


# -- QGroundControl .plan (JSON) ----------------------------------------------------------------


def _plan_json(name: str) -> dict[str, Any]:
    plan = missions.load_ready(name)
    mission = to_missions(plan)[0]
    text = dumps_qgc_plan(mission.items, fence=plan.fence, rally=plan.rally, home=plan.home)
    assert fence_items(plan) is not None and rally_items(plan) is not None
    return json.loads(text)


PLAN_DOCS = {name: _plan_json(name) for name in READY}


def _qgc(text: str) -> Any:
    return lambda: missions.loads(text, "qgc", source="f.plan")


@SETTINGS
@given(st.sampled_from(sorted(PLAN_DOCS)).flatmap(lambda name: mutated(PLAN_DOCS[name])))
def test_mutations_of_plan_files(doc: Any) -> None:
    _assert_outcome(_qgc(json.dumps(doc)))


@SETTINGS
@given(st.recursive(st.one_of(scalar, st.none()), lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(
        ["fileType", "version", "mission", "items", "params", "geoFence", "rallyPoints",
         "plannedHomePosition", "polygons", "circles", "points", "x"]), inner, max_size=5)),
    max_leaves=15))
def test_random_json_structures(doc: Any) -> None:
    _assert_outcome(_qgc(json.dumps(doc)))


def test_every_key_of_a_plan_file_with_wrong_values() -> None:
    for name in sorted(PLAN_DOCS):
        _every_place_every_value(PLAN_DOCS[name], lambda d: _qgc(json.dumps(d)),
                                 seed=len(name), count=250)


def test_deep_json_is_one_line_with_the_path() -> None:
    doc = PLAN_DOCS["smoke"]
    for depth in (MAX_NESTING + 1, 100_000):
        text = json.dumps(doc).replace('"params": [', '"params": [' + "[" * depth, 1) + \
            "]" * depth
        with pytest.raises(PlanError) as err:
            missions.loads(text, "qgc", source="deep.plan")
        (issue,) = err.value.issues
        assert str(issue).startswith("deep.plan:1: mission.items[0].params: arrays and tables "
                                     "nest more than 16 deep"), issue
    with pytest.raises(PlanError, match="a number too long"):
        missions.loads('{"fileType": ' + "1" * 5000 + "}", "qgc")


# -- QGC WPL 110 ---------------------------------------------------------------------------------


WPL = {name: dumps_wpl(to_missions(missions.load_ready(name))[0].items) for name in READY}


@SETTINGS
@given(st.sampled_from(sorted(WPL)), st.lists(st.tuples(
    st.integers(0, 40), st.integers(0, 11), st.one_of(st.sampled_from(WEIRD), st.text(
        max_size=6), st.integers(-2**40, 2**40).map(str), st.floats().map(repr))),
    min_size=1, max_size=5), st.sampled_from(["", "\n" * 3, "\n# c\n"]))
def test_damaged_waypoints(name: str, edits: list[tuple[int, int, str]], tail: str) -> None:
    lines = WPL[name].splitlines()
    for row, column, value in edits:
        k = 1 + row % (len(lines) - 1)
        fields = lines[k].split("\t")
        fields[column % len(fields)] = value
        lines[k] = "\t".join(fields)
    _assert_outcome(lambda: missions.loads("\n".join(lines) + tail, "wpl", source="f.waypoints"))


def test_every_field_of_a_waypoints_line_with_every_weird_value() -> None:
    lines = WPL["smoke"].splitlines()
    for k in (1, 2, len(lines) - 1):
        for column in range(12):
            for value in (*WEIRD, "9" * 5000, "-1", "4294967296", "1.5", "1e308", "-1e999"):
                damaged = list(lines)
                fields = damaged[k].split("\t")
                fields[column] = value
                damaged[k] = "\t".join(fields)
                text = "\n".join(damaged)
                _assert_outcome(lambda text=text: missions.loads(text, "wpl",
                                                                 source="f.waypoints"))


def test_a_waypoints_file_longer_than_the_vehicle_stores() -> None:
    header, *rows = WPL["smoke"].splitlines()
    body = [rows[1].split("\t") for _ in range(MISSION_MAX_ITEMS + 5)]
    text = "\n".join([header, rows[0], *("\t".join([str(i + 1), *f[1:]])
                                         for i, f in enumerate(body))])
    with pytest.raises(PlanError, match=f"the vehicle stores at most {MISSION_MAX_ITEMS}"):
        missions.loads(text, "wpl")


# -- files on disk ------------------------------------------------------------------------------


def test_files_that_cannot_be_read_are_one_line(tmp_path: Path) -> None:
    rng = random.Random(7)
    cases = {"bad.toml": b"\xff\xfe" + SMOKE.encode(), "nul.plan": b"\x00" * 10,
             "big.waypoints": b"QGC WPL 110\n" + b"#" * (MAX_PLAN_BYTES + 1),
             "mixed.toml": bytes(rng.randrange(256) for _ in range(2000))}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        _assert_outcome(lambda name=name: missions.validate(tmp_path / name))
    (tmp_path / "dir.toml").mkdir()
    _assert_outcome(lambda: missions.validate(tmp_path / "dir.toml"))
