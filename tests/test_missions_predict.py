"""missions.predict: the links along a plan, its dark periods, time and energy per phase; and
the prediction against a flight of the same plan by the closed-loop autopilot with the radio
channels sampled on the vehicle's true pose."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import pytest

import missions
from missions.estimate import Point
from missions.model import NE, Antenna, Band, Land, Metadata, Phase, Plan, Takeoff, Waypoint
from missions.model import World as PlanWorld
from missions.predict import (
    DarkPeriod,
    Prediction,
    check_main,
    format_table,
    predict,
)

SMOKE = missions.ready_plans()["smoke"]


@pytest.fixture(scope="module")
def smoke() -> Prediction:
    return predict(missions.load_ready("smoke"))


# --- the flight --------------------------------------------------------------------------------


@dataclass(frozen=True)
class FlownPhase:
    name: str
    start_s: float  # from arming
    duration_s: float  # from the mode switch until landed / floating at the surface
    aerial_mah: float
    aquatic_mah: float
    end_medium: str


@dataclass(frozen=True)
class Flight:
    phases: tuple[FlownPhase, ...]
    dark: dict[str, tuple[tuple[float, float], ...]]  # band: (start s, length s) from arming


def fly(plan: Plan, seed: int, sample_every: int = 4) -> Flight:
    """Fly ``plan``'s phases one after the other as the ground station sequences them: upload
    the phase's mission (missions.to_missions), switch to its mode (AUTO or AQUA_AUTO), arm
    for the first, step until the mission ends and the vehicle has landed (aerial) or floats
    at the surface (aquatic), then the next phase. Every ``sample_every`` physics steps both
    bands' channels take the true pose; a band is up while both directions are."""
    from firmware_sim.autopilot.closed_loop import ClosedLoop
    from firmware_sim.autopilot.events import MissionFinished
    from link_models.budget import GroundAntenna
    from link_models.channel import BandChannel
    from missions.geometry import build_world
    from protocols.vocabulary import Medium as ApMedium

    loop = ClosedLoop.start(world=build_world(plan), home=plan.home, seed=seed)
    ap = loop.ap
    loop.run(2.5)  # the estimator settles
    channels = {}
    for band in ("2g4", "40m"):
        ant = next(a for a in plan.effective_antennas() if a.band.value == band)
        n, e = (0.0, 0.0) if ant.position is None else missions.model.resolve(plan.home,
                                                                              ant.position)
        channels[band] = BandChannel(band, seed, water=plan.world.fluid,
                                     ground=GroundAntenna(n, e, ant.height_m))
    t_arm = loop.now
    ups: dict[str, list[tuple[float, bool]]] = {b: [] for b in channels}
    count = [0]

    def each(lp: ClosedLoop) -> None:
        count[0] += 1
        if count[0] % sample_every:
            return
        s = lp.sim.state
        for band, ch in channels.items():
            ch.update_pose(s[0:3], s[3:7], now=lp.now)
            ups[band].append((lp.now - t_arm, ch.is_up("down") and ch.is_up("up")))

    flown = []
    for k, m in enumerate(missions.to_missions(plan)):
        assert ap.set_mission(list(m.items)).result == 0
        t0 = loop.now
        air0, aqua0 = (loop.sim.aerial_reading.consumed_mah,
                       loop.sim.aquatic_reading.consumed_mah)
        outcome = ap.set_mode(m.mode, loop.now)
        assert outcome.result == 0, outcome.reason
        if k == 0:
            assert ap.arm(loop.now).result == 0
        done = len(loop.of_type(MissionFinished))
        loop.run_until(lambda d=done: len(loop.of_type(MissionFinished)) > d, 600.0, each)
        if m.mode == missions.AUTO:
            loop.run_until(lambda: ap.air.landed, 60.0, each)
        else:
            loop.run_until(lambda: ap.medium == ApMedium.SURFACE, 60.0, each)
        flown.append(FlownPhase(
            m.name, t0 - t_arm, loop.now - t0,
            loop.sim.aerial_reading.consumed_mah - air0,
            loop.sim.aquatic_reading.consumed_mah - aqua0, ap.medium.name))
    dark = {}
    for band, series in ups.items():
        periods = []
        start = None
        for t, up in series:
            if not up and start is None:
                start = t
            elif up and start is not None:
                periods.append((start, t - start))
                start = None
        if start is not None:
            periods.append((start, series[-1][0] - start))
        dark[band] = tuple(periods)
    return Flight(tuple(flown), dark)


