"""Home and the conversions between the local NED frame and WGS84 latitude, longitude, altitude.

The world frame is NED with its origin at home's horizontal position and z = 0 at home's
altitude (the water surface: home sits on a slipway at water level). The conversion is a local
flat earth: north and east scale with WGS84's meridian (M) and prime-vertical (N) radii of
curvature at home's latitude and altitude; down is minus the altitude difference. This is what
ArduPilot's ``Location`` offsets and PX4's ``map_projection`` (at short range) do.

Accuracy, against the exact tangent plane through ECEF (``ned_exact``, checked in
tests/test_geo.py): the two conversions here are exact inverses of each other (round trip to
1e-9 m); their horizontal error against the exact geodesy grows with the square of the range:
1.1 mm at 100 m, 0.11 m at 1 km, 0.46 m at 2 km (at 52° latitude); and "down" is measured
along home's plumb line with the earth's curvature ignored, so it differs from the tangent
plane's z by r²/(2R): 0.8 mm at 100 m, 8 cm at 1 km. The simulated world is a few hundred
metres across.

``parse_home`` reads the ``--home LAT,LON,ALT,HDG`` string (degrees, degrees, metres AMSL,
degrees from north) and refuses bad input with a ``HomeError`` that says which field is wrong
and why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

# WGS84
WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)

LAT_LIMIT_DEG = 89.0  # beyond this the east scale (cos lat) makes the flat earth meaningless
ALT_MIN_M = -500.0  # the Dead Sea shore is at -430 m
ALT_MAX_M = 9000.0
FIELDS = ("LAT", "LON", "ALT", "HDG")
TWO_PI = 2.0 * math.pi


def wrap_pi(angle: float) -> float:
    """Angle in (-π, π]: a heading difference, for the autopilot and the plan estimate."""
    a = math.fmod(angle + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


class HomeError(ValueError):
    """A home position that cannot be used; the message says which field and why."""


def radii_of_curvature(lat_deg: float) -> tuple[float, float]:
    """WGS84 meridian radius M and prime-vertical radius N (m) at ``lat_deg``."""
    s = math.sin(math.radians(lat_deg))
    w2 = 1.0 - WGS84_E2 * s * s
    n = WGS84_A_M / math.sqrt(w2)
    m = WGS84_A_M * (1.0 - WGS84_E2) / (w2 * math.sqrt(w2))
    return m, n


def _wrap_lon_deg(lon: float) -> float:
    """Longitude in [-180, 180)."""
    return (lon + 180.0) % 360.0 - 180.0


@dataclass(frozen=True)
class Home:
    """Home: WGS84 latitude and longitude (deg), altitude AMSL (m) of the NED origin (the water
    surface), and the heading (deg from true north, clockwise) the vehicle starts facing."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    heading_deg: float = 0.0
    _north_m_per_rad: float = field(init=False, repr=False, compare=False, default=0.0)
    _east_m_per_rad: float = field(init=False, repr=False, compare=False, default=0.0)

    def __post_init__(self) -> None:
        values = (self.lat_deg, self.lon_deg, self.alt_m, self.heading_deg)
        for name, value in zip(FIELDS, values, strict=True):
            _check_field(name, float(value), where=f"home {name}")
        m, n = radii_of_curvature(self.lat_deg)
        object.__setattr__(self, "heading_deg", float(self.heading_deg) % 360.0)
        object.__setattr__(self, "_north_m_per_rad", m + self.alt_m)
        object.__setattr__(self, "_east_m_per_rad",
                           (n + self.alt_m) * math.cos(math.radians(self.lat_deg)))

    @property
    def heading_rad(self) -> float:
        return math.radians(self.heading_deg)

    def ned_to_geodetic(self, north_m: float, east_m: float, down_m: float
                        ) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt m AMSL) of a NED point (m from home, z = 0 at home's alt)."""
        lat = self.lat_deg + math.degrees(north_m / self._north_m_per_rad)
        lon = _wrap_lon_deg(self.lon_deg + math.degrees(east_m / self._east_m_per_rad))
        return lat, lon, self.alt_m - down_m

    def geodetic_to_ned(self, lat_deg: float, lon_deg: float, alt_m: float
                        ) -> tuple[float, float, float]:
        """(north, east, down) m from home of a WGS84 point; the inverse of ned_to_geodetic."""
        north = math.radians(lat_deg - self.lat_deg) * self._north_m_per_rad
        east = math.radians(_wrap_lon_deg(lon_deg - self.lon_deg)) * self._east_m_per_rad
        return north, east, self.alt_m - alt_m

    def as_string(self) -> str:
        """The ``--home`` form of this home."""
        return f"{self.lat_deg:.7f},{self.lon_deg:.7f},{self.alt_m:g},{self.heading_deg:g}"


def _check_field(name: str, value: float, where: str) -> None:
    if math.isnan(value) or math.isinf(value):
        raise HomeError(f"{where}: {value} is not a finite number")
    if name == "LAT":
        if not -90.0 <= value <= 90.0:
            raise HomeError(f"{where}: latitude {value:g} is out of range (must be within "
                            "-90..90 degrees)")
        if abs(value) > LAT_LIMIT_DEG:
            raise HomeError(f"{where}: latitude {value:g} is too close to a pole for the local "
                            f"flat-earth frame (must be within -{LAT_LIMIT_DEG:g}.."
                            f"{LAT_LIMIT_DEG:g} degrees)")
    elif name == "LON":
        if not -180.0 <= value <= 180.0:
            raise HomeError(f"{where}: longitude {value:g} is out of range (must be within "
                            "-180..180 degrees)")
    elif name == "ALT":
        if not ALT_MIN_M <= value <= ALT_MAX_M:
            raise HomeError(f"{where}: altitude {value:g} m is out of range (must be within "
                            f"{ALT_MIN_M:g}..{ALT_MAX_M:g} m above mean sea level)")
    elif name == "HDG" and not -360.0 <= value <= 360.0:
        raise HomeError(f"{where}: heading {value:g} is out of range (must be within "
                        "-360..360 degrees from north)")


# Default home: Oxford, on the south bank of the Thames (the Isis) just upstream of Folly
# Bridge. Why there: it has the default world's layout (a river a few tens of metres wide
# flowing east past a bank at water level, with a road bridge crossing it north-south just
# downstream, the paper's bridge-inspection application), it is a mid-latitude northern site
# where the magnetic declination is close to 0° (the compass model assumes 0), and the river
# surface is about 56 m above sea level. Heading 0: the vehicle starts facing north, across
# the river. Coordinates are approximate; it is only a default (`--home` overrides it).
DEFAULT_HOME = Home(lat_deg=51.7463, lon_deg=-1.2585, alt_m=56.0, heading_deg=0.0)


def parse_home(text: str) -> Home:
    """A Home from ``LAT,LON,ALT,HDG`` (deg, deg, m AMSL, deg); HomeError says what is wrong."""
    if not isinstance(text, str):
        raise HomeError(f"--home: expected a string LAT,LON,ALT,HDG, got {type(text).__name__}")
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != len(FIELDS):
        raise HomeError(f"--home {text!r}: expected 4 comma-separated numbers LAT,LON,ALT,HDG "
                        f"(for example {DEFAULT_HOME.as_string()}), got {len(parts)}")
    values: list[float] = []
    for i, (name, part) in enumerate(zip(FIELDS, parts, strict=True), start=1):
        where = f"--home {text!r}: {name} (field {i} of 4)"
        if not part:
            raise HomeError(f"{where} is empty")
        try:
            value = float(part)
        except ValueError:
            raise HomeError(f"{where}: {part!r} is not a number") from None
        _check_field(name, value, where)
        values.append(value)
    return Home(*values)


def ned_to_geodetic(home: Home, north_m: float, east_m: float, down_m: float
                    ) -> tuple[float, float, float]:
    """(lat deg, lon deg, alt m AMSL) of a NED point relative to ``home``."""
    return home.ned_to_geodetic(north_m, east_m, down_m)


def geodetic_to_ned(home: Home, lat_deg: float, lon_deg: float, alt_m: float
                    ) -> tuple[float, float, float]:
    """(north, east, down) m relative to ``home`` of a WGS84 point."""
    return home.geodetic_to_ned(lat_deg, lon_deg, alt_m)


# --- exact geodesy, the yardstick for the flat earth above -------------------------------

def geodetic_to_ecef(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """Earth-centred, earth-fixed coordinates (m) of a WGS84 point."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    _, n = radii_of_curvature(lat_deg)
    c = (n + alt_m) * math.cos(lat)
    return c * math.cos(lon), c * math.sin(lon), (n * (1.0 - WGS84_E2) + alt_m) * math.sin(lat)


def ned_exact(home: Home, lat_deg: float, lon_deg: float, alt_m: float
              ) -> tuple[float, float, float]:
    """NED coordinates of a WGS84 point in the exact tangent plane at home (via ECEF)."""
    x0, y0, z0 = geodetic_to_ecef(home.lat_deg, home.lon_deg, home.alt_m)
    x, y, z = geodetic_to_ecef(lat_deg, lon_deg, alt_m)
    dx, dy, dz = x - x0, y - y0, z - z0
    lat, lon = math.radians(home.lat_deg), math.radians(home.lon_deg)
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    north = -sl * co * dx - sl * so * dy + cl * dz
    east = -so * dx + co * dy
    down = -cl * co * dx - cl * so * dy - sl * dz
    return north, east, down
