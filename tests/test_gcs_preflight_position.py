"""Pre-flight refuses a vehicle that is not where the plan starts, before anything is sent:
in lockstep with the vehicle placed elsewhere, and against a real SITL started far away."""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

import missions
from firmware_sim.testing import SitlProcess
from gcs import HOME_TOLERANCE_M, FlightSummary, Sequencer, lockstep
from gcs.whereabouts import bearing_deg, compass_point, describe_offset, distance_m
from world.geo import Home

ROOT = Path(__file__).resolve().parents[1]
CANBERRA = Home(lat_deg=-35.363261, lon_deg=149.165230, alt_m=584.0, heading_deg=353.0)


def _smoke() -> missions.Plan:
    return missions.load_ready("smoke")


def _fly_from(plan: missions.Plan, home: Home, *, resume: bool = False,
              plan_config: missions.Plan | None = None, tolerance_m: float = HOME_TOLERANCE_M
              ) -> tuple[FlightSummary, int, bool]:
    """Fly ``plan`` in lockstep with the vehicle at ``home``: the summary, the items the
    vehicle then holds and whether it armed."""
    config = replace(lockstep.config_for_plan(plan_config or plan), home=home)

    async def main(ls: lockstep.Lockstep) -> tuple[FlightSummary, int, bool]:
        vehicle = await ls.station.wait_vehicle(config.sysid)
        summary = await Sequencer(ls.station, vehicle, plan,
                                  home_tolerance_m=tolerance_m).run(resume=resume)
        return summary, len(ls.sitl.mission.items), bool(ls.sitl.autopilot.armed)

    return lockstep.run(main, config)


def test_the_compass_and_the_distances_read_as_a_person_says_them() -> None:
    oxford = _smoke().home
    d, text = describe_offset(CANBERRA.lat_deg, CANBERRA.lon_deg, oxford.lat_deg,
                              oxford.lon_deg)
    assert 16_900e3 < d < 17_100e3 and text.endswith(" km NE") and "," in text
    assert distance_m(0, 0, 0, 1) == pytest.approx(111_195, rel=1e-3)
    assert compass_point(bearing_deg(51.0, -1.0, 50.9, -0.9)) == "SE"
    assert [compass_point(b) for b in (0, 44, 46, 180, 292, 338)] == \
        ["N", "NE", "NE", "S", "W", "N"]


def test_a_vehicle_on_the_wrong_continent_is_refused_with_the_distance() -> None:
    summary, held, armed = _fly_from(_smoke(), CANBERRA)
    assert summary.refused and not summary.ok
    assert "vehicle 1 is at -35.36" in str(summary.reason)
    assert "km NE of the plan's home (51.746300, -1.258500)" in str(summary.reason)
    assert f"within {HOME_TOLERANCE_M:g} m" in str(summary.reason)
    assert held == 0 and not armed and summary.phases == []  # nothing sent


def test_a_vehicle_a_little_off_home_is_refused_and_one_within_tolerance_flies() -> None:
    plan = _smoke()
    off = replace(plan.home, lat_deg=plan.home.lat_deg + 40 / 111_200)  # 40 m north
    summary, held, _armed = _fly_from(plan, off)
    assert summary.refused, summary.reason
    assert re.search(r" (39|40|41|42) m N of the plan's home", str(summary.reason))
    assert held == 0
    near = replace(plan.home, lon_deg=plan.home.lon_deg + 3 / 69_000)  # 3 m east
    summary, _held, _armed = _fly_from(plan, near)
    assert summary.ok and not summary.refused, summary.reason


def test_a_plan_that_starts_elsewhere_wants_the_vehicle_at_its_start() -> None:
    plan = _smoke()
    away = replace(plan, start_position=missions.model.NE(north_m=-6.0, east_m=0.0))
    summary, held, _armed = _fly_from(away, plan.home, plan_config=plan, tolerance_m=3.0)
    assert summary.refused, summary.reason
    # 6 m and the GPS's error of a metre or so
    assert re.search(r" [5-7]\.\d m N of the plan's start position", str(summary.reason))
    assert "within 3.0 m" in str(summary.reason) and held == 0
    lat, lon = missions.model.to_latlon(plan.home, away.start_position)
    at_start = replace(plan.home, lat_deg=lat, lon_deg=lon)
    summary, held, _armed = _fly_from(away, at_start, plan_config=plan, tolerance_m=3.0)
    assert not summary.refused, summary.reason
    assert held > 0  # past pre-flight: the first phase went up


def test_resume_allows_anywhere_on_the_plan_but_not_another_place() -> None:
    summary, _held, _armed = _fly_from(_smoke(), CANBERRA, resume=True)
    assert summary.refused, summary.reason
    assert "not the vehicle flying this plan" in str(summary.reason)


def test_fly_refuses_a_real_sitl_started_far_from_the_plans_home(tmp_path: Path) -> None:
    far = f"{CANBERRA.lat_deg},{CANBERRA.lon_deg},{CANBERRA.alt_m},{CANBERRA.heading_deg}"
    with SitlProcess(tmp_path / "state", speedup=4, zenoh=False,
                     extra_args=("--home", far)) as sitl:
        args = [sys.executable, "-m", "gcs", "fly", "smoke", "--no-zenoh", "--timeout", "30"]
        for name, url in sitl.links("wired").items():
            args += ["--connect", f"{name}={url}"]
        done = subprocess.run(args, capture_output=True, text=True, timeout=120, cwd=tmp_path)
        assert sitl.proc is not None and sitl.proc.poll() is None  # still there, untouched
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert lines[0].startswith("amphib-gcs: pre-flight: vehicle 1 is at -35.36")
    assert "km NE of the plan's home" in lines[0]
    assert "uploaded" not in done.stdout and "armed" not in done.stdout