# --- unit: the links along hand-built plans ----------------------------------------------------


def _plan(phases: tuple[Phase, ...], *, fluid: str = "fresh", floating: bool = False,
          antennas: tuple[Antenna, ...] = ()) -> Plan:
    return Plan(Metadata("test"), phases, world=PlanWorld(preset="open_water", fluid=fluid),
                start=missions.StartMedium.FLOATING if floating else missions.StartMedium.GROUND,
                antennas=antennas)


def _band(leg, band: str):
    return next(b for b in leg.bands if b.band == band)


def test_a_leg_far_beyond_80_m_shows_2g4_dark():
    far = NE(200.0, 0.0)
    plan = _plan((Phase("out", missions.Domain.AERIAL, (
        Takeoff(alt_m=5.0), Waypoint(position=far, alt_m=5.0),
        missions.Loiter(time_s=10.0), Land())),))
    pred = predict(plan)
    takeoff, out, loiter, _ = pred.phases[0].legs
    assert _band(takeoff, "2g4").state == "up"
    assert _band(out, "2g4").state == "partly"
    assert _band(loiter, "2g4").state == "dark"  # 200 m out, all 10 s
    assert _band(loiter, "2g4").dark_s == pytest.approx(10.0)
    assert _band(loiter, "2g4").max_margin_db < 0.0
    (period,) = pred.dark("2g4")
    # it goes dark about 80 m out (the band's calibrated range at 5 m up) and stays dark to
    # the end of the plan, since the vehicle lands out there
    assert 70.0 < period.start.north_m < 90.0
    assert (period.phase, period.item, period.kind) == (0, 1, "waypoint")
    assert period.to_end
    assert period.end_time_s == pytest.approx(pred.phases[0].duration_s)
    # when: the leg's time spread evenly along its path (the estimate gives a segment's
    # duration, not its speed profile)
    leg_est = missions.estimate(plan).phases[0].legs[1]
    t_from_leg = period.start_time_s - leg_est.start_time_s
    assert t_from_leg == pytest.approx(period.start.north_m / 200.0 * leg_est.duration_s)


def test_a_second_antenna_out_there_keeps_the_link():
    plan = _plan((Phase("out", missions.Domain.AERIAL, (
        Takeoff(alt_m=5.0), Waypoint(position=NE(150.0, 0.0), alt_m=5.0), Land())),),
        antennas=(Antenna("home", Band.B2G4), Antenna("far", Band.B2G4, NE(150.0, 0.0)),
                  Antenna("home-40m", Band.B40M)))
    pred = predict(plan)
    assert not pred.dark("2g4")
    assert {a.name for a in pred.antennas if a.band == "2g4"} == {"home", "far"}


def _submerged(fluid: str) -> Prediction:
    return predict(_plan((Phase("swim", missions.Domain.AQUATIC, (
        missions.Dive(depth_m=1.0), Waypoint(position=NE(5.0, 0.0), depth_m=1.0),
        missions.Surface())),), fluid=fluid, floating=True))


def test_a_submerged_leg_in_sea_water_has_both_bands_dark():
    pred = _submerged("sea")
    dive, swim, surface = pred.phases[0].legs
    for band in ("2g4", "40m"):
        assert _band(swim, band).state == "dark"
        assert _band(swim, band).up_s == 0.0
        assert _band(dive, band).state == "partly"  # up afloat, dark once under
        assert _band(surface, band).state == "partly"
        (period,) = pred.dark(band)
        assert (period.phase, period.item) == (0, 0)
        assert (period.end_phase, period.end_item) == (0, 2)
        assert not period.to_end
    # sea water at 40 MHz: a few centimetres (docs/link_models.md); at 2.4 GHz less still
    assert pred.dark("40m")[0].start.up_m > -0.15
    assert pred.dark("2g4")[0].duration_s > pred.dark("40m")[0].duration_s - 0.5


