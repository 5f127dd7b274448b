"""Failsafes: the GCS link, each battery, the maximum depth. Monitors hold the state; the
decisions are pure functions; the autopilot applies them (one STATUSTEXT, one mode change, no
re-trigger while the condition lasts; cleared when the condition clears, the mode is not
restored, as in ArduPilot).

GCS link. The MAVLink layer reports every GCS HEARTBEAT with the link it came in on ("2g4",
"40m", "wired") and its sender. The failsafe fires when no link has heard a GCS for
FS_GCS_TIMEOUT (never before the first heartbeat, and only while armed). In a SITL sped up
(``GcsMonitor(scale_by_period=True)``) each ground station's timeout is FS_GCS_TIMEOUT of its
own heartbeat periods if that is longer: a client that beats at 1 Hz of wall time (MAVProxy,
MAVSDK, QGroundControl) is 10 simulated seconds between beats at 10x, and is lost only after
FS_GCS_TIMEOUT of them, 5 s of its wall time as at real time; a ground station that beats once
per simulated second (ours) keeps FS_GCS_TIMEOUT simulated seconds at any speedup. The period
is the shortest of the last ``PERIOD_SAMPLES`` intervals between its beats on that link (a
lost heartbeat only lengthens one), and ``assumed_period_s`` until two have come. Losing only
the 2.4 GHz link (dead within centimetres of water) while the 40 MHz or the wired link still
hears the GCS is normal under water and is no failsafe. The action depends on where the vehicle is:

- flying (aerial mode, not landed): FS_GCS_ENABLE 0 warn, 1 (and 3, 4) RTL, 2 continue the
  mission in AUTO else RTL, 5 LAND;
- landed on the ground: disarm;
- floating: hold (AQUA_AUTO, AQUA_GUIDED, AQUA_MANUAL -> AQUA_DEPTH_HOLD, which floats at the
  surface); otherwise nothing but the STATUSTEXT;
- submerged: FS_AQUA_GCS 0 finishes the AQUA_AUTO mission, which ends at the surface (outside
  AQUA_AUTO it surfaces at once), 1 AQUA_SURFACE at once.

Batteries. Battery 1 (BATT_*) is the aerial LiPo, battery 2 (BATT2_*) the aquatic NiMH. Each is
judged on its raw or sag-compensated voltage (BATTn_FS_VOLTSRC) and its remaining capacity;
a voltage threshold must be crossed for BATT_LOW_TIMER, a capacity threshold acts at once (as
ArduPilot's); brownout counts as critical (after the timer: a touchdown's spike passes).
The low and critical failsafes act on the system the battery powers, while it is in use: the
LiPo while flying (1 LAND, 2 RTL), the NiMH while in the water in an aquatic mode (1 and 2:
AQUA_SURFACE). Otherwise they only warn. A level clears once its condition has been false
(with 0.1 V of hysteresis) for BATT_LOW_TIMER.

Sag compensation: resting voltage = terminal + I·R, R fitted online by least squares to
the voltage's changes against the current's between successive readings (10 Hz), with a 30 s
memory: the takeoff's 0.15 -> 42 A step alone gives R to a few per cent. ArduPilot's filter
(``AP_BattMonitor_Backend::update_resistance_estimate``: the deviation of V and I from their
0.5 s low-passes) was tried first: under this vehicle's constant-power hover load the LiPo's
falling open-circuit voltage raises the current too, and that filter takes the trend for
resistance: R drifted 20 % high in 10 s and, at the end of the discharge where the OCV falls
0.3 V in 2 s, 70 % high, which held the sag-compensated voltage above 3.6 V until the cell was
empty. Successive differences are free of that bias (the OCV's trend does not correlate with
the current's control noise), and the step dominates the sums. Once fitted, a reading whose
change implies a resistance below 0 or above 3 R + 0.05 ohm is left out (a voltage step the
current does not explain, e.g. a pack swapped or a glitch, is not resistance).

Power limit. The monitor also says how much power the pack can give (``max_power_w``): a
source of EMF E behind R delivers at most E'^2 / 4R (E' = E - I_c R with I_c the constant
current of the avionics beside the load), at terminal voltage E'/2; asked for more it browns
out. The autopilot keeps the aquatic thrusters under AQUA_BAT_PWR_PCT of it
(``control.AquaticController.power_limit_w``), so a healthy pack never browns out in normal
manoeuvres and a brownout stays what it means: a pack that is empty or failing.

Depth. Deeper than AQUA_DEPTH_MAX (> 0) -> AQUA_SURFACE; clears 0.25 m shallower.

A liquid the vehicle does not float in (heavier than the oil of the pipe): at the surface the
heave thruster holds it up on the NiMH, so an empty NiMH means sinking, not floating
(``sinking_nimh_decision``). Low: surface as usual (an aerial mode holding the surface only
warns). Critical: if the LiPo is not low, take off (surfacing first if under) and RTL, out of
the liquid; with the LiPo low too it can only surface and hold as long as the NiMH lasts, and
says so. A failed heave thruster is not detected: the vehicle would sink.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from firmware_sim.autopilot.modes import MODES, Mode
from firmware_sim.autopilot.params import (
    ACTION_NONE,
    ACTION_RTL,
    FS_EKF_ALT_HOLD,
    FS_EKF_LAND_EVEN_STABILIZE,
    FS_GCS_DISABLED,
    FS_GCS_LAND,
    FS_GCS_RTL_OR_CONTINUE,
)
from protocols.vocabulary import Medium

if TYPE_CHECKING:
    from firmware_sim.vehicle.battery import BatteryReading

RES_TIME_CONSTANT_S = 30.0  # memory of the resistance fit
RES_MIN_EXCITATION_A2 = 0.01  # Σ ΔI² needed before the fit is used (A²)
RES_OUTLIER_FACTOR = 3.0  # once fitted, a step implying more than 3 R (+ 0.05 ohm) is ignored
VOLT_HYSTERESIS_V = 0.1
DEPTH_CLEAR_M = 0.25

OK, LOW, CRITICAL = 0, 1, 2
LEVEL_NAMES = ("ok", "low", "critical")


PERIOD_SAMPLES = 4
# Ground stations remembered: a flood of GCS heartbeats from made-up system ids must not grow
# the table the failsafe reads every step. The one heard longest ago makes room.
MAX_GCS_SOURCES = 16
GcsSource = tuple[str, int, int]  # (link, system, component) of a ground station's heartbeats


class GcsMonitor:
    """When each ground station last beat on each link, and how often it beats there."""

    __slots__ = ("_intervals", "assumed_period_s", "last", "last_by_source", "scale_by_period")

    def __init__(self, scale_by_period: bool = False, assumed_period_s: float = 1.0) -> None:
        self.scale_by_period = scale_by_period
        self.assumed_period_s = assumed_period_s
        self.last: dict[str, float] = {}  # link -> the latest GCS heartbeat on it
        self.last_by_source: dict[GcsSource, float] = {}
        self._intervals: dict[GcsSource, list[float]] = {}

    def heartbeat(self, link: str, now: float, system: int = 255, component: int = 190
                  ) -> None:
        source = (link, system, component)
        before = self.last_by_source.get(source)
        if before is None and len(self.last_by_source) >= MAX_GCS_SOURCES:
            oldest = min(self.last_by_source, key=self.last_by_source.__getitem__)
            del self.last_by_source[oldest]
            self._intervals.pop(oldest, None)
        if before is not None and now > before:
            recent = self._intervals.setdefault(source, [])
            recent.append(now - before)
            del recent[:-PERIOD_SAMPLES]
        self.last_by_source[source] = now
        self.last[link] = now

    @property
    def ever_heard(self) -> bool:
        return bool(self.last)

    def period_s(self, source: GcsSource) -> float:
        """``source``'s heartbeat period: its shortest recent interval."""
        recent = self._intervals.get(source)
        return min(recent) if recent else self.assumed_period_s

    def time_scale(self, source: GcsSource) -> float:
        """Simulated seconds per second of ``source``'s own time: its heartbeat period when
        sped up (at least 1), else 1. The vehicle's timers that wait on a ground station
        (this failsafe, a mission upload's re-request and give-up) stretch by it."""
        if not self.scale_by_period:
            return 1.0
        return max(1.0, self.period_s(source))

    def timeout_s(self, source: GcsSource, fs_gcs_timeout_s: float) -> float:
        """How long ``source`` may be silent before it counts as lost (module docstring)."""
        return fs_gcs_timeout_s * self.time_scale(source)

    def lost(self, now: float, fs_gcs_timeout_s: float) -> bool:
        """True once a GCS was heard and every one has been silent past its timeout."""
        return bool(self.last_by_source) and all(
            now - t >= self.timeout_s(src, fs_gcs_timeout_s)
            for src, t in self.last_by_source.items())

    def silence_s(self, now: float) -> float:
        """Time since the most recent GCS heartbeat on any link (inf before the first)."""
        return now - max(self.last.values()) if self.last else math.inf


