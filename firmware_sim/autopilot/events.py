"""What the autopilot tells the outside world, as frozen dataclasses (``Autopilot.take_events``).

The MAVLink layer turns them into messages: StatusText -> STATUSTEXT, ItemReached ->
MISSION_ITEM_REACHED, CurrentChanged -> MISSION_CURRENT; the others are for logs, tests and the
ground station's view (ModeChanged and ArmedChanged are also visible in HEARTBEAT).
Severities are MAV_SEVERITY values.
"""

from __future__ import annotations

from dataclasses import dataclass

from protocols.base import mavlink
from protocols.vocabulary import CurrentChanged

# CurrentChanged is defined with the protocol vocabulary (the mission server raises it too) and
# is one of the autopilot's events as well.
__all__ = [
    "CRITICAL",
    "EMERGENCY",
    "INFO",
    "NOTICE",
    "WARNING",
    "ArmedChanged",
    "CameraTriggered",
    "CurrentChanged",
    "Event",
    "FailsafeCleared",
    "FailsafeTriggered",
    "ItemReached",
    "MissionFinished",
    "ModeChanged",
    "PayloadAction",
    "StatusText",
]

EMERGENCY = mavlink.MAV_SEVERITY_EMERGENCY
CRITICAL = mavlink.MAV_SEVERITY_CRITICAL
WARNING = mavlink.MAV_SEVERITY_WARNING
NOTICE = mavlink.MAV_SEVERITY_NOTICE
INFO = mavlink.MAV_SEVERITY_INFO


@dataclass(frozen=True)
class StatusText:
    """A STATUSTEXT: ``severity`` (MAV_SEVERITY) and ``text`` (at most 50 characters fit one
    message; longer texts are split by the MAVLink layer or truncated)."""

    severity: int
    text: str


@dataclass(frozen=True)
class ItemReached:
    """Mission item ``seq`` is complete (MISSION_ITEM_REACHED)."""

    seq: int


@dataclass(frozen=True)
class ModeChanged:
    """Mode ``old`` -> ``new`` (custom_mode numbers); ``reason`` says who asked ("gcs",
    "failsafe: gcs", "mission end", ...)."""

    old: int
    new: int
    reason: str


@dataclass(frozen=True)
class ArmedChanged:
    armed: bool


@dataclass(frozen=True)
class FailsafeTriggered:
    """Failsafe ``kind`` ("gcs", "battery1_low", "battery1_critical", "battery2_low",
    "battery2_critical", "depth") fired; ``action`` is what the vehicle did ("RTL", "LAND",
    "AQUA_SURFACE", "hold", "continue mission", "warn", "disarm", ...)."""

    kind: str
    action: str


@dataclass(frozen=True)
class FailsafeCleared:
    """The condition of failsafe ``kind`` has cleared (the mode is not restored)."""

    kind: str


@dataclass(frozen=True)
class MissionFinished:
    """The last mission item completed."""


@dataclass(frozen=True)
class PayloadAction:
    """Mission item ``seq`` worked the payload: ``kind`` "servo" or "relay", ``detail`` in
    words ("servo 9 = 1900 us"). Logged; the simulated vehicle has nothing on those outputs."""

    seq: int
    kind: str
    detail: str


@dataclass(frozen=True)
class CameraTriggered:
    """The camera took image ``image`` (1, 2, ...) for item ``seq`` at ``north_m``,
    ``east_m`` (NED from home) and ``alt_m`` above home (CAMERA_FEEDBACK)."""

    seq: int
    image: int
    north_m: float
    east_m: float
    alt_m: float


Event = (StatusText | ItemReached | CurrentChanged | ModeChanged | ArmedChanged
         | FailsafeTriggered | FailsafeCleared | MissionFinished | PayloadAction
         | CameraTriggered)