def test_the_same_leg_in_fresh_water_keeps_40m_up():
    pred = _submerged("fresh")
    swim = pred.phases[0].legs[1]
    assert _band(swim, "2g4").state == "dark"
    assert _band(swim, "40m").state == "up"
    assert _band(swim, "40m").min_margin_db > 10.0
    assert not pred.dark("40m")


def test_no_antenna_for_a_band_means_dark_without_a_margin():
    plan = _plan((Phase("hop", missions.Domain.AERIAL, (Takeoff(alt_m=2.0), Land())),),
                 antennas=(Antenna("only-2g4", Band.B2G4),))
    pred = predict(plan)
    leg = pred.phases[0].legs[0]
    assert _band(leg, "40m").min_margin_db is None and _band(leg, "40m").state == "dark"
    assert _band(leg, "2g4").state == "up"
    (period,) = pred.dark("40m")
    assert period.worst_margin_db is None and period.to_end
    assert "no antenna" in format_table(pred)


# --- unit: the smoke plan ----------------------------------------------------------------------


def test_time_and_energy_are_the_estimates(smoke: Prediction):
    est = missions.estimate(missions.load_ready("smoke"))
    for p, e in zip(smoke.phases, est.phases, strict=True):
        assert (p.name, p.start_time_s, p.duration_s) == (e.name, e.start_time_s, e.duration_s)
        assert p.aerial_mah == pytest.approx(sum(leg.aerial_mah for leg in e.legs))
        assert p.aquatic_mah == pytest.approx(sum(leg.aquatic_mah for leg in e.legs))
        assert p.aerial_total_mah == e.aerial.used_mah
        for leg, el in zip(p.legs, e.legs, strict=True):
            assert (leg.start_time_s, leg.duration_s) == (el.start_time_s, el.duration_s)
            assert leg.samples[0].time_s == pytest.approx(el.start_time_s)
            assert leg.samples[-1].time_s == pytest.approx(el.start_time_s + el.duration_s)


def test_smoke_is_dark_on_2g4_only_while_under_water(smoke: Prediction):
    assert not smoke.dark("40m")
    (period,) = smoke.dark("2g4")
    dip = smoke.phases[1]
    assert (period.phase, period.item, period.end_phase, period.end_item) == (1, 0, 1, 2)
    assert dip.start_time_s < period.start_time_s < dip.start_time_s + 1.0
    assert period.end_time_s < dip.start_time_s + dip.duration_s
    assert period.duration_s == pytest.approx(dip.dark_s("2g4"))
    assert period.start.up_m < 0.0 and period.end.up_m < 0.0
    for p in (smoke.phases[0], smoke.phases[2]):
        assert p.dark_s("2g4") == 0.0 and not p.dark


def test_sampling_step_does_not_move_the_dark_period():
    plan = missions.load_ready("smoke")
    fine, coarse = predict(plan, step_m=0.25, step_s=0.1), predict(plan, step_m=5, step_s=5)
    (a,), (b,) = fine.dark("2g4"), coarse.dark("2g4")
    assert a.start_time_s == pytest.approx(b.start_time_s, abs=0.01)
    assert a.duration_s == pytest.approx(b.duration_s, abs=0.01)
    assert len(fine.legs[0].samples) > len(coarse.legs[0].samples)
    with pytest.raises(ValueError, match="steps"):
        predict(plan, step_m=0.0)


def test_samples_cover_the_path_every_metre_and_half_second(smoke: Prediction):
    for leg in smoke.legs:
        for a, b in zip(leg.samples, leg.samples[1:], strict=False):
            assert b.time_s - a.time_s <= 0.5 + 1e-9
            assert math.dist(a.point, b.point) <= 1.0 + 1e-9