@dataclass
class BatterySettings:
    """One battery's failsafe parameters in SI (V, mAh, s)."""

    low_v: float
    crt_v: float
    low_mah: float
    crt_mah: float
    capacity_mah: float
    voltsrc: int
    timer_s: float
    low_act: int
    crt_act: int


class BatteryMonitor:
    """Resistance / resting-voltage estimate and the timed low / critical levels."""

    __slots__ = ("_clear_since", "_cond_since", "_i_filt", "_s_ii", "_s_vi", "_t_last",
                 "_v_filt", "brownout", "current_a", "index", "level", "remaining_mah",
                 "resistance_ohm", "resting_v", "used_v", "voltage_v")

    def __init__(self, index: int) -> None:
        self.index = index
        self.level = OK
        self.resistance_ohm = 0.0
        self.voltage_v = self.resting_v = self.used_v = math.nan
        self.current_a = 0.0
        self.remaining_mah = math.inf
        self.brownout = False
        self._v_filt: float | None = None
        self._i_filt = 0.0
        self._s_vi = self._s_ii = 0.0
        self._t_last: float | None = None
        self._cond_since: list[float | None] = [None, None, None]
        self._clear_since: float | None = None

    def _resistance(self, v: float, i: float, now: float) -> None:
        """R = Σ(-ΔV ΔI) / Σ(ΔI²) over successive readings, with a RES_TIME_CONSTANT_S memory:
        a least-squares fit of the sag to the current's changes (module docstring)."""
        last_v, last_i, last_t = self._v_filt, self._i_filt, self._t_last
        self._v_filt, self._i_filt, self._t_last = v, i, now
        if last_v is None or last_t is None or i <= 0.0:
            return
        dv, di = v - last_v, i - last_i
        if di == 0.0:
            return
        if self._s_ii > RES_MIN_EXCITATION_A2:
            implied = -dv / di
            if not 0.0 <= implied <= RES_OUTLIER_FACTOR * self.resistance_ohm + 0.05:
                return  # a voltage step the current does not explain is not resistance
        keep = math.exp(-max(now - last_t, 0.0) / RES_TIME_CONSTANT_S)
        self._s_vi = keep * self._s_vi - dv * di
        self._s_ii = keep * self._s_ii + di * di
        if self._s_ii > RES_MIN_EXCITATION_A2 and self._s_vi > 0.0:
            self.resistance_ohm = self._s_vi / self._s_ii

    def max_power_w(self, constant_current_a: float = 0.0) -> float:
        """The most power (W) the pack can deliver to a load beside ``constant_current_a``:
        E'^2 / 4R with E' = resting voltage - I_c R (inf until R has been fitted)."""
        r = self.resistance_ohm
        if not r > 0.0 or not math.isfinite(self.resting_v):
            return math.inf
        e = self.resting_v - constant_current_a * r
        return e * e / (4.0 * r) if e > 0.0 else 0.0

    def update(self, reading: BatteryReading, s: BatterySettings, now: float
               ) -> tuple[int, int] | None:
        """Take one reading; (old, new) level when it changes, else None."""
        v, i = float(reading.voltage_v), float(reading.current_a)
        self._resistance(v, i, now)
        self.voltage_v, self.current_a = v, i
        self.resting_v = v + i * self.resistance_ohm
        self.used_v = self.resting_v if s.voltsrc == 1 else v
        self.brownout = bool(reading.brownout)
        if s.capacity_mah > 0.0:
            self.remaining_mah = s.capacity_mah - float(reading.consumed_mah)
        vu, rem = self.used_v, self.remaining_mah
        # Voltages (and a brownout) must hold for the timer: a sag or a glitch passes. The
        # coulomb count never bounces back, so a capacity threshold acts at once, as in
        # ArduPilot (AP_BattMonitor_Backend::update_failsafes): BATT_CRT_MAH and BATT_LOW_MAH
        # are sized for a landing that starts when they are crossed (land_reserve.py).
        crt_mah = s.crt_mah > 0.0 and rem < s.crt_mah
        low_mah = crt_mah or (s.low_mah > 0.0 and rem < s.low_mah)
        crt_v = self.brownout or (s.crt_v > 0.0 and vu < s.crt_v)
        low_v = crt_v or (s.low_v > 0.0 and vu < s.low_v)
        timed, at_once = (False, low_v, crt_v), (False, low_mah, crt_mah)
        old = self.level
        new = old
        for lvl in (CRITICAL, LOW):  # escalate at once, or after the timer
            since = self._cond_since[lvl]
            if not timed[lvl]:
                since = None
            elif since is None:
                since = now
            self._cond_since[lvl] = since
            held = since is not None and now - since >= s.timer_s
            if lvl > new and (at_once[lvl] or held):
                new = lvl
        low = low_v or low_mah
        if new == old and old > OK:  # clear (with hysteresis) after the timer
            margin = VOLT_HYSTERESIS_V
            if old == CRITICAL:
                clear = not self.brownout and (s.crt_v <= 0.0 or vu > s.crt_v + margin) and \
                    (s.crt_mah <= 0.0 or rem > s.crt_mah)
            else:
                clear = (s.low_v <= 0.0 or vu > s.low_v + margin) and \
                    (s.low_mah <= 0.0 or rem > s.low_mah)
            if clear:
                if self._clear_since is None:
                    self._clear_since = now
                if now - self._clear_since >= s.timer_s:
                    new = LOW if (old == CRITICAL and low) else OK
            else:
                self._clear_since = None
        if new != old:
            self._clear_since = None
            self.level = new
            return old, new
        return None


