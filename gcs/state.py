"""What the ground station knows of one vehicle, kept current from its messages (sans-IO).

Units: degrees, metres (``relative_alt_m`` is negative under water, as ArduSub reports it;
``depth_m`` is its positive counterpart, 0 above water), volts, percent, seconds.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from protocols.base import mavlink
from protocols.command import statustext_of
from protocols.modes import is_aquatic, medium_name, mode_name

M = mavlink
REBOOT_BACK_MS = 10_000  # time_boot_ms back more than this: the vehicle restarted


@dataclass
class Battery:
    voltage_v: float | None = None
    current_a: float | None = None
    remaining_pct: int | None = None
    consumed_mah: float | None = None


@dataclass
class VehicleState:
    """A live view of one vehicle; ``update`` takes each (deduplicated) message."""

    sysid: int
    mode: int | None = None
    armed: bool = False
    medium: int | None = None  # 0 AIR, 1 SURFACE, 2 SUBMERGED, 3 GROUND
    landed_state: int | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_amsl_m: float | None = None
    relative_alt_m: float | None = None
    heading_deg: float | None = None
    groundspeed_m_s: float | None = None
    gps_fix: int | None = None
    batteries: dict[int, Battery] = field(default_factory=dict)
    mission_seq: int | None = None
    mission_total: int | None = None  # MISSION_CURRENT.total: items without home
    mission_state: int | None = None
    reached: list[int] = field(default_factory=list)  # MISSION_ITEM_REACHED seqs, in order
    texts: deque[tuple[float, int, str]] = field(default_factory=lambda: deque(maxlen=50))
    last_heartbeat_s: float | None = None
    boot_ms: int | None = None
    boot_at_s: float | None = None  # when (station time) boot_ms was last heard
    reboots: int = 0  # times time_boot_ms went backwards: the vehicle restarted

    @property
    def mode_name(self) -> str:
        return "UNKNOWN" if self.mode is None else mode_name(self.mode)

    @property
    def medium_name(self) -> str:
        return medium_name(self.medium)

    @property
    def aquatic_mode(self) -> bool:
        return self.mode is not None and is_aquatic(self.mode)

    @property
    def depth_m(self) -> float | None:
        if self.relative_alt_m is None:
            return None
        return max(0.0, -self.relative_alt_m) if self.medium == 2 else 0.0

    def update(self, msg: mavlink.MAVLink_message, now: float, primary: bool = True) -> None:
        """Take ``msg`` in. ``primary``: it came on a link that carries the vehicle's present
        (``GroundStation._link_current``). The vehicle's state (mode, position, mission,
        batteries...) is read from such links only: a slower link may deliver an older copy
        seconds late (a queued radio), and taking it would turn the state back. Events
        (MISSION_ITEM_REACHED, STATUSTEXT) count from every link; the station has already
        dropped duplicates."""
        kind = msg.get_type()
        handler = _HANDLERS.get(kind)
        if handler is not None and (primary or kind in _EVENTS):
            handler(self, msg, now)

    def _heartbeat(self, msg: mavlink.MAVLink_message, now: float) -> None:
        if msg.get_srcComponent() != M.MAV_COMP_ID_AUTOPILOT1 or msg.type == M.MAV_TYPE_GCS:
            return
        self.mode = int(msg.custom_mode)
        self.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        self.last_heartbeat_s = now

    def _position(self, msg: mavlink.MAVLink_message, now: float) -> None:
        self._boot(msg.time_boot_ms, now)
        self.lat_deg, self.lon_deg = msg.lat / 1e7, msg.lon / 1e7
        self.alt_amsl_m, self.relative_alt_m = msg.alt / 1e3, msg.relative_alt / 1e3
        if msg.hdg != 65535:
            self.heading_deg = msg.hdg / 100.0

    def _boot(self, boot_ms: int, now: float) -> None:
        last = self.boot_ms
        if last is not None and boot_ms < last:
            back = last - boot_ms
            # A restart starts the clock again: back by more than REBOOT_BACK_MS (as the
            # station clock judges one), or back into the first seconds of a boot. Anything
            # else is a late copy from a slower link (a queued radio), not a newer reading.
            if back > REBOOT_BACK_MS or (back > 1000 and boot_ms < REBOOT_BACK_MS):
                self.reboots += 1
            else:
                return
        self.boot_ms = boot_ms
        self.boot_at_s = now

    def _named_int(self, msg: mavlink.MAVLink_message, now: float) -> None:
        name = msg.name.decode() if isinstance(msg.name, bytes) else msg.name
        if name.rstrip("\x00") == "MEDIUM":
            self.medium = int(msg.value)

    def _battery(self, msg: mavlink.MAVLink_message, now: float) -> None:
        cells = [v for v in msg.voltages if v != 65535]
        b = self.batteries.setdefault(int(msg.id), Battery())
        b.voltage_v = sum(cells) / 1e3 if cells else None
        b.current_a = None if msg.current_battery == -1 else msg.current_battery / 100.0
        b.remaining_pct = None if msg.battery_remaining == -1 else int(msg.battery_remaining)
        b.consumed_mah = None if msg.current_consumed == -1 else float(msg.current_consumed)

    def _mission_current(self, msg: mavlink.MAVLink_message, now: float) -> None:
        self.mission_seq = int(msg.seq)
        self.mission_total = int(getattr(msg, "total", 0)) or None
        self.mission_state = int(getattr(msg, "mission_state", 0)) or None

    def _reached(self, msg: mavlink.MAVLink_message, now: float) -> None:
        self.reached.append(int(msg.seq))

    def _text(self, msg: mavlink.MAVLink_message, now: float) -> None:
        self.texts.append((now, int(msg.severity), statustext_of(msg)))

    def _ext(self, msg: mavlink.MAVLink_message, now: float) -> None:
        self.landed_state = int(msg.landed_state)

    def _hud(self, msg: mavlink.MAVLink_message, now: float) -> None:
        self.groundspeed_m_s = float(msg.groundspeed)

    def _gps(self, msg: mavlink.MAVLink_message, now: float) -> None:
        self.gps_fix = int(msg.fix_type)

    def summary(self) -> dict[str, object]:
        """A JSON-ready snapshot."""
        return {
            "sysid": self.sysid, "mode": self.mode_name, "armed": self.armed,
            "medium": self.medium_name, "lat_deg": self.lat_deg, "lon_deg": self.lon_deg,
            "relative_alt_m": self.relative_alt_m, "depth_m": self.depth_m,
            "gps_fix": self.gps_fix, "mission_seq": self.mission_seq,
            "mission_total": self.mission_total,
            "batteries": {str(i): {"voltage_v": b.voltage_v, "remaining_pct": b.remaining_pct,
                                   "consumed_mah": b.consumed_mah}
                          for i, b in sorted(self.batteries.items())},
        }


_EVENTS = frozenset({"MISSION_ITEM_REACHED", "STATUSTEXT"})
_HANDLERS = {
    "HEARTBEAT": VehicleState._heartbeat,
    "GLOBAL_POSITION_INT": VehicleState._position,
    "NAMED_VALUE_INT": VehicleState._named_int,
    "BATTERY_STATUS": VehicleState._battery,
    "MISSION_CURRENT": VehicleState._mission_current,
    "MISSION_ITEM_REACHED": VehicleState._reached,
    "STATUSTEXT": VehicleState._text,
    "EXTENDED_SYS_STATE": VehicleState._ext,
    "VFR_HUD": VehicleState._hud,
    "GPS_RAW_INT": VehicleState._gps,
}
