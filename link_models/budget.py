"""Link budget along the real geometry: vehicle antenna (in air or under water) to the ground.

Coordinates are the world's: NED metres from home, z = 0 the still-water surface (z > 0 is
under water). The ground antenna stands ``height_m`` above that datum (home's slipway is at
water level). Pure functions; nothing here keeps state.

Path model (docs/link_models.md, "Link budget"):

- vehicle antenna in air: the two-ray envelope over the surface (``rf.two_ray_path_loss_db``);
- under water: the ray leaves the ground antenna, meets the surface at the point where it
  refracts toward the vehicle (the true angle of refraction in the lossy water), crosses the
  interface (Fresnel 1 − |Γ|² at that incidence, floored by the lateral-wave coupling near
  grazing), and loses 8.686·|Im kz| dB per metre of depth. Spreading is Friis over the air
  path plus the water path shortened by the water's refractive index (the paraxial image of
  the source), and the air segment keeps its two-ray envelope with the entry point on the
  surface (so Bullington's surface wave carries it).

Each end then adds its transmit power, antenna gain and noise (kT0·B·F with the outside
noise of ITU-R P.372 through the antenna's efficiency and, under water, through the water,
which itself radiates at about T0). Bits go through noncoherent BFSK; a frame is lost if any
of its air bits is wrong.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass
from typing import Any, Literal

from link_models import rf
from link_models.bands import Band
from link_models.bands import band as get_band

Direction = Literal["down", "up"]
DIRECTIONS: tuple[Direction, Direction] = ("down", "up")

RELIABLE_PER = 0.01  # the margin is quoted against the power giving 1 % PER


@dataclass(frozen=True)
class GroundAntenna:
    """The ground station's antenna: horizontal position (NED m from home) and height (m)
    above the water-surface datum."""

    north_m: float = 0.0
    east_m: float = 0.0
    height_m: float = 2.0  # a tripod or a raised handset: reasoned default

    def __post_init__(self) -> None:
        for name in ("north_m", "east_m", "height_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"ground antenna {name} must be finite")
        if self.height_m <= 0.0:
            raise ValueError(f"ground antenna height must be > 0 m, got {self.height_m!r}")


@dataclass(frozen=True)
class LinkGeometry:
    """Where the vehicle's antenna is: NED metres, and whether it is in the water.

    ``submerged`` None infers it from z > 0 (below the surface datum). True with z ≤ 0 means
    an antenna awash at the surface (depth 0, still behind the interface); False with z > 0
    (below the datum but not in water, e.g. a dry bank below datum) is treated as in air at
    height 0.
    """

    antenna_ned_m: tuple[float, float, float]
    submerged: bool | None = None

    def __post_init__(self) -> None:
        if len(self.antenna_ned_m) != 3 or not all(
                isinstance(v, (int, float)) and math.isfinite(v) for v in self.antenna_ned_m):
            raise ValueError(f"antenna position must be three finite NED metres, got "
                             f"{self.antenna_ned_m!r}")
        object.__setattr__(self, "antenna_ned_m", tuple(float(v) for v in self.antenna_ned_m))

    @property
    def in_water(self) -> bool:
        return self.antenna_ned_m[2] > 0.0 if self.submerged is None else self.submerged

    @property
    def depth_m(self) -> float:
        """Depth of the antenna below the surface (0 in air)."""
        return max(0.0, self.antenna_ned_m[2]) if self.in_water else 0.0

    @property
    def height_m(self) -> float:
        """Height of the antenna above the surface (0 under water)."""
        return 0.0 if self.in_water else max(0.0, -self.antenna_ned_m[2])

    @classmethod
    def at(cls, distance_m: float, *, depth_m: float = 0.0, height_m: float = 0.0,
           ground: GroundAntenna | None = None, bearing_deg: float = 0.0) -> LinkGeometry:
        """The antenna ``distance_m`` horizontally from the ground antenna, at a depth (under
        water) or a height (in air): for budgets and tests."""
        if depth_m > 0.0 and height_m > 0.0:
            raise ValueError("give a depth or a height, not both")
        if depth_m < 0.0 or height_m < 0.0:
            raise ValueError("depth and height must be >= 0 m")
        g = ground or GroundAntenna()
        b = math.radians(bearing_deg)
        z = depth_m if depth_m > 0.0 else -height_m
        return cls((g.north_m + distance_m * math.cos(b), g.east_m + distance_m * math.sin(b), z),
                   submerged=depth_m > 0.0)


def antenna_position_ned(position_ned_m: tuple[float, float, float] | list[float],
                         attitude_wxyz: tuple[float, float, float, float] | list[float],
                         offset_body_m: tuple[float, float, float]) -> tuple[float, float, float]:
    """World position of an antenna at ``offset_body_m`` (FRD) on a vehicle at
    ``position_ned_m`` with the body→NED unit quaternion ``attitude_wxyz``."""
    w, x, y, z = (float(v) for v in attitude_wxyz)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(n) or n == 0.0:
        raise ValueError("attitude quaternion must be finite and non-zero")
    w, x, y, z = w / n, x / n, y / n, z / n
    bx, by, bz = offset_body_m
    r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    px, py, pz = (float(v) for v in position_ned_m)
    return (px + r00 * bx + r01 * by + r02 * bz,
            py + r10 * bx + r11 * by + r12 * bz,
            pz + r20 * bx + r21 * by + r22 * bz)


@dataclass(frozen=True)
class PathLoss:
    """The reciprocal part of the budget: geometry and losses per segment (dB)."""

    horizontal_m: float
    height_m: float
    depth_m: float
    air_path_m: float
    water_path_m: float
    incidence_deg: float | None  # at the surface entry point (None in air)
    refraction_deg: float | None
    spreading_db: float  # Friis over the (equivalent) distance
    two_ray_excess_db: float  # envelope beyond free space (ground/water reflection)
    interface_db: float
    water_db: float
    water_transmissivity: float  # 10^(−(interface+water)/10), for the noise seen under water

    @property
    def total_db(self) -> float:
        return self.spreading_db + self.two_ray_excess_db + self.interface_db + self.water_db


def _surface_entry(freq_hz: float, eps: complex, horizontal_m: float, ground_height_m: float,
                   depth_m: float) -> tuple[float, float, float]:
    """Where the refracted ray meets the surface: (horizontal distance from the ground antenna
    to the entry point, incidence angle, refraction angle), by fixed-point iteration on
    x = ρ − d tan ψ(atan(x/H)): a contraction, since the refracted ray is steep (tan ψ small)."""
    k0 = rf.wavenumber_free_space(freq_hz)
    k2 = k0 * k0 * eps
    x = horizontal_m
    theta = psi = 0.0
    for _ in range(8):
        theta = math.atan2(x, ground_height_m)
        kx = k0 * math.sin(theta)
        kz = cmath.sqrt(k2 - kx * kx)
        psi = math.atan2(kx, abs(kz.real))
        x_new = max(0.0, horizontal_m - depth_m * math.tan(psi))
        if abs(x_new - x) < 1e-6:
            x = x_new
            break
        x = x_new
    theta = math.atan2(x, ground_height_m)
    return x, theta, psi


def path_loss(band: Band | str, geometry: LinkGeometry, medium: rf.Dielectric,
              ground: GroundAntenna | None = None, surface: rf.Dielectric | None = None,
              two_ray: rf.TwoRayModel = "envelope", roughness_m: float = 0.0) -> PathLoss:
    """Segments of the path between the ground antenna and the vehicle antenna.

    ``medium`` is the water the vehicle is in (or would be); ``surface`` the reflecting
    surface under the air path (default the same water: the river between them).
    """
    b = get_band(band)
    g = ground or GroundAntenna()
    surf = surface or medium
    f = b.frequency_hz
    n_, e_, _ = geometry.antenna_ned_m
    rho = math.hypot(n_ - g.north_m, e_ - g.east_m)
    eps_surface = surf.permittivity(f)
    if not geometry.in_water:
        h = geometry.height_m
        direct = math.hypot(rho, g.height_m - h)
        spreading = rf.free_space_path_loss_db(f, max(direct, 1e-3))
        two = rf.two_ray_path_loss_db(f, rho, g.height_m, h, eps_surface, b.polarization,
                                      two_ray, roughness_m) if direct >= 1e-3 else spreading
        return PathLoss(rho, h, 0.0, direct, 0.0, None, None, spreading,
                        max(0.0, two - spreading) if two_ray == "envelope" else two - spreading,
                        0.0, 0.0, 1.0)
    d = geometry.depth_m
    eps = medium.permittivity(f)
    x, theta, psi = _surface_entry(f, eps, rho, g.height_m, d)
    air = math.hypot(x, g.height_m)
    water = d / math.cos(psi)
    # Effective index of the ray geometry (Snell with the true refraction angle).
    kz = rf.transmitted_kz(f, eps, theta)
    k0 = rf.wavenumber_free_space(f)
    n_eff = abs(kz.real) / k0 / math.cos(psi)
    two = rf.two_ray_path_loss_db(f, x, g.height_m, 0.0, eps_surface, b.polarization, two_ray,
                                  roughness_m)
    excess = two - rf.free_space_path_loss_db(f, air)
    if two_ray == "envelope":
        excess = max(0.0, excess)
    # Ray optics: the ray tube from a point source through a flat interface has the cross
    # section ρ·(dρ/dθ)·cos ψ per unit sinθ dθ dφ (ρ the horizontal reach at the antenna's
    # depth), so the spreading is Friis over r_eq = √((ρ/sinθ)(dρ/dθ) cos ψ): at normal
    # incidence H + d/n (the paraxial image), and at a slant it carries the cos θ/cos ψ by
    # which the beam's footprint on the surface widens.
    h = g.height_m
    cos_t, cos_p = math.cos(theta), math.cos(psi)
    rho_over_sin = h / cos_t + d / (n_eff * cos_p)
    drho_dtheta = h / cos_t**2 + d * cos_t / (n_eff * cos_p**3)
    r_eq = math.sqrt(rho_over_sin * drho_dtheta * cos_p)
    ray_spreading = rf.free_space_path_loss_db(f, r_eq)
    t_fresnel = rf.fresnel_transmission(f, eps, theta, b.polarization)
    ray_interface = math.inf if t_fresnel <= 0.0 else -10.0 * math.log10(t_fresnel)
    # Near grazing the lateral wave takes over: the field along the surface leaks straight
    # down with the fraction Re(1/√ε) of its power density (rf.lateral_wave_transmission).
    lateral_spreading = rf.free_space_path_loss_db(f, air + water / n_eff)
    lateral_interface = -10.0 * math.log10(rf.lateral_wave_transmission(eps))
    if ray_spreading + ray_interface <= lateral_spreading + lateral_interface:
        spreading, interface = ray_spreading, ray_interface
    else:
        spreading, interface = lateral_spreading, lateral_interface
    water_db = rf.NP_TO_DB * abs(kz.imag) * d
    tau = 10.0 ** (-(interface + water_db) / 10.0)
    return PathLoss(rho, 0.0, d, air, water, math.degrees(theta), math.degrees(psi), spreading,
                    excess, interface, water_db, tau)


@dataclass(frozen=True)
class Budget:
    """One direction's budget, line by line. Powers dBm, gains and losses dB."""

    band: str
    direction: Direction
    frame_bytes: int
    air_bits: int
    tx_power_dbm: float
    tx_antenna_gain_dbi: float
    path: PathLoss
    system_loss_db: float
    extra_loss_db: float
    rx_antenna_gain_dbi: float
    rx_power_dbm: float
    noise_figure_db: float  # system noise figure of the receiving end, outside noise included
    noise_dbm: float
    snr_db: float
    ebn0_db: float
    ber: float
    per: float
    sensitivity_dbm: float  # power giving RELIABLE_PER on this frame
    margin_db: float  # rx power over that sensitivity

    @property
    def rssi_dbm(self) -> float:
        """What an RSSI detector reads: signal plus noise in the channel."""
        return 10.0 * math.log10(10.0 ** (self.rx_power_dbm / 10.0)
                                 + 10.0 ** (self.noise_dbm / 10.0))

    def lines(self) -> list[tuple[str, float, str]]:
        """(label, value, unit) rows for printing."""
        p = self.path
        rows: list[tuple[str, float, str]] = [
            ("transmit power", self.tx_power_dbm, "dBm"),
            ("transmit antenna gain", self.tx_antenna_gain_dbi, "dBi"),
            ("EIRP", self.tx_power_dbm + self.tx_antenna_gain_dbi, "dBm"),
            ("horizontal distance", p.horizontal_m, "m"),
        ]
        if p.depth_m > 0.0 or p.incidence_deg is not None:
            rows += [("depth", p.depth_m, "m"),
                     ("air path to the surface entry point", p.air_path_m, "m"),
                     ("incidence at the surface", p.incidence_deg or 0.0, "deg"),
                     ("refraction angle in the water", p.refraction_deg or 0.0, "deg"),
                     ("water path", p.water_path_m, "m")]
        else:
            rows += [("vehicle antenna height", p.height_m, "m"),
                     ("slant distance", p.air_path_m, "m")]
        rows += [
            ("spreading loss (Friis)", p.spreading_db, "dB"),
            ("two-ray excess over the surface", p.two_ray_excess_db, "dB"),
            ("interface loss (air to water)", p.interface_db, "dB"),
            ("water attenuation", p.water_db, "dB"),
            ("system losses", self.system_loss_db, "dB"),
        ]
        if self.extra_loss_db:
            rows.append(("injected extra loss", self.extra_loss_db, "dB"))
        rows += [
            ("receive antenna gain", self.rx_antenna_gain_dbi, "dBi"),
            ("received power", self.rx_power_dbm, "dBm"),
            ("system noise figure", self.noise_figure_db, "dB"),
            ("noise floor", self.noise_dbm, "dBm"),
            ("SNR", self.snr_db, "dB"),
            ("Eb/N0", self.ebn0_db, "dB"),
            ("bit error rate", self.ber, ""),
            ("frame on the air", float(self.air_bits), "bits"),
            ("packet error rate", self.per, ""),
            (f"sensitivity (PER {RELIABLE_PER:.0%})", self.sensitivity_dbm, "dBm"),
            ("margin", self.margin_db, "dB"),
        ]
        return rows

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        p = self.path
        return {
            "band": self.band, "direction": self.direction, "frame_bytes": self.frame_bytes,
            "air_bits": self.air_bits, "tx_power_dbm": self.tx_power_dbm,
            "tx_antenna_gain_dbi": self.tx_antenna_gain_dbi,
            "rx_antenna_gain_dbi": self.rx_antenna_gain_dbi,
            "horizontal_m": p.horizontal_m, "height_m": p.height_m, "depth_m": p.depth_m,
            "incidence_deg": p.incidence_deg, "refraction_deg": p.refraction_deg,
            "spreading_db": p.spreading_db, "two_ray_excess_db": p.two_ray_excess_db,
            "interface_db": p.interface_db, "water_db": p.water_db,
            "path_loss_db": p.total_db, "system_loss_db": self.system_loss_db,
            "extra_loss_db": self.extra_loss_db, "rx_power_dbm": self.rx_power_dbm,
            "rssi_dbm": self.rssi_dbm, "noise_figure_db": self.noise_figure_db,
            "noise_dbm": self.noise_dbm, "snr_db": self.snr_db, "ebn0_db": self.ebn0_db,
            "ber": self.ber, "per": self.per, "sensitivity_dbm": self.sensitivity_dbm,
            "margin_db": self.margin_db,
        }


