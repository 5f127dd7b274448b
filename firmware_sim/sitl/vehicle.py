"""The simulated vehicle as a MAVLink system: physics, sensors, estimator and autopilot stepped
at 400 Hz, and three MAVLink endpoints (2g4, 40m, wired) serviced at 100 Hz of simulated time.

Nothing here reads a clock or opens anything: ``Sitl`` takes its datagram ports (UDP sockets,
or the in-memory links of lockstep) and its state directory ready-made, ``step`` advances
simulated time and ``snapshot`` never steps. ``build_sitl`` opens the UDP sockets and the state
directory at the edge; ``run`` (in ``run.py``) paces the steps against the wall clock.
Requests are answered on the endpoint they came in on, addressed to their sender; events
(STATUSTEXT, MISSION_ITEM_REACHED, ...) go out on every endpoint.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from firmware_sim.autopilot import events as ap_events
from firmware_sim.autopilot.autopilot import GUIDED_TIMEOUT_S
from firmware_sim.autopilot.closed_loop import ClosedLoop
from firmware_sim.autopilot.mission import MISSION_MAX_ITEMS, UPLOAD_COMMANDS
from firmware_sim.autopilot.param_store import ParamTable
from firmware_sim.autopilot.targets import TargetError, global_int_target, local_ned_target
from firmware_sim.estimation.estimator import Estimate
from firmware_sim.sensors.gps import GpsSample, gps_type
from firmware_sim.sensors.suite import SensorParams
from firmware_sim.sitl import commands, ftp, telemetry
from firmware_sim.sitl.claims import Claims
from firmware_sim.sitl.endpoint import MavEndpoint
from firmware_sim.sitl.link_seam import LinkSeam
from firmware_sim.sitl.peers import HOLD_BEATS
from firmware_sim.sitl.persistence import StateDir
from firmware_sim.sitl.repeats import REPEAT_INTERVAL_S, LineBudget, RepeatGate
from firmware_sim.sitl.udp import Address, DatagramPort, UdpEndpoint
from firmware_sim.vehicle.battery import MAV_BATTERY_TYPE_LIPO, MAV_BATTERY_TYPE_NIMH
from firmware_sim.vehicle.dynamics import D_HULL_DEPTH
from firmware_sim.vehicle.params import VehicleParams, build_params
from firmware_sim.vehicle.rotation import quat_to_euler, quat_to_rotmat, rotate
from link_models.budget import GroundAntenna
from link_models.channel import BandChannel, make_channels
from protocols.base import Peer, mavlink
from protocols.vocabulary import LINKS, CurrentChanged, Medium, ground_port
from world.geo import DEFAULT_HOME, Home
from world.site import default_world
from world.world import World

if TYPE_CHECKING:
    from link_models.zenoh_session import PlaneAuth
from protocols.command import (
    CommandOutcome,
    CommandRequest,
    CommandServer,
    statustext_chunks,
    statustext_message,
)
from protocols.mission import (
    ARDUPILOT_GIVE_UP_S,
    ARDUPILOT_REREQUEST_S,
    FENCE,
    MISSION,
    RALLY,
    ClearRefused,
    MissionCleared,
    MissionItem,
    MissionReplaced,
    MissionServer,
    UploadFailed,
)
from protocols.params import ParamServer
from protocols.signing import UNITS_PER_S, SigningClock, StreamTable, timestamp_from_unix_us

M = mavlink
COMMS_DIVIDER = 4  # service the endpoints every 4 physics steps: 100 Hz at 400 Hz
TEXT_REPEAT_S = 1.0  # the same STATUSTEXT at most once in this much simulated time
TEXTS_PER_S = 20  # and at most this many STATUSTEXTs a simulated second
# The wired link streams a parameter list at 13 a service (1,300 a second: ArduCopter's whole
# list in about a second), so that a flood of PARAM_REQUEST_LIST, which a list being streamed
# does not restart, costs at most that, not a whole list per request.
WIRED_PARAMS_PER_TICK = 13
# A parameter list streamed over a radio may fill its transmit buffer up to this share, leaving
# the rest for telemetry bursts (the 40 MHz streams peak at 426 of 1024 bytes): SiK-style flow
# control by the radio's free buffer (RADIO_STATUS.txbuf), as ArduPilot paces bulk transfers.
PARAM_QUEUE_SHARE = 0.4
PARAM_FRAME_MAX_BYTES = 50  # a PARAM_VALUE frame: MAVLink 2 header, 25-byte payload, CRC, signature
COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1
# SET_POSITION_TARGET_* by the short name their refusals carry (a STATUSTEXT holds 50 characters)
TARGET_MESSAGES = {"SET_POSITION_TARGET_GLOBAL_INT": "POS_TARGET_GLOBAL",
                   "SET_POSITION_TARGET_LOCAL_NED": "POS_TARGET_LOCAL"}
# The signing timestamp is saved ahead of itself: the file holds a value the vehicle will not
# pass before its next save (it saves again halfway), so a restart never reuses a timestamp.
SIGNING_RESERVE = 60 * UNITS_PER_S


@dataclass(frozen=True)
class SitlConfig:
    """Everything ``amphib-sitl`` is started with (docs/sitl.md)."""

    sysid: int = 1
    instance: int = 0
    speedup: float = 1.0
    home: Home = DEFAULT_HOME
    water: str = "fresh"
    world: World | None = None  # None: world.site.default_world(home, water)
    # Each band's ground antenna(s), NED m from home and height above the water (a mission
    # plan's [[antennas]] with --world): several act as a diversity receiver, the best at
    # each moment serving (link_models.channel). A band missing: one antenna at home, 2 m up.
    antennas: dict[str, tuple[GroundAntenna, ...]] = field(default_factory=dict)
    state_dir: Path | None = None
    wipe: bool = False
    seed: int = 0
    signing_key: bytes | None = None
    gcs_host: str = "127.0.0.1"
    outs: dict[str, Address] = field(default_factory=dict)  # overrides of the ground ports
    binds: dict[str, Address] = field(default_factory=dict)  # local addresses (default any)
    vehicle_params: dict[str, str] = field(default_factory=dict)
    gps: str = "m8"  # the receiver (sensors.gps.GPS_TYPES): "m8" standalone, "rtk"
    rate_hz: float = 400.0
    # The simulation plane (docs/design.md): on unless zenoh is False; listens on
    # zenoh_listen (None: tcp/127.0.0.1:(7450 + instance)) and joins zenoh_connect.
    zenoh: bool = True
    zenoh_listen: tuple[str, ...] | None = None
    zenoh_connect: tuple[str, ...] = ()
    # Its credentials and access control (link_models.zenoh_session.PlaneAuth); None: open,
    # which the command line allows only on loopback.
    zenoh_auth: PlaneAuth | None = None

    def zenoh_endpoints(self) -> tuple[str, ...]:
        """Where the simulation plane listens."""
        from link_models.zenoh_session import instance_endpoint

        if self.zenoh_listen is not None:
            return self.zenoh_listen
        return (instance_endpoint(self.instance),)

    def ground_address(self, link: str) -> Address:
        """Where the vehicle sends ``link``'s traffic (docs/design.md, Ports)."""
        if link in self.outs:
            return self.outs[link]
        return Address(self.gcs_host, ground_port(link, self.instance))