@dataclass(frozen=True)
class Decision:
    """What a failsafe does: ``action`` (for FailsafeTriggered and the STATUSTEXT), the mode
    to switch to (None: stay), and whether to disarm."""

    action: str
    mode: Mode | None = None
    disarm: bool = False


def gcs_decision(flying: bool, medium: Medium, mode: Mode, mission_running: bool,
                 fs_gcs_enable: int, fs_aqua_gcs: int) -> Decision:
    """The GCS failsafe's action (module docstring table)."""
    if flying:
        if fs_gcs_enable == FS_GCS_DISABLED:
            return Decision("warn")
        if fs_gcs_enable == FS_GCS_LAND:
            return Decision("LAND", None if mode == Mode.LAND else Mode.LAND)
        if fs_gcs_enable == FS_GCS_RTL_OR_CONTINUE and mode == Mode.AUTO and mission_running:
            return Decision("continue mission")
        if mode in (Mode.RTL, Mode.LAND):
            return Decision(mode.name)
        return Decision("RTL", Mode.RTL)
    if medium == Medium.SUBMERGED:
        if fs_aqua_gcs == 0 and mode == Mode.AQUA_AUTO and mission_running:
            return Decision("finish mission, surface")
        return Decision("surface", None if mode == Mode.AQUA_SURFACE else Mode.AQUA_SURFACE)
    if medium == Medium.SURFACE:
        if mode in (Mode.AQUA_AUTO, Mode.AQUA_GUIDED, Mode.AQUA_MANUAL):
            return Decision("hold", Mode.AQUA_DEPTH_HOLD)
        return Decision("hold")
    return Decision("disarm", disarm=True)


