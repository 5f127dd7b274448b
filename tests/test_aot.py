"""The ahead-of-time physics and the cached gains: what lets the SITL run without numba or scipy.

- the AOT extension computes what the numba JIT computes (the same Python source compiled
  twice) in air, at the surface, submerged, on the ground and against the bridge;
- a stale or missing build falls back to the JIT, never to wrong code;
- a real SITL process maps neither numba, llvmlite nor scipy, and runs the AOT extension;
- the committed gains equal a fresh design, and the parameters the cache ignores are really
  ignored by the design.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil

from firmware_sim.autopilot.control import AerialController, AquaticController, WaterSetpoint
from firmware_sim.control import gains_cache
from firmware_sim.control.design import AutopilotGains, _design, design_gains
from firmware_sim.fastloop import control as fc
from firmware_sim.fastloop import plant
from firmware_sim.testing import SitlProcess
from firmware_sim.vehicle import aot, kernels
from firmware_sim.vehicle.dynamics import derivative, evaluate
from firmware_sim.vehicle.hydro import hull_immersion, thruster_wetness
from firmware_sim.vehicle.hydrostatics import floating_equilibrium, neutral_heave_thrust_n
from firmware_sim.vehicle.integrator import rk4_step, simulate, simulate_constant, step_evaluate
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from firmware_sim.vehicle.params import replace
from firmware_sim.vehicle.rotation import (
    euler_to_quat,
    euler_to_rotmat,
    quat_derivative,
    quat_multiply,
    quat_to_euler,
    quat_to_rotmat,
    rotate,
    rotate_back,
)
from firmware_sim.vehicle.sim import standing_state
from firmware_sim.vehicle.state import make_input, make_state
from world.terrain import (
    obstacle_force,
    signed_distance_to_water,
    smoothstep,
    terrain_elevation,
    water_here,
)
from world.world import World, dry_land, open_water

# The first test to need the AOT build may have to build it (20 s here, a minute on a slow
# machine); the SITL and the fresh gains designs take a while too.
pytestmark = pytest.mark.timeout(900)

DT = 0.0025
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def built() -> None:
    """A fresh AOT build of the current sources (built now if missing or stale: ``make``
    builds it after install, and a source edit since makes it stale)."""
    if kernels.mode() == "jit":
        pytest.skip("AMPHIB_KERNELS=jit")
    if kernels.aot_module() is None:
        subprocess.run([sys.executable, "-m", "firmware_sim.vehicle.aot", "build"], check=True,
                       capture_output=True, timeout=900)
        kernels.aot_module.cache_clear()
    assert kernels.aot_module() is not None


def _both(k: kernels.Kernel[..., Any], *args: Any) -> tuple[Any, Any]:
    """The AOT and JIT results, each called on its own copy of the array arguments; a kernel
    that writes into its arguments (the fast loop's) returns them too, to compare."""
    compiled = k.aot
    assert compiled is not None, f"{k.name} has no AOT export"
    a_args = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
    j_args = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
    a, j = compiled(*a_args), k.jit(*j_args)
    if not k.name.startswith(IN_PLACE):
        return a, j
    arrays = [i for i, v in enumerate(args) if isinstance(v, np.ndarray)]
    return (a, *(a_args[i] for i in arrays)), (j, *(j_args[i] for i in arrays))


# Kernels that write into their array arguments (by name prefix).
IN_PLACE = ("plant_", "run_", "imu_", "estimator_", "attitude_", "axis_", "surge_", "pid_",
            "air_inner", "water_step")


def _same(a: Any, b: Any) -> None:
    """Equal to rounding (in practice bit for bit: one source, one LLVM)."""
    if a is None or b is None:
        assert a is None and b is None
        return
    if isinstance(a, tuple):
        assert isinstance(b, tuple) and len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _same(x, y)
        return
    np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float),
                               rtol=1e-12, atol=1e-13)


