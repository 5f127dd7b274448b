"""The estimator against the physics' truth: attitude in a tumble and a tilted hover, position in
air with GPS, and a 60 s dive with dead reckoning, drift and re-convergence on surfacing."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from firmware_sim.estimation import (
    AttitudeFilter,
    Estimate,
    Estimator,
    EstimatorParams,
    SurgeModel,
    SurgeParams,
)
from firmware_sim.estimation.kalman import Axis
from firmware_sim.sensors import SensorSuite
from firmware_sim.sensors.imu import ImuSample
from firmware_sim.sensors.suite import Samples
from firmware_sim.vehicle.dynamics import evaluate
from firmware_sim.vehicle.hydrostatics import floating_equilibrium, neutral_heave_thrust_n
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from firmware_sim.vehicle.rotation import quat_to_euler, quat_to_rotmat
from firmware_sim.vehicle.sim import VehicleSim
from firmware_sim.vehicle.state import VEL, make_input, make_state
from world.geo import DEFAULT_HOME, Home
from world.world import World, dry_land

HOVER = math.sqrt(P.mass_kg * 9.80665 / (4 * P.lift_constant)) / P.rotor_speed_max_rad_s
HOVER_RAD_S = HOVER * P.rotor_speed_max_rad_s


@dataclass
class Run:
    """A run's truth and estimates, one row per 400 Hz step."""

    t: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    euler: np.ndarray
    vel_body: np.ndarray
    est_pos: np.ndarray
    est_quat: np.ndarray
    est_euler: np.ndarray
    eph: np.ndarray
    gps_ok: np.ndarray
    dead_reckoning: np.ndarray
    estimates: list[Estimate]
    fixes: list[tuple[float, int, tuple[float, float] | None]]  # time, fix, GPS north/east
    suite: SensorSuite
    estimator: Estimator

    def at(self, t: float) -> int:
        return int(np.searchsorted(self.t, t - 1e-9))

    @property
    def herr(self) -> np.ndarray:
        return np.hypot(*(self.est_pos[:, :2] - self.pos[:, :2]).T)

    @property
    def angle_err_deg(self) -> np.ndarray:
        """The angle of the rotation from the true attitude to the estimate (°): the error
        measure that does not blow up near pitch ±90° as Euler-angle differences do."""
        dot = np.clip(np.abs(np.sum(self.quat * self.est_quat, axis=1)), 0.0, 1.0)
        return np.degrees(2.0 * np.arccos(dot))

    @property
    def att_err_deg(self) -> np.ndarray:
        d = np.degrees(self.est_euler - self.euler)
        return (d + 180.0) % 360.0 - 180.0


def fly(x0: np.ndarray, inputs: Callable[[float], np.ndarray], duration_s: float,
        world: World, seed: int = 1) -> Run:
    sim = VehicleSim(P, world, x0)
    suite = SensorSuite(np.random.default_rng(seed))
    est = Estimator(EstimatorParams.for_vehicle(P, suite.params), suite.home)
    n = round(duration_s * 400)
    rows: dict[str, list] = {k: [] for k in ("t", "pos", "q", "euler", "vb", "ep", "eq", "ee",
                                             "eph", "ok", "dr")}
    estimates, fixes = [], []
    samples = suite.sample_vehicle(sim)
    for _ in range(n):
        e = est.update(samples, sim.input, sim.dt_s)
        x = sim.state
        rows["t"].append(sim.time_s)
        rows["pos"].append(x[0:3].copy())
        rows["q"].append(x[3:7].copy())
        rows["euler"].append(quat_to_euler(x[3:7]))
        rows["vb"].append(x[VEL:VEL + 3].copy())
        rows["ep"].append(e.position_ned_m)
        rows["eq"].append(e.quaternion)
        rows["ee"].append(e.euler_rad)
        rows["eph"].append(e.eph_m)
        rows["ok"].append(e.gps_ok)
        rows["dr"].append(e.dead_reckoning)
        estimates.append(e)
        if samples.gps is not None:
            g = samples.gps
            ne = suite.home.geodetic_to_ned(g.lat_deg, g.lon_deg, g.alt_m)[:2] \
                if g.has_fix else None
            fixes.append((sim.time_s, g.fix_type, ne))
        sim.step(inputs(sim.time_s))
        samples = suite.sample_vehicle(sim)
    a = {k: np.array(v) for k, v in rows.items()}
    return Run(a["t"], a["pos"], a["q"], a["euler"], a["vb"], a["ep"], a["eq"], a["ee"],
               a["eph"], a["ok"], a["dr"], estimates, fixes, suite, est)