def test_json_shape(smoke: Prediction):
    doc = smoke.to_json()
    text = json.dumps(doc, allow_nan=False)  # no NaN or infinity anywhere
    assert json.loads(text) == doc
    assert doc["plan"] == "smoke" and doc["fluid"] == "fresh"
    assert doc["bands"] == ["2g4", "40m"]
    assert doc["sampling"] == {"step_m": 1.0, "step_s": 0.5}
    assert [a["band"] for a in doc["antennas"]] == ["2g4", "40m"]
    assert [p["name"] for p in doc["phases"]] == ["hop-out", "dip", "hop-home"]
    dip = doc["phases"][1]
    assert set(dip) == {"index", "name", "medium", "vehicle", "start_time_s", "duration_s",
                        "before", "after", "energy_mah", "energy_total_mah", "usable_mah",
                        "dark_s", "legs", "dark"}
    assert dip["medium"] == "aquatic" and dip["before"] == "floating"
    assert set(dip["energy_mah"]) == {"aerial", "aquatic"}
    leg = dip["legs"][1]
    assert leg["kind"] == "waypoint"
    assert leg["bands"]["2g4"]["state"] == "dark" and leg["bands"]["40m"]["state"] == "up"
    assert set(leg["bands"]["40m"]) == {"state", "min_margin_db", "max_margin_db", "up_s",
                                        "dark_s"}
    sample = leg["samples"][0]
    assert set(sample) == {"time_s", "north_m", "east_m", "up_m", "margin_db", "up"}
    assert set(sample["margin_db"]) == {"2g4", "40m"} and sample["up"]["2g4"] is False
    (dark,) = doc["dark_periods"]
    assert dark == dip["dark"][0]
    assert set(dark) == {"band", "vehicle", "start_time_s", "duration_s", "end_time_s", "phase",
                         "item", "kind", "where", "start", "end_phase", "end_item", "end",
                         "worst_margin_db", "to_end"}
    assert dark["where"] == "phases[1].items[0]" and dark["band"] == "2g4"
    assert "samples" not in smoke.to_json(samples=False)["phases"][0]["legs"][0]


def test_table(smoke: Prediction):
    text = format_table(smoke)
    assert "plan 'smoke': fresh water" in text
    assert "1 dip (aquatic)" in text and "2g4 dark" in text
    assert "  [1] waypoint" in text and "DARK" in text
    assert "dark periods:\n  2g4: dark at" in text
    assert "from phases[1].items[0] dive" in text


# --- the command line --------------------------------------------------------------------------


def test_check_main_prints_the_table(capsys):
    assert check_main(str(SMOKE), False) == 0
    out, err = capsys.readouterr()
    assert "hop-out" in out and "dark periods:" in out
    assert err == ""


def test_check_main_json(capsys):
    assert check_main(str(SMOKE), True) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["plan"] == "smoke" and doc["warnings"] == []


def test_check_main_json_carries_the_warnings(capsys):
    assert check_main(str(missions.ready_plans()["pipeline_inspection"]), True) == 0
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert any("oil" in w for w in doc["warnings"]) and err == ""


def test_check_main_missing_file(capsys, tmp_path):
    path = tmp_path / "nope.toml"
    assert check_main(str(path), False) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith(f"{path}: cannot read the file")
    assert "Traceback" not in err


def test_check_main_invalid_plan(capsys, tmp_path):
    path = tmp_path / "bad.toml"
    text = SMOKE.read_text(encoding="utf-8").replace('depth_m = 0.5 },', 'depth_m = 9.0 },', 1)
    assert text != SMOKE.read_text(encoding="utf-8")
    path.write_text(text, encoding="utf-8")
    assert check_main(str(path), True) == 2
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.splitlines()
    assert lines and all(line.startswith(f"{path}:") for line in lines)
    assert "phases[1].items[0]" in err and "depth" in err
    assert "Traceback" not in err


def test_check_main_unknown_extension(capsys, tmp_path):
    path = tmp_path / "plan.txt"
    path.write_text("hello", encoding="utf-8")
    assert check_main(str(path), False) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a mission file: a .txt mission is QGC WPL 110" in err


def test_dark_period_where():
    here = Point(1.0, 2.0, -0.5)
    d = DarkPeriod("2g4", "v", 1.0, 2.0, 3, 4, "dive", here, 3, 5, here, None, False)
    assert d.where == "phases[3].items[4]" and d.end_time_s == 3.0