def _mission_to_dicts(items: tuple[MissionItem, ...]) -> list[dict[str, Any]]:
    return [{k: getattr(it, k) for k in MissionItem.__dataclass_fields__} for it in items]


def restore_state(sd: StateDir, table: ParamTable, log: Callable[[str], None]
                  ) -> tuple[list[MissionItem], list[MissionItem], list[MissionItem]]:
    """What the state directory kept: the saved parameters applied to ``table``, the mission,
    fence and rally lists returned. Every list is checked (as an upload would be) before
    anything is applied, so a damaged file refuses the start (StateDirError, one line) with
    nothing half done; a parameter that is no number, unknown, or refused by the table is
    skipped with a line to ``log``, as the vehicle has always done with refused values."""
    mission = sd.load_items(MISSION, UPLOAD_COMMANDS, MISSION_MAX_ITEMS)
    fence = sd.load_items(FENCE, UPLOAD_COMMANDS, MISSION_MAX_ITEMS)
    rally = sd.load_items(RALLY, UPLOAD_COMMANDS, MISSION_MAX_ITEMS)
    skipped: list[str] = []
    values = sd.load_params(skipped)
    for line in skipped:
        log(line)
    for name, value in values.items():
        if name == "SYSID_THISMAV":
            continue  # the command line's --sysid wins
        if name not in table:
            log(f"saved parameter {name[:40]!r} ignored: no such parameter")
            continue
        result = table.set(name, value)
        if not result.accepted:
            log(f"saved parameter ignored: {result.reason}")
    return mission, fence, rally


