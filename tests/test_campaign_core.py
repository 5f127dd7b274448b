"""Campaign core: the --vary grammar and draw, real lockstep trials on the local engine (two
workers against one), a worker killed for real, and the replay of a trial's tlogs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from gcs.campaign.conditions import draw, parse_vary
from gcs.campaign.errors import CampaignUsageError
from gcs.campaign.local import LocalEngine
from gcs.campaign.record import TrialRecord
from gcs.campaign.runner import replay, run_campaign, tlog_dir
from gcs.campaign.trial import DIE_ON_TRIAL_ENV, TrialTask, run_trial

VARY = ["current_speed_m_s=0:0.3", "current_dir_deg=0:360", "aerial_pack=0.95:1.05",
        "mass=0.98:1.02", "faults_per_min=0:2", "fault_s=0.5:2"]
TRIALS = 3


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory: pytest.TempPathFactory) -> list[TrialRecord]:
    out = tmp_path_factory.mktemp("c2") / "campaign"
    result = run_campaign("smoke", trials=TRIALS, seed=7, vary=VARY, workers=2, out=out,
                          tlogs=True)
    assert result.ran == TRIALS
    return result.records


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory: pytest.TempPathFactory) -> list[TrialRecord]:
    """The same campaign on one worker, which is killed for real (``os._exit``) as it takes
    trial 1 (the first time only): a fresh worker flies trial 1 again, then trial 2."""
    out = tmp_path_factory.mktemp("c1") / "campaign"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(DIE_ON_TRIAL_ENV, "1")  # the workers, spawned here, inherit it
        return run_campaign("smoke", trials=TRIALS, seed=7, vary=VARY, workers=1,
                            out=out).records


def test_parse_vary_errors_are_one_line() -> None:
    for bad, words in [("bogus=1", "unknown key"), ("mass=1.1:0.9", "above its high end"),
                       ("mass=x:1", "not a number"), ("fluid=lava", "unknown fluid"),
                       ("faults_per_min=-1:1", "must be >="), ("mass=0:1", "must be >"),
                       ("mass", "KEY=LO:HI"), ("current_speed_m_s=nan:1", "finite")]:
        with pytest.raises(CampaignUsageError, match=words) as info:
            parse_vary([bad])
        assert "\n" not in str(info.value)
    with pytest.raises(CampaignUsageError, match="given twice"):
        parse_vary(["mass=1", "mass=0.9:1"])


def test_draw_is_a_function_of_seed_and_trial() -> None:
    spec = parse_vary([*VARY, "fluid=fresh,sea"])
    a = [draw(spec, 7, i, duration_s=300.0) for i in range(20)]
    assert a == [draw(spec, 7, i, duration_s=300.0) for i in range(20)]
    b = [draw(spec, 8, i, duration_s=300.0) for i in range(20)]
    assert all(x != y for x, y in zip(a, b, strict=True))
    assert len({c.sitl_seed for c in a}) == 20
    assert {c.fluid for c in a} == {"fresh", "sea"}
    assert all(0.0 <= (c.current_speed_m_s or 0.0) <= 0.3 for c in a)
    assert sum(len(c.faults) for c in a) > 0  # 0-2 a minute over 5 minutes, 20 trials
    for c in a:
        for f in c.faults:
            assert f["band"] in ("2g4", "40m") and f["kind"] in ("blackout", "degrade")
            assert 0.0 <= f["start_s"] < 300.0 and 0.5 <= f["duration_s"] <= 2.0
            assert (f["kind"] == "degrade") == ("extra_loss_db" in f)
    # Varying one more key leaves the others' values as they were.
    fewer = parse_vary(VARY[:2])
    assert [(c.sitl_seed, c.current_speed_m_s) for c in a] == \
        [(c.sitl_seed, c.current_speed_m_s) for c in (draw(fewer, 7, i) for i in range(20))]
    nominal = draw(parse_vary([]), 7, 0, duration_s=300.0)
    assert (nominal.current_ned_m_s(), nominal.fluid, nominal.faults) == (None, None, ())
    assert nominal.aerial_pack_factor == nominal.mass_factor == 1.0


# Its set-up flies both campaigns (six flights, two at a time, and a worker's restart): about
# 40 s on an idle 2-core machine, more beside the rest of make test, past the 120 s per test.
@pytest.mark.timeout(300)
def test_two_workers_match_one(two_workers: list[TrialRecord],
                               one_worker: list[TrialRecord]) -> None:
    one = one_worker
    assert [r.deterministic_part() for r in one] == [r.deterministic_part() for r in two_workers]
    assert [r.trial for r in one] == list(range(TRIALS))
    assert all(r.outcome == "success" for r in one), [r.reason for r in one]
    assert len({r.conditions["sitl_seed"] for r in one}) == TRIALS
    for r in one:  # every figure filled from the flight
        assert r.sim_s and all(s is not None and s > 0 for s in r.phase_sim_s)
        assert set(r.energy_used_mah) == set(r.energy_margin_mah) == {"aerial", "aquatic"}
        assert all(v is not None for v in r.min_link_margin_db.values())
        assert set(r.dark_s) == {"2g4", "40m"} and r.wall_s > 0
    assert [r.attempt for r in two_workers] == [1] * TRIALS


def test_a_dead_worker_loses_only_its_trial(two_workers: list[TrialRecord],
                                            one_worker: list[TrialRecord],
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    # one_worker's worker died as it took trial 1: that trial alone was flown again, by a
    # fresh worker, and came out as the undisturbed campaign's; trials 0 and 2 flew once.
    assert [r.trial for r in one_worker] == list(range(TRIALS))
    assert [r.attempt for r in one_worker] == [1, 2, 1]
    assert one_worker[1].outcome == "success", one_worker[1].reason
    assert one_worker[1].deterministic_part() == two_workers[1].deterministic_part()
    spec = parse_vary(VARY)
    import missions
    plan = str(missions.resolve_plan("smoke").resolve())
    monkeypatch.setenv(DIE_ON_TRIAL_ENV, "0:always")  # dies on both attempts
    twice: list[TrialRecord] = []
    LocalEngine(workers=1).run([TrialTask(plan, 7, 0, spec)], twice.append)
    assert len(twice) == 1 and twice[0].outcome == "infrastructure"
    assert "died on each of 2 attempts" in (twice[0].reason or "")
    assert twice[0].conditions == two_workers[0].conditions


def test_replay_gives_the_campaigns_tlog_bytes(two_workers: list[TrialRecord],
                                               tmp_path_factory: pytest.TempPathFactory,
                                               tmp_path: Path) -> None:
    record = two_workers[2]
    base = tmp_path_factory.getbasetemp()
    campaign = next(base.glob("c2*/campaign"))
    again = replay(campaign, 2, tmp_path / "replay")
    assert again.deterministic_part() == record.deterministic_part()
    kept = sorted(p.name for p in tlog_dir(campaign, 2).iterdir())
    assert kept == sorted(p.name for p in (tmp_path / "replay").iterdir()) and kept
    for name in kept:
        assert (tlog_dir(campaign, 2) / name).read_bytes() == \
            (tmp_path / "replay" / name).read_bytes()
    with pytest.raises(CampaignUsageError, match="trials 0 to 2"):
        replay(campaign, 3, tmp_path / "other")
    # The checkout the campaign ran in is gone: the ready plan with the same bytes flies.
    moved = tmp_path / "moved"
    shutil.copytree(campaign, moved, ignore=shutil.ignore_patterns("tlogs", "replay"))
    meta = json.loads((moved / "campaign.json").read_text())
    meta["plan_path"] = str(tmp_path / "gone" / "smoke.toml")
    (moved / "campaign.json").write_text(json.dumps(meta))
    assert replay(moved, 2, tmp_path / "again").deterministic_part() == \
        record.deterministic_part()
    meta["plan_sha256"] = "0" * 64  # bytes no plan has: one clear refusal
    (moved / "campaign.json").write_text(json.dumps(meta))
    with pytest.raises(CampaignUsageError, match="no ready plan has its bytes"):
        replay(moved, 2, tmp_path / "never")


def test_store_keeps_whole_lines_only(tmp_path: Path) -> None:
    from gcs.campaign.store import RECORDS_FILE, RecordWriter, read_records
    a = TrialRecord(plan="p", campaign_seed=1, trial=0, conditions={}, faults=[],
                    outcome="success", sim_s=1.5)
    b = TrialRecord(plan="p", campaign_seed=1, trial=1, conditions={}, faults=[],
                    outcome="failure", reason="why")
    with RecordWriter(tmp_path) as w:
        w.write(a)
    with (tmp_path / RECORDS_FILE).open("a") as f:
        f.write(b.to_json())  # whole JSON, but the kill came before its newline
    assert read_records(tmp_path) == [a]
    with RecordWriter(tmp_path) as w:  # cuts the unfinished line off, then appends
        w.write(b)
    assert read_records(tmp_path) == [a, b]
    assert (tmp_path / RECORDS_FILE).read_text().count("\n") == 2


def test_a_spec_round_trips_through_its_texts() -> None:
    spec = parse_vary(["mass=0.123456789:1.000000001", "fluid=sea,fresh", "faults_per_min=1"])
    assert parse_vary(spec.as_texts()) == spec
    assert draw(parse_vary(spec.as_texts()), 3, 5) == draw(spec, 3, 5)


def test_a_trial_that_raises_is_an_infrastructure_record(tmp_path: Path) -> None:
    broken = tmp_path / "broken.toml"
    broken.write_text("[metadata]\nname = 'x'\n")  # not a plan: our code raises inside
    record = run_trial(TrialTask(str(broken), 1, 0, parse_vary([])))
    assert record.outcome == "infrastructure" and record.trial == 0
    assert record.reason and "\n" not in record.reason
