"""The failsafes on board: which there are, in what order they act, what each does where the
vehicle is (``ACTIONS``, the table docs/autopilot.md shows), and the code that watches and
applies them (``Failsafes``). The monitors and the decisions, pure functions of where the
vehicle is and the parameters, are ``failsafe.py``'s; the mode changes go through the mode
machine (``mode_machine.Trigger.FS_*``).

Priority. Each 50 Hz step the failsafes are evaluated in ``PRIORITY`` order: the batteries
(their readings come at 10 Hz, the LiPo's first), the GCS link, the fence, the estimator
(EKF), the depth. Each sees the mode the ones before it left, so when two fire in the same
step the later one's mode change is the one that stays: the estimator's LAND over the
fence's RTL (an RTL needs the position the estimator no longer has), the depth limit last,
above all (a vehicle too deep is surfaced whatever else happened). A failsafe fires once
when its condition begins, acts only while armed, and clears when the condition clears; the
mode is not restored (ArduPilot's way).
A decision keeps a mode at least as safe as its own: the GCS and a low LiPo leave RTL and
LAND as they are, the surfacing ones leave AQUA_SURFACE. The fence does not: its FENCE_ACTION
is flown even out of a battery failsafe's LAND, as ArduPilot does.

The estimator failsafe is ArduCopter's ``ekf_check`` (``failsafe.EkfMonitor``): at 10 Hz,
bad when the estimate has had no horizontal position for EKF_DEAD_RECKONING_S (no GPS in the
air; under water dead reckoning is one) or when the GPS position and velocity innovations'
test ratios are both at FS_EKF_THRESH or over; 1 s of it fires, and it clears when as many
good checks have passed.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

from firmware_sim.autopilot import failsafe, fence, guidance
from firmware_sim.autopilot.events import (
    CRITICAL,
    INFO,
    WARNING,
    FailsafeCleared,
    FailsafeTriggered,
    StatusText,
)
from firmware_sim.autopilot.failsafe import LEVEL_NAMES, BatteryMonitor, BatterySettings, Decision
from firmware_sim.autopilot.mode_machine import FAILSAFE_TRIGGERS, Trigger
from firmware_sim.autopilot.modes import WATER, Mode
from protocols.vocabulary import Medium

if TYPE_CHECKING:
    from firmware_sim.autopilot.autopilot import Autopilot
    from firmware_sim.estimation.estimator import Estimate

__all__ = ["ACTIONS", "PRIORITY", "Failsafe", "Failsafes", "FsTakeoff", "Response", "Where",
           "markdown_table"]


class Failsafe(StrEnum):
    """The failsafes, in ``PRIORITY`` order; the value is FailsafeTriggered's ``kind``."""

    BATTERY1_LOW = "battery1_low"  # the aerial LiPo (BATT_*)
    BATTERY1_CRITICAL = "battery1_critical"
    BATTERY2_LOW = "battery2_low"  # the aquatic NiMH (BATT2_*)
    BATTERY2_CRITICAL = "battery2_critical"
    GCS = "gcs"  # no GCS heartbeat on any link for FS_GCS_TIMEOUT
    FENCE = "fence"  # FENCE_TYPE's limits and the uploaded zones
    EKF = "ekf"  # the estimate bad for 1 s (FS_EKF_THRESH): no position, or GPS disagreeing
    DEPTH = "depth"  # deeper than AQUA_DEPTH_MAX


PRIORITY: tuple[Failsafe, ...] = tuple(Failsafe)


class Where(enum.Enum):
    """Where the vehicle is, as the failsafes tell it apart."""

    FLYING = "flying"  # an aerial mode, not landed
    GROUND = "on the ground"
    SURFACE = "floating"
    SUBMERGED = "under water"


@dataclass(frozen=True)
class Response:
    """What a failsafe does somewhere: ``does`` for the docs, ``modes`` the modes it can
    switch to there at once (None: it stays in its mode). A test runs the decisions over
    their inputs and checks each lands in its cell's ``modes``."""

    does: str
    modes: frozenset[Mode | None]