NEUTRAL = neutral_heave_thrust_n(P, 998.2)
FLOAT_Z = floating_equilibrium(P, 998.2).centre_of_mass_depth_m
HOVER = math.sqrt(P.mass_kg * 9.80665 / (4.0 * P.lift_constant))

# (name, state, input, world): every regime the dynamics distinguish.
CASES = [
    ("air", make_state(position_ned=(0.0, 0.0, -10.0), euler_rad=(0.2, -0.1, 1.0),
                       velocity_body=(2.0, -1.0, 0.5), rates_body=(0.3, -0.2, 0.1),
                       rotor_speeds=(HOVER, HOVER * 1.02, HOVER * 0.98, HOVER)),
     make_input(rotors=(0.7, 0.72, 0.69, 0.71)), dry_land()),
    ("surface", make_state(position_ned=(20.0, 0.0, FLOAT_Z), euler_rad=(0.05, 0.08, -0.4),
                           velocity_body=(0.2, 0.05, 0.02), rates_body=(0.1, 0.05, -0.2),
                           thrusts=(0.1, 0.05, -0.05)),
     make_input(heave=0.2, rear_left=0.3, rear_right=-0.2), World()),
    ("splashing", make_state(position_ned=(20.0, 0.0, -0.03), euler_rad=(0.3, -0.2, 0.0),
                             velocity_body=(0.5, 0.0, 1.0), rotor_speeds=(400.0,) * 4),
     make_input(rotors=(0.4,) * 4), open_water("sea")),
    ("submerged", make_state(position_ned=(25.0, 3.0, 1.5), euler_rad=(0.1, 0.1, 2.0),
                             velocity_body=(0.25, 0.02, -0.03), rates_body=(0.0, 0.1, 0.2),
                             thrusts=(NEUTRAL, 0.1, 0.12)),
     make_input(heave=NEUTRAL / P.heave_thrust_max_n, rear_left=0.4, rear_right=0.5), World()),
    ("ground", standing_state(P, World(), north_m=-2.0, heading_rad=0.3),
     make_input(rotors=(0.3,) * 4), World()),
    ("pier", make_state(position_ned=(16.0, 20.0 - 0.7, -1.0), velocity_body=(0.0, 1.0, 0.0),
                        rotor_speeds=(HOVER,) * 4),
     make_input(rotors=(0.7,) * 4), World()),
]


@pytest.mark.parametrize(("name", "x", "u", "world"), CASES, ids=[c[0] for c in CASES])
def test_aot_dynamics_equal_jit(built, name, x, u, world):
    w = world.compiled()
    _same(*_both(evaluate, x, u, P, w))
    _same(*_both(derivative, x, u, P, w))
    _same(*_both(rk4_step, x, u, DT, P, w))
    _same(*_both(step_evaluate, x, u, DT, P, w))
    _same(*_both(simulate_constant, x, u, 800, DT, P, w))
    rng = np.random.default_rng(len(name))
    inputs = np.clip(u + 0.1 * rng.standard_normal((200, u.size)), -1.0, 1.0)
    _same(*_both(simulate, x, inputs, DT, P, w))
    rotmat = quat_to_rotmat(x[3:7] / np.linalg.norm(x[3:7]))
    wet = bool(water_here(x[0], x[1], w))
    _same(*_both(hull_immersion, x[0:3], rotmat, wet, P))
    _same(*_both(thruster_wetness, x[0:3], rotmat, wet, P))
    _same(*_both(obstacle_force, x[0:3], rotate(rotmat, x[7:10]), P.collision_radius_m,
                 8000.0, 60.0, w))


