"""Sensors over the truth: noise statistics, determinism, GPS under water, pressures, rates."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from firmware_sim.sensors import (
    FIX_3D,
    FIX_NONE,
    Baro,
    BaroParams,
    Compass,
    CompassParams,
    DepthParams,
    DepthSensor,
    Gps,
    GpsParams,
    Imu,
    ImuParams,
    SensorParams,
    SensorSuite,
)
from firmware_sim.sensors.atmosphere import air_pressure_pa, pressure_altitude_m
from firmware_sim.sensors.compass import tilt_compensated_heading
from firmware_sim.sensors.noise import NormalStream
from firmware_sim.sensors.truth import rotation, specific_force_body
from firmware_sim.vehicle.dynamics import evaluate
from firmware_sim.vehicle.hydrostatics import floating_equilibrium
from firmware_sim.vehicle.params import DEFAULT_PARAMS
from firmware_sim.vehicle.rotation import quat_to_rotmat
from firmware_sim.vehicle.sim import VehicleSim
from firmware_sim.vehicle.state import VEL, make_input, make_state
from world.geo import DEFAULT_HOME
from world.world import GRAVITY_M_S2, World, dry_land, open_water

G = GRAVITY_M_S2
RIVER = World()  # the default river: water from N 15 to N 55
LAND_W = dry_land().compiled()
RIVER_W = RIVER.compiled()


def _rest_truth(x: np.ndarray, w=LAND_W) -> tuple[np.ndarray, np.ndarray]:
    """ẋ and diag for a state held at rest (V̇ = 0): the 'truth' of a vehicle sitting still."""
    xdot, diag = evaluate(x, make_input(), DEFAULT_PARAMS, w)
    xdot = xdot.copy()
    xdot[VEL:VEL + 3] = 0.0
    return xdot, diag


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


# --- noise streams -----------------------------------------------------------------------

def test_normal_stream_is_block_size_independent() -> None:
    a = NormalStream(_rng(3), block=7)
    b = NormalStream(_rng(3), block=4096)
    draws_a = [v for k in (1, 5, 3, 12, 1) for v in a.take(k)]
    draws_b = [v for k in (1, 5, 3, 12, 1) for v in b.take(k)]
    assert draws_a == draws_b
    assert draws_a == _rng(3).standard_normal(22).tolist()


def test_sensors_refuse_the_global_rng() -> None:
    with pytest.raises(TypeError, match=r"seeded numpy\.random\.Generator"):
        SensorSuite(np.random)  # type: ignore[arg-type]
    with pytest.raises(TypeError):
        Imu(ImuParams(), 1)  # type: ignore[arg-type]


def test_the_global_numpy_rng_is_never_touched() -> None:
    state = np.random.get_state()[1].copy()
    suite = SensorSuite(_rng(1))
    x = make_state(position_ned=(0.0, 0.0, -5.0))
    xdot, diag = _rest_truth(x)
    for k in range(100):
        suite.sample(x, xdot, diag, LAND_W, k / 400.0)
    assert np.array_equal(np.random.get_state()[1], state)


# --- IMU ---------------------------------------------------------------------------------

def _imu_series(imu: Imu, x: np.ndarray, n: int, w=LAND_W) -> tuple[np.ndarray, np.ndarray]:
    xdot, diag = _rest_truth(x, w)
    acc, gyr = np.empty((n, 3)), np.empty((n, 3))
    for k in range(n):
        s = imu.sample(x, xdot, diag, w, k / imu.params.rate_hz)
        acc[k], gyr[k] = s.accel_m_s2, s.gyro_rad_s
    return acc, gyr


def test_imu_white_noise_matches_the_parameters() -> None:
    p = ImuParams()
    imu = Imu(p, _rng(11))
    acc, gyr = _imu_series(imu, make_state(position_ned=(0.0, 0.0, -5.0)), 20000)
    # first differences cancel the slowly walking bias: var(Δ) = 2σ²
    acc_sigma = np.std(np.diff(acc, axis=0), axis=0) / math.sqrt(2.0)
    gyr_sigma = np.std(np.diff(gyr, axis=0), axis=0) / math.sqrt(2.0)
    assert acc_sigma == pytest.approx([p.accel_sigma_m_s2] * 3, rel=0.03)
    assert gyr_sigma == pytest.approx([p.gyro_sigma_rad_s] * 3, rel=0.03)
    # 400 µg/√Hz over a 200 Hz band, 0.005 °/s/√Hz likewise
    assert p.accel_sigma_m_s2 == pytest.approx(0.0555, abs=5e-4)
    assert math.degrees(p.gyro_sigma_rad_s) == pytest.approx(0.0707, abs=5e-4)


def test_imu_turn_on_biases_are_drawn_from_the_seed_with_their_sigma() -> None:
    p = ImuParams()
    gyro = np.array([Imu(p, _rng(s)).gyro_bias_rad_s for s in range(600)])
    accel = np.array([Imu(p, _rng(s)).accel_bias_m_s2 for s in range(600)])
    assert np.std(gyro) == pytest.approx(p.gyro_bias_sigma_rad_s, rel=0.06)
    assert np.std(accel) == pytest.approx(p.accel_bias_sigma_m_s2, rel=0.06)
    assert abs(np.mean(gyro)) < 0.1 * p.gyro_bias_sigma_rad_s


def test_imu_bias_random_walk_matches_its_density() -> None:
    p = ImuParams(gyro_noise_density_rad_s_rt_hz=0.0, accel_noise_density_m_s2_rt_hz=0.0,
                  gyro_bias_walk_rad_s_rt_s=1e-3, accel_bias_walk_m_s2_rt_s=1e-2)
    imu = Imu(p, _rng(5))
    acc, gyr = _imu_series(imu, make_state(position_ned=(0.0, 0.0, -5.0)), 16000)
    window = 40  # 0.1 s
    d_acc = acc[window::window] - acc[:-window:window]
    d_gyr = gyr[window::window] - gyr[:-window:window]
    assert np.std(d_acc) == pytest.approx(1e-2 * math.sqrt(0.1), rel=0.12)
    assert np.std(d_gyr) == pytest.approx(1e-3 * math.sqrt(0.1), rel=0.12)


def test_specific_force_is_zero_in_free_fall_and_minus_g_at_rest() -> None:
    x = make_state(position_ned=(0.0, 0.0, -50.0), euler_rad=(0.3, -0.2, 1.0))
    xdot, _ = evaluate(x, make_input(), DEFAULT_PARAMS, LAND_W)
    assert specific_force_body(x, xdot, G) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    level = make_state()
    assert specific_force_body(level, np.zeros(20), G) == pytest.approx((0.0, 0.0, -G))


def test_specific_force_includes_the_transport_term() -> None:
    """R f + g equals the finite-difference derivative of the world velocity of a spinning,
    moving, thrusting vehicle (so the ω × V term is right)."""
    hover = 0.7
    x0 = make_state(position_ned=(0.0, 0.0, -50.0), euler_rad=(0.2, 0.1, 0.5),
                    velocity_body=(3.0, -1.0, 0.5), rates_body=(1.5, -2.0, 0.8),
                    rotor_speeds=(630.0,) * 4)
    sim = VehicleSim(DEFAULT_PARAMS, dry_land(), x0, rate_hz=4000.0)
    u = make_input(rotors=(hover, 0.6, hover, 0.8))
    sim.input = u
    xdot, _ = evaluate(sim.state, u, DEFAULT_PARAMS, LAND_W)
    f = np.array(specific_force_body(sim.state, xdot, G))
    r0 = quat_to_rotmat(sim.state[3:7])
    v0 = r0 @ sim.state[VEL:VEL + 3]
    sim.step(u)
    v_plus = quat_to_rotmat(sim.state[3:7]) @ sim.state[VEL:VEL + 3]
    a_fd = (v_plus - v0) / sim.dt_s
    assert r0 @ f + np.array([0.0, 0.0, G]) == pytest.approx(a_fd, abs=0.05)
    assert np.linalg.norm(a_fd) > 1.0  # the check is not vacuous


def _settle(x0: np.ndarray, world: World, seconds: float) -> VehicleSim:
    sim = VehicleSim(DEFAULT_PARAMS, world, x0)
    idle = make_input()
    for _ in range(round(seconds * 400)):
        sim.step(idle)
    return sim


@pytest.mark.parametrize("where", ["ground", "floating"])
def test_accelerometer_reads_plus_g_up_at_rest(where: str) -> None:
    if where == "ground":
        sim = _settle(make_state(position_ned=(0.0, 0.0, -DEFAULT_PARAMS.gear_height_m)),
                      dry_land(), 2.0)
    else:
        eq = floating_equilibrium(DEFAULT_PARAMS, RIVER.fluid.density_kg_m3)
        sim = _settle(make_state(position_ned=(30.0, 0.0, eq.centre_of_mass_depth_m)), RIVER,
                      3.0)
    suite = SensorSuite(_rng(2))
    acc = []
    for _ in range(400):
        sim.step(make_input())
        acc.append(suite.sample_vehicle(sim).imu.accel_m_s2)
    assert np.mean(acc, axis=0)[2] == pytest.approx(-G, abs=0.15)  # "reads +g up"
    mean = np.mean(acc, axis=0) - np.array(suite.imu.accel_bias_m_s2)
    assert mean == pytest.approx([0.0, 0.0, -G], abs=0.02)


# --- GPS ---------------------------------------------------------------------------------

def test_gps_noise_matches_the_parameters() -> None:
    p = GpsParams()
    x = make_state(position_ned=(3.0, -4.0, -10.0))
    xdot, diag = _rest_truth(x)
    antenna = (3.0, -4.0, -10.0 + p.antenna_body_m[2])
    first = []
    for seed in range(1500):
        s = Gps(p, _rng(seed)).sample(x, xdot, diag, LAND_W, 0.0)
        first.append(DEFAULT_HOME.geodetic_to_ned(s.lat_deg, s.lon_deg, s.alt_m))
    err = np.array(first) - antenna
    assert np.std(err[:, :2]) == pytest.approx(p.horizontal_axis_sigma_m, rel=0.04)
    assert np.std(err[:, 2]) == pytest.approx(p.vertical_total_sigma_m, rel=0.05)
    inside = np.mean(np.hypot(err[:, 0], err[:, 1]) < p.cep_m)
    assert inside == pytest.approx(0.5, abs=0.04)
    assert 1.5 <= p.cep_m <= 2.5

    gps = Gps(p, _rng(7))
    pos, vel = [], []
    for k in range(3000):
        s = gps.sample(x, xdot, diag, LAND_W, k / p.rate_hz)
        assert s.fix_type == FIX_3D and p.satellites_min <= s.satellites <= p.satellites_max
        pos.append(DEFAULT_HOME.geodetic_to_ned(s.lat_deg, s.lon_deg, s.alt_m))
        vel.append(s.vel_ned_m_s)
    vel = np.array(vel)
    assert np.std(vel[:, :2]) == pytest.approx(p.velocity_sigma_m_s, rel=0.05)
    assert np.std(vel[:, 2]) == pytest.approx(p.vertical_velocity_sigma_m_s, rel=0.05)
    # consecutive fixes: E[Δ²] = 2 jitter² + 2 σ² (1 − φ) for the Gauss-Markov part
    phi = math.exp(-1.0 / (p.rate_hz * p.correlation_time_s))
    expected = 2 * p.horizontal_jitter_m ** 2 + 2 * p.horizontal_sigma_m ** 2 * (1 - phi)
    d = np.diff(np.array(pos)[:, :2], axis=0)
    assert np.mean(d ** 2) == pytest.approx(expected, rel=0.08)
    assert s.h_acc_m == pytest.approx(math.sqrt(2) * p.horizontal_axis_sigma_m)


def _gps_track(depths: list[tuple[float, float]], gps: Gps, north: float = 30.0
               ) -> list[tuple[float, int, int]]:
    """(time, fix, sats) at 5 Hz for a vehicle whose centre of mass is at the given depth
    over [t_from, next t_from) spans."""
    out = []
    t = 0.0
    end = depths[-1][0]
    while t <= end + 1e-9:
        z = [d for t0, d in depths if t0 <= t + 1e-9][-1]
        x = make_state(position_ned=(north, 0.0, z))
        xdot, diag = _rest_truth(x, RIVER_W)
        s = gps.sample(x, xdot, diag, RIVER_W, t)
        out.append((t, s.fix_type, s.satellites))
        assert (s.lat_deg is None) == (s.fix_type == FIX_NONE)
        t = round(t + 0.2, 9)
    return out


def test_gps_loses_fix_under_water_and_regains_it_after_the_delay() -> None:
    p = GpsParams()
    gps = Gps(p, _rng(4))
    floating = 0.035  # antenna 4.5 cm above the water
    track = _gps_track([(0.0, floating), (2.0, 0.5), (10.0, floating), (20.0, floating)], gps)
    for t, fix, sats in track:
        if t < 2.0 - 1e-9:
            assert fix == FIX_3D and sats >= 9
        elif t < 10.0 + p.reacquire_s - 1e-9:
            assert fix == FIX_NONE and sats == 0, t
        else:
            assert fix == FIX_3D and sats >= 9, t
    # the antenna just under the surface is enough to lose the fix
    x = make_state(position_ned=(30.0, 0.0, -p.antenna_body_m[2] + 0.005))
    xdot, diag = _rest_truth(x, RIVER_W)
    assert gps.sample(x, xdot, diag, RIVER_W, 30.0).fix_type == FIX_NONE


def test_gps_keeps_its_fix_below_the_datum_on_land() -> None:
    """Under z = 0 but where there is no water (a ditch on land): the sky is still there."""
    gps = Gps(GpsParams(), _rng(4))
    track = _gps_track([(0.0, 0.5), (3.0, 0.5)], gps, north=-200.0)
    assert all(fix == FIX_3D for _, fix, _ in track)


def test_gps_reacquire_delay_is_a_parameter() -> None:
    gps = Gps(GpsParams(reacquire_s=6.0), _rng(4))
    track = _gps_track([(0.0, 0.5), (1.0, 0.035), (10.0, 0.035)], gps)
    first = next(t for t, fix, _ in track if t > 1.0 and fix == FIX_3D)
    assert first == pytest.approx(7.0)


# --- barometer and depth sensor ----------------------------------------------------------

def test_baro_altitude_noise_and_wet_port() -> None:
    p = BaroParams()
    baro = Baro(p, _rng(8))
    x = make_state(position_ned=(0.0, 0.0, -12.0))
    xdot, diag = _rest_truth(x)
    s = [baro.sample(x, xdot, diag, LAND_W, k / p.rate_hz) for k in range(5000)]
    pa = np.array([v.pressure_pa for v in s])
    assert all(v.valid for v in s)
    assert np.std(np.diff(pa)) / math.sqrt(2) == pytest.approx(p.noise_pa, rel=0.05)
    port_height = 12.0 - p.port_body_m[2]
    assert np.mean(pa) == pytest.approx(air_pressure_pa(port_height), abs=3.0)
    alt = np.array([v.altitude_m for v in s])
    assert np.mean(alt) == pytest.approx(port_height, abs=0.3)
    assert np.std(np.diff(alt)) / math.sqrt(2) == pytest.approx(0.1, abs=0.015)
    # under water: flagged invalid
    sub = make_state(position_ned=(30.0, 0.0, 1.0))
    xdot, diag = _rest_truth(sub, RIVER_W)
    wet = baro.sample(sub, xdot, diag, RIVER_W, 200.0)
    assert not wet.valid
    assert wet.pressure_pa > 101325.0 + 5000.0


def test_isa_round_trip() -> None:
    for h in (-3.0, 0.0, 10.0, 500.0):
        assert pressure_altitude_m(air_pressure_pa(h)) == pytest.approx(h, abs=1e-6)
    assert air_pressure_pa(100.0) == pytest.approx(101325.0 - 1200.0, abs=15.0)


@pytest.mark.parametrize("water", ["fresh", "sea"])
def test_depth_sensor_reads_rho_g_d(water: str) -> None:
    world = open_water(water)
    w = world.compiled()
    rho = world.fluid.density_kg_m3
    p = DepthParams(noise_pa=0.0, offset_sigma_pa=0.0)
    sensor = DepthSensor(p, _rng(1))
    for d in (0.1, 1.0, 3.7):
        x = make_state(position_ned=(0.0, 0.0, d), euler_rad=(0.0, 0.2, 0.0))
        port_depth = d + rotation(x)[6] * p.port_body_m[0]
        xdot, diag = _rest_truth(x, w)
        s = sensor.sample(x, xdot, diag, w, 0.0)
        assert s.pressure_pa == pytest.approx(101325.0 + rho * G * port_depth, abs=1e-6)
        assert s.depth_m == pytest.approx(port_depth, abs=1e-9)
    # in the air it reads the air's pressure: atmospheric
    x = make_state(position_ned=(0.0, 0.0, -1.0))
    xdot, diag = _rest_truth(x, w)
    air = sensor.sample(x, xdot, diag, w, 0.0)
    assert air.pressure_pa == pytest.approx(101325.0, abs=15.0)
    assert abs(air.depth_m) < 0.002


def test_depth_sensor_noise_is_a_few_millimetres() -> None:
    p = DepthParams()
    sensor = DepthSensor(p, _rng(9))
    x = make_state(position_ned=(30.0, 0.0, 1.5))
    xdot, diag = _rest_truth(x, RIVER_W)
    d = np.array([sensor.sample(x, xdot, diag, RIVER_W, k / p.rate_hz).depth_m
                  for k in range(4000)])
    sigma = np.std(d)
    assert sigma == pytest.approx(p.noise_pa / (RIVER.fluid.density_kg_m3 * G), rel=0.05)
    assert 0.001 < sigma < 0.005
    offsets = [DepthSensor(p, _rng(s)).offset_pa for s in range(400)]
    assert np.std(offsets) == pytest.approx(p.offset_sigma_pa, rel=0.1)
    assert np.mean(d) == pytest.approx(1.5 + sensor.offset_pa / (998.2 * G), abs=5e-4)


# --- compass -----------------------------------------------------------------------------

def test_compass_heading_noise_and_hard_iron() -> None:
    p = CompassParams()
    for yaw_deg in (0.0, 75.0, -140.0):
        x = make_state(position_ned=(0.0, 0.0, -5.0),
                       euler_rad=(0.15, -0.1, math.radians(yaw_deg)))
        xdot, diag = _rest_truth(x)
        clean = Compass(replace(p, noise_ut=0.0, hard_iron_sigma_ut=0.0), _rng(1))
        s = clean.sample(x, xdot, diag, LAND_W, 0.0)
        assert np.linalg.norm(s.field_body_ut) == pytest.approx(math.hypot(19.6, 45.0))
        heading = tilt_compensated_heading(s.field_body_ut, 0.15, -0.1)
        assert math.degrees(heading) == pytest.approx(yaw_deg, abs=1e-9)
    compass = Compass(p, _rng(3))
    x = make_state(position_ned=(0.0, 0.0, -5.0))
    xdot, diag = _rest_truth(x)
    m = np.array([compass.sample(x, xdot, diag, LAND_W, k / 50.0).field_body_ut
                  for k in range(4000)])
    assert np.std(m, axis=0) == pytest.approx([p.noise_ut] * 3, rel=0.05)
    assert np.mean(m, axis=0) - (19.6, 0.0, 45.0) == pytest.approx(compass.hard_iron_ut,
                                                                   abs=0.03)
    headings = [math.degrees(tilt_compensated_heading(tuple(v), 0.0, 0.0)) for v in m]
    assert 1.0 < np.std(headings) < 2.0  # "heading noise about 1-2°"
    irons = np.array([Compass(p, _rng(s)).hard_iron_ut for s in range(400)])
    assert np.std(irons) == pytest.approx(p.hard_iron_sigma_ut, rel=0.1)


# --- the suite ---------------------------------------------------------------------------

def _run_suite(seed: int, seconds: float = 2.0) -> list:
    sim = VehicleSim(DEFAULT_PARAMS, RIVER, make_state(position_ned=(30.0, 0.0, 0.035)))
    suite = SensorSuite(_rng(seed))
    out = []
    for _ in range(round(seconds * 400)):
        sim.step(make_input(heave=0.3))
        out.append(suite.sample_vehicle(sim))
    return out


def test_same_seed_same_samples_other_seed_different() -> None:
    a, b, c = _run_suite(21), _run_suite(21), _run_suite(22)
    assert a == b
    assert a != c
    assert a[10].imu != c[10].imu


def test_each_sensor_runs_at_its_rate() -> None:
    p = SensorParams()
    samples = _run_suite(1, seconds=4.0)
    counts = {name: sum(getattr(s, name) is not None for s in samples)
              for name in ("imu", "gps", "baro", "depth", "compass")}
    assert counts == {"imu": 1600, "gps": round(4 * p.gps.rate_hz),
                      "baro": round(4 * p.baro.rate_hz), "depth": round(4 * p.depth.rate_hz),
                      "compass": round(4 * p.compass.rate_hz)}
    gps_times = [s.time_s for s in samples if s.gps is not None]
    assert np.diff(gps_times) == pytest.approx([0.2] * (len(gps_times) - 1))


def test_schedules_start_at_the_first_call_and_re_anchor_when_behind() -> None:
    x = make_state(position_ned=(0.0, 0.0, -1.0))
    xdot, diag = _rest_truth(x)
    suite = SensorSuite(_rng(3))
    t0, period = 7.3, 1.0 / SensorParams().gps.rate_hz
    first = suite.sample(x, xdot, diag, LAND_W, t0)
    assert all(getattr(first, n) is not None for n in ("imu", "gps", "baro", "depth", "compass"))
    steps = [suite.sample(x, xdot, diag, LAND_W, t0 + k / 400.0) for k in range(1, 401)]
    gps_times = [t0] + [s.time_s for s in steps if s.gps is not None]
    assert gps_times == pytest.approx([t0 + k * period for k in range(6)])
    # Called again only after many periods: due once, then a period from that call.
    late = t0 + 10.0
    due = [suite.sample(x, xdot, diag, LAND_W, t).gps is not None
           for t in (late, late + 0.5 * period, late + period)]
    assert due == [True, False, True]


def test_suite_takes_the_world_or_its_compiled_form() -> None:
    x = make_state(position_ned=(30.0, 0.0, 0.5))
    xdot, diag = _rest_truth(x, RIVER_W)
    a = SensorSuite(_rng(6)).sample(x, xdot, diag, RIVER, 0.0)
    b = SensorSuite(_rng(6)).sample(x, xdot, diag, RIVER_W, 0.0)
    assert a == b
    assert a.gps.fix_type == FIX_NONE and not a.baro.valid
