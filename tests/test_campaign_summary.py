"""gcs.campaign.summary on record sets whose answers are known: the Wilson interval by its
formula and by scipy, the counts, the grouping of reasons, the distributions, the ranking of
the conditions, and the cases with nothing to rank."""

from __future__ import annotations

import json
import math
import random

import numpy as np
import pytest
from scipy.stats import binomtest, mannwhitneyu

import missions
from gcs.campaign.record import TrialRecord
from gcs.campaign.summary import (
    Nominal,
    _auc,
    nominal_from_plan,
    reason_pattern,
    summarize,
    wilson_interval,
)
from missions.predict import predict


def record(trial: int, outcome: str, *, reason: str | None = None, phase: int | None = None,
           conditions: dict | None = None, faults: int = 0, sim_s: float | None = 30.0,
           margin: float = 150.0, dark: float = 10.0) -> TrialRecord:
    failed = outcome == "failure"
    return TrialRecord(
        plan="smoke", campaign_seed=7, trial=trial,
        conditions=conditions if conditions is not None else {"sitl_seed": trial},
        faults=[{"band": "2g4", "kind": "blackout", "start_s": 5.0, "duration_s": 2.0}] * faults,
        outcome=outcome,  # type: ignore[arg-type]
        reason=reason, failed_phase=phase if failed else None,
        failed_phase_name={0: "hop-out", 1: "dip", 2: "hop-home"}.get(phase or 0)
        if failed and phase is not None else None,
        sim_s=sim_s, phase_sim_s=[10.0, 10.0, 10.0], dark_periods={"2g4": 1},
        dark_s={"2g4": dark}, energy_used_mah={"aerial": 400.0 - margin, "aquatic": 3.0},
        energy_margin_mah={"aerial": margin, "aquatic": 117.0},
        min_link_margin_db={"2g4": 3.0, "40m": 20.0}, wall_s=1.0)


