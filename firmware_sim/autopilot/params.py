"""The autopilot's MAVLink parameters: ArduPilot names, units and meanings where ArduPilot has the
parameter (so QGroundControl and MAVProxy, which load ArduCopter's metadata for this vehicle,
show them right), ``AQUA_*`` names for the aquatic system (SI units).

ArduPilot's units are kept for its own parameters: centimetres and cm/s for WPNAV_*, LAND_*,
RTL_ALT and PILOT_*, centidegrees for ANGLE_MAX, seconds for the timeouts. AQUA_* are in
metres and m/s.

Batteries: BATT_* is battery 1, the aerial 1S LiPo; BATT2_* battery 2, the aquatic 3-cell
NiMH (BATTERY_STATUS ids 0 and 1: docs/design.md). Defaults come from ``vehicle.battery``'s
chemistry thresholds (LiPo 3.6 / 3.3 V, NiMH 3.3 / 3.0 V for the pack).

Why the aerial failsafe looks at the sag-compensated voltage (BATT_FS_VOLTSRC = 1, as
ArduPilot does with that setting): the paper's vehicle hovers on ~42 A from a 400 mAh 1S cell;
under that load the terminal voltage is under the 3.6 V low threshold from the first second and
reaches 3.3 V after about 8 s, while the resting voltage (terminal + I·R, with R estimated
online as ArduPilot does) stays above 3.6 V for about 30 s. Judged on the loaded voltage the
vehicle could not fly at all. The NiMH is compensated too (BATT2_FS_VOLTSRC = 1): its 0.6 ohm
sags 0.9 V when the heave motor dives at full thrust (1.5 A), which put the loaded voltage
under the 3.3 V low threshold at the first dive of a full pack.

The LiPo's resting voltage only reaches the 3.6 V low threshold at 5 % charge (its OCV curve
is flat from 40 % to 10 %, then falls to 3.27 V over the last 5 %): about 2 s of hover before
the cell is empty, not enough to land from a few metres. So battery 1 also has capacity
thresholds by default (ArduPilot's default is 0, disabled), sized by ``land_reserve`` for a
LAND from 5 m (the documented altitude, ``land_reserve.RESERVE_ALT_M``): 3 s down at
WPNAV_SPEED_DN to LAND_ALT_LOW, 3.9 s at LAND_SPEED to the ground, 0.25 s lost accelerating and
the land detector's 1 s, 8.15 s in all, at the hover's 149 W through the OCV curve and the
sag (42 A from a full cell, 50 A near the end). From 118.5 mAh left that ends at the cut-off
(resting 3.3 V), so BATT_CRT_MAH is 120 (30 %); a landing a quarter longer (MARGIN 1.25: in
the model, the same as a LAND from RTL_ALT's 7 m) needs 146.4 mAh, so BATT_LOW_MAH is 150
(37.5 %): a LAND from 5 m begun there ends with about 37 mAh left by the model (the closed
loop, whose descent draws about 40 A rather than the hover's 50, lands with more). Both
act the moment they are crossed, as ArduPilot's capacity failsafe does (BATT_LOW_TIMER delays
only the voltage thresholds). The old 80 / 40 mAh (20 % / 10 %) had no margin: a LAND from
5 m begun at 80 mAh, after the timer, emptied the cell 1.5 m up (2.38 V under load). This
leaves about 250 mAh, some 18 s of flight, for a mission. The coulomb count is the SITL's
exact one; on a real vehicle BATT_CAPACITY must match the pack.

Compensated, the critical voltages (3.3 V LiPo, 3.0 V NiMH) sit at or below the packs' empty
open-circuit voltage (3.27 V, 3.0 V), so the critical level comes from the capacity in
practice: battery 2 has BATT2_LOW_MAH 12 (10 %, about a minute at the 0.66 A cruise) and
BATT2_CRT_MAH 6 (5 %, half a minute: surfacing from 3 m takes 12 s).
"""

from __future__ import annotations

from firmware_sim.autopilot.param_store import ParamSpec
from firmware_sim.vehicle.battery import LIPO_1S, NIMH_3S, Chemistry
from firmware_sim.vehicle.params import DEFAULT_PARAMS
from protocols.base import mavlink

__all__ = ["ACTION_LAND", "ACTION_NONE", "ACTION_RTL", "BATT_CRT_MAH", "BATT_LOW_MAH",
           "autopilot_param_specs"]