class Sitl:
    """One vehicle (see the module docstring). ``ports``: a datagram port per link in
    ``LINKS``; ``state_dir``: where parameters and the mission are kept (None: nowhere);
    ``wall_epoch_us``: the UNIX time (µs) simulated time 0 stands for (SYSTEM_TIME)."""

    def __init__(self, config: SitlConfig, ports: Mapping[str, DatagramPort], *,
                 seams: dict[str, LinkSeam] | None = None, state_dir: StateDir | None = None,
                 wall_epoch_us: int = 0, log: Callable[[str], None] | None = None) -> None:
        missing = [link for link in LINKS if link not in ports]
        if missing:
            raise ValueError(f"no datagram port for {', '.join(missing)}")
        self.config = config
        self.time_s = 0.0
        self._epoch_us = wall_epoch_us
        self._steps = 0
        # No plan's world: the default river where it is on the map (dry land far from it).
        self.world = config.world if config.world is not None else \
            default_world(config.home, config.water)
        self.params: VehicleParams = build_params(config.vehicle_params)
        self.home = config.home
        self.state_dir = state_dir
        self.claims: Claims | None = None  # held by build_sitl's vehicle, released by close

        initial = {"SYSID_THISMAV": float(config.sysid),
                   # The battery monitors start out knowing the packs actually fitted (as a
                   # SITL's SIM_BATT_CAP_AH sets ArduPilot's BATT_CAPACITY).
                   "BATT_CAPACITY": self.params.lipo_capacity_mah,
                   "BATT2_CAPACITY": self.params.nimh_capacity_mah}
        self.loop = ClosedLoop.start(heading_rad=math.radians(config.home.heading_deg),
                                     world=self.world, vehicle=self.params, home=self.home,
                                     seed=config.seed, params=initial,
                                     sensors=SensorParams(gps=gps_type(config.gps)))
        self.loop.heartbeat_links = set()  # real GCS heartbeats arrive over MAVLink
        self.sim, self.autopilot = self.loop.sim, self.loop.ap
        # Sped up, a ground station that beats in wall time is lost only after FS_GCS_TIMEOUT
        # of its own heartbeat periods (failsafe.py); assumed 1 Hz of wall time until measured.
        self.autopilot.gcs.scale_by_period = config.speedup > 1.0
        self.autopilot.gcs.assumed_period_s = config.speedup if math.isfinite(
            config.speedup) and config.speedup > 1.0 else 1.0
        self.param_table = self.loop.params
        self.log: Callable[[str], None] = log or (lambda _line: None)
        saved_mission, saved_fence, saved_rally = (
            restore_state(self.state_dir, self.param_table, self.log)
            if self.state_dir is not None else ([], [], []))
        self.mission = MissionServer(config.sysid, 1, UPLOAD_COMMANDS, items=saved_mission,
                                     supported_types=(MISSION, FENCE, RALLY),
                                     fence=saved_fence, rally=saved_rally,
                                     max_items=MISSION_MAX_ITEMS)
        self.mission.ground_station = self._is_ground_station
        if saved_mission:
            self.autopilot.set_mission(list(saved_mission))
        self.autopilot.set_fence(saved_fence)
        self.autopilot.set_rally(saved_rally)

        # Without seams given, each radio endpoint goes through its band's model; each radio
        # reports RADIO_STATUS to its own side once a second, as a SiK radio does.
        link_seams: Mapping[str, LinkSeam] = seams if seams is not None else make_channels(
            config.seed, water=config.water, grounds=config.antennas,
            radio_status_interval_s=1.0)
        self.channels = {link: seam for link, seam in link_seams.items()
                         if isinstance(seam, BandChannel)}
        self._init_signing(wall_epoch_us)
        self.endpoints: dict[str, MavEndpoint] = {
            link: MavEndpoint(link, ports[link], config.sysid, 1,
                              None if link == "wired" else link_seams.get(link),
                              self.signing, 0.0,
                              assumed_period_s=self.autopilot.gcs.assumed_period_s)
            for link in LINKS}
        self.command_servers = {
            link: CommandServer(config.sysid, 1, self._command_handler(ep))
            for link, ep in self.endpoints.items()}
        self.param_servers = {
            link: ParamServer(self.param_table, config.sysid, 1,
                              max_per_tick=WIRED_PARAMS_PER_TICK if link == "wired" else 10)
            for link in self.endpoints}
        self._mission_link = "wired"
        self._outbox: dict[str, list[mavlink.MAVLink_message]] = {
            link: [] for link in self.endpoints}
        self._target_refusals = RepeatGate()
        # Refusals are logged at a bounded rate: a flood costs a few lines a second.
        self._refusals = LineBudget(self.log)
        self._log_interval_s = REPEAT_INTERVAL_S * (
            config.speedup if math.isfinite(config.speedup) and config.speedup > 1.0 else 1.0)
        self._refused_told: dict[str, int] = {link: 0 for link in self.endpoints}
        self.internal_errors = 0
        self._text_id = 0  # the last id of a multi-chunk STATUSTEXT
        self._texts_sent: dict[str, float] = {}  # text -> when it last went out (s)
        self._text_window = [0.0, 0]  # [start of this second (s), texts sent in it]

    # -- signing ---------------------------------------------------------------------------
    def _init_signing(self, wall_epoch_us: int) -> None:
        """One signing clock and one stream table for all three links (``protocols.signing``):
        the clock starts at the vehicle's UNIX time, or past the saved timestamp."""
        self.signing_clock = SigningClock(timestamp_from_unix_us(wall_epoch_us))
        self.signing: StreamTable | None = None
        self.wall_clock_us: int | None = None
        self._signing_saved = 0
        if self.config.signing_key is None:
            return
        self.signing = StreamTable(self.config.signing_key, self.signing_clock)
        if self.state_dir is not None:
            self.signing_clock.advance_to(self.state_dir.load_signing_timestamp())

    def observe_wall_clock(self, unix_us: int) -> None:
        """The wall clock now, from whoever runs the vehicle against it (``run``). The
        signing timestamp follows the simulated clock on its wall epoch (ahead of the wall
        when sped up) but never falls behind the wall clock: a client started later, whose
        own timestamp is the wall clock, refuses a new stream more than a minute behind it.
        As a real ArduPilot raises its timestamp to the GPS time. Lockstep, which reads no
        wall clock, never calls this: its timestamps count from its fixed epoch."""
        self.wall_clock_us = unix_us

    def _advance_signing_clock(self, now: float) -> None:
        clock = self.signing_clock
        clock.advance_to(timestamp_from_unix_us(self._epoch_us + int(now * 1e6)))
        if self.wall_clock_us is not None:
            clock.advance_to(timestamp_from_unix_us(self.wall_clock_us))
        if self.signing is not None and self.state_dir is not None and \
                clock.timestamp >= self._signing_saved - SIGNING_RESERVE // 2:
            self._signing_saved = clock.timestamp + SIGNING_RESERVE
            self.state_dir.save_signing_timestamp(self._signing_saved)

    def _report_refused_frames(self, now: float) -> None:
        """Frames refused by signing, in one line per link at most every interval."""
        for link, ep in self.endpoints.items():
            total = sum(ep.refused.values())
            if total == self._refused_told[link]:
                continue
            kinds = ", ".join(f"{verdict.value} {n}" for verdict, n in ep.refused.items() if n)
            if self._refusals.line(("signing", link), f"{link}: frames refused by signing "
                                   f"({kinds} since the start)", now, self._log_interval_s):
                self._refused_told[link] = total

    def _is_ground_station(self, peer: Peer) -> bool:
        """``peer`` has sent GCS HEARTBEATs lately on some link (the mission protocol lets
        it take over an upload from a sender that never did)."""
        gcs = self.autopilot.gcs
        now = self.time_s
        return any(
            (system, component) == (peer.system, peer.component)
            and now - last <= HOLD_BEATS * max(1.0, gcs.period_s((link, system, component)))
            for (link, system, component), last in gcs.last_by_source.items())

    def _tell_refusal(self, ep: MavEndpoint, key: Hashable, line: str, text: str,
                      now: float) -> None:
        """A refusal that has no ACK to travel in: logged and told in a STATUSTEXT at a
        bounded rate (``LineBudget``), so that a flood neither fills stderr nor the links."""
        if self._refusals.line(key, f"{line} on {ep.name}: {text}", now, self._log_interval_s):
            self.broadcast([statustext_message(text, M.MAV_SEVERITY_WARNING)])

    # -- simulated time --------------------------------------------------------------------
    @property
    def time_boot_ms(self) -> int:
        return int(self.time_s * 1000.0)

    @property
    def estimate(self) -> Estimate | None:
        return self.loop.estimate

    def step(self) -> None:
        """One physics/autopilot step; every COMMS_DIVIDER-th step also services the links."""
        self.loop.step()
        self.time_s = self.sim.time_s
        self._steps += 1
        if self._steps % COMMS_DIVIDER == 0:
            self.service_links()

    def advance(self) -> None:
        """The steps up to the next link service, fused (``ClosedLoop.run_steps``), then the
        service: what ``step`` does over as many calls, in one."""
        todo = COMMS_DIVIDER - self._steps % COMMS_DIVIDER
        self.loop.run_steps(todo)
        self.time_s = self.sim.time_s
        self._steps += todo
        self.service_links()

    # -- MAVLink ---------------------------------------------------------------------------
    def queue(self, ep: MavEndpoint, msgs: list[mavlink.MAVLink_message]) -> None:
        self._outbox[ep.name].extend(msgs)

    def broadcast(self, msgs: list[mavlink.MAVLink_message]) -> None:
        for link in self._outbox:
            self._outbox[link].extend(msgs)

    def statustext(self, severity: int, text: str) -> None:
        """Log ``text`` and send it on every link, unless the same text went out less than
        TEXT_REPEAT_S ago: a flood of one bad request (a SET_MODE to no mode, 5,000 a second)
        must not become a flood of STATUSTEXT on every radio and to every ground station."""
        now = self.time_s
        last = self._texts_sent.get(text)
        if last is not None and now - last < TEXT_REPEAT_S:
            return
        # And at most TEXTS_PER_S different texts a second, as ArduPilot's bounded text queue
        # drops what it cannot send: refusals of varied nonsense must not fill the radios.
        window = self._text_window
        if now - window[0] >= 1.0:
            window[0], window[1] = now, 0
        if window[1] >= TEXTS_PER_S:
            return
        window[1] += 1
        self._texts_sent.pop(text, None)
        self._texts_sent[text] = now
        while len(self._texts_sent) > 256:
            self._texts_sent.pop(next(iter(self._texts_sent)))
        self.log(text)
        self.broadcast([statustext_message(text, severity)])

    def service_links(self) -> None:
        now = self.time_s
        self._advance_signing_clock(now)
        # ArduPilot refuses to clear a mission that is being flown.
        self.mission.clear_refusal = "mission running" if self.autopilot.mission.running \
            else None
        state = self.sim.state
        for channel in self.channels.values():
            channel.update_pose(state[0:3], state[3:7], now=now)
        for link, ep in self.endpoints.items():
            for msg in ep.poll(now) + ep.tick(now):
                try:
                    self._handle(ep, msg, now)
                except Exception as exc:  # one bad message must never stop the vehicle
                    self.internal_errors += 1
                    self.log(f"internal error handling {msg.get_type()} on {link}: "
                             f"{type(exc).__name__}: {exc}")
            self._outbox[link].extend(self.command_servers[link].tick(now))
            if link not in self.channels:  # radio links are paced by their buffer, below
                self._outbox[link].extend(self.param_servers[link].tick(now))
        self._outbox[self._mission_link].extend(self.mission.tick(now))
        self._report_refused_frames(now)
        self._refusals.flush(now, self._log_interval_s)
        self._after_protocols()
        self._drain_autopilot_events()
        snapshot = None
        for link, ep in self.endpoints.items():
            due = ep.streams.due(now)
            if due:
                snapshot = snapshot or self.snapshot()
                for msg_id in due:
                    self._outbox[link].extend(telemetry.build(msg_id, snapshot))
            if self._outbox[link]:
                ep.send(self._outbox[link], now)
                self._outbox[link] = []
            radio = self.channels.get(link)
            if radio is not None and self.param_servers[link].streaming:
                self._stream_params(ep, radio, now)

    def _stream_params(self, ep: MavEndpoint, channel: BandChannel, now: float) -> None:
        """The next values of a parameter list over a radio, while its transmit buffer has room
        (after this tick's telemetry), so a PARAM_REQUEST_LIST never overflows the radio."""
        server = self.param_servers[ep.name]
        limit = PARAM_QUEUE_SHARE * channel.band.queue_bytes - PARAM_FRAME_MAX_BYTES
        most = server.max_per_tick if server.max_per_tick is not None else 1 << 30
        for _ in range(most):
            if not server.streaming or channel.queue_bytes("down", now) > limit:
                break
            ep.send(server.tick(now, limit=1), now)

    def _addressed_to_us(self, msg: mavlink.MAVLink_message) -> bool:
        """A message without a target is for everyone; one with a target is ours when its
        system is 0 (broadcast) or our sysid, and its component (when it names one) 0 or our
        autopilot's. ArduPilot forwards what is addressed elsewhere and does not act on it.
        MANUAL_CONTROL names its system ``target``, not ``target_system``."""
        system = getattr(msg, "target_system", None)
        if system is None:
            system = getattr(msg, "target", 0)
        component = getattr(msg, "target_component", 0)
        return system in (0, self.config.sysid) and component in (0, COMPONENT_ID)

    def _handle(self, ep: MavEndpoint, msg: mavlink.MAVLink_message, now: float) -> None:
        kind = msg.get_type()
        if not self._addressed_to_us(msg):
            return
        if kind == "HEARTBEAT":
            if msg.type == M.MAV_TYPE_GCS:
                self.autopilot.gcs_heartbeat(ep.name, now, msg.get_srcSystem(),
                                             msg.get_srcComponent())
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            replies = self.command_servers[ep.name].receive(msg, now)
            for reply in replies:  # a refusal's reason goes where its COMMAND_ACK goes
                reply.reply_to = (msg.get_srcSystem(), msg.get_srcComponent())
            self._outbox[ep.name].extend(replies)
        elif kind.startswith("MISSION_"):
            before, sender = self.mission.uploader, Peer.of(msg)
            for reply in self.mission.receive(msg, now):
                # An upload cancelled by a ground station's taking over: its uploader hears
                # it where it was uploading.
                to_before = before is not None and before != sender and \
                    (reply.target_system, reply.target_component) == \
                    (before.system, before.component)
                self._outbox[self._mission_link if to_before else ep.name].append(reply)
            if self.mission.uploader == sender:
                # The upload's re-requests go where the uploader is, and wait on it in its
                # own time: a client on wall time is neither dropped ten times too early at
                # 10x nor asked again ten times a second (MAVSDK counts each repeated request
                # as one of its five retries). Only the uploader's messages set these: anyone
                # else's would steer the upload's timers and link.
                self._mission_link = ep.name
                scale = self.autopilot.gcs.time_scale((ep.name, msg.get_srcSystem(),
                                                       msg.get_srcComponent()))
                self.mission.rerequest_s = ARDUPILOT_REREQUEST_S * scale
                self.mission.give_up_s = ARDUPILOT_GIVE_UP_S * scale
        elif kind.startswith("PARAM_"):
            self._outbox[ep.name].extend(self.param_servers[ep.name].receive(msg, now))
        elif kind == "SET_MODE":
            outcome = self.autopilot.set_mode(int(msg.custom_mode), now)
            if outcome.reason and outcome.result != M.MAV_RESULT_ACCEPTED:
                self._tell_refusal(ep, (kind, ep.name, msg.get_srcSystem(),
                                        msg.get_srcComponent()),
                                   kind + " refused", outcome.reason, now)
        elif kind == "REQUEST_DATA_STREAM":
            refusal = ep.streams.request_data_stream(
                msg.req_stream_id, float(msg.req_message_rate), bool(msg.start_stop), now)
            if refusal is not None:
                self._tell_refusal(ep, (kind, ep.name, msg.get_srcSystem(),
                                        msg.get_srcComponent()),
                                   kind + " refused", f"stream rate: {refusal}", now)
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:
                self.queue(ep, [M.MAVLink_timesync_message(int(now * 1e9), msg.ts1)])
        elif kind == "MANUAL_CONTROL":
            self.autopilot.manual_control(msg.x, msg.y, msg.z, msg.r, now)
        elif kind == "RC_CHANNELS_OVERRIDE":
            channels = [getattr(msg, f"chan{i}_raw") for i in range(1, 9)]
            self.autopilot.rc_override(channels, now)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self._ftp(ep, msg)
        elif kind in TARGET_MESSAGES:
            self._position_target(ep, msg, now)

    def _position_target(self, ep: MavEndpoint, msg: mavlink.MAVLink_message, now: float
                         ) -> None:
        """SET_POSITION_TARGET_GLOBAL_INT / _LOCAL_NED (``autopilot.targets``). They have no
        ACK: a refusal is a STATUSTEXT, at most one a second of the sender's time per message
        type and sender (``repeats``), so a bad 50 Hz stream is heard, not flooded."""
        kind = msg.get_type()
        name = TARGET_MESSAGES[kind]
        sender = (ep.name, msg.get_srcSystem(), msg.get_srcComponent())
        scale = self.autopilot.gcs.time_scale(sender)
        ap = self.autopilot
        try:
            if kind == "SET_POSITION_TARGET_GLOBAL_INT":
                target = global_int_target(msg, self.home)
            else:
                est = ap.est
                here = est.position_ned_m if est is not None else (0.0, 0.0, 0.0)
                target = local_ned_target(msg, here, est.euler_rad[2] if est else 0.0)
        except TargetError as exc:
            reason = f"{name}: {exc}"
        else:
            # Velocities and turn rates last GUIDED_TIMEOUT_S of the sender's time: a client
            # streaming at wall time is not stopped between two setpoints when sped up.
            outcome = ap.set_guided_target(target, now, name,
                                           timeout_s=GUIDED_TIMEOUT_S * scale)
            if outcome.result == M.MAV_RESULT_ACCEPTED:
                return
            reason = outcome.reason or f"{name}: refused"
        if self._target_refusals.admit((kind, *sender), now, REPEAT_INTERVAL_S * scale):
            held = self._target_refusals.take_held((kind, *sender))
            self.log(f"{kind} refused on {ep.name}: {reason}"
                     + (f" ({held} more held back)" if held else ""))
            self.broadcast([statustext_message(reason, M.MAV_SEVERITY_WARNING)])

    def _ftp(self, ep: MavEndpoint, msg: mavlink.MAVLink_message) -> None:
        """MAVFTP: there is no file system, so every request is answered at once (a NAK
        naming why, ``ftp.reply``); MAVProxy then reads the parameters with
        PARAM_REQUEST_LIST instead of waiting out its FTP timeout."""
        if msg.target_component not in (0, 1):
            return
        payload = ftp.reply(bytes(msg.payload))
        if payload is not None:
            self.queue(ep, [M.MAVLink_file_transfer_protocol_message(
                0, msg.get_srcSystem(), msg.get_srcComponent(), list(payload))])

    def _command_handler(self, ep: MavEndpoint) -> Callable[[CommandRequest], CommandOutcome]:
        def handle(req: CommandRequest) -> CommandOutcome:
            outcome = commands.dispatch(self, ep, req, self.time_s)
            if outcome.reason and outcome.result not in (M.MAV_RESULT_ACCEPTED,
                                                         M.MAV_RESULT_IN_PROGRESS):
                # The reason travels in the ACK's STATUSTEXT every time; the log is bounded.
                self._refusals.line(("command", ep.name, req.sender), f"{req.name} refused "
                                    f"on {ep.name}: {outcome.reason}", self.time_s,
                                    self._log_interval_s)
            return outcome
        return handle

    def _after_protocols(self) -> None:
        for event in self.mission.take_events():
            if isinstance(event, MissionReplaced | MissionCleared):
                items = list(event.items) if isinstance(event, MissionReplaced) else []
                self._store(event.mission_type, items)
            elif isinstance(event, UploadFailed):
                # Bounded per uploader: a flood of absurd MISSION_COUNTs is not a flood of text.
                if self._refusals.line(("mission", event.peer), f"mission upload failed: "
                                       f"{event.reason}", self.time_s, self._log_interval_s):
                    self._text_id = self._text_id % 0xFFFF + 1
                    self.broadcast(statustext_chunks(f"Mission upload failed: {event.reason}",
                                                     M.MAV_SEVERITY_WARNING, self._text_id))
            elif isinstance(event, ClearRefused):
                text = f"Mission clear refused: {event.reason}"
                if self._refusals.line(("clear", event.peer), text, self.time_s,
                                       self._log_interval_s):
                    self.broadcast([statustext_message(text, M.MAV_SEVERITY_WARNING)])
        changed = False
        for link, server in self.param_servers.items():
            for change in server.take_events():
                changed = True
                msg = server.value_message(change.name)
                for other in self.endpoints:
                    if other != link:
                        self._outbox[other].append(msg)
        if self.state_dir is not None:
            if changed:
                self.state_dir.save_params(dict(self.param_table.as_dict()))
            for error in self.state_dir.take_errors():
                self.log(error)  # the whole line here; a ground station hears that it failed
                self.broadcast([statustext_message("state dir: a save failed",
                                                   M.MAV_SEVERITY_WARNING)])

    def _store(self, mission_type: int, items: list[MissionItem]) -> None:
        """A new (or cleared) mission, fence or rally list: to the autopilot and the disk."""
        rows = _mission_to_dicts(tuple(items))
        sd = self.state_dir
        if mission_type == FENCE:
            self.autopilot.set_fence(items)
            if sd is not None:
                sd.save_fence(rows)
        elif mission_type == RALLY:
            self.autopilot.set_rally(items)
            if sd is not None:
                sd.save_rally(rows)
        else:
            self.autopilot.set_mission(items)
            if sd is not None:
                sd.save_mission(rows)

    def _drain_autopilot_events(self) -> None:
        for event in self.loop.take_events():
            if isinstance(event, ap_events.StatusText):
                self.statustext(event.severity, event.text)
            elif isinstance(event, ap_events.ItemReached):
                self.broadcast([M.MAVLink_mission_item_reached_message(event.seq)])
            elif isinstance(event, CurrentChanged):
                self.mission.set_current(event.seq)
                self.broadcast([self._mission_current()])
            elif isinstance(event, ap_events.PayloadAction):
                self.log(f"item {event.seq}: {event.detail}")
            elif isinstance(event, ap_events.CameraTriggered):
                self.log(f"item {event.seq}: camera image {event.image}")
                self.broadcast([self._camera_feedback(event)])

    def _camera_feedback(self, event: ap_events.CameraTriggered) -> mavlink.MAVLink_message:
        """CAMERA_FEEDBACK for one image, where the estimate put the vehicle (as ArduPilot)."""
        lat, lon, alt = self.home.ned_to_geodetic(event.north_m, event.east_m, -event.alt_m)
        est = self.estimate
        if est is None:  # the autopilot, which triggers the camera, runs on an estimate
            raise RuntimeError("camera triggered before the first estimate")
        roll, pitch, yaw = (math.degrees(a) for a in est.euler_rad)
        return M.MAVLink_camera_feedback_message(
            self._epoch_us + int(self.time_s * 1e6), self.config.sysid, 0,
            event.image - 1, round(lat * 1e7), round(lon * 1e7), alt, event.alt_m,
            roll, pitch, yaw, 0.0, M.CAMERA_FEEDBACK_PHOTO, event.image)

    def _mission_current(self) -> mavlink.MAVLink_message:
        """MISSION_CURRENT now, with the state the stream reports too."""
        ap = self.autopilot
        return self.mission.current_message(ap.mission_state,
                                            telemetry.mission_mode(int(ap.mode)))

    def set_mission_current(self, seq: int, now: float) -> bool:
        if not self.mission.set_current(seq):
            return False
        self.autopilot.set_current(seq)
        self.broadcast([self._mission_current()])
        return True

    def truth(self) -> dict[str, Any]:
        """The physics' ground truth now (``amphib/<sysid>/truth``, docs/design.md), JSON-ready:
        not the estimate the telemetry carries."""
        sim = self.sim
        x = sim.state
        north, east, down = (float(v) for v in x[0:3])
        lat, lon, alt = self.home.ned_to_geodetic(north, east, down)
        q = x[3:7]
        roll, pitch, yaw = (math.degrees(float(a)) for a in quat_to_euler(q))
        vel = rotate(quat_to_rotmat(q), x[7:10])
        medium = Medium(sim.medium)
        active = self.autopilot.active_battery

        def battery(reading: Any, ident: int, name: str) -> dict[str, Any]:
            return {"id": ident, "name": name, "voltage_v": round(reading.voltage_v, 4),
                    "current_a": round(reading.current_a, 4),
                    "consumed_mah": round(reading.consumed_mah, 3),
                    "remaining_pct": round(reading.remaining_pct, 3),
                    "active": ident == active}

        return {
            "sysid": self.config.sysid,
            "time_s": round(self.time_s, 6),
            "time_boot_ms": self.time_boot_ms,
            "position": {"lat_deg": lat, "lon_deg": lon, "alt_amsl_m": round(alt, 4),
                         "north_m": round(north, 4), "east_m": round(east, 4),
                         "down_m": round(down, 4)},
            "attitude": {"roll_deg": round(roll, 3), "pitch_deg": round(pitch, 3),
                         "yaw_deg": round(yaw % 360.0, 3),
                         "quaternion_wxyz": [round(float(v), 6) for v in q]},
            "velocity_ned_m_s": [round(float(v), 4) for v in vel],
            "rates_body_rad_s": [round(float(v), 4) for v in x[10:13]],
            "medium": int(medium),
            "medium_name": medium.name.lower(),
            "depth_m": round(float(sim.diag[D_HULL_DEPTH]), 4),
            "batteries": [battery(sim.aerial_reading, 0, "aerial"),
                          battery(sim.aquatic_reading, 1, "aquatic")],
            "armed": self.autopilot.armed,
            "mode": int(self.autopilot.mode),
        }

    def message_now(self, msg_id: int) -> list[mavlink.MAVLink_message]:
        """The message ``msg_id`` as of now (for MAV_CMD_REQUEST_MESSAGE)."""
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return [telemetry.autopilot_version(self.config.sysid)]
        if msg_id == M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:  # the NED frame's origin
            home = self.home
            return [telemetry.gps_global_origin(home.lat_deg, home.lon_deg, home.alt_m,
                                                self._epoch_us + int(self.time_s * 1e6))]
        return telemetry.build(msg_id, self.snapshot())

    def snapshot(self) -> telemetry.Snapshot:
        """The telemetry's view now (never steps: before the first step, the estimator's
        initial state)."""
        est = self.loop.estimate if self.loop.estimate is not None else \
            self.loop.estimator.current()
        ap, sim = self.autopilot, self.sim
        lat, lon, alt = est.geodetic()
        gps, depth = self.loop.last_gps, self.loop.last_depth
        vn, ve, _ = gps.vel_ned_m_s if gps is not None and gps.vel_ned_m_s else (0.0, 0.0, 0.0)
        gps_lat, gps_lon, gps_alt, gps_eph, gps_epv = _gps_report(gps)
        batteries = (
            telemetry.BatteryView(sim.aerial_reading.voltage_v, sim.aerial_reading.current_a,
                                  sim.aerial_reading.consumed_mah,
                                  sim.aerial_reading.remaining_pct, 1, MAV_BATTERY_TYPE_LIPO,
                                  M.MAV_BATTERY_FUNCTION_PROPULSION),
            telemetry.BatteryView(sim.aquatic_reading.voltage_v, sim.aquatic_reading.current_a,
                                  sim.aquatic_reading.consumed_mah,
                                  sim.aquatic_reading.remaining_pct, 3, MAV_BATTERY_TYPE_NIMH,
                                  M.MAV_BATTERY_FUNCTION_PROPULSION),
        )
        seq, total, state = ap.mission_progress
        home_lat, home_lon, home_alt = ap.home_position  # where RTL goes (set at arming)
        return telemetry.Snapshot(
            time_boot_ms=self.time_boot_ms,
            time_unix_usec=self._epoch_us + int(self.time_s * 1e6),
            armed=ap.armed, custom_mode=int(ap.mode), system_status=ap.system_status,
            landed_state=ap.landed_state, medium=int(ap.medium),
            position_ned_m=est.position_ned_m, velocity_ned_m_s=est.velocity_ned_m_s,
            euler_rad=est.euler_rad, rates_rad_s=est.rates_body_rad_s,
            lat_deg=lat, lon_deg=lon, alt_amsl_m=alt,
            relative_alt_m=est.altitude_m, home_lat_deg=home_lat, home_lon_deg=home_lon,
            home_alt_amsl_m=home_alt,
            gps_fix_type=gps.fix_type if gps is not None else 0,
            gps_satellites=gps.satellites if gps is not None else 0,
            gps_lat_deg=gps_lat, gps_lon_deg=gps_lon, gps_alt_m=gps_alt,
            gps_eph_m=gps_eph, gps_epv_m=gps_epv,
            gps_speed_m_s=math.hypot(vn, ve),
            gps_course_deg=math.degrees(math.atan2(ve, vn)) % 360.0,
            water_pressure_pa=depth.pressure_pa if depth is not None else 101325.0,
            water_temperature_c=depth.temperature_c if depth is not None else 20.0,
            batteries=batteries, active_battery=ap.active_battery,
            throttle_pct=ap.throttle_pct,
            mission_seq=seq, mission_total=total, mission_state=state,
            prearm_enabled=ap.prearm_checks_enabled, prearm_healthy=ap.prearm_healthy,
            fence=telemetry.FenceStatus(*ap.fence_status),
        )

    def close(self) -> None:
        """Closes the endpoints, then waits for the state directory's queued saves."""
        for ep in self.endpoints.values():
            ep.close()
        if self.state_dir is not None:
            self.state_dir.close()
            for error in self.state_dir.take_errors():
                self.log(error)
        if self.claims is not None:
            self.claims.release()
            self.claims = None