def test_aot_terrain_and_rotations_equal_jit(built):
    w = World().compiled()
    rng = np.random.default_rng(7)
    for north, east in rng.uniform(-10.0, 50.0, (40, 2)):
        for k in (terrain_elevation, water_here):
            a, j = _both(k, north, east, w)
            assert a == j
        _same(*_both(signed_distance_to_water, north, east, w.water_polygon))
    for s in (-0.5, 0.0, 0.3, 1.0, 2.0):
        _same(*_both(smoothstep, s))
    for _ in range(40):
        q = rng.standard_normal(4)
        q /= np.linalg.norm(q)
        v = rng.standard_normal(3)
        e = rng.uniform(-1.5, 1.5, 3)
        _same(*_both(quat_to_rotmat, q))
        _same(*_both(quat_to_euler, q))
        _same(*_both(quat_multiply, q, rng.standard_normal(4)))
        _same(*_both(quat_derivative, q, v))
        _same(*_both(euler_to_quat, *e))
        _same(*_both(euler_to_rotmat, *e))
        r = quat_to_rotmat(q)
        _same(*_both(rotate, r, v))
        _same(*_both(rotate_back, r, v))


@functools.cache
def _controllers() -> tuple[AerialController, AquaticController]:
    g = design_gains(P)
    return AerialController(g, P), AquaticController(g, P, NEUTRAL, 998.2)


def _control_examples(rng: np.random.Generator) -> dict[str, tuple[Any, ...]]:
    """Arguments for the controllers' kernels (``fastloop.control``): the controllers' arrays
    with random references, modes and PID states."""
    air, water = _controllers()
    a_state, a_consts = air.state.copy(), air.consts.copy()
    a_state[fc.A_ROLL_REF:fc.A_THRUST_DIRECT] = rng.normal(0.0, 0.3, 4)
    a_state[fc.A_THRUST_DIRECT] = rng.choice([math.nan, 3.0])
    pid = rng.normal(0.0, 0.5, fc.PID_STATE_SIZE)
    pid[fc.PID_R_LP] = rng.choice([math.nan, pid[fc.PID_R_LP]])
    pid[fc.PID_DT] = rng.choice([-1.0, DT])
    goff = fc.PID_GAINS_SIZE * int(rng.integers(6))  # the gains of one of the aerial PIDs
    sp = WaterSetpoint()
    sp.d_mode, sp.hd_mode, sp.s_mode = (int(m) for m in rng.integers(2, size=3))
    sp.depth, sp.heading, sp.speed, sp.heave_n, sp.surge_n, sp.yaw_nm = rng.normal(0, 1, 6)
    w_state = water.state.copy()
    w_state[fc.W_POWER_LIMIT] = rng.choice([math.inf, 0.5, 3.0])
    w_state[fc.W_PSI_UNW] = rng.uniform(-10.0, 10.0)
    u = tuple(float(x) for x in rng.uniform(-1.0, 1.0, 3))
    c = (float(water.consts[fc.KW_POWER]), float(water.consts[fc.KW_POWER + 1]))
    return {
        "pid_update": (pid, 0, a_consts, fc.KA_ROLL_RATE + goff, *rng.normal(0, 1, 2),
                       float(rng.choice([DT, 0.02])), float(rng.choice([math.nan, 0.3]))),
        "pid_reset": (pid, 0, float(rng.normal()), float(rng.choice([math.nan, 0.1])), 0.2),
        "air_mix": (a_consts, fc.KA_MIXER, float(rng.uniform(0.0, 12.0)),
                    *rng.normal(0.0, [0.1, 0.1, 0.05])),
        "air_inner": (a_state, a_consts, *rng.normal(0.0, 0.3, 5), float(rng.normal()), DT,
                      np.zeros(fc.OUT_SIZE)),
        "mix_water_fast": (*rng.normal(0.0, [1.0, 0.6, 0.03]), P.heave_thrust_max_n,
                           P.rear_thrust_max_n, P.rear_thruster_y_m),
        "thruster_power_w": (*u, *c),
        "power_limited": (*u, *c, float(rng.choice([0.0, 0.5, 100.0]))),
        "water_step": (w_state, water.consts.copy(), sp.array, float(rng.uniform(-3.0, 3.0)),
                       float(rng.uniform(-0.1, 3.0)), *rng.normal(0.0, 0.5, 2), DT,
                       np.zeros(fc.OUT_SIZE)),
    }


