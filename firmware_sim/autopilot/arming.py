"""Pre-arm checks: each refusal is one "PreArm: ..." line (at most 50 characters, one
STATUSTEXT): the first failing check, in this order (the table is in docs/autopilot.md):

1. the mode is armable (not RTL, LAND, AQUA_SURFACE) - checked even with ARMING_CHECK = 0;
2. the estimator has settled (2 s of estimates, vertical σ < 1 m, at rest < 1 m/s);
3. an aquatic mode is in the water; an aerial mode is not under water;
4. a mode that navigates has a position (a GPS fix; dead reckoning under water) that is good
   enough in air (horizontal σ <= 5 m);
5. the battery of the system the mode uses (1 aerial, 2 aquatic): no brownout, not critical,
   not low;
6. AUTO / AQUA_AUTO have a mission;
7. STABILIZE: the throttle is low (< 10 %).

ARMING_CHECK = 0 skips 2-8; forced arming (MAV_CMD_COMPONENT_ARM_DISARM param2 = 21196)
skips them all. ``checks_failure`` is 2-8 alone: what SYS_STATUS reports as the pre-arm health
(ArduPilot checks the mode only when asked to arm, so a client may switch modes as it arms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_sim.autopilot.failsafe import CRITICAL, LOW
from firmware_sim.autopilot.modes import MODES, WATER, Mode
from protocols.vocabulary import Medium

EPH_MAX_M = 5.0
SETTLE_S = 2.0
EPV_MAX_M = 1.0
SPEED_MAX_M_S = 1.0
THROTTLE_ARM_MAX = 0.1


@dataclass(frozen=True)
class ArmingContext:
    """What the checks look at. Battery tuples are (level, used voltage V, brownout)."""

    mode: Mode
    medium: Medium
    estimate_age_s: float
    epv_m: float
    eph_m: float
    speed_m_s: float  # estimated speed (m/s): at rest before arming
    position_ok: bool
    gps_ok: bool
    battery1: tuple[int, float, bool]
    battery2: tuple[int, float, bool]
    battery1_thresholds: tuple[float, float]  # low, critical (V; 0 disabled)
    battery2_thresholds: tuple[float, float]
    has_mission: bool
    throttle: float  # pilot throttle 0..1
    arming_check: bool
    fence_ok: bool = True  # breaching no enabled horizontal fence (fence.arming_allowed)


def prearm_failure(c: ArmingContext) -> str | None:
    """The first failing check's refusal, or None if the vehicle may arm."""
    if not MODES[c.mode].armable:
        return f"PreArm: Mode {c.mode.name} not armable"
    return checks_failure(c)


def checks_failure(c: ArmingContext) -> str | None:
    """The first failing check but the mode's (2-8), or None; None with ARMING_CHECK 0."""
    info = MODES[c.mode]
    name = c.mode.name
    if not c.arming_check:
        return None
    if c.estimate_age_s < SETTLE_S or not c.epv_m < EPV_MAX_M or \
            not c.speed_m_s < SPEED_MAX_M_S:
        return "PreArm: Estimator not settled"
    in_water = c.medium in (Medium.SURFACE, Medium.SUBMERGED)
    if info.family == WATER and not in_water:
        return f"PreArm: {name} needs the water"
    if info.family != WATER and c.medium == Medium.SUBMERGED:
        return f"PreArm: {name} can't arm under water"
    if info.needs_position:
        if not c.position_ok:
            return f"PreArm: {name} needs a GPS fix"
        if c.medium != Medium.SUBMERGED and not c.eph_m <= EPH_MAX_M:
            return f"PreArm: Position poor (eph {c.eph_m:.1f} m)"
    n = 2 if info.family == WATER else 1
    level, volts, brownout = c.battery2 if n == 2 else c.battery1
    low_v, crt_v = c.battery2_thresholds if n == 2 else c.battery1_thresholds
    if brownout:
        return f"PreArm: Battery {n} brownout"
    if level >= CRITICAL or (crt_v > 0.0 and math.isfinite(volts) and volts < crt_v):
        return f"PreArm: Battery {n} critical ({volts:.2f} V)"
    if level >= LOW or (low_v > 0.0 and math.isfinite(volts) and volts < low_v):
        return f"PreArm: Battery {n} low ({volts:.2f} V)"
    if c.mode in (Mode.AUTO, Mode.AQUA_AUTO) and not c.has_mission:
        return "PreArm: No mission loaded"
    if c.mode == Mode.STABILIZE and c.throttle > THROTTLE_ARM_MAX:
        return "PreArm: Throttle too high"
    if not c.fence_ok:
        return "PreArm: vehicle outside fence"
    return None
