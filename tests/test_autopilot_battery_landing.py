"""The aerial LiPo's capacity failsafe leaves enough to land (firmware_sim/autopilot/params.py,
land_reserve.py): BATT_LOW_MAH and BATT_CRT_MAH are the model's, and in the closed loop a
vehicle hovering at the documented altitude until the low failsafe lands it touches down with
the cell above its cut-off (resting voltage over the critical 3.3 V, charge left, no
brownout in the air)."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from firmware_sim.autopilot import events as ev
from firmware_sim.autopilot import land_reserve
from firmware_sim.autopilot.closed_loop import ClosedLoop
from firmware_sim.autopilot.modes import Mode
from firmware_sim.autopilot.params import BATT_CRT_MAH, BATT_LOW_MAH, autopilot_param_specs
from firmware_sim.vehicle.battery import LIPO_1S
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P

CAPACITY = P.lipo_capacity_mah
CUTOFF_V = LIPO_1S.critical_v  # resting voltage at the cut-off (BATT_CRT_VOLT, compensated)


def test_the_defaults_are_the_derived_thresholds() -> None:
    defaults = {s.name: s.default for s in autopilot_param_specs()}
    assert (defaults["BATT_LOW_MAH"], defaults["BATT_CRT_MAH"]) == (BATT_LOW_MAH, BATT_CRT_MAH)
    assert land_reserve.thresholds_mah() == (BATT_LOW_MAH, BATT_CRT_MAH)


def test_a_landing_from_the_reserve_altitude_ends_above_the_cutoff_by_the_model() -> None:
    t = land_reserve.land_time_s(land_reserve.RESERVE_ALT_M)
    assert 7.5 < t < 9.0  # 3 s at 1 m/s, 3.9 s at 0.5 m/s, the start, the land detector
    critical = land_reserve.land_from(BATT_CRT_MAH, t)
    assert critical.above_cutoff and critical.end_mah > 0.0
    low = land_reserve.land_from(BATT_LOW_MAH, land_reserve.MARGIN * t)
    assert low.above_cutoff and low.end_mah > 0.0
    # the old 80 mAh (20 %) did not cover it: the cell was empty on the way down
    assert not land_reserve.land_from(80.0, t).above_cutoff


@dataclass
class Record:
    """The aerial cell, watched at every step from the low failsafe's LAND to landed (the
    brownout only in the air: the touchdown's thrust spike, on the ground, is not a flight's
    end of charge)."""

    fired_at: tuple[float, float] | None = None  # (remaining mAh, altitude) at the LAND
    min_resting_v: float = 9.0
    min_remaining_mah: float = 1e9
    brownout_in_air: bool = False


def _hover_until_landed(alt_m: float) -> tuple[ClosedLoop, Record]:
    loop = ClosedLoop.start()
    ap = loop.ap
    loop.run(2.5)
    assert ap.set_mode(Mode.GUIDED, loop.now).accepted
    assert ap.arm(loop.now).accepted
    assert ap.takeoff(alt_m, loop.now).accepted
    loop.run_until(lambda: ap.air.takeoff_done, 20.0)
    rec = Record()
    # hover (GUIDED holds) on a full pack until the low failsafe switches to LAND
    loop.run_until(lambda: ap.mode == Mode.LAND, 40.0)
    reading = loop.sim.aerial_reading
    rec.fired_at = (CAPACITY - reading.consumed_mah, loop.truth_altitude)

    def watch(lp: ClosedLoop) -> None:
        r = lp.sim.aerial_reading
        if lp.truth_altitude > P.gear_height_m + 0.1:  # in the air, before the touchdown
            rec.brownout_in_air = rec.brownout_in_air or r.brownout
        rec.min_resting_v = min(rec.min_resting_v, r.ocv_v)
        rec.min_remaining_mah = min(rec.min_remaining_mah, CAPACITY - r.consumed_mah)

    loop.run_until(lambda: ap.air.landed, 30.0, watch)
    return loop, rec


@pytest.mark.parametrize("alt_m", [land_reserve.RESERVE_ALT_M, 7.0])  # 7 m: RTL_ALT
def test_the_low_failsafe_lands_from_the_reserve_altitude_above_the_cutoff(alt_m) -> None:
    loop, rec = _hover_until_landed(alt_m)
    assert rec.fired_at is not None
    remaining, altitude = rec.fired_at
    # a capacity threshold acts as soon as it is crossed (no BATT_LOW_TIMER)
    assert BATT_LOW_MAH - 3.0 < remaining <= BATT_LOW_MAH
    assert altitude == pytest.approx(alt_m, abs=0.3)
    kinds = [e.kind for e in loop.of_type(ev.FailsafeTriggered)]
    assert kinds[0] == "battery1_low", kinds
    assert any(t.startswith("Battery 1 low") and t.endswith(": LAND") for t in loop.texts())
    # all the way down the cell stays above its cut-off, with charge to spare
    assert not rec.brownout_in_air
    assert rec.min_resting_v > CUTOFF_V + 0.3, rec.min_resting_v
    assert rec.min_remaining_mah > 0.05 * CAPACITY, rec.min_remaining_mah
    assert loop.sim.medium.name == "GROUND"  # on the slipway, where it hovered
