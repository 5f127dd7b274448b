"""The IMU and the estimator as kernels over arrays (``firmware_sim.fastloop.estimation``)
equal, bit for bit, the pure-Python implementation they replaced (``reference_estimation``):

- closed-loop flights (``ClosedLoop``: the autopilot flying on the estimate) in air, afloat,
  and under water with the GPS lost (dead reckoning, the surge model) and back, recorded
  step by step and replayed into the reference estimator: every estimate equal;
- the IMU against the reference IMU over the recorded truth, and the sensor suite with it;
- the kernels' composition as the fused runner calls them (a compiled loop of
  ``imu_sample``, ``estimator_predict``, ``estimator_finish`` over many steps) equal to
  ``Imu.sample`` and ``Estimator.update``;
- the standalone filters (``AttitudeFilter``, ``Axis``, ``SurgeModel``) equal to theirs;
- the kernels run from the AOT build without numba.

"Equal" is ``==`` on floats: the kernels do today's arithmetic in today's order (numba
without fastmath is IEEE like CPython, its math functions the same libm), so there is no
tolerance to justify.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from firmware_sim.autopilot.closed_loop import ClosedLoop
from firmware_sim.autopilot.modes import Mode
from firmware_sim.estimation import AttitudeFilter, Axis, Estimate, Estimator, SurgeModel
from firmware_sim.estimation.surge import SurgeParams
from firmware_sim.fastloop import estimation as fe
from firmware_sim.sensors.imu import Imu, ImuParams, ImuSample
from firmware_sim.sensors.suite import Samples, SensorSuite
from firmware_sim.vehicle import kernels
from firmware_sim.vehicle.hydrostatics import floating_equilibrium
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from firmware_sim.vehicle.sim import standing_state
from firmware_sim.vehicle.state import make_input, make_state
from protocols.vocabulary import Medium
from tests.reference_estimation import (
    RefAttitudeFilter,
    RefAxis,
    RefEstimator,
    RefImu,
    RefSurgeModel,
)
from world.geo import DEFAULT_HOME
from world.world import World

pytestmark = pytest.mark.timeout(900)

FLOAT_Z = floating_equilibrium(P, 1000.0).centre_of_mass_depth_m


# The fields the reference estimator has: the innovation test ratios and the origin flag the
# estimator failsafe reads came later (tests/test_autopilot_ekf_failsafe.py checks them).
COMPARED = tuple(f for f in Estimate._fields
                 if f not in ("position_ratio", "velocity_ratio", "has_origin"))


@dataclass
class Flight:
    """One closed-loop flight: what the estimator was given and gave at every step, and the
    truth the sensors sampled."""

    initial_position: tuple[float, float, float]
    seed: int
    loop: ClosedLoop
    samples: list[Samples] = field(default_factory=list)
    inputs: list[np.ndarray] = field(default_factory=list)  # u held over each step
    estimates: list[Estimate] = field(default_factory=list)
    truth: list[tuple[np.ndarray, np.ndarray, np.ndarray, float]] = field(default_factory=list)

    @property
    def steps(self) -> list[tuple[Samples, np.ndarray, float]]:
        """(samples, u, dt) of each step, as ``Estimator.update`` takes them."""
        dt = self.loop.sim.dt_s
        return [(s, u, dt) for s, u in zip(self.samples, self.inputs, strict=False)]

    def each(self, loop: ClosedLoop) -> None:
        """After each step: its estimate; the truth and the input of the next step."""
        sim = loop.sim
        assert loop.estimate is not None
        self.estimates.append(loop.estimate)
        self.truth.append((sim.state.copy(), sim.xdot.copy(), sim.diag.copy(), sim.time_s))
        self.inputs.append(loop.u.copy())


class RecordingEstimator(Estimator):
    """The estimator, keeping each step's samples (the IMU's as ``imu_sample`` wrote it into
    ``imu``: the closed loop samples it in compiled code)."""

    flight: Flight

    def begin_step(self, samples: Samples) -> bool:
        t = samples.time_s
        if samples.imu is None and self.imu[fe.IMU_TIME] == t:
            o = self.imu.tolist()
            samples = samples._replace(imu=ImuSample(t, (o[0], o[1], o[2]),
                                                     (o[3], o[4], o[5])))
        self.flight.samples.append(samples)
        return super().begin_step(samples)


def _start(position: tuple[float, float, float] | None, seed: int) -> tuple[ClosedLoop, Flight]:
    if position is None:
        x0 = standing_state(P, World())
        position = (float(x0[0]), float(x0[1]), float(x0[2]))
    loop = ClosedLoop.start(position_ned=position, seed=seed)
    flight = Flight(position, seed, loop)
    est = RecordingEstimator(loop.estimator.params, loop.estimator.home,
                             initial_position_ned_m=position)
    est.flight = flight
    loop.estimator = est
    sim = loop.sim
    flight.truth.append((sim.state.copy(), sim.xdot.copy(), sim.diag.copy(), sim.time_s))
    flight.inputs.append(loop.u.copy())
    return loop, flight


def _estimate(loop: ClosedLoop) -> Estimate:
    assert loop.estimate is not None
    return loop.estimate


def _ok(outcome: Any) -> None:
    assert outcome.result == 0, outcome.reason  # MAV_RESULT_ACCEPTED


def air_flight() -> Flight:
    """From the slipway: a takeoff to 4 m, a hop 6 m east, a hold."""
    loop, flight = _start(None, seed=3)
    each = flight.each
    ap = loop.ap
    loop.run(2.5, each)
    _ok(ap.set_mode(Mode.GUIDED, loop.now))
    _ok(ap.arm(loop.now))
    _ok(ap.takeoff(4.0, loop.now))
    loop.run_until(lambda: ap.air.takeoff_done, 15.0, each)
    n, e, _ = _estimate(loop).position_ned_m
    lat, lon, _ = DEFAULT_HOME.ned_to_geodetic(n, e + 6.0, 0.0)
    _ok(ap.reposition(lat, lon, 4.0, loop.now))
    loop.run(6.0, each)
    assert ap.medium == Medium.AIR and loop.truth_altitude > 3.0
    return flight


def water_flight() -> Flight:
    """Afloat mid-river, then a dive to 1 m (the GPS lost), a swim north at depth, and back
    up to the surface (the GPS back)."""
    loop, flight = _start((20.0, 0.0, FLOAT_Z), seed=5)
    each = flight.each
    ap = loop.ap
    loop.run(3.0, each)  # afloat: depth and barometer offset learning
    _ok(ap.set_mode(Mode.AQUA_GUIDED, loop.now))
    _ok(ap.arm(loop.now))
    _ok(ap.reposition(math.nan, math.nan, -1.0, loop.now))
    loop.run_until(lambda: ap.medium == Medium.SUBMERGED and _estimate(loop).depth_m > 0.8,
                   20.0, each)
    loop.run(2.0, each)
    assert _estimate(loop).dead_reckoning and not _estimate(loop).gps_ok
    lat, lon, _ = DEFAULT_HOME.ned_to_geodetic(26.0, 0.0, 0.0)
    _ok(ap.reposition(lat, lon, -1.0, loop.now))
    loop.run(8.0, each)
    assert _estimate(loop).dead_reckoning
    _ok(ap.set_mode(Mode.AQUA_SURFACE, loop.now))
    loop.run_until(lambda: _estimate(loop).gps_ok, 30.0, each)
    loop.run(2.0, each)
    return flight


@pytest.fixture(scope="module")
def air() -> Flight:
    return air_flight()


@pytest.fixture(scope="module")
def water() -> Flight:
    return water_flight()


def _replay(flight: Flight, est: Any) -> list[Estimate]:
    return [est.update(s, u, dt) for s, u, dt in flight.steps]


def _assert_same(a: list[Estimate], b: list[Estimate]) -> None:
    assert len(a) == len(b)
    for k, (x, y) in enumerate(zip(a, b, strict=True)):
        diff = {f: (getattr(x, f), getattr(y, f)) for f in COMPARED
                if getattr(x, f) != getattr(y, f)}
        if diff:  # the first difference, field by field
            raise AssertionError(f"step {k}: {diff}")


# --- the estimator ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["air", "water"])
def test_closed_loop_estimates_equal_the_reference(name: str, request: pytest.FixtureRequest
                                                   ) -> None:
    """The closed loop's estimator (the kernels and the Python pieces, as the loop calls
    them) and ``Estimator.update`` on the recorded samples both give the reference's
    estimates."""
    flight: Flight = request.getfixturevalue(name)
    est = flight.loop.estimator
    assert len(flight.estimates) == len(flight.samples) > 400 * 10
    ref = RefEstimator(est.params, est.home, initial_position_ned_m=flight.initial_position)
    want = _replay(flight, ref)
    _assert_same(flight.estimates, want)
    again = Estimator(est.params, est.home, initial_position_ned_m=flight.initial_position)
    _assert_same(_replay(flight, again), want)
    # and the state behind the estimates (what no Estimate field shows)
    assert est.gyro_bias_rad_s == ref.gyro_bias_rad_s
    assert est.accel_bias_world_m_s2 == ref.accel_bias_world_m_s2
    for a, b in zip(est.axes, ref.axes, strict=True):
        for f in ("p", "v", "b", "P00", "P01", "P02", "P11", "P12", "P22", "rejected"):
            assert getattr(a, f) == getattr(b, f), f
    assert (est.surge.speed_m_s, est.surge.thrust_n) == (ref.surge.speed_m_s,
                                                         ref.surge.thrust_n)
    assert est.attitude.q == ref.attitude.q and est.attitude.rates() == ref.attitude.rates()


def test_the_flights_cover_what_the_estimator_distinguishes(air: Flight, water: Flight
                                                            ) -> None:
    """The replays are worth something only if the flights go through every branch."""
    a, w = air.estimates, water.estimates
    assert any(e.altitude_m > 3.0 for e in a) and all(e.gps_ok for e in a[400:])
    assert any(e.in_water and not e.dead_reckoning for e in w)  # afloat
    dr = [e for e in w if e.dead_reckoning]
    assert len(dr) > 400 * 8 and any(e.depth_m > 0.8 for e in dr)
    speeds = [float(np.hypot(*e.velocity_ned_m_s[:2])) for e in dr]
    assert max(speeds) > 0.2  # the surge model at work
    k = max(i for i, e in enumerate(w) if e.dead_reckoning)
    assert w[-1].gps_ok and k < len(w) - 400  # the fix came back, and stayed
    gps_states = {s.gps.fix_type for s, _, _ in water.steps if s.gps is not None}
    assert 0 in gps_states and 3 in gps_states


def test_estimator_without_input_and_before_the_imu_equals_the_reference(water: Flight
                                                                         ) -> None:
    """``u`` None (the drift bound alone under water) and steps without an IMU sample."""
    est = Estimator(water.loop.estimator.params, DEFAULT_HOME)
    ref = RefEstimator(water.loop.estimator.params, DEFAULT_HOME)
    out, want = [], []
    for k, (s, _, dt) in enumerate(water.steps):
        if k % 7 == 3:
            s = s._replace(imu=None)
        out.append(est.update(s, None, dt))
        want.append(ref.update(s, None, dt))
    _assert_same(out, want)
    _assert_same([est.current()], [ref.current()])


# --- the IMU ---------------------------------------------------------------------------------

def test_imu_equals_the_reference_over_a_flight(water: Flight) -> None:
    w = World().compiled()
    imu, ref = Imu(ImuParams(), np.random.default_rng(9)), RefImu(ImuParams(),
                                                                 np.random.default_rng(9))
    assert imu.gyro_bias_rad_s == ref.gyro_bias_rad_s
    for x, xdot, diag, t in water.truth:
        assert imu.sample(x, xdot, diag, w, t) == ref.sample(x, xdot, diag, w, t)
    assert imu.gyro_bias_rad_s == ref.gyro_bias_rad_s
    assert imu.accel_bias_m_s2 == ref.accel_bias_m_s2
    # clipping at full scale, and a repeated time (no bias walk)
    x = make_state(rates_body=(60.0, -60.0, 1.0))
    xdot = np.zeros_like(x)
    xdot[7:10] = (400.0, -400.0, 0.0)
    for t in (1000.0, 1000.0, 1000.5):
        a, b = imu.sample(x, xdot, x[:4], w, t), ref.sample(x, xdot, x[:4], w, t)
        assert a == b
    assert abs(a.gyro_rad_s[0]) == ImuParams().gyro_range_rad_s
    assert abs(a.accel_m_s2[0]) == ImuParams().accel_range_m_s2


def test_sensor_suite_equals_the_one_with_the_reference_imu(air: Flight) -> None:
    new, old = SensorSuite(np.random.default_rng(air.seed)), SensorSuite(
        np.random.default_rng(air.seed))
    # the suite's IMU's own generator (its first spawned child), driving the reference
    old.imu = RefImu(old.params.imu,  # type: ignore[assignment]
                     np.random.default_rng(air.seed).spawn(5)[0])
    w = World().compiled()
    for x, xdot, diag, t in air.truth:
        assert new.sample(x, xdot, diag, w, t) == old.sample(x, xdot, diag, w, t)
    # and the closed loop's samples (the IMU's from imu_sample in compiled code, the slow
    # sensors' from sample_slow) were those: the same seed, the same truth
    again = SensorSuite(np.random.default_rng(air.seed))
    assert air.samples == [again.sample(x, xdot, diag, w, t)
                           for x, xdot, diag, t in air.truth[:-1]]


def test_reserve_keeps_the_sequence_whatever_the_cut() -> None:
    """Refilled for one sample at a time or for thousands, the draws are the same."""
    x = make_state(euler_rad=(0.1, 0.2, 0.3), rates_body=(0.1, 0.0, -0.2))
    xdot = np.zeros_like(x)
    w = World().compiled()
    one, many = Imu(ImuParams(), np.random.default_rng(4)), Imu(ImuParams(),
                                                               np.random.default_rng(4))
    a = [one.sample(x, xdot, x, w, k / 400.0) for k in range(1500)]
    b = []
    for start, n in ((0, 700), (700, 5), (705, 795)):
        many.reserve(n)
        for k in range(start, start + n):
            fe.imu_sample(many.state, many.consts, many.noise, many.out, x, xdot, w.gravity,
                          k / 400.0)
            o = many.out.tolist()
            b.append(ImuSample(k / 400.0, (o[0], o[1], o[2]), (o[3], o[4], o[5])))
    assert a == b


def test_imu_sample_refuses_an_exhausted_buffer() -> None:
    imu = Imu(ImuParams(), np.random.default_rng(2))
    x = make_state()
    imu.state[fe.IMU_NOISE_I] = imu.noise.shape[0] - fe.IMU_DRAWS + 1
    with pytest.raises(ValueError, match="reserve"):
        fe.imu_sample(imu.state, imu.consts, imu.noise, imu.out, x, np.zeros_like(x), 9.8,
                      0.0)


# --- the kernels composed as the fused runner does -------------------------------------------

def _fused_run(imu_s: np.ndarray, imu_k: np.ndarray, noise: np.ndarray, imu_out: np.ndarray,
               E: np.ndarray, K: np.ndarray, xs: np.ndarray, xdots: np.ndarray,
               us: np.ndarray, times: np.ndarray, gravity: float, dt: float,
               out: np.ndarray) -> float:
    """A run of steps in compiled code, no measurement in it: the IMU, the prediction and the
    finish, keeping each step's position, velocity, quaternion and rates. (Compiled with
    numba here, not declared a ``kernel``: the kernel registry holds the project's own.)"""
    for k in range(times.shape[0]):
        fe.imu_sample(imu_s, imu_k, noise, imu_out, xs[k], xdots[k], gravity, times[k])
        fe.estimator_predict(E, K, imu_out, dt, times[k])
        fe.estimator_finish(E, K, us[k], dt, times[k])
        for j in range(3):
            out[k, j] = E[fe.E_POS_N + j * fe.AX_N]
            out[k, 3 + j] = E[fe.E_VEL_N + j * fe.AX_N]
            out[k, 10 + j] = E[fe.E_RATES + j]
        for j in range(4):
            out[k, 6 + j] = E[fe.E_Q + j]
    return 0.0