EKF_CHECK_PERIOD_S = 0.1  # ArduCopter's ekf_check runs at 10 Hz ...
EKF_CHECK_ITERATIONS = 10  # ... and fires after 10 bad checks in a row: 1 s
# How long a position lost still counts, as an EKF's inertial dead reckoning carries it for a
# while: longer than the receiver's reacquisition after the antenna leaves the water (3 s).
EKF_DEAD_RECKONING_S = 5.0


class EkfMonitor:
    """ArduCopter's ``ekf_check``: every EKF_CHECK_PERIOD_S a check counts up while the
    estimate is bad and down while it is good; at EKF_CHECK_ITERATIONS the failsafe fires, and
    it clears when the count is back at zero. Only while armed, with the failsafe enabled and
    after the estimator has had a position (an origin); otherwise it is reset."""

    __slots__ = ("bad", "count", "next_s")

    def __init__(self) -> None:
        self.count = 0
        self.bad = False
        self.next_s = -math.inf

    def update(self, over: bool, active: bool, now: float) -> bool | None:
        """One step at ``now`` (s): True when the failsafe fires, False when it clears, None
        otherwise. ``over``: the estimate is bad now; ``active``: the check applies."""
        if not active:
            was = self.bad
            self.count, self.bad, self.next_s = 0, False, -math.inf
            return False if was else None
        if now + 1e-9 < self.next_s:
            return None
        self.next_s = now + EKF_CHECK_PERIOD_S
        if over:
            if not self.bad:
                self.count += 1
                if self.count >= EKF_CHECK_ITERATIONS:
                    self.count = EKF_CHECK_ITERATIONS
                    self.bad = True
                    return True
        elif self.count > 0:
            self.count -= 1
            if self.bad and self.count == 0:
                self.bad = False
                return False
        return None