def _r(does: str, *modes: Mode | None) -> Response:
    return Response(does, frozenset(modes))


_WARN = _r("warn", None)
_NOT_IN_WATER = _r("cannot happen (not in the water)", None)
_SURFACE = "AQUA_SURFACE (in it: stays)"
_LIPO = {Where.GROUND: _WARN, Where.SURFACE: _WARN, Where.SUBMERGED: _WARN}
# Where it sinks and the heave thruster holds the surface on the NiMH (docs/autopilot.md,
# "Liquids it does not float in"): a critical NiMH takes off on the LiPo, a low one holds on.
_NIMH_LOW = ("aquatic mode: BATT2_FS_LOW_ACT 0 warn, else " + _SURFACE + "; aerial mode: "
             "warn (where it sinks and the heave holds it: hold the surface)")
_NIMH_CRT = ("aquatic mode: BATT2_FS_CRT_ACT 0 warn, else " + _SURFACE + "; aerial mode: "
             "warn. Where it sinks and the heave holds it, the LiPo not low: {first}GUIDED, "
             "take off to PILOT_TKOFF_ALT, RTL (the LiPo low: surface, hold on)")

ACTIONS: dict[Failsafe, dict[Where, Response]] = {
    Failsafe.BATTERY1_LOW: {
        Where.FLYING: _r("BATT_FS_LOW_ACT 0 warn, 1 LAND, 2 RTL; in LAND (2: or RTL) stays",
                         None, Mode.LAND, Mode.RTL),
        **_LIPO},
    Failsafe.BATTERY1_CRITICAL: {
        Where.FLYING: _r("BATT_FS_CRT_ACT 0 warn, else LAND (in it: stays)", None, Mode.LAND),
        **_LIPO},
    Failsafe.BATTERY2_LOW: {
        Where.FLYING: _WARN, Where.GROUND: _WARN,
        Where.SURFACE: _r(_NIMH_LOW, None, Mode.AQUA_SURFACE),
        Where.SUBMERGED: _r(_NIMH_LOW, None, Mode.AQUA_SURFACE)},
    Failsafe.BATTERY2_CRITICAL: {
        Where.FLYING: _WARN, Where.GROUND: _WARN,
        Where.SURFACE: _r(_NIMH_CRT.format(first=""), None, Mode.AQUA_SURFACE, Mode.GUIDED),
        Where.SUBMERGED: _r(_NIMH_CRT.format(first="AQUA_SURFACE, once surfaced "),
                            None, Mode.AQUA_SURFACE)},
    Failsafe.GCS: {
        Where.FLYING: _r("FS_GCS_ENABLE 0 warn, 1 (3, 4) RTL, 2 continue the AUTO mission "
                         "else RTL, 5 LAND; 1 to 4 in RTL or LAND: stays",
                         None, Mode.RTL, Mode.LAND),
        Where.GROUND: _r("disarm", None),
        Where.SURFACE: _r("hold: AQUA_AUTO, AQUA_GUIDED, AQUA_MANUAL -> AQUA_DEPTH_HOLD; "
                          "other modes stay", None, Mode.AQUA_DEPTH_HOLD),
        Where.SUBMERGED: _r("FS_AQUA_GCS 0: finish the AQUA_AUTO mission (it ends at the "
                            "surface), else AQUA_SURFACE; 1: " + _SURFACE,
                            None, Mode.AQUA_SURFACE)},
    Failsafe.FENCE: {
        Where.FLYING: _r("FENCE_ACTION 0 report, 1 and 3 RTL, 2 and 5 LAND, 4 BRAKE (in it: "
                         "stays)", None, Mode.RTL, Mode.LAND, Mode.BRAKE),
        Where.GROUND: _r("report", None),
        Where.SURFACE: _r("aquatic mode: FENCE_ACTION 0 report, else " + _SURFACE +
                          "; aerial mode: report", None, Mode.AQUA_SURFACE),
        Where.SUBMERGED: _r("aquatic mode: FENCE_ACTION 0 report, else " + _SURFACE +
                            "; aerial mode: report", None, Mode.AQUA_SURFACE)},
    Failsafe.EKF: {
        Where.FLYING: _r("in a mode that needs a position: FS_EKF_ACTION 1 LAND, 2 ALT_HOLD, "
                         "3 LAND (3: in any aerial mode); in LAND: stays; else warn",
                         None, Mode.LAND, Mode.ALT_HOLD),
        Where.GROUND: _WARN,
        Where.SURFACE: _r("warn (dead reckoning is the position in the water)", None),
        Where.SUBMERGED: _r("warn (dead reckoning is the position in the water)", None)},
    Failsafe.DEPTH: {
        Where.FLYING: _NOT_IN_WATER, Where.GROUND: _NOT_IN_WATER,
        Where.SURFACE: _r(_SURFACE, None, Mode.AQUA_SURFACE),
        Where.SUBMERGED: _r(_SURFACE, None, Mode.AQUA_SURFACE)},
}