def test_a_compiled_run_of_steps_equals_estimator_update(water: Flight) -> None:
    """Under water, dead reckoning, 400 steps with only the IMU sampled (what a run between
    two ticks is): the fused kernels give what ``Imu.sample`` + ``Estimator.update`` give,
    step for step, and leave the same state."""
    steps, truth = water.steps, water.truth
    k0 = next(k for k, e in enumerate(water.estimates) if e.dead_reckoning) + 400 * 3
    n = 400
    w = World().compiled()
    est = Estimator(water.loop.estimator.params, DEFAULT_HOME,
                    initial_position_ned_m=water.initial_position)
    imu = Imu(ImuParams(), np.random.default_rng(21))
    for k in range(k0):  # Python up to the run
        x, xdot, diag, t = truth[k]
        s = steps[k][0]._replace(imu=imu.sample(x, xdot, diag, w, t))
        est.update(s, steps[k][1], steps[k][2])
    assert est.current().dead_reckoning
    E, K = est.state.copy(), est.consts.copy()
    imu.reserve(n)
    imu_s, noise = imu.state.copy(), imu.noise.copy()
    want = []
    for k in range(k0, k0 + n):
        x, xdot, diag, t = truth[k]
        e = est.update(Samples(t, imu.sample(x, xdot, diag, w, t)), steps[k][1], steps[k][2])
        want.append([*e.position_ned_m, *e.velocity_ned_m_s, *e.quaternion,
                     *e.rates_body_rad_s])
    out = np.zeros((n, 13))
    import numba
    numba.njit(_fused_run)(imu_s, imu.consts, noise, est.imu.copy(), E, K,
               np.array([truth[k][0] for k in range(k0, k0 + n)]),
               np.array([truth[k][1] for k in range(k0, k0 + n)]),
               np.array([steps[k][1] for k in range(k0, k0 + n)]),
               np.array([truth[k][3] for k in range(k0, k0 + n)]), w.gravity, steps[k0][2], out)
    assert out.tolist() == want
    assert np.array_equal(E, est.state, equal_nan=True)
    assert np.array_equal(imu_s, imu.state, equal_nan=True)


