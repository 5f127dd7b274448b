"""The mode and medium numbers both sides of the link agree on (docs/design.md).

Aerial modes keep ArduCopter's custom_mode numbers, so existing ground stations name them;
aquatic modes use numbers ArduCopter does not use. The vehicle decides what each mode does
(``firmware_sim.autopilot.modes``); the ground station only needs the names and families.
"""

from __future__ import annotations

from enum import IntEnum

from protocols.vocabulary import MEDIUM_NAMES


class Mode(IntEnum):
    """HEARTBEAT.custom_mode values."""

    STABILIZE = 0
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17
    AQUA_MANUAL = 100
    AQUA_DEPTH_HOLD = 101
    AQUA_AUTO = 102
    AQUA_SURFACE = 103
    AQUA_GUIDED = 104


def mode_name(mode: int) -> str:
    """The mode's name, or "MODE_<n>" for a number that is not a mode."""
    try:
        return Mode(mode).name
    except ValueError:
        return f"MODE_{mode}"


def parse_mode(text: str | int) -> Mode:
    """A mode from its name (any case) or number; ValueError naming the choices otherwise."""
    if isinstance(text, int) or (isinstance(text, str) and text.strip().isdigit()):
        try:
            return Mode(int(text))
        except ValueError:
            pass
    else:
        name = text.strip().upper()
        if name in Mode.__members__:
            return Mode[name]
    choices = ", ".join(m.name for m in Mode)
    raise ValueError(f"unknown mode {text!r}; one of {choices}")


def is_aquatic(mode: int) -> bool:
    """True for the aquatic family (custom_mode 100 and up)."""
    return mode >= Mode.AQUA_MANUAL


def medium_name(medium: int | None) -> str:
    return "UNKNOWN" if medium is None else MEDIUM_NAMES.get(medium, f"MEDIUM_{medium}")