def _examples(rng: np.random.Generator) -> dict[str, tuple[Any, ...]]:
    """Arguments for every exported kernel (random, within each one's meaning)."""
    _, x, u, world = CASES[rng.integers(len(CASES))]
    w = world.compiled()
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    r = quat_to_rotmat(q)
    v, v2 = rng.standard_normal(3), rng.standard_normal(3)
    e = tuple(rng.uniform(-1.4, 1.4, 3))
    omega = rng.uniform(0.0, 900.0, 4)
    ne = tuple(rng.uniform(-10.0, 50.0, 2))
    pos = np.array([*ne, rng.uniform(-1.0, 1.0)])
    return {
        "rk4_step": (x, u, DT, P, w), "step_evaluate": (x, u, DT, P, w),
        "simulate_constant": (x, u, 100, DT, P, w),
        "simulate": (x, np.clip(u + 0.1 * rng.standard_normal((50, u.size)), -1, 1), DT, P, w),
        "evaluate": (x, u, P, w), "derivative": (x, u, P, w),
        "smoothstep": (rng.uniform(-0.5, 1.5),),
        "signed_distance_to_water": (*ne, w.water_polygon),
        "terrain_elevation": (*ne, w), "water_here": (*ne, w),
        "obstacle_force": (np.array([16.0, 19.5, -1.0]) + 0.3 * v, v2, 0.17, 8000.0, 60.0, w),
        "quat_to_rotmat": (q,), "quat_to_euler": (q,), "quat_multiply": (q, q[::-1].copy()),
        "quat_derivative": (q, v), "euler_to_quat": e, "euler_to_rotmat": e,
        "rotate": (r, v), "rotate_back": (r, v), "w_eta": e[:2], "w_eta_inv": e[:2],
        "w_eta_inv_dot": (*e[:2], *v[:2]),
        "hull_immersion": (pos, r, bool(rng.integers(2)), P),
        "thruster_wetness": (pos, r, bool(rng.integers(2)), P),
        "cross": (v, v2), "angular_acceleration": (v, 0.01 * v2, omega, P),
        **_estimation_examples(rng, x, q),
        "world_acceleration": (r, float(rng.uniform(0.0, 10.0)), 9.80665, P.mass_kg),
        "rotor_thrusts": (omega, P), "total_thrust": (omega, P),
        "rotor_torques": (omega, rng.standard_normal(4) * 100.0, rng.uniform(0, 1, 4), P),
        "omega_gamma": (omega,), "gyroscopic_torque": (v, omega, P),
        "plant_step": (x, *evaluate(x, u, P, w), u, _clock(rng), P, w),
        **_control_examples(rng),
        **_loop_examples(rng),
    }