# --- runs (each simulated once per module) -----------------------------------------------

TUMBLE_AT = 4.0


def tumble_run(seed: int = 1) -> Run:
    """Hovering 60 m up, then a roll-and-pitch tumble from differential thrust: the vehicle
    rolls over past ±180° and falls."""
    x0 = make_state(position_ned=(0.0, 0.0, -60.0), rotor_speeds=(HOVER_RAD_S,) * 4)
    h = HOVER

    def inputs(t: float) -> np.ndarray:
        if TUMBLE_AT <= t < TUMBLE_AT + 0.6:
            return make_input(rotors=(h * 0.8, h * 1.2, h * 0.8, h * 0.8))
        if TUMBLE_AT + 0.6 <= t < TUMBLE_AT + 1.4:
            return make_input(rotors=(h * 1.2, h, h * 0.8, h))
        return make_input(rotors=(h,) * 4)
    return fly(x0, inputs, TUMBLE_AT + 3.0, dry_land(), seed)


TILT_AT = 5.0


def tilted_run(seed: int = 1) -> Run:
    """A level hover 30 m up, then a roll pulse to about 11° held with more collective: the
    vehicle accelerates sideways to its drag-limited speed (the accelerometer then measures
    thrust, not gravity)."""
    x0 = make_state(position_ned=(0.0, 0.0, -30.0), euler_rad=(0.0, 0.0, 0.3),
                    rotor_speeds=(HOVER_RAD_S,) * 4)
    h, d = HOVER, 0.05
    collective = HOVER / math.sqrt(math.cos(math.radians(11.0)))

    def inputs(t: float) -> np.ndarray:
        if t < TILT_AT:
            return make_input(rotors=(h,) * 4)
        if t < TILT_AT + 0.3:
            return make_input(rotors=(h, h * (1 - d), h, h * (1 + d)))
        if t < TILT_AT + 0.6:
            return make_input(rotors=(h, h * (1 + d), h, h * (1 - d)))
        return make_input(rotors=(collective,) * 4)
    return fly(x0, inputs, 25.0, dry_land(), seed)


CURRENT_E = 0.1  # m/s, the river flows east
DIVE_AT, SURFACE_AT = 5.0, 67.0


def dive_run(seed: int = 1) -> Run:
    """Afloat mid-river facing west; the heave motor takes it down (to about 1.7 m), it swims
    west, turns right and swims north, submerged for over a minute in a 0.1 m/s current,
    then surfaces and floats."""
    world = World(current_ned_m_s=(0.0, CURRENT_E, 0.0))
    eq = floating_equilibrium(P, world.fluid.density_kg_m3)
    x0 = make_state(position_ned=(30.0, 0.0, eq.centre_of_mass_depth_m),
                    euler_rad=(0.0, 0.0, -math.pi / 2))
    neutral = neutral_heave_thrust_n(P, world.fluid.density_kg_m3) / P.heave_thrust_max_n

    def inputs(t: float) -> np.ndarray:
        if t < DIVE_AT:
            return make_input()
        if t < DIVE_AT + 8.0:
            return make_input(heave=1.0)
        if t < 15.0 or 65.0 <= t < SURFACE_AT:
            return make_input(heave=neutral)
        if 45.0 <= t < 49.0:
            return make_input(heave=neutral, rear_left=1.0, rear_right=-1.0)
        if t < SURFACE_AT:
            return make_input(heave=neutral, rear_left=1.0, rear_right=1.0)
        return make_input(heave=-1.0 if t < SURFACE_AT + 4.0 else 0.0)
    return fly(x0, inputs, 92.0, world, seed)


@pytest.fixture(scope="module")
def tumble() -> Run:
    return tumble_run()


@pytest.fixture(scope="module")
def tilted() -> Run:
    return tilted_run()


@pytest.fixture(scope="module")
def dive() -> Run:
    return dive_run()


# --- attitude ----------------------------------------------------------------------------

def test_attitude_tracks_an_open_loop_tumble(tumble: Run) -> None:
    k = tumble.at(3.0)  # after the start-up alignment
    assert np.max(np.abs(tumble.euler[:, 0])) > math.radians(170)  # it really rolls over
    assert np.max(np.abs(tumble.euler[:, 1])) > math.radians(60)  # and pitches steeply
    assert np.max(tumble.angle_err_deg[k:]) < 2.0


