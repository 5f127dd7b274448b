"""``python -m missions validate`` and ``convert``: exit codes, one line per problem on
stderr, never a traceback; and the ready plans shipped with the package."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from missions import estimate, load_ready, loads_toml, mission_items, ready_plans, to_missions
from missions.__main__ import main

BAD = """\
[metadata]
name = "bad"

[[phases]]
name = "fly"
medium = "aerial"
items = [
  { type = "takeoff", alt_m = 2 },
  { type = "dive", depth_m = 2 },
  { type = "land", north_m = 10, east_m = 0 },
]

[[phases]]
name = "swim"
medium = "aquatic"
items = [
  { type = "waypoint", north_m = 10, east_m = 0, depth_m = 12 },
  { type = "surface" },
]
"""


def test_validate_a_ready_plan(capsys: pytest.CaptureFixture[str]) -> None:
    path = ready_plans()["bridge_inspection"]
    assert main(["validate", str(path)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    lines = out.splitlines()
    assert lines[0] == (f"{path}: valid: 'bridge-inspection', 3 phases (aerial, aquatic, "
                        "aerial), 12 items")
    # the 600 mAh pack the plan states (the paper's 400 mAh leaves it too little once the
    # low failsafe keeps its 150 mAh to land): the failsafe, not the 20 % reserve, binds
    assert lines[1].startswith("  amphib: in the air 23.9 s ≈ 316 of 597 mAh usable (600 mAh "
                               "pack; budget 450 mAh with the low failsafe's 150 mAh kept)")
    # the aquatic estimate follows the firmware (turns, slowing, depth lag) and its loads
    assert lines[2].startswith("  amphib: in the water 2.7 min ≈ 17 of 110 mAh usable")


def test_validate_prints_warnings_with_lines(capsys: pytest.CaptureFixture[str]) -> None:
    path = ready_plans()["pipeline_inspection"]
    assert main(["validate", str(path)]) == 0
    _, err = capsys.readouterr()
    (warning,) = err.splitlines()
    assert warning.startswith(f"{path}:50: world: warning: in oil (870 kg/m³) the vehicle")


def test_validate_a_bad_plan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(BAD)
    assert main(["validate", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.splitlines() == [
        f"{path}:9: phases[0].items[1]: an aquatic item (dive) in an aerial phase: dive belongs "
        "in an aquatic phase, after a landing on water",
        f"{path}:17: phases[1].items[0]: depth 12 m is beyond the vehicle's 3 m limit (its "
        "max_depth_m: deeper, the firmware's AQUA_DEPTH_MAX failsafe surfaces it)",
        f"{path}:17: phases[1].items[0]: on the way to 12 m deep the vehicle (its radius 0.17 "
        "m) would hit the bed at (10.0 m N, 0.0 m E of home), where the water is only 4.00 m "
        "deep",
    ]


def test_convert(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = ready_plans()["smoke"]
    assert main(["convert", str(src), str(tmp_path / "s.waypoints")]) == 0
    out, _ = capsys.readouterr()
    written = [Path(line.removeprefix("wrote ")) for line in out.splitlines()]
    assert [p.name for p in written] == ["s.phase0-hop-out.waypoints", "s.phase1-dip.waypoints",
                                         "s.phase2-hop-home.waypoints"]
    missions = to_missions(load_ready("smoke"))
    assert [mission_items(p) for p in written] == [m.items for m in missions]
    assert main(["convert", str(written[1]), str(tmp_path / "dip.plan")]) == 0
    assert main(["convert", str(tmp_path / "dip.plan"), str(tmp_path / "dip.toml"),
                 "--local"]) == 0
    assert 'north_m = 9.0' in (tmp_path / "dip.toml").read_text()
    assert main(["convert", str(src), str(tmp_path / "one.plan"), "--phase", "2"]) == 0
    assert mission_items(tmp_path / "one.plan") == missions[2].items


def test_convert_problems(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = ready_plans()["smoke"]
    assert main(["convert", str(src), str(tmp_path / "out.kml")]) == 2
    _, err = capsys.readouterr()
    assert err.strip() == (f"{tmp_path / 'out.kml'}: unknown file type '.kml': the format is "
                           "chosen by the extension, one of .toml, .waypoints, .txt, .mission, "
                           ".plan")
    assert main(["convert", str(tmp_path / "none.waypoints"), str(tmp_path / "x.toml")]) == 2
    assert "cannot read the file" in capsys.readouterr().err
    assert main(["convert", str(src), str(tmp_path / "x.toml"), "--phase", "1"]) == 2
    assert "a .toml file holds the whole plan" in capsys.readouterr().err


def test_plans_lists_the_shipped_plans(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plans"]) == 0
    names = [line.split("\t")[0] for line in capsys.readouterr().out.splitlines()]
    assert names == ["blackbox_search", "bridge_inspection", "pipeline_inspection", "smoke"]


def test_as_a_module_a_mistake_is_one_line_and_exit_2(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(BAD.replace('name = "bad"', 'name = "bad'))
    run = subprocess.run([sys.executable, "-m", "missions", "validate", str(path)],
                         capture_output=True, text=True, timeout=60, check=False)
    assert run.returncode == 2
    assert run.stdout == ""
    assert run.stderr.startswith(f"{path}:2: not valid TOML: ")
    assert len(run.stderr.splitlines()) == 1 and "Traceback" not in run.stderr
    usage = subprocess.run([sys.executable, "-m", "missions", "frobnicate"],
                           capture_output=True, text=True, timeout=60, check=False)
    assert usage.returncode == 2 and "Traceback" not in usage.stderr


# -- the ready plans ----------------------------------------------------------------------------


def test_every_ready_plan_validates_within_its_budgets() -> None:
    plans = ready_plans()
    assert set(plans) == {"bridge_inspection", "pipeline_inspection", "blackbox_search", "smoke"}
    for name in plans:
        plan = load_ready(name)
        est = estimate(plan)
        aerial, aquatic = est.totals()["amphib"]
        reserve = plan.constraints.reserve_pct or 0.0
        assert aerial.used_mah <= aerial.budget_mah(reserve), name
        assert aquatic.used_mah <= aquatic.budget_mah(reserve), name


def test_ready_plans_follow_the_applications() -> None:
    bridge = load_ready("bridge_inspection")
    assert [p.medium.value for p in bridge.phases] == ["aerial", "aquatic", "aerial"]
    # a 600 mAh LiPo: on the paper's 400 mAh the low failsafe (150 mAh kept to land from 5 m)
    # would land it before the last hop; the plan says so
    assert bridge.vehicles[0].aerial_battery_mah == 600
    assert "NOT POSSIBLE ON THE PAPER'S AERIAL PACK" in ready_plans()["bridge_inspection"
                                                                      ].read_text()
    assert load_ready("pipeline_inspection").vehicles[0].aerial_battery_mah == 400
    kinds = [type(i).__name__ for i in bridge.phases[1].items]
    assert kinds[:4] == ["Dive", "Waypoint", "Loiter", "Surface"]
    pipe = load_ready("pipeline_inspection")
    assert pipe.world.fluid == "oil"
    assert [p.medium.value for p in pipe.phases].count("aquatic") == 2
    sea = load_ready("blackbox_search")
    assert sea.world.fluid == "sea"
    # the paper's aerial pack cannot do it: the plan says so and states a bigger one
    assert sea.vehicles[0].aerial_battery_mah == 2000
    assert "NOT POSSIBLE ON THE PAPER'S AERIAL PACK" in ready_plans()["blackbox_search"
                                                                      ].read_text()
    # surfacing periodically to report: each search phase ends at the surface
    assert [type(p.items[-2]).__name__ for p in sea.phases[1:3]] == ["Surface", "Surface"]


def test_the_documented_example_validates() -> None:
    doc = (Path(__file__).resolve().parents[1] / "docs" / "missions.md").read_text()
    example = doc.split("```toml\n", 1)[1].split("```", 1)[0]
    report = loads_toml(example, "docs/missions.md")
    assert report.ok and not report.warnings
    assert [p.name for p in report.plan.phases] == ["fly-and-inspect", "dive-along-pier",
                                                    "return"]