def _loop_examples(rng: np.random.Generator) -> dict[str, tuple[Any, ...]]:
    """Arguments for the fused run (``fastloop.loop``): a closed loop's arrays a second or two
    into a flight, armed in GUIDED (the aerial loops drive) or not, after a tick."""
    from firmware_sim.autopilot.closed_loop import DRIVES, ClosedLoop
    from firmware_sim.autopilot.modes import Mode
    from firmware_sim.fastloop import loop as fl

    lp = ClosedLoop.start(seed=int(rng.integers(1000)))
    lp.run(1.0 + 0.0025 * int(rng.integers(0, 8)))
    if rng.integers(2):
        lp.ap.set_mode(Mode.GUIDED, lp.now)
        lp.ap.arm(lp.now, force=True)
        lp.ap.takeoff(2.0, lp.now)
        lp.run(0.5)
    lp._tick()
    R = fl.new_run_array()
    R[fl.R_N_MAX] = int(rng.integers(1, 20))
    R[fl.R_DUE] = lp.now + 0.0025 * int(rng.integers(1, 12))
    R[fl.R_LAST_NOW] = lp.now - 0.0025
    R[fl.R_DRIVE] = DRIVES[lp.ap.drive]
    sched = lp.sensors.imu_schedule
    R[fl.R_IMU_NEXT], R[fl.R_IMU_PERIOD] = sched.next_s, sched.period_s
    sim, est, ap, imu = lp.sim, lp.estimator, lp.ap, lp.sensors.imu
    imu.reserve(40)
    return {
        "imu_due": (R.copy(), lp.now + 0.0025 * float(rng.integers(-1, 3))),
        "run_fast": (R, sim.state, sim.xdot, sim.diag, lp.u, sim.clock, imu.state, imu.consts,
                     imu.noise, est.imu, est.state, est.consts, ap.air_ctrl.state,
                     ap.air_ctrl.consts, ap.water_ctrl.state, ap.water_ctrl.consts,
                     ap.water.sp.array, sim.params, sim.world_params),
    }


def _estimation_examples(rng: np.random.Generator, x: np.ndarray, q: np.ndarray
                         ) -> dict[str, tuple[Any, ...]]:
    """Arguments for the IMU's and the estimator's kernels (``fastloop.estimation``): the
    arrays of a real IMU and estimator a few steps after alignment."""
    from firmware_sim.estimation.estimator import Estimator
    from firmware_sim.fastloop import estimation as fe
    from firmware_sim.sensors.suite import SensorSuite

    suite = SensorSuite(np.random.default_rng(int(rng.integers(1000))))
    est = Estimator(home=suite.home)
    w = dry_land().compiled()
    xdot = np.zeros_like(x)
    for k in range(int(rng.integers(1, 40))):
        est.update(suite.sample(x, xdot, x, w, k / 400.0), make_input(), 0.0025)
    imu = suite.imu
    imu.reserve(1)
    E, K = est.state, est.consts
    att = E[fe.E_ATT:fe.E_ATT + fe.ATT_N]
    axis = E[fe.E_AX_N:fe.E_AX_N + fe.AX_N]
    gyro, accel = rng.normal(0.0, 0.5, 3), rng.normal((0.0, 0.0, -9.8), 2.0)
    z, var = float(rng.normal(0.0, 2.0)), float(rng.uniform(0.01, 3.0))
    return {
        "imu_sample": (imu.state.copy(), imu.consts, imu.noise, np.zeros(fe.IMU_N_OUT), x,
                       rng.normal(0.0, 3.0, x.size), 9.80665, 0.0025 * rng.integers(1, 9)),
        "estimator_predict": (E.copy(), K, est.imu, 0.0025, float(E[fe.E_TIME]) + 0.0025),
        "estimator_finish": (E.copy(), K, make_input(rear_left=0.5), 0.0025,
                             float(E[fe.E_TIME]) + float(rng.uniform(0.0, 2.0))),
        "estimator_propagate": (E.copy(), K),
        "attitude_update": (att.copy(), K[fe.K_ATT:fe.K_ATT + fe.ATTK_N], *gyro, *accel,
                            0.0025, float(E[fe.E_TIME]) + 0.0025),
        "attitude_gps_lost": (att.copy(),),
        "axis_propagate": (axis.copy(), float(rng.uniform(0.0, 0.1)), 0.0025, 1e-4),
        "axis_update_position": (axis.copy(), z, var, 5.0, 10.0),
        "axis_update_velocity": (axis.copy(), z, var, 1.0, 2.0),
        "surge_step": (np.array([1.0, 0.3]), K[fe.K_SURGE:fe.K_SURGE + fe.SGK_N],
                       *rng.uniform(-1.2, 1.2, 2), 0.0025),
        "euler_from_quat": tuple(q.tolist()),
    }


