"""Autopilot parts on their own: the fast PID and mixers against the control package's, the
mode table and guard, the medium estimate, pre-arm checks, failsafe decisions, the battery
monitor, the parameter table and the mission executor (with a stand-in vehicle)."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from firmware_sim.autopilot import events as ev
from firmware_sim.autopilot import failsafe
from firmware_sim.autopilot.arming import ArmingContext, prearm_failure
from firmware_sim.autopilot.control import AirMixer, Pid, mix_water_fast, wrap_pi
from firmware_sim.autopilot.failsafe import (
    BatteryMonitor,
    BatterySettings,
    Decision,
    battery_decision,
    gcs_decision,
)
from firmware_sim.autopilot.medium import (
    LANDED_IN_AIR,
    LANDED_LANDING,
    LANDED_ON_GROUND,
    LANDED_TAKEOFF,
    MediumEstimator,
    landed_state,
)
from firmware_sim.autopilot.mission import MissionExecutor, fit
from firmware_sim.autopilot.modes import MODES, Mode, check_mode_change, mode_name
from firmware_sim.autopilot.param_store import ParamTable
from firmware_sim.autopilot.params import autopilot_param_specs, markdown_table
from firmware_sim.control.design import design_gains
from firmware_sim.control.mixer import mix_air, mix_water
from firmware_sim.control.pid import PidState, pid_update
from firmware_sim.vehicle.battery import BatteryReading
from firmware_sim.vehicle.params import DEFAULT_PARAMS as P
from protocols.base import mavlink
from protocols.mission import MissionItem
from protocols.vocabulary import Medium

M = mavlink


@pytest.fixture(scope="module")
def gains():
    return design_gains(P)


# --- controllers --------------------------------------------------------------------------

@pytest.mark.parametrize("loop", ["roll_rate", "yaw_rate", "climb_rate", "velocity_forward",
                                  "depth", "heading", "surge"])
def test_pid_is_pid_update_to_the_bit(gains, loop):
    g = getattr(gains, loop)
    rng = random.Random(loop)
    fast, state = Pid(g), PidState()
    span = g.output_max - g.output_min
    for k in range(3000):
        scale = 10.0 if k % 500 < 100 else 0.1  # long saturated stretches too
        r = rng.uniform(-1, 1) * scale
        y = rng.uniform(-1, 1) * scale * 0.5
        dt = 0.0025 if k % 7 else 0.02
        ff = None if k % 3 else rng.uniform(-0.1, 0.1) * span
        want, state = pid_update(g, state, r, y, dt, ff)
        got = fast.update(r, y, dt, ff)
        assert got == want
        assert fast.integral == state.integral


def test_pid_reset_starts_at_the_reference_and_measurement(gains):
    g = gains.depth
    fast = Pid(g)
    fast.reset(1.2, 1.0)
    want, _ = pid_update(g, PidState(0.0, 1.2, 1.0), 1.5, 1.01, 0.0025)
    assert fast.update(1.5, 1.01, 0.0025) == want


def test_air_mixer_is_mix_air(gains):
    mixer = AirMixer(P)
    rng = np.random.default_rng(3)
    for _ in range(2000):
        thrust = rng.uniform(-1.0, 12.0)
        torque = rng.normal(0.0, [0.1, 0.1, 0.05]) * rng.choice([0.1, 1.0, 10.0])
        want = mix_air(thrust, torque, P)
        got = mixer.mix(thrust, *torque)
        assert np.allclose(got, want, rtol=0.0, atol=1e-12)


def test_water_mixer_is_mix_water():
    rng = np.random.default_rng(4)
    for _ in range(2000):
        z, x, n = rng.normal(0.0, [1.0, 0.6, 0.03]) * rng.choice([0.2, 1.0, 5.0])
        want = mix_water(z, x, n, P)
        got = mix_water_fast(z, x, n, P.heave_thrust_max_n, P.rear_thrust_max_n,
                             P.rear_thruster_y_m)
        assert np.allclose(got, want, rtol=0.0, atol=1e-15)


def test_wrap_pi():
    for a in np.linspace(-20.0, 20.0, 401):
        w = wrap_pi(float(a))
        assert -math.pi < w <= math.pi
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)
        assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-12)
    assert wrap_pi(math.pi) == pytest.approx(math.pi)
    assert wrap_pi(-math.pi) == pytest.approx(math.pi)


# --- modes and guards ---------------------------------------------------------------------

def test_mode_numbers_follow_the_design():
    expected = {"STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
                "LAND": 9, "BRAKE": 17, "AQUA_MANUAL": 100, "AQUA_DEPTH_HOLD": 101,
                "AQUA_AUTO": 102, "AQUA_SURFACE": 103, "AQUA_GUIDED": 104}
    assert {m.name: int(m) for m in Mode} == expected
    assert set(MODES) == set(Mode)
    assert [m.name for m in Mode if MODES[m].family == "water"] == [
        n for n in expected if n.startswith("AQUA")]
    assert {m for m in Mode if not MODES[m].armable} == {Mode.RTL, Mode.LAND,
                                                          Mode.AQUA_SURFACE}
    assert mode_name(7) == "MODE_7" and mode_name(4) == "GUIDED"


GUARD_CASES = [
    # current, requested, medium, refusal (None: allowed)
    (Mode.GUIDED, Mode.AQUA_AUTO, Medium.AIR, "AQUA_AUTO refused: not floating (flying)"),
    (Mode.STABILIZE, Mode.AQUA_MANUAL, Medium.GROUND,
     "AQUA_MANUAL refused: not floating (on ground)"),
    (Mode.AUTO, Mode.AQUA_AUTO, Medium.SURFACE, None),
    (Mode.LAND, Mode.AQUA_DEPTH_HOLD, Medium.SUBMERGED, None),  # recovery
    (Mode.AQUA_AUTO, Mode.GUIDED, Medium.SUBMERGED, "GUIDED refused: under water (1.4 m)"),
    (Mode.AQUA_DEPTH_HOLD, Mode.LOITER, Medium.SURFACE, None),
    (Mode.AQUA_SURFACE, Mode.STABILIZE, Medium.SURFACE, None),
    (Mode.AQUA_MANUAL, Mode.AQUA_GUIDED, Medium.SUBMERGED, None),
    (Mode.STABILIZE, Mode.ALT_HOLD, Medium.AIR, None),
    (Mode.STABILIZE, 7, Medium.GROUND, "Mode 7 refused: no such mode"),
]


@pytest.mark.parametrize(("current", "requested", "medium", "refusal"), GUARD_CASES)
def test_mode_guard(current, requested, medium, refusal):
    assert check_mode_change(current, requested, medium, position_ok=True,
                             depth_m=1.4) == refusal


def test_modes_that_navigate_need_a_position():
    assert check_mode_change(Mode.STABILIZE, Mode.LOITER, Medium.AIR, position_ok=False) == \
        "LOITER refused: no position estimate"
    assert check_mode_change(Mode.STABILIZE, Mode.ALT_HOLD, Medium.AIR,
                             position_ok=False) is None
    assert check_mode_change(Mode.AQUA_MANUAL, Mode.AQUA_GUIDED, Medium.SUBMERGED,
                             position_ok=False) == "AQUA_GUIDED refused: no position estimate"


# --- medium -------------------------------------------------------------------------------

def test_medium_estimate_has_dwell_and_hysteresis():
    m = MediumEstimator(Medium.GROUND)
    t = 0.0
    assert m.update(False, -0.05, 0.0, True, t) == Medium.GROUND
    assert m.update(False, -3.0, 0.0, False, t) == Medium.AIR
    t += 0.02
    assert m.update(True, 0.02, 0.5, False, t) == Medium.AIR  # a splash: not yet
    t += 0.1
    assert m.update(False, -0.1, 0.5, False, t) == Medium.AIR
    for _ in range(11):
        t += 0.02
        m.update(True, 0.03, 0.2, False, t)
    assert m.medium == Medium.SURFACE
    assert m.update(True, 0.065, 0.1, False, t) == Medium.SURFACE
    assert m.update(True, 0.08, 0.1, False, t) == Medium.SUBMERGED
    assert m.update(True, 0.06, -0.1, False, t) == Medium.SUBMERGED  # hysteresis
    assert m.update(True, 0.04, 0.5, False, t) == Medium.SUBMERGED  # still sinking fast
    assert m.update(True, 0.04, -0.1, False, t) == Medium.SURFACE


def test_landed_state_follows_the_design():
    assert landed_state(Medium.GROUND, False, False) == LANDED_ON_GROUND
    assert landed_state(Medium.SURFACE, False, False) == LANDED_ON_GROUND
    assert landed_state(Medium.AIR, False, False) == LANDED_IN_AIR
    assert landed_state(Medium.SUBMERGED, False, False) == LANDED_IN_AIR
    assert landed_state(Medium.SURFACE, True, False) == LANDED_TAKEOFF
    assert landed_state(Medium.AIR, False, True) == LANDED_LANDING


# --- arming -------------------------------------------------------------------------------

def _ctx(**changes) -> ArmingContext:
    base = dict(mode=Mode.GUIDED, medium=Medium.GROUND, estimate_age_s=5.0, epv_m=0.05,
                eph_m=2.4, speed_m_s=0.0, position_ok=True, gps_ok=True,
                battery1=(0, 4.2, False), battery2=(0, 4.1, False),
                battery1_thresholds=(3.6, 3.3), battery2_thresholds=(3.3, 3.0),
                has_mission=True, throttle=0.0, arming_check=True)
    base.update(changes)
    return ArmingContext(**base)


ARMING_CASES = [
    (dict(), None),
    (dict(mode=Mode.RTL), "PreArm: Mode RTL not armable"),
    (dict(mode=Mode.LAND, arming_check=False), "PreArm: Mode LAND not armable"),
    (dict(mode=Mode.AQUA_SURFACE, medium=Medium.SURFACE),
     "PreArm: Mode AQUA_SURFACE not armable"),
    (dict(estimate_age_s=1.0), "PreArm: Estimator not settled"),
    (dict(epv_m=2.0), "PreArm: Estimator not settled"),
    (dict(speed_m_s=2.0), "PreArm: Estimator not settled"),
    (dict(mode=Mode.AQUA_AUTO), "PreArm: AQUA_AUTO needs the water"),
    (dict(mode=Mode.STABILIZE, medium=Medium.SUBMERGED),
     "PreArm: STABILIZE can't arm under water"),
    (dict(position_ok=False, gps_ok=False), "PreArm: GUIDED needs a GPS fix"),
    (dict(eph_m=7.1), "PreArm: Position poor (eph 7.1 m)"),
    (dict(mode=Mode.AQUA_GUIDED, medium=Medium.SUBMERGED, eph_m=9.0, gps_ok=False), None),
    (dict(battery1=(0, 4.0, True)), "PreArm: Battery 1 brownout"),
    (dict(battery1=(2, 3.25, False)), "PreArm: Battery 1 critical (3.25 V)"),
    (dict(battery1=(0, 3.52, False)), "PreArm: Battery 1 low (3.52 V)"),
    (dict(battery1=(1, 3.9, False)), "PreArm: Battery 1 low (3.90 V)"),
    (dict(mode=Mode.AQUA_DEPTH_HOLD, medium=Medium.SURFACE, battery1=(2, 3.0, False)), None),
    (dict(mode=Mode.AQUA_DEPTH_HOLD, medium=Medium.SURFACE, battery2=(0, 3.2, False)),
     "PreArm: Battery 2 low (3.20 V)"),
    (dict(mode=Mode.AUTO, has_mission=False), "PreArm: No mission loaded"),
    (dict(mode=Mode.STABILIZE, throttle=0.6), "PreArm: Throttle too high"),
    (dict(mode=Mode.STABILIZE, throttle=0.6, arming_check=False), None),
    (dict(battery1=(2, 3.0, True), estimate_age_s=0.0, arming_check=False), None),
]


@pytest.mark.parametrize(("changes", "refusal"), ARMING_CASES)
def test_prearm_checks(changes, refusal):
    why = prearm_failure(_ctx(**changes))
    assert why == refusal
    assert why is None or len(why) <= 50


# --- failsafe decisions -------------------------------------------------------------------

GCS_CASES = [
    # flying, medium, mode, mission running, FS_GCS_ENABLE, FS_AQUA_GCS -> decision
    (True, Medium.AIR, Mode.GUIDED, False, 1, 0, Decision("RTL", Mode.RTL)),
    (True, Medium.AIR, Mode.AUTO, True, 1, 0, Decision("RTL", Mode.RTL)),
    (True, Medium.AIR, Mode.AUTO, True, 2, 0, Decision("continue mission")),
    (True, Medium.AIR, Mode.LOITER, False, 2, 0, Decision("RTL", Mode.RTL)),
    (True, Medium.AIR, Mode.GUIDED, False, 5, 0, Decision("LAND", Mode.LAND)),
    (True, Medium.AIR, Mode.GUIDED, False, 0, 0, Decision("warn")),
    (True, Medium.AIR, Mode.RTL, False, 1, 0, Decision("RTL")),
    (True, Medium.SURFACE, Mode.GUIDED, False, 1, 0, Decision("RTL", Mode.RTL)),  # lifting off
    (False, Medium.GROUND, Mode.GUIDED, False, 1, 0, Decision("disarm", disarm=True)),
    (False, Medium.SURFACE, Mode.AUTO, False, 1, 0, Decision("hold")),
    (False, Medium.SURFACE, Mode.AQUA_AUTO, True, 1, 0,
     Decision("hold", Mode.AQUA_DEPTH_HOLD)),
    (False, Medium.SURFACE, Mode.AQUA_DEPTH_HOLD, False, 1, 0, Decision("hold")),
    (False, Medium.SUBMERGED, Mode.AQUA_AUTO, True, 1, 0,
     Decision("finish mission, surface")),
    (False, Medium.SUBMERGED, Mode.AQUA_AUTO, True, 1, 1,
     Decision("surface", Mode.AQUA_SURFACE)),
    (False, Medium.SUBMERGED, Mode.AQUA_GUIDED, False, 1, 0,
     Decision("surface", Mode.AQUA_SURFACE)),
    (False, Medium.SUBMERGED, Mode.AQUA_SURFACE, False, 1, 1, Decision("surface")),
]


@pytest.mark.parametrize(("flying", "medium", "mode", "running", "fs", "aqua", "want"),
                         GCS_CASES)
def test_gcs_failsafe_decision(flying, medium, mode, running, fs, aqua, want):
    assert gcs_decision(flying, medium, mode, running, fs, aqua) == want


def test_battery_failsafe_decision():
    low, crit = failsafe.LOW, failsafe.CRITICAL
    assert battery_decision(1, low, 1, True, False, Mode.AUTO) == Decision("LAND", Mode.LAND)
    assert battery_decision(1, low, 2, True, False, Mode.AUTO) == Decision("RTL", Mode.RTL)
    assert battery_decision(1, crit, 2, True, False, Mode.RTL) == Decision("LAND", Mode.LAND)
    assert battery_decision(1, crit, 1, False, True, Mode.AQUA_AUTO) == Decision("warn")
    assert battery_decision(2, crit, 1, False, True, Mode.AQUA_AUTO) == \
        Decision("surface", Mode.AQUA_SURFACE)
    assert battery_decision(2, low, 1, True, False, Mode.GUIDED) == Decision("warn")
    assert battery_decision(2, low, 0, False, True, Mode.AQUA_AUTO) == Decision("warn")


# --- battery monitor ----------------------------------------------------------------------

def _reading(v: float, i: float, used: float = 0.0, brownout: bool = False) -> BatteryReading:
    return BatteryReading(v, i, v * i, v + 0.015 * i, 100.0, used, brownout, False, False)


def _settings(**changes) -> BatterySettings:
    base = dict(low_v=3.6, crt_v=3.3, low_mah=80.0, crt_mah=40.0, capacity_mah=400.0,
                voltsrc=1, timer_s=2.0, low_act=1, crt_act=1)
    base.update(changes)
    return BatterySettings(**base)


def test_battery_resistance_comes_from_the_current_step():
    mon, s = BatteryMonitor(1), _settings()
    ocv, r = 4.1, 0.015
    t = 0.0
    for k in range(100):
        i = 0.15 if k < 10 else 42.0 + (1.0 if k % 3 == 0 else -0.5)
        ocv -= 0.002 if k >= 10 else 0.0  # the OCV falls under load
        mon.update(_reading(ocv - r * i, i), s, t)
        t += 0.1
    assert mon.resistance_ohm == pytest.approx(r, rel=0.02)
    assert mon.resting_v == pytest.approx(ocv, abs=0.01)
    # a voltage step with no current step to explain it is not resistance
    mon.update(_reading(ocv - 1.0 - r * 42.5, 42.5), s, t)
    assert mon.resistance_ohm == pytest.approx(r, rel=0.02)


def test_battery_levels_need_the_timer_and_clear_with_hysteresis():
    mon, s = BatteryMonitor(2), _settings(low_v=3.3, crt_v=3.0, low_mah=0, crt_mah=0)
    changes = []
    t = 0.0

    def feed(v: float, seconds: float, brownout: bool = False) -> None:
        nonlocal t
        for _ in range(round(seconds / 0.1)):
            c = mon.update(_reading(v, 0.12, brownout=brownout), s, t)
            if c:
                changes.append((round(t, 1), c))
            t += 0.1
    feed(3.8, 1.0)
    feed(3.25, 1.5)  # shorter than the timer: nothing
    feed(3.8, 0.5)
    assert changes == []
    feed(3.25, 3.0)  # from t = 3 s: low after the 2 s timer
    assert [c for _, c in changes] == [(0, 1)] and 5.0 <= changes[0][0] <= 5.1
    feed(3.35, 3.0)  # above 3.3 but inside the 0.1 V hysteresis: stays low
    assert mon.level == failsafe.LOW
    feed(3.9, 3.0)
    assert changes[-1][1] == (1, 0)
    feed(3.9, 0.5, brownout=True)
    feed(3.9, 2.5, brownout=True)
    assert changes[-1][1] == (0, 2)


def test_battery_capacity_thresholds():
    mon, s = BatteryMonitor(1), _settings(timer_s=0.0)
    assert mon.update(_reading(4.0, 0.2, used=330.0), s, 0.0) == (0, 1)
    assert mon.update(_reading(4.0, 0.2, used=365.0), s, 0.1) == (1, 2)
    assert mon.remaining_mah == pytest.approx(35.0)


# --- parameters ---------------------------------------------------------------------------

def test_parameter_table_and_documented_defaults():
    table = ParamTable(autopilot_param_specs())
    expected = {"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 5.0, "FS_AQUA_GCS": 0,
                "BATT_LOW_VOLT": 3.6, "BATT_CRT_VOLT": 3.3, "BATT_FS_LOW_ACT": 1,
                "BATT_FS_CRT_ACT": 1, "BATT_FS_VOLTSRC": 1, "BATT2_LOW_VOLT": 3.3,
                "BATT2_CRT_VOLT": 3.0, "BATT2_FS_LOW_ACT": 1, "BATT2_FS_CRT_ACT": 1,
                "AQUA_DEPTH_MAX": 3.0, "WPNAV_SPEED": 300, "WPNAV_RADIUS": 100,
                "LAND_SPEED": 50, "RTL_ALT": 700, "DISARM_DELAY": 10, "ARMING_CHECK": 1,
                "SYSID_THISMAV": 1, "AQUA_SPEED": 0.25, "PILOT_TKOFF_ALT": 300}
    for name, value in expected.items():
        assert table[name] == pytest.approx(value), name
    for spec in autopilot_param_specs():
        assert spec.description, spec.name
    assert not table.set("FS_GCS_TIMEOUT", 1.0).accepted  # ArduPilot's range 2-120 s
    assert not table.set("FS_AQUA_GCS", 2).accepted


def test_parameter_docs_table_is_the_code(request):
    doc = (request.config.rootpath / "docs" / "autopilot.md").read_text()
    assert markdown_table() in doc


# --- mission executor with a stand-in vehicle ----------------------------------------------

class _Nav:
    """Arrives at once; remembers what it was asked."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []
        self.landed = False
        self.phase = "hold"
        self.hold_point = (0.0, 0.0, 3.0)

    def __getattr__(self, name):
        def record(*args, **kwargs):
            self.calls.append((name, *args[1:]))
            if name in ("land", "rtl"):
                self.landed = True
        return record

    def arrived(self, *args) -> bool:
        return True