REAL = mavlink.MAV_PARAM_TYPE_REAL32
INT8 = mavlink.MAV_PARAM_TYPE_INT8
INT16 = mavlink.MAV_PARAM_TYPE_INT16
INT32 = mavlink.MAV_PARAM_TYPE_INT32

# BATT*_FS_*_ACT values (ArduCopter's numbering for the first three)
ACTION_NONE = 0  # warn only
ACTION_LAND = 1  # in air: LAND; in water: AQUA_SURFACE
ACTION_RTL = 2  # in air: RTL; in water: AQUA_SURFACE

# FS_GCS_ENABLE values (ArduCopter's)
FS_GCS_DISABLED = 0
FS_GCS_RTL = 1
FS_GCS_RTL_OR_CONTINUE = 2  # continue the mission in AUTO, RTL otherwise
FS_GCS_LAND = 5
# FS_EKF_ACTION (ArduCopter's values)
FS_EKF_LAND = 1
FS_EKF_ALT_HOLD = 2
FS_EKF_LAND_EVEN_STABILIZE = 3

# Battery 1's capacity thresholds (module docstring; land_reserve.thresholds_mah derives them
# and a test keeps the two equal).
BATT_LOW_MAH = 150
BATT_CRT_MAH = 120

_ACT_TEXT = ("0: warn only, 1: LAND in air / AQUA_SURFACE in water, 2: RTL in air / "
             "AQUA_SURFACE in water")


def _battery(prefix: str, n: int, chem: Chemistry, capacity_mah: float, voltsrc: int, system: str,
             low_mah: float = 0, crt_mah: float = 0) -> list[ParamSpec]:
    return [
        ParamSpec(f"{prefix}_CAPACITY", capacity_mah, INT32, 0, 100000,
                  f"Battery {n} ({chem.name}, {system}) capacity, for BATT*_LOW/CRT_MAH",
                  "mAh"),
        ParamSpec(f"{prefix}_LOW_VOLT", chem.low_v, REAL, 0.0, 100.0,
                  f"Battery {n} low voltage: below it (held BATT_LOW_TIMER) the low failsafe "
                  f"fires; 0 disables", "V"),
        ParamSpec(f"{prefix}_CRT_VOLT", chem.critical_v, REAL, 0.0, 100.0,
                  f"Battery {n} critical voltage (or a brownout): the critical failsafe; "
                  "0 disables", "V"),
        ParamSpec(f"{prefix}_LOW_MAH", low_mah, INT32, 0, 100000,
                  f"Battery {n} low remaining capacity (acts at once); 0 disables", "mAh"),
        ParamSpec(f"{prefix}_CRT_MAH", crt_mah, INT32, 0, 100000,
                  f"Battery {n} critical remaining capacity (acts at once); 0 disables", "mAh"),
        ParamSpec(f"{prefix}_FS_LOW_ACT", ACTION_LAND, INT8, 0, 2,
                  f"Battery {n} low failsafe action while the {system} system is in use: "
                  + _ACT_TEXT),
        ParamSpec(f"{prefix}_FS_CRT_ACT", ACTION_LAND, INT8, 0, 2,
                  f"Battery {n} critical failsafe action while the {system} system is in "
                  "use: " + _ACT_TEXT),
        ParamSpec(f"{prefix}_FS_VOLTSRC", voltsrc, INT8, 0, 1,
                  f"Battery {n} failsafe voltage: 0 raw (loaded) voltage, 1 sag-compensated "
                  "(resting) voltage"),
    ]


