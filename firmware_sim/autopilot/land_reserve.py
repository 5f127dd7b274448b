"""The charge a battery failsafe's LAND needs: the model behind BATT_LOW_MAH and BATT_CRT_MAH.

The aerial LiPo's capacity thresholds are sized so that a LAND begun when one of them is
crossed, from ``RESERVE_ALT_M`` above home, ends on the ground with the cell above its
cut-off. The cut-off is the one the rest of the model uses for "usable" charge: the
sag-compensated (resting) voltage reaching the critical 3.3 V (``run_to_cutoff(resting=True)``),
a fraction of a per cent before the OCV curve's empty point. Pure functions, no I/O.

The landing, as ``guidance`` flies it (ArduCopter's LAND): from a hover at ``alt_m`` the
descent accelerates at WPNAV_ACCEL to WPNAV_SPEED_DN, slows to LAND_SPEED at LAND_ALT_LOW
above home, touches down (the vehicle's reference point is ``gear_height_m`` up when it
stands) and is declared landed after the land detector's ``LAND_DETECT_S``. Its duration
``land_time_s`` charges the acceleration as half a second at the descent speed lost, and
nothing for the flare: the reference never brakes before the ground.

The draw: the hover's motor power (battery.hover_motor_power_w, 149 W at the paper's k, b and
mass) plus the avionics current, through ``battery.discharge``, so the current rises as the
OCV curve falls and the sag (I R) grows: 42 A from a full cell, 50 A near the end. A descent
needs less power than a hover (the closed loop draws about 40 A on the way down), so the
hover's power for the whole landing, the detector's second included, is itself on the safe
side; ``MARGIN`` comes on top.

The capacity thresholds fire at once (ArduPilot's capacity failsafe has no timer; only the
voltage thresholds wait BATT_LOW_TIMER), so the landing starts when the threshold is crossed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

from firmware_sim.autopilot import guidance
from firmware_sim.vehicle import battery
from firmware_sim.vehicle.params import DEFAULT_PARAMS, VehicleParams

__all__ = ["MARGIN", "RESERVE_ALT_M", "LandingRun", "land_from", "land_time_s",
           "landing_need_mah", "thresholds_mah"]

#: The height (above home) the aerial thresholds are sized for: the documented altitude.
#: The ready plans fly at 1-3.5 m; a LAND from higher needs more than the threshold keeps
#: (from RTL_ALT, 7 m, the margin is what covers it).
RESERVE_ALT_M = 5.0
#: BATT_LOW_MAH covers a landing this many times as long as the model's (BATT_CRT_MAH covers
#: the model's landing itself): for a landing point held against a gust, a slow touchdown,
#: a pack that gives less than its rating. A quarter more is, in the model, a landing from
#: RTL_ALT (7 m) instead of 5 m.
MARGIN = 1.25
STEP_S = 0.05  # discharge steps: the need moves by under 0.1 mAh from 0.01 s steps
ROUND_MAH = 10  # thresholds are rounded up to this


def _param_default(name: str) -> float:
    from firmware_sim.autopilot.params import autopilot_param_specs  # params needs none of us

    return next(s.default for s in autopilot_param_specs() if s.name == name)


def land_time_s(alt_m: float, p: VehicleParams = DEFAULT_PARAMS) -> float:
    """Seconds from the LAND command at ``alt_m`` above home to the vehicle declared landed,
    at the parameter defaults (module docstring)."""
    speed_dn = _param_default("WPNAV_SPEED_DN") / 100.0
    land_speed = _param_default("LAND_SPEED") / 100.0
    alt_low = _param_default("LAND_ALT_LOW") / 100.0
    accel = _param_default("WPNAV_ACCEL") / 100.0
    ground = p.gear_height_m
    if alt_m > alt_low:
        fast, slow, v0 = alt_m - alt_low, alt_low - ground, speed_dn
        t = fast / speed_dn
    else:
        slow, v0, t = max(alt_m - ground, 0.0), land_speed, 0.0
    t += slow / land_speed + v0 / (2.0 * accel)  # the start's acceleration loses v/2a
    return t + guidance.LAND_DETECT_S


@dataclass(frozen=True)
class LandingRun:
    """A landing's draw on the LiPo: from ``start_mah`` left, ``duration_s`` at the hover's
    load; what is left at the end and how the cell fared on the way."""

    start_mah: float
    duration_s: float
    used_mah: float
    end_mah: float  # left at the end (BATT_CAPACITY minus the count)
    end_resting_v: float  # the open-circuit voltage at the end
    min_voltage_v: float  # the lowest terminal voltage on the way
    brownout: bool

    @property
    def above_cutoff(self) -> bool:
        """The cell ended above its cut-off (resting voltage over the critical voltage)."""
        return not self.brownout and self.end_resting_v > battery.LIPO_1S.critical_v


def land_from(start_mah: float, duration_s: float, p: VehicleParams = DEFAULT_PARAMS
              ) -> LandingRun:
    """Draw the hover's load for ``duration_s`` from a LiPo with ``start_mah`` left."""
    used = max(0.0, p.lipo_capacity_mah - start_mah)
    state = battery.BatteryState(battery.LIPO_1S, p.lipo_capacity_mah,
                                 p.lipo_internal_resistance_ohm, used)
    power = battery.hover_motor_power_w(p)
    v_min, brownout = math.inf, False
    for _ in range(math.ceil(duration_s / STEP_S)):
        state, reading = battery.discharge(state, power, STEP_S, p.aerial_avionics_current_a)
        v_min = min(v_min, reading.voltage_v)
        brownout = brownout or reading.brownout
    return LandingRun(start_mah, duration_s, state.charge_used_mah - used,
                      p.lipo_capacity_mah - state.charge_used_mah, state.ocv_v, v_min, brownout)


def landing_need_mah(duration_s: float, p: VehicleParams = DEFAULT_PARAMS) -> float:
    """The least charge left (mAh) from which ``duration_s`` of the landing's draw ends at
    the cut-off (bisection: the draw grows as the cell empties, so it is no constant)."""
    lo, hi = 0.0, p.lipo_capacity_mah
    if not land_from(hi, duration_s, p).above_cutoff:
        return math.inf
    for _ in range(24):  # to 400 / 2**24 mAh
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if land_from(mid, duration_s, p).above_cutoff else (mid, hi)
    return hi


def _round_up(mah: float) -> int:
    return int(math.ceil(mah / ROUND_MAH) * ROUND_MAH)


@cache
def thresholds_mah(alt_m: float = RESERVE_ALT_M) -> tuple[int, int]:
    """(BATT_LOW_MAH, BATT_CRT_MAH) for the paper's pack: the critical one lets a LAND from
    ``alt_m`` end at the cut-off, the low one a landing ``MARGIN`` times as long; rounded up
    to 10 mAh."""
    t = land_time_s(alt_m)
    return _round_up(landing_need_mah(MARGIN * t)), _round_up(landing_need_mah(t))