def _clock(rng: np.random.Generator) -> np.ndarray:
    """A fast-loop plant clock part way through a battery period."""
    clock = np.zeros(plant.N_CLOCK)
    clock[plant.C_TIME] = rng.uniform(0.0, 100.0)
    clock[plant.C_BATTERY_S] = rng.choice([0.0, 0.0175])
    clock[plant.C_AERIAL_J] = rng.uniform(0.0, 5.0)
    clock[plant.C_DT] = DT
    clock[plant.C_MOTOR_EFFICIENCY] = P.motor_efficiency
    clock[plant.C_BATTERY_PERIOD] = 0.02
    return clock


EXPORTS = sorted(_examples(np.random.default_rng(0)))


def test_the_examples_cover_every_export():
    assert sorted(k.name for k in aot.exported()) == EXPORTS


@pytest.mark.parametrize("name", EXPORTS)
def test_every_aot_export_equals_jit(built, name):
    k = kernels.REGISTRY[name]
    rng = np.random.default_rng(sum(map(ord, name)))
    for _ in range(10):
        _same(*_both(k, *_examples(rng)[name]))


def test_every_export_is_built_and_called_through_its_checks(built):
    module = kernels.aot_module()
    for k in aot.exported():
        assert hasattr(module, k.name)
        assert k.aot is not None
    # Arguments are converted the way the compiled code needs them (any other buffer would be
    # read as float64 C-contiguous, silently wrong): lists, ints, strided views.
    x, u = CASES[0][1], CASES[0][2]
    w = dry_land().compiled()
    strided = np.repeat(x, 2)[::2]
    assert not strided.flags.c_contiguous
    _same(rk4_step.aot(strided, list(u), DT, P, w), rk4_step.jit(x, u, DT, P, w))
    _same(euler_to_quat.aot(0, 1, 0), euler_to_quat.jit(0.0, 1.0, 0.0))
    with pytest.raises(TypeError):
        rk4_step.aot(x.reshape(4, 5), u, DT, P, w)
    with pytest.raises(TypeError):
        rk4_step.aot(x, u, DT, tuple(P), w)


def test_kernel_sources_cover_every_kernel_module():
    registry = aot.load_kernel_modules()
    for k in registry.values():
        rel = Path(sys.modules[k.py_func.__module__].__file__).resolve().relative_to(ROOT)
        assert str(rel) in kernels.SOURCES, f"{k.name}: {rel} not hashed"


