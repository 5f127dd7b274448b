"""Home, NED <-> WGS84 conversions and the --home parser."""

from __future__ import annotations

import math

import pytest

from world.geo import (
    DEFAULT_HOME,
    Home,
    HomeError,
    geodetic_to_ned,
    ned_exact,
    ned_to_geodetic,
    parse_home,
    radii_of_curvature,
)


def test_default_home_is_a_riverside_mid_latitude_site() -> None:
    assert 50.0 < DEFAULT_HOME.lat_deg < 53.0
    assert -2.0 < DEFAULT_HOME.lon_deg < 0.0
    assert DEFAULT_HOME.alt_m == pytest.approx(56.0)
    assert DEFAULT_HOME.heading_deg == 0.0
    assert parse_home(DEFAULT_HOME.as_string()) == DEFAULT_HOME


def test_origin_maps_to_home() -> None:
    assert DEFAULT_HOME.ned_to_geodetic(0.0, 0.0, 0.0) == pytest.approx(
        (DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m))
    assert DEFAULT_HOME.geodetic_to_ned(DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg,
                                        DEFAULT_HOME.alt_m) == pytest.approx((0, 0, 0))


def test_down_is_minus_altitude() -> None:
    _, _, alt = ned_to_geodetic(DEFAULT_HOME, 10.0, -5.0, 1.5)  # 1.5 m under water
    assert alt == pytest.approx(DEFAULT_HOME.alt_m - 1.5)


@pytest.mark.parametrize("home", [DEFAULT_HOME, Home(-35.363261, 149.165230, 584.0, 353.0),
                                  Home(0.0, 179.9999, 0.0), Home(70.0, -179.9999, 10.0)])
def test_round_trip_is_exact(home: Home) -> None:
    for n, e, d in [(0.0, 0.0, 0.0), (123.4, -567.8, 2.5), (-2000.0, 1500.0, -120.0)]:
        lat, lon, alt = ned_to_geodetic(home, n, e, d)
        assert -180.0 <= lon < 180.0
        back = geodetic_to_ned(home, lat, lon, alt)
        assert back == pytest.approx((n, e, d), abs=1e-6)


def test_one_metre_north_and_east() -> None:
    m, n = radii_of_curvature(DEFAULT_HOME.lat_deg)
    lat, lon, _ = DEFAULT_HOME.ned_to_geodetic(1.0, 1.0, 0.0)
    assert math.radians(lat - DEFAULT_HOME.lat_deg) * (m + DEFAULT_HOME.alt_m) == \
        pytest.approx(1.0)
    east_scale = (n + DEFAULT_HOME.alt_m) * math.cos(math.radians(DEFAULT_HOME.lat_deg))
    assert math.radians(lon - DEFAULT_HOME.lon_deg) * east_scale == pytest.approx(1.0)
    # one degree of latitude is about 111.2 km at 52°
    assert math.radians(1.0) * m == pytest.approx(111_270.0, rel=2e-3)


@pytest.mark.parametrize(("range_m", "horizontal_m", "vertical_m"),
                         [(100.0, 0.002, 0.001), (1000.0, 0.15, 0.09)])
def test_flat_earth_accuracy_against_exact_tangent_plane(range_m: float, horizontal_m: float,
                                                         vertical_m: float) -> None:
    worst_h = worst_v = 0.0
    for k in range(24):
        a = math.radians(15.0 * k)
        n, e = range_m * math.cos(a), range_m * math.sin(a)
        lat, lon, alt = DEFAULT_HOME.ned_to_geodetic(n, e, 0.0)
        en, ee, ed = ned_exact(DEFAULT_HOME, lat, lon, alt)
        worst_h = max(worst_h, math.hypot(en - n, ee - e))
        worst_v = max(worst_v, abs(ed))
    assert worst_h < horizontal_m
    # the tangent plane drops below the curved surface by r²/2R
    assert worst_v == pytest.approx(range_m ** 2 / (2 * 6.37e6), rel=0.05)
    assert worst_v < vertical_m


def test_parse_home_good() -> None:
    home = parse_home(" 51.5, -0.12 ,15.5, 90 ")
    assert home == Home(51.5, -0.12, 15.5, 90.0)
    assert parse_home("-35.363261,149.165230,584,353").heading_deg == 353.0
    assert parse_home("1,2,3,-90").heading_deg == 270.0
    assert parse_home("1,2,3,360").heading_deg == 0.0


@pytest.mark.parametrize(("text", "fragment"), [
    ("51.7,-1.2,56", "expected 4 comma-separated numbers LAT,LON,ALT,HDG"),
    ("51.7,-1.2,56,0,0", "got 5"),
    ("", "got 1"),
    ("abc,-1.2,56,0", "LAT (field 1 of 4): 'abc' is not a number"),
    ("51.7,,56,0", "LON (field 2 of 4) is empty"),
    ("51.7,-1.2,nan,0", "ALT (field 3 of 4): nan is not a finite number"),
    ("51.7,-1.2,56,inf", "HDG (field 4 of 4): inf is not a finite number"),
    ("91,-1.2,56,0", "latitude 91 is out of range"),
    ("89.5,-1.2,56,0", "too close to a pole"),
    ("51.7,181,56,0", "longitude 181 is out of range"),
    ("51.7,-1.2,-600,0", "altitude -600 m is out of range"),
    ("51.7,-1.2,10000,0", "altitude 10000 m is out of range"),
    ("51.7,-1.2,56,400", "heading 400 is out of range"),
])
def test_parse_home_errors_say_what_and_where(text: str, fragment: str) -> None:
    with pytest.raises(HomeError) as info:
        parse_home(text)
    assert fragment in str(info.value)
    assert "\n" not in str(info.value)
    assert isinstance(info.value, ValueError)


def test_home_constructor_validates() -> None:
    with pytest.raises(HomeError, match="home LAT: latitude -95"):
        Home(-95.0, 0.0, 0.0)
    with pytest.raises(HomeError, match="home LON: nan is not a finite number"):
        Home(0.0, float("nan"), 0.0)


def test_parse_home_rejects_non_strings() -> None:
    with pytest.raises(HomeError, match="expected a string"):
        parse_home(51.7)  # type: ignore[arg-type]