# --- the prediction against the flight ---------------------------------------------------------

# Measured on the smoke plan over sensor seeds 2-12 (docs/missions.md, "Prediction"): hop-out
# flies 0.3-1.05 s faster than its 7.9 s estimate (7-16 mAh less); hop-home 0.6-2.6 s slower
# than its 8.0 s (2-29 mAh more: the GPS comes back after the dive, the dead-reckoned
# estimate jumps and the vehicle detours). The aquatic dip, estimated as the firmware flies it
# (the turn onto the leg, the slowing within 2 m, the depth loop's lag, the float up after the
# last item), takes 14.9-17.8 s against its 16.0 s (-1.0 to +1.8 s: the GPS error at the
# landing moves where the swim starts), and draws 7-28 % less NiMH than its 2.9 mAh (the
# estimate's currents are means over a whole discharge, a full pack draws less). The 2g4 dark
# period starts -0.1 to +1.0 s from the predicted 8.6 s and lasts -0.4 to +2.3 s from 13.0 s.
# Both hops together draw 198-227 mAh, under the 250 the low failsafe leaves (BATT_LOW_MAH).
AERIAL_TIME_TOL_S = 3.5
AERIAL_MAH_TOL = 45.0  # about 3.5 s of hover
AQUATIC_TIME_TOL_S = 3.0  # either way: the estimate is no longer biased
AQUATIC_MAH_TOL = 0.4  # relative
DARK_START_TOL_S = 1.5  # the 2g4 dark period: start and length
DARK_LENGTH_TOL_S = 3.5


@pytest.fixture(scope="module", params=[2, 7, 10], ids=lambda s: f"seed{s}")
def smoke_flight(request) -> tuple[Prediction, Flight]:
    plan = missions.load_ready("smoke")
    return predict(plan), fly(plan, request.param)


def test_the_flight_flew_the_plan(smoke_flight):
    _, flight = smoke_flight
    assert [p.name for p in flight.phases] == ["hop-out", "dip", "hop-home"]
    assert [p.end_medium for p in flight.phases] == ["SURFACE", "SURFACE", "GROUND"]


def test_the_flight_leaves_what_the_low_failsafe_keeps(smoke_flight):
    from firmware_sim.autopilot.params import BATT_LOW_MAH
    from firmware_sim.vehicle.params import DEFAULT_PARAMS

    _, flight = smoke_flight
    flown = sum(p.aerial_mah for p in flight.phases)
    assert flown < DEFAULT_PARAMS.lipo_capacity_mah - BATT_LOW_MAH - 15.0, flown


def test_predicted_time_and_energy_per_phase_match_the_flight(smoke_flight):
    pred, flight = smoke_flight
    for p, f in zip(pred.phases, flight.phases, strict=True):
        if p.medium is missions.Domain.AERIAL:
            assert f.duration_s == pytest.approx(p.duration_s, abs=AERIAL_TIME_TOL_S), p.name
            assert f.aerial_mah == pytest.approx(p.aerial_mah, abs=AERIAL_MAH_TOL), p.name
            assert f.aquatic_mah < 1.0  # the aquatic avionics only
        else:
            assert f.duration_s == pytest.approx(p.duration_s, abs=AQUATIC_TIME_TOL_S), p.name
            assert f.aquatic_mah == pytest.approx(p.aquatic_mah, rel=AQUATIC_MAH_TOL), p.name
            assert f.aerial_mah < 1.0  # rotors stopped: the flight board only


def test_predicted_dark_periods_match_the_flight(smoke_flight):
    pred, flight = smoke_flight
    assert flight.dark["40m"] == () and not pred.dark("40m")
    ((start, length),) = flight.dark["2g4"]
    (period,) = pred.dark("2g4")
    assert start == pytest.approx(period.start_time_s, abs=DARK_START_TOL_S)
    assert length == pytest.approx(period.duration_s, abs=DARK_LENGTH_TOL_S)
    # both inside the dip, as flown and as predicted
    dip = flight.phases[1]
    assert dip.start_s < start and start + length < dip.start_s + dip.duration_s
