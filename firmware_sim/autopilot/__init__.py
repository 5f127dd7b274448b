"""The autopilot (sans-IO): modes and their guards, the vehicle's own medium estimate, arming
checks, the cascaded controllers, navigation, the mission executor and the failsafes.
See docs/autopilot.md; the entry point is ``autopilot.Autopilot``."""

from firmware_sim.autopilot.autopilot import Autopilot
from firmware_sim.autopilot.events import (
    ArmedChanged,
    CurrentChanged,
    FailsafeCleared,
    FailsafeTriggered,
    ItemReached,
    MissionFinished,
    ModeChanged,
    StatusText,
)
from firmware_sim.autopilot.modes import Mode
from firmware_sim.autopilot.params import autopilot_param_specs
from protocols.vocabulary import Medium

__all__ = [
    "ArmedChanged",
    "Autopilot",
    "CurrentChanged",
    "FailsafeCleared",
    "FailsafeTriggered",
    "ItemReached",
    "Medium",
    "MissionFinished",
    "Mode",
    "ModeChanged",
    "StatusText",
    "autopilot_param_specs",
]