def ekf_over_threshold(position_ratio: float, velocity_ratio: float, position_ok: bool,
                       thresh: float) -> bool:
    """ArduCopter's ``ekf_over_threshold`` on what this estimator has: the GPS position and
    velocity innovations' test ratios (|innovation| over the gate, ``Estimate``) both at or
    over ``thresh`` (ArduCopter: two of compass, velocity and position; this estimator has no
    compass innovation), or no position estimate at all."""
    if thresh <= 0.0:
        return False
    return (position_ratio >= thresh and velocity_ratio >= thresh) or not position_ok


def ekf_decision(flying: bool, mode: Mode, action: int) -> Decision:
    """The estimator failsafe's action: in flight, in a mode that needs a position (or any
    aerial mode with FS_EKF_ACTION 3), LAND or ALT_HOLD; elsewhere a warning (in the water
    dead reckoning is the position, and on the ground there is nothing to fly)."""
    if not flying:
        return Decision("warn")
    if mode == Mode.LAND:
        return Decision("LAND")
    if not MODES[mode].needs_position and action != FS_EKF_LAND_EVEN_STABILIZE:
        return Decision("warn")
    if action == FS_EKF_ALT_HOLD:
        return Decision("ALT_HOLD", Mode.ALT_HOLD)
    return Decision("LAND", Mode.LAND)


def battery_decision(index: int, level: int, act: int, flying: bool, in_water_use: bool,
                     mode: Mode) -> Decision:
    """A battery level was reached: battery 1 acts while flying, battery 2 while the aquatic
    system is in use in the water; elsewhere it warns."""
    if act == ACTION_NONE:
        return Decision("warn")
    if index == 1 and flying:
        if act == ACTION_RTL and level == LOW:
            return Decision("RTL", None if mode in (Mode.RTL, Mode.LAND) else Mode.RTL)
        return Decision("LAND", None if mode == Mode.LAND else Mode.LAND)
    if index == 2 and in_water_use:
        return Decision("surface", None if mode == Mode.AQUA_SURFACE else Mode.AQUA_SURFACE)
    return Decision("warn")


TAKEOFF_RTL = "take off, RTL"


def sinking_nimh_decision(level: int, act: int, lipo_ok: bool, water_family: bool,
                          mode: Mode) -> Decision:
    """Battery 2 reached ``level`` while the heave thruster holds a vehicle that does not
    float in this liquid (module docstring). ``lipo_ok``: battery 1 is not low;
    ``water_family``: an aquatic mode (else an aerial mode holding the surface after a
    splashdown). The takeoff's mode changes are the autopilot's (Decision.mode None)."""
    if act == ACTION_NONE:
        return Decision("warn")
    if level >= CRITICAL and lipo_ok:
        return Decision(TAKEOFF_RTL)
    if not water_family:
        return Decision("hold the surface")
    return Decision("surface", None if mode == Mode.AQUA_SURFACE else Mode.AQUA_SURFACE)