class _Host:
    def __init__(self, family: str = "air") -> None:
        self.now = 0.0
        self.medium = Medium.AIR if family == "air" else Medium.SUBMERGED
        self._family = family
        self.est = type("E", (), {"position_ned_m": (0.0, 0.0, -3.0), "altitude_m": 3.0,
                                  "depth_m": -3.0})()
        self.air, self.water = _Nav(), _Nav()
        self.finite_jumps_only = False
        self.events: list = []
        self.speeds: list = []
        self.stopped: list[str] = []
        self.finished = 0

    @property
    def family(self) -> str:
        return self._family

    def item_ned(self, lat, lon):
        return (lat - 51.0) * 1e5, (lon + 1.0) * 1e5

    def home_alt_amsl(self):
        return 56.0

    @property
    def home_ned(self):
        return 0.0, 0.0

    @property
    def rtl_point(self):
        return 0.0, 0.0

    def setting(self, name):
        return {"wp_radius": 1.0, "aqua_radius": 1.0, "aqua_depth_tol": 0.2,
                "depth_max": 3.0, "rtl_alt": 7.0}[name]

    def mission_takeoff(self, alt):
        return None

    def change_speed_kind(self, kind, speed):
        self.speeds.append((kind, speed))

    def emit(self, event):
        self.events.append(event)

    def mission_stopped(self, text):
        self.stopped.append(text)

    def mission_finished(self):
        self.finished += 1

    def run(self, ex: MissionExecutor, seconds: float = 5.0) -> None:
        for _ in range(round(seconds / 0.02)):
            ex.update(self)
            self.now += 0.02


