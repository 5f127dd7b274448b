"""The words the vehicle and the ground station share, defined once (docs/design.md, Layers).

Both sides of the link import these rather than writing the numbers again: the MEDIUM values
of NAMED_VALUE_INT and the zenoh truth, the links and their ground ports, the magic number
that forces arming, and the event a mission's current item changing raises.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

__all__ = ["FORCE_MAGIC", "LINKS", "MEDIUM_NAMES", "NAV_LAST", "CurrentChanged", "Medium",
           "ground_port", "is_nav"]


class Medium(IntEnum):
    """The MEDIUM values of NAMED_VALUE_INT and the zenoh truth."""

    AIR = 0
    SURFACE = 1
    SUBMERGED = 2
    GROUND = 3


#: NAMED_VALUE_INT "MEDIUM" and the zenoh truth's medium, by value.
MEDIUM_NAMES: dict[int, str] = {m.value: m.name for m in Medium}

#: The vehicle's links, in the order the SITL opens them: 2.4 GHz radio, 40 MHz radio, tether.
LINKS = ("2g4", "40m", "wired")

# Ground ports of SITL instance 0 (docs/design.md, Ports); instance I adds ``step * I``. The
# radios are spaced 10 apart so each instance's pair stays together next to QGC's 14550.
_PORTS: dict[str, tuple[int, int]] = {"2g4": (14550, 10), "40m": (14551, 10),
                                      "wired": (14540, 1)}


def ground_port(link: str, instance: int = 0) -> int:
    """The UDP port the ground station listens on for SITL ``instance``'s ``link``."""
    base, step = _PORTS[link]  # KeyError for a link that is not one of LINKS
    return base + step * instance


#: The last navigation command id (MAV_CMD_NAV_LAST): the ids up to it move the vehicle.
NAV_LAST = 95


def is_nav(command: int) -> bool:
    """A navigation command, by ArduPilot's rule (ids up to MAV_CMD_NAV_LAST, 95)."""
    return command <= NAV_LAST


#: param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces arming or disarming (ArduPilot's).
FORCE_MAGIC = 21196


@dataclass(frozen=True)
class CurrentChanged:
    """A mission's current item is now ``seq`` (MISSION_CURRENT): raised by the autopilot
    when it moves on, and by the mission server on MISSION_SET_CURRENT or ``set_current``."""

    seq: int