def _kernel_probe(setup: str) -> dict[str, Any]:
    code = (
        "import json, sys\n"
        "from firmware_sim.vehicle import kernels\n"
        f"{setup}\n"
        "from firmware_sim.vehicle.integrator import rk4_step\n"
        "from firmware_sim.vehicle.state import make_state, make_input\n"
        "from firmware_sim.vehicle.params import DEFAULT_PARAMS\n"
        "from world.world import World\n"
        "x = rk4_step(make_state(), make_input(), 0.0025, DEFAULT_PARAMS, World().compiled())\n"
        "print(json.dumps({'numba': 'numba' in sys.modules, 'z': float(x[2]),\n"
        "                  'aot': kernels.aot_module() is not None}))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_stale_build_falls_back_to_jit(built):
    fresh = _kernel_probe("")
    assert fresh["aot"] and not fresh["numba"]
    # Other sources (as after an edit of the physics): their build does not exist, so the
    # kernels run on numba, with the same result.
    stale = _kernel_probe("kernels.source_hash = lambda: '0' * 16")
    assert not stale["aot"] and stale["numba"]
    assert stale["z"] == fresh["z"]


def _mapped_packages(pid: int) -> set[str]:
    """Which of numba, llvmlite and scipy have a file mapped into process ``pid``."""
    found = set()
    maps = Path(f"/proc/{pid}/maps").read_text()
    for name in ("numba", "llvmlite", "scipy"):
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            continue
        where = str(Path(next(iter(spec.submodule_search_locations))).resolve()) + "/"
        if where in maps or where.replace(f"/{name}/", f"/{name}.libs/") in maps:
            found.add(name)
    return found


def test_sitl_process_runs_without_numba_llvmlite_or_scipy(built, tmp_path):
    with SitlProcess(tmp_path / "state", speedup=4.0) as sitl:
        assert sitl.proc is not None
        link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{sitl.ground_port('wired')}")
        try:
            assert link.wait_heartbeat(timeout=30) is not None
            # 12 s of simulated flight software, by the vehicle's own clock
            assert link.recv_match(type="SYSTEM_TIME", blocking=True, timeout=30,
                                   condition="SYSTEM_TIME.time_boot_ms>12000") is not None
        finally:
            link.close()
        maps = Path(f"/proc/{sitl.proc.pid}/maps").read_text()
        assert kernels.aot_module_name() in maps  # the physics is the AOT extension
        loaded = _mapped_packages(sitl.proc.pid)
        assert loaded == set(), f"{loaded} loaded (scipy: are the cached gains up to date?)"
        assert sitl.proc.poll() is None


def test_the_closed_loop_imports_neither_numba_nor_scipy(built):
    code = (
        "import json, sys\n"
        "from firmware_sim.autopilot.closed_loop import ClosedLoop\n"
        "loop = ClosedLoop.start()\n"
        "loop.run(2.0)\n"
        "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules}\n"
        "                        & {'numba', 'llvmlite', 'scipy'})))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


# --------------------------------------------------------------------------------------------
# The cached gains


def _close(a: Any, b: Any, where: str = "gains") -> None:
    if dataclasses.is_dataclass(a):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            _close(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, tuple):
        assert isinstance(b, tuple) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{where}[{i}]")
    elif isinstance(a, float | complex) and not isinstance(a, bool):
        assert abs(a - b) <= 1e-9 * max(abs(a), abs(b)) + 1e-12, f"{where}: {a} != {b}"
    else:
        assert a == b, where


def test_cached_gains_equal_a_fresh_design():
    data = json.loads(gains_cache.CACHE_PATH.read_text())
    assert data["sources"] == gains_cache.sources_hash(), (
        "the design or the physics changed: python -m firmware_sim.control.gains_cache write")
    assert len(data["designs"]) == len(gains_cache.cached_designs())
    for water, p, world in gains_cache.cached_designs():
        cached = gains_cache.lookup(p, world)
        assert cached is not None, water
        _close(cached, _design(p, world), f"gains[{water}]")


def test_gains_round_trip_through_json():
    g = gains_cache.lookup(P, None)
    assert isinstance(g, AutopilotGains)
    again = gains_cache.decode(AutopilotGains, json.loads(json.dumps(gains_cache.encode(g))))
    assert again == g


def test_parameters_the_cache_ignores_do_not_change_the_design():
    # No source the design runs reads them ...
    sources = [ROOT / rel for rel in gains_cache.SOURCES + kernels.PHYSICS_SOURCES
               if rel != "firmware_sim/control/gains_cache.py"]
    for name in gains_cache.BATTERY_ONLY:
        for path in sources:
            assert name not in path.read_text(), f"{path.name} reads {name}"
    # ... and the design with all of them changed is the default design.
    changed = replace(P, lipo_capacity_mah=3000.0, nimh_capacity_mah=500.0,
                      thruster_efficiency=0.3, motor_efficiency=0.5,
                      lipo_internal_resistance_ohm=0.05, nimh_internal_resistance_ohm=0.3,
                      aerial_avionics_current_a=0.5, aquatic_avionics_current_a=0.3)
    assert gains_cache.key(changed, None) == gains_cache.key(P, None)
    _close(_design(changed, None), gains_cache.lookup(P, None))
    assert gains_cache.key(replace(P, mass_kg=0.5), None) != gains_cache.key(P, None)