# --- the standalone filters ------------------------------------------------------------------

def test_standalone_filters_equal_the_reference() -> None:
    rng = np.random.default_rng(12)
    a, b = Axis(var_p=2.0, var_v=0.5), RefAxis(var_p=2.0, var_v=0.5)
    for _ in range(300):
        T, z, var = rng.uniform(0.0, 0.1), rng.normal(0.0, 3.0), rng.uniform(0.01, 2.0)
        a.propagate(T, 0.0025, 1e-4)
        b.propagate(T, 0.0025, 1e-4)
        which = rng.integers(3)
        if which == 0:
            assert a.update_position(z, var, 2.0, 3) == b.update_position(z, var, 2.0, 3)
        elif which == 1:
            assert a.update_velocity(z, var, 2.0, 3) == b.update_velocity(z, var, 2.0, 3)
        for f in ("p", "v", "b", "P00", "P01", "P02", "P11", "P12", "P22", "rejected"):
            assert getattr(a, f) == getattr(b, f)
    sp = SurgeParams.from_vehicle(P)
    m, r = SurgeModel(sp, 0.3), RefSurgeModel(sp, 0.3)
    for ul, ur in rng.uniform(-1.5, 1.5, (400, 2)):
        assert m.step(float(ul), float(ur), 0.0025) == r.step(float(ul), float(ur), 0.0025)
        assert m.thrust_n == r.thrust_n
    att, ref = AttitudeFilter(), RefAttitudeFilter()
    for filt in (att, ref):
        filt.update((0.01, 0.0, 0.0), (0.0, 0.0, -9.8), 0.0025, 0.0)  # unaligned: rates only
        filt.align((0.3, -0.2, -9.7), (20.0, 1.0, 44.0), 0.0, 0.0)
    assert att.q == ref.q and att.rates() == ref.rates()
    for k in range(1, 3000):
        gyro = tuple(rng.normal(0.0, 0.3, 3))
        accel = tuple(rng.normal((0.0, 0.0, -9.8), 1.0))
        t = k / 400.0
        if k % 8 == 0:
            field_body = tuple(rng.normal((20.0, 0.0, 44.0), 5.0))
            att.compass(field_body)
            ref.compass(field_body)
        if k == 1500:
            att.gps_tilt_error((0.01, -0.02, 0.0), t)
            ref.gps_tilt_error((0.01, -0.02, 0.0), t)
        if k == 2500:
            att.gps_lost()
            ref.gps_lost()
        att.update(gyro, accel, 0.0025, t)
        ref.update(gyro, accel, 0.0025, t)
        assert att.q == ref.q and att.rates() == ref.rates() and att.bias.tolist() == list(ref.bias)


