"""Calibration of the bands, and the ranges and depths that result.

- ``2g4``: the paper's "80 m range in air": with the vehicle flying ``CAL_2G4.height_m`` over
  fresh water and the default ground antenna, the packet error rate of the reference frame
  crosses 50 % at 80 m. ``fit_2g4_system_loss_db`` solves for the one free number, the band's
  ``system_loss_db``.
- ``40m``: a design point, since the paper says only "short range": PER ≤ 1 % on the
  reference frame, both directions, at ``DESIGN_40M.depth_m`` in fresh water out to
  ``DESIGN_40M.distance_m`` horizontally. ``fit_40m_tx_power_dbm`` solves for the transmit
  power (both ends) that just meets it.

The rest (``range_at_per``, ``max_depth_at_per``) computes what follows from the numbers:
reach in air, floating, under water, in sea water.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from link_models import rf
from link_models.bands import Band
from link_models.bands import band as get_band
from link_models.budget import (
    DIRECTIONS,
    Direction,
    GroundAntenna,
    LinkGeometry,
    ebn0_db_from_power,
    link_budget,
)
from link_models.media import medium as get_medium


@dataclass(frozen=True)
class Calibration2g4:
    range_m: float = 80.0  # the paper, section 5
    per: float = 0.5
    height_m: float = 5.0  # a typical flying height; above ~1 m the range does not depend on it
    water: str = "fresh"


@dataclass(frozen=True)
class Design40m:
    depth_m: float = 4.0  # the default river's bed (world.World.water_depth_m)
    distance_m: float = 30.0  # the nearer three quarters of the default river (15-55 m north)
    per: float = 0.01
    water: str = "fresh"


CAL_2G4 = Calibration2g4()
DESIGN_40M = Design40m()


def rx_power_for_per_dbm(b: Band, per: float, frame_bytes: int, noise_dbm: float) -> float:
    """Received power at which the frame is lost with probability ``per``."""
    need = rf.ebn0_for_ber_noncoherent_bfsk(rf.ber_for_packet_error_rate(
        per, b.air_bits(frame_bytes)))
    return noise_dbm + 10.0 * math.log10(need) - 10.0 * math.log10(
        b.noise_bandwidth_hz / b.bit_rate_bps)


def _shortfall_db(b: Band, geometry: LinkGeometry, medium: rf.Dielectric, per: float,
                  ground: GroundAntenna | None, frame_bytes: int | None) -> float:
    """min over directions of (rx power − power for ``per``): > 0 means better than ``per``."""
    worst = math.inf
    nbytes = b.reference_frame_bytes if frame_bytes is None else frame_bytes
    for d in DIRECTIONS:
        bud = link_budget(b, geometry, medium, d, ground, frame_bytes=nbytes)
        worst = min(worst, bud.rx_power_dbm - rx_power_for_per_dbm(b, per, nbytes,
                                                                     bud.noise_dbm))
    return worst


def fit_2g4_system_loss_db(cal: Calibration2g4 = CAL_2G4, base: Band | None = None) -> float:
    """``system_loss_db`` that puts the 50 % PER point at ``cal.range_m``."""
    b = replace(base or get_band("2g4"), system_loss_db=0.0)
    g = LinkGeometry.at(cal.range_m, height_m=cal.height_m)
    return _shortfall_db(b, g, get_medium(cal.water), cal.per, None, None)


def fit_40m_tx_power_dbm(design: Design40m = DESIGN_40M, base: Band | None = None) -> float:
    """Transmit power (both ends) that just meets the 40 MHz design point."""
    b = get_band(base or "40m")
    b = replace(b, vehicle=replace(b.vehicle, tx_power_dbm=0.0),
                ground=replace(b.ground, tx_power_dbm=0.0))
    g = LinkGeometry.at(design.distance_m, depth_m=design.depth_m)
    return -_shortfall_db(b, g, get_medium(design.water), design.per, None, None)


def per_at(band: Band | str, geometry: LinkGeometry, water: str | rf.Dielectric = "fresh",
           direction: Direction | None = None, ground: GroundAntenna | None = None,
           frame_bytes: int | None = None) -> float:
    """PER of the reference frame (worst direction unless one is given)."""
    b = get_band(band)
    m = get_medium(water)
    dirs = DIRECTIONS if direction is None else (direction,)
    return max(link_budget(b, geometry, m, d, ground, frame_bytes=frame_bytes).per
               for d in dirs)


def _first_crossing(f: Callable[[float], float], lo: float, hi: float, steps: int = 400,
                    tol: float = 1e-4) -> float:
    """Smallest x in [lo, hi] where f(x) - which starts < 0 - reaches 0: a scan, then bisection.
    Returns ``hi`` if it never does, ``lo`` if it already has."""
    if f(lo) >= 0.0:
        return lo
    prev = lo
    for i in range(1, steps + 1):
        x = lo + (hi - lo) * i / steps
        if f(x) >= 0.0:
            a, b_ = prev, x
            while b_ - a > tol:
                mid = 0.5 * (a + b_)
                if f(mid) >= 0.0:
                    b_ = mid
                else:
                    a = mid
            return 0.5 * (a + b_)
        prev = x
    return hi


def range_at_per(band: Band | str, per: float = 0.5, *, height_m: float = 0.0,
                 depth_m: float = 0.0, water: str | rf.Dielectric = "fresh",
                 ground: GroundAntenna | None = None, direction: Direction | None = None,
                 frame_bytes: int | None = None, max_m: float = 5000.0) -> float:
    """Horizontal distance (m) at which the PER first reaches ``per``."""
    def f(x: float) -> float:
        g = LinkGeometry.at(x, depth_m=depth_m, height_m=height_m, ground=ground)
        return per_at(band, g, water, direction, ground, frame_bytes) - per
    return _first_crossing(f, 0.0, max_m)


def max_depth_at_per(band: Band | str, distance_m: float, per: float = 0.5, *,
                     water: str | rf.Dielectric = "fresh", ground: GroundAntenna | None = None,
                     direction: Direction | None = None, frame_bytes: int | None = None,
                     max_m: float = 50.0) -> float:
    """Depth (m) at which the PER first reaches ``per`` at ``distance_m`` horizontally."""
    def f(z: float) -> float:
        g = LinkGeometry.at(distance_m, depth_m=z, ground=ground) if z > 0.0 else \
            LinkGeometry((distance_m, 0.0, 0.0), submerged=True)
        return per_at(band, g, water, direction, ground, frame_bytes) - per
    return _first_crossing(f, 0.0, max_m, steps=2000, tol=1e-5)


def ebn0_margin_db(band: Band | str, geometry: LinkGeometry, water: str = "fresh",
                   direction: Direction = "down") -> float:
    """Eb/N0 (dB) of the reference frame at ``geometry``: for reports."""
    b = get_band(band)
    bud = link_budget(b, geometry, get_medium(water), direction)
    return ebn0_db_from_power(b, bud.rx_power_dbm, bud.noise_dbm)


def summary() -> dict[str, float]:
    """The headline numbers of both bands (docs/link_models.md and the tests quote them)."""
    out: dict[str, float] = {}
    out["2g4_range_per50_air_m"] = range_at_per("2g4", 0.5, height_m=CAL_2G4.height_m)
    out["2g4_range_per50_floating_m"] = range_at_per("2g4", 0.5, height_m=0.045)
    for dist in (5.0, 20.0):
        out[f"2g4_depth_per50_at_{dist:g}m_fresh_m"] = max_depth_at_per("2g4", dist, 0.5)
    out["40m_range_per50_air_m"] = range_at_per("40m", 0.5, height_m=CAL_2G4.height_m)
    for water in ("fresh", "sea"):
        for dist in (0.0, 10.0, DESIGN_40M.distance_m):
            out[f"40m_depth_per1_at_{dist:g}m_{water}_m"] = max_depth_at_per(
                "40m", dist, 0.01, water=water)
            out[f"40m_depth_per50_at_{dist:g}m_{water}_m"] = max_depth_at_per(
                "40m", dist, 0.5, water=water)
    out["40m_range_per1_at_2m_fresh_m"] = range_at_per("40m", 0.01, depth_m=2.0)
    out["40m_range_per1_at_design_depth_fresh_m"] = range_at_per(
        "40m", 0.01, depth_m=DESIGN_40M.depth_m)
    return out