def _it(seq, cmd, z=3.0, p1=0.0, p2=0.0, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x=1,
        y=1):
    return MissionItem(seq, frame, cmd, param1=p1, param2=p2, x=x, y=y, z=z)


WP, JUMP, SPEED = M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_DO_JUMP, M.MAV_CMD_DO_CHANGE_SPEED


def test_mission_runs_items_in_order_with_jumps_and_speed_changes():
    items = [_it(0, WP), _it(1, WP), _it(2, SPEED, p1=1, p2=1.5), _it(3, WP),
             _it(4, JUMP, p1=1, p2=2), _it(5, M.MAV_CMD_DO_GRIPPER), _it(6, WP)]
    ex, host = MissionExecutor(), _Host()
    ex.load(items)
    assert ex.state == M.MISSION_STATE_NOT_STARTED
    ex.start()
    host.run(ex)
    reached = [e.seq for e in host.events if isinstance(e, ev.ItemReached)]
    assert reached == [1, 3, 1, 3, 1, 3, 6]  # the jump repeats twice, then falls through
    current = [e.seq for e in host.events if isinstance(e, ev.CurrentChanged)]
    assert current == [1, 3, 1, 3, 1, 3, 6]
    assert host.speeds == [(1, 1.5)] * 3
    assert "Item 5 DO_GRIPPER unsupported: skipped" in \
        [e.text for e in host.events if isinstance(e, ev.StatusText)]
    assert host.finished == 1 and ex.state == M.MISSION_STATE_COMPLETE
    assert sum(isinstance(e, ev.MissionFinished) for e in host.events) == 1


