"""DO_CHANGE_SPEED, checked once for both of its ways in: the command (COMMAND_LONG / INT) and
the mission item. Pure: a requested (speed type, m/s) and the family in use give the setting to
change and its value, or the refusal.

Which setting each speed type changes, and its limits: the range of the parameter that holds
that speed by default (so a speed the parameter could not be set to cannot be asked for either):

| type | air (AUTO, GUIDED, RTL) | water (AQUA_AUTO, AQUA_GUIDED) |
| --- | --- | --- |
| 0 airspeed, 1 ground speed | WPNAV_SPEED 0.2-3 m/s | AQUA_SPEED 0.05-0.35 m/s |
| 2 climb | WPNAV_SPEED_UP 0.1-1.5 m/s | AQUA_SPEED_UP (rising) 0.02-0.4 m/s |
| 3 descent | WPNAV_SPEED_DN 0.1-1.5 m/s | AQUA_SPEED_DN (diving) 0.02-0.3 m/s |

What happens at the edges, as ArduCopter does where it can:

- not a positive number: refused (ArduCopter answers DENIED: "target speed must be larger than
  zero"); a mission item's -1 (or 0, or NaN) is the spec's "no change" and is skipped quietly;
- below the minimum: refused, naming the minimum (ArduCopter ignores a horizontal speed under
  its 20 cm/s minimum without a word; that silence is what let a 1e-45 m/s "speed" stall a
  mission, so here the minimum is said out loud);
- above the maximum: flown at the maximum, and said so (ArduCopter accepts any speed and flies
  as fast as its controllers let it; this vehicle cannot fly faster than its range, so it flies
  the top of it and reports the cap rather than refusing a speed ArduCopter would accept);
- an unknown speed type: refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

from firmware_sim.autopilot.params import autopilot_param_specs

__all__ = ["SpeedChange", "SpeedRefusedError", "above", "check_speed_change", "speed_limits"]

# MAVLink carries speeds as float32: the minimum 0.02 m/s arrives as 0.0199999996, the maximum
# 0.4 as 0.4000000060. A limit is passed only beyond this relative margin.
RELATIVE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class _Setting:
    key: str  # the NavSettings override (autopilot ``_speed_override``)
    param: str  # the parameter that holds it by default
    scale: float  # parameter unit -> m/s
    name: str  # for the operator (short: a mission item's text adds "Item N ")


_SETTINGS: dict[tuple[bool, int], _Setting] = {
    (False, 1): _Setting("speed", "WPNAV_SPEED", 0.01, "Speed"),
    (False, 2): _Setting("speed_up", "WPNAV_SPEED_UP", 0.01, "Climb"),
    (False, 3): _Setting("speed_dn", "WPNAV_SPEED_DN", 0.01, "Descent"),
    (True, 1): _Setting("aqua_speed", "AQUA_SPEED", 1.0, "Surge"),
    (True, 2): _Setting("aqua_up", "AQUA_SPEED_UP", 1.0, "Rise"),
    (True, 3): _Setting("aqua_dn", "AQUA_SPEED_DN", 1.0, "Dive"),
}


class SpeedRefusedError(ValueError):
    """A speed change that cannot be made; the message (at most 41 characters, so a mission
    item's "Item N " still fits one STATUSTEXT) says why."""


@dataclass(frozen=True)
class SpeedChange:
    """The setting to change (``key``, a NavSettings override) to ``speed_m_s``. ``note``: a
    remark for the operator (the cap; at most 41 characters), or None."""

    key: str
    speed_m_s: float
    note: str | None = None


def above(value: float, limit: float) -> bool:
    """``value`` is beyond ``limit`` by more than float32 rounding (``RELATIVE_TOLERANCE``)."""
    return value > limit * (1.0 + RELATIVE_TOLERANCE)


@cache
def _ranges() -> dict[str, tuple[float, float]]:
    return {s.name: (float(s.minimum), float(s.maximum)) for s in autopilot_param_specs()}


def speed_limits(speed_type: int, water: bool) -> tuple[float, float]:
    """(minimum, maximum) m/s for ``speed_type`` (1 ground, 2 climb, 3 descent; 0 is 1) in the
    aquatic (``water``) or the aerial family."""
    setting = _SETTINGS[(water, 1 if speed_type == 0 else speed_type)]
    lo, hi = _ranges()[setting.param]
    return lo * setting.scale, hi * setting.scale


def check_speed_change(speed_type: float, speed_m_s: float, water: bool) -> SpeedChange:
    """DO_CHANGE_SPEED param1 (speed type) and param2 (m/s) for the aquatic (``water``) or the
    aerial family: the change to make, or ``SpeedRefusedError`` (see the module docstring)."""
    if not math.isfinite(speed_type) or speed_type not in (0.0, 1.0, 2.0, 3.0):
        raise SpeedRefusedError(f"Change speed refused: type {speed_type:g} (0-3 known)")
    kind = 1 if speed_type == 0.0 else int(speed_type)
    setting = _SETTINGS[(water, kind)]
    if not (math.isfinite(speed_m_s) and speed_m_s > 0.0):
        raise SpeedRefusedError(f"{setting.name} {speed_m_s:.3g} m/s refused: must be > 0")
    lo, hi = speed_limits(kind, water)
    if speed_m_s < lo * (1.0 - RELATIVE_TOLERANCE):
        raise SpeedRefusedError(f"{setting.name} {speed_m_s:.3g} m/s refused: min {lo:.2f} m/s")
    if above(speed_m_s, hi):
        return SpeedChange(setting.key, hi,
                           f"{setting.name} {speed_m_s:.3g} m/s capped to {hi:.2f} m/s")
    return SpeedChange(setting.key, min(max(speed_m_s, lo), hi))
