"""Each ready plan flown end to end by the ground station in lockstep, against the vehicle the
plan describes in the plan's own world (``amphib-gcs fly PLAN --lockstep``): its home, water,
bridge or pipe, its declared packs, and its ground antennas on the radio links.

``[[antennas]]`` put the black-box search's support boat near the datum, 124 m out to sea, so
every plan is flown over the two radios alone, as in the field: the ground station sees only
what the link models let through, and waits out the dark periods at depth (both radios in sea
water). Lockstep flies them flat out on one simulated clock, the same flight every run.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import missions
from gcs import lockstep

PLANS = Path(__file__).resolve().parents[1] / "missions" / "plans"


def _fly(name: str, gps: str = "m8"):
    log: list[str] = []
    events: list = []
    summary = lockstep.fly_plan(missions.load(PLANS / f"{name}.toml"), gps=gps,
                                links=("2g4", "40m"), on_event=events.append,
                                vehicle_log=log.append)
    assert not [ln for ln in log if "internal error" in ln or "Traceback" in ln], log
    return summary, log, events


def _down_while_diving(events) -> list[set[str]]:
    """For each time a radio was lost as the vehicle went under water, the bands down then."""
    up = {"2g4": True, "40m": True}
    out = []
    for e in events:
        band = e.data.get("band") if e.kind == "link" else None
        if band in up:
            up[band] = bool(e.data.get("up"))
            if not up[band] and "under water" in e.text:
                out.append({b for b, u in up.items() if not u})
    return out


@pytest.mark.timeout(120)
def test_bridge_inspection_over_the_radios() -> None:
    summary, log, events = _fly("bridge_inspection")
    print("\n".join(summary.lines()))
    assert summary.ok, summary.lines()
    # The plan's fence and rally point went up before the first phase, and held it all along.
    assert "pre-flight: fence sent (1 zones, enabled), 1 rally points" in \
        [e.text for e in events]
    assert not [ln for ln in log if "Fence breach" in ln], log
    assert all(p.ok for p in summary.phases), summary.lines()
    dives = _down_while_diving(events)
    assert dives and all(d == {"2g4"} for d in dives), dives  # 40 MHz carries fresh water
    aquatic = [p for p in summary.phases if p.medium == "aquatic"]
    assert all("2g4" in {d["band"] for d in p.dark} for p in aquatic), summary.lines()


@pytest.mark.timeout(150)
def test_blackbox_search_at_sea() -> None:
    # The plan declares a 2000 mAh aerial pack (its header says why): lockstep fits it.
    summary, log, events = _fly("blackbox_search")
    print("\n".join(summary.lines()))
    assert summary.ok, summary.lines()
    assert [p.ok for p in summary.phases] == [True] * 4, summary.lines()
    # 40 MHz gets through fresh water, not sea water (4.8 S/m): at depth both radios are dark.
    # (2.4 GHz goes first, a few centimetres under; 40 MHz follows within the first metre.)
    assert {"2g4", "40m"} in _down_while_diving(events), summary.lines()
    # no brownout failsafe on the half-full pack any more (AQUA_BAT_PWR_PCT)
    assert not [ln for ln in log if "Battery 2" in ln], log


@pytest.mark.timeout(120)
def test_pipeline_inspection_in_oil() -> None:
    # The pipe is 1.5 m wide: the standalone GPS's 2 m CEP would land beside it (the plan's
    # note), so the SITL fits the RTK receiver. The vehicle does not float in the oil: the
    # heave thruster holds it at the surface after each splashdown and surfacing.
    summary, log, _ = _fly("pipeline_inspection", gps="rtk")
    print("\n".join(summary.lines()))
    assert summary.ok, summary.lines()
    assert [p.ok for p in summary.phases] == [True] * 5, summary.lines()
    assert [p.medium for p in summary.phases] == ["aerial", "aquatic", "aerial", "aquatic",
                                                  "aerial"]
    said = " ".join(log)
    assert "Splashdown: holding the surface" in said, log
    assert "Surfaced: holding the surface" in said, log
    assert "Sinking" not in said and "Battery 2" not in said, log