def test_mission_start_and_end_items():
    items = [_it(0, WP)] + [_it(k, WP) for k in range(1, 6)]
    ex, host = MissionExecutor(), _Host()
    ex.load(items)
    ex.start(2, 4)
    host.run(ex)
    assert [e.seq for e in host.events if isinstance(e, ev.ItemReached)] == [2, 3, 4]


def test_infinite_jumps_are_not_followed_when_the_mission_must_end():
    items = [_it(0, WP), _it(1, WP, z=-1.0), _it(2, JUMP, p1=1, p2=-1), _it(3, WP, z=-1.0)]
    ex, host = MissionExecutor(), _Host("water")
    ex.load(items)
    ex.start()
    host.run(ex, 1.0)
    assert host.finished == 0  # forever
    host.finite_jumps_only = True
    host.run(ex, 1.0)
    assert host.finished == 1


UNFLYABLE = [
    ("air", _it(1, M.MAV_CMD_NAV_WAYPOINT, z=-1.5),
     "Item 1 NAV_WAYPOINT z<0 needs AQUA_AUTO: stopped"),
    ("water", _it(1, M.MAV_CMD_NAV_TAKEOFF), "Item 1 NAV_TAKEOFF can't fly under water: stopped"),
    ("water", _it(1, M.MAV_CMD_NAV_LAND), "Item 1 NAV_LAND can't fly under water: stopped"),
    ("water", _it(1, M.MAV_CMD_NAV_RETURN_TO_LAUNCH),
     "Item 1 NAV_RTL can't fly under water: stopped"),
    ("water", _it(1, WP, z=2.0), "Item 1 NAV_WAYPOINT z>0 needs AUTO: stopped"),
    ("water", _it(1, WP, z=-3.5), "Item 1 NAV_WAYPOINT below AQUA_DEPTH_MAX: stopped"),
    ("air", _it(1, WP, frame=M.MAV_FRAME_LOCAL_NED),
     "Item 1 NAV_WAYPOINT: frame 1 unsupported; stopped"),
    ("air", _it(1, M.MAV_CMD_NAV_DELAY, p1=-1),
     "Item 1 NAV_DELAY time of day unsupported: stopped"),
    ("air", _it(1, JUMP, p1=9), "Item 1 DO_JUMP: no item 9; stopped"),
]


@pytest.mark.parametrize(("family", "bad", "text"), UNFLYABLE)
def test_an_item_the_medium_cannot_fly_stops_the_mission(family, bad, text):
    ex, host = MissionExecutor(), _Host(family)
    ex.load([_it(0, WP), bad, _it(2, WP)])
    ex.start()
    host.run(ex, 0.5)
    assert host.stopped == [text]
    assert ev.StatusText(ev.WARNING, text) in host.events
    assert not ex.running and ex.state == M.MISSION_STATE_PAUSED
    assert len(text) <= 50


def test_statustext_fit():
    assert fit("x" * 40) == "x" * 40
    assert fit("Item 12 NAV_LOITER_TIME can't fly under water: stopped") == \
        "Item 12 LOITER_TIME can't fly under water: stopped"
    assert len(fit("y" * 80)) == 50