def test_attitude_tracks_a_tilted_hover(tilted: Run) -> None:
    k = tilted.at(3.0)
    assert np.degrees(np.min(tilted.euler[tilted.at(TILT_AT + 1.0):, 0])) > 6.0
    err = np.abs(tilted.att_err_deg[k:])
    assert np.max(err[:, 0]) < 1.5
    assert np.max(err[:, 1]) < 1.5
    assert np.max(err[:, 2]) < 2.0
    assert np.max(tilted.angle_err_deg[k:]) < 2.0


def test_alignment_from_the_first_samples() -> None:
    f = AttitudeFilter()
    roll, pitch, yaw = 0.2, -0.3, 2.0
    q = make_state(euler_rad=(roll, pitch, yaw))[3:7]
    r = quat_to_rotmat(q)
    accel = tuple(r.T @ np.array([0.0, 0.0, -9.80665]))
    field = tuple(r.T @ np.array([19.6, 0.0, 45.0]))
    f.align(accel, field)
    assert f.aligned
    e = quat_to_euler(np.array(f.q))
    assert e == pytest.approx((roll, pitch, yaw), abs=1e-9)


def test_gyro_bias_is_estimated_at_rest() -> None:
    """Standing still for 40 s, the filter learns the gyro's turn-on bias."""
    suite = SensorSuite(np.random.default_rng(17))
    est = Estimator(home=suite.home)
    x = make_state(position_ned=(0.0, 0.0, -P.gear_height_m), euler_rad=(0.05, -0.03, 1.0))
    w = dry_land().compiled()
    xdot, diag = evaluate(x, make_input(), P, w)
    xdot[VEL:VEL + 3] = 0.0
    u = make_input()
    for k in range(16000):
        est.update(suite.sample(x, xdot, diag, w, k / 400.0), u, 1 / 400.0)
    true_bias = np.array(suite.imu.gyro_bias_rad_s)
    assert np.linalg.norm(true_bias) > math.radians(0.1)
    error = np.degrees(np.abs(np.array(est.gyro_bias_rad_s) - true_bias))
    assert np.all(error < 0.03)  # °/s


# --- position ----------------------------------------------------------------------------

def test_position_in_air_with_gps_is_within_a_few_metres(tilted: Run) -> None:
    herr = tilted.herr
    assert np.max(herr) < 5.0
    # it follows the GPS: the receiver's slowly wandering error is all that is left
    to_gps = [math.hypot(ne[0] - tilted.est_pos[tilted.at(t), 0],
                         ne[1] - tilted.est_pos[tilted.at(t), 1])
              for t, _, ne in tilted.fixes if ne is not None]
    assert np.mean(to_gps) < 1.5
    assert np.max(np.abs(tilted.est_pos[:, 2] - tilted.pos[:, 2])) < 0.3  # barometer
    assert tilted.gps_ok.all()
    assert 2.0 < np.min(tilted.eph[tilted.at(1.0):]) < 3.0  # the receiver's 1σ floor
    speed = np.linalg.norm(tilted.vel_body[-1])
    assert speed > 2.0  # it did fly off sideways


def test_dive_loses_gps_and_dead_reckons(dive: Run) -> None:
    lost = [t for t, fix, _ in dive.fixes if fix == 0]
    assert lost and DIVE_AT < lost[0] < DIVE_AT + 2.0
    k0, k1 = dive.at(lost[0]), dive.at(lost[-1])
    assert not dive.gps_ok[k0 + 1:k1].any()
    assert dive.dead_reckoning[k0 + 1:k1].all()
    assert lost[-1] - lost[0] > 60.0  # about a minute under water


def test_dive_depth_error_stays_small(dive: Run) -> None:
    under = dive.pos[:, 2] > 0.1
    assert under.sum() > 400 * 55
    derr = np.abs(dive.est_pos[under, 2] - dive.pos[under, 2])
    assert np.max(derr) < 0.05
    deepest = dive.estimates[int(np.argmax(dive.pos[:, 2]))]
    assert deepest.depth_m > 0.9
    assert deepest.altitude_m == -deepest.depth_m  # ArduSub: altitude negative under water
    assert deepest.in_water and not deepest.gps_ok