def autopilot_param_specs() -> list[ParamSpec]:
    """Every parameter the autopilot reads, in table order (protocol indices)."""
    p = DEFAULT_PARAMS
    return [
        ParamSpec("SYSID_THISMAV", 1, INT16, 1, 255, "MAVLink system id of this vehicle"),
        ParamSpec("ARMING_CHECK", 1, INT32, 0, 1048575,
                  "Pre-arm checks: 0 skips them all, any other value runs them all"),
        ParamSpec("DISARM_DELAY", 10, INT8, 0, 127,
                  "Disarm this long after landing on the ground, or after arming on the "
                  "ground without taking off; 0 never (no auto-disarm on water)", "s"),
        ParamSpec("FS_GCS_ENABLE", FS_GCS_RTL, INT8, 0, 5,
                  "GCS failsafe in flight: 0 disabled, 1 RTL, 2 continue the mission in AUTO "
                  "else RTL, 3 and 4 as 1 (no SmartRTL), 5 LAND"),
        ParamSpec("FS_GCS_TIMEOUT", 5.0, REAL, 2.0, 120.0,
                  "GCS failsafe after no GCS HEARTBEAT on any link for this long", "s"),
        ParamSpec("FS_EKF_ACTION", FS_EKF_LAND, INT8, 1, 3,
                  "Estimator failsafe in flight, in a mode that needs a position: 1 LAND, "
                  "2 ALT_HOLD, 3 LAND in any aerial mode"),
        ParamSpec("FS_EKF_THRESH", 0.8, REAL, 0.0, 1.0,
                  "Estimator failsafe threshold on the GPS innovations' test ratios (0 "
                  "disables the failsafe); it also fires without a position estimate"),
        ParamSpec("FS_AQUA_GCS", 0, INT8, 0, 1,
                  "GCS failsafe under water: 0 finish the aquatic mission, then surface "
                  "(surface at once outside AQUA_AUTO), 1 surface at once"),
        *_battery("BATT", 1, LIPO_1S, p.lipo_capacity_mah, 1, "aerial",
                  low_mah=BATT_LOW_MAH, crt_mah=BATT_CRT_MAH),
        *_battery("BATT2", 2, NIMH_3S, p.nimh_capacity_mah, 1, "aquatic",
                  low_mah=round(0.1 * p.nimh_capacity_mah),
                  crt_mah=round(0.05 * p.nimh_capacity_mah)),
        ParamSpec("BATT_LOW_TIMER", 2.0, REAL, 0.0, 120.0,
                  "A battery voltage threshold (or a brownout) must be crossed this long before "
                  "its failsafe fires; the capacity thresholds act at once "
                  "(ArduPilot's 10 s default is a third of this vehicle's hover endurance)",
                  "s"),
        ParamSpec("WPNAV_SPEED", 300, REAL, 20.0, 300.0,
                  "Horizontal speed in AUTO, GUIDED and RTL", "cm/s"),
        ParamSpec("WPNAV_SPEED_UP", 150, REAL, 10.0, 150.0,
                  "Climb speed in AUTO, GUIDED, RTL and takeoff", "cm/s"),
        ParamSpec("WPNAV_SPEED_DN", 100, REAL, 10.0, 150.0,
                  "Descent speed in AUTO, GUIDED, RTL and LAND above LAND_ALT_LOW", "cm/s"),
        ParamSpec("WPNAV_ACCEL", 200, REAL, 50.0, 500.0,
                  "Horizontal and vertical acceleration of the waypoint profiles", "cm/s/s"),
        ParamSpec("WPNAV_RADIUS", 100, REAL, 5.0, 1000.0,
                  "Waypoint acceptance radius when the item's param2 is 0", "cm"),
        ParamSpec("LAND_SPEED", 50, REAL, 30.0, 200.0,
                  "Final descent speed, below LAND_ALT_LOW", "cm/s"),
        ParamSpec("LAND_ALT_LOW", 200, REAL, 100.0, 10000.0,
                  "Height above home below which the landing slows to LAND_SPEED", "cm"),
        ParamSpec("RTL_ALT", 700, REAL, 0.0, 8000.0,
                  "RTL climbs to at least this height above home before returning (0: return "
                  "at the current height); 7 m clears the default world's bridge deck", "cm"),
        ParamSpec("PILOT_TKOFF_ALT", 300, REAL, 0.0, 1000.0,
                  "Takeoff height when a takeoff command gives none (0)", "cm"),
        ParamSpec("PILOT_SPEED_UP", 150, REAL, 10.0, 150.0,
                  "ALT_HOLD climb rate at full stick", "cm/s"),
        ParamSpec("PILOT_SPEED_DN", 100, REAL, 10.0, 150.0,
                  "ALT_HOLD descent rate at full stick", "cm/s"),
        ParamSpec("ANGLE_MAX", 2500, REAL, 500.0, 2500.0,
                  "Largest lean angle (STABILIZE, ALT_HOLD and the navigation)", "cdeg"),
        ParamSpec("RC_OVERRIDE_TIME", 3.0, REAL, -1.0, 120.0,
                  "MANUAL_CONTROL / RC override is dropped (sticks centred) after this long "
                  "without a new one; -1 never", "s"),
        ParamSpec("MIS_RESTART", 0, INT8, 0, 1,
                  "Entering AUTO / AQUA_AUTO: 0 resumes the mission at its current item, 1 "
                  "restarts it from item 1"),
        ParamSpec("AQUA_SPEED", 0.25, REAL, 0.05, 0.35,
                  "Cruise surge speed through the water in AQUA_AUTO and AQUA_GUIDED", "m/s"),
        ParamSpec("AQUA_SPEED_DN", 0.2, REAL, 0.02, 0.3,
                  "Rate at which the depth target moves down (diving)", "m/s"),
        ParamSpec("AQUA_SPEED_UP", 0.25, REAL, 0.02, 0.4,
                  "Rate at which the depth target moves up (rising, AQUA_SURFACE)", "m/s"),
        ParamSpec("AQUA_WP_RADIUS", 1.0, REAL, 0.2, 20.0,
                  "Aquatic waypoint horizontal acceptance radius when param2 is 0", "m"),
        ParamSpec("AQUA_DEPTH_TOL", 0.2, REAL, 0.02, 2.0,
                  "Aquatic waypoint depth acceptance (|depth - target|)", "m"),
        ParamSpec("AQUA_DEPTH_MAX", 3.0, REAL, 0.0, 100.0,
                  "Maximum depth: deeper, the vehicle surfaces (failsafe); deeper targets are "
                  "refused; 0 disables", "m"),
        ParamSpec("FENCE_ENABLE", 0, INT8, 0, 1,
                  "Geofence: 0 off, 1 on (DO_FENCE_ENABLE switches it in flight)"),
        ParamSpec("FENCE_TYPE", 23, INT8, 0, 31,
                  "Fences checked (bits): 1 max altitude, 2 circle round home, 4 the uploaded "
                  "polygons and circles, 16 max depth"),
        ParamSpec("FENCE_ACTION", 1, INT8, 0, 5,
                  "On a breach in the air: 0 report only, 1 RTL, 2 LAND, 3 RTL (no SmartRTL), "
                  "4 BRAKE, 5 LAND; in the water any but 0 surfaces (AQUA_SURFACE)"),
        ParamSpec("FENCE_ALT_MAX", 100.0, REAL, 1.0, 1000.0,
                  "Maximum altitude above home's water surface", "m"),
        ParamSpec("FENCE_RADIUS", 300.0, REAL, 30.0, 10000.0,
                  "Radius of the circle fence round home", "m"),
        ParamSpec("FENCE_MARGIN", 2.0, REAL, 0.0, 100.0,
                  "How far inside the fence a mission keeps (ArduPilot's); arming is refused "
                  "only outside it",
                  "m"),
        ParamSpec("FENCE_DEPTH_MAX", 3.0, REAL, 0.0, 100.0,
                  "Maximum depth of the depth fence (FENCE_TYPE bit 16); 0 disables it", "m"),
        ParamSpec("RALLY_INCL_HOME", 1, INT8, 0, 1,
                  "RTL goes to the nearest rally point, or to home when it is nearer (1) or "
                  "only when there are no rally points (0)"),
        ParamSpec("AQUA_BAT_PWR_PCT", 70.0, REAL, 0.0, 100.0,
                  "Aquatic thrusters' power limit: their commands are scaled down so their "
                  "electrical power stays under this share of the power battery 2 can give "
                  "(E^2/4R from its resting voltage and resistance estimate), as ArduSub's "
                  "MOT_BAT_CURR_MAX; 0 disables", "%"),
    ]


def _fmt(value: float) -> str:
    if float(value).is_integer() and abs(value) < 1e7:
        return str(int(value))
    return f"{value:g}"


def markdown_table() -> str:
    """The parameter table of docs/autopilot.md (a test keeps the two identical)."""
    names = {REAL: "float", INT8: "int8", INT16: "int16", INT32: "int32"}
    lines = ["| name | default | unit | type | range | meaning |",
             "| --- | --- | --- | --- | --- | --- |"]
    for s in autopilot_param_specs():
        lines.append(f"| `{s.name}` | {_fmt(s.default)} | {s.units or '-'} | "
                     f"{names[s.param_type]} | {_fmt(s.minimum)} .. {_fmt(s.maximum)} | "
                     f"{s.description} |")
    return "\n".join(lines)