def _gps_report(gps: GpsSample | None) -> tuple[float, float, float, float, float]:
    """(lat, lon, alt, eph, epv) of the receiver's position report: zeros without a fix
    (a fix of 2D or better always has a position)."""
    if gps is None or gps.fix_type < 2 or gps.lat_deg is None or gps.lon_deg is None \
            or gps.alt_m is None:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    return gps.lat_deg, gps.lon_deg, gps.alt_m, gps.hdop or 0.0, gps.vdop or 0.0


def build_sitl(config: SitlConfig, *, seams: dict[str, LinkSeam] | None = None,
               wall_epoch_us: int = 0, log: Callable[[str], None] | None = None,
               claims: Claims | None = None) -> Sitl:
    """A ``Sitl`` with its I/O opened: the state directory (``config.state_dir``) and one UDP
    socket per link, bound to ``config.binds`` (default an ephemeral port on 127.0.0.1) and
    sending to ``config.ground_address``, once it holds its claims on those (``claims``).
    ClaimTakenError, PortInUseError, StateDirError: nothing left open. ``claims``: those
    already taken for ``config`` (a fleet takes every vehicle's first), held from here on."""
    # The claims come first: a second SITL as the same vehicle to the same ground station
    # (the same --instance) stops here, before its state directory is opened (or wiped).
    if claims is None:
        claims = Claims.take(config.sysid, ((link, config.ground_address(link))
                                            for link in LINKS))
    ports: dict[str, UdpEndpoint] = {}
    state_dir = None
    try:
        state_dir = StateDir(config.state_dir, wipe=config.wipe) if config.state_dir else None
        for link in LINKS:
            ports[link] = UdpEndpoint(link, config.ground_address(link),
                                      config.binds.get(link, Address("127.0.0.1", 0)))
        sitl = Sitl(config, ports, seams=seams, state_dir=state_dir,
                    wall_epoch_us=wall_epoch_us, log=log)
    except BaseException:
        for port in ports.values():
            port.close()
        if state_dir is not None:
            state_dir.close()
        claims.release()
        raise
    sitl.claims = claims
    return sitl