def test_dead_reckoned_error_and_uncertainty_grow_under_water(dive: Run) -> None:
    lost = [t for t, fix, _ in dive.fixes if fix == 0]
    k0, k1 = dive.at(lost[0]), dive.at(lost[-1])
    drift = (dive.est_pos[k1, :2] - dive.pos[k1, :2]) - (dive.est_pos[k0, :2] - dive.pos[k0, :2])
    # the current carries the vehicle east; speed through water cannot see it
    assert np.linalg.norm(drift) > 0.6 * CURRENT_E * (lost[-1] - lost[0])
    assert drift[1] < 0.0  # the estimate lags behind, west of the truth
    assert dive.herr[k1] > 4.0
    eph = dive.eph[k0:k1 + 1:400 * 5]
    assert np.all(np.diff(eph) > 0.0)  # every 5 s, bigger
    assert dive.eph[k1] > dive.eph[k0] + 5.0
    assert np.all(dive.herr[k0:k1] < 2.0 * dive.eph[k0:k1] + 1.0)  # honest


def test_position_re_converges_to_gps_after_surfacing(dive: Run) -> None:
    lost_end = max(t for t, fix, _ in dive.fixes if fix == 0)
    back = min(t for t, fix, _ in dive.fixes if fix == 3 and t > lost_end)
    assert back < SURFACE_AT + 10.0
    k_surface = dive.at(back)
    err_at_fix = dive.herr[k_surface - 1]
    k15 = dive.at(back + 15.0)
    assert dive.herr[k15] < 3.0
    assert dive.herr[k15] < 0.5 * err_at_fix
    assert dive.eph[k15] < 3.0
    assert dive.gps_ok[k15] and not dive.dead_reckoning[k15]


def test_surge_model_matches_the_submerged_swim(dive: Run) -> None:
    surge = SurgeParams.from_vehicle(P)
    k = dive.at(44.0)  # swimming straight since t = 15 s
    through_water = dive.vel_body[k, 0] - (
        quat_to_rotmat(make_state(euler_rad=tuple(dive.euler[k]))[3:7]).T
        @ np.array([0.0, CURRENT_E, 0.0]))[0]
    assert surge.steady_speed_m_s(2.0) == pytest.approx(through_water, rel=0.05)
    model = SurgeModel(surge)
    for _ in range(4000):
        model.step(1.0, 1.0, 1 / 400)
    assert model.speed_m_s == pytest.approx(surge.steady_speed_m_s(2.0), rel=1e-3)


# --- the API -----------------------------------------------------------------------------

def test_estimate_fields_are_consistent(dive: Run) -> None:
    e = dive.estimates[-1]
    assert isinstance(e, Estimate)
    assert e.altitude_m == -e.position_ned_m[2] and e.depth_m == e.position_ned_m[2]
    lat, lon, alt = DEFAULT_HOME.ned_to_geodetic(*e.position_ned_m)
    assert e.geodetic() == pytest.approx((lat, lon, alt))
    assert quat_to_euler(np.array(e.quaternion)) == pytest.approx(e.euler_rad, abs=1e-12)
    assert math.isclose(sum(c * c for c in e.quaternion), 1.0, rel_tol=1e-12)
    assert e.time_s == pytest.approx(dive.t[-1])
    with pytest.raises(AttributeError):
        e.depth_m = 3.0  # type: ignore[misc]


def test_estimator_waits_for_an_imu_sample_and_is_deterministic() -> None:
    est = Estimator(home=Home(10.0, 20.0, 5.0))
    first = est.update(Samples(0.0), None, 0.0025)
    assert first.position_ned_m == (0.0, 0.0, 0.0) and not first.gps_ok
    samples = [Samples(k / 400.0, imu=ImuSample(k / 400.0, (0.1, 0.0, -9.8), (0.01, 0.0, 0.0)))
               for k in range(200)]
    e1, e2 = Estimator(), Estimator()
    out1 = [e1.update(s, None, 0.0025) for s in samples]
    out2 = [e2.update(s, None, 0.0025) for s in samples]
    assert out1 == out2
    assert out1[-1].eph_m > out1[0].eph_m  # no position source: uncertainty only grows


def test_kalman_axis_propagation_composes_exactly() -> None:
    """Propagating the covariance once over T equals propagating it in n steps (what lets
    the estimator propagate it lazily)."""
    a, b = Axis(var_p=2.0, var_v=0.5, var_b=0.01), Axis(var_p=2.0, var_v=0.5, var_b=0.01)
    a.P01, b.P01 = 0.3, 0.3
    a.propagate(0.4, 0.01, 1e-4)
    for _ in range(160):
        b.propagate(0.4 / 160, 0.01, 1e-4)
    for name in ("P00", "P01", "P02", "P11", "P12", "P22"):
        assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-9)