def by_formula(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


# -- the interval -----------------------------------------------------------------------------


def test_wilson_three_of_ten_by_hand_and_by_scipy() -> None:
    lo, hi = wilson_interval(3, 10, z=1.96)
    # by hand: p 0.3, z² 3.8416: centre 0.49208/1.38416 = 0.35551, half 0.24773
    assert lo == pytest.approx(0.10779, abs=1e-5)
    assert hi == pytest.approx(0.60323, abs=1e-5)
    assert (lo, hi) == pytest.approx(by_formula(3, 10))
    ci = binomtest(3, 10).proportion_ci(confidence_level=0.95, method="wilson")
    assert wilson_interval(3, 10) == pytest.approx((ci.low, ci.high), abs=1e-9)


@pytest.mark.parametrize("n", [1, 5, 10, 1000])
def test_wilson_at_the_ends_and_symmetric(n: int) -> None:
    lo0, hi0 = wilson_interval(0, n)
    lon, hin = wilson_interval(n, n)
    assert lo0 == 0.0 and hin == 1.0
    assert 0.0 < hi0 < 1.0 and 0.0 < lon < 1.0
    assert hi0 == pytest.approx(1.0 - lon)  # k successes mirror n - k
    ci = binomtest(0, n).proportion_ci(method="wilson")
    assert hi0 == pytest.approx(ci.high, abs=1e-9)
    for k in range(n + 1) if n <= 10 else (1, 499, 999):
        lo, hi = wilson_interval(k, n)
        assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_wilson_of_nothing_and_nonsense() -> None:
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(4, 3)


# -- counts and reasons -----------------------------------------------------------------------


def three_of_ten() -> list[TrialRecord]:
    recs = [record(i, "success") for i in range(3)]
    recs += [record(3 + i, "failure", phase=1, reason=f"phase 1 took {250.3 + 0.7 * i:.1f} s, "
                    f"more than its 240.0 s") for i in range(5)]
    recs += [record(8, "failure", phase=2, reason="aerial pack at 12 % before takeoff"),
             record(9, "failure", phase=None, reason="no link within 15 s")]
    recs += [record(10, "infrastructure", reason="worker died twice (exit 137)", sim_s=None),
             record(11, "infrastructure", reason="worker died twice (exit -9)", sim_s=None)]
    return recs


def test_counts_rate_and_interval_leave_infrastructure_out() -> None:
    s = summarize(three_of_ten(), None)
    assert (s.trials, s.successes, s.failures, s.infrastructure) == (12, 3, 7, 2)
    assert s.rate == pytest.approx(0.3)
    assert s.interval == pytest.approx(wilson_interval(3, 10))
    assert "success rate 30.0 % (3 of 10), 95 % Wilson interval 10.8 % to 60.3 %" in s.lines()
    assert [(r.pattern, r.count) for r in s.infrastructure_reasons] == [
        ("worker died twice (exit #)", 2)]


def test_reasons_group_with_their_numbers_as_hashes() -> None:
    assert reason_pattern("phase 1 took 250.3 s") == reason_pattern("phase 1 took 251.0 s")
    assert reason_pattern("phase 1 took 250.3 s") == "phase # took # s"
    assert reason_pattern("margin -3.5e-2 dB") == "margin # dB"
    assert reason_pattern(None) == "(no reason given)"
    s = summarize(three_of_ten(), None)
    assert [(r.pattern, r.count) for r in s.reasons] == [
        ("phase # took # s, more than its # s", 5), ("aerial pack at # % before takeoff", 1),
        ("no link within # s", 1)]
    assert s.reasons[0].example == "phase 1 took 250.3 s, more than its 240.0 s"
    assert s.phases == (("1 dip", 5), ("2 hop-home", 1),
                        ("no phase (before or between phases)", 1))


# -- distributions ----------------------------------------------------------------------------


def test_distributions_against_the_nominal() -> None:
    sims = [float(v) for v in range(1, 21)]
    recs = [record(i, "success" if i % 2 else "failure", reason="x", phase=0, sim_s=v,
                   margin=100.0 + i) for i, v in enumerate(sims)]
    recs.append(record(99, "infrastructure", sim_s=1000.0))  # not a mission trial: left out
    nominal = Nominal("smoke", ("hop-out", "dip", "hop-home"), (8.0, 16.0, 8.0), 32.0,
                      {"aerial": 210.0, "aquatic": 2.9}, {"aerial": 190.0, "aquatic": 117.1},
                      {"2g4": 1, "40m": 0}, {"2g4": 13.0, "40m": 0.0})
    s = summarize(recs, nominal)
    d = {x.key: x for x in s.distributions}
    t = d["sim_s"]
    assert (t.n, t.min, t.max, t.mean) == (20, 1.0, 20.0, 10.5)
    assert (t.p5, t.median, t.p95) == pytest.approx(tuple(np.percentile(sims, [5, 50, 95])))
    assert t.nominal == 32.0
    assert d["phase_sim_s[1]"].label == "phase 1 dip" and d["phase_sim_s[1]"].nominal == 16.0
    assert d["energy_margin_mah.aerial"].min == 100.0
    assert d["energy_margin_mah.aerial"].nominal == 190.0
    assert d["dark_s.2g4"].median == 10.0 and d["dark_s.2g4"].nominal == 13.0


def test_nominal_from_the_smoke_plan_is_the_prediction() -> None:
    plan = missions.load_ready("smoke")
    pred = predict(plan)
    nominal = nominal_from_plan(plan, pred)
    assert nominal.phase_names == ("hop-out", "dip", "hop-home")
    assert nominal.phase_s == tuple(p.duration_s for p in pred.phases)
    assert nominal.sim_s == pytest.approx(sum(nominal.phase_s))
    used = pred.phases[-1].aerial_total_mah
    assert nominal.energy_used_mah["aerial"] == used
    assert nominal.energy_margin_mah["aerial"] == pytest.approx(
        plan.vehicles[0].aerial_battery_mah - used)
    assert nominal.dark_s["2g4"] == pytest.approx(sum(x.duration_s for x in pred.dark("2g4")))
    assert nominal.dark_s["2g4"] > 0.0 and nominal.dark_periods["2g4"] >= 1


# -- separation -------------------------------------------------------------------------------


def test_a_perfectly_separating_condition_ranks_first() -> None:
    rng = random.Random(5)
    recs = []
    for i in range(40):
        fail = i % 3 == 0
        recs.append(record(i, "failure" if fail else "success", reason="r", phase=1, conditions={
            "sitl_seed": 1000 - i if fail else i,  # separates perfectly, but it is a seed
            "current_speed_m_s": (0.6 if fail else 0.0) + rng.uniform(0.0, 0.5),
            "mass_factor": rng.uniform(0.95, 1.05),
            "fluid": "sea" if i % 2 else "fresh"}, faults=rng.randrange(3)))
    s = summarize(recs, None)
    assert s.separation_note is None
    names = [x.condition for x in s.separation]
    assert names[0] == "current_speed_m_s"
    assert "sitl_seed" not in names
    assert set(names) == {"current_speed_m_s", "mass_factor", "fluid", "fault_count"}
    top = s.separation[0]
    assert (top.auc, top.score, top.kind) == (1.0, 0.5, "numeric")
    assert top.detail.startswith("higher in failures")
    fluid = next(x for x in s.separation if x.condition == "fluid")
    assert fluid.kind == "categorical"
    assert {v: (n, k) for v, n, k in fluid.per_value} == {"sea": (20, 7), "fresh": (20, 7)}
    assert fluid.score == pytest.approx(0.0)
    assert all(x.score <= top.score for x in s.separation)


def test_lower_values_failing_and_a_categorical_that_decides() -> None:
    recs = [record(i, "failure" if i < 4 else "success", reason="r", phase=1,
                   conditions={"aerial_pack_factor": 0.8 + 0.01 * i,
                               "fluid": "sea" if i < 4 else "fresh"}) for i in range(10)]
    s = summarize(recs, None)
    by = {x.condition: x for x in s.separation}
    assert by["aerial_pack_factor"].auc == 0.0 and by["aerial_pack_factor"].score == 0.5
    assert by["aerial_pack_factor"].detail.startswith("lower in failures")
    assert by["fluid"].score == 0.5
    assert by["fluid"].per_value == (("sea", 4, 4), ("fresh", 6, 0))


def test_auc_matches_scipy_mann_whitney_with_ties() -> None:
    rng = random.Random(11)
    f = [rng.randrange(6) for _ in range(17)]
    o = [rng.randrange(8) for _ in range(23)]
    u = mannwhitneyu(f, o).statistic
    assert _auc(f, o) == pytest.approx(u / (len(f) * len(o)))


@pytest.mark.parametrize(("outcome", "text"), [
    ("success", "nothing separates: all 5 mission trials succeeded"),
    ("failure", "nothing separates: all 5 mission trials failed")])
def test_nothing_separates_when_all_trials_agree(outcome: str, text: str) -> None:
    recs = [record(i, outcome, reason="r", phase=0,
                   conditions={"current_speed_m_s": 0.1 * i}) for i in range(5)]
    s = summarize(recs, None)
    assert s.separation == () and s.separation_note == text
    assert "  " + text in s.lines()
    assert s.rate == (1.0 if outcome == "success" else 0.0)


def test_only_infrastructure_errors() -> None:
    s = summarize([record(0, "infrastructure", reason="boom")], None)
    assert s.rate is None and s.interval is None and s.distributions == ()
    assert s.rate_text() == "success rate: no mission trials"
    assert s.separation_note == "nothing separates: there are no mission trials"
    json.dumps(s.as_dict(), allow_nan=False)


# -- the table and the JSON -------------------------------------------------------------------


def test_lines_fit_80_columns_and_the_json_round_trips() -> None:
    recs = three_of_ten()
    recs[0] = record(0, "success", conditions={"a_very_long_condition_name_indeed": 1.0,
                                               "fluid": "brackish-and-then-some"})
    nominal = nominal_from_plan(missions.load_ready("smoke"))
    s = summarize(recs, nominal)
    lines = s.lines()
    assert max(len(x) for x in lines) <= 80
    text = "\n".join(lines)
    for must in ("failures by reason", "distributions", "total time", "aerial margin mAh",
                 "2g4 dark s", "what separates"):
        assert must in text
    d = json.loads(json.dumps(s.as_dict(), allow_nan=False))
    assert d["successes"] == 3 and d["failures"] == 7 and d["infrastructure"] == 2
    assert d["interval"] == pytest.approx(list(wilson_interval(3, 10)))
    assert d["rate_text"] == s.rate_text()
    assert "values" not in d["distributions"][0]
    assert d["nominal"]["phase_names"] == ["hop-out", "dip", "hop-home"]
