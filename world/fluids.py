"""Fluid presets: the liquids the vehicle floats, dives and talks through.

Density drives buoyancy; conductivity, temperature and (for non-polar liquids) relative
permittivity drive the radio losses in ``link_models``.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Fluid:
    """A liquid at rest. SI units; ``relative_permittivity`` None means water (Debye model)."""

    name: str
    density_kg_m3: float
    conductivity_s_m: float
    temperature_c: float
    relative_permittivity: float | None
    source: str


FLUIDS: dict[str, Fluid] = {
    f.name: f
    for f in (
        Fluid("fresh", 998.2, 0.02, 20.0, None,
              "density of pure water at 20 °C; river conductivity 0.005-0.05 S/m"),
        Fluid("brackish", 1010.0, 1.5, 18.0, None,
              "estuary water, salinity about 10 g/kg"),
        Fluid("sea", 1025.0, 4.8, 15.0, None,
              "open-ocean water, salinity 35 g/kg at 15 °C"),
        Fluid("oil", 870.0, 1e-9, 20.0, 2.2,
              "light crude oil: a low-loss dielectric (the paper's pipeline application)"),
    )
}


class UnknownFluidError(ValueError):
    """Raised for a fluid name that is not a preset."""


def fluid(name: str) -> Fluid:
    """The preset called ``name``; the error lists the presets."""
    try:
        return FLUIDS[name]
    except KeyError:
        names = ", ".join(FLUIDS)
        raise UnknownFluidError(f"unknown water type {name!r} (choose one of {names})") from None
