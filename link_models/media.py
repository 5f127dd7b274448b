"""Radio media by name: the fluid presets of ``world.fluids`` plus ground."""

from __future__ import annotations

from link_models.rf import GROUND, Dielectric, dielectric_from_fluid
from world.fluids import FLUIDS, Fluid, fluid

MEDIA: dict[str, Dielectric] = {name: dielectric_from_fluid(f) for name, f in FLUIDS.items()}
MEDIA["ground"] = GROUND


class UnknownMediumError(ValueError):
    """A medium name that is neither a fluid preset nor ``ground``."""


def medium(what: str | Dielectric | Fluid) -> Dielectric:
    """The radio medium of a fluid preset name (``fresh``, ``brackish``, ``sea``, ``oil``),
    ``ground``, a ``Fluid`` or a ``Dielectric``; the error lists the names."""
    if isinstance(what, Dielectric):
        return what
    if isinstance(what, Fluid):
        return dielectric_from_fluid(what)
    try:
        return MEDIA[what]
    except (KeyError, TypeError):
        pass
    try:
        return dielectric_from_fluid(fluid(what))
    except ValueError:
        raise UnknownMediumError(f"unknown water type {what!r} (choose one of "
                                 f"{', '.join(MEDIA)})") from None