def test_euler_from_quat_equals_the_reference() -> None:
    from tests.reference_estimation import euler_from_quat as ref_euler

    rng = np.random.default_rng(3)
    for q in rng.standard_normal((500, 4)):
        q = q / np.linalg.norm(q)
        w, x, y, z = q.tolist()
        assert fe.euler_from_quat(w, x, y, z) == ref_euler(w, x, y, z)
    assert fe.euler_from_quat(math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0) == ref_euler(
        math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0)  # pitch clipped at 90°


# --- the AOT build -----------------------------------------------------------------------

def test_the_estimation_kernels_run_from_the_aot_build_without_numba() -> None:
    """A process that samples the IMU and steps the estimator runs the AOT extension's
    kernels and never imports numba; the results equal the JIT's."""
    if kernels.mode() == "jit":
        pytest.skip("AMPHIB_KERNELS=jit")
    if kernels.aot_module() is None:
        subprocess.run([sys.executable, "-m", "firmware_sim.vehicle.aot", "build"], check=True,
                       capture_output=True, timeout=900)
        kernels.aot_module.cache_clear()
    module = kernels.aot_module()
    assert module is not None
    names = ("imu_sample", "estimator_predict", "estimator_finish", "estimator_propagate",
             "attitude_update", "attitude_gps_lost", "axis_propagate", "axis_update_position",
             "axis_update_velocity", "surge_step", "euler_from_quat")
    for name in names:
        assert hasattr(module, name), name
    code = (
        "import json, sys\n"
        "import numpy as np\n"
        "from firmware_sim.vehicle import kernels\n"
        "from firmware_sim.estimation.estimator import Estimator\n"
        "from firmware_sim.sensors.suite import SensorSuite\n"
        "from firmware_sim.vehicle.dynamics import evaluate\n"
        "from firmware_sim.vehicle.state import make_input, make_state\n"
        "from world.world import dry_land\n"
        "suite = SensorSuite(np.random.default_rng(1))\n"
        "est = Estimator(home=suite.home)\n"
        "x = make_state(position_ned=(0.0, 0.0, -5.0), euler_rad=(0.1, 0.0, 0.5))\n"
        "w = dry_land().compiled()\n"
        "from firmware_sim.vehicle.params import DEFAULT_PARAMS\n"
        "xdot, diag = evaluate(x, make_input(), DEFAULT_PARAMS, w)\n"
        "for k in range(2000):\n"
        "    e = est.update(suite.sample(x, xdot, diag, w, k / 400.0), make_input(), 0.0025)\n"
        "print(json.dumps({'numba': 'numba' in sys.modules, 'q': list(e.quaternion),\n"
        "                  'aot': kernels.aot_module() is not None,\n"
        "                  'p': list(e.position_ned_m), 'eph': e.eph_m}))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=True)
    aot = json.loads(out.stdout.strip().splitlines()[-1])
    assert aot["numba"] is False and aot["aot"] is True
    # the same in this process on the JIT
    for name in names:
        kernels.REGISTRY[name]._impl = kernels.REGISTRY[name].jit
    try:
        suite = SensorSuite(np.random.default_rng(1))
        est = Estimator(home=suite.home)
        x = make_state(position_ned=(0.0, 0.0, -5.0), euler_rad=(0.1, 0.0, 0.5))
        from firmware_sim.vehicle.dynamics import evaluate
        from world.world import dry_land

        w = dry_land().compiled()
        xdot, diag = evaluate(x, make_input(), P, w)
        for k in range(2000):
            e = est.update(suite.sample(x, xdot, diag, w, k / 400.0), make_input(), 0.0025)
    finally:
        for name in names:
            kernels.REGISTRY[name]._impl = None
    assert aot["q"] == list(e.quaternion)
    assert aot["p"] == list(e.position_ned_m)
    assert aot["eph"] == e.eph_m