def markdown_table() -> str:
    """``PRIORITY`` and ``ACTIONS`` as docs/autopilot.md shows them (a test keeps them equal)."""
    head = "| priority | failsafe (kind) | " + " | ".join(w.value for w in Where) + " |"
    lines = [head, "| --- | --- | " + " | ".join("---" for _ in Where) + " |"]
    for rank, fs in enumerate(PRIORITY, 1):
        cells = " | ".join(ACTIONS[fs][w].does for w in Where)
        lines.append(f"| {rank} | `{fs.value}` | {cells} |")
    return "\n".join(lines)


class FsTakeoff(StrEnum):
    """The sinking NiMH's way out (battery 2 critical where the heave holds the surface)."""

    NONE = ""
    SURFACING = "surface"  # AQUA_SURFACE first; the takeoff once surfaced
    CLIMBING = "climb"  # GUIDED, taking off; RTL once at the takeoff height


class Failsafes:
    """The failsafes' state on one autopilot, and their checks (module docstring)."""

    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap
        # fired and not cleared; the fence is not counted (its breach is the geofence's)
        self.active: set[Failsafe] = set()
        self.takeoff = FsTakeoff.NONE
        self.ekf = failsafe.EkfMonitor()
        self.position_lost_s: float | None = None  # when position_ok() last became false

    @property
    def critical(self) -> bool:
        """A failsafe other than the fence is active (MAV_STATE_CRITICAL)."""
        return bool(self.active)

    def pilot_took_over(self) -> None:
        """A mode change not a failsafe's: the sinking-NiMH takeoff is no longer ours."""
        self.takeoff = FsTakeoff.NONE

    # ------------------------------------------------------------------ acting
    def _apply(self, kind: Failsafe, decision: Decision, text: str, severity: int) -> None:
        ap = self.ap
        ap.emit(StatusText(severity, text))
        ap.emit(FailsafeTriggered(kind.value, decision.action))
        if decision.disarm:
            ap.disarm_now("failsafe")
        elif decision.mode is not None:
            ap.modes.fire(FAILSAFE_TRIGGERS[decision.mode], kind=kind.value)

    def check(self, est: Estimate, now: float) -> None:
        """The GCS link, the fence, the estimator and the depth, in ``PRIORITY`` order (the
        batteries: ``battery_changed``)."""
        self._check_gcs(now)
        self._check_fence(est)
        self._check_ekf(est, now)
        self._check_depth(est)

    def _check_ekf(self, est: Estimate, now: float) -> None:
        ap, p = self.ap, self.ap.params_si
        thresh = p["FS_EKF_THRESH"]
        if ap.position_ok():
            self.position_lost_s = None
        elif self.position_lost_s is None:
            self.position_lost_s = now
        # As an EKF dead-reckons on its inertial sensors for a while after losing GPS, a
        # position lost for less than EKF_DEAD_RECKONING_S still counts (a takeoff from the
        # water waits a few seconds for the receiver to reacquire).
        kept = self.position_lost_s is None or \
            now - self.position_lost_s < failsafe.EKF_DEAD_RECKONING_S
        over = failsafe.ekf_over_threshold(est.position_ratio, est.velocity_ratio, kept,
                                           thresh)
        change = self.ekf.update(over, ap.armed and thresh > 0.0 and est.has_origin, now)
        if change is True:
            self.active.add(Failsafe.EKF)
            d = failsafe.ekf_decision(ap.flying, ap.mode, int(p["FS_EKF_ACTION"]))
            self._apply(Failsafe.EKF, d, f"EKF variance: {d.action}", CRITICAL)
        elif change is False and Failsafe.EKF in self.active:
            self.active.discard(Failsafe.EKF)
            ap.emit(StatusText(INFO, "EKF variance cleared"))
            ap.emit(FailsafeCleared(Failsafe.EKF.value))

    def _check_gcs(self, now: float) -> None:
        ap, p = self.ap, self.ap.params_si
        lost = ap.gcs.lost(now, p["FS_GCS_TIMEOUT"])
        active = Failsafe.GCS in self.active
        if lost and not active:
            self.active.add(Failsafe.GCS)
            if ap.armed:
                d = failsafe.gcs_decision(ap.flying, ap.medium, ap.mode, ap.mission.running,
                                          int(p["FS_GCS_ENABLE"]), int(p["FS_AQUA_GCS"]))
                if d.action == "finish mission, surface":
                    ap.finite_jumps_only = True
                self._apply(Failsafe.GCS, d, f"Failsafe GCS lost: {d.action}", CRITICAL)
        elif not lost and active:
            self.active.discard(Failsafe.GCS)
            ap.finite_jumps_only = False
            ap.emit(StatusText(INFO, "GCS link restored"))
            ap.emit(FailsafeCleared(Failsafe.GCS.value))

    def _check_depth(self, est: Estimate) -> None:
        ap = self.ap
        limit = ap.params_si["AQUA_DEPTH_MAX"]
        deep = limit > 0.0 and est.in_water and est.depth_m > limit
        active = Failsafe.DEPTH in self.active
        if deep and not active:
            self.active.add(Failsafe.DEPTH)
            if ap.armed:
                to = None if ap.mode == Mode.AQUA_SURFACE else Mode.AQUA_SURFACE
                self._apply(Failsafe.DEPTH, Decision("surface", to),
                            f"Max depth {limit:.1f} m exceeded: surfacing", CRITICAL)
        elif active and (limit <= 0.0 or est.depth_m < limit - failsafe.DEPTH_CLEAR_M):
            self.active.discard(Failsafe.DEPTH)
            ap.emit(FailsafeCleared(Failsafe.DEPTH.value))

    def _check_fence(self, est: Estimate) -> None:
        ap = self.ap
        if not ap.fence_enabled:
            return
        new, cleared = ap.geofence.update(est, ap.fence_limits(), ap.home_ned)
        if cleared:
            ap.emit(StatusText(INFO, "Fence breach cleared"))
            ap.emit(FailsafeCleared(Failsafe.FENCE.value))
        if not new:
            return
        text = f"Fence breach: {', '.join(sorted(new))}"
        action = int(ap.params_si["FENCE_ACTION"])
        if not ap.armed or not (ap.flying or ap.family == WATER):
            ap.emit(StatusText(CRITICAL, text))
            return
        if ap.family == WATER:
            to = None if action == fence.ACTION_REPORT or ap.mode == Mode.AQUA_SURFACE \
                else Mode.AQUA_SURFACE
            self._apply(Failsafe.FENCE, Decision("surface" if to else "report", to), text,
                        CRITICAL)
            return
        target = fence.air_action(action, hasattr(Mode, "BRAKE"))
        to = None if target is None else Mode[target]
        if to == ap.mode:
            to = None
        self._apply(Failsafe.FENCE, Decision(target.lower() if target else "report", to),
                    text, CRITICAL)

    # ------------------------------------------------------------------ batteries
    def battery_changed(self, mon: BatteryMonitor, s: BatterySettings,
                        change: tuple[int, int]) -> None:
        """Battery ``mon`` went from one level to another (``BatteryMonitor.update``)."""
        ap = self.ap
        old, new = change
        kind_low = Failsafe(f"battery{mon.index}_low")
        kind_crt = Failsafe(f"battery{mon.index}_critical")
        if new < old:  # cleared
            for level, kind in ((failsafe.CRITICAL, kind_crt), (failsafe.LOW, kind_low)):
                if new < level <= old and kind in self.active:
                    self.active.discard(kind)
                    ap.emit(FailsafeCleared(kind.value))
            return
        kind = kind_crt if new == failsafe.CRITICAL else kind_low
        self.active.add(kind)
        if not ap.armed:
            return
        act = s.crt_act if new == failsafe.CRITICAL else s.low_act
        in_water_use = ap.family == WATER and ap.medium in (Medium.SURFACE, Medium.SUBMERGED)
        sinking = mon.index == 2 and ap.holds_surface and (in_water_use or ap.water_on)
        if sinking:
            lipo_ok = ap.batteries[0].level < failsafe.LOW
            d = failsafe.sinking_nimh_decision(new, act, lipo_ok, ap.family == WATER, ap.mode)
        else:
            d = failsafe.battery_decision(mon.index, new, act, ap.flying, in_water_use,
                                          ap.mode)
        left = f", {mon.remaining_mah:.0f} mAh" if math.isfinite(mon.remaining_mah) else ""
        text = f"Battery {mon.index} {LEVEL_NAMES[new]}: {mon.used_v:.2f} V{left}: {d.action}"
        severity = CRITICAL if new == failsafe.CRITICAL else WARNING
        if not sinking or d.action == "warn":
            self._apply(kind, d, text, severity)
            return
        if d.action == failsafe.TAKEOFF_RTL:
            ap.emit(StatusText(severity, text))
            ap.emit(FailsafeTriggered(kind.value, d.action))
            ap.emit(StatusText(severity, "Sinks in this liquid: taking off on the LiPo"))
            est = ap.est
            under = ap.medium == Medium.SUBMERGED or (
                est is not None and est.depth_m > guidance.SURFACE_HOLD_DEPTH_M)
            if under:
                ap.modes.fire(Trigger.FS_SURFACE, kind=kind.value)
                self.takeoff = FsTakeoff.SURFACING
            else:
                self._takeoff()
            return
        self._apply(kind, d, text, severity)
        ap.emit(StatusText(severity, "Sinks in this liquid: LiPo low, holding on"))

    # ------------------------------------------------------------------ the way out
    def _takeoff(self) -> None:
        """GUIDED, take off (PILOT_TKOFF_ALT), then RTL (``climbed``)."""
        ap = self.ap
        ap.modes.fire(Trigger.FS_TAKEOFF, kind=Failsafe.BATTERY2_CRITICAL.value)
        alt = ap.params_si["PILOT_TKOFF_ALT"] / 100.0
        ap.start_takeoff(alt if alt > 0.0 else 1.0)
        self.takeoff = FsTakeoff.CLIMBING

    def surfaced(self) -> bool:
        """AQUA_SURFACE reached the surface: True if the way out takes off now."""
        if self.takeoff != FsTakeoff.SURFACING:
            return False
        self._takeoff()
        return True

    def climbed(self) -> None:
        """The takeoff reached its height: RTL, out of the liquid."""
        if self.takeoff == FsTakeoff.CLIMBING and self.ap.air.takeoff_done:
            self.takeoff = FsTakeoff.NONE
            self.ap.modes.fire(Trigger.FS_RTL, kind=Failsafe.BATTERY2_CRITICAL.value)