def system_noise_figure_db(band: Band | str, side: str, water_transmissivity: float = 1.0
                           ) -> float:
    """Noise figure of one end with the outside noise it picks up, F_sys = T_sys/T0.

    T_ant/T0 = τ·Fa + (1 − τ), where τ is the water's transmissivity for an antenna under
    water (the water itself radiates at about T0); then T_sys/T0 = η·T_ant/T0 + (1 − η) +
    (F − 1) for radiation efficiency η (the lossy antenna also radiates at T0).
    """
    b = get_band(band)
    end = b.end(side)
    fa = 10.0 ** (b.external_noise_figure_db / 10.0)
    t_ant = water_transmissivity * fa + (1.0 - water_transmissivity)
    eta = 10.0 ** (end.antenna_efficiency_db / 10.0)
    f_rx = 10.0 ** (end.noise_figure_db / 10.0)
    return 10.0 * math.log10(eta * t_ant + (1.0 - eta) + (f_rx - 1.0))


def ebn0_db_from_power(band: Band, rx_power_dbm: float, noise_dbm: float) -> float:
    return rx_power_dbm - noise_dbm + 10.0 * math.log10(band.noise_bandwidth_hz
                                                          / band.bit_rate_bps)


def link_budget(band: Band | str, geometry: LinkGeometry, medium: rf.Dielectric,
                direction: Direction = "down", ground: GroundAntenna | None = None, *,
                frame_bytes: int | None = None, extra_loss_db: float = 0.0,
                surface: rf.Dielectric | None = None, two_ray: rf.TwoRayModel = "envelope",
                roughness_m: float = 0.0, path: PathLoss | None = None) -> Budget:
    """The budget of one direction: ``down`` is vehicle → ground, ``up`` ground → vehicle.

    ``frame_bytes`` is the datagram (a MAVLink frame) length; default the band's reference
    frame. Pass a ``path`` already computed to skip the geometry.
    """
    b = get_band(band)
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be 'down' or 'up', got {direction!r}")
    nbytes = b.reference_frame_bytes if frame_bytes is None else int(frame_bytes)
    if nbytes <= 0:
        raise ValueError(f"frame length must be > 0 bytes, got {frame_bytes!r}")
    if not math.isfinite(extra_loss_db):
        raise ValueError("extra loss must be finite")
    p = path or path_loss(b, geometry, medium, ground, surface, two_ray, roughness_m)
    tx, rx = (b.vehicle, b.ground) if direction == "down" else (b.ground, b.vehicle)
    rx_side = "ground" if direction == "down" else "vehicle"
    tau = p.water_transmissivity if rx_side == "vehicle" else 1.0
    nf = system_noise_figure_db(b, rx_side, tau)
    noise = rf.thermal_noise_dbm(b.noise_bandwidth_hz, nf)
    prx = (tx.tx_power_dbm + tx.antenna_gain_dbi + rx.antenna_gain_dbi - p.total_db
           - b.system_loss_db - extra_loss_db)
    ebn0_db = ebn0_db_from_power(b, prx, noise)
    ber = rf.ber_noncoherent_bfsk(10.0 ** (ebn0_db / 10.0))
    bits = b.air_bits(nbytes)
    per = rf.packet_error_rate(ber, bits)
    need = rf.ebn0_for_ber_noncoherent_bfsk(rf.ber_for_packet_error_rate(RELIABLE_PER, bits))
    sens = noise + 10.0 * math.log10(need) - 10.0 * math.log10(b.noise_bandwidth_hz
                                                               / b.bit_rate_bps)
    return Budget(b.name, direction, nbytes, bits, tx.tx_power_dbm, tx.antenna_gain_dbi, p,
                  b.system_loss_db, extra_loss_db, rx.antenna_gain_dbi, prx, nf, noise,
                  prx - noise, ebn0_db, ber, per, sens, prx - sens)
